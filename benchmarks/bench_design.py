"""Timing baseline of the syntheses: not a test.

For each method and each installed SDP solver, on the flat quadruped (a random stand-in
of the same shapes if the model cannot be built), runs ``design`` ``--runs`` times
(default 20, after one warm-up) and prints JSON with the median and spread (IQR, min,
max) of the wall time of the whole design and of the solver's own solve time, the
iterations and CVXPY's decision-variable count.

    python benchmarks/bench_design.py [--runs 20] [--methods hinf robust clqr observer]
                                      [--solvers CLARABEL SCS CVXOPT] [--budget 120]

``--budget`` caps the seconds spent per (method, solver) cell: a cell that hits it
reports the runs it made and ``"truncated": true`` (SCS on the observer's 13-point
grid takes minutes per run).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import warnings

import numpy as np


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    q1, med, q3 = np.percentile(a, [25, 50, 75])
    return {
        "median": float(med),
        "iqr": float(q3 - q1),
        "q1": float(q1),
        "q3": float(q3),
        "min": float(a.min()),
        "max": float(a.max()),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--methods", nargs="+", default=["hinf", "robust", "clqr", "observer"])
    p.add_argument("--solvers", nargs="+", default=None, help="default: every installed one")
    p.add_argument("--budget", type=float, default=120.0, help="seconds per cell")
    args = p.parse_args(argv)

    import cvxpy

    from hinfwalk.design.api import design, random_model
    from hinfwalk.design.sdp import available_solvers

    try:
        from hinfwalk.model.flat_quadruped import flat_quadruped_model

        model = flat_quadruped_model()
        model_name = model.name
    except Exception as exc:  # noqa: BLE001 - fall back on the stand-in
        model = random_model(0)
        model_name = f"{model.name} (flat quadruped unavailable: {exc})"

    results = []
    for method in args.methods:
        solvers = [None] if method == "clqr" else (args.solvers or available_solvers())
        for solver in solvers:
            entry = {"method": method, "solver": solver or "scipy.solve_continuous_are"}
            walls, solves, iters = [], [], []
            truncated = False
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    t_cell = time.perf_counter()
                    design(model, method, solver=solver, rate=None)  # warm-up
                    for _ in range(args.runs):
                        if time.perf_counter() - t_cell > args.budget:
                            truncated = True
                            break
                        t0 = time.perf_counter()
                        ctrl = design(model, method, solver=solver, rate=None)
                        walls.append(time.perf_counter() - t0)
                        solves.append(ctrl.solver.solve_time_s)
                        iters.append(ctrl.solver.iterations)
            except Exception as exc:  # noqa: BLE001 - record and go on
                entry["error"] = f"{type(exc).__name__}: {str(exc)[:300]}"
                results.append(entry)
                continue
            if not walls:
                entry.update(runs=0, truncated=True, error="warm-up run exceeded the budget")
                results.append(entry)
                continue
            print(f"{method:9s} {entry['solver']:28s} {len(walls)} runs, median wall "
                  f"{np.median(walls):.4f} s", file=sys.stderr, flush=True)
            entry.update(
                runs=len(walls),
                truncated=truncated,
                n_variables=ctrl.solver.n_variables,
                gamma=ctrl.gamma,
                hinf_norm=ctrl.certificate.hinf_norm,
                iterations=iters[-1],
                wall_time_s=_stats(walls),
                solve_time_s=_stats(solves),
            )
            results.append(entry)
    out = {
        "benchmark": "design",
        "model": model_name,
        "python": sys.version.split()[0],
        "cvxpy": cvxpy.__version__,
        "machine": platform.platform(),
        "results": results,
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
