"""Tests of hinfwalk.analysis.norms against slycot (control.linfnorm), dense
frequency sweeps and closed forms."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import minimize_scalar

from hinfwalk.analysis.norms import (
    hinf_norm,
    hinf_norm_peak,
    is_hurwitz,
    max_real_eig,
    sigma_max_at,
)
from hinfwalk.errors import InputError


def _random_stable(rng, n, m, p, with_d=False, badly_scaled=False):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.05, 1.0)) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) if with_d else np.zeros((p, m))
    if badly_scaled:
        T = np.diag(10.0 ** rng.uniform(-4, 4, n))
        A = np.linalg.solve(T, A @ T)
        B = np.linalg.solve(T, B)
        C = C @ T
    return A, B, C, D


def _sweep_norm(A, B, C, D, points=4000):
    """sup of sigma_max on a dense log grid, refined locally by a bounded search."""
    mags = np.abs(np.linalg.eigvals(A))
    ws = np.concatenate([[0.0], np.geomspace(mags.min() / 100, mags.max() * 100, points)])
    vals = sigma_max_at(A, B, C, D, ws)
    i = int(np.argmax(vals))
    best = float(vals[i])
    if 0 < i < len(ws) - 1:
        res = minimize_scalar(
            lambda w: -sigma_max_at(A, B, C, D, w),
            bounds=(ws[i - 1], ws[i + 1]),
            method="bounded",
            options={"xatol": 1e-13 * ws[i]},
        )
        best = max(best, -float(res.fun))
    return max(best, float(np.linalg.norm(D, 2)))


def _high_gain_loop(rng, gain, n=6, m=4, s=8):
    """A + B K with K from a cheap-control LQR: ||K|| ~ gain."""
    while True:
        A = rng.standard_normal((n, n))
        B = rng.standard_normal((n, m))
        try:
            X = sla.solve_continuous_are(A, B, np.eye(n), np.eye(m) / gain**2)
        except (np.linalg.LinAlgError, ValueError):
            continue
        K = -(gain**2) * B.T @ X
        return A + B @ K, rng.standard_normal((n, s)), np.eye(n), K


@pytest.mark.parametrize("seed", range(6))
def test_against_slycot_random(seed):
    rng = np.random.default_rng(seed)
    for k in range(10):
        n = int(rng.integers(2, 21))
        A, B, C, D = _random_stable(
            rng, n, int(rng.integers(1, 5)), int(rng.integers(1, 5)),
            with_d=bool(k % 2), badly_scaled=(k % 3 == 0),
        )
        ours = hinf_norm(A, B, C, D)
        ref = control.linfnorm(control.ss(A, B, C, D))[0]
        assert ours == pytest.approx(ref, rel=1e-6), (n, k)


@pytest.mark.parametrize("seed", range(3))
def test_against_sweep_random(seed):
    rng = np.random.default_rng(100 + seed)
    for k in range(4):
        A, B, C, D = _random_stable(rng, int(rng.integers(2, 12)), 2, 3, with_d=bool(k % 2),
                                    badly_scaled=bool(k % 2))
        ours, w = hinf_norm_peak(A, B, C, D)
        sweep = _sweep_norm(A, B, C, D)
        # the sweep is a lower bound; the true norm lies in [ours, ours (1 + 2 rtol)]
        assert ours * (1 + 2.5e-8) >= sweep
        assert ours == pytest.approx(sweep, rel=1e-6)
        assert sigma_max_at(A, B, C, D, w) == pytest.approx(ours, rel=1e-6)


@pytest.mark.parametrize("gain", [1e5, 1e7, 3e7])
def test_badly_scaled_closed_loop(gain):
    rng = np.random.default_rng(int(math.log10(gain)))
    Acl, Arho, C, K = _high_gain_loop(rng, gain)
    assert np.linalg.norm(K) > 0.5 * gain
    ours, w = hinf_norm_peak(Acl, Arho, C)
    sweep = _sweep_norm(Acl, Arho, C, np.zeros((6, 8)), points=6000)
    assert ours * (1 + 1e-8) >= sweep
    assert ours == pytest.approx(sweep, rel=1e-6)
    tight = hinf_norm(Acl, Arho, C, rtol=1e-12)
    assert ours <= tight * (1 + 1e-11) and tight <= ours * (1 + 2.5e-8)


@pytest.mark.parametrize("a", [1e-3, 1.0, 7.5, 1e4])
def test_first_order(a):
    assert hinf_norm([[-a]], [[1.0]], [[1.0]]) == pytest.approx(1.0 / a, rel=1e-8)
    # with a feedthrough of the same sign the peak is at w = 0: 1/a + d
    assert hinf_norm([[-a]], [[1.0]], [[1.0]], [[0.5]]) == pytest.approx(1.0 / a + 0.5, rel=1e-8)


@pytest.mark.parametrize("zeta", [0.5, 0.1, 0.01, 1e-4])
def test_second_order_resonance(zeta):
    wn = 3.0
    A = [[0.0, 1.0], [-(wn**2), -2 * zeta * wn]]
    B = [[0.0], [wn**2]]
    C = [[1.0, 0.0]]
    norm, w = hinf_norm_peak(A, B, C)
    assert norm == pytest.approx(1.0 / (2 * zeta * math.sqrt(1 - zeta**2)), rel=1e-7)
    assert w == pytest.approx(wn * math.sqrt(1 - 2 * zeta**2), rel=1e-3)


def test_peak_at_infinity_and_zero_system():
    # G = 1/(s+1) - 2: |G(j inf)| = 2, |G(0)| = 1
    norm, w = hinf_norm_peak([[-1.0]], [[1.0]], [[1.0]], [[-2.0]])
    assert norm == pytest.approx(2.0, rel=1e-8)
    assert hinf_norm(-np.eye(3), np.zeros((3, 2)), np.ones((1, 3))) == 0.0


def test_unstable_gives_inf():
    assert hinf_norm([[1.0]], [[1.0]], [[1.0]]) == math.inf
    assert hinf_norm([[0.0, 1.0], [-1.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]]) == math.inf
    assert not is_hurwitz([[0.0]])
    assert is_hurwitz([[-1e-3]])


def test_max_real_eig():
    rng = np.random.default_rng(5)
    A = rng.standard_normal((7, 7))
    assert max_real_eig(A) == pytest.approx(np.max(np.linalg.eigvals(A).real), abs=1e-10)


def test_input_errors():
    with pytest.raises(InputError, match="'B'"):
        hinf_norm(-np.eye(3), np.ones((2, 1)), np.ones((1, 3)))
    with pytest.raises(InputError, match="'A'"):
        hinf_norm(np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 2)))
    with pytest.raises(InputError, match="'C'"):
        hinf_norm(-np.eye(2), np.ones((2, 1)), np.ones((1, 3)))
    with pytest.raises(InputError, match="'D'"):
        hinf_norm(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.ones((2, 2)))
    with pytest.raises(InputError, match="NaN"):
        hinf_norm([[-1.0]], [[np.nan]], [[1.0]])
    with pytest.raises(InputError, match="rtol"):
        hinf_norm([[-1.0]], [[1.0]], [[1.0]], rtol=0.0)


def test_slow_pole_of_a_fast_loop_is_stable():
    # ||A|| ~ 1e9 with a slow pole at -1e-4: Hurwitz, norm 1/1e-4 from the slow channel
    A = np.diag([-1e-4, -1e9, -3e8])
    B = np.array([[1.0], [1.0], [0.0]])
    C = np.array([[1.0, 0.0, 1.0]])
    assert is_hurwitz(A)
    assert hinf_norm(A, B, C) == pytest.approx(1e4, rel=1e-8)
    assert not is_hurwitz(np.diag([-1e9, 0.0]))
