"""The checks every design makes on its input: option values and stabilizability.

Stated once here, below :mod:`hinfwalk.design.api` and the method modules that use them.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hinfwalk.errors import InputError, NotStabilizableError

__all__ = ["check_stabilizable", "positive"]


def positive(value: Any, name: str, *, allow_zero: bool = False) -> float:
    """``float(value)`` if it is a finite number ``> 0`` (``>= 0`` with ``allow_zero``).

    Raises
    ------
    InputError
        Naming the option and the value it got.
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        need = "non-negative" if allow_zero else "positive"
        raise InputError(f"{name} must be a {need} finite number, got {value!r}")
    return v


def check_stabilizable(A: np.ndarray, B: np.ndarray, *, tol: float = 1e-9) -> None:
    """PBH test on the modes with ``Re(lambda) >= 0``.

    ``(A, B)`` is stabilizable iff ``rank [A - lambda I, B] = n`` for every eigenvalue
    with non-negative real part. The rank is decided on the smallest singular value
    relative to ``max(||A||, ||B||, 1)``.

    Raises
    ------
    NotStabilizableError
        Naming the unreachable mode.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.shape[0]
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(B, 2) if B.size else 0.0, 1.0)
    for lam in np.linalg.eigvals(A):
        if lam.real < -1e-9 * scale:
            continue
        Mpbh = np.hstack([A - lam * np.eye(n), B.astype(complex)])
        smin = np.linalg.svd(Mpbh, compute_uv=False)[-1]
        if smin <= tol * scale:
            raise NotStabilizableError(
                f"(A_r, B) is not stabilizable: the mode lambda = {lam.real:.6g}"
                f"{lam.imag:+.6g}j (Re >= 0) cannot be reached from the input (PBH: smallest "
                f"singular value of [A_r - lambda I, B] is {smin:.3g}). No state feedback can "
                "stabilize it: check B (actuated joints) and the pose of the model"
            )
