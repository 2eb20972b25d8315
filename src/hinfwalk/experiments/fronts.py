"""Trade-off fronts: every design family swept along its own knob on the robot's loop.

One tuning per method cannot say which method is better: a design with a larger gain
leaves less steady-state error whatever its method. This module sweeps each family
along its own knob, on the same loop (the flat quadruped's model sampled at
:attr:`FrontSettings.rate` with zero-order hold, one sample of computation delay, the
same torque limit on the robot engines), and compares families at *matched effort*:

========================  ==============================================================
family                    knob
========================  ==============================================================
``dlqr``                  scale ``q`` of ``Q = q I`` (DLQR on the sampled loop, R = 0.5 I)
``dlqr_integral``         the same, with integral action (D3)
``hinf``                  the LMI's gain bound ``max_gain`` of the minimum-gamma (D6)
                          design (``objective="gamma"``)
``robust``                ``max_gain`` of the robust design (D7) (the paper's objective)
``robust_integral``       the same, with integral action
``observer``              ``alpha`` of the observer-based design; it has no sampled-loop
                          synthesis, so its continuous design runs at the rate (its
                          observer discretized exactly for the held input, as the robot
                          engines run it)
========================  ==============================================================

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
  ``T`` (:func:`sampled_uncertain_loop`), and the exact-ZOH norm of its worst ``F``;
* ``engines`` (a subset of points): the ``offset`` scenario's steady error and peak torque
  on the nonlinear robot and in MuJoCo.

:func:`compare` reads two fronts at matched effort (``||K||_2`` or the peak torque) by
interpolating ``log error`` against ``log effort`` and says which family dominates where;
:func:`like_for_like` makes the comparisons of the report (integral against integral,
no integral against no integral) and :func:`claim_rows` the claim rows.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError, InputError

__all__ = [
    "FAMILIES",
    "FIGURE",
    "Family",
    "FrontSettings",
    "claim_rows",
    "initial_error",
    "compare",
    "evaluate_point",
    "family_design",
    "fronts",
    "fronts_section",
    "like_for_like",
    "markdown",
    "plot_fronts",
    "sampled_loop_of",
    "sampled_uncertain_loop",
    "simulate_linear_loop",
]

#: File name of the fronts' figure.
FIGURE = "fig17_tradeoff_fronts.png"


@dataclasses.dataclass(frozen=True)
class Family:
    """One design family and its knob.

    Attributes
    ----------
    name, label : str
        Key and legend text.
    method : str
        Method of :func:`hinfwalk.design`.
    integral : bool
        Integral action (D3) (or, for the observer, its estimate of ``rho``: both remove
        the constant offset's error).
    knob : str
        Name of the swept setting.
    low, high : float
        Knob range; ``points`` values are spread geometrically over it.
    """

    name: str
    label: str
    method: str
    integral: bool
    knob: str
    low: float
    high: float

    def values(self, points: int) -> list[float]:
        """The knob's ``points`` values, geometrically spaced from :attr:`low` to :attr:`high`."""
        if points < 1:
            raise InputError(f"points must be >= 1, got {points}")
        if points == 1:
            return [float(math.sqrt(self.low * self.high))]
        return [float(v) for v in np.geomspace(self.low, self.high, int(points))]


#: The families of the fronts (a DLQR weight above ~1e7 makes the loop's fastest mode
#: faster than the rate can follow; a gain bound below ~400 leaves the robust LMI (D7)
#: infeasible on the flat quadruped).
FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("dlqr", "DLQR", "clqr", False, "Q scale", 2e2, 2e6),
    Family("dlqr_integral", "DLQR + integral", "clqr", True, "Q scale", 2e2, 2e6),
    Family("hinf", "H-inf (min gamma)", "hinf", False, "max_gain", 150.0, 1000.0),
    Family("robust", "robust H-inf", "robust", False, "max_gain", 400.0, 1000.0),
    Family("robust_integral", "robust H-inf + integral", "robust", True, "max_gain", 400.0,
           1000.0),
    Family("observer", "observer-based (continuous, run sampled)", "observer", True, "alpha",
           0.01, 100.0),
)}


@dataclasses.dataclass(frozen=True)
class FrontSettings:
    """Every choice of a fronts run.

    Attributes
    ----------
    points : int
        Points per family (its knob's values: :meth:`Family.values`).
    families : tuple of str
        Keys of :data:`FAMILIES`.
    rate : float
        Control rate [Hz]; one sample of delay.
    torque_limit : float or None
        Motor saturation [N m] of the engine runs.
    engines : tuple of str
        Robot engines run on :attr:`engine_points` points per family.
    engine_points : int
        Points per family run on the engines (the lowest and highest effort first, then
        spread between); 0: none. The engine fronts are compared at matched effort only
        with :data:`MIN_ENGINE_POINTS` or more.
    worst_case_points : int
        Points per family whose worst case over the uncertainty set is bracketed.
    quick : bool
        The engines' short horizons.
    solver : str or None
        SDP solver of the H-infinity designs (``None``: the library's order).
    seed : int
        Seed of the worst-case search.
    ranges : dict or None
        Family name -> ``(low, high)`` of its knob, replacing the family's own range.
    engine_families : tuple of str or None
        The families with engine points (``None``: every family).
    """

    points: int = 5
    families: tuple[str, ...] = tuple(FAMILIES)
    rate: float = 1000.0
    torque_limit: float | None = 50.0
    engines: tuple[str, ...] = ("nonlinear", "mujoco")
    engine_points: int = 3
    worst_case_points: int = 2
    quick: bool = False
    solver: str | None = None
    seed: int = 0
    ranges: dict[str, tuple[float, float]] | None = None
    engine_families: tuple[str, ...] | None = None

    def family(self, name: str) -> Family:
        """The family ``name`` with its knob range from :attr:`ranges` where given."""
        fam = FAMILIES[name]
        if self.ranges and name in self.ranges:
            lo, hi = self.ranges[name]
            fam = dataclasses.replace(fam, low=float(lo), high=float(hi))
        return fam

    @classmethod
    def make(cls, *, quick: bool = False, **kw: Any) -> FrontSettings:
        """The defaults of a full or a ``quick`` run (2 points per family in the feasible
        part of each range, engines on one point of the H-inf and the DLQR family only --
        fewer than :data:`MIN_ENGINE_POINTS`, so no verdict rests on them in either case:
        they check that the engine path runs --, no worst case), overridden by ``kw``."""
        base: dict[str, Any] = {"quick": quick}
        if quick:
            base.update(points=2, engine_points=1, worst_case_points=0,
                        engine_families=("hinf", "dlqr"),
                        ranges={"hinf": (250.0, 1000.0), "robust": (500.0, 1000.0),
                                "robust_integral": (500.0, 1000.0)})
        base.update(kw)
        return cls(**base)


# ------------------------------------------------------------------------------ designs
def family_design(model, family: Family, value: float, *, rate: float = 1000.0,
                  solver: str | None = None):
    """The design of ``family`` at knob ``value`` through :func:`hinfwalk.design`."""
    from hinfwalk.design import design

    kw: dict[str, Any] = {} if solver is None or family.method == "clqr" else {"solver": solver}
    if family.method == "clqr":
        return design(model, "clqr", discrete=True, rate=rate, integral=family.integral,
                      Q=float(value) * np.eye(model.n_active))
    if family.method == "observer":
        return design(model, "observer", alpha=float(value), rate=rate, **kw)
    extra = {"objective": "gamma"} if family.method == "hinf" else {}
    # gain_fill=None: the LMI's own bound, no outer bisection (the front's abscissa is the
    # measured ||K||_2, not the bound)
    return design(model, family.method, discrete=True, rate=rate, integral=family.integral,
                  max_gain=float(value), gain_fill=None, **extra, **kw)


# ------------------------------------------------------------------------------ the loop
def _zoh(model, rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from hinfwalk.lti.sampled import discretize_zoh

    A_r, B, A_rho = (np.asarray(x, dtype=float) for x in (model.A_r, model.B, model.A_rho))
    m = B.shape[1]
    Ad, G = discretize_zoh(A_r, np.hstack([B, A_rho]), 1.0 / float(rate))
    return Ad, G[:, :m], G[:, m:]


def sampled_loop_of(ctrl, model, rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                        slice]:
    """The discrete loop ``rho -> z`` as the robot runs ``ctrl`` at ``rate`` (one sample late).

    A sampled law: the loop (D4) (:func:`hinfwalk.simulate.linear.law_loop`). The
    observer-based design: the ZOH plant, the observer discretized exactly for the held
    input and the computed torque applied one sample later, on ``[r; xi_hat; u_held]``
    (the loop :class:`hinfwalk.simulate.feedback.Feedback` runs).

    Returns
    -------
    A, E, Cz : ndarray
        ``x[k+1] = A x[k] + E rho``, ``z = Cz x``.
    u_rows : slice
        The rows of ``x`` that hold the applied torque (minus ``u0``).
    """
    n, m = model.n_active, model.n_input
    if getattr(ctrl, "sampling", None):
        from hinfwalk.simulate.linear import law_loop

        _, _, sysd = law_loop(ctrl, model)
        return (np.asarray(sysd.A, float), np.asarray(sysd.B, float), np.asarray(sysd.C, float),
                slice(n, n + m))
    from hinfwalk.simulate.feedback import Feedback

    fb = Feedback(ctrl, model, rate, delay_samples=1)
    if not fb.observer:
        raise InputError("sampled_loop_of: a sampled law (discrete=True) or the observer-based "
                         "design")
    Phi, Gam, Grho = _zoh(model, rate)
    s = model.n_static
    nx = n + s
    Kx = np.hstack([fb.K, fb.K_rho])
    if fb.feedback_mode == "measured":
        Kr, Kxi = fb.K, np.hstack([np.zeros((m, n)), fb.K_rho])
    else:
        Kr, Kxi = np.zeros((m, n)), Kx
    Gy, Gu = fb._Gam[:, :n], fb._Gam[:, n:]
    A = np.block([
        [Phi, np.zeros((n, nx)), Gam],
        [Gy + Gu @ Kr, fb._Phi + Gu @ Kxi, np.zeros((nx, m))],
        [Kr, Kxi, np.zeros((m, m))],
    ])
    E = np.zeros((A.shape[0], s))
    E[:n] = Grho
    Cz = np.zeros((model.C.shape[0], A.shape[0]))
    Cz[:, :n] = np.asarray(model.C, float)
    return A, E, Cz, slice(n + nx, n + nx + m)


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


def _settling_steps(rad: float, decay: float = 1e-11, cap: int = 400_000) -> int:
    """Samples for a mode of modulus ``rad`` to decay by ``decay`` (at most ``cap``)."""
    if not rad < 1.0:
        return cap
    if rad <= 0.0:
        return 10
    return int(min(cap, max(200, math.ceil(math.log(decay) / math.log(rad)))))


def sampled_uncertain_loop(ctrl, model, rate: float):
    """The sampled loop (D4) of a sampled law with the uncertainty (10), as an LFT.

    The blocks enter the ZOH plant to first order in ``T`` (held like the inputs):
    ``r[k+1] = Ad r + Bd u + Ed rho + T Phi_1 (M1 w1 + M2 w2 + M3 w3)`` with
    ``w1 = F1 N1 r``, ``w2 = F2 N2 u`` (``u`` the held torque), ``w3 = F3 N3 rho``
    (:func:`hinfwalk.analysis.worstcase.discrete_uncertain_loop`). The exact ZOH of a
    realization differs at second order; :func:`evaluate_point` reports the exact-ZOH norm
    of the worst realization found beside the bracket.
    """
    from hinfwalk.analysis.worstcase import discrete_uncertain_loop
    from hinfwalk.lti.sampled import phi1

    unc = getattr(model, "uncertainty", None)
    if unc is None:
        raise InputError("the model has no uncertainty blocks (M1..N3)")
    A, E, Cz, u_rows = sampled_loop_of(ctrl, model, rate)
    n, N = model.n_active, A.shape[0]
    T = 1.0 / float(rate)
    Ph = phi1(np.asarray(model.A_r, float), T)
    Bw = np.zeros((N, unc.M1.shape[1] + unc.M2.shape[1] + unc.M3.shape[1]))
    Bw[:n] = T * Ph @ np.hstack([unc.M1, unc.M2, unc.M3])
    k1, k2, k3 = unc.N1.shape[0], unc.N2.shape[0], unc.N3.shape[0]
    Cq = np.zeros((k1 + k2 + k3, N))
    Cq[:k1, :n] = unc.N1
    Cq[k1:k1 + k2, u_rows] = unc.N2
    Dqp = np.zeros((k1 + k2 + k3, E.shape[1]))
    Dqp[k1 + k2:] = unc.N3
    return discrete_uncertain_loop(A, Bw, E, Cq, Cz, (unc.M1.shape[1], unc.M2.shape[1],
                                                      unc.M3.shape[1]), (k1, k2, k3), T,
                                   Dqp=Dqp)


def _exact_norm_at(ctrl, model, rate: float, Fs) -> float:
    """Exact discrete norm of the sampled loop of the realization ``Fs`` (ZOH of the
    perturbed plant)."""
    from hinfwalk.design.sampled.plant import augmented_plant, exact_realization, law_closed_loop
    from hinfwalk.lti.sampled import discrete_hinf_norm, spectral_radius
    from hinfwalk.simulate.linear import law_loop

    plant, Kxi, _ = law_loop(ctrl, model)
    Ai, Bi, Ri = exact_realization(model.A_r, model.B, model.A_rho, model.uncertainty, *Fs)
    cl = law_closed_loop(augmented_plant(Ai, Bi, Ri, model.C, rate, plant.rows), Kxi)
    if not spectral_radius(cl.A) < 1.0:
        return math.inf
    return float(discrete_hinf_norm(cl.A, cl.B, cl.C, cl.D))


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
    steps = _settling_steps(rad)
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
        from hinfwalk.analysis.worstcase import worst_case_loop

        t0 = time.process_time()
        try:
            L = sampled_uncertain_loop(ctrl, model, rate)
            wc = worst_case_loop(L, 1.0, samples=16, seed=seed, restarts=3, margin=False)
            out["worst_case"] = {
                "lower": float(wc.lower), "upper": float(wc.upper),
                "upper_method": wc.upper_method,
                "lower_exact_zoh": _exact_norm_at(ctrl, model, rate, wc.lower_F)
                if wc.lower_F else None,
                "cpu_s": time.process_time() - t0,
            }
        except (HinfwalkError, np.linalg.LinAlgError, ValueError) as exc:
            out["worst_case"] = {"error": f"{type(exc).__name__}: {exc}"[:300]}
    return out


# ------------------------------------------------------------------------------ the fronts
def _pick(n: int, k: int) -> list[int]:
    """``k`` of ``n`` indices: the two ends first, then spread between."""
    if k <= 0 or n == 0:
        return []
    if k >= n:
        return list(range(n))
    if k == 1:
        return [n - 1]
    return sorted({int(round(i)) for i in np.linspace(0, n - 1, k)})


def fronts(model, settings: FrontSettings | None = None, *,
           progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Every family of ``settings.families`` swept along its knob on the sampled loop.

    Parameters
    ----------
    model : ConstrainedLinearModel
        The flat quadruped's model (the engines need it; a model the robot engines cannot
        run gets no engine points, ``engines=()``).
    settings : FrontSettings, optional
        Default :class:`FrontSettings`.
    progress : callable, optional
        Called with one line per point.

    Returns
    -------
    dict
        ``families`` (name -> ``label``, ``integral``, ``knob``, ``points``: one dict per
        knob value with the figures of :func:`evaluate_point`, ``design_cpu_s``,
        ``error`` for a design that failed and ``engines`` for the engine points),
        ``comparisons`` (:func:`like_for_like`), ``settings``, ``rho``, ``cpu_s``.
    """
    from hinfwalk.simulate.scenarios import make_scenario

    st = settings or FrontSettings()
    say = progress or (lambda msg: None)
    unknown = [f for f in st.families if f not in FAMILIES]
    if unknown:
        raise InputError(f"unknown famil(ies) {unknown}; known: {', '.join(FAMILIES)}")
    t_all = time.process_time()
    scen = None
    rho = None
    window_s = duration_s = None
    try:
        scen = make_scenario("offset", model, quick=st.quick)
        rho = np.asarray(scen.rho, float)
        window_s, duration_s = float(scen.ss_window), float(scen.duration)
    except HinfwalkError:
        from hinfwalk.design.api import default_rho

        rho = default_rho(model)
    r0 = initial_error(model, scen)
    fam_out: dict[str, Any] = {}
    for fname in st.families:
        fam = st.family(fname)
        pts: list[dict[str, Any]] = []
        ctrls: list[Any] = []
        for value in fam.values(st.points):
            t0 = time.process_time()
            entry: dict[str, Any] = {"knob": value}
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    ctrl = family_design(model, fam, value, rate=st.rate, solver=st.solver)
            except HinfwalkError as exc:
                entry.update(ok=False, error=f"{type(exc).__name__}: {exc}"[:300],
                             design_cpu_s=time.process_time() - t0)
                pts.append(entry)
                ctrls.append(None)
                say(f"front {fname:16s} {fam.knob} {value:.4g}: {entry['error'][:100]}")
                continue
            entry.update(ok=True, design_cpu_s=time.process_time() - t0,
                         solver=getattr(ctrl.solver, "name", None))
            pts.append(entry)
            ctrls.append(ctrl)
        ok_idx = [i for i, c in enumerate(ctrls) if c is not None]
        # effort order of the designs that stand (the knob is monotone in effort, but the
        # subset choice should not depend on it)
        wc_idx = {ok_idx[i] for i in _pick(len(ok_idx), st.worst_case_points)}
        for i in ok_idx:
            t0 = time.process_time()
            try:
                pts[i].update(evaluate_point(ctrls[i], model, rho, rate=st.rate, r0=r0,
                                             window_s=window_s, duration_s=duration_s,
                                             worst_case=i in wc_idx, seed=st.seed))
            except (HinfwalkError, np.linalg.LinAlgError, ValueError) as exc:
                pts[i].update(ok=False, error=f"{type(exc).__name__}: {exc}"[:300])
            pts[i]["evaluate_cpu_s"] = time.process_time() - t0
            p = pts[i]
            say(f"front {fname:16s} {fam.knob} {p['knob']:.4g}: ||K||_2 "
                f"{p.get('gain_norm_2', math.nan):.4g}, DC {p.get('dc_gain', math.nan):.4g}, "
                f"peak {p.get('peak_torque', math.nan):.4g} N m")
        stand = [i for i in ok_idx if pts[i].get("stable")]
        if (scen is not None and st.engines and st.engine_points > 0
                and (st.engine_families is None or fname in st.engine_families)):
            for i in [stand[j] for j in _pick(len(stand), st.engine_points)]:
                pts[i]["engines"] = _engine_runs(ctrls[i], model, scen, st)
                say(f"front {fname:16s} {fam.knob} {pts[i]['knob']:.4g} engines: " + ", ".join(
                    f"{e} {_fmt(r.get('ss_error'))}" for e, r in pts[i]["engines"].items()))
        fam_out[fname] = {"label": fam.label, "method": fam.method, "integral": fam.integral,
                          "knob": fam.knob, "points": pts}
    res = {
        "available": True,
        "families": fam_out,
        "rho": rho.tolist(),
        "rho_norm": float(np.linalg.norm(rho)),
        "r0": r0.tolist(),
        "window_s": window_s, "duration_s": duration_s,
        "settings": dataclasses.asdict(st),
        "loop": (f"{st.rate:g} Hz, zero-order hold, one sample of delay; engines with a "
                 f"torque limit of {st.torque_limit} N m"),
        "observer_note": ("the observer-based design has no sampled-loop synthesis: its "
                          "continuous design runs at the rate, its observer discretized "
                          "exactly for the held input, one sample late"),
    }
    res["comparisons"] = like_for_like(res)
    res["cpu_s"] = time.process_time() - t_all
    res["markdown"] = markdown(res)
    return res


def _engine_runs(ctrl, model, scen, st: FrontSettings) -> dict[str, dict[str, Any]]:
    from hinfwalk.simulate.mujoco_sim import simulate_mujoco
    from hinfwalk.simulate.nonlinear import simulate_nonlinear

    sims = {"nonlinear": simulate_nonlinear, "mujoco": simulate_mujoco}
    out: dict[str, dict[str, Any]] = {}
    for engine in st.engines:
        t0 = time.process_time()
        try:
            r = sims[engine](ctrl, model, scen, rate=st.rate, delay_samples=1,
                             torque_limit=st.torque_limit)
        except (HinfwalkError, KeyError) as exc:
            out[engine] = {"error": f"{type(exc).__name__}: {exc}"[:300]}
            continue
        m = r.metrics
        out[engine] = {"ss_error": None if m["diverged"] else float(m["ss_error"]),
                       "peak_torque": float(m["peak_torque_feedback"]),
                       "diverged": bool(m["diverged"]),
                       "contact_feasible": bool(m["contact_feasible"]),
                       "cpu_s": time.process_time() - t0}
    return out


# ------------------------------------------------------------------------------ compare
def _curve(points: Sequence[dict], effort: str, error: str) -> tuple[np.ndarray, np.ndarray]:
    """The Pareto front of the points that have both keys (positive, finite): by
    increasing effort, each point that leaves less error than every point of less effort.

    A knob need not be monotone in every effort (a DLQR weight raises ``||K||_2`` but
    first lowers, then raises the peak torque); a point that another beats on both is
    not on the front, so the front is a decreasing function of effort.
    """
    xy = sorted((float(p[effort]), float(p[error])) for p in points
                if p.get(effort) is not None and p.get(error) is not None
                and np.isfinite(p[effort]) and np.isfinite(p[error]) and p[effort] > 0)
    xs: list[float] = []
    ys: list[float] = []
    for x, y in xy:
        if xs and y >= ys[-1]:
            continue  # dominated: as much effort or more, no less error
        if xs and abs(x - xs[-1]) <= 1e-12 * x:
            ys[-1] = y
            continue
        xs.append(x)
        ys.append(y)
    return np.asarray(xs), np.asarray(ys)


def _interp(x: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation of ``log y`` against ``log x`` (``y`` floored at
    1e-300 so that an error of zero stays comparable)."""
    return np.exp(np.interp(np.log(x), np.log(xs), np.log(np.maximum(ys, 1e-300))))


def compare(a: Sequence[dict], b: Sequence[dict], *, effort: str = "gain_norm_2",
            error: str = "ss_error_linear", grid: int = 7, tie: float = 0.05,
            names: tuple[str, str] = ("a", "b")) -> dict[str, Any]:
    """Two fronts at matched effort: which leaves less error where.

    Both fronts (their Pareto-efficient points, :func:`_curve`) are read at ``grid``
    efforts spread geometrically over their common effort range, interpolating
    ``log error`` against ``log effort`` between each front's own points. Fronts with no
    common range are read as effort budgets, from the least effort both reach to the
    largest either reaches: beyond its largest effort the front that ends first keeps its
    last error (that design is within any larger budget; the matched points list it
    under ``held``). Below a front's least effort nothing is read.

    Parameters
    ----------
    a, b : sequence of dict
        The points of the two fronts (each with the keys ``effort`` and ``error``).
    effort, error : str
        The keys compared.
    grid : int
        Matched efforts read off the fronts.
    tie : float
        Relative difference under which neither is counted as better.
    names : (str, str)
        The fronts' names in the sentence.

    Returns
    -------
    dict
        ``overlap`` (the compared effort range, None when a front has no point),
        ``matched`` (``effort``,
        ``error_a``, ``error_b``, ``ratio_b_over_a`` per matched effort), ``a_wins`` /
        ``b_wins`` / ``ties`` (counts), ``dominant`` (``names[0]``, ``names[1]``,
        ``"mixed"``, ``"tie"`` or None without overlap) and ``text``.
    """
    xa, ya = _curve(a, effort, error)
    xb, yb = _curve(b, effort, error)
    na, nb = names
    out: dict[str, Any] = {"effort": effort, "error": error, "names": list(names)}
    if xa.size == 0 or xb.size == 0:
        out.update(overlap=None, matched=[], dominant=None,
                   text=f"{na if xa.size == 0 else nb}: no point with {effort} and {error}")
        return out
    # where both fronts have points; where they have no common range, from the least
    # effort both reach to the largest either reaches, the front that ends first keeping
    # its last error (an effort budget: a larger budget can always use that design)
    lo, hi = max(xa[0], xb[0]), min(xa[-1], xb[-1])
    if hi < lo * (1 - 1e-12):
        hi = max(xa[-1], xb[-1])
    xs = np.array([lo]) if hi <= lo * (1 + 1e-12) else np.geomspace(lo, hi, max(2, grid))
    ea, eb = _interp(xs, xa, ya), _interp(xs, xb, yb)
    matched = []
    aw = bw = ties = 0
    for x, e1, e2 in zip(xs, ea, eb, strict=True):
        ratio = float(e2 / e1) if e1 > 0 else math.inf
        if abs(e1 - e2) <= tie * max(e1, e2):
            ties += 1
            better = "tie"
        elif e1 < e2:
            aw += 1
            better = na
        else:
            bw += 1
            better = nb
        matched.append({"effort": float(x), "error_a": float(e1), "error_b": float(e2),
                        "ratio_b_over_a": ratio, "better": better,
                        "held": [side for side, xl in ((na, xa[-1]), (nb, xb[-1]))
                                 if x > xl * (1 + 1e-12)]})
    if aw and not bw:
        dominant = na
    elif bw and not aw:
        dominant = nb
    elif not aw and not bw:
        dominant = "tie"
    else:
        dominant = "mixed"
    where = []
    for side in (na, nb):
        xs_s = [m["effort"] for m in matched if m["better"] == side]
        if xs_s:
            where.append(f"{side} below {effort} {min(xs_s):.3g}..{max(xs_s):.3g}")
    mid = matched[len(matched) // 2]
    held = [f"{side} held at its largest {effort} {xl:.3g} beyond it"
            for side, xl in ((na, xa[-1]), (nb, xb[-1])) if xl < hi * (1 - 1e-12)]
    text = (f"{effort} {lo:.3g}..{hi:.3g}: " + ("; ".join(where) if where else "within "
                                                  f"{tie:.0%} everywhere")
            + f" (at {mid['effort']:.3g}: {na} {mid['error_a']:.3g}, {nb} {mid['error_b']:.3g})"
            + (f" [{'; '.join(held)}]" if held else ""))
    out.update(overlap=[float(lo), float(hi)], matched=matched, a_wins=aw, b_wins=bw,
               ties=ties, dominant=dominant, text=text)
    return out


#: The comparisons of the report: (key, H-infinity family, the other family, error key of
#: the linear front, the paper's counterpart). Integral against integral (the observer's
#: estimate of rho acts as one), no integral against no integral; with integral action the
#: DC error is zero, so the linear comparison reads the error left over the offset
#: scenario's final window.
COMPARISONS: tuple[tuple[str, str, str, str, str], ...] = (
    ("hinf_vs_dlqr", "hinf", "dlqr", "ss_error_linear",
     "H-inf far below CLQR (Table 2: 0.0036 vs 0.2094, linear model, one tuning each)"),
    ("robust_vs_dlqr", "robust", "dlqr", "ss_error_linear",
     "H-inf far below CLQR (Table 2: 0.0036 vs 0.2094, linear model, one tuning each)"),
    ("robust_integral_vs_dlqr_integral", "robust_integral", "dlqr_integral",
     "window_error_linear", "not in the paper (no integral action there)"),
    ("robust_integral_vs_observer", "robust_integral", "observer", "window_error_linear",
     "the observer-based design below the proposed one (Table 2: 0.0007 vs 0.0036)"),
)


#: Engine points each family needs before its engine front is interpolated (between two
#: far-apart points a log-log line misses the front's bend).
MIN_ENGINE_POINTS = 3


def _engine_points(points: Sequence[dict], engine: str) -> list[dict]:
    out = []
    for p in points:
        e = (p.get("engines") or {}).get(engine) or {}
        if e.get("ss_error") is not None and not e.get("diverged"):
            out.append({"gain_norm_2": p.get("gain_norm_2"), "peak_torque": e.get("peak_torque"),
                        "ss_error": e["ss_error"]})
    return out


def like_for_like(res: dict[str, Any]) -> dict[str, Any]:
    """The report's comparisons (:data:`COMPARISONS`) at matched ``||K||_2`` and peak
    torque, on the linear fronts and, where each family has two or more engine points, on
    the engines."""
    fams = res.get("families") or {}
    out: dict[str, Any] = {}
    for key, h, q, err, paper in COMPARISONS:
        if h not in fams or q not in fams:
            continue
        pa = [p for p in fams[h]["points"] if p.get("ok")]
        pb = [p for p in fams[q]["points"] if p.get("ok")]
        entry: dict[str, Any] = {"hinf_family": h, "lqr_family": q, "error": err,
                                 "paper": paper}
        for effort in ("gain_norm_2", "peak_torque"):
            entry[f"linear_{effort}"] = compare(pa, pb, effort=effort, error=err,
                                                names=(h, q))
        engines = sorted({e for p in pa + pb for e in (p.get("engines") or {})})
        for engine in engines:
            ea, eb = _engine_points(pa, engine), _engine_points(pb, engine)
            if min(len(ea), len(eb)) < MIN_ENGINE_POINTS:
                entry[f"{engine}_gain_norm_2"] = {
                    "effort": "gain_norm_2", "error": "ss_error", "overlap": None,
                    "matched": [], "dominant": None,
                    "text": (f"{len(ea)} / {len(eb)} engine points: too few to read the "
                             f"engine fronts at matched effort (at least "
                             f"{MIN_ENGINE_POINTS} each)")}
                continue
            entry[f"{engine}_gain_norm_2"] = compare(ea, eb, effort="gain_norm_2",
                                                     error="ss_error", names=(h, q))
        out[key] = entry
    return out


def claim_rows(fr: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The steady-state claim rows of the report from the fronts (like for like, matched
    effort): keyword arguments of the report's ``add(cid, claim, paper, ours, ok, why)``.

    ``ok`` is True where the H-infinity family leaves less error at every matched
    ``||K||_2`` of the linear front, False where (D)LQR does at some matched effort, None
    without a common effort range.
    """
    if not fr or not fr.get("available"):
        reason = (fr or {}).get("reason", "the fronts were not computed")
        return [{"cid": "steady_state_fronts", "claim": "the H-inf design leaves less "
                 "steady-state error than (D)LQR at the same effort", "paper":
                 "linear model only (Table 2)", "ours": "n/a", "ok": None, "why": reason}]
    rows = []
    for key, c in (fr.get("comparisons") or {}).items():
        h, q = c["hinf_family"], c["lqr_family"]
        lab = {n: (fr["families"].get(n) or {}).get("label", n) for n in (h, q)}
        kg = c.get("linear_gain_norm_2") or {}
        kt = c.get("linear_peak_torque") or {}
        dom = kg.get("dominant")
        ok = None if dom is None else bool(dom == h)
        what = ("steady error at the end of the offset run" if c["error"] ==
                "window_error_linear" else "DC error rho -> z")
        ours = (f"linear loop, {what}, at matched ||K||_2: {kg.get('text')}; at matched "
                f"peak torque: {kt.get('text')}")
        eng = [f"{k.split('_')[0]}: {v.get('text')}" for k, v in c.items()
               if k.endswith("_gain_norm_2") and not k.startswith("linear")
               and isinstance(v, dict)]
        why = (f"dominant at matched ||K||_2: {dom or 'no common range'}; at matched peak "
               f"torque: {kt.get('dominant') or 'no common range'}"
               + ("; engines at matched ||K||_2: " + "; ".join(eng) if eng else ""))
        rows.append({"cid": f"steady_state_{key}",
                     "claim": (f"{lab[h]} leaves less steady-state error than {lab[q]} at "
                               "the same effort (the same sampled loop, like for like)"),
                     "paper": c.get("paper", "-"),
                     "ours": ours, "ok": ok, "why": why})
    return rows


# ------------------------------------------------------------------------------ report
def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return "nan" if math.isnan(x) else f"{x:.3g}"
    return str(x)


def markdown(res: dict[str, Any]) -> str:
    """The fronts' table and comparisons as Markdown."""
    L = [f"Loop: {res.get('loop')}. Offset ||rho|| = {_fmt(res.get('rho_norm'))}. "
         f"{res.get('observer_note', '')}.", ""]
    cols = ["family", "knob", "||K||_2", "peak torque [N m]", "DC gain rho->z",
            "ss error (closed form)", "ss error (simulated)", "window error", "H-inf norm",
            "python-control", "worst case [lower, upper]", "nonlinear ss", "MuJoCo ss"]
    L += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for name, f in (res.get("families") or {}).items():
        for p in f["points"]:
            if not p.get("ok"):
                L.append(f"| {name} | {_fmt(p['knob'])} | " + " | ".join(
                    ["failed: " + (p.get("error") or "")[:80]] + ["-"] * (len(cols) - 3))
                    + " |")
                continue
            wc = p.get("worst_case") or {}
            eng = p.get("engines") or {}
            L.append("| " + " | ".join([
                name, _fmt(p["knob"]), _fmt(p.get("gain_norm_2")), _fmt(p.get("peak_torque")),
                _fmt(p.get("dc_gain")), _fmt(p.get("ss_error_linear")),
                _fmt(p.get("ss_error_simulated")), _fmt(p.get("window_error_linear")),
                _fmt(p.get("hinf_norm")), _fmt(p.get("hinf_norm_control")),
                (f"[{_fmt(wc.get('lower'))}, {_fmt(wc.get('upper'))}]" if "lower" in wc
                 else "-"),
                _fmt((eng.get("nonlinear") or {}).get("ss_error")),
                _fmt((eng.get("mujoco") or {}).get("ss_error"))]) + " |")
    L += ["", "Like for like at matched effort:", ""]
    for key, c in (res.get("comparisons") or {}).items():
        for k, v in c.items():
            if isinstance(v, dict) and "text" in v:
                L.append(f"- {key}, {k} ({v.get('error')}): {v['text']}; dominant: "
                         f"{v.get('dominant')}")
    return "\n".join(L) + "\n"


def plot_fronts(res: dict[str, Any], path) -> Any:
    """Error against ``||K||_2`` and against peak torque, one curve per family (linear
    loop), the engine points marked (nonlinear: circles, MuJoCo: squares)."""
    from hinfwalk.experiments.plotting import figure, save

    fig = figure(11.0, 4.6)
    axes = fig.subplots(1, 2)
    colors = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]
    for (_name, f), col in zip((res.get("families") or {}).items(), colors * 2, strict=False):
        pts = [p for p in f["points"] if p.get("ok") and p.get("stable")]
        err = "window_error_linear" if f.get("integral") else "ss_error_linear"
        for ax, effort in zip(axes, ("gain_norm_2", "peak_torque"), strict=True):
            xy = [(p[effort], p[err]) for p in pts  # the sweep in knob order
                  if p.get(effort) is not None and p.get(err) is not None]
            if xy:
                ax.plot([a for a, _ in xy], [max(b, 1e-12) for _, b in xy], "-", marker=".",
                        color=col,
                        label=f"{f['label']} ({'window' if f.get('integral') else 'DC'})")
            for engine, mk in (("nonlinear", "o"), ("mujoco", "s")):
                ep = _engine_points(pts, engine)
                ex = [p["gain_norm_2"] if effort == "gain_norm_2" else p["peak_torque"]
                      for p in ep]
                ax.scatter(ex, [max(p["ss_error"], 1e-12) for p in ep], marker=mk,
                           facecolors="none", edgecolors=col, s=40)
    from matplotlib.ticker import NullFormatter

    for ax, lab in zip(axes, ("$\\|K\\|_2$", "peak feedback torque [N m]"), strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(lab)
        ax.set_ylabel("steady error $\\|r\\|$")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_title("Trade-off fronts: error against gain")
    axes[1].set_title("Trade-off fronts: error against peak torque")
    axes[1].legend(fontsize=7, loc="best")
    fig.suptitle("Lines: linear sampled loop; circles: nonlinear robot; squares: MuJoCo",
                 fontsize=9)
    return save(fig, path)


def fronts_section(quick: bool = False, progress: Callable[[str], None] | None = None,
                   **kw: Any) -> dict[str, Any]:
    """The report's fronts section on the flat quadruped (``hinfwalk reproduce``).

    Other Parameters
    ----------------
    **kw : Any
        Fields of :class:`FrontSettings` (``points``, ``engine_points``, ...).
    """
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    return fronts(flat_quadruped_model(), FrontSettings.make(quick=quick, **kw),
                  progress=progress)
