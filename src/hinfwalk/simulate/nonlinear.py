"""The closed loop on the nonlinear multibody robot (Pinocchio, KKT dynamics).

The *true* robot is a :class:`~hinfwalk.model.contact_robot.ContactRobot` whose contact
targets are the modelled ones plus the scenario's offset (and whose masses and
lengths may differ from the model's). Its constrained dynamics
(:class:`~hinfwalk.simulate.constrained.KKTDynamics`, the KKT system of Section 3) are
integrated with a fixed-step classical Runge-Kutta scheme at the control rate
(default 1 kHz, optionally several substeps per control period); the controller is a
zero-order hold: it samples the state at ``t_k``, computes ``u_k`` and holds it for one
period, applied one sample later by default (``delay_samples=1``: the computation
delay assumed by the design's sampled-data certificate) or at once
(``delay_samples=0``).

**What the controller sees** (:mod:`hinfwalk.simulate.feedback`). Like a controller on
the robot, it measures ``q`` and ``v`` (encoders and a base estimator) and knows only
its model: ``x0 = [0; q0]``, ``u0``, ``N``. It computes
``r = N^T [v; difference(q0, q)]`` and applies ``u = u0 + K r``; the observer-based
design runs its observer (discretized exactly for the held input) on the measurement
``y = r`` and applies ``u = u0 + K r_hat + K_rho rho_hat``. It never sees the true contact points.

**Constraint drift** (:mod:`hinfwalk.simulate.constrained`). Two mechanisms keep the
state on the true constraint manifold ``h(q) = 0, J(q) v = 0``:

* Baumgarte stabilization inside the dynamics, ``J qdd + Jdot v = -kd J v - kp h``
  with ``kp = 2500 s^-2``, ``kd = 100 s^-1`` (a critically damped 50 rad/s
  correction; ``h`` and ``Jv`` are zero on the manifold, so it changes nothing there);
* a projection after every integration step: Gauss-Newton on the positions,
  ``q <- q - J^+ h(q)`` until ``||h||_inf < 1e-13`` (at most 6 iterations), then the
  Euclidean projection of the velocity onto ``J v = 0``, ``v <- v - J^+ J v``.

The largest residuals before and after the projection are measured at every step
and reported (``max_drift_position`` [m], ``max_drift_velocity`` [m/s] after the
projection: what the simulation carries; ``max_step_drift_*`` before it: what one
Runge-Kutta step makes).

**Contacts.** The constraints are bilateral (the KKT system can pull the foot
down); whether a real foot would stay is checked on the multipliers at every
sample: the contact force on the robot ``(f_x, f_z)`` must have ``f_z > 0`` (else the
foot would *lift*) and ``|f_x| <= mu f_z`` (else it would *slip*). A violation is
reported with the foot, the kind and the first time; the simulation goes on (it is
the bilateral model's answer), and the flag is never cleared.

The records, the contact checks and the metrics are :mod:`hinfwalk.simulate.results`'
(shared with the MuJoCo engine), the integration step :func:`~hinfwalk.simulate.rk4.rk4_step`.
This module also keeps the names its users import from it (the robot rebuild, the
feedback, the results).
"""

from __future__ import annotations

import time

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.model.rebuild import (
    BASE_MASS_FACTOR,
    default_torque_limit,
    is_flat_quadruped,
    robot_from_model,
    robot_soles,
    true_robot,
)
from hinfwalk.simulate.constrained import (
    KKTDynamics,
    consistent_state,
    project_state,
    scenario_start,
)
from hinfwalk.simulate.feedback import Feedback, make_feedback, sampled_spectral_radius
from hinfwalk.simulate.results import (
    DIVERGENCE_LIMIT,
    FOOT_NAMES,
    Records,
    SimResult,
    contact_check,
    contact_check_wrench,
    contact_wrenches,
    divergence,
    loop_metrics,
    run_metrics,
)
from hinfwalk.simulate.rk4 import rk4_step
from hinfwalk.simulate.scenarios import resolve_run

__all__ = [
    "BAUMGARTE",
    "simulate_nonlinear",
    # the names this module's users import from it (defined where the list says)
    "BASE_MASS_FACTOR",
    "DIVERGENCE_LIMIT",
    "FOOT_NAMES",
    "Feedback",
    "SimResult",
    "consistent_state",
    "contact_check",
    "contact_check_wrench",
    "contact_wrenches",
    "default_torque_limit",
    "is_flat_quadruped",
    "make_feedback",
    "project_state",
    "robot_from_model",
    "robot_soles",
    "run_metrics",
    "sampled_spectral_radius",
    "true_robot",
]

#: Baumgarte gains (kp [1/s^2], kd [1/s]) of the nonlinear simulation.
BAUMGARTE = (2500.0, 100.0)


def simulate_nonlinear(
    controller,
    model,
    scenario,
    *,
    rate: float = 1000.0,
    substeps: int = 1,
    baumgarte: tuple[float, float] | None = BAUMGARTE,
    project: bool = True,
    torque_limit: float | np.ndarray | None = None,
    initial_state: tuple[np.ndarray, np.ndarray] | None = None,
    stop_on_divergence: bool = True,
    delay_samples: int = 1,
) -> SimResult:
    """Closed loop of a controller on the nonlinear flat quadruped.

    Parameters
    ----------
    controller : Controller or ndarray
        The design (or a bare ``K``; ``K = 0`` applies ``u0``).
    model : ConstrainedLinearModel
        The controller's model (the flat quadruped's).
    scenario : Scenario or str
        See :mod:`hinfwalk.simulate.scenarios`.
    rate : float
        Control rate [Hz]; the integration step is ``1 / (rate * substeps)``.
    substeps : int
        Runge-Kutta steps per control period.
    baumgarte : (kp, kd) or None
        Baumgarte gains (see the module docstring).
    project : bool
        Project onto the constraint manifold after every step.
    torque_limit : float or array, optional
        Clip the torques to ``+-torque_limit`` (motor saturation); default: a URDF
        robot's effort limits (:func:`default_torque_limit`), none for the flat
        quadruped (the peak is reported instead); ``numpy.inf``: none.
    initial_state : (q, v), optional
        Start here instead of the scenario's state (it is projected onto the true
        constraints).
    stop_on_divergence : bool
        Stop when the robot falls (``max |dq| > 1``) or the dynamics become singular.
    delay_samples : {0, 1}
        Computation delay: with 1 (default, the assumption of the design's sampled-data
        certificate) the torque computed from the sample at ``t_k`` is applied over
        ``[t_{k+1}, t_{k+2})``; with 0 over ``[t_k, t_{k+1})``.

    Returns
    -------
    SimResult
        ``metrics`` holds ``ss_error``, ``peak_torque``, ``contact_feasible``,
        ``lift_or_slip_time``, ``contact`` (events), ``max_drift_position``,
        ``max_drift_velocity``, ``max_step_drift_position``, ``diverged``, ``wall_time_s``.
    """
    t_wall = time.perf_counter()
    scenario, rate = resolve_run(scenario, model, rate, delay_samples)
    substeps = int(substeps)
    if substeps < 1:
        raise InputError("substeps must be >= 1")
    robot, q0, q, v = scenario_start(model, scenario, initial_state)
    flat = is_flat_quadruped(model)
    lim = default_torque_limit(robot, model) if torque_limit is None else torque_limit
    fb = make_feedback(controller, model, rate, robot.difference,
                       delay_samples=delay_samples, torque_limit=lim)
    if fb.u0.shape != (robot.nu,):
        raise InputError(f"model u0 has {fb.u0.size} entries, the robot {robot.nu} motors")

    n_steps = int(round(scenario.duration * rate))
    h = 1.0 / (rate * substeps)
    nv = robot.nv
    # flat quadruped: rows (x, z) per foot; else the 6-D wrench per contact
    rec = Records(n_steps, robot.nq, nv, model.n_active, robot.nu,
                  robot.n_constraints if flat else 6 * len(robot.contacts))
    bg = baumgarte

    kkt = KKTDynamics(robot)

    def f(qq, vv, uu, tt):
        return kkt.dynamics(qq, vv, uu, bg, scenario.external_force(tt, nv))

    max_h = max_jv = 0.0
    max_step_h = max_step_jv = 0.0
    diverged = None
    k_end = n_steps
    for k in range(n_steps + 1):
        tk = k / rate
        u, r = fb(q, v)  # the torque held over [t_k, t_k+1): delay, law, clipping
        try:
            a1, lam = f(q, v, u, tk)
        except np.linalg.LinAlgError:
            diverged = {"time": tk, "reason": "singular contact dynamics"}
            k_end = k - 1
            break
        rec.put(k, tk, q, v, r, u, lam if flat else contact_wrenches(robot, lam),
                scenario.disturbance_value(tk))
        fall = divergence(robot, q0, q, tk)
        if fall is not None:  # the latest fall is reported (the run may go on)
            diverged, k_end = fall, k
            if stop_on_divergence:
                break
        if k == n_steps:
            break
        try:
            for j in range(substeps):
                ts = tk + j * h
                if j > 0:
                    a1, _ = f(q, v, u, ts)
                q, v = rk4_step(robot, f, q, v, u, ts, h, a1)
                hq, Jq = kkt.constraints(q)
                hres, jv = float(np.abs(hq).max()), float(np.abs(Jq @ v).max())
                max_step_h, max_step_jv = max(max_step_h, hres), max(max_step_jv, jv)
                if project:
                    q, v, hres, jv = project_state(robot, q, v, kkt=kkt, hJ=(hq, Jq))
                max_h, max_jv = max(max_h, hres), max(max_jv, jv)
        except np.linalg.LinAlgError:
            diverged = {"time": tk, "reason": "singular contact dynamics"}
            k_end = k
            break
    res = rec.result("nonlinear", scenario.summary(), fb.method, k_end)
    if flat:
        cc = contact_check(res.t, res.forces, scenario.friction)
    else:
        cc = contact_check_wrench(res.t, res.forces, scenario.friction,
                                  [c.frame for c in robot.contacts], robot_soles(robot))
    metrics = loop_metrics(
        res, fb.u0, scenario, cc,
        measures={
            "max_drift_position": max_h,
            "max_drift_velocity": max_jv,
            "max_drift": max(max_h, max_jv),
            "max_step_drift_position": max_step_h,
            "max_step_drift_velocity": max_step_jv,
        },
        diverged=diverged, n_steps=n_steps, rate=rate, delay_samples=delay_samples,
        sampled_law=bool(fb.sampling),
        torque_limit=None if fb.torque_limit is None else fb.torque_limit.tolist(),
        settings={
            "substeps": substeps,
            "integrator": "RK4 fixed step, ZOH control",
            "baumgarte": None if baumgarte is None else list(baumgarte),
            "projection": project,
        },
        t_wall=t_wall,
    )
    res.metrics = metrics
    res.extra = {"q0_model": q0, "u0_model": fb.u0, "targets": [c.target.tolist() for c in
                                                                 robot.contacts],
                 "contacts": [c.frame for c in robot.contacts]}
    return res
