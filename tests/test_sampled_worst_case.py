"""The sampled loop of a sampled controller (:mod:`hinfwalk.lti.sampled_law`) and
``hinfwalk analyze`` on it.

Independent routes: the loops are assembled again here by hand from scipy's matrix
exponential (no function of the package), their norms computed again by python-control
(SLICOT); the first-order LFT is compared with the exact ZOH of each realization.
Negative controls: the continuous loop ``u = K r``, the loop without its delay and the
LFT without its ``(T/2)`` terms each give other numbers, by more than the tolerances.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from hinfwalk.design.api import random_model
from hinfwalk.errors import InputError
from hinfwalk.lti.norms import hinf_norm
from hinfwalk.lti.sampled import discrete_hinf_norm
from hinfwalk.lti.sampled_law import (
    SampledLaw,
    law_lft,
    law_loop,
    law_loop_realization,
    perturbed_plant,
)

RATE = 200.0


def _zoh(A, B, T):
    """ZOH by one matrix exponential (scipy), independent of the package's."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * T)
    return E[:n, :n], E[:n, n:]


def _loop_by_hand(A_r, B, A_rho, C, K, K_u, T, *, delay=True):
    """``[r; u][k+1] = [[Ad, Bd], [K, K_u]] [r; u][k] + [Ed; 0] rho`` (one sample late), or
    ``r[k+1] = (Ad + Bd K) r + Ed rho`` with ``delay=False``."""
    n, m = B.shape
    Ad, G = _zoh(A_r, np.hstack([B, A_rho]), T)
    Bd, Ed = G[:, :m], G[:, m:]
    if not delay:
        return Ad + Bd @ K, Ed, C
    A = np.block([[Ad, Bd], [K, K_u]])
    return A, np.vstack([Ed, np.zeros((m, Ed.shape[1]))]), np.hstack([C, np.zeros((C.shape[0], m))])


def _control_norm(A, B, C, T):
    control = pytest.importorskip("control")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return float(control.system_norm(
                control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])), T), p="inf"))
        except Exception as exc:  # noqa: BLE001 - slycot missing: the route is skipped
            pytest.skip(f"python-control's norm unavailable: {exc}")


@pytest.fixture(scope="module")
def sampled():
    """A small random model (10) (4 states, 2 inputs) and its sampled H-infinity design at
    RATE Hz (the controller ``hinfwalk design --discrete`` writes)."""
    from hinfwalk.design.api import design

    m = random_model(3, n_dof=2, m=2, s=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        c = design(m, "hinf", discrete=True, rate=RATE)
    return m, c


def test_law_lft_is_the_exact_zoh_to_first_order_with_its_half_sample_terms():
    m = random_model(1)
    rng = np.random.default_rng(0)
    n, k = m.n_active, m.n_input
    law = SampledLaw(0.1 * rng.normal(size=(k, n)), 50.0, 1, 0.2 * rng.normal(size=(k, k)))
    unc = m.uncertainty
    lf = law_lft(m.A_r, m.B, m.A_rho, m.C, law, unc)
    A0 = law_loop(m.A_r, m.B, m.A_rho, m.C, law)[0]
    np.testing.assert_array_equal(lf.A, A0)  # F = 0: the nominal loop itself
    k1 = lf.q_sizes[0]
    Cq_old = lf.Cq.copy()  # the form without the (T/2) terms (the negative control)
    Cq_old[:k1] = 0.0
    Cq_old[:k1, :n] = unc.N1
    errs_new, errs_old = [], []
    for eps in (1e-2, 1e-3):
        Fs = [eps * rng.normal(size=(a, b)) for a, b in zip(lf.w_sizes, lf.q_sizes, strict=True)]
        Fm = sla.block_diag(*Fs)
        exact = law_loop_realization(m.A_r, m.B, m.A_rho, m.C, law, unc, Fs)[0]
        # and again by hand: the perturbed plant's own ZOH, the loop assembled here
        Ai, Bi, Ri = perturbed_plant(m.A_r, m.B, m.A_rho, unc, Fs)
        hand = _loop_by_hand(Ai, Bi, Ri, m.C, law.K, law.K_u, law.period)[0]
        assert np.abs(exact - hand).max() <= 1e-12 * np.abs(hand).max()
        errs_new.append(np.abs(A0 + lf.Bw @ Fm @ lf.Cq - exact).max())
        errs_old.append(np.abs(A0 + lf.Bw @ Fm @ Cq_old - exact).max())
        assert errs_new[-1] < 0.1 * errs_old[-1], (errs_new, errs_old)
    # first order in F: the error falls at least like eps^1 (not slower)
    assert errs_new[1] < 0.2 * errs_new[0]


def test_sampled_law_reads_every_entry_and_rejects_a_bad_one():
    K = np.ones((2, 3))
    law = SampledLaw.from_sampling(K, {"rate_hz": 100, "delay_samples": 1, "K_u": np.eye(2),
                                      "integral": {"K_i": np.ones((2, 1)), "rows": [2]}})
    assert law.rows == (2,) and law.delay_samples == 1 and law.period == 0.01
    with pytest.raises(InputError, match="rate_hz"):
        SampledLaw.from_sampling(K, {})
    with pytest.raises(InputError, match="one sample"):
        SampledLaw.from_sampling(K, {"rate_hz": 100, "delay_samples": 2, "K_u": np.eye(2)})
    with pytest.raises(InputError, match="K_i"):
        SampledLaw.from_sampling(K, {"rate_hz": 100, "integral": {"K_i": np.ones((2, 2)),
                                                                  "rows": [0]}})


def test_analyze_brackets_the_sampled_loop_not_the_continuous_one(sampled, tmp_path):
    from hinfwalk.cli import main
    from hinfwalk.design.types import save_controller
    from hinfwalk.model.linear import save_model

    m, c = sampled
    save_model(m, tmp_path / "model.json")
    save_controller(c, tmp_path / "c" / "controller.json")
    assert main(["analyze", "--model", str(tmp_path / "model.json"), "--controller",
                 str(tmp_path / "c"), "--samples", "8", "--seed", "1", "-q",
                 "--out", str(tmp_path / "a")]) == 0
    d = json.loads((tmp_path / "a" / "analysis.json").read_text())
    lp = d["loop"]
    assert lp["kind"] == "sampled" and lp["rate_hz"] == RATE and lp["delay_samples"] == 1
    # the nominal norm: the loop assembled by hand, its norm by the package and by SLICOT
    T = 1.0 / RATE
    K, K_u = np.asarray(c.K), np.asarray(c.sampling["K_u"])
    A, B, C = _loop_by_hand(m.A_r, m.B, m.A_rho, m.C, K, K_u, T)
    ref = discrete_hinf_norm(A, B, C)
    assert lp["nominal_hinf_norm"] == pytest.approx(ref, rel=1e-7)
    assert lp["nominal_hinf_norm"] == pytest.approx(_control_norm(A, B, C, T), rel=1e-5)
    # negative controls: the continuous loop u = K r, the loop without K_u, without the delay
    cont = hinf_norm(m.A_r + m.B @ K, m.A_rho, m.C)
    no_ku = discrete_hinf_norm(*_loop_by_hand(m.A_r, m.B, m.A_rho, m.C, K, 0 * K_u, T))
    A0, B0, C0 = _loop_by_hand(m.A_r, m.B, m.A_rho, m.C, K, K_u, T, delay=False)
    no_delay = (discrete_hinf_norm(A0, B0, C0) if np.max(np.abs(np.linalg.eigvals(A0))) < 1
                else np.inf)
    for other in (cont, no_ku, no_delay):
        assert abs(other - lp["nominal_hinf_norm"]) > 1e-4 * lp["nominal_hinf_norm"]
    # the bracket: attained lower bound on the LFT, and its F on the exactly sampled plant
    wc = d["worst_case"]
    assert lp["nominal_hinf_norm"] <= wc["lower"] * (1 + 1e-9) <= wc["upper"] * (1 + 1e-9)
    # both upper bounds on the unit circle: the delta-form fixed-K LMI and the scaled small
    # gain, each above the attained lower bound
    assert np.isfinite(wc["upper_fixed_K_lmi"]) and np.isfinite(wc["upper_mu"])
    assert wc["lower"] <= min(wc["upper_fixed_K_lmi"], wc["upper_mu"]) * (1 + 1e-7)
    Fs = [np.asarray(wc["lower_F"][f"F{i}"]) for i in (1, 2, 3)]
    Ai, Bi, Ri = perturbed_plant(m.A_r, m.B, m.A_rho, m.uncertainty, Fs)
    exact = discrete_hinf_norm(*_loop_by_hand(Ai, Bi, Ri, m.C, K, K_u, T))
    assert lp["lower_exact_zoh"] == pytest.approx(exact, rel=1e-7)
    assert lp["lower_exact_zoh"] == pytest.approx(wc["lower"], rel=1e-3)
    assert lp["samples_exact_zoh"]["count"] == d["samples"]["count"] == 8
    assert lp["samples_exact_zoh"]["max_relative_difference_to_lft"] < 1e-3


def test_analyze_names_a_sampled_controller_of_another_model(sampled):
    import dataclasses

    from hinfwalk.analysis.worstcase import worst_case

    m, c = sampled
    with pytest.raises(InputError, match="another model"):
        worst_case(dataclasses.replace(m, A_r=m.A_r + 0.1), c, samples=0, margin=False)
