"""The MuJoCo engine of a periodic law: MuJoCo on the MJCF generated from the Pinocchio
model, the ground as a height field (the text of :mod:`hinfwalk.simulate.periodic`; the
entry point is :func:`~hinfwalk.simulate.periodic.simulate_periodic_mujoco`).
"""

from __future__ import annotations

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.simulate.periodic_law import PeriodicLaw, _Clock
from hinfwalk.simulate.walk_results import Ground, WalkOptions, WalkRun, _feet, fell, walk_metrics


def _terrain_xml(xml: str, ground: Ground) -> str:
    """Replace the generated MJCF's ground plane by a height field of ``ground`` on its
    patch (sampled every ``ground.resolution``), the plane kept around it."""
    import re

    if ground.kind == "flat":
        return xml
    res = ground.resolution
    xs = np.arange(ground.x_min - 1.5, ground.x_max + 0.5 * res, res)  # flat start in it
    ys = np.arange(-ground.half_width, ground.half_width + 0.5 * res, res)
    # a sample at a cell edge takes the lower neighbour's height, so that the ramp lies
    # inside the lower cell's margin and every cell's interior is exact
    zs = np.array([[min(ground.height(x, y), ground.height(x - 1e-9, y),
                        ground.height(x, y - 1e-9), ground.height(x - 1e-9, y - 1e-9))
                    for x in xs] for y in ys[::-1]])  # MuJoCo's first row is at +y
    lo = float(zs.min())  # MuJoCo normalizes the samples to [0, 1]: min 0, max 1
    span = max(float(zs.max()) - lo, 1e-6)
    data = " ".join(f"{(z - lo) / span:.9g}" for z in zs.ravel())
    rx = 0.5 * (xs[-1] - xs[0])
    ry = 0.5 * (ys[-1] - ys[0])
    cx = 0.5 * (xs[-1] + xs[0])
    asset = (f'<asset><hfield name="terrain" nrow="{ys.size}" ncol="{xs.size}" '
             f'size="{rx:.9g} {ry:.9g} {span:.9g} 0.02" elevation="{data}"/></asset>')
    m = re.search(r'<geom name="ground"[^>]*/>', xml)
    if m is None:
        raise InputError("the generated MJCF has no ground plane to replace")
    plane = m.group(0)
    # the plane sits a foot radius below the contact points' zero: so does the field
    z0 = float(re.search(r'pos="[^" ]* [^" ]* ([^"]*)"', plane).group(1))
    lo_geom = lo + z0
    field = re.sub(r'name="ground"', 'name="terrain"', plane)
    field = re.sub(r'type="plane"', 'type="hfield" hfield="terrain"', field)
    field = re.sub(r'pos="[^"]*"', f'pos="{cx:.9g} 0 {lo_geom:.9g}"', field)
    field = re.sub(r'\ssize="[^"]*"', "", field)
    # the plane stays below, at the lowest sample: the ground beyond the patch
    plane_low = re.sub(r'pos="([^" ]*) ([^" ]*) ([^"]*)"', lambda g: f'pos="{g.group(1)} '
                       f'{g.group(2)} {lo_geom - 0.02:.9g}"', plane)
    xml = xml.replace(plane, plane_low + "\n    " + field)
    return xml.replace("<worldbody>", asset + "\n  <worldbody>", 1)


def _mujoco(law: PeriodicLaw, robot, o: WalkOptions) -> WalkRun:
    """MuJoCo's loop (:func:`simulate_periodic_mujoco`)."""
    import mujoco as mj

    from hinfwalk.simulate.mjcf import TIMESTEP, mjcf_map, mjcf_name, robot_mjcf
    from hinfwalk.simulate.mujoco_sim import _contact_wrenches, control_substeps, load_mjmodel

    duration, q0, v0, ground, mu, push, true_robot = (
        o.duration, o.q0, o.v0, o.ground, o.mu, o.push, o.true_robot)
    timestep, speed, stop_on_fall, replan, visuals, progress = (
        o.timestep, o.speed, o.stop_on_fall, o.replan, o.visuals, o.progress)

    plant = robot if true_robot is None else true_robot
    ground = ground or Ground()
    timestep = TIMESTEP if timestep is None else float(timestep)
    n_sub = control_substeps(law.rate, timestep)
    xml = robot_mjcf(plant, friction=mu, timestep=timestep, torque_limit=law.torque_limit,
                     visuals=visuals)
    xml = _terrain_xml(xml, ground)
    m = load_mjmodel(xml)
    d = mj.MjData(m)
    mp = mjcf_map(plant, m)
    qr, vr, _ = law.reference(0)
    q = qr.copy() if q0 is None else np.asarray(q0, dtype=float)
    v = vr.copy() if v0 is None else np.asarray(v0, dtype=float)
    if ground.kind != "flat":  # start on the ground under the feet
        fe = _feet(plant, q)
        q = q.copy()
        q[2] += float(np.mean([ground.height(f[0], f[1]) for f in fe[law.contact[0]]]))
    d.qpos[:], d.qvel[:] = mp.to_mujoco(q, v, m.nq, m.nv)
    mj.mj_forward(m, d)
    frames = [c.frame for c in plant.contacts]
    geoms = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"{mjcf_name(n)}_contact") for n in frames]
    sites = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, f"{mjcf_name(n)}_site") for n in frames]
    if min(geoms + sites) < 0:
        raise InputError("the generated MJCF lacks a contact geometry or site per foot")
    z_nom = float(law.q[:, 2].mean())
    n_steps = int(round(duration * law.rate))
    clock = _Clock(law, robot, replan)
    rows = {"t": [], "q": [], "v": [], "u": [], "r": [], "F": [], "feet": [], "c": [],
            "off": []}
    touchdowns, events, footholds = [], [], []
    pending: dict[int, dict] = {}
    was = None
    sensed = law.contact[0].copy()  # the feet touching at the end of the last step
    fall_time = None
    for j in range(n_steps + 1):
        tj = j / law.rate
        qk, vk = mp.to_pinocchio(d.qpos, d.qvel)
        u, r = clock(j, qk, vk, sensed)
        d.ctrl[:] = u
        fw = None if push is None else push(tj)
        d.xfrc_applied[:] = 0.0
        if fw is not None and np.any(fw):
            d.xfrc_applied[1, :3] = fw  # body 1: the base
        mj.mj_forward(m, d)
        origins = [d.site_xpos[s].copy() for s in sites]
        W, touching = _contact_wrenches(mj, m, d, geoms, origins)
        touching = np.array(touching)
        # touchdowns: scheduled at a knot whose foot enters the schedule; measured at the
        # first contact of a foot that was in the air
        sched = law.contact[law.knot(j)]
        if was is not None:
            prev_sched = law.contact[law.knot(j - 1)]
            for i in np.flatnonzero(sched & ~prev_sched):
                if i in pending and pending[i]["scheduled"] is None:
                    pending[i]["scheduled"] = tj  # the foot met the ground early
                else:
                    pending[i] = {"leg": frames[i], "scheduled": tj, "measured": None}
            for i in np.flatnonzero(touching & ~was):
                if i in pending and pending[i]["measured"] is None:
                    pending[i]["measured"] = tj
                elif not sched[i]:
                    # an early touchdown: record it against the next scheduled one
                    pending.setdefault(i, {"leg": frames[i], "scheduled": None,
                                           "measured": tj})
                footholds.append({"leg": frames[i], "x": float(origins[i][0]),
                                  "y": float(origins[i][1]),
                                  "z": ground.height(origins[i][0], origins[i][1])})
            for i in list(pending):
                e = pending[i]
                if e["scheduled"] is not None and (
                        e["measured"] is not None or tj - e["scheduled"] > 0.5 * law.period):
                    touchdowns.append(e)
                    late = e["measured"] is None or abs(e["measured"] - e["scheduled"])
                    if late is True or late > 1.5 / law.rate:
                        events.append({"kind": "touchdown timing", **e})
                    del pending[i]
            for i in np.flatnonzero(sched & ~touching):
                if was[i]:
                    events.append({"kind": "lift", "leg": frames[i], "time": tj})
        was = touching.copy()
        F = W[:, :3]
        rows["t"].append(tj)
        rows["q"].append(qk)
        rows["v"].append(vk)
        rows["u"].append(u)
        rows["r"].append(float(np.linalg.norm(r)))
        rows["off"].append(clock.offset.copy())
        rows["F"].append(F)
        rows["feet"].append(np.array(origins))
        rows["c"].append(touching)
        gz = 0.0 if ground.kind == "flat" else ground.height(qk[0], qk[1])
        if fell(qk, z_nom, gz):
            fall_time = tj
            if stop_on_fall:
                break
        if j == n_steps:
            break
        for _ in range(n_sub):
            mj.mj_step(m, d)
        # the contact forces of the last physics step (the state before it, the torque
        # applied): the feet's contact sensors for the clock's next sample
        sensed = np.array(_contact_wrenches(mj, m, d, geoms, origins)[1])
        if progress is not None and j % int(law.rate) == 0:
            progress(tj)
    for e in pending.values():
        if e["scheduled"] is not None:
            touchdowns.append(e)
    run = WalkRun(
        "mujoco", np.array(rows["t"]), np.array(rows["q"]), np.array(rows["v"]),
        np.array(rows["u"]), np.array(rows["r"]), np.array(rows["F"]), np.array(rows["feet"]),
        np.array(rows["c"]), touchdowns, events, footholds)
    run.offset = np.array(rows["off"])
    run.events.extend(clock.events)
    run.metrics = walk_metrics(run, law, speed=speed, z_nominal=z_nom, fall_time=fall_time,
                               duration=duration)
    run.metrics["end_reason"] = None if fall_time is None else "fell"
    run.metrics["settings"] = {"timestep_s": timestep, "mjcf": "generated from the "
                               "Pinocchio model", "friction": mu}
    run.extra["mjcf"] = xml
    return run

