"""Parameter sweeps of Section 5.4.

* :func:`alpha_sweep` / :func:`alpha_sweeps`: the weights ``alpha`` (attenuation)
  and ``beta`` (gain regularization) of problem (14) (or (21)), ``alpha`` swept on a
  log grid for each ``beta`` (the paper: ``beta = 0.001`` in Fig. 11, ``0.01`` in
  Fig. 12), returning ``||K||_F`` and ``gamma`` per ``alpha``. A point whose design
  fails (an inaccurate solver answer, an infeasible problem, a failed certificate)
  is kept with ``ok = False`` and its error message, never dropped silently.

The measured RMS gains of Section 5.2 are a simulation:
:func:`hinfwalk.simulate.rms_study.rms_gain_study`.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hinfwalk.errors import HinfwalkError, InputError
from hinfwalk.lti.statespace import StateSpace, steady_state
from hinfwalk.model.linear import ConstrainedLinearModel

__all__ = ["PAPER_BETAS", "default_alphas", "alpha_sweep", "alpha_sweeps"]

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
