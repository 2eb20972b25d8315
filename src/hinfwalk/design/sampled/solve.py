"""Solving the sampled-loop SDP: one solve in closed-form balanced coordinates.

The mirror of :mod:`hinfwalk.design.continuous.solve`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hinfwalk.design.sampled.certificate import law_certificate
from hinfwalk.design.sampled.plant import (
    AugmentedPlant,
)
from hinfwalk.design.sampled.problem import (
    ETA_MAX_SCALED,
    reference_balance,
    sampled_problem,
    scaled_data,
)
from hinfwalk.design.sdp import SdpOutcome, solve_problem, solver_list
from hinfwalk.design.spec import DesignSpec
from hinfwalk.errors import InaccurateSolutionError, InputError, SolverError

__all__ = [
    "SAMPLED_SOLVERS",
    "STALL_ACCEPT_PRIMAL",
    "SampledSolution",
    "TAU_FACTOR",
    "TAU_FACTORS",
    "solve_sampled",
]

#: Solver order of the sampled-loop SDPs when none is given: every one reads the same
#: :func:`sampled_problem`; the native solver first, Clarabel (the cross-check backend)
#: where the native solver ends without an answer that passes the certificate, CVXOPT
#: the last (docs/sampled.md, "Solvers").
SAMPLED_SOLVERS = ("NATIVE", "CLARABEL", "CVXOPT")

#: A native iterate that stalls (``optimal_inaccurate``, or no progress with a dual
#: residual above the solver's reduced tolerance) is a candidate answer where its primal
#: residual is at most this: its gain is then returned only if it passes the certificate
#: (the exact discrete norm at most gamma, Schur stability, the bounds on the gain).
STALL_ACCEPT_PRIMAL = 1e-5

#: The time scale of the scaled coordinates: ``tau = TAU_FACTOR / ||A_r||`` (rounded
#: to a power of two by :class:`~hinfwalk.design.scaling.Scaling`), one value for
#: every design (docs/sampled.md, "Coordinates").
TAU_FACTOR = 8.0
#: The time scales tried, kept as a tuple for the published name: one.
TAU_FACTORS = (TAU_FACTOR,)


@dataclass
class SampledSolution:
    """Solution of the sampled-loop SDP in original coordinates (``Kxi = Y P^-1``)."""

    Kxi: np.ndarray
    P: np.ndarray
    Y: np.ndarray
    gamma: float
    eta: float
    eps: list[float] | None
    lmi_margin_scaled: float
    cond_P_scaled: float
    outcome: SdpOutcome
    bounds: dict[str, Any] = field(default_factory=dict)
    scaling: dict[str, Any] = field(default_factory=dict)


def _solution(plant: AugmentedPlant, pb, data, vals: dict[str, Any], outcome: SdpOutcome,
              bounds: dict[str, Any], scaling: dict[str, Any], robust: bool) -> SampledSolution:
    """The solution in original coordinates from the scaled variables ``vals``."""
    sc, D, Sv, chans = data[0], data[1], data[2], data[8]
    kap = sc.kappa
    Pv = np.asarray(vals["P"], dtype=float)
    Pv = (Pv + Pv.T) / 2
    Yv = np.asarray(vals["Y"], dtype=float)
    Ks = np.linalg.solve(Pv, Yv.T).T
    Kxi = Sv[:, None] * Ks / D[None, :]  # Kxi = S_v K~ D^-1
    Dm, Sm = np.diag(D), np.diag(Sv)
    P = kap * (Dm @ Pv @ Dm)
    Y = kap * (Sm @ Yv @ Dm)
    gamma = float(sc.c / sc.a * float(vals["gamma"]))
    ev = [float(vals[f"eps{i + 1}"]) for i in range(len(chans))] if robust else None
    # the LMI margin: the very description the solver solved, evaluated with numbers
    Ls = np.asarray(pb.lmis[0].value(vals), dtype=float)
    lm = float(np.max(np.linalg.eigvalsh((Ls + Ls.T) / 2)))
    eta_s = float(vals["eta"])
    if eta_s >= ETA_MAX_SCALED * (1 - 1e-3):
        outcome.messages.append(
            f"the cap on the -eta reward binds (eta~ = {eta_s:.4g}, cap {ETA_MAX_SCALED:g}): "
            "the paper's objective alone has no minimum here")
    return SampledSolution(
        Kxi=Kxi, P=(P + P.T) / 2, Y=Y, gamma=gamma, eta=float(kap * eta_s), eps=ev,
        lmi_margin_scaled=lm, cond_P_scaled=float(np.linalg.cond(Pv)), outcome=outcome,
        bounds=bounds, scaling=scaling)


def _passes(plant: AugmentedPlant, sol: SampledSolution, spec: DesignSpec) -> list[str]:
    """The nominal checks of the design's certificate on ``sol`` (empty: it passes)."""
    from hinfwalk.design import certificate as cert_mod

    n = plant.n
    if not np.all(np.isfinite(sol.Kxi)):
        return ["the gain is not finite"]
    extra = cert_mod.gain_checks(sol.Kxi, sol.P, spec.bounds.max_torque)
    extra["gain_norm_2"] = float(np.linalg.norm(sol.Kxi[:, :n], 2))
    mg = spec.bounds.max_gain
    failed = cert_mod.bound_failures(extra, None if mg is None else float(mg),
                                     spec.bounds.max_torque)
    _, cert = law_certificate(plant, sol.Kxi, sol.gamma, rtol=spec.certificate.rtol,
                              extra={"checks_failed": failed})
    return list(cert.extra["checks_failed"])


def _solve_once(
    plant: AugmentedPlant,
    A_r, B, A_rho, C,
    unc,
    spec: DesignSpec,
    *,
    u_scale: float = 1.0,
    tau_factor: float = TAU_FACTOR,
    balance: np.ndarray | str | None = "reference",
    solvers: list[str] | None = None,
    rebalance: bool = True,
) -> SampledSolution:
    """One solve of the sampled-loop SDP in one set of scaled coordinates.

    ``balance="reference"``: :func:`reference_balance`. With the native solver first, a
    native iterate that stalls short of ``optimal`` is returned where its gain passes
    the nominal certificate (status ``"optimal_inaccurate, certified"``); otherwise the
    next solver of the order solves the same description. Where every solver fails,
    ``rebalance`` solves once more in coordinates rebalanced on the native iterate.
    """
    robust, so = spec.robust, spec.solve
    if isinstance(balance, str):
        balance = reference_balance(plant, A_r, B, A_rho, C, unc, robust)
    data = scaled_data(plant, A_r, B, A_rho, C, unc, robust, u_scale, tau_factor, balance)
    sc, D = data[0], data[1]
    pb, bounds = sampled_problem(plant, *data, spec=spec)
    scaling = {**sc.to_dict(), "D": D.tolist(), "T_scaled": data[7], "u_scale": u_scale,
               "tau_factor": tau_factor,
               "balance": None if balance is None else [float(b) for b in balance],
               "eta_max": float(sc.kappa * ETA_MAX_SCALED)}
    what = ("the robust sampled-loop design (LMI (D7))" if robust
            else "the sampled-loop H-infinity design (LMI (D6))")
    names = solvers or (list(SAMPLED_SOLVERS) if so.solver is None else solver_list(so.solver))
    try:
        return _solve_in(plant, pb, data, bounds, scaling, spec, names, what)
    except (InaccurateSolutionError, SolverError) as exc:
        # the optimum lies far from the reference law (e.g. a gain bound far below the
        # Riccati gain): once more, with xi rebalanced on the failed native iterate's
        # diag(P~) (an exact change of coordinates)
        res = getattr(exc, "native", None)
        b2 = _balance_from(res)
        if not rebalance or b2 is None:
            raise
        nb = b2 * (np.ones(plant.nx) if balance is None else np.asarray(balance))
        sol = _solve_once(plant, A_r, B, A_rho, C, unc, spec, u_scale=u_scale,
                          tau_factor=tau_factor, balance=nb, solvers=solvers,
                          rebalance=False)
        sol.outcome.messages.insert(0, f"{exc.args[0][:300]}; solved again with xi rebalanced "
                                       "on the failed native iterate's diag(P~)")
        return sol


def _balance_from(res) -> np.ndarray | None:
    """Powers of two ``b`` with ``diag(P~) / b^2 = O(1)`` from a failed native iterate
    (``None`` when there is none, it is not positive, or it is balanced already)."""
    if res is None or res.values is None or "P" not in res.values:
        return None
    d = np.diag(np.asarray(res.values["P"], dtype=float))
    if not (np.all(np.isfinite(d)) and np.all(d > 0)):
        return None
    b = 2.0 ** np.round(np.log2(np.sqrt(d / np.median(d))))
    return None if np.all(b == 1.0) else b


def _solve_in(plant: AugmentedPlant, pb, data, bounds: dict[str, Any], scaling: dict[str, Any],
              spec: DesignSpec, names: list[str], what: str) -> SampledSolution:
    """Solve the description ``pb`` with the solvers ``names`` in turn (native first:
    a stalled native iterate whose gain passes the certificate is the answer)."""
    robust, so = spec.robust, spec.solve
    kw = dict(tol=so.tol, what=what, default_tol={"CLARABEL": 1e-8})
    msgs: list[str] = []
    if names[0] == "NATIVE" and len(names) > 1:
        t0 = time.perf_counter()
        try:
            outcome, vals = solve_problem(pb, ["NATIVE"], **kw)
        except (InaccurateSolutionError, SolverError) as exc:
            res = getattr(exc, "native", None)
            msgs.extend(exc.args[0:1])
            if res is not None and res.values is not None and res.residuals.get(
                    "primal", math.inf) <= STALL_ACCEPT_PRIMAL:
                label = ("optimal_inaccurate" if res.status == "optimal_inaccurate"
                         else "stalled")
                out = SdpOutcome(name="NATIVE", status=f"{label}, certified",
                                 value=float(res.objective), solve_time_s=res.solve_time_s,
                                 wall_time_s=time.perf_counter() - t0,
                                 iterations=res.iterations, n_variables=pb.n_scalar(),
                                 tried=["NATIVE"], messages=[])
                try:
                    sol = _solution(plant, pb, data, res.values, out, bounds, scaling, robust)
                    failed = _passes(plant, sol, spec)
                except (np.linalg.LinAlgError, ValueError) as exc2:
                    failed = [f"{type(exc2).__name__}: {exc2}"]
                if not failed:
                    out.messages.append(
                        f"NATIVE stalled ({res.status}: relative gap "
                        f"{res.residuals.get('gap_rel', math.nan):.1e}, residuals "
                        f"{res.residuals.get('primal', math.nan):.1e} / "
                        f"{res.residuals.get('dual', math.nan):.1e}); its gain passes the "
                        "certificate (exact discrete norm <= gamma, Schur stable, bounds)")
                    return sol
                msgs.append("NATIVE's stalled iterate fails the certificate: "
                            + "; ".join(failed))
        else:
            return _solution(plant, pb, data, vals, outcome, bounds, scaling, robust)
        names = names[1:]
    outcome, vals = solve_problem(pb, names, **kw)
    outcome.messages = msgs + outcome.messages
    if msgs:
        outcome.tried = ["NATIVE", *outcome.tried]
    return _solution(plant, pb, data, vals, outcome, bounds, scaling, robust)


def solve_sampled(
    plant: AugmentedPlant,
    A_r, B, A_rho, C,
    unc=None,
    *,
    spec: DesignSpec | None = None,
    solvers: list[str] | None = None,
    **options: Any,
) -> SampledSolution:
    """Solve the sampled-loop design: minimise ``alpha gamma + beta tr(Y_r^T Y_r) - eta``
    subject to (D6) (or (D7) with ``robust``), ``P_r > eta I``, ``eta <= eta_max`` and
    the bounds.

    One solve, in coordinates balanced in closed form (:func:`reference_balance`, an
    exact change of coordinates: the certificate is computed on the returned gain in the
    original ones), by the solvers of :data:`SAMPLED_SOLVERS` in turn (docs/sampled.md).

    Parameters
    ----------
    plant
        :func:`augmented_plant` of the model.
    A_r, B, A_rho, C, unc
        The continuous model and its uncertainty (the robust design needs ``unc``).
    spec
        The options as a :class:`~hinfwalk.design.spec.DesignSpec` (its ``sampling``
        part); the keywords below (``**options``, by field name) build one or change it.
    solvers
        The solver order (default: the spec's ``solver``, else :data:`SAMPLED_SOLVERS`).

    Other Parameters
    ----------------
    robust : bool
        (D7) instead of (D6).
    alpha, beta : float
        The paper's weights; ``Y_r`` (the columns of ``r`` of ``Y = Kxi P``) plays ``U``
        and ``eta`` bounds the block of ``r`` of ``P`` from below.
    max_gain : float or None
        ``||K||_2 <= max_gain`` on the gain of ``r`` (B1', :func:`gain_bound_lmis_delta`).
    max_torque : float or array_like or None
        Per joint ``|u_i[k+1]| <= max_torque_i`` over ``xi^T P^-1 xi <= 1``.
    max_cond : float or None
        ``cond(P_r) <= max_cond`` on the block of ``r`` of ``P``.
    objective : str
        ``"paper"`` or ``"gamma"`` (minimise gamma alone).
    min_decay : float or None
        Decay rate ``sigma`` [1/s]: every pole of the sampled loop in ``|z| <= 1 - sigma T``
        (D8, same ``P``); the integral action needs it (nothing else makes the integrator
        converge: z = C r does not see it).

    Raises
    ------
    SolverError, InaccurateSolutionError, InfeasibleError
        When no solver of the order answers.
    """
    spec = DesignSpec.of(spec, options, sampled=True)
    if spec.robust and unc is None:
        raise InputError("the robust sampled design needs the model's uncertainty blocks")
    return _solve_once(plant, A_r, B, A_rho, C, unc, spec, solvers=solvers)
