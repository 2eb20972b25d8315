"""Gain, torque, conditioning and pole bounds on the returned K; Pareto sweep."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.signal

from hinfwalk.design.api import design, pareto_sweep, random_model
from hinfwalk.errors import InfeasibleError, InputError


@pytest.fixture(scope="module")
def fq():
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    return m.with_uncertainty(m.uncertainty.scaled(0.1))


def _holds(ctrl, model):
    """What a valid certificate claims, recomputed outside the project (design() raises on
    an invalid certificate, so asserting ``certificate.valid`` could not fail): the loop
    is stable (eigvals) and its Slycot H-inf norm is below gamma (the certificate's rtol)."""
    A = model.A_r + model.B @ ctrl.K
    assert np.linalg.eigvals(A).real.max() < 0
    norm = control.linfnorm(control.ss(A, model.A_rho, model.C, 0), tol=1e-10)[0]
    assert norm <= ctrl.gamma * (1 + 1e-5)


def _radius_1khz_delay1(model, K, rate=1000.0):
    """Spectral radius of the 1 kHz loop with one sample of delay, rebuilt here from K:
    scipy's ZOH of (A_r, B), state [r; u_held], u_held[k+1] = K r[k]."""
    n, m = model.B.shape
    Phi, Gam, *_ = scipy.signal.cont2discrete((model.A_r, model.B, np.eye(n), 0), 1 / rate)
    M = np.block([[Phi, Gam], [K, np.zeros((m, m))]])
    return float(np.abs(np.linalg.eigvals(M)).max())


@pytest.fixture(scope="module")
def rnd():
    return random_model(0)


@pytest.fixture(scope="module")
def free(fq, rnd):
    """Unbounded designs (default max_cond) for reference."""
    return {
        ("fq", "hinf"): design(fq, "hinf", rate=None),
        ("fq", "robust"): design(fq, "robust", rate=None),
        ("rnd", "hinf"): design(rnd, "hinf", rate=None),
    }


def _model(name, fq, rnd):
    return fq if name == "fq" else rnd


@pytest.mark.parametrize("key", [("fq", "hinf"), ("fq", "robust"), ("rnd", "hinf")])
def test_max_gain_holds_on_returned_K(fq, rnd, free, key):
    model = _model(key[0], fq, rnd)
    k0 = np.linalg.norm(free[key].K, 2)
    kmax = (0.6 if key[0] == "fq" else 0.8) * k0  # active (0.6 on rnd is infeasible: CVXOPT)
    ctrl = design(model, key[1], max_gain=kmax, rate=None)
    _holds(ctrl, model)
    gain = np.linalg.norm(ctrl.K, 2)
    assert gain <= kmax
    np.testing.assert_allclose(ctrl.certificate.extra["gain_norm_2"], gain, rtol=1e-12)
    assert ctrl.gamma >= free[key].gamma * (1 - 1e-6)  # a bound never improves the optimum


@pytest.mark.parametrize("key", [("fq", "hinf"), ("fq", "robust"), ("rnd", "hinf")])
def test_max_torque_holds_over_the_ellipsoid(fq, rnd, free, key):
    model = _model(key[0], fq, rnd)
    w0 = np.array(free[key].certificate.extra["worst_torque"])
    umax = 0.6 * w0.max() * np.array([1.0, 0.8, 1.0, 0.9])  # per joint, active
    ctrl = design(model, key[1], max_torque=umax, rate=None)
    K, P = ctrl.K, ctrl.extra["P"]
    worst = np.array(ctrl.certificate.extra["worst_torque"])
    assert np.all(worst <= umax)
    # independent route: the maximiser of |K_i r| on r^T P^-1 r <= 1 is
    # r* = P K_i^T / sqrt(K_i P K_i^T); random boundary points never exceed it
    Pinv = np.linalg.inv(P)
    L = np.linalg.cholesky(P)
    rng = np.random.default_rng(0)
    v = rng.normal(size=(6, 2000))
    pts = L @ (v / np.linalg.norm(v, axis=0))  # r^T P^-1 r = 1
    np.testing.assert_allclose(np.einsum("ij,ik,kj->j", pts, Pinv, pts), 1.0, rtol=1e-8)
    for i in range(4):
        rs = P @ K[i] / np.sqrt(K[i] @ P @ K[i])
        np.testing.assert_allclose(rs @ Pinv @ rs, 1.0, rtol=1e-8)
        np.testing.assert_allclose(abs(K[i] @ rs), worst[i], rtol=1e-8)
        assert np.abs(K[i] @ pts).max() <= worst[i] * (1 + 1e-9)


def test_scalar_torque_bound(rnd, free):
    w0 = max(free[("rnd", "hinf")].certificate.extra["worst_torque"])
    ctrl = design(rnd, "hinf", max_torque=0.7 * w0, rate=None)
    assert max(ctrl.certificate.extra["worst_torque"]) <= 0.7 * w0
    assert ctrl.options["max_torque"] == [0.7 * w0] * 4


@pytest.mark.parametrize("c", [10.0, 100.0])
def test_max_cond_holds(fq, c):
    ctrl = design(fq, "hinf", max_cond=c, rate=None)
    assert np.linalg.cond(ctrl.extra["P"]) <= c


def test_max_pole_holds(fq):
    ctrl = design(fq, "hinf", max_pole=150.0, rate=None)
    assert np.abs(np.linalg.eigvals(ctrl.closed_loop.A)).max() <= 150.0


@pytest.mark.parametrize("key", [("fq", "hinf"), ("rnd", "hinf"), ("fq", "robust")])
def test_inactive_bounds_give_the_unbounded_design(fq, rnd, free, key):
    model = _model(key[0], fq, rnd)
    ref = free[key]
    ctrl = design(model, key[1], max_gain=1e8, max_torque=1e8, rate=None)
    # huge inactive bounds can make CLARABEL fail; the retry in rescaled coordinates (or
    # the unbounded optimum) then answers, with the solver's accuracy measured in other
    # units: objective and gamma agree to ~1.5e-5 (measured) -> rtol 1e-4
    tol = 1e-4 if ctrl.solver.n_solves > 1 else 1e-6
    np.testing.assert_allclose(ctrl.gamma, ref.gamma, rtol=max(tol, 1e-5))
    np.testing.assert_allclose(ctrl.extra["objective_value"], ref.extra["objective_value"],
                               rtol=tol)
    # K sits on a flat optimum: agreement to the solver's accuracy, not to 1e-12
    np.testing.assert_allclose(ctrl.K, ref.K, rtol=1e-2, atol=1e-3 * np.abs(ref.K).max())


def test_no_max_cond_is_the_paper_problem(rnd, fq):
    a = design(rnd, "hinf", max_cond=None, rate=None)
    assert "max_cond" not in a.options or a.options.get("max_cond") is None
    _holds(a, rnd)
    # on the flat quadruped the floor is active (docs/design.md, Numerics): without it
    # cond(P) is 3e6 ... 1.5e8 and ||K||_2 >= 5e6; with the default it is <= 1e3
    b = design(fq, "hinf", max_cond=None, rate=None)
    _holds(b, fq)
    assert np.linalg.cond(b.extra["P"]) > 1e6 and np.linalg.norm(b.K, 2) > 5e6
    c = design(fq, "hinf", rate=None)
    assert np.linalg.cond(c.extra["P"]) <= 1e3 * (1 + 1e-4)


@pytest.mark.parametrize(
    "kw, name",
    [(dict(max_gain=20.0), "max_gain"), (dict(max_torque=1.0), "max_torque")],
)
def test_too_tight_bound_names_it(fq, kw, name):
    with pytest.raises(InfeasibleError, match=f"bound {name}=.*too tight.*loosen {name}"):
        design(fq, "hinf", rate=None, **kw)


def test_bad_bound_values(rnd):
    for kw in (dict(max_gain=-1.0), dict(max_torque=[1.0, -2.0, 1.0, 1.0]),
               dict(max_cond=0.5), dict(max_pole=float("nan"))):
        with pytest.raises(InputError):
            design(rnd, "hinf", rate=None, **kw)


def test_pareto_sweep(fq):
    rho = 0.412 * np.ones(8) / np.sqrt(8)
    rows = pareto_sweep(fq, "hinf", max_gains=[20.0, 200.0, 400.0, 1e6], rho=rho)
    assert [r["feasible"] for r in rows] == [False, True, True, True]
    assert "max_gain" in rows[0]["message"]
    ok = rows[1:]
    for r in ok:
        assert r["gain_norm_2"] <= r["value"]
        assert r["hinf_norm"] <= r["gamma"] * (1 + 1e-5)
        # steady state error against python-control's dc gain (independent route)
        cl = control.ss(fq.A_r + fq.B @ r["K"], fq.A_rho, np.eye(6), 0)
        ref = np.linalg.norm(control.dcgain(cl) @ rho)
        np.testing.assert_allclose(r["steady_state_error"], ref, rtol=1e-8)
    # looser bound, no worse gamma (feasible set grows)
    gam = [r["gamma"] for r in ok]
    assert gam[0] >= gam[1] * (1 - 1e-5) >= gam[2] * (1 - 1e-5)
    rows_t = pareto_sweep(fq, "hinf", max_torques=[50.0])
    assert rows_t[0]["feasible"] and rows_t[0]["worst_torque"] <= 50.0


def test_ellipsoid_points_p_max_eta_min(rnd):
    pts = np.eye(6)[:2] * 0.3
    c = design(rnd, "hinf", ellipsoid_points=pts, rate=None)
    P = c.extra["P"]
    q = np.einsum("ij,jk,ik->i", pts, np.linalg.inv(P), pts)
    assert np.all(q <= 1 + 1e-7)
    free = design(rnd, "hinf", rate=None)
    pmax = 0.5 * np.linalg.eigvalsh(free.extra["P"]).max()
    c2 = design(rnd, "hinf", p_max=pmax, rate=None)
    assert np.linalg.eigvalsh(c2.extra["P"]).max() <= pmax * (1 + 1e-7)
    c3 = design(rnd, "hinf", eta_min=0.5, rate=None, max_cond=None)
    kappa = 1.0 / (c3.extra["scaling"]["tau"] * c3.extra["scaling"]["a"]
                   * c3.extra["scaling"]["c"])
    assert np.linalg.eigvalsh(c3.extra["P"]).min() >= 0.5 * kappa * (1 - 1e-7)


def test_gamma_objective_beats_paper_objective_under_a_bound(fq):
    paper = design(fq, "hinf", max_gain=300.0, rate=None)
    gam = design(fq, "hinf", max_gain=300.0, objective="gamma", rate=None)
    _holds(gam, fq)
    assert gam.gamma <= paper.gamma * (1 + 1e-6)
    assert np.linalg.norm(gam.K, 2) <= 300.0


def test_robust_max_gain_500_is_stable_at_1khz():
    """`design --method robust --max-gain 500 --rate 1000` on the flat quadruped."""
    pytest.importorskip("hinfwalk.analysis.sampled")
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    ctrl = design(m, "robust", max_gain=500.0, rate=1000.0)
    _holds(ctrl, m)
    assert np.linalg.norm(ctrl.K, 2) <= 500.0
    assert ctrl.certificate.extra["sampled"]["stable"]
    # docs/design.md: "delay margin 19 ms" (measured 18.75 ms; delay_margin itself is
    # checked against closed forms and a direct discretization in test_sampled.py)
    assert ctrl.certificate.extra["sampled"]["delay_margin_s"] == pytest.approx(0.019, abs=5e-4)
    # the same verdict from the loop rebuilt here; measured radius 0.9998 (a slow mode),
    # and the unbounded robust design is unstable at 1 kHz (radius > 1)
    assert _radius_1khz_delay1(m, ctrl.K) < 1
    assert _radius_1khz_delay1(m, design(m, "robust", rate=None).K) > 1


def test_bound_failures_name_each_violated_bound():
    """The certificate's gain and torque checks, on a gain built to violate each bound:
    ||K||_2 from numpy, the worst torque over {r^T P^-1 r <= 1} in closed form
    (sqrt(k_i P k_i^T) for row k_i); a bound met with room passes (the control)."""
    from hinfwalk.design import certificate as cert_mod

    K = np.array([[3.0, 0.0], [0.0, 1.0]])
    P = np.diag([4.0, 1.0])
    worst = np.sqrt(np.einsum("ij,jk,ik->i", K, P, K))  # [6, 1]
    extra = cert_mod.gain_checks(K, P, np.array([7.0, 2.0]))
    assert extra["gain_norm_2"] == pytest.approx(np.linalg.norm(K, 2))
    np.testing.assert_allclose(extra["worst_torque"], worst)
    assert cert_mod.bound_failures(extra, 3.1, np.array([7.0, 2.0])) == []
    assert extra["max_gain"] == 3.1
    bad = cert_mod.gain_checks(K, P, np.array([5.0, 2.0]))
    msgs = cert_mod.bound_failures(bad, 2.9, np.array([5.0, 2.0]))
    assert len(msgs) == 2
    assert "exceeds max_gain = 2.9" in msgs[0] and "joint 0" in msgs[1]
