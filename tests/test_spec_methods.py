"""The observer-based design's and CLQR's options as spec dataclasses: the same names and
checks as the keywords of ``design()``, one list of names each."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hinfwalk.design import observer
from hinfwalk.design.api import design, random_model
from hinfwalk.design.spec import ClqrOptions, ObserverOptions
from hinfwalk.errors import InputError


@pytest.mark.parametrize("bad, match", [
    (dict(decay_rate=-1.0), "decay_rate"), (dict(max_cond=0.5), "max_cond"),
    (dict(compensation="none"), "compensation"), (dict(margin=0.0), "margin"),
    (dict(rtol=float("nan")), "rtol"), (dict(feedback="state"), "feedback"),
    (dict(grid_workers=3), "grid_workers"), (dict(grid_workers=True), "grid_workers"),
    (dict(bogus=1), "unknown option"),
])
def test_observer_options_reject_bad_values(bad, match):
    with pytest.raises(InputError, match=match):
        ObserverOptions.from_options(**bad)
    # the design reads them there: the same error before any solve
    with pytest.raises(InputError, match=match):
        observer.design_observer(random_model(0), **bad)


def test_observer_options_defaults_and_names():
    o = ObserverOptions()
    assert o.margin == observer.DEFAULT_MARGIN and o.max_cond == 1e4
    assert set(ObserverOptions.names()) == observer._KNOWN_OPTIONS
    assert ObserverOptions(max_cond=None).max_cond is None
    assert ObserverOptions.from_options(scale=0).scale is False
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.margin = 1.0  # type: ignore[misc]


def test_clqr_options_through_design():
    m = random_model(1)
    with pytest.raises(InputError, match="unknown option"):
        design(m, "clqr", rate=None, q_integral=1.0)  # a DLQR option only
    with pytest.raises(InputError, match="unknown option"):
        design(m, "clqr", rate=None, bogus=1)
    with pytest.raises(InputError, match="rtol"):
        ClqrOptions(rtol=-1.0)
    assert ClqrOptions.names(sampled=True) == ("rtol", "q_integral")
    a = design(m, "clqr", rate=None)
    b = design(m, "clqr", rate=None, rtol=1e-5)
    np.testing.assert_array_equal(a.K, b.K)
    d = design(m, "clqr", discrete=True, rate=500.0, q_integral=3.0)
    assert d.options["discrete"] is True
