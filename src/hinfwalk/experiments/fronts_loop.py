"""The figures of one design of a trade-off front on the robot's sampled loop.

For each point (:func:`evaluate_point`):

* ``gain_norm_2`` = ``||K||_2`` (the gain on ``r``);
* ``dc_gain`` = ``sigma_max(C (I - A)^-1 E)`` of the discrete loop ``rho -> z``
  (closed form) and ``ss_error_linear`` = ``||C (I - A)^-1 E rho||`` for the ``offset``
  scenario's ``rho``; cross-checked by stepping the law exactly as the robot runs it
  (:class:`hinfwalk.simulate.feedback.Feedback`) on the ZOH plant until the transient has
  decayed (``ss_error_simulated``, ``ss_check``);
* ``peak_torque`` [N m]: the largest ``|u_j - u0_j|`` of that run (``r(0)`` the offset
  scenario's start as the engines measure it, :func:`initial_error`; ``rho`` the
  offset's from ``t = 0``; no torque limit), cross-checked by iterating the loop's
  matrices over the same horizon;
* ``window_error_linear``: mean ``||r||`` of that run over the offset scenario's final
  window (what the engines report as the steady error; with integral action the DC
  response is zero and this is what is left of the error at the end of the run);
* ``hinf_norm``: exact discrete H-infinity norm ``rho -> z``
  (:func:`hinfwalk.lti.sampled.discrete_hinf_norm`), cross-checked by python-control
  (``control.system_norm``, SLICOT's ``ab13dd``);
* ``worst_case`` (a subset of points): :func:`hinfwalk.analysis.worstcase.worst_case_loop`'s
  bracket on the sampled loop with the uncertainty (10) entering to first order in
  ``T`` (:func:`sampled_uncertain_loop`, the loop ``hinfwalk analyze`` brackets; its upper
  bounds the scaled small gain and the fixed-K LMI in delta form), and the exact-ZOH norm
  of its worst ``F``;
* ``engines`` (a subset of points, added by :func:`hinfwalk.experiments.fronts.fronts`):
  the ``offset`` scenario's steady error and peak torque on the nonlinear robot and in
  MuJoCo.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError, InputError

__all__ = ["dc_response", "evaluate_point", "initial_error", "sampled_loop_of",
           "sampled_uncertain_loop", "settling_steps", "simulate_linear_loop"]


def _zoh(model, rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from hinfwalk.lti.sampled import discretize_zoh

    A_r, B, A_rho = (np.asarray(x, dtype=float) for x in (model.A_r, model.B, model.A_rho))
    m = B.shape[1]
    Ad, G = discretize_zoh(A_r, np.hstack([B, A_rho]), 1.0 / float(rate))
    return Ad, G[:, :m], G[:, m:]


def sampled_loop_of(ctrl, model, rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                        slice]:
    """The discrete loop ``rho -> z`` as the robot runs ``ctrl`` at ``rate`` (one sample late).

    A sampled law: the loop (D4) at the law's own rate
    (:func:`hinfwalk.lti.sampled_law.law_loop`). The observer-based design: the ZOH
    plant, the observer discretized exactly for the held input and the computed torque
    applied one sample later, on ``[r; xi_hat; u_held]``
    (:func:`hinfwalk.lti.sampled_law.observer_sampled_loop` with the law
    :meth:`hinfwalk.simulate.feedback.Feedback.observer_law` that the engines run).

    Returns
    -------
    A, E, Cz : ndarray
        ``x[k+1] = A x[k] + E rho``, ``z = Cz x``.
    u_rows : slice
        The rows of ``x`` that hold the applied torque (minus ``u0``).
    """
    from hinfwalk.lti.sampled_law import law_loop, observer_sampled_loop

    n, m = model.n_active, model.n_input
    if getattr(ctrl, "sampling", None):
        A, E, Cz, _ = law_loop(model.A_r, model.B, model.A_rho, model.C, _law(ctrl))
        return A, E, Cz, slice(n, n + m)
    from hinfwalk.simulate.feedback import Feedback

    fb = Feedback(ctrl, model, rate, delay_samples=1)
    if not fb.observer:
        raise InputError("sampled_loop_of: a sampled law (discrete=True) or the observer-based "
                         "design")
    Phi, Gam, Grho = _zoh(model, rate)
    A, E, Cz, u0 = observer_sampled_loop(Phi, Gam, Grho, np.asarray(model.C, float),
                                         *fb.observer_law(), delay_samples=1)
    return A, E, Cz, slice(u0, u0 + m)


def _law(ctrl):
    """The :class:`~hinfwalk.lti.sampled_law.SampledLaw` of a sampled controller."""
    from hinfwalk.lti.sampled_law import SampledLaw

    if not getattr(ctrl, "sampling", None):
        raise InputError("a sampled law is needed (design it with discrete=True)")
    return SampledLaw.from_sampling(ctrl.K, ctrl.sampling)


def dc_response(A: np.ndarray, E: np.ndarray, Cz: np.ndarray, rho: np.ndarray | None = None
                ) -> np.ndarray:
    """``C (I - A)^-1 E`` (``rho`` given: times ``rho``): the loop's steady response to a
    constant ``rho`` (valid when the loop is Schur stable)."""
    X = np.linalg.solve(np.eye(A.shape[0]) - A, E if rho is None else E @ rho)
    return Cz @ X


def simulate_linear_loop(ctrl, model, rho: np.ndarray, rate: float, *, steps: int,
                         r0: np.ndarray | None = None, window_s: float | None = None,
                         duration_s: float | None = None) -> dict[str, float]:
    """Step the law as the robot runs it on the ZOH linear plant (from ``r(0) = r0``,
    default 0, with a constant ``rho`` from ``t = 0``).

    Each sample calls :meth:`hinfwalk.simulate.feedback.Feedback.sample` with the exact
    ``r[k]`` and advances ``r[k+1] = Ad r[k] + Bd u[k] + Ed rho`` (no torque limit). This is
    an independent route to the loop of :func:`sampled_loop_of`: it does not use its
    matrices.

    Returns
    -------
    dict
        ``ss_error`` (``||C r||`` after ``steps`` samples), ``peak_torque`` (largest
        ``|u - u0|`` over the run), ``window_error`` (mean ``||r||`` over
        ``[duration_s - window_s, duration_s]``, when both are given) and ``steps``.
    """
    from hinfwalk.simulate.feedback import Feedback

    fb = Feedback(ctrl, model, rate, delay_samples=1)
    Ad, Bd, Ed = _zoh(model, rate)
    C = np.asarray(model.C, float)
    u0 = np.asarray(model.u0, float)
    d = Ed @ np.asarray(rho, float)
    r = np.zeros(model.n_active) if r0 is None else np.asarray(r0, float).copy()
    peak = 0.0
    k_lo = k_hi = -1
    if window_s is not None and duration_s is not None:
        k_hi = int(round(duration_s * rate))
        k_lo = k_hi - int(round(window_s * rate))
    acc, cnt = 0.0, 0
    for k in range(int(steps) + 1):
        if k_lo <= k <= k_hi and k_hi >= 0:
            acc += float(np.linalg.norm(r))
            cnt += 1
        if k == steps:
            break
        u = fb.sample(r) - u0
        peak = max(peak, float(np.max(np.abs(u))))
        r = Ad @ r + Bd @ u + d
    out = {"ss_error": float(np.linalg.norm(C @ r)), "peak_torque": peak, "steps": int(steps)}
    if cnt:
        out["window_error"] = acc / cnt
    return out


def _matrix_peak(A: np.ndarray, E: np.ndarray, u_rows: slice, rho: np.ndarray,
                 steps: int, x0: np.ndarray) -> float:
    """Largest held torque over ``steps`` samples of ``x[k+1] = A x[k] + E rho`` from
    ``x0`` (the cross-check of :func:`simulate_linear_loop`'s peak)."""
    x = np.asarray(x0, float).copy()
    e = E @ rho
    peak = 0.0
    for _ in range(int(steps)):
        peak = max(peak, float(np.max(np.abs(x[u_rows]))))
        x = A @ x + e
    return peak


def settling_steps(rad: float, decay: float = 1e-11, cap: int = 400_000) -> int:
    """Samples for a mode of modulus ``rad`` to decay by ``decay`` (at most ``cap``)."""
    if not rad < 1.0:
        return cap
    if rad <= 0.0:
        return 10
    return int(min(cap, max(200, math.ceil(math.log(decay) / math.log(rad)))))


def sampled_uncertain_loop(ctrl, model, rate: float):
    """The sampled loop (D4) of a sampled law with the uncertainty (10), as an LFT
    (:func:`hinfwalk.analysis.lft.sampled_uncertain_loop`, the loop that
    ``hinfwalk analyze`` brackets).

    The blocks enter the ZOH plant to first order in ``T``, with the ``(T/2)`` terms of
    :func:`hinfwalk.lti.sampled_law.law_lft`; the exact ZOH of a realization differs at
    ``O(T^3 ||dA||)``. :func:`evaluate_point` reports the exact-ZOH norm of the worst
    realization found beside the bracket. ``rate`` is the law's own (its ``sampling``).
    """
    from hinfwalk.analysis.lft import sampled_uncertain_loop as lft_of

    if getattr(model, "uncertainty", None) is None:
        raise InputError("the model has no uncertainty blocks (M1..N3)")
    return lft_of(model, _law(ctrl))


def _control_norm(A, E, Cz, T: float) -> float | None:
    """python-control's H-infinity norm of the discrete loop (SLICOT), or None."""
    try:
        import control

        sys = control.ss(A, E, Cz, np.zeros((Cz.shape[0], E.shape[1])), T)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return float(control.system_norm(sys, p="inf"))
    except Exception:  # noqa: BLE001 - the cross-check is optional (slycot may be missing)
        return None


def initial_error(model, scenario) -> np.ndarray:
    """The active state ``r(0)`` the robot engines measure at a scenario's start.

    ``N^T [v; q - q0]`` (the robot's own difference) of the start of
    :func:`hinfwalk.simulate.constrained.scenario_start`: the modelled equilibrium moved
    by the body error and placed on the displaced feet. Zero for a model without ``N`` or
    a scenario the engines cannot start.
    """
    if getattr(model, "N", None) is None or scenario is None:
        return np.zeros(model.n_active)
    from hinfwalk.simulate.constrained import scenario_start

    try:
        robot, q0, q, v = scenario_start(model, scenario)
    except (HinfwalkError, ValueError, np.linalg.LinAlgError):
        return np.zeros(model.n_active)
    N = np.asarray(model.N, float)
    return N.T @ np.concatenate([np.asarray(v, float), robot.difference(q0, q)])


def evaluate_point(ctrl, model, rho: np.ndarray, *, rate: float = 1000.0,
                   r0: np.ndarray | None = None, window_s: float | None = None,
                   duration_s: float | None = None,
                   worst_case: bool = False, seed: int = 0) -> dict[str, Any]:
    """The linear figures of one design on the sampled loop (see the module docstring).

    Returns
    -------
    dict
        ``gain_norm_2``, ``spectral_radius``, ``dc_gain``, ``ss_error_linear``,
        ``ss_error_simulated``, ``ss_check`` (their difference over ``||rho||``),
        ``peak_torque``, ``peak_torque_matrix``, ``window_error_linear``, ``hinf_norm``,
        ``hinf_norm_control`` and with ``worst_case`` the bracket ``worst_case``.
    """
    from hinfwalk.lti.sampled import discrete_hinf_norm, spectral_radius

    rho = np.asarray(rho, float)
    K = np.asarray(ctrl.K, float)
    A, E, Cz, u_rows = sampled_loop_of(ctrl, model, rate)
    rad = spectral_radius(A)
    if ctrl.method == "observer":
        # the estimate of rho: an eigenvalue 1 in the directions A_rho does not excite
        ev = np.abs(np.linalg.eigvals(A))
        rad = float(np.max(ev[np.abs(ev - 1.0) > 1e-9])) if np.any(np.abs(ev - 1.0) > 1e-9) \
            else 1.0
    out: dict[str, Any] = {"gain_norm_2": float(np.linalg.norm(K, 2)),
                           "spectral_radius": float(rad), "stable": bool(rad < 1.0)}
    if not rad < 1.0:
        return out
    G = dc_response(A, E, Cz) if ctrl.method != "observer" else None
    z_inf = None
    if G is not None:
        out["dc_gain"] = float(np.linalg.norm(G, 2))
        z_inf = G @ rho
    else:  # I - A is singular on the unexcited directions: least squares on the excited ones
        X, *_ = np.linalg.lstsq(np.eye(A.shape[0]) - A, E, rcond=None)
        G = Cz @ X
        out["dc_gain"] = float(np.linalg.norm(G, 2))
        z_inf = G @ rho
    out["ss_error_linear"] = float(np.linalg.norm(z_inf))
    steps = settling_steps(rad)
    if duration_s is not None:
        steps = max(steps, int(round(duration_s * rate)) + 1)
    r0 = np.zeros(model.n_active) if r0 is None else np.asarray(r0, float)
    sim = simulate_linear_loop(ctrl, model, rho, rate, steps=steps, r0=r0, window_s=window_s,
                               duration_s=duration_s)
    out["ss_error_simulated"] = sim["ss_error"]
    out["ss_check"] = abs(sim["ss_error"] - out["ss_error_linear"]) / max(
        float(np.linalg.norm(rho)), 1e-300)
    out["simulated_steps"] = sim["steps"]
    out["peak_torque"] = sim["peak_torque"]
    x0 = np.zeros(A.shape[0])
    x0[:model.n_active] = r0
    if getattr(ctrl, "sampling", None):  # the law starts holding K r(0)
        x0[u_rows] = K @ r0
    out["peak_torque_matrix"] = _matrix_peak(A, E, u_rows, rho, min(steps, 20_000), x0)
    out["window_error_linear"] = sim.get("window_error")
    if ctrl.method != "observer":
        D = np.zeros((Cz.shape[0], E.shape[1]))
        out["hinf_norm"] = float(discrete_hinf_norm(A, E, Cz, D))
        out["hinf_norm_control"] = _control_norm(A, E, Cz, 1.0 / rate)
    else:
        out["hinf_norm"] = None
        out["hinf_norm_note"] = ("the observer loop holds the estimate of rho (an eigenvalue "
                                 "1 that rho does not excite): no finite norm over all "
                                 "directions")
    if worst_case and ctrl.method != "observer" and getattr(model, "uncertainty", None):
        from hinfwalk.analysis.worstcase import sampled_realization_norm, worst_case_loop

        t0 = time.process_time()
        try:
            L = sampled_uncertain_loop(ctrl, model, rate)
            wc = worst_case_loop(L, 1.0, samples=16, seed=seed, restarts=3, margin=False,
                                 delta_form=True)
            out["worst_case"] = {
                "lower": float(wc.lower), "upper": float(wc.upper),
                "upper_method": wc.upper_method,
                "lower_exact_zoh": sampled_realization_norm(model, _law(ctrl), wc.lower_F)
                if wc.lower_F else None,
                "cpu_s": time.process_time() - t0,
            }
        except (HinfwalkError, np.linalg.LinAlgError, ValueError) as exc:
            out["worst_case"] = {"error": f"{type(exc).__name__}: {exc}"[:300]}
    return out

