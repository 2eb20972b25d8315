"""Linear closed-loop simulation against closed forms (matrix exponential, steady state,
sinusoidal steady state) and scipy's discretization."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import trapezoid
from scipy.signal import cont2discrete

from hinfwalk.analysis.norms import hinf_norm
from hinfwalk.design.types import StateSpace
from hinfwalk.errors import InputError
from hinfwalk.simulate.linear import (
    RHO_NORM,
    closed_loop,
    discretize,
    initial_active_state,
    rms_gain,
    simulate,
    simulate_lti,
    static_state,
    steady_state,
)


def _stable(rng, n=6, s=8, p=6, shift=0.3):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + shift) * np.eye(n)
    return StateSpace(A, rng.standard_normal((n, s)), rng.standard_normal((p, n)), np.zeros((p, s)))


@pytest.fixture(scope="module")
def quad():
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    model = flat_quadruped_model()
    # CLQR gain from scipy's Riccati solver (independent of hinfwalk.design)
    Q, R = 2000 * np.eye(6), 0.5 * np.eye(4)
    X = sla.solve_continuous_are(model.A_r, model.B, Q, R)
    K = -np.linalg.solve(R, model.B.T @ X)
    return model, K


@pytest.mark.parametrize("hold", ["zoh", "foh"])
def test_discretize_matches_scipy(hold):
    rng = np.random.default_rng(1)
    sys = _stable(rng)
    h = 0.013
    Phi, G0, G1 = discretize(sys.A, sys.B, h, hold)
    Ad, Bd, *_ = cont2discrete((sys.A, sys.B, sys.C, sys.D), h, method=hold)
    np.testing.assert_allclose(Phi, Ad, rtol=1e-11, atol=1e-13)
    if hold == "zoh":
        np.testing.assert_allclose(G0, Bd, rtol=1e-11, atol=1e-13)
        assert not np.any(G1)
    else:
        # scipy's FOH uses the state x~ = x - G1 w (x~_{k+1} = Ad x~_k + Bd w_k), so
        # Bd = G0 + Phi G1 (with G1 the direct term)
        np.testing.assert_allclose(G0 + Phi @ G1, Bd, rtol=1e-10, atol=1e-13)
        # exact check: for w linear in t, foh is exact -> compare with the closed form
        x0 = rng.standard_normal(6)
        a, b = rng.standard_normal(8), rng.standard_normal(8)
        # x(h) for w(t) = a + b t / h: e^{Ah} x0 + int_0^h e^{A(h-s)} B (a + b s/h) ds
        n, m = 6, 8
        M = np.zeros((n + 2 * m, n + 2 * m))
        M[:n, :n], M[:n, n:n + m], M[n:n + m, n + m:] = sys.A * h, sys.B * h, np.eye(m)
        E = sla.expm(M)
        xh_ref = E[:n, :n] @ x0 + E[:n, n:n + m] @ a + E[:n, n + m:] @ b
        # the same by quadrature of the variation-of-constants formula
        s = np.linspace(0, h, 4001)
        integrand = np.stack([sla.expm(sys.A * (h - si)) @ sys.B @ (a + b * si / h) for si in s])
        xh_quad = sla.expm(sys.A * h) @ x0 + trapezoid(integrand, s, axis=0)
        np.testing.assert_allclose(xh_ref, xh_quad, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(Phi @ x0 + G0 @ a + G1 @ (a + b), xh_ref, rtol=1e-12, atol=1e-13)


def test_constant_input_against_matrix_exponential():
    rng = np.random.default_rng(2)
    sys = _stable(rng)
    w0 = rng.standard_normal(8)
    x0 = rng.standard_normal(6)
    t = np.linspace(0, 5, 501)
    for hold in ("zoh", "foh"):
        x, z = simulate_lti(sys, t, np.tile(w0, (t.size, 1)), x0, hold)
        xinf = -np.linalg.solve(sys.A, sys.B @ w0)
        for k in (0, 1, 137, 500):
            ref = sla.expm(sys.A * t[k]) @ (x0 - xinf) + xinf  # closed form
            np.testing.assert_allclose(x[k], ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(z, x @ sys.C.T, atol=1e-14)


def test_sinusoid_against_closed_form():
    rng = np.random.default_rng(3)
    sys = _stable(rng)
    b = rng.standard_normal(8)
    om = 2.0
    x0 = rng.standard_normal(6)
    t = np.linspace(0, 8, 8001)
    w = np.sin(om * t)[:, None] * b[None, :]
    # x_p(t) = Im[(i om I - A)^-1 B b e^{i om t}] is a particular solution
    v = np.linalg.solve(1j * om * np.eye(6) - sys.A, sys.B @ b)
    xp = np.imag(np.exp(1j * om * t)[:, None] * v[None, :])
    ref = np.stack([sla.expm(sys.A * tk) @ (x0 - xp[0]) for tk in t]) + xp
    x, _ = simulate_lti(sys, t, w, x0, "foh")
    assert np.max(np.abs(x - ref)) < 1e-6 * max(1.0, np.abs(ref).max())  # O(h^2), h = 1e-3
    xz, _ = simulate_lti(sys, t, w, x0, "zoh")
    assert np.max(np.abs(xz - ref)) < 1e-2 * max(1.0, np.abs(ref).max())  # O(h)
    assert np.max(np.abs(xz - ref)) > np.max(np.abs(x - ref))


def test_flat_quadruped_steady_state(quad):
    model, K = quad
    sys = closed_loop(model, K)
    rho = static_state(model)
    assert np.linalg.norm(rho) == pytest.approx(RHO_NORM)
    r0 = initial_active_state(model)
    res = simulate(sys, rho, x0=r0, t_final=10.0)
    r_inf = -np.linalg.solve(model.A_r + model.B @ K, model.A_rho @ rho)
    np.testing.assert_allclose(res.x[-1], r_inf, rtol=1e-6, atol=1e-8)
    assert res.z_final == pytest.approx(np.linalg.norm(r_inf), rel=1e-6)
    assert res.z_steady == pytest.approx(np.linalg.norm(r_inf), rel=1e-12)
    assert res.extra["transients_decayed"]
    # the start is the initial error
    np.testing.assert_allclose(res.x[0], r0)
    x_ss, z_ss = steady_state(sys, rho)
    np.testing.assert_allclose(x_ss, r_inf, rtol=1e-12)


def test_stiff_closed_loop_is_integrated_exactly():
    # eigenvalues down to -1e9 on a 1 ms grid (the large gains of problem (14))
    rng = np.random.default_rng(4)
    Q, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    A = Q @ np.diag([-0.5, -2.0, -1e3, -1e6, -1e8, -1e9]) @ Q.T
    sys = StateSpace(A, rng.standard_normal((6, 8)), np.eye(6), np.zeros((6, 8)))
    rho = rng.standard_normal(8)
    x0 = rng.standard_normal(6)
    res = simulate(sys, rho, x0=x0, t_final=5.0)
    assert np.all(np.isfinite(res.x))
    xinf = -np.linalg.solve(A, sys.B @ rho)
    k = 1234
    ref = sla.expm(A * res.t[k]) @ (x0 - xinf) + xinf
    np.testing.assert_allclose(res.x[k], ref, rtol=1e-6, atol=1e-9)
    assert res.z_final == pytest.approx(np.linalg.norm(xinf), rel=1e-6)


def test_disturbance_enters_along_rho(quad):
    model, K = quad
    sys = closed_loop(model, K)
    rho = static_state(model)
    res = simulate(sys, rho, disturbance="sines", t_final=5.0)
    e = rho / np.linalg.norm(rho)
    d = 0.1 * np.sin(res.t) + 0.1 * np.sin(2 * res.t)
    np.testing.assert_allclose(res.w, rho + np.outer(d, e), atol=1e-15)
    res1 = simulate(sys, rho, disturbance="square", direction="ones", t_final=5.0)
    np.testing.assert_allclose(res1.w - rho, np.outer(res1.d, np.ones(8)), atol=1e-15)
    assert res1.extra["hold"] == "zoh"


def test_rms_gain_of_a_sinusoid_and_bound():
    rng = np.random.default_rng(5)
    sys = _stable(rng, shift=1.0)
    b = rng.standard_normal(8)
    om = 1.3
    period = 2 * np.pi / om
    T = 40 * period
    out = rms_gain(sys, lambda t: np.sin(om * t)[:, None] * b[None, :], t_final=T, dt=period / 2000,
                   t_start=20 * period)
    # closed form: ||G(i om) b|| / ||b||
    G = sys.C @ np.linalg.solve(1j * om * np.eye(6) - sys.A, sys.B)
    assert out["gain"] == pytest.approx(np.linalg.norm(G @ b) / np.linalg.norm(b), rel=1e-4)
    assert out["gain"] <= hinf_norm(sys.A, sys.B, sys.C, sys.D) * (1 + 1e-6)


def test_bad_inputs(quad):
    model, K = quad
    with pytest.raises(InputError, match="K must be 4 x 6"):
        closed_loop(model, K.T)
    sys = closed_loop(model, K)
    with pytest.raises(InputError, match="rho must have 8"):
        simulate(sys, np.ones(3))
    unstable = StateSpace(np.eye(2), np.ones((2, 1)), np.eye(2), np.zeros((2, 1)))
    with pytest.raises(InputError, match="unstable"):
        simulate(unstable, np.ones(1))
    with pytest.raises(InputError, match="uniform"):
        simulate_lti(sys, np.array([0, 1, 3.0]), np.zeros((3, 8)))
    assert math.isfinite(simulate(sys, np.zeros(8), x0=np.ones(6), t_final=2).z_final)
