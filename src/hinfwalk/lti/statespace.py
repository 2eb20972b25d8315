"""The state-space triple every stage passes around, and what follows from it alone.

:class:`StateSpace` is the closed loop of a design (continuous ``x' = A x + B w`` or,
for a sampled law, discrete ``x[k+1] = A x[k] + B w[k]``), ``z = C x + D w``.
:func:`steady_state` and :func:`settling_time` read a continuous one;
:func:`python_control` imports python-control for the converters of
:mod:`hinfwalk.interop` with an error that says what is missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hinfwalk.errors import InputError

__all__ = ["StateSpace", "check_system", "python_control", "settling_time", "steady_state"]


@dataclass(frozen=True)
class StateSpace:
    """Continuous state space ``x' = A x + B w``, ``z = C x + D w``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def to_dict(self) -> dict[str, list]:
        return {k: np.asarray(getattr(self, k)).tolist() for k in ("A", "B", "C", "D")}

    @classmethod
    def from_dict(cls, d: dict) -> StateSpace:
        return cls(*(np.asarray(d[k], dtype=float) for k in ("A", "B", "C", "D")))


def check_system(sys: StateSpace) -> tuple[np.ndarray, ...]:
    """``(A, B, C, D)`` of ``sys`` as float arrays, their shapes checked against each other.

    Raises
    ------
    InputError
        Naming the four shapes when they do not fit.
    """
    A, B, C, D = (np.asarray(getattr(sys, k), dtype=float) for k in "ABCD")
    nx = A.shape[0]
    if A.shape != (nx, nx) or B.shape[0] != nx or C.shape[1] != nx or D.shape != (
        C.shape[0], B.shape[1]
    ):
        raise InputError(
            f"inconsistent state space: A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}"
        )
    return A, B, C, D


def steady_state(sys: StateSpace, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Equilibrium of ``x' = A x + B w`` for constant ``w``: ``x = -A^{-1} B w``, ``z = C x + D w``.

    Raises
    ------
    InputError
        If ``A`` is singular (no unique steady state).
    """
    A, B, C, D = check_system(sys)
    w = np.asarray(w, dtype=float).ravel()
    try:
        x = -np.linalg.solve(A, B @ w)
    except np.linalg.LinAlgError:
        raise InputError("closed-loop A is singular: no unique steady state") from None
    return x, C @ x + D @ w


def settling_time(sys: StateSpace, tol: float = 1e-6) -> float:
    """Time for the slowest mode ``e^{Re(lambda_max) t}`` to decay by ``tol`` (inf if unstable)."""
    A = np.asarray(sys.A, dtype=float)
    slow = float(np.max(np.linalg.eigvals(A).real))
    if slow >= 0:
        return math.inf
    return math.log(1.0 / tol) / -slow


def python_control():
    """The ``control`` module (python-control), imported when a converter first runs.

    Raises
    ------
    InputError
        If python-control is not installed.
    """
    try:
        import control
    except ImportError:  # pragma: no cover - control is a dependency
        raise InputError(
            "python-control is not installed: pip install control (it is a dependency of "
            "hinfwalk; the installation looks incomplete)"
        ) from None
    return control
