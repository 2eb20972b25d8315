"""The numpy iteration of :func:`~hinfwalk.design.backends.native.solve`."""

# ruff: noqa: B023 - the closures of the iteration loop are called within their iteration
from __future__ import annotations

import math
import time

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
from hinfwalk.design.backends.native.result import NativeResult, _result, _start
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


def _solve_loop(cp_: Compiled, *, tol: float, tol_feas: float, max_iter: int,
                warm: NativeResult | None, verbose: bool, qr_size: int | None, t0: float,
                blas: _BlasThreads | None, z0: float | None = None) -> NativeResult:
    """The iteration of :func:`solve` (numpy); ``blas`` (large problems) switches the
    BLAS threads around the factorization; ``z0``: the cold start's multiplier scale
    (default :func:`cold_scale`)."""
    cones = cp_.cones
    nu = sum(cn.d for cn in cones)
    c, N = cp_.c, cp_.N
    C0 = [cn.C0 for cn in cones]
    nC0 = math.sqrt(sum(float(np.sum(X * X)) for X in C0))
    nc = float(np.linalg.norm(c))
    Hx = cp_.hx
    qr_size = QR_SIZE if qr_size is None else qr_size
    Mbuf = None  # the Schur complement, formed and factored in place every iteration
    M32 = None  # its single-precision copy (factored while ``single`` holds)
    single = MIXED_ABOVE > 0  # single-precision factorizations still allowed (monotone)
    n_single = 0
    t_schur = t_factor = 0.0  # seconds forming / factoring the Schur complement
    rx_due = None  # after a single-precision step: the dual residual it had to reach

    x, s, z, tau, kap = _start(cp_, warm, z0)

    status, msg = "failed", "iteration limit"
    it = 0
    res: dict[str, float] = {}
    best = None
    for it in range(max_iter + 1):
        Ax = cp_.forward(x)
        Atz = cp_.adjoint(z)
        hx = Hx(x)
        xHx = float(x @ hx)
        rx = hx - Atz + c * tau
        rz = [S - F - Cc * tau for S, F, Cc in zip(s, Ax, C0, strict=True)]
        nrx = float(np.linalg.norm(rx))
        if rx_due is not None and nrx > rx_due:
            single = False  # the single factor's direction did not reduce it (MIXED_ABOVE)
        rx_due = None
        C0z = sum(float(np.sum(Cc * Z)) for Cc, Z in zip(C0, z, strict=True))
        cx = float(c @ x)
        rt = kap + cx + C0z + xHx / tau
        sz = sum(float(np.sum(S * Z)) for S, Z in zip(s, z, strict=True))
        mu = (sz + tau * kap) / (nu + 1)
        # -- termination on the normalized iterate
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
        if verbose:
            print(f"{it:3d} pobj {pobj:+.8e} dobj {dobj:+.8e} pres {pres:.1e} dres {dres:.1e} "
                  f"gap {gap:.1e} tau {tau:.1e} kap {kap:.1e} <C0,z> {C0z:.1e} "
                  f"|A*z| {np.linalg.norm(Atz):.1e} |x| {np.linalg.norm(x):.1e}")
        score = max(pres, dres, min(gap, gap_rel))
        if best is None or score < best[0]:
            best = (score, x / tau, [S / tau for S in s], [Z / tau for Z in z], dict(res), it)
        if pres <= tol_feas and dres <= tol_feas and (gap <= tol or gap_rel <= tol):
            status, msg = "optimal", ""
            break
        if best[0] <= 1e-4 and best[0] < score and it - best[5] >= STALL and kap < tau:
            # (no stall while kappa > tau: the iterate heads for a certificate)
            msg = f"no progress in {STALL} iterations"
            break
        # infeasibility certificates (unnormalized iterate)
        # z >= 0 with ||A^*(z)|| <= t (-<C0, z>) proves <z, C0 + A(x)> < 0, i.e. no
        # feasible x, for every ||x|| < 1 / t (scaled units, where designs have
        # ||x|| = O(1..100))
        if C0z < 0 and float(np.linalg.norm(Atz)) <= TOL_INFEAS * -C0z:
            status, msg = "infeasible", "primal infeasible (dual certificate)"
            break
        if cx < 0:
            As_ = math.sqrt(sum(float(np.sum((S - F) ** 2)) for S, F in zip(s, Ax, strict=True)))
            if As_ <= tol * -cx and float(np.linalg.norm(hx)) <= tol * -cx:
                status, msg = "unbounded", "dual infeasible (primal ray)"
                break
        if it == max_iter:
            break
        if tau < 1e-60 * max(1.0, kap):
            msg = "tau vanished without a certificate within TOL_INFEAS"
            break
        # -- scaling and Schur complement
        try:
            nts = [_nt(S, Z) for S, Z in zip(s, z, strict=True)]
        except np.linalg.LinAlgError:
            msg = "lost positive definiteness"
            break
        Vs = [rti @ rti.T for _, rti, _ in nts]  # W^-1
        # Cholesky of the Schur complement; should it fail (not positive definite in
        # floating point), a QR factorization of the scaled operator, if it fits qr_size
        fits = qr_size is not None and cp_.N * sum(cn.d**2 for cn in cones) <= qr_size
        use_qr = False  # QR only where the Cholesky factorization fails
        fac = None
        batched = N >= BATCHED_N
        t_in = time.perf_counter()
        if not batched:
            M = cp_.schur(Vs)
            dM = np.diag(M)
            dg = np.sqrt(np.maximum(dM, 1e-30 * max(1.0, float(np.max(dM)))))
            Ms = M / dg[:, None] / dg[None, :]  # Jacobi equilibration before Cholesky
            t_fac0 = time.perf_counter()
            t_schur += t_fac0 - t_in
            for shift in (0.0, 1e-13, 1e-10):
                try:
                    Ms[np.diag_indices_from(Ms)] += shift
                    fac = scipy.linalg.cho_factor(Ms, lower=True, check_finite=False)
                    break
                except np.linalg.LinAlgError:
                    continue
            t_factor += time.perf_counter() - t_fac0
        else:
            # large: M formed into one reused buffer (upper triangle), factored in place
            # (in single precision far from the optimum, see MIXED_ABOVE). Only the
            # single-precision copy is equilibrated (its range; scaled while it is
            # made): Cholesky in double is unaffected by a diagonal scaling (its
            # rounding errors scale with it, van der Sluis), and the pass over M cost
            # ~9 ms an iteration at order 3047.
            single = single and max(pres, dres) > MIXED_ABOVE
            shift = 0.0
            for step in (0.0, 1e-13, 1e-10):
                # (re)formed on each try: the factorization overwrites it
                Mbuf = cp_.schur_batched(Vs, out=Mbuf, full=False)
                dM = Mbuf.diagonal().copy()
                dg = np.sqrt(np.maximum(dM, 1e-30 * max(1.0, float(np.max(dM)))))
                shift += step
                if shift:  # relative to the diagonal: + shift I after equilibration
                    Mbuf.reshape(-1)[:: N + 1] += shift * dg * dg
                # the upper triangle of the C-ordered M is the lower one of M^T
                info = 1
                if single:
                    if M32 is None:
                        M32 = np.empty((N, N), dtype=np.float32)
                    # (Mbuf kept: the check, or double if need be)
                    _upper_to_single(Mbuf, 1.0 / dg, M32)
                    t_fac0 = time.perf_counter()
                    t_schur += t_fac0 - t_in
                    if blas is not None:
                        blas.many()
                    Lc, info = _spotrf(M32.T, lower=1, overwrite_a=1, clean=0)
                    single = info == 0
                else:
                    t_fac0 = time.perf_counter()
                    t_schur += t_fac0 - t_in
                    if blas is not None:
                        blas.many()
                if info != 0:
                    Lc, info = _potrf(Mbuf.T, lower=1, overwrite_a=1, clean=0)
                if blas is not None:
                    blas.few()
                t_in = time.perf_counter()
                t_factor += t_in - t_fac0
                if info == 0:
                    fac = (Lc, True)
                    break
        if fac is None:
            if not fits:
                msg = "Schur complement not positive definite"
                break
            use_qr = True
        if use_qr:
            # R of a QR factorization of [H^1/2; G]: R^T R = M without forming M
            Gm = cp_.scaled_operator([rti for _, rti, _ in nts])
            Hhalf = _h_half(cp_)
            if Hhalf is not None:
                Gm = np.vstack([Hhalf, Gm])
            Rq = scipy.linalg.qr(Gm, mode="r", check_finite=False)[0][: cp_.N]
            fac = None

        def sol(v):
            if fac is None:
                w = scipy.linalg.solve_triangular(Rq, v, trans="T", check_finite=False)
                return scipy.linalg.solve_triangular(Rq, w, check_finite=False)
            if batched:
                if fac[0].dtype == np.float64:  # (factor of M itself)
                    return _chol_solve(fac[0], v)
                dgv = dg if v.ndim == 1 else dg[:, None]  # (of the equilibrated M)
                return _chol_solve(fac[0], v / dgv) / dgv
            return scipy.linalg.cho_solve(fac, v / dg, check_finite=False) / dg

        ncn = len(cones)
        rtis = [rti for _, rti, _ in nts]
        # the whole solve in the scaled space (X~ = rti^T X rti), where the data are
        # O(lambda): no product with W^-1 (entries up to 1/mu) is ever formed
        if use_qr:
            sizes = [cn.d * (cn.d + 1) // 2 for cn in cones]
            Gc = Gm[Gm.shape[0] - sum(sizes):]
            cuts = np.cumsum([0] + sizes)

            def Gap(v):
                y = Gc @ v
                return [_smat(y[cuts[k]:cuts[k + 1]], cones[k].d) for k in range(ncn)]

            def GTap(Xs):
                return Gc.T @ np.concatenate([_svec((X + X.T) / 2) for X in Xs])
        elif batched:
            # large cones: the scaled factors once, no congruence per application
            st = cp_.scaled_terms(rtis)

            def Gap(v):
                return cp_.forward(v, st)

            def GTap(Xs):
                return cp_.adjoint(Xs, st)
        else:
            def Gap(v):
                return [rtis[k].T @ F @ rtis[k] for k, F in enumerate(cp_.forward(v))]

            def GTap(Xs):
                return cp_.adjoint([rtis[k] @ X @ rtis[k].T for k, X in enumerate(Xs)])

        def ys_of(rcs):
            # Y_k = rc_k <> lambda_k (inverse of the Jordan product with diag(lambda))
            return [2.0 * rcs[k] / (nts[k][2][:, None] + nts[k][2][None, :])
                    for k in range(ncn)]

        # Every direction is computed and carried in the scaled space: ds~ = rti^T ds rti,
        # dz~ = r^T dz r (so that ds~ + dz~ = Y and rti^T A(dx) rti = G dx); ds and dz
        # themselves are formed once, for the step taken.
        C0t = [rtis[k].T @ C0[k] @ rtis[k] for k in range(ncn)]
        rzt = [rtis[k].T @ rz[k] @ rtis[k] for k in range(ncn)]
        rc_a = [-np.diag(lam**2) for _, _, lam in nts]  # the predictor's complementarity
        if batched:
            # dx2 and the predictor's first solve in one call (two right-hand sides)
            rhs = np.column_stack(
                [c + GTap(C0t), -rx + GTap([Y + R for Y, R in zip(ys_of(rc_a), rzt, strict=True)])])
            both = sol(rhs)
            if fac is not None and fac[0].dtype == np.float32:
                # the single factor's solve checked on the double (equilibrated) matrix
                if _upper_residual(Mbuf, both, rhs, 1.0 / dg) > MIXED_RTOL:
                    single = False
                    t_fac0 = time.perf_counter()
                    if blas is not None:
                        blas.many()
                    Lc, info = _potrf(Mbuf.T, lower=1, overwrite_a=1, clean=0)
                    if blas is not None:
                        blas.few()
                    t_factor += time.perf_counter() - t_fac0
                    if info != 0:
                        msg = "Schur complement not positive definite"
                        break
                    fac = (Lc, True)
                    both = sol(rhs)
                else:
                    n_single += 1
            dx2, dx1_a = -both[:, 0], both[:, 1]
        else:
            dx2, dx1_a = -sol(c + GTap(C0t)), None
        Gdx2 = Gap(dx2)
        dz2t = [-C0t[k] - Gdx2[k] for k in range(ncn)]
        cHx = c + 2.0 * hx / tau
        den0 = -kap / tau + float(cHx @ dx2) + sum(
            float(np.sum(C0t[k] * dz2t[k])) for k in range(ncn)) - xHx / tau**2

        def solve_full(r1, r2t, r3, Ys, r5, dx1=None):
            # the Newton system   H dx - A^* dz + c dtau = r1,  ds - A dx - C0 dtau = r2,
            # dkap + (c + 2 H x / tau)^T dx + <C0, dz> - (x^T H x / tau^2) dtau = r3,
            # ds + W dz W = r Y r^T,  kap dtau + tau dkap = r5,  through the Schur
            # complement, in the scaled space (r2t = rti^T r2 rti, None for 0; Ys: the
            # scaled right-hand sides Y of the complementarity rows; dx1: M^-1 (r1 +
            # G^T bt) where already solved); returns (dx, ds~, dz~, dtau, dkap)
            bt = Ys if r2t is None else [Ys[k] - r2t[k] for k in range(ncn)]
            if dx1 is None:
                dx1 = sol(r1 + GTap(bt))
            Gdx1 = Gap(dx1)
            dz1t = [bt[k] - Gdx1[k] for k in range(ncn)]
            num = r3 - r5 / tau - float(cHx @ dx1) - sum(
                float(np.sum(C0t[k] * dz1t[k])) for k in range(ncn))
            dtau = num / den0
            dx = dx1 + dtau * dx2
            dzt = [dz1t[k] + dtau * dz2t[k] for k in range(ncn)]
            dst = [Ys[k] - dzt[k] for k in range(ncn)]  # (ds~ + dz~ = Y)
            dkap = (r5 - kap * dtau) / tau
            return dx, dst, dzt, dtau, dkap

        def direction(eta, rcs, rkap, refine=True, dx1=None):
            Ys = ys_of(rcs)
            r1, r3 = -eta * rx, -eta * rt
            r2t = None if eta == 0.0 else [-eta * R for R in rzt]
            d = solve_full(r1, r2t, r3, Ys, rkap, dx1)
            for _ in range(REFINE if refine and (score < REFINE_BELOW or kap > tau) else 0):
                # iterative refinement on the whole Newton system (near the optimum)
                dx, dst, dzt, dtau, dkap = d
                Gdx = Gap(dx)
                e1 = r1 - (Hx(dx) - GTap(dzt) + c * dtau)
                e2t = [(0.0 if r2t is None else r2t[k])
                       - (dst[k] - Gdx[k] - C0t[k] * dtau) for k in range(ncn)]
                e3 = r3 - (dkap + float(cHx @ dx) + sum(
                    float(np.sum(C0t[k] * dzt[k])) for k in range(ncn)) - xHx / tau**2 * dtau)
                e4 = [Ys[k] - (dst[k] + dzt[k]) for k in range(ncn)]
                e5 = rkap - (kap * dtau + tau * dkap)
                c_ = solve_full(e1, e2t, e3, e4, e5)
                d = _add_dir(d, c_)
            return d

        def step_len(dst, dzt, dtau, dkap, cap=None):
            # (cap: only min(cap, step) is wanted; a cone with diag(lam) + a d~
            # positive definite at the current a cannot lower it: no eigenvalues)
            a = math.inf if cap is None else cap
            for k in range(ncn):
                lam = nts[k][2]
                for dt in (dst[k], dzt[k]):
                    if cap is None or not _pd_at(lam, dt, a):
                        a = min(a, _max_step(lam, dt, batched))
            if dtau < 0:
                a = min(a, -tau / dtau)
            if dkap < 0:
                a = min(a, -kap / dkap)
            return a

        # predictor (affine scaling)
        dxa, dsa, dza, dta, dka = direction(1.0, rc_a, -tau * kap, dx1=dx1_a)
        aa = min(1.0, step_len(dsa, dza, dta, dka, 1.0 if batched else None))
        sigma = (1.0 - aa) ** 3
        # corrector: sigma mu I - lambda o lambda - (ds~ o dz~)
        rcs = []
        for k in range(ncn):
            lam = nts[k][2]
            J = (dsa[k] @ dza[k] + dza[k] @ dsa[k]) / 2
            rcs.append(sigma * mu * np.eye(len(lam)) - np.diag(lam**2) - J)
        d = direction(1.0 - sigma, rcs, sigma * mu - tau * kap - dta * dka)
        if not batched:
            a = min(1.0, STEP * step_len(*d[1:]))
        else:
            # large problems: the factorization of M is most of an iteration, a solve
            # with it a few percent; centrality correctors (Gondzio) reuse it to lengthen
            # the step (talos-full: 33 -> 22 iterations, robust; 27 -> 19, hinf)
            cap = 1.0 / STEP  # (a step beyond this is cut to 1 anyway)
            al = step_len(*d[1:], cap)
            n_corr = 0
            while n_corr < CORRECTORS and al < cap:
                at = min(1.0, CORR_TRIAL * al + CORR_ADD)
                lo, hi = CORR_LO * sigma * mu, CORR_HI * sigma * mu
                rcc = [_centrality_rhs(nts[k][2], d[1][k], d[2][k], at, lo, hi)
                       for k in range(ncn)]
                vk = (tau + at * d[3]) * (kap + at * d[4])
                rk = max(min(max(vk, lo), hi) - vk, -hi)
                # refined only while kappa > tau (where the main directions are, heading
                # for a certificate); near the optimum a correction is small against the
                # refined direction (measured on talos-full: the same iterations)
                nd = _add_dir(d, direction(0.0, rcc, rk, refine=kap > tau))
                al_c = step_len(*nd[1:], cap)
                if al_c < CORR_GAIN * al:
                    break
                d, al = nd, al_c
                n_corr += 1
            a = min(1.0, STEP * al)
            if fac is not None and fac[0].dtype == np.float32:
                if a < MIXED_MIN_STEP:
                    # a short step along a single-precision direction: the iteration is
                    # redone in double precision (from the same point)
                    single = False
                    n_single -= 1
                    continue
                # the step lowers rx to (1 - a (1 - sigma)) rx with an exact direction:
                # at least half of that fall is due (else double from then on)
                if MIXED_FALL is not None:
                    rx_due = (1.0 - MIXED_FALL * a * (1.0 - sigma)) * nrx
        # the step's ds from the primal equation ds - A dx - C0 dtau = -(1 - sigma) rz
        # (every corrector's r2 is 0; the primal residual then falls by the step to
        # rounding), dz = rti dz~ rti^T
        dx, _, dzt, dtau, dkap = d
        Adx = cp_.forward(dx)
        ds = [Adx[k] + C0[k] * dtau - (1.0 - sigma) * rz[k] for k in range(ncn)]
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
        if a < 1e-10:
            msg = "step too short"
            break
    out = _result(cp_, status, msg, it, x, s, z, tau, kap, best, res,
                  time.perf_counter() - t0)
    out.single_iterations = n_single
    out.schur_time_s, out.factor_time_s = t_schur, t_factor
    return out

