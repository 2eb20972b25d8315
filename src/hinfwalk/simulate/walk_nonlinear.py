"""The nonlinear engine of a periodic law: the constrained (KKT) dynamics by Lie-group RK4
with the contact set switched on the gait's schedule (the text of
:mod:`hinfwalk.simulate.periodic`; the entry point is
:func:`~hinfwalk.simulate.periodic.simulate_periodic_nonlinear`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hinfwalk.simulate.periodic_law import PeriodicLaw, _Clock, _second_half_of_swing
from hinfwalk.simulate.walk_results import (
    EARLY_DEPTH,
    LATE_GAP,
    TOUCHDOWN_TOL,
    Ground,
    WalkOptions,
    WalkRun,
    _feet,
    fell,
    walk_metrics,
)


def _stance_robot(robot, legs_in: np.ndarray, targets: list):
    from hinfwalk.model.robot import Contact

    cs = [Contact(c.frame, (0, 1, 2), targets[i]) for i, c in enumerate(robot.contacts)
          if legs_in[i]]
    return robot.with_contacts(cs)


def _impact(robot, kkt, q, v):
    """Plastic impact of every contact of ``robot`` at ``q`` (velocity after)."""
    _, J = kkt.constraints(q)
    H = robot.mass_matrix(q)
    HiJt = np.linalg.solve(H, J.T)
    return v - HiJt @ np.linalg.solve(J @ HiJt, J @ v)



def _nonlinear(law: PeriodicLaw, robot, o: WalkOptions) -> WalkRun:
    """The nonlinear engine's loop (:func:`simulate_periodic_nonlinear`)."""
    from hinfwalk.simulate.constrained import KKTDynamics, project_state
    from hinfwalk.simulate.rk4 import rk4_step

    duration, q0, v0, ground, mu, push, true_robot = (
        o.duration, o.q0, o.v0, o.ground, o.mu, o.push, o.true_robot)
    substeps, baumgarte, speed, stop_on_fall, replan, progress = (
        o.substeps, o.baumgarte, o.speed, o.stop_on_fall, o.replan, o.progress)

    plant = robot if true_robot is None else true_robot
    ground = ground or Ground()
    model = plant.model
    nleg = len(robot.contacts)
    qr, vr, _ = law.reference(0)
    q = qr.copy() if q0 is None else np.asarray(q0, dtype=float).copy()
    v = vr.copy() if v0 is None else np.asarray(v0, dtype=float).copy()
    z_nom = float(law.q[:, 2].mean())
    n_steps = int(round(duration * law.rate))
    h = 1.0 / (law.rate * substeps)
    clock = _Clock(law, robot, replan)
    feet = _feet(plant, q)
    targets = [np.array([f[0], f[1], ground.height(f[0], f[1])]) for f in feet]
    legs = law.contact[0].copy()
    landed_early = -np.ones(nleg)  # time a swing foot met the ground, -1: it has not
    late_since = -np.ones(nleg)  # scheduled touchdown of a foot still in the air, -1: none
    descending = _second_half_of_swing(law.contact)
    end_reason = None
    rk = _stance_robot(plant, legs, targets)
    kkt = KKTDynamics(rk)
    q, v, _, _ = project_state(rk, q, v, kkt=kkt)
    rows = {"t": [], "q": [], "v": [], "u": [], "r": [], "F": [], "feet": [], "c": [],
            "off": []}
    touchdowns, events, footholds = [], [], []
    fall_time = None
    for j in range(n_steps + 1):
        tj = j / law.rate
        u, r = clock(j, q, v, legs)
        ext = None
        if push is not None:
            fw = push(tj)
            if fw is not None and np.any(fw):
                R = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix()
                ext = np.zeros(model.nv)
                ext[:3] = R.T @ fw
        try:
            a1, lam = kkt.dynamics(q, v, u, baumgarte, ext)
        except np.linalg.LinAlgError:
            fall_time = tj
            end_reason = "singular contact dynamics"
            break
        F = np.zeros((nleg, 3))
        F[np.flatnonzero(legs)] = lam.reshape(-1, 3)
        for i in np.flatnonzero(legs):
            fn, ft = F[i, 2], float(np.hypot(F[i, 0], F[i, 1]))
            if fn < 0:
                events.append({"kind": "lift", "leg": robot.contacts[i].frame, "time": tj})
            elif ft > mu * fn:
                events.append({"kind": "slip", "leg": robot.contacts[i].frame, "time": tj})
        rows["t"].append(tj)
        rows["q"].append(q)
        rows["v"].append(v)
        rows["u"].append(u)
        rows["r"].append(float(np.linalg.norm(r)))
        rows["off"].append(clock.offset.copy())
        rows["F"].append(F)
        rows["feet"].append(_feet(plant, q))
        rows["c"].append(legs.copy())
        if fell(q, z_nom, 0.0):
            fall_time = tj
            end_reason = "fell"
            if stop_on_fall:
                break
        if j == n_steps:
            break
        try:
            for s in range(substeps):
                ts = tj + s * h
                if s:
                    a1, _ = kkt.dynamics(q, v, u, baumgarte, ext)

                def fdyn(qq, vv, uu, tt, _ext=ext, _kkt=kkt):
                    return _kkt.dynamics(qq, vv, uu, baumgarte, _ext)

                q, v = rk4_step(rk, fdyn, q, v, u, ts, h, a1)
                q, v, _, _ = project_state(rk, q, v, kkt=kkt)
            # a swing foot that reached the ground lands now (an early touchdown; with
            # the contact events also a late foot still descending after its scheduled
            # touchdown); it stays a contact until the schedule lifts it
            fe = _feet(plant, q)
            k0, k1 = law.knot(j), law.knot(j + 1)
            nxt = law.contact[k1]
            t1 = (j + 1) / law.rate
            early = np.zeros_like(legs)
            for i in np.flatnonzero(~legs & (descending[k1] | (nxt & (late_since >= 0)))):
                gz = ground.height(fe[i, 0], fe[i, 1])
                if fe[i, 2] < gz - EARLY_DEPTH:
                    early[i] = True
                    targets[i] = np.array([fe[i, 0], fe[i, 1], gz])
                    name = robot.contacts[i].frame
                    if late_since[i] >= 0:  # a late foot that has now landed
                        touchdowns.append({"leg": name, "scheduled": float(late_since[i]),
                                           "measured": t1, "height_m": 0.0})
                        events.append({"kind": "late touchdown", "leg": name, "time": t1,
                                       "late_s": t1 - float(late_since[i])})
                        late_since[i] = -1.0
                    else:
                        landed_early[i] = t1
                        events.append({"kind": "early touchdown", "leg": name, "time": t1})
                    footholds.append({"leg": name, "x": float(fe[i, 0]),
                                      "y": float(fe[i, 1]), "z": gz})
            # a scheduled touchdown: measured early, or now; with the contact events a
            # foot more than LATE_GAP above the ground stays in the air (late)
            new_sched = nxt & ~law.contact[k0]
            for i in np.flatnonzero(new_sched & ~legs & ~early):
                gz = ground.height(fe[i, 0], fe[i, 1])
                if law.contact_events and fe[i, 2] - gz > LATE_GAP:
                    late_since[i] = t1
            late_since[~nxt] = -1.0  # the schedule lifted a foot that never landed
            want = (nxt & (late_since < 0)) | early | (legs & ~nxt & (landed_early >= 0))
            if not want.any():  # no foot would be down: these dynamics have no flight,
                # so the late feet land now, put on the ground (as without the events)
                for i in np.flatnonzero(nxt & (late_since >= 0) & ~new_sched):
                    gz = ground.height(fe[i, 0], fe[i, 1])
                    targets[i] = np.array([fe[i, 0], fe[i, 1], gz])
                    name = robot.contacts[i].frame
                    touchdowns.append({"leg": name, "scheduled": float(late_since[i]),
                                       "measured": t1, "height_m": float(fe[i, 2] - gz)})
                    events.append({"kind": "late touchdown", "leg": name, "time": t1,
                                   "height_m": float(fe[i, 2] - gz), "put_down": True})
                    footholds.append({"leg": name, "x": float(fe[i, 0]),
                                      "y": float(fe[i, 1]), "z": gz})
                late_since[nxt] = -1.0
                want = nxt.copy()
            if not np.array_equal(want, legs):
                new = want & ~legs
                for i in np.flatnonzero(new_sched & (late_since < 0)):
                    if early[i] and landed_early[i] < 0:
                        continue  # a late foot that landed: recorded above
                    if landed_early[i] >= 0 and not new[i]:
                        td = {"leg": robot.contacts[i].frame, "scheduled": t1,
                              "measured": float(landed_early[i]), "height_m": 0.0}
                    elif landed_early[i] >= 0:  # landed early at this very sample
                        td = {"leg": robot.contacts[i].frame, "scheduled": t1,
                              "measured": t1, "height_m": 0.0}
                    else:
                        gz = ground.height(fe[i, 0], fe[i, 1])
                        targets[i] = np.array([fe[i, 0], fe[i, 1], gz])
                        hgt = float(fe[i, 2] - gz)
                        # late by the foot's height over the base's speed (an estimate)
                        vb = float(np.linalg.norm(v[:3])) + 1e-9
                        td = {"leg": robot.contacts[i].frame, "scheduled": t1,
                              "measured": t1 + max(hgt, 0.0) / vb, "height_m": hgt}
                        if hgt > TOUCHDOWN_TOL:
                            events.append({"kind": "late touchdown", "leg": td["leg"],
                                           "time": t1, "height_m": hgt})
                        footholds.append({"leg": td["leg"], "x": float(fe[i, 0]),
                                          "y": float(fe[i, 1]), "z": gz})
                    touchdowns.append(td)
                    landed_early[i] = -1.0
                landed_early[~want] = -1.0
                legs = want.copy()
                rk = _stance_robot(plant, legs, targets)
                kkt = KKTDynamics(rk)
                q, v, _, _ = project_state(rk, q, v, kkt=kkt)
                if new.any():
                    v = _impact(rk, kkt, q, v)
            else:
                for i in np.flatnonzero(new_sched & (late_since < 0)):
                    touchdowns.append({"leg": robot.contacts[i].frame, "scheduled": t1,
                                       "measured": float(landed_early[i]), "height_m": 0.0})
                    landed_early[i] = -1.0
        except np.linalg.LinAlgError:
            fall_time = tj
            end_reason = "singular contact dynamics"
            break
        if progress is not None and j % int(law.rate) == 0:
            progress(tj)
    run = WalkRun(
        "nonlinear", np.array(rows["t"]), np.array(rows["q"]), np.array(rows["v"]),
        np.array(rows["u"]), np.array(rows["r"]), np.array(rows["F"]),
        np.array(rows["feet"]), np.array(rows["c"]), touchdowns, events, footholds)
    run.offset = np.array(rows["off"])
    run.events.extend(clock.events)
    run.metrics = walk_metrics(run, law, speed=speed, z_nominal=z_nom, fall_time=fall_time,
                               duration=duration)
    run.metrics["end_reason"] = end_reason
    run.metrics["settings"] = {"integrator": "RK4 fixed step, ZOH control",
                               "substeps": substeps, "baumgarte": list(baumgarte or []),
                               "contacts": "switched on the gait's schedule",
                               "friction_reported": mu}
    return run
