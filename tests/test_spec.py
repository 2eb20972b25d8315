"""Options as data (hinfwalk.design.spec): one list of option names, checked once."""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

from hinfwalk.design import api
from hinfwalk.design.api import design, random_model
from hinfwalk.design.hinf import design_hinf, solve_brl
from hinfwalk.design.spec import (
    Bounds,
    CertificateOptions,
    DesignSpec,
    Sampling,
    SolveOptions,
    Weights,
    option_names,
)
from hinfwalk.errors import InputError


def test_the_option_names_are_the_field_names_and_design_takes_them():
    params = set(inspect.signature(design).parameters)
    keyword = option_names("continuous", keyword=True) | option_names("sampled", keyword=True)
    # every option design() names as a parameter is one (warm start: the controller)
    assert keyword - {"warm", "delay_samples"} <= params
    assert "warm_start" in params
    # and every **options name is documented in design()'s docstring
    doc = design.__doc__
    for name in option_names("continuous", keyword=False) | option_names("sampled",
                                                                          keyword=False):
        assert f"``{name}``" in doc, name
    # the two designs share the solve and certificate options and differ in the bounds
    assert option_names("sampled") - option_names("continuous") == {
        "min_decay", "rate", "integral", "delay_samples"}
    assert option_names("continuous") - option_names("sampled") == {
        "p_max", "ellipsoid_points", "max_pole", "eta_min", "scale", "warm"}


def test_design_rejects_a_name_that_is_no_option_and_lists_the_known_ones():
    m = random_model(0)
    with pytest.raises(InputError,
                       match="known: ellipsoid_points, eta_min, gain_fill, margin"):
        design(m, "hinf", rate=None, bogus=1)
    with pytest.raises(InputError,
                       match="for the sampled design; known: gain_fill, margin, max_cond"):
        design(m, "hinf", discrete=True, max_pole=10.0)
    # negative control: a known option passes the check
    assert design(m, "hinf", rate=None, max_pole=1e4).certificate.valid


@pytest.mark.parametrize("part, kw, match", [
    (Weights, {"alpha": 0.0}, "alpha must be a positive"),
    (Weights, {"beta": -1.0}, "beta must be a non-negative"),
    (Weights, {"objective": "min"}, "objective must be 'paper' or 'gamma'"),
    (Bounds, {"max_cond": 0.5}, "max_cond must be >= 1"),
    (Bounds, {"max_gain": float("nan")}, "max_gain must be a positive"),
    (Bounds, {"eta_min": -1e-3}, "eta_min must be a non-negative"),
    (Bounds, {"gain_fill": 1.5}, "gain_fill must lie in"),
    (Sampling, {"rate": -5.0}, "rate must be a positive"),
    (SolveOptions, {"margin": "x"}, "margin must be a number"),
    (CertificateOptions, {"robust_samples": 2.5}, "robust_samples must be an integer"),
])
def test_each_part_checks_its_values_when_made(part, kw, match):
    with pytest.raises(InputError, match=match):
        part(**kw)
    part()  # negative control: the defaults are valid


def test_replace_routes_by_name_and_checks_again():
    spec = DesignSpec.from_options(alpha=2.0, max_gain=100.0)
    out = spec.replace(max_cond=1e3, margin=0.0)
    assert (out.bounds.max_cond, out.solve.margin, out.bounds.max_gain) == (1e3, 0.0, 100.0)
    assert spec.bounds.max_cond is None  # frozen: the original is unchanged
    with pytest.raises(InputError, match="max_cond must be >= 1"):
        spec.replace(max_cond=0.5)
    with pytest.raises(InputError, match="options of the sampled design"):
        spec.replace(rate=500.0)
    with pytest.raises(InputError, match="unknown option"):
        spec.replace(bogus=1)


def test_for_model_checks_the_shapes():
    b = Bounds(max_torque=3.0, ellipsoid_points=[[1.0, 2.0]])
    out = b.for_model(2, 3)
    assert out.max_torque.tolist() == [3.0, 3.0, 3.0] and out.ellipsoid_points.shape == (1, 2)
    with pytest.raises(InputError, match="one per joint"):
        Bounds(max_torque=[1.0, 2.0]).for_model(2, 3)
    with pytest.raises(InputError, match="rows of length 3"):
        Bounds(ellipsoid_points=[[1.0, 2.0]]).for_model(3, 1)


def test_a_spec_and_its_keywords_give_the_same_design_bit_for_bit():
    m = random_model(3)
    kw = dict(alpha=1.0, beta=1e-3, max_cond=1e3, max_gain=50.0, solver="CLARABEL")
    by_kw = design_hinf(m, **kw)
    by_spec = design_hinf(m, DesignSpec.from_options(**kw))
    assert np.array_equal(by_kw.K, by_spec.K) and by_kw.gamma == by_spec.gamma
    # and the public design() (which builds the spec from its keywords) agrees
    pub = design(m, "hinf", rate=None, **kw)
    assert np.array_equal(pub.K, by_kw.K)
    # negative control: another option value gives another gain
    other = design_hinf(m, dataclasses.replace(DesignSpec.from_options(**kw),
                                               weights=Weights(alpha=10.0, beta=1e-3)))
    assert not np.array_equal(other.K, by_kw.K)


def test_a_retry_is_a_replace_of_one_part():
    m = random_model(1)
    spec = DesignSpec.from_options(max_cond=1e3, solver="CLARABEL")
    a = solve_brl(m.A_r, m.B, m.A_rho, m.C, spec=spec)
    b = solve_brl(m.A_r, m.B, m.A_rho, m.C, spec=spec.replace(scale=False))
    # the scaling is an exact change of coordinates: the same optimum (tested in
    # test_design against its own route); the two solves are distinct problems
    assert a.scaling.to_dict() != b.scaling.to_dict()
    assert abs(a.gamma - b.gamma) <= 1e-4 * a.gamma


def test_api_keeps_its_public_defaults():
    # design() adds the default conditioning bound; the spec's own default is none
    assert DesignSpec().bounds.max_cond is None
    ctrl = design(random_model(0), "hinf", rate=None)
    assert ctrl.options["max_cond"] == api.DEFAULT_MAX_COND
