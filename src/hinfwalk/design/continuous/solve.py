"""Solving problem (14) (``robust=False``) or (21) (``robust=True``, LMI (15)).

:func:`solve_brl` builds the problem with the optional gain, torque, conditioning and
pole bounds (:func:`hinfwalk.design.continuous.problem.brl_problem`), solves it in the
scaled coordinates of :class:`~hinfwalk.design.scaling.Scaling` (once more with ``P~``
rescaled after a numerical failure), maps the variables back to the original
coordinates, and on failure names the bound to loosen or the uncertainty scale that is
solvable. The mirror of :mod:`hinfwalk.design.sampled.solve`; the formulation and the
derivation of each bound are in ``docs/design.md``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hinfwalk.design import certificate as cert_mod
from hinfwalk.design.continuous.problem import brl_problem
from hinfwalk.design.lmi import lmi13, lmi15
from hinfwalk.design.scaling import Scaling
from hinfwalk.design.sdp import DESIGN_TOL, SdpOutcome, solve_problem
from hinfwalk.design.spec import DEFAULT_MARGIN, Bounds, DesignSpec
from hinfwalk.errors import (
    DesignError,
    InaccurateSolutionError,
    InfeasibleError,
    SolverError,
)

__all__ = [
    "BRL_TOL",
    "BrlSolution",
    "COND_WARN",
    "DEFAULT_MARGIN",
    "solve_brl",
]

#: cond(P~) above which a warning says K = U P^-1 was computed from a nearly singular P.
COND_WARN = 1e10
#: Solver tolerances of (14) / (21) when ``tol`` is not given: asked for 1e-9, CLARABEL
#: stalls near 3e-9 on bounded designs and answers "almost solved" (inaccurate).
BRL_TOL = DESIGN_TOL


@dataclass
class BrlSolution:
    """Solution of (14) / (21) in the original coordinates (``K = U P^-1``)."""

    K: np.ndarray
    P: np.ndarray
    U: np.ndarray
    gamma: float
    eta: float
    eps: tuple[float, float, float] | None
    lmi_value: np.ndarray
    lmi_value_scaled: np.ndarray
    cond_P_scaled: float
    outcome: SdpOutcome
    scaling: Scaling
    bounds: dict[str, Any] = field(default_factory=dict)
    n_solves: int = 1


def _bounds_text(bounds: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in bounds.items() if v is not None)


def solve_brl(
    A_r: np.ndarray,
    B: np.ndarray,
    A_rho: np.ndarray,
    C: np.ndarray,
    unc=None,
    *,
    spec: DesignSpec | None = None,
    _diagnose: bool = True,
    _rescale: float = 1.0,
    **options: Any,
) -> BrlSolution:
    """Solve problem (14) (or (21) with ``robust=True``) with optional bounds.

    Parameters
    ----------
    A_r, B, A_rho, C
        Model matrices (validated by the caller).
    unc
        Uncertainty blocks (attributes ``M1..N3``); required when ``robust``.
    spec
        The options as a :class:`~hinfwalk.design.spec.DesignSpec`; the keywords below
        (``**options``, by field name) build one or change the given one.

    Other Parameters
    ----------------
    robust : bool
        Use LMI (15) with the Young scalars ``eps_1..eps_3`` as decision variables.
    alpha, beta : float
        Weights of the paper's objective ``alpha gamma + beta tr(U^T U) - eta``.
    solver, tol : str or list of str, float
        See :func:`hinfwalk.design.sdp.solve_sdp`.
    max_gain : float or None
        ``||K||_2 <= max_gain`` via ``P >= eta I`` and ``||U||_2 <= max_gain eta``.
    max_torque : float or array_like or None
        Per-joint bound (length m) on ``|(K r)_i|`` for r in ``{r^T P^-1 r <= 1}``.
    max_cond : float or None
        ``cond(P) <= max_cond`` via ``eta I <= P <= max_cond eta I``.
    p_max : float or None
        ``P <= p_max I`` (bounds the ``-eta`` term).
    ellipsoid_points : array_like or None
        Array (k, n) of states that must lie in the ellipsoid ``r^T P^-1 r <= 1``.
    max_pole : float or None
        Closed-loop eigenvalues in the disk ``|lambda| <= max_pole`` [rad/s]
        (``[[-w P, A P + B U], [(A P + B U)^T, -w P]] < 0``, same P).
    eta_min : float
        Floor on ``eta`` in scaled coordinates (``P >= eta_min kappa I``); 0 (default)
        leaves only ``margin``. A floor keeps P from collapsing (K = U P^-1 growing).
    margin : float
        Margin of the strict inequalities (scaled coordinates).
    scale : bool
        Solve in the scaled coordinates of :class:`Scaling` (exact; default) or in
        the original ones.
    objective : str
        ``"paper"``: ``alpha gamma + beta tr(U^T U) - eta`` in the original coordinates;
        ``"gamma"``: minimise gamma alone (needs a bound to be well posed).
    warm : NativeResult or None
        The ``outcome.native`` of an earlier native solve of the same problem shape
        (sweeps, schedules): it starts the interior-point iteration.

    Raises
    ------
    InfeasibleError
        Naming the bound to loosen when the problem is feasible without it.
    """
    spec = DesignSpec.of(spec, options)
    robust, bd, so = spec.robust, spec.bounds, spec.solve
    n, m = B.shape
    sc = Scaling.for_model(A_r, B, A_rho, C, unc) if so.scale else Scaling.identity(n, m)
    if _rescale != 1.0:  # retry: P~ -> rescale^2 P~ (a, c both times rescale; gamma~ kept)
        sc = dataclasses.replace(sc, a=sc.a * _rescale, c=sc.c * _rescale)
    As, Bs, Rs, Cs, us = sc.scale_data(A_r, B, A_rho, C, unc)
    kap = sc.kappa
    pb = brl_problem(As, Bs, Rs, Cs, us, sc, spec=spec)
    bounds = bd.stated(m)
    name = pb.name
    vals: dict[str, Any] = {}
    try:
        outcome, vals = solve_problem(pb, so.solver, tol=so.tol, what=name,
                                      default_tol=BRL_TOL, warm=so.warm)
    except (InfeasibleError, SolverError, DesignError) as exc:
        if type(exc) is DesignError:
            raise
        if isinstance(exc, SolverError) and _rescale == 1.0 and so.scale:
            # numerical failure: retry once with P~ brought to unit size (an exact change
            # of coordinates, see Scaling); the size comes from the failed iterate if any
            f = 8.0
            Pfail = getattr(exc, "P_value", None)
            if Pfail is not None and np.all(np.isfinite(Pfail)):
                pmag = float(np.max(np.abs(np.linalg.eigvalsh((Pfail + Pfail.T) / 2))))
                if pmag > 0:
                    f = float(np.clip(2.0 ** np.round(np.log2(pmag ** -0.5)), 2.0**-10, 2.0**10))
            if f != 1.0:
                try:
                    sol = solve_brl(A_r, B, A_rho, C, unc, spec=_cold(spec), _diagnose=False,
                                    _rescale=f)
                except DesignError:
                    pass
                else:
                    sol.outcome.messages = [f"first solve: {exc}",
                                            f"re-solved with P~ rescaled by {f * f:g}"]
                    sol.n_solves = 2
                    return sol
        if not _diagnose:
            raise
        if bounds:
            err = _diagnose_bounds(exc, A_r, B, A_rho, C, unc, spec=spec, bounds=bounds)
            if isinstance(err, BrlSolution):
                # the optimum without the failing bounds meets them: it is the optimum with them
                err.bounds = dict(bounds)
                err.outcome.messages = [f"with the bounds: {exc}"] + err.outcome.messages + [
                    "the optimum without these bounds satisfies their constraints, so it is "
                    "the optimum with them (solved twice)"
                ]
                err.n_solves = 2
                return err
            if err is not None:
                raise err from None
        if robust:
            raise _diagnose_uncertainty(exc, A_r, B, A_rho, C, unc, spec=spec) from None
        raise

    Pv = np.asarray(vals["P"], dtype=float)
    Pv = (Pv + Pv.T) / 2
    Uv = np.asarray(vals["U"], dtype=float)
    Ks = np.linalg.solve(Pv, Uv.T).T  # K~ = U~ P~^-1 (P~ symmetric)
    K = sc.K_orig(Ks)
    P = sc.P_orig(Pv)
    P = (P + P.T) / 2
    U = sc.U_orig(Uv)
    gs = float(vals["gamma"])
    gamma = float(sc.gamma_orig(gs))
    eta = float(kap * float(vals["eta"]))
    eps_o = None
    # the certificate's LMI margin: the same description evaluated with numbers
    if robust:
        eps_s = np.array([float(vals[f"eps{i}"]) for i in (1, 2, 3)])
        eps_o = sc.eps_orig(eps_s)
        Lo = lmi15(A_r, B, A_rho, C, unc, P, U, gamma, *eps_o)
        Ls = lmi15(As, Bs, Rs, Cs, us, Pv, Uv, gs, *eps_s)
    else:
        Lo = lmi13(A_r, B, A_rho, C, P, U, gamma)
        Ls = lmi13(As, Bs, Rs, Cs, Pv, Uv, gs)
    return BrlSolution(
        K=K, P=P, U=U, gamma=gamma, eta=eta, eps=eps_o, lmi_value=np.asarray(Lo),
        lmi_value_scaled=np.asarray(Ls), cond_P_scaled=float(np.linalg.cond(Pv)),
        outcome=outcome, scaling=sc, bounds=bounds,
    )


def _status_of(exc: Exception) -> str:
    return {InfeasibleError: "infeasible", InaccurateSolutionError: "inaccurate"}.get(
        type(exc), "solver failure"
    )


def _cold(spec: DesignSpec) -> DesignSpec:
    """``spec`` without its warm start (a retry or a diagnosis solves from cold)."""
    return dataclasses.replace(spec, solve=dataclasses.replace(spec.solve, warm=None))


def _diagnose_uncertainty(exc, A_r, B, A_rho, C, unc, *, spec: DesignSpec) -> Exception:
    """Error path only: find the largest uncertainty scale for which (15) is solvable.

    The probes keep the solve options and ``eta_min`` of ``spec`` and use the default
    weights and no other bound.
    """
    probe = DesignSpec(solve=_cold(spec).solve, bounds=Bounds(eta_min=spec.bounds.eta_min))
    try:
        solve_brl(A_r, B, A_rho, C, None, spec=probe, _diagnose=False)
    except Exception:  # noqa: BLE001 - the nominal problem fails as well: report the original
        return exc
    lo, hi = 0.0, 1.0
    for _ in range(6):  # resolution 1/64
        mid = 0.5 * (lo + hi)
        try:
            solve_brl(A_r, B, A_rho, C, unc.scaled(mid), _diagnose=False,
                      spec=dataclasses.replace(probe, robust=True))
            lo = mid
        except Exception:  # noqa: BLE001
            hi = mid
    return InfeasibleError(
        f"{exc}. The nominal problem (14) is solvable, so the uncertainty is too large for "
        f"Theorem 1's LMI (15) ({_status_of(exc)}): it is solvable with the M blocks scaled by "
        f"about {lo:.3g} (model.with_uncertainty(model.uncertainty.scaled({lo:.3g})), or the CLI "
        f"option --uncertainty-scale {lo:.3g}). Reduce "
        "the uncertainty or use method='hinf'."
    )


def _meets(sol: BrlSolution, A_r, B, bounds, max_torque, ellipsoid_points) -> bool:
    """Does ``sol`` satisfy the SDP constraints of every bound (original coordinates)?"""
    P, U, eta = sol.P, sol.U, sol.eta
    tol = 1e-7
    if "max_gain" in bounds and np.linalg.norm(U, 2) > bounds["max_gain"] * eta * (1 + tol):
        return False
    if max_torque is not None:
        wt = np.einsum("ij,jk,ik->i", U, np.linalg.inv(P), U)
        if np.any(wt > np.asarray(max_torque, dtype=float) ** 2 * (1 - tol)):
            return False
    if "p_max" in bounds and np.linalg.eigvalsh(P).max() > bounds["p_max"] * (1 - tol):
        return False
    if ellipsoid_points is not None:
        pts = np.atleast_2d(ellipsoid_points)
        if np.any(np.einsum("ij,jk,ik->i", pts, np.linalg.inv(P), pts) > 1 - tol):
            return False
    if "max_pole" in bounds:
        w = bounds["max_pole"]
        X = A_r @ P + B @ U
        D = np.block([[-w * P, X], [X.T, -w * P]])
        if np.linalg.eigvalsh((D + D.T) / 2).max() >= 0:
            return False
    return True


def _diagnose_bounds(exc, A_r, B, A_rho, C, unc, *, spec: DesignSpec,
                     bounds: dict[str, Any]) -> Exception | BrlSolution | None:
    """Error path only: re-solve without each bound to name the one(s) to loosen.

    ``None`` when the problem fails without the bounds as well; the solution without
    the bounds when it meets them.
    """
    bd = spec.bounds
    max_torque, ellipsoid_points = bd.max_torque, bd.ellipsoid_points
    # max_cond is a default numerical guard: kept in the reference problem unless it is
    # the culprit itself
    cold = _cold(spec)
    base = dataclasses.replace(bd, max_gain=None, max_torque=None, p_max=None,
                               ellipsoid_points=None, max_pole=None)
    culprits = []
    try:
        free = solve_brl(A_r, B, A_rho, C, unc, _diagnose=False,
                         spec=dataclasses.replace(cold, bounds=base))
        if _meets(free, A_r, B, bounds, max_torque, ellipsoid_points):
            return free
    except Exception:  # noqa: BLE001 - fails with max_cond alone (or even without it)
        if base.max_cond is None:
            return None
        base = dataclasses.replace(base, max_cond=None)
        try:
            free = solve_brl(A_r, B, A_rho, C, unc, _diagnose=False,
                             spec=dataclasses.replace(cold, bounds=base))
        except Exception:  # noqa: BLE001 - the unbounded problem fails as well
            return None
        culprits.append("max_cond")
    for key in bounds:
        if key == "max_cond":
            continue
        one = dataclasses.replace(base, **{key: getattr(bd, key)})
        try:
            solve_brl(A_r, B, A_rho, C, unc, _diagnose=False,
                      spec=dataclasses.replace(cold, bounds=one))
        except (InfeasibleError, SolverError):
            culprits.append(key)
    free_info = (f"without bounds the design has ||K||_2 = {np.linalg.norm(free.K, 2):.4g}, "
                 f"gamma = {free.gamma:.4g}, max worst torque over its ellipsoid = "
                 f"{max(cert_mod.gain_checks(free.K, free.P)['worst_torque']):.4g}")
    if culprits:
        names = ", ".join(f"{k}={bounds[k]}" for k in culprits)
        st = _status_of(exc)
        what = ("is too tight to be met" if st == "infeasible" else
                f"is too tight for the solver (with it the SDP is {st}, without it solved; "
                "it may be just feasible: try solver=['CLARABEL', 'SCS'] or")
        return InfeasibleError(
            f"the bound {names} {what} loosen {' / '.join(culprits)}"
            f"{'' if st == 'infeasible' else ')'} ({free_info})"
        )
    return InfeasibleError(
        f"the bounds {_bounds_text(bounds)} cannot be met together (each alone is feasible; "
        f"with all of them the SDP is {_status_of(exc)}): loosen one of {', '.join(bounds)}, "
        f"or try another solver, e.g. solver=['CLARABEL', 'SCS'] ({free_info})"
    )
