"""Robust periodic H-infinity along a gait: Theorem 1 with per-knot uncertainty.

**The per-knot uncertainty** (:func:`fit_gait_uncertainty`). As at a pose
(:mod:`hinfwalk.model.uncertainty`): the robot is perturbed (every body's mass and
rotational inertia by ``1 + U(-rel, rel)``, every link length by ``1 + U(-length_rel,
length_rel)``, :func:`hinfwalk.gait.linear.perturbed_robot`), linearized along the
nominal gait in the nominal coordinates (bases), and per knot the changes of
``[A_r, B, A_rho]`` (one matrix, ``n_{k+1} x (n_k + nu + m_k)``) are fitted by
:func:`~hinfwalk.model.uncertainty.fit_block` as ``M_k F_k [N_r,k  N_u,k  N_rho,k]`` with
``||F_k||_2 <= 1`` covering every sample. With the delay the controller's state is
``xi = [r; u]``, so per knot

    xi_{k+1} = (F_k + Mh_k Delta_k Nx_k) xi_k + G_k w_k + (E_k + Mh_k Delta_k N_rho,k) rho_k,

``Mh_k = [M_k; 0]``, ``Nx_k = [N_r,k  N_u,k]``, and any sequence ``||Delta_k|| <= 1``
(time-varying, one per knot) is allowed.

**The scaled problem** (:func:`robust_periodic_hinf`). Write the uncertainty as a loop
``p_k = Delta_k q_k``, ``q_k = Nx_k xi_k + N_rho,k rho_k``, so ``|p_k| <= |q_k|`` at every
knot. With one Young's scalar ``eps > 0`` held over the period, the dissipation
inequality

    sum |z_k|^2 + eps |q_k|^2 - gamma^2 |rho_k|^2 - eps |p_k|^2 < 0

for every ``rho, p`` bounds the l2 gain ``rho -> z`` by ``gamma`` for every such
``Delta`` (add ``eps (|p_k|^2 - |q_k|^2) <= 0``): Theorem 1's S-procedure, per knot. With
``p = (gamma / sqrt(eps)) pt`` this is an H-infinity problem of level ``gamma`` from
``[rho; pt]`` to ``[z; sqrt(eps) q]``, whose output has a feedthrough from ``rho``. For
fixed ``(eps, gamma)`` its state-feedback game is the Riccati recursion with the cross
term eliminated (``A' = F - B R^-1 S^T``, ``Q' = Q - S R^-1 S^T``, ``G = -B R^-1 B^T``),
made periodic as for the nominal design (the period's map composed into one DARE,
:func:`hinfwalk.design.periodic._compose`, then one exact sweep that must return to it
with every knot's concavity condition ``gamma^2 I - Dd^T Dd - Ed^T P Ed > 0`` and a
stable loop under the gains). ``gamma`` by bisection, ``eps`` by a golden-section
search on ``log eps``; optionally one ``eps`` per phase of the gait (the S-procedure
holds knot by knot with any positive ``eps_k``), by a pattern search from the best single
one (:func:`_phase_search`). The game is formed from the weights' block structure
(:func:`scaled_game`; :func:`_scaled_game_dense` is the direct transcription).

**The check** (:func:`uncertainty_realizations`, :func:`realized_plant`): the bound is a
sufficient condition; its ground truth is the exact lifted norm
(:func:`hinfwalk.design.periodic.periodic_certificate`) of each realization of the
uncertainty (random ``Delta_k`` with ``||Delta_k|| = 1``) under the gains.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from hinfwalk.design.periodic import (
    PeriodicPlant,
    _compose,
    closed_loop_maps,
    gait_phases,
    monodromy,
    periodic_certificate,
)
from hinfwalk.errors import InfeasibleError, InputError
from hinfwalk.model.uncertainty import sign_fixed

__all__ = [
    "GaitUncertainty",
    "fit_gait_uncertainty",
    "realized_plant",
    "uncertainty_realizations",
    "robust_periodic_hinf",
    "scaled_game",
    "scaled_data",
    "feedback_uncertainty",
    "check_realizations",
    "check_physical",
    "MASS_REL",
    "LENGTH_REL",
    "SAMPLES",
    "YOUNG_SCALARS",
    "gait_phases",
]

#: default relative box on every body's mass and rotational inertia
MASS_REL = 0.02
#: default relative box on every link length (joint and foot placements), as at the
#: flat quadruped's pose
LENGTH_REL = 0.005
#: default number of perturbed robots the per-knot uncertainty is fitted to
SAMPLES = 8
#: Young's scalars of the robust design: one per phase of the gait ("phase") or one over
#: the period ("period")
YOUNG_SCALARS = "period"


@dataclass
class GaitUncertainty:
    """Per-knot blocks ``[dA_r, dB, dA_rho] = M_k F_k [N_r,k N_u,k N_rho,k]``.

    ``M[k]`` is ``n_{k+1} x f_k``, ``N[k]`` is ``f_k x (n_k + nu + m_k)``; ``nx[k] = n_k + nu``
    (the columns of ``N[k]`` acting on ``xi``; the rest act on ``rho``).
    """

    M: list
    N: list
    nx: list
    info: dict = field(default_factory=dict)

    @property
    def knots(self) -> int:
        return len(self.M)

    def scaled(self, factor: float) -> GaitUncertainty:
        """The same set with every ``M_k`` scaled by ``factor``."""
        return GaitUncertainty([factor * M for M in self.M], self.N, self.nx,
                               {**self.info, "scale": factor})


def _changes(lin, lin2) -> list:
    """Per knot ``[A_r' - A_r, B' - B, A_rho' - A_rho]`` of two linearizations."""
    return [np.hstack([lin2.A_r[k] - lin.A_r[k], lin2.B[k] - lin.B[k],
                       lin2.A_rho[k] - lin.A_rho[k]]) for k in range(lin.knots)]


def _fit_knots(D: np.ndarray, rtol: float = 1e-6):
    """:func:`~hinfwalk.model.uncertainty.fit_block` for a batch of knots of one shape.

    ``D`` is ``(knots, samples, rows, cols)``. The subspaces come from the Gram matrices
    ``sum_s D_s D_s^T`` and ``sum_s D_s^T D_s`` (one batched ``eigh`` per side instead of
    two SVDs of the stacked samples per knot), so directions with singular values below
    ``rtol`` times the largest (the Gram's round-off, ``rtol^2`` on its eigenvalues) are
    dropped; what they leave out is reported as ``uncovered``. Otherwise as ``fit_block``
    with ``rank=None, shape="data"``: the same weights, scale and sign convention.
    Returns lists ``M``, ``N`` and the per-knot ``uncovered``.
    """
    K, S, r, c = D.shape
    Dl = D.transpose(0, 2, 1, 3).reshape(K, r, S * c)
    Dr = D.reshape(K, S * r, c)
    lamL, UL = np.linalg.eigh(Dl @ Dl.transpose(0, 2, 1))
    lamR, VR = np.linalg.eigh(Dr.transpose(0, 2, 1) @ Dr)
    lamL, UL = lamL[:, ::-1], UL[:, :, ::-1]
    lamR, VR = lamR[:, ::-1], VR[:, :, ::-1]
    Ms, Ns, unc = [], [], []
    for k in range(K):
        sl = np.sqrt(np.maximum(lamL[k], 0.0))
        sr = np.sqrt(np.maximum(lamR[k], 0.0))
        a = max(1, int(np.sum(sl > rtol * max(sl[0], 1e-300))))
        b = max(1, int(np.sum(sr > rtol * max(sr[0], 1e-300))))
        U = sign_fixed(UL[k][:, :a].T).T
        V = sign_fixed(VR[k][:, :b].T).T
        wl = np.sqrt(sl[:a] / max(sl[0], 1e-300))
        wr = np.sqrt(sr[:b] / max(sr[0], 1e-300))
        Phi = U.T @ D[k] @ V  # (S, a, b)
        norms = np.linalg.svd(Phi / wl[None, :, None] / wr[None, None, :], compute_uv=False)
        top = norms[:, 0]
        s = float(top.max()) if top.size and top.max() > 0 else 1e-12
        out = D[k] - U @ Phi @ V.T
        res = np.sqrt((out**2).sum(axis=(1, 2))) / np.maximum(
            np.sqrt((D[k] ** 2).sum(axis=(1, 2))), 1e-300)
        n = max(a, b)
        M = np.zeros((r, n))
        M[:, :a] = U * (s * wl)[None, :]
        N = np.zeros((n, c))
        N[:b] = (V * wr[None, :]).T
        Ms.append(M)
        Ns.append(N)
        unc.append(float(res.max()))
    return Ms, Ns, unc


def fit_gait_uncertainty(g, lin, robot=None, *, count: int = SAMPLES, mass_rel: float = MASS_REL,
                         length_rel: float = LENGTH_REL, seed: int = 0,
                         progress=None) -> GaitUncertainty:
    """Fit the per-knot uncertainty of a gait from ``count`` perturbed robots.

    Each sample relinearizes the whole gait (analytical derivatives) with a perturbed robot
    (:func:`hinfwalk.gait.linear.perturbed_robot`: masses and rotational inertias
    ``+-mass_rel``, link lengths ``+-length_rel``) in the nominal bases (``lin``'s: the
    controller's coordinates); per knot the samples' changes are fitted as by
    :func:`~hinfwalk.model.uncertainty.fit_block`, batched over the knots of one shape
    (:func:`_fit_knots`).
    """
    from hinfwalk.gait.linear import linearize_gait, perturbed_robot
    from hinfwalk.gait.reference import gait_robot

    if count < 2:
        raise InputError(f"the per-knot uncertainty needs at least 2 samples; got {count}")
    if not mass_rel > 0 or not length_rel >= 0:
        raise InputError(f"mass_rel must be > 0 and length_rel >= 0; got {mass_rel}, "
                         f"{length_rel}")
    if robot is None:
        robot, _ = gait_robot(g.robot)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    samples = []
    for j in range(count):
        if progress:
            progress(f"per-knot uncertainty: sample {j + 1}/{count}")
        rob = perturbed_robot(robot, mass_rel, rng, length_rel)
        samples.append(_changes(lin, linearize_gait(g, rob, bases=lin)))
    t_lin = time.perf_counter() - t0
    nu = lin.B[0].shape[1]
    Ms, Ns, unc = [None] * lin.knots, [None] * lin.knots, [0.0] * lin.knots
    groups: dict[tuple, list] = {}  # knots of one shape are fitted in one batch
    for k in range(lin.knots):
        groups.setdefault(samples[0][k].shape, []).append(k)
    for ks in groups.values():
        D = np.array([[s[k] for s in samples] for k in ks])
        M, N, u = _fit_knots(D)
        for i, k in enumerate(ks):
            Ms[k], Ns[k], unc[k] = M[i], N[i], u[i]
    nx = [lin.A_r[k].shape[1] + nu for k in range(lin.knots)]
    ranks = [M.shape[1] for M in Ms]
    return GaitUncertainty(Ms, Ns, nx, {
        "source": "fitted per knot to perturbed robots linearized along the nominal gait",
        "samples": count, "mass_rel": mass_rel, "length_rel": length_rel, "seed": seed,
        "rank_max": int(max(ranks)), "uncovered_max": float(max(unc)),
        "sample_linearization_s": t_lin, "fit_s": time.perf_counter() - t0 - t_lin,
    })


def feedback_uncertainty(unc: GaitUncertainty, plant: PeriodicPlant) -> GaitUncertainty:
    """The per-knot uncertainty on the plant of ``static="feedback"``.

    There ``xi = [r; u; rho]``: the columns of ``N_k`` that acted on ``rho`` act on the
    state, and the disturbance (the terrain at touchdown, ``plant.E[k]``) has no
    uncertain part; ``M_k`` acts on the ``r_{k+1}`` rows, the first of ``xi_{k+1}``.
    """
    N = [np.hstack([Nk, np.zeros((Nk.shape[0], plant.E[k].shape[1]))])
         for k, Nk in enumerate(unc.N)]
    for k, Nk in enumerate(unc.N):
        if Nk.shape[1] != plant.F[k].shape[1]:
            raise InputError("the uncertainty does not match the feedback plant's states")
    return GaitUncertainty(unc.M, N, [Nk.shape[1] for Nk in unc.N],
                           {**unc.info, "static_states": "feedback"})


def realized_plant(plant: PeriodicPlant, unc: GaitUncertainty, deltas: list) -> PeriodicPlant:
    """The plant with ``Delta_k`` put in: ``F + Mh Delta Nx``, ``E + Mh Delta N_rho``."""
    F, E = [], []
    for k in range(plant.knots):
        D = unc.M[k] @ deltas[k] @ unc.N[k]
        n1 = D.shape[0]
        Fk, Ek = plant.F[k].copy(), plant.E[k].copy()
        Fk[:n1] += D[:, : unc.nx[k]]
        Ek[:n1] += D[:, unc.nx[k]:]
        F.append(Fk)
        E.append(Ek)
    return PeriodicPlant(F, plant.G, E, plant.C, plant.D, plant.S, plant.nu, plant.rate,
                         plant.phases)


def uncertainty_realizations(unc: GaitUncertainty, count: int, rng: np.random.Generator):
    """``count`` realizations: per knot a Gaussian ``Delta_k`` scaled to ``||Delta_k|| = 1``."""
    out = []
    for _ in range(count):
        ds = [rng.standard_normal((M.shape[1],) * 2) for M in unc.M]  # the draws, in order
        by_size: dict[int, list] = {}
        for k, D in enumerate(ds):
            by_size.setdefault(D.shape[0], []).append(k)
        for ks in by_size.values():  # spectral norms batched over the knots of one size
            norms = np.linalg.svd(np.array([ds[k] for k in ks]), compute_uv=False)[:, 0]
            for k, nrm in zip(ks, norms, strict=True):
                ds[k] = ds[k] / max(nrm, 1e-300)
        out.append(ds)
    return out


def _knot_data(plant: PeriodicPlant, unc: GaitUncertainty, k: int, eps: float, gamma: float):
    """Knot ``k`` of the scaled problem: ``F, B = [G, Ed], Ct, Dt, m_d`` (module text)."""
    F, G, E, C, D = plant.F[k], plant.G[k], plant.E[k], plant.C[k], plant.D[k]
    n1 = unc.M[k].shape[0]
    Mh = np.zeros((F.shape[0], unc.M[k].shape[1]))
    Mh[:n1] = unc.M[k]
    se = math.sqrt(eps)
    Nx, Nr = unc.N[k][:, : unc.nx[k]], unc.N[k][:, unc.nx[k]:]
    m, f, nu = E.shape[1], Mh.shape[1], plant.nu
    Ed = np.hstack([E, (gamma / se) * Mh])
    Ct = np.vstack([C, se * Nx])
    Dt = np.zeros((C.shape[0] + Nx.shape[0], nu + m + f))
    Dt[: C.shape[0], :nu] = D
    Dt[C.shape[0]:, nu:nu + m] = se * Nr
    return F, np.hstack([G, Ed]), Ct, Dt, m + f


def _step(F, B, Ct, Dt, md, g2, Pn, nu):
    """One exact game step; ``(P, K)`` or ``None`` when a knot's condition fails."""
    Rt = Dt.T @ Dt
    Rt[nu:, nu:] -= g2 * np.eye(md)
    H = Rt + B.T @ Pn @ B
    Hdd = H[nu:, nu:]
    if md and np.linalg.eigvalsh(-0.5 * (Hdd + Hdd.T)).min() <= 0:
        return None
    L = B.T @ Pn @ F + Dt.T @ Ct
    try:
        KK = -np.linalg.solve(H, L)
    except np.linalg.LinAlgError:
        return None
    P = Ct.T @ Ct + F.T @ Pn @ F + L.T @ KK
    P = 0.5 * (P + P.T)
    if not np.all(np.isfinite(P)):
        return None
    return P, KK[:nu]


def _scaled_game_dense(plant: PeriodicPlant, unc: GaitUncertainty, eps, gamma: float):
    """:func:`scaled_game` with every knot's weights formed and inverted densely.

    The direct transcription of the module text (the tests' independent route).
    """

    g2 = gamma * gamma
    nu = plant.nu
    eps_k = np.broadcast_to(np.asarray(eps, dtype=float), (plant.knots,))
    data = [_knot_data(plant, unc, k, float(eps_k[k]), gamma) for k in range(plant.knots)]
    trip = None
    for k in range(plant.knots - 1, -1, -1):
        F, B, Ct, Dt, md = data[k]
        R = Dt.T @ Dt
        R[nu:, nu:] -= g2 * np.eye(md)
        S = Ct.T @ Dt
        try:
            RiS = np.linalg.solve(R, S.T)
            RiB = np.linalg.solve(R, B.T)
        except np.linalg.LinAlgError:
            raise InfeasibleError(f"gamma = {gamma:.6g}: singular weight") from None
        Q = Ct.T @ Ct - S @ RiS
        t = (F - B @ RiS, -B @ RiB, 0.5 * (Q + Q.T))
        trip = t if trip is None else _compose(t, trip)
    X0 = _stabilizing_fixed_point(trip, gamma)
    P, K = [None] * plant.knots, [None] * plant.knots
    Pn = X0
    for k in range(plant.knots - 1, -1, -1):
        res = _step(*data[k], g2, Pn, nu)
        if res is None:
            raise InfeasibleError(f"gamma = {gamma:.6g}: a knot's condition fails")
        P[k], K[k] = res
        Pn = P[k]
    return _checked(plant, P, K, X0, gamma)


def _stabilizing_fixed_point(trip, gamma: float) -> np.ndarray:
    """The period map's stabilizing fixed point (one DARE with the factors of ``G``)."""
    import scipy.linalg as sla

    A, Gp, H = trip
    lam, V = np.linalg.eigh(0.5 * (Gp + Gp.T))
    keep = np.abs(lam) > 1e-13 * max(1.0, np.abs(lam).max())
    Bf = V[:, keep] * np.sqrt(np.abs(lam[keep]))
    Rf = np.diag(-np.sign(lam[keep]))
    try:
        with np.errstate(all="ignore"):
            X0 = sla.solve_discrete_are(A, Bf, H, Rf)
    except (np.linalg.LinAlgError, ValueError):
        raise InfeasibleError(f"gamma = {gamma:.6g}: no stabilizing periodic solution") from None
    if not np.all(np.isfinite(X0)):
        raise InfeasibleError(f"gamma = {gamma:.6g}: no finite periodic solution")
    X0 = 0.5 * (X0 + X0.T)
    if np.linalg.eigvalsh(X0).min() < -1e-9 * max(1.0, np.abs(X0).max()):
        raise InfeasibleError(f"gamma = {gamma:.6g}: the periodic solution is not >= 0")
    return X0


def _checked(plant: PeriodicPlant, P: list, K: list, X0: np.ndarray, gamma: float):
    """The sweep from ``X0`` must return to it, and the gains must stabilize the plant."""
    if np.abs(P[0] - X0).max() > 1e-6 * max(1e-300, np.abs(X0).max()):
        raise InfeasibleError(f"gamma = {gamma:.6g}: the sweep does not return to the solution")
    if np.abs(np.linalg.eigvals(monodromy(closed_loop_maps(plant, K)))).max() >= 1.0:
        raise InfeasibleError(f"gamma = {gamma:.6g}: the game's gains do not stabilize")
    return P, K


def scaled_data(plant: PeriodicPlant, unc: GaitUncertainty) -> list:
    """Per knot the products of the scaled problem that depend on neither ``eps`` nor
    ``gamma`` (for :func:`scaled_game`; computed once per design)."""
    out = []
    for k in range(plant.knots):
        C, D, G = plant.C[k], plant.D[k], plant.G[k]
        if np.abs(C.T @ D).max(initial=0.0) > 0:
            return []  # a cross term C^T D: the dense route serves
        Nx, Nr = unc.N[k][:, : unc.nx[k]], unc.N[k][:, unc.nx[k]:]
        n1 = unc.M[k].shape[0]
        Mc = unc.M[k][:, np.abs(unc.M[k]).max(axis=0) > 0]  # M's non-zero columns
        Mh = np.zeros((plant.F[k].shape[0], Mc.shape[1]))
        Mh[:n1] = Mc
        Ruu = D.T @ D
        GRG = G @ np.linalg.solve(Ruu, G.T)
        out.append({"CtC": C.T @ C, "NxNx": Nx.T @ Nx, "NrNx": Nr.T @ Nx, "NrNr": Nr.T @ Nr,
                    "MM": Mh @ Mh.T, "Mh": Mh, "GRG": 0.5 * (GRG + GRG.T), "Ruu": Ruu,
                    "EMh": np.hstack([plant.E[k], Mh])})
    return out


def scaled_game(plant: PeriodicPlant, unc: GaitUncertainty, eps, gamma: float,
                data: list | None = None):
    """The periodic game of the scaled problem at ``(eps, gamma)``: ``(P, K)``.

    ``eps``: one Young's scalar, or one per knot (an array of ``plant.knots``; the
    S-procedure holds knot by knot with any positive ``eps_k``).

    The weights are block diagonal (``R = diag(D^T D, eps N_rho^T N_rho - gamma^2 I,
    -gamma^2 I)``, cross term ``S = [0, eps N_x^T N_rho, 0]``), so eliminating it needs only
    the Cholesky factor of ``W = gamma^2 I - eps N_rho^T N_rho`` (the static states'
    width): ``A' = F + E W^-1 eps N_rho^T N_x``, ``Q' = C^T C + eps N_x^T N_x + eps^2 N_x^T
    N_rho W^-1 N_rho^T N_x``, ``G' = -G (D^T D)^-1 G^T + E W^-1 E^T + Mh Mh^T / eps``. The
    knots' maps are composed into the period's (one DARE), and one exact sweep from its
    solution checks, knot by knot, the maximizer's concavity ``diag(W, gamma^2 I) -
    [E, g Mh]^T P [E, g Mh] > 0`` (``g = gamma / sqrt(eps)``), returns to it and gives the
    saddle point's gains ``K = -(D^T D)^-1 G^T P (I - G' P)^-1 A'``. The same game as
    :func:`_scaled_game_dense` (the direct transcription, which also serves a plant
    with a cross term ``C^T D``). ``data``: :func:`scaled_data` (computed when not given).
    Raises :class:`InfeasibleError` when it has no stabilizing periodic solution.
    """
    from scipy.linalg.lapack import dpotrf, dtrtrs

    if data is None:
        data = scaled_data(plant, unc)
    if not data:
        return _scaled_game_dense(plant, unc, eps, gamma)
    g2 = gamma * gamma
    N = plant.knots
    eps_k = np.broadcast_to(np.asarray(eps, dtype=float), (N,))
    maps = [None] * N
    for k in range(N):
        d, E, eps = data[k], plant.E[k], float(eps_k[k])
        m = E.shape[1]
        Gp = d["MM"] / eps - d["GRG"]
        Ap, Qp = plant.F[k], d["CtC"] + eps * d["NxNx"]
        if m:
            W = -eps * d["NrNr"]
            W.flat[:: m + 1] += g2
            c, info = dpotrf(W, lower=1, overwrite_a=1)
            if info:
                raise InfeasibleError(f"gamma = {gamma:.6g}: gamma^2 I - eps N_rho^T N_rho is "
                                      "not positive")
            Z = dtrtrs(c, np.hstack([eps * d["NrNx"], E.T]), lower=1)[0]
            nx = Ap.shape[1]
            Zx, ZE = Z[:, :nx], Z[:, nx:]
            Ap = Ap + ZE.T @ Zx
            Qp = Qp + Zx.T @ Zx
            Gp = Gp + ZE.T @ ZE
        maps[k] = (Ap, 0.5 * (Gp + Gp.T), 0.5 * (Qp + Qp.T), W if m else None)
    trip = None
    for k in range(N - 1, -1, -1):
        t = maps[k][:3]
        trip = t if trip is None else _compose(t, trip)
    X0 = _stabilizing_fixed_point(trip, gamma)
    P, K = [None] * N, [None] * N
    Pn = X0
    for k in range(N - 1, -1, -1):
        d, (Ap, Gp, Qp, _) = data[k], maps[k]
        E, EMh, eps = plant.E[k], data[k]["EMh"], float(eps_k[k])
        g = gamma / math.sqrt(eps)
        m = E.shape[1]
        if EMh.shape[1]:
            Bd = EMh.copy()
            Bd[:, m:] *= g
            Hd = -(Bd.T @ (Pn @ Bd))
            Hd[:m, :m] += g2 * np.eye(m) - eps * d["NrNr"]
            Hd.flat[m * (EMh.shape[1] + 1):: EMh.shape[1] + 1] += g2
            if dpotrf(Hd, lower=1, overwrite_a=1)[1]:
                raise InfeasibleError(f"gamma = {gamma:.6g}: a knot's condition fails")
        try:
            Xp = np.linalg.solve(np.eye(Pn.shape[0]) - Gp @ Pn, Ap)  # the next state
        except np.linalg.LinAlgError:
            raise InfeasibleError(f"gamma = {gamma:.6g}: a knot's condition fails") from None
        PX = Pn @ Xp
        Pk = Qp + Ap.T @ PX
        Pk = 0.5 * (Pk + Pk.T)
        if not np.all(np.isfinite(Pk)):
            raise InfeasibleError(f"gamma = {gamma:.6g}: the game Riccati diverged")
        P[k], K[k] = Pk, -np.linalg.solve(d["Ruu"], plant.G[k].T @ PX)
        Pn = Pk
    return _checked(plant, P, K, X0, gamma)


def _bisect(plant, unc, eps, lo, hi, rtol, hi_max, data=None):
    """Least ``gamma`` of the scaled game at ``eps`` to ``rtol``, in ``(lo, hi]``.

    ``lo`` is known infeasible (e.g. the nominal design's lower bracket); ``hi`` is grown
    by factors of 2 (up to ``hi_max``) until feasible. Returns ``(gamma, P, K, lo, calls)``
    or ``None``.
    """
    calls = 0
    best = None
    while hi <= hi_max:
        calls += 1
        try:
            best = (hi, *scaled_game(plant, unc, eps, hi, data))
            break
        except InfeasibleError:
            lo, hi = hi, 2.0 * hi
    if best is None:
        return None
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        calls += 1
        try:
            best = (mid, *scaled_game(plant, unc, eps, mid, data))
            hi = mid
        except InfeasibleError:
            lo = mid
    return (*best, lo, calls)


def _phase_search(plant, unc, data, phases, eps0: float, best: tuple, lo_n: float,
                  rtol: float, factors=(4.0, 2.0, 2.0**0.5), progress=None):
    """Young's scalars per phase by a pattern search from one scalar ``eps0``.

    ``best = (gamma, P, K)`` at ``eps0`` everywhere. For each factor (coarse to fine) and
    each phase, the phase's scalar is multiplied (then divided) by the factor while that
    lowers ``gamma`` by more than ``rtol``: one game call at ``(1 - rtol)`` times the best
    ``gamma`` says whether it does, and only then is ``gamma`` bisected. Returns ``(eps
    per knot, gamma, P, K, calls)``.
    """
    eps = np.full(plant.knots, float(eps0))
    gamma, P, K = best
    calls = 0
    for f in factors:
        for j in np.unique(phases):
            for step in (f, 1.0 / f):
                moved = False
                while True:
                    trial = eps.copy()
                    trial[phases == j] *= step
                    target = gamma * (1 - rtol)
                    calls += 1
                    try:
                        res = scaled_game(plant, unc, trial, target, data)
                    except InfeasibleError:
                        break
                    r = _bisect(plant, unc, trial, max(lo_n, 0.9 * target), target, rtol,
                                target, data)
                    if r is None:  # 0.9 target was feasible: bisect from the nominal bound
                        r = _bisect(plant, unc, trial, lo_n, target, rtol, target, data)
                    gamma, P, K, _, c = r if r is not None else (target, *res, 0.0, 0)
                    calls += c
                    eps, moved = trial, True
                    if progress:
                        progress(f"robust periodic hinf: phase {j}, Young's scalar x {step:.3g}"
                                 f": gamma = {gamma:.5g}")
                if moved:
                    break
    return eps, gamma, P, K, calls


def robust_periodic_hinf(plant: PeriodicPlant, unc: GaitUncertainty, *, rtol: float = 1e-3,
                         nominal: tuple[float, float] | None = None, eps_bounds=None,
                         golden_steps: int = 7, phases: np.ndarray | None = None,
                         young_scalars: str | None = None, progress=None):
    """Robust periodic H-infinity (module text): ``(gamma, K, P, info)``.

    ``eps`` (one Young's scalar over the period) on a grid of 7 points in ``log eps``
    between ``eps_bounds`` (default ``1e-6 .. 1e1`` times the nominal ``gamma^2``, the scale
    of ``|z|^2``) with ``gamma`` to 2 % (taken as unimodal: the points after an infeasible
    one that follows a feasible one are not evaluated), then ``golden_steps`` of
    golden-section search around the best point (``gamma`` to 0.5 %), then ``gamma`` to
    ``rtol`` at the best ``eps``. ``nominal``: the nominal periodic H-infinity ``(gamma,
    lower bracket)`` (computed when not given): the robust ``gamma`` is above it, since
    ``Delta = 0`` is one realization. ``young_scalars`` (default: ``"phase"`` when
    ``phases`` is given, else :data:`YOUNG_SCALARS`): ``"phase"`` searches, from the best
    single scalar, one scalar per phase by :func:`_phase_search` (``info["eps_per_phase"]``,
    ``info["gamma_one_scalar"]``), the phases being ``phases`` (per knot a phase index) or
    else the plant's (:func:`gait_phases`); ``"period"`` keeps the one scalar. Raises
    :class:`InfeasibleError` when no ``eps`` is feasible.
    """
    if young_scalars is None:
        young_scalars = "phase" if phases is not None else YOUNG_SCALARS
    if young_scalars not in ("phase", "period"):
        raise InputError(f"young_scalars must be 'phase' or 'period'; got {young_scalars!r}")
    if young_scalars == "phase" and phases is None:
        phases = plant.phases
    if young_scalars == "period":
        phases = None
    from hinfwalk.design.periodic import periodic_hinf

    t0 = time.perf_counter()
    if nominal is None:
        gn, _, _, ninfo = periodic_hinf(plant, rtol=rtol)
        nominal = (gn, ninfo["gamma_lower"])
    gn, lo_n = nominal
    if eps_bounds is None:
        eps_bounds = (1e-6 * gn**2, 1e1 * gn**2)
    if not (0 < eps_bounds[0] < eps_bounds[1]):
        raise InputError(f"eps_bounds must satisfy 0 < low < high; got {eps_bounds}")
    hi_max = 20.0 * gn  # a scalar whose gamma is beyond this is of no use
    cache: dict[float, tuple] = {}  # log eps -> (gamma, P, K, lo)
    data = scaled_data(plant, unc)
    calls = 0

    def value(le, tol):
        nonlocal calls
        if le in cache and cache[le][0] - cache[le][3] <= tol * cache[le][0]:
            return cache[le][0]
        finite = [v[0] for v in cache.values() if math.isfinite(v[0])]
        hi = 1.05 * min(finite) if finite else 1.5 * gn
        lo = lo_n
        if le in cache and math.isfinite(cache[le][0]):
            hi, lo = cache[le][0], cache[le][3]
        r = _bisect(plant, unc, math.exp(le), lo, hi, tol, hi_max, data)
        if r is None:
            cache[le] = (math.inf, None, None, lo)
        else:
            gam, P, K, lo2, c = r
            calls += c
            cache[le] = (gam, P, K, lo2)
        if progress:
            progress(f"robust periodic hinf: eps = {math.exp(le):.4g}, "
                     f"gamma = {cache[le][0]:.5g}")
        return cache[le][0]

    a, b = math.log(eps_bounds[0]), math.log(eps_bounds[1])
    grid = list(np.linspace(a, b, 7))
    vals = []
    for le in grid:  # gamma(eps) is unimodal: an infeasible point after a feasible one ends it
        ended = len(vals) > 1 and math.isinf(vals[-1]) and any(map(math.isfinite, vals))
        vals.append(math.inf if ended else value(le, 2e-2))
    i = int(np.argmin(vals))
    if not math.isfinite(vals[i]):
        raise InfeasibleError(
            "the robust periodic H-infinity problem is infeasible for every Young's scalar "
            f"in [{eps_bounds[0]:.3g}, {eps_bounds[1]:.3g}]: the per-knot uncertainty is too "
            "large for a periodic state feedback (try a smaller mass box)")
    lo_e, hi_e = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    r = (math.sqrt(5) - 1) / 2
    c, d = hi_e - r * (hi_e - lo_e), lo_e + r * (hi_e - lo_e)
    for _ in range(golden_steps):
        if value(c, 5e-3) < value(d, 5e-3):
            hi_e, d = d, c
            c = hi_e - r * (hi_e - lo_e)
        else:
            lo_e, c = c, d
            d = lo_e + r * (hi_e - lo_e)
    le = min(cache, key=lambda x: cache[x][0])
    value(le, rtol)
    gamma, P, K, lo = cache[le]
    info = {
        "eps": math.exp(le), "eps_points": len(cache), "game_calls": calls,
        "gamma_lower_at_eps": lo, "gamma_nominal": gn, "young_scalars": "period",
    }
    if phases is not None:
        phases = np.asarray(phases)
        t1 = time.perf_counter()
        eps_k, gamma, P, K, c = _phase_search(plant, unc, data, phases, math.exp(le),
                                              (gamma, P, K), lo_n, rtol, progress=progress)
        info.update({
            "young_scalars": "phase", "gamma_one_scalar": float(cache[le][0]),
            "eps_per_phase": [float(eps_k[phases == j][0]) for j in np.unique(phases)],
            "phase_search_calls": c, "phase_search_s": time.perf_counter() - t1})
    info["time_s"] = time.perf_counter() - t0
    return gamma, K, P, info


def _is_below(plant: PeriodicPlant, K: list, gamma: float) -> tuple[float, bool]:
    """Floquet radius of the loop and whether its exact lifted norm is below ``gamma``."""
    from hinfwalk.design.periodic import lifted_gain_below_fast

    radius = float(np.abs(np.linalg.eigvals(monodromy(closed_loop_maps(plant, K)))).max())
    return radius, bool(radius < 1 and lifted_gain_below_fast(plant, K, gamma) is not None)


def check_realizations(plant: PeriodicPlant, unc: GaitUncertainty, K: list, gamma: float, *,
                       count: int = 100, seed: int = 1, norms: int = 0,
                       rtol: float = 1e-3) -> dict:
    """The design's bound against the ground truth on ``count`` realizations of ``Delta``.

    Per realization (:func:`uncertainty_realizations`): the Floquet radius of the loop
    under ``K`` and whether its exact lifted norm is below ``gamma`` (the periodic
    bounded-real test at ``gamma``, :func:`hinfwalk.design.periodic.lifted_gain_below_fast`).
    For the first ``norms`` realizations the lifted norm itself is computed (to ``rtol``).
    An unstable realization counts as exceeding ``gamma``.
    """
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    radii, below, vals = [], [], []
    for j, ds in enumerate(uncertainty_realizations(unc, count, rng)):
        pl = realized_plant(plant, unc, ds)
        r, b = _is_below(pl, K, gamma)
        radii.append(r)
        below.append(b)
        if j < norms:
            vals.append(periodic_certificate(pl, K, rtol=rtol, gamma_hint=gamma)
                        ["lifted_hinf_norm"])
    return _summary(radii, below, vals, gamma, count, time.perf_counter() - t0,
                    {"kind": "norm-bounded: Delta_k Gaussian with ||Delta_k|| = 1 per knot",
                     "seed": seed})


def check_physical(g, K: list, gamma: float, *, count: int = 4, mass_rel: float = MASS_REL,
                   length_rel: float = LENGTH_REL, seed: int = 101, robot=None,
                   norms: bool = True, rtol: float = 1e-3, lin=None) -> dict:
    """As :func:`check_realizations` on fresh perturbed robots (not the fit's samples).

    Each is linearized in the nominal bases (``lin``, computed when not given).
    """
    from hinfwalk.design.periodic import periodic_plant
    from hinfwalk.gait.linear import linearize_gait, perturbed_robot
    from hinfwalk.gait.reference import gait_robot

    t0 = time.perf_counter()
    if robot is None:
        robot, _ = gait_robot(g.robot)
    if lin is None:
        lin = linearize_gait(g, robot)
    rng = np.random.default_rng(seed)
    radii, below, vals = [], [], []
    for _ in range(count):
        rob = perturbed_robot(robot, mass_rel, rng, length_rel)
        pl = periodic_plant(linearize_gait(g, rob, bases=lin))
        r, b = _is_below(pl, K, gamma)
        radii.append(r)
        below.append(b)
        if norms:
            vals.append(periodic_certificate(pl, K, rtol=rtol, gamma_hint=gamma)
                        ["lifted_hinf_norm"])
    return _summary(radii, below, vals, gamma, count, time.perf_counter() - t0,
                    {"kind": "perturbed robots (mass, rotational inertia and link lengths)",
                     "mass_rel": mass_rel, "length_rel": length_rel, "seed": seed})


def _summary(radii, below, vals, gamma, count, t, extra) -> dict:
    vals = [v for v in vals if math.isfinite(v)]
    return {
        **extra, "count": count, "gamma": float(gamma),
        "floquet_radius_max": float(max(radii)),
        "all_stable": bool(all(r < 1 for r in radii)),
        "all_below_gamma": bool(all(below)), "exceeding": int(sum(not b for b in below)),
        "lifted_hinf_norm_max": float(max(vals)) if vals else None,
        "lifted_hinf_norm_min": float(min(vals)) if vals else None,
        "norms_computed": len(vals), "time_s": t,
    }
