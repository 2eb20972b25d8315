"""The batched exact discrete H-infinity norm (:func:`discrete_hinf_norm_batch`, the one
the robust sampled certificate uses for its realizations) against the single norm, the
bisection oracle on the symplectic pencil and Slycot (python-control ``linfnorm``, SLICOT
AB13DD), on stacks built from the 220 discrete cases of ``test_norms_levelset`` (random,
sampled lightly damped modes down to damping 1e-4, poles near ``-1``, half with ``D``),
each stack mixing perturbed copies, a copy through ``G(-z)`` and an unstable copy.

Tolerances as in ``test_norms_levelset``: batch and single are the same attained lower
bounds computed in other floating-point orders (1e-7; measured worst 6e-10), the
bisection oracle 2e-6, Slycot 1e-6 (both sides proven, Slycot never above ours).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_norms_levelset import (
    DCASES,
    DISCRETE_ORACLE_RTOL,
    ORACLE_RTOL,
    SLYCOT_RTOL,
    _slycot_peak,
)

import hinfwalk.lti.norms as norms_mod
from hinfwalk.design.sampled.certificate import robust_law_samples
from hinfwalk.design.sampled.plant import (
    augmented_plant,
    exact_realization,
    law_closed_loop,
)
from hinfwalk.errors import InputError
from hinfwalk.lti.sampled import (
    discrete_hinf_norm_batch,
    discrete_hinf_norm_bisection,
    discrete_hinf_norm_peak,
    spectral_radius,
)


def _stack(i, A, B, C, D):
    """Copy 0: the case; 1, 2: perturbed (1e-3 relative); 3: unstable (radius 1.01)."""
    rng = np.random.default_rng(1000 + i)
    k = 4
    As = np.repeat(A[None], k, axis=0)
    As[1:3] += 1e-3 * np.abs(A).max() * rng.standard_normal((2,) + A.shape)
    for j in (1, 2):  # keep them Schur stable
        r = spectral_radius(As[j])
        if r >= 0.9999:
            As[j] *= 0.9999 / r
    As[3] = A * (1.01 / spectral_radius(A))
    rep = lambda X: np.repeat(X[None], k, axis=0)  # noqa: E731
    return As, rep(B), rep(C), rep(D)


def _sigma(A, B, C, D, theta):
    n = A.shape[0]
    return float(np.linalg.norm(C @ np.linalg.solve(np.exp(1j * theta) * np.eye(n) - A, B) + D, 2))


def test_batch_equals_single_and_slycot():
    n_slycot_low = 0
    for i, (A, B, C, D) in enumerate(DCASES):
        As, Bs, Cs, Ds = _stack(i, A, B, C, D)
        g, th = discrete_hinf_norm_batch(As, Bs, Cs, Ds)
        assert g[3] == math.inf and math.isnan(th[3]), i
        for j in range(3):
            single, _ = discrete_hinf_norm_peak(As[j], B, C, D)
            assert g[j] == pytest.approx(single, rel=ORACLE_RTOL), (i, j)
            # attained: sigma_max at the reported angle is the norm (1e-7: see the
            # single-norm test for poles within 1e-7 of the circle)
            assert _sigma(As[j], B, C, D, th[j]) == pytest.approx(g[j], rel=1e-7), (i, j)
        ref, w_ref = _slycot_peak(As[0], B, C, D, 1.0)
        assert ref <= g[0] * (1 + SLYCOT_RTOL), i
        assert _sigma(As[0], B, C, D, w_ref) <= g[0] * (1 + SLYCOT_RTOL), i
        n_slycot_low += not g[0] <= ref * (1 + SLYCOT_RTOL)
    assert n_slycot_low <= 2


def test_batch_against_bisection_mixed_groups():
    """A stack mixing loops mapped directly and through ``G(-z)`` (a pole near -1), lightly
    damped sampled modes among them; against the pencil bisection (no bilinear map)."""
    near_minus_one = [c for c in DCASES[200:] if np.linalg.cond(np.eye(3) + c[0]) > 1e4][:4]
    assert len(near_minus_one) == 4  # the G(-z) route is taken for copy 0 of each
    for A, B, C, D in near_minus_one:
        As = np.repeat(A[None], 3, axis=0)
        As[1, 0, 0] = 0.3  # no pole near -1: the direct map
        As[2, 0, 0] = -0.5
        k = As.shape[0]
        g, _ = discrete_hinf_norm_batch(As, np.repeat(B[None], k, 0), np.repeat(C[None], k, 0),
                                        np.repeat(D[None], k, 0))
        for j in range(k):
            assert g[j] == pytest.approx(discrete_hinf_norm_bisection(As[j], B, C, D),
                                         rel=DISCRETE_ORACLE_RTOL)
    damped = DCASES[100:112]
    for A, B, C, D in damped:
        g, _ = discrete_hinf_norm_batch(A[None], B[None], C[None], D[None])
        assert g[0] == pytest.approx(discrete_hinf_norm_bisection(A, B, C, D),
                                     rel=DISCRETE_ORACLE_RTOL)


def test_a_wrong_level_test_fails_the_check(monkeypatch):
    """Negative control: with a level test that never sees a crossing (the iteration
    stops at its first lower bound), the comparison with Slycot fails on most cases."""
    monkeypatch.setattr(norms_mod, "_axis_frequencies", lambda lam, tol: np.empty(0))
    wrong = 0
    for A, B, C, D in DCASES[:60]:
        g, _ = discrete_hinf_norm_batch(A[None], B[None], C[None], D[None])
        ref, _ = _slycot_peak(A, B, C, D, 1.0)
        wrong += not g[0] == pytest.approx(ref, rel=SLYCOT_RTOL)
    assert wrong >= 15  # measured 22 of 60 (the others peak at a first candidate)


def test_batch_rejects_bad_stacks():
    A = np.repeat(0.5 * np.eye(3)[None], 2, axis=0)
    B = np.ones((2, 3, 1))
    C = np.ones((2, 1, 3))
    with pytest.raises(InputError, match="'Bd'"):
        discrete_hinf_norm_batch(A, B[:, :2], C)
    with pytest.raises(InputError, match="'Ad'"):
        discrete_hinf_norm_batch(A[0], B[0], C[0])
    with pytest.raises(InputError, match="NaN"):
        discrete_hinf_norm_batch(A, B * np.nan, C)
    g, th = discrete_hinf_norm_batch(A[:0], B[:0], C[:0])
    assert g.shape == (0,) and th.shape == (0,)


def test_robust_law_samples_equal_a_loop_of_single_norms():
    """The certificate's realizations (one batched call) against the same realizations,
    each closed and normed on its own (the single norm and the pencil bisection)."""
    from types import SimpleNamespace

    from hinfwalk.design.sampled.certificate import _draw_F
    from hinfwalk.model.linear import Uncertainty

    rng = np.random.default_rng(11)
    n, m, s = 4, 2, 2
    A_r = rng.standard_normal((n, n)) - 2.0 * np.eye(n)
    B = rng.standard_normal((n, m))
    A_rho = rng.standard_normal((n, s))
    C = np.eye(n)
    unc = Uncertainty(M1=0.1 * rng.standard_normal((n, 2)), N1=rng.standard_normal((2, n)),
                      M2=0.1 * rng.standard_normal((n, 1)), N2=rng.standard_normal((1, m)),
                      M3=0.1 * rng.standard_normal((n, 2)), N3=rng.standard_normal((2, s)))
    model = SimpleNamespace(A_r=A_r, B=B, A_rho=A_rho, C=C, uncertainty=unc)
    Kxi = np.hstack([-0.5 * B.T, np.zeros((m, m))])
    rate = 200.0
    res = robust_law_samples(model, Kxi, 1.0, rate, n=8, seed=4)
    g = np.random.default_rng(4)
    single, oracle = [], []
    for i in range(8):
        F1 = _draw_F(g, 2, 2, i)
        F2 = _draw_F(g, 1, 1, i)
        F3 = _draw_F(g, 2, 2, i)
        cl = law_closed_loop(augmented_plant(*exact_realization(A_r, B, A_rho, unc, F1, F2, F3),
                                             C, rate), Kxi)
        single.append(discrete_hinf_norm_peak(cl.A, cl.B, cl.C, cl.D)[0])
        oracle.append(discrete_hinf_norm_bisection(cl.A, cl.B, cl.C, cl.D))
    assert res["all_stable"]
    assert res["max_hinf_norm"] == pytest.approx(max(single), rel=ORACLE_RTOL)
    assert res["min_hinf_norm"] == pytest.approx(min(single), rel=ORACLE_RTOL)
    assert res["max_hinf_norm"] == pytest.approx(max(oracle), rel=DISCRETE_ORACLE_RTOL)
    # an unstable realization is reported (a large uncertainty)
    big = SimpleNamespace(A_r=A_r + 1.9 * np.eye(n), B=B, A_rho=A_rho, C=C,
                          uncertainty=unc.scaled(30.0))
    bad = robust_law_samples(big, Kxi, 1.0, rate, n=8, seed=4)
    assert not bad["all_stable"] and bad["max_hinf_norm"] == math.inf
