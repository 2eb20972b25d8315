"""Per-iteration cost of the native solver on a large design (talos-full): not a test.

Captures the problem ``hinfwalk.design`` builds (``rate=None``), then solves it once with
:func:`hinfwalk.design.backends.native.solve` and splits each iteration into forming the
Schur complement (with its equilibration), its Cholesky factorization (the solver's own
counts ``schur_time_s``, ``factor_time_s``), the triangular solves and the rest (NT
scaling, operators, step lengths, correctors), in wall time (the solves also in CPU
time). JSON on stdout.

    python benchmarks/bench_native_large.py [--model talos-full] [--methods hinf robust]
"""

from __future__ import annotations

import argparse
import json
import resource
import time
import warnings


def _capture(model_name: str, method: str):
    from hinfwalk.design.api import design
    from hinfwalk.design.backends import native
    from hinfwalk.model.robots import builtin_model

    got = {}
    real = native.solve

    class _Stop(Exception):
        pass

    def grab(pb, **kw):
        got["pb"] = pb
        raise _Stop

    native.solve = grab
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            design(builtin_model(model_name), method, solver="native", rate=None)
    except _Stop:
        pass
    finally:
        native.solve = real
    return got["pb"]


def _profile(pb) -> dict:
    from hinfwalk.design.backends import native

    acc = {"solves": [0.0, 0.0, 0]}

    def timed(key, f):
        def g(*a, **k):
            w, c = time.perf_counter(), time.process_time()
            r = f(*a, **k)
            acc[key][0] += time.perf_counter() - w
            acc[key][1] += time.process_time() - c
            acc[key][2] += 1
            return r
        return g

    saved = native._chol_solve
    native._chol_solve = timed("solves", saved)
    try:
        cp_ = native.compile_problem(pb)
        w, c = time.perf_counter(), time.process_time()
        res = native.solve(cp_)
        wall, cpu = time.perf_counter() - w, time.process_time() - c
    finally:
        native._chol_solve = saved
    it = max(res.iterations, 1)
    # forming (with the equilibration) and factoring the Schur complement: the solver's
    # own wall-clock counts (NativeResult.schur_time_s, factor_time_s)
    per = {"schur": {"wall_ms": 1e3 * res.schur_time_s / it},
           "factor": {"wall_ms": 1e3 * res.factor_time_s / it},
           "solves": {"wall_ms": 1e3 * acc["solves"][0] / it,
                      "cpu_ms": 1e3 * acc["solves"][1] / it, "calls": acc["solves"][2] / it}}
    per["rest"] = {"wall_ms": 1e3 * (wall - res.schur_time_s - res.factor_time_s
                                     - acc["solves"][0]) / it}
    return {"N": cp_.N, "cones": [cn.d for cn in cp_.cones], "status": res.status,
            "iterations": res.iterations, "single_iterations": res.single_iterations,
            "objective": res.objective, "solve_wall_s": wall, "solve_cpu_s": cpu,
            "per_iteration": per,
            "residuals": {k: float(v) for k, v in res.residuals.items()},
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="talos-full")
    p.add_argument("--methods", nargs="+", default=["hinf", "robust"])
    args = p.parse_args(argv)
    out = []
    for method in args.methods:
        r = {"model": args.model, "method": method, **_profile(_capture(args.model, method))}
        pi = r["per_iteration"]
        print(f"{args.model} {method}: N {r['N']}, {r['iterations']} it, solve "
              f"{r['solve_wall_s']:.2f} s wall / {r['solve_cpu_s']:.2f} s CPU "
              f"({r['single_iterations']} iterations single precision); per iteration "
              "(wall ms) " + ", ".join(f"{k} {v['wall_ms']:.0f}" for k, v in pi.items()),
              flush=True)
        out.append(r)
    print(json.dumps({"benchmark": "native_large", "results": out}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
