"""The observer-based H-infinity baseline [26] exactly as its authors set it up.

:mod:`hinfwalk.design.observer` rebuilds the baseline from the paper's one-paragraph
description. This module states it as the authors' notebook does (GitHub
``Ahmad0Aldaher/Flat_Quadruped_H_infinity``, ``Flat Quadruped H infinity.ipynb``; the
derivation and the measured differences are in ``docs/observer.md``, "The authors'
formulation"):

* full state ``x = [z; zeta]`` (6 active, 8 static coordinates) in the coordinates
  ``E = [N, R]`` of the null and row space of ``G = [[J, 0], [dJ, J]]``;
* measured output ``y = C E x + D2 w``, ``C`` (l x 14) with rows ``e_i + e_(i+8)``,
  ``i = 0..5``, then ``e_6 .. e_(l-1)`` (:func:`measurement_matrix`);
* disturbance ``w`` (4) through ``D1 = 0.1 [I4; I4; I4; 0]`` and ``D2`` (the first l rows
  of ``0.01 [I4; I4; I4]``), performance output ``z_p = C1 r + C2 e`` with
  ``C1 = 0.1 I6``, ``C2 = 0.1 [I6, 0]``;
* law ``u = [K_r, K_q] x_hat`` with the feed-forward ``K_q = -B^+ A_rho`` of the
  estimated static states, observer ``x_hat' = A2 x_hat + B u + L (y - y_hat)``,
  ``A2 = [[A_r, A_rho], [0, 0]]``;
* LMI of :func:`authors_problem` in ``P1, Q2, U, V, gamma`` (``K_r = U P1^-1``,
  ``L = Q2^-1 V``) for a fixed Young scalar ``eps``; the notebook grids
  ``kappa in (0, 1)``, ``eps = kappa / (1 - kappa)`` (:func:`notebook_eps_grid`).

The closed loop the LMI bounds (state ``[r; e]``, ``e = x - x_hat``, input ``w``, output
``z_p``) is :func:`authors_closed_loop`; :func:`certify_point` measures its exact
H-infinity norm against the returned ``gamma``.

The notebook's basis ``E`` matters: ``G`` is ``blkdiag(J, J)`` at rest, so every singular
value of ``G`` is double and the columns of ``R`` that LAPACK returns for a pair may come
in either order; ``C E`` and ``D_n = N^T D1`` change with it while ``A_r, A_rho, B`` (in
the MATLAB toolbox's basis) do not. ``basis="notebook"`` uses the basis that makes the
notebook's printed gains give its printed closed-loop eigenvalues
(:func:`basis_residual`), stored with the model.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from typing import Any

import numpy as np

from hinfwalk.design.types import StateSpace
from hinfwalk.errors import InputError
from hinfwalk.model.linear import ConstrainedLinearModel

__all__ = [
    "AuthorsPoint",
    "AuthorsSetting",
    "authors_closed_loop",
    "authors_problem",
    "authors_setting",
    "basis_residual",
    "certify_point",
    "design_observer_authors",
    "disturbance_matrices",
    "measurement_matrix",
    "notebook_eps_grid",
    "notebook_record",
    "solve_point",
    "static_error_gain",
]

N_ACTIVE, N_STATIC, N_INPUT = 6, 8, 4
N_STATE = N_ACTIVE + N_STATIC


def measurement_matrix(l: int) -> np.ndarray:
    """The notebook's ``C`` (l x 14): rows ``e_i + e_(i+8)`` (i = 0..5), then ``e_6 .. e_(l-1)``.

    ``l = 10`` in the notebook; ``l = 8`` gives the paper's 369 CVXPY variables.
    """
    if not isinstance(l, int | np.integer) or not 6 <= int(l) <= 12:
        raise InputError(f"the number of measured outputs l must be an integer in 6..12; got {l!r}")
    l = int(l)
    C = np.zeros((l, N_STATE))
    for i in range(N_ACTIVE):
        C[i, i] = C[i, i + 8] = 1.0
    for k, i in enumerate(range(N_ACTIVE, l)):
        C[N_ACTIVE + k, i] = 1.0
    return C


def disturbance_matrices(l: int) -> tuple[np.ndarray, np.ndarray]:
    """``D1 = 0.1 [I4; I4; I4; 0]`` (14 x 4) and ``D2`` = first l rows of ``0.01 [I4; I4; I4]``."""
    I4 = np.eye(N_INPUT)
    D1 = 0.1 * np.vstack([I4, I4, I4, np.zeros((2, N_INPUT))])
    D2 = 0.01 * np.vstack([I4, I4, I4])[: int(l)]
    return D1, D2


def notebook_eps_grid(count: int = 1000, eps_max: float = 1.0) -> np.ndarray:
    """The notebook's Young scalars: ``kappa = linspace(1e-6, 1 - 1e-6, count)``,
    ``eps = kappa / (1 - kappa)``, up to the first ``eps > eps_max`` (its loop stops there)."""
    kap = np.linspace(1e-6, 1 - 1e-6, int(count))
    eps = kap / (1 - kap)
    stop = int(np.argmax(eps > eps_max)) + 1 if np.any(eps > eps_max) else eps.size
    return eps[:stop]


@lru_cache(maxsize=1)
def _record() -> dict[str, Any]:
    path = resources.files("hinfwalk").joinpath("data/authors_observer_notebook.json")
    return json.loads(path.read_text())


def notebook_record() -> dict[str, Any]:
    """What the notebook's observer cells printed (a copy).

    ``best``: at ``eps = 0.06845`` (``l = 10``, MOSEK) ``gamma = 0.06246``, ``K_r``, ``L``
    and the 20 closed-loop eigenvalues (``[re, im]``); ``feasibility``: the same for its
    first feasibility solve at ``eps = 0.06``; ``grid``: ``[eps, gamma]`` of each grid point
    it solved; ``simulated_l2_gain``.
    """
    return json.loads(json.dumps(_record()))


@dataclass(frozen=True)
class AuthorsSetting:
    """The data of the authors' observer design (see the module docstring)."""

    A_r: np.ndarray
    A_rho: np.ndarray
    B: np.ndarray
    N: np.ndarray  # 14 x 6
    R: np.ndarray  # 14 x 8
    l: int
    basis: str
    C: np.ndarray = field(init=False)
    D1: np.ndarray = field(init=False)
    D2: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "C", measurement_matrix(self.l))
        D1, D2 = disturbance_matrices(self.l)
        object.__setattr__(self, "D1", D1)
        object.__setattr__(self, "D2", D2)

    @property
    def E(self) -> np.ndarray:
        return np.hstack([self.N, self.R])

    @property
    def A2(self) -> np.ndarray:
        return np.block([[self.A_r, self.A_rho], [np.zeros((N_STATIC, N_STATE))]])

    @property
    def Dn(self) -> np.ndarray:
        """``N_bar^T D1`` with ``N_bar = [N, 0]`` (14 x 4; its last 8 rows are zero)."""
        return np.vstack([self.N.T @ self.D1, np.zeros((N_STATIC, N_INPUT))])

    @property
    def K_q(self) -> np.ndarray:
        """``-B^+ A_rho`` (pinv with the notebook's rcond 1e-9)."""
        return -np.linalg.pinv(self.B, rcond=1e-9) @ self.A_rho

    @property
    def C1(self) -> np.ndarray:
        return 0.1 * np.eye(N_ACTIVE)

    @property
    def C2(self) -> np.ndarray:
        return 0.1 * np.hstack([np.eye(N_ACTIVE), np.zeros((N_ACTIVE, N_STATIC))])

    @property
    def n_variables(self) -> int:
        """CVXPY's count: P1 (36) + Q2 (196) + U (24) + V (14 l) + gamma."""
        return N_ACTIVE**2 + N_STATE**2 + N_INPUT * N_ACTIVE + N_STATE * self.l + 1


def _scipy_basis(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from scipy.linalg import null_space, orth

    nq = J.shape[1]
    G = np.block([[J, np.zeros_like(J)], [np.zeros_like(J), J]])  # dJ = 0 at rest
    assert G.shape[1] == 2 * nq
    return null_space(G), orth(G.T)


def authors_setting(model: ConstrainedLinearModel | None = None, *, l: int = 8,
                    basis: str | tuple[np.ndarray, np.ndarray] = "notebook") -> AuthorsSetting:
    """The authors' observer set-up on a model.

    Parameters
    ----------
    model
        ``None`` or the paper's model (:func:`hinfwalk.model.paper.paper_model`): the
        authors' ``A_r, A_rho, B``. Another model needs 6 active, 8 static states, 4
        inputs and its bases ``N``, ``N_perp`` (the derived flat quadruped has them),
        which then are ``E``.
    l
        Number of measured outputs (8: the paper's 369 variables; 10: the notebook).
    basis
        For the paper's model: ``"notebook"`` (the basis of the notebook's run, stored
        with the model), ``"scipy"`` (``null_space`` / ``orth`` of ``G`` on this
        machine's LAPACK) or a pair ``(N, R)``.
    """
    from hinfwalk.model.paper import PAPER_MODEL_NAME, paper_data, paper_model

    model = paper_model(None) if model is None else model
    if (model.n_active, model.n_static, model.n_input) != (N_ACTIVE, N_STATIC, N_INPUT):
        raise InputError(
            f"the authors' observer set-up is for the flat quadruped (6 active, 8 static "
            f"states, 4 inputs); {model.name} has {model.n_active}, {model.n_static}, "
            f"{model.n_input}"
        )
    if isinstance(basis, tuple):
        N, R = (np.asarray(b, dtype=float) for b in basis)
        how = "given"
    elif model.name == PAPER_MODEL_NAME:
        d = paper_data()
        if basis == "notebook":
            N, R = d["E_N"], d["E_R"]
        elif basis == "scipy":
            N, R = _scipy_basis(d["J"])
        else:
            raise InputError(f"basis must be 'notebook', 'scipy' or (N, R); got {basis!r}")
        how = basis
    else:
        if model.N is None or model.N_perp is None:
            raise InputError(f"{model.name} has no bases N, N_perp; give basis=(N, R)")
        N, R = np.asarray(model.N, float), np.asarray(model.N_perp, float)
        how = "model"
    if N.shape != (N_STATE, N_ACTIVE) or R.shape != (N_STATE, N_STATIC):
        raise InputError(f"basis shapes must be (14, 6) and (14, 8); got {N.shape}, {R.shape}")
    return AuthorsSetting(np.asarray(model.A_r, float), np.asarray(model.A_rho, float),
                          np.asarray(model.B, float), N, R, int(l), how)


def authors_problem(st: AuthorsSetting, eps: float):
    """The notebook's SDP at Young's scalar ``eps`` as a CVXPY problem.

    ``minimize gamma`` s.t. ``P1 >> 0``, ``Q2 >> 0``, ``gamma >= 0`` and the 6 x 6 block
    LMI (rows and columns ``r, e, w, z_p``, then the two Young blocks)::

        [ Psi1     0                Sᵀ D_n          P1 C1ᵀ   T1      0     ]
        [ 0        Psi2             Q2 D_n − V D2   C2ᵀ      0       I14   ]
        [ .        D_nᵀ Q2 − D2ᵀ Vᵀ −gamma I4       D3ᵀ      0       0     ]  << 0
        [ C1 P1    C2               D3              −gamma I6 0      0     ]
        [ T1ᵀ      0                0               0        −H/eps  0     ]
        [ 0        I14              0               0        0       −eps H ]

    ``Psi1 = P1 A_rᵀ + A_r P1 + B U + Uᵀ Bᵀ``, ``Psi2 = A2ᵀ Q2 + Q2 A2 − V C E − Eᵀ Cᵀ Vᵀ``,
    ``H = blkdiag(P1, I8)``, ``T1 = [B U, B K_q]``, ``D3 = 0``.

    Returns
    -------
    (problem, variables)
        ``variables``: dict ``P1, Q2, U, V, gamma`` (CVXPY variables).
    """
    import cvxpy as cp

    if not (isinstance(eps, int | float) and math.isfinite(eps) and eps > 0):
        raise InputError(f"Young's scalar eps must be a positive number; got {eps!r}")
    n, nz, nzeta, m, l = N_STATE, N_ACTIVE, N_STATIC, N_INPUT, st.l
    Z = np.zeros
    A1, A2, B, E, C = st.A_r, st.A2, st.B, st.E, st.C
    S = np.vstack([np.eye(nz), Z((nzeta, nz))])
    Dn, D2, C1, C2, D3 = st.Dn, st.D2, st.C1, st.C2, Z((nz, m))
    P1 = cp.Variable((nz, nz), symmetric=True, name="P1")
    Q2 = cp.Variable((n, n), symmetric=True, name="Q2")
    U = cp.Variable((m, nz), name="U")
    V = cp.Variable((n, l), name="V")
    g = cp.Variable(name="gamma")
    Psi1 = P1 @ A1.T + A1 @ P1 + B @ U + U.T @ B.T
    Psi2 = A2.T @ Q2 + Q2 @ A2 - V @ C @ E - E.T @ C.T @ V.T
    H = cp.bmat([[P1, Z((nz, nzeta))], [Z((nzeta, nz)), np.eye(nzeta)]])
    T1 = cp.hstack([B @ U, B @ st.K_q])
    lmi = cp.bmat([
        [Psi1, Z((nz, n)), S.T @ Dn, P1 @ C1.T, T1, Z((nz, n))],
        [Z((n, nz)), Psi2, Q2 @ Dn - V @ D2, C2.T, Z((n, n)), np.eye(n)],
        [Dn.T @ S, Dn.T @ Q2 - D2.T @ V.T, -g * np.eye(m), D3.T, Z((m, n)), Z((m, n))],
        [C1 @ P1, C2, D3, -g * np.eye(nz), Z((nz, n)), Z((nz, n))],
        [T1.T, Z((n, n)), Z((n, m)), Z((n, nz)), -(1.0 / eps) * H, Z((n, n))],
        [Z((n, nz)), np.eye(n), Z((n, m)), Z((n, nz)), Z((n, n)), -eps * H],
    ])
    # symmetric by construction; CVXPY wants it stated for the PSD cone
    lmi = (lmi + lmi.T) / 2
    prob = cp.Problem(cp.Minimize(g), [P1 >> 0, Q2 >> 0, lmi << 0, g >= 0])
    return prob, {"P1": P1, "Q2": Q2, "U": U, "V": V, "gamma": g}


@dataclass
class AuthorsPoint:
    """One solved grid point."""

    eps: float
    status: str
    gamma: float | None
    K_r: np.ndarray | None
    L: np.ndarray | None
    n_variables: int
    solver: str
    solve_time_s: float
    certificate: dict[str, Any] | None = None

    def summary(self) -> dict[str, Any]:
        return {"eps": self.eps, "status": self.status, "gamma": self.gamma,
                "solver": self.solver, "solve_time_s": self.solve_time_s,
                "n_variables": self.n_variables,
                "certificate": self.certificate}


#: Clarabel's tolerances for this SDP: at its defaults it stops 0.26 % above the optimum
#: at the notebook's best eps (the LMI is badly scaled: Q2's eigenvalues span 5..400).
CLARABEL_TIGHT: dict[str, Any] = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10,
                                  "tol_feas": 1e-10, "max_iter": 400}


def solve_point(st: AuthorsSetting, eps: float, solver: str = "CLARABEL", /,
                **solver_kw: Any) -> AuthorsPoint:
    """Solve the SDP of :func:`authors_problem` at one ``eps`` with a CVXPY solver.

    ``solver_kw`` go to the solver (Clarabel: :data:`CLARABEL_TIGHT` unless given).
    """
    import cvxpy as cp

    if solver.upper() == "CLARABEL" and not solver_kw:
        solver_kw = dict(CLARABEL_TIGHT)

    prob, v = authors_problem(st, float(eps))
    nvar = int(sum(x.size for x in prob.variables()))
    t0 = time.perf_counter()
    try:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "inaccurate" is recorded in the status
            prob.solve(solver=solver, **solver_kw)
        status = str(prob.status)
    except cp.error.SolverError as exc:
        status = f"solver_error: {exc}"[:200]
    dt = time.perf_counter() - t0
    stats = getattr(prob, "solver_stats", None)
    t_solver = getattr(stats, "solve_time", None) if stats is not None else None
    gamma = v["gamma"].value
    if status not in ("optimal", "optimal_inaccurate") or gamma is None:
        return AuthorsPoint(float(eps), status, None, None, None, nvar, solver,
                            float(t_solver or dt))
    P1, Q2 = v["P1"].value, v["Q2"].value
    K_r = np.linalg.solve(P1.T, v["U"].value.T).T  # U P1^-1
    L = np.linalg.solve(Q2, v["V"].value)  # Q2^-1 V
    return AuthorsPoint(float(eps), status, float(gamma), K_r, L, nvar, solver,
                        float(t_solver or dt))


def authors_closed_loop(st: AuthorsSetting, K_r: np.ndarray, L: np.ndarray) -> StateSpace:
    """The loop the LMI bounds: state ``[r; e]`` (6 + 14), input ``w``, output ``z_p``.

    ``r' = (A_r + B K_r) r − B K e + Sᵀ D_n w``, ``e' = (A2 − L C E) e + (D_n − L D2) w``,
    ``z_p = C1 r + C2 e`` with ``K = [K_r, K_q]`` (the notebook's ``Aa, Bb, Cc``).
    """
    K_r, L = np.asarray(K_r, float), np.asarray(L, float)
    K = np.hstack([K_r, st.K_q])
    A = np.block([[st.A_r + st.B @ K_r, -st.B @ K],
                  [np.zeros((N_STATE, N_ACTIVE)), st.A2 - L @ st.C @ st.E]])
    Bw = np.vstack([st.Dn[:N_ACTIVE], st.Dn - L @ st.D2])
    Cz = np.hstack([st.C1, st.C2])
    return StateSpace(A, Bw, Cz, np.zeros((N_ACTIVE, N_INPUT)))


def static_error_gain(st: AuthorsSetting, K_r: np.ndarray) -> np.ndarray:
    """``rho -> r(inf)`` of the observer loop: ``-(A_r + B K_r)^-1 (A_rho + B K_q)``.

    The static states are part of the observed state and the estimation error decays,
    so only the part of ``A_rho`` outside the range of ``B`` (1e-7 here) is left.
    """
    K_r = np.asarray(K_r, float)
    return -np.linalg.solve(st.A_r + st.B @ K_r, st.A_rho + st.B @ st.K_q)


def certify_point(st: AuthorsSetting, K_r: np.ndarray, L: np.ndarray,
                  gamma: float | None, rtol: float = 1e-6) -> dict[str, Any]:
    """Exact H-infinity norm of :func:`authors_closed_loop` against the LMI's ``gamma``.

    Returns ``hinf_norm``, ``max_real_eig``, ``stable``, ``gamma`` and ``valid``
    (stable and ``hinf_norm <= gamma (1 + rtol)``).
    """
    from hinfwalk.lti.norms import hinf_norm, max_real_eig

    cl = authors_closed_loop(st, K_r, L)
    mre = float(max_real_eig(cl.A))
    stable = mre < 0
    norm = float(hinf_norm(cl.A, cl.B, cl.C, cl.D)) if stable else math.inf
    ok = bool(stable and gamma is not None and norm <= float(gamma) * (1 + rtol))
    return {"hinf_norm": norm, "max_real_eig": mre, "stable": bool(stable),
            "gamma": None if gamma is None else float(gamma), "valid": ok}


def basis_residual(N: np.ndarray, R: np.ndarray, record: dict | None = None) -> float:
    """How far a basis is from the notebook's: with its printed ``(K_r, L)`` of both
    solves, the largest distance of the printed closed-loop eigenvalues from those of
    :func:`authors_closed_loop` in the basis ``(N, R)`` (``l = 10``), matched one to one.
    ~1e-7 (the printed digits) for the notebook's basis."""
    from scipy.optimize import linear_sum_assignment

    from hinfwalk.model.paper import paper_model

    rec = record or _record()
    st = authors_setting(paper_model(None), l=rec.get("l", 10), basis=(N, R))
    worst = 0.0
    for key in ("feasibility", "best"):
        p = rec[key]
        printed = np.array([complex(a, b) for a, b in p["eigenvalues"]])
        ours = np.linalg.eigvals(authors_closed_loop(st, p["K_r"], p["L"]).A)
        cost = np.abs(ours[:, None] - printed[None, :])
        i, j = linear_sum_assignment(cost)
        worst = max(worst, float(cost[i, j].max()))
    return worst


def _golden(f: Callable[[float], float], lo: float, hi: float, iters: int) -> None:
    """Golden-section search of ``f`` on ``[lo, hi]`` (``f`` records every value)."""
    phi = (math.sqrt(5) - 1) / 2
    a, b = lo, hi
    c, d = b - phi * (b - a), a + phi * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iters):
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - phi * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + phi * (b - a)
            fd = f(d)


def design_observer_authors(
    model: ConstrainedLinearModel | None = None,
    *,
    l: int = 8,
    basis: str | tuple[np.ndarray, np.ndarray] = "notebook",
    eps_grid: Sequence[float] | None = None,
    search: int = 10,
    coarse: int = 9,
    solver: str = "CLARABEL",
    solver_kw: dict[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The authors' observer design: the SDP of :func:`authors_problem` over Young scalars.

    Parameters
    ----------
    model, l, basis
        See :func:`authors_setting`.
    eps_grid
        The Young scalars to solve (e.g. :func:`notebook_eps_grid`, the notebook's 1000
        point grid). ``None``: a coarse log grid (``coarse`` points over 1e-3..1) followed
        by a golden-section refinement of ``log eps`` around its best point (``search``
        steps): far fewer SDPs for the same minimum where ``gamma(eps)`` is unimodal.
    solver, solver_kw
        A CVXPY solver (``"CLARABEL"``, ``"SCS"``, ...) and its options (see
        :func:`solve_point`).

    Returns
    -------
    dict
        ``setting`` (AuthorsSetting), ``points`` (every AuthorsPoint solved, in order),
        ``best`` (the certified point of least gamma, or None), ``n_variables``,
        ``n_solves``, ``solve_time_s`` (sum of the solver times).
    """
    st = authors_setting(model, l=l, basis=basis)
    points: list[AuthorsPoint] = []
    cache: dict[float, float] = {}

    def f(log_eps: float) -> float:
        eps = float(10.0**log_eps)
        if eps in cache:
            return cache[eps]
        pt = solve_point(st, eps, solver, **(solver_kw or {}))
        if pt.gamma is not None:
            pt.certificate = certify_point(st, pt.K_r, pt.L, pt.gamma)
        points.append(pt)
        val = pt.gamma if pt.gamma is not None and pt.certificate["valid"] else math.inf
        cache[eps] = val
        if progress:
            g = "-" if pt.gamma is None else f"{pt.gamma:.4g}"
            progress(f"authors' observer (l = {l}): eps {eps:.4g}: {pt.status}, gamma {g}")
        return val

    if eps_grid is not None:
        for e in eps_grid:
            f(math.log10(float(e)))
    else:
        logs = np.linspace(-3.0, 0.0, max(int(coarse), 2))
        vals = [f(x) for x in logs]
        k = int(np.argmin(vals))
        if math.isfinite(vals[k]) and search > 0:
            lo = logs[max(k - 1, 0)]
            hi = logs[min(k + 1, len(logs) - 1)]
            _golden(f, float(lo), float(hi), int(search))
    ok = [p for p in points if p.gamma is not None and p.certificate and p.certificate["valid"]]
    best = min(ok, key=lambda p: p.gamma) if ok else None
    return {
        "setting": st,
        "points": points,
        "best": best,
        "n_variables": st.n_variables,
        "n_solves": len(points),
        "solve_time_s": float(sum(p.solve_time_s for p in points)),
    }
