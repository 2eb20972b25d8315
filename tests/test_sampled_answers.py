"""Every sampled design answers: a certified gain, or a typed infeasibility whose stated
bound is verified (the design at the relaxed options succeeds), or an infeasibility that
the native solver proves with a certificate where no bound relaxation answers; the
continuous designs on the same plants are the control.

``HINFWALK_SAMPLED_PLANTS`` (default 2) sets the number of random plants
(:func:`hinfwalk.design.api.random_plant`, seeds 0..N-1, plus one fixed plant whose
sampled designs need a relaxed conditioning bound); ``benchmarks/bench_sampled_answers.py``
runs the survey and prints the counts (docs/sampled.md gives those of 200 plants).
"""

from __future__ import annotations

import dataclasses
import os
import warnings

import numpy as np
import pytest

from hinfwalk.design.api import random_plant
from hinfwalk.design.checks import check_stabilizable
from hinfwalk.design.gain_fit import bound_infeasibility
from hinfwalk.errors import BoundInfeasibleError, InfeasibleError, SolverError

PLANTS = int(os.environ.get("HINFWALK_SAMPLED_PLANTS", "2"))
# (seed, shape) of each plant: the random shape from the seed; seed 85 (8 states, one
# input) answers with a verified bound error on max_cond
CASES = [(s, None) for s in range(PLANTS)] + ([(85, None)] if PLANTS <= 85 else [])
# plants whose sampled designs must end in a verified bound error naming this bound (the
# bound search, not only the certificate of infeasibility at the asked bounds)
EXPECT_BOUND = {85: "max_cond"}


def _bench():
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).parents[1] / "benchmarks" / "bench_sampled_answers.py"
    spec = importlib.util.spec_from_file_location("bench_sampled_answers", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_random_plants_have_the_asked_shapes_and_are_stabilizable():
    shapes = set()
    for seed in range(30):
        m = random_plant(seed)
        check_stabilizable(m.A_r, m.B)
        n, k, s = m.n_active, m.n_input, m.A_rho.shape[1]
        assert 2 <= n <= 10 and 1 <= k <= 5 and 1 <= s <= 5
        assert np.linalg.eigvals(m.A_r).real.max() > 0  # open-loop unstable
        shapes.add((n, k))
    assert len(shapes) > 10


@pytest.mark.parametrize("seed,shape", CASES)
def test_every_sampled_design_answers(seed, shape):
    bench = _bench()
    model = random_plant(seed) if shape is None else random_plant(seed, *shape)
    for method in ("hinf", "robust"):
        out = bench.classify(model, method, True)
        if seed in EXPECT_BOUND:
            assert out["outcome"] == "bound" and out["bound"] == EXPECT_BOUND[seed], out
        if out["outcome"] == "bound":
            assert out["verified"], out
        elif out["outcome"] == "InfeasibleError":
            # no relaxation of the bounds answers: the native solver's certificate of
            # infeasibility (a dual point) is the proof, never a bare solver failure
            assert "certificate of infeasibility" in out["message"], out
        else:
            assert out["outcome"] == "certified", (method, out)
        # the control: the continuous design of the same plant ends in a typed outcome
        # (classify lets any other exception through)
        bench.classify(model, method, False)


@dataclasses.dataclass(frozen=True)
class _Ctrl:
    K: np.ndarray
    gamma: float


def test_bound_bisection_on_a_closed_form():
    """A design feasible exactly for k >= 37: the error states a failing and a succeeding
    bound that bracket 37, both checked; a failure at every bound gives None."""

    def solve(kk):
        if kk < 37.0:
            raise SolverError("every solver failed")
        return _Ctrl(np.array([[0.9 * kk]]), 1.0)

    err = bound_infeasibility(solve, 5.0, SolverError("every solver failed"), what="toy")
    assert isinstance(err, BoundInfeasibleError) and isinstance(err, InfeasibleError)
    assert err.bound == "max_gain" and err.asked == 5.0
    assert err.failed_at < 37.0 <= err.feasible_at
    assert err.feasible_at / err.failed_at <= 4.0 ** (1 / 8) * (1 + 1e-12)  # 3 bisections of 4x
    solve(err.feasible_at)
    with pytest.raises(SolverError):
        solve(err.failed_at)
    assert f"{err.feasible_at:.6g}" in str(err) and "max_gain" in str(err)

    def never(kk):
        raise InfeasibleError("no")

    assert bound_infeasibility(never, 5.0, InfeasibleError("no"), what="toy") is None


def test_sampled_gain_bound_that_cannot_be_met_is_a_typed_error():
    # a 4-state plant whose sampled hinf design has no law with ||K||_2 <= 5 under (B1');
    # the former answer was a bare SolverError ("every solver failed")
    from hinfwalk import design
    from hinfwalk.design.api import random_model

    model = random_model(1, n_dof=2, m=2, s=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(BoundInfeasibleError) as info:
            design(model, "hinf", max_gain=5.0, discrete=True, rate=1000.0)
        err = info.value
        assert err.asked == 5.0 and err.failed_at >= 5.0 and err.feasible_at > err.failed_at
        ok = design(model, "hinf", max_gain=err.feasible_at, discrete=True, rate=1000.0)
    assert np.linalg.norm(ok.K, 2) <= err.feasible_at * (1 + 1e-9)
