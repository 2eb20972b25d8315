"""The LMIs (O2)-(O5) of the observer-based baseline and the SDP of one grid point
(:mod:`hinfwalk.design.observer` runs the design; ``docs/observer.md`` derives them).

Each grid point's SDP is stated once as a :class:`~hinfwalk.design.problem.Problem`
(:func:`observer_problem`, with the LMI :func:`observer_lmi_spec`);
:func:`observer_lmi` / :func:`observer_lmi_measured` evaluate the same description with
numbers and :func:`observer_lmi_exact` is (O2) before Young's relation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hinfwalk.design.problem import Lmi, Problem
from hinfwalk.design.spec import OBSERVER_MARGIN
from hinfwalk.errors import InputError

__all__ = [
    "ObserverPlant",
    "observer_lmi",
    "observer_lmi_exact",
    "observer_lmi_measured",
    "observer_lmi_spec",
    "observer_problem",
    "pinv_compensation",
    "static_basis",
    "young_bound",
]

#: Margin of the strict inequalities, in scaled coordinates (one value with the options'
#: default, :data:`hinfwalk.design.spec.OBSERVER_MARGIN`).
DEFAULT_MARGIN = OBSERVER_MARGIN
#: Relative rank tolerance for ``rank A_rho``.
RANK_RTOL = 1e-9


def static_basis(A_rho: np.ndarray, rtol: float = RANK_RTOL) -> np.ndarray:
    """Orthonormal basis ``V_q`` (s x q) of the row space of ``A_rho``.

    ``w = V_q^T rho`` are the static states that act on ``r`` (``A_rho rho = A_w w``,
    ``A_w = A_rho V_q``, full column rank); the rest of ``rho`` (the null space of
    ``A_rho``) has no effect on ``r`` and cannot be observed from ``y = r``.
    """
    A_rho = np.asarray(A_rho, dtype=float)
    s = A_rho.shape[1]
    if A_rho.size == 0:
        return np.zeros((s, 0))
    _, sv, Vt = np.linalg.svd(A_rho)
    if sv.size == 0 or sv[0] == 0:
        return np.zeros((s, 0))
    q = int(np.sum(sv > rtol * sv[0]))
    return Vt[:q].T.copy()


def young_bound(X: np.ndarray, Y: np.ndarray, eps: float) -> np.ndarray:
    """``eps X^T X + Y^T Y / eps - (X^T Y + Y^T X)``, which Young's relation says is PSD.

    It equals ``(sqrt(eps) X - Y / sqrt(eps))^T (sqrt(eps) X - Y / sqrt(eps))``.
    """
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    return eps * X.T @ X + Y.T @ Y / eps - (X.T @ Y + Y.T @ X)


# --------------------------------------------------------------------------- model pieces
@dataclass(frozen=True)
class ObserverPlant:
    """The plant of the observer-based design, augmented with the static states that act
    on ``r`` (``w = V^T rho``), in some coordinates (``docs/observer.md``)."""

    A_r: np.ndarray
    B: np.ndarray
    A_rho: np.ndarray
    C: np.ndarray
    V: np.ndarray  # s x q, orthonormal basis of the row space of A_rho
    A_w: np.ndarray  # n x q
    A_a: np.ndarray  # (n+q) x (n+q)
    C_a: np.ndarray  # n x (n+q) = [I, 0] = S_r
    S_w: np.ndarray  # q x (n+q) = [0, I]
    E: np.ndarray  # (n+q) x s = [A_rho; 0]

    @property
    def n(self) -> int:
        return self.A_r.shape[0]

    @property
    def q(self) -> int:
        return self.V.shape[1]

    @classmethod
    def build(cls, A_r, B, A_rho, C, V=None) -> ObserverPlant:
        n = A_r.shape[0]
        s = A_rho.shape[1]
        V = static_basis(A_rho) if V is None else V
        q = V.shape[1]
        A_w = A_rho @ V
        A_a = np.block([[A_r, A_w], [np.zeros((q, n)), np.zeros((q, q))]])
        C_a = np.hstack([np.eye(n), np.zeros((n, q))])
        S_w = np.hstack([np.zeros((q, n)), np.eye(q)])
        E = np.vstack([A_rho, np.zeros((q, s))])
        return cls(A_r, B, A_rho, C, V, A_w, A_a, C_a, S_w, E)


def observer_lmi_spec(aug: ObserverPlant, eps: float | None, *, decay: float = 0.0,
                      K_w: np.ndarray | None = None, margin: float = 0.0,
                      feedback: str = "estimate") -> Lmi:
    """LMI (O3) (``feedback="estimate"``) or (O5) (``"measured"``) as a block description.

    The variables are ``P`` (n x n, symmetric), ``U`` (m x n), ``X`` ((n+q) x (n+q),
    symmetric), ``Y`` ((n+q) x n), ``gamma`` and, when ``K_w`` is ``None``, the
    compensation ``K_w`` (m x q); a given ``K_w`` is a constant of the LMI. ``eps`` is
    Young's scalar of (O3) (ignored by (O5)); ``decay`` the decay rate ``lambda`` of
    (O4). The constraint is ``F <= -margin I``. This is the one statement of (O3)/(O5):
    :func:`observer_problem` solves it, :func:`observer_lmi` / :func:`observer_lmi_measured`
    evaluate it, the certificate reads its margin.
    """
    n, q = aug.n, aug.q
    na = n + q
    s = aug.A_rho.shape[1]
    p = aug.C.shape[0]
    In, Ina = np.eye(n), np.eye(na)
    Ar_l = aug.A_r + decay * In  # He(A_r P + lambda P) = He((A_r + lambda I) P)      (O4)
    Aa_l = aug.A_a + decay * Ina  # He(X A_a + lambda X)                                (O4)
    measured = feedback == "measured"
    if measured:
        lm = Lmi("LMI (O5)", [n, na, s, p], "<<", margin, "brl")
    else:
        if eps is None or not eps > 0:
            raise InputError(f"Young's scalar eps must be positive, got {eps!r}")
        lm = Lmi("LMI (O3)", [n, na, s, p, na, na], "<<", margin, "brl")
    # Pi1 = He(A_r P + B U) + 2 lambda P                                    (O3)/(O5) (1,1)
    lm.mat(0, 0, "P", Ar_l, In, he=True)
    lm.mat(0, 0, "U", aug.B, In, he=True)
    # coupling: (O3) -R S_w, R = A_w + B K_w (the linear part of Gamma = [L_r, -R]);
    # (O5) -B K_w S_w
    if not measured:
        lm.const(0, 1, -(aug.A_w @ aug.S_w))
    if K_w is None:
        lm.mat(0, 1, "K_w", -aug.B, aug.S_w)
    else:
        lm.const(0, 1, -(aug.B @ np.asarray(K_w, dtype=float) @ aug.S_w))
    # Pi2 = He(X A_a - Y C_a) + 2 lambda X: the observer block, primal    (O3)/(O5) (2,2)
    # (He(X A) written He(A^T X) and X E as its mirror E^T X, so that both share the right
    # factor and the native solver merges them into one term)
    lm.mat(1, 1, "X", Aa_l.T, Ina, he=True)
    lm.mat(1, 1, "Y", -Ina, aug.C_a, he=True)
    lm.mat(2, 1, "X", aug.E.T, Ina)  # E^T X (its mirror: the block X E)
    lm.mat(3, 0, "P", aug.C, In)  # C P
    lm.scalar(2, 2, "gamma", -np.eye(s))  # -gamma I
    lm.scalar(3, 3, "gamma", -np.eye(p))  # -gamma I
    if measured:
        lm.const(0, 2, aug.A_rho)  # (O5): rho_t enters r directly
        return lm
    lm.const(3, 1, aug.C @ aug.C_a)  # z = C r_hat + C e_r: C S_r
    lm.const(0, 4, math.sqrt(eps) * aug.C_a)  # sqrt(eps) S_r (Young, Schur complement)
    lm.mat(5, 1, "Y", Ina, aug.C_a)  # Y C_a
    lm.mat(4, 4, "X", -0.5 * Ina, Ina, he=True)  # -X
    lm.mat(5, 5, "X", -0.5 * eps * Ina, Ina, he=True)  # -eps X
    return lm


def observer_lmi(aug: ObserverPlant, P, U, X, Y, K_w, gamma, eps: float, decay: float = 0.0) -> Any:
    """Left-hand side of the observer-design LMI (O3) of ``docs/observer.md``.

    :func:`observer_lmi_spec` evaluated at the given values (numbers: an array; CVXPY
    expressions: a block matrix). ``P, U`` are the controller's (dual) Lyapunov matrix
    and ``U = K P``; ``X, Y`` the observer's (primal) Lyapunov matrix and ``Y = X L``;
    ``K_w`` the compensation; ``eps`` Young's scalar (a number); ``decay`` the decay rate
    ``lambda >= 0`` (adds ``2 lambda P`` and ``2 lambda X`` to the diagonal, (O4)).
    The LMI is ``(O3) < 0``.
    """
    spec = observer_lmi_spec(aug, eps, decay=decay)
    return spec.value({"P": P, "U": U, "X": X, "Y": Y, "K_w": K_w, "gamma": gamma})


def observer_lmi_measured(aug: ObserverPlant, P, U, X, Y, K_w, gamma, decay: float = 0.0) -> Any:
    """LMI (O5) of the variant ``u = K y + K_w w_hat`` (``feedback="measured"``).

    In the coordinates ``(r, eps)`` the closed loop is
    ``[[A_r + B K, -B K_w S_w], [0, A_a - L C_a]]`` with input ``[A_rho; E]`` and output
    ``[C, 0]``; after the congruence with ``diag(P, I, I, I)`` every block is linear in
    ``(P, U, X, Y, K_w, gamma)``: no bilinear term, hence no Young relation and no grid.
    :func:`observer_lmi_spec` with ``feedback="measured"``, evaluated.
    """
    spec = observer_lmi_spec(aug, None, decay=decay, feedback="measured")
    return spec.value({"P": P, "U": U, "X": X, "Y": Y, "K_w": K_w, "gamma": gamma})


def observer_problem(aug: ObserverPlant, eps: float | None, *, alpha: float, beta: float,
                     compensation: str = "pinv", margin: float = DEFAULT_MARGIN,
                     decay: float = 0.0, max_cond: float | None = None,
                     feedback: str = "estimate") -> Problem:
    """The SDP of one grid point (``docs/observer.md``, Section 4) as a :class:`Problem`.

    ``minimize alpha gamma + beta (||U||_F^2 + ||Y||_F^2 [+ ||K_w||_F^2]) - eta`` subject
    to (O3) (or (O5)) ``<= -margin I``, ``P >= eta I``, ``X >= eta I``, ``eta >= margin``,
    ``gamma >= margin`` and, with ``max_cond``, ``P <= max_cond eta I``,
    ``X <= max_cond eta I``; all in the scaled coordinates of ``aug``. Solved by
    :func:`hinfwalk.design.sdp.solve_problem` (native, or any CVXPY solver).
    """
    n, q, m = aug.n, aug.q, aug.B.shape[1]
    na = n + q
    design_kw = compensation == "design"
    what = ("observer SDP (O5)" if feedback == "measured"
            else f"observer SDP (O3) at eps = {eps:.4g}")
    pb = Problem(what)
    pb.var("P", (n, n), "symmetric")
    pb.var("U", (m, n), "full")
    pb.var("X", (na, na), "symmetric")
    pb.var("Y", (na, n), "full")
    pb.var("gamma")
    pb.var("eta")
    K_w = None
    if design_kw:
        pb.var("K_w", (m, q), "full")
    else:
        K_w = pinv_compensation(aug)
    pb.add(observer_lmi_spec(aug, eps, decay=decay, K_w=K_w, margin=margin,
                             feedback=feedback))  # (O3) < 0  (or (O5) < 0)
    for name, k in (("P", n), ("X", na)):
        pb.add(Lmi(f"{name} > eta I", [k], ">>", 0.0, "brl")  # P >= eta I, X >= eta I
               .mat(0, 0, name, 0.5 * np.eye(k), np.eye(k), he=True)
               .scalar(0, 0, "eta", -np.eye(k)))
    pb.scalar_ge({"eta": 1.0}, margin, name="eta > 0")
    pb.scalar_ge({"gamma": 1.0}, margin, name="gamma > 0")
    if max_cond is not None:
        for name, k in (("P", n), ("X", na)):  # P <= max_cond eta I, X <= max_cond eta I
            pb.add(Lmi(f"{name} <= max_cond eta I", [k], ">>", 0.0, "max_cond")
                   .scalar(0, 0, "eta", float(max_cond) * np.eye(k))
                   .mat(0, 0, name, -0.5 * np.eye(k), np.eye(k), he=True))
    pb.linear = {"gamma": float(alpha), "eta": -1.0}
    if beta:
        pb.quadratic = [("U", float(beta), np.eye(m), np.eye(n)),
                        ("Y", float(beta), np.eye(na), np.eye(n))]
        if design_kw:
            pb.quadratic.append(("K_w", float(beta), np.eye(m), np.eye(q)))
    return pb


def pinv_compensation(aug: ObserverPlant) -> np.ndarray:
    """``K_w = -B^+ A_w``: the least-squares cancellation of the static states' action."""
    m = aug.B.shape[1]
    return -np.linalg.pinv(aug.B) @ aug.A_w if aug.q else np.zeros((m, 0))


def observer_lmi_exact(aug: ObserverPlant, P, U, X, Y, K_w, gamma) -> np.ndarray:
    """The exact Bounded-Real-Lemma matrix (O2) before Young's relation (numbers only).

    Congruence-transformed BRL of the closed loop in ``(r_hat, eps)`` with the
    block-diagonal Lyapunov matrix ``diag(P^-1, X)``; its coupling block is
    ``Gamma = [L_r, -R]``, ``L_r = S_r X^-1 Y``. ``(O3) < 0`` implies ``(O2) < 0``.
    """
    n = aug.n
    s = aug.A_rho.shape[1]
    p = aug.C.shape[0]
    L = np.linalg.solve(X, Y)
    R = aug.A_w + aug.B @ K_w
    Gam = L[:n] @ aug.C_a - R @ aug.S_w
    Pi1 = aug.A_r @ P + aug.B @ U
    XA = X @ (aug.A_a - L @ aug.C_a)
    CSr = aug.C @ aug.C_a
    Z = np.zeros
    return np.block([
        [Pi1 + Pi1.T, Gam, Z((n, s)), P @ aug.C.T],
        [Gam.T, XA + XA.T, X @ aug.E, CSr.T],
        [Z((s, n)), (X @ aug.E).T, -gamma * np.eye(s), Z((s, p))],
        [aug.C @ P, CSr, Z((p, s)), -gamma * np.eye(p)],
    ])
