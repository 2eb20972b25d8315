"""Tests of the Bounded-Real-Lemma bound: against the exact norm (Hamiltonian and
slycot), between two SDP solvers, and on a high-gain closed loop."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest
import scipy.linalg as sla

from hinfwalk.analysis.brl import brl_bound, brl_margin
from hinfwalk.errors import InaccurateSolutionError, InputError


def _random_stable(rng, n, m, p, with_d=False):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.1, 1.0)) * np.eye(n)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = 0.5 * rng.standard_normal((p, m)) if with_d else np.zeros((p, m))
    return A, B, C, D


@pytest.mark.parametrize("seed", range(4))
def test_bound_is_tight_and_valid(seed):
    rng = np.random.default_rng(seed)
    A, B, C, D = _random_stable(rng, int(rng.integers(2, 9)), 3, 2, with_d=bool(seed % 2))
    res = brl_bound(A, B, C, D)
    ref = control.linfnorm(control.ss(A, B, C, D))[0]
    assert res.status == "optimal" and res.solver == "CLARABEL"
    assert res.gamma >= ref * (1 - 1e-7)
    # the bound is exact up to the strictness margin (1e-7 in the scaled problem, where the
    # norm is 1): docs/analysis.md measures gaps of 1-3e-7; 1e-6 allows that, no more
    assert res.gamma <= ref * (1 + 1e-6)
    assert res.exact_norm == pytest.approx(ref, rel=1e-6)
    # the returned X is a certificate: P > 0 and the LMI negative definite
    assert np.linalg.eigvalsh(res.P).min() > 0
    assert res.lmi_margin < 0
    assert brl_margin(A, B, C, D, res.P, res.gamma * (1 + 1e-6)) < 0


def test_two_solvers_agree():
    rng = np.random.default_rng(11)
    A, B, C, D = _random_stable(rng, 6, 8, 6)
    a = brl_bound(A, B, C, D, solver="CLARABEL")
    b = brl_bound(A, B, C, D, solver="CVXOPT")
    c = brl_bound(A, B, C, D, solver="SCS")
    assert a.gamma == pytest.approx(b.gamma, rel=1e-5)
    assert a.gamma == pytest.approx(c.gamma, rel=1e-4)
    assert b.solver == "CVXOPT" and c.solver == "SCS"


def _high_gain_loop(gain, seed=3, n=6, m=4, s=8):
    rng = np.random.default_rng(seed)
    while True:
        A = rng.standard_normal((n, n))
        B = rng.standard_normal((n, m))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                X = sla.solve_continuous_are(A, B, np.eye(n), np.eye(m) / gain**2)
        except (np.linalg.LinAlgError, ValueError):
            continue
        K = -(gain**2) * B.T @ X
        return A + B @ K, rng.standard_normal((n, s)), np.eye(n), K


@pytest.mark.parametrize("gain", [1e5, 1e7])
def test_high_gain_closed_loop(gain):
    Acl, Arho, C, K = _high_gain_loop(gain)
    assert np.linalg.norm(K, 2) > 0.3 * gain
    res = brl_bound(Acl, Arho, C, solver=["CLARABEL", "CVXOPT"])
    assert res.gamma > 0
    assert res.gamma >= res.exact_norm * (1 - 1e-7)
    assert res.gap < 1e-4
    ref = control.linfnorm(control.ss(Acl, Arho, C, 0))[0]
    assert res.exact_norm == pytest.approx(ref, rel=1e-4)
    assert res.scaling == "riccati"


def test_fallback_records_tried():
    """Poles -1 .. -1e8 (||K|| ~ 6e8): SCS (first order) ends 'optimal_inaccurate' and is
    rejected; CLARABEL, next in the list, answers."""
    import scipy.signal as sig

    rng = np.random.default_rng(5)
    A = rng.standard_normal((6, 6))
    B = rng.standard_normal((6, 4))
    Arho = rng.standard_normal((6, 8))
    K = -sig.place_poles(A, B, -np.geomspace(1.0, 1e8, 6)).gain_matrix
    res = brl_bound(A + B @ K, Arho, np.eye(6), solver=["SCS", "CLARABEL"])
    assert res.tried[-1] == res.solver
    if res.solver == "CLARABEL":
        assert res.tried == ["SCS", "CLARABEL"]
        assert "SCS" in res.messages[0] and "optimal_inaccurate" in res.messages[0]
    assert res.gamma >= res.exact_norm * (1 - 1e-7) and res.gap < 1e-4


def test_rejects_wrong_answer(monkeypatch):
    import hinfwalk.analysis.brl as brl

    rng = np.random.default_rng(2)
    A, B, C, D = _random_stable(rng, 4, 2, 2)

    def fake(As, Bs, Cs, Ds, solver, margin, opts, precondition=True):
        return "optimal", np.eye(As.shape[0]), -0.3  # negative gamma: nonsense

    monkeypatch.setattr(brl, "_solve_once", fake)
    with pytest.raises(InaccurateSolutionError, match="below the exact"):
        brl_bound(A, B, C, D, solver=["CLARABEL", "SCS"])


def test_unstable_and_errors():
    res = brl_bound([[1.0]], [[1.0]], [[1.0]])
    assert res.status == "unstable" and math.isinf(res.gamma)
    with pytest.raises(InputError, match="'B'"):
        brl_bound(-np.eye(2), np.ones((3, 1)), np.ones((1, 2)))
    with pytest.raises(InputError, match="scaling"):
        brl_bound(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)), scaling="magic")


def test_first_order_closed_form():
    res = brl_bound([[-4.0]], [[2.0]], [[1.0]])
    assert res.gamma == pytest.approx(0.5, rel=1e-5)


@pytest.mark.parametrize("top", [1e4, 1e6, 1e8])
def test_pole_placement_gains_up_to_1e9(top):
    """Closed loops with poles spread over 1..top (||K|| up to ~6e8): tight bounds
    from every solver; the unscaled problem is what the scaling is for."""
    import scipy.signal as sig

    rng = np.random.default_rng(5)
    A = rng.standard_normal((6, 6))
    B = rng.standard_normal((6, 4))
    Arho = rng.standard_normal((6, 8))
    K = -sig.place_poles(A, B, -np.geomspace(1.0, top, 6)).gain_matrix
    Acl = A + B @ K
    gammas = []
    # SCS (first order) reaches 'optimal' up to ~1e6 here, not at 6e8
    for solver in ("CLARABEL", "CVXOPT", "SCS") if top <= 1e6 else ("CLARABEL", "CVXOPT"):
        res = brl_bound(Acl, Arho, np.eye(6), solver=solver)
        assert res.gamma >= res.exact_norm * (1 - 1e-7)
        assert res.gap < 1e-4, solver
        gammas.append(res.gamma)
    assert max(gammas) / min(gammas) - 1 < 1e-5
    if top <= 1e6:
        ref = control.linfnorm(control.ss(Acl, Arho, np.eye(6), 0))[0]
        assert res.exact_norm == pytest.approx(ref, rel=1e-6)


def test_extreme_gain_inaccurate_is_rejected_unless_verified():
    """||K|| ~ 1.4e11: CLARABEL reports optimal_inaccurate. Rejected by default; with
    accept_inaccurate the answer is kept only because it passes both checks."""
    import scipy.signal as sig

    rng = np.random.default_rng(5)
    A = rng.standard_normal((6, 6))
    B = rng.standard_normal((6, 4))
    Arho = rng.standard_normal((6, 8))
    K = -sig.place_poles(A, B, -np.geomspace(1.0, 1e10, 6)).gain_matrix
    Acl = A + B @ K
    try:
        res = brl_bound(Acl, Arho, np.eye(6))
    except InaccurateSolutionError as exc:
        assert "optimal_inaccurate" in str(exc)
    else:  # a solver version that reaches 'optimal' here is fine too
        assert res.status == "optimal"
    res = brl_bound(Acl, Arho, np.eye(6), accept_inaccurate=True)
    assert res.gamma >= res.exact_norm * (1 - 1e-7)
    assert res.gap < 1e-3 and res.lmi_margin < 0
    if res.status == "optimal_inaccurate":
        assert any("accepted" in msg for msg in res.messages)
