"""Tests of the uncertainty realizations and the per-realization bounds."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg as sla

from hinfwalk.analysis.realizations import (
    closed_loop,
    kappa_sweep,
    perturbed_matrices,
    realization_study,
    sample_F,
    sample_realizations,
)
from hinfwalk.errors import InputError
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty


def _model(seed=0, scale=0.05):
    """A random model of the paper's shapes (n=6, m=4, s=8) with an LQR gain."""
    rng = np.random.default_rng(seed)
    n, m, s = 6, 4, 8
    unc = Uncertainty(
        M1=scale * rng.standard_normal((n, 3)), N1=rng.standard_normal((3, n)),
        M2=scale * rng.standard_normal((n, 2)), N2=rng.standard_normal((2, m)),
        M3=scale * rng.standard_normal((n, 3)), N3=rng.standard_normal((3, s)),
    )
    model = ConstrainedLinearModel(
        name="random", A_r=rng.standard_normal((n, n)), B=rng.standard_normal((n, m)),
        A_rho=rng.standard_normal((n, s)), C=np.eye(n), uncertainty=unc,
    )
    X = sla.solve_continuous_are(model.A_r, model.B, 10 * np.eye(n), np.eye(m))
    K = -model.B.T @ X
    return model, K


@pytest.mark.parametrize("shape", [(3, 3), (2, 4), (4, 8), (1, 1)])
def test_sample_F_norm_bound(shape):
    rng = np.random.default_rng(1)
    for kappa in (0.0, 0.3, 1.0, 7.0):
        norms = [np.linalg.norm(sample_F(*shape, kappa, rng), 2) for _ in range(50)]
        assert max(norms) <= kappa * (1 + 1e-12)
        edge = [np.linalg.norm(sample_F(*shape, kappa, rng, on_boundary=True), 2)
                for _ in range(5)]
        assert np.allclose(edge, kappa, rtol=1e-12)
    # uniform radius: the mean norm of many draws is about kappa / 2
    big = [np.linalg.norm(sample_F(*shape, 2.0, rng), 2) for _ in range(2000)]
    assert np.mean(big) == pytest.approx(1.0, abs=0.05)
    vol = [np.linalg.norm(sample_F(*shape, 1.0, rng, radial="volume"), 2) for _ in range(500)]
    d = shape[0] * shape[1]
    assert np.mean(vol) == pytest.approx(d / (d + 1), abs=0.05)


def test_seed_determinism_and_common_numbers():
    model, _ = _model()
    a = sample_realizations(model.uncertainty, 1.0, 5, seed=3)
    b = sample_realizations(model.uncertainty, 1.0, 5, seed=3)
    c = sample_realizations(model.uncertainty, 2.5, 5, seed=3)
    d = sample_realizations(model.uncertainty, 1.0, 5, seed=4)
    for ra, rb, rc, rd in zip(a, b, c, d, strict=True):
        for Fa, Fb, Fc, Fd in zip(ra, rb, rc, rd, strict=True):
            assert np.array_equal(Fa, Fb)
            assert np.allclose(Fc, 2.5 * Fa)
            assert not np.allclose(Fa, Fd)
    assert [F.shape for F in a[0]] == [(3, 3), (2, 2), (3, 3)]


def test_perturbed_and_closed_loop():
    model, K = _model()
    F1, F2, F3 = sample_realizations(model.uncertainty, 1.0, 1, seed=0)[0]
    Ar, Bp, Arho = perturbed_matrices(model, F1, F2, F3)
    u = model.uncertainty
    assert np.allclose(Ar - model.A_r, u.M1 @ F1 @ u.N1)
    assert np.allclose(Bp - model.B, u.M2 @ F2 @ u.N2)
    assert np.allclose(Arho - model.A_rho, u.M3 @ F3 @ u.N3)
    cl = closed_loop(Ar, Bp, Arho, model.C, K)
    assert np.allclose(cl.A, Ar + Bp @ K) and np.array_equal(cl.B, Arho)
    assert cl.D.shape == (6, 8) and not cl.D.any()
    with pytest.raises(InputError, match="'F2'"):
        perturbed_matrices(model, F1, np.zeros((3, 3)), F3)
    with pytest.raises(InputError, match="'K'"):
        closed_loop(Ar, Bp, Arho, model.C, K.T)


def test_realization_study_bounds():
    model, K = _model()
    st = realization_study(model, K, kappa=1.0, count=6, seed=1, solver="CLARABEL")
    assert st["n_unstable"] == 0 and not st["brl_failures"]
    for g, h, fn, (F1, F2, F3) in zip(
        st["gamma_brl"], st["hinf_norm"], st["F_norms"],
        sample_realizations(model.uncertainty, 1.0, 6, seed=1), strict=True,
    ):
        assert g >= h * (1 - 1e-7)
        assert g <= h * (1 + 1e-3)
        assert max(fn) <= 1.0 + 1e-12
        # the exact norm of that realization, independently (slycot)
        Ar, Bp, Arho = perturbed_matrices(model, F1, F2, F3)
        ref = control.linfnorm(control.ss(Ar + Bp @ K, Arho, model.C, 0))[0]
        assert h == pytest.approx(ref, rel=1e-6)
    s = st["hinf_norm_stats"]
    assert s["min"] <= s["mean"] <= s["max"] and s["count"] == 6
    again = realization_study(model, K, 1.0, 6, seed=1, with_brl=False)
    assert again["hinf_norm"] == st["hinf_norm"]
    assert all(g is None for g in again["gamma_brl"])


def test_kappa_sweep_spread_grows():
    model, K = _model()
    sw = kappa_sweep(model, K, [0.0, 0.5, 1.0, 2.0], count_per_kappa=15, seed=2)
    assert sw["spread"][0] == pytest.approx(0.0, abs=1e-9)
    assert sw["mean"][0] == pytest.approx(sw["nominal_hinf_norm"], rel=1e-9)
    assert sw["spread"][1] < sw["spread"][2] < sw["spread"][3]
    # small uncertainty: the spread is (to first order) linear in kappa
    assert sw["spread"][2] / sw["spread"][1] == pytest.approx(2.0, rel=0.2)


def test_unstable_realizations_are_counted():
    model, K = _model(scale=5.0)
    st = realization_study(model, K, kappa=1.0, count=10, seed=0, with_brl=True)
    unstable = [i for i, h in enumerate(st["hinf_norm"]) if math.isinf(h)]
    assert 0 < st["n_unstable"] == len(unstable) < 10
    for i, (h, e, g) in enumerate(zip(st["hinf_norm"], st["max_real_eig"], st["gamma_brl"],
                                      strict=True)):
        if i in unstable:
            assert e > -1e-9 and math.isinf(g)
        else:
            assert e < 0 and g >= h * (1 - 1e-7)
    assert st["hinf_norm_stats"]["count"] == 10 - len(unstable)


def test_model_without_uncertainty():
    model, K = _model()
    with pytest.raises(InputError, match="uncertainty"):
        realization_study(model.with_uncertainty(None), K, count=2)


def test_flat_quadruped_realizations():
    fq = pytest.importorskip("hinfwalk.model.flat_quadruped")
    model = fq.flat_quadruped_model()
    X = sla.solve_continuous_are(model.A_r, model.B, 2000 * np.eye(6), 0.5 * np.eye(4))
    K = -np.linalg.solve(0.5 * np.eye(4), model.B.T @ X)
    st = realization_study(model, K, kappa=0.1, count=4, seed=0)
    for g, h in zip(st["gamma_brl"], st["hinf_norm"], strict=True):
        if math.isfinite(h):
            assert g >= h * (1 - 1e-7) and g <= h * (1 + 1e-3)
    assert st["hinf_norm_stats"]["count"] + st["n_unstable"] == 4
