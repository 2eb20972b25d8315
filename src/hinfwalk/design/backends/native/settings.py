"""The native solver's settings: the options of one solve, validated once
(:class:`Settings`), and the constants of the iteration (tolerances, limits, the switches
of its large-problem paths). docs/solver.md ("The native solver", "Large problems")
gives the measurements behind each value."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

__all__ = [
    "Settings",
    "DEFAULT_TOL",
    "DEFAULT_TOL_FEAS",
    "DEFAULT_MAX_ITER",
    "ENGINES",
    "ACCEPT_GAP",
    "ACCEPT_FEAS",
    "REDUCED_TOL",
    "TOL_INFEAS",
    "QR_SIZE",
    "Z0_LARGE",
    "Z0_LARGE_N",
    "BATCHED_N",
    "SCHUR_ROWS",
    "STALL",
    "STEP",
    "REFINE",
    "REFINE_BELOW",
    "CORRECTORS",
    "CORR_LO",
    "CORR_HI",
    "CORR_TRIAL",
    "CORR_ADD",
    "CORR_GAIN",
    "MIXED_ABOVE",
    "MIXED_RTOL",
    "MIXED_MIN_STEP",
    "MIXED_FALL",
]

#: Target of the relative (or absolute) duality gap.
DEFAULT_TOL = 1e-8
#: Target of the relative primal and dual residuals.
DEFAULT_TOL_FEAS = 1e-7
#: Iteration limit.
DEFAULT_MAX_ITER = 100
#: The iterations :func:`~hinfwalk.design.backends.native.solve` can run (``"auto"``: the
#: compiled one where it is loaded and the problem within its size rule).
ENGINES = ("auto", "python", "compiled")
#: When the iteration stalls before the targets (the dual residual stops near 1e-7),
#: the best iterate is still "optimal" if its gap is within ACCEPT_GAP and its
#: residuals within ACCEPT_FEAS.
ACCEPT_GAP = 1e-7
ACCEPT_FEAS = 1e-6
#: An iterate that stalls within this is reported ``"optimal_inaccurate"``.
REDUCED_TOL = 1e-5
#: Relative size of ``A^*(z)`` against ``-<C0, z>`` at which a dual ray is accepted as a
#: certificate of infeasibility: it excludes every feasible point of norm below 1e4
#: (scaled units; the designs have ||x|| = O(1..100)). Where only the margins of the
#: strict inequalities make a problem infeasible, the ratio stalls near 1e-4..1e-5.
TOL_INFEAS = 1e-4
#: Largest ``N * sum d_j^2`` (scaled-operator entries) solved through QR.
QR_SIZE = 4_000_000
#: Cold start ``x = 0, s_j = I, z_j = z0 I, tau = kappa = 1`` (:func:`cold_scale`):
#: ``z0`` the problem's ``start_scale`` where it has one (problems (14) / (21): 100, see
#: :data:`~hinfwalk.design.problem.BRL_START_SCALE`), else ``Z0_LARGE`` for problems of
#: at least ``Z0_LARGE_N`` coordinates, else 1: in the normalized units of the designs
#: (:class:`~hinfwalk.design.scaling.Scaling`) the optimal multipliers of the LMIs are
#: large, and a start near them saves iterations. The sampled-loop and observer
#: problems, small, keep ``z0 = 1``.
Z0_LARGE = 100.0
Z0_LARGE_N = 1000
#: From this many coordinates on, the Schur complement is formed by
#: :meth:`Compiled.schur_batched` into one reused buffer (upper triangle only) and
#: factored in place (LAPACK ``potrf``); below, :meth:`Compiled.schur` and
#: ``cho_factor`` (both give M to rounding; the small problems keep the rounding of
#: their tests and of the compiled kernel).
BATCHED_N = 1000
#: Rows of a Schur block computed at once (so that the ``rows x r c`` intermediate of
#: :func:`_group_block` stays in cache).
SCHUR_ROWS = 64
#: Iterations without a better iterate after which the solve stops.
STALL = 4
#: Fraction of the step to the boundary of the cone taken.
STEP = 0.99
#: Steps of iterative refinement of each Newton solve (on the whole system).
REFINE = 1
#: ... applied once the residuals are below this (or while kappa > tau, heading for a
#: certificate of infeasibility).
REFINE_BELOW = 1e-5
#: Large problems (``BATCHED_N`` coordinates and more): up to this many centrality
#: correctors per iteration (Gondzio's multiple centrality correctors; each one a solve
#: with the factored Schur complement, a few percent of its factorization). A corrector
#: aims the trial point ``alpha~ = min(1, CORR_TRIAL alpha + CORR_ADD)`` at eigenvalues
#: in ``[CORR_LO, CORR_HI] sigma mu`` and is kept if it lengthens the step by the factor
#: CORR_GAIN. The small problems, whose factorization is not the main cost of an
#: iteration, do not use them (their compiled iteration has none).
CORRECTORS = 5
CORR_LO, CORR_HI = 0.5, 2.0
CORR_TRIAL, CORR_ADD = 1.3, 0.1
CORR_GAIN = 1.01

#: Large problems factor the Schur complement in single precision (spotrf: about half
#: the time of dpotrf) while the iterate is far from the optimum, i.e. while its primal
#: or dual residual exceeds MIXED_ABOVE. The residuals, the scaling and the step are
#: still computed in double precision; only the Newton direction comes from the single
#: factor, and the first solve of every such iteration is checked against the double
#: matrix: where its relative residual exceeds MIXED_RTOL (or spotrf fails), the
#: iteration is refactored in double and every later one stays there.
#: ``MIXED_ABOVE = 0`` disables it.
MIXED_ABOVE = 1e-3
MIXED_RTOL = 1e-4
#: A single-precision direction whose step is shorter than this is not taken: the
#: iteration is redone in double precision.
MIXED_MIN_STEP = 0.1
#: A step ``a`` along an exact direction lowers the dual residual to
#: ``(1 - a (1 - sigma)) rx``; after a single-precision one at least this fraction of
#: that fall is due, else the later iterations are in double precision (None: no such
#: test). It ends the single-precision phase where the iterate heads for a certificate of
#: infeasibility (the residuals normalized by tau stay large there, and single precision
#: stalls ||A^* z||).
MIXED_FALL: float | None = 0.5


def _positive(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite positive number, got {value!r}")


def _count(name: str, value: object) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {value!r}")


@dataclass(frozen=True)
class Settings:
    """The options of one solve of :func:`~hinfwalk.design.backends.native.solve`,
    checked when made (a bad value raises :class:`ValueError` naming it).

    Attributes
    ----------
    tol : float
        Relative (or absolute) gap at which to stop.
    tol_feas : float
        Relative primal and dual residuals at which to stop.
    max_iter : int
        Iteration limit.
    qr_size : int or None
        Largest ``N * sum d_j^2`` solved through a QR factorization of the scaled
        operator where the Cholesky factorization of the Schur complement fails (None:
        :data:`QR_SIZE`; 0 disables it).
    engine : str or None
        ``"auto"``, ``"python"`` or ``"compiled"`` (None: the environment variable
        ``HINFWALK_NATIVE_ENGINE``, else ``"auto"``).
    verbose : bool
        Print one line per iteration (the numpy iteration).
    correctors : int or None
        The most centrality correctors per iteration (None: the problem's
        :attr:`~hinfwalk.design.problem.Problem.correctors`, else :data:`CORRECTORS` on
        problems of at least :data:`BATCHED_N` coordinates and none below; both engines
        run them).
    """

    tol: float = DEFAULT_TOL
    tol_feas: float = DEFAULT_TOL_FEAS
    max_iter: int = DEFAULT_MAX_ITER
    qr_size: int | None = None
    engine: str | None = None
    verbose: bool = False
    correctors: int | None = None

    def __post_init__(self) -> None:
        _positive("tol", self.tol)
        _positive("tol_feas", self.tol_feas)
        _count("max_iter", self.max_iter)
        if self.qr_size is not None:
            _count("qr_size", self.qr_size)
        if self.engine is not None and self.engine not in ENGINES:
            raise ValueError(f"engine must be 'auto', 'python' or 'compiled', got {self.engine!r}")
        if self.correctors is not None:
            _count("correctors", self.correctors)
        if not isinstance(self.verbose, bool):
            raise ValueError(f"verbose must be True or False, got {self.verbose!r}")
