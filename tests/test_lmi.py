"""LMI blocks (13), (15), the Young-relaxed condition, the exact scaling, the SDP runner."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from hinfwalk.design.api import random_model
from hinfwalk.design.lmi import (
    Scaling,
    gain_bound_lmi,
    lmi13,
    lmi15,
    schur_complement,
    torque_bound_lmis,
    young_relaxed15,
)
from hinfwalk.design.sdp import count_variables, solve_sdp, solver_list, sym
from hinfwalk.errors import InaccurateSolutionError, InfeasibleError, InputError, SolverError

N, M, S, P_OUT = 6, 4, 8, 6


def _spd(rng, n):
    X = rng.normal(size=(n, n))
    return X @ X.T + 0.5 * np.eye(n)


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(7)
    model = random_model(3)
    P = _spd(rng, N)
    U = rng.normal(size=(M, N))
    gamma = 2.3
    eps = tuple(rng.uniform(0.2, 3.0, 3))
    return model, P, U, gamma, eps


def test_lmi13_symmetric_and_sized(data):
    model, P, U, gamma, _ = data
    L = lmi13(model.A_r, model.B, model.A_rho, model.C, P, U, gamma)
    assert L.shape == (N + S + P_OUT,) * 2
    np.testing.assert_allclose(L, L.T, atol=1e-12)
    # blocks against the paper's formula
    X = model.A_r @ P + model.B @ U
    np.testing.assert_allclose(L[:N, :N], X + X.T)
    np.testing.assert_allclose(L[:N, N : N + S], model.A_rho)
    np.testing.assert_allclose(L[N + S :, :N], model.C @ P)
    np.testing.assert_allclose(L[N : N + S, N : N + S], -gamma * np.eye(S))
    # the cvxpy version has the same shape and value
    Pv = cp.Variable((N, N), symmetric=True)
    Pv.value = P
    Lc = lmi13(model.A_r, model.B, model.A_rho, model.C, Pv, U, gamma)
    assert Lc.shape == L.shape
    np.testing.assert_allclose(Lc.value, L, atol=1e-10)


def test_lmi15_symmetric_and_sized(data):
    model, P, U, gamma, eps = data
    L = lmi15(model.A_r, model.B, model.A_rho, model.C, model.uncertainty, P, U, gamma, *eps)
    k = 3 + 2 + 3
    assert L.shape == (N + S + P_OUT + k,) * 2
    np.testing.assert_allclose(L, L.T, atol=1e-12)
    # (15) with all M, N = 0 reduces to (13) padded with -eps I
    z = model.uncertainty.scaled(0.0)
    z = type(z)(z.M1, 0 * z.N1, z.M2, 0 * z.N2, z.M3, 0 * z.N3)
    L0 = lmi15(model.A_r, model.B, model.A_rho, model.C, z, P, U, gamma, *eps)
    L13 = lmi13(model.A_r, model.B, model.A_rho, model.C, P, U, gamma)
    np.testing.assert_allclose(L0[: L13.shape[0], : L13.shape[0]], L13, atol=1e-12)


def test_schur_complement_of_15_is_young_relaxed_condition(data):
    """Schur complement of (15) == the proof's condition, built here independently."""
    model, P, U, gamma, (e1, e2, e3) = data
    u = model.uncertainty
    A, B, R, C = model.A_r, model.B, model.A_rho, model.C
    L = lmi15(A, B, R, C, u, P, U, gamma, e1, e2, e3)
    k0 = N + S + P_OUT
    sc = schur_complement(L, k0)
    # independent construction of Psi0 + sum eps E E^T + eps^-1 G^T G
    X = A @ P + B @ U
    top = X + X.T + e1 * u.M1 @ u.M1.T + e2 * u.M2 @ u.M2.T + e3 * u.M3 @ u.M3.T
    top += P @ u.N1.T @ u.N1 @ P / e1 + U.T @ u.N2.T @ u.N2 @ U / e2
    mid = -gamma * np.eye(S) + u.N3.T @ u.N3 / e3
    ref = np.block(
        [
            [top, R, P @ C.T],
            [R.T, mid, np.zeros((S, P_OUT))],
            [C @ P, np.zeros((P_OUT, S)), -gamma * np.eye(P_OUT)],
        ]
    )
    np.testing.assert_allclose(sc, ref, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(
        young_relaxed15(A, B, R, C, u, P, U, gamma, e1, e2, e3), ref, rtol=1e-10, atol=1e-9
    )


def test_young_relaxation_dominates_every_realization(data):
    """relaxed - Psi(F) >= 0 for random ||F_i|| <= 1: (15) < 0 implies the uncertain BRL."""
    model, P, U, gamma, eps = data
    u = model.uncertainty
    A, B, R, C = model.A_r, model.B, model.A_rho, model.C
    relaxed = young_relaxed15(A, B, R, C, u, P, U, gamma, *eps)
    rng = np.random.default_rng(1)
    for _ in range(20):
        Fs = []
        for k, l in ((3, 3), (2, 2), (3, 3)):
            F = rng.normal(size=(k, l))
            Fs.append(F / np.linalg.norm(F, 2) * rng.uniform(0.2, 1.0))
        Ai = A + u.M1 @ Fs[0] @ u.N1
        Bi = B + u.M2 @ Fs[1] @ u.N2
        Ri = R + u.M3 @ Fs[2] @ u.N3
        psi = lmi13(Ai, Bi, Ri, C, P, U, gamma)
        assert np.linalg.eigvalsh(relaxed - psi).min() >= -1e-9


def test_gain_and_torque_lmis_by_schur(data):
    _, P, U, _, _ = data
    eta = 0.7
    k_ok = np.linalg.norm(U, 2) / eta * 1.01
    k_bad = np.linalg.norm(U, 2) / eta * 0.99
    assert np.linalg.eigvalsh(gain_bound_lmi(U, eta, k_ok)).min() >= 0
    assert np.linalg.eigvalsh(gain_bound_lmi(U, eta, k_bad)).min() < 0
    K = U @ np.linalg.inv(P)
    worst = np.sqrt(np.einsum("ij,jk,ik->i", K, P, K))
    for Lt in torque_bound_lmis(U, P, worst * 1.001):
        assert np.linalg.eigvalsh(Lt).min() >= -1e-12
    mins = [np.linalg.eigvalsh(Lt).min() for Lt in torque_bound_lmis(U, P, worst * 0.999)]
    assert max(mins) < 0


@pytest.mark.parametrize("robust", [False, True])
def test_scaling_is_an_exact_congruence(data, robust):
    """L(original data, P, U, gamma) = D L(scaled data, P~, U~, gamma~) D."""
    model, _, _, _, _ = data
    rng = np.random.default_rng(5)
    u = model.uncertainty
    sc = Scaling.for_model(model.A_r, model.B, model.A_rho, model.C, u)
    assert sc.tau != 1.0 or np.any(sc.T != 1.0)  # a non-trivial scaling
    As, Bs, Rs, Cs, us = sc.scale_data(model.A_r, model.B, model.A_rho, model.C, u)
    Ps, Us, gs = _spd(rng, N), rng.normal(size=(M, N)), 1.7
    P, U, g = sc.P_orig(Ps), sc.U_orig(Us), sc.gamma_orig(gs)
    x = 1.0 / np.sqrt(sc.tau**2 * sc.a * sc.c)
    y = x * sc.tau * sc.c
    d = [x * sc.T, y * np.ones(S), y * np.ones(P_OUT)]
    if robust:
        es = rng.uniform(0.5, 2.0, 3)
        Lo = lmi15(model.A_r, model.B, model.A_rho, model.C, u, P, U, g, *sc.eps_orig(es))
        Ls = lmi15(As, Bs, Rs, Cs, us, Ps, Us, gs, *es)
        d += [x * sc.tau * mi * np.ones(k) for mi, k in zip(sc.m, (3, 2, 3), strict=True)]
    else:
        Lo = lmi13(model.A_r, model.B, model.A_rho, model.C, P, U, g)
        Ls = lmi13(As, Bs, Rs, Cs, Ps, Us, gs)
    D = np.diag(np.concatenate(d))
    np.testing.assert_allclose(Lo, D @ Ls @ D, rtol=1e-9, atol=1e-9 * np.abs(Lo).max())
    # and K = U P^-1 maps as S K~ T^-1
    np.testing.assert_allclose(U @ np.linalg.inv(P), sc.K_orig(Us @ np.linalg.inv(Ps)),
                               rtol=1e-9)


def _small_problem():
    P = cp.Variable((6, 6), symmetric=True)
    U = cp.Variable((4, 6))
    g, eta = cp.Variable(), cp.Variable()
    model = random_model(0)
    L = lmi13(model.A_r, model.B, model.A_rho, model.C, P, U, g)
    return cp.Problem(
        cp.Minimize(g + 1e-3 * cp.sum_squares(U) - eta),
        [sym(L) << -1e-8 * np.eye(20), P >> eta * np.eye(6), eta >= 1e-8],
    )


def test_count_variables_matches_table2_convention():
    assert count_variables(_small_problem()) == 36 + 24 + 1 + 1  # = 62, Table 2


def test_solver_list_and_errors():
    assert solver_list(None) == ["NATIVE"]  # the default of the hinf / robust designs
    assert solver_list("native,clarabel") == ["NATIVE", "CLARABEL"]
    assert solver_list("clarabel, scs") == ["CLARABEL", "SCS"]
    assert solver_list(["CVXOPT"]) == ["CVXOPT"]
    with pytest.raises(InputError, match="unknown SDP solver"):
        solver_list("GUROBI")
    with pytest.raises(InputError):
        solver_list([])


def test_fallback_records_tried_and_answer():
    out = solve_sdp(_small_problem(), ["MOSEK", "CLARABEL"])
    assert out.tried == ["MOSEK", "CLARABEL"] and out.name == "CLARABEL"
    assert out.status == "optimal" and out.n_variables == 62 and out.iterations > 0
    assert any("MOSEK" in m for m in out.messages)


def test_not_installed_is_solver_error():
    with pytest.raises(SolverError, match="MOSEK not installed"):
        solve_sdp(_small_problem(), "MOSEK")


def test_inaccurate_status_is_typed():
    with pytest.raises(InaccurateSolutionError, match="inaccurate"):
        solve_sdp(_small_problem(), "SCS", extra_options={"max_iters": 10})


def test_infeasible_status_is_typed():
    x = cp.Variable(2)
    prob = cp.Problem(cp.Minimize(cp.sum(x)), [x >= 1, x <= 0])
    with pytest.raises(InfeasibleError, match="infeasible"):
        solve_sdp(prob, "CLARABEL", hint_infeasible="loosen it")
