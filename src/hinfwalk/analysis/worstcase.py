"""The worst case over all admissible uncertainty, without sampling.

For a fixed gain ``K`` and the norm-bounded uncertainty (10) with ``||F_i||_2 <= kappa``,
this module brackets

    gamma_wc = sup_{||F_i|| <= kappa} ||G_F||_inf        (G_F: rho -> z of realization F)

between an **upper bound** (two of them, the smaller reported):

* ``upper_fixed_K_lmi``: Theorem 1's LMI (15) with ``U = K P`` (``K`` given), minimized over
  ``P > 0``, ``gamma`` and the Young scalars ``eps_i`` -- an SDP, rigorous;
* ``upper_mu``: the scaled small-gain (a mu upper bound) of the three full blocks and a
  full performance block, with one positive scaling per block, computed on a frequency
  grid refined around its peak (rigorous at the grid points; between them a grid bound);

and a **lower bound**: the exact H-infinity norm of a realization found by a search over
admissible real ``F_i`` (gradient ascent on ``sigma_max`` at the peak frequency of the
current realization, with restarts) -- attained by construction, its ``F`` is returned.

The **robust stability margin** ``kappa_rs`` (the largest ``kappa`` for which every
admissible ``F`` keeps the loop stable) is bracketed the same way: the lower bound is the
largest ``kappa`` for which the quadratic-stability LMI (the stability part of (15)) is
feasible, found by bisection; the upper bound is the size ``max_i ||F_i||`` of a
destabilizing realization found by gradient ascent on the spectral abscissa, placed
exactly on the stability boundary along its direction.

Everything works on an :class:`UncertainLoop` -- the closed loop as a linear fractional
transformation in ``F = diag(F_1, F_2, F_3)`` -- continuous (``dt = None``) or discrete
(``dt`` > 0, the unit circle). :func:`uncertain_loop` builds it from a model and ``K``;
a sampled-data closed loop can be passed as its discrete matrices
(:func:`discrete_uncertain_loop`). See ``docs/analysis.md``, Section 5.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize as sopt

from hinfwalk.analysis.realizations import sample_F
from hinfwalk.errors import InputError
from hinfwalk.lti.norms import as_real_matrix, hinf_norm_batch, hinf_norm_peak
from hinfwalk.lti.sampled import discrete_hinf_norm_peak

__all__ = [
    "UncertainLoop",
    "WorstCase",
    "uncertain_loop",
    "discrete_uncertain_loop",
    "realization",
    "realization_norm",
    "sample_norms",
    "sample_norms_on",
    "fixed_k_lmi_bound",
    "mu_upper_bound",
    "mu_bound_at",
    "worst_F_search",
    "stability_margin",
    "worst_case",
    "worst_case_loop",
]


# ----------------------------------------------------------------------------------------
# The uncertain closed loop as an LFT
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class UncertainLoop:
    """A closed loop with norm-bounded blocks ``w_i = F_i q_i`` (an LFT in ``F``).

    ::

        x+ = A x + Bw w + Bp rho          (x+ = dx/dt, or x[k+1] when dt is given)
        q  = Cq x + Dqw w + Dqp rho
        z  = Cz x + Dzw w + Dzp rho,      w = diag(F_1, ..., F_k) q,  ||F_i||_2 <= kappa

    ``w_sizes[i]`` and ``q_sizes[i]`` are the rows and columns of ``F_i``.
    For the model (10) with ``u = K r`` (:func:`uncertain_loop`): ``A = A_r + B K``,
    ``Bw = [M1 M2 M3]``, ``Bp = A_rho``, ``Cq = [N1; N2 K; 0]``, ``Dqp = [0; 0; N3]``,
    ``Cz = C`` and the other ``D`` blocks zero.
    """

    A: np.ndarray
    Bw: np.ndarray
    Bp: np.ndarray
    Cq: np.ndarray
    Cz: np.ndarray
    Dqw: np.ndarray
    Dqp: np.ndarray
    Dzw: np.ndarray
    Dzp: np.ndarray
    w_sizes: tuple[int, ...]
    q_sizes: tuple[int, ...]
    dt: float | None = None

    @property
    def discrete(self) -> bool:
        return self.dt is not None

    def blocks(self) -> list[tuple[slice, slice]]:
        """``(w slice, q slice)`` of each block."""
        out, wo, qo = [], 0, 0
        for a, b in zip(self.w_sizes, self.q_sizes, strict=True):
            out.append((slice(wo, wo + a), slice(qo, qo + b)))
            wo, qo = wo + a, qo + b
        return out


def _check_loop(L: UncertainLoop) -> UncertainLoop:
    n = L.A.shape[0]
    nw, nq = sum(L.w_sizes), sum(L.q_sizes)
    np_, nz = L.Bp.shape[1], L.Cz.shape[0]
    want = {"A": (n, n), "Bw": (n, nw), "Bp": (n, np_), "Cq": (nq, n), "Cz": (nz, n),
            "Dqw": (nq, nw), "Dqp": (nq, np_), "Dzw": (nz, nw), "Dzp": (nz, np_)}
    for name, shape in want.items():
        got = getattr(L, name).shape
        if got != shape:
            raise InputError(f"UncertainLoop.{name} has shape {got}, expected {shape}")
    if len(L.w_sizes) != len(L.q_sizes) or not L.w_sizes:
        raise InputError("UncertainLoop: w_sizes and q_sizes must be non-empty, of equal length")
    if L.dt is not None and not (math.isfinite(L.dt) and L.dt > 0):
        raise InputError(f"UncertainLoop.dt must be a positive sampling period; got {L.dt}")
    return L


def uncertain_loop(model, K) -> UncertainLoop:
    """The LFT of model (10) closed by ``u = K r`` (continuous time).

    Raises
    ------
    InputError
        If the model has no uncertainty blocks or ``K`` has the wrong shape.
    """
    unc = getattr(model, "uncertainty", None)
    if unc is None:
        raise InputError("the model has no uncertainty blocks (M1..N3): nothing to analyse; "
                         "give a model.json with an 'uncertainty' entry")
    K = as_real_matrix(K, "K", (model.n_input, model.n_active))
    n, s = model.n_active, model.A_rho.shape[1]
    k1, k2, k3 = unc.N1.shape[0], unc.N2.shape[0], unc.N3.shape[0]
    Cq = np.vstack([unc.N1, unc.N2 @ K, np.zeros((k3, n))])
    Dqp = np.vstack([np.zeros((k1 + k2, s)), unc.N3])
    nw = unc.M1.shape[1] + unc.M2.shape[1] + unc.M3.shape[1]
    p = model.C.shape[0]
    return _check_loop(UncertainLoop(
        A=model.A_r + model.B @ K,
        Bw=np.hstack([unc.M1, unc.M2, unc.M3]),
        Bp=np.array(model.A_rho, dtype=float),
        Cq=Cq, Cz=np.array(model.C, dtype=float),
        Dqw=np.zeros((k1 + k2 + k3, nw)), Dqp=Dqp,
        Dzw=np.zeros((p, nw)), Dzp=np.zeros((p, s)),
        w_sizes=(unc.M1.shape[1], unc.M2.shape[1], unc.M3.shape[1]),
        q_sizes=(k1, k2, k3),
    ))


def discrete_uncertain_loop(A, Bw, Bp, Cq, Cz, w_sizes: Sequence[int], q_sizes: Sequence[int],
                            dt: float, *, Dqw=None, Dqp=None, Dzw=None, Dzp=None) -> UncertainLoop:
    """A discrete-time uncertain closed loop (``x[k+1] = A x[k] + ...``, period ``dt``).

    The hook for sampled-data controllers: give the discrete closed loop with its
    uncertainty channels (for instance the ZOH discretization of the plant with the
    ``w`` channels held like the inputs, an approximation to first order in ``dt``);
    every analysis of this module then runs on the unit circle.
    """
    A = as_real_matrix(A, "A", (None, None))
    n = A.shape[0]
    Bw = as_real_matrix(Bw, "Bw", (n, None))
    Bp = as_real_matrix(Bp, "Bp", (n, None))
    Cq = as_real_matrix(Cq, "Cq", (None, n))
    Cz = as_real_matrix(Cz, "Cz", (None, n))
    nw, np_, nq, nz = Bw.shape[1], Bp.shape[1], Cq.shape[0], Cz.shape[0]

    def z(X, r, c, name):
        return np.zeros((r, c)) if X is None else as_real_matrix(X, name, (r, c))

    return _check_loop(UncertainLoop(
        A, Bw, Bp, Cq, Cz, z(Dqw, nq, nw, "Dqw"), z(Dqp, nq, np_, "Dqp"),
        z(Dzw, nz, nw, "Dzw"), z(Dzp, nz, np_, "Dzp"),
        tuple(int(x) for x in w_sizes), tuple(int(x) for x in q_sizes), float(dt)))


def _delta(L: UncertainLoop, Fs: Sequence[np.ndarray]) -> np.ndarray:
    D = np.zeros((sum(L.w_sizes), sum(L.q_sizes)))
    for (ws, qs), F in zip(L.blocks(), Fs, strict=True):
        D[ws, qs] = F
    return D


def _split(L: UncertainLoop, D: np.ndarray) -> list[np.ndarray]:
    return [np.array(D[ws, qs]) for ws, qs in L.blocks()]


def realization(L: UncertainLoop, Fs: Sequence[np.ndarray]):
    """``(A_F, B_F, C_F, D_F)`` of the loop closed by ``w = F q`` (rho -> z)."""
    Fs = [as_real_matrix(F, f"F{i + 1}", (a, b))
          for i, (F, a, b) in enumerate(zip(Fs, L.w_sizes, L.q_sizes, strict=True))]
    Dl = _delta(L, Fs)
    Lf = np.linalg.solve(np.eye(Dl.shape[0]) - Dl @ L.Dqw, Dl)  # (I - F Dqw)^-1 F
    return (L.A + L.Bw @ Lf @ L.Cq, L.Bp + L.Bw @ Lf @ L.Dqp,
            L.Cz + L.Dzw @ Lf @ L.Cq, L.Dzp + L.Dzw @ Lf @ L.Dqp)


def _abscissa(L: UncertainLoop, A: np.ndarray) -> float:
    """Stability measure: max Re eig (continuous) or spectral radius - 1 (discrete)."""
    lam = np.linalg.eigvals(A)
    return float(np.max(np.abs(lam)) - 1.0) if L.discrete else float(np.max(lam.real))


def realization_norm(L: UncertainLoop, Fs: Sequence[np.ndarray]) -> tuple[float, float]:
    """Exact H-infinity norm of realization ``F`` and its peak frequency (rad/s)."""
    A, B, C, D = realization(L, Fs)
    if L.discrete:
        nrm, theta = discrete_hinf_norm_peak(A, B, C, D)
        return nrm, theta / L.dt
    return hinf_norm_peak(A, B, C, D)


def _response(L: UncertainLoop, w: float) -> np.ndarray:
    """``M(jw)`` (or ``M(e^{jw dt})``): ``[q; z] = M [w; rho]``."""
    n = L.A.shape[0]
    s = np.exp(1j * w * L.dt) if L.discrete else 1j * w
    X = np.linalg.solve(s * np.eye(n) - L.A, np.hstack([L.Bw, L.Bp]))
    return np.vstack([L.Cq, L.Cz]) @ X + np.block([[L.Dqw, L.Dqp], [L.Dzw, L.Dzp]])


# ----------------------------------------------------------------------------------------
# Sampling (a function over a chunk, so that it can be distributed)
# ----------------------------------------------------------------------------------------


def sample_norms(L: UncertainLoop, kappa: float, seed: int, start: int, count: int) -> np.ndarray:
    """Exact norms of samples ``start .. start + count - 1`` of the realization sampler.

    Sample ``i`` draws its ``F_i`` (:func:`~hinfwalk.analysis.realizations.sample_F`,
    uniform radius) from ``numpy.random.default_rng((seed, i))``: the values do not depend
    on how the index range is cut into chunks, so chunks can run anywhere (one call per
    worker) and be concatenated. ``inf`` for an unstable sample.
    """
    if count <= 0:
        return np.zeros(0)
    As, Bs, Cs, Ds = [], [], [], []
    for i in range(int(start), int(start) + int(count)):
        rng = np.random.default_rng((int(seed), i))
        Fs = [sample_F(a, b, kappa, rng) for a, b in zip(L.w_sizes, L.q_sizes, strict=True)]
        A, B, C, D = realization(L, Fs)
        As.append(A)
        Bs.append(B)
        Cs.append(C)
        Ds.append(D)
    if L.discrete:
        return np.array([discrete_hinf_norm_peak(A, B, C, D)[0]
                         for A, B, C, D in zip(As, Bs, Cs, Ds, strict=True)])
    return hinf_norm_batch(np.array(As), np.array(Bs), np.array(Cs), np.array(Ds))[0]


#: Samples per task when the sampling runs on a Dask cluster.
SAMPLE_CHUNK = 1000


def sample_norms_on(L: UncertainLoop, kappa: float, seed: int, count: int, *,
                    workers: int | None = None, scheduler: str | None = None,
                    chunk: int = SAMPLE_CHUNK) -> np.ndarray:
    """:func:`sample_norms` of samples ``0 .. count - 1``, in chunks on a Dask cluster.

    Without ``workers`` / ``scheduler`` one in-process call. Otherwise the index range is
    cut into chunks of ``chunk`` samples, each one task of
    :class:`hinfwalk.distributed.Executor` (a local cluster of ``workers`` processes, or
    the running scheduler at ``scheduler``), and the chunks are put back in index order.
    Sample ``i`` depends only on ``(seed, i)``, so the result equals the serial one
    whatever the number of workers or the chunk size.

    Raises
    ------
    HinfwalkError
        A chunk that failed on its worker (the first one is named).
    """
    count = int(count)
    if workers is None and scheduler is None:
        return sample_norms(L, kappa, seed, 0, count)
    from hinfwalk.distributed import Executor, raise_first_failure

    chunk = max(1, int(chunk))
    tasks = [(start, (L, kappa, seed, start, min(chunk, count - start)))
             for start in range(0, count, chunk)]
    with Executor(workers, scheduler) as ex:
        results = list(ex.map(sample_norms, tasks, progress="realizations"))
    raise_first_failure(results, "sampling chunks")
    parts = sorted(results, key=lambda r: r.key)
    return np.concatenate([np.asarray(r.value, dtype=float) for r in parts]) if parts \
        else np.zeros(0)


# ----------------------------------------------------------------------------------------
# Upper bound 1: Theorem 1 with K fixed (an SDP)
# ----------------------------------------------------------------------------------------


def _young_lmi(L: UncertainLoop, kappa: float, P, gamma, eps, *, performance: bool = True):
    """LMI (15) with ``U = K P`` written on the loop's matrices (must be ``< 0``).

    Rows/columns: ``x``, ``rho``, ``z``, then one group ``q_i`` per block::

        [ A P + P A^T + sum_i eps_i Bw_i Bw_i^T   Bp       P Cz^T   P Cq_i^T          ]
        [ Bp^T                                   -gamma I  0        Dqp_i^T           ]
        [ Cz P                                    0       -gamma I  0                 ]
        [ Cq_i P                                  Dqp_i    0        -eps_i / kappa^2 I]

    For (10) ``Cq_1 = N1``, ``Cq_2 = N2 K``, ``Dqp_3 = N3``: exactly (15) with ``U = K P``
    and the blocks ``N_i`` scaled by ``kappa``. With ``performance=False`` only the ``x`` and
    the ``q_i`` with ``Cq_i != 0`` rows remain (robust quadratic stability).
    """
    from hinfwalk.design.lmi import bmat

    n = L.A.shape[0]
    rows = []
    Pi = L.A @ P + P @ L.A.T
    for (ws, _), e in zip(L.blocks(), eps, strict=True):
        Bi = L.Bw[:, ws]
        if Bi.size:
            Pi = Pi + e * (Bi @ Bi.T)
    blocks_q = [(qs, e) for (_, qs), e in zip(L.blocks(), eps, strict=True)
                if qs.stop > qs.start and (performance or np.any(L.Cq[qs]))]
    if performance:
        s, p = L.Bp.shape[1], L.Cz.shape[0]
        head = [[Pi, L.Bp, P @ L.Cz.T], [L.Bp.T, -gamma * np.eye(s), np.zeros((s, p))],
                [L.Cz @ P, np.zeros((p, s)), -gamma * np.eye(p)]]
        for qs, _ in blocks_q:
            head[0].append(P @ L.Cq[qs].T)
            head[1].append(L.Dqp[qs].T)
            head[2].append(np.zeros((p, qs.stop - qs.start)))
        rows = head
        for j, (qs, e) in enumerate(blocks_q):
            k = qs.stop - qs.start
            row = [L.Cq[qs] @ P, L.Dqp[qs], np.zeros((k, p))]
            for jj, (qs2, _) in enumerate(blocks_q):
                kk = qs2.stop - qs2.start
                row.append(-(e / kappa**2) * np.eye(k) if jj == j else np.zeros((k, kk)))
            rows.append(row)
    else:
        rows = [[Pi] + [P @ L.Cq[qs].T for qs, _ in blocks_q]]
        for j, (qs, e) in enumerate(blocks_q):
            k = qs.stop - qs.start
            row = [L.Cq[qs] @ P]
            for jj, (qs2, _) in enumerate(blocks_q):
                kk = qs2.stop - qs2.start
                row.append(-(e / kappa**2) * np.eye(k) if jj == j else np.zeros((k, kk)))
            rows.append(row)
    del n
    return bmat(rows)


def _state_scaling(L: UncertainLoop) -> np.ndarray:
    """A state similarity ``T`` making the nominal loop's Lyapunov/BRL variable ~ I."""
    from hinfwalk.lti.norms import balance_states

    t = balance_states(L.A, np.hstack([L.Bw, L.Bp]), np.vstack([L.Cq, L.Cz]))
    return np.diag(t)


def _scaled_loop(L: UncertainLoop) -> tuple[UncertainLoop, float]:
    """Diagonal state balancing and a unit time scale (``A / a``, ``B / a``; the bounds are
    unchanged: ``G_a(s) = G(a s)`` has the same norm)."""
    T = _state_scaling(L)
    Ti = np.diag(1.0 / np.diag(T))
    A = Ti @ L.A @ T
    a = float(np.linalg.norm(A, 2)) or 1.0
    Bw, Cq, Dqp, Dqw, Dzw = Ti @ L.Bw / a, L.Cq @ T, L.Dqp.copy(), L.Dqw.copy(), L.Dzw.copy()
    # per block, w_i -> c w_i and q_i -> q_i / c (Bw_i c F_i Cq_i / c: every realization
    # is the same), with c making the two channels of equal size
    for ws, qs in L.blocks():
        nb = float(np.linalg.norm(Bw[:, ws])) if ws.stop > ws.start else 0.0
        nc = float(np.linalg.norm(np.hstack([Cq[qs], Dqp[qs]]))) if qs.stop > qs.start else 0.0
        if nb > 0 and nc > 0:
            c = math.sqrt(nc / nb)
            Bw[:, ws] *= c
            Dzw[:, ws] *= c
            Cq[qs] /= c
            Dqp[qs] /= c
            Dqw[qs] /= c
            Dqw[:, ws] *= c
    return UncertainLoop(A / a, Bw, Ti @ L.Bp / a, Cq, L.Cz @ T, Dqw, Dqp,
                         Dzw, L.Dzp, L.w_sizes, L.q_sizes, L.dt), a


def fixed_k_lmi_bound(L: UncertainLoop, kappa: float = 1.0, *, solver=None,
                      margin: float = 1e-9, bisection_rtol: float = 1e-4) -> dict[str, Any]:
    """Upper bound of Theorem 1 with ``K`` fixed: ``min gamma`` s.t. the LMI of
    :func:`_young_lmi` ``< 0``, ``P > 0``, ``eps_i > 0`` (CVXPY, through
    :func:`hinfwalk.design.sdp.solve_sdp`).

    The state is balanced and time-scaled first (a similarity and ``s -> a s``, which
    leave every ``||G_F||_inf`` unchanged). The answer is checked a posteriori: the
    returned LMI value must be negative definite (its largest eigenvalue is reported). When
    no solver's minimum passes that check, ``gamma`` is found by bisection (to
    ``bisection_rtol``) on feasibility problems of largest margin, each verified.

    Returns
    -------
    dict
        ``gamma`` (``inf`` if the LMI is infeasible or the solver fails), ``status``,
        ``solver``, ``lmi_margin``, ``eps``, ``message``.
    """
    import cvxpy as cp

    from hinfwalk.design.sdp import solve_sdp
    from hinfwalk.errors import HinfwalkError

    if L.discrete:
        return {"gamma": math.nan, "status": "not applicable (discrete loop)", "solver": None,
                "lmi_margin": math.nan, "eps": [], "message": "the LMI (15) is continuous-time"}
    if np.any(L.Dqw) or np.any(L.Dzw):
        return {"gamma": math.nan, "status": "not applicable (Dqw or Dzw nonzero)",
                "solver": None, "lmi_margin": math.nan, "eps": [], "message": ""}
    S, _ = _scaled_loop(L)
    n = S.A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    g = cp.Variable()
    eps = [cp.Variable() for _ in S.w_sizes]
    M = _young_lmi(S, kappa, P, g, eps)
    k = M.shape[0]
    cons = [(M + M.T) / 2 << -margin * np.eye(k), P >> margin * np.eye(n)]
    cons += [e >= margin for e in eps]
    prob = cp.Problem(cp.Minimize(g), cons)

    def check():
        Pv = np.array(P.value)
        ev = [float(e.value) for e in eps]
        gv = float(g.value)
        Mv = _young_lmi(S, kappa, Pv, gv, ev)
        lm = float(np.max(np.linalg.eigvalsh((Mv + Mv.T) / 2)))
        ok = lm < 0 and float(np.min(np.linalg.eigvalsh(Pv))) > 0 and min(ev) > 0
        return ok, gv, lm, ev

    messages = []
    try:
        out = solve_sdp(prob, solver or ["CLARABEL", "CVXOPT"],
                        what="the fixed-K robust LMI (15)")
        ok, gv, lm, ev = check()
        if ok:
            return {"gamma": gv, "status": out.status, "solver": out.name, "lmi_margin": lm,
                    "eps": ev, "message": ""}
        messages.append(f"{out.name}: the returned LMI is not negative definite ({lm:.3e})")
    except HinfwalkError as exc:
        messages.append(str(exc))
    # the bound needs no solver status, only a verified point: retry with each solver's
    # own defaults and keep the best answer that passes the a-posteriori check
    best = None
    estimates: list[float] = []
    for name in (solver if isinstance(solver, (list, tuple)) else
                 [solver] if solver else ["CVXOPT", "CLARABEL"]):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the answer is verified below instead
                prob.solve(solver=name)
        except Exception as exc:  # noqa: BLE001 - any solver failure is only a message
            messages.append(f"{name}: {type(exc).__name__}")
            continue
        if P.value is None or g.value is None:
            messages.append(f"{name}: {prob.status}")
            continue
        ok, gv, lm, ev = check()
        if ok and (best is None or gv < best["gamma"]):
            best = {"gamma": gv, "status": f"{prob.status} (verified a posteriori)",
                    "solver": name, "lmi_margin": lm, "eps": ev, "message": "; ".join(messages)}
        elif not ok:
            messages.append(f"{name}: {prob.status}, LMI not verified ({lm:.3e})")
            estimates.append(gv)
    if best is not None:
        return best
    # near the optimum the feasible set is thin and the solvers' estimates are unreliable
    # (Clarabel reported 0.048 where the attained lower bound is 0.297): bisection on gamma
    # with the feasibility problem of largest margin t, each answer verified. The nominal
    # norm (F = 0 is admissible) is a level no feasible gamma is below.
    t = cp.Variable()
    gpar = cp.Parameter(nonneg=True)
    Mg = _young_lmi(S, kappa, P, gpar, eps)
    feas = cp.Problem(cp.Maximize(t), [(Mg + Mg.T) / 2 << -t * np.eye(k), P >> t * np.eye(n),
                                       cp.trace(P) <= n, t <= 1.0] + [e >= 0 for e in eps])

    def feasible(level: float):
        gpar.value = level
        for name in ("CLARABEL", "CVXOPT"):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    feas.solve(solver=name)
            except Exception:  # noqa: BLE001 - try the next solver
                continue
            if P.value is None or t.value is None or not t.value > 0:
                continue
            g.value = level
            ok, gv, lm, ev = check()
            if ok:
                return {"gamma": gv, "solver": name, "lmi_margin": lm, "eps": ev}
        return None

    lo = float(hinf_norm_peak(S.A, S.Bp, S.Cz, S.Dzp)[0])
    hi, found = 2.0 * lo, None
    for _ in range(30):
        found = feasible(hi)
        if found is not None:
            break
        lo, hi = hi, 2.0 * hi
    if found is not None:
        while hi > lo * (1.0 + bisection_rtol):
            mid = 0.5 * (lo + hi)
            r = feasible(mid)
            if r is None:
                lo = mid
            else:
                hi, found = mid, r
        return {**found, "status": f"bisection on gamma to {bisection_rtol:g} (verified "
                "a posteriori)", "message": "; ".join(messages)}
    return {"gamma": math.inf, "status": "failed", "solver": None, "lmi_margin": math.nan,
            "eps": [], "message": "; ".join(messages)}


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


def _mu_at(L: UncertainLoop, w: float, kappa: float, x0: np.ndarray) -> tuple[float, np.ndarray]:
    """The scaled small-gain bound at one frequency, minimized over the scalings.

    Nelder-Mead on ``log x`` from the warm start ``x0`` (when it proves robust stability)
    and from the minimizer of :func:`_mu_rs` (the scaling with the most robust-stability
    room; from a barely feasible start the simplex crawls); the better result is kept. Any
    ``x`` gives a valid bound: the optimizer only decides how tight it is.
    """
    M = _response(L, w)

    def f(lx):
        return _mu_gamma(L, M, kappa, lx)

    starts = [x0] if math.isfinite(f(x0)) else []
    r = sopt.minimize(lambda lx: _mu_rs(L, M, kappa, lx), x0, method="Nelder-Mead",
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
                   refine: int = 3) -> dict[str, Any]:
    """Frequency-wise scaled small-gain bound (mu upper bound, one scaling per block).

    At each frequency ``sup_F sigma_max(G_F)`` is at most :func:`_mu_gamma` minimized over
    the scalings (``F_i`` real or complex: the bound covers both). Computed on ``points``
    log-spaced frequencies spanning the poles plus ``0`` and the poles' magnitudes, then
    ``refine`` times on a finer grid around the largest value.

    Returns
    -------
    dict
        ``gamma`` (the largest value on the grid; ``inf`` where no scaling proves robust
        stability), ``frequency_rad_s``, ``scalings`` (the ``d_i^2`` there),
        ``grid_points``.
    """
    S, a = _scaled_loop(L) if not L.discrete else (L, 1.0)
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
        v, x = _mu_at(S, float(w), kappa, x)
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
            v, xx = _mu_at(S, float(w), kappa, xs[i])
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


# ----------------------------------------------------------------------------------------
# Lower bound: worst-F search
# ----------------------------------------------------------------------------------------


def _project(F: np.ndarray, kappa: float) -> np.ndarray:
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
    M = _response(L, w)
    Dl = _delta(L, Fs)
    mask = _delta(L, [np.ones((a, b)) for a, b in zip(L.w_sizes, L.q_sizes, strict=True)])
    val, grad = _sigma_and_grad(L, M, Dl)
    step = kappa
    for _ in range(iters):
        gb = grad * mask
        gn = float(np.linalg.norm(gb))
        if gn == 0.0:
            break
        improved = False
        # the linearized maximizer (polar factor per block: a power-iteration step) first
        cands = [_delta(L, [kappa * _polar(G) for G in _split(L, gb)])]
        t = step
        for _ in range(12):
            cands.append(_delta(L, [_project(F, kappa) for F in
                                    _split(L, Dl + (t / gn) * gb)]))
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
    return _split(L, Dl)


def _polar(G: np.ndarray) -> np.ndarray:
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


# ----------------------------------------------------------------------------------------
# Robust stability margin
# ----------------------------------------------------------------------------------------


def _quadratically_stable(S: UncertainLoop, kappa: float, solver=None) -> bool:
    import cvxpy as cp

    from hinfwalk.design.sdp import solve_sdp
    from hinfwalk.errors import HinfwalkError

    n = S.A.shape[0]
    P = cp.Variable((n, n), symmetric=True)
    eps = [cp.Variable() for _ in S.w_sizes]
    M = _young_lmi(S, kappa, P, None, eps, performance=False)
    k = M.shape[0]
    tau = 1e-7
    cons = [(M + M.T) / 2 << -tau * np.eye(k), P >> tau * np.eye(n),
            cp.trace(P) <= 1e3 * n] + [e >= 0 for e in eps]
    prob = cp.Problem(cp.Minimize(0), cons)
    try:
        solve_sdp(prob, solver or ["CLARABEL", "CVXOPT"], what="the robust stability LMI")
    except HinfwalkError:
        return False
    Mv = _young_lmi(S, kappa, np.array(P.value), None, [float(e.value) for e in eps],
                    performance=False)
    return bool(np.max(np.linalg.eigvalsh((Mv + Mv.T) / 2)) < 0
                and np.min(np.linalg.eigvalsh(np.array(P.value))) > 0)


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
    mask = _delta(L, [np.ones(s) for s in shapes])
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
            D = _delta(L, Fs)
            cands = [[kappa * _polar(G) for G in _split(L, gb)]]
            t = kappa
            for _ in range(10):
                cands.append([_project(F, kappa) for F in _split(L, D + (t / gn) * gb)])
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
        if _abscissa(L, A) >= 0:
            hit = float(t)
            break
        prev = float(t)
    lo, hi = prev, hit
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        A, _, _, _ = realization(L, [mid * F for F in Fs])
        if _abscissa(L, A) >= 0:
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
    if L.A.size and _abscissa(L, L.A) >= 0:
        z = [np.zeros((a, b)) for a, b in zip(L.w_sizes, L.q_sizes, strict=True)]
        return {"lower": 0.0, "upper": 0.0, "F": z, "lower_method": "nominal unstable"}
    rng = np.random.default_rng(seed)
    # lower bound (continuous: LMI; discrete: none rigorous here -> 0)
    lower = 0.0
    method = "quadratic stability LMI"
    if not L.discrete and not np.any(L.Dqw):
        S, _ = _scaled_loop(L)
        lo, hi = 0.0, 1.0
        while _quadratically_stable(S, hi, solver) and hi < kappa_max:
            lo, hi = hi, hi * 4.0
        if hi >= kappa_max and lo == hi / 4.0 and _quadratically_stable(S, hi, solver):
            lo = hi
        else:
            while hi - lo > rtol * hi:
                mid = 0.5 * (lo + hi) if lo > 0 else hi / 4.0
                if mid < 1e-12:
                    break
                if _quadratically_stable(S, mid, solver):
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


# ----------------------------------------------------------------------------------------
# The whole analysis
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorstCase:
    """Result of :func:`worst_case`. :meth:`to_dict` is the ``analysis.json`` contract."""

    kappa: float
    design_gamma: float
    upper: float
    upper_method: str
    upper_fixed_K_lmi: float
    upper_mu: float
    lower: float
    lower_F: list[np.ndarray]
    peak_frequency_rad_s: float
    margin_lower: float
    margin_upper: float
    margin_F: list[np.ndarray] | None
    samples: np.ndarray
    details: dict = field(default_factory=dict)

    @property
    def ratio_upper_lower(self) -> float:
        if self.lower > 0 and math.isfinite(self.lower):
            return self.upper / self.lower
        return math.nan

    def to_dict(self) -> dict[str, Any]:
        def fdict(Fs):
            if Fs is None:
                return None
            return {f"F{i + 1}": np.asarray(F).tolist() for i, F in enumerate(Fs)}

        fin = self.samples[np.isfinite(self.samples)]
        return {
            "kappa": self.kappa,
            "design_gamma": self.design_gamma,
            "worst_case": {
                "upper": self.upper,
                "upper_method": self.upper_method,
                "upper_fixed_K_lmi": self.upper_fixed_K_lmi,
                "upper_mu": self.upper_mu,
                "lower": self.lower,
                "lower_F": fdict(self.lower_F),
                "peak_frequency_rad_s": self.peak_frequency_rad_s,
                "ratio_upper_lower": self.ratio_upper_lower,
            },
            "stability_margin": {"lower": self.margin_lower, "upper": self.margin_upper,
                                 "F": fdict(self.margin_F)},
            "samples": {
                "count": int(self.samples.size),
                "max": float(self.samples.max()) if self.samples.size else math.nan,
                "mean": float(fin.mean()) if fin.size else math.nan,
                "min": float(self.samples.min()) if self.samples.size else math.nan,
            },
        }


def _positive_kappa(kappa) -> float:
    try:
        k = float(kappa)
    except (TypeError, ValueError):
        raise InputError(f"kappa must be a positive number; got {kappa!r}") from None
    if not (math.isfinite(k) and k > 0):
        raise InputError(f"kappa must be a positive finite number (the bound on ||F_i||_2); "
                         f"got {kappa!r}")
    return k


def worst_case_loop(L: UncertainLoop, kappa: float = 1.0, *, design_gamma: float = math.nan,
                    samples: int = 200, seed: int = 0, restarts: int = 6, solver=None,
                    margin: bool = True, progress=None, workers: int | None = None,
                    scheduler: str | None = None) -> WorstCase:
    """:func:`worst_case` on an :class:`UncertainLoop` (continuous or discrete)."""
    kappa = _positive_kappa(kappa)
    if int(samples) != samples or samples < 0:
        raise InputError(f"samples must be an integer >= 0; got {samples}")
    _check_loop(L)

    def say(msg):
        if progress is not None:
            progress(msg)

    say(f"sampling {samples} realizations")
    sampled = sample_norms_on(L, kappa, seed, int(samples), workers=workers,
                              scheduler=scheduler)
    finite = sampled[np.isfinite(sampled)]
    say("fixed-K LMI (15)")
    lmi = fixed_k_lmi_bound(L, kappa, solver=solver)
    say("scaled small gain on a frequency grid")
    mu = mu_upper_bound(L, kappa)
    # the search starts also from the three worst samples
    say("worst-F search")
    order = np.argsort(-np.where(np.isfinite(sampled), sampled, np.inf))[:3]
    starts = []
    for i in order[: min(3, sampled.size)]:
        rng = np.random.default_rng((int(seed), int(i)))
        starts.append([sample_F(a, b, kappa, rng) for a, b in zip(L.w_sizes, L.q_sizes,
                                                                     strict=True)])
    low = worst_F_search(L, kappa, restarts=restarts, seed=seed, starts=starts)
    ups = {"fixed_K_lmi": lmi["gamma"], "mu": mu["gamma"]}
    finite_ups = {k: v for k, v in ups.items() if v is not None and math.isfinite(v)}
    if finite_ups:
        method = min(finite_ups, key=finite_ups.get)
        upper = finite_ups[method]
    else:
        method, upper = "none", math.inf
    if math.isfinite(low["lower"]) and upper < low["lower"] * (1 - 1e-6):
        # cannot happen for a correct bound; say so rather than hide it
        raise ArithmeticError(f"upper bound {upper} below the attained lower bound "
                              f"{low['lower']}: a numerical failure of the {method} bound")
    if margin:
        say("robust stability margin")
        sm = stability_margin(L, seed=seed, solver=solver)
    else:
        sm = {"lower": math.nan, "upper": math.nan, "F": None, "lower_method": "skipped"}
    return WorstCase(
        kappa=kappa, design_gamma=float(design_gamma), upper=float(upper),
        upper_method=method, upper_fixed_K_lmi=float(lmi["gamma"]), upper_mu=float(mu["gamma"]),
        lower=low["lower"], lower_F=low["F"], peak_frequency_rad_s=low["peak_frequency_rad_s"],
        margin_lower=float(sm["lower"]), margin_upper=float(sm["upper"]), margin_F=sm["F"],
        samples=sampled,
        details={"lmi": lmi, "mu": mu, "search_evaluations": low["evaluations"],
                 "margin_lower_method": sm.get("lower_method"),
                 "samples_unstable": int(sampled.size - finite.size)},
    )


def _check_controller(model, controller) -> np.ndarray:
    K = getattr(controller, "K", controller)
    K = np.asarray(K, dtype=float)
    if K.shape != (model.n_input, model.n_active):
        raise InputError(
            f"the controller's K has shape {K.shape} but the model has {model.n_input} inputs "
            f"and {model.n_active} active states: a controller for another model?")
    cl = getattr(controller, "closed_loop", None)
    method = getattr(controller, "method", "")
    if cl is not None and method != "observer":
        Acl = np.asarray(cl.A, dtype=float)
        ref = model.A_r + model.B @ K
        if Acl.shape != ref.shape or not np.allclose(Acl, ref, rtol=1e-8,
                                                    atol=1e-10 * max(1.0, np.abs(ref).max())):
            raise InputError(
                "the controller's closed loop A_r + B K does not match this model's: the "
                "controller was designed for another model "
                f"({getattr(controller, 'model_name', '')!r} vs {getattr(model, 'name', '')!r})")
    return K


def worst_case(model, controller, kappa: float = 1.0, *, samples: int = 200, seed: int = 0,
               restarts: int = 6, solver=None, margin: bool = True,
               progress=None, workers: int | None = None,
               scheduler: str | None = None) -> WorstCase:
    """Upper and lower bounds on the worst-case gain over ``||F_i||_2 <= kappa``.

    Parameters
    ----------
    model : ConstrainedLinearModel
        With uncertainty blocks (10).
    controller : Controller or array_like
        A state-feedback controller (its ``K``; the closed loop it stores must be this
        model's), or ``K`` itself.
    kappa : float
        Size of the uncertainty set (``kappa = 1``: the model's).
    samples : int
        Random realizations (:func:`sample_norms`) for comparison; the search also starts
        from the three worst.
    seed : int
        Seed of the samples and of the search's restarts.
    restarts : int
        Random starts of the worst-F search.
    solver
        SDP solver(s) of the LMI bounds (CVXPY names).
    margin : bool
        Also bracket the robust stability margin.
    progress : callable, optional
        Called with a short message before each stage.
    workers, scheduler
        Evaluate the samples on a local Dask cluster of ``workers`` processes or on the
        running scheduler at ``scheduler`` (:func:`sample_norms_on`); the values equal the
        serial ones.

    Returns
    -------
    WorstCase
        ``to_dict()`` gives the ``analysis.json`` document.

    Raises
    ------
    InputError
        ``kappa <= 0``, a model without uncertainty blocks, a controller for another model.
    """
    kappa = _positive_kappa(kappa)
    if getattr(model, "uncertainty", None) is None:
        raise InputError("the model has no uncertainty blocks (M1..N3): nothing to analyse; "
                         "give a model.json with an 'uncertainty' entry")
    if getattr(controller, "method", "") == "observer":
        raise InputError("worst_case analyses state feedback u = K r; the observer-based "
                         "controller's closed loop has other states")
    K = _check_controller(model, controller)
    L = uncertain_loop(model, K)
    gamma = float(getattr(controller, "gamma", math.nan))
    return worst_case_loop(L, kappa, design_gamma=gamma, samples=samples, seed=seed,
                           restarts=restarts, solver=solver, margin=margin, progress=progress,
                           workers=workers, scheduler=scheduler)
