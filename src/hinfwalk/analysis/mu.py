"""The scaled small-gain (mu upper bound) of the worst case on a refined frequency grid."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.optimize as sopt

from hinfwalk.analysis.lft import (
    UncertainLoop,
    loop_response,
    scaled_loop,
)

# ----------------------------------------------------------------------------------------
# Upper bound 2: scaled small gain (mu upper bound) on a refined grid
# ----------------------------------------------------------------------------------------


def _mu_gamma(L: UncertainLoop, M: np.ndarray, kappa: float, logx: np.ndarray) -> float:
    """Smallest ``gamma`` with ``sigma_max(D Mhat D^-1) <= 1`` for the scalings ``x = d^2``.

    With ``Mhat = diag(kappa I_q, I_z / gamma) M`` and ``D = diag(d_i I, 1)``, the condition
    is ``kappa^2 Mq^H Xq Mq + Mz^H Mz / gamma^2 <= diag(Xw, I)``; so
    ``gamma^2 = lambda_max(Mz^H Mz, Y)`` with ``Y = diag(Xw, I) - kappa^2 Mq^H Xq Mq``,
    which must be positive definite (else ``inf``: no robust stability with these ``x``).
    """
    x = np.exp(np.clip(logx, -60.0, 60.0))
    nq = sum(L.q_sizes)
    xq = np.concatenate([np.full(b, xi) for b, xi in zip(L.q_sizes, x, strict=True)])
    xw = np.concatenate([np.full(a, xi) for a, xi in zip(L.w_sizes, x, strict=True)])
    Mq, Mz = M[:nq], M[nq:]
    nin = M.shape[1]
    diag_in = np.concatenate([xw, np.ones(nin - xw.size)])
    Y = np.diag(diag_in) - kappa**2 * (Mq.conj().T * xq) @ Mq
    try:
        Lc = np.linalg.cholesky((Y + Y.conj().T) / 2)
    except np.linalg.LinAlgError:
        return math.inf
    Z = np.linalg.solve(Lc, Mz.conj().T)  # L^-1 Mz^H : sigma_max(Mz L^-H)
    if not np.all(np.isfinite(Z)):
        return math.inf
    return float(np.linalg.norm(Z, 2))


def _mu_rs(L: UncertainLoop, M: np.ndarray, kappa: float, logx: np.ndarray) -> float:
    """``sigma_max^2`` of the scaled uncertainty rows: ``< 1`` iff ``Y`` of
    :func:`_mu_gamma` is positive definite (always finite: the phase-1 objective)."""
    x = np.exp(np.clip(logx, -60.0, 60.0))
    nq = sum(L.q_sizes)
    xq = np.concatenate([np.full(b, xi) for b, xi in zip(L.q_sizes, x, strict=True)])
    xw = np.concatenate([np.full(a, xi) for a, xi in zip(L.w_sizes, x, strict=True)])
    din = np.concatenate([xw, np.ones(M.shape[1] - xw.size)])
    Z = (kappa * np.sqrt(xq))[:, None] * M[:nq] / np.sqrt(din)[None, :]
    if not np.all(np.isfinite(Z)):
        return math.inf
    return float(np.linalg.norm(Z, 2)) ** 2


class _Scaled:
    """:func:`_mu_gamma` and :func:`_mu_rs` of one frequency response ``M``, with what does
    not depend on the scalings (the blocks of ``M``, their conjugate transposes, the block
    index of every row) computed once: the same floating-point operations on the same
    operands, so the same values bit for bit, at a fraction of the Python overhead (the
    Nelder-Mead searches of :func:`_mu_at` evaluate them hundreds of times per frequency).
    """

    def __init__(self, L: UncertainLoop, M: np.ndarray, kappa: float) -> None:
        nq = sum(L.q_sizes)
        k = len(L.w_sizes)
        blocks = np.arange(k)
        self.iq = np.repeat(blocks, L.q_sizes)  # x[iq] == the concatenated np.full(b, xi)
        # diag_in == xe[din] with xe = [x, 1]: the w rows' scalings, then the ones of the
        # performance inputs (one fancy index instead of an index and a concatenation)
        self.din = np.concatenate([np.repeat(blocks, L.w_sizes),
                                   np.full(M.shape[1] - sum(L.w_sizes), k)])
        self.xe = np.ones(k + 1)
        self.k = k
        self.Mq, Mz = M[:nq], M[nq:]
        self.MqH, self.MzH = self.Mq.conj().T, Mz.conj().T
        self.kappa = kappa
        self.k2 = kappa**2

    def _scalings(self, logx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``x`` and the input-side diagonal ``diag_in`` at ``logx``."""
        x = np.exp(np.clip(logx, -60.0, 60.0))
        self.xe[:self.k] = x
        return x, self.xe[self.din]

    def gamma(self, logx: np.ndarray) -> float:
        """:func:`_mu_gamma` at ``logx``."""
        x, diag_in = self._scalings(logx)
        Y = np.diag(diag_in) - self.k2 * (self.MqH * x[self.iq]) @ self.Mq
        try:
            Lc = np.linalg.cholesky((Y + Y.conj().T) / 2)
        except np.linalg.LinAlgError:
            return math.inf
        Z = np.linalg.solve(Lc, self.MzH)
        if not np.isfinite(Z).all():
            return math.inf
        # the largest singular value, as np.linalg.norm(Z, 2) computes it (the same
        # LAPACK call, without the norm's axis handling)
        return float(np.linalg.svd(Z, compute_uv=False)[0])

    def rs(self, logx: np.ndarray) -> float:
        """:func:`_mu_rs` at ``logx``."""
        x, din = self._scalings(logx)
        Z = (self.kappa * np.sqrt(x[self.iq]))[:, None] * self.Mq / np.sqrt(din)[None, :]
        if not np.isfinite(Z).all():
            return math.inf
        return float(np.linalg.svd(Z, compute_uv=False)[0]) ** 2


def _mu_at(L: UncertainLoop, w: float, kappa: float, x0: np.ndarray, *,
           reference: bool = False) -> tuple[float, np.ndarray]:
    """The scaled small-gain bound at one frequency, minimized over the scalings.

    Nelder-Mead on ``log x`` from the warm start ``x0`` (when it proves robust stability)
    and from the minimizer of :func:`_mu_rs` (the scaling with the most robust-stability
    room; from a barely feasible start the simplex crawls); the better result is kept. Any
    ``x`` gives a valid bound: the optimizer only decides how tight it is.
    ``reference``: evaluate through :func:`_mu_gamma` / :func:`_mu_rs` instead of
    :class:`_Scaled` (the same values; kept as the route the fast one is tested against).
    """
    M = loop_response(L, w)
    if reference:
        def f(lx):
            return _mu_gamma(L, M, kappa, lx)

        def rs(lx):
            return _mu_rs(L, M, kappa, lx)
    else:
        sc = _Scaled(L, M, kappa)
        f, rs = sc.gamma, sc.rs

    starts = [x0] if math.isfinite(f(x0)) else []
    r = sopt.minimize(rs, x0, method="Nelder-Mead",
                      options={"xatol": 1e-3, "fatol": 1e-6, "maxiter": 150})
    if math.isfinite(f(r.x)):
        starts.append(r.x)
    best, best_x = math.inf, x0
    for st in starts:
        fs = f(st)
        r = sopt.minimize(f, st, method="Nelder-Mead",
                          options={"xatol": 1e-3, "fatol": 1e-7 * fs, "maxiter": 200})
        v, xv = (float(r.fun), r.x) if r.fun < fs else (fs, st)
        if v < best:
            best, best_x = v, xv
    return best, best_x


def mu_bound_at(L: UncertainLoop, w: float, kappa: float = 1.0) -> float:
    """The scaled small-gain bound on ``sup_F sigma_max(G_F)`` at the one frequency ``w``."""
    return _mu_at(L, float(w), kappa, np.zeros(len(L.w_sizes)))[0]


def mu_upper_bound(L: UncertainLoop, kappa: float = 1.0, *, points: int = 40,
                   refine: int = 3, reference: bool = False) -> dict[str, Any]:
    """Frequency-wise scaled small-gain bound (mu upper bound, one scaling per block).

    At each frequency ``sup_F sigma_max(G_F)`` is at most :func:`_mu_gamma` minimized over
    the scalings (``F_i`` real or complex: the bound covers both). Computed on ``points``
    log-spaced frequencies spanning the poles plus ``0`` and the poles' magnitudes, then
    ``refine`` times on a finer grid around the largest value.

    Parameters
    ----------
    L : UncertainLoop
        The loop.
    kappa : float
        The uncertainty level, ``||F_i||_2 <= kappa``.
    points : int
        Log-spaced frequencies of the first grid.
    refine : int
        Refinements around the largest value.
    reference : bool
        Evaluate the bound through the plain functions rather than the per-frequency
        precomputed ones (the same numbers, slower; the cross-check of the fast route).

    Returns
    -------
    dict
        ``gamma`` (the largest value on the grid; ``inf`` where no scaling proves robust
        stability), ``frequency_rad_s``, ``scalings`` (the ``d_i^2`` there),
        ``grid_points``.
    """
    S, a = scaled_loop(L) if not L.discrete else (L, 1.0)
    lam = np.linalg.eigvals(S.A)
    if L.discrete:
        ws = np.concatenate([[0.0], np.linspace(0, math.pi / L.dt, points),
                             np.abs(np.angle(lam)) / L.dt])
    else:
        mags = np.abs(lam)
        lo, hi = max(mags.min() / 100, 1e-9), mags.max() * 100
        ws = np.concatenate([[0.0], np.geomspace(lo, hi, points), mags, np.abs(lam.imag)])
    ws = np.unique(ws)
    x = np.zeros(len(S.w_sizes))
    vals, xs = [], []
    for w in ws:
        v, x = _mu_at(S, float(w), kappa, x, reference=reference)
        vals.append(v)
        xs.append(x)
    vals_a = np.array(vals)
    count = ws.size
    for _ in range(refine):
        i = int(np.argmax(vals_a))
        if not math.isfinite(vals_a[i]):
            break
        lo_w = ws[i - 1] if i > 0 else ws[i]
        hi_w = ws[i + 1] if i + 1 < ws.size else ws[i]
        fine = np.linspace(lo_w, hi_w, 9)[1:-1]
        nv = []
        for w in fine:
            v, xx = _mu_at(S, float(w), kappa, xs[i], reference=reference)
            nv.append(v)
            xs.append(xx)
        count += fine.size
        order = np.argsort(np.concatenate([ws, fine]))
        ws = np.concatenate([ws, fine])[order]
        vals_a = np.concatenate([vals_a, nv])[order]
        xs = [xs[j] for j in order]
    i = int(np.argmax(vals_a))
    return {"gamma": float(vals_a[i]), "frequency_rad_s": float(ws[i] * a),
            "scalings": np.exp(xs[i]).tolist(), "grid_points": int(count)}


