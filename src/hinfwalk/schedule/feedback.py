"""A gain schedule running on the robot engines (``hinfwalk simulate --schedule``).

:class:`ScheduledController` is handed to
:func:`~hinfwalk.simulate.nonlinear.simulate_nonlinear` or
:func:`~hinfwalk.simulate.mujoco_sim.simulate_mujoco` in place of a
:class:`~hinfwalk.design.types.Controller`; the engine asks it for its per-sample
feedback (``make_feedback``), a :class:`ScheduledFeedback`. At every control sample
``t_k = k / rate`` the feedback

* reads the **measured pose** from the measured configuration (flat quadruped:
  ``height = q_z``, ``pitch = q_pitch``; an axis that the robot cannot move, the feet,
  stays at its value in the reference) and evaluates the schedule's gain there,
  ``Kx(p_measured)`` (clamped to the grid);
* takes the reference pose ``p_ref(t_k)`` of the scenario and the schedule's
  equilibrium there, ``(x0, u0)(p_ref)``;
* applies ``u = u0(p_ref) + Kx(p_measured) [v - v_ref; q - q0(p_ref)]``.

A schedule of sampled-data laws (``--discrete``) runs the sampled law itself,
``u[k+1] = u0(p_ref) + Kx(p_measured) e[k] + K_u(p_measured) (u[k] - u0(p_ref))`` with its
own sample of delay (it starts holding ``u[0] = u0 + Kx e[0]``) and its own clipping (so
that ``K_u`` sees the clipped command, as :class:`~hinfwalk.simulate.feedback.Feedback`
runs a sampled controller); it runs at the schedule's rate only.

The scenario ``sweep-height`` moves the reference height slowly from the lowest grid
height to the highest and back, ``h_ref(t) = h_lo + (h_hi - h_lo)(1 - cos(2 pi t / T))/2``
over the run's duration ``T``, the other axes at the middle of their ranges (pitch 0
when the grid holds it). The reference velocity ``d q0(p_ref(t)) / dt`` (a central
difference over one sample) is the velocity reference: ``e = [v - v_ref; q - q0(p_ref)]``.
The robot starts at rest at the reference pose of ``t = 0``, its feet where that pose's
model puts them.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.model.linear import ConstrainedLinearModel
from hinfwalk.schedule.law import GainSchedule

__all__ = ["ScheduledController", "ScheduledFeedback", "sweep_reference", "start_pose",
           "flat_quadruped_pose"]


def start_pose(schedule: GainSchedule) -> dict[str, float]:
    """Middle of every axis (pitch 0 if inside its range), height at its lowest value."""
    pose = {}
    for k, v in schedule.axes.items():
        mid = 0.5 * (float(v[0]) + float(v[-1]))
        if k == "pitch" and v[0] <= 0.0 <= v[-1]:
            mid = 0.0
        pose[k] = float(v[0]) if k == "height" else mid
    return pose


def sweep_reference(schedule: GainSchedule, duration: float) -> Callable[[float], dict]:
    """``t -> pose``: the slow height sweep (lowest, highest, lowest) of ``sweep-height``."""
    if "height" not in schedule.axes or schedule.axes["height"].size < 2:
        raise InputError("scenario sweep-height needs a schedule with a height axis of two or "
                         "more values")
    base = start_pose(schedule)
    lo, hi = float(schedule.axes["height"][0]), float(schedule.axes["height"][-1])

    def ref(t: float) -> dict[str, float]:
        s = 0.5 * (1.0 - math.cos(2.0 * math.pi * min(max(t / duration, 0.0), 1.0)))
        return {**base, "height": lo + (hi - lo) * s}

    return ref


def flat_quadruped_pose(q: np.ndarray, reference: dict[str, float]) -> dict[str, float]:
    """The measured pose of the flat quadruped: height and pitch from ``q``, the rest as given."""
    out = dict(reference)
    if "height" in out:
        out["height"] = float(q[1])
    if "pitch" in out:
        out["pitch"] = float(q[2])
    return out


class ScheduledFeedback:
    """One run's feedback (see the module docstring); the interface of
    :class:`~hinfwalk.simulate.feedback.Feedback` the engines use."""

    observer = False

    def __init__(self, owner: ScheduledController, model: ConstrainedLinearModel, rate: float,
                 difference=None, *, torque_limit=None) -> None:
        self.owner = owner
        self.rate = float(rate)
        self.sampling = owner.schedule.sampling
        self.torque_limit = None
        if self.sampling:
            srate = float(self.sampling["rate_hz"])
            if abs(srate - self.rate) > 1e-9 * srate:
                raise InputError(f"the schedule's sampled laws are designed for {srate:g} Hz; "
                                 f"run them at that rate (asked {self.rate:g} Hz)")
            if torque_limit is not None:
                m = np.size(model.u0)
                self.torque_limit = np.broadcast_to(np.asarray(torque_limit, float), (m,)).copy()
        self.N = np.asarray(model.N, dtype=float)
        self.method = owner.method
        law0 = owner.schedule.law(**owner.reference(0.0))
        if law0.x0.shape != np.asarray(model.x0).shape or law0.u0.shape != model.u0.shape:
            raise InputError(f"the schedule's laws do not fit model {model.name!r}")
        self.u0 = law0.u0
        self.K = law0.gain_on(model)
        self._diff = difference or (lambda a, b: b - a)
        self.reset()

    def reset(self) -> None:
        self.k = 0
        self._held: np.ndarray | None = None  # a sampled law's held command
        self.log: dict[str, list] = {"t": [], "reference": [], "measured": []}

    def active_state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``N^T`` (of the run's model) times the error to the current reference."""
        ref = self.owner.schedule.law(**self.owner.reference(self.k / self.rate))
        return self.N.T @ np.concatenate([v - ref.v0, self._diff(ref.q0, q)])

    def _ref_velocity(self, t: float) -> np.ndarray:
        """``d q0(p_ref(t)) / dt`` by a central difference over one sample."""
        h = 1.0 / self.rate
        sched, ref = self.owner.schedule, self.owner.reference
        a, b = ref(max(t - h, 0.0)), ref(t + h)
        if a == b:
            return 0.0
        qa, qb = sched.law(clamp=True, **a).q0, sched.law(clamp=True, **b).q0
        return self._diff(qa, qb) / (t + h - max(t - h, 0.0))

    def __call__(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = self.k / self.rate
        self.k += 1
        p_ref = self.owner.reference(t)
        p_meas = self.owner.measure(q, p_ref)
        ref = self.owner.schedule.law(**p_ref)
        gain = self.owner.schedule.law(clamp=True, **p_meas)
        e = np.concatenate([np.asarray(v, float) - ref.v0 - self._ref_velocity(t),
                            self._diff(ref.q0, q)])
        self.log["t"].append(t)
        self.log["reference"].append([p_ref[k] for k in self.owner.schedule.axes])
        self.log["measured"].append([p_meas[k] for k in self.owner.schedule.axes])
        if not self.sampling:
            return ref.u0 + gain.Kx @ e, self.N.T @ e
        clip = (lambda u: u) if self.torque_limit is None else (
            lambda u: np.clip(u, -self.torque_limit, self.torque_limit))
        if self._held is None:  # start from the law at rest: u[0] = u0 + Kx e[0]
            self._held = clip(ref.u0 + gain.Kx @ e)
        applied = self._held
        self._held = clip(ref.u0 + gain.Kx @ e + gain.K_u @ (applied - ref.u0))
        return applied, self.N.T @ e


class ScheduledController:
    """A gain schedule with a reference pose trajectory, for the robot engines.

    Parameters
    ----------
    schedule : GainSchedule
    reference : callable
        ``t -> pose`` (axis name -> value).
    measure : callable
        ``(q, reference pose) -> measured pose``; default :func:`flat_quadruped_pose`.
    """

    def __init__(self, schedule: GainSchedule, reference: Callable[[float], dict],
                 measure: Callable[[np.ndarray, dict], dict] | None = None) -> None:
        self.schedule = schedule
        self.reference = reference
        self.measure = measure or flat_quadruped_pose
        self.method = f"schedule ({schedule.method})"
        self.extra: dict = {}
        self.options: dict = {}
        self.feedbacks: list[ScheduledFeedback] = []

    @property
    def sampling(self) -> dict | None:
        """The schedule's sampling (its laws run their own delay and clipping), or None."""
        return self.schedule.sampling

    def make_feedback(self, model, rate: float, difference=None, *,
                      torque_limit=None) -> ScheduledFeedback:
        """The engines' hook: a fresh :class:`ScheduledFeedback` for one run
        (``torque_limit`` is applied by the feedback of a sampled schedule only)."""
        fb = ScheduledFeedback(self, model, rate, difference, torque_limit=torque_limit)
        self.feedbacks.append(fb)
        return fb
