"""hinfwalk.experiments.lanes: the report's independent stages in worker processes.

A stage handed to a pool of two runs in another process and comes back with the value,
its own compute time and its progress lines; without a pool (``jobs = 1``) it runs in
this process, only when collected, its lines said as they come. The values are the
same either way (the report's numbers do not depend on ``--jobs``; tests/test_reproduce.py
recomputes the realization study of a default run in this process)."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from hinfwalk.experiments.lanes import Lanes, collect, default_jobs


def _stage(seed: int, progress=None) -> dict:
    if progress is not None:
        progress(f"stage {seed}: half way")
        progress(f"stage {seed}: done")
    time.sleep(0.05)
    return {"pid": os.getpid(), "draw": np.random.default_rng(seed).normal(size=3).tolist()}


def _fails(progress=None) -> None:
    raise ValueError("this stage fails")


def test_a_stage_in_a_worker_comes_back_with_its_lines_and_time():
    said: list[str] = []
    with Lanes(2) as lanes:
        assert lanes.parallel
        task = lanes.submit("a", _stage, 7, progress=True)
        bad = lanes.submit("b", _fails, progress=True)
        value, seconds = collect(task, said.append)
        with pytest.raises(ValueError, match="this stage fails"):
            collect(bad, said.append)
    assert value["pid"] != os.getpid()  # another process
    assert value["draw"] == np.random.default_rng(7).normal(size=3).tolist()
    assert seconds >= 0.05 and said == ["stage 7: half way", "stage 7: done"]
    assert lanes.submitted == ["a", "b"]


def test_without_a_pool_the_stage_runs_here_when_collected():
    said: list[str] = []
    with Lanes(1) as lanes:
        assert not lanes.parallel
        task = lanes.submit("a", _stage, 7, progress=True)
        assert said == []  # not run yet: it runs where the serial run would run it
        value, seconds = collect(task, said.append)
    assert value["pid"] == os.getpid()
    assert value["draw"] == np.random.default_rng(7).normal(size=3).tolist()
    assert seconds >= 0.05 and said == ["stage 7: half way", "stage 7: done"]
    assert 1 <= default_jobs() <= 4
