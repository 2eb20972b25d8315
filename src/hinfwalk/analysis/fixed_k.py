"""Theorem 1 with ``K`` fixed: the upper bound of the worst case by LMI (15) written on
the loop's matrices, and the robust quadratic stability test (its stability part)."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from hinfwalk.analysis.lft import (
    UncertainLoop,
    _scaled_loop,
)
from hinfwalk.lti.norms import hinf_norm_peak

# ----------------------------------------------------------------------------------------
# Upper bound 1: Theorem 1 with K fixed (an SDP)
# ----------------------------------------------------------------------------------------


def _young_lmi(L: UncertainLoop, kappa: float, P, gamma, eps, *, performance: bool = True):
    """LMI (15) with ``U = K P`` written on the loop's matrices (must be ``< 0``).

    Rows/columns: ``x``, ``rho``, ``z``, then one group ``q_i`` per block::

        [ A P + P A^T + sum_i eps_i Bw_i Bw_i^T   Bp       P Cz^T   P Cq_i^T          ]
        [ Bp^T                                   -gamma I  0        Dqp_i^T           ]
        [ Cz P                                    0       -gamma I  0                 ]
        [ Cq_i P                                  Dqp_i    0        -eps_i / kappa^2 I]

    For (10) ``Cq_1 = N1``, ``Cq_2 = N2 K``, ``Dqp_3 = N3``: exactly (15) with ``U = K P``
    and the blocks ``N_i`` scaled by ``kappa``. With ``performance=False`` only the ``x`` and
    the ``q_i`` with ``Cq_i != 0`` rows remain (robust quadratic stability).
    """
    from hinfwalk.design.lmi import bmat

    n = L.A.shape[0]
    rows = []
    Pi = L.A @ P + P @ L.A.T
    for (ws, _), e in zip(L.blocks(), eps, strict=True):
        Bi = L.Bw[:, ws]
        if Bi.size:
            Pi = Pi + e * (Bi @ Bi.T)
    blocks_q = [(qs, e) for (_, qs), e in zip(L.blocks(), eps, strict=True)
                if qs.stop > qs.start and (performance or np.any(L.Cq[qs]))]
    if performance:
        s, p = L.Bp.shape[1], L.Cz.shape[0]
        head = [[Pi, L.Bp, P @ L.Cz.T], [L.Bp.T, -gamma * np.eye(s), np.zeros((s, p))],
                [L.Cz @ P, np.zeros((p, s)), -gamma * np.eye(p)]]
        for qs, _ in blocks_q:
            head[0].append(P @ L.Cq[qs].T)
            head[1].append(L.Dqp[qs].T)
            head[2].append(np.zeros((p, qs.stop - qs.start)))
        rows = head
        for j, (qs, e) in enumerate(blocks_q):
            k = qs.stop - qs.start
            row = [L.Cq[qs] @ P, L.Dqp[qs], np.zeros((k, p))]
            for jj, (qs2, _) in enumerate(blocks_q):
                kk = qs2.stop - qs2.start
                row.append(-(e / kappa**2) * np.eye(k) if jj == j else np.zeros((k, kk)))
            rows.append(row)
    else:
        rows = [[Pi] + [P @ L.Cq[qs].T for qs, _ in blocks_q]]
        for j, (qs, e) in enumerate(blocks_q):
            k = qs.stop - qs.start
            row = [L.Cq[qs] @ P]
            for jj, (qs2, _) in enumerate(blocks_q):
                kk = qs2.stop - qs2.start
                row.append(-(e / kappa**2) * np.eye(k) if jj == j else np.zeros((k, kk)))
            rows.append(row)
    del n
    return bmat(rows)


def fixed_k_lmi_bound(L: UncertainLoop, kappa: float = 1.0, *, solver=None,
                      margin: float = 1e-9, bisection_rtol: float = 1e-4) -> dict[str, Any]:
    """Upper bound of Theorem 1 with ``K`` fixed: ``min gamma`` s.t. the LMI of
    :func:`_young_lmi` ``< 0``, ``P > 0``, ``eps_i > 0`` (CVXPY, through
    :func:`hinfwalk.design.sdp.solve_sdp`).

    The state is balanced and time-scaled first (a similarity and ``s -> a s``, which
    leave every ``||G_F||_inf`` unchanged). The answer is checked a posteriori: the
    returned LMI value must be negative definite (its largest eigenvalue is reported). When
    no solver's minimum passes that check, ``gamma`` is found by bisection (to
    ``bisection_rtol``) on feasibility problems of largest margin, each verified.

    Returns
    -------
    dict
        ``gamma`` (``inf`` if the LMI is infeasible or the solver fails), ``status``,
        ``solver``, ``lmi_margin``, ``eps``, ``message``.
    """
    import cvxpy as cp

    from hinfwalk.design.sdp import solve_sdp
    from hinfwalk.errors import HinfwalkError

    if L.discrete:
        return {"gamma": math.nan, "status": "not applicable (discrete loop)", "solver": None,
                "lmi_margin": math.nan, "eps": [], "message": "the LMI (15) is continuous-time"}
    if np.any(L.Dqw) or np.any(L.Dzw):
        return {"gamma": math.nan, "status": "not applicable (Dqw or Dzw nonzero)",
                "solver": None, "lmi_margin": math.nan, "eps": [], "message": ""}
    S, _ = _scaled_loop(L)
    n = S.A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    g = cp.Variable()
    eps = [cp.Variable() for _ in S.w_sizes]
    M = _young_lmi(S, kappa, P, g, eps)
    k = M.shape[0]
    cons = [(M + M.T) / 2 << -margin * np.eye(k), P >> margin * np.eye(n)]
    cons += [e >= margin for e in eps]
    prob = cp.Problem(cp.Minimize(g), cons)

    def check():
        Pv = np.array(P.value)
        ev = [float(e.value) for e in eps]
        gv = float(g.value)
        Mv = _young_lmi(S, kappa, Pv, gv, ev)
        lm = float(np.max(np.linalg.eigvalsh((Mv + Mv.T) / 2)))
        ok = lm < 0 and float(np.min(np.linalg.eigvalsh(Pv))) > 0 and min(ev) > 0
        return ok, gv, lm, ev

    messages = []
    try:
        out = solve_sdp(prob, solver or ["CLARABEL", "CVXOPT"],
                        what="the fixed-K robust LMI (15)")
        ok, gv, lm, ev = check()
        if ok:
            return {"gamma": gv, "status": out.status, "solver": out.name, "lmi_margin": lm,
                    "eps": ev, "message": ""}
        messages.append(f"{out.name}: the returned LMI is not negative definite ({lm:.3e})")
    except HinfwalkError as exc:
        messages.append(str(exc))
    # the bound needs no solver status, only a verified point: retry with each solver's
    # own defaults and keep the best answer that passes the a-posteriori check
    best = None
    estimates: list[float] = []
    for name in (solver if isinstance(solver, (list, tuple)) else
                 [solver] if solver else ["CVXOPT", "CLARABEL"]):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the answer is verified below instead
                prob.solve(solver=name)
        except Exception as exc:  # noqa: BLE001 - any solver failure is only a message
            messages.append(f"{name}: {type(exc).__name__}")
            continue
        if P.value is None or g.value is None:
            messages.append(f"{name}: {prob.status}")
            continue
        ok, gv, lm, ev = check()
        if ok and (best is None or gv < best["gamma"]):
            best = {"gamma": gv, "status": f"{prob.status} (verified a posteriori)",
                    "solver": name, "lmi_margin": lm, "eps": ev, "message": "; ".join(messages)}
        elif not ok:
            messages.append(f"{name}: {prob.status}, LMI not verified ({lm:.3e})")
            estimates.append(gv)
    if best is not None:
        return best
    # near the optimum the feasible set is thin and the solvers' estimates are unreliable
    # (Clarabel reported 0.048 where the attained lower bound is 0.297): bisection on gamma
    # with the feasibility problem of largest margin t, each answer verified. The nominal
    # norm (F = 0 is admissible) is a level no feasible gamma is below.
    t = cp.Variable()
    gpar = cp.Parameter(nonneg=True)
    Mg = _young_lmi(S, kappa, P, gpar, eps)
    feas = cp.Problem(cp.Maximize(t), [(Mg + Mg.T) / 2 << -t * np.eye(k), P >> t * np.eye(n),
                                       cp.trace(P) <= n, t <= 1.0] + [e >= 0 for e in eps])

    def feasible(level: float):
        gpar.value = level
        for name in ("CLARABEL", "CVXOPT"):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    feas.solve(solver=name)
            except Exception:  # noqa: BLE001 - try the next solver
                continue
            if P.value is None or t.value is None or not t.value > 0:
                continue
            g.value = level
            ok, gv, lm, ev = check()
            if ok:
                return {"gamma": gv, "solver": name, "lmi_margin": lm, "eps": ev}
        return None

    lo = float(hinf_norm_peak(S.A, S.Bp, S.Cz, S.Dzp)[0])
    hi, found = 2.0 * lo, None
    for _ in range(30):
        found = feasible(hi)
        if found is not None:
            break
        lo, hi = hi, 2.0 * hi
    if found is not None:
        while hi > lo * (1.0 + bisection_rtol):
            mid = 0.5 * (lo + hi)
            r = feasible(mid)
            if r is None:
                lo = mid
            else:
                hi, found = mid, r
        return {**found, "status": f"bisection on gamma to {bisection_rtol:g} (verified "
                "a posteriori)", "message": "; ".join(messages)}
    return {"gamma": math.inf, "status": "failed", "solver": None, "lmi_margin": math.nan,
            "eps": [], "message": "; ".join(messages)}



def _quadratically_stable(S: UncertainLoop, kappa: float, solver=None) -> bool:
    import cvxpy as cp

    from hinfwalk.design.sdp import solve_sdp
    from hinfwalk.errors import HinfwalkError

    n = S.A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    eps = [cp.Variable() for _ in S.w_sizes]
    M = _young_lmi(S, kappa, P, None, eps, performance=False)
    k = M.shape[0]
    tau = 1e-7
    cons = [(M + M.T) / 2 << -tau * np.eye(k), P >> tau * np.eye(n),
            cp.trace(P) <= 1e3 * n] + [e >= 0 for e in eps]
    prob = cp.Problem(cp.Minimize(0), cons)
    try:
        solve_sdp(prob, solver or ["CLARABEL", "CVXOPT"], what="the robust stability LMI")
    except HinfwalkError:
        return False
    Mv = _young_lmi(S, kappa, np.array(P.value), None, [float(e.value) for e in eps],
                    performance=False)
    return bool(np.max(np.linalg.eigvalsh((Mv + Mv.T) / 2)) < 0
                and np.min(np.linalg.eigvalsh(np.array(P.value))) > 0)


