"""The closed loop in MuJoCo: the same robot, real frictional contact, control at 1 kHz.

The MJCF (:func:`mjcf_xml`; the default robot is shipped as
``hinfwalk/data/flat_quadruped.xml``) is the flat quadruped of Table 1 with the
conventions of :mod:`hinfwalk.model.flat_quadruped`:

* planar base: ``slide`` x, ``slide`` z and ``hinge`` y joints on the body (in that
  order, so ``qpos = q = [x, z, pitch, hip_f, knee_f, hip_r, knee_r]`` exactly as in
  Pinocchio, ``qvel = v``); the body's centre is its joint origin;
* the body a uniform rod (10 kg, ``I_yy = m l^2 / 12``), each leg link a uniform rod
  (3 kg, 0.3 m, centre of mass at mid-length, ``I_yy = m l^2 / 12``), hips at
  ``+-l2/2``, hinge axes ``+y``; the inertias in the other axes are the Pinocchio
  model's (they play no part in planar motion); no joint damping, friction or
  armature; a ``motor`` (gear 1, unlimited) on each of the four joints;
* each foot a sphere of radius :data:`FOOT_RADIUS` = 0.2 mm centred on the Pinocchio
  foot point (a point foot: the ground's tangential force acts at the sphere's bottom,
  a lever arm ``r`` below the foot point, and its moment ``r f_x`` is a torque the
  point-foot model does not have; with ``r = 5 mm`` it alone left an error of
  ``||r|| ~ 5e-3`` at rest, with 0.2 mm ``1e-4``); the ground is a plane at
  ``z = -FOOT_RADIUS`` (so a foot at rest on it has its centre at Pinocchio's
  ``z = 0``). When a scenario puts a foot higher than another (a contact offset with
  ``dz``), the plane is lowered to the lowest foot
  and a box ("step") is placed under each higher foot, its top at ``z_foot - r``.

Contact (documented choices):

* ``condim = 3`` (normal + two tangential directions, no torsional/rolling friction:
  the small sphere rolls freely, like the point foot), elliptic friction cone,
  friction 0.7 (the feasibility check's mu);
* ``solref = (0.004, 1)``: a critically damped contact with a 4 ms time constant
  (>= 2 timesteps, as MuJoCo requires for stability), ``solimp = (0.95, 0.99,
  0.001)``: impedance 0.99 beyond 1 mm of penetration. The static sinking of a foot
  under its ~108 N load is then about 8 micrometres;
* ``margin = 1e-5`` m: a foot that rests exactly on the surface (distance 0 up to
  round-off) is detected as a contact from the first step;
* ``impratio = 10`` and ``noslip_iterations = 20``: the soft-constraint model of
  MuJoCo otherwise lets a foot creep slowly under a tangential force well inside the
  cone; the no-slip post-processing removes that creep, so a foot moves only when
  the cone is exceeded.
* timestep :data:`TIMESTEP` = 0.5 ms with the ``implicitfast`` integrator; the
  controller runs every :data:`CONTROL_PERIOD` = 1 ms (two physics steps per
  sample, torques held: zero-order hold).

Lift and slip are *measured* (the contacts are real): a foot **lifts** when it has
no contact with positive normal force at a control sample; it **slips** when its
contact point has moved more than :data:`SLIP_DISTANCE` = 2 mm horizontally from
where it stood at ``t = 0``. The contact forces are read with ``mj_contactForce``
and reported as the force of the ground on the robot, ``[fx, fz]`` per foot.
"""

from __future__ import annotations

import math
import time
from importlib import resources
from pathlib import Path

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.simulate.nonlinear import (
    DIVERGENCE_LIMIT,
    FOOT_NAMES,
    SimResult,
    _setup,
    contact_check,
    make_feedback,
    run_metrics,
)

__all__ = [
    "FOOT_RADIUS",
    "TIMESTEP",
    "CONTROL_PERIOD",
    "SOLREF",
    "SOLIMP",
    "SLIP_DISTANCE",
    "mjcf_xml",
    "default_mjcf_path",
    "load_mjmodel",
    "simulate_mujoco",
]

FOOT_RADIUS = 0.0002
TIMESTEP = 0.0005
CONTROL_PERIOD = 0.001
SOLREF = (0.004, 1.0)
SOLIMP = (0.95, 0.99, 0.001)
IMPRATIO = 10.0
NOSLIP_ITERATIONS = 20
SLIP_DISTANCE = 0.002
#: Contact margin [m]: a foot resting exactly on the surface (distance 0 up to round-off)
#: is detected; the contact surface is raised by this much (10 micrometres).
MARGIN = 1e-5
_DEFAULT_PARAMS = {"l1": 0.3, "m1": 3.0, "l2": 0.3, "m2": 10.0, "gravity": 9.81}


def _f(x: float) -> str:
    return f"{x:.12g}"


def mjcf_xml(
    params: dict | None = None,
    *,
    foot_radius: float = FOOT_RADIUS,
    friction: float = 0.7,
    timestep: float = TIMESTEP,
    feet: list[tuple[float, float]] | None = None,
) -> str:
    """The MJCF text of the flat quadruped.

    Parameters
    ----------
    params : dict, optional
        ``l1, m1, l2, m2, gravity`` (default Table 1).
    foot_radius, friction, timestep : float
        See the module docstring.
    feet : list of (x, z), optional
        Ground contact points of the feet (world, m). Feet higher than the lowest one
        get a step under them; default: both at ``z = 0`` (flat ground, no steps).

    Returns
    -------
    str
    """
    p = dict(_DEFAULT_PARAMS)
    if params:
        p.update({k: float(v) for k, v in params.items()})
    l1, m1, l2, m2, g = p["l1"], p["m1"], p["l2"], p["m2"], p["gravity"]
    if min(l1, m1, l2, m2) <= 0 or not (foot_radius > 0 and friction > 0 and timestep > 0):
        raise InputError(f"MJCF parameters must be positive: {p}, radius {foot_radius}, "
                         f"friction {friction}, timestep {timestep}")
    r = foot_radius
    Ib = m2 * l2**2 / 12.0
    Il = m1 * l1**2 / 12.0
    zs = [0.0, 0.0] if feet is None else [float(z) for _, z in feet]
    z_low = min(zs)
    contact = (
        f'condim="3" friction="{_f(friction)} 0 0" solref="{_f(SOLREF[0])} {_f(SOLREF[1])}" '
        f'solimp="{_f(SOLIMP[0])} {_f(SOLIMP[1])} {_f(SOLIMP[2])}" '
        f'margin="{_f(MARGIN)}"'
    )
    steps = ""
    if feet is not None:
        for name, (x, z) in zip(FOOT_NAMES, feet, strict=True):
            hgt = float(z) - z_low
            if hgt > 1e-12:
                steps += (
                    f'    <geom name="{name}_step" type="box" '
                    f'pos="{_f(x)} 0 {_f(z_low - r + hgt / 2)}" '
                    f'size="0.06 0.1 {_f(hgt / 2)}" rgba="0.55 0.5 0.45 1" contype="1" '
                    f'conaffinity="1" {contact}/>\n'
                )

    def leg(name: str, sx: float) -> str:
        return f"""      <body name="{name}_thigh" pos="{_f(sx * l2 / 2)} 0 0">
        <joint name="{name}_hip" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 {_f(-l1 / 2)}" mass="{_f(m1)}" diaginertia="{_f(Il)} {_f(Il)} 1e-09"/>
        <geom type="capsule" fromto="0 0 0 0 0 {_f(-l1)}" size="0.015" rgba="0.2 0.4 0.8 1"/>
        <body name="{name}_shank" pos="0 0 {_f(-l1)}">
          <joint name="{name}_knee" type="hinge" axis="0 1 0"/>
          <inertial pos="0 0 {_f(-l1 / 2)}" mass="{_f(m1)}" diaginertia="{_f(Il)} {_f(Il)} 1e-09"/>
          <geom type="capsule" fromto="0 0 0 0 0 {_f(-l1)}" size="0.012" rgba="0.3 0.6 0.9 1"/>
          <geom name="{name}_foot" type="sphere" pos="0 0 {_f(-l1)}" size="{_f(r)}"
                rgba="0.9 0.3 0.2 1" contype="1" conaffinity="1" {contact}/>
          <site name="{name}_foot_site" pos="0 0 {_f(-l1)}" size="0.002"/>
        </body>
      </body>
"""

    return f"""<!-- The flat quadruped of Table 1 (Aldaher & Savin), written by hinfwalk.
     Generated by hinfwalk.simulate.mujoco_sim.mjcf_xml; see that module's docstring
     for every modelling choice. q = [x, z, pitch, hip_f, knee_f, hip_r, knee_r]. -->
<mujoco model="flat-quadruped">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{_f(timestep)}" gravity="0 0 {_f(-g)}" integrator="implicitfast"
          cone="elliptic" impratio="{_f(IMPRATIO)}" noslip_iterations="{NOSLIP_ITERATIONS}"/>
  <default>
    <geom contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light pos="0 -2 3" dir="0 1 -1.5"/>
    <geom name="ground" type="plane" pos="0 0 {_f(z_low - r)}" size="5 1 0.1"
          rgba="0.8 0.8 0.75 1" contype="1" conaffinity="1" {contact}/>
{steps}    <body name="body" pos="0 0 0">
      <joint name="base_x" type="slide" axis="1 0 0"/>
      <joint name="base_z" type="slide" axis="0 0 1"/>
      <joint name="base_pitch" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="{_f(m2)}" diaginertia="1e-09 {_f(Ib)} {_f(Ib)}"/>
      <geom type="capsule" fromto="{_f(-l2 / 2)} 0 0 {_f(l2 / 2)} 0 0" size="0.025"
            rgba="0.3 0.3 0.3 1"/>
{leg("front", 1.0)}{leg("rear", -1.0)}    </body>
  </worldbody>
  <actuator>
    <motor name="front_hip" joint="front_hip" gear="1"/>
    <motor name="front_knee" joint="front_knee" gear="1"/>
    <motor name="rear_hip" joint="rear_hip" gear="1"/>
    <motor name="rear_knee" joint="rear_knee" gear="1"/>
  </actuator>
</mujoco>
"""


def contact_summary(events: list[dict], cone: dict, friction: float, *, measured: str,
                    **extra) -> dict:
    """The contact entries of a MuJoCo run's metrics: feasibility, the first lift / slip
    (/ tilt) event, the cone check of the recorded forces, and how each was measured."""
    first = events[0]["time"] if events else None
    return {
        "contact_feasible": not events,
        "lift_or_slip_time": first,
        "contact": {
            "feasible": not events,
            "first_violation_time": first,
            "events": events,
            "min_normal_force": cone["min_normal_force"],
            "max_friction_ratio": cone["max_friction_ratio"],
            "friction": friction,
            "slip_distance_m": SLIP_DISTANCE,
            **extra,
            "measured": measured,
        },
    }


def control_substeps(rate: float, timestep: float) -> int:
    """MuJoCo steps per control period; the period must be a whole number of them."""
    n_sub = int(round(1.0 / (rate * timestep)))
    if n_sub < 1 or abs(n_sub * rate * timestep - 1.0) > 1e-9:
        raise InputError(
            f"the control period 1/{rate:g} s must be a whole number of MuJoCo timesteps "
            f"({timestep:g} s)"
        )
    return n_sub


def default_mjcf_path() -> Path:
    """Path of the shipped MJCF (``hinfwalk/data/flat_quadruped.xml``)."""
    return Path(str(resources.files("hinfwalk") / "data" / "flat_quadruped.xml"))


def load_mjmodel(xml: str | None = None):
    """A ``mujoco.MjModel`` from MJCF text (default: the shipped file)."""
    try:
        import mujoco
    except ImportError:  # pragma: no cover - a dependency of the package
        raise InputError("the MuJoCo engine needs the 'mujoco' package (pip install mujoco)") \
            from None
    if xml is None:
        return mujoco.MjModel.from_xml_path(str(default_mjcf_path()))
    return mujoco.MjModel.from_xml_string(xml)


def _foot_contacts(mj, m, d, foot_geoms: list[int]) -> tuple[np.ndarray, list[bool]]:
    """``[fx, fz]`` per foot (force of the ground on the foot, world) and contact flags."""
    out = np.zeros(2 * len(foot_geoms))
    touching = [False] * len(foot_geoms)
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        for j, g in enumerate(foot_geoms):
            if c.geom1 == g or c.geom2 == g:
                mj.mj_contactForce(m, d, i, f6)
                frame = c.frame.reshape(3, 3)  # rows: normal, tangent1, tangent2
                fw = frame.T @ f6[:3]  # force on geom2 from geom1, world axes
                if c.geom1 == g:  # the force on the foot is minus that
                    fw = -fw
                out[2 * j] += fw[0]
                out[2 * j + 1] += fw[2]
                if f6[0] > 0:
                    touching[j] = True
    return out, touching


def simulate_mujoco(
    controller,
    model,
    scenario,
    *,
    rate: float = 1000.0,
    timestep: float = TIMESTEP,
    torque_limit: float | np.ndarray | None = None,
    initial_state: tuple[np.ndarray, np.ndarray] | None = None,
    stop_on_divergence: bool = True,
    delay_samples: int = 1,
    xml: str | None = None,
) -> SimResult:
    """Closed loop of a controller on the flat quadruped in MuJoCo.

    Same arguments and :class:`~hinfwalk.simulate.nonlinear.SimResult` as
    :func:`~hinfwalk.simulate.nonlinear.simulate_nonlinear`; the robot starts in the
    scenario's consistent state (the one the nonlinear simulation starts from), on a
    ground whose contact points are the true contacts. ``metrics`` adds
    ``foot_displacement_max`` [m] and the measured ``contact`` events.

    Parameters
    ----------
    rate : float
        Control rate [Hz]; ``1 / rate`` must be a whole number of ``timestep``.
    timestep : float
        MuJoCo's physics step [s].
    xml : str, optional
        MJCF text to use instead of :func:`mjcf_xml` of the scenario.
    """
    import mujoco as mj

    from hinfwalk.simulate.nonlinear import is_flat_quadruped
    from hinfwalk.simulate.scenarios import resolve_run

    if not is_flat_quadruped(model):  # any other robot: the MJCF generated from its URDF
        from hinfwalk.simulate.mujoco_robot import simulate_mujoco_robot

        return simulate_mujoco_robot(
            controller, model, scenario, rate=rate, timestep=timestep,
            torque_limit=torque_limit, initial_state=initial_state,
            stop_on_divergence=stop_on_divergence, delay_samples=delay_samples, xml=xml,
        )
    t_wall = time.perf_counter()
    scenario, rate = resolve_run(scenario, model, rate, delay_samples)
    n_sub = control_substeps(rate, timestep)
    robot, q0, q, v = _setup(model, scenario)
    if initial_state is not None:
        from hinfwalk.simulate.nonlinear import project_state

        q, v, _, _ = project_state(robot, *(np.asarray(a, dtype=float) for a in initial_state))
    targets = [np.asarray(c.target, dtype=float) for c in robot.contacts]
    if xml is None:
        params = scenario.params or {k: model.parameters[k] for k in ("l1", "m1", "l2", "m2")}
        params = {**params, "gravity": model.parameters.get("gravity", 9.81)}
        if scenario.params and "gravity" in scenario.params:
            params["gravity"] = scenario.params["gravity"]
        xml = mjcf_xml(
            params, friction=scenario.friction, timestep=timestep,
            feet=[(float(tg[0]), float(tg[2])) for tg in targets],
        )
    m = load_mjmodel(xml)
    d = mj.MjData(m)
    if m.nq != robot.nq or m.nu != robot.nu:
        raise InputError(f"MJCF has nq={m.nq}, nu={m.nu}; the robot needs {robot.nq}, {robot.nu}")
    d.qpos[:] = q
    d.qvel[:] = v
    mj.mj_forward(m, d)
    fb = make_feedback(controller, model, rate, robot.difference,
                       delay_samples=delay_samples, torque_limit=torque_limit)
    foot_geoms = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"{n}_foot") for n in FOOT_NAMES]
    foot_sites = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, f"{n}_foot_site") for n in FOOT_NAMES]
    r_foot = float(m.geom_size[foot_geoms[0], 0])
    start = [d.site_xpos[s].copy() for s in foot_sites]

    n_steps = int(round(scenario.duration * rate))
    T = n_steps + 1
    rec_t = np.zeros(T)
    rec_q, rec_v = np.zeros((T, m.nq)), np.zeros((T, m.nv))
    rec_r, rec_u = np.zeros((T, model.n_active)), np.zeros((T, m.nu))
    rec_f, rec_d = np.zeros((T, 2 * len(foot_geoms))), np.zeros(T)
    rec_foot = np.zeros((T, len(foot_sites)))
    lift_first: list[float | None] = [None] * len(foot_geoms)
    slip_first: list[float | None] = [None] * len(foot_geoms)
    diverged = None
    k_end = n_steps
    h = 1.0 / rate
    for k in range(n_steps + 1):
        tk = k * h
        qk, vk = d.qpos.copy(), d.qvel.copy()
        u, r = fb(qk, vk)  # the torque held over [t_k, t_k+1): delay, law, clipping
        # contact forces of this sample: the current state under this sample's torques
        d.ctrl[:] = u
        fext = scenario.external_force(tk, m.nv)
        d.qfrc_applied[:] = 0.0 if fext is None else fext
        mj.mj_forward(m, d)
        forces, touching = _foot_contacts(mj, m, d, foot_geoms)
        rec_t[k], rec_q[k], rec_v[k], rec_r[k], rec_u[k] = tk, qk, vk, r, u
        rec_f[k] = forces
        rec_d[k] = scenario.disturbance_value(tk)
        for j, s in enumerate(foot_sites):
            # contact point = sphere centre - r (rolling moves the centre by r * angle)
            disp = abs(float(d.site_xpos[s][0] - start[j][0]))
            rec_foot[k, j] = disp
            if not touching[j] and lift_first[j] is None:
                lift_first[j] = tk
            if disp > SLIP_DISTANCE and slip_first[j] is None:
                slip_first[j] = tk
        dq_norm = float(np.max(np.abs(qk - q0)))
        if not np.all(np.isfinite(qk)) or dq_norm > DIVERGENCE_LIMIT:
            reason = f"max |q - q0| = {dq_norm:.3g} > {DIVERGENCE_LIMIT}"
            diverged = {"time": tk, "reason": reason}
            k_end = k
            if stop_on_divergence:
                break
        if k == n_steps:
            break
        for j in range(n_sub):
            ts = tk + j * timestep
            fext = scenario.external_force(ts, m.nv)
            d.qfrc_applied[:] = 0.0 if fext is None else fext
            mj.mj_step(m, d)
    sl = slice(0, k_end + 1)
    res = SimResult(
        engine="mujoco", scenario=scenario.summary(), method=fb.method, t=rec_t[sl],
        q=rec_q[sl], v=rec_v[sl], r=rec_r[sl], u=rec_u[sl], forces=rec_f[sl], d=rec_d[sl],
    )
    metrics = run_metrics(res.t, res.r, res.u, fb.u0, scenario.ss_window)
    events = []
    for j, name in enumerate(FOOT_NAMES):
        if lift_first[j] is not None:
            events.append({"foot": name, "kind": "lift", "time": lift_first[j]})
        if slip_first[j] is not None:
            events.append({"foot": name, "kind": "slip", "time": slip_first[j]})
    events.sort(key=lambda e: e["time"])
    cone = contact_check(res.t, res.forces, scenario.friction, normal_tol=-math.inf)
    metrics.update(
        **contact_summary(events, cone, scenario.friction,
                          measured="lift: no contact with positive normal force; slip: foot "
                                   "moved > 2 mm"),
        foot_displacement_max=float(np.max(rec_foot[sl])) if k_end >= 0 else math.nan,
        diverged=diverged is not None,
        divergence=diverged,
        completed=bool(diverged is None and res.t.size == n_steps + 1),
        rate_hz=rate,
        delay_samples=delay_samples,
        sampled_law=bool(fb.sampling),
        torque_limit=None if fb.torque_limit is None else fb.torque_limit.tolist(),
        timestep_s=timestep,
        foot_radius_m=r_foot,
        solref=list(SOLREF),
        solimp=list(SOLIMP),
        wall_time_s=time.perf_counter() - t_wall,
    )
    if diverged is not None:
        metrics["ss_error"] = math.inf
    res.metrics = metrics
    res.extra = {"q0_model": q0, "u0_model": fb.u0}
    return res
