"""Bounded-Real-Lemma bound of a fixed closed loop (Section 4.3 of the paper).

For a fixed gain ``K`` the closed loop ``x' = A x + B w``, ``z = C x + D w``
(``A = A_r + B_u K``, ``B = A_rho``) has ``||G||_inf < gamma`` iff there is
``X > 0`` with (the analysis form of (13))::

    [ A^T X + X A   X B      C^T    ]
    [ B^T X         -gamma I D^T    ]  < 0 .
    [ C             D        -gamma I ]

:func:`brl_bound` minimizes ``gamma`` over ``(X, gamma)``. Its optimum is the exact
norm; the SDP is solved only after a scaling that makes it well conditioned (see
``docs/analysis.md``), and the answer is verified against :func:`hinf_norm`.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from hinfwalk.errors import InaccurateSolutionError, InputError, SolverError
from hinfwalk.lti.norms import balance_states, hinf_norm, is_hurwitz, validate_system

__all__ = ["BrlResult", "brl_bound", "brl_lmi", "brl_margin"]

_SOLVER_OPTS: dict[str, dict] = {
    "CLARABEL": {},
    "SCS": {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iters": 50000},
    "CVXOPT": {"kktsolver": "robust"},
}


@dataclass(frozen=True)
class BrlResult:
    """Result of :func:`brl_bound`.

    Attributes
    ----------
    gamma : float
        The certified bound (``inf`` when the closed loop is unstable).
    P : ndarray or None
        The Lyapunov matrix ``X`` of the LMI, in the caller's coordinates.
    lmi_margin : float
        Largest eigenvalue of the LMI at ``(X, gamma)`` in the scaled coordinates,
        where the problem has unit norm and ``X`` is close to ``I`` (negative = strictly
        feasible; by congruence its sign is that of the LMI in the caller's coordinates).
    status : str
        ``"optimal"``, or ``"unstable"`` when no bound exists.
    solver : str
        The solver whose answer was used.
    exact_norm : float
        The exact H-infinity norm (Hamiltonian iteration) the bound was checked against.
    tried : list of str
        Every solver attempted, in order.
    messages : list of str
        Why earlier solvers were rejected.
    scaling : str
        ``"riccati"``, ``"diagonal"`` or ``"none"``: the similarity used.
    lmi_margin_original : float
        The same eigenvalue computed in the caller's coordinates (may be dominated by
        rounding for badly scaled systems).
    cond_P : float
        Condition number of ``P``.
    solve_time_s : float
        Total wall time of the solves.
    """

    gamma: float
    P: np.ndarray | None
    lmi_margin: float
    status: str
    solver: str
    exact_norm: float
    tried: list[str] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    scaling: str = "riccati"
    lmi_margin_original: float = math.nan
    cond_P: float = math.nan
    solve_time_s: float = 0.0

    @property
    def gap(self) -> float:
        """Relative gap ``gamma / exact_norm - 1``."""
        if not math.isfinite(self.gamma) or self.exact_norm == 0:
            return math.nan
        return self.gamma / self.exact_norm - 1.0


def brl_lmi(A, B, C, D, X, gamma: float) -> np.ndarray:
    """The BRL matrix ``[[A^T X + X A, X B, C^T], [B^T X, -g I, D^T], [C, D, -g I]]``."""
    A, B, C, D = validate_system(A, B, C, D)
    X = np.asarray(X, dtype=float)
    m, p = B.shape[1], C.shape[0]
    L = np.block(
        [
            [A.T @ X + X @ A, X @ B, C.T],
            [B.T @ X, -gamma * np.eye(m), D.T],
            [C, D, -gamma * np.eye(p)],
        ]
    )
    return 0.5 * (L + L.T)


def brl_margin(A, B, C, D, X, gamma: float) -> float:
    """Largest eigenvalue of :func:`brl_lmi` (``< 0`` means ``(X, gamma)`` is a certificate)."""
    return float(np.max(np.linalg.eigvalsh(brl_lmi(A, B, C, D, X, gamma))))


def _riccati_similarity(A, B, C, D) -> np.ndarray | None:
    """``T`` with ``T^T X T = I`` for ``X`` the stabilizing BRL Riccati solution at
    ``gamma`` slightly above the (unit) norm; ``None`` if it cannot be computed."""
    n, m = B.shape
    for g in (1.01, 1.1, 2.0):
        R = -(g * np.eye(m) - D.T @ D / g)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                X = sla.solve_continuous_are(A, B, C.T @ C / g, R, s=C.T @ D / g)
        except (np.linalg.LinAlgError, ValueError):
            continue
        if not np.all(np.isfinite(X)):
            continue
        X = 0.5 * (X + X.T)
        lam, V = np.linalg.eigh(X)
        top = float(lam.max())
        if top <= 0:
            continue
        # directions X does not see (unobservable) get a floor: they may take any small X
        lam = np.maximum(lam, 1e-8 * top)
        return V * (1.0 / np.sqrt(lam))[None, :]
    return None


def _solve_once(
    A, B, C, D, solver: str, margin: float, opts: dict, precondition: bool = True
):
    import cvxpy as cp

    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    X = cp.Variable((n, n), symmetric=True)
    g = cp.Variable()
    # BRL LMI (analysis form of (13))
    L = cp.bmat(
        [
            [A.T @ X + X @ A, X @ B, C.T],
            [B.T @ X, -g * np.eye(m), D.T],
            [C, D, -g * np.eye(p)],
        ]
    )
    Ls = 0.5 * (L + L.T)
    if precondition:
        # congruence of the constraint (not of X) by diag(W, I, I): in scaled
        # coordinates X is near I, so |(A + A^T)_ii| is the size of row i of the
        # (1,1) block; W = diag(1/sqrt(that)) brings fast modes to unit size
        w = 1.0 / np.sqrt(np.maximum(1.0, np.abs(np.diag(A + A.T))))
        Wb = np.diag(np.concatenate([w, np.ones(m + p)]))
        Ls = Wb @ Ls @ Wb
    cons = [Ls << -margin * np.eye(n + m + p), X >> margin * np.eye(n)]
    prob = cp.Problem(cp.Minimize(g), cons)
    kw = dict(_SOLVER_OPTS.get(solver, {}))
    kw.update(opts)
    with warnings.catch_warnings():
        # an inaccurate status is handled by the caller (rejected, next solver)
        warnings.simplefilter("ignore", UserWarning)
        prob.solve(solver=solver, **kw)
    return prob.status, (None if X.value is None else np.array(X.value)), (
        None if g.value is None else float(g.value)
    )


def brl_bound(
    A,
    B,
    C,
    D=None,
    *,
    solver: str | Sequence[str] = "CLARABEL",
    scaling: str = "riccati",
    margin: float = 1e-7,
    verify_rtol: float = 1e-6,
    solver_options: dict | None = None,
    accept_inaccurate: bool = False,
) -> BrlResult:
    """Smallest ``gamma`` of the Bounded-Real-Lemma LMI for a fixed system.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Closed-loop state matrix (``A_r + B K``).
    B : array_like, shape (n, m)
        Disturbance input (``A_rho``).
    C : array_like, shape (p, n)
    D : array_like, shape (p, m), optional
    solver : str or sequence of str
        CVXPY solver name(s), tried in order until one gives a verified answer.
    scaling : {"riccati", "diagonal", "none"}
        Similarity applied before solving. ``"riccati"`` (default): diagonal balancing,
        unit-norm normalization, then ``T`` with ``T^T X_ric T = I``; falls back to
        ``"diagonal"`` if the Riccati equation cannot be solved; both are followed by
        the constraint preconditioning of ``docs/analysis.md``. ``"none"`` solves the
        raw problem, unscaled and unpreconditioned (for comparison only).
    margin : float
        Strictness: the LMI is imposed ``<= -margin I`` and ``X >= margin I`` in the
        scaled coordinates (where the norm is 1 and ``X`` is near ``I``).
    verify_rtol : float
        The answer is rejected if ``gamma < exact_norm (1 - verify_rtol)``.
    solver_options : dict, optional
        Extra keyword arguments for the solver.
    accept_inaccurate : bool
        Accept an ``optimal_inaccurate`` answer if it passes both a-posteriori checks
        (``gamma`` above the exact norm, LMI negative definite at the returned ``X``);
        its ``status`` then stays ``"optimal_inaccurate"`` and a message says it was
        verified. Off by default: an inaccurate status is not success.

    Returns
    -------
    BrlResult

    Raises
    ------
    InputError
        On malformed matrices or an unknown ``scaling``.
    InaccurateSolutionError
        If no solver returned an ``optimal`` answer that passes verification.
    SolverError
        If a solver is not installed (and it was the only one).
    """
    import cvxpy as cp  # (imported where a CVXPY solver is asked for: ~1 s)

    A, B, C, D = validate_system(A, B, C, D)
    if scaling not in ("riccati", "diagonal", "none"):
        raise InputError(
            f"argument 'scaling' must be 'riccati', 'diagonal' or 'none'; got {scaling!r}"
        )
    solvers = [solver] if isinstance(solver, str) else list(solver)
    if not solvers:
        raise InputError("argument 'solver' must name at least one CVXPY solver")
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if not is_hurwitz(A):
        return BrlResult(math.inf, None, math.nan, "unstable", "", math.inf, scaling=scaling)
    exact = hinf_norm(A, B, C, D, rtol=1e-10)
    if exact == 0.0:
        return BrlResult(0.0, np.eye(n), math.nan, "optimal", "", 0.0, scaling=scaling)

    # --- scaling: T_total maps scaled states to original ones: x = T xs -------------
    used = scaling
    if scaling == "none":
        T = np.eye(n)
        As, Bs, Cs, Ds, g0 = A, B, C, D, 1.0
    else:
        t = balance_states(A, B, C)
        A1 = A * (t[None, :] / t[:, None])
        r = math.sqrt(exact)
        B1 = (B / t[:, None]) / r
        C1 = (C * t[None, :]) / r
        D1 = D / exact
        g0 = exact
        S = None
        if scaling == "riccati":
            S = _riccati_similarity(A1, B1, C1, D1)
            if S is None:
                used = "diagonal"
        if S is None:
            S = np.eye(n)
        # A2 = S^-1 A1 S; S = V diag(s) with V orthogonal -> S^-1 = diag(1/s) V^T
        sc = np.linalg.norm(S, axis=0)
        V = S / sc[None, :]
        As = (V.T @ A1 @ V) * (sc[None, :] / sc[:, None])
        Bs = (V.T @ B1) / sc[:, None]
        Cs = (C1 @ V) * sc[None, :]
        Ds = D1
        T = t[:, None] * S
    tried: list[str] = []
    messages: list[str] = []
    t0 = time.perf_counter()
    for name in solvers:
        tried.append(name)
        try:
            status, Xs, gs = _solve_once(
                As, Bs, Cs, Ds, name, margin, solver_options or {},
                precondition=(scaling != "none"),
            )
        except cp.error.SolverError as exc:
            messages.append(f"{name}: solver error: {exc}")
            continue
        except (ValueError, KeyError) as exc:
            messages.append(f"{name}: cannot be used: {exc}")
            continue
        if Xs is None or gs is None or status not in ("optimal", "optimal_inaccurate"):
            messages.append(f"{name}: status {status!r} (not 'optimal'); answer discarded")
            continue
        if status == "optimal_inaccurate" and not accept_inaccurate:
            messages.append(f"{name}: status {status!r} (not 'optimal'); answer discarded")
            continue
        gamma = gs * g0
        Xs = 0.5 * (Xs + Xs.T)
        marg = brl_margin(As, Bs, Cs, Ds, Xs, gs)
        if not gamma >= exact * (1.0 - verify_rtol):
            messages.append(
                f"{name}: returned gamma = {gamma:.6g} below the exact H-infinity norm "
                f"{exact:.6g} (relative {gamma / exact - 1:.2e}); the solution is wrong"
            )
            continue
        if not marg < 0:
            messages.append(
                f"{name}: the LMI at the returned X is not negative definite (largest "
                f"eigenvalue {marg:.3e}); the solution is not a certificate"
            )
            continue
        if status == "optimal_inaccurate":
            messages.append(
                f"{name}: status 'optimal_inaccurate' accepted (accept_inaccurate=True): "
                f"verified gamma >= exact norm and LMI margin {marg:.3e} < 0"
            )
        Ti = np.linalg.inv(T)
        P = Ti.T @ Xs @ Ti
        P = 0.5 * (P + P.T)
        if scaling == "none":
            P = Xs
        orig = brl_margin(A, B, C, D, P, gamma)
        ev = np.linalg.eigvalsh(P)
        cond = float(ev.max() / ev.min()) if ev.min() > 0 else math.inf
        return BrlResult(
            gamma=float(gamma),
            P=P,
            lmi_margin=marg,
            status=status,
            solver=name,
            exact_norm=exact,
            tried=tried,
            messages=messages,
            scaling=used,
            lmi_margin_original=orig,
            cond_P=cond,
            solve_time_s=time.perf_counter() - t0,
        )
    detail = "; ".join(messages)
    if all("solver error" in msg or "cannot be used" in msg for msg in messages):
        raise SolverError(f"BRL bound: no solver could run ({detail})")
    raise InaccurateSolutionError(
        f"BRL bound: no solver gave a verified answer (exact norm {exact:.6g}, "
        f"n={n}, m={m}, p={p}): {detail}"
    )
