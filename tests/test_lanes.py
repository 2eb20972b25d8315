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


_TERM = """
import signal, sys, time
from hinfwalk.experiments.lanes import Lanes, collect

def handler(signum, frame):  # as hinfwalk reproduce: SIGTERM -> SystemExit (clean-up)
    raise SystemExit(128 + signum)

signal.signal(signal.SIGTERM, handler)

def slow(progress=None):
    time.sleep(120)

with Lanes(2) as lanes:
    tasks = [lanes.submit(f"slow {i}", slow) for i in range(4)]  # two running, two queued
    time.sleep(1.0)
    print(" ".join(str(p) for p in lanes._pool._processes), flush=True)
    collect(tasks[0])
"""


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] not in ("Z", "X")
    except OSError:
        return False


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_sigterm_ends_the_run_and_its_workers():
    """SIGTERM to a run's process group (its workers too, as ``kill`` of a job or a
    terminal's hang-up) with stages running and queued ends the run at once and its
    workers with it. A worker forked with the run's SIGTERM -> SystemExit handler would
    catch it as the stage's exception and take the next queued stage, and the run
    would wait for it at exit: checked by hand with the workers' initializer left out
    and ``terminate`` for ``kill``, the run outlived the 20 s wait."""
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", _TERM], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        workers = [int(p) for p in proc.stdout.readline().split()]
        assert workers and all(_running(p) for p in workers)
        os.killpg(proc.pid, signal.SIGTERM)
        assert proc.wait(timeout=20) != 0
        deadline = time.monotonic() + 10
        while any(_running(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_running(p) for p in workers)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


_TERM_WORKER = """
import os, signal, time
from hinfwalk.commands.reproduce import _terminate_as_exit
from hinfwalk.experiments.lanes import Lanes, collect

_terminate_as_exit()  # reproduce's SIGTERM -> SystemExit

def slow(progress=None):
    time.sleep(120)

with Lanes(2) as lanes:
    tasks = [lanes.submit(f"slow {i}", slow) for i in range(3)]  # two running, one queued
    time.sleep(1.0)
    pids = sorted(lanes._pool._processes)
    print(" ".join(str(p) for p in pids), flush=True)
    os.kill(pids[-1], signal.SIGTERM)  # one worker only, as `kill $(pgrep -n -f ...)`
    for _ in range(100):  # this process's own stages meanwhile (10 s)
        time.sleep(0.1)
    print("went on", flush=True)
    try:
        collect(tasks[0])
    except Exception as exc:  # noqa: BLE001 - as the stage runner: recorded, run goes on
        print("recorded", type(exc).__name__, flush=True)
"""


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_sigterm_to_one_worker_stops_the_run():
    """SIGTERM to one worker alone (it has the run's command line: ``pgrep -n`` finds it)
    stops the whole run at once, as SIGTERM to the run's process does: exit status 143,
    the other worker gone, the run's own work not gone on with. (Before: the broken pool
    failed the stages, the stage runner recorded the failures and the run went on to
    write a report of failed stages.)"""
    import subprocess
    import sys

    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", _TERM_WORKER], capture_output=True,
                          text=True, timeout=60)
    took = time.monotonic() - t0
    lines = proc.stdout.split("\n")
    workers = [int(p) for p in lines[0].split()]
    assert len(workers) == 2, proc.stdout
    assert proc.returncode == 143, (proc.returncode, proc.stdout, proc.stderr[-2000:])
    assert "went on" not in proc.stdout and "recorded" not in proc.stdout, proc.stdout
    assert took < 8, took  # not the 10 s of its own work
    deadline = time.monotonic() + 10
    while any(_running(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_running(p) for p in workers)


_TERM_FIGURE_CHILD = """
import multiprocessing, os, signal, time
from hinfwalk.commands.reproduce import _terminate_as_exit
from hinfwalk.experiments import figures as figs

_terminate_as_exit()
here = os.getpid()

def draw():
    if os.getpid() != here:  # the forked child's share is slow, this process's instant
        time.sleep(0.5)

tasks = [(key, draw) for key in list(figs.FIGURES)[:9]]  # six for the child, three here
figs.figure_tasks = lambda results, out: (tasks, {})

def then():  # this process's share is drawn: end the child, still drawing
    (child,) = multiprocessing.active_children()
    os.kill(child.pid, signal.SIGTERM)

written, skipped = figs.make_figures({}, ".", fork=True, then=then)
print("went on", len(written), flush=True)
"""


def test_sigterm_to_the_figure_process_stops_the_run():
    """SIGTERM to the forked process that draws most figures stops the run (status 143)
    instead of this process drawing the child's share itself and going on (the
    fallback kept for a child that died otherwise)."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", _TERM_FIGURE_CHILD], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 143, (proc.returncode, proc.stdout, proc.stderr[-2000:])
    assert "went on" not in proc.stdout, proc.stdout


def test_reproduce_sigterm_handler_raises_once():
    """reproduce's SIGTERM handler raises SystemExit(143) once; a second SIGTERM (a worker
    ended by the same ``kill -TERM -PGID`` passes it on) does not interrupt the clean-up."""
    import signal

    from hinfwalk.commands.reproduce import _terminate_as_exit

    previous = _terminate_as_exit()
    try:
        with pytest.raises(SystemExit) as info:
            signal.raise_signal(signal.SIGTERM)
        assert info.value.code == 143
        signal.raise_signal(signal.SIGTERM)  # ignored: no second SystemExit
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_run_each_on_processes_equals_the_calls_here():
    from hinfwalk.experiments.lanes import run_each

    calls = [(_stage, (s,), {}) for s in (3, 4, 5)]
    here, there = run_each(calls, 1), run_each(calls, 2)
    assert [v["draw"] for v in here] == [v["draw"] for v in there]  # same values, same order
    assert {v["pid"] for v in here} == {os.getpid()}
    assert os.getpid() not in {v["pid"] for v in there}  # computed in the workers
    with pytest.raises(ValueError, match="this stage fails"):
        run_each([(_stage, (1,), {}), (_fails, (), {})], 2)


def test_urdf_section_rows_do_not_depend_on_the_workers():
    """The URDF section's runs on two processes give the serial rows exactly (the flat
    quadruped as the section's robot, 0.1 s runs); negative control: another duration."""
    from hinfwalk.experiments.robot_urdf import robot_urdf_section
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    kw = dict(quick=True, robots=("flat",), models={"flat": flat_quadruped_model()},
              gain_bounds=(500.0,))

    def rows(res):
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in res["rows"]]

    serial = robot_urdf_section(duration=0.1, workers=1, **kw)
    pooled = robot_urdf_section(duration=0.1, workers=2, **kw)
    assert len(rows(serial)) == 4 and rows(serial) == rows(pooled)
    assert serial["agreement_max_joint_gap_rad"] == pooled["agreement_max_joint_gap_rad"]
    other = robot_urdf_section(duration=0.11, workers=2, **kw)
    assert rows(other) != rows(serial)
