"""Running the synthesis SDPs: solver choice, fallback, tolerances and status handling.

Every SDP of :mod:`hinfwalk.design` (and of the observer baseline) is solved with
:func:`solve_sdp`. It tries the solvers in order, maps CVXPY's statuses onto the
typed errors of :mod:`hinfwalk.errors` and returns an :class:`SdpOutcome` with
what the solver reported (its own solve time, iterations, CVXPY's count of scalar
decision variables, the list of solvers tried).

Status policy
-------------
``optimal``
    accepted.
``optimal_inaccurate``
    not accepted: the next solver of the list is tried; if none answers,
    :class:`~hinfwalk.errors.InaccurateSolutionError`.
``infeasible`` / ``infeasible_inaccurate``
    the next solver is tried; if none answers, :class:`~hinfwalk.errors.InfeasibleError`.
``unbounded`` / ``unbounded_inaccurate``
    :class:`~hinfwalk.errors.DesignError` (the objective can be decreased without
    limit; bound ``P`` or raise ``beta``).
solver exception or not installed
    next solver; then :class:`~hinfwalk.errors.SolverError`.
"""

from __future__ import annotations

import threading
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import cvxpy as cp

from hinfwalk.errors import (
    DesignError,
    InaccurateSolutionError,
    InfeasibleError,
    InputError,
    SolverError,
)

__all__ = [
    "DEFAULT_SOLVER",
    "KNOWN_SOLVERS",
    "SdpOutcome",
    "available_solvers",
    "count_variables",
    "solver_list",
    "solver_options",
    "solve_sdp",
    "sym",
]

#: Solver used when none is given: the interior-point method of
#: :mod:`hinfwalk.design.backends.native` for the problems stated as
#: :class:`~hinfwalk.design.problem.Problem` (the hinf / robust / observer designs);
#: problems built directly in CVXPY use :data:`CVXPY_DEFAULT`.
DEFAULT_SOLVER = "NATIVE"
#: Default of the SDPs that exist only as CVXPY problems.
CVXPY_DEFAULT = "CLARABEL"
#: Tolerances the designs ask of a solver when the user gives none (Clarabel at 1e-9
#: fails on problem (21) and the observer SDP (O5) on the flat quadruped; 1e-8 solves).
DESIGN_TOL: dict[str, float] = {"CLARABEL": 1e-8}
#: SDP-capable solvers hinfwalk knows how to tune.
KNOWN_SOLVERS = ("NATIVE", "CLARABEL", "SCS", "CVXOPT", "MOSEK")
#: The solvers reached through CVXPY.
CVXPY_SOLVERS = ("CLARABEL", "SCS", "CVXOPT", "MOSEK")


#: One CVXPY problem built and solved at a time (the observer's grid may run its points
#: in two threads; the native solver needs no lock).
_CVXPY_LOCK = threading.RLock()


def available_solvers() -> list[str]:
    """SDP-capable solvers installed (and, for MOSEK, licensed) here, in preference order."""
    import cvxpy as cp  # (imported where a CVXPY solver is asked for: ~1 s)

    installed = set(cp.installed_solvers()) | {"NATIVE"}
    out = [s for s in KNOWN_SOLVERS if s in installed]
    if "MOSEK" in out and not _mosek_licensed():
        out.remove("MOSEK")
    return out


def _mosek_licensed() -> bool:
    try:  # pragma: no cover - MOSEK is not installed in CI
        import mosek

        env = mosek.Env()
        env.checkoutlicense(mosek.feature.pts)
        return True
    except Exception:  # noqa: BLE001 - any failure means "not usable"
        return False


def solver_list(solver: str | Sequence[str] | None, default: str = DEFAULT_SOLVER) -> list[str]:
    """Normalise a solver argument to a list of upper-case names.

    Parameters
    ----------
    solver
        ``None`` (``default``, :data:`DEFAULT_SOLVER`), a name (``"native"`` or a CVXPY
        solver), a comma-separated string of names (``"native,CLARABEL"``) or a
        sequence of names, tried in order.

    Raises
    ------
    InputError
        If a name is not an SDP solver hinfwalk knows.
    """
    if solver is None:
        return [default]
    if isinstance(solver, str):
        names = [s.strip() for s in solver.split(",") if s.strip()]
    else:
        try:
            names = [str(s).strip() for s in solver]
        except TypeError:
            raise InputError(
                f"solver must be a name or a list of names, got {type(solver).__name__}"
            ) from None
    if not names:
        raise InputError("solver list is empty; give e.g. 'CLARABEL' or ['CLARABEL', 'SCS']")
    out = []
    for s in names:
        up = s.upper()
        if up not in KNOWN_SOLVERS:
            raise InputError(
                f"unknown SDP solver '{s}'; use one of {', '.join(KNOWN_SOLVERS)} "
                f"(installed here: {', '.join(available_solvers()) or 'none'})"
            )
        out.append(up)
    return out


def solver_options(name: str, tol: float | None, default_tol: dict[str, float] | None = None
                   ) -> dict[str, Any]:
    """Keyword arguments for ``problem.solve`` that set the solver's tolerances.

    ``tol`` sets the solver's gap and feasibility tolerances (absolute and relative
    alike); ``None`` keeps ``default_tol[name]`` if given (the hinf / robust designs ask
    1e-8 of Clarabel), else hinfwalk's defaults (1e-9 for Clarabel and MOSEK, 1e-7 for
    CVXOPT, whose KKT solver fails when asked for more, and for SCS, which is first
    order). Clarabel gets at most 150 iterations (the designs converge in 15-80; a
    failing solve then fails fast). (A static regularisation of 1e-7 instead of
    Clarabel's 1e-8 avoided some failures with huge inactive bounds but returned
    slightly infeasible LMIs, so it is not used.)
    """
    if tol is not None and not (np.isfinite(tol) and tol > 0):
        raise InputError(f"tol must be a positive finite number, got {tol!r}")
    if tol is None and default_tol and name in default_tol:
        tol = default_tol[name]
    if name == "CLARABEL":
        t = 1e-9 if tol is None else tol
        return {"tol_gap_abs": t, "tol_gap_rel": t, "tol_feas": t, "max_iter": 150}
    if name == "SCS":
        t = 1e-7 if tol is None else tol
        return {"eps_abs": t, "eps_rel": t, "max_iters": 200_000}
    if name == "CVXOPT":
        t = 1e-7 if tol is None else tol  # CVXOPT fails (KKT) when asked for 1e-9
        return {"abstol": t, "reltol": t, "feastol": t, "max_iters": 400}
    if name == "MOSEK":  # pragma: no cover
        t = 1e-9 if tol is None else tol
        return {
            "mosek_params": {
                "MSK_DPAR_INTPNT_CO_TOL_PFEAS": t,
                "MSK_DPAR_INTPNT_CO_TOL_DFEAS": t,
                "MSK_DPAR_INTPNT_CO_TOL_REL_GAP": t,
            }
        }
    return {}


def count_variables(problem: cp.Problem) -> int:
    """CVXPY's count of scalar decision variables, ``sum(v.size for v in problem.variables())``.

    A symmetric ``n x n`` variable counts ``n*n`` (CVXPY's ``size``), which is how the
    paper's Table 2 arrives at 62 for problem (14) with ``n = 6, m = 4``
    (36 + 24 + 1 + 1).
    """
    return int(sum(v.size for v in problem.variables()))


def sym(X: Any) -> Any:
    """``(X + X^T) / 2``: makes a CVXPY block matrix symbolically symmetric for ``>>``."""
    return (X + X.T) / 2


@dataclass
class SdpOutcome:
    """What :func:`solve_sdp` got.

    Attributes
    ----------
    name : str
        Solver whose answer is used.
    status : str
        CVXPY status (``"optimal"``).
    value : float
        Optimal objective value.
    solve_time_s : float
        The solver's own solve time (``problem.solver_stats.solve_time``; wall time of
        ``problem.solve`` when the solver reports none).
    wall_time_s : float
        Wall time of every ``problem.solve`` call made (all solvers tried).
    iterations : int or None
        ``problem.solver_stats.num_iters``.
    n_variables : int
        :func:`count_variables`.
    tried : list of str
        Every solver attempted, in order.
    messages : list of str
        One line per failed attempt.
    """

    name: str
    status: str
    value: float
    solve_time_s: float
    wall_time_s: float
    iterations: int | None
    n_variables: int
    tried: list[str] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)


def solve_sdp(
    problem: cp.Problem,
    solver: str | Sequence[str] | None = None,
    *,
    tol: float | None = None,
    what: str = "the synthesis SDP",
    hint_infeasible: str = "",
    verbose: bool = False,
    extra_options: dict[str, Any] | None = None,
    default_tol: dict[str, float] | None = None,
) -> SdpOutcome:
    """Solve ``problem`` with the first solver of ``solver`` that returns ``optimal``.

    Parameters
    ----------
    problem
        A CVXPY problem.
    solver
        See :func:`solver_list`; tried in order (fallback).
    tol
        Solver tolerance, see :func:`solver_options`.
    what
        Name of the problem, used in error messages.
    hint_infeasible
        Appended to the infeasibility message (what the user may change).
    verbose
        Passed to CVXPY.
    extra_options
        Further solver keyword arguments (override :func:`solver_options`).
    default_tol
        Per-solver tolerance used when ``tol`` is None (e.g. ``{"CLARABEL": 1e-8}``).

    Returns
    -------
    SdpOutcome

    Raises
    ------
    InfeasibleError
        Every solver that answered reported infeasibility.
    InaccurateSolutionError
        The best answer was ``optimal_inaccurate``.
    DesignError
        The problem is unbounded.
    SolverError
        No solver is installed or every solver failed.
    """
    import cvxpy as cp

    names = [n for n in solver_list(solver, CVXPY_DEFAULT)]
    if "NATIVE" in names:
        names = [n for n in names if n != "NATIVE"] or [CVXPY_DEFAULT]
    installed = set(available_solvers())
    tried: list[str] = []
    messages: list[str] = []
    statuses: list[str] = []
    wall = 0.0
    nvar = count_variables(problem)
    for name in names:
        tried.append(name)
        if name not in installed:
            messages.append(f"{name}: not installed (or not licensed)")
            statuses.append("not_installed")
            continue
        opts = solver_options(name, tol, default_tol)
        if extra_options:
            opts.update(extra_options)
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():  # the status is handled below
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                problem.solve(solver=name, verbose=verbose, **opts)
        except cp.error.SolverError as exc:
            wall += time.perf_counter() - t0
            messages.append(
                f"{name}: solver error: {str(exc).splitlines()[0] if str(exc) else exc!r}"
            )
            statuses.append("error")
            continue
        except Exception as exc:  # noqa: BLE001 - a solver crash must become a SolverError
            wall += time.perf_counter() - t0
            messages.append(f"{name}: {type(exc).__name__}: {exc}")
            statuses.append("error")
            continue
        dt = time.perf_counter() - t0
        wall += dt
        status = str(problem.status)
        statuses.append(status)
        if status == cp.OPTIMAL:
            stats = problem.solver_stats
            st = getattr(stats, "solve_time", None)
            return SdpOutcome(
                name=name,
                status=status,
                value=float(problem.value),
                solve_time_s=float(st) if st is not None else dt,
                wall_time_s=wall,
                iterations=(int(stats.num_iters) if stats.num_iters is not None else None),
                n_variables=nvar,
                tried=tried,
                messages=messages,
            )
        messages.append(f"{name}: status {status}")
    detail = "; ".join(messages)
    if any(s in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE) for s in statuses) and not any(
        s == cp.OPTIMAL_INACCURATE for s in statuses
    ):
        raise InfeasibleError(f"{what} is infeasible ({detail}). {hint_infeasible}".strip())
    if any(s in (cp.UNBOUNDED, cp.UNBOUNDED_INACCURATE) for s in statuses):
        raise DesignError(
            f"{what} is unbounded ({detail}): the objective decreases without limit; "
            "bound P (option p_max), raise beta, or lower alpha's counterpart -eta"
        )
    if any(s == cp.OPTIMAL_INACCURATE for s in statuses):
        raise InaccurateSolutionError(
            f"{what}: the solver's answer is inaccurate ({detail}); the result is not trusted. "
            "Try another solver (e.g. solver=['CLARABEL', 'CVXOPT', 'SCS']), loosen tol, or "
            "add a gain bound (max_gain) / conditioning bound (max_cond) to keep P well conditioned"
        )
    if all(s == "not_installed" for s in statuses):
        raise SolverError(
            f"{what}: solver(s) {', '.join(names)} not installed (or not licensed) here; "
            "installed: "
            f"{', '.join(sorted(installed)) or 'none'} (pip install clarabel scs cvxopt)"
        )
    raise SolverError(f"{what}: every solver failed ({detail}); try another solver")


def solve_problem(
    pb: Any,
    solver: str | Sequence[str] | None = None,
    *,
    tol: float | None = None,
    what: str | None = None,
    hint_infeasible: str = "",
    default_tol: dict[str, float] | None = None,
    warm: Any = None,
) -> tuple[SdpOutcome, dict[str, Any]]:
    """Solve a :class:`~hinfwalk.design.problem.Problem` with the first solver that answers.

    ``"NATIVE"`` (the default) is :func:`hinfwalk.design.backends.native.solve`; every
    other name goes through :func:`~hinfwalk.design.backends.cvxpy_backend.to_cvxpy`
    and :func:`solve_sdp` (same status policy). A native "infeasible" carries a
    certificate (a dual ``z`` with ``A^*(z) = 0``, ``<C0, z> < 0``) and is final: no
    further solver is tried. Returns the outcome and the variables' values.

    Raises
    ------
    InfeasibleError, InaccurateSolutionError, DesignError, SolverError
        As :func:`solve_sdp`.
    """
    from hinfwalk.design.backends import native

    what = what or pb.name
    # default: the native solver, and Clarabel should it end inaccurate or fail (not
    # when it proves infeasibility)
    names = solver_list(solver) if solver is not None else [DEFAULT_SOLVER, CVXPY_DEFAULT]
    tried: list[str] = []
    messages: list[str] = []
    wall = 0.0
    last: Exception | None = None
    last_native = None  # the native iterate of a failed solve (callers may rescale from it)
    inaccurate = False
    for name in names:
        tried.append(name)
        t0 = time.perf_counter()
        if name == "NATIVE":
            if tol is not None and not (np.isfinite(tol) and tol > 0):
                raise InputError(f"tol must be a positive finite number, got {tol!r}")
            kw = {} if tol is None else {"tol": tol, "tol_feas": max(tol, native.DEFAULT_TOL_FEAS)}
            try:
                res = native.solve(pb, warm=warm, **kw)
            except (np.linalg.LinAlgError, FloatingPointError, ValueError) as exc:
                wall += time.perf_counter() - t0
                messages.append(f"NATIVE: {type(exc).__name__}: {exc}")
                continue
            wall += time.perf_counter() - t0
            if res.status == "optimal":
                out = SdpOutcome(name="NATIVE", status="optimal", value=res.objective,
                                 solve_time_s=res.solve_time_s, wall_time_s=wall,
                                 iterations=res.iterations, n_variables=pb.n_scalar(),
                                 tried=tried, messages=messages)
                out.native = res  # type: ignore[attr-defined]
                return out, res.values
            if res.status == "infeasible":
                groups = ", ".join(res.infeasible_groups) or "brl"
                raise InfeasibleError(
                    f"{what} is infeasible (NATIVE: certificate of infeasibility on the "
                    f"constraints {groups}). {hint_infeasible}".strip())
            if res.status == "unbounded":
                raise DesignError(
                    f"{what} is unbounded (NATIVE): the objective decreases without limit; "
                    "bound P (option p_max) or raise beta")
            inaccurate = inaccurate or res.status == "optimal_inaccurate"
            last_native = res
            messages.append(f"NATIVE: status {res.status} after {res.iterations} iterations "
                            f"({res.message}; residuals primal {res.residuals.get('primal', 0):.1e}"
                            f", dual {res.residuals.get('dual', 0):.1e}, gap "
                            f"{res.residuals.get('gap_rel', 0):.1e})")
            continue
        # (CVXPY is imported only here: ~1 s a process the native designs never spend)
        from hinfwalk.design.backends.cvxpy_backend import to_cvxpy
        from hinfwalk.design.backends.cvxpy_backend import values as cp_values

        try:
            with _CVXPY_LOCK:  # (CVXPY's compilation is not documented thread-safe)
                prob, vs = to_cvxpy(pb)
                out = solve_sdp(prob, [name], tol=tol, what=what,
                                hint_infeasible=hint_infeasible, default_tol=default_tol)
        except InfeasibleError:
            raise
        except (InaccurateSolutionError, SolverError) as exc:
            wall += time.perf_counter() - t0
            messages.extend(exc.args[0:1])
            inaccurate = inaccurate or isinstance(exc, InaccurateSolutionError)
            last = exc
            continue
        wall += time.perf_counter() - t0
        out.tried = tried
        out.messages = messages + out.messages
        out.wall_time_s = wall
        out.n_variables = pb.n_scalar()
        return out, cp_values(vs)
    detail = "; ".join(messages)
    if last is not None and len(names) == 1:
        raise last
    if inaccurate:
        err: Exception = InaccurateSolutionError(
            f"{what}: the solver's answer is inaccurate ({detail}); the result is not trusted. "
            "Try another solver (e.g. solver=['native', 'CLARABEL']), loosen tol, or add a "
            "gain bound (max_gain) / conditioning bound (max_cond)")
    else:
        err = SolverError(f"{what}: every solver failed ({detail}); try another solver")
    err.native = last_native  # type: ignore[attr-defined]
    raise err
