"""The studies on Dask (hinfwalk.analysis.chunked): the same numbers as serial."""

from __future__ import annotations

import numpy as np
import pytest

from hinfwalk.analysis.chunked import (
    alpha_sweep_distributed,
    chunk_seeds,
    kappa_sweep_distributed,
    realization_study_chunked,
)
from hinfwalk.analysis.realizations import kappa_sweep, realization_study
from hinfwalk.analysis.sweeps import alpha_sweep
from hinfwalk.design import design
from hinfwalk.design.api import random_model
from hinfwalk.distributed import Executor


@pytest.fixture(scope="module")
def cluster():
    with Executor(workers=2) as ex:  # one local cluster (127.0.0.1) for the module
        yield ex


@pytest.fixture(scope="module")
def plant():
    model = random_model(0)
    return model, design(model, "clqr", rate=None).K


def test_chunked_realizations_equal_serial_whatever_the_workers(plant, cluster):
    model, K = plant
    kw = {"kappa": 1.0, "count": 60, "seed": 7, "chunk_size": 16, "progress": None}
    serial = realization_study_chunked(model, K, **kw)
    dist = realization_study_chunked(model, K, executor=cluster, **kw)
    assert serial["chunks"] == 4 and len(serial["hinf_norm"]) == 60
    assert set(serial["workers"]) == {"local"} and len(set(dist["workers"])) >= 1
    assert all(w.startswith("tcp://127.0.0.1:") for w in dist["workers"])
    for key in ("hinf_norm", "max_real_eig", "F_norms"):
        np.testing.assert_allclose(dist[key], serial[key], rtol=1e-12, atol=0)
    assert dist["hinf_norm_stats"] == pytest.approx(serial["hinf_norm_stats"], rel=1e-12)
    # chunk c is the plain study of its own seed: the merge keeps the order
    seeds = chunk_seeds(7, 4)
    c2 = realization_study(model, K, 1.0, 16, seeds[2], with_brl=False)
    np.testing.assert_array_equal(serial["hinf_norm"][32:48], c2["hinf_norm"])
    last = realization_study(model, K, 1.0, 60 - 48, seeds[3], with_brl=False)
    np.testing.assert_array_equal(serial["hinf_norm"][48:], last["hinf_norm"])
    # negative control: other chunk seeds (another root seed) give other realizations
    other = realization_study_chunked(model, K, **{**kw, "seed": 8})
    assert np.abs(np.subtract(other["hinf_norm"], serial["hinf_norm"])).max() > 1e-6


def test_kappa_and_alpha_sweeps_on_the_cluster_equal_serial(plant, cluster):
    model, K = plant
    ref = kappa_sweep(model, K, [0.5, 1.0, 2.0], 8, seed=3)
    got = kappa_sweep_distributed(model, K, [0.5, 1.0, 2.0], 8, seed=3, executor=cluster,
                                  progress=None)
    for key in ("kappas", "min", "max", "mean", "spread", "n_unstable"):
        assert got[key] == pytest.approx(ref[key], rel=1e-12), key
    assert got["nominal_hinf_norm"] == pytest.approx(ref["nominal_hinf_norm"], rel=1e-12)
    alphas = [0.1, 1.0, 10.0]
    ref = alpha_sweep(model, alphas, 1e-3, method="hinf")
    got = alpha_sweep_distributed(model, alphas, 1e-3, method="hinf", executor=cluster,
                                  progress=None)
    assert got["alpha"] == alphas and got["ok"] == ref["ok"] == [True] * 3
    for key in ("gamma", "gain_fro", "hinf_norm"):
        np.testing.assert_allclose(got[key], ref[key], rtol=1e-12, atol=0)
    # negative control: the designs differ from alpha to alpha
    assert len({round(g, 6) for g in got["gamma"]}) == 3


def test_reproduce_sweeps_on_a_scheduler_equal_serial(cluster, monkeypatch):
    """The report's alpha and kappa stages with ``Settings.scheduler`` (reproduce --scheduler).

    The kappa stage's worst-case bracket runs in the main process on both routes, so it is
    left out here (it costs ~15 s of CPU per route; ``tests/test_worstcase.py`` tests it).
    """
    from hinfwalk.experiments import paper
    from hinfwalk.experiments.sections import realizations as section

    # patched where the kappa sweep calls it
    monkeypatch.setattr(section, "_worst_case_bracket", lambda *a, **k: {"left_out": True})

    kw = {"quick": True, "alphas": (0.1, 10.0), "betas": (1e-3,), "kappas": (0.5, 1.0),
          "count_per_kappa": 3, "sections": ()}
    serial = paper.Settings.make(**kw)
    remote = paper.Settings.make(**kw, scheduler=cluster.client.scheduler.address)
    su = paper.setup(serial)
    a = paper.alpha_sweeps(su, serial)[0]
    b = paper.alpha_sweeps(su, remote)[0]
    assert b["ok"] == a["ok"] == [True, True]
    np.testing.assert_allclose(b["gamma"], a["gamma"], rtol=1e-12, atol=0)
    ctrl = design(su.model, "hinf", max_pole=200, rate=None)
    designs = {"robust": {"ok": True, "controller": ctrl, "model": su.model,
                                  "uncertainty_scale": 1.0}}
    ka = paper.kappa_sweep(su, designs, serial)
    kb = paper.kappa_sweep(su, designs, remote)
    assert ka["available"] and kb["gammas"] == ka["gammas"] and kb["spread"] == ka["spread"]
    assert ka["worst_case"] == [{"left_out": True}] * len(ka["kappas"])  # the patch holds


def test_analyze_samples_on_a_scheduler_equal_serial(plant, cluster):
    """``worst_case``'s sampling on Dask (``hinfwalk analyze --scheduler``) equals serial.

    Independent route: the serial :func:`sample_norms` over the whole range; negative
    control: another seed gives other values (so the equality is not vacuous).
    """
    from hinfwalk.analysis.worstcase import sample_norms, sample_norms_on, uncertain_loop

    model, K = plant
    L = uncertain_loop(model, K)
    serial = sample_norms(L, 1.0, 5, 0, 23)
    address = cluster.client.scheduler.address
    on_dask = sample_norms_on(L, 1.0, 5, 23, scheduler=address, chunk=6)  # 4 chunks, last short
    assert on_dask.shape == (23,)
    assert np.array_equal(on_dask, serial)
    other = sample_norms_on(L, 1.0, 6, 23, scheduler=address, chunk=6)
    assert not np.allclose(other, serial)
