"""Admissible realizations of the uncertainty (10) and the bounds on each.

A realization is a triple ``(F1, F2, F3)`` with ``||Fi||_2 <= kappa`` giving the
perturbed model (10)::

    A_r + M1 F1 N1,    B + M2 F2 N2,    A_rho + M3 F3 N3 .

With a fixed gain ``K`` each realization's closed loop ``(A_r + dA_r) + (B + dB) K``
from ``rho`` to ``z = C r`` gets an exact H-infinity norm and (optionally) its own
BRL bound ``gamma_i`` (Section 4.3 / 5.3 of the paper, Fig. 9 and 10).

Distribution (see :func:`sample_F`): ``F = kappa * u * Q`` with ``Q = G / ||G||_2``,
``G`` a matrix of i.i.d. standard normal entries (so ``Q``'s singular directions are
Haar distributed and its largest singular value is 1) and ``u`` a radius in
``[0, 1]``: uniform by default, ``U**(1/(rows*cols))`` with ``radial="volume"``,
or exactly 1 with ``on_boundary=True``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hinfwalk.analysis.brl import brl_bound
from hinfwalk.design.types import StateSpace
from hinfwalk.errors import HinfwalkError, InputError
from hinfwalk.lti.norms import as_real_matrix, hinf_norm, max_real_eig
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty

__all__ = [
    "sample_F",
    "sample_realizations",
    "perturbed_matrices",
    "closed_loop",
    "realization_study",
    "kappa_sweep",
]


def sample_F(
    rows: int,
    cols: int,
    kappa: float,
    rng: np.random.Generator,
    *,
    on_boundary: bool = False,
    radial: str = "uniform",
) -> np.ndarray:
    """One matrix ``F`` with ``||F||_2 <= kappa``.

    ``F = kappa * u * G / ||G||_2`` where ``G`` has i.i.d. N(0, 1) entries. The
    spectral norm of the result is exactly ``kappa * u``.

    Parameters
    ----------
    rows, cols : int
        Shape of ``F``.
    kappa : float
        Bound on the spectral norm (``>= 0``).
    rng : numpy.random.Generator
        Source of randomness.
    on_boundary : bool
        If true, ``u = 1``: ``||F||_2 = kappa`` exactly.
    radial : {"uniform", "volume"}
        Law of ``u`` when not on the boundary: ``"uniform"`` draws ``u ~ U[0, 1]``
        (every norm level equally likely); ``"volume"`` draws ``u = U**(1/(rows*cols))``,
        the radial law of a uniform draw from a ball in ``R^(rows*cols)``, which puts
        most samples near the boundary.

    Returns
    -------
    ndarray, shape (rows, cols)
    """
    if rows < 0 or cols < 0:
        raise InputError(f"F shape must be non-negative; got ({rows}, {cols})")
    if not (math.isfinite(kappa) and kappa >= 0):
        raise InputError(f"argument 'kappa' must be a finite number >= 0; got {kappa}")
    if radial not in ("uniform", "volume"):
        raise InputError(f"argument 'radial' must be 'uniform' or 'volume'; got {radial!r}")
    if rows == 0 or cols == 0:
        return np.zeros((rows, cols))
    G = rng.standard_normal((rows, cols))
    s = float(np.linalg.norm(G, 2))
    if s == 0.0:  # probability zero
        G = np.eye(rows, cols)
        s = 1.0
    if on_boundary:
        u = 1.0
    elif radial == "uniform":
        u = float(rng.uniform())
    else:
        u = float(rng.uniform()) ** (1.0 / (rows * cols))
    return (kappa * u / s) * G


def _f_shapes(unc: Uncertainty) -> list[tuple[int, int]]:
    return [
        (unc.M1.shape[1], unc.N1.shape[0]),
        (unc.M2.shape[1], unc.N2.shape[0]),
        (unc.M3.shape[1], unc.N3.shape[0]),
    ]


def sample_realizations(
    unc: Uncertainty,
    kappa: float,
    count: int,
    seed: int | None = 0,
    *,
    on_boundary: bool = False,
    radial: str = "uniform",
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``count`` realizations ``(F1, F2, F3)``, each drawn by :func:`sample_F`.

    The same ``seed`` gives the same list; for a fixed seed the realizations for
    two values of ``kappa`` differ only by the factor ``kappa`` (common random
    numbers, used by :func:`kappa_sweep`).
    """
    if unc is None:
        raise InputError("the model has no uncertainty blocks (M1..N3); cannot draw realizations")
    if int(count) != count or count < 0:
        raise InputError(f"argument 'count' must be a non-negative integer; got {count}")
    rng = np.random.default_rng(seed)
    shapes = _f_shapes(unc)
    out = []
    for _ in range(int(count)):
        out.append(
            tuple(
                sample_F(r, c, kappa, rng, on_boundary=on_boundary, radial=radial)
                for r, c in shapes
            )
        )
    return out


def perturbed_matrices(
    model: ConstrainedLinearModel, F1, F2, F3
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The perturbed ``(A_r + M1 F1 N1, B + M2 F2 N2, A_rho + M3 F3 N3)`` of (10)."""
    unc = model.uncertainty
    if unc is None:
        raise InputError("the model has no uncertainty blocks (M1..N3)")
    (r1, c1), (r2, c2), (r3, c3) = _f_shapes(unc)
    F1 = as_real_matrix(F1, "F1", (r1, c1))
    F2 = as_real_matrix(F2, "F2", (r2, c2))
    F3 = as_real_matrix(F3, "F3", (r3, c3))
    return (
        model.A_r + unc.M1 @ F1 @ unc.N1,
        model.B + unc.M2 @ F2 @ unc.N2,
        model.A_rho + unc.M3 @ F3 @ unc.N3,
    )


def closed_loop(A_r, B, A_rho, C, K) -> StateSpace:
    """The closed loop ``r' = (A_r + B K) r + A_rho rho``, ``z = C r`` as a StateSpace."""
    A_r = as_real_matrix(A_r, "A_r", (None, None))
    n = A_r.shape[0]
    if A_r.shape[1] != n:
        raise InputError(f"argument 'A_r' must be square (n x n); got {A_r.shape}")
    B = as_real_matrix(B, "B", (n, None))
    A_rho = as_real_matrix(A_rho, "A_rho", (n, None))
    C = as_real_matrix(C, "C", (None, n))
    K = as_real_matrix(K, "K", (B.shape[1], n))
    return StateSpace(A_r + B @ K, A_rho.copy(), C.copy(), np.zeros((C.shape[0], A_rho.shape[1])))


def _stats(values: Sequence[float]) -> dict[str, float]:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"min": math.nan, "max": math.nan, "mean": math.nan, "std": math.nan, "count": 0}
    return {
        "min": float(v.min()),
        "max": float(v.max()),
        "mean": float(v.mean()),
        "std": float(v.std()),
        "count": int(v.size),
    }


def realization_study(
    model: ConstrainedLinearModel,
    K,
    kappa: float = 1.0,
    count: int = 100,
    seed: int | None = 0,
    solver: str | Sequence[str] = ("CLARABEL", "CVXOPT"),
    *,
    with_brl: bool = True,
    on_boundary: bool = False,
    radial: str = "uniform",
    brl_options: dict | None = None,
) -> dict[str, Any]:
    """Bounds of the closed loop over random admissible realizations (Fig. 9).

    Parameters
    ----------
    model : ConstrainedLinearModel
        With uncertainty blocks.
    K : array_like, shape (m, n)
        The fixed gain, ``u = K r``.
    kappa : float
        Realizations satisfy ``||Fi||_2 <= kappa``.
    count : int
        Number of realizations.
    seed : int or None
        Seed of :func:`sample_realizations`.
    solver : str or sequence of str
        SDP solver(s) of :func:`brl_bound`.
    with_brl : bool
        Also solve one BRL SDP per realization (``gamma_i``); the exact norm is always
        computed.
    on_boundary, radial
        See :func:`sample_F`.
    brl_options : dict, optional
        Extra keyword arguments of :func:`brl_bound` (e.g. ``accept_inaccurate``).

    Returns
    -------
    dict
        ``kappa``, ``count``, ``seed``, ``nominal_hinf_norm``, per-realization lists
        ``hinf_norm``, ``gamma_brl`` (``None`` entries without BRL or when it failed),
        ``max_real_eig``, ``F_norms`` (the three spectral norms), the summaries
        ``hinf_norm_stats`` and ``gamma_brl_stats`` (min/max/mean/std/count over the
        finite values), ``n_unstable``, ``brl_failures`` (messages), ``brl_solvers``
        (the solvers whose answers were used, in order of first use).
    """
    K = as_real_matrix(K, "K", (model.n_input, model.n_active))
    reals = sample_realizations(
        model.uncertainty, kappa, count, seed, on_boundary=on_boundary, radial=radial
    )
    nominal = closed_loop(model.A_r, model.B, model.A_rho, model.C, K)
    norms: list[float] = []
    gammas: list[float | None] = []
    eigs: list[float] = []
    fnorms: list[list[float]] = []
    failures: list[str] = []
    used: list[str] = []
    from hinfwalk._progress import track

    for i, (F1, F2, F3) in enumerate(track(reals, desc=f"realizations, kappa {kappa:g}")):
        Ar, Bp, Arho = perturbed_matrices(model, F1, F2, F3)
        cl = closed_loop(Ar, Bp, Arho, model.C, K)
        eigs.append(max_real_eig(cl.A))
        norms.append(hinf_norm(cl.A, cl.B, cl.C, cl.D))
        fnorms.append([float(np.linalg.norm(F, 2)) if F.size else 0.0 for F in (F1, F2, F3)])
        g: float | None = None
        if with_brl and math.isfinite(norms[-1]):
            try:
                res = brl_bound(cl.A, cl.B, cl.C, cl.D, solver=solver, **(brl_options or {}))
                g = res.gamma
                if res.solver and res.solver not in used:
                    used.append(res.solver)
            except HinfwalkError as exc:
                failures.append(f"realization {i}: {exc}")
        elif with_brl:
            g = math.inf
        gammas.append(g)
    return {
        "kappa": float(kappa),
        "count": int(count),
        "seed": seed,
        "on_boundary": bool(on_boundary),
        "radial": radial,
        "nominal_hinf_norm": hinf_norm(nominal.A, nominal.B, nominal.C, nominal.D),
        "hinf_norm": norms,
        "gamma_brl": gammas,
        "max_real_eig": eigs,
        "F_norms": fnorms,
        "hinf_norm_stats": _stats(norms),
        "gamma_brl_stats": _stats([g for g in gammas if g is not None]),
        "n_unstable": int(sum(1 for e in norms if not math.isfinite(e))),
        "brl_failures": failures,
        "brl_solvers": used,
    }


def kappa_sweep(
    model: ConstrainedLinearModel,
    K,
    kappas: Sequence[float],
    count_per_kappa: int = 50,
    seed: int | None = 0,
    *,
    with_brl: bool = False,
    solver: str | Sequence[str] = ("CLARABEL", "CVXOPT"),
    on_boundary: bool = False,
) -> dict[str, Any]:
    """Spread of the realizations' norms against the uncertainty level ``kappa`` (Fig. 10).

    Every ``kappa`` uses the same ``seed``, so the realizations are the same
    directions scaled by ``kappa`` (common random numbers: the curves are smooth).

    Returns
    -------
    dict
        ``kappas``, ``count_per_kappa``, ``seed``, ``nominal_hinf_norm``, and lists over
        ``kappa``: ``min``, ``max``, ``mean``, ``spread`` (max - min) of the exact norm,
        ``n_unstable``; with ``with_brl`` also ``brl_min``, ``brl_max``, ``brl_mean``,
        ``brl_spread``; ``studies`` holds each :func:`realization_study` result.
    """
    kappas = [float(k) for k in kappas]
    out: dict[str, Any] = {
        "kappas": kappas,
        "count_per_kappa": int(count_per_kappa),
        "seed": seed,
        "min": [],
        "max": [],
        "mean": [],
        "spread": [],
        "n_unstable": [],
        "studies": [],
    }
    if with_brl:
        for key in ("brl_min", "brl_max", "brl_mean", "brl_spread"):
            out[key] = []
    from hinfwalk._progress import track

    for kappa in track(kappas, desc="kappa sweep", unit="kappa", leave=True):
        st = realization_study(
            model, K, kappa, count_per_kappa, seed, solver,
            with_brl=with_brl, on_boundary=on_boundary,
        )
        h = st["hinf_norm_stats"]
        out["min"].append(h["min"])
        out["max"].append(h["max"])
        out["mean"].append(h["mean"])
        out["spread"].append(h["max"] - h["min"])
        out["n_unstable"].append(st["n_unstable"])
        if with_brl:
            b = st["gamma_brl_stats"]
            out["brl_min"].append(b["min"])
            out["brl_max"].append(b["max"])
            out["brl_mean"].append(b["mean"])
            out["brl_spread"].append(b["max"] - b["min"])
        out["studies"].append(st)
        out["nominal_hinf_norm"] = st["nominal_hinf_norm"]
    return out
