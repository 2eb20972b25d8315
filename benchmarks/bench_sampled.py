"""Sampled-loop designs (docs/sampled.md): each solver order on the flat quadruped at 1 kHz.

    python benchmarks/bench_sampled.py [--orders default native clarabel] [--rate 1000]

One JSON line per (design, order): wall time of ``hinfwalk.design`` end to end (balancing
pre-solve, retries and certificate included), the successful solver and its own time, the
objective, gamma, the exact discrete norm, the time scale and whether the coordinates were
re-balanced. Ratios are meaningful only within one run (shared machine).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

from hinfwalk.design.api import design
from hinfwalk.design.sampled import solve as sampled_solve
from hinfwalk.model.flat_quadruped import flat_quadruped_model

ORDERS = {"default": sampled_solve.SAMPLED_SOLVERS, "native": ("NATIVE",),
          "clarabel": ("CLARABEL",)}
CASES = [("hinf", False), ("robust", False), ("robust", True), ("hinf", True)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orders", nargs="+", default=list(ORDERS), choices=list(ORDERS))
    ap.add_argument("--rate", type=float, default=1000.0)
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    model = flat_quadruped_model()
    default = sampled_solve.SAMPLED_SOLVERS
    for method, integral in CASES:
        for order in args.orders:
            sampled_solve.SAMPLED_SOLVERS = ORDERS[order]
            row = {"design": method + (" integral" if integral else ""), "order": order}
            t0 = time.perf_counter()
            try:
                c = design(model, method, discrete=True, rate=args.rate, integral=integral)
            except Exception as exc:  # noqa: BLE001 - a failure is a result here
                row.update(wall_s=round(time.perf_counter() - t0, 3),
                           error=f"{type(exc).__name__}: {str(exc)[:200]}")
            else:
                sc = c.extra["scaling"]
                row.update(wall_s=round(time.perf_counter() - t0, 3), solver=c.solver.name,
                           solver_s=round(c.solver.solve_time_s, 3),
                           objective=c.extra["objective_value"], gamma=c.gamma,
                           hinf_norm=c.certificate.hinf_norm, valid=c.certificate.valid,
                           tau_factor=sc["tau_factor"], balanced=sc["balance"] is not None,
                           failed_attempts=len(c.solver.messages))
            finally:
                sampled_solve.SAMPLED_SOLVERS = default
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
