"""The fixed-K robust LMI (15) stated once as a Problem, solved by both backends.

Independent routes: the statement evaluated with numbers against the block matrix of
the docstring assembled by hand; the native solver against Clarabel on the same
Problem; the bound against the closed form of a first-order loop; negative controls: a
level beyond the robust stability margin is infeasible for both, and a changed kappa
changes the statement.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from test_worstcase import _random_model

from hinfwalk.analysis.fixed_k import (
    eps_name,
    fixed_k_lmi,
    fixed_k_lmi_bound,
    fixed_k_problem,
    quadratic_stability_problem,
)
from hinfwalk.analysis.lft import scaled_loop
from hinfwalk.analysis.worstcase import UncertainLoop, uncertain_loop
from hinfwalk.design.sdp import solve_problem
from hinfwalk.errors import HinfwalkError, InfeasibleError


def _by_hand(L, kappa, P, gamma, eps):
    """The LMI of ``fixed_k_lmi``'s docstring, assembled block by block."""
    n = L.A.shape[0]
    s, p = L.Bp.shape[1], L.Cz.shape[0]
    top = L.A @ P + P @ L.A.T
    for (ws, _), e in zip(L.blocks(), eps, strict=True):
        top = top + e * L.Bw[:, ws] @ L.Bw[:, ws].T
    qs_ = [(qs, e) for (_, qs), e in zip(L.blocks(), eps, strict=True) if qs.stop > qs.start]
    k = sum(qs.stop - qs.start for qs, _ in qs_)
    Cq = np.vstack([L.Cq[qs] for qs, _ in qs_])
    Dqp = np.vstack([L.Dqp[qs] for qs, _ in qs_])
    E = np.diag(np.concatenate([np.full(qs.stop - qs.start, -e / kappa**2) for qs, e in qs_]))
    return np.block([
        [top, L.Bp, P @ L.Cz.T, P @ Cq.T],
        [L.Bp.T, -gamma * np.eye(s), np.zeros((s, p)), Dqp.T],
        [L.Cz @ P, np.zeros((p, s)), -gamma * np.eye(p), np.zeros((p, k))],
        [Cq @ P, Dqp, np.zeros((k, p)), E]]), n


def _first_order(a=2.0, mm=0.5, nn=1.5, b=1.0, c=3.0):
    return UncertainLoop(
        A=np.array([[-a]]), Bw=np.array([[mm]]), Bp=np.array([[b]]), Cq=np.array([[nn]]),
        Cz=np.array([[c]]), Dqw=np.zeros((1, 1)), Dqp=np.zeros((1, 1)), Dzw=np.zeros((1, 1)),
        Dzp=np.zeros((1, 1)), w_sizes=(1,), q_sizes=(1,))


@pytest.mark.parametrize("seed", [0, 3])
def test_statement_equals_the_block_matrix_by_hand(seed):
    m, K = _random_model(seed)
    L = uncertain_loop(m, K)
    rng = np.random.default_rng(seed)
    n = L.A.shape[0]
    G = rng.standard_normal((n, n))
    P, gamma, eps = G @ G.T + np.eye(n), 1.7, [0.3, 1.1, 2.4]
    want, _ = _by_hand(L, 0.8, P, gamma, eps)
    at = {"P": P, "gamma": gamma, **{eps_name(i): e for i, e in enumerate(eps)}}
    got = fixed_k_lmi(L, 0.8).value(at)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)
    # negative control: another kappa is another matrix
    assert np.max(np.abs(fixed_k_lmi(L, 0.9).value(at) - want)) > 1e-3


@pytest.mark.parametrize("kappa", [0.6, 1.0])
def test_first_order_bound_closed_form_both_backends(kappa):
    a, mm, nn, b, c = 2.0, 0.5, 1.5, 1.0, 3.0
    L = _first_order(a, mm, nn, b, c)
    expect = abs(b * c) / (a - abs(mm * nn) * kappa)
    # (the native solver's point meets the margin to its feasibility tolerance, ~1e-8
    # here: its answer passes the check with a margin above that)
    for solver, margin in (("native", 1e-6), ("CLARABEL", 1e-9)):
        r = fixed_k_lmi_bound(L, kappa, solver=solver, margin=margin)
        assert r["solver"].upper() == solver.upper()
        assert r["gamma"] == pytest.approx(expect, rel=1e-5)
        assert r["gamma"] >= expect * (1 - 1e-9)  # an upper bound
        assert r["lmi_margin"] < 0


def test_native_and_cvxpy_agree_on_random_loops():
    for seed in (0, 50, 75):
        m, K = _random_model(seed)
        S, _ = scaled_loop(uncertain_loop(m, K))
        pb = fixed_k_problem(S, 0.5)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            nat, _ = solve_problem(pb, "native")
            cvx, _ = solve_problem(pb, ["CLARABEL", "CVXOPT"])
        assert nat.name == "NATIVE" and cvx.name in ("CLARABEL", "CVXOPT")
        assert nat.value == pytest.approx(cvx.value, rel=1e-5)
    # where the native solver proves the LMI infeasible (a certificate), no CVXPY
    # solver answers either (the library's bound there is infinite)
    m, K = _random_model(25)
    L = uncertain_loop(m, K)
    S, _ = scaled_loop(L)
    with pytest.raises(InfeasibleError):
        solve_problem(fixed_k_problem(S, 0.5), "native")
    with warnings.catch_warnings(), pytest.raises(HinfwalkError):
        warnings.simplefilter("ignore")
        solve_problem(fixed_k_problem(S, 0.5), ["CLARABEL", "CVXOPT"])


def test_beyond_the_stability_margin_both_backends_fail():
    # margin a / |m n| = 2.667: at kappa = 3 no P exists, for either backend
    S, _ = scaled_loop(_first_order())
    with pytest.raises(InfeasibleError, match="certificate"):
        solve_problem(fixed_k_problem(S, 3.0), "native")
    with warnings.catch_warnings(), pytest.raises(HinfwalkError):
        warnings.simplefilter("ignore")
        solve_problem(fixed_k_problem(S, 3.0), "CLARABEL")
    from hinfwalk.analysis.fixed_k import quadratically_stable

    assert quadratically_stable(S, 2.5, solver="native")
    assert not quadratically_stable(S, 3.0, solver="native")
    assert quadratic_stability_problem(S, 2.5).lmis[0].dim == 2  # x and q rows only


def test_feasibility_with_the_level_as_a_parameter_equals_a_fresh_problem():
    # the bisection's problem compiled once with gamma a CVXPY parameter answers at each
    # level what the problem written at that level answers (the same data, the same t);
    # negative control: another level gives another t
    import cvxpy as cp

    from hinfwalk.analysis.fixed_k import fixed_k_feasibility_problem
    from hinfwalk.design.backends.cvxpy_backend import to_cvxpy

    S, _ = scaled_loop(_first_order())
    level = cp.Parameter(name="gamma")
    prob, vs = to_cvxpy(fixed_k_feasibility_problem(S, 1.0), given={"gamma": level})
    assert "gamma" not in vs and prob.is_dpp()
    ts = []
    for g in (1.5, 3.0, 6.0):
        level.value = g
        fresh, fvs = to_cvxpy(fixed_k_feasibility_problem(S, 1.0, g))
        prob.solve(solver="CLARABEL")
        fresh.solve(solver="CLARABEL")
        assert vs["t"].value == pytest.approx(fvs["t"].value, rel=1e-9, abs=1e-12)
        ts.append(float(vs["t"].value))
    assert len({round(t, 6) for t in ts}) == 3
