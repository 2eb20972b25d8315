"""The trade-off fronts of the flat quadruped, printed: not a test.

Runs :func:`hinfwalk.experiments.fronts.fronts_section` (every design family swept along
its knob on the 1 kHz loop with one sample of delay, the linear figures of every point,
the worst case and the engines on a subset) and prints its Markdown table and the
like-for-like comparisons, with the CPU time of each family's designs and evaluations.
``--json PATH`` also writes the whole section (``plot`` it with ``--png PATH``).

    python benchmarks/bench_fronts.py [--quick] [--points 5] [--json fronts.json] [--png f.png]

The design times are those of today's sampled designs (seconds each); the front's
settings, not the code, choose how many there are (``--points``).
"""

from __future__ import annotations

import argparse
import json
import platform
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--points", type=int, default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--png", default=None)
    args = ap.parse_args()
    from hinfwalk.design.types import _clean
    from hinfwalk.experiments.fronts import fronts_section, plot_fronts

    kw = {} if args.points is None else {"points": args.points}
    t0, w0 = time.process_time(), time.perf_counter()
    res = fronts_section(quick=args.quick, progress=lambda m: print(m, flush=True), **kw)
    cpu, wall = time.process_time() - t0, time.perf_counter() - w0
    print(res["markdown"])
    for name, f in res["families"].items():
        d = sum(p.get("design_cpu_s", 0.0) for p in f["points"])
        e = sum(p.get("evaluate_cpu_s", 0.0) for p in f["points"])
        print(f"{name:18s} designs {d:7.1f} s CPU, evaluation {e:7.1f} s CPU")
    print(f"total {cpu:.1f} s CPU, {wall:.1f} s wall on {platform.node()} "
          "(engine runs: the remainder)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(_clean(res), fh, indent=1)
    if args.png:
        plot_fronts(res, args.png)


if __name__ == "__main__":
    main()
