"""The observer-based H-infinity baseline of reference [26], rebuilt (``method="observer"``).

Reference [26] of the paper (Robotics 2025, 14(5), 64) designs a Luenberger-type
observer of the constrained system together with the controller; the controller
compensates the *estimated* static states; the bilinear terms of the joint synthesis
are bounded with Young's relation, whose scalar is chosen by a grid search (one SDP
per grid point). Its text is not available here: this module rebuilds the method
from that description. The formulation and its derivation are in ``docs/observer.md``;
the short version:

* plant ``r' = A_r r + B u + A_rho rho_t``, ``rho_t = rho + d(t)`` (``rho`` constant,
  ``d`` the disturbance of Section 5), measurement ``y = r``, output ``z = C r``;
* only ``w = V_q^T rho`` (``q = rank A_rho``, ``V_q`` an orthonormal basis of the row
  space of ``A_rho``) acts on ``r``, and only ``w`` is observable; the observer
  estimates ``xi = [r; w]`` of ``xi' = A_a xi + B_a u``, ``A_a = [[A_r, A_w], [0, 0]]``,
  ``A_w = A_rho V_q``::

      xi_hat' = A_a xi_hat + B_a u + L (y - C_a xi_hat),    C_a = [I, 0];

  its estimate of the static states is ``rho_hat = V_q w_hat``;
* control ``u = K r_hat + K_w w_hat = K r_hat + K_rho rho_hat`` (``K_rho = K_w V_q^T``),
  with the compensation ``K_w = -B^+ A_w`` (least-squares cancellation of the static
  states' action, default) or ``K_w`` a decision variable;
* in the coordinates ``(r_hat, eps)``, ``eps = [r - r_hat; -w_hat]``, the closed loop is
  block triangular, ``rho_t`` enters only the observer error, and the only bilinear
  term of the Bounded-Real-Lemma inequality is the coupling ``L_r = S_r X^-1 Y``; it is
  bounded with Young's relation with a fixed scalar ``eps``, which makes the synthesis
  an LMI (O3); ``eps`` is chosen on a log grid.

With ``feedback="measured"`` (``u = K y + K_rho rho_hat``, y = r being measured) the
coupling is linear, LMI (O5) is exact and one SDP replaces the grid: a variant that
shows the grid is the price of feeding back ``r_hat``.

Each grid point's SDP is stated once as a :class:`~hinfwalk.design.problem.Problem`
(:func:`~hinfwalk.design.observer_problem.observer_problem`, with the LMI
:func:`~hinfwalk.design.observer_problem.observer_lmi_spec`, in
:mod:`hinfwalk.design.observer_problem`, whose names this module re-exports) and solved by
:func:`hinfwalk.design.sdp.solve_problem` (the native solver, Clarabel as fallback; the
points share their structure, so each native solve is warm-started from the previous
point's). :func:`~hinfwalk.design.observer_problem.observer_lmi` /
:func:`~hinfwalk.design.observer_problem.observer_lmi_measured` evaluate the same
description with numbers.

:func:`design_observer` runs the grid, keeps the best feasible point and returns a
:class:`~hinfwalk.design.types.Controller` whose closed loop (state
``[r; r_hat; w_hat]``, input ``rho_t``, output ``z``) and certificate are computed
on the returned gains. :func:`observer_closed_loop` builds that closed loop for any
gains.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hinfwalk.design import certificate as cert_mod
from hinfwalk.design.checks import check_stabilizable
from hinfwalk.design.checks import positive as _positive
from hinfwalk.design.lmi import Scaling
from hinfwalk.design.observer_problem import (  # noqa: F401 - re-exported
    RANK_RTOL,
    ObserverPlant,
    observer_lmi,
    observer_lmi_exact,
    observer_lmi_measured,
    observer_lmi_spec,
    observer_problem,
    pinv_compensation,
    static_basis,
    young_bound,
)
from hinfwalk.design.sdp import CVXPY_DEFAULT, DEFAULT_SOLVER, solve_problem, solver_list
from hinfwalk.design.spec import OBSERVER_MARGIN, ObserverOptions
from hinfwalk.design.types import Controller, SolverInfo, StateSpace
from hinfwalk.errors import (
    DesignError,
    InaccurateSolutionError,
    InfeasibleError,
    InputError,
    SolverError,
)
from hinfwalk.model.linear import ConstrainedLinearModel

__all__ = [
    "DEFAULT_EPS_GRID",
    "ObserverPoint",
    "design_observer",
    "observer_closed_loop",
    "observer_lmi",
    "observer_lmi_exact",
    "observer_lmi_measured",
    "observer_lmi_spec",
    "observer_problem",
    "pinv_compensation",
    "static_basis",
    "young_bound",
]

#: Default Young-scalar grid (scaled coordinates): 13 points, log-spaced over 10^-0.5..10^2.5.
DEFAULT_EPS_GRID: tuple[float, ...] = tuple(float(x) for x in np.logspace(-0.5, 2.5, 13))
#: Margin of the strict inequalities, in scaled coordinates (one value with the options'
#: default, :data:`hinfwalk.design.spec.OBSERVER_MARGIN`).
DEFAULT_MARGIN = OBSERVER_MARGIN
#: The former name of :class:`~hinfwalk.design.observer_problem.ObserverPlant`.
_Aug = ObserverPlant
# --------------------------------------------------------------------------- closed loop
def observer_closed_loop(
    model: ConstrainedLinearModel,
    K: np.ndarray,
    K_rho: np.ndarray,
    L: np.ndarray,
    *,
    basis: np.ndarray | None = None,
    feedback: str = "estimate",
) -> StateSpace:
    """Closed loop of the plant, the observer and ``u = K r_hat + K_rho rho_hat``.

    The true ``rho`` is constant; the observer estimates it. The input of the returned
    state space is ``rho_t = rho + d(t)`` (the static states plus the disturbance of
    Section 5, entering through ``A_rho``, as in the other designs), its output is
    ``z = C r``, and its state is ``[r; r_hat; w_hat]`` with ``w_hat = V_q^T rho_hat``
    (the observer's estimate of the static states in the orthonormal basis ``V_q`` of
    the row space of ``A_rho``, see :func:`static_basis`; ``rho_hat = V_q w_hat``).
    Start the simulation from ``r_hat(0) = 0, w_hat(0) = 0`` (no prior knowledge) and
    apply the constant ``rho`` as a step input.

    Why not ``rho_hat`` in ``R^s``: the part of ``rho`` in the null space of
    ``A_rho`` never affects ``r`` and cannot be observed; carrying it would add
    ``s - q`` eigenvalues at 0 (uncontrollable and unobservable), which is harmless in
    a simulation but makes the closed loop's ``A`` singular.

    Parameters
    ----------
    model
        The constrained linear model (``A_r, B, A_rho, C``).
    K : (m, n)
        Gain on ``r_hat`` (or on the measured ``r`` with ``feedback="measured"``).
    K_rho : (m, s)
        Compensation gain on ``rho_hat``.
    L : (n + s, n)
        Observer gain of ``[r_hat; rho_hat]``: ``r_hat' = A_r r_hat + A_rho rho_hat +
        B u + L[:n] (y - r_hat)``, ``rho_hat' = L[n:] (y - r_hat)``. Its ``rho`` rows must
        lie in the row space of ``A_rho`` (``L[n:] = V_q L_w``), as the gains returned by
        :func:`design_observer` do; other components cannot be estimated and would be
        dropped, so they raise.
    basis : (s, q), optional
        ``V_q``; default :func:`static_basis` of ``A_rho``.
    feedback : {"estimate", "measured"}
        ``u = K r_hat + ...`` (the observer-based controller, default) or
        ``u = K y + ...``.

    Returns
    -------
    StateSpace
        ``A`` (2n+q, 2n+q), ``B`` (2n+q, s), ``C`` (p, 2n+q), ``D = 0``.

    Raises
    ------
    InputError
        Wrong shapes, non-finite entries, or ``L[n:]`` outside the row space of ``A_rho``.
    """
    A_r = np.asarray(model.A_r, dtype=float)
    B = np.asarray(model.B, dtype=float)
    A_rho = np.asarray(model.A_rho, dtype=float)
    C = np.asarray(model.C, dtype=float)
    n, m = B.shape
    s = A_rho.shape[1]
    K = _check(K, "K", (m, n))
    K_rho = _check(K_rho, "K_rho", (m, s))
    L = _check(L, "L", (n + s, n))
    V = static_basis(A_rho) if basis is None else _check(basis, "basis", (s, None))
    q = V.shape[1]
    L_rho = L[n:]
    L_w = V.T @ L_rho
    scale = max(1.0, float(np.linalg.norm(L_rho)))
    if np.linalg.norm(L_rho - V @ L_w) > 1e-8 * scale:
        raise InputError(
            "L[n:] (the static-state rows of the observer gain) must lie in the row space "
            "of A_rho (L[n:] = V_q L_w): the part of rho in the null space of A_rho cannot "
            "be observed from y = r"
        )
    if feedback not in ("estimate", "measured"):
        raise InputError(f"feedback must be 'estimate' or 'measured', got {feedback!r}")
    L_r = L[:n]
    A_w = A_rho @ V
    K_w = K_rho @ V
    # u = Kr r + Kh r_hat + K_w w_hat
    Kr, Kh = (np.zeros_like(K), K) if feedback == "estimate" else (K, np.zeros_like(K))
    A = np.block([
        [A_r + B @ Kr, B @ Kh, B @ K_w],
        [L_r + B @ Kr, A_r + B @ Kh - L_r, A_w + B @ K_w],
        [L_w, -L_w, np.zeros((q, q))],
    ])
    Bcl = np.vstack([A_rho, np.zeros((n + q, s))])
    Ccl = np.hstack([C, np.zeros((C.shape[0], n + q))])
    return StateSpace(A, Bcl, Ccl, np.zeros((C.shape[0], s)))


def _check(value: Any, name: str, shape: tuple[int | None, int | None]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a numeric matrix of shape {shape}") from None
    bad = arr.ndim != 2 or any(
        e is not None and g != e for g, e in zip(arr.shape, shape, strict=True)
    )
    if bad:
        raise InputError(f"{name} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} contains NaN or Inf")
    return arr


# --------------------------------------------------------------------------- one grid point
@dataclass
class ObserverPoint:
    """One grid point's SDP: Young's scalar, status and (when solved) its variables."""

    eps: float
    status: str
    gamma: float | None = None
    solve_time_s: float = 0.0
    iterations: int | None = None
    solver: str | None = None
    message: str = ""
    values: dict[str, np.ndarray] | None = None

    def summary(self) -> dict[str, Any]:
        return {
            "eps": None if math.isnan(self.eps) else self.eps,
            "status": self.status,
            "gamma": self.gamma,
            "solve_time_s": self.solve_time_s,
            "iterations": self.iterations,
            "solver": self.solver,
            "message": self.message,
        }


def _solve_point(aug: ObserverPlant, eps: float, *, alpha, beta, compensation, margin, solver, tol,
                 decay: float = 0.0, max_cond: float | None = None,
                 feedback: str = "estimate", warm: Any = None
                 ) -> tuple[ObserverPoint, int, Any]:
    """Solve one grid point's :func:`observer_problem`; returns the point, the CVXPY count
    of scalar variables and the native solution (for the next point's warm start)."""
    pb = observer_problem(aug, None if feedback == "measured" else eps, alpha=alpha,
                          beta=beta, compensation=compensation, margin=margin, decay=decay,
                          max_cond=max_cond, feedback=feedback)
    nvar = pb.n_scalar()
    t0 = time.perf_counter()
    try:
        out, vals = solve_problem(pb, solver, tol=tol, what=pb.name, warm=warm)
    except (InfeasibleError, InaccurateSolutionError, SolverError, DesignError) as exc:
        status = ("infeasible" if isinstance(exc, InfeasibleError) else
                  "inaccurate" if isinstance(exc, InaccurateSolutionError) else
                  "solver_error" if isinstance(exc, SolverError) else "unbounded")
        # no SdpOutcome on failure: the wall time of the attempts
        return (ObserverPoint(eps, status, message=str(exc),
                              solve_time_s=time.perf_counter() - t0), nvar, None)
    vals = {k: np.asarray(v, dtype=float) for k, v in vals.items()}
    if compensation != "design":
        vals["K_w"] = pinv_compensation(aug)
    for k in ("P", "X"):
        vals[k] = (vals[k] + vals[k].T) / 2
    pt = ObserverPoint(eps, out.status, gamma=float(vals["gamma"]), solve_time_s=out.solve_time_s,
                       iterations=out.iterations, solver=out.name, values=vals)
    if len(out.tried) > 1:
        pt.message = "; ".join(out.messages)
    return pt, nvar, getattr(out, "native", None)


# --------------------------------------------------------------------------- the design
def _eps_grid(eps_grid: Any) -> list[float]:
    if eps_grid is None:
        return list(DEFAULT_EPS_GRID)
    try:
        arr = np.atleast_1d(np.asarray(eps_grid, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise InputError(f"eps_grid must be a list of positive numbers, got {eps_grid!r}") from None
    if arr.size == 0:
        raise InputError("eps_grid is empty; give at least one positive Young scalar")
    if arr.size > 200:
        raise InputError(f"eps_grid has {arr.size} points; at most 200 (one SDP each)")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InputError(f"eps_grid must hold positive finite numbers, got {arr.tolist()}")
    return [float(x) for x in arr]


#: The option names of the design (the fields of :class:`~hinfwalk.design.spec.ObserverOptions`).
_KNOWN_OPTIONS = set(ObserverOptions.names())


def _grid_workers(value: Any, n_points: int, solver: Sequence[str]) -> int:
    """How many warm-start chains the grid runs in parallel (``grid_workers``)."""
    if value == "auto":
        from hinfwalk.design.backends.native import kernel

        # two chains where there are two cores and the compiled native iteration (which
        # releases the GIL) answers first; else the one chain of the paper's method
        return 2 if ((os.cpu_count() or 1) >= 2 and n_points >= 4 and kernel.AVAILABLE
                     and list(solver)[:1] == [DEFAULT_SOLVER]) else 1
    if value not in (1, 2) or isinstance(value, bool):
        raise InputError(f"grid_workers must be 1, 2 or 'auto', got {value!r}")
    return int(value)


def _run_chain(eps_list: Sequence[float], solve_one, warm_start: bool) -> list:
    """Solve the grid points in turn, each native solve warm-started from the last
    solution (``warm_start``); returns ``[(point, n_variables), ...]``."""
    out = []
    warm = None
    for eps in eps_list:
        pt, nvar, nat = solve_one(eps, warm if warm_start else None)
        warm = nat if nat is not None else warm
        out.append((pt, nvar))
    return out


def design_observer(
    model: ConstrainedLinearModel,
    *,
    alpha: float | None = None,
    beta: float | None = None,
    solver: str | Sequence[str] | None = None,
    eps_grid: Sequence[float] | None = None,
    **options: Any,
) -> Controller:
    """Observer-based H-infinity design of [26], rebuilt: LMI (O3) on a grid of Young scalars.

    Parameters
    ----------
    model
        The constrained linear model; ``y = r`` is measured, ``z = C r`` is the output.
    alpha, beta
        Weights of the objective ``alpha gamma + beta (||U||_F^2 + ||Y||_F^2) - eta``
        (scaled coordinates, see ``docs/observer.md``); defaults 1 and 1e-3.
    solver
        SDP solver name or list (fallback), see :func:`hinfwalk.design.sdp.solve_problem`.
        Default: the native solver, Clarabel (through the same problem description) when
        it fails or ends inaccurate (and CVXOPT after both for ``feedback="measured"``).
    eps_grid
        Young scalars (scaled coordinates) to try, one SDP each; default
        :data:`DEFAULT_EPS_GRID` (13 points, 0.32..316).
    **options
        ``tol`` (solver tolerance), ``decay_rate`` (guaranteed decay rate of the closed
        loop including the observer, rad/s, default 1.0; 0 for none), ``max_cond``
        (``cond(P), cond(X) <= max_cond``, default 1e4; ``None`` for none),
        ``compensation`` (``"pinv"``: ``K_w = -B^+ A_w``, default; ``"design"``: ``K_w``
        a decision variable), ``margin`` (strictness, default 1e-7), ``rtol``
        (certificate tolerance), ``scale`` (default True), ``feedback``
        (``"estimate"``: ``u = K r_hat + K_rho rho_hat``, the observer-based controller
        of [26], default; ``"measured"``: ``u = K y + K_rho rho_hat``, whose LMI (O5) has
        no bilinear term, so one SDP is solved and ``eps_grid`` is ignored),
        ``balance`` (default False: balance ``A_r`` in the scaling of
        :meth:`~hinfwalk.design.scaling.Scaling.for_model`; the weights, ``max_cond`` and
        ``eps`` are stated in the scaled coordinates, so this changes the problem, see
        ``docs/observer.md``), ``grid_warm_start`` (default True: each grid point's native
        solve starts from the previous point's solution), ``grid_workers`` (``"auto"``,
        default: 2 where there are two cores and the native solver is asked first, else
        1; 2 runs the grid as two warm-start chains in two threads, the first half
        upwards and the second half downwards from its largest eps: the same points,
        each solved to the solver's tolerance, so the same winner; its timing is in
        ``docs/observer.md``).

    Returns
    -------
    Controller
        ``method="observer"``; ``K`` the gain on ``r_hat``; ``gamma`` the bound of the
        winning grid point (original units); ``closed_loop`` from ``rho_t`` to ``z`` with
        state ``[r; r_hat; w_hat]`` (:func:`observer_closed_loop`); ``extra`` with
        ``K_rho``, ``L``, ``eps_grid``, ``grid`` (every point's eps, status, gamma),
        ``eps_best`` and the reduced quantities; ``solver.solve_time_s`` is the sum of the
        solver times over the whole grid, ``solver.n_solves`` the grid size.

    Raises
    ------
    InputError
        Bad arguments (weights, grid, options), or ``A_rho = 0`` (nothing to estimate).
    NotStabilizableError
        ``(A_r, B)`` is not stabilizable.
    InfeasibleError
        No grid point is feasible.
    SolverError
        The solver failed at every grid point (and none was infeasible).
    CertificateError
        No solved grid point passes the certificate on its returned gains.
    """
    t0 = time.perf_counter()

    if not isinstance(model, ConstrainedLinearModel):
        raise InputError(
            f"model must be a ConstrainedLinearModel (see hinfwalk.load_model), got "
            f"{type(model).__name__}"
        )
    opts = ObserverOptions.from_options(**options)  # (every value checked there)
    a_w = 1.0 if alpha is None else _positive(alpha, "alpha")
    b_w = 1e-3 if beta is None else _positive(beta, "beta", allow_zero=True)
    grid = _eps_grid(eps_grid)
    tol, decay, max_cond = opts.tol, opts.decay_rate, opts.max_cond
    compensation, margin, rtol, scale = opts.compensation, opts.margin, opts.rtol, opts.scale
    feedback, balance = opts.feedback, opts.balance
    warm_start, workers_opt = opts.grid_warm_start, opts.grid_workers
    # validates the name(s) early; default: the native solver, Clarabel as fallback
    # (through the same problem description, hinfwalk.design.sdp.solve_problem)
    names = (solver_list(solver) if solver is not None
             else [DEFAULT_SOLVER, CVXPY_DEFAULT])
    if feedback == "measured":
        grid = [math.nan]  # (O5) is exact: no Young scalar, one SDP
        if solver is None:
            # on the flat quadruped Clarabel ends (O5) "inaccurate" at every tolerance
            # tried (1e-8, 1e-9); CVXOPT solves it: fall back to it
            names = [DEFAULT_SOLVER, CVXPY_DEFAULT, "CVXOPT"]
    solver = names
    workers = _grid_workers(workers_opt, len(grid), solver)

    A_r = np.asarray(model.A_r, dtype=float)
    B = np.asarray(model.B, dtype=float)
    A_rho = np.asarray(model.A_rho, dtype=float)
    C = np.asarray(model.C, dtype=float)
    n, m = B.shape
    check_stabilizable(A_r, B)
    # the problem (its weights, max_cond and the eps grid) is stated in these scaled
    # coordinates, so the scaling is part of its definition (docs/observer.md, Section 5)
    sc = (Scaling.for_model(A_r, B, A_rho, C, balance=balance) if scale
          else Scaling.identity(n, m))
    As, Bs, Rs, Cs, _ = sc.scale_data(A_r, B, A_rho, C)
    # basis of the original A_rho's row space (the same as the scaled one's: A_rho~ is
    # A_rho times an invertible matrix on the left), so that observer_closed_loop(model,
    # K, K_rho, L) rebuilds the very same realization without being given the basis
    V = static_basis(A_rho)
    q = V.shape[1]
    if q == 0:
        raise InputError(
            "A_rho is zero: the model has no static states acting on r, so there is nothing "
            "for the observer to estimate; use method 'hinf' or 'clqr'"
        )
    aug = ObserverPlant.build(As, Bs, Rs, Cs, V)
    decay_s = decay * sc.tau  # eigenvalues scale with tau

    def solve_one(eps, warm):
        return _solve_point(aug, eps, alpha=a_w, beta=b_w, compensation=compensation,
                            margin=margin, solver=solver, tol=tol, decay=decay_s,
                            max_cond=max_cond, feedback=feedback, warm=warm)

    # the grid points share variables and LMIs: each native solve is warm-started from
    # its neighbour's solution, along one chain or two (two threads: the compiled native
    # iteration releases the GIL; one BLAS thread each, so that the two do not wait on
    # each other's BLAS threads)
    if workers == 1:
        results = _run_chain(grid, solve_one, warm_start)
    else:
        from concurrent.futures import ThreadPoolExecutor

        from hinfwalk.design.backends.native import one_blas_thread

        half = (len(grid) + 1) // 2
        chains = [grid[:half], grid[half:][::-1]]
        # (set here, for both threads: inside, each solve's own one_blas_thread finds
        # one thread configured and leaves it)
        with one_blas_thread(), ThreadPoolExecutor(2) as ex:
            up, down = ex.map(lambda ch: _run_chain(ch, solve_one, warm_start), chains)
        results = up + down[::-1]
    points: list[ObserverPoint] = [pt for pt, _ in results]
    nvar = results[-1][1]

    solved = sorted((p for p in points if p.values is not None), key=lambda p: p.gamma)
    if not solved:
        detail = "; ".join(f"eps={p.eps:.3g}: {p.status}" for p in points)
        if any(p.status == "infeasible" for p in points):
            raise InfeasibleError(
                f"observer design: the SDP (O3) is infeasible at every grid point ({detail}). "
                "Widen eps_grid, lower decay_rate, or raise max_cond"
            )
        raise SolverError(
            f"observer design: no grid point was solved ({detail}; first message: "
            f"{points[0].message}). Try another solver, a wider eps_grid, a lower decay_rate "
            "or a larger max_cond"
        )

    winner = None
    for pt in solved:
        res = _finish(model, sc, aug, pt, rtol=rtol, decay=decay, feedback=feedback)
        if res["certificate"].valid:
            winner = (pt, res)
            break
        pt.status = "certificate_failed"
        pt.message = "; ".join(res["certificate"].extra.get("checks_failed", []))
    if winner is None:
        pt, res = solved[0], _finish(model, sc, aug, solved[0], rtol=rtol, decay=decay,
                                     feedback=feedback)
        cert_mod.require_valid(
            res["certificate"], "observer",
            hint="No grid point passed. Try a tighter tol, another solver or a lower max_cond.",
        )
        raise AssertionError("unreachable")  # pragma: no cover
    pt, res = winner
    tried: list[str] = []
    for p in points:
        if p.solver and p.solver not in tried:
            tried.append(p.solver)
    for name in names:
        if name not in tried:
            tried.append(name)
    info = SolverInfo(
        name=pt.solver or "", status=str(pt.status),
        solve_time_s=float(sum(p.solve_time_s for p in points)),
        wall_time_s=time.perf_counter() - t0, iterations=pt.iterations, n_variables=int(nvar),
        tried=tried, messages=[f"eps={p.eps:.4g}: {p.status}: {p.message}" for p in points
                               if p.status != "optimal"],
        n_solves=len(points),
    )
    extra = dict(res["extra"])
    extra.update({
        "eps_grid": [] if feedback == "measured" else grid,
        "grid": [p.summary() | {"gamma": (None if p.gamma is None else
                                          float(sc.gamma_orig(p.gamma)))} for p in points],
        "eps_best": None if feedback == "measured" else pt.eps,
        "gamma_scaled": pt.gamma,
        "scaling": sc.to_dict(),
    })
    opts = {"tol": tol, "decay_rate": decay, "max_cond": max_cond, "compensation": compensation,
            "margin": margin, "scale": scale, "feedback": feedback, "balance": balance,
            "grid_warm_start": warm_start, "grid_workers": workers}
    return Controller(
        method="observer", K=res["K"], gamma=res["gamma"], alpha=a_w, beta=b_w,
        closed_loop=res["closed_loop"], certificate=res["certificate"], solver=info,
        model_name=model.name, options=opts, extra=extra,
    )


def _finish(model: ConstrainedLinearModel, sc: Scaling, aug: ObserverPlant, pt: ObserverPoint, *,
            rtol: float, decay: float, feedback: str = "estimate") -> dict[str, Any]:
    """Map one solved point back to the original coordinates and certify it."""
    v = pt.values
    assert v is not None
    n = aug.n
    T, S, tau, a = sc.T, sc.S, sc.tau, sc.a
    V = aug.V
    Ks = np.linalg.solve(v["P"], v["U"].T).T  # K~ = U~ P~^-1
    Ls = np.linalg.solve(v["X"], v["Y"])  # L~ = X~^-1 Y~
    Kws = np.asarray(v["K_w"], dtype=float)
    # back to the original coordinates (docs/observer.md, "Scaling")
    K = S[:, None] * Ks / T[None, :]
    K_w = S[:, None] * Kws / a
    L_r = (T[:, None] * Ls[:n] / T[None, :]) / tau
    L_w = a * Ls[n:] / T[None, :] / tau
    K_rho = K_w @ V.T
    L = np.vstack([L_r, V @ L_w])
    gamma = float(sc.gamma_orig(pt.gamma))
    cl = observer_closed_loop(model, K, K_rho, L, basis=V, feedback=feedback)
    if feedback == "measured":
        M3 = np.asarray(observer_lmi_measured(aug, v["P"], v["U"], v["X"], v["Y"], Kws,
                                              pt.gamma, decay * tau))
        M2 = np.asarray(observer_lmi_measured(aug, v["P"], v["U"], v["X"], v["Y"], Kws,
                                              pt.gamma))
    else:
        M3 = np.asarray(observer_lmi(aug, v["P"], v["U"], v["X"], v["Y"], Kws, pt.gamma,
                                     pt.eps, decay * tau))
        M2 = observer_lmi_exact(aug, v["P"], v["U"], v["X"], v["Y"], Kws, pt.gamma)
    Pinv = np.linalg.inv(v["P"])
    Lyap = np.block([[Pinv, np.zeros((n, aug.q + n))],
                     [np.zeros((n + aug.q, n)), v["X"]]])
    try:
        dc = -cl.C @ np.linalg.solve(cl.A, cl.B)
        dc_norm = float(np.linalg.norm(dc, 2))
    except np.linalg.LinAlgError:
        dc_norm = math.inf
    eig = np.linalg.eigvals(cl.A)
    extra_cert = {
        "lmi_margin_exact_brl": float(np.max(np.linalg.eigvalsh((M2 + M2.T) / 2))),
        "cond_P_controller": float(np.linalg.cond(v["P"])),
        "cond_X_observer": float(np.linalg.cond(v["X"])),
        "decay_rate_required": decay,
        "decay_rate_achieved": float(-np.max(eig.real)),
        "dc_gain_norm": dc_norm,
        "lmi_coordinates": "scaled",
        "young_eps": None if math.isnan(pt.eps) else pt.eps,
        **cert_mod.gain_checks(K),
        "observer_gain_norm_2": float(np.linalg.norm(L, 2)),
        "compensation_gain_norm_2": float(np.linalg.norm(K_rho, 2)),
    }
    cert = cert_mod.certify(cl, gamma, lmi_value=M3, P=Lyap, rtol=rtol, extra=extra_cert)
    extra = {
        "K_rho": K_rho, "L": L, "K_w": K_w, "L_r": L_r, "L_w": L_w, "static_basis": V,
        "n_static_estimated": aug.q, "state": "[r; r_hat; w_hat], rho_hat = static_basis @ w_hat",
        "input": "rho_t = rho + d(t) (through A_rho)",
    }
    return {"K": K, "gamma": gamma, "closed_loop": cl, "certificate": cert, "extra": extra}
