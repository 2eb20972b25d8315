"""Periodic gains along a gait: periodic DLQR and periodic H-infinity, with their certificates.

The plant is the gait's sampled linearization (:mod:`hinfwalk.gait.linear`) with one
sample of delay: per knot ``k`` the controller's state ``xi_k = [r_k; u_k]`` (the active
states in that knot's coordinates and the torque deviation held over the period),

    xi_{k+1} = F_k xi_k + G_k w_k + E_k rho_k,     w_k = u_{k+1} = K_k xi_k,
    z_k = [sqrt(q) r_k; sqrt(r_w) w_k],

with ``F_k = [[A_r, B], [0, 0]]``, ``G_k = [0; I]``, ``E_k = [A_rho; 0]`` and the static
states ``rho_k`` (the stance feet's position errors, i.e. unknown terrain and footholds)
as the disturbance. The dimensions change with the contact set, so the maps are
rectangular at a switch. The weights are those of the library's DLQR (``Q = 2000 I`` on
``r``, nothing on the held torque, ``R = 0.5 I`` on the next torque).

* **Periodic DLQR** (:func:`periodic_dlqr`): the backward Riccati recursion swept over the
  period until ``P_0`` repeats (each sweep costs ``O(N n^3)``; from zero the sweeps
  converge at the square of the closed loop's Floquet radius per period), started from
  the period's DARE (:func:`_periodic_start`) so that a few sweeps confirm it.
* **Periodic H-infinity** (:func:`periodic_hinf`): for a fixed ``gamma`` the Riccati
  recursion of the discrete H-infinity state-feedback game (inputs ``[w; rho]``, weight
  ``diag(R, -gamma^2 I)``, condition ``gamma^2 I - E^T P E > 0`` at every knot), made
  periodic (:func:`_game_fast`: the period's map as one DARE, checked by one exact sweep;
  :func:`_game`, sweeps to periodicity, is the slower route); ``gamma`` by bisection.
* **Certificate** (:func:`periodic_certificate`): the Floquet radius (spectral radius of
  the closed loop's monodromy over one period; also of the loop with the static states'
  own update ``rho_{k+1} = S_r r_k + S_rho rho_k``), and the lifted H-infinity norm
  ``rho -> z``: the exact l2 gain of the periodic loop, by bisection on the periodic
  bounded-real lemma (:func:`lifted_gain_below_fast`: the period's Riccati map as one
  DARE, its solution checked knot by knot; :func:`lifted_gain_below`, the plain
  recursion from ``X_N = 0``, is the slower independent route).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hinfwalk.errors import InfeasibleError, InputError

__all__ = [
    "PeriodicPlant",
    "periodic_plant",
    "periodic_dlqr",
    "periodic_hinf",
    "periodic_certificate",
    "closed_loop_maps",
    "monodromy",
    "lifted_gain_below",
    "lifted_gain_below_fast",
    "lifted_system",
    "Q_WEIGHT",
    "R_WEIGHT",
    "Q_STATIC",
    "GAMMA_MARGIN",
    "gait_phases",
]

Q_WEIGHT = 2000.0
R_WEIGHT = 0.5
#: weight of the static states (stance feet's position errors [m]) with static="feedback"
Q_STATIC = 1e4
#: the periodic H-infinity gains are taken at ``(1 + GAMMA_MARGIN)`` times the least gamma
#: (the game's saddle point is singular at the optimum: see ``docs/walking.md``, section
#: *The design's gamma margin*)
GAMMA_MARGIN = 0.05


@dataclass
class PeriodicPlant:
    """Per-knot maps of the sampled loop with delay (module text); lists of length ``N``."""

    F: list
    G: list
    E: list
    C: list  #: z_k = C_k xi_k + D_k w_k
    D: list
    S: list  #: rho_{k+1} = S_k [xi_k; rho_k] (the static states' own update)
    nu: int
    rate: float
    #: per knot the index of its phase (:func:`gait_phases`), where the gait is known
    phases: np.ndarray | None = None

    @property
    def knots(self) -> int:
        return len(self.F)

    def dim(self, k: int) -> int:
        """Dimension of ``xi_k``."""
        return self.F[k % self.knots].shape[1]


def periodic_plant(lin, *, q: float = Q_WEIGHT, r: float = R_WEIGHT,
                   static: str = "exogenous", q_static: float = Q_STATIC) -> PeriodicPlant:
    """The periodic plant of a :class:`~hinfwalk.gait.linear.GaitLinearization`.

    ``static="exogenous"``: the controller's state is ``xi = [r; u]`` and ``rho`` is the
    disturbance (the paper's split). ``static="feedback"``: ``xi = [r; u; rho]`` with the
    static states' own update ``rho_{k+1} = S_r r_k + S_rho rho_k`` in the plant (a
    landing foot's error comes from the swing foot's), ``rho`` measured and weighted by
    ``q_static`` in ``z``, and the disturbance the terrain: an offset of each landing
    foot's contact point, entering the new contacts' rows of ``rho`` at touchdown.
    """
    if static not in ("exogenous", "feedback"):
        raise InputError(f"static must be 'exogenous' or 'feedback'; got {static!r}")
    F, G, E, C, D, S = [], [], [], [], [], []
    N = lin.knots
    for k in range(N):
        Fk, Gk, Ek = lin.augmented(k)
        n0 = lin.A_r[k].shape[1]
        nu = Gk.shape[1]
        Ck = np.zeros((n0 + nu, n0 + nu))
        Ck[:n0, :n0] = np.sqrt(q) * np.eye(n0)
        Dk = np.zeros((n0 + nu, nu))
        Dk[n0:] = np.sqrt(r) * np.eye(nu)
        Sk = np.hstack([lin.S_r[k], np.zeros((lin.S_r[k].shape[0], nu)), lin.S_rho[k]])
        if static == "feedback":
            m0, m1 = Ek.shape[1], Sk.shape[0]
            Fk = np.vstack([np.hstack([Fk, Ek]), Sk])
            Gk = np.vstack([Gk, np.zeros((m1, nu))])
            c0, c1 = lin.contact[k], lin.contact[(k + 1) % N]
            new = np.repeat((c1 & ~c0)[c1], 3)  # rows of rho_{k+1} of the landing feet
            Ek = np.vstack([np.zeros((Fk.shape[0] - m1, int(new.sum()))),
                            np.eye(m1)[:, new]])
            Ck = np.block([[Ck, np.zeros((n0 + nu, m0))],
                           [np.zeros((m0, n0 + nu)), np.sqrt(q_static) * np.eye(m0)]])
            Dk = np.vstack([Dk, np.zeros((m0, nu))])
            Sk = None
        F.append(Fk)
        G.append(Gk)
        E.append(Ek)
        C.append(Ck)
        D.append(Dk)
        S.append(Sk)
    phases = None if lin.contact is None else gait_phases(lin.contact)
    return PeriodicPlant(F, G, E, C, D, S, nu, lin.rate, phases)


def gait_phases(contact: np.ndarray) -> np.ndarray:
    """Per knot the index of its phase: the runs of knots with one contact set, the last
    run joined to the first when the period starts inside it."""
    contact = np.asarray(contact, dtype=bool)
    change = np.r_[False, np.any(contact[1:] != contact[:-1], axis=1)]
    ph = np.cumsum(change)
    if ph[-1] > 0 and np.array_equal(contact[0], contact[-1]):
        ph[ph == ph[-1]] = 0
    return ph



def _sweeps(plant, P_end, step, tol, max_sweeps, what):
    """Backward sweeps of a Riccati ``step(k, P_{k+1}) -> (P_k, K_k)`` until ``P_0`` repeats."""
    N = plant.knots
    P_next = P_end
    K = [None] * N
    P = [None] * N
    for sweep in range(1, max_sweeps + 1):
        for k in range(N - 1, -1, -1):
            P[k], K[k] = step(k, P_next)
            P_next = P[k]
        change = np.abs(P[0] - P_end).max() / max(1e-300, np.abs(P[0]).max())
        if not np.all(np.isfinite(P[0])):
            raise InfeasibleError(f"the {what} recursion diverged (sweep {sweep})")
        if change < tol:
            return P, K, sweep
        P_end = P[0]
    raise InfeasibleError(
        f"the {what} recursion did not become periodic in {max_sweeps} sweeps (last relative "
        f"change of P_0 {change:.2g}): the loop is not stabilizable along this gait"
    )


def _periodic_start(plant: PeriodicPlant, U: list, S: list):
    """Stabilizing fixed point of the period's Riccati map with ``G_k = U_k S_k U_k^T``.

    The knots' maps ``P_k = C^T C + F^T P (I - G_k P)^-1 F`` (no cross term) compose over
    the period (:func:`_compose_knot`) and the periodic solution at knot 0 is the
    stabilizing solution of one DARE (scipy, with the indefinite weight of the factors of
    the composed ``G = -B R^-1 B^T``). Raises :class:`InfeasibleError` when the DARE has
    no solution; the caller checks the candidate by exact sweeps.
    """
    import scipy.linalg as sla

    A, Gp, H = _period_map(plant.F, U, S, [C.T @ C for C in plant.C])
    lam, V = np.linalg.eigh(0.5 * (Gp + Gp.T))
    keep = np.abs(lam) > 1e-13 * max(1.0, np.abs(lam).max())
    Bf = V[:, keep] * np.sqrt(np.abs(lam[keep]))
    Rf = np.diag(-np.sign(lam[keep]))  # G = -B R^-1 B^T
    try:
        with np.errstate(all="ignore"):
            X0 = sla.solve_discrete_are(A, Bf, H, Rf)
    except (np.linalg.LinAlgError, ValueError):
        raise InfeasibleError("no stabilizing periodic solution") from None
    if not np.all(np.isfinite(X0)):
        raise InfeasibleError("no stabilizing periodic solution")
    return 0.5 * (X0 + X0.T)


def _no_cross_term(plant: PeriodicPlant) -> bool:
    return all(not np.abs(C.T @ D).max() > 0 for C, D in zip(plant.C, plant.D, strict=True))


def periodic_dlqr(plant: PeriodicPlant, *, tol: float = 1e-10, max_sweeps: int = 400,
                  start: str = "dare"):
    """Periodic DLQR: gains ``K_k`` (``w_k = K_k xi_k``), cost matrices ``P_k``, sweeps.

    The backward recursion is swept over the period until ``P_0`` repeats to ``tol``.
    ``start="dare"`` starts it from the period's DARE (:func:`_periodic_start`; without
    the cross term ``C^T D``, else from zero), so that one or two sweeps confirm the
    periodic solution; ``start="zero"`` sweeps from ``P_N = 0`` (the independent route).
    """
    if start not in ("dare", "zero"):
        raise InputError(f"start must be 'dare' or 'zero'; got {start!r}")
    QR = [(C.T @ C, D.T @ D, C.T @ D) for C, D in zip(plant.C, plant.D, strict=True)]

    def step(k, Pn):
        F, G = plant.F[k], plant.G[k]
        Q, R, Sx = QR[k]
        PG = Pn @ G
        H = R + G.T @ PG
        L = PG.T @ F + Sx.T
        K = -np.linalg.solve(H, L)
        P = Q + F.T @ Pn @ F + L.T @ K
        return 0.5 * (P + P.T), K

    n0 = plant.dim(0)
    P_end = np.zeros((n0, n0))
    if start == "dare" and _no_cross_term(plant):
        try:
            P_end = _periodic_start(plant, plant.G, [-np.linalg.inv(R) for _, R, _ in QR])
        except InfeasibleError:
            pass  # the sweeps from zero decide
    return _sweeps(plant, P_end, step, tol, max_sweeps, "periodic DLQR")


def _game(plant: PeriodicPlant, gamma: float, P_end, tol, max_sweeps):
    """Periodic H-infinity game Riccati at ``gamma``: ``(P, K, sweeps)`` or InfeasibleError."""
    g2 = gamma * gamma
    nu = plant.nu

    def step(k, Pn):
        F, G, E, C, D = plant.F[k], plant.G[k], plant.E[k], plant.C[k], plant.D[k]
        W = E.T @ Pn @ E
        mr = W.shape[0]
        if mr and np.linalg.eigvalsh(g2 * np.eye(mr) - W).min() <= 0:
            raise InfeasibleError(f"gamma = {gamma:.6g}: gamma^2 I - E^T P E is not positive")
        Bt = np.hstack([G, E])
        Rt = np.zeros((nu + mr, nu + mr))
        Rt[:nu, :nu] = D.T @ D
        Rt[nu:, nu:] = -g2 * np.eye(mr)
        St = np.hstack([C.T @ D, np.zeros((C.shape[1], mr))])
        H = Rt + Bt.T @ Pn @ Bt
        L = Bt.T @ Pn @ F + St.T
        KK = -np.linalg.solve(H, L)
        P = C.T @ C + F.T @ Pn @ F + L.T @ KK
        P = 0.5 * (P + P.T)
        if not np.all(np.isfinite(P)) or np.abs(P).max() > 1e14:
            raise InfeasibleError(f"gamma = {gamma:.6g}: the game Riccati diverged")
        return P, KK[:nu]

    return _sweeps(plant, P_end, step, tol, max_sweeps, "H-infinity game")


def _game_fast(plant: PeriodicPlant, gamma: float, P_end=None, tol=None, max_sweeps=None):
    """:func:`_game` through the Riccati map of the whole period (one DARE), then checked.

    With no cross term (``C_k^T D_k = 0``) each knot's game recursion is
    ``P_k = C^T C + F^T P (I - G_k P)^-1 F`` with ``G_k = E E^T / gamma^2 - G R^-1 G^T``;
    the maps compose over the period (:func:`_periodic_start`) and the periodic solution
    at knot 0 is the stabilizing solution of one DARE (scipy, with the indefinite weight of the
    factors of ``G``). One sweep of the exact recursion from it must return to it with
    every knot's conditions met, and the loop under the saddle point must be stable.
    """
    if not _no_cross_term(plant):
        return _game(plant, gamma, np.zeros((plant.dim(0),) * 2), 1e-9, 400)
    g2 = gamma * gamma
    U = [np.hstack([E, G]) for E, G in zip(plant.E, plant.G, strict=True)]
    S = []
    for E, D in zip(plant.E, plant.D, strict=True):
        m = E.shape[1]
        Sk = np.zeros((m + plant.nu,) * 2)
        Sk[:m, :m] = np.eye(m) / g2
        Sk[m:, m:] = -np.linalg.inv(D.T @ D)
        S.append(Sk)
    try:
        X0 = _periodic_start(plant, U, S)
    except InfeasibleError:
        raise InfeasibleError(f"gamma = {gamma:.6g}: no stabilizing periodic solution") from None
    if np.linalg.eigvalsh(X0).min() < -1e-9 * max(1.0, np.abs(X0).max()):
        raise InfeasibleError(f"gamma = {gamma:.6g}: the periodic solution is not >= 0")
    P, K, _ = _game(plant, gamma, X0, np.inf, 1)  # one checked sweep
    if np.abs(P[0] - X0).max() > 1e-6 * max(1e-300, np.abs(X0).max()):
        raise InfeasibleError(f"gamma = {gamma:.6g}: the sweep does not return to the solution")
    if np.abs(np.linalg.eigvals(monodromy(closed_loop_maps(plant, K)))).max() >= 1.0:
        raise InfeasibleError(f"gamma = {gamma:.6g}: the game's gains do not stabilize")
    return P, K, 1


def periodic_hinf(plant: PeriodicPlant, *, rtol: float = 1e-3, gamma_max: float | None = None,
                  progress=None, margin: float = 0.0):
    """Periodic H-infinity state feedback: the least ``gamma`` (to ``rtol``) and its gains.

    Parameters
    ----------
    plant : PeriodicPlant
    rtol : float
        Relative tolerance of the bisection on ``gamma``.
    gamma_max : float, optional
        Upper bracket (default: 1.5 times the periodic DLQR gains' lifted norm).
    progress : callable, optional
        Called with a line per bisection step.
    margin : float
        With ``margin > 0`` the gains are the game's at ``(1 + margin)`` times the least
        ``gamma`` found, and that ``gamma`` is returned (``info['gamma_optimal']`` keeps
        the least one). Near the optimum ``gamma^2 I - E^T P E`` becomes singular at the
        knots where the disturbance enters and the saddle-point gains grow without bound
        there (a factor 16 on the 500 Hz trot with the feet fed back, at the knot before
        a touchdown); a few per cent above it they are as large as the DLQR's.

    Returns
    -------
    tuple
        ``(gamma, K, P, info)``.
    """
    if gamma_max is None:
        _, Kl, _ = periodic_dlqr(plant)
        gamma_max = 1.5 * periodic_certificate(plant, Kl, rtol=0.1)["lifted_hinf_norm"]
    hi, lo = float(gamma_max), 0.0
    try:
        best = (hi, *_game_fast(plant, hi))
    except InfeasibleError:
        raise InfeasibleError(f"the periodic H-infinity game is infeasible at gamma = {hi:.4g}")\
            from None
    tries = 1
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi) if lo > 0 else 0.5 * hi
        tries += 1
        try:
            res = _game_fast(plant, mid)
            hi, best = mid, (mid, *res)
        except InfeasibleError:
            lo = mid
        if progress:
            progress(f"periodic hinf: gamma in [{lo:.5g}, {hi:.5g}]")
    gamma, P, K, sweeps = best
    info = {"bisection_steps": tries, "sweeps": sweeps, "gamma_lower": lo,
            "gamma_optimal": gamma, "gamma_margin": float(margin)}
    if margin > 0:
        gamma = gamma * (1.0 + float(margin))
        P, K, sweeps = _game_fast(plant, gamma)
    return gamma, K, P, info


# ---------------------------------------------------------------------------------------
# the certificate


def closed_loop_maps(plant: PeriodicPlant, K: list) -> list:
    """``Phi_k = F_k + G_k K_k``."""
    return [F + G @ Kk for F, G, Kk in zip(plant.F, plant.G, K, strict=True)]


def monodromy(maps: list) -> np.ndarray:
    """``Phi_{N-1} ... Phi_0``."""
    M = np.eye(maps[0].shape[1])
    for P in maps:
        M = P @ M
    return M


def lifted_gain_below(plant: PeriodicPlant, K: list, gamma: float, *,
                      max_sweeps: int = 2000, tol: float = 1e-10, start=None):
    """Whether the l2 gain ``rho -> z`` of the periodic loop is below ``gamma``.

    The worst-case cost over ``j`` periods from ``X_N = 0`` (bounded-real recursion) is
    finite and increasing in ``j``; it converges iff ``gamma`` exceeds the gain of the
    (stable) loop, and fails (``gamma^2 I - E^T X E`` not positive) otherwise. ``start``
    (a fixed point at a larger ``gamma``, below this one's) warm-starts the recursion.
    Returns the fixed point ``X_0``, or ``None`` when ``gamma`` is not above the gain.
    """
    Phi = closed_loop_maps(plant, K)
    Cc = [C + D @ Kk for C, D, Kk in zip(plant.C, plant.D, K, strict=True)]
    g2 = gamma * gamma
    X = np.zeros((plant.dim(0),) * 2) if start is None else start
    for _ in range(max_sweeps):
        X0 = X
        for k in range(plant.knots - 1, -1, -1):
            E = plant.E[k]
            W = g2 * np.eye(E.shape[1]) - E.T @ X @ E
            if E.shape[1]:
                try:
                    cW = np.linalg.cholesky(W)
                except np.linalg.LinAlgError:
                    return None
                L = np.linalg.solve(cW, E.T @ X @ Phi[k])
                X = Phi[k].T @ X @ Phi[k] + Cc[k].T @ Cc[k] + L.T @ L
            else:
                X = Phi[k].T @ X @ Phi[k] + Cc[k].T @ Cc[k]
            X = 0.5 * (X + X.T)
            if not np.all(np.isfinite(X)) or np.abs(X).max() > 1e16:
                return None
        if np.abs(X - X0).max() <= tol * max(1e-300, np.abs(X).max()):
            return X
    return None


def _compose(a, b):
    """The Riccati maps' composition ``a(b(X))`` for ``m(X) = H + A^T X (I - G X)^-1 A``."""
    A1, G1, H1 = a
    A2, G2, H2 = b
    W = np.linalg.solve(np.eye(H2.shape[0]) - G1 @ H2, np.hstack([A1, G1]))
    WA, WG = W[:, : A1.shape[1]], W[:, A1.shape[1]:]
    H = H1 + A1.T @ H2 @ WA
    return A2 @ WA, G2 + A2 @ WG @ A2.T, 0.5 * (H + H.T)


def _compose_knot(AU1, n, S, H1, trip, Sinv=None):
    """:func:`_compose` of one knot's map ``(A1, U S U^T, H1)`` with ``trip``, by Woodbury.

    ``AU1 = [A1, U]`` (``A1`` has ``n`` columns). The knot's ``G = U S U^T`` has the rank
    of ``U`` (the disturbance's and the inputs' columns, fewer than the states): ``(I - U
    S U^T H_2)^-1 = I + U N^-1 S U^T H_2`` with ``N = I - S U^T H_2 U`` turns the ``n x
    n`` solve into one of ``U``'s width, a knot without columns composes by products
    alone, and ``[A1, U]^T H_2 [A1, U]`` gives the products with ``H_2`` in one. The same
    map as :func:`_compose` to rounding. With ``Sinv`` (``S^-1 > 0``, the bounded-real
    maps) it requires ``S^-1 - U^T H_2 U > 0`` and raises ``np.linalg.LinAlgError``
    otherwise: ``H_2`` is the recursion's value from a zero terminal cost, so the
    condition failing means a finite horizon already has a gain of at least ``gamma``.
    """
    if trip is None:
        U = AU1[:, n:]
        return AU1[:, :n], U @ S @ U.T, H1
    A2, G2, H2 = trip
    if AU1.shape[1] == n:  # no columns in U
        H = H1 + AU1.T @ H2 @ AU1
        return A2 @ AU1, G2, 0.5 * (H + H.T)
    M = AU1.T @ (H2 @ AU1)  # [[A1^T H2 A1, Y^T], [Y, U^T H2 U]]
    P = A2 @ AU1  # [A2 A1, A2 U]
    H, Y, T = H1 + M[:n, :n], M[n:, :n], M[n:, n:]
    A, AU = P[:, :n], P[:, n:]
    if Sinv is not None:  # N^-1 S = (S^-1 - U^T H_2 U)^-1 = (c c^T)^-1
        from scipy.linalg.lapack import dpotrf, dtrtrs

        c, info = dpotrf(Sinv - T, lower=1)
        if info:
            raise np.linalg.LinAlgError("S^-1 - U^T H_2 U is not positive definite")
        V = dtrtrs(c, np.hstack([Y, AU.T]), lower=1)[0]
        V1, V2 = V[:, :n], V[:, n:]
        A, G, H = A + V2.T @ V1, G2 + V2.T @ V2, H + V1.T @ V1
    else:
        Z = np.linalg.solve(np.eye(T.shape[0]) - S @ T, S)  # N^-1 S, symmetric
        Z = 0.5 * (Z + Z.T)
        ZY = Z @ Y
        A, G, H = A + AU @ ZY, G2 + AU @ Z @ AU.T, H + Y.T @ ZY
    # symmetric to rounding; kept symmetric at each knot (as the exact recursion's P_k)
    return A, 0.5 * (G + G.T), 0.5 * (H + H.T)


def _period_map(A, U, S, H, Sinv=None, AU=None):
    """The period's Riccati map: the knots' maps ``(A_k, U_k S_k U_k^T, H_k)`` composed.

    ``AU`` (optional): the knots' ``[A_k, U_k]``, when they are reused across calls.
    """
    trip = None
    for k in range(len(A) - 1, -1, -1):
        AU1 = np.hstack([A[k], U[k]]) if AU is None else AU[k]
        trip = _compose_knot(AU1, A[k].shape[1], S[k], H[k], trip,
                             None if Sinv is None else Sinv[k])
    Ap, G, Hp = trip
    return Ap, 0.5 * (G + G.T), 0.5 * (Hp + Hp.T)


def _loop(plant: PeriodicPlant, K: list):
    """The closed loop: ``Phi_k``, ``C_k^T C_k`` (``C_k = C + D K_k``) and ``[Phi_k, E_k]``."""
    Phi = closed_loop_maps(plant, K)
    Cc = [C + D @ Kk for C, D, Kk in zip(plant.C, plant.D, K, strict=True)]
    PE = [np.hstack([P, E]) for P, E in zip(Phi, plant.E, strict=True)]
    return Phi, [Ck.T @ Ck for Ck in Cc], PE


def _brl_period_map(PE: list, E: list, CtC: list, g2: float):
    """The bounded-real maps of the closed loop's knots composed over the period.

    Knot ``k``'s map is ``X -> C_k^T C_k + Phi_k^T Xh Phi_k`` with ``Xh = X + X E_k
    (g2 I - E_k^T X E_k)^-1 E_k^T X`` (``X (I - G_k X)^-1`` for ``G_k = E_k E_k^T / g2``,
    by Woodbury). Composed with the maps behind it, ``(A_2, G_2, H_2)``, it gives
    ``H = C^T C + Phi^T Hh_2 Phi``, ``A = A_2 (Phi + E T^-1 E^T H_2 Phi)`` and ``G = G_2 +
    (A_2 E) T^-1 (A_2 E)^T`` with ``T = g2 I - E^T H_2 E``: the map of :func:`_compose_knot`
    in products of the disturbance's width (``E_k`` has 9 to 12 columns against 24 to 48
    states) wherever they can be, with ``T`` factored by Cholesky. ``T`` not positive
    definite raises ``np.linalg.LinAlgError``: ``H_2`` is the recursion's value from a zero
    terminal cost, so a finite horizon already has a gain of at least ``gamma``.
    ``PE[k] = [Phi_k, E_k]``.
    """
    from scipy.linalg.lapack import dpotrf, dtrtrs

    trip = None
    for k in range(len(PE) - 1, -1, -1):
        Ek = E[k]
        m = Ek.shape[1]
        Pk = PE[k][:, : PE[k].shape[1] - m]
        if trip is None:
            trip = (Pk, Ek @ Ek.T / g2, CtC[k])
            continue
        A2, G2, H2 = trip
        if m == 0:
            H = CtC[k] + Pk.T @ H2 @ Pk
            trip = (A2 @ Pk, G2, 0.5 * (H + H.T))
            continue
        HE = H2 @ Ek
        T = -(Ek.T @ HE)
        T.flat[:: m + 1] += g2
        c, info = dpotrf(T, lower=1, overwrite_a=1)
        if info:
            raise np.linalg.LinAlgError("g2 I - E^T H_2 E is not positive definite")
        AE = A2 @ Ek
        n2 = HE.shape[0]
        W = dtrtrs(c, np.vstack([HE, AE]).T, lower=1, overwrite_b=1)[0]  # c^-1 [HE; AE]^T
        WH, WA = W[:, :n2], W[:, n2:]
        HP = (H2 + WH.T @ WH) @ Pk
        H = CtC[k] + Pk.T @ HP
        A = A2 @ Pk + WA.T @ (WH @ Pk)
        G = G2 + WA.T @ WA
        trip = (A, 0.5 * (G + G.T), 0.5 * (H + H.T))
    return trip


def lifted_gain_below_fast(plant: PeriodicPlant, K: list, gamma: float, *, loop=None,
                           check: bool = True):
    """:func:`lifted_gain_below` through the Riccati map of the whole period.

    The bounded-real recursion of each knot is ``X_k = H_k + Phi_k^T X_{k+1} (I - G_k
    X_{k+1})^-1 Phi_k`` with ``G_k = E_k E_k^T / gamma^2``; the maps compose into one of
    the same form over the period (:func:`_brl_period_map`: the knot's ``G`` has the rank
    of ``E_k``), whose stabilizing fixed point is a DARE (scipy, with ``R = -I``). The
    candidate is then checked knot by knot: one sweep from it must return to it with
    ``gamma^2 I - E^T X E > 0`` everywhere; and the loop under the worst disturbance
    ``rho_k = L_k xi_k`` must be stable (a stabilizing solution: the periodic
    bounded-real lemma). That loop's monodromy is the period map's closed loop ``(I - G
    X_0)^-1 A`` (the chain rule through the knots' maps, whose closed loops
    ``(I - G_k X_{k+1})^-1 Phi_k`` are the worst-disturbance loop's per-knot maps), whose
    spectral radius is taken. ``loop`` (from :func:`_loop`) spares recomputing the
    closed loop across calls with the same gains. ``check=False`` returns the DARE's
    solution unchecked (a provisional verdict: :func:`periodic_certificate` checks the one
    it returns). Returns ``X_0`` or ``None``.
    """
    import scipy.linalg as sla
    from scipy.linalg.lapack import dpotrf, dtrtrs

    Phi, CtC, PE = _loop(plant, K) if loop is None else loop
    g2 = gamma * gamma
    try:
        A, G, H = _brl_period_map(PE, plant.E, CtC, g2)
    except np.linalg.LinAlgError:  # one period from zero already has a gain >= gamma
        return None
    lam, V = np.linalg.eigh(G)
    keep = lam > 1e-14 * max(1.0, lam.max(initial=0.0))
    Bg = V[:, keep] * np.sqrt(lam[keep])
    try:
        with np.errstate(all="ignore"):
            X0 = sla.solve_discrete_are(A, Bg, H, -np.eye(Bg.shape[1])) if keep.any() else \
                sla.solve_discrete_lyapunov(A.T, H)
    except (np.linalg.LinAlgError, ValueError):
        return None
    if not np.all(np.isfinite(X0)):
        return None
    X0 = 0.5 * (X0 + X0.T)
    if not check:
        return X0
    X = X0
    for k in range(plant.knots - 1, -1, -1):
        Pk, Ek = Phi[k], plant.E[k]
        m = Ek.shape[1]
        if m:
            XE = X @ Ek
            T = -(Ek.T @ XE)
            T.flat[:: m + 1] += g2
            cW, info = dpotrf(T, lower=1, overwrite_a=1)
            if info:
                return None
            W = dtrtrs(cW, XE.T, lower=1)[0]
            X = CtC[k] + Pk.T @ ((X + W.T @ W) @ Pk)
        else:
            X = CtC[k] + Pk.T @ X @ Pk
        X = 0.5 * (X + X.T)
    if np.abs(X - X0).max() > 1e-6 * max(1e-300, np.abs(X0).max()):
        return None
    try:
        worst = np.linalg.solve(np.eye(A.shape[0]) - G @ X0, A)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(worst)) or np.abs(np.linalg.eigvals(worst)).max() >= 1.0:
        return None
    return X0


def _bracket_norm(below, gamma_hint: float | None, rtol: float) -> tuple[float, float]:
    """``(hi, lo)`` with ``below(hi)`` not None and ``below(lo)`` None, ``hi - lo <= rtol
    hi``: bracketed from ``gamma_hint`` by factors of 1.1 (else from 1 by factors of 4),
    then bisected."""
    f = 1.1 if gamma_hint else 4.0
    hi = float(gamma_hint) * (1 + rtol) if gamma_hint else 1.0
    if below(hi) is None:
        lo = hi
        while below(hi := hi * f) is None and hi < 1e12:
            lo = hi
    else:
        lo = hi / f
        while lo > 1e-12 and below(lo) is not None:
            hi, lo = lo, lo / f
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if below(mid) is not None:
            hi = mid
        else:
            lo = mid
    return hi, lo


def periodic_certificate(plant: PeriodicPlant, K: list, *, rtol: float = 1e-3,
                         gamma_hint: float | None = None) -> dict:
    """Floquet radius (active loop and with the static states) and the lifted H-inf norm.

    The norm is bracketed from ``gamma_hint`` (e.g. the design's gamma; else from 1) by
    factors of 1.1 up or down, then bisected to ``rtol``.
    """
    t0 = time.perf_counter()
    Phi = closed_loop_maps(plant, K)
    mu = np.linalg.eigvals(monodromy(Phi))
    radius = float(np.abs(mu).max())
    if any(S is None for S in plant.S):  # the static states are in xi already
        radius_full = radius
    else:
        full = []
        for k in range(plant.knots):
            top = np.hstack([Phi[k], plant.E[k]])
            full.append(np.vstack([top, plant.S[k]]) if plant.S[k].shape[0] else top)
        radius_full = float(np.abs(np.linalg.eigvals(monodromy(full))).max())
    norm, lo = np.nan, np.nan
    if radius < 1:
        loop = _loop(plant, K)
        # The search takes the oracle's verdicts without its knot-by-knot check, and checks
        # the bound it returns: where that holds, every larger gamma it found feasible is
        # above the gain too, and its infeasible verdicts are the checked oracle's, so the
        # search is the checked one's. Where it fails, the search is redone checked.
        for check in (False, True):
            hi, lo = _bracket_norm(
                lambda g, c=check: lifted_gain_below_fast(plant, K, g, loop=loop, check=c),
                gamma_hint, rtol)
            if check or lifted_gain_below_fast(plant, K, hi, loop=loop) is not None:
                break
        norm = hi
    return {
        "floquet_radius": radius,
        "floquet_radius_with_static_states": radius_full,
        "floquet_multipliers_abs_top": sorted(np.abs(mu).tolist(), reverse=True)[:6],
        "lifted_hinf_norm": float(norm),
        "lifted_hinf_norm_lower": float(lo) if radius < 1 else float("nan"),
        "lifted_hinf_norm_rtol": rtol,
        "stable": bool(radius < 1),
        "certificate_time_s": time.perf_counter() - t0,
    }


def lifted_system(plant: PeriodicPlant, K: list):
    """The loop lifted over one period: ``xi_N = A xi_0 + B rho``, ``Z = C xi_0 + D rho``.

    ``rho`` stacks ``rho_0 .. rho_{N-1}``, ``Z`` stacks ``z_0 .. z_{N-1}`` (dense; for checks
    on coarse gaits).
    """
    Phi = closed_loop_maps(plant, K)
    Cc = [C + D @ Kk for C, D, Kk in zip(plant.C, plant.D, K, strict=True)]
    N = plant.knots
    m = [E.shape[1] for E in plant.E]
    p = [C.shape[0] for C in Cc]
    mo, po = np.concatenate([[0], np.cumsum(m)]), np.concatenate([[0], np.cumsum(p)])
    n0 = plant.dim(0)
    Cl = np.zeros((po[-1], n0))
    Dl = np.zeros((po[-1], mo[-1]))
    X = np.eye(n0)  # xi_k from xi_0
    Y = np.zeros((n0, mo[-1]))  # xi_k from rho
    for k in range(N):
        Cl[po[k]:po[k + 1]] = Cc[k] @ X
        Dl[po[k]:po[k + 1]] = Cc[k] @ Y
        Y = Phi[k] @ Y
        Y[:, mo[k]:mo[k + 1]] += plant.E[k]
        X = Phi[k] @ X
    return X, Y, Cl, Dl


def check_method(method: str) -> None:
    """Raise :class:`InputError` for a method the periodic design does not offer."""
    if method not in ("clqr", "hinf"):
        raise InputError(
            f"--gait supports --method robust, hinf or clqr (got {method!r})"
        )
