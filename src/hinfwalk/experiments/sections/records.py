"""The claim record of the report and the helpers that write the claim texts."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Claim", "collector"]


@dataclass(frozen=True)
class Claim:
    """One row of the report's table of the paper's claims (NOTES.md's table).

    Attributes
    ----------
    id : str
        The row's key in ``report.json``.
    claim : str
        The paper's claim, in words.
    paper : str
        The paper's figure.
    ours : str
        Our figure, from the run's numbers.
    reproduced : bool or None
        True / False, or None when it could not be tested.
    why : str
        One sentence on how the verdict was reached, or why there is none.
    """

    id: str
    claim: str
    paper: str
    ours: str
    reproduced: bool | None
    why: str

    def to_dict(self) -> dict[str, Any]:
        """The ``report.json`` entry: ``id, claim, paper, ours, reproduced, why``, in order."""
        return {"id": self.id, "claim": self.claim, "paper": self.paper, "ours": self.ours,
                "reproduced": self.reproduced, "why": self.why}


def collector(out: list[Claim]) -> Callable[..., None]:
    """``add(cid, claim, paper, ours, ok, why)`` appending a :class:`Claim` to ``out``.

    The keyword names are those of the rows of
    :func:`hinfwalk.experiments.robot_runs.claim_rows` and
    :func:`hinfwalk.experiments.fronts_compare.claim_rows` (``add(**row)``).
    """

    def add(cid: str, claim: str, paper: str, ours: str, ok: bool | None, why: str) -> None:
        out.append(Claim(cid, claim, paper, ours, ok, why))
    return add


def _get(d: Any, *keys: Any, default: Any = None) -> Any:
    for k in keys:
        if isinstance(d, dict) and k in d:
            d = d[k]
        elif isinstance(d, list) and isinstance(k, int) and -len(d) <= k < len(d):
            d = d[k]
        else:
            return default
    return d


def _f(x: Any, digits: int = 3) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return "n/a"
    if not math.isfinite(v):
        return str(v)
    if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e4):
        return f"{v:.{max(digits - 1, 1)}e}"
    return f"{v:.{digits}g}"


def _monotone(y: list[float], increasing: bool, rtol: float = 1e-3) -> bool:
    v = [x for x in y if x is not None and math.isfinite(x)]
    if len(v) < 2:
        return False
    steps = np.diff(v)
    tol = rtol * np.maximum(np.abs(v[:-1]), 1e-300)
    return bool(np.all(steps >= -tol) if increasing else np.all(steps <= tol))

