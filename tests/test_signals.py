"""The disturbance signals of Section 5.2 and the RMS norm of Section 2, against definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hinfwalk.errors import InputError
from hinfwalk.simulate.signals import (
    DISTURBANCES,
    disturbance_direction,
    get_disturbance,
    rms_norm,
    sines_signal,
    square_signal,
    zero_signal,
)


def test_sines_matches_formula():
    t = np.linspace(-7.0, 40.0, 1001)
    expect = np.array([0.1 * math.sin(v) + 0.1 * math.sin(2 * v) for v in t])
    np.testing.assert_allclose(sines_signal(t), expect, rtol=0, atol=1e-15)
    # its peak: d'(t) = 0.1 cos t + 0.2 cos 2t = 0 -> cos t = (-1 + sqrt(33)) / 8
    c = (-1 + math.sqrt(33)) / 8
    tp = math.acos(c)
    assert sines_signal(tp) == pytest.approx(0.1 * math.sin(tp) * (1 + 2 * c))
    assert np.max(sines_signal(np.linspace(0, 2 * np.pi, 200001))) == pytest.approx(
        float(sines_signal(tp)), abs=1e-9
    )


def test_square_matches_formula_and_is_a_square_wave():
    t = np.linspace(0.01, 100.0, 20011)
    expect = np.array([0.1 * np.sign(math.sin(math.sin(0.2 * v))) for v in t])
    np.testing.assert_array_equal(square_signal(t), expect)
    # values +-0.1 only (away from the switching instants t = 5 pi k)
    away = np.min(np.abs((t / (5 * np.pi)) - np.round(t / (5 * np.pi))), axis=None)
    assert away > 0
    assert set(np.unique(square_signal(t))) == {-0.1, 0.1}
    # period 10 pi, switching at 5 pi k: +0.1 on (0, 5 pi), -0.1 on (5 pi, 10 pi)
    assert square_signal(5 * np.pi - 1e-6) == 0.1
    assert square_signal(5 * np.pi + 1e-6) == -0.1
    assert square_signal(10 * np.pi - 1e-6) == -0.1
    assert square_signal(10 * np.pi + 1e-6) == 0.1
    np.testing.assert_array_equal(square_signal(t + 10 * np.pi)[:-10], square_signal(t)[:-10])
    assert DISTURBANCES["square"].period == pytest.approx(10 * np.pi)
    assert not DISTURBANCES["square"].smooth


def test_zero_and_lookup():
    t = np.linspace(0, 3, 7)
    np.testing.assert_array_equal(zero_signal(t), np.zeros(7))
    assert get_disturbance("sines")(1.0) == pytest.approx(0.1 * math.sin(1) + 0.1 * math.sin(2))
    with pytest.raises(InputError, match="unknown disturbance"):
        get_disturbance("triangle")


def test_rms_norm_of_harmonics():
    # over whole periods: rms(a sin t) = a / sqrt 2; two harmonics add in squares
    t = np.linspace(0, 20 * np.pi, 200001)
    assert rms_norm(t, np.sin(t)) == pytest.approx(1 / math.sqrt(2), rel=1e-8)
    assert rms_norm(t, sines_signal(t)) == pytest.approx(0.1, rel=1e-8)
    ts = np.linspace(0, 10 * np.pi * 4, 400001)
    assert rms_norm(ts, square_signal(ts)) == pytest.approx(0.1, rel=1e-4)
    # vector signal: sum of the squares of the components
    f = np.stack([np.sin(t), 2 * np.cos(t), np.full_like(t, 3.0)], axis=1)
    assert rms_norm(t, f) == pytest.approx(math.sqrt(0.5 + 2.0 + 9.0), rel=1e-8)
    # window start
    g = np.where(t < 10 * np.pi, 100.0, 1.0)
    assert rms_norm(t, g, t_start=10 * np.pi + 1e-3) == pytest.approx(1.0)


def test_direction():
    rho = np.array([0, 3.0, 4.0, 0])
    np.testing.assert_allclose(disturbance_direction(rho), rho / 5)
    np.testing.assert_array_equal(disturbance_direction(rho, "ones"), np.ones(4))
    with pytest.raises(InputError):
        disturbance_direction(np.zeros(4), "rho")
    with pytest.raises(InputError):
        disturbance_direction(rho, "sideways")
