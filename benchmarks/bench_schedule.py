"""Cost of a gain schedule: serial vs local Dask clusters, and the cost per point per robot.

Prints JSON: for each run the mode, the wall time of the points and of the midpoint
checks, the mean task time per point, the mean design time per point (the design's own
wall time, ``solver.wall_time_s`` of its controller.json) and their ratio (a point's
task over its design: what building the point's model, its uncertainty and the JSON
costs on top), and the speed-up of every run against the serial one (ratios within
this run only; the machine's load changes them). The ratios are also printed on stderr.

    python benchmarks/bench_schedule.py                       # flat quadruped 4 x 3, robust
    python benchmarks/bench_schedule.py --robot go2 --grid pitch=-0.05,0.05 --workers 0
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from hinfwalk.schedule.build import build_schedule
from hinfwalk.schedule.grid import parse_grid


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--robot", default="flat-quadruped")
    p.add_argument("--grid", nargs="+", default=["height=0.38:0.48:4", "pitch=-0.1:0.1:3"])
    p.add_argument("--method", default="robust")
    p.add_argument("--workers", nargs="+", type=int, default=[0, 1, 2],
                   help="0: serial in-process; N: a LocalCluster of N processes")
    p.add_argument("--max-pole", type=float, default=200.0)
    a = p.parse_args()
    axes = parse_grid(a.grid)
    runs = []
    for w in a.workers:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            d = build_schedule(os.path.join(tmp, "s"), a.robot, axes, a.method,
                               {"max_pole": a.max_pole}, workers=w or None, progress=False)
            wall = time.perf_counter() - t0
            design_s = [json.loads((Path(tmp) / "s" / p["dir"] / "controller.json")
                                   .read_text())["solver"]["wall_time_s"]
                        for p in d["points"] if p["status"] == "ok"]
        ex = d["execution"]
        pts = d["points"]
        ok = [p for p in pts if p["status"] == "ok"]
        mean_task = sum(p["wall_time_s"] for p in ok) / max(len(ok), 1)
        mean_design = sum(design_s) / max(len(design_s), 1)
        runs.append({
            "mode": ex["mode"], "workers": w or 1, "points": len(pts),
            "points_ok": ex["points_ok"], "total_s": wall, "points_s": ex["points_time_s"],
            "midpoints_s": ex["midpoints_time_s"],
            "mean_task_s": mean_task, "mean_design_s": mean_design,
            "task_over_design": mean_task / mean_design if mean_design else None,
            "coverage": d["coverage"],
        })
        print(f"{runs[-1]['mode']} x{w or 1}: {wall:.1f} s", file=sys.stderr)
    base = runs[0]["points_s"]
    for r in runs:
        r["speedup_points"] = base / r["points_s"]
    print("ratios (this run):", file=sys.stderr)
    for r in runs:
        ratio = r["task_over_design"]
        print(f"  {r['mode']} x{r['workers']}: points {r['speedup_points']:.2f}x the serial "
              f"run's speed; a point's task {r['mean_task_s'] * 1e3:.0f} ms, its design "
              f"{r['mean_design_s'] * 1e3:.0f} ms: "
              f"{'-' if ratio is None else f'{ratio:.2f}'}x", file=sys.stderr)
    print(json.dumps({"robot": a.robot, "grid": a.grid, "method": a.method,
                      "cpu_count": os.cpu_count(), "load_average": os.getloadavg(),
                      "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
