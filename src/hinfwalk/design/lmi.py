"""The LMI blocks of the paper, built once, for numbers and for CVXPY expressions alike.

Every builder accepts either numpy arrays (then it returns a numpy array, used by the
certificate and the tests) or CVXPY expressions for the decision variables (then it
returns a CVXPY block matrix, used by the synthesis).

* :func:`lmi13`: the Bounded-Real-Lemma LMI (13) of the nominal design.
* :func:`lmi15`: Theorem 1's LMI (15) of the robust design.
* :func:`young_relaxed15`: the condition the proof of Theorem 1 reaches after
  Young's relation, whose Schur complement form is (15) (tested).
* :func:`gain_bound_lmi`, :func:`torque_bound_lmis`: the gain and torque bounds (docs/design.md).
* :class:`Scaling`: the exact change of coordinates used to make the SDP data O(1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.linalg

__all__ = [
    "Scaling",
    "bmat",
    "gain_bound_lmi",
    "he",
    "lmi13",
    "lmi15",
    "schur_complement",
    "torque_bound_lmis",
    "young_relaxed15",
]


def _is_expr(x: Any) -> bool:
    return isinstance(x, cp.Expression)


def bmat(blocks: list[list[Any]]) -> Any:
    """``numpy.block`` for numbers, ``cvxpy.bmat`` as soon as one block is an expression."""
    if any(_is_expr(b) for row in blocks for b in row):
        return cp.bmat(blocks)
    return np.block([[np.asarray(b, dtype=float) for b in row] for row in blocks])


def he(X: Any) -> Any:
    """Hermitian part ``X + X^T`` (the paper's ``(.)^T + (.)``)."""
    return X + X.T


def _eye(k: int) -> np.ndarray:
    return np.eye(k)


def _z(r: int, c: int) -> np.ndarray:
    return np.zeros((r, c))


def lmi13(A_r, B, A_rho, C, P, U, gamma) -> Any:
    """Left-hand side of the Bounded-Real-Lemma LMI (13) (must be ``< 0``).

    ``[[He(A_r P + B U), A_rho, (C P)^T], [A_rho^T, -gamma I, 0], [C P, 0, -gamma I]]``,
    of size ``n + s + p``.
    """
    s, p = A_rho.shape[1], C.shape[0]
    X = A_r @ P + B @ U
    CP = C @ P
    return bmat(  # (13)
        [
            [he(X), A_rho, CP.T],
            [A_rho.T, -gamma * _eye(s), _z(s, p)],
            [CP, _z(p, s), -gamma * _eye(p)],
        ]
    )


def lmi15(A_r, B, A_rho, C, unc, P, U, gamma, eps1, eps2, eps3) -> Any:
    """Left-hand side of Theorem 1's LMI (15) (must be ``< 0``).

    Parameters
    ----------
    unc
        Object with attributes ``M1, N1, M2, N2, M3, N3`` (an
        :class:`~hinfwalk.model.linear.Uncertainty`).

    Returns
    -------
    ndarray or cvxpy expression of size ``n + s + p + k1 + k2 + k3``.
    """
    M1, N1, M2, N2, M3, N3 = unc.M1, unc.N1, unc.M2, unc.N2, unc.M3, unc.N3
    n, s, p = A_r.shape[0], A_rho.shape[1], C.shape[0]
    k1, k2, k3 = N1.shape[0], N2.shape[0], N3.shape[0]
    X = A_r @ P + B @ U
    # Pi of (15)
    Pi = he(X) + eps1 * (M1 @ M1.T) + eps2 * (M2 @ M2.T) + eps3 * (M3 @ M3.T)
    CP = C @ P
    N1P = N1 @ P
    N2U = N2 @ U
    return bmat(  # (15)
        [
            [Pi, A_rho, CP.T, N1P.T, N2U.T, _z(n, k3)],
            [A_rho.T, -gamma * _eye(s), _z(s, p), _z(s, k1), _z(s, k2), N3.T],
            [CP, _z(p, s), -gamma * _eye(p), _z(p, k1), _z(p, k2), _z(p, k3)],
            [N1P, _z(k1, s), _z(k1, p), -eps1 * _eye(k1), _z(k1, k2), _z(k1, k3)],
            [N2U, _z(k2, s), _z(k2, p), _z(k2, k1), -eps2 * _eye(k2), _z(k2, k3)],
            [_z(k3, n), N3, _z(k3, p), _z(k3, k1), _z(k3, k2), -eps3 * _eye(k3)],
        ]
    )


def young_relaxed15(A_r, B, A_rho, C, unc, P, U, gamma, eps1, eps2, eps3) -> np.ndarray:
    """The proof's Young-relaxed condition (numbers only), of size ``n + s + p``.

    The uncertain BRL matrix is ``Psi0 + sum_i He(E_i F_i G_i)`` with
    ``E_i = [M_i; 0; 0]``, ``G_1 = [N1 P, 0, 0]``, ``G_2 = [N2 U, 0, 0]``,
    ``G_3 = [0, N3, 0]``. Young's relation
    ``He(E F G) <= eps E E^T + eps^-1 G^T G`` (for ``F^T F <= I``) gives

        Psi0 + sum_i (eps_i E_i E_i^T + eps_i^-1 G_i^T G_i) < 0,

    whose Schur complement form is (15).
    """
    n, s, p = A_r.shape[0], A_rho.shape[1], C.shape[0]
    psi0 = lmi13(A_r, B, A_rho, C, P, U, gamma)
    E = [
        np.vstack([unc.M1, _z(s + p, unc.M1.shape[1])]),
        np.vstack([unc.M2, _z(s + p, unc.M2.shape[1])]),
        np.vstack([unc.M3, _z(s + p, unc.M3.shape[1])]),
    ]
    G = [
        np.hstack([unc.N1 @ P, _z(unc.N1.shape[0], s + p)]),
        np.hstack([unc.N2 @ U, _z(unc.N2.shape[0], s + p)]),
        np.hstack([_z(unc.N3.shape[0], n), unc.N3, _z(unc.N3.shape[0], p)]),
    ]
    out = np.array(psi0, dtype=float)
    for e, Ei, Gi in zip((eps1, eps2, eps3), E, G, strict=True):
        out = out + e * Ei @ Ei.T + Gi.T @ Gi / e
    return out


def schur_complement(Mat: np.ndarray, k: int) -> np.ndarray:
    """Schur complement of the lower-right block: ``M11 - M12 M22^-1 M21`` with ``M11`` k x k."""
    M11, M12, M21, M22 = Mat[:k, :k], Mat[:k, k:], Mat[k:, :k], Mat[k:, k:]
    return M11 - M12 @ np.linalg.solve(M22, M21)


def gain_bound_lmi(U, eta, k_max: float) -> Any:
    """``[[eta I_m, U / k_max], [U^T / k_max, eta I_n]] >= 0``, i.e. ``||U||_2 <= k_max eta``.

    With ``P >= eta I`` this gives ``||K||_2 = ||U P^-1||_2 <= ||U||_2 / eta <= k_max``.
    Linear in ``(U, eta)``; ``eta`` is the paper's own variable, so no normalisation of
    ``P`` is needed. (Written with ``U / k_max`` so that a huge, inactive bound keeps
    the data well scaled.)
    """
    m, n = U.shape
    V = U / float(k_max)
    return bmat([[eta * _eye(m), V], [V.T, eta * _eye(n)]])


def torque_bound_lmis(U, P, u_max) -> list[Any]:
    """``[[1, U_i / u_i], [U_i^T / u_i, P]] >= 0`` for each joint i (row ``U_i`` of ``U``).

    Equivalent (congruence) to ``[[u_i^2, U_i], [U_i^T, P]] >= 0``; by a Schur
    complement this is ``U_i P^-1 U_i^T = K_i P K_i^T <= u_i^2``, i.e.
    ``max_{r^T P^-1 r <= 1} |K_i r| = sqrt(K_i P K_i^T) <= u_i``.
    """
    out = []
    for i, ui in enumerate(np.atleast_1d(u_max)):
        Vi = U[i : i + 1, :] / float(ui)
        out.append(bmat([[np.ones((1, 1)), Vi], [Vi.T, P]]))
    return out


@dataclass(frozen=True)
class Scaling:
    r"""An exact change of coordinates that makes the SDP data O(1).

    With ``r = T r~`` (``T`` diagonal; identity unless balancing is asked for),
    ``u = S u~`` (``S`` diagonal), ``rho = a rho~``, ``z = c z~`` (scalars) and time
    ``t = tau t~``, the model becomes

        A~ = tau T^-1 A_r T,  B~ = tau T^-1 B S,  A_rho~ = tau a T^-1 A_rho,  C~ = C T / c,
        M~_i = tau T^-1 M_i m_i,  N~_1 = N1 T / m_1,  N~_2 = N2 S / m_2,  N~_3 = a N3 / m_3.

    A congruence with ``diag(T x, y I, y I)``, ``x^2 = 1/(tau^2 a c)``, ``y = x tau c``
    maps a solution ``(P~, U~, gamma~)`` of (13) / (15) in scaled data onto one of the
    original data and back (a bijection of the feasible sets):

        P = kappa T P~ T,   U = kappa S U~ T,   gamma = (c / a) gamma~,   kappa = 1/(tau a c),

    and ``K = U P^-1 = S K~ T^-1``. The ``m_i`` balance ``||M~_i|| = ||N~_i||`` and are
    absorbed by the ``eps_i``.
    """

    T: np.ndarray  # diagonal entries
    S: np.ndarray  # diagonal entries
    tau: float
    a: float
    c: float
    m: tuple[float, float, float]

    @property
    def kappa(self) -> float:
        return 1.0 / (self.tau * self.a * self.c)

    @classmethod
    def identity(cls, n: int, m: int) -> Scaling:
        return cls(np.ones(n), np.ones(m), 1.0, 1.0, 1.0, (1.0, 1.0, 1.0))

    @classmethod
    def for_model(cls, A_r, B, A_rho, C, unc=None, balance: bool = False) -> Scaling:
        """Choose the scaling from the data (unit norms; optional balancing).

        ``balance=True`` also balances ``A_r`` (diagonal ``T`` from
        :func:`scipy.linalg.matrix_balance`). It is off by default: on the flat quadruped
        it made the bounded SDPs fail more often (the bound on cond(P) is on the original
        P, and a non-uniform T moves the conditioning into P~).
        """
        n, m = B.shape
        if n > 1 and np.any(A_r) and balance:
            _, (T, _perm) = scipy.linalg.matrix_balance(A_r, permute=False, separate=True)
            T = np.asarray(T, dtype=float)
        else:
            T = np.ones(n)
        Ab = A_r * (1.0 / T)[:, None] * T[None, :]
        nA = np.linalg.norm(Ab, 2)
        Bt = B / T[:, None]
        nB = np.linalg.norm(Bt, 2)
        tau = 1.0 / nA if nA > 0 else (1.0 / nB if nB > 0 else 1.0)
        cols = np.linalg.norm(Bt, axis=0) * tau
        S = np.where(cols > 0, 1.0 / np.where(cols > 0, cols, 1.0), 1.0)
        # powers of two keep the transformation exact in floating point
        S = 2.0 ** np.round(np.log2(S))
        nrho = np.linalg.norm(A_rho / T[:, None], 2) * tau
        a = 1.0 / nrho if nrho > 0 else 1.0
        nC = np.linalg.norm(C * T[None, :], 2)
        c = nC if nC > 0 else 1.0
        a = float(2.0 ** np.round(np.log2(a)))
        c = float(2.0 ** np.round(np.log2(c)))
        tau = float(2.0 ** np.round(np.log2(tau)))
        ms = (1.0, 1.0, 1.0)
        if unc is not None:
            pre = [
                (unc.M1, unc.N1 * T[None, :]),
                (unc.M2, unc.N2 * S[None, :]),
                (unc.M3, a * unc.N3),
            ]
            vals = []
            for Mi, Ni in pre:
                nM = np.linalg.norm(tau * Mi / T[:, None], 2)
                nN = np.linalg.norm(Ni, 2)
                vals.append(float(np.sqrt(nN / nM)) if nM > 0 and nN > 0 else 1.0)
            ms = tuple(vals)
        return cls(T, S, tau, a, c, ms)  # type: ignore[arg-type]

    def scale_data(self, A_r, B, A_rho, C, unc=None):
        """Return ``(A~, B~, A_rho~, C~, unc~)``; ``unc~`` has attributes M1..N3."""
        T, S, tau, a, c = self.T, self.S, self.tau, self.a, self.c
        Ti = 1.0 / T
        As = tau * Ti[:, None] * A_r * T[None, :]
        Bs = tau * Ti[:, None] * B * S[None, :]
        Rs = tau * a * Ti[:, None] * A_rho
        Cs = C * T[None, :] / c
        us = None
        if unc is not None:
            m1, m2, m3 = self.m
            us = _Blocks(
                tau * Ti[:, None] * unc.M1 * m1,
                unc.N1 * T[None, :] / m1,
                tau * Ti[:, None] * unc.M2 * m2,
                unc.N2 * S[None, :] / m2,
                tau * Ti[:, None] * unc.M3 * m3,
                a * unc.N3 / m3,
            )
        return As, Bs, Rs, Cs, us

    def P_orig(self, Ps):
        """``P = kappa T P~ T`` (numbers or expressions)."""
        return self.kappa * (np.diag(self.T) @ Ps @ np.diag(self.T))

    def U_orig(self, Us):
        """``U = kappa S U~ T``."""
        return self.kappa * (np.diag(self.S) @ Us @ np.diag(self.T))

    def gamma_orig(self, gs):
        """``gamma = (c / a) gamma~``."""
        return (self.c / self.a) * gs

    def K_orig(self, Ks: np.ndarray) -> np.ndarray:
        """``K = S K~ T^-1``."""
        return self.S[:, None] * Ks / self.T[None, :]

    def eps_orig(self, eps_s):
        """Young scalars of the original data: ``eps_i = m_i^2 eps~_i / (a c)``.

        The congruence of :class:`Scaling`, extended by ``x tau m_i`` on the rows of
        ``-eps_i I``, maps ``eps~_i M~_i M~_i^T`` onto ``eps_i M_i M_i^T``. Used by the
        certificate to evaluate (15) on the original data.
        """
        x2 = 1.0 / (self.tau**2 * self.a * self.c)
        return tuple(
            float(e) * x2 * self.tau**2 * mi**2 for e, mi in zip(eps_s, self.m, strict=True)
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "T": self.T.tolist(),
            "S": self.S.tolist(),
            "tau": self.tau,
            "a": self.a,
            "c": self.c,
            "m": list(self.m),
        }


@dataclass(frozen=True)
class _Blocks:
    M1: Any
    N1: Any
    M2: Any
    N2: Any
    M3: Any
    N3: Any
