"""The level-set H-infinity norms (continuous, discrete, batched) against the bisection
oracles and Slycot (python-control ``linfnorm``, SLICOT AB13DD) on >= 200 systems each,
lightly damped ones (damping down to 1e-4) and ``D != 0`` included; the vectorized
robust samples of the certificate against a loop of single norms.

Tolerances: the level-set value ``g`` and the bisection value ``b`` are both attained
lower bounds with the true norm in ``[g, g (1 + 2 rtol)]`` (``rtol = 1e-8``), so they agree
to ~4e-8 plus the rounding of a ``sigma_max`` evaluation (~1e-12 relative here, ~1e-9
at damping 1e-4 where ``jwI - A`` has condition ~1e4): 1e-7 (measured worst 1.4e-8).
The discrete oracle's symplectic pencil loses accuracy when poles crowd near ``z = 1``
(sampled modes with ``w h ~ 1e-3`` and damping ~1e-4: measured worst 7.5e-7 below the
level-set value, which is attained): 2e-6. Slycot is asked for ``tol = 1e-10``; 1e-6.

Slycot is not always right: on 2 of the 240 continuous cases AB13DD returns a value
1 % / 26 % below ``sigma_max`` at a frequency we exhibit (so below the norm; a dense sweep
agrees with the level-set value). The test proves which side is wrong: Slycot's value
must never exceed ``sigma_max`` at our frequency by more than the tolerance, and its own
peak frequency must never show a value above ours; disagreements where Slycot is
provably low are counted and kept rare.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from hinfwalk.design.certificate import _draw_F, robust_samples
from hinfwalk.errors import InputError
from hinfwalk.lti.norms import (
    _initial_lower_bound,
    _prepare,
    hinf_norm,
    hinf_norm_batch,
    hinf_norm_bisection,
    hinf_norm_peak,
    sigma_max_at,
)
from hinfwalk.lti.sampled import (
    discrete_hinf_norm,
    discrete_hinf_norm_bisection,
    discrete_hinf_norm_peak,
    spectral_radius,
)

ORACLE_RTOL = 1e-7
DISCRETE_ORACLE_RTOL = 2e-6
SLYCOT_RTOL = 1e-6


def _modal(rng, n_pairs, zetas, wns, m, p, with_d):
    """A lightly damped system: 2x2 blocks with poles -z w +- j w sqrt(1 - z^2), mixed by
    a random, moderately conditioned similarity."""
    n = 2 * n_pairs
    A = np.zeros((n, n))
    for i, (z, w) in enumerate(zip(zetas, wns, strict=True)):
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0.0, 1.0], [-(w**2), -2 * z * w]]
    T = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    A = np.linalg.solve(T, A @ T)
    B = np.linalg.solve(T, rng.standard_normal((n, m)))
    C = rng.standard_normal((p, n)) @ T
    D = rng.standard_normal((p, m)) if with_d else np.zeros((p, m))
    return A, B, C, D


def _random(rng, n, m, p, with_d, scaled):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.01, 1.0)) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) if with_d else np.zeros((p, m))
    if scaled:
        T = np.diag(10.0 ** rng.uniform(-3, 3, n))
        A, B, C = np.linalg.solve(T, A @ T), np.linalg.solve(T, B), C @ T
    return A, B, C, D


def _continuous_cases():
    """240 systems: 120 random (sizes 2-12, half with D, a third badly scaled) and
    120 lightly damped (damping 1e-4 .. 0.5, log-uniform; one block always at 1e-4 ..
    1e-3 in a third of them; half with D)."""
    rng = np.random.default_rng(2026)
    out = []
    for k in range(120):
        out.append(("random", _random(rng, int(rng.integers(2, 13)), int(rng.integers(1, 4)),
                                       int(rng.integers(1, 4)), k % 2 == 1, k % 3 == 0)))
    for k in range(120):
        q = int(rng.integers(1, 5))
        zetas = 10.0 ** rng.uniform(-4, math.log10(0.5), q)
        if k % 3 == 0:
            zetas[0] = 10.0 ** rng.uniform(-4, -3)
        wns = 10.0 ** rng.uniform(-1, 2, q)
        out.append(("damped", _modal(rng, q, zetas, wns, int(rng.integers(1, 3)),
                                     int(rng.integers(1, 3)), k % 2 == 1)))
    return out


CASES = _continuous_cases()


def _slycot(A, B, C, D, dt=None):
    return _slycot_peak(A, B, C, D, dt)[0]


def _slycot_peak(A, B, C, D, dt=None):
    sys = control.ss(A, B, C, D) if dt is None else control.ss(A, B, C, D, dt)
    norm, w = control.linfnorm(sys, tol=1e-10)
    return float(norm), float(w)


def _check_against_slycot(ours, ref, sigma_at_ref):
    """``True`` if they agree; ``False`` if Slycot is provably low; fails if ours is."""
    # Slycot's peak frequency never shows more than our value
    assert sigma_at_ref <= ours * (1 + SLYCOT_RTOL)
    assert ref <= ours * (1 + SLYCOT_RTOL)
    return ours <= ref * (1 + SLYCOT_RTOL)


def test_continuous_against_bisection_and_slycot():
    slycot_low = 0
    for i, (kind, (A, B, C, D)) in enumerate(CASES):
        ours, w = hinf_norm_peak(A, B, C, D)
        oracle = hinf_norm_bisection(A, B, C, D)
        assert ours == pytest.approx(oracle, rel=ORACLE_RTOL), (i, kind)
        # attained: sigma_max at the returned frequency is the returned norm, to the
        # accuracy of an evaluation on the lightly damped ones (case 136, eigenvectors'
        # condition 2.5e3: sigma_max at the same frequency through the balanced
        # system, the original one and the original with refined solves spreads over
        # 1.6e-8 relative; numpy 2.4 / scipy 1.17)
        assert sigma_max_at(A, B, C, D, w) == pytest.approx(ours, rel=5e-8), (i, kind)
        ref, wref = _slycot_peak(A, B, C, D)
        if not _check_against_slycot(ours, ref, sigma_max_at(A, B, C, D, wref)):
            slycot_low += 1
    assert len(CASES) >= 200
    assert sum(1 for _, (_, _, _, D) in CASES if D.any()) >= 100
    assert slycot_low <= 3  # measured: 2 (cases 51 and 175)


def test_the_cases_would_catch_a_dropped_D_or_a_missing_refinement():
    """Negative controls of the test set itself: a norm computed without D, or the
    starting level without the level-set steps, is outside the tolerance on many cases."""
    dropped = refined_needed = 0
    for _, (A, B, C, D) in CASES:
        ours = hinf_norm(A, B, C, D)
        if D.any() and abs(hinf_norm(A, B, C) / ours - 1) > 100 * SLYCOT_RTOL:
            dropped += 1
        s, _, _, poles = _prepare(A, B, C, D)
        g0, _ = _initial_lower_bound(s.A[None], s.B[None], s.C[None], s.D[None], poles[None])
        if abs(float(g0[0]) * s.gain / ours - 1) > 100 * SLYCOT_RTOL:
            refined_needed += 1
    n_d = sum(1 for _, (_, _, _, D) in CASES if D.any())
    assert dropped >= 0.6 * n_d  # measured 86 of 120
    assert refined_needed >= 40


@pytest.mark.parametrize("zeta", [1e-4, 3e-4, 1e-3])
def test_lightly_damped_closed_form(zeta):
    # w^2 / (s^2 + 2 z w s + w^2) + d: the peak 1/(2 z sqrt(1 - z^2)) + d (same sign) near w
    wn, d = 40.0, 0.25
    A = [[0.0, 1.0], [-(wn**2), -2 * zeta * wn]]
    B, C = [[0.0], [wn**2]], [[1.0, 0.0]]
    norm = hinf_norm(A, B, C)
    assert norm == pytest.approx(1 / (2 * zeta * math.sqrt(1 - zeta**2)), rel=1e-8)
    # with D the resonance circle (diameter 1/(2 z), through 0, centre -j/(4 z)) is
    # shifted by d: the farthest point from the origin is at |d - j/(4z)| + 1/(4z)
    nd = hinf_norm(A, B, C, [[d]])
    r = 1 / (4 * zeta * math.sqrt(1 - zeta**2))
    assert nd == pytest.approx(math.hypot(d, r) + r, rel=1e-6)  # circle approximation
    assert nd == pytest.approx(hinf_norm_bisection(A, B, C, [[d]]), rel=ORACLE_RTOL)
    assert nd == pytest.approx(_slycot(A, B, C, [[d]]), rel=SLYCOT_RTOL)


def test_peak_near_infinity_uses_the_pencil():
    # G = 1/(s+1) + d with d >> 1: the level is within 1e-3 of ||D||, Hamiltonian skipped
    for d in (10.0, 1e3, -1e3):
        ours, w = hinf_norm_peak([[-1.0]], [[1.0]], [[1.0]], [[d]])
        assert ours == pytest.approx(abs(d) + (1.0 if d > 0 else 0.0), rel=1e-8)
        assert ours == pytest.approx(hinf_norm_bisection([[-1.0]], [[1.0]], [[1.0]], [[d]]),
                                     rel=ORACLE_RTOL)


def test_batch_equals_single_and_slycot():
    rng = np.random.default_rng(7)
    k, n, m, p = 60, 6, 3, 2
    A0 = rng.standard_normal((n, n))
    A0 -= (np.max(np.linalg.eigvals(A0).real) + 0.2) * np.eye(n)
    A = A0 + 0.1 * rng.standard_normal((k, n, n))
    A[5] += 3.0 * np.eye(n)  # unstable
    B = rng.standard_normal((k, n, m))
    C = rng.standard_normal((k, p, n))
    D = rng.standard_normal((k, p, m)) * (np.arange(k) % 2)[:, None, None]
    norms, ws = hinf_norm_batch(A, B, C, D)
    for i in range(k):
        single = hinf_norm(A[i], B[i], C[i], D[i])
        if not math.isfinite(single):
            assert norms[i] == math.inf and math.isnan(ws[i])
            continue
        assert norms[i] == pytest.approx(single, rel=ORACLE_RTOL)
        assert norms[i] == pytest.approx(_slycot(A[i], B[i], C[i], D[i]), rel=SLYCOT_RTOL)
        assert sigma_max_at(A[i], B[i], C[i], D[i], ws[i]) == pytest.approx(norms[i], rel=1e-9)
    assert norms[5] == math.inf
    with pytest.raises(InputError, match="'B'"):
        hinf_norm_batch(A, B[:, :4], C)
    with pytest.raises(InputError, match="'A'"):
        hinf_norm_batch(A[0], B[0], C[0])


def _discrete_cases():
    """220 Schur-stable systems: 100 random (spectral radius 0.2 .. 0.999, half with D),
    100 sampled lightly damped modes (damping 1e-4 .. 0.5, h w in 1e-3 .. 1), 20 with a
    pole near -1."""
    rng = np.random.default_rng(77)
    out = []
    for k in range(100):
        n = int(rng.integers(2, 9))
        A = rng.standard_normal((n, n))
        A *= rng.uniform(0.2, 0.999) / spectral_radius(A)
        m, p = int(rng.integers(1, 3)), int(rng.integers(1, 3))
        out.append((A, rng.standard_normal((n, m)), rng.standard_normal((p, n)),
                    rng.standard_normal((p, m)) * (k % 2)))
    for k in range(100):
        q = int(rng.integers(1, 4))
        zetas = 10.0 ** rng.uniform(-4, math.log10(0.5), q)
        wh = 10.0 ** rng.uniform(-3, 0, q)
        Ac, Bc, Cc, Dc = _modal(rng, q, zetas, wh, 1, int(rng.integers(1, 3)), k % 2 == 1)
        import scipy.linalg as sla

        out.append((sla.expm(Ac), Bc, Cc, Dc))  # h = 1: poles e^{(-z w +- j w') }
    for k in range(20):
        p = -1.0 + 10.0 ** rng.uniform(-5, -2)
        A = np.diag([p, rng.uniform(-0.9, 0.9), rng.uniform(-0.9, 0.9)])
        out.append((A, rng.standard_normal((3, 1)), rng.standard_normal((1, 3)),
                    rng.standard_normal((1, 1)) * (k % 2)))
    return out


DCASES = _discrete_cases()


def test_discrete_against_bisection_and_slycot():
    assert len(DCASES) >= 200
    for i, (A, B, C, D) in enumerate(DCASES):
        ours, theta = discrete_hinf_norm_peak(A, B, C, D)
        oracle = discrete_hinf_norm_bisection(A, B, C, D)
        assert ours == pytest.approx(oracle, rel=DISCRETE_ORACLE_RTOL), i
        assert ours == pytest.approx(_slycot(A, B, C, D, 1.0), rel=SLYCOT_RTOL), i
        n = A.shape[0]
        at = np.linalg.norm(C @ np.linalg.solve(np.exp(1j * theta) * np.eye(n) - A, B) + D, 2)
        # re-evaluated in the caller's coordinates: for poles within 1e-7 of the circle
        # (norms up to 6e8) e^{j theta} I - A has condition ~1e8: 1e-7
        assert at == pytest.approx(ours, rel=1e-7), i


def test_discrete_cases_would_catch_a_dropped_D():
    n_d = sum(1 for *_, D in DCASES if D.any())
    dropped = sum(
        1 for A, B, C, D in DCASES
        if D.any() and abs(discrete_hinf_norm(A, B, C) / discrete_hinf_norm(A, B, C, D) - 1)
        > 100 * SLYCOT_RTOL
    )
    assert dropped >= 0.5 * n_d  # measured 62 of 110


def test_robust_samples_vectorized_equals_a_loop():
    from hinfwalk.model.linear import Uncertainty

    rng = np.random.default_rng(3)
    n, m, s = 5, 2, 3
    A_r = rng.standard_normal((n, n)) - 3.0 * np.eye(n)
    B = rng.standard_normal((n, m))
    A_rho = rng.standard_normal((n, s))
    C = np.eye(n)
    K = -0.3 * B.T
    unc = Uncertainty(M1=0.1 * rng.standard_normal((n, 2)), N1=rng.standard_normal((3, n)),
                      M2=0.1 * rng.standard_normal((n, 2)), N2=rng.standard_normal((1, m)),
                      M3=0.1 * rng.standard_normal((n, 2)), N3=rng.standard_normal((2, s)))
    res = robust_samples(A_r, B, A_rho, C, unc, K, 1.0, n=12, seed=5, kappa=0.7)
    g = np.random.default_rng(5)
    F1 = _draw_F(g, 12, 2, 3, 0.7)
    F2 = _draw_F(g, 12, 2, 1, 0.7)
    F3 = _draw_F(g, 12, 2, 2, 0.7)
    for F in (F1, F2, F3):
        assert np.allclose(np.linalg.norm(F, 2, axis=(1, 2)), 0.7, rtol=1e-12)
        assert all(np.linalg.matrix_rank(F[i]) == 1 for i in range(0, 12, 2))
    loop = [hinf_norm(A_r + unc.M1 @ F1[i] @ unc.N1 + (B + unc.M2 @ F2[i] @ unc.N2) @ K,
                      A_rho + unc.M3 @ F3[i] @ unc.N3, C) for i in range(12)]
    assert res["n"] == 12 and res["all_stable"]
    assert res["max_hinf_norm"] == pytest.approx(max(loop), rel=ORACLE_RTOL)
    assert res["min_hinf_norm"] == pytest.approx(min(loop), rel=ORACLE_RTOL)
    # an unstable realization is reported
    bad = robust_samples(A_r + 2.9 * np.eye(n), B, A_rho, C, unc.scaled(30.0), K, 1.0, n=12)
    assert not bad["all_stable"] and bad["max_hinf_norm"] == math.inf


def _starting_levels():
    out = []
    for _, (A, B, C, D) in CASES:
        s, _, _, poles = _prepare(A, B, C, D)
        g0, _ = _initial_lower_bound(s.A[None], s.B[None], s.C[None], s.D[None], poles[None])
        out.append(float(g0[0]))
    return np.array(out)


def test_the_modal_ranking_picks_the_exact_best_start_and_cannot_change_a_norm(monkeypatch):
    """The starting level evaluates exactly only the best-ranked candidates (residue norms
    of the poles, ``_modal_rank``): against evaluating every candidate exactly (ranking
    off), it starts from the same level on nearly all cases (measured 233 of 240); with
    the ranking reversed (a wrong ranking, the negative control) it starts lower on many
    (measured 56), and the norms are still right, since every start is attained."""
    import hinfwalk.lti.norms as norms_mod

    ranked = _starting_levels()
    good = norms_mod._modal_rank
    monkeypatch.setattr(norms_mod, "_modal_rank", lambda *a: None)
    every = _starting_levels()
    assert np.all(ranked <= every * (1 + 1e-12))  # both attained: never above
    assert np.sum(ranked >= every * (1 - 1e-12)) >= 225

    def reversed_rank(*a):
        r = good(*a)
        return None if r is None else np.where(np.isfinite(r), -r, r)

    monkeypatch.setattr(norms_mod, "_modal_rank", reversed_rank)
    wrong = _starting_levels()
    assert np.sum(wrong < every * (1 - 1e-6)) >= 30
    for _, (A, B, C, D) in CASES[::8]:
        assert hinf_norm(A, B, C, D) == pytest.approx(hinf_norm_bisection(A, B, C, D),
                                                      rel=ORACLE_RTOL)


@pytest.mark.parametrize("kind", ["jordan", "repeated", "clustered", "near_jordan"])
def test_defective_and_repeated_poles(kind):
    """Where the modal ranking's eigenvectors are ill-conditioned or arbitrary (a Jordan
    block, ``-I``, clustered roots of a companion matrix, a Jordan block perturbed by
    1e-12), continuous and discrete norms still agree with the bisection oracles (the
    ranking only chooses which candidates are evaluated exactly)."""
    rng = np.random.default_rng(["jordan", "repeated", "clustered", "near_jordan"].index(kind))
    for trial in range(6):
        n = int(rng.integers(4, 12))
        if kind == "repeated":
            A = -np.eye(n)
        elif kind == "clustered":
            r = -np.abs(-1.0 + 1e-3 * rng.standard_normal(n))
            A = np.zeros((n, n))
            A[:-1, 1:] = np.eye(n - 1)
            A[-1, :] = -np.poly(r)[1:][::-1]
        else:
            A = -0.5 * np.eye(n) + np.diag(np.ones(n - 1), 1)
            if kind == "near_jordan":
                A[-1, 0] = 1e-12
        T = np.eye(n) + 0.3 * rng.standard_normal((n, n))
        A = np.linalg.solve(T, A @ T)
        B = rng.standard_normal((n, 2))
        C = rng.standard_normal((2, n))
        D = rng.standard_normal((2, 2)) * (trial % 2)
        assert hinf_norm(A, B, C, D) == pytest.approx(hinf_norm_bisection(A, B, C, D),
                                                      rel=ORACLE_RTOL)
        Ad = np.eye(n) + 0.01 * A
        assert discrete_hinf_norm(Ad, B, C, D) == pytest.approx(
            discrete_hinf_norm_bisection(Ad, B, C, D), rel=DISCRETE_ORACLE_RTOL)
