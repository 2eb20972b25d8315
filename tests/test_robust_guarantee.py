"""Theorem 1's guarantee, tested where it can fail: a model on which the robust gamma is
attained by an admissible realization, so that a gain that is not robust exceeds it.

On the flat quadruped the robust gamma (8.08) is far above every realization's norm
(<= 0.35) and the CLQR gain's realizations (<= 2.64) are below it too: there a check
"every realization <= gamma" passes whatever the design does. The model below was found
by searching random models (uncertainty in scalar blocks, ``objective="gamma"``) for one
where the largest sampled realization norm is within 1e-6 of gamma; there, the nominal
H-inf gain and the CLQR gain both exceed the robust gamma on some admissible realization.

Independent of the project: the model, the realizations (every corner of the box
``F_i in {-1, 1}``, i.e. ``||F_i|| = 1`` rank-one boundary draws, plus interior draws
from the test's own generator), the perturbed closed loop (rebuilt here from K and the
blocks) and its norm (python-control / Slycot's AB13DD through ``control.norm``).
"""

from __future__ import annotations

import itertools

import control
import numpy as np
import pytest

from hinfwalk.design.api import design
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty

# Measured (CLARABEL): robust gamma 1.58773, worst corner F = (1, -1, -1) at omega = 0
# with norm 1.58773 (gamma - 5.7e-8 relative); nominal H-inf gain's worst realization
# 1.057 gamma, CLQR's 1.29 gamma.
SEED = 143


def tight_model() -> ConstrainedLinearModel:
    """n = 3, m = 1, s = 1; each uncertainty block rank one (F_i scalar)."""
    rng = np.random.default_rng(SEED)
    n, m, s, scale = 3, 1, 1, 0.3
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    R = rng.normal(size=(n, s))
    unc = Uncertainty(M1=scale * rng.normal(size=(n, 1)), N1=rng.normal(size=(1, n)),
                      M2=scale * rng.normal(size=(n, 1)), N2=rng.normal(size=(1, m)),
                      M3=scale * rng.normal(size=(n, 1)), N3=rng.normal(size=(1, s)))
    return ConstrainedLinearModel(name="tight", A_r=A, B=B, A_rho=R, C=np.eye(n),
                                  uncertainty=unc)


def realizations(count: int = 60, seed: int = 7) -> list[tuple[float, float, float]]:
    """The 8 corners (||F_i|| = 1, the extreme points) and ``count`` interior points."""
    corners = list(itertools.product((-1.0, 1.0), repeat=3))
    inner = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(count, 3))
    return corners + [tuple(f) for f in inner]


def worst_case(model: ConstrainedLinearModel, K: np.ndarray) -> float:
    """Largest H-inf norm rho -> z over the realizations (inf if one is unstable)."""
    u = model.uncertainty
    worst = 0.0
    for f1, f2, f3 in realizations():
        A = model.A_r + f1 * u.M1 @ u.N1 + (model.B + f2 * u.M2 @ u.N2) @ K
        Bw = model.A_rho + f3 * u.M3 @ u.N3
        if np.linalg.eigvals(A).real.max() >= 0:
            return float("inf")
        sys = control.ss(A, Bw, model.C, np.zeros((model.C.shape[0], Bw.shape[1])))
        worst = max(worst, float(control.norm(sys, "inf", tol=1e-10)))
    return worst


@pytest.fixture(scope="module")
def robust():
    m = tight_model()
    return m, design(m, "robust", objective="gamma", max_cond=None, rate=None)


def test_robust_gamma_bounds_every_realization_and_is_attained(robust):
    model, ctrl = robust
    worst = worst_case(model, ctrl.K)
    # the guarantee: measured worst = gamma (1 - 5.7e-8); 1e-6 is the solver's tolerance
    # (1e-8 in the scaled problem) with room for Slycot's (tol 1e-10)
    assert worst <= ctrl.gamma * (1 + 1e-6)
    # and gamma is tight here (what makes the negative controls below meaningful): a
    # design whose gamma came out loose by more than 0.1 % would make them weaker
    assert worst >= ctrl.gamma * (1 - 1e-3)


@pytest.mark.parametrize("method", ["hinf", "clqr"])
def test_non_robust_gains_exceed_the_robust_gamma(robust, method):
    """Negative control: the same check, on gains designed without the uncertainty."""
    model, ctrl = robust
    kw = dict(objective="gamma", max_cond=None) if method == "hinf" else {}
    other = design(model, method, rate=None, **kw)
    nominal = float(control.norm(control.ss(model.A_r + model.B @ other.K, model.A_rho,
                                            model.C, 0), "inf", tol=1e-10))
    if method == "hinf":
        # nominally it is better than the robust gain (measured 1.317 vs gamma 1.588)
        assert nominal < 0.9 * ctrl.gamma
    # on some admissible realization it is worse: measured 1.057 (hinf) / 1.29 (clqr) gamma
    assert worst_case(model, other.K) > 1.02 * ctrl.gamma
