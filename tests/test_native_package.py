"""The native solver as a package: its validated settings and its one namespace.

The settings against the keyword form of the same solve (bit for bit: the same
options, two routes); the namespace by a switch set on the package and read in the
module of the iteration (negative control: a name set on a module only, not the
package, does not reach the other modules).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_native import _random_problem

from hinfwalk.design.backends import native
from hinfwalk.design.backends.native import loop, settings


@pytest.mark.parametrize("field, value", [
    ("tol", -1e-8), ("tol", 0.0), ("tol", float("nan")), ("tol_feas", float("inf")),
    ("max_iter", -1), ("max_iter", 2.5), ("max_iter", True), ("qr_size", -5),
    ("engine", "fast"), ("verbose", "yes"),
])
def test_settings_reject_bad_values_naming_them(field, value):
    with pytest.raises(ValueError, match=field):
        native.Settings(**{field: value})
    with pytest.raises(ValueError, match=field):
        native.solve(_random_problem("hinf", 0), **{field: value})


def test_settings_accept_numpy_numbers_and_are_frozen():
    st = native.Settings(tol=np.float64(1e-7), max_iter=np.int64(50), qr_size=0)
    assert st.max_iter == 50
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.tol = 1.0  # type: ignore[misc]


def test_settings_and_keywords_give_the_same_solve():
    pb = _random_problem("robust", 1)
    by_kw = native.solve(pb, tol=1e-6, max_iter=40, engine="python")
    by_st = native.solve(pb, settings=native.Settings(tol=1e-6, max_iter=40, engine="python"))
    assert by_kw.status == by_st.status == "optimal"
    assert by_kw.iterations == by_st.iterations
    np.testing.assert_array_equal(by_kw.x, by_st.x)
    # a looser tolerance than the default stops earlier (the setting is read)
    tight = native.solve(pb, engine="python")
    assert by_st.iterations < tight.iterations
    with pytest.raises(ValueError, match="not both"):
        native.solve(pb, tol=1e-6, settings=native.Settings())


def test_a_name_set_on_the_package_reaches_the_iteration(monkeypatch):
    assert loop.BATCHED_N == settings.BATCHED_N == native.BATCHED_N
    pb = _random_problem("hinf", 0)
    plain = native.solve(pb, engine="python")
    monkeypatch.setattr(native, "BATCHED_N", 0)
    assert loop.BATCHED_N == 0 and settings.BATCHED_N == 0
    large = native.solve(pb, engine="python")
    assert large.single_iterations > 0  # the large problems' path ran
    monkeypatch.undo()
    assert loop.BATCHED_N == native.BATCHED_N == 1000
    # negative control: set on one module only, the iteration does not see it
    monkeypatch.setattr(settings, "BATCHED_N", 0)
    again = native.solve(pb, engine="python")
    assert again.single_iterations == 0
    assert again.iterations == plain.iterations
