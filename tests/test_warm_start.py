"""``design(..., warm_start=ctrl)``: the native solver started from an earlier design's
solution reaches the same optimum in fewer iterations; the alpha sweep can use it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hinfwalk.analysis.sweeps import alpha_sweep
from hinfwalk.design import design
from hinfwalk.design.types import Controller
from hinfwalk.errors import InputError
from hinfwalk.model.flat_quadruped import flat_quadruped_model


@pytest.fixture(scope="module")
def model():
    return flat_quadruped_model()


@pytest.mark.parametrize("method", ["hinf", "robust"])
def test_warm_start_same_optimum_fewer_iterations(model, method):
    first = design(model, method, rate=None)
    assert first.native_solution is not None
    # a neighbouring problem (alpha x sqrt(10), the full alpha grid's step), cold and warm
    cold = design(model, method, rate=None, alpha=np.sqrt(10.0))
    warm = design(model, method, rate=None, alpha=np.sqrt(10.0), warm_start=first)
    assert warm.certificate.valid and cold.certificate.valid
    # the same optimum: objectives to the solver's relative gap (1e-8 stop, 1e-7 accepted)
    # and gamma to ~1e-6 (gamma is less sharply determined than the objective; measured
    # differences 3e-7 .. 4e-6)
    ov_c, ov_w = cold.extra["objective_value"], warm.extra["objective_value"]
    assert abs(ov_w - ov_c) <= 1e-7 * max(1.0, abs(ov_c))
    assert warm.gamma == pytest.approx(cold.gamma, rel=2e-5)
    # no more iterations (measured 15 -> 12 hinf, 18 -> 17 robust; from the cold start's
    # z = I, before problems (14) / (21) started from z = 100 I, 22 -> 12 and 28 -> 17:
    # the warm start's count is the same, the cold one fell)
    assert warm.solver.iterations <= cold.solver.iterations, (
        warm.solver.iterations, cold.solver.iterations)
    if method == "hinf":
        # a closer neighbour (alpha x 1.1): clearly fewer (measured 16 -> 11)
        cold1 = design(model, method, rate=None, alpha=1.1)
        warm1 = design(model, method, rate=None, alpha=1.1, warm_start=first)
        assert warm1.solver.iterations < cold1.solver.iterations - 3, (
            warm1.solver.iterations, cold1.solver.iterations)
        assert abs(warm1.extra["objective_value"] - cold1.extra["objective_value"]) <= (
            1e-7 * abs(cold1.extra["objective_value"]))
    # the same problem again: the warm start is nearly at the optimum (measured 3)
    again = design(model, method, rate=None, warm_start=first)
    assert again.solver.iterations <= first.solver.iterations // 2
    assert again.gamma == pytest.approx(first.gamma, rel=2e-5)


def test_warm_start_negative_controls(model):
    first = design(model, "hinf", rate=None)
    cold = design(model, "hinf", rate=None, alpha=np.sqrt(10.0))
    # a controller without a native solution (as read from controller.json) starts cold:
    # the same iteration count as the cold run, and says so
    loaded = Controller.from_dict(first.to_dict())
    assert loaded.native_solution is None
    c2 = design(model, "hinf", rate=None, alpha=np.sqrt(10.0), warm_start=loaded)
    assert c2.solver.iterations == cold.solver.iterations
    assert any("cold start" in m for m in c2.solver.messages)
    # a solution of another problem shape (robust: three more variables) is not used
    rob = design(model, "robust", rate=None)
    c3 = design(model, "hinf", rate=None, alpha=np.sqrt(10.0), warm_start=rob)
    assert c3.solver.iterations == cold.solver.iterations
    assert c3.gamma == pytest.approx(cold.gamma, rel=1e-12)
    # a far-off start (every coordinate of the earlier x scaled by 1e3) is no better than cold
    far = dataclasses.replace(first.native_solution, x=first.native_solution.x * 1e3)
    c4 = design(model, "hinf", rate=None, alpha=np.sqrt(10.0),
                warm_start=dataclasses.replace(first, native_solution=far))
    assert c4.solver.iterations >= cold.solver.iterations - 3
    with pytest.raises(InputError, match="warm_start must be a Controller"):
        design(model, "hinf", rate=None, warm_start=first.native_solution)
    with pytest.raises(InputError, match="continuous 'hinf' and 'robust'"):
        design(model, "clqr", warm_start=first)
    with pytest.raises(InputError, match="continuous 'hinf' and 'robust'"):
        design(model, "hinf", discrete=True, warm_start=first)
    # not written to controller.json
    assert "native_solution" not in first.to_dict()


def test_alpha_sweep_warm_start(model):
    alphas = np.logspace(-1, 1, 5)
    cold = alpha_sweep(model, alphas, 1e-3)
    warm = alpha_sweep(model, alphas, 1e-3, warm_start=True)
    assert all(cold["ok"]) and all(warm["ok"])
    np.testing.assert_allclose(warm["gamma"], cold["gamma"], rtol=2e-5)
    # the first point has no predecessor: same iterations; the others fewer in total
    assert warm["iterations"][0] == cold["iterations"][0]
    assert sum(warm["iterations"][1:]) < sum(cold["iterations"][1:]) - 5
