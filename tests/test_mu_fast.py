"""The scaled small-gain bound's fast evaluation (``_Scaled``) against the plain route."""

from __future__ import annotations

import numpy as np
import pytest
from test_worstcase import _random_model

from hinfwalk.analysis.lft import loop_response, uncertain_loop
from hinfwalk.analysis.mu import _mu_gamma, _mu_rs, _Scaled, mu_upper_bound


def _close(a, b, rtol=1e-9):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return bool(np.all((a == b) | (np.abs(a - b) <= rtol * np.maximum(np.abs(a), np.abs(b)))))


@pytest.mark.parametrize("seed", [3])
def test_fast_route_equals_reference(seed):
    m, K = _random_model(seed)
    L = uncertain_loop(m, K)
    fast = mu_upper_bound(L, 0.5, points=4, refine=1)
    ref = mu_upper_bound(L, 0.5, points=4, refine=1, reference=True)
    assert fast["grid_points"] == ref["grid_points"]
    for k in ("gamma", "frequency_rad_s", "scalings"):
        assert _close(fast[k], ref[k]), (k, fast[k], ref[k])
    # negative control: the comparison sees a change of the problem (another kappa)
    other = mu_upper_bound(L, 0.55, points=4, refine=1)
    assert not _close(other["gamma"], ref["gamma"])


def test_scaled_values_bitwise_and_infeasible():
    m, K = _random_model(1)
    L = uncertain_loop(m, K)
    M = loop_response(L, 0.7)
    sc = _Scaled(L, M, 0.8)
    rng = np.random.default_rng(0)
    for lx in rng.normal(0.0, 2.0, (20, len(L.w_sizes))):
        assert sc.gamma(lx) == _mu_gamma(L, M, 0.8, lx)
        assert sc.rs(lx) == _mu_rs(L, M, 0.8, lx)
    # a kappa far too large: no scaling proves robust stability, both say inf
    big = _Scaled(L, M, 1e6)
    assert big.gamma(np.zeros(len(L.w_sizes))) == _mu_gamma(L, M, 1e6, np.zeros(len(L.w_sizes)))
    assert big.gamma(np.zeros(len(L.w_sizes))) == np.inf
