"""Centrality correctors on the sampled-loop problems (docs/solver.md, "Centrality
correctors on small problems"): iterations and CPU time of the native solver with 0 (the
solver's default below ``BATCHED_N`` coordinates), 1, 2 and 5 correctors per iteration.

    python benchmarks/bench_correctors.py [--repeat 3] [--robots go2 g1] [--counts 0 1 2 5]

The problems are the ones ``hinfwalk.design(model, method, discrete=True)`` hands to the
native solver (captured on its way in), solved again here by the compiled kernel (the
one ``engine="auto"`` runs on them) and by the numpy loop (iterations only, one solve).
Then the end-to-end design (balancing, solve, certificate) with the sampled problems'
default (:data:`~hinfwalk.design.sampled.problem.SAMPLED_CORRECTORS`) against 0, in one
process. Prints one JSON line per row; ratios are meaningful only within one run (CPU
seconds, ``time.process_time``).
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
import time
import warnings
from typing import Any

from hinfwalk.design.api import design
from hinfwalk.design.backends.native import driver
from hinfwalk.design.backends.native import solve as native_solve
from hinfwalk.design.backends.native.settings import Settings
from hinfwalk.design.sampled import problem as sampled_problem
from hinfwalk.model.flat_quadruped import flat_quadruped_model


def _capture(model: Any, method: str, integral: bool) -> Any:
    """The compiled problem the design hands to the native solver (its first solve)."""
    seen: list[Any] = []
    real = driver._solve_from

    def spy(cp_: Any, **kw: Any) -> Any:
        seen.append(cp_)
        return real(cp_, **kw)

    driver._solve_from = spy
    try:
        design(model, method, discrete=True, rate=1000, integral=integral)
    finally:
        driver._solve_from = real
    return seen[0]


def _cpu(f: Any, repeat: int) -> tuple[Any, float]:
    out, ts = None, []
    for _ in range(repeat):
        t0 = time.process_time()
        out = f()
        ts.append(time.process_time() - t0)
    return out, statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--robots", nargs="*", default=["go2", "g1"])
    ap.add_argument("--counts", nargs="*", type=int, default=[0, 1, 2, 5])
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    flat = flat_quadruped_model()
    cases = [("flat quadruped", flat, "hinf", False), ("flat quadruped", flat, "robust", False),
             ("flat quadruped", flat, "robust", True)]
    for name in args.robots:
        try:
            from hinfwalk.model.robots import builtin_model

            cases.append((name, builtin_model(name), "robust", False))
        except Exception as exc:  # noqa: BLE001 - a missing robot is a result here
            print(json.dumps({"model": name, "skipped": f"{type(exc).__name__}: {exc}"[:160]}))
    native_solve(_capture(flat, "hinf", False), engine="compiled")  # load the kernel
    for label, model, method, integral in cases:
        cp_ = _capture(model, method, integral)
        row: dict[str, Any] = {"model": label, "design": method + (" integral" if integral
                                                                   else ""), "N": cp_.N}
        base = None
        for k in args.counts:
            st = Settings(engine="compiled", correctors=k)
            r, cpu = _cpu(functools.partial(native_solve, cp_, settings=st), args.repeat)
            rp = native_solve(cp_, settings=Settings(engine="python", correctors=k))
            base = cpu if base is None else base
            row[f"c{k}"] = {"status": r.status, "iterations": r.iterations,
                            "python_iterations": rp.iterations,
                            "objective": round(float(r.objective), 7),
                            "cpu_ms": round(1e3 * cpu, 1), "ratio": round(cpu / base, 3)}
        # end to end: the sampled problems' default count against none
        default = sampled_problem.SAMPLED_CORRECTORS
        ends = {}
        for k in (0, default):
            sampled_problem.SAMPLED_CORRECTORS = k
            try:
                c, cpu = _cpu(functools.partial(design, model, method, discrete=True,
                                                rate=1000, integral=integral), args.repeat)
            finally:
                sampled_problem.SAMPLED_CORRECTORS = default
            ends[k] = cpu
            row[f"design_c{k}"] = {"status": c.solver.status, "iterations": c.solver.iterations,
                                   "cpu_ms": round(1e3 * cpu, 1)}
        row["design_ratio"] = round(ends[default] / ends[0], 3)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
