"""Where the time of ``hinfwalk reproduce`` goes: each stage's wall and CPU time.

Runs :func:`hinfwalk.commands.reproduce.reproduce` in this process with ``jobs=1``
(every stage here, one after the other, so that this process's CPU time is the
stages' CPU time) and reads the clocks at every stage line of its progress
(``[stage] ...`` / ``[stage] done``). Prints JSON: per stage its wall time, its CPU
time (``process_time``, which a loaded machine inflates less) and its share of the
run's CPU, the import time of the package, and the total. ``--cprofile FILE`` also
writes a cProfile of the run (``python -m pstats FILE``).

``--against SRC``: the same benchmark of the code in the source folder ``SRC`` (another
checkout's ``src``) is started at the same moment in a second process, so that both meet
the same load; the JSON then also holds ``against`` (that run's document) and ``ratio``
(per stage and in total, this run's CPU and wall over that one's). With ``--keep DIR``
that run's report goes to ``DIR-against``.

``idle_estimate_s`` is what the default run (``--jobs`` = the cores) would take on an
idle machine of 2 (and 4) cores, from the stages' CPU times and the order in which
``reproduce`` hands them out (:data:`LANE_PLAN`): the worker stages go to the pool in
that order (first come, first served), the main process runs its stages and waits where
it collects a worker's, and the runnable processes share the cores equally. It leaves
out the pool's start and the transfers, so it is a lower bound of the real run.

    python benchmarks/bench_reproduce.py [--full] [--skip SECTION ...] [--out FILE] [--keep DIR]
                                         [--against SRC]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

_T0 = (time.perf_counter(), time.process_time())

from hinfwalk.commands.reproduce import reproduce  # noqa: E402 - timed as the import

_IMPORT = (time.perf_counter() - _T0[0], time.process_time() - _T0[1])
STAGE = re.compile(r"^\[([\w-]+)\] (\.\.\.|done|FAILED)")

#: The order of ``reproduce``'s stages: the worker stages handed out at the start, those
#: handed out once the designs exist, and the main process's sequence (``wait:`` where it
#: collects a worker's stage).
LANE_PLAN = {
    "start": ("robot-urdf", "walking", "fronts", "spatial"),
    "after_designs": ("robot", "realizations", "kappa_sweep"),
    "main": ("model", "designs", "responses", "solver_comparison", "rms_gain", "brl_vs_exact",
             "alpha_sweeps", "pareto", "paper_model", "wait:realizations", "wait:kappa_sweep",
             "wait:robot", "wait:spatial", "wait:robot-urdf", "wait:fronts", "wait:walking",
             "figures"),
}


def idle_estimate(cpu: dict[str, float], cores: int, jobs: int, dt: float = 0.01) -> float:
    """Wall time of the lane plan on ``cores`` idle cores with ``jobs`` workers, each stage
    taking its serial CPU time ``cpu[name]`` (processor sharing among the runnable
    processes; a stage missing from ``cpu`` takes none)."""
    left = {k: cpu.get(k, 0.0) for k in LANE_PLAN["start"] + LANE_PLAN["after_designs"]}
    queue, running, done = list(LANE_PLAN["start"]), [], set()
    main, i, rest, t = LANE_PLAN["main"], 0, None, 0.0
    while True:
        while i < len(main):  # the main process's next stage, or the stage it waits for
            st = main[i]
            if st.startswith("wait:"):
                if st[5:] in done:
                    i += 1
                    continue
                break
            rest = cpu.get(st, 0.0) if rest is None else rest
            if rest > 0:
                break
            rest, i = None, i + 1
            if st == "designs":
                queue += LANE_PLAN["after_designs"]
        busy = i < len(main) and not main[i].startswith("wait:")
        while len(running) < jobs and queue:
            running.append(queue.pop(0))
        n = len(running) + busy
        if n == 0:
            return t
        rate = min(1.0, cores / n)
        if busy:
            rest -= rate * dt
        for k in list(running):
            left[k] -= rate * dt
            if left[k] <= 0:
                running.remove(k)
                done.add(k)
        t += dt


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--full", action="store_true", help="the full report (default --quick)")
    p.add_argument("--skip", nargs="*", default=[], help="sections left out")
    p.add_argument("--cprofile", help="write a cProfile of the run here")
    p.add_argument("--out", help="also write the JSON here")
    p.add_argument("--keep", help="write the report into this folder (default: a temporary one)")
    p.add_argument("--against", help="also benchmark the code of this src folder, at once")
    a = p.parse_args()
    other = None
    if a.against:
        argv = [sys.executable, os.path.abspath(__file__), *(["--full"] if a.full else []),
                *(["--skip", *a.skip] if a.skip else []),
                *(["--keep", a.keep + "-against"] if a.keep else [])]
        env = {**os.environ, "PYTHONPATH": os.path.abspath(a.against)}
        other = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE,
                                 stderr=subprocess.DEVNULL, text=True)
    open_: dict[str, tuple[float, float]] = {}
    stages: dict[str, dict[str, float]] = {}

    def say(msg: str) -> None:
        m = STAGE.match(msg)
        now = (time.perf_counter(), time.process_time())
        if m is None:
            return
        name, what = m.groups()
        if what == "...":
            open_[name] = now
        elif name in open_:
            w0, c0 = open_.pop(name)
            stages[name] = {"wall_s": now[0] - w0, "cpu_s": now[1] - c0}
        print(msg, file=sys.stderr, flush=True)

    prof = None
    if a.cprofile:
        import cProfile

        prof = cProfile.Profile()
        prof.enable()
    w0, c0 = time.perf_counter(), time.process_time()
    with tempfile.TemporaryDirectory() as tmp:
        reproduce(a.keep or os.path.join(tmp, "r"), quick=not a.full, skip=tuple(a.skip),
                  progress=say, jobs=1)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    if prof is not None:
        prof.disable()
        prof.dump_stats(a.cprofile)
    for s in stages.values():
        s["cpu_share"] = s["cpu_s"] / cpu
    doc = {
        "benchmark": "bench_reproduce",
        "quick": not a.full,
        "skip": a.skip,
        "machine": {"cpu_count": os.cpu_count(), "load_average": os.getloadavg()},
        "import_s": {"wall": _IMPORT[0], "cpu": _IMPORT[1]},
        "total_s": {"wall": wall, "cpu": cpu},
        "stages": dict(sorted(stages.items(), key=lambda kv: -kv[1]["cpu_s"])),
    }
    if other is not None:
        out, _ = other.communicate()
        ref = json.loads(out)
        doc["against"] = ref
        doc["ratio"] = {"total": {k: doc["total_s"][k] / ref["total_s"][k]
                                  for k in ("cpu", "wall")},
                        **{name: {"cpu": st["cpu_s"] / ref["stages"][name]["cpu_s"],
                                  "wall": st["wall_s"] / ref["stages"][name]["wall_s"]}
                           for name, st in doc["stages"].items()
                           if ref["stages"].get(name, {}).get("cpu_s")}}
    cpu_of = {k: v["cpu_s"] for k, v in stages.items()}
    doc["idle_estimate_s"] = {f"{c}_cores": idle_estimate(cpu_of, c, c) for c in (2, 4)}
    text = json.dumps(doc, indent=1)
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
