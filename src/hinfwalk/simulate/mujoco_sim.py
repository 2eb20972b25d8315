"""The closed loop in MuJoCo: the same robot, real frictional contact, control at 1 kHz.

:func:`simulate_mujoco` is the one MuJoCo engine: it runs any robot of a model on an
MJCF, either the flat quadruped's own (:func:`mjcf_xml`, below) or the one generated
from the robot's Pinocchio model (:func:`hinfwalk.simulate.mjcf.robot_mjcf`, every
URDF robot; the flat quadruped too, as a check of the generator), with one run loop,
one contact reading and the metrics of :func:`hinfwalk.simulate.results.loop_metrics`
(the nonlinear engine's). The robot starts in the scenario's consistent state (the
nonlinear engine's, :func:`~hinfwalk.simulate.constrained.scenario_start`), on a ground
whose contact points are the true contacts; states and the scenario's generalized
forces go through :class:`~hinfwalk.simulate.mjcf.MJCFMap` (a free flyer's base
velocity and force rotated to the world frame).

The flat quadruped's own MJCF (:func:`mjcf_xml`; shipped as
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
  point-foot model does not have: hence the small radius, whose effect
  ``docs/simulation.md`` gives); the ground is a plane at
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

Lift, slip and tilt are *measured* (the contacts are real), per contact at every
control sample:

* **lift**: no MuJoCo contact of its geometry with a positive normal force;
* **slip**: its contact frame (the site at the foot point) moved more than
  :data:`SLIP_DISTANCE` = 2 mm horizontally from where it stood at ``t = 0``;
* **tilt** (flat feet): the sole turned by more than :data:`TILT_ANGLE` from its start.

The contact forces are read with ``mj_contactForce`` and recorded as the force of the
ground on the robot: ``[fx, fz]`` per foot on the flat quadruped's own MJCF (the
nonlinear engine's layout for it), else the wrench ``[fx, fy, fz, mx, my, mz]`` per
contact (world axes, moments about the contact frame's origin), summed over the MuJoCo
contacts of its geometry.
"""

from __future__ import annotations

import math
import time
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from hinfwalk.errors import InputError
from hinfwalk.model.rebuild import default_torque_limit, is_flat_quadruped, robot_soles
from hinfwalk.simulate.constrained import scenario_start
from hinfwalk.simulate.feedback import make_feedback
from hinfwalk.simulate.mjcf import (
    FOOT_RADIUS,
    IMPRATIO,
    MARGIN,
    NOSLIP_ITERATIONS,
    SOLIMP,
    SOLREF,
    TIMESTEP,
    mjcf_map,
    mjcf_name,
    robot_mjcf,
)
from hinfwalk.simulate.results import (
    FOOT_NAMES,
    Records,
    SimResult,
    contact_check,
    contact_check_wrench,
    divergence,
    loop_metrics,
)
from hinfwalk.simulate.scenarios import resolve_run

__all__ = [
    "FOOT_RADIUS",
    "TIMESTEP",
    "CONTROL_PERIOD",
    "SOLREF",
    "SOLIMP",
    "SLIP_DISTANCE",
    "TILT_ANGLE",
    "MJCF_KINDS",
    "mjcf_xml",
    "default_mjcf_path",
    "load_mjmodel",
    "control_substeps",
    "simulate_mujoco",
    "simulate_mujoco_robot",
]

CONTROL_PERIOD = 0.001
SLIP_DISTANCE = 0.002
#: A flat foot whose sole turned by more than this from its start has tilted [rad].
TILT_ANGLE = 0.02
#: The MJCF a run uses: the flat quadruped's own, or the one generated from the robot.
MJCF_KINDS = ("flat-quadruped", "generated")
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


def _flat_quadruped_xml(model, scenario, robot, timestep: float) -> str:
    """:func:`mjcf_xml` of a scenario: its true parameters, steps under the true feet."""
    params = scenario.params or {k: model.parameters[k] for k in ("l1", "m1", "l2", "m2")}
    params = {**params, "gravity": model.parameters.get("gravity", 9.81)}
    if scenario.params and "gravity" in scenario.params:
        params["gravity"] = scenario.params["gravity"]
    targets = [np.asarray(c.target, dtype=float) for c in robot.contacts]
    return mjcf_xml(params, friction=scenario.friction, timestep=timestep,
                    feet=[(float(tg[0]), float(tg[2])) for tg in targets])


def _cross(a: list[float], b: list[float]) -> list[float]:
    """``a x b`` of two 3-vectors, with the operations of ``numpy.cross`` (so equal to it
    bit for bit) and without its per-call cost."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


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
        frame = c.frame.reshape(3, 3)  # rows: normal, tangent1, tangent2
        fw = frame.T @ f6[:3]  # force on geom2 from geom1, world axes
        if c.geom1 == geoms[k]:  # the force on the robot is minus that
            fw = -fw
        W[k, :3] += fw
        W[k, 3:] += _cross((np.asarray(c.pos) - origins[k]).tolist(), fw.tolist())
        if f6[0] > 0:
            touching[k] = True
    return W, touching


def simulate_mujoco(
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
    mjcf: str | None = None,
    visuals: bool = True,
) -> SimResult:
    """Closed loop of a controller on the model's robot in MuJoCo.

    Same arguments and :class:`~hinfwalk.simulate.results.SimResult` as
    :func:`~hinfwalk.simulate.nonlinear.simulate_nonlinear`; ``metrics`` adds
    ``foot_displacement_max`` [m] and the measured ``contact`` events.

    Parameters
    ----------
    rate : float
        Control rate [Hz]; ``1 / rate`` must be a whole number of ``timestep``.
    timestep : float, optional
        MuJoCo's physics step [s] (default :data:`TIMESTEP`).
    xml : str, optional
        MJCF text to run instead of the one ``mjcf`` names (with its naming: the
        flat quadruped's contact geometry ``<foot>_foot``, a generated one's
        ``<frame>_contact``, and a site ``<frame>_site`` per contact).
    mjcf : {"flat-quadruped", "generated"}, optional
        The flat quadruped's own MJCF (:func:`mjcf_xml`, forces recorded ``[fx, fz]``
        per foot) or the one generated from the Pinocchio model
        (:func:`~hinfwalk.simulate.mjcf.robot_mjcf`, a 6-D wrench per contact,
        ``res.extra['mjcf']`` its text). Default: the flat quadruped's own for the
        built-in flat quadruped, else generated.
    visuals : bool
        A generated MJCF with the visual meshes (``False``: faster to compile, the same
        dynamics).

    Raises
    ------
    InputError
        Bad arguments, a model without a robot behind it, or an MJCF that does not fit
        the robot.
    """
    import mujoco as mj

    t_wall = time.perf_counter()
    if mjcf is not None and mjcf not in MJCF_KINDS:
        raise InputError(f"mjcf must be one of {', '.join(MJCF_KINDS)}; got {mjcf!r}")
    # own: the flat quadruped on its own MJCF (its records are the nonlinear engine's)
    own = is_flat_quadruped(model) if mjcf is None else mjcf == "flat-quadruped"
    if own and not is_flat_quadruped(model):
        raise InputError("the flat quadruped's own MJCF runs the built-in flat quadruped only")
    timestep = TIMESTEP if timestep is None else float(timestep)
    scenario, rate = resolve_run(scenario, model, rate, delay_samples)
    n_sub = control_substeps(rate, timestep)
    robot, q0, q, v = scenario_start(model, scenario, initial_state)
    lim = default_torque_limit(robot, model) if torque_limit is None else torque_limit
    given = xml is not None
    if xml is None:
        xml = (_flat_quadruped_xml(model, scenario, robot, timestep) if own else
               robot_mjcf(robot, friction=scenario.friction, timestep=timestep,
                          torque_limit=lim if torque_limit is not None else None,
                          visuals=visuals))
    m = load_mjmodel(xml)
    d = mj.MjData(m)
    mp = mjcf_map(robot, m)
    if m.nu != robot.nu:
        raise InputError(f"the MJCF has {m.nu} motors, the robot {robot.nu}")
    d.qpos[:], d.qvel[:] = mp.to_mujoco(q, v, m.nq, m.nv)
    mj.mj_forward(m, d)
    fb = make_feedback(controller, model, rate, robot.difference, delay_samples=delay_samples,
                       torque_limit=lim)
    frames = [c.frame for c in robot.contacts]
    names = list(FOOT_NAMES) if own else frames  # how the contact events name a contact
    suffix = "" if own else "_contact"
    geoms = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_GEOM, f"{mjcf_name(n)}{suffix}") for n in frames]
    sites = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_SITE, f"{mjcf_name(n)}_site") for n in frames]
    if min(geoms + sites) < 0:
        raise InputError(f"the MJCF lacks a contact geometry '<frame>{suffix}' / site "
                         "'<frame>_site' for every contact")
    flat_kind = [c.kind == "flat" for c in robot.contacts]
    start = [d.site_xpos[s].copy() for s in sites]
    start_R = [d.site_xmat[s].reshape(3, 3).copy() for s in sites]

    n_steps = int(round(scenario.duration * rate))
    nc = len(frames)
    rec = Records(n_steps, robot.nq, robot.nv, model.n_active, robot.nu, (2 if own else 6) * nc)
    rec_disp = np.zeros((n_steps + 1, nc))
    first: dict[tuple[int, str], float] = {}
    diverged = None
    k_end = n_steps
    h = 1.0 / rate

    nv = robot.nv

    def applied(tt, qq):
        """MuJoCo's applied force at ``tt`` (``qq``: the configuration, or a callable that
        gives it, evaluated only when a force acts)."""
        fext = scenario.external_force(tt, nv)
        if fext is None:
            return 0.0
        return mp.force_to_mujoco(fext, qq() if callable(qq) else qq, m.nv)

    for k in range(n_steps + 1):
        tk = k * h
        qk, vk = mp.to_pinocchio(d.qpos, d.qvel)
        u, r = fb(qk, vk)  # the torque held over [t_k, t_k+1): delay, law, clipping
        # contact forces of this sample: the current state under this sample's torques
        d.ctrl[:] = u
        d.qfrc_applied[:] = applied(tk, qk)
        mj.mj_forward(m, d)
        origins = [d.site_xpos[s].copy() for s in sites]
        W, touching = _contact_wrenches(mj, m, d, geoms, origins)
        rec.put(k, tk, qk, vk, r, u, W[:, [0, 2]].ravel() if own else W.ravel(),
                scenario.disturbance_value(tk))
        for j, s in enumerate(sites):
            disp = float(np.hypot(*(origins[j][:2] - start[j][:2])))
            rec_disp[k, j] = disp
            if not touching[j]:
                first.setdefault((j, "lift"), tk)
            if disp > SLIP_DISTANCE:
                first.setdefault((j, "slip"), tk)
            if flat_kind[j]:
                Rj = d.site_xmat[s].reshape(3, 3)
                if np.linalg.norm(pin.log3(start_R[j].T @ Rj)) > TILT_ANGLE:
                    first.setdefault((j, "tilt"), tk)
        fall = divergence(robot, q0, qk, tk)
        if fall is not None:  # the latest fall is reported (the run may go on)
            diverged, k_end = fall, k
            if stop_on_divergence:
                break
        if k == n_steps:
            break
        for j in range(n_sub):
            if j:
                d.qfrc_applied[:] = applied(tk + j * timestep,
                                            lambda: mp.to_pinocchio(d.qpos, d.qvel)[0])
            mj.mj_step(m, d)
    res = rec.result("mujoco", scenario.summary(), fb.method, k_end)
    events = sorted(
        ({"foot": names[j], "kind": kind, "time": tt} for (j, kind), tt in first.items()),
        key=lambda e: e["time"],
    )
    if own:
        cone = contact_check(res.t, res.forces, scenario.friction, normal_tol=-math.inf)
        extra, measured = {}, "lift: no contact with positive normal force; slip: foot moved > 2 mm"
    else:
        cone = contact_check_wrench(res.t, res.forces, scenario.friction, frames,
                                    robot_soles(robot), normal_tol=-math.inf)
        extra = {"tilt_angle_rad": TILT_ANGLE}
        measured = ("lift: no contact with positive normal force; slip: contact frame moved "
                    "> 2 mm; tilt: a sole turned > 0.02 rad")
    contact = {
        "feasible": not events,
        "first_violation_time": events[0]["time"] if events else None,
        "events": events,
        "min_normal_force": cone["min_normal_force"],
        "max_friction_ratio": cone["max_friction_ratio"],
        "friction": scenario.friction,
        "slip_distance_m": SLIP_DISTANCE,
        **extra,
        "measured": measured,
    }
    settings: dict = {"timestep_s": timestep}
    if own:
        settings["foot_radius_m"] = float(m.geom_size[geoms[0], 0])
    settings.update(solref=list(SOLREF), solimp=list(SOLIMP))
    if not own:
        settings["mjcf"] = "given" if given else "generated from the Pinocchio model"
    res.metrics = loop_metrics(
        res, fb.u0, scenario, contact,
        measures={"foot_displacement_max": float(np.max(rec_disp[: k_end + 1]))
                  if k_end >= 0 else math.nan},
        diverged=diverged, n_steps=n_steps, rate=rate, delay_samples=delay_samples,
        sampled_law=bool(fb.sampling) if own else None,
        torque_limit=None if lim is None else np.broadcast_to(
            np.asarray(lim, dtype=float), (robot.nu,)).tolist(),
        settings=settings, t_wall=t_wall,
    )
    res.extra = {"q0_model": q0, "u0_model": fb.u0}
    if not own:
        res.extra.update(contacts=frames, mjcf=xml)
    return res


def simulate_mujoco_robot(controller, model, scenario, **kwargs) -> SimResult:
    """:func:`simulate_mujoco` on the MJCF generated from the model's robot
    (``mjcf="generated"``), the flat quadruped included; the same keywords."""
    return simulate_mujoco(controller, model, scenario, mjcf="generated", **kwargs)
