"""The robust stability margin ``kappa_rs``, bracketed: quadratic stability by bisection
below, a destabilizing realization on the stability boundary above."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hinfwalk.analysis.fixed_k import quadratically_stable
from hinfwalk.analysis.lft import (
    UncertainLoop,
    delta_matrix,
    realization,
    scaled_loop,
    spectral_abscissa,
    split_blocks,
)
from hinfwalk.analysis.realizations import sample_F
from hinfwalk.analysis.worst_f import polar_factor, project_to_ball

# ----------------------------------------------------------------------------------------
# Robust stability margin
# ----------------------------------------------------------------------------------------


def _abscissa_grad(L: UncertainLoop, Fs: list[np.ndarray]) -> tuple[float, np.ndarray]:
    """Stability measure of realization ``F`` and its gradient in ``Delta`` (``Dqw = 0``).

    ``A_F = A + Bw Delta Cq``; for the eigenvalue ``l`` with right/left vectors
    ``x, y``: ``dl = y^H Bw dDelta Cq x / (y^H x)``; the gradient of ``Re l`` (continuous)
    or ``|l|`` (discrete) follows.
    """
    A, _, _, _ = realization(L, Fs)
    import scipy.linalg as sla

    lam, VL, VR = sla.eig(A, left=True, right=True)
    i = int(np.argmax(np.abs(lam) if L.discrete else lam.real))
    x, y = VR[:, i], VL[:, i]
    c = (y.conj() @ x)
    g = np.outer(L.Bw.T @ y.conj(), L.Cq @ x) / c  # d lambda / d Delta (complex)
    if L.discrete:
        val = float(abs(lam[i]) - 1.0)
        grad = np.real(np.conj(lam[i]) / abs(lam[i]) * g)
    else:
        val = float(lam[i].real)
        grad = np.real(g)
    return val, grad


def _destabilize(L: UncertainLoop, kappa: float, rng: np.random.Generator, restarts: int,
                 iters: int = 60) -> list[np.ndarray] | None:
    """Search ``||F_i|| <= kappa`` for an unstable realization (gradient ascent on the
    spectral abscissa); ``None`` if none was found."""
    shapes = list(zip(L.w_sizes, L.q_sizes, strict=True))
    mask = delta_matrix(L, [np.ones(s) for s in shapes])
    for r in range(restarts + 1):
        Fs = ([np.zeros(s) for s in shapes] if r == 0 else
              [sample_F(a, b, kappa, rng, on_boundary=True) for a, b in shapes])
        val, grad = _abscissa_grad(L, Fs)
        for _ in range(iters):
            if val >= 0:
                return Fs
            gb = grad * mask
            gn = float(np.linalg.norm(gb))
            if gn == 0:
                break
            D = delta_matrix(L, Fs)
            cands = [[kappa * polar_factor(G) for G in split_blocks(L, gb)]]
            t = kappa
            for _ in range(10):
                cands.append([project_to_ball(F, kappa)
                              for F in split_blocks(L, D + (t / gn) * gb)])
                t *= 0.5
            for c in cands:
                v2, g2 = _abscissa_grad(L, c)
                if v2 > val + 1e-14:
                    Fs, val, grad = c, v2, g2
                    break
            else:
                break
        if val >= 0:
            return Fs
    return None


def _boundary_along(L: UncertainLoop, Fs: list[np.ndarray]) -> tuple[float, list[np.ndarray]]:
    """Smallest ``t`` in ``(0, 1]`` with ``t F`` on the stability boundary (bisection after a
    scan), and ``t F``."""
    ts = np.linspace(0.0, 1.0, 41)[1:]
    prev = 0.0
    hit = 1.0
    for t in ts:
        A, _, _, _ = realization(L, [t * F for F in Fs])
        if spectral_abscissa(L, A) >= 0:
            hit = float(t)
            break
        prev = float(t)
    lo, hi = prev, hit
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        A, _, _, _ = realization(L, [mid * F for F in Fs])
        if spectral_abscissa(L, A) >= 0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-12 * hi:
            break
    return hi, [hi * F for F in Fs]


def stability_margin(L: UncertainLoop, *, kappa_max: float = 1e6, seed: int = 0,
                     restarts: int = 4, solver=None, rtol: float = 1e-3) -> dict[str, Any]:
    """Bracket the robust stability margin ``kappa_rs`` (in units of ``||F_i||_2``).

    * ``lower``: the largest ``kappa`` (bisection to ``rtol``) for which the
      quadratic-stability LMI (:func:`_young_lmi` with ``performance=False``) is feasible
      (continuous loops); every ``||F_i|| <= lower`` is then stable;
    * ``upper``: ``max_i ||F_i||`` of a destabilizing realization found by gradient ascent
      on the spectral abscissa for growing ``kappa`` (then by bisection down to the smallest
      ``kappa`` where the search still succeeds), scaled along its direction onto the
      stability boundary; ``F`` is that realization (``inf`` / ``None`` if no
      ``kappa <= kappa_max`` was destabilized).
    """
    if L.A.size and spectral_abscissa(L, L.A) >= 0:
        z = [np.zeros((a, b)) for a, b in zip(L.w_sizes, L.q_sizes, strict=True)]
        return {"lower": 0.0, "upper": 0.0, "F": z, "lower_method": "nominal unstable"}
    rng = np.random.default_rng(seed)
    # lower bound (continuous: LMI; discrete: none rigorous here -> 0)
    lower = 0.0
    method = "quadratic stability LMI"
    if not L.discrete and not np.any(L.Dqw):
        S, _ = scaled_loop(L)
        lo, hi = 0.0, 1.0
        while quadratically_stable(S, hi, solver) and hi < kappa_max:
            lo, hi = hi, hi * 4.0
        if hi >= kappa_max and lo == hi / 4.0 and quadratically_stable(S, hi, solver):
            lo = hi
        else:
            while hi - lo > rtol * hi:
                mid = 0.5 * (lo + hi) if lo > 0 else hi / 4.0
                if mid < 1e-12:
                    break
                if quadratically_stable(S, mid, solver):
                    lo = mid
                else:
                    hi = mid
        lower = lo
    else:
        method = "none (discrete loop: no LMI lower bound implemented)"
    # upper bound: destabilizing F
    k = max(lower, 1e-6) * 1.05
    found = None
    while k <= kappa_max:
        found = _destabilize(L, k, rng, restarts)
        if found is not None:
            break
        k *= 2.0
    if found is None:
        return {"lower": float(lower), "upper": math.inf, "F": None, "lower_method": method}
    t, Fb = _boundary_along(L, found)
    upper = max(float(np.linalg.norm(F, 2)) if F.size else 0.0 for F in Fb)
    return {"lower": float(min(lower, upper)), "upper": upper, "F": Fb, "lower_method": method}


