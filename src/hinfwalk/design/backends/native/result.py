"""The two ends of an iteration: its start (cold or warm) and its
:class:`NativeResult`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hinfwalk.design.backends.native.cones import Compiled
from hinfwalk.design.backends.native.settings import (
    ACCEPT_FEAS,
    ACCEPT_GAP,
    BATCHED_N,
    CORRECTORS,
    REDUCED_TOL,
    Z0_LARGE,
    Z0_LARGE_N,
)


@dataclass
class NativeResult:
    """What :func:`solve` found.

    Attributes
    ----------
    status : str
        ``"optimal"``, ``"infeasible"`` (a certificate ``z`` was found),
        ``"unbounded"``, ``"optimal_inaccurate"``, ``"infeasible_inaccurate"`` (the
        iteration headed for a certificate without reaching it) or ``"failed"``.
    x, s, z
        Primal coordinates, cone slacks ``s_j = C0_j + A_j(x)`` and dual matrices.
    values : dict
        Variable values (``x`` unpacked).
    objective : float
        Primal objective ``1/2 x^T H x + c^T x`` (plus the problem's constant).
    iterations : int
    residuals : dict
        ``primal``, ``dual`` (relative), ``gap`` (absolute ``<s, z>``), ``gap_rel``.
    infeasible_groups : list of str
        For ``"infeasible"``: the groups of the LMIs on which the certificate ``z``
        puts weight (the bounds that cannot be met together).
    engine : str
        ``"compiled"`` or ``"python"``: the iteration that produced it (see ``engine``
        of :func:`solve`).
    single_iterations : int
        Iterations whose direction came from a single-precision factorization of the
        Schur complement (large problems, :data:`MIXED_ABOVE`).
    schur_time_s, factor_time_s : float
        Seconds spent forming (with its equilibration, or the equilibrated
        single-precision copy of large problems) and factoring the Schur complement
        (the numpy loop; 0 from the compiled one).
    """

    status: str
    x: np.ndarray
    s: list[np.ndarray]
    z: list[np.ndarray]
    values: dict[str, Any]
    objective: float
    iterations: int
    solve_time_s: float
    residuals: dict[str, float] = field(default_factory=dict)
    infeasible_groups: list[str] = field(default_factory=list)
    message: str = ""
    engine: str = "python"
    #: iterations whose Newton direction came from a single-precision factorization
    #: of the Schur complement (large problems, see :data:`MIXED_ABOVE`)
    single_iterations: int = 0
    #: seconds spent forming (with its equilibration, or the equilibrated
    #: single-precision copy of large problems) and factoring the Schur complement
    #: (the numpy loop; 0 from the compiled one)
    schur_time_s: float = 0.0
    factor_time_s: float = 0.0


def cold_scale(cp_: Compiled) -> float:
    """The multiplier scale ``z0`` of a cold start: the problem's
    :attr:`~hinfwalk.design.problem.Problem.start_scale`, else ``Z0_LARGE`` from
    ``Z0_LARGE_N`` coordinates on, else 1."""
    hint = getattr(cp_.problem, "start_scale", None)
    if hint is not None:
        return float(hint)
    return Z0_LARGE if cp_.N >= Z0_LARGE_N else 1.0


def corrector_count(cp_: Compiled) -> int:
    """The most centrality correctors per iteration: the problem's
    :attr:`~hinfwalk.design.problem.Problem.correctors`, else ``CORRECTORS`` from
    ``BATCHED_N`` coordinates on, else none (docs/solver.md, "Centrality correctors on
    small problems")."""
    hint = getattr(cp_.problem, "correctors", None)
    if hint is not None:
        return int(hint)
    return CORRECTORS if cp_.N >= BATCHED_N else 0


def centering_factor(cp_: Compiled) -> float:
    """The factor on the centering parameter ``sigma = (1 - alpha_a)^3``: the problem's
    :attr:`~hinfwalk.design.problem.Problem.centering`, else 1."""
    hint = getattr(cp_.problem, "centering", None)
    return 1.0 if hint is None else float(hint)


def _start(cp_: Compiled, warm: NativeResult | None, z0: float | None = None):
    """Initial ``(x, s, z, tau, kappa)``: the identities (``z`` times ``z0``, default
    :func:`cold_scale`), or ``warm``'s solution pushed into the interior."""
    cones, N = cp_.cones, cp_.N
    if warm is not None and warm.status == "optimal" and len(warm.s) == len(cp_.problem.lmis) \
            and warm.x.shape == (N,) and all(
                S.shape[0] == lm.dim for S, lm in zip(warm.s, cp_.problem.lmis, strict=True)):
        x = warm.x.copy()
        sx = [cn.C0 + F for cn, F in zip(cones, cp_.forward(x), strict=True)]
        # push into the interior by a multiple of the identity sized on the earlier gap
        th = 1e-3
        s = [S + max(th, 2 * max(0.0, -np.linalg.eigvalsh(S)[0])) * np.eye(S.shape[0])
             for S in sx]
        z = [Z + th * np.eye(Z.shape[0]) for Z in cp_.join(warm.z)]
        tau, kap = 1.0, th
    else:
        x = np.zeros(N)
        s = [np.eye(cn.d) for cn in cones]
        z0 = cold_scale(cp_) if z0 is None else z0
        z = [z0 * np.eye(cn.d) for cn in cones]
        tau, kap = 1.0, 1.0
    return x, s, z, tau, kap


def _result(cp_: Compiled, status: str, msg: str, it: int, x, s, z, tau: float, kap: float,
            best, res: dict[str, float], solve_time: float) -> NativeResult:
    """The :class:`NativeResult` of the final iterate (or, where the iteration ended
    without a verdict, of the best one: ``best = (score, x, s, z, res, it)``)."""
    groups: list[str] = []
    if status == "optimal":
        xs, ss, zs = x / tau, [S / tau for S in s], [Z / tau for Z in z]
    elif status == "infeasible":
        xs, ss, zs = x, s, z
        zl = cp_.split(z)
        w = [float(np.trace(Z)) for Z in zl]
        tot = sum(w)
        groups = sorted({lm.group for lm, wi in zip(cp_.problem.lmis, w, strict=True)
                         if wi > 1e-6 * tot})
    else:
        _, xs, ss, zs, res, _ = best
        if kap > tau:
            # heading for a certificate that did not reach TOL_INFEAS: most likely
            # infeasible, but not proved
            status = "infeasible_inaccurate"
            msg = f"{msg}; kappa > tau (likely infeasible, no certificate within TOL_INFEAS)"
        elif max(res["primal"], res["dual"]) <= ACCEPT_FEAS and min(
                res["gap"], res["gap_rel"]) <= ACCEPT_GAP:
            status = "optimal"
            msg = f"{msg}; best iterate within the acceptance tolerances"
        elif max(res["primal"], res["dual"], min(res["gap"], res["gap_rel"])) <= REDUCED_TOL:
            status = "optimal_inaccurate"
    obj = float(0.5 * xs @ cp_.hx(xs) + cp_.c @ xs) + cp_.problem.constant
    return NativeResult(status, xs, cp_.split(ss), cp_.split(zs), cp_.values(xs), obj, it,
                        solve_time, res, groups, msg)
