"""Theorem 1 with ``K`` fixed: the upper bound of the worst case by LMI (15) written on
the loop's matrices, and the robust quadratic stability test (its stability part).

The LMI is stated once, as data (:func:`fixed_k_lmi`, a
:class:`~hinfwalk.design.problem.Lmi`), and its problems as
:class:`~hinfwalk.design.problem.Problem` (:func:`fixed_k_problem`,
:func:`fixed_k_feasibility_problem`, :func:`quadratic_stability_problem`): every
backend of :func:`hinfwalk.design.sdp.solve_problem` solves them (CVXPY's solvers through
:func:`~hinfwalk.design.backends.cvxpy_backend.to_cvxpy`, and the native solver), and
the a-posteriori check evaluates the same statement with numbers (:meth:`Lmi.value`).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from hinfwalk.analysis.lft import (
    UncertainLoop,
    equalize_channels,
    scaled_loop,
)
from hinfwalk.design.problem import Lmi, Problem
from hinfwalk.lti.norms import hinf_norm_peak

__all__ = ["balanced_discrete_loop", "eps_name", "fixed_k_delta_lmi", "fixed_k_delta_problem",
           "fixed_k_feasibility_problem", "fixed_k_lmi", "fixed_k_lmi_bound",
           "fixed_k_problem", "quadratic_stability_problem"]

#: The group of the fixed-K problems' LMIs (the name an infeasibility message gives).
GROUP = "fixed_k"


def eps_name(i: int) -> str:
    """The name of the Young scalar ``eps_i`` of block ``i`` in the problems below."""
    return f"eps{i}"


# ----------------------------------------------------------------------------------------
# Upper bound 1: Theorem 1 with K fixed (an SDP)
# ----------------------------------------------------------------------------------------


def fixed_k_lmi(L: UncertainLoop, kappa: float, *, performance: bool = True,
                gamma: float | None = None, slack: str | None = None,
                margin: float = 0.0) -> Lmi:
    """LMI (15) with ``U = K P`` written on the loop's matrices (``F < 0``).

    Rows/columns: ``x``, ``rho``, ``z``, then one group ``q_i`` per block::

        [ A P + P A^T + sum_i eps_i Bw_i Bw_i^T   Bp       P Cz^T   P Cq_i^T          ]
        [ Bp^T                                   -gamma I  0        Dqp_i^T           ]
        [ Cz P                                    0       -gamma I  0                 ]
        [ Cq_i P                                  Dqp_i    0        -eps_i / kappa^2 I]

    For (10) ``Cq_1 = N1``, ``Cq_2 = N2 K``, ``Dqp_3 = N3``: exactly (15) with ``U = K P``
    and the blocks ``N_i`` scaled by ``kappa``. With ``performance=False`` only the ``x`` and
    the ``q_i`` with ``Cq_i != 0`` rows remain (robust quadratic stability).

    Parameters
    ----------
    L
        The loop (continuous).
    kappa
        The uncertainty level ``||F_i|| <= kappa``.
    performance
        Keep the ``rho`` and ``z`` rows (the bound on the norm) or not (stability).
    gamma
        A fixed level instead of the variable ``"gamma"``.
    slack
        A scalar variable ``t`` added as ``t I`` (feasibility of largest margin).
    margin
        The margin of the strict inequality (``F <= -margin I``).

    Returns
    -------
    Lmi
        Over the variables ``"P"`` (symmetric), ``"gamma"`` (unless fixed) and
        ``eps_name(i)`` per block.
    """
    n = L.A.shape[0]
    eye = np.eye(n)
    blocks = list(L.blocks())
    blocks_q = [(qs, i) for i, (_, qs) in enumerate(blocks)
                if qs.stop > qs.start and (performance or np.any(L.Cq[qs]))]
    sizes_q = [qs.stop - qs.start for qs, _ in blocks_q]
    if performance:
        s, p = L.Bp.shape[1], L.Cz.shape[0]
        sizes, first = [n, s, p] + sizes_q, 3
    else:
        sizes, first = [n] + sizes_q, 1
    lm = Lmi("(15) with U = K P", sizes, "<<", margin, GROUP)
    lm.mat(0, 0, "P", L.A, eye, he=True)
    for i, (ws, _) in enumerate(blocks):
        Bi = L.Bw[:, ws]
        if Bi.size:
            lm.scalar(0, 0, eps_name(i), Bi @ Bi.T)
    if performance:
        lm.const(0, 1, L.Bp)
        lm.mat(0, 2, "P", eye, L.Cz.T)
        for b, k in ((1, s), (2, p)):
            if gamma is None:
                lm.scalar(b, b, "gamma", -np.eye(k))
            else:
                lm.const(b, b, -float(gamma) * np.eye(k))
    for j, (qs, i) in enumerate(blocks_q):
        r, k = first + j, qs.stop - qs.start
        lm.mat(0, r, "P", eye, L.Cq[qs].T)
        if performance:
            lm.const(1, r, L.Dqp[qs].T)
        lm.scalar(r, r, eps_name(i), -np.eye(k) / kappa**2)
    if slack is not None:
        for b, k in enumerate(sizes):
            lm.scalar(b, b, slack, np.eye(k))
    return lm


def fixed_k_delta_lmi(L: UncertainLoop, kappa: float, *, margin: float = 0.0) -> Lmi:
    """The fixed-K robust LMI of a discrete loop (a sampled law), in delta form (``F < 0``).

    The discrete loop ``x[k+1] = A x + Bw w + Bp rho`` of period ``T = L.dt`` is written
    as ``x[k+1] = x + T (A_d x + Bw_d w + Bp_d rho)`` (``A_d = (A - I)/T``,
    ``Bw_d = Bw / T``, ``Bp_d = Bp / T``, as the sampled design's (D5)). With
    ``V = x^T P x`` and one Young scalar ``eps_i`` per block (``||w_i|| <= kappa ||q_i||``),
    the dissipation ``(V(x[k+1]) - V(x)) / T + sum_i eps_i (kappa^2 ||q_i||^2 -
    ||w_i||^2) + ||z||^2 / gamma - gamma ||rho||^2 < 0`` is, by Schur complements, the
    LMI on the rows ``x, w, rho, x', q, z``::

        [ He(P A_d)   P Bw_d    P Bp_d    sqrt(T) A_d^T P    kappa Cq^T E    Cz^T  ]
        [ .           -E_w      0         sqrt(T) Bw_d^T P   kappa Dqw^T E   Dzw^T ]
        [ .           .         -gamma I  sqrt(T) Bp_d^T P   kappa Dqp^T E   Dzp^T ]
        [ .           .         .         -P                 0               0     ]
        [ .           .         .         .                  -E              0     ]
        [ .           .         .         .                  .               -gamma I ]

    (``E = diag(eps_i I)`` on the ``q`` rows, ``E_w`` on the ``w`` rows). Feasible:
    every realization ``||F_i|| <= kappa`` is Schur stable with ``||G_F||_inf < gamma``
    (the discrete Bounded-Real Lemma of the ``F``-closed loop); ``T -> 0`` gives the
    continuous primal form of (15). The delta form keeps the LMI's entries of order one
    at fast rates, where ``A^T P A - P`` would cancel.

    Returns
    -------
    Lmi
        Over ``"P"``, ``"gamma"`` and ``eps_name(i)`` per block.
    """
    n, T = L.A.shape[0], float(L.dt)
    eye = np.eye(n)
    Ad, Bwd, Bpd = (L.A - eye) / T, L.Bw / T, L.Bp / T
    nw, s = L.Bw.shape[1], L.Bp.shape[1]
    nq, p = L.Cq.shape[0], L.Cz.shape[0]
    rt = math.sqrt(T)
    lm = Lmi("(15) on the sampled loop, delta form", [n, nw, s, n, nq, p], "<<", margin, GROUP)
    lm.mat(0, 0, "P", eye, Ad, he=True)
    lm.mat(0, 1, "P", eye, Bwd)
    lm.mat(0, 2, "P", eye, Bpd)
    lm.mat(0, 3, "P", rt * Ad.T, eye)
    lm.mat(1, 3, "P", rt * Bwd.T, eye)
    lm.mat(2, 3, "P", rt * Bpd.T, eye)
    lm.mat(3, 3, "P", -eye, eye)
    lm.scalar(2, 2, "gamma", -np.eye(s))
    lm.scalar(5, 5, "gamma", -np.eye(p))
    for i, (ws, qs) in enumerate(L.blocks()):
        sel_w = np.zeros((nw, nw))
        sel_w[ws, ws] = np.eye(ws.stop - ws.start)
        sel_q = np.zeros((nq, nq))
        sel_q[qs, qs] = np.eye(qs.stop - qs.start)
        if ws.stop > ws.start:
            lm.scalar(1, 1, eps_name(i), -sel_w)
        if qs.stop > qs.start:
            lm.scalar(4, 4, eps_name(i), -sel_q)
            lm.scalar(0, 4, eps_name(i), kappa * L.Cq.T @ sel_q)
            lm.scalar(1, 4, eps_name(i), kappa * L.Dqw.T @ sel_q)
            lm.scalar(2, 4, eps_name(i), kappa * L.Dqp.T @ sel_q)
    lm.const(0, 5, L.Cz.T)
    lm.const(1, 5, L.Dzw.T)
    lm.const(2, 5, L.Dzp.T)
    return lm


def balanced_discrete_loop(L: UncertainLoop) -> UncertainLoop:
    """A discrete loop with the same realizations' norms, better scaled for an SDP.

    Three changes that leave every realization's norm as it is: where the nominal loop is
    Schur stable, the state similarity ``x = R^-T x~`` with ``X = R R^T`` the solution of
    ``A^T X A - X + Cs^T Cs + delta I = 0`` (``Cs = [Cq; Cz]``), so that the Lyapunov
    variable of the nominal loop is near ``I`` (the held torque's states otherwise sit at
    scales 1e6 apart from ``r``'s); a diagonal similarity balancing the delta form
    ``((A - I)/T, Bw/T, Bp/T)`` (:func:`hinfwalk.lti.norms.balance_states`); per block
    ``w_i -> c w_i``, ``q_i -> q_i / c`` with the two channels of equal size.
    """
    import scipy.linalg as sla

    from hinfwalk.lti.norms import balance_states

    n, T = L.A.shape[0], float(L.dt)
    A, Bw, Bp, Cq, Cz = L.A, L.Bw, L.Bp, L.Cq, L.Cz
    if np.max(np.abs(np.linalg.eigvals(A))) < 1.0:
        Cs = np.vstack([Cq, Cz])
        Q = Cs.T @ Cs
        Q = Q + 1e-6 * max(float(np.trace(Q)) / n, 1e-300) * np.eye(n)
        try:
            R = np.linalg.cholesky(sla.solve_discrete_lyapunov(A.T, Q))
            Ti, Tm = R.T, np.linalg.inv(R.T)
            A, Bw, Bp, Cq, Cz = Ti @ A @ Tm, Ti @ Bw, Ti @ Bp, Cq @ Tm, Cz @ Tm
        except np.linalg.LinAlgError:
            pass  # (the diagonal balancing alone)
    t = balance_states((A - np.eye(n)) / T, np.hstack([Bw, Bp]) / T, np.vstack([Cq, Cz]))
    A = A / t[:, None] * t[None, :]
    Bw, Bp = Bw / t[:, None], Bp / t[:, None]
    Cq, Cz = Cq * t[None, :], Cz * t[None, :]
    Dqp, Dqw, Dzw = L.Dqp.copy(), L.Dqw.copy(), L.Dzw.copy()
    equalize_channels(L, Bw, Cq, Dqp, Dqw, Dzw)
    return UncertainLoop(A, Bw, Bp, Cq, Cz, Dqw, Dqp, Dzw, L.Dzp.copy(), L.w_sizes,
                         L.q_sizes, L.dt)


def fixed_k_delta_problem(L: UncertainLoop, kappa: float, *, margin: float = 1e-9) -> Problem:
    """``min gamma`` s.t. :func:`fixed_k_delta_lmi` ``<= -margin I``, ``P >= margin I``,
    ``eps_i >= margin`` (a discrete loop)."""
    return _min_gamma_problem(L, fixed_k_delta_lmi(L, kappa, margin=margin),
                              "the fixed-K robust LMI (15) on the sampled loop", margin)


def _min_gamma_problem(L: UncertainLoop, lmi: Lmi, name: str, margin: float) -> Problem:
    """``min gamma`` s.t. ``lmi``, ``P >= margin I`` and ``eps_i >= margin``."""
    n = L.A.shape[0]
    pb = Problem(name)
    _variables(pb, L, gamma=True)
    pb.add(lmi)
    pb.add(Lmi("P > 0", [n], ">>", margin, GROUP).mat(0, 0, "P", np.eye(n), np.eye(n)))
    for i in range(len(L.w_sizes)):
        pb.scalar_ge({eps_name(i): 1.0}, margin, name=f"{eps_name(i)} > 0", group=GROUP)
    pb.linear = {"gamma": 1.0}
    return pb


def _variables(pb: Problem, L: UncertainLoop, *, gamma: bool) -> None:
    n = L.A.shape[0]
    pb.var("P", (n, n), "symmetric")
    if gamma:
        pb.var("gamma")
    for i in range(len(L.w_sizes)):
        pb.var(eps_name(i))


def _trace_at_most(n: int, bound: float) -> Lmi:
    """``tr P <= bound`` as a 1 x 1 LMI."""
    lm = Lmi(f"tr P <= {bound:g}", [1], ">>", 0.0, GROUP).const(0, 0, [[float(bound)]])
    eye = np.eye(n)
    for i in range(n):
        lm.mat(0, 0, "P", -eye[i:i + 1], eye[:, i:i + 1])
    return lm


def fixed_k_problem(L: UncertainLoop, kappa: float, *, margin: float = 1e-9) -> Problem:
    """``min gamma`` s.t. :func:`fixed_k_lmi` ``<= -margin I``, ``P >= margin I``,
    ``eps_i >= margin``."""
    return _min_gamma_problem(L, fixed_k_lmi(L, kappa, margin=margin),
                              "the fixed-K robust LMI (15)", margin)


def fixed_k_feasibility_problem(L: UncertainLoop, kappa: float,
                                gamma: float | None = None) -> Problem:
    """At the level ``gamma``: ``max t`` s.t. :func:`fixed_k_lmi` ``+ t I <= 0``,
    ``P >= t I``, ``tr P <= n``, ``t <= 1``, ``eps_i >= 0`` (``t > 0``: ``gamma`` is
    feasible, with margin ``t``). ``gamma=None`` keeps the variable ``"gamma"`` (a
    caller that fixes it otherwise)."""
    n = L.A.shape[0]
    at = "" if gamma is None else f" at gamma = {gamma:g}"
    pb = Problem(f"the fixed-K robust LMI (15){at}")
    _variables(pb, L, gamma=gamma is None)
    pb.var("t")
    pb.add(fixed_k_lmi(L, kappa, gamma=gamma, slack="t"))
    pb.add(Lmi("P >= t I", [n], ">>", 0.0, GROUP).mat(0, 0, "P", np.eye(n), np.eye(n))
           .scalar(0, 0, "t", -np.eye(n)))
    pb.add(_trace_at_most(n, n))
    pb.scalar_ge({"t": -1.0}, -1.0, name="t <= 1", group=GROUP)
    for i in range(len(L.w_sizes)):
        pb.scalar_ge({eps_name(i): 1.0}, 0.0, name=f"{eps_name(i)} >= 0", group=GROUP)
    pb.linear = {"t": -1.0}
    return pb


def quadratic_stability_problem(L: UncertainLoop, kappa: float, *,
                                margin: float = 1e-7) -> Problem:
    """Feasibility of the stability part of :func:`fixed_k_lmi` (``performance=False``)
    ``<= -margin I`` with ``P >= margin I``, ``tr P <= 1e3 n``, ``eps_i >= 0``."""
    n = L.A.shape[0]
    pb = Problem("the robust stability LMI")
    _variables(pb, L, gamma=False)
    pb.add(fixed_k_lmi(L, kappa, performance=False, margin=margin))
    pb.add(Lmi("P > 0", [n], ">>", margin, GROUP).mat(0, 0, "P", np.eye(n), np.eye(n)))
    pb.add(_trace_at_most(n, 1e3 * n))
    for i in range(len(L.w_sizes)):
        pb.scalar_ge({eps_name(i): 1.0}, 0.0, name=f"{eps_name(i)} >= 0", group=GROUP)
    return pb


def _lmi_at(lm: Lmi, values: dict[str, Any], n_eps: int, gamma: float | None = None
            ) -> tuple[bool, float, float, list[float]]:
    """The a-posteriori check of a point: ``(ok, gamma, largest eigenvalue of F, eps)``,
    ``ok`` where ``F < 0``, ``P > 0`` and every ``eps_i > 0``."""
    Pv = np.array(values["P"], dtype=float)
    ev = [float(values[eps_name(i)]) for i in range(n_eps)]
    gv = float(values["gamma"]) if gamma is None else float(gamma)
    at = {"P": Pv, "gamma": gv, **{eps_name(i): e for i, e in enumerate(ev)}}
    Mv = lm.value(at)
    top = float(np.max(np.linalg.eigvalsh((Mv + Mv.T) / 2)))
    ok = top < 0 and float(np.min(np.linalg.eigvalsh(Pv))) > 0 and min(ev, default=1.0) > 0
    return ok, gv, top, ev


def fixed_k_lmi_bound(L: UncertainLoop, kappa: float = 1.0, *, solver=None,
                      margin: float = 1e-9, bisection_rtol: float = 1e-4,
                      delta_form: bool = False) -> dict[str, Any]:
    """Upper bound of Theorem 1 with ``K`` fixed: :func:`fixed_k_problem` solved through
    :func:`hinfwalk.design.sdp.solve_problem` (default Clarabel, then CVXOPT; any name it
    takes, ``"native"`` included).

    The state is balanced and time-scaled first (a similarity and ``s -> a s``, which
    leave every ``||G_F||_inf`` unchanged). The answer is checked a posteriori: the
    LMI (:func:`fixed_k_lmi`) evaluated at the returned point must be negative definite
    (its largest eigenvalue is reported). When no solver's minimum passes that check,
    ``gamma`` is found by bisection (to ``bisection_rtol``) on
    :func:`fixed_k_feasibility_problem`, each answer verified.

    A discrete loop is bounded with ``delta_form=True`` only (:func:`fixed_k_delta_problem`
    on :func:`balanced_discrete_loop`, no bisection); otherwise it is reported as not
    applicable (``gamma`` NaN).

    Returns
    -------
    dict
        ``gamma`` (``inf`` if the LMI is infeasible or the solver fails), ``status``,
        ``solver``, ``lmi_margin``, ``eps``, ``message``.
    """
    from hinfwalk.design.backends.cvxpy_backend import to_cvxpy
    from hinfwalk.design.backends.cvxpy_backend import values as cp_values
    from hinfwalk.design.sdp import solve_problem
    from hinfwalk.errors import HinfwalkError

    if np.any(L.Dqw) or np.any(L.Dzw):
        return {"gamma": math.nan, "status": "not applicable (Dqw or Dzw nonzero)",
                "solver": None, "lmi_margin": math.nan, "eps": [], "message": ""}
    if L.discrete and not delta_form:
        return {"gamma": math.nan, "status": "not applicable (discrete loop)", "solver": None,
                "lmi_margin": math.nan, "eps": [],
                "message": "the LMI (15) is continuous-time (delta_form=True: its delta form)"}
    if L.discrete:
        S = balanced_discrete_loop(L)
        pb = fixed_k_delta_problem(S, kappa, margin=margin)
    else:
        S, _ = scaled_loop(L)
        pb = fixed_k_problem(S, kappa, margin=margin)
    ne = len(S.w_sizes)
    lmi = pb.lmis[0]

    messages = []
    try:
        out, vals = solve_problem(pb, solver or ["CLARABEL", "CVXOPT"], what=pb.name)
        ok, gv, lm, ev = _lmi_at(lmi, vals, ne)
        if ok:
            return {"gamma": gv, "status": out.status, "solver": out.name, "lmi_margin": lm,
                    "eps": ev, "message": ""}
        messages.append(f"{out.name}: the returned LMI is not negative definite ({lm:.3e})")
    except HinfwalkError as exc:
        messages.append(str(exc))
    # the bound needs no solver status, only a verified point: retry with each solver's
    # own defaults and keep the best answer that passes the a-posteriori check
    prob, vs = to_cvxpy(pb)
    best = None
    estimates: list[float] = []
    for name in (solver if isinstance(solver, (list, tuple)) else
                 [solver] if solver else ["CVXOPT", "CLARABEL"]):
        if str(name).upper() == "NATIVE":
            continue  # (answered above with its own status policy)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the answer is verified below instead
                prob.solve(solver=name)
        except Exception as exc:  # noqa: BLE001 - any solver failure is only a message
            messages.append(f"{name}: {type(exc).__name__}")
            continue
        if vs["P"].value is None or vs["gamma"].value is None:
            messages.append(f"{name}: {prob.status}")
            continue
        ok, gv, lm, ev = _lmi_at(lmi, cp_values(vs), ne)
        if ok and (best is None or gv < best["gamma"]):
            best = {"gamma": gv, "status": f"{prob.status} (verified a posteriori)",
                    "solver": name, "lmi_margin": lm, "eps": ev, "message": "; ".join(messages)}
        elif not ok:
            messages.append(f"{name}: {prob.status}, LMI not verified ({lm:.3e})")
            estimates.append(gv)
    if best is not None:
        return best
    if L.discrete:  # (the bisection below is written for the continuous LMI)
        return {"gamma": math.inf, "status": "failed", "solver": None, "lmi_margin": math.nan,
                "eps": [], "message": "; ".join(messages)}
    # near the optimum the feasible set is thin and the solvers' estimates are unreliable
    # (a reported gamma can lie below the attained lower bound): bisection on gamma
    # with the feasibility problem of largest margin t, each answer verified. The nominal
    # norm (F = 0 is admissible) is a level no feasible gamma is below.

    # the feasibility problem at every level is one CVXPY problem with the level as a
    # parameter, one copy per solver (CVXPY keeps the compiled form of the last solver
    # only): compiled once each instead of at every level; the same LMI, the same data
    import cvxpy as cp

    level_ = cp.Parameter(name="gamma")
    fixed = fixed_k_feasibility_problem(S, kappa)  # with "gamma", given as the parameter
    compiled: dict[str, tuple[Any, dict[str, Any]]] = {}

    def feasible(level: float):
        level_.value = float(level)
        for name in ("CLARABEL", "CVXOPT"):
            if name not in compiled:
                compiled[name] = to_cvxpy(fixed, given={"gamma": level_})
            fprob, fvs = compiled[name]
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    fprob.solve(solver=name)
            except Exception:  # noqa: BLE001 - try the next solver
                continue
            t = fvs["t"].value
            if fvs["P"].value is None or t is None or not t > 0:
                continue
            ok, gv, lm, ev = _lmi_at(lmi, cp_values(fvs), ne, gamma=level)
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


def quadratically_stable(S: UncertainLoop, kappa: float, solver=None) -> bool:
    """Whether :func:`quadratic_stability_problem` has a point that passes the
    a-posteriori check (``F < 0``, ``P > 0`` evaluated with numbers)."""
    from hinfwalk.design.sdp import solve_problem
    from hinfwalk.errors import HinfwalkError

    pb = quadratic_stability_problem(S, kappa)
    try:
        _, vals = solve_problem(pb, solver or ["CLARABEL", "CVXOPT"], what=pb.name)
    except HinfwalkError:
        return False
    at = {"P": np.array(vals["P"], dtype=float),
          **{eps_name(i): float(vals[eps_name(i)]) for i in range(len(S.w_sizes))}}
    Mv = pb.lmis[0].value(at)
    return bool(np.max(np.linalg.eigvalsh((Mv + Mv.T) / 2)) < 0
                and np.min(np.linalg.eigvalsh(at["P"])) > 0)
