"""What a robot engine returns: the records of a run, the contact checks and the metrics.

Both robot engines (:mod:`hinfwalk.simulate.nonlinear`, :mod:`hinfwalk.simulate.mujoco_sim`)
record the same quantities at every control sample into :class:`Records`, stop on the
same fall criterion (:func:`divergence`) and build their metrics with the one
:func:`loop_metrics`: the steady error and torque peaks of :func:`run_metrics`, the
contact verdict, the fall, the run's settings and the engine's own measures.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hinfwalk.model.contact_robot import ContactRobot

__all__ = [
    "DIVERGENCE_LIMIT",
    "FOOT_NAMES",
    "SimResult",
    "Records",
    "divergence",
    "contact_check",
    "contact_check_wrench",
    "contact_wrenches",
    "run_metrics",
    "loop_metrics",
]

#: A state this far from the modelled equilibrium (max |dq|, m or rad) counts as a fall.
DIVERGENCE_LIMIT = 1.0
#: The flat quadruped's feet, in the order of its contacts.
FOOT_NAMES = ("front", "rear")


@dataclass
class SimResult:
    """A simulated closed loop on the robot.

    Attributes
    ----------
    engine : str
        ``"nonlinear"`` or ``"mujoco"``.
    scenario : dict
        :meth:`Scenario.summary`.
    method : str
        The controller's method.
    t : ndarray (T,)
        Sample times [s] (the control samples).
    q, v : ndarray (T, 7)
        Configuration ``[x, z, pitch, hip_f, knee_f, hip_r, knee_r]`` (m, rad) and velocity.
    r : ndarray (T, 6)
        The controller's active-state error ``N^T [v; q - q0]``.
    u : ndarray (T, 4)
        Joint torques [N m] (held over each period).
    forces : ndarray (T, 4)
        Contact forces on the robot ``[fx_front, fz_front, fx_rear, fz_rear]`` [N].
    d : ndarray (T,)
        Scaled disturbance ``s d(t)`` (0 without one).
    metrics : dict
        See :func:`run_metrics`.
    extra : dict
        Engine-specific records.
    """

    engine: str
    scenario: dict
    method: str
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    r: np.ndarray
    u: np.ndarray
    forces: np.ndarray
    d: np.ndarray
    metrics: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    COLUMNS = (
        ["t"]
        + [f"q_{c}" for c in ("x", "z", "pitch", "hip_f", "knee_f", "hip_r", "knee_r")]
        + [f"v_{c}" for c in ("x", "z", "pitch", "hip_f", "knee_f", "hip_r", "knee_r")]
        + [f"r_{i}" for i in range(6)]
        + [f"u_{c}" for c in ("hip_f", "knee_f", "hip_r", "knee_r")]
        + ["fx_front", "fz_front", "fx_rear", "fz_rear", "d"]
    )

    def table(self) -> np.ndarray:
        """All records side by side, columns :attr:`COLUMNS` (for a generic robot, the
        q/v/r/u blocks have the robot's sizes)."""
        return np.column_stack([self.t, self.q, self.v, self.r, self.u, self.forces, self.d])

    def columns(self) -> list[str]:
        if self.q.shape[1] == 7 and self.r.shape[1] == 6 and self.u.shape[1] == 4:
            return list(self.COLUMNS)
        return (
            ["t"]
            + [f"q_{i}" for i in range(self.q.shape[1])]
            + [f"v_{i}" for i in range(self.v.shape[1])]
            + [f"r_{i}" for i in range(self.r.shape[1])]
            + [f"u_{i}" for i in range(self.u.shape[1])]
            + [f"f_{i}" for i in range(self.forces.shape[1])]
            + ["d"]
        )


def contact_check(
    t: np.ndarray, forces: np.ndarray, mu: float, *, normal_tol: float = 0.0
) -> dict[str, Any]:
    """Feasibility of contact forces: ``f_z > normal_tol`` and ``|f_x| <= mu f_z`` per foot.

    Parameters
    ----------
    t : (T,)
    forces : (T, 2 n_feet)
        ``[fx, fz]`` per foot, the force of the ground on the robot.
    mu : float
        Friction coefficient.

    Returns
    -------
    dict
        ``feasible`` (bool), ``first_violation_time`` (s or None), ``events`` (per foot
        and kind, the first time), ``min_normal_force`` [N], ``max_friction_ratio``
        (``max |f_x| / f_z``; > mu means slip).
    """
    t = np.asarray(t, dtype=float)
    F = np.asarray(forces, dtype=float)
    events = []
    first = None
    fz_min = math.inf
    ratio_max = 0.0
    for i in range(F.shape[1] // 2):
        fx, fz = F[:, 2 * i], F[:, 2 * i + 1]
        fz_min = min(fz_min, float(np.min(fz))) if fz.size else fz_min
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(fz > 0, np.abs(fx) / np.where(fz > 0, fz, 1.0), math.inf)
        ratio_max = max(ratio_max, float(np.max(ratio))) if ratio.size else ratio_max
        name = FOOT_NAMES[i] if i < len(FOOT_NAMES) else f"foot{i}"
        lift = np.flatnonzero(~(fz > normal_tol))
        slip = np.flatnonzero((fz > normal_tol) & (np.abs(fx) > mu * fz))
        for kind, idx in (("lift", lift), ("slip", slip)):
            if idx.size:
                tt = float(t[idx[0]])
                events.append({"foot": name, "kind": kind, "time": tt, "samples": int(idx.size)})
                first = tt if first is None else min(first, tt)
    events.sort(key=lambda e: e["time"])
    return {
        "feasible": not events,
        "first_violation_time": first,
        "events": events,
        "min_normal_force": fz_min,
        "max_friction_ratio": ratio_max,
        "friction": mu,
    }


def run_metrics(
    t: np.ndarray,
    r: np.ndarray,
    u: np.ndarray,
    u0: np.ndarray,
    ss_window: float,
) -> dict[str, Any]:
    """Steady-state error (mean ``||r||`` over the final window) and torque peaks."""
    t = np.asarray(t, dtype=float)
    rn = np.linalg.norm(r, axis=1)
    if t.size == 0:
        return {"ss_error": math.nan, "peak_torque": math.nan}
    keep = t >= t[-1] - ss_window - 1e-12
    return {
        "ss_error": float(np.mean(rn[keep])),
        "ss_window_s": [float(t[keep][0]), float(t[-1])],
        "r_final": float(rn[-1]),
        "r_peak": float(np.max(rn)),
        "peak_torque": float(np.max(np.abs(u))),
        "peak_torque_per_joint": np.max(np.abs(u), axis=0).tolist(),
        "peak_torque_feedback": float(np.max(np.abs(u - np.asarray(u0)[None, :]))),
    }


class Records:
    """The per-sample records of one run, preallocated for ``n_steps + 1`` samples.

    Parameters
    ----------
    n_steps : int
        Control periods of the run (samples ``0 .. n_steps``).
    nq, nv, nr, nu, nf : int
        Sizes of ``q``, ``v``, the active state ``r``, the torques and the force record.
    """

    def __init__(self, n_steps: int, nq: int, nv: int, nr: int, nu: int, nf: int) -> None:
        T = n_steps + 1
        self.t = np.zeros(T)
        self.q, self.v = np.zeros((T, nq)), np.zeros((T, nv))
        self.r, self.u = np.zeros((T, nr)), np.zeros((T, nu))
        self.forces, self.d = np.zeros((T, nf)), np.zeros(T)

    def put(self, k: int, t: float, q, v, r, u, forces, d: float) -> None:
        """Record sample ``k``."""
        self.t[k], self.q[k], self.v[k], self.r[k], self.u[k] = t, q, v, r, u
        self.forces[k] = forces
        self.d[k] = d

    def result(self, engine: str, scenario: dict, method: str, k_end: int) -> SimResult:
        """The :class:`SimResult` of samples ``0 .. k_end``."""
        sl = slice(0, k_end + 1)
        return SimResult(
            engine=engine, scenario=scenario, method=method, t=self.t[sl], q=self.q[sl],
            v=self.v[sl], r=self.r[sl], u=self.u[sl], forces=self.forces[sl], d=self.d[sl],
        )


def divergence(robot: ContactRobot, q0: np.ndarray, q: np.ndarray, t: float) -> dict | None:
    """The fall record ``{"time", "reason"}`` when ``q`` is non-finite or farther than
    :data:`DIVERGENCE_LIMIT` from ``q0`` (tangent-space difference), else ``None``."""
    dq_norm = float(np.abs(robot.difference(q0, q)).max())
    if not np.isfinite(q).all() or dq_norm > DIVERGENCE_LIMIT:
        return {"time": t, "reason": f"max |q - q0| = {dq_norm:.3g} > {DIVERGENCE_LIMIT}"}
    return None


def contact_wrenches(robot: ContactRobot, lam: np.ndarray) -> np.ndarray:
    """``[fx, fy, fz, mx, my, mz]`` per contact (ground on robot, world axes, at the
    contact frame), stacked: shape ``(6 n_contacts,)``."""
    return np.concatenate(robot.contact_forces(lam)) if robot.contacts else np.zeros(0)


def contact_check_wrench(
    t: np.ndarray,
    wrenches: np.ndarray,
    mu: float,
    names: list[str],
    soles: list[tuple[np.ndarray, np.ndarray, np.ndarray] | None] | None = None,
    *,
    normal_tol: float = 0.0,
) -> dict[str, Any]:
    """Feasibility of 3-D contact wrenches: lift, slip and (flat feet) tilt.

    Parameters
    ----------
    t : (T,)
    wrenches : (T, 6 n_contacts)
        :func:`contact_wrenches` per sample.
    mu : float
        Friction coefficient: a contact *slips* when ``hypot(fx, fy) > mu fz``.
    names : list of str
        Contact names (frames).
    soles : list of (R, center, half) or None
        Per flat foot its sole (orientation ``R`` of the contact frame, centre and half
        sizes in that frame): it *tilts* when the centre of pressure
        ``(-m_y / f_z, m_x / f_z)`` (for a level sole) leaves the sole. ``None``: point.

    Returns
    -------
    dict
        As :func:`contact_check`, events of kind ``lift`` (``f_z <= normal_tol``),
        ``slip`` and ``tilt``.
    """
    t = np.asarray(t, dtype=float)
    W = np.asarray(wrenches, dtype=float)
    nc = len(names)
    W = W.reshape(W.shape[0], nc, 6)
    events: list[dict] = []
    fz_min, ratio_max = math.inf, 0.0
    soles = soles or [None] * nc
    for i, name in enumerate(names):
        f, m = W[:, i, :3], W[:, i, 3:]
        fz = f[:, 2]
        ft = np.hypot(f[:, 0], f[:, 1])
        if fz.size:
            fz_min = min(fz_min, float(np.min(fz)))
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(fz > 0, ft / np.where(fz > 0, fz, 1.0), math.inf)
            ratio_max = max(ratio_max, float(np.max(ratio)))
        up = fz > normal_tol
        kinds = [("lift", np.flatnonzero(~up)), ("slip", np.flatnonzero(up & (ft > mu * fz)))]
        if soles[i] is not None:
            R, c, h = soles[i]
            with np.errstate(divide="ignore", invalid="ignore"):
                cop_w = np.column_stack([-m[:, 1] / np.where(up, fz, 1.0),
                                         m[:, 0] / np.where(up, fz, 1.0), np.zeros(fz.size)])
            cop = cop_w @ np.asarray(R)  # world offsets in the sole's axes (R^T p per row)
            out = (np.abs(cop[:, 0] - c[0]) > h[0]) | (np.abs(cop[:, 1] - c[1]) > h[1])
            kinds.append(("tilt", np.flatnonzero(up & out)))
        for kind, idx in kinds:
            if idx.size:
                events.append({"foot": name, "kind": kind, "time": float(t[idx[0]]),
                               "samples": int(idx.size)})
    events.sort(key=lambda e: e["time"])
    return {
        "feasible": not events,
        "first_violation_time": events[0]["time"] if events else None,
        "events": events,
        "min_normal_force": fz_min,
        "max_friction_ratio": ratio_max,
        "friction": mu,
    }


def loop_metrics(
    res: SimResult,
    u0: np.ndarray,
    scenario,
    contact: dict,
    *,
    measures: dict,
    diverged: dict | None,
    n_steps: int,
    rate: float,
    delay_samples: int,
    torque_limit: list | None,
    settings: dict,
    t_wall: float,
    sampled_law: bool | None = None,
) -> dict[str, Any]:
    """The metrics of a robot engine's run (``SimResult.metrics``).

    Parameters
    ----------
    res : SimResult
        The recorded run.
    u0 : ndarray
        The model's equilibrium torques (the feedback part of the peak is ``u - u0``).
    scenario : Scenario
        Its ``ss_window`` sets the steady-error window.
    contact : dict
        The contact verdict (``feasible``, ``first_violation_time``, ``events``, ...).
    measures : dict
        The engine's own measures (constraint drift, foot displacement), after the verdict.
    diverged : dict or None
        :func:`divergence`'s record of a fall (the steady error is then ``inf``).
    n_steps : int
        Control periods asked for (``completed``: all were run).
    rate, delay_samples, torque_limit, sampled_law
        The run's control settings (``sampled_law=None``: not reported).
    settings : dict
        The engine's settings (integrator, physics step, contact parameters).
    t_wall : float
        ``time.perf_counter()`` at the start of the run.
    """
    metrics = run_metrics(res.t, res.r, res.u, u0, scenario.ss_window)
    metrics.update(
        contact_feasible=contact["feasible"],
        lift_or_slip_time=contact["first_violation_time"],
        contact=contact,
    )
    metrics.update(measures)
    metrics.update(
        diverged=diverged is not None,
        divergence=diverged,
        completed=bool(diverged is None and res.t.size == n_steps + 1),
        rate_hz=rate,
        delay_samples=delay_samples,
    )
    if sampled_law is not None:
        metrics["sampled_law"] = sampled_law
    metrics["torque_limit"] = torque_limit
    metrics.update(settings)
    metrics["wall_time_s"] = time.perf_counter() - t_wall
    if diverged is not None:
        metrics["ss_error"] = math.inf
    return metrics
