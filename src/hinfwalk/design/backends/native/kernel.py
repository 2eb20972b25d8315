"""The iteration of :func:`hinfwalk.design.backends.native.solve`, compiled with numba.

On the small problems of the designs (tens of coordinates, LMIs of size 2..40) the
Python iteration spends almost all its time in numpy call overhead (hundreds of small
products, factorizations and index gathers per iteration). This module runs the *same*
algorithm — the homogeneous embedding with the quadratic objective, NT scaling,
Mehrotra's predictor-corrector, the Schur complement from the Kronecker structure of the
terms ``He(L X R)`` and ``x G`` (explicit loops, never the svec^2 matrix), its Cholesky
factorization after Jacobi equilibration with the same shifts, the same iterative
refinement rule, step rule, stall, acceptance and infeasibility tests, with the
constants of :mod:`~hinfwalk.design.backends.native` (passed in ``prm``) — as one
``numba.njit`` function, so that both paths agree to rounding (docs/solver.md, "The
compiled iteration": where rounding decides, e.g. near a stall, the iteration counts may
differ by a few).

* :func:`pack` turns a compiled problem (:class:`~hinfwalk.design.backends.native.Compiled`)
  into flat arrays (once per problem; cached on it).
* :func:`run` runs the compiled kernel on them; :func:`unflat` cuts its flat cone
  buffers back into matrices. :mod:`~hinfwalk.design.backends.native` builds its
  :class:`~hinfwalk.design.backends.native.NativeResult` from them (this module does
  not import that one: the dependency goes one way).
* :func:`ready` says whether the kernel runs without compiling in this process (loaded,
  or in numba's on-disk cache for this source and machine); where it does not, it
  starts :func:`compile_in_background` once, so that the compile (half a minute) is
  done out of the user's way while the numpy iteration answers.

The kernels are compiled on first use and cached on disk (``cache=True``): a later
process loads them instead of compiling. ``native.solve(engine="python")`` or the
environment variable ``HINFWALK_NATIVE_ENGINE=python`` force the Python iteration;
``HINFWALK_NATIVE_BACKGROUND=0`` keeps :func:`ready` from starting the background compile.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

try:  # numba is a dependency, but the Python path must work without it
    import numba

    AVAILABLE = True
    _njit = numba.njit(cache=True, nogil=True)
except ImportError:  # pragma: no cover - exercised only without numba
    AVAILABLE = False

    def _njit(f):
        return f

__all__ = ["AVAILABLE", "STATUS", "QR_CODE", "cached_on_disk", "compile_in_background", "flat",
           "message", "pack", "prefer", "ready", "run", "unflat", "wait_for_background"]

if AVAILABLE:
    # LAPACK routines numba does not wrap (in-place Cholesky, its triangular solves, one
    # eigenvalue), called by symbol name: scipy's LAPACK (scipy.linalg.cython_lapack, the
    # library numba's own np.linalg uses) registered under these names before any kernel
    # is compiled or loaded from the on-disk cache (a call by name keeps it cacheable)
    import llvmlite.binding as _llb
    from numba import types as _nbt
    from numba.extending import get_cython_function_address as _cython_address

    for _name in ("dpotrf", "dpotrs", "dsyevr"):
        _llb.add_symbol("hinfwalk_" + _name,
                        _cython_address("scipy.linalg.cython_lapack", _name))

    def _lapack(name: str, nargs: int):
        return _nbt.ExternalFunction("hinfwalk_" + name, _nbt.void(*([_nbt.voidptr] * nargs)))

    _dpotrf = _lapack("dpotrf", 5)
    _dpotrs = _lapack("dpotrs", 8)
    _dsyevr = _lapack("dsyevr", 21)

#: The compiled path is used by ``engine="auto"`` where ``N`` (coordinates) is at most
#: this and ``sum d_j^2`` (cone entries) at most :data:`AUTO_MAX_ENTRIES`: there the
#: compiled iteration is several times faster per iteration than the numpy loop, while
#: large problems are faster on the numpy loop's own large-problem path (single-precision
#: factorizations of the Schur complement). The per-iteration timings behind the
#: thresholds are in docs/solver.md ("The compiled iteration (numba)").
AUTO_MAX_N = 999
AUTO_MAX_ENTRIES = 40_000

# messages of the kernel's stop codes ({stall}: the stall count of the numpy loop)
_MSG = {0: "iteration limit", 1: "", 2: "no progress in {stall} iterations",
        3: "primal infeasible (dual certificate)", 4: "dual infeasible (primal ray)",
        5: "tau vanished without a certificate within TOL_INFEAS",
        6: "lost positive definiteness", 7: "Schur complement not positive definite",
        8: "step too short"}
#: The statuses of the kernel's stop codes (any other code: ``"failed"``).
STATUS = {1: "optimal", 3: "infeasible", 4: "unbounded"}
#: The stop code where the Python path would factor the scaled operator by QR.
QR_CODE = 9
#: Environment variable: ``0`` keeps :func:`ready` from compiling in the background.
BACKGROUND_ENV = "HINFWALK_NATIVE_BACKGROUND"
#: A background compile's lock older than this [s] is taken for a dead one's.
LOCK_STALE_S = 900.0


def message(code: int, stall: int) -> str:
    """The message of the kernel's stop ``code`` (``stall``: the stall count)."""
    return _MSG.get(int(code), f"stop code {int(code)}").format(stall=stall)


def prefer(cp_: Any) -> bool:
    """Whether ``engine="auto"`` runs ``cp_`` through the compiled path (size rule)."""
    return AVAILABLE and cp_.N <= AUTO_MAX_N and sum(
        cn.d * cn.d for cn in cp_.cones) <= AUTO_MAX_ENTRIES


def cached_on_disk() -> bool:
    """Whether this process can run the kernel without compiling it: loaded already, or
    an entry of numba's on-disk cache for this source file (its index is dropped by numba
    when the file changes) and this machine (numba's magic tuple: CPU and features).

    Reads numba's cache index (a private API): any failure reads as "not cached".
    """
    if not AVAILABLE:
        return False
    if _kernel.signatures:
        return True
    try:
        index = _kernel._cache._cache_file._load_index()
        magic = _kernel.targetctx.codegen().magic_tuple()
        return any(isinstance(k, tuple) and len(k) > 1 and k[1] == magic for k in index)
    except Exception:  # noqa: BLE001 - a private numba API
        return False


_BACKGROUND: int | None = None  # pid of the background compile this process started
_STARTED = False  # one background compile per process at most


def _lock_path() -> Path | None:
    try:
        return Path(_kernel._cache._cache_path) / "hinfwalk-native-compile.lock"
    except Exception:  # noqa: BLE001 - a private numba API
        return None


def compile_in_background() -> int | None:
    """Start a process (low priority, its own session, output discarded) that compiles
    the kernel into numba's on-disk cache, unless one runs already (its lock file in the
    cache folder) or this process started one; returns its pid (``None`` where none was
    started).

    The process runs :func:`hinfwalk.design.backends.native.warm_up` and exits; the next
    solve of any process finds the kernel in the cache (:func:`cached_on_disk`).
    """
    global _BACKGROUND, _STARTED
    if not AVAILABLE or _STARTED or not hasattr(os, "posix_spawn"):
        return None
    lock = _lock_path()
    if lock is None:
        return None
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
        if _lock_is_stale(lock):
            lock.unlink(missing_ok=True)
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except OSError:  # another process compiles, or the cache folder is not writable
        return None
    os.close(fd)
    _STARTED = True
    code = "\n".join([
        "import contextlib, os, sys",
        "from pathlib import Path",
        "with contextlib.suppress(OSError):",
        "    os.nice(10)",
        "try:",
        "    from hinfwalk.design.backends.native import warm_up",
        "    warm_up()",
        "finally:",
        "    Path(sys.argv[1]).unlink(missing_ok=True)",
    ])
    env = dict(os.environ, **{BACKGROUND_ENV: "0"})
    null = [(os.POSIX_SPAWN_OPEN, k, os.devnull, os.O_RDWR, 0) for k in (0, 1, 2)]
    try:  # (a pid, not a Popen: nothing to warn about when this process ends first)
        _BACKGROUND = os.posix_spawn(sys.executable, [sys.executable, "-c", code, str(lock)],
                                     env, file_actions=null, setsid=True)
    except OSError:
        lock.unlink(missing_ok=True)
        return None
    with contextlib.suppress(OSError):
        lock.write_text(str(_BACKGROUND))
    return _BACKGROUND


def _lock_is_stale(lock: Path) -> bool:
    """Whether a lock file is left by a compile that is gone (its pid is not running, e.g.
    killed before it could remove the lock) or older than :data:`LOCK_STALE_S`."""
    try:
        if time.time() - lock.stat().st_mtime > LOCK_STALE_S:
            return True
        text = lock.read_text().strip()
    except OSError:
        return False
    if not text.isdigit():
        return False  # being written by the process that holds it
    try:
        os.kill(int(text), 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False


def wait_for_background(timeout: float | None = None) -> bool:
    """Wait for the background compile this process started (if any) to end, at most
    ``timeout`` seconds; returns :func:`cached_on_disk`."""
    global _BACKGROUND
    end = None if timeout is None else time.monotonic() + timeout
    while _BACKGROUND is not None:
        try:
            pid, _ = os.waitpid(_BACKGROUND, os.WNOHANG)
        except ChildProcessError:
            pid = _BACKGROUND
        if pid:
            _BACKGROUND = None  # ended and reaped
            break
        if end is not None and time.monotonic() >= end:
            break
        time.sleep(0.05)
    return cached_on_disk()


def ready(*, background: bool | None = None) -> bool:
    """Whether the compiled kernel runs now without compiling (:func:`cached_on_disk`).

    Where it does not, the kernel is compiled out of the way: :func:`compile_in_background`
    is started (``background``; default: unless ``HINFWALK_NATIVE_BACKGROUND=0``) and
    ``False`` returned, so that the caller runs the numpy iteration meanwhile.
    """
    if cached_on_disk():
        return True
    if background is None:
        background = os.environ.get(BACKGROUND_ENV, "1") != "0"
    if background:
        compile_in_background()
    return False


def pack(cp_: Any) -> tuple:
    """The arrays the kernel reads (cached on ``cp_``).

    ``vinfo[v] = (off, size, kind, r, c)`` (kind 0 symmetric, 1 full, 2 scalar);
    ``pos[g] = (i0, j0, i1, j1)``, ``pw[g]``: the matrix positions of coordinate ``g``
    (the second one, ``(j, i)`` of a symmetric variable, weighted ``pw``: 0 on the
    diagonal and for full variables); ``cinfo[j] = (d, offset, first term, end term,
    first scalar term, end scalar term)``; ``tinfo[t] = (var, offset of L, offset of
    R)`` with ``L`` d x r and ``R`` c x d row-major; ``sinfo[q] = (var, offset of G,
    rank k, offset of F, offset of e)`` with ``G = F diag(e) F^T`` (F d x k); C0 of
    every cone row-major at its offset.
    """
    hit = getattr(cp_, "_jit_pack", None)
    if hit is not None:
        return hit
    N = cp_.N
    kinds = {"symmetric": 0, "full": 1, "scalar": 2}
    vinfo = np.zeros((len(cp_.vars), 5), np.int64)
    vmo = np.zeros(len(cp_.vars) + 1, np.int64)
    pos = np.zeros((N, 4), np.int64)
    pw = np.zeros(N)
    for k, v in enumerate(cp_.vars):
        r, c = v.shape if v.kind != "scalar" else (1, 1)
        vinfo[k] = (v.off, v.size, kinds[v.kind], r, c)
        vmo[k + 1] = vmo[k] + r * c
        sl = slice(v.off, v.off + v.size)
        if v.kind == "scalar":
            continue
        ps = v.positions()
        pos[sl, 0], pos[sl, 1] = ps[0][0], ps[0][1]
        if len(ps) > 1:
            pos[sl, 2], pos[sl, 3] = ps[1][0], ps[1][1]
            pw[sl] = ps[1][2]
        else:
            pos[sl, 2], pos[sl, 3] = ps[0][0], ps[0][1]
    nc = len(cp_.cones)
    cinfo = np.zeros((nc, 6), np.int64)
    tinfo, sinfo, Ls, Rs, Gs, C0s, Fs, es = [], [], [], [], [], [], [], []
    lo = ro = go = mo = fo = eo = 0
    for j, cn in enumerate(cp_.cones):
        d = cn.d
        t0, q0 = len(tinfo), len(sinfo)
        for vi, Lf, Rf in cn.mats:
            tinfo.append((vi, lo, ro))
            Ls.append(np.ascontiguousarray(Lf, float).ravel())
            Rs.append(np.ascontiguousarray(Rf, float).ravel())
            lo += Lf.size
            ro += Rf.size
        for vi, G in cn.scals:
            # G = F diag(e) F^T (its nonzero eigenvalues): rti^T G rti in 2 d^2 rank
            # operations (the blocks -gamma I, eps M M^T have a small rank)
            e, Q = np.linalg.eigh(G)
            keep = np.abs(e) > 1e-15 * max(1e-300, float(np.abs(e).max(initial=0.0)))
            sinfo.append((vi, go, int(keep.sum()), fo, eo))
            Gs.append(np.ascontiguousarray(G, float).ravel())
            Fs.append(np.ascontiguousarray(Q[:, keep]).ravel())
            es.append(e[keep])
            go += G.size
            fo += d * int(keep.sum())
            eo += int(keep.sum())
        cinfo[j] = (d, mo, t0, len(tinfo), q0, len(sinfo))
        C0s.append(np.ascontiguousarray(cn.C0, float).ravel())
        mo += d * d

    def cat(xs):
        return np.concatenate(xs) if xs else np.zeros(0)

    H = np.zeros((N, N)) if cp_.H is None else np.ascontiguousarray(cp_.H, float)
    out = (vinfo, vmo, pos, pw, cinfo,
           np.array(tinfo, np.int64).reshape(-1, 3), cat(Ls), cat(Rs),
           np.array(sinfo, np.int64).reshape(-1, 5), cat(Gs), cat(C0s),
           np.ascontiguousarray(cp_.c, float), H, cat(Fs), cat(es))
    cp_._jit_pack = out  # type: ignore[attr-defined]
    return out


def _announce_compile() -> None:
    """One progress line on stderr when this process is about to compile the kernel in
    the foreground (no usable on-disk cache: first use after an install or an update,
    with the compiled engine asked for), so that a solve that takes half a minute says
    why. Silent with ``--quiet``."""
    global _ANNOUNCED
    if _ANNOUNCED:
        return
    _ANNOUNCED = True
    if cached_on_disk():
        return
    from hinfwalk._progress import say

    say("hinfwalk: compiling the native solver's iteration with numba (once after an "
        "install or an update, about 30 s; cached on disk afterwards; 'hinfwalk warmup' "
        "does it ahead)")


_ANNOUNCED = False


def run(P: tuple, x: np.ndarray, s: np.ndarray, z: np.ndarray, tau: float, kap: float,
        prm: np.ndarray) -> tuple:
    """The compiled kernel on the packed problem ``P`` (:func:`pack`) from the start
    ``x, s, z, tau, kap`` (``s, z`` flat, :func:`flat`), with the parameters ``prm``;
    returns its raw tuple (stop code, iterations, final and best iterates, residuals).
    Compiles (or loads) the kernel on first use."""
    if not AVAILABLE:
        raise ImportError("the compiled native engine needs numba (pip install numba)")
    _announce_compile()
    return _kernel(P, x, s, z, tau, kap, prm)


def flat(mats: list[np.ndarray]) -> np.ndarray:
    """The matrices one after the other, row-major (the kernel's cone buffers)."""
    return np.concatenate([np.ascontiguousarray(X, float).ravel() for X in mats])


def unflat(buf: np.ndarray, cp_: Any) -> list[np.ndarray]:
    """A flat cone buffer of the kernel cut back into the matrices of ``cp_``'s cones."""
    out, o = [], 0
    for cn in cp_.cones:
        out.append(buf[o:o + cn.d * cn.d].reshape(cn.d, cn.d).copy())
        o += cn.d * cn.d
    return out


# ---------------------------------------------------------------------------- kernels
# flat buffers: the matrices of the cones row-major one after the other (cinfo[j, 1] the
# offset of cone j); every product below is the one of native.py, in its order


@_njit
def _var_mats(P, x):
    vinfo, vmo, pos = P[0], P[1], P[2]
    nv = vinfo.shape[0]
    Xb = np.zeros(vmo[nv])
    for v in range(nv):
        off, size, kind, c = vinfo[v, 0], vinfo[v, 1], vinfo[v, 2], vinfo[v, 4]
        if kind == 2:
            continue
        b = vmo[v]
        for p in range(size):
            g = off + p
            Xb[b + pos[g, 0] * c + pos[g, 1]] = x[g]
            if kind == 0:
                Xb[b + pos[g, 1] * c + pos[g, 0]] = x[g]
    return Xb


@_njit
def _forward(P, x):
    """``A_j(x)`` of every cone, flat."""
    vinfo, vmo, cinfo, tinfo, Lb, Rb, sinfo, Gb, C0b = (P[0], P[1], P[4], P[5], P[6], P[7],
                                                        P[8], P[9], P[10])
    Xb = _var_mats(P, x)
    out = np.zeros(C0b.size)
    for j in range(cinfo.shape[0]):
        d, mo = cinfo[j, 0], cinfo[j, 1]
        F = out[mo:mo + d * d].reshape((d, d))
        for t in range(cinfo[j, 2], cinfo[j, 3]):
            v = tinfo[t, 0]
            r, c = vinfo[v, 3], vinfo[v, 4]
            L = Lb[tinfo[t, 1]:tinfo[t, 1] + d * r].reshape((d, r))
            R = Rb[tinfo[t, 2]:tinfo[t, 2] + c * d].reshape((c, d))
            X = Xb[vmo[v]:vmo[v + 1]].reshape((r, c))
            T = (L @ X) @ R
            for i in range(d):  # F += T + T^T (no temporaries)
                for k in range(d):
                    F[i, k] += T[i, k] + T[k, i]
        for q in range(cinfo[j, 4], cinfo[j, 5]):
            v, go = sinfo[q, 0], sinfo[q, 1]
            xv = x[vinfo[v, 0]]
            G = Gb[go:go + d * d]
            Ff = out[mo:mo + d * d]
            for i in range(d * d):
                Ff[i] += xv * G[i]
    return out


@_njit
def _grad_add(P, v, G, g, scale):
    """``g[v] += scale * grad_v <G, X_v>`` (G the full matrix gradient)."""
    vinfo, pos, pw = P[0], P[2], P[3]
    off, size = vinfo[v, 0], vinfo[v, 1]
    for p in range(size):
        k = off + p
        g[k] += scale * (G[pos[k, 0], pos[k, 1]] + pw[k] * G[pos[k, 2], pos[k, 3]])


@_njit
def _adjoint(P, Zb, N):
    """``sum_j A_j^*(Z_j)``."""
    vinfo, cinfo, tinfo, Lb, Rb, sinfo, Gb = P[0], P[4], P[5], P[6], P[7], P[8], P[9]
    g = np.zeros(N)
    for j in range(cinfo.shape[0]):
        d, mo = cinfo[j, 0], cinfo[j, 1]
        Z = Zb[mo:mo + d * d].reshape((d, d))
        for t in range(cinfo[j, 2], cinfo[j, 3]):
            v = tinfo[t, 0]
            r, c = vinfo[v, 3], vinfo[v, 4]
            L = Lb[tinfo[t, 1]:tinfo[t, 1] + d * r].reshape((d, r))
            R = Rb[tinfo[t, 2]:tinfo[t, 2] + c * d].reshape((c, d))
            _grad_add(P, v, (L.T @ Z) @ R.T, g, 2.0)
        for q in range(cinfo[j, 4], cinfo[j, 5]):
            go = sinfo[q, 1]
            acc = 0.0
            for i in range(d * d):
                acc += Gb[go + i] * Zb[mo + i]
            g[vinfo[sinfo[q, 0], 0]] += acc
    return g


@_njit
def _schur_buffers(P, N):
    """The work arrays of :func:`_schur`, allocated once per solve: ``T`` and ``M``
    (``N x N``) and the block ``K4`` of the largest pair of matrix variables."""
    vinfo = P[0]
    mx = 1
    for v in range(vinfo.shape[0]):
        if vinfo[v, 2] != 2:
            mx = max(mx, vinfo[v, 3] * vinfo[v, 4])
    return np.empty((N, N)), np.zeros((N, N)), np.empty(mx * mx)


@_njit
def _schur(Pt, N, T, M, K4buf):
    """``H + sum_j A_j^* (V_j (.) V_j) A_j`` (``V_j = rti_j rti_j^T``) from the Kronecker
    structure (see ``native._pair_block``), on its lower triangle and diagonal (the
    strict upper triangle of ``M`` is not written: the Cholesky factorization reads the
    lower one). ``T``, ``M``, ``K4buf``: work arrays from :func:`_schur_buffers` (reused
    across iterations: a fresh ``N x N`` array per iteration costs page faults).

    ``Pt`` is :func:`_scaled_data`'s operator: with ``Lt = rti^T L``, ``Rt = R rti`` the
    small products are ``L_k^T V L_l = Lt_k^T Lt_l``, ``R_k V R_l^T = Rt_k Rt_l^T``, ...
    and ``L^T V G V R^T = (Lt^T Y) diag(e) (Rt Y)^T`` (``Y = rti^T F``). The block of two
    matrix variables is summed over every cone and pair of their terms on the matrix
    positions (``K4``) and gathered into the coordinates once; M is formed as ``H + T +
    T^T`` from the half ``T`` (each pair of variables once, a term with itself halved).
    """
    vinfo, pos, pw, cinfo, tinfo, Lt, Rt, sinfo, Gt, H, Yb, eb = (
        Pt[0], Pt[2], Pt[3], Pt[4], Pt[5], Pt[6], Pt[7], Pt[8], Pt[9], Pt[12], Pt[13],
        Pt[14])
    nv = vinfo.shape[0]
    nc = cinfo.shape[0]
    T[:, :] = 0.0
    for va in range(nv):
        if vinfo[va, 2] == 2:
            continue
        ra, ca, oa, sa = vinfo[va, 3], vinfo[va, 4], vinfo[va, 0], vinfo[va, 1]
        for vb in range(va, nv):
            if vinfo[vb, 2] == 2:
                continue
            rb, cb, ob, sb = vinfo[vb, 3], vinfo[vb, 4], vinfo[vb, 0], vinfo[vb, 1]
            n4 = ra * ca * rb * cb
            K4buf[:n4] = 0.0
            K4 = K4buf[:n4].reshape((ra, ca, rb, cb))
            found = False
            for j in range(nc):
                d = cinfo[j, 0]
                for k in range(cinfo[j, 2], cinfo[j, 3]):
                    if tinfo[k, 0] != va:
                        continue
                    for l in range(cinfo[j, 2], cinfo[j, 3]):
                        if tinfo[l, 0] != vb or (va == vb and l < k):
                            continue
                        found = True
                        Lk = Lt[tinfo[k, 1]:tinfo[k, 1] + d * ra].reshape((d, ra))
                        Rk = Rt[tinfo[k, 2]:tinfo[k, 2] + ca * d].reshape((ca, d))
                        Ll = Lt[tinfo[l, 1]:tinfo[l, 1] + d * rb].reshape((d, rb))
                        Rl = Rt[tinfo[l, 2]:tinfo[l, 2] + cb * d].reshape((cb, d))
                        A = Lk.T @ Ll          # ra x rb
                        Bt = Rk @ Rl.T         # ca x cb
                        C = Lk.T @ Rl.T        # ra x cb
                        Dt = Rk @ Ll           # ca x rb
                        if l == k:  # a term with itself: once in T + T^T
                            A *= 0.5
                            C *= 0.5
                        # K4[i, j, k, l] += A[i, k] B[l, j] + C[i, l] D[k, j]
                        for i in range(ra):
                            for jc in range(ca):
                                for kr in range(rb):
                                    aik = A[i, kr]
                                    djk = Dt[jc, kr]
                                    for lc in range(cb):
                                        K4[i, jc, kr, lc] += aik * Bt[jc, lc] + C[i, lc] * djk
            if not found:
                continue
            for p in range(sa):
                ga = oa + p
                I0, J0, I1, J1, wa = pos[ga, 0], pos[ga, 1], pos[ga, 2], pos[ga, 3], pw[ga]
                for q in range(sb):
                    gb = ob + q
                    K0, L0, K1, L1, wb = pos[gb, 0], pos[gb, 1], pos[gb, 2], pos[gb, 3], pw[gb]
                    acc = K4[I0, J0, K0, L0]
                    if wb != 0.0:
                        acc += wb * K4[I0, J0, K1, L1]
                    if wa != 0.0:
                        acc += wa * K4[I1, J1, K0, L0]
                        if wb != 0.0:
                            acc += wa * wb * K4[I1, J1, K1, L1]
                    T[ga, gb] += 2.0 * acc
    for j in range(nc):
        d = cinfo[j, 0]
        q0, q1 = cinfo[j, 4], cinfo[j, 5]
        for k in range(cinfo[j, 2], cinfo[j, 3]):
            va = tinfo[k, 0]
            ra, ca, oa, sa = vinfo[va, 3], vinfo[va, 4], vinfo[va, 0], vinfo[va, 1]
            Lk = Lt[tinfo[k, 1]:tinfo[k, 1] + d * ra].reshape((d, ra))
            Rk = Rt[tinfo[k, 2]:tinfo[k, 2] + ca * d].reshape((ca, d))
            for q in range(q0, q1):
                nk, fo, eo = sinfo[q, 2], sinfo[q, 3], sinfo[q, 4]
                if nk == 0:
                    continue
                Y = Yb[fo:fo + d * nk].reshape((d, nk))
                LY = (Lk.T @ Y) * eb[eo:eo + nk].reshape((1, nk))
                G = 2.0 * (LY @ (Rk @ Y).T)
                jq = vinfo[sinfo[q, 0], 0]
                for p in range(sa):
                    ga = oa + p
                    T[ga, jq] += G[pos[ga, 0], pos[ga, 1]] + pw[ga] * G[pos[ga, 2], pos[ga, 3]]
        for q in range(q0, q1):
            gq = Gt[sinfo[q, 1]:sinfo[q, 1] + d * d]
            i = vinfo[sinfo[q, 0], 0]
            for t in range(q, q1):
                val = np.sum(gq * Gt[sinfo[t, 1]:sinfo[t, 1] + d * d])
                T[i, vinfo[sinfo[t, 0], 0]] += 0.5 * val if t == q else val
    for i in range(N):
        for k in range(i + 1):
            M[i, k] = H[i, k] + (T[i, k] + T[k, i])
    return M


@_njit
def _potrf_lower(A):
    """In place: the lower triangle of the C-ordered ``A`` becomes the Cholesky factor
    ``L`` of the symmetric matrix it holds (``A = L L^T``; the strict upper triangle is
    neither read nor changed). Returns LAPACK's ``info`` (0: positive definite)."""
    n = A.shape[0]
    iv = np.zeros(2, np.int32)
    iv[0] = n
    if n == 0:
        return 0
    up = np.full(1, 85, np.uint8)  # "U": the C-ordered lower triangle is Fortran's upper
    _dpotrf(up.ctypes, iv.ctypes, A.ctypes, iv.ctypes, iv[1:].ctypes)
    return int(iv[1])


@_njit
def _chol_solve(Lc, v):
    """``(L L^T)^-1 v`` with ``L`` the lower triangle of the C-ordered ``Lc`` (as left by
    :func:`_potrf_lower`; LAPACK ``potrs``)."""
    n = v.size
    w = v.copy()
    if n == 0:
        return w
    iv = np.zeros(3, np.int32)
    iv[0] = n
    iv[1] = 1
    up = np.full(1, 85, np.uint8)
    _dpotrs(up.ctypes, iv.ctypes, iv[1:].ctypes, Lc.ctypes, iv.ctypes, w.ctypes, iv.ctypes,
            iv[2:].ctypes)
    return w


@_njit
def _min_eig(T):
    """The smallest eigenvalue of the symmetric ``T`` (overwritten): LAPACK ``syevr``
    for that one eigenvalue only (``numpy.linalg.eigvalsh`` if it reports a failure)."""
    n = T.shape[0]
    # n, il, iu, m, ldz, lwork, liwork, info
    iv = np.zeros(8, np.int32)
    iv[0], iv[1], iv[2], iv[4], iv[5], iv[6] = n, 1, 1, 1, 26 * max(1, n), 10 * max(1, n)
    dv = np.zeros(3)  # vl, vu, abstol (0: LAPACK's default eps |T|)
    ch = np.empty(3, np.uint8)
    ch[0], ch[1], ch[2] = 78, 73, 76  # jobz "N", range "I", uplo "L"
    w = np.zeros(max(1, n))
    zz = np.zeros(1)
    isuppz = np.zeros(2, np.int32)
    work = np.empty(iv[5])
    iwork = np.empty(iv[6], np.int32)
    Tc = np.ascontiguousarray(T)
    _dsyevr(ch.ctypes, ch[1:].ctypes, ch[2:].ctypes, iv.ctypes, Tc.ctypes, iv.ctypes,
            dv.ctypes, dv[1:].ctypes, iv[1:].ctypes, iv[2:].ctypes, dv[2:].ctypes,
            iv[3:].ctypes, w.ctypes, zz.ctypes, iv[4:].ctypes, isuppz.ctypes, work.ctypes,
            iv[5:].ctypes, iwork.ctypes, iv[6:].ctypes, iv[7:].ctypes)
    if iv[7] != 0 or iv[3] != 1:
        return np.linalg.eigvalsh(T)[0]
    return w[0]


@_njit
def _is_pd(X):
    """Whether the symmetric ``X`` (its lower triangle) is positive definite (a Cholesky
    factorization of a copy)."""
    return _potrf_lower(X.copy()) == 0


@_njit
def _pd_at(lam, dt, a):
    """Whether ``diag(lam) + a dt`` is positive definite."""
    T = a * dt
    for i in range(lam.size):
        T[i, i] += lam[i]
    return _potrf_lower(T) == 0  # (T is this function's own: factored in place)


@_njit
def _max_step(lam, dt):
    """Largest ``a`` with ``diag(lam) + a dt >= 0``."""
    d = lam.size
    isq = 1.0 / np.sqrt(lam)
    T = np.empty((d, d))
    for i in range(d):
        for k in range(d):
            T[i, k] = isq[i] * dt[i, k] * isq[k]
    e = _min_eig(T)
    return math.inf if e >= 0 else -1.0 / e


@_njit
def _congr(Tb, Xb, cinfo, left_t):
    """Per cone ``T^T X T`` (left_t) or ``T X T^T``."""
    out = np.empty(Xb.size)
    for j in range(cinfo.shape[0]):
        d, mo = cinfo[j, 0], cinfo[j, 1]
        T = Tb[mo:mo + d * d].reshape((d, d))
        X = Xb[mo:mo + d * d].reshape((d, d))
        if left_t:
            out[mo:mo + d * d] = ((T.T @ X) @ T).ravel()
        else:
            out[mo:mo + d * d] = ((T @ X) @ T.T).ravel()
    return out


@_njit
def _scaled_data(P, rtib):
    """``P`` with the factors of the scaled operator ``rti^T A(x) rti``: ``rti^T L``,
    ``R rti``, ``rti^T G rti``, ``rti^T C0 rti`` and ``rti^T F`` (the factor of ``rti^T G
    rti = (rti^T F) diag(e) (rti^T F)^T``)."""
    vinfo, cinfo, tinfo, Lb, Rb, sinfo, Gb, C0b, Fb, eb = (P[0], P[4], P[5], P[6], P[7],
                                                           P[8], P[9], P[10], P[13], P[14])
    Lt = np.empty(Lb.size)
    Rt = np.empty(Rb.size)
    Gt = np.empty(Gb.size)
    Yt = np.zeros(Fb.size)
    for j in range(cinfo.shape[0]):
        d, mo = cinfo[j, 0], cinfo[j, 1]
        T = rtib[mo:mo + d * d].reshape((d, d))
        for t in range(cinfo[j, 2], cinfo[j, 3]):
            v = tinfo[t, 0]
            r, c = vinfo[v, 3], vinfo[v, 4]
            lo, ro = tinfo[t, 1], tinfo[t, 2]
            Lt[lo:lo + d * r] = (T.T @ Lb[lo:lo + d * r].reshape((d, r))).ravel()
            Rt[ro:ro + c * d] = (Rb[ro:ro + c * d].reshape((c, d)) @ T).ravel()
        for q in range(cinfo[j, 4], cinfo[j, 5]):
            go, k, fo, eo = sinfo[q, 1], sinfo[q, 2], sinfo[q, 3], sinfo[q, 4]
            if k == 0:
                Gt[go:go + d * d] = 0.0
                continue
            Y = T.T @ Fb[fo:fo + d * k].reshape((d, k))
            Yt[fo:fo + d * k] = Y.ravel()
            Gt[go:go + d * d] = ((Y * eb[eo:eo + k].reshape((1, k))) @ Y.T).ravel()
    C0t = _congr(rtib, C0b, cinfo, True)
    return (P[0], P[1], P[2], P[3], P[4], P[5], Lt, Rt, P[8], Gt, C0t, P[11], P[12],
            Yt, P[14])


@_njit
def _solve_full(Pt, N, Lc, dg, r1, r2t, r3, Ys, r5, dx2, dz2t, cHx, den0, tau, kap):
    """The Newton system of ``native.solve`` (its ``solve_full``, same steps) in the
    scaled space: ``r2t = rti^T r2 rti``; returns ``(dx, ds~, dz~, dtau, dkap)`` with
    ``ds~ + dz~ = Y``; the scaled operator ``Pt`` applied directly."""
    C0t = Pt[10]
    nb = C0t.size
    bt = Ys - r2t
    dx1 = _chol_solve(Lc, (r1 + _adjoint(Pt, bt, N)) / dg) / dg
    Gdx1 = _forward(Pt, dx1)
    dz1 = bt - Gdx1
    c0dz1 = 0.0
    for i in range(nb):
        c0dz1 += C0t[i] * dz1[i]
    num = r3 - r5 / tau - cHx @ dx1 - c0dz1
    dtau = num / den0
    dx = dx1 + dtau * dx2
    dkap = (r5 - kap * dtau) / tau
    dzt = np.empty(nb)
    dst = np.empty(nb)
    for i in range(nb):  # (one pass, the operations of the array expressions)
        dzt[i] = dz1[i] + dtau * dz2t[i]
        dst[i] = Ys[i] - dzt[i]
    return dx, dst, dzt, dtau, dkap


@_njit
def _kernel(P, x, s, z, tau, kap, prm):  # noqa: C901 - one transliterated loop
    """The iteration of ``native.solve`` from ``(x, s, z, tau, kap)``; returns
    ``(code, it, x, s, z, tau, kap, res, best score, best x, s, z, res, best it)``."""
    cinfo, C0b, c, H = P[4], P[10], P[11], P[12]
    tol, tol_feas, max_iter = prm[0], prm[1], int(prm[2])
    tol_infeas, stall, stepf = prm[3], int(prm[4]), prm[5]
    refine, refine_below, fits = int(prm[6]), prm[7], prm[8] > 0.5
    ncorr, corr_lo, corr_hi = int(prm[9]), prm[10], prm[11]
    corr_trial, corr_add, corr_gain = prm[12], prm[13], prm[14]
    sfac = prm[15]  # the problem's factor on sigma (native's centering_factor)
    N = c.size
    nc = cinfo.shape[0]
    nu = 0
    for j in range(nc):
        nu += cinfo[j, 0]
    nC0 = math.sqrt(np.sum(C0b * C0b))
    ncn = math.sqrt(np.sum(c * c))
    code = 0
    it = 0
    res = np.zeros(6)
    bscore = math.inf
    bx = x.copy()
    bs = s.copy()
    bz = z.copy()
    bres = np.zeros(6)
    bit = 0
    have_best = False
    rtib = np.zeros(C0b.size)
    lamb = np.zeros(nu)
    order = np.argsort(cinfo[:, 0])
    loff = np.zeros(nc + 1, np.int64)
    for j in range(nc):
        loff[j + 1] = loff[j] + cinfo[j, 0]
    Tw, Mw, K4w = _schur_buffers(P, N)
    Lw = np.empty((N, N))
    for it in range(max_iter + 1):
        Ax = _forward(P, x)
        Atz = _adjoint(P, z, N)
        hx = H @ x
        xHx = x @ hx
        rx = hx - Atz + c * tau
        rz = s - Ax - C0b * tau
        C0z = np.sum(C0b * z)
        cx = c @ x
        rt = kap + cx + C0z + xHx / tau
        sz = np.sum(s * z)
        mu = (sz + tau * kap) / (nu + 1)
        nAtz = math.sqrt(np.sum(Atz * Atz))
        nhx = math.sqrt(np.sum(hx * hx))
        pres = math.sqrt(np.sum(rz * rz)) / tau / (1.0 + nC0)
        dres = math.sqrt(np.sum(rx * rx)) / tau / (1.0 + max(ncn, nAtz / tau, nhx / tau))
        pobj = 0.5 * xHx / tau**2 + cx / tau
        dobj = -0.5 * xHx / tau**2 - C0z / tau
        gap = sz / tau**2
        gap_rel = abs(pobj - dobj) / max(1.0, min(abs(pobj), abs(dobj)))
        res[0], res[1], res[2], res[3], res[4], res[5] = pres, dres, gap, gap_rel, pobj, dobj
        score = max(pres, dres, min(gap, gap_rel))
        if not have_best or score < bscore:
            have_best = True
            bscore = score
            bx = x / tau
            bs = s / tau
            bz = z / tau
            bres = res.copy()
            bit = it
        if pres <= tol_feas and dres <= tol_feas and (gap <= tol or gap_rel <= tol):
            code = 1
            break
        if bscore <= 1e-4 and bscore < score and it - bit >= stall and kap < tau:
            code = 2
            break
        if C0z < 0 and nAtz <= tol_infeas * -C0z:
            code = 3
            break
        if cx < 0:
            e = s - Ax
            if math.sqrt(np.sum(e * e)) <= tol * -cx and nhx <= tol * -cx:
                code = 4
                break
        if it == max_iter:
            break
        if tau < 1e-60 * max(1.0, kap):
            code = 5
            break
        # -- NT scaling (native._nt)
        lost = False
        for j in range(nc):
            d, mo = cinfo[j, 0], cinfo[j, 1]
            S = s[mo:mo + d * d].reshape((d, d))
            Z = z[mo:mo + d * d].reshape((d, d))
            try:
                Ls = np.linalg.cholesky(S)
                Lz = np.linalg.cholesky(Z)
                Uu, lam, _ = np.linalg.svd(Lz.T @ Ls)
            except Exception:  # noqa: BLE001
                lost = True
                break
            isq = 1.0 / np.sqrt(lam)
            rti = (Lz @ Uu) * isq.reshape((1, d))
            rtib[mo:mo + d * d] = rti.ravel()
            lamb[loff[j]:loff[j + 1]] = lam
        if lost:
            code = 6
            break
        # -- Schur complement, Jacobi equilibration, Cholesky with the same shifts
        # the operator with the scaled factors rti^T L, R rti, rti^T G rti (native's
        # Gap / GTap, rti^T A(v) rti and A^*(rti X rti^T), without the congruences)
        Pt = _scaled_data(P, rtib)
        # (the lower triangle of M; equilibrated in place as native's M / d_i / d_j)
        Ms = _schur(Pt, N, Tw, Mw, K4w)
        dM = np.diag(Ms).copy()
        dg = np.sqrt(np.maximum(dM, 1e-30 * max(1.0, np.max(dM))))
        for i in range(N):
            for k in range(i + 1):
                Ms[i, k] = Ms[i, k] / dg[i] / dg[k]
        ok = False
        Lc = Lw
        for shift in (0.0, 1e-13, 1e-10):
            for i in range(N):
                Ms[i, i] += shift
            Lc[:, :] = Ms
            ok = _potrf_lower(Lc) == 0
            if ok:
                break
        if not ok:
            code = 9 if fits else 7
            break
        C0t = Pt[10]
        dx2 = -(_chol_solve(Lc, (c + _adjoint(Pt, C0t, N)) / dg) / dg)
        dz2t = -(C0t + _forward(Pt, dx2))
        cHx = c + 2.0 * hx / tau
        den0 = -kap / tau + cHx @ dx2 + np.sum(C0t * dz2t) - xHx / tau**2
        nref = refine if (score < refine_below or kap > tau) else 0
        rzt = _congr(rtib, rz, cinfo, True)
        dsa = np.zeros(C0b.size)
        dza = np.zeros(C0b.size)
        dta = 0.0
        dka = 0.0
        sigma = 0.0
        a = 0.0
        dx = np.zeros(N)
        dst = np.zeros(C0b.size)
        dzt = np.zeros(C0b.size)
        dtau = 0.0
        dkap = 0.0
        for phase in range(2):  # predictor, corrector
            rc = np.zeros(C0b.size)
            if phase == 0:
                for j in range(nc):
                    d, mo = cinfo[j, 0], cinfo[j, 1]
                    for i in range(d):
                        lm = lamb[loff[j] + i]
                        rc[mo + i * d + i] = -lm * lm
                eta = 1.0
                rkap = -tau * kap
            else:
                for j in range(nc):
                    d, mo = cinfo[j, 0], cinfo[j, 1]
                    A1 = dsa[mo:mo + d * d].reshape((d, d))
                    A2 = dza[mo:mo + d * d].reshape((d, d))
                    J = (A1 @ A2 + A2 @ A1) / 2
                    for i in range(d):
                        lm = lamb[loff[j] + i]
                        J[i, i] -= sigma * mu - lm * lm
                    rc[mo:mo + d * d] = -J.ravel()
                eta = 1.0 - sigma
                rkap = sigma * mu - tau * kap - dta * dka
            Ys = np.empty(C0b.size)
            for j in range(nc):
                d, mo = cinfo[j, 0], cinfo[j, 1]
                for i in range(d):
                    for k in range(d):
                        Ys[mo + i * d + k] = 2.0 * rc[mo + i * d + k] / (
                            lamb[loff[j] + i] + lamb[loff[j] + k])
            r1 = -eta * rx
            r2t = -eta * rzt
            r3 = -eta * rt
            dx, dst, dzt, dtau, dkap = _solve_full(
                Pt, N, Lc, dg, r1, r2t, r3, Ys, rkap, dx2, dz2t, cHx, den0, tau, kap)
            for _ in range(nref):
                # (native's refinement, in the scaled space)
                Gdx = _forward(Pt, dx)
                e1 = r1 - (H @ dx - _adjoint(Pt, dzt, N) + c * dtau)
                e2t = r2t - (dst - Gdx - C0t * dtau)
                e3 = r3 - (dkap + cHx @ dx + np.sum(C0t * dzt) - xHx / tau**2 * dtau)
                e4 = Ys - (dst + dzt)
                e5 = rkap - (kap * dtau + tau * dkap)
                cx_, cs_, cz_, ct_, ck_ = _solve_full(
                    Pt, N, Lc, dg, e1, e2t, e3, e4, e5, dx2, dz2t, cHx, den0, tau, kap)
                dx = dx + cx_
                dst = dst + cs_
                dzt = dzt + cz_
                dtau = dtau + ct_
                dkap = dkap + ck_
            # step to the boundary on ds~, dz~: only min(cap, step) matters (cap: 1 for
            # the predictor, 1 / STEP for the corrector); a cone with diag(lam) + al d~
            # positive definite (a Cholesky factorization, small cones first) cannot
            # lower al: its eigenvalues are not computed
            al = 1.0 if phase == 0 else 1.0 / stepf
            if dtau < 0:
                al = min(al, -tau / dtau)
            if dkap < 0:
                al = min(al, -kap / dkap)
            for j in order:
                d, mo = cinfo[j, 0], cinfo[j, 1]
                lam = lamb[loff[j]:loff[j + 1]]
                for X in (dst[mo:mo + d * d].reshape((d, d)),
                          dzt[mo:mo + d * d].reshape((d, d))):
                    if not _pd_at(lam, X, al):
                        al = min(al, _max_step(lam, X))
            if phase == 0:
                dsa, dza, dta, dka = dst, dzt, dtau, dkap
                sigma = sfac * (1.0 - min(1.0, al)) ** 3
        # Gondzio's centrality correctors (native's _correct, same steps): each aims the
        # trial point at eigenvalues in [corr_lo, corr_hi] sigma mu and is kept where it
        # lengthens the step by corr_gain
        n_done = 0
        while n_done < ncorr and al < 1.0 / stepf:
            at = min(1.0, corr_trial * al + corr_add)
            lo = corr_lo * sigma * mu
            hi = corr_hi * sigma * mu
            Ys = np.empty(C0b.size)
            for j in range(nc):
                d, mo = cinfo[j, 0], cinfo[j, 1]
                Sh = at * dst[mo:mo + d * d].reshape((d, d))
                Zh = at * dzt[mo:mo + d * d].reshape((d, d))
                for i in range(d):
                    Sh[i, i] += lamb[loff[j] + i]
                    Zh[i, i] += lamb[loff[j] + i]
                ev, Q = np.linalg.eigh((Sh @ Zh + Zh @ Sh) / 2)
                tv = np.maximum(np.minimum(np.maximum(ev, lo), hi) - ev, -hi)
                R = (Q * tv.reshape((1, d))) @ Q.T
                for i in range(d):
                    for k in range(d):
                        Ys[mo + i * d + k] = 2.0 * R[i, k] / (
                            lamb[loff[j] + i] + lamb[loff[j] + k])
            vk = (tau + at * dtau) * (kap + at * dkap)
            rkc = max(min(max(vk, lo), hi) - vk, -hi)
            z1 = np.zeros(N)
            z2 = np.zeros(C0b.size)
            cdx, cds, cdz, cdt, cdk = _solve_full(
                Pt, N, Lc, dg, z1, z2, 0.0, Ys, rkc, dx2, dz2t, cHx, den0, tau, kap)
            for _ in range(refine if kap > tau else 0):
                Gdx = _forward(Pt, cdx)
                e1 = -(H @ cdx - _adjoint(Pt, cdz, N) + c * cdt)
                e2t = -(cds - Gdx - C0t * cdt)
                e3 = -(cdk + cHx @ cdx + np.sum(C0t * cdz) - xHx / tau**2 * cdt)
                e4 = Ys - (cds + cdz)
                e5 = rkc - (kap * cdt + tau * cdk)
                cx_, cs_, cz_, ct_, ck_ = _solve_full(
                    Pt, N, Lc, dg, e1, e2t, e3, e4, e5, dx2, dz2t, cHx, den0, tau, kap)
                cdx = cdx + cx_
                cds = cds + cs_
                cdz = cdz + cz_
                cdt = cdt + ct_
                cdk = cdk + ck_
            ndx = dx + cdx
            nds = dst + cds
            ndz = dzt + cdz
            ndt = dtau + cdt
            ndk = dkap + cdk
            alc = 1.0 / stepf
            if ndt < 0:
                alc = min(alc, -tau / ndt)
            if ndk < 0:
                alc = min(alc, -kap / ndk)
            for j in order:
                d, mo = cinfo[j, 0], cinfo[j, 1]
                lam = lamb[loff[j]:loff[j + 1]]
                for X in (nds[mo:mo + d * d].reshape((d, d)),
                          ndz[mo:mo + d * d].reshape((d, d))):
                    if not _pd_at(lam, X, alc):
                        alc = min(alc, _max_step(lam, X))
            if alc < corr_gain * al:
                break
            dx, dst, dzt, dtau, dkap, al = ndx, nds, ndz, ndt, ndk, alc
            n_done += 1
        a = min(1.0, stepf * al)
        # the step's ds from the primal equation (native: the primal residual falls by
        # the step to rounding), dz = rti dz~ rti^T
        ds = _forward(P, dx) + C0b * dtau - (1.0 - sigma) * rz
        dz = _congr(rtib, dzt, cinfo, False)
        s_new = s.copy()
        z_new = z.copy()
        for _ in range(20):  # back off where rounding leaves the cone
            good = True
            for j in range(nc):
                d, mo = cinfo[j, 0], cinfo[j, 1]
                S1 = s[mo:mo + d * d].reshape((d, d)) + a * ds[mo:mo + d * d].reshape((d, d))
                Z1 = z[mo:mo + d * d].reshape((d, d)) + a * dz[mo:mo + d * d].reshape((d, d))
                s_new[mo:mo + d * d] = ((S1 + S1.T) / 2).ravel()
                z_new[mo:mo + d * d] = ((Z1 + Z1.T) / 2).ravel()
            for j in range(nc):
                d, mo = cinfo[j, 0], cinfo[j, 1]
                if not (_is_pd(s_new[mo:mo + d * d].reshape((d, d)))
                        and _is_pd(z_new[mo:mo + d * d].reshape((d, d)))):
                    good = False
                    break
            if good:
                break
            a *= 0.7
        x = x + a * dx
        s, z = s_new, z_new
        tau = tau + a * dtau
        kap = kap + a * dkap
        if a < 1e-10:
            code = 8
            break
    return (code, it, x, s, z, tau, kap, res, bscore, bx, bs, bz, bres, bit)
