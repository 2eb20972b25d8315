"""Worst case over the admissible uncertainty: bounds bracket, attained lower bound, search
beats sampling, hand-worked cases, stability margin, bad input, chunk independence."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from hinfwalk.analysis.norms import hinf_norm
from hinfwalk.analysis.worstcase import (
    discrete_uncertain_loop,
    fixed_k_lmi_bound,
    mu_bound_at,
    realization,
    realization_norm,
    sample_norms,
    stability_margin,
    uncertain_loop,
    worst_case,
    worst_case_loop,
    worst_F_search,
)
from hinfwalk.errors import InputError
from hinfwalk.model.linear import Uncertainty


def _random_model(seed):
    """A small random model (10) with a stabilizing K and random blocks."""
    from hinfwalk.design.api import random_model

    rng = np.random.default_rng(seed)
    m = random_model(seed)
    n, mu, s = m.n_active, m.n_input, m.A_rho.shape[1]
    import scipy.linalg as sla

    X = sla.solve_continuous_are(m.A_r, m.B, np.eye(n), np.eye(mu))
    K = -m.B.T @ X
    k = [int(rng.integers(1, 3)) for _ in range(3)]
    unc = Uncertainty(
        M1=0.3 * rng.standard_normal((n, k[0])), N1=rng.standard_normal((k[0], n)),
        M2=0.3 * rng.standard_normal((n, k[1])), N2=rng.standard_normal((k[1], mu)) * 0.2,
        M3=0.3 * rng.standard_normal((n, k[2])), N3=rng.standard_normal((k[2], s)),
    )
    return m.with_uncertainty(unc), K


@pytest.fixture(scope="module")
def quadruped():
    from hinfwalk.design.api import design
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = design(m, "robust", rate=None)
    return m, c


@pytest.fixture(scope="module")
def quadruped_result(quadruped):
    m, c = quadruped
    return worst_case(m, c, 1.0, samples=50, seed=0)


def test_quadruped_bracket_and_attained_lower(quadruped, quadruped_result):
    m, c = quadruped
    r = quadruped_result
    L = uncertain_loop(m, c.K)
    assert 0 < r.lower <= r.upper
    assert r.upper == min(r.upper_fixed_K_lmi, r.upper_mu)
    # the design's own (P, eps) are feasible for the fixed-K LMI: its optimum is below gamma
    assert r.upper_fixed_K_lmi <= c.gamma * (1 + 1e-6)
    # admissible and attained: the exact norm of lower_F is the reported lower bound
    for F in r.lower_F:
        assert np.linalg.norm(F, 2) <= 1.0 + 1e-12
    assert realization_norm(L, r.lower_F)[0] == pytest.approx(r.lower, rel=1e-12)
    # independent route: the perturbed model's closed loop, built by hand
    unc = m.uncertainty
    F1, F2, F3 = r.lower_F
    A = m.A_r + unc.M1 @ F1 @ unc.N1 + (m.B + unc.M2 @ F2 @ unc.N2) @ c.K
    assert hinf_norm(A, m.A_rho + unc.M3 @ F3 @ unc.N3, m.C) == pytest.approx(r.lower, rel=1e-7)
    d = r.to_dict()
    assert set(d) == {"kappa", "design_gamma", "worst_case", "stability_margin", "samples"}
    assert set(d["worst_case"]) == {"upper", "upper_method", "upper_fixed_K_lmi", "upper_mu",
                                    "lower", "lower_F", "peak_frequency_rad_s",
                                    "ratio_upper_lower"}
    assert set(d["stability_margin"]) == {"lower", "upper", "F"}
    assert set(d["samples"]) == {"count", "max", "mean", "min"}


def test_quadruped_search_beats_1000_samples(quadruped, quadruped_result):
    m, c = quadruped
    L = uncertain_loop(m, c.K)
    s = sample_norms(L, 1.0, 123, 0, 1000)
    assert np.all(np.isfinite(s))
    # measured: lower 0.5225 vs the best of 1000 samples ~0.34 (a search that only samples
    # would fail this)
    assert quadruped_result.lower >= s.max()


def test_random_systems_bracket():
    """lower <= upper on 100 random systems with random blocks; F admissible, attained.

    Upper bounds: the scaled small gain at the lower bound's own peak frequency (a bound on
    every realization's sigma_max there, so it must hold with no grid), and on every
    25th system the fixed-K LMI (15) too (rigorous over all frequencies)."""
    checked = lmis = 0
    for seed in range(100):
        m, K = _random_model(seed)
        L = uncertain_loop(m, K)
        kappa = 0.5
        low = worst_F_search(L, kappa, restarts=0, seed=seed, outer=2, inner=8)
        if not math.isfinite(low["lower"]):
            continue  # a destabilizing F: the worst case is infinite (no upper bound exists)
        for F in low["F"]:
            assert np.linalg.norm(F, 2) <= kappa * (1 + 1e-12)
        assert realization_norm(L, low["F"])[0] == pytest.approx(low["lower"], rel=1e-12)
        w = low["peak_frequency_rad_s"]
        up = mu_bound_at(L, 0.0 if not math.isfinite(w) else w, kappa)
        assert low["lower"] <= up * (1 + 1e-6)
        if seed % 25 == 0:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                g = fixed_k_lmi_bound(L, kappa)["gamma"]
            assert low["lower"] <= g * (1 + 1e-6)
            lmis += math.isfinite(g)
        checked += 1
    assert checked >= 70 and lmis >= 2


def test_random_systems_lower_beats_1000_samples():
    for seed in (3, 11):
        m, K = _random_model(seed)
        L = uncertain_loop(m, K)
        s = sample_norms(L, 0.5, seed, 0, 1000)
        low = worst_F_search(L, 0.5, restarts=4, seed=seed)
        assert low["lower"] >= s[np.isfinite(s)].max()


@pytest.mark.parametrize("kappa", [0.6, 1.0])
def test_first_order_pole_uncertainty_hand_worked(kappa):
    # x' = (-a + m F n) x + b rho, z = c x, |F| <= kappa: the norm of realization F is
    # |b c| / (a - m n F) (peak at w = 0); the worst case is the end F = sign(m n) kappa:
    # |b c| / (a - |m n| kappa), finite while |m n| kappa < a (stability margin a / |m n|)
    from hinfwalk.model.linear import ConstrainedLinearModel  # noqa: F401  (documentation)

    a, mm, nn, b, c = 2.0, 0.5, 1.5, 1.0, 3.0
    from hinfwalk.analysis.worstcase import UncertainLoop

    L = UncertainLoop(
        A=np.array([[-a]]), Bw=np.array([[mm, 0.0, 0.0]])[:, :1], Bp=np.array([[b]]),
        Cq=np.array([[nn]]), Cz=np.array([[c]]), Dqw=np.zeros((1, 1)), Dqp=np.zeros((1, 1)),
        Dzw=np.zeros((1, 1)), Dzp=np.zeros((1, 1)), w_sizes=(1,), q_sizes=(1,))
    expect = abs(b * c) / (a - abs(mm * nn) * kappa)
    r = worst_case_loop(L, kappa, samples=100, seed=1)
    assert r.lower == pytest.approx(expect, rel=1e-8)
    assert float(r.lower_F[0][0, 0]) == pytest.approx(kappa)  # the end of the interval
    # both upper bounds are tight for one scalar block (Young / small gain are exact here)
    assert r.upper_mu == pytest.approx(expect, rel=1e-5)
    assert r.upper_fixed_K_lmi == pytest.approx(expect, rel=1e-5)
    assert r.samples.max() <= expect * (1 + 1e-9)
    # stability margin a / |m n|
    assert r.margin_upper == pytest.approx(a / abs(mm * nn), rel=1e-9)
    assert r.margin_lower == pytest.approx(a / abs(mm * nn), rel=2e-3)


def test_decoupled_diagonal_system_hand_worked():
    # three decoupled modes x_i' = (-a_i + m_i F_i n_i) x_i + rho_i, z_i = x_i: the loop is
    # diagonal, its norm the largest mode's 1 / (a_i - |m_i n_i| F_i); the worst case is
    # the largest single-mode worst case max_i 1 / (a_i - |m_i n_i| kappa)
    from hinfwalk.analysis.worstcase import UncertainLoop

    a = np.array([3.0, 1.0, 2.0])
    mn = np.array([0.5, 0.4, 1.2])
    kappa = 1.0
    L = UncertainLoop(
        A=np.diag(-a), Bw=np.diag(mn), Bp=np.eye(3), Cq=np.eye(3), Cz=np.eye(3),
        Dqw=np.zeros((3, 3)), Dqp=np.zeros((3, 3)), Dzw=np.zeros((3, 3)), Dzp=np.zeros((3, 3)),
        w_sizes=(1, 1, 1), q_sizes=(1, 1, 1))
    per_mode = 1.0 / (a - mn * kappa)
    expect = float(per_mode.max())
    r = worst_case_loop(L, kappa, samples=50, seed=0)
    assert r.lower == pytest.approx(expect, rel=1e-8)
    assert r.upper_mu == pytest.approx(expect, rel=1e-4)
    assert r.lower <= r.upper
    # stability margin: the first mode to go unstable, min_i a_i / |m_i n_i|
    assert r.margin_upper == pytest.approx(float((a / mn).min()), rel=1e-9)


def test_stability_margin_inside_and_outside(quadruped):
    m, c = quadruped
    L = uncertain_loop(m, c.K)
    sm = stability_margin(L, seed=0)
    assert 0 < sm["lower"] <= sm["upper"] < math.inf
    F = sm["F"]
    size = max(np.linalg.norm(X, 2) for X in F)
    assert size == pytest.approx(sm["upper"], rel=1e-12)

    def absc(t):
        A, _, _, _ = realization(L, [t * X for X in F])
        return float(np.max(np.linalg.eigvals(A).real))

    # just outside the upper's F: unstable; inside the lower bound along it: stable
    assert absc(1.0 + 1e-6) > 0
    assert absc(sm["lower"] / sm["upper"] * (1 - 1e-6)) < 0
    # and every sampled realization of size lower is stable
    s = sample_norms(L, sm["lower"] * 0.999, 5, 0, 200)
    assert np.all(np.isfinite(s))


def test_discrete_loop_hook():
    # the first-order hand case, sampled exactly: x[k+1] = (e^{-a h} + m F n) x + b rho
    h, p0, mm, nn, b, c = 0.01, math.exp(-0.5), 0.2, 0.5, 1.0, 1.0
    L = discrete_uncertain_loop([[p0]], [[mm]], [[b]], [[nn]], [[c]], (1,), (1,), h)
    # |G(z)| = |b c| / |z - p0 - m n F|, largest at z = 1 with F = +kappa
    expect = abs(b * c) / (1 - p0 - mm * nn)
    r = worst_case_loop(L, 1.0, samples=50, seed=0)
    assert r.lower == pytest.approx(expect, rel=1e-8)
    assert r.upper_mu == pytest.approx(expect, rel=1e-4)
    assert math.isnan(r.upper_fixed_K_lmi) and r.upper == r.upper_mu
    # spectral radius reaches 1 at F = (1 - p0) / (m n)
    assert r.margin_upper == pytest.approx((1 - p0) / (mm * nn), rel=1e-9)


def test_samples_do_not_depend_on_chunks(quadruped):
    m, c = quadruped
    L = uncertain_loop(m, c.K)
    whole = sample_norms(L, 1.0, 9, 0, 30)
    parts = np.concatenate([sample_norms(L, 1.0, 9, 0, 7), sample_norms(L, 1.0, 9, 7, 13),
                            sample_norms(L, 1.0, 9, 20, 10)])
    assert np.array_equal(whole, parts)


def test_bad_input(quadruped):
    m, c = quadruped
    with pytest.raises(InputError, match="kappa"):
        worst_case(m, c, 0.0)
    with pytest.raises(InputError, match="kappa"):
        worst_case(m, c, -1.0)
    with pytest.raises(InputError, match="uncertainty"):
        worst_case(m.with_uncertainty(None), c)
    other, K = _random_model(0)
    with pytest.raises(InputError, match="another model"):
        worst_case(other, c)
    # same shapes, other model: detected from the stored closed loop
    import dataclasses

    shifted = dataclasses.replace(m, A_r=m.A_r + 0.1)
    with pytest.raises(InputError, match="another model"):
        worst_case(shifted, c)


def test_cli_analyze(tmp_path, quadruped):
    import json

    from hinfwalk.cli import main
    from hinfwalk.design.types import save_controller

    m, c = quadruped
    save_controller(c, tmp_path / "c" / "controller.json")
    assert main(["analyze", "--model", "flat-quadruped", "--controller", str(tmp_path / "c"),
                 "--kappa", "0", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad" / "analysis.json").exists()
    assert main(["analyze", "--model", "flat-quadruped", "--controller",
                 str(tmp_path / "c" / "controller.json"), "--samples", "20", "--seed", "3",
                 "--out", str(tmp_path / "a")]) == 0
    d = json.loads((tmp_path / "a" / "analysis.json").read_text())
    assert d["samples"]["count"] == 20 and d["kappa"] == 1.0
    assert d["worst_case"]["lower"] <= d["worst_case"]["upper"]
    assert set(d["worst_case"]["lower_F"]) == {"F1", "F2", "F3"}
    assert (tmp_path / "a" / "analysis.png").stat().st_size > 10_000


def test_destabilizing_F_found_first_no_upper_bound_solved(monkeypatch):
    # the first-order hand case at kappa = 3, beyond its stability margin a / |m n| = 2.667:
    # the search finds the destabilizing end F = kappa, so the worst case is infinite and
    # neither upper bound is computed (each would raise here); below the margin both are
    from test_fixed_k import _first_order

    import hinfwalk.analysis.worstcase as wc

    L = _first_order()
    calls = []

    def refuse(*a, **k):
        calls.append(a)
        raise AssertionError("an upper bound was computed for an unbounded worst case")

    monkeypatch.setattr(wc, "fixed_k_lmi_bound", refuse)
    monkeypatch.setattr(wc, "mu_upper_bound", refuse)
    r = worst_case_loop(L, 3.0, samples=0, seed=0, restarts=1, margin=False)
    assert r.lower == math.inf and r.upper == math.inf and r.upper_method == "none"
    assert r.upper_fixed_K_lmi == math.inf and r.upper_mu == math.inf
    assert "destabilizes" in r.details["lmi"]["status"] and not calls
    # negative control: inside the margin the lower bound is finite and both are asked for
    with pytest.raises(AssertionError, match="upper bound was computed"):
        worst_case_loop(L, 2.0, samples=0, seed=0, restarts=1, margin=False)
    assert calls
