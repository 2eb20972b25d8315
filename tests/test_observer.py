"""Tests of the observer-based baseline (hinfwalk.design.observer).

Independent routes: python-control / Slycot (``control.linfnorm``) for the exact norm,
the matrix exponential for the step response, the separation-principle closed form of
the steady state, a second realization (the (r_hat, eps) coordinates of the LMI) for the
closed loop, and the closed form of Young's remainder.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest
import scipy.linalg as sla

from hinfwalk.design import observer as ob
from hinfwalk.design.types import load_controller, save_controller
from hinfwalk.errors import InfeasibleError, InputError, NotStabilizableError
from hinfwalk.model.linear import ConstrainedLinearModel

GRID = [3.0, 10.0]  # tiny grid: the optimum of the models below lies in 1..30


def _generic(seed: int) -> ConstrainedLinearModel:
    """Random stabilizable model with the flat quadruped's shapes; A_rho (rank 6) is
    NOT in the range of B, so the compensation cannot cancel rho exactly."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 6))
    A += (0.5 - np.max(np.linalg.eigvals(A).real)) * np.eye(6)  # some unstable modes
    return ConstrainedLinearModel(f"gen{seed}", A, rng.normal(size=(6, 4)),
                                  rng.normal(size=(6, 8)), np.eye(6))


def _quadruped():
    try:
        from hinfwalk.model.flat_quadruped import flat_quadruped_model
    except ImportError as exc:  # pragma: no cover
        pytest.skip(f"flat quadruped model not available: {exc}")
    return flat_quadruped_model(uncertainty=None)


def _linf(cl) -> float:
    return float(control.linfnorm(control.ss(cl.A, cl.B, cl.C, cl.D), tol=1e-10)[0])


def _rebuild_loop(model, K, K_rho, L, feedback="estimate"):
    """The closed loop written here from the plant and observer equations of
    docs/observer.md, not by hinfwalk: plant r' = A_r r + B u + A_rho rho, observer
    r_hat' = A_r r_hat + A_rho rho_hat + B u + L_r (r - r_hat), rho_hat' = L_rho (r - r_hat),
    u = K r_hat + K_rho rho_hat (``"measured"``: K r). rho_hat stays in the row space of
    A_rho (L_rho's range), so it is carried as w_hat = V^T rho_hat with V from numpy's SVD
    (any orthonormal basis: a similarity). State [r; r_hat; w_hat], input rho, output C r."""
    A_r, B, A_rho, C = (np.asarray(x, dtype=float) for x in (model.A_r, model.B, model.A_rho,
                                                             model.C))
    n, s = A_rho.shape
    _, sv, Vt = np.linalg.svd(A_rho)
    V = Vt[: int(np.sum(sv > 1e-9 * sv[0]))].T
    q = V.shape[1]
    L_r, L_rho = L[:n], L[n:]
    np.testing.assert_allclose(V @ V.T @ L_rho, L_rho, atol=1e-9 * max(1, np.abs(L_rho).max()))
    L_w, K_w, A_w = V.T @ L_rho, K_rho @ V, A_rho @ V
    Kr, Kh = (np.zeros_like(K), K) if feedback == "estimate" else (K, np.zeros_like(K))
    A = np.block([
        [A_r + B @ Kr, B @ Kh, B @ K_w],
        [L_r + B @ Kr, A_r + B @ Kh - L_r, A_w + B @ K_w],
        [L_w, -L_w, np.zeros((q, q))],
    ])
    Bw = np.vstack([A_rho, np.zeros((n + q, s))])
    Cz = np.hstack([C, np.zeros((C.shape[0], n + q))])
    return A, Bw, Cz


def _same_loop(ctrl, model, feedback="estimate"):
    """The controller's closed loop has the transfer function and the poles of the loop
    rebuilt from its own gains (K, K_rho, L)."""
    A, Bw, Cz = _rebuild_loop(model, ctrl.K, ctrl.extra["K_rho"], ctrl.extra["L"], feedback)
    cl = ctrl.closed_loop
    for w in (0.0, 0.3, 2.0, 17.0, 300.0):
        G1 = cl.C @ np.linalg.solve(1j * w * np.eye(cl.A.shape[0]) - cl.A, cl.B)
        G2 = Cz @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, Bw)
        np.testing.assert_allclose(G1, G2, atol=1e-8 * max(1.0, np.abs(G2).max()))
    e1 = np.sort_complex(np.linalg.eigvals(cl.A))
    e2 = np.sort_complex(np.linalg.eigvals(A))
    np.testing.assert_allclose(e1, e2, rtol=1e-6, atol=1e-8 * np.abs(e2).max())
    return A, Bw, Cz


def _check_certificate(ctrl, model):
    cl = ctrl.closed_loop
    n, s = model.n_active, model.n_static
    q = ctrl.extra["n_static_estimated"]
    assert cl.A.shape == (2 * n + q, 2 * n + q) and cl.B.shape == (2 * n + q, s)
    # (not ctrl.certificate.valid: the design raises on an invalid one)
    eig = np.linalg.eigvals(_same_loop(ctrl, model)[0])
    assert np.max(eig.real) < 0
    assert ctrl.certificate.max_real_eig == pytest.approx(np.max(eig.real), rel=1e-8)
    # the guaranteed decay rate holds
    assert np.max(eig.real) <= -ctrl.options["decay_rate"] * (1 - 1e-6)
    hn = _linf(cl)  # Slycot, independent of hinfwalk.analysis.norms
    assert hn == pytest.approx(ctrl.certificate.hinf_norm, rel=1e-6)
    assert hn <= ctrl.gamma * (1 + 1e-5)
    assert ctrl.certificate.lmi_margin < 0
    assert ctrl.certificate.extra["lmi_margin_exact_brl"] < 0


def _step_final(cl, rho, t_end):
    """r(t_end) for x(0) = 0 and the constant input rho, by the matrix exponential."""
    nx = cl.A.shape[0]
    big = np.zeros((nx + 1, nx + 1))
    big[:nx, :nx] = cl.A
    big[:nx, nx] = cl.B @ rho
    x = sla.expm(big * t_end)[:nx, nx]
    return cl.C @ x


# ---------------------------------------------------------------------------- Young
def test_young_bound_is_psd_and_equals_its_square_form():
    rng = np.random.default_rng(1)
    for _ in range(20):
        k, a, b = rng.integers(1, 7, size=3)
        X = rng.normal(size=(k, a)) * rng.uniform(0.1, 10)
        Y = rng.normal(size=(k, a)) * rng.uniform(0.1, 10)
        eps = 10 ** rng.uniform(-3, 3)
        R = ob.young_bound(X, Y, eps)
        D = np.sqrt(eps) * X - Y / np.sqrt(eps)
        np.testing.assert_allclose(R, D.T @ D, atol=1e-9 * max(1.0, np.abs(R).max()))
        assert np.min(np.linalg.eigvalsh(R)) >= -1e-9 * max(1.0, np.abs(R).max())


def test_lmi_o3_schur_complement_is_exact_brl_plus_young_remainder():
    """Schur complement of (O3) over its two Young blocks = (O2) + a PSD Young remainder."""
    rng = np.random.default_rng(2)
    model = _generic(3)
    aug = ob._Aug.build(np.asarray(model.A_r), np.asarray(model.B), np.asarray(model.A_rho),
                        np.asarray(model.C))
    n, q, m = aug.n, aug.q, model.n_input
    na = n + q
    G = rng.normal(size=(n, n))
    P = G @ G.T + np.eye(n)
    H = rng.normal(size=(na, na))
    X = H @ H.T + np.eye(na)
    U, Y = rng.normal(size=(m, n)), rng.normal(size=(na, n))
    K_w, gamma, eps = rng.normal(size=(m, q)), 2.5, 0.7
    M3 = np.asarray(ob.observer_lmi(aug, P, U, X, Y, K_w, gamma, eps))
    assert np.allclose(M3, M3.T)
    M2 = ob.observer_lmi_exact(aug, P, U, X, Y, K_w, gamma)
    k = M2.shape[0]
    A11, A12, A22 = M3[:k, :k], M3[:k, k:], M3[k:, k:]
    schur = A11 - A12 @ np.linalg.solve(A22, A12.T)
    # Young: Phi = X^-1/2 [Sr^T, 0], Psi = X^-1/2 [0, Y Ca]  (docs/observer.md)
    Xih = sla.inv(sla.sqrtm(X)).real
    Phi = np.zeros((na, k))
    Psi = np.zeros((na, k))
    Phi[:, :n] = Xih @ aug.C_a.T
    Psi[:, n:n + na] = Xih @ Y @ aug.C_a
    rem = ob.young_bound(Phi, Psi, eps)
    np.testing.assert_allclose(schur, M2 + rem, atol=1e-8 * np.abs(M2).max())


def test_closed_loop_equals_the_lmi_realization():
    """[r; r_hat; w_hat] (observer_closed_loop) and (r_hat, e_r, -w_hat) of the LMI have the
    same transfer function (an independent realization)."""
    rng = np.random.default_rng(4)
    model = _generic(5)
    A_r, B, A_rho, C = (np.asarray(x) for x in (model.A_r, model.B, model.A_rho, model.C))
    n, m = B.shape
    V = ob.static_basis(A_rho)
    q = V.shape[1]
    K = rng.normal(size=(m, n))
    K_w = rng.normal(size=(m, q))
    L_r, L_w = rng.normal(size=(n, n)), rng.normal(size=(q, n))
    cl = ob.observer_closed_loop(model, K, K_w @ V.T, np.vstack([L_r, V @ L_w]))
    aug = ob._Aug.build(A_r, B, A_rho, C, V)
    L = np.vstack([L_r, L_w])
    Ao = aug.A_a - L @ aug.C_a
    R = aug.A_w + B @ K_w
    A2 = np.block([[A_r + B @ K, L_r @ aug.C_a - R @ aug.S_w], [np.zeros((n + q, n)), Ao]])
    B2 = np.vstack([np.zeros((n, A_rho.shape[1])), aug.E])
    C2 = np.hstack([C, C @ aug.C_a])
    for w in (0.0, 0.3, 2.0, 17.0):
        G1 = cl.C @ np.linalg.solve(1j * w * np.eye(cl.A.shape[0]) - cl.A, cl.B)
        G2 = C2 @ np.linalg.solve(1j * w * np.eye(A2.shape[0]) - A2, B2)
        np.testing.assert_allclose(G1, G2, atol=1e-9 * max(1.0, np.abs(G1).max()))


def test_closed_loop_rejects_unobservable_rho_gain():
    model = _generic(0)
    n, m, s = 6, 4, 8
    A_rho = np.zeros((n, s))
    A_rho[:, :5] = np.random.default_rng(0).normal(size=(n, 5))  # rank 5 < s
    model = ConstrainedLinearModel("r5", model.A_r, model.B, A_rho, model.C)
    L = np.ones((n + s, n))
    with pytest.raises(InputError, match="row space"):
        ob.observer_closed_loop(model, np.zeros((m, n)), np.zeros((m, s)), L)
    with pytest.raises(InputError, match="shape"):
        ob.observer_closed_loop(model, np.zeros((m, n + 1)), np.zeros((m, s)), L)


# ---------------------------------------------------------------------------- designs
def _mechanical(seed: int) -> ConstrainedLinearModel:
    from hinfwalk.design.api import random_model

    return random_model(seed, with_uncertainty=False)


@pytest.mark.parametrize("make,seed", [(_generic, 0), (_generic, 1), (_mechanical, 0)])
def test_design_random_certificate_and_steady_state(make, seed):
    model = make(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = ob.design_observer(model, eps_grid=GRID)
    _check_certificate(ctrl, model)
    A_r, B, A_rho = (np.asarray(x) for x in (model.A_r, model.B, model.A_rho))
    rho = np.random.default_rng(seed).normal(size=8)
    rho *= 0.412 / np.linalg.norm(rho)
    cl = ctrl.closed_loop
    dc = -cl.C @ np.linalg.solve(cl.A, cl.B) @ rho
    # separation: e -> 0, so r_ss = -(A_r + B K)^-1 (A_rho + B K_rho) rho
    r_ss = -np.linalg.solve(A_r + B @ ctrl.K, (A_rho + B @ ctrl.extra["K_rho"]) @ rho)
    np.testing.assert_allclose(dc, r_ss, atol=1e-8 * max(1.0, np.abs(r_ss).max()))
    t_end = 40.0 / ctrl.certificate.extra["decay_rate_achieved"]
    np.testing.assert_allclose(_step_final(cl, rho, t_end), dc,
                               atol=1e-6 * max(1, np.abs(dc).max()))


def test_design_flat_quadruped_compensates_rho():
    model = _quadruped()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = ob.design_observer(model, eps_grid=GRID)
    _check_certificate(ctrl, model)
    assert ctrl.method == "observer"
    assert ctrl.K.shape == (4, 6) and ctrl.extra["K_rho"].shape == (4, 8)
    # docs/observer.md's grid table, the eps = 3.16 and 10 columns: the native solver
    # solves both points (gamma rises with eps on this model), so 3 wins
    assert ctrl.extra["eps_best"] == 3.0
    assert ctrl.gamma == pytest.approx(86.99, rel=1e-3)
    assert ctrl.extra["grid"][1]["gamma"] == pytest.approx(161.7, rel=1e-3)
    rho = np.linspace(1.0, -1.0, 8)
    rho *= 0.412 / np.linalg.norm(rho)
    cl = ctrl.closed_loop
    dc = -cl.C @ np.linalg.solve(cl.A, cl.B) @ rho
    # A_rho lies in the range of B here: the compensation cancels rho exactly
    B, A_rho = np.asarray(model.B), np.asarray(model.A_rho)
    assert np.linalg.norm(A_rho - B @ np.linalg.pinv(B) @ A_rho) < 1e-8 * np.linalg.norm(A_rho)
    assert np.linalg.norm(dc) < 1e-9
    t_end = 40.0 / ctrl.certificate.extra["decay_rate_achieved"]
    assert np.linalg.norm(_step_final(cl, rho, t_end)) < 1e-7
    # CVXPY's count: P 36 + U 24 + X 81 + Y 54 + gamma + eta (q = rank A_rho = 3)
    assert ctrl.extra["n_static_estimated"] == np.linalg.matrix_rank(A_rho)
    q = ctrl.extra["n_static_estimated"]
    assert ctrl.solver.n_variables == 36 + 24 + (6 + q) ** 2 + (6 + q) * 6 + 2


def test_grid_winner_of_the_docs():
    """docs/observer.md: the eps = 10^0.75 = 5.62 point (Clarabel's winner on the default
    grid, solved alone here with the default solver, the same SDP): gamma 120.2, exact
    norm 5.67 (Slycot on the loop rebuilt from the gains), max Re -1.18, ||K||_F 328,
    ||L||_F 88.1; and docs/simulation.md: ||K||_2 328, stable at 1 kHz with one sample
    of delay (spectral radius 0.9988, the loop rebuilt by the engines'
    sampled_spectral_radius). rel 1e-2: the docs round to 3 digits."""
    from hinfwalk.simulate.nonlinear import sampled_spectral_radius

    model = _quadruped()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = ob.design_observer(model, eps_grid=[10**0.75])
    assert ctrl.gamma == pytest.approx(120.2, rel=1e-3)
    A, Bw, Cz = _same_loop(ctrl, model)
    assert float(control.linfnorm(control.ss(A, Bw, Cz, 0), tol=1e-10)[0]) == pytest.approx(
        5.67, rel=1e-2)
    assert np.linalg.eigvals(A).real.max() == pytest.approx(-1.18, rel=1e-2)
    assert np.linalg.norm(ctrl.K) == pytest.approx(328, rel=1e-2)
    assert np.linalg.norm(ctrl.K, 2) == pytest.approx(328, rel=1e-2)
    assert np.linalg.norm(ctrl.extra["L"]) == pytest.approx(88.1, rel=1e-2)
    assert sampled_spectral_radius(ctrl, model, 1000.0, 1) == pytest.approx(0.9988, abs=2e-4)


def test_grid_reporting_is_complete(tmp_path):
    model = _generic(2)
    grid = [0.1, 3.0, 10.0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = ob.design_observer(model, eps_grid=grid)
    rows = ctrl.extra["grid"]
    assert ctrl.extra["eps_grid"] == grid
    assert [r["eps"] for r in rows] == grid
    assert ctrl.solver.n_solves == len(grid)
    for r in rows:
        assert set(r) >= {"eps", "status", "gamma", "solve_time_s"}
        assert (r["gamma"] is None) == (r["status"] not in ("optimal", "certificate_failed"))
    ok = [r for r in rows if r["status"] == "optimal"]
    best = min(ok, key=lambda r: r["gamma"])
    assert ctrl.extra["eps_best"] == best["eps"]
    assert ctrl.gamma == pytest.approx(best["gamma"])
    assert ctrl.solver.solve_time_s == pytest.approx(sum(r["solve_time_s"] for r in rows))
    assert ctrl.solver.n_variables > 100
    # controller.json round trip keeps the observer gains
    save_controller(ctrl, tmp_path / "controller.json")
    back = load_controller(tmp_path)
    np.testing.assert_allclose(np.asarray(back.extra["L"]), ctrl.extra["L"])
    np.testing.assert_allclose(back.closed_loop.A, ctrl.closed_loop.A)


def test_design_through_api_dispatch():
    from hinfwalk.design.api import design

    model = _generic(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = design(model, method="observer", eps_grid=[3.0])
    assert ctrl.method == "observer"
    _check_certificate(ctrl, model)


# ---------------------------------------------------------------------------- errors
def test_bad_inputs():
    model = _generic(0)
    for bad in ([], [0.0], [-1.0], [float("nan")], "abc"):
        with pytest.raises(InputError):
            ob.design_observer(model, eps_grid=bad)
    with pytest.raises(InputError, match="unknown option"):
        ob.design_observer(model, eps_grid=[1.0], bogus=1)
    with pytest.raises(InputError):
        ob.design_observer(model, eps_grid=[1.0], alpha=-1)
    with pytest.raises(InputError):
        ob.design_observer(model, eps_grid=[1.0], compensation="nope")
    with pytest.raises(InputError):
        ob.design_observer(model, eps_grid=[1.0], solver="NOPE")
    with pytest.raises(InputError, match="A_rho is zero"):
        ob.design_observer(ConstrainedLinearModel("z", model.A_r, model.B, np.zeros((6, 8)),
                                                  model.C), eps_grid=[1.0])
    with pytest.raises(InputError):
        ob.design_observer({"A_r": 1}, eps_grid=[1.0])


def test_not_stabilizable():
    A = np.diag([1.0, 2.0, -1.0])
    B = np.array([[1.0], [0.0], [0.0]])
    model = ConstrainedLinearModel("ns", A, B, np.ones((3, 2)), np.eye(3))
    with pytest.raises(NotStabilizableError):
        ob.design_observer(model, eps_grid=[1.0])


def test_infeasible_everywhere():
    model = _generic(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(InfeasibleError):  # a decay rate no gain within cond <= 10 reaches
            ob.design_observer(model, eps_grid=[1.0], solver="CVXOPT", decay_rate=1e3,
                               max_cond=10.0)


def test_measured_feedback_variant_is_one_exact_sdp():
    """u = K y + K_rho rho_hat: LMI (O5) has no bilinear term; one SDP, no grid."""
    model = _quadruped()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = ob.design_observer(model, eps_grid=GRID)
        mea = ob.design_observer(model, eps_grid=GRID, feedback="measured")
    assert mea.certificate.lmi_margin < 0
    assert mea.solver.n_solves == 1 and mea.extra["eps_grid"] == []
    assert mea.extra["grid"][0]["eps"] is None and mea.extra["eps_best"] is None
    # the loop u = K y + K_rho rho_hat rebuilt here from the gains (a loop that fed back
    # the estimate instead would differ: checked below)
    A, Bw, Cz = _same_loop(mea, model, feedback="measured")
    with pytest.raises(AssertionError):
        _same_loop(mea, model, feedback="estimate")
    eig = np.linalg.eigvals(A)
    # the decay rate LMI (O4) guarantees, on the rebuilt loop's poles
    assert eig.real.max() <= -mea.options["decay_rate"] * (1 - 1e-6)
    norm = float(control.linfnorm(control.ss(A, Bw, Cz, 0), tol=1e-10)[0])  # Slycot
    assert norm <= mea.gamma * (1 + 1e-5)
    # without Young's relation the bound is tighter than the grid's best; docs/observer.md:
    # gamma 3.24, exact norm 1.57
    assert mea.gamma < est.gamma
    assert mea.gamma == pytest.approx(0.117, rel=1e-2) and norm == pytest.approx(0.0106,
                                                                                 rel=1e-2)


# ---------------------------------------------------------------------------- the description
def _o3_by_hand(aug, P, U, X, Y, K_w, gamma, eps, decay):
    """(O3)/(O4) written here block by block from docs/observer.md (Section 4), not from
    the description: the oracle of :func:`observer_lmi_spec`."""
    n, q = aug.n, aug.q
    na, s, p = n + q, aug.A_rho.shape[1], aug.C.shape[0]
    Z = np.zeros
    Sr, Sw, Ca = aug.C_a, aug.S_w, aug.C_a
    Pi1 = aug.A_r @ P + aug.B @ U + decay * P
    Pi2 = X @ aug.A_a - Y @ Ca + decay * X
    R = aug.A_w + aug.B @ K_w
    se = np.sqrt(eps)
    return np.block([
        [Pi1 + Pi1.T, -R @ Sw, Z((n, s)), P @ aug.C.T, se * Sr, Z((n, na))],
        [-(R @ Sw).T, Pi2 + Pi2.T, X @ aug.E, (aug.C @ Sr).T, Z((na, na)), (Y @ Ca).T],
        [Z((s, n)), (X @ aug.E).T, -gamma * np.eye(s), Z((s, p)), Z((s, na)), Z((s, na))],
        [aug.C @ P, aug.C @ Sr, Z((p, s)), -gamma * np.eye(p), Z((p, na)), Z((p, na))],
        [se * Sr.T, Z((na, na)), Z((na, s)), Z((na, p)), -X, Z((na, na))],
        [Z((na, n)), Y @ Ca, Z((na, s)), Z((na, p)), Z((na, na)), -eps * X],
    ])


def _o5_by_hand(aug, P, U, X, Y, K_w, gamma, decay):
    """(O5) written here from docs/observer.md (Section 6)."""
    n, q = aug.n, aug.q
    na, s, p = n + q, aug.A_rho.shape[1], aug.C.shape[0]
    Z = np.zeros
    Pi1 = aug.A_r @ P + aug.B @ U + decay * P
    Pi2 = X @ aug.A_a - Y @ aug.C_a + decay * X
    G = -aug.B @ K_w @ aug.S_w
    return np.block([
        [Pi1 + Pi1.T, G, aug.A_rho, P @ aug.C.T],
        [G.T, Pi2 + Pi2.T, X @ aug.E, Z((na, p))],
        [aug.A_rho.T, (X @ aug.E).T, -gamma * np.eye(s), Z((s, p))],
        [aug.C @ P, Z((p, na)), Z((p, s)), -gamma * np.eye(p)],
    ])


def _random_point(aug, m, rng):
    n, na = aug.n, aug.n + aug.q
    G, H = rng.normal(size=(n, n)), rng.normal(size=(na, na))
    return (G @ G.T + np.eye(n), rng.normal(size=(m, n)), H @ H.T + np.eye(na),
            rng.normal(size=(na, n)), rng.normal(size=(m, aug.q)), float(rng.uniform(0.5, 3)))


@pytest.mark.parametrize("seed", [0, 1])
def test_description_equals_the_lmis_written_by_hand(seed):
    """observer_lmi_spec (what both backends solve and the certificate evaluates) equals
    (O3)/(O5) assembled here from the docs, with K_w a variable or a constant and a decay."""
    rng = np.random.default_rng(seed)
    model = _generic(seed)
    aug = ob._Aug.build(*(np.asarray(x) for x in (model.A_r, model.B, model.A_rho, model.C)))
    P, U, X, Y, K_w, g = _random_point(aug, model.n_input, rng)
    vals = {"P": P, "U": U, "X": X, "Y": Y, "K_w": K_w, "gamma": g}
    eps, lam = float(rng.uniform(0.2, 20)), float(rng.uniform(0, 2))
    ref3 = _o3_by_hand(aug, P, U, X, Y, K_w, g, eps, lam)
    ref5 = _o5_by_hand(aug, P, U, X, Y, K_w, g, lam)
    tol = 1e-12 * np.abs(ref3).max()
    for kw in (None, K_w):  # K_w a decision variable, or a constant of the LMI
        M3 = ob.observer_lmi_spec(aug, eps, decay=lam, K_w=kw).value(vals)
        M5 = ob.observer_lmi_spec(aug, None, decay=lam, K_w=kw, feedback="measured").value(vals)
        np.testing.assert_allclose(M3, ref3, atol=tol)
        np.testing.assert_allclose(M5, ref5, atol=tol)
    np.testing.assert_allclose(ob.observer_lmi(aug, P, U, X, Y, K_w, g, eps, lam), ref3, atol=tol)
    np.testing.assert_allclose(ob.observer_lmi_measured(aug, P, U, X, Y, K_w, g, lam), ref5,
                               atol=tol)


def _scaled_aug(model, balance=False):
    from hinfwalk.design.scaling import Scaling

    A_r, B, A_rho, C = (np.asarray(x, dtype=float) for x in (model.A_r, model.B, model.A_rho,
                                                             model.C))
    sc = Scaling.for_model(A_r, B, A_rho, C, balance=balance)
    As, Bs, Rs, Cs, _ = sc.scale_data(A_r, B, A_rho, C)
    return ob._Aug.build(As, Bs, Rs, Cs, ob.static_basis(A_rho)), sc


# (model, compensation, feedback, eps, reference solver): points where both solvers
# answer "optimal" (Clarabel ends the flat quadruped's (O5) with K_w = -B^+ A_w
# inaccurate). On the flat quadruped's (O3) at eps = 10 Clarabel 0.11.1, CVXOPT and SCS
# all fail, and at eps = 30 Clarabel stops 1.7e-6 above the optimum that CVXOPT and the
# native solver agree on to 4e-10: that point is checked against CVXOPT.
_BOTH = [("flat", "pinv", "estimate", 3.0, "CLARABEL"),
         ("flat", "pinv", "estimate", 30.0, "CVXOPT"),
         ("flat", "design", "measured", None, "CLARABEL"),
         ("gen0", "design", "estimate", 3.0, "CLARABEL"),
         ("gen1", "pinv", "estimate", 10.0, "CLARABEL"),
         ("mech0", "design", "estimate", 10.0, "CLARABEL"),
         ("gen2", "pinv", "measured", None, "CLARABEL")]


@pytest.mark.parametrize("which,comp,feedback,eps,ref", _BOTH)
def test_native_and_clarabel_solve_the_description_alike(which, comp, feedback, eps, ref):
    """The same observer_problem solved by the native solver and by CVXPY + Clarabel (or
    CVXOPT, ``ref``): the same optimum. Measured worst cases over these points: objective
    1.3e-7 relative, gamma 8.1e-7 (gamma is weighted against eta and the beta terms, so
    it is the less sharp of the two; both solvers stop at gaps ~1e-8)."""
    from hinfwalk.design.sdp import solve_problem

    model = {"flat": _quadruped, "gen0": lambda: _generic(0), "gen1": lambda: _generic(1),
             "gen2": lambda: _generic(2), "mech0": lambda: _mechanical(0)}[which]()
    aug, sc = _scaled_aug(model)
    pb = ob.observer_problem(aug, eps, alpha=1.0, beta=1e-3, compensation=comp, margin=1e-7,
                             decay=sc.tau, max_cond=1e4, feedback=feedback)
    o_nat, v_nat = solve_problem(pb, ["NATIVE"])
    o_cla, v_cla = solve_problem(pb, [ref])
    assert (o_nat.name, o_cla.name) == ("NATIVE", ref)
    assert o_nat.value == pytest.approx(o_cla.value, rel=1e-6)
    assert pb.objective(v_nat) == pytest.approx(o_nat.value, rel=1e-9)
    assert v_nat["gamma"] == pytest.approx(v_cla["gamma"], rel=1e-6)
    # each solution satisfies every LMI of the description, up to the solvers'
    # feasibility tolerance (measured: native 1e-16, Clarabel 5e-11 relative to ||F||)
    for v in (v_nat, v_cla):
        for lm in pb.lmis:
            F = lm.value(v)
            assert np.linalg.eigvalsh(lm.slack(v))[0] >= -1e-9 * max(1.0, np.linalg.norm(F, 2))


def test_default_grid_native_flat_quadruped():
    """The default grid with the default solver (native): every point solved (Clarabel
    fails the five smallest, docs/observer.md), the winner at eps = 0.316 (gamma 27.64),
    its exact norm (hinfwalk.analysis.norms and Slycot) below the bound; docs/observer.md's
    table (native row) to its 4 digits."""
    from hinfwalk.analysis.norms import hinf_norm

    model = _quadruped()
    ctrl = ob.design_observer(model)
    rows = ctrl.extra["grid"]
    assert all(r["status"] == "optimal" and r["solver"] == "NATIVE" for r in rows)
    table = [27.64, 36.89, 49.51, 66.50, 89.38, 120.2, 161.7, 217.7, 293.3, 395.4, 533.4,
             720.1, 972.9]
    for r, g in zip(rows, table, strict=True):
        assert r["gamma"] == pytest.approx(g, rel=1e-3)
    assert ctrl.extra["eps_best"] == pytest.approx(10**-0.5)
    _check_certificate(ctrl, model)
    cl = ctrl.closed_loop
    assert hinf_norm(cl.A, cl.B, cl.C, cl.D) <= ctrl.gamma
    assert ctrl.certificate.hinf_norm == pytest.approx(6.04, rel=1e-2)


def test_warm_start_same_points_fewer_iterations():
    """Warm starts along the grid: the same gammas (1e-6 relative, the solvers' gap) in
    fewer native iterations."""
    model = _generic(2)
    grid = [3.0, 5.0, 10.0]
    warm = ob.design_observer(model, eps_grid=grid)
    cold = ob.design_observer(model, eps_grid=grid, grid_warm_start=False)
    for a, b in zip(warm.extra["grid"], cold.extra["grid"], strict=True):
        assert a["gamma"] == pytest.approx(b["gamma"], rel=1e-6)
    assert warm.extra["grid"][0]["iterations"] == cold.extra["grid"][0]["iterations"]
    assert (sum(r["iterations"] for r in warm.extra["grid"][1:])
            < sum(r["iterations"] for r in cold.extra["grid"][1:]))


def test_grid_in_two_chains_solves_the_same_points():
    """The grid as two warm-start chains in two threads (``grid_workers=2``, the default
    on two cores) against one chain: point by point the same eps, status and gamma (to
    1e-5 relative: the points are solved to the solver's tolerance from other warm
    starts; measured <= 6.7e-7), hence the same winner and bound; the second chain's
    points really come from other iterates (their iteration counts differ)."""
    model = _quadruped()
    one = ob.design_observer(model, grid_workers=1)
    two = ob.design_observer(model, grid_workers=2)
    assert one.options["grid_workers"] == 1 and two.options["grid_workers"] == 2
    g1, g2 = one.extra["grid"], two.extra["grid"]
    assert [r["eps"] for r in g1] == [r["eps"] for r in g2]
    for a, b in zip(g1, g2, strict=True):
        assert a["status"] == b["status"]
        if a["gamma"] is not None:
            assert b["gamma"] == pytest.approx(a["gamma"], rel=1e-5)
    assert two.extra["eps_best"] == one.extra["eps_best"]
    assert two.gamma == pytest.approx(one.gamma, rel=1e-6)
    assert [r["iterations"] for r in g1] != [r["iterations"] for r in g2]
    _check_certificate(two, model)


def test_grid_workers_checked():
    model = _generic(2)
    for bad in (0, 3, "two", True):
        with pytest.raises(InputError, match="grid_workers"):
            ob.design_observer(model, eps_grid=[3.0, 5.0], grid_workers=bad)


def test_balanced_scaling_gives_the_first_documented_design():
    """The drift of the documented gamma (11.55 -> 120.2): the observer's problem is stated
    in scaled coordinates (its weights, max_cond and eps), and the scaling's default
    stopped balancing A_r. With balance=True the eps = 10 point is the first table's
    (Clarabel then: gamma 11.55, exact norm 2.48, ||K||_F 2.7e4); without, 161.7."""
    model = _quadruped()
    bal = ob.design_observer(model, eps_grid=[10.0], balance=True)
    assert bal.gamma == pytest.approx(11.55, rel=1e-3)
    assert bal.certificate.hinf_norm == pytest.approx(2.48, rel=1e-2)
    assert np.linalg.norm(bal.K) == pytest.approx(2.7e4, rel=1e-2)
    assert bal.extra["scaling"]["T"] != [1.0] * 6
    plain = ob.design_observer(model, eps_grid=[10.0])
    assert plain.gamma == pytest.approx(161.7, rel=1e-3)


def test_native_infeasibility_agrees_with_cvxopt():
    """A grid point the native solver proves infeasible (a certificate, no fallback) is
    infeasible for CVXOPT too (Clarabel ends it with a solver error); the design skips it
    and reports it, the other point wins."""
    from hinfwalk.design.api import random_model

    model = random_model(102, n_dof=2, m=2, s=4, with_uncertainty=False)
    ctrl = ob.design_observer(model, eps_grid=[10**-0.5, 1.0])
    first, second = ctrl.extra["grid"]
    assert first["status"] == "infeasible" and "certificate of infeasibility" in first["message"]
    assert second["status"] == "optimal" and ctrl.extra["eps_best"] == 1.0
    with pytest.raises(InfeasibleError):
        ob.design_observer(model, eps_grid=[10**-0.5], solver="CVXOPT")
