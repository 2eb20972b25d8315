"""Cost of a model: the analytical linearization against central differences, per robot.

For each robot (the flat quadruped, go2, solo12, g1, talos legs, talos-full; the URDF
robots where example-robot-data is installed), in one run:

* ``linearize``: one linearization at the standing pose, ``method="analytical"``
  (Pinocchio's derivatives) and ``"fd"`` (central differences at h and 2h), the median
  wall time of ``--repeats`` calls each, their ratio, and the largest entry difference
  against the finite differences' Richardson error estimate;
* ``model``: the whole model with its default uncertainty (standing pose, statics,
  linearization, bases, the sampled uncertainty fit), both methods;
* ``schedule_point``: one grid point of a gain schedule (its model at a new pose, then
  its design), both methods, and the ratio of the point's wall time to its design's.

Every time is given as wall time and as this process's CPU time (``process_time``),
which a loaded machine inflates less; the targets are checked on both.

Prints JSON (``--out FILE`` writes it too); progress on stderr. Timings are wall times
on whatever machine runs it; the ratios are measured in the same run. On a small shared
machine run it with ``OPENBLAS_NUM_THREADS=1``: OpenBLAS's threads contend with the
other processes there (the SVD of talos-full's 52 x 1664 sample stack took 2.4 s instead of
20 ms); the JSON records the setting.

    python benchmarks/bench_linearize.py [--robots flat-quadruped go2] [--repeats 20]
                                         [--method hinf] [--no-fd-model] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
import warnings

import numpy as np

ROBOTS = ("flat-quadruped", "go2", "solo12", "g1", "talos", "talos-full")

#: (name, robot, quantity, bound [s or ratio]): the targets a run checks.
TARGETS = [
    ("flat quadruped: linearization <= 5 ms", "flat-quadruped", "linearize", 5e-3),
    ("go2: linearization <= 20 ms", "go2", "linearize", 20e-3),
    ("g1: linearization <= 20 ms", "g1", "linearize", 20e-3),
    ("flat quadruped: whole model with its uncertainty <= 150 ms", "flat-quadruped",
     "model", 0.150),
    ("flat quadruped: schedule point within 3x of its design", "flat-quadruped",
     "point_over_design", 3.0),
]


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _median_time(fun, repeats: int) -> tuple[float, float]:
    """Median wall time and median CPU time (this process) of ``repeats`` calls."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fun()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def _robot(name):
    from hinfwalk.model.flat_quadruped import flat_quadruped_robot
    from hinfwalk.model.linearize import solve_statics
    from hinfwalk.model.robots import builtin_robot

    if name == "flat-quadruped":
        robot, q0 = flat_quadruped_robot()
    else:
        robot, q0, _ = builtin_robot(name)
    return robot, q0, solve_statics(robot, q0).u0


def _model_builder(name):
    """A function ``(method, i) -> model`` that builds the whole model, uncached."""
    from hinfwalk.model.flat_quadruped import Pose, flat_quadruped_model
    from hinfwalk.model.linearize import linearization
    from hinfwalk.model.robots import ROBOTS as SPECS
    from hinfwalk.model.robots import load_arguments
    from hinfwalk.model.urdf import urdf_model

    if name == "flat-quadruped":
        # a new pose each call (1 um apart): the model cache does not answer
        def build(method, i):
            return flat_quadruped_model(Pose(height=0.45 + 1e-6 * (i + 1)), linearization=method)

        return build
    urdf, kw = load_arguments(name)
    spec = SPECS[name]

    def build(method, i):
        with linearization(method):
            return urdf_model(urdf, list(spec.contacts), spec.contact_type, name=name, **kw)

    return build


def _schedule_point(name, method, design_method, i):
    """Wall times of one grid point (its model at a new pose, then the design) and of the
    design alone, the way :func:`hinfwalk.schedule.build.design_point` does it."""
    from hinfwalk.design import design
    from hinfwalk.model.linearize import linearization
    from hinfwalk.schedule.grid import point_model

    # a pose no other call of this run has built (the model caches do not answer)
    pose = {"height": 0.44 - 0.002 * i} if name == "flat-quadruped" else {"pitch": 0.004 * i}
    with linearization(method), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0, c0 = time.perf_counter(), time.process_time()
        model = point_model(name, pose, {})
        t1, c1 = time.perf_counter(), time.process_time()
        design(model, design_method)
        t2, c2 = time.perf_counter(), time.process_time()
    return {"point_s": t2 - t0, "model_s": t1 - t0, "design_s": t2 - t1,
            "point_cpu_s": c2 - c0, "model_cpu_s": c1 - c0, "design_cpu_s": c2 - c1}


def bench_robot(name: str, repeats: int, design_method: str, fd_model: bool) -> dict:
    from hinfwalk.model.linearize import linearize

    robot, q0, u0 = _robot(name)
    out: dict = {"robot": name, "nv": robot.nv, "nu": robot.nu,
                 "n_constraints": robot.n_constraints}
    # -- one linearization
    A, B, rounding = linearize(robot, q0, u0, method="analytical")
    Af, Bf, rich = linearize(robot, q0, u0, method="fd")
    t_an, c_an = _median_time(lambda: linearize(robot, q0, u0, method="analytical"), repeats)
    t_fd, c_fd = _median_time(lambda: linearize(robot, q0, u0, method="fd"),
                              max(3, repeats // 5))
    out["linearize"] = {
        "analytical_s": t_an, "fd_s": t_fd, "speedup": t_fd / t_an,
        "analytical_cpu_s": c_an, "fd_cpu_s": c_fd,
        "max_abs_difference": float(max(np.abs(A - Af).max(), np.abs(B - Bf).max())),
        "fd_richardson_error": rich, "analytical_rounding_estimate": rounding,
        "max_abs_entry": float(max(np.abs(Af).max(), np.abs(Bf).max())),
    }
    _log(f"{name}: linearize {t_an * 1e3:.2f} ms analytical ({c_an * 1e3:.2f} ms CPU), "
         f"{t_fd * 1e3:.1f} ms fd")
    # -- the whole model with its default uncertainty
    build = _model_builder(name)
    build("analytical", 0)  # warm-up: imports, file reads
    calls = iter(range(1, 1000))
    t_man, c_man = _median_time(lambda: build("analytical", next(calls)), 3)
    model: dict = {"analytical_s": t_man, "analytical_cpu_s": c_man}
    if fd_model:
        t_mfd, c_mfd = _median_time(lambda: build("fd", 200), 1)
        model.update(fd_s=t_mfd, fd_cpu_s=c_mfd, speedup=t_mfd / t_man)
    out["model"] = model
    _log(f"{name}: model {t_man * 1e3:.0f} ms analytical ({c_man * 1e3:.0f} ms CPU)"
         + (f", {model['fd_s'] * 1e3:.0f} ms fd" if fd_model else ""))
    # -- one schedule grid point
    _schedule_point(name, "analytical", design_method, 0)  # warm-up of the design
    an = [_schedule_point(name, "analytical", design_method, i) for i in (1, 2, 3)]
    pt = {k: statistics.median(r[k] for r in an) for k in an[0]}
    pt["point_over_design"] = pt["point_s"] / pt["design_s"]
    pt["point_over_design_cpu"] = pt["point_cpu_s"] / pt["design_cpu_s"]
    res = {"method": design_method, "analytical": pt}
    if fd_model:
        fd = _schedule_point(name, "fd", design_method, 4)
        fd["point_over_design"] = fd["point_s"] / fd["design_s"]
        fd["point_over_design_cpu"] = fd["point_cpu_s"] / fd["design_cpu_s"]
        res["fd"] = fd
        res["speedup_point"] = fd["point_s"] / pt["point_s"]
    out["schedule_point"] = res
    _log(f"{name}: schedule point {pt['point_s'] * 1e3:.0f} ms, design "
         f"{pt['design_s'] * 1e3:.0f} ms (x{pt['point_over_design']:.2f})")
    return out


def _check_targets(rows: list[dict]) -> list[dict]:
    by = {r["robot"]: r for r in rows}
    out = []
    for label, robot, what, bound in TARGETS:
        if robot not in by:
            continue
        r = by[robot]
        wall, cpu = {
            "linearize": lambda r: (r["linearize"]["analytical_s"],
                                    r["linearize"]["analytical_cpu_s"]),
            "model": lambda r: (r["model"]["analytical_s"], r["model"]["analytical_cpu_s"]),
            "point_over_design": lambda r: (
                r["schedule_point"]["analytical"]["point_over_design"],
                r["schedule_point"]["analytical"]["point_over_design_cpu"]),
        }[what](r)
        out.append({"target": label, "bound": bound, "wall": wall, "met_wall": wall <= bound,
                    "cpu": cpu, "met_cpu": cpu <= bound})
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--robots", nargs="+", default=list(ROBOTS))
    p.add_argument("--repeats", type=int, default=20, help="linearizations timed per method")
    p.add_argument("--method", default="hinf", help="design method of the schedule point")
    p.add_argument("--no-fd-model", action="store_true",
                   help="skip the finite-difference model and schedule point (slow)")
    p.add_argument("--out", help="also write the JSON here")
    a = p.parse_args()
    from hinfwalk.errors import InputError
    from hinfwalk.model import robots

    try:
        robots.robots_dir()
        have_erd = True
    except InputError:
        have_erd = False
    rows, skipped = [], []
    t0 = time.perf_counter()
    for name in a.robots:
        if name != "flat-quadruped" and not have_erd:
            skipped.append({"robot": name, "why": "example-robot-data is not installed"})
            continue
        rows.append(bench_robot(name, a.repeats, a.method, not a.no_fd_model))
    doc = {
        "benchmark": "bench_linearize",
        "machine": {"cpu_count": os.cpu_count(), "load_average": os.getloadavg(),
                    "python": platform.python_version(),
                    "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
                    "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS")},
        "total_s": time.perf_counter() - t0,
        "robots": rows,
        "skipped": skipped,
        "targets": _check_targets(rows),
    }
    text = json.dumps(doc, indent=1)
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
    _print_ratios(rows, doc["targets"])


def _print_ratios(rows: list[dict], targets: list[dict]) -> None:
    """The ratios of this run on stderr: fd over analytical, a schedule point over its design."""
    _log("\nratios (this run):")
    _log(f"{'robot':15s} {'lin fd/an':>10s} {'model fd/an':>12s} {'model an ms (CPU)':>18s} "
         f"{'point/design wall':>18s} {'(CPU)':>7s}")
    for r in rows:
        lin, mod, pt = r["linearize"], r["model"], r["schedule_point"]["analytical"]
        model_ratio = f"{mod['speedup']:.1f}" if "speedup" in mod else "-"
        _log(f"{r['robot']:15s} {lin['speedup']:10.0f} {model_ratio:>12s} "
             f"{mod['analytical_s'] * 1e3:9.0f} ({mod['analytical_cpu_s'] * 1e3:5.0f}) "
             f"{pt['point_over_design']:18.2f} {pt['point_over_design_cpu']:7.2f}")
    for t in targets:
        wall, cpu = ("met" if t[k] else "NOT met" for k in ("met_wall", "met_cpu"))
        _log(f"target {t['target']}: wall {t['wall']:.4g} ({wall}), CPU {t['cpu']:.4g} ({cpu})")


if __name__ == "__main__":
    main()
