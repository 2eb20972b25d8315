"""Solving the sampled-loop SDP: time scales, the torque block's balance, retries.

The mirror of :mod:`hinfwalk.design.continuous.solve`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hinfwalk.design.sampled.plant import (
    AugmentedPlant,
)
from hinfwalk.design.sampled.problem import sampled_problem, scaled_data
from hinfwalk.design.sdp import SdpOutcome, solve_problem
from hinfwalk.design.spec import Bounds, DesignSpec, Weights
from hinfwalk.errors import DesignError, InputError

__all__ = [
    "SAMPLED_SOLVERS",
    "SampledSolution",
    "TAU_FACTORS",
    "solve_sampled",
]

#: Solver order of the sampled-loop SDPs when none is given: every one reads the same
#: :func:`sampled_problem`; Clarabel first, where the native solver stalls on these
#: problems, the native solver as the first fallback, CVXOPT the last (the measurements
#: behind the order are in ``docs/sampled.md``, "Solvers").
SAMPLED_SOLVERS = ("CLARABEL", "NATIVE", "CVXOPT")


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


def _solve_once(
    plant: AugmentedPlant,
    A_r, B, A_rho, C,
    unc,
    spec: DesignSpec,
    *,
    u_scale: float = 1.0,
    tau_factor: float = 1.0,
    balance: np.ndarray | None = None,
) -> SampledSolution:
    """One solve of the sampled-loop SDP in one set of scaled coordinates."""
    robust, so = spec.robust, spec.solve
    sc, D, Sv, Ads, Bds, Eds, Cs, Ts, chans = scaled_data(plant, A_r, B, A_rho, C, unc, robust,
                                                      u_scale, tau_factor, balance)
    kap = sc.kappa
    pb, bounds = sampled_problem(plant, sc, D, Sv, Ads, Bds, Eds, Cs, Ts, chans, spec=spec)
    what = ("the robust sampled-loop design (LMI (D7))" if robust
            else "the sampled-loop H-infinity design (LMI (D6))")
    outcome, vals = solve_problem(pb, list(SAMPLED_SOLVERS) if so.solver is None else so.solver,
                                  tol=so.tol, what=what, default_tol={"CLARABEL": 1e-8})
    Pv = np.asarray(vals["P"], dtype=float)
    Pv = (Pv + Pv.T) / 2
    Yv = np.asarray(vals["Y"], dtype=float)
    Ks = np.linalg.solve(Pv, Yv.T).T
    Kxi = Sv[:, None] * Ks / D[None, :]  # Kxi = S_v K~ D^-1
    Dm, Sm = np.diag(D), np.diag(Sv)
    P = kap * (Dm @ Pv @ Dm)
    Y = kap * (Sm @ Yv @ Dm)
    gs = float(vals["gamma"])
    gamma = float(sc.c / sc.a * gs)
    ev = [float(vals[f"eps{i + 1}"]) for i in range(len(chans))] if robust else None
    # the LMI margin: the very description the solver solved, evaluated with numbers
    Ls = np.asarray(pb.lmis[0].value(vals), dtype=float)
    lm = float(np.max(np.linalg.eigvalsh((Ls + Ls.T) / 2)))
    return SampledSolution(
        Kxi=Kxi, P=(P + P.T) / 2, Y=Y, gamma=gamma, eta=float(kap * float(vals["eta"])), eps=ev,
        lmi_margin_scaled=lm, cond_P_scaled=float(np.linalg.cond(Pv)), outcome=outcome,
        bounds=bounds, scaling={**sc.to_dict(), "D": D.tolist(), "T_scaled": Ts,
                                "u_scale": u_scale, "tau_factor": tau_factor,
                                "balance": (None if balance is None
                                            else [float(b) for b in balance])},
    )


#: Time-scale factors tried in turn (each an exact change of coordinates); the first is
#: the one that solved the most of the flat quadruped's problems (docs/sampled.md).
TAU_FACTORS = (8.0, 4.0, 16.0, 1.0)


def solve_sampled(
    plant: AugmentedPlant,
    A_r, B, A_rho, C,
    unc=None,
    *,
    spec: DesignSpec | None = None,
    **options: Any,
) -> SampledSolution:
    """Solve the sampled-loop design: minimise ``alpha gamma + beta tr(Y_r^T Y_r) - eta``
    subject to (D6) (or (D7) with ``robust``), ``P_r > eta I`` and the bounds.

    The SDP is solved in scaled coordinates (:func:`scaled_data`): the held torque's block is
    balanced against r's from a first solve of the nominal problem without bounds, and
    the time scale is tried from :data:`TAU_FACTORS` until a solver answers ``optimal``;
    where every solver fails at a time scale, the problem is solved once more with each
    coordinate of ``xi`` rescaled so that the failed native iterate's ``diag(P~)`` becomes
    O(1) (each is an exact change of coordinates; the certificate is computed on the
    returned gain in the original ones).

    Parameters
    ----------
    plant
        :func:`augmented_plant` of the model.
    A_r, B, A_rho, C, unc
        The continuous model and its uncertainty (the robust design needs ``unc``).
    spec
        The options as a :class:`~hinfwalk.design.spec.DesignSpec` (its ``sampling``
        part); the keywords below (``**options``, by field name) build one or change it.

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
        When every time scale fails (the last failure).
    """
    spec = DesignSpec.of(spec, options, sampled=True)
    if spec.robust and unc is None:
        raise InputError("the robust sampled design needs the model's uncertainty blocks")
    msgs: list[str] = []
    # the nominal problem without bounds, the paper's objective, the same weights and solve
    pre_spec = DesignSpec(weights=Weights(spec.weights.alpha, spec.weights.beta, "paper"),
                          bounds=Bounds(), solve=spec.solve, sampling=spec.sampling)
    u_scale = 1.0
    for tf in TAU_FACTORS:  # balance the torque block from the unbounded nominal problem
        try:
            pre = _solve_once(plant, A_r, B, A_rho, C, None, pre_spec, tau_factor=tf)
        except DesignError:
            continue
        Dp = np.asarray(pre.scaling["D"])
        Pt = pre.P / np.outer(Dp, Dp)
        n, m = plant.n, plant.m
        ratio = np.linalg.eigvalsh(Pt[n:n + m, n:n + m]).max() / max(
            np.linalg.eigvalsh(Pt[:n, :n]).max(), 1e-300)
        u_scale = float(2.0 ** np.round(np.log2(math.sqrt(ratio))))
        break
    last: Exception | None = None
    for tf in TAU_FACTORS:
        try:
            sol = _solve_once(plant, A_r, B, A_rho, C, unc, spec, u_scale=u_scale,
                              tau_factor=tf)
        except DesignError as exc:
            if type(exc) is DesignError:  # unbounded: no rescaling helps
                raise
            msgs.append(f"time scale x{tf:g}: {exc}")
            last = exc
            bal = _balance_from(getattr(exc, "native", None))
            if bal is None:
                continue
            # re-solve with each coordinate of xi rescaled so that the failed iterate's
            # diag(P~) becomes O(1) (an exact change of coordinates, docs/sampled.md)
            try:
                sol = _solve_once(plant, A_r, B, A_rho, C, unc, spec, u_scale=u_scale,
                                  tau_factor=tf, balance=bal)
            except DesignError as exc2:
                if type(exc2) is DesignError:
                    raise
                msgs.append(f"time scale x{tf:g}, balanced on diag(P~): {exc2}")
                last = exc2
                continue
            msgs.append(f"time scale x{tf:g}: re-solved with xi balanced on diag(P~) of the "
                        "failed iterate")
        sol.outcome.messages = msgs + sol.outcome.messages
        return sol
    assert last is not None
    raise type(last)(f"{last} (tried the time scales x{', x'.join(f'{t:g}' for t in TAU_FACTORS)}"
                     " of the scaled coordinates)") from None


def _balance_from(res) -> np.ndarray | None:
    """Powers of two ``b`` with ``diag(P~) / b^2 = O(1)`` from a failed native iterate
    (``None`` when there is none, it is not positive, or it is balanced already)."""
    if res is None or res.values is None or "P" not in res.values:
        return None
    d = np.diag(np.asarray(res.values["P"], dtype=float))
    if not (np.all(np.isfinite(d)) and np.all(d > 0)):
        return None
    b = 2.0 ** np.round(np.log2(np.sqrt(d)))
    return None if np.all(b == 1.0) else b
