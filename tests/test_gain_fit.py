"""Gain bounds that are met: with ``max_gain=k`` the returned ``||K||_2`` lies in
``[0.9 k, k]`` where the bound binds (the outer bisection on the LMI's own bound,
docs/design.md "Gain bounds that are met"), for the continuous and the sampled designs.

Each returned gain is checked outside the library: its 2-norm (numpy SVD), the stability
and the H-infinity norm of the loop rebuilt from it (scipy ZOH, python-control / Slycot
``linfnorm``) against the reported gamma. Negative control: the LMI's bound alone
(``gain_fill=None``, the former behaviour) leaves the gain far below the bound and fails
the same check.
"""

from __future__ import annotations

import dataclasses
import warnings

import control
import numpy as np
import pytest
import scipy.signal as ss

from hinfwalk import design
from hinfwalk.design.api import random_model
from hinfwalk.design.gain_fit import meet_gain_bound
from hinfwalk.model.flat_quadruped import flat_quadruped_model

RATE = 1000.0


@pytest.fixture(scope="module")
def fq():
    m = flat_quadruped_model()
    return m.with_uncertainty(m.uncertainty.scaled(0.1))


def _met(ctrl, k, fill=0.9):
    g = float(np.linalg.norm(ctrl.K, 2))
    return fill * k <= g <= k * (1 + 1e-9), g


def _continuous_holds(ctrl, model):
    A = model.A_r + model.B @ ctrl.K
    assert np.linalg.eigvals(A).real.max() < 0
    norm = control.linfnorm(control.ss(A, model.A_rho, model.C, 0), tol=1e-10)[0]
    assert norm <= ctrl.gamma * (1 + 1e-5)


def _sampled_holds(ctrl, model):
    """The 1 kHz loop with one sample of delay rebuilt from the law (scipy's ZOH):
    Schur stable and its discrete H-infinity norm (Slycot) at most gamma."""
    n, m = model.B.shape
    Phi, G, *_ = ss.cont2discrete((model.A_r, np.hstack([model.B, model.A_rho]), np.eye(n), 0),
                                  1 / RATE, method="zoh")
    Gu, Ge = G[:, :m], G[:, m:]
    Ku = np.asarray(ctrl.sampling["K_u"])
    M = np.block([[Phi, Gu], [ctrl.K, Ku]])
    assert np.abs(np.linalg.eigvals(M)).max() < 1
    E = np.vstack([Ge, np.zeros((m, Ge.shape[1]))])
    Cz = np.hstack([model.C, np.zeros((model.C.shape[0], m))])
    norm = control.linfnorm(control.ss(M, E, Cz, 0, 1 / RATE), tol=1e-10)[0]
    assert norm <= ctrl.gamma * (1 + 1e-5)


@pytest.mark.parametrize("method,k", [("hinf", 200.0), ("hinf", 300.0), ("hinf", 600.0),
                                      ("hinf", 1000.0), ("robust", 300.0)])
def test_continuous_gain_bound_is_met(fq, method, k):
    ctrl = design(fq, method, max_gain=k, objective="gamma", rate=None)
    ok, g = _met(ctrl, k)
    assert ok, g
    _continuous_holds(ctrl, fq)
    assert ctrl.options["max_gain"] == k
    assert ctrl.certificate.extra["gain_norm_2"] == pytest.approx(g, rel=1e-12)


def test_continuous_lmi_bound_alone_falls_short(fq):
    # negative control: the LMI's bound (B1) alone gives ||K||_2 = 224 for k = 300
    ctrl = design(fq, "hinf", max_gain=300.0, objective="gamma", rate=None, gain_fill=None)
    ok, g = _met(ctrl, 300.0)
    assert not ok and g < 0.8 * 300.0
    fit = design(fq, "hinf", max_gain=300.0, objective="gamma", rate=None)
    assert fit.gamma < ctrl.gamma  # the filled bound buys attenuation


def test_a_bound_that_does_not_bind_leaves_the_design_alone(fq):
    # the paper objective's unbounded gain is below 1000: one design, as without the bound
    free = design(fq, "hinf", rate=None)
    ctrl = design(fq, "hinf", max_gain=1000.0, rate=None)
    assert np.linalg.norm(free.K, 2) < 900.0
    assert "max_gain_lmi" not in ctrl.options
    np.testing.assert_allclose(ctrl.K, design(fq, "hinf", max_gain=1000.0, rate=None,
                                              gain_fill=None).K, rtol=0, atol=0)


def test_sampled_gain_bound_is_met_on_a_random_plant():
    model = random_model(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        k = 290.0  # about 0.3 of the unbounded minimum-gamma design's ||K||_2 (961)
        alone = design(model, "hinf", max_gain=k, objective="gamma", discrete=True, rate=RATE,
                       gain_fill=None)
        ctrl = design(model, "hinf", max_gain=k, objective="gamma", discrete=True, rate=RATE)
    assert not _met(alone, k)[0]  # negative control: the LMI's bound (B1') alone
    ok, g = _met(ctrl, k)
    assert ok, g
    assert ctrl.options["max_gain_lmi"] > k
    _sampled_holds(ctrl, model)
    _sampled_holds(alone, model)
    assert ctrl.gamma < alone.gamma


@pytest.mark.parametrize("method,k", [("hinf", 200.0), ("hinf", 500.0), ("hinf", 1000.0),
                                      ("robust", 1000.0)])
def test_sampled_flat_quadruped_gain_bound_is_met(fq, method, k):
    # the minimum-gamma sampled designs in the closed-form coordinates (one native solve
    # per LMI bound): ||K||_2 in [0.9 k, k], the loop rebuilt outside the library
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctrl = design(fq, method, max_gain=k, objective="gamma", discrete=True, rate=RATE)
    ok, g = _met(ctrl, k)
    assert ok, g
    _sampled_holds(ctrl, fq)


def test_sampled_flat_quadruped_old_bound_fails_the_check(fq):
    # negative control of the test above on the flat quadruped: the minimum-gamma sampled
    # hinf design under the LMI's bound alone at k = 1000 returns ||K||_2 ~ 396
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alone = design(fq, "hinf", max_gain=1000.0, objective="gamma", discrete=True,
                       rate=RATE, gain_fill=None)
    ok, g = _met(alone, 1000.0)
    assert not ok and 300.0 < g < 500.0


def test_meet_gain_bound_on_a_closed_form():
    """The bisection on a gain curve known in closed form, ||K||(k') = sqrt(50 k'), capped
    at 800 (the unbounded design): reaches [0.9 k, k] where k < 800, returns the first
    design where k > 800 / 0.9."""
    calls = []

    @dataclasses.dataclass(frozen=True)
    class _Ctrl:
        K: np.ndarray
        certificate: object
        solver: object
        options: dict

    @dataclasses.dataclass(frozen=True)
    class _Cert:
        extra: dict

    @dataclasses.dataclass(frozen=True)
    class _Info:
        n_solves: int
        messages: list

    def solve_ctrl(kk):
        calls.append(kk)
        K = np.array([[min(np.sqrt(kk * 50.0), 800.0)]])
        return _Ctrl(K, _Cert({}), _Info(1, []), {"max_gain": kk})

    for k in (100.0, 300.0, 700.0):
        out = meet_gain_bound(solve_ctrl, k)
        g = float(out.K[0, 0])
        assert 0.9 * k <= g <= k
        assert out.options["max_gain"] == k and out.options["max_gain_lmi"] > k
        assert np.sqrt(out.options["max_gain_lmi"] * 50.0) == pytest.approx(g)
    calls.clear()
    out = meet_gain_bound(solve_ctrl, 2000.0)
    assert out.options == {"max_gain": 2000.0}  # the first design: the bound does not bind
    assert calls[0] == 2000.0
