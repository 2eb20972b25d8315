"""The realization study (exact H-infinity norms of random admissible realizations) in
chunks: serial vs a local Dask cluster, and the largest difference between the two.

Prints JSON (times, realizations per second, max |difference| of the norms).

    python benchmarks/bench_realizations.py --count 100000 --workers 0 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from hinfwalk.analysis.chunked import realization_study_chunked
from hinfwalk.design import design
from hinfwalk.model.flat_quadruped import flat_quadruped_model


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--count", type=int, default=10000)
    p.add_argument("--chunk", type=int, default=1000)
    p.add_argument("--workers", nargs="+", type=int, default=[0, 2])
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    model = flat_quadruped_model()
    ctrl = design(model, "robust", max_gain=500, rate=None)
    runs, ref = [], None
    for w in a.workers:
        t0 = time.perf_counter()
        st = realization_study_chunked(model, ctrl.K, 1.0, a.count, a.seed, chunk_size=a.chunk,
                                       workers=w or None)
        wall = time.perf_counter() - t0
        h = np.asarray(st["hinf_norm"])
        ref = h if ref is None else ref
        runs.append({"workers": w, "mode": "serial" if not w else "local-cluster",
                     "wall_s": wall, "per_second": a.count / wall,
                     "distinct_workers": len(set(st["workers"])),
                     "max_abs_diff_vs_first": float(np.max(np.abs(h - ref))),
                     "stats": st["hinf_norm_stats"], "n_unstable": st["n_unstable"]})
        print(f"workers {w}: {wall:.1f} s", file=sys.stderr)
    print(json.dumps({"count": a.count, "chunk": a.chunk, "gamma": ctrl.gamma,
                      "cpu_count": os.cpu_count(), "load_average": os.getloadavg(),
                      "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
