"""The lower bound of the worst case: a search over admissible ``F`` (gradient ascent
on ``sigma_max`` at the peak frequency, with restarts)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hinfwalk.analysis.lft import (
    UncertainLoop,
    delta_matrix,
    loop_response,
    realization_norm,
    split_blocks,
)
from hinfwalk.analysis.realizations import sample_F

# ----------------------------------------------------------------------------------------
# Lower bound: worst-F search
# ----------------------------------------------------------------------------------------


def project_to_ball(F: np.ndarray, kappa: float) -> np.ndarray:
    """Nearest matrix of spectral norm <= kappa (clip the singular values)."""
    if F.size == 0:
        return F
    U, s, Vt = np.linalg.svd(F, full_matrices=False)
    return (U * np.minimum(s, kappa)) @ Vt


def _sigma_and_grad(L: UncertainLoop, M: np.ndarray, Dl: np.ndarray) -> tuple[float, np.ndarray]:
    """``sigma_max(G(Dl))`` at one frequency and its gradient in the (real) ``Dl``.

    ``G = M22 + M21 Dl (I - M11 Dl)^-1 M12``; with the top singular pair ``(u, v)``,
    ``d sigma = Re(a^H dDl b)``, ``a = (I - Dl M11)^-H M21^H u``,
    ``b = (I - M11 Dl)^-1 M12 v``, so the gradient is ``Re(conj(a) b^T)``.
    """
    nq, nw = sum(L.q_sizes), sum(L.w_sizes)
    M11, M12, M21, M22 = M[:nq, :nw], M[:nq, nw:], M[nq:, :nw], M[nq:, nw:]
    Iq = np.eye(nq)
    X = np.linalg.solve(Iq - M11 @ Dl, M12)  # (I - M11 Dl)^-1 M12
    G = M22 + M21 @ Dl @ X
    U, s, Vh = np.linalg.svd(G)
    u, v = U[:, 0], Vh[0].conj()
    b = X @ v
    a = np.linalg.solve((np.eye(nw) - Dl @ M11).conj().T, M21.conj().T @ u)
    return float(s[0]), np.real(np.outer(a.conj(), b))


def _ascent_at(L: UncertainLoop, w: float, kappa: float, Fs: list[np.ndarray],
               iters: int) -> list[np.ndarray]:
    """Projected gradient ascent of ``sigma_max(G_F(jw))`` over admissible real ``F``."""
    M = loop_response(L, w)
    Dl = delta_matrix(L, Fs)
    mask = delta_matrix(L, [np.ones((a, b)) for a, b in zip(L.w_sizes, L.q_sizes, strict=True)])
    val, grad = _sigma_and_grad(L, M, Dl)
    step = kappa
    for _ in range(iters):
        gb = grad * mask
        gn = float(np.linalg.norm(gb))
        if gn == 0.0:
            break
        improved = False
        # the linearized maximizer (polar factor per block: a power-iteration step) first
        cands = [delta_matrix(L, [kappa * polar_factor(G) for G in split_blocks(L, gb)])]
        t = step
        for _ in range(12):
            cands.append(delta_matrix(L, [project_to_ball(F, kappa) for F in
                                    split_blocks(L, Dl + (t / gn) * gb)]))
            t *= 0.5
        for c in cands:
            try:
                v2, g2 = _sigma_and_grad(L, M, c)
            except np.linalg.LinAlgError:
                continue
            if v2 > val * (1 + 1e-12):
                Dl, val, grad, improved = c, v2, g2, True
                break
        if not improved:
            break
        step = min(2 * step, 4 * kappa)
    return split_blocks(L, Dl)


def polar_factor(G: np.ndarray) -> np.ndarray:
    if G.size == 0:
        return G
    U, s, Vt = np.linalg.svd(G, full_matrices=False)
    return U @ Vt if np.any(s) else np.zeros_like(G)


def worst_F_search(L: UncertainLoop, kappa: float = 1.0, *, restarts: int = 6, seed: int = 0,
                   outer: int = 8, inner: int = 30,
                   starts: Sequence[Sequence[np.ndarray]] = ()) -> dict[str, Any]:
    """Lower bound: the largest exact norm over the realizations a search visits.

    From each start (the nominal ``F = 0``, the given ``starts`` and ``restarts`` random
    admissible ``F``, seeded), alternately: the exact norm and peak frequency ``w`` of the
    current realization; ``inner`` steps of projected gradient ascent of
    ``sigma_max(G_F(jw))`` over admissible real ``F`` (the polar-factor step first, then
    backtracking); repeated ``outer`` times or until the norm stops growing. The lower
    bound is the exact norm of the best realization, so it is attained by construction.
    An unstable realization on the way makes the worst case infinite (returned as such).

    Returns
    -------
    dict
        ``lower``, ``F`` (list of arrays), ``peak_frequency_rad_s``, ``evaluations``.
    """
    rng = np.random.default_rng(seed)
    shapes = list(zip(L.w_sizes, L.q_sizes, strict=True))
    inits = [[np.zeros(s) for s in shapes]]
    inits += [[np.array(F, dtype=float) for F in st] for st in starts]
    inits += [[sample_F(a, b, kappa, rng, on_boundary=True) for a, b in shapes]
              for _ in range(restarts)]
    best = (-math.inf, None, math.nan)
    evals = 0
    for Fs in inits:
        cur, w = realization_norm(L, Fs)
        evals += 1
        if cur > best[0]:
            best = (cur, [F.copy() for F in Fs], w)
        if not math.isfinite(cur):
            break
        for _ in range(outer):
            w_eval = 0.0 if not math.isfinite(w) else w
            Fn = _ascent_at(L, w_eval, kappa, Fs, inner)
            new, wn = realization_norm(L, Fn)
            evals += 1
            if new > best[0]:
                best = (new, [F.copy() for F in Fn], wn)
            if not math.isfinite(new):
                break
            if new <= cur * (1 + 1e-9):
                break
            Fs, cur, w = Fn, new, wn
        if not math.isfinite(best[0]):
            break
    return {"lower": float(best[0]), "F": best[1], "peak_frequency_rad_s": float(best[2]),
            "evaluations": evals}


