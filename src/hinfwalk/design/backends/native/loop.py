"""The numpy iteration of :func:`~hinfwalk.design.backends.native.solve`.

One iteration, in the order of :func:`_solve_loop`: the residuals of the iterate
(:func:`_measure`), the stopping tests (:func:`_verdict`), the NT scaling, the Schur
complement and its factorization (:meth:`_Schur.factor`), the Newton system in the
scaled space (:class:`_Newton`), Mehrotra's predictor-corrector with, on large problems,
the centrality correctors (:func:`_correct`), and the step (:func:`_take_step`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from hinfwalk.design.backends.native.cones import Compiled, _smat, _svec
from hinfwalk.design.backends.native.linalg import (
    _add_dir,
    _centrality_rhs,
    _chol_solve,
    _h_half,
    _max_step,
    _nt,
    _pd_at,
    _potrf,
    _spotrf,
    _upper_residual,
    _upper_to_single,
)
from hinfwalk.design.backends.native.result import (
    NativeResult,
    _result,
    _start,
    centering_factor,
    corrector_count,
)
from hinfwalk.design.backends.native.settings import (
    BATCHED_N,
    CORR_ADD,
    CORR_GAIN,
    CORR_HI,
    CORR_LO,
    CORR_TRIAL,
    CORRECTORS,
    MIXED_ABOVE,
    MIXED_FALL,
    MIXED_MIN_STEP,
    MIXED_RTOL,
    QR_SIZE,
    REFINE,
    REFINE_BELOW,
    STALL,
    STEP,
    TOL_INFEAS,
)
from hinfwalk.design.backends.native.threads import _BlasThreads


@dataclass
class _Point:
    """The residuals and measures of one iterate ``(x, s, z, tau, kap)``."""

    Ax: list[np.ndarray]  # A(x), per cone
    Atz: np.ndarray  # A^*(z)
    hx: np.ndarray  # H x
    xHx: float
    rx: np.ndarray  # dual residual H x - A^*(z) + c tau
    rz: list[np.ndarray]  # primal residuals s - A(x) - C0 tau
    nrx: float
    C0z: float
    cx: float
    rt: float  # the gap row's residual
    mu: float
    res: dict[str, float]  # primal, dual, gap, gap_rel, pobj, dobj (normalized)
    score: float


def _measure(cp_: Compiled, C0: list[np.ndarray], nu: int, nC0: float, nc: float,
             x: np.ndarray, s: list[np.ndarray], z: list[np.ndarray], tau: float,
             kap: float) -> _Point:
    """The residuals of the iterate and the termination measures of its normalized
    point ``(x, s, z) / tau``."""
    c = cp_.c
    Ax = cp_.forward(x)
    Atz = cp_.adjoint(z)
    hx = cp_.hx(x)
    xHx = float(x @ hx)
    rx = hx - Atz + c * tau
    rz = [S - F - Cc * tau for S, F, Cc in zip(s, Ax, C0, strict=True)]
    nrx = float(np.linalg.norm(rx))
    C0z = sum(float(np.sum(Cc * Z)) for Cc, Z in zip(C0, z, strict=True))
    cx = float(c @ x)
    rt = kap + cx + C0z + xHx / tau
    sz = sum(float(np.sum(S * Z)) for S, Z in zip(s, z, strict=True))
    mu = (sz + tau * kap) / (nu + 1)
    pres = math.sqrt(sum(float(np.sum(R * R)) for R in rz)) / tau / (1.0 + nC0)
    # dual residual relative to the size of its terms (the multipliers of the LMIs
    # are O(100) on the designs, so 1 + ||c|| alone would ask more than double
    # precision gives through the normal equations)
    dres = float(np.linalg.norm(rx)) / tau / (
        1.0 + max(nc, float(np.linalg.norm(Atz)) / tau, float(np.linalg.norm(hx)) / tau))
    pobj = 0.5 * xHx / tau**2 + cx / tau
    dobj = -0.5 * xHx / tau**2 - C0z / tau
    gap = sz / tau**2
    gap_rel = abs(pobj - dobj) / max(1.0, min(abs(pobj), abs(dobj)))
    res = {"primal": pres, "dual": dres, "gap": gap, "gap_rel": gap_rel,
           "pobj": pobj, "dobj": dobj}
    score = max(pres, dres, min(gap, gap_rel))
    return _Point(Ax, Atz, hx, xHx, rx, rz, nrx, C0z, cx, rt, mu, res, score)


def _verdict(p: _Point, best: tuple, it: int, *, s: list[np.ndarray], tau: float,
             kap: float, tol: float, tol_feas: float,
             max_iter: int) -> tuple[str, str] | None:
    """``(status, message)`` where the iteration ends at this iterate, else None."""
    r = p.res
    if r["primal"] <= tol_feas and r["dual"] <= tol_feas and (
            r["gap"] <= tol or r["gap_rel"] <= tol):
        return "optimal", ""
    if best[0] <= 1e-4 and best[0] < p.score and it - best[5] >= STALL and kap < tau:
        # (no stall while kappa > tau: the iterate heads for a certificate)
        return "failed", f"no progress in {STALL} iterations"
    # infeasibility certificates (unnormalized iterate)
    # z >= 0 with ||A^*(z)|| <= t (-<C0, z>) proves <z, C0 + A(x)> < 0, i.e. no
    # feasible x, for every ||x|| < 1 / t (scaled units, where designs have
    # ||x|| = O(1..100))
    if p.C0z < 0 and float(np.linalg.norm(p.Atz)) <= TOL_INFEAS * -p.C0z:
        return "infeasible", "primal infeasible (dual certificate)"
    if p.cx < 0:
        As_ = math.sqrt(sum(float(np.sum((S - F) ** 2)) for S, F in zip(s, p.Ax, strict=True)))
        if As_ <= tol * -p.cx and float(np.linalg.norm(p.hx)) <= tol * -p.cx:
            return "unbounded", "dual infeasible (primal ray)"
    if it == max_iter:
        return "failed", "iteration limit"
    if tau < 1e-60 * max(1.0, kap):
        return "failed", "tau vanished without a certificate within TOL_INFEAS"
    return None


class _Schur:
    """The Schur complement ``M = H + sum_j A_j^* (W_j^-1 (.) W_j^-1) A_j`` of every
    iteration, its factorization, and what carries over from one iteration to the next:
    the reused buffers of large problems, whether single precision is still allowed
    (:data:`MIXED_ABOVE`; monotone), and the seconds spent."""

    def __init__(self, cp_: Compiled, qr_size: int, blas: _BlasThreads | None) -> None:
        self.cp_ = cp_
        self.blas = blas
        self.batched = cp_.N >= BATCHED_N
        # Cholesky of the Schur complement; should it fail (not positive definite in
        # floating point), a QR factorization of the scaled operator, if it fits qr_size
        self.fits = qr_size is not None and cp_.N * sum(cn.d**2 for cn in cp_.cones) <= qr_size
        self.Mbuf = None  # the Schur complement, formed and factored in place every iteration
        self.M32 = None  # its single-precision copy (factored while ``single`` holds)
        self.single = MIXED_ABOVE > 0  # single-precision factorizations still allowed
        self.n_single = 0
        self.t_schur = self.t_factor = 0.0  # seconds forming / factoring M
        # set by factor():
        self.fac: Any = None  # Cholesky factor (cho_factor's pair, or (L, True) large)
        self.dg: Any = None  # sqrt(diag M): the Jacobi equilibration
        self.use_qr = False
        self.Gm: Any = None  # the scaled operator (QR path)
        self.Rq: Any = None  # its R factor

    def factor(self, nts: list, pres: float, dres: float) -> bool:
        """Form and factor M at the NT scalings ``nts``; False where it is not positive
        definite and the QR path does not fit."""
        cp_, blas, N = self.cp_, self.blas, self.cp_.N
        Vs = [rti @ rti.T for _, rti, _ in nts]  # W^-1
        self.use_qr = False  # QR only where the Cholesky factorization fails
        fac = None
        t_in = time.perf_counter()
        if not self.batched:
            M = cp_.schur(Vs)
            dM = np.diag(M)
            dg = np.sqrt(np.maximum(dM, 1e-30 * max(1.0, float(np.max(dM)))))
            Ms = M / dg[:, None] / dg[None, :]  # Jacobi equilibration before Cholesky
            t_fac0 = time.perf_counter()
            self.t_schur += t_fac0 - t_in
            for shift in (0.0, 1e-13, 1e-10):
                try:
                    Ms[np.diag_indices_from(Ms)] += shift
                    fac = scipy.linalg.cho_factor(Ms, lower=True, check_finite=False)
                    break
                except np.linalg.LinAlgError:
                    continue
            self.t_factor += time.perf_counter() - t_fac0
        else:
            # large: M formed into one reused buffer (upper triangle), factored in place
            # (in single precision far from the optimum, see MIXED_ABOVE). Only the
            # single-precision copy is equilibrated (its range; scaled while it is
            # made): Cholesky in double is unaffected by a diagonal scaling (its
            # rounding errors scale with it, van der Sluis), and a pass over M costs time.
            self.single = self.single and max(pres, dres) > MIXED_ABOVE
            shift = 0.0
            for step in (0.0, 1e-13, 1e-10):
                # (re)formed on each try: the factorization overwrites it
                self.Mbuf = cp_.schur_batched(Vs, out=self.Mbuf, full=False)
                Mbuf = self.Mbuf
                dM = Mbuf.diagonal().copy()
                dg = np.sqrt(np.maximum(dM, 1e-30 * max(1.0, float(np.max(dM)))))
                shift += step
                if shift:  # relative to the diagonal: + shift I after equilibration
                    Mbuf.reshape(-1)[:: N + 1] += shift * dg * dg
                # the upper triangle of the C-ordered M is the lower one of M^T
                info = 1
                if self.single:
                    if self.M32 is None:
                        self.M32 = np.empty((N, N), dtype=np.float32)
                    # (Mbuf kept: the check, or double if need be)
                    _upper_to_single(Mbuf, 1.0 / dg, self.M32)
                    t_fac0 = time.perf_counter()
                    self.t_schur += t_fac0 - t_in
                    if blas is not None:
                        blas.many()
                    Lc, info = _spotrf(self.M32.T, lower=1, overwrite_a=1, clean=0)
                    self.single = info == 0
                else:
                    t_fac0 = time.perf_counter()
                    self.t_schur += t_fac0 - t_in
                    if blas is not None:
                        blas.many()
                if info != 0:
                    Lc, info = _potrf(Mbuf.T, lower=1, overwrite_a=1, clean=0)
                if blas is not None:
                    blas.few()
                t_in = time.perf_counter()
                self.t_factor += t_in - t_fac0
                if info == 0:
                    fac = (Lc, True)
                    break
        self.dg = dg
        if fac is None:
            if not self.fits:
                return False
            self.use_qr = True
        if self.use_qr:
            # R of a QR factorization of [H^1/2; G]: R^T R = M without forming M
            Gm = cp_.scaled_operator([rti for _, rti, _ in nts])
            Hhalf = _h_half(cp_)
            if Hhalf is not None:
                Gm = np.vstack([Hhalf, Gm])
            self.Gm = Gm
            self.Rq = scipy.linalg.qr(Gm, mode="r", check_finite=False)[0][: cp_.N]
            fac = None
        self.fac = fac
        return True

    def is_single(self) -> bool:
        """Whether the current factor is the single-precision one."""
        return self.fac is not None and self.fac[0].dtype == np.float32

    def refactor_double(self) -> bool:
        """The large path's factorization again in double precision (the single one's
        solve failed its check); False where M is not positive definite."""
        self.single = False
        t_fac0 = time.perf_counter()
        if self.blas is not None:
            self.blas.many()
        Lc, info = _potrf(self.Mbuf.T, lower=1, overwrite_a=1, clean=0)
        if self.blas is not None:
            self.blas.few()
        self.t_factor += time.perf_counter() - t_fac0
        if info != 0:
            return False
        self.fac = (Lc, True)
        return True

    def sol(self, v: np.ndarray) -> np.ndarray:
        """``M^-1 v`` with the current factor (one or more right-hand sides)."""
        fac, dg = self.fac, self.dg
        if fac is None:
            w = scipy.linalg.solve_triangular(self.Rq, v, trans="T", check_finite=False)
            return scipy.linalg.solve_triangular(self.Rq, w, check_finite=False)
        if self.batched:
            if fac[0].dtype == np.float64:  # (factor of M itself)
                return _chol_solve(fac[0], v)
            dgv = dg if v.ndim == 1 else dg[:, None]  # (of the equilibrated M)
            return _chol_solve(fac[0], v / dgv) / dgv
        return scipy.linalg.cho_solve(fac, v / dg, check_finite=False) / dg


class _Newton:
    """The Newton system of one iteration, solved through the factored Schur complement
    in the scaled space (``X~ = rti^T X rti``), where the data are O(lambda): no product
    with W^-1 (entries up to 1/mu) is ever formed.

    Every direction is computed and carried in the scaled space: ds~ = rti^T ds rti,
    dz~ = r^T dz r (so that ds~ + dz~ = Y and rti^T A(dx) rti = G dx); ds and dz
    themselves are formed once, for the step taken (:func:`_take_step`).
    """

    def __init__(self, cp_: Compiled, sc: _Schur, nts: list, C0: list[np.ndarray],
                 p: _Point, tau: float, kap: float) -> None:
        cones = cp_.cones
        self.cp_, self.sc, self.nts, self.p = cp_, sc, nts, p
        self.tau, self.kap = tau, kap
        self.ncn = ncn = len(cones)
        self.rtis = rtis = [rti for _, rti, _ in nts]
        if sc.use_qr:
            sizes = [cn.d * (cn.d + 1) // 2 for cn in cones]
            Gm = sc.Gm
            self.Gc = Gm[Gm.shape[0] - sum(sizes):]
            self.cuts = np.cumsum([0] + sizes)
        elif sc.batched:
            # large cones: the scaled factors once, no congruence per application
            self.st = cp_.scaled_terms(rtis)
        self.C0t = [rtis[k].T @ C0[k] @ rtis[k] for k in range(ncn)]
        self.rzt = [rtis[k].T @ p.rz[k] @ rtis[k] for k in range(ncn)]
        self.rc_a = [-np.diag(lam**2) for _, _, lam in nts]  # the predictor's complementarity
        self.cHx = cp_.c + 2.0 * p.hx / tau

    def Gap(self, v: np.ndarray) -> list[np.ndarray]:
        """The scaled operator ``rti^T A(v) rti``, per cone."""
        cp_, ncn = self.cp_, self.ncn
        if self.sc.use_qr:
            y = self.Gc @ v
            cuts = self.cuts
            return [_smat(y[cuts[k]:cuts[k + 1]], cp_.cones[k].d) for k in range(ncn)]
        if self.sc.batched:
            return cp_.forward(v, self.st)
        rtis = self.rtis
        return [rtis[k].T @ F @ rtis[k] for k, F in enumerate(cp_.forward(v))]

    def GTap(self, Xs: list[np.ndarray]) -> np.ndarray:
        """Its adjoint."""
        cp_ = self.cp_
        if self.sc.use_qr:
            return self.Gc.T @ np.concatenate([_svec((X + X.T) / 2) for X in Xs])
        if self.sc.batched:
            return cp_.adjoint(Xs, self.st)
        rtis = self.rtis
        return cp_.adjoint([rtis[k] @ X @ rtis[k].T for k, X in enumerate(Xs)])

    def ys_of(self, rcs: list[np.ndarray]) -> list[np.ndarray]:
        """``Y_k = rc_k <> lambda_k`` (inverse of the Jordan product with diag(lambda))."""
        nts = self.nts
        return [2.0 * rcs[k] / (nts[k][2][:, None] + nts[k][2][None, :])
                for k in range(self.ncn)]

    def first_solves(self) -> bool:
        """``dx2 = -M^-1 (c + G^T C0~)`` (the tau column of the system) and, on large
        problems, the predictor's first solve with it (two right-hand sides); a
        single-precision factor's solve is checked on the double matrix and refactored
        in double where it fails the check. False where M is not positive definite."""
        sc, c, ncn = self.sc, self.cp_.c, self.ncn
        C0t, rzt, p, tau, kap = self.C0t, self.rzt, self.p, self.tau, self.kap
        if sc.batched:
            # dx2 and the predictor's first solve in one call (two right-hand sides)
            rhs = np.column_stack(
                [c + self.GTap(C0t),
                 -p.rx + self.GTap([Y + R for Y, R in zip(self.ys_of(self.rc_a), rzt,
                                                          strict=True)])])
            both = sc.sol(rhs)
            if sc.is_single():
                # the single factor's solve checked on the double (equilibrated) matrix
                if _upper_residual(sc.Mbuf, both, rhs, 1.0 / sc.dg) > MIXED_RTOL:
                    if not sc.refactor_double():
                        return False
                    both = sc.sol(rhs)
                else:
                    sc.n_single += 1
            dx2, self.dx1_a = -both[:, 0], both[:, 1]
        else:
            dx2, self.dx1_a = -sc.sol(c + self.GTap(C0t)), None
        Gdx2 = self.Gap(dx2)
        self.dx2 = dx2
        self.dz2t = dz2t = [-C0t[k] - Gdx2[k] for k in range(ncn)]
        self.den0 = -kap / tau + float(self.cHx @ dx2) + sum(
            float(np.sum(C0t[k] * dz2t[k])) for k in range(ncn)) - p.xHx / tau**2
        return True

    def solve_full(self, r1, r2t, r3, Ys, r5, dx1=None):
        """The Newton system

        ``H dx - A^* dz + c dtau = r1``, ``ds - A dx - C0 dtau = r2``,
        ``dkap + (c + 2 H x / tau)^T dx + <C0, dz> - (x^T H x / tau^2) dtau = r3``,
        ``ds + W dz W = r Y r^T``, ``kap dtau + tau dkap = r5``

        through the Schur complement, in the scaled space (``r2t = rti^T r2 rti``, None
        for 0; ``Ys``: the scaled right-hand sides Y of the complementarity rows;
        ``dx1``: ``M^-1 (r1 + G^T bt)`` where already solved); returns ``(dx, ds~, dz~,
        dtau, dkap)``.
        """
        ncn, C0t, tau, kap = self.ncn, self.C0t, self.tau, self.kap
        bt = Ys if r2t is None else [Ys[k] - r2t[k] for k in range(ncn)]
        if dx1 is None:
            dx1 = self.sc.sol(r1 + self.GTap(bt))
        Gdx1 = self.Gap(dx1)
        dz1t = [bt[k] - Gdx1[k] for k in range(ncn)]
        num = r3 - r5 / tau - float(self.cHx @ dx1) - sum(
            float(np.sum(C0t[k] * dz1t[k])) for k in range(ncn))
        dtau = num / self.den0
        dx = dx1 + dtau * self.dx2
        dzt = [dz1t[k] + dtau * self.dz2t[k] for k in range(ncn)]
        dst = [Ys[k] - dzt[k] for k in range(ncn)]  # (ds~ + dz~ = Y)
        dkap = (r5 - kap * dtau) / tau
        return dx, dst, dzt, dtau, dkap

    def direction(self, eta, rcs, rkap, refine=True, dx1=None):
        """The direction with residual weight ``eta``, complementarity right-hand sides
        ``rcs`` and ``rkap``, iteratively refined near the optimum (:data:`REFINE`)."""
        ncn, C0t, tau, kap, p = self.ncn, self.C0t, self.tau, self.kap, self.p
        Ys = self.ys_of(rcs)
        r1, r3 = -eta * p.rx, -eta * p.rt
        r2t = None if eta == 0.0 else [-eta * R for R in self.rzt]
        d = self.solve_full(r1, r2t, r3, Ys, rkap, dx1)
        for _ in range(REFINE if refine and (p.score < REFINE_BELOW or kap > tau) else 0):
            # iterative refinement on the whole Newton system (near the optimum)
            dx, dst, dzt, dtau, dkap = d
            Gdx = self.Gap(dx)
            e1 = r1 - (self.cp_.hx(dx) - self.GTap(dzt) + self.cp_.c * dtau)
            e2t = [(0.0 if r2t is None else r2t[k])
                   - (dst[k] - Gdx[k] - C0t[k] * dtau) for k in range(ncn)]
            e3 = r3 - (dkap + float(self.cHx @ dx) + sum(
                float(np.sum(C0t[k] * dzt[k])) for k in range(ncn)) - p.xHx / tau**2 * dtau)
            e4 = [Ys[k] - (dst[k] + dzt[k]) for k in range(ncn)]
            e5 = rkap - (kap * dtau + tau * dkap)
            c_ = self.solve_full(e1, e2t, e3, e4, e5)
            d = _add_dir(d, c_)
        return d

    def step_len(self, dst, dzt, dtau, dkap, cap=None):
        """Largest step along ``(ds~, dz~, dtau, dkap)`` in the cones (``cap``: only
        ``min(cap, step)`` is wanted; a cone with ``diag(lam) + a d~`` positive definite
        at the current ``a`` cannot lower it: no eigenvalues)."""
        a = math.inf if cap is None else cap
        for k in range(self.ncn):
            lam = self.nts[k][2]
            for dt in (dst[k], dzt[k]):
                if cap is None or not _pd_at(lam, dt, a):
                    a = min(a, _max_step(lam, dt, self.sc.batched))
        if dtau < 0:
            a = min(a, -self.tau / dtau)
        if dkap < 0:
            a = min(a, -self.kap / dkap)
        return a


def _correct(nw: _Newton, d: tuple, sigma: float, mu: float,
             n_max: int = CORRECTORS) -> tuple[tuple, float]:
    """Up to ``n_max`` of Gondzio's centrality correctors on the direction ``d`` (large
    problems: the factorization of M is most of an iteration, a solve with it a few
    percent, so extra solves that lengthen the step pay; docs/solver.md, "Large
    problems" and "Centrality correctors on small problems"); returns the direction and
    its step to the boundary (capped at ``1 / STEP``)."""
    tau, kap = nw.tau, nw.kap
    cap = 1.0 / STEP  # (a step beyond this is cut to 1 anyway)
    al = nw.step_len(*d[1:], cap)
    n_corr = 0
    while n_corr < n_max and al < cap:
        at = min(1.0, CORR_TRIAL * al + CORR_ADD)
        lo, hi = CORR_LO * sigma * mu, CORR_HI * sigma * mu
        rcc = [_centrality_rhs(nw.nts[k][2], d[1][k], d[2][k], at, lo, hi)
               for k in range(nw.ncn)]
        vk = (tau + at * d[3]) * (kap + at * d[4])
        rk = max(min(max(vk, lo), hi) - vk, -hi)
        # refined only while kappa > tau (where the main directions are, heading
        # for a certificate); near the optimum a correction is small against the
        # refined direction
        nd = _add_dir(d, nw.direction(0.0, rcc, rk, refine=kap > tau))
        al_c = nw.step_len(*nd[1:], cap)
        if al_c < CORR_GAIN * al:
            break
        d, al = nd, al_c
        n_corr += 1
    return d, al


def _take_step(cp_: Compiled, C0: list[np.ndarray], rtis: list[np.ndarray], p: _Point,
               d: tuple, a: float, sigma: float, x, s, z, tau: float, kap: float):
    """The step ``a`` along ``d``, shortened where rounding leaves the cone; returns the
    new ``(x, s, z, tau, kap)`` and the step taken."""
    ncn = len(cp_.cones)
    # the step's ds from the primal equation ds - A dx - C0 dtau = -(1 - sigma) rz
    # (every corrector's r2 is 0; the primal residual then falls by the step to
    # rounding), dz = rti dz~ rti^T
    dx, _, dzt, dtau, dkap = d
    Adx = cp_.forward(dx)
    ds = [Adx[k] + C0[k] * dtau - (1.0 - sigma) * p.rz[k] for k in range(ncn)]
    dz = [rtis[k] @ dzt[k] @ rtis[k].T for k in range(ncn)]
    for _ in range(20):  # back off where rounding leaves the cone (Cholesky fails)
        s_new = [(S + a * D + (S + a * D).T) / 2 for S, D in zip(s, ds, strict=True)]
        z_new = [(Z + a * D + (Z + a * D).T) / 2 for Z, D in zip(z, dz, strict=True)]
        try:
            for X in s_new + z_new:
                np.linalg.cholesky(X)
            break
        except np.linalg.LinAlgError:
            a *= 0.7
    x = x + a * dx
    s, z = s_new, z_new
    tau = tau + a * dtau
    kap = kap + a * dkap
    return x, s, z, tau, kap, a


def _solve_loop(cp_: Compiled, *, tol: float, tol_feas: float, max_iter: int,
                warm: NativeResult | None, verbose: bool, qr_size: int | None, t0: float,
                blas: _BlasThreads | None, z0: float | None = None,
                correctors: int | None = None) -> NativeResult:
    """The iteration of :func:`solve` (numpy); ``blas`` (large problems) switches the
    BLAS threads around the factorization; ``z0``: the cold start's multiplier scale
    (default :func:`cold_scale`); ``correctors``: the most centrality correctors per
    iteration (default :func:`corrector_count`)."""
    cones = cp_.cones
    nu = sum(cn.d for cn in cones)
    C0 = [cn.C0 for cn in cones]
    nC0 = math.sqrt(sum(float(np.sum(X * X)) for X in C0))
    nc = float(np.linalg.norm(cp_.c))
    qr_size = QR_SIZE if qr_size is None else qr_size
    sc = _Schur(cp_, qr_size, blas)
    rx_due = None  # after a single-precision step: the dual residual it had to reach

    x, s, z, tau, kap = _start(cp_, warm, z0)
    n_corr = corrector_count(cp_) if correctors is None else correctors
    sfac = centering_factor(cp_)

    status, msg = "failed", "iteration limit"
    it = 0
    res: dict[str, float] = {}
    best = None
    for it in range(max_iter + 1):
        # -- residuals, and termination on the normalized iterate
        p = _measure(cp_, C0, nu, nC0, nc, x, s, z, tau, kap)
        if rx_due is not None and p.nrx > rx_due:
            sc.single = False  # the single factor's direction did not reduce it (MIXED_ABOVE)
        rx_due = None
        res = p.res
        if verbose:
            print(f"{it:3d} pobj {res['pobj']:+.8e} dobj {res['dobj']:+.8e} "
                  f"pres {res['primal']:.1e} dres {res['dual']:.1e} "
                  f"gap {res['gap']:.1e} tau {tau:.1e} kap {kap:.1e} <C0,z> {p.C0z:.1e} "
                  f"|A*z| {np.linalg.norm(p.Atz):.1e} |x| {np.linalg.norm(x):.1e}")
        if best is None or p.score < best[0]:
            best = (p.score, x / tau, [S / tau for S in s], [Z / tau for Z in z], dict(res),
                    it)
        end = _verdict(p, best, it, s=s, tau=tau, kap=kap, tol=tol, tol_feas=tol_feas,
                       max_iter=max_iter)
        if end is not None:
            status, msg = end
            break
        # -- scaling and Schur complement
        try:
            nts = [_nt(S, Z) for S, Z in zip(s, z, strict=True)]
        except np.linalg.LinAlgError:
            msg = "lost positive definiteness"
            break
        if not sc.factor(nts, res["primal"], res["dual"]):
            msg = "Schur complement not positive definite"
            break
        # -- the Newton system
        nw = _Newton(cp_, sc, nts, C0, p, tau, kap)
        if not nw.first_solves():
            msg = "Schur complement not positive definite"
            break
        # predictor (affine scaling)
        dxa, dsa, dza, dta, dka = nw.direction(1.0, nw.rc_a, -tau * kap, dx1=nw.dx1_a)
        aa = min(1.0, nw.step_len(dsa, dza, dta, dka, 1.0 if sc.batched else None))
        sigma = sfac * (1.0 - aa) ** 3
        # corrector: sigma mu I - lambda o lambda - (ds~ o dz~)
        mu = p.mu
        rcs = []
        for k in range(nw.ncn):
            lam = nts[k][2]
            J = (dsa[k] @ dza[k] + dza[k] @ dsa[k]) / 2
            rcs.append(sigma * mu * np.eye(len(lam)) - np.diag(lam**2) - J)
        d = nw.direction(1.0 - sigma, rcs, sigma * mu - tau * kap - dta * dka)
        if not sc.batched and n_corr == 0:
            a = min(1.0, STEP * nw.step_len(*d[1:]))
        else:
            d, al = _correct(nw, d, sigma, mu, n_corr)
            a = min(1.0, STEP * al)
            if sc.is_single():
                if a < MIXED_MIN_STEP:
                    # a short step along a single-precision direction: the iteration is
                    # redone in double precision (from the same point)
                    sc.single = False
                    sc.n_single -= 1
                    continue
                # the step lowers rx to (1 - a (1 - sigma)) rx with an exact direction:
                # at least half of that fall is due (else double from then on)
                if MIXED_FALL is not None:
                    rx_due = (1.0 - MIXED_FALL * a * (1.0 - sigma)) * p.nrx
        # -- the step
        x, s, z, tau, kap, a = _take_step(cp_, C0, nw.rtis, p, d, a, sigma, x, s, z, tau, kap)
        if a < 1e-10:
            msg = "step too short"
            break
    out = _result(cp_, status, msg, it, x, s, z, tau, kap, best, res,
                  time.perf_counter() - t0)
    out.single_iterations = sc.n_single
    out.schur_time_s, out.factor_time_s = sc.t_schur, sc.t_factor
    return out
