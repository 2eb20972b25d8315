"""Typed exceptions of hinfwalk.

Every error a user can cause or meet ends in one of these, with a message that
says what went wrong and what to change.
"""

from __future__ import annotations


class HinfwalkError(Exception):
    """Base class of every hinfwalk error."""


class ModelFormatError(HinfwalkError, ValueError):
    """A model file or model matrices are malformed (missing field, wrong shape, NaN)."""


class InputError(HinfwalkError, ValueError):
    """An argument is invalid (wrong shape, NaN/Inf, out of range)."""


class RobotError(HinfwalkError, ValueError):
    """A robot description or pose cannot be used (unknown frame, unreachable pose)."""


class DesignError(HinfwalkError):
    """Base class of the errors of a controller synthesis."""


class NotStabilizableError(DesignError):
    """The pair (A_r, B) is not stabilizable: no state feedback can stabilize it."""


class InfeasibleError(DesignError):
    """The synthesis SDP is infeasible (or a bound is too tight to be met)."""


class BoundInfeasibleError(InfeasibleError):
    """No design meets a bound as asked; a bisection on the bound found where one does.

    Attributes
    ----------
    bound : str
        The option's name (``"max_gain"``).
    asked : float
        The value asked.
    feasible_at : float
        A value of the bound at which the design succeeded (verified by that design).
    failed_at : float
        The largest value tried at which it failed (``asked`` or above).
    feasible_options : dict
        The design options at which it succeeded (``{bound: feasible_at}`` for one bound;
        several where bounds were relaxed together, ``bound`` then names the factor).
    """

    def __init__(self, message: str, *, bound: str, asked: float, feasible_at: float,
                 failed_at: float, feasible_options: dict | None = None) -> None:
        super().__init__(message)
        self.bound = bound
        self.asked = float(asked)
        self.feasible_at = float(feasible_at)
        self.failed_at = float(failed_at)
        self.feasible_options = (dict(feasible_options) if feasible_options is not None
                                 else {bound: float(feasible_at)})


class SolverError(DesignError):
    """The SDP solver failed, or is not installed."""


class InaccurateSolutionError(SolverError):
    """The solver returned an 'inaccurate' status; the result is not trusted."""


class CertificateError(DesignError):
    """The returned gain failed its a-posteriori certificate (unstable, or norm above bound)."""
