"""The synthesis problems as data: variables, affine block LMIs, objective.

A :class:`Problem` states one semidefinite program of the family the designs need:

* **variables** (:class:`Variable`): symmetric matrices (``P``), full matrices (``U``)
  and scalars (``gamma``, ``eta``, ``eps_i``, slacks);
* **block LMIs** (:class:`Lmi`): ``F(x) = F0 + sum of terms``, partitioned in blocks,
  each term ``L X R`` (a matrix variable between constant factors: ``A P``, ``B U``,
  ``C P``, ``N P``, ``N U``, ``P``), ``x G`` (a scalar times a constant block:
  ``-gamma I``, ``eps M M^T``) or a constant ``G``, placed at a block ``(i, j)``;
  off-diagonal terms are mirrored, diagonal ones either symmetrized
  (``he=True``: ``He(A P) = A P + P A^T``) or symmetric as written; the constraint is
  ``F(x) <= -margin I`` (``sense="<<"``) or ``F(x) >= margin I`` (``sense=">>"``);
  scalar inequalities are 1 x 1 LMIs;
* the **objective** ``sum <C_v, X_v> + sum_q beta_q ||L_q X R_q||_F^2`` (linear plus
  the paper's ``beta tr(U^T U)``).

Every backend reads the same description: :mod:`hinfwalk.design.backends.cvxpy_backend`
turns it into CVXPY constraints (any solver CVXPY has), :mod:`hinfwalk.design.backends.native`
solves it with its own interior-point method, and :meth:`Lmi.value` evaluates it with
numbers (the certificate's LMI margin, the tests). :func:`brl_problem` states problems
(14) and (21) with the optional bounds; ``docs/solver.md`` says how to add a problem.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "BOUND_SAFETY",
    "Lmi",
    "Problem",
    "Term",
    "Variable",
    "bmat",
    "he",
    "torque_bound_specs",
]

#: The gain, torque, conditioning and pole bounds enter the SDP tightened by this
#: relative amount, so that the returned K meets the stated bound despite the
#: solver's feasibility tolerance (without it the bounds are violated by up to that
#: tolerance, ~1e-6).
BOUND_SAFETY = 1e-5


@dataclass(frozen=True)
class Variable:
    """A decision variable: ``kind`` is ``"symmetric"``, ``"full"`` or ``"scalar"``."""

    name: str
    shape: tuple[int, int]
    kind: str = "full"

    def __post_init__(self) -> None:
        if self.kind not in ("symmetric", "full", "scalar"):
            raise ValueError(f"variable kind must be symmetric, full or scalar, got {self.kind}")
        if self.kind == "symmetric" and self.shape[0] != self.shape[1]:
            raise ValueError(f"symmetric variable {self.name} must be square, got {self.shape}")
        if self.kind == "scalar" and self.shape != (1, 1):
            raise ValueError(f"scalar variable {self.name} must have shape (1, 1)")

    @property
    def size(self) -> int:
        """Number of scalar coordinates (``n (n + 1) / 2`` for a symmetric one)."""
        r, c = self.shape
        return r * (r + 1) // 2 if self.kind == "symmetric" else r * c


@dataclass(frozen=True)
class Term:
    """One term of a block LMI, placed at block ``(row, col)``.

    ``var`` names a matrix variable (the term is ``L X R``), a scalar variable (the term
    is ``x G``) or is ``None`` (the constant ``G``). For ``row != col`` the transpose is
    placed at ``(col, row)``; for ``row == col`` the term is symmetrized (``he=True``:
    ``T + T^T``) or must be symmetric itself (``he=False``).
    """

    row: int
    col: int
    var: str | None
    L: np.ndarray | None = None
    R: np.ndarray | None = None
    G: np.ndarray | None = None
    he: bool = False


@dataclass
class Lmi:
    """``F(x) = sum of terms`` in blocks of sizes ``sizes``; ``F <= -margin I`` or ``>= margin I``.

    Parameters
    ----------
    name
        What the LMI states (an equation number), used in messages.
    sizes
        Block sizes (rows = columns).
    sense
        ``"<<"``: ``F(x) <= -margin I``; ``">>"``: ``F(x) >= margin I``.
    margin
        Margin of a strict inequality (0: non-strict).
    group
        Which part of the problem it belongs to (``"brl"``, ``"max_gain"``, ...): the
        name an infeasibility message gives.
    """

    name: str
    sizes: Sequence[int]
    sense: str = "<<"
    margin: float = 0.0
    group: str = "brl"
    terms: list[Term] = field(default_factory=list)

    @property
    def dim(self) -> int:
        return int(sum(self.sizes))

    def offsets(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)

    # -- building -------------------------------------------------------------
    def mat(self, row: int, col: int, var: str, L=None, R=None, *, he: bool = False,
            shape: tuple[int, int] | None = None) -> Lmi:
        """Add ``L X R`` (``L``, ``R`` default to identities of ``shape``)."""
        if L is None or R is None:
            if shape is None:
                raise ValueError("give L and R, or the variable's shape")
            L = np.eye(shape[0]) if L is None else L
            R = np.eye(shape[1]) if R is None else R
        self.terms.append(Term(row, col, var, L=np.asarray(L, float), R=np.asarray(R, float),
                               he=he))
        return self

    def scalar(self, row: int, col: int, var: str, G) -> Lmi:
        """Add ``x G``."""
        self.terms.append(Term(row, col, var, G=np.atleast_2d(np.asarray(G, float))))
        return self

    def const(self, row: int, col: int, G) -> Lmi:
        """Add the constant ``G``."""
        self.terms.append(Term(row, col, None, G=np.atleast_2d(np.asarray(G, float))))
        return self

    # -- evaluating -----------------------------------------------------------
    def blocks(self, values: Mapping[str, Any]) -> list[list[Any]]:
        """The blocks of ``F`` at ``values`` (numbers or CVXPY expressions)."""
        k = len(self.sizes)
        acc: list[list[Any]] = [[None] * k for _ in range(k)]

        def add(i, j, v):
            acc[i][j] = v if acc[i][j] is None else acc[i][j] + v

        for t in self.terms:
            if t.var is None:
                v = t.G
            elif t.G is not None:
                v = values[t.var] * t.G
            else:
                v = t.L @ values[t.var] @ t.R
            if t.row == t.col:
                add(t.row, t.row, v + v.T if t.he else v)
            else:
                add(t.row, t.col, v)
                add(t.col, t.row, v.T)
        for i in range(k):
            for j in range(k):
                if acc[i][j] is None:
                    acc[i][j] = np.zeros((self.sizes[i], self.sizes[j]))
        return acc

    def value(self, values: Mapping[str, Any]) -> Any:
        """``F`` at ``values``: an array for numbers, a CVXPY expression otherwise."""
        b = self.blocks(values)
        if len(b) == 1:
            v = b[0][0]
            return np.asarray(v, float) if not _is_expr(v) else v
        return bmat(b)

    def slack(self, values: Mapping[str, Any]) -> np.ndarray:
        """The cone element ``s = sign F - margin I`` (numbers; PSD when the LMI holds)."""
        F = np.asarray(self.value(values), float)
        sg = -1.0 if self.sense == "<<" else 1.0
        return sg * (F + F.T) / 2 - self.margin * np.eye(self.dim)


def _is_expr(x: Any) -> bool:
    # (without CVXPY imported nothing can be one of its expressions: no import here)
    cp = sys.modules.get("cvxpy")
    return cp is not None and isinstance(x, cp.Expression)


def bmat(blocks: list[list[Any]]) -> Any:
    """``numpy.block`` for numbers, ``cvxpy.bmat`` as soon as one block is an expression."""
    if any(_is_expr(b) for row in blocks for b in row):
        import cvxpy as cp

        return cp.bmat(blocks)
    return np.block([[np.asarray(b, dtype=float) for b in row] for row in blocks])


def he(X: Any) -> Any:
    """Hermitian part ``X + X^T`` (the paper's ``(.)^T + (.)``)."""
    return X + X.T


@dataclass
class Problem:
    """An SDP of the design family: minimize the objective subject to every LMI.

    Attributes
    ----------
    name
        What it is (``"problem (14)"``), used in messages.
    variables
        Decision variables, in order.
    lmis
        The constraints.
    linear
        ``{var: C}``: the linear objective ``sum <C, X>`` (a float for a scalar).
    quadratic
        ``[(var, beta, L, R)]``: ``sum beta ||L X R||_F^2``.
    constant
        A constant added to the objective (reported values only).
    start_scale
        The scale ``z0`` of the LMI multipliers at the native solver's cold start
        (``z_j = z0 I``), where the family's optimal multipliers are known to be large;
        ``None``: the solver's default. Read by the native solver only.
    correctors
        The most centrality correctors per iteration of the native solver (Gondzio's
        correctors, docs/solver.md "Centrality correctors on small problems"), where
        they are known to save iterations on the family; ``None``: the solver's default
        (correctors on large problems only). Read by the native solver only.
    centering
        A factor on the native solver's centering parameter ``sigma = (1 - alpha_a)^3``
        (Mehrotra's rule), where a more aggressive target is known to save iterations on
        the family (docs/solver.md, "Why the sampled-loop problems take 17–28
        iterations"); ``None``: 1. Read by the native solver only.
    """

    name: str
    variables: list[Variable] = field(default_factory=list)
    lmis: list[Lmi] = field(default_factory=list)
    linear: dict[str, Any] = field(default_factory=dict)
    quadratic: list[tuple[str, float, np.ndarray, np.ndarray]] = field(default_factory=list)
    constant: float = 0.0
    start_scale: float | None = None
    correctors: int | None = None
    centering: float | None = None

    def var(self, name: str, shape: tuple[int, int] = (1, 1), kind: str = "scalar") -> str:
        if any(v.name == name for v in self.variables):
            raise ValueError(f"variable {name} declared twice")
        self.variables.append(Variable(name, tuple(shape), kind))
        return name

    def variable(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    def add(self, lmi: Lmi) -> Lmi:
        self.lmis.append(lmi)
        return lmi

    def scalar_ge(self, coefs: Mapping[str, float], rhs: float, *, name: str,
                  group: str = "brl") -> Lmi:
        """``sum coefs[v] v >= rhs`` as a 1 x 1 LMI."""
        lm = Lmi(name, [1], ">>", 0.0, group)
        for v, c in coefs.items():
            lm.scalar(0, 0, v, [[float(c)]])
        if rhs:
            lm.const(0, 0, [[-float(rhs)]])
        return self.add(lm)

    def objective(self, values: Mapping[str, Any]) -> Any:
        """The objective at ``values`` (numbers or CVXPY expressions)."""
        import cvxpy as cp

        out: Any = self.constant
        for v, Cm in self.linear.items():
            X = values[v]
            if self.variable(v).kind == "scalar":
                out = out + float(Cm) * X
            elif _is_expr(X):
                out = out + cp.sum(cp.multiply(Cm, X))
            else:
                out = out + float(np.sum(Cm * X))
        for v, b, L, R in self.quadratic:
            X = values[v]
            Y = L @ X @ R
            out = out + b * (cp.sum_squares(Y) if _is_expr(Y) else float(np.sum(Y * Y)))
        return out

    def n_scalar(self) -> int:
        """Scalar decision variables counted as CVXPY does (``n * n`` for a symmetric one)."""
        return int(sum(v.shape[0] * v.shape[1] for v in self.variables))


# --------------------------------------------------------------------------------------
# The paper's LMIs
# --------------------------------------------------------------------------------------


def torque_bound_specs(Lu, u_max, n: int, *, var: str = "U", pvar: str = "P") -> list[Lmi]:
    """The torque bound (B2): ``[[1, (Lu X)_i / u_i], [., P]] >= 0`` for each joint i.

    ``X`` is the gain variable (``U`` of (13)/(15), ``Y`` of the sampled designs), ``Lu``
    the constant left factor mapping it to torques (m x m), ``P`` is ``n x n``. By a
    Schur complement ``(Lu X)_i P^-1 (Lu X)_i^T = K_i P K_i^T <= u_i^2``: the torque of
    joint i stays below ``u_i`` on the ellipsoid ``x^T P^-1 x <= 1``.
    """
    Lu = np.atleast_2d(np.asarray(Lu, dtype=float))
    m = Lu.shape[0]
    u = np.broadcast_to(np.asarray(u_max, dtype=float), (m,))
    eye = np.eye(n)
    return [Lmi(f"torque bound of joint {i}", [1, n], ">>", 0.0, "max_torque")
            .const(0, 0, [[1.0]])
            .mat(0, 1, var, Lu[i:i + 1, :] / float(u[i]), eye)
            .mat(1, 1, pvar, 0.5 * eye, eye, he=True)
            for i in range(m)]
