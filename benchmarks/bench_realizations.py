"""The realization study (exact H-infinity norms of random admissible realizations) in
chunks: serial vs a local Dask cluster, and the largest difference between the two.

Prints JSON (times, realizations per second, max |difference| of the norms).

    python benchmarks/bench_realizations.py --count 100000 --workers 0 2
    python benchmarks/bench_realizations.py --count 100000 --workers 2 --verify-chunks 3

``--verify-chunks K`` recomputes K of the chunks (chosen at random) in this process and
compares them with the cluster's: the chunks are independent, so this checks the
equality with the serial run at a fraction of its cost.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from hinfwalk.analysis.chunked import chunk_seeds, realization_study_chunked
from hinfwalk.analysis.realizations import realization_study
from hinfwalk.design import design
from hinfwalk.model.flat_quadruped import flat_quadruped_model


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--count", type=int, default=10000)
    p.add_argument("--chunk", type=int, default=1000)
    p.add_argument("--workers", nargs="+", type=int, default=[0, 2])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--verify-chunks", type=int, default=0)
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
    verified = []
    if a.verify_chunks:
        n = len(st["workers"])
        seeds = chunk_seeds(a.seed, n)
        for c in np.random.default_rng(1).choice(n, size=min(a.verify_chunks, n), replace=False):
            c = int(c)
            size = min(a.chunk, a.count - c * a.chunk)
            t0 = time.perf_counter()
            one = realization_study(model, ctrl.K, 1.0, size, seeds[c], with_brl=False)
            got = h[c * a.chunk: c * a.chunk + size]
            verified.append({"chunk": c, "size": size, "serial_s": time.perf_counter() - t0,
                             "max_abs_diff": float(np.max(np.abs(got - one["hinf_norm"])))})
    print(json.dumps({"count": a.count, "chunk": a.chunk, "gamma": ctrl.gamma,
                      "verified_chunks": verified,
                      "cpu_count": os.cpu_count(), "load_average": os.getloadavg(),
                      "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
