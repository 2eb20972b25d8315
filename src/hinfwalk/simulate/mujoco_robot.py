"""The closed loop in MuJoCo for any robot: the MJCF generated from its Pinocchio model.

:func:`simulate_mujoco_robot` runs a controller on the MuJoCo model of
:func:`hinfwalk.simulate.mjcf.robot_mjcf` (the flat quadruped included, as a check of
the generator against the shipped file). Physics, contact parameters and control are
those of :mod:`hinfwalk.simulate.mujoco_sim`: ``implicitfast`` at 0.5 ms, the
controller a zero-order hold at the control rate with its delay, the robot started in
the scenario's consistent state (the nonlinear engine's), the ground under the true
contacts. Scenario forces (disturbance wrench, push) are Pinocchio generalized forces
on the base, mapped to MuJoCo's ``qfrc_applied`` through :class:`~hinfwalk.simulate.
mjcf.MJCFMap` (a free flyer's force rotated to the world frame).

Measured contact events (the contacts are real here), per contact:

* **lift**: no MuJoCo contact of its geometry with a positive normal force at a sample;
* **slip**: its frame moved more than :data:`~hinfwalk.simulate.mujoco_sim.SLIP_DISTANCE`
  (2 mm) horizontally from where it stood at ``t = 0``;
* **tilt** (flat feet): the sole turned by more than :data:`TILT_ANGLE` from its start.

The recorded ``forces`` are, per contact, the wrench of the ground on the robot
``[fx, fy, fz, mx, my, mz]`` (world axes, moments about the contact frame's origin),
summed over the MuJoCo contacts of its geometry (``mj_contactForce``): the same layout
as the nonlinear engine's.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError

__all__ = ["TILT_ANGLE", "simulate_mujoco_robot"]

#: A flat foot whose sole turned by more than this from its start has tilted [rad].
TILT_ANGLE = 0.02


def _contact_wrenches(mj, m, d, geoms: list[int], origins: list[np.ndarray]):
    """Per contact the ground's wrench on the robot (6,) and whether it touches."""
    W = np.zeros((len(geoms), 6))
    touching = [False] * len(geoms)
    f6 = np.zeros(6)
    index = {g: k for k, g in enumerate(geoms)}
    for i in range(d.ncon):
        c = d.contact[i]
        k = index.get(c.geom1, index.get(c.geom2))
        if k is None:
            continue
        mj.mj_contactForce(m, d, i, f6)
        frame = c.frame.reshape(3, 3)
        fw = frame.T @ f6[:3]  # on geom2 from geom1, world axes
        if c.geom1 == geoms[k]:
            fw = -fw
        W[k, :3] += fw
        W[k, 3:] += np.cross(np.asarray(c.pos) - origins[k], fw)
        if f6[0] > 0:
            touching[k] = True
    return W, touching


def simulate_mujoco_robot(
    controller,
    model,
    scenario,
    *,
    rate: float = 1000.0,
    timestep: float | None = None,
    torque_limit: float | np.ndarray | None = None,
    initial_state: tuple[np.ndarray, np.ndarray] | None = None,
    stop_on_divergence: bool = True,
    delay_samples: int = 1,
    xml: str | None = None,
    visuals: bool = True,
):
    """Closed loop of a controller in MuJoCo on the MJCF generated from the model's robot.

    Same arguments and :class:`~hinfwalk.simulate.nonlinear.SimResult` as
    :func:`~hinfwalk.simulate.nonlinear.simulate_nonlinear`; ``xml`` replaces the
    generated MJCF, ``visuals=False`` leaves the visual meshes out (faster to compile,
    the same dynamics). ``res.extra['mjcf']`` is the MJCF text that ran.
    """
    import mujoco as mj

    from hinfwalk.simulate import mujoco_sim as ms
    from hinfwalk.simulate.mjcf import _name, mjcf_map, robot_mjcf
    from hinfwalk.simulate.nonlinear import (
        DIVERGENCE_LIMIT,
        SimResult,
        _setup,
        contact_check_wrench,
        default_torque_limit,
        make_feedback,
        project_state,
        robot_soles,
        run_metrics,
    )
    from hinfwalk.simulate.scenarios import resolve_run

    t_wall = time.perf_counter()
    timestep = ms.TIMESTEP if timestep is None else float(timestep)
    scenario, rate = resolve_run(scenario, model, rate, delay_samples)
    n_sub = ms.control_substeps(rate, timestep)
    robot, q0, q, v = _setup(model, scenario)
    if initial_state is not None:
        q, v, _, _ = project_state(robot, *(np.asarray(a, dtype=float) for a in initial_state))
    lim = default_torque_limit(robot, model) if torque_limit is None else torque_limit
    given = xml is not None
    if xml is None:
        xml = robot_mjcf(robot, friction=scenario.friction, timestep=timestep,
                         torque_limit=lim if torque_limit is not None else None,
                         visuals=visuals)
    m = ms.load_mjmodel(xml)
    d = mj.MjData(m)
    mp = mjcf_map(robot, m)
    if m.nu != robot.nu:
        raise InputError(f"the MJCF has {m.nu} motors, the robot {robot.nu}")
    qpos, qvel = mp.to_mujoco(q, v, m.nq, m.nv)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mj.mj_forward(m, d)
    fb = make_feedback(controller, model, rate, robot.difference, delay_samples=delay_samples,
                       torque_limit=lim)
    names = [c.frame for c in robot.contacts]
    geoms = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"{_name(n)}_contact") for n in names]
    sites = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, f"{_name(n)}_site") for n in names]
    if min(geoms + sites) < 0:
        raise InputError("the MJCF lacks a contact geometry '<frame>_contact' / site "
                         "'<frame>_site' for every contact")
    flat_kind = [c.kind == "flat" for c in robot.contacts]
    start = [d.site_xpos[s].copy() for s in sites]
    start_R = [d.site_xmat[s].reshape(3, 3).copy() for s in sites]

    n_steps = int(round(scenario.duration * rate))
    T = n_steps + 1
    nc = len(names)
    rec_t = np.zeros(T)
    rec_q, rec_v = np.zeros((T, robot.nq)), np.zeros((T, robot.nv))
    rec_r, rec_u = np.zeros((T, model.n_active)), np.zeros((T, robot.nu))
    rec_f, rec_d = np.zeros((T, 6 * nc)), np.zeros(T)
    rec_disp = np.zeros((T, nc))
    first: dict[tuple[int, str], float] = {}
    diverged = None
    k_end = n_steps
    h = 1.0 / rate

    def applied(tt, qq):
        fext = scenario.external_force(tt, robot.nv)
        return 0.0 if fext is None else mp.force_to_mujoco(fext, qq, m.nv)

    for k in range(n_steps + 1):
        tk = k * h
        qk, vk = mp.to_pinocchio(d.qpos, d.qvel)
        u, r = fb(qk, vk)  # the torque held over [t_k, t_k+1): delay, law, clipping
        d.ctrl[:] = u
        d.qfrc_applied[:] = applied(tk, qk)
        mj.mj_forward(m, d)
        origins = [d.site_xpos[s].copy() for s in sites]
        W, touching = _contact_wrenches(mj, m, d, geoms, origins)
        rec_t[k], rec_q[k], rec_v[k], rec_r[k], rec_u[k] = tk, qk, vk, r, u
        rec_f[k] = W.ravel()
        rec_d[k] = scenario.disturbance_value(tk)
        for j, s in enumerate(sites):
            disp = float(np.hypot(*(origins[j][:2] - start[j][:2])))
            rec_disp[k, j] = disp
            if not touching[j]:
                first.setdefault((j, "lift"), tk)
            if disp > ms.SLIP_DISTANCE:
                first.setdefault((j, "slip"), tk)
            if flat_kind[j]:
                Rj = d.site_xmat[s].reshape(3, 3)
                if np.linalg.norm(pin.log3(start_R[j].T @ Rj)) > TILT_ANGLE:
                    first.setdefault((j, "tilt"), tk)
        dq_norm = float(np.max(np.abs(robot.difference(q0, qk))))
        if not np.all(np.isfinite(qk)) or dq_norm > DIVERGENCE_LIMIT:
            diverged = {"time": tk, "reason": f"max |q - q0| = {dq_norm:.3g} > "
                                              f"{DIVERGENCE_LIMIT}"}
            k_end = k
            if stop_on_divergence:
                break
        if k == n_steps:
            break
        for j in range(n_sub):
            ts = tk + j * timestep
            if j:
                d.qfrc_applied[:] = applied(ts, mp.to_pinocchio(d.qpos, d.qvel)[0])
            mj.mj_step(m, d)
    sl = slice(0, k_end + 1)
    res = SimResult(
        engine="mujoco", scenario=scenario.summary(), method=fb.method, t=rec_t[sl],
        q=rec_q[sl], v=rec_v[sl], r=rec_r[sl], u=rec_u[sl], forces=rec_f[sl], d=rec_d[sl],
    )
    metrics = run_metrics(res.t, res.r, res.u, fb.u0, scenario.ss_window)
    events = sorted(
        ({"foot": names[j], "kind": kind, "time": tt} for (j, kind), tt in first.items()),
        key=lambda e: e["time"],
    )
    cone = contact_check_wrench(res.t, res.forces, scenario.friction, names,
                                robot_soles(robot), normal_tol=-math.inf)
    metrics.update(
        **ms.contact_summary(events, cone, scenario.friction, tilt_angle_rad=TILT_ANGLE,
                             measured="lift: no contact with positive normal force; slip: "
                                      "contact frame moved > 2 mm; tilt: a sole turned > "
                                      "0.02 rad"),
        foot_displacement_max=float(np.max(rec_disp[sl])) if k_end >= 0 else math.nan,
        diverged=diverged is not None,
        divergence=diverged,
        completed=bool(diverged is None and res.t.size == n_steps + 1),
        rate_hz=rate,
        delay_samples=delay_samples,
        timestep_s=timestep,
        torque_limit=None if lim is None else np.broadcast_to(
            np.asarray(lim, dtype=float), (robot.nu,)).tolist(),
        solref=list(ms.SOLREF),
        solimp=list(ms.SOLIMP),
        mjcf="given" if given else "generated from the Pinocchio model",
        wall_time_s=time.perf_counter() - t_wall,
    )
    if diverged is not None:
        metrics["ss_error"] = math.inf
    res.metrics = metrics
    res.extra = {"q0_model": q0, "u0_model": fb.u0, "contacts": names, "mjcf": xml}
    return res
