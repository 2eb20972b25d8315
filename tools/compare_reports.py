"""Compare two report.json files (``hinfwalk reproduce``) field by field.

Usage::

    python tools/compare_reports.py BASELINE/report.json NEW/report.json [--rtol 1e-9]

Every leaf is compared: strings, booleans and None exactly, numbers within ``rtol``
relative (``--rtol 0`` asks for identity; NaN equals NaN, infinities must match).
Fields that measure run time or describe the machine are skipped (:data:`SKIP`:
``solve_time_s``, ``wall_time_s``, ``time_s``, ``stage_times_s``, ``model_time_s``,
``total_time_s``, ``time_ratio_*``, ``meta``, ``figures``, and the ``markdown``
renderings, whose tables carry design times; their numbers are compared in the
structured fields), as are the ``ours`` / ``why`` texts of the claims about solver time
(:data:`TIMING_CLAIMS`); simulated times (``settling_time_s``, ``diverged_time``,
``delay_margin_s``, ...) are compared.
Prints one line per difference and a summary; exits 1 when a field differs.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from typing import Any

#: Keys skipped wherever they occur: run times and the description of the run.
SKIP = re.compile(r"^(solve_time_s|wall_time_s|time_s|stage_times_s|model_time_s|total_time_s|"
                  r"time_ratio_.*|meta|figures|markdown)$")
#: Claims whose ``ours`` / ``why`` text is made of measured solver times.
TIMING_CLAIMS = frozenset({"solve_time", "cost"})


def _num_equal(a: float, b: float, rtol: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= rtol * max(abs(a), abs(b)) or a == b


def _as_number(x: Any) -> float | None:
    if isinstance(x, bool):
        return None
    if isinstance(x, int | float):
        return float(x)
    if isinstance(x, str) and x in ("inf", "-inf", "nan", "Infinity", "-Infinity", "NaN"):
        return float(x.replace("Infinity", "inf").replace("NaN", "nan"))
    return None


def compare(a: Any, b: Any, rtol: float, path: str = "$") -> list[str]:
    """The differences between ``a`` and ``b`` as ``path: a != b`` lines."""
    na, nb = _as_number(a), _as_number(b)
    if na is not None and nb is not None:
        return [] if _num_equal(na, nb, rtol) else [
            f"{path}: {a!r} != {b!r} (rel {abs(na - nb) / max(abs(na), abs(nb), 1e-300):.2e})"]
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        timing_claim = a.get("id") in TIMING_CLAIMS and "ours" in a
        for k in sorted(set(a) | set(b)):
            if SKIP.search(str(k)) or (timing_claim and k in ("ours", "why")):
                continue
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'new' if k in b else 'baseline'}")
                continue
            out += compare(a[k], b[k], rtol, f"{path}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        out = []
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            out += compare(x, y, rtol, f"{path}[{i}]")
        return out
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("baseline")
    p.add_argument("new")
    p.add_argument("--rtol", type=float, default=1e-9)
    args = p.parse_args(argv)
    with open(args.baseline) as fa, open(args.new) as fb:
        a, b = json.load(fa), json.load(fb)
    diffs = compare(a, b, args.rtol)
    exact = compare(a, b, 0.0)
    for d in diffs:
        print(d)
    print(f"{len(diffs)} field(s) differ beyond rtol = {args.rtol:g}; "
          f"{len(exact)} differ at all (timings and run description skipped)")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
