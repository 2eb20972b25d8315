"""Does every sampled design answer? A survey on seeded random stabilizable plants.

For each plant (:func:`hinfwalk.design.api.random_plant`: states 2..10, inputs 1..5,
static inputs 1..5) the sampled ``hinf`` and ``robust`` designs at 1 kHz with the default
options, and the continuous ones as the control, are classified as ``certified`` (a
design, whose certificate ``design()`` checks), ``bound`` (a
:class:`~hinfwalk.errors.BoundInfeasibleError` whose stated bound is verified: the design
at its ``feasible_options`` succeeds) or the name of any other error. Prints one JSON object.

Run: ``python benchmarks/bench_sampled_answers.py [N_PLANTS] [FIRST_SEED]``.
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from collections import Counter
from typing import Any

from hinfwalk import design
from hinfwalk.design.api import random_plant
from hinfwalk.errors import BoundInfeasibleError, HinfwalkError

RATE = 1000.0


def classify(model, method: str, discrete: bool) -> dict[str, Any]:
    """One design's outcome: ``{"outcome", "seconds", ...}``."""
    t0 = time.perf_counter()
    kw: dict[str, Any] = {"discrete": True, "rate": RATE} if discrete else {"rate": None}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            c = design(model, method, **kw)
        out: dict[str, Any] = {"outcome": "certified", "gamma": c.gamma}
    except BoundInfeasibleError as exc:
        out = {"outcome": "bound", "bound": exc.bound, "asked": exc.asked,
               "feasible_at": exc.feasible_at, "feasible_options": exc.feasible_options}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                design(model, method, **exc.feasible_options, **kw)
            out["verified"] = True
        except HinfwalkError as exc2:
            out["verified"] = False
            out["verify_error"] = f"{type(exc2).__name__}: {str(exc2)[:120]}"
    except HinfwalkError as exc:
        out = {"outcome": type(exc).__name__, "message": str(exc)[:160]}
    out["seconds"] = time.perf_counter() - t0
    return out


def survey(n_plants: int, first_seed: int = 0, *, progress=None) -> dict[str, Any]:
    """Classify every design of ``n_plants`` plants from ``first_seed``."""
    rows = []
    for seed in range(first_seed, first_seed + n_plants):
        model = random_plant(seed)
        row: dict[str, Any] = {"seed": seed, "n": model.n_active, "m": model.n_input,
                               "s": model.A_rho.shape[1]}
        for method in ("hinf", "robust"):
            for discrete in (True, False):
                key = f"{'sampled' if discrete else 'continuous'}_{method}"
                row[key] = classify(model, method, discrete)
        rows.append(row)
        if progress:
            progress(f"seed {seed} (n={row['n']}, m={row['m']}, s={row['s']}): " + ", ".join(
                f"{k} {v['outcome']}" for k, v in row.items() if isinstance(v, dict)))
    keys = [k for k in rows[0] if isinstance(rows[0][k], dict)] if rows else []
    counts = {k: dict(Counter(r[k]["outcome"] for r in rows)) for k in keys}
    seconds = {k: sum(r[k]["seconds"] for r in rows) for k in keys}
    return {"n_plants": n_plants, "first_seed": first_seed, "rate_hz": RATE, "counts": counts,
            "seconds_total": seconds, "rows": rows}


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    first = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    res = survey(n, first, progress=lambda s: print(s, file=sys.stderr, flush=True))
    print(json.dumps(res, indent=1, default=float))
