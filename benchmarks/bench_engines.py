"""The robot engines' cost per run, this tree against another revision: not a test.

Runs one closed loop of each robot engine (the report's quick durations: ``offset`` 2 s,
``push`` 1.5 s, at 1 kHz with one sample of delay) on the flat quadruped (nonlinear
engine, MuJoCo on its own MJCF, MuJoCo on the MJCF generated from the Pinocchio model)
and on go2 (nonlinear, generated MJCF), in two child processes: one importing this tree's
``src``, one a checkout of ``--base`` (``git archive`` into a temporary folder). The two
alternate run by run (``--repeats`` rounds), so that both meet the same load, and print
per engine the CPU time (``process_time``) of one run and of one control step, the ratio
base / this tree measured in this one invocation, and whether the trajectories
(``q``, ``v``, ``u``, ``r``, the contact forces) are equal bit for bit, or their largest
relative difference.

    python benchmarks/bench_engines.py [--base REV] [--repeats 3] [--json FILE]

The designs are made once per child and are not timed (DLQR on the sampled loop for the
flat quadruped, the robust design with ``||K||_2 <= 200`` for go2, the one the report's
URDF section keeps).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

#: (label, robot, engine, scenario).
CASES = (
    ("flat nonlinear offset", "flat", "nonlinear", "offset"),
    ("flat nonlinear push", "flat", "nonlinear", "push"),
    ("flat mujoco offset", "flat", "mujoco", "offset"),
    ("flat mujoco push", "flat", "mujoco", "push"),
    ("flat mujoco-generated offset", "flat", "mujoco-generated", "offset"),
    ("go2 nonlinear offset", "go2", "nonlinear", "offset"),
    ("go2 mujoco-generated offset", "go2", "mujoco-generated", "offset"),
)

CHILD = r'''
import json, sys, time, warnings
import numpy as np
from hinfwalk.design import design
from hinfwalk.model.flat_quadruped import flat_quadruped_model
from hinfwalk.model.robots import builtin_model
from hinfwalk.simulate.mujoco_sim import simulate_mujoco, simulate_mujoco_robot
from hinfwalk.simulate.nonlinear import simulate_nonlinear
from hinfwalk.simulate.scenarios import make_scenario

models, ctrls = {}, {}
def setup(robot):
    if robot not in models:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if robot == "flat":
                m = flat_quadruped_model()
                c = design(m, "clqr", discrete=True, rate=1000.0)
            else:
                m = builtin_model(robot)
                c = design(m, "robust", max_gain=200.0, rate=1000.0)
        models[robot], ctrls[robot] = m, c
    return models[robot], ctrls[robot]

engines = {"nonlinear": (simulate_nonlinear, {}),
           "mujoco": (simulate_mujoco, {}),
           "mujoco-generated": (simulate_mujoco_robot, {"visuals": False})}
for line in sys.stdin:
    robot, engine, scenario, out = json.loads(line)
    m, c = setup(robot)
    sc = make_scenario(scenario, m, quick=True)
    fn, kw = engines[engine]
    t0 = time.process_time()
    res = fn(c, m, sc, rate=1000.0, delay_samples=1, **kw)
    cpu = time.process_time() - t0
    np.savez(out, q=res.q, v=res.v, u=res.u, r=res.r, forces=res.forces)
    print(json.dumps({"cpu_s": cpu, "steps": int(res.t.size)}), flush=True)
'''


def _tree(base: str, tmp: str) -> str:
    """``src`` of revision ``base`` extracted into ``tmp``."""
    root = pathlib.Path(__file__).resolve().parents[1]
    arch = subprocess.run(["git", "-C", str(root), "archive", base, "src"], check=True,
                          capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", tmp], input=arch, check=True)
    return os.path.join(tmp, "src")


def _child(src: str) -> subprocess.Popen:
    # the same native engine in both (the compiled one would compile the other tree anew)
    env = {**os.environ, "PYTHONPATH": src, "OMP_NUM_THREADS": "1",
           "HINFWALK_NATIVE_ENGINE": "python"}
    return subprocess.Popen([sys.executable, "-c", CHILD], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True, env=env)


def _ask(proc: subprocess.Popen, case: tuple, out: str) -> dict:
    proc.stdin.write(json.dumps([case[1], case[2], case[3], out]) + "\n")
    proc.stdin.flush()
    return json.loads(proc.stdout.readline())


def _difference(a: str, b: str) -> float:
    """Largest relative difference of two runs' records (0.0: equal bit for bit)."""
    import numpy as np

    x, y = np.load(a), np.load(b)
    worst = 0.0
    for k in x.files:
        if x[k].shape != y[k].shape:
            return float("inf")
        if not np.array_equal(x[k], y[k]):
            scale = max(float(np.max(np.abs(x[k]))), 1e-300)
            worst = max(worst, float(np.max(np.abs(x[k] - y[k]))) / scale)
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="main", help="the revision compared (default main)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    here = str(pathlib.Path(__file__).resolve().parents[1] / "src")
    with tempfile.TemporaryDirectory() as tmp:
        base_src = _tree(a.base, tmp)
        procs = {"base": _child(base_src), "new": _child(here)}
        cpu = {(c[0], w): [] for c in CASES for w in procs}
        steps, diff = {}, {}
        try:
            for _ in range(a.repeats):
                for case in CASES:
                    outs = {}
                    for who, p in procs.items():
                        outs[who] = os.path.join(tmp, f"{who}.npz")
                        r = _ask(p, case, outs[who])
                        cpu[(case[0], who)].append(r["cpu_s"])
                        steps[case[0]] = r["steps"]
                    diff[case[0]] = max(diff.get(case[0], 0.0),
                                        _difference(outs["base"], outs["new"]))
        finally:
            for p in procs.values():
                p.stdin.close()
                p.wait()
    rows = []
    print(f"{'run':32s} {'steps':>6s} {'base s':>8s} {'new s':>8s} {'base us/step':>13s} "
          f"{'new us/step':>12s} {'ratio':>6s}  trajectories")
    for case in CASES:
        b, n = min(cpu[(case[0], "base")]), min(cpu[(case[0], "new")])
        k = steps[case[0]]
        d = diff[case[0]]
        rows.append({"run": case[0], "steps": k, "base_cpu_s": b, "new_cpu_s": n,
                     "ratio": b / n, "max_rel_difference": d})
        print(f"{case[0]:32s} {k:6d} {b:8.3f} {n:8.3f} {1e6 * b / k:13.1f} "
              f"{1e6 * n / k:12.1f} {b / n:6.2f}  "
              + ("equal bit for bit" if d == 0.0 else f"max rel diff {d:.2e}"))
    tb = sum(r["base_cpu_s"] for r in rows)
    tn = sum(r["new_cpu_s"] for r in rows)
    print(f"{'all':32s} {'':6s} {tb:8.3f} {tn:8.3f} {'':13s} {'':12s} {tb / tn:6.2f}"
          f"  (CPU: the least of {a.repeats} rounds, base = {a.base}, load "
          f"{os.getloadavg()[0]:.1f})")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"benchmark": "bench_engines", "base": a.base, "rows": rows,
                       "load_average": os.getloadavg()}, fh, indent=1)


if __name__ == "__main__":
    main()
