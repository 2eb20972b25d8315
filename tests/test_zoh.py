"""The one ZOH computation: ``discretize_zoh`` against scipy's ``cont2discrete``, and its
delta form ``phi1`` (which calls it) against the identities it must satisfy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as ss

from hinfwalk.errors import InputError
from hinfwalk.lti.sampled import discretize_zoh, phi1


@pytest.mark.parametrize("T", [1e-3, 0.05, 0.7])
def test_phi1_is_the_zoh_of_the_identity(T):
    rng = np.random.default_rng(7)
    A = rng.standard_normal((6, 6))
    B = rng.standard_normal((6, 2))
    ref = ss.cont2discrete((A, B, np.eye(6), np.zeros((6, 2))), T, method="zoh")
    P1 = phi1(A, T)
    # e^{AT} = I + T Phi_1 A and Bd = T Phi_1 B, both against scipy's ZOH
    np.testing.assert_allclose(np.eye(6) + T * P1 @ A, ref[0], rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(T * P1 @ B, ref[1], rtol=1e-11, atol=1e-12)
    # the same numbers as the augmented exponential written out
    M = np.zeros((12, 12))
    M[:6, :6], M[:6, 6:] = A * T, np.eye(6) * T
    np.testing.assert_array_equal(P1, sla.expm(M)[:6, 6:] / T)
    # negative control: Tustin's map is not the ZOH
    tustin = ss.cont2discrete((A, B, np.eye(6), np.zeros((6, 2))), T, method="bilinear")
    assert np.max(np.abs(T * P1 @ B - tustin[1])) > 1e-9 * np.max(np.abs(tustin[1]))


def test_phi1_checks_its_arguments():
    with pytest.raises(InputError):
        phi1(np.eye(2), 0.0)
    with pytest.raises(InputError):
        phi1(np.ones((2, 3)), 0.1)
    with pytest.raises(InputError):
        discretize_zoh(np.eye(2), np.ones((2, 1)), float("nan"))
