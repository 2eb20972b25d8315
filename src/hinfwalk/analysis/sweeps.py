"""Parameter sweeps of Section 5.4 and measured RMS gains of Section 5.2.

* :func:`alpha_sweep` / :func:`alpha_sweeps`: the weights ``alpha`` (attenuation)
  and ``beta`` (gain regularization) of problem (14) (or (21)), ``alpha`` swept on a
  log grid for each ``beta`` (the paper: ``beta = 0.001`` in Fig. 11, ``0.01`` in
  Fig. 12), returning ``||K||_F`` and ``gamma`` per ``alpha``. A point whose design
  fails (an inaccurate solver answer, an infeasible problem, a failed certificate)
  is kept with ``ok = False`` and its error message, never dropped silently.
* :func:`rms_gain_study`: the RMS gain ``||z||_M / ||w||_M`` (Section 2) measured on
  the simulated responses of a closed loop to the almost periodic inputs of
  Section 5.2, beside the exact H-infinity norm and the design's bound ``gamma``,
  which it must stay under.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hinfwalk.analysis.norms import hinf_norm
from hinfwalk.design.types import StateSpace
from hinfwalk.errors import HinfwalkError, InputError
from hinfwalk.model.linear import ConstrainedLinearModel
from hinfwalk.simulate.linear import rms_gain, settling_time, steady_state
from hinfwalk.simulate.signals import disturbance_direction, get_disturbance

__all__ = ["PAPER_BETAS", "default_alphas", "alpha_sweep", "alpha_sweeps", "rms_gain_study"]

#: The two values of beta of Figs. 11 and 12.
PAPER_BETAS = (1e-3, 1e-2)


def default_alphas(quick: bool = False) -> np.ndarray:
    """The alpha grid: 10^-3 .. 10^3, 13 points (5 when ``quick``)."""
    return np.logspace(-3, 3, 5 if quick else 13)


def alpha_sweep(
    model: ConstrainedLinearModel,
    alphas: Sequence[float],
    beta: float,
    *,
    method: str = "hinf",
    rho: np.ndarray | None = None,
    designer: Callable[..., Any] | None = None,
    progress: Callable[[str], None] | None = None,
    warm_start: bool = False,
    **design_kw: Any,
) -> dict[str, Any]:
    """Design for each ``alpha`` at a fixed ``beta``; return ``||K||_F`` and ``gamma``.

    Parameters
    ----------
    model : ConstrainedLinearModel
    alphas : sequence of float
        Positive weights of ``gamma`` in the objective.
    beta : float
        Weight of ``tr(U^T U)``.
    method : {"hinf", "robust"}
        Problem (14) (the paper's Figs. 11-12) or (21).
    rho : array (s,), optional
        If given, also the steady-state error ``||C (A_r + B K)^{-1} A_rho rho||``.
    designer : callable, optional
        Replaces :func:`hinfwalk.design.design` (tests).
    progress : callable, optional
        Called with a one-line message per point.
    warm_start : bool
        Start each design's native solver from the previous point's solution
        (``design(..., warm_start=previous)``): the same optima (to the solver's
        tolerance, ~1e-6 relative in gamma) in fewer iterations on a grid of neighbouring
        alphas. Off by default, so that a point's numbers do not depend on its
        neighbours (the distributed sweep solves each point alone).
    **design_kw
        Passed to the designer (``solver``, ``max_gain``, ...).

    Returns
    -------
    dict
        ``beta``, ``method``, and per-alpha lists ``alpha``, ``ok``, ``gain_fro``
        (``||K||_F``), ``gain_2`` (``||K||_2``), ``gamma`` (the design's bound),
        ``hinf_norm`` (exact), ``steady_state_error``, ``solve_time_s``, ``iterations``
        (of the SDP solver), ``status``, ``message`` (NaN / ``""`` where a design
        failed).
    """
    if designer is None:
        from hinfwalk.design import design as designer
    alphas = [float(a) for a in alphas]
    if not alphas or any(not (a > 0 and math.isfinite(a)) for a in alphas):
        raise InputError(f"alphas must be positive finite numbers; got {alphas}")
    design_kw.setdefault("rate", None)
    keys = ("ok", "gain_fro", "gain_2", "gamma", "hinf_norm", "steady_state_error",
            "solve_time_s", "iterations", "status", "message")
    out: dict[str, Any] = {"beta": float(beta), "method": method, "alpha": alphas}
    out.update({k: [] for k in keys})
    from hinfwalk._progress import track

    previous = None
    for a in track(alphas, desc=f"alpha sweep, beta {beta:g}", unit="design"):
        t0 = time.perf_counter()
        warm_kw = {"warm_start": previous} if warm_start and previous is not None else {}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                ctrl = designer(model, method, alpha=a, beta=beta, **warm_kw, **design_kw)
        except HinfwalkError as exc:
            row = dict(ok=False, gain_fro=math.nan, gain_2=math.nan, gamma=math.nan,
                       hinf_norm=math.nan, steady_state_error=math.nan,
                       solve_time_s=math.nan, iterations=None, status=type(exc).__name__,
                       message=str(exc).splitlines()[0][:300])
        else:
            K = np.asarray(ctrl.K, dtype=float)
            ss = math.nan
            if rho is not None:
                A = model.A_r + model.B @ K
                _, z = steady_state(StateSpace(A, model.A_rho, model.C,
                                               np.zeros((model.C.shape[0], model.n_static))), rho)
                ss = float(np.linalg.norm(z))
            row = dict(ok=True, gain_fro=float(np.linalg.norm(K)),
                       gain_2=float(np.linalg.norm(K, 2)), gamma=float(ctrl.gamma),
                       hinf_norm=float(ctrl.certificate.hinf_norm), steady_state_error=ss,
                       solve_time_s=float(ctrl.solver.solve_time_s),
                       iterations=getattr(ctrl.solver, "iterations", None),
                       status=ctrl.solver.status, message="")
            previous = ctrl
        for k in keys:
            out[k].append(row[k])
        if progress is not None:
            state = (f"gamma {row['gamma']:.4g}, ||K||_F {row['gain_fro']:.3g}" if row["ok"]
                     else f"failed ({row['status']})")
            progress(f"beta {beta:g}, alpha {a:.3g}: {state} "
                     f"[{time.perf_counter() - t0:.2f} s]")
    return out


def alpha_sweeps(
    model: ConstrainedLinearModel,
    alphas: Sequence[float] | None = None,
    betas: Sequence[float] = PAPER_BETAS,
    **kw: Any,
) -> list[dict[str, Any]]:
    """:func:`alpha_sweep` for each ``beta`` (default the paper's 0.001 and 0.01)."""
    alphas = default_alphas() if alphas is None else alphas
    return [alpha_sweep(model, alphas, b, **kw) for b in betas]


def rms_gain_study(
    system: StateSpace,
    rho: np.ndarray,
    *,
    gamma: float | None = None,
    disturbances: Sequence[str] = ("sines", "square"),
    direction: str = "rho",
    periods: int = 6,
    dt: float = 1e-3,
) -> list[dict[str, Any]]:
    """Measured ``||z||_M / ||w||_M`` on simulated responses, beside the H-infinity bound.

    For each almost periodic ``d(t)`` two inputs are measured, from rest, over a
    window of whole periods after the transients: ``w = d(t) e`` (the disturbance
    alone) and ``w = rho + d(t) e`` (on top of the static states, as in Figs. 5-8).
    The ratio of RMS norms of a stable LTI system never exceeds its H-infinity
    norm (Section 2), so ``gain <= hinf_norm <= gamma``.

    Parameters
    ----------
    system : StateSpace
        Closed loop ``w -> z``.
    rho : array (s,)
    gamma : float, optional
        The design's bound, reported beside the exact norm.
    disturbances : sequence of str
        Names in :data:`hinfwalk.simulate.signals.DISTURBANCES` (periodic ones).
    direction : {"rho", "ones"}
    periods : int
        Number of whole periods in the measuring window.
    dt : float
        Grid step [s].

    Returns
    -------
    list of dict
        ``disturbance``, ``input`` (``"d"`` or ``"rho+d"``), ``rms_z``, ``rms_w``,
        ``gain``, ``hinf_norm``, ``gamma``, ``below_bound`` (gain <= exact norm within
        1e-6 relative), ``window``.
    """
    rho = np.asarray(rho, dtype=float).ravel()
    e = disturbance_direction(rho, direction)
    norm = hinf_norm(system.A, system.B, system.C, system.D)
    ts = settling_time(system, 1e-9)
    rows = []
    for name in disturbances:
        dist = get_disturbance(name)
        if dist.period is None:
            continue
        t_start = math.ceil(min(ts, 300.0) / dist.period) * dist.period
        t_end = t_start + periods * dist.period
        for label, base in (("d", np.zeros_like(rho)), ("rho+d", rho)):
            def w_fun(t, base=base, dist=dist):
                return base[None, :] + dist(t)[:, None] * e[None, :]
            hold = "foh" if dist.smooth else "zoh"
            # the square wave's switches fall on the grid only approximately: the ZOH
            # error of one step per switch is O(dt / period) in the RMS norms
            m = rms_gain(system, w_fun, t_final=t_end, dt=dt, t_start=t_start, hold=hold)
            rows.append({
                "disturbance": name,
                "input": label,
                "rms_z": m["rms_z"],
                "rms_w": m["rms_w"],
                "gain": m["gain"],
                "hinf_norm": norm,
                "gamma": None if gamma is None else float(gamma),
                "below_bound": bool(m["gain"] <= norm * (1 + 1e-6) + 1e-15),
                "window": m["window"],
            })
    return rows
