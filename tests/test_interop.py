"""python-control interop: models and closed loops in and out (hinfwalk.interop).

Independent routes: python-control's ``norm(sys, "inf")`` (Slycot AB13DD) against the
certificate's Hamiltonian-bisection norm; scipy's ``cont2discrete`` and a step-by-step
loop of the sampled law against the exported discrete system.
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
import scipy.signal

import hinfwalk
from hinfwalk.analysis.sampled import sampled_certificate
from hinfwalk.design.types import StateSpace
from hinfwalk.errors import InputError
from hinfwalk.interop import sampled_loop
from hinfwalk.model import from_control
from hinfwalk.model.flat_quadruped import flat_quadruped_model

# hinfwalk's bisection brackets the norm in [norm, norm (1 + 2e-8)] (rtol 1e-8); Slycot's
# AB13DD is asked for tol = 1e-12 (python-control's default tolerance left a 7.5e-7 relative
# gap on the robust ||K||_2 <= 500 design, measured). 1e-7 covers both stopping rules.
NORM_RTOL = 1e-7
TOL = 1e-12


@pytest.fixture(scope="module")
def model():
    return flat_quadruped_model()


@pytest.fixture(scope="module")
def hinf_ctrl(model):
    # poles in |lambda| <= 200 rad/s: the gain stands at 1 kHz with one sample of delay
    return hinfwalk.design(model, method="hinf", max_pole=200.0)


def test_model_to_control_names_and_matrices(model):
    sys = model.to_control()
    assert sys.dt == 0
    assert sys.input_labels == [f"u[{i}]" for i in range(4)] + [f"rho[{j}]" for j in range(8)]
    assert sys.output_labels == [f"z[{i}]" for i in range(6)]
    assert sys.state_labels == [f"r[{i}]" for i in range(6)]
    np.testing.assert_array_equal(sys.B[:, :4], model.B)
    np.testing.assert_array_equal(sys.B[:, 4:], model.A_rho)
    # the transfer function at one frequency, against the model's own formula
    s = 2.0j
    G = model.C @ np.linalg.solve(s * np.eye(6) - model.A_r, np.hstack([model.B, model.A_rho]))
    np.testing.assert_allclose(sys(s), G, rtol=1e-12, atol=1e-12)


def test_round_trip_model_control_model_is_exact(model):
    back = from_control(model.to_control())  # n_input inferred from the names
    for k in ("A_r", "B", "A_rho", "C"):
        np.testing.assert_array_equal(getattr(back, k), getattr(model, k))
    assert back.name == model.name
    again = from_control(back.to_control(), n_input=4)
    for k in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(again.to_control(), k),
                                      getattr(model.to_control(), k))


def test_round_trip_negative_control(model):
    """A wrong split of [u; rho] is not the model: the comparison above can fail."""
    wrong = from_control(model.to_control(), n_input=5)
    assert wrong.B.shape != model.B.shape
    assert not np.array_equal(wrong.A_rho[:, 1:], model.A_rho)


def test_from_control_errors():
    A = [[0.0, 1.0], [-2.0, -0.1]]
    B = [[0.0, 0.0], [1.0, 0.5]]
    C = np.eye(2)
    with pytest.raises(InputError, match="n_input"):
        from_control(control.ss(A, B, C, 0))  # generic names u[0], u[1]: cannot infer
    with pytest.raises(InputError, match="1 <= n_input < 2"):
        from_control(control.ss(A, B, C, 0), n_input=2)
    with pytest.raises(InputError, match="continuous"):
        from_control(control.ss(A, B, C, 0, dt=0.01), n_input=1)
    with pytest.raises(InputError, match="feed-through"):
        from_control(control.ss(A, B, C, [[0.0, 1.0], [0.0, 0.0]]), n_input=1)
    with pytest.raises(InputError, match="StateSpace"):
        from_control(control.tf([1], [1, 1]), n_input=1)
    m = from_control(control.ss(A, B, C, 0), n_input=1)
    assert m.dims == {"n_active": 2, "n_input": 1, "n_static": 1, "n_output": 2}


@pytest.mark.filterwarnings("ignore:clqr design is NOT stable when sampled")
@pytest.mark.parametrize("method", ["hinf", "clqr", "robust"])
def test_closed_loop_norm_equals_certificate(model, hinf_ctrl, method):
    if method == "hinf":
        ctrl = hinf_ctrl
    elif method == "robust":
        ctrl = hinfwalk.design(model, method="robust", max_gain=500)
    else:
        ctrl = hinfwalk.design(model, method="clqr")
    sys = ctrl.to_control()
    assert sys.dt == 0 and sys.ninputs == 8 and sys.noutputs == 6
    assert sys.input_labels[0] == "rho[0]"
    got = control.norm(sys, "inf", tol=TOL)
    assert got == pytest.approx(ctrl.certificate.hinf_norm, rel=NORM_RTOL)
    # negative control: a gain 1 % off gives another norm, well outside the tolerance
    Kp = 1.01 * ctrl.K
    off = control.ss(model.A_r + model.B @ Kp, model.A_rho, model.C, 0)
    gap = abs(control.norm(off, "inf", tol=TOL) - ctrl.certificate.hinf_norm)
    assert gap > 100 * NORM_RTOL * got


def test_designed_on_an_imported_model_gives_the_same_norm(model, hinf_ctrl):
    """python-control -> hinfwalk -> design -> python-control: the certificate holds."""
    imported = from_control(model.to_control())
    ctrl = hinfwalk.design(imported, method="hinf", max_pole=200.0)
    np.testing.assert_allclose(ctrl.K, hinf_ctrl.K, rtol=1e-9, atol=1e-9 * np.abs(ctrl.K).max())
    assert control.norm(ctrl.to_control(), "inf", tol=TOL) == pytest.approx(
        ctrl.certificate.hinf_norm, rel=NORM_RTOL)


def _sampled(ctrl, sampling):
    return dataclasses.replace(ctrl, extra={**ctrl.extra, "sampling": sampling})


def _step_by_step(model, K, K_u, rate, rho, steps, K_i=None, rows=()):
    """The law u[k+1] = K r[k] + K_u u[k] (+ K_i q[k]), plant discretized by scipy."""
    n, m = model.n_active, model.n_input
    Ad, G, *_ = scipy.signal.cont2discrete(
        (model.A_r, np.hstack([model.B, model.A_rho]), np.eye(n),
         np.zeros((n, m + model.n_static))), 1.0 / rate, method="zoh")
    Bd, Ed = G[:, :m], G[:, m:]
    r, u, q = np.zeros(n), np.zeros(m), np.zeros(len(rows))
    z = []
    for _ in range(steps):
        z.append(model.C @ r)
        u_next = K @ r + K_u @ u + (K_i @ q if K_i is not None else 0.0)
        q = q + r[list(rows)] / rate
        r = Ad @ r + Bd @ u + Ed @ rho
        u = u_next
    return np.array(z)


def test_sampled_controller_exports_the_discrete_loop(model, hinf_ctrl):
    rate = 1000.0
    rng = np.random.default_rng(3)
    K_u = 0.05 * rng.standard_normal((4, 4))
    ctrl = _sampled(hinf_ctrl, {"rate_hz": rate, "delay_samples": 1, "K_u": K_u.tolist(),
                                "integral": None})
    sys = ctrl.to_control(model)
    assert sys.dt == pytest.approx(1e-3)
    assert sys.nstates == 6 + 4 and sys.state_labels[6] == "u[0]"
    rho = rng.standard_normal(8)
    steps = 300
    _, y = control.forced_response(sys, T=np.arange(steps) / rate, U=np.tile(rho, (steps, 1)).T)
    want = _step_by_step(model, hinf_ctrl.K, K_u, rate, rho, steps)
    # one matrix exponential each (expm vs scipy's cont2discrete), same recursion
    np.testing.assert_allclose(y.T, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    # negative control: the same law without K_u is a different trajectory
    without = _step_by_step(model, hinf_ctrl.K, 0 * K_u, rate, rho, steps)
    assert np.abs(without - want).max() > 1e-4 * np.abs(want).max()


def test_sampled_norm_equals_the_sampled_certificate(model, hinf_ctrl):
    """K_u = 0: python-control's discrete norm (Slycot) = hinfwalk's sampled-data check."""
    ctrl = _sampled(hinf_ctrl, {"rate_hz": 1000.0, "delay_samples": 1, "K_u": None,
                                "integral": None})
    sys = ctrl.to_control(model)
    cert = sampled_certificate(model.A_r, model.B, model.A_rho, model.C, hinf_ctrl.K, 1000.0, 1)
    assert cert["stable"]
    assert control.norm(sys, "inf", tol=TOL) == pytest.approx(cert["hinf_norm_discrete"],
                                                              rel=NORM_RTOL)
    # negative control: a loop with K_u != 0 (u = (I - K_u)^-1 K r at DC) has another norm
    K_u = 0.05 * np.random.default_rng(3).standard_normal((4, 4))
    other = _sampled(hinf_ctrl, {"rate_hz": 1000.0, "K_u": K_u.tolist()}).to_control(model)
    assert abs(control.norm(other, "inf", tol=TOL) - cert["hinf_norm_discrete"]) > 1e-3


def test_sampled_integral_action_and_stored_loop(model, hinf_ctrl):
    rate, rows = 1000.0, [0, 1, 2]
    rng = np.random.default_rng(5)
    K_u = 0.02 * rng.standard_normal((4, 4))
    K_i = 0.5 * rng.standard_normal((4, 3))
    samp = {"rate_hz": rate, "delay_samples": 1, "K_u": K_u.tolist(),
            "integral": {"K_i": K_i.tolist(), "rows": rows}}
    sys = _sampled(hinf_ctrl, samp).to_control(model)
    assert sys.nstates == 6 + 4 + 3 and sys.state_labels[-1] == "q[2]"
    rho = rng.standard_normal(8)
    steps = 200
    _, y = control.forced_response(sys, T=np.arange(steps) / rate, U=np.tile(rho, (steps, 1)).T)
    want = _step_by_step(model, hinf_ctrl.K, K_u, rate, rho, steps, K_i=K_i, rows=rows)
    np.testing.assert_allclose(y.T, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    # a controller whose closed_loop is the augmented loop (as a design for the sampled
    # loop stores it) is exported as it is, with its dt and no model
    Ad, Bd, Cd, Dd = sampled_loop(model, hinf_ctrl.K, samp)
    aug = dataclasses.replace(_sampled(hinf_ctrl, samp), closed_loop=StateSpace(Ad, Bd, Cd, Dd))
    s2 = aug.to_control()
    assert s2.dt == pytest.approx(1e-3) and s2.state_labels[10] == "q[0]"
    np.testing.assert_array_equal(s2.A, Ad)
    # and so is a loop stored in the sampling entry
    stored = {**samp, "closed_loop": {"A": Ad.tolist(), "B": Bd.tolist(), "C": Cd.tolist(),
                                      "D": Dd.tolist()}}
    np.testing.assert_array_equal(_sampled(hinf_ctrl, stored).to_control().A, Ad)


def test_sampled_errors(model, hinf_ctrl):
    ctrl = _sampled(hinf_ctrl, {"rate_hz": 1000.0, "delay_samples": 1, "K_u": None,
                                "integral": None})
    with pytest.raises(InputError, match="give the model"):
        ctrl.to_control()
    bad = _sampled(hinf_ctrl, {"rate_hz": 1000.0, "K_u": [[1.0]]})
    with pytest.raises(InputError, match="K_u has shape"):
        bad.to_control(model)
    with pytest.raises(InputError, match="one sample of delay"):
        _sampled(hinf_ctrl, {"rate_hz": 1000.0, "delay_samples": 2,
                             "K_u": np.eye(4).tolist()}).to_control(model)
    with pytest.raises(InputError, match="rate_hz"):
        _sampled(hinf_ctrl, {"delay_samples": 1}).to_control(model)


def test_a_design_for_the_sampled_loop_exports_its_certified_loop(model):
    """With the sampled-loop synthesis (``design(..., discrete=True)``): python-control's
    norm of the exported loop is the certificate's discrete norm, and the loop built from
    the model and the ``sampling`` entry is the one the design certified."""
    pytest.importorskip("hinfwalk.design.discrete")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = hinfwalk.design(model, method="hinf", discrete=True, rate=1000.0)
    sys = ctrl.to_control()
    assert sys.dt == pytest.approx(1e-3)
    disc = ctrl.certificate.extra["discrete"]
    assert control.norm(sys, "inf", tol=TOL) == pytest.approx(disc["hinf_norm"], rel=1e-6)
    Ad, Bd, Cd, Dd = sampled_loop(model, ctrl.K, ctrl.sampling)
    np.testing.assert_allclose(Ad, sys.A, rtol=1e-9, atol=1e-12 * np.abs(Ad).max())
    np.testing.assert_allclose(Bd, sys.B, rtol=1e-9, atol=1e-12 * np.abs(Bd).max())
