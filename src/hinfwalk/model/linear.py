"""The constrained linear model: the data every design consumes.

``ConstrainedLinearModel`` holds the projected linearization of Section 3 of the
paper (equation (9))::

    r' = A_r r + B u + A_rho rho,      z = C r

with the optional norm-bounded multiplicative uncertainty of (10)::

    dA_r = M1 F1 N1,   dB = M2 F2 N2,   dA_rho = M3 F3 N3,   Fi^T Fi <= I.

It is also the exchange format ``model.json`` (see :func:`save_model`,
:func:`load_model`), and converts to and from python-control
(:func:`model_to_control`, :func:`from_control`; re-exported by :mod:`hinfwalk.interop`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from hinfwalk._io import dumps, write_atomic
from hinfwalk.errors import InputError, ModelFormatError
from hinfwalk.lti.statespace import python_control

__all__ = [
    "Uncertainty",
    "ConstrainedLinearModel",
    "as_matrix",
    "from_control",
    "model_to_control",
    "model_to_dict",
    "model_from_dict",
    "save_model",
    "load_model",
]

FORMAT_VERSION = 1


def as_matrix(
    value: Any, name: str, shape: tuple[int | None, int | None] | None = None
) -> np.ndarray:
    """Convert ``value`` to a finite 2-D float array, or raise :class:`ModelFormatError`.

    Parameters
    ----------
    value
        Nested lists or an array.
    name
        Field name used in the error message.
    shape
        Expected ``(rows, cols)``; ``None`` in a slot accepts any size.

    Returns
    -------
    numpy.ndarray
        A read-only float64 copy.

    Raises
    ------
    ModelFormatError
        If the value is not a rectangular numeric 2-D array of the expected shape,
        or contains NaN or Inf.
    """
    want = _shape_text(shape)
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelFormatError(
            f"field '{name}' must be a numeric matrix {want} (nested lists of numbers, all rows "
            f"the same length); could not read it: {exc}"
        ) from None
    if arr.ndim == 1 and shape is not None and (shape[1] == 1 or shape[0] == 1):
        arr = arr.reshape(-1, 1) if shape[1] == 1 else arr.reshape(1, -1)
    if arr.ndim != 2:
        raise ModelFormatError(
            f"field '{name}' must be a 2-D matrix {want}; got an array with {arr.ndim} "
            f"dimension(s) of shape {arr.shape}"
        )
    if shape is not None:
        for axis, (got, exp) in enumerate(zip(arr.shape, shape, strict=True)):
            if exp is not None and got != exp:
                what = "rows" if axis == 0 else "columns"
                raise ModelFormatError(
                    f"field '{name}' has shape {arr.shape}, expected {want}: wrong number of {what}"
                )
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ModelFormatError(
            f"field '{name}' contains NaN or Inf (first at index {tuple(int(i) for i in bad)}); "
            "every entry must be a finite number"
        )
    arr.setflags(write=False)
    return arr


def _shape_text(shape: tuple[int | None, int | None] | None) -> str:
    if shape is None:
        return "(any shape)"
    return "(" + " x ".join("n" if s is None else str(s) for s in shape) + ")"


def _as_vector(value: Any, name: str, size: int | None = None) -> np.ndarray:
    arr = as_matrix(np.reshape(np.asarray(value, dtype=object), (-1, 1)).tolist(), name, (size, 1))
    out = arr[:, 0].copy()
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class Uncertainty:
    """Norm-bounded multiplicative uncertainty blocks of (10).

    ``dA_r = M1 F1 N1``, ``dB = M2 F2 N2``, ``dA_rho = M3 F3 N3`` with
    ``||Fi||_2 <= 1``.
    """

    M1: np.ndarray
    N1: np.ndarray
    M2: np.ndarray
    N2: np.ndarray
    M3: np.ndarray
    N3: np.ndarray

    def validate(self, n: int, m: int, s: int) -> Uncertainty:
        """Check the block shapes against model dimensions; return a validated copy."""
        M1 = as_matrix(self.M1, "uncertainty.M1", (n, None))
        N1 = as_matrix(self.N1, "uncertainty.N1", (M1.shape[1], n))
        M2 = as_matrix(self.M2, "uncertainty.M2", (n, None))
        N2 = as_matrix(self.N2, "uncertainty.N2", (M2.shape[1], m))
        M3 = as_matrix(self.M3, "uncertainty.M3", (n, None))
        N3 = as_matrix(self.N3, "uncertainty.N3", (M3.shape[1], s))
        return Uncertainty(M1, N1, M2, N2, M3, N3)

    def scaled(self, factor: float) -> Uncertainty:
        """Return the uncertainty with every ``M`` block multiplied by ``factor``."""
        return Uncertainty(
            self.M1 * factor, self.N1, self.M2 * factor, self.N2, self.M3 * factor, self.N3
        )

    def to_dict(self) -> dict[str, list]:
        return {
            k: np.asarray(getattr(self, k)).tolist() for k in ("M1", "N1", "M2", "N2", "M3", "N3")
        }


@dataclass(frozen=True)
class ConstrainedLinearModel:
    """Projected linear model ``r' = A_r r + B u + A_rho rho``, ``z = C r``.

    Attributes
    ----------
    name : str
        Human-readable name (e.g. ``"flat-quadruped"``).
    A_r : ndarray, shape (n, n)
        Active-state matrix ``N^T A N``.
    B : ndarray, shape (n, m)
        Input matrix ``N^T B_x``.
    A_rho : ndarray, shape (n, s)
        Static-state matrix ``N^T A N_perp``.
    C : ndarray, shape (p, n)
        Output matrix (``I`` in the paper).
    uncertainty : Uncertainty or None
        Blocks ``M_i, N_i`` of (10).
    N, N_perp : ndarray or None
        Orthonormal bases of the null space and row space of ``G`` (full state, size 2 nv).
    x0, u0 : ndarray or None
        Equilibrium state ``[v; q]`` and input.
    parameters : dict
        Physical parameters of the robot and the model's provenance.
    pose : dict or None
        World-frame pose (see ``model.json``).
    extra : dict
        Additional JSON-serialisable fields (kept on round trip).
    """

    name: str
    A_r: np.ndarray
    B: np.ndarray
    A_rho: np.ndarray
    C: np.ndarray
    uncertainty: Uncertainty | None = None
    N: np.ndarray | None = None
    N_perp: np.ndarray | None = None
    x0: np.ndarray | None = None
    u0: np.ndarray | None = None
    parameters: dict = field(default_factory=dict)
    pose: dict | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        A_r = as_matrix(self.A_r, "A_r", (None, None))
        n = A_r.shape[0]
        if A_r.shape[1] != n:
            raise ModelFormatError(f"field 'A_r' must be square (n x n); got shape {A_r.shape}")
        if n == 0:
            raise ModelFormatError(
                "field 'A_r' is empty; the model needs at least one active state"
            )
        B = as_matrix(self.B, "B", (n, None))
        A_rho = as_matrix(self.A_rho, "A_rho", (n, None))
        C = as_matrix(self.C, "C", (None, n))
        object.__setattr__(self, "A_r", A_r)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "A_rho", A_rho)
        object.__setattr__(self, "C", C)
        if self.uncertainty is not None:
            object.__setattr__(
                self, "uncertainty", self.uncertainty.validate(n, B.shape[1], A_rho.shape[1])
            )
        if self.N is not None:
            Nm = as_matrix(self.N, "N", (None, n))
            object.__setattr__(self, "N", Nm)
            if self.N_perp is not None:
                object.__setattr__(
                    self, "N_perp", as_matrix(self.N_perp, "N_perp", (Nm.shape[0], A_rho.shape[1]))
                )
        elif self.N_perp is not None:
            object.__setattr__(
                self, "N_perp", as_matrix(self.N_perp, "N_perp", (None, A_rho.shape[1]))
            )
        if self.x0 is not None:
            # [v; q]: nv + nq entries (nq > nv for a free-flyer base), so not checked against N
            object.__setattr__(self, "x0", _as_vector(self.x0, "x0"))
        if self.u0 is not None:
            object.__setattr__(self, "u0", _as_vector(self.u0, "u0", B.shape[1]))

    # dimensions -----------------------------------------------------------
    @property
    def n_active(self) -> int:
        """Number of active states ``n``."""
        return self.A_r.shape[0]

    @property
    def n_input(self) -> int:
        """Number of inputs ``m``."""
        return self.B.shape[1]

    @property
    def n_static(self) -> int:
        """Number of static states ``s``."""
        return self.A_rho.shape[1]

    @property
    def n_output(self) -> int:
        """Number of outputs ``p``."""
        return self.C.shape[0]

    @property
    def dims(self) -> dict[str, int]:
        return {
            "n_active": self.n_active,
            "n_input": self.n_input,
            "n_static": self.n_static,
            "n_output": self.n_output,
        }

    def to_control(self):
        """The open loop as a python-control ``StateSpace``: inputs ``[u; rho]``, output ``z``.

        See :func:`hinfwalk.interop.model_to_control`; the reverse is
        :func:`hinfwalk.model.from_control`.
        """
        return model_to_control(self)

    def with_uncertainty(self, uncertainty: Uncertainty | None) -> ConstrainedLinearModel:
        """Return a copy with other uncertainty blocks."""
        return replace(self, uncertainty=uncertainty)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def model_to_dict(model: ConstrainedLinearModel) -> dict[str, Any]:
    """Serialise a model to the ``model.json`` dictionary."""
    out: dict[str, Any] = {
        "format": "hinfwalk.model",
        "format_version": FORMAT_VERSION,
        "name": model.name,
        "dims": model.dims,
        "A_r": model.A_r.tolist(),
        "B": model.B.tolist(),
        "A_rho": model.A_rho.tolist(),
        "C": model.C.tolist(),
    }
    for key in ("N", "N_perp", "x0", "u0"):
        val = getattr(model, key)
        if val is not None:
            out[key] = np.asarray(val).tolist()
    if model.uncertainty is not None:
        out["uncertainty"] = model.uncertainty.to_dict()
    out["parameters"] = _jsonable(model.parameters)
    if model.pose is not None:
        out["pose"] = _jsonable(model.pose)
    for k, v in model.extra.items():
        out.setdefault(k, _jsonable(v))
    return out


_KNOWN = {
    "format",
    "format_version",
    "name",
    "dims",
    "A_r",
    "B",
    "A_rho",
    "C",
    "N",
    "N_perp",
    "x0",
    "u0",
    "uncertainty",
    "parameters",
    "pose",
}


def model_from_dict(data: Any, source: str = "model") -> ConstrainedLinearModel:
    """Build a model from a ``model.json`` dictionary (full or minimal).

    A minimal dictionary has only ``A_r``, ``B``, ``A_rho``, ``C`` and optionally
    ``uncertainty``.

    Raises
    ------
    ModelFormatError
        Naming the missing or malformed field and the shape expected.
    """
    if not isinstance(data, dict):
        raise ModelFormatError(
            f"{source}: the top level must be a JSON object with fields A_r, B, A_rho, C; "
            f"got {type(data).__name__}"
        )
    for key in ("A_r", "B", "A_rho", "C"):
        if key not in data:
            raise ModelFormatError(
                f"{source}: required field '{key}' is missing (a model needs A_r (n x n), "
                "B (n x m), A_rho (n x s) and C (p x n))"
            )
    unc = None
    if data.get("uncertainty") is not None:
        u = data["uncertainty"]
        if not isinstance(u, dict):
            raise ModelFormatError(
                f"{source}: field 'uncertainty' must be an object with M1, N1, M2, N2, M3, N3"
            )
        missing = [k for k in ("M1", "N1", "M2", "N2", "M3", "N3") if k not in u]
        if missing:
            raise ModelFormatError(
                f"{source}: field 'uncertainty' lacks "
                f"{', '.join('uncertainty.' + k for k in missing)}"
                " (all six blocks M1 (n x k1), N1 (k1 x n), M2 (n x k2), N2 (k2 x m), "
                "M3 (n x k3), N3 (k3 x s) are needed)"
            )
        unc = Uncertainty(*(u[k] for k in ("M1", "N1", "M2", "N2", "M3", "N3")))
    params = data.get("parameters", {}) or {}
    if not isinstance(params, dict):
        raise ModelFormatError(f"{source}: field 'parameters' must be an object")
    name = data.get("name", "user-model")
    if not isinstance(name, str):
        raise ModelFormatError(f"{source}: field 'name' must be a string")
    model = ConstrainedLinearModel(
        name=name,
        A_r=data["A_r"],
        B=data["B"],
        A_rho=data["A_rho"],
        C=data["C"],
        uncertainty=unc,
        N=data.get("N"),
        N_perp=data.get("N_perp"),
        x0=data.get("x0"),
        u0=data.get("u0"),
        parameters=params,
        pose=data.get("pose"),
        extra={k: v for k, v in data.items() if k not in _KNOWN},
    )
    dims = data.get("dims")
    if dims is not None:
        if not isinstance(dims, dict):
            raise ModelFormatError(f"{source}: field 'dims' must be an object")
        for key, val in model.dims.items():
            if key in dims and dims[key] != val:
                raise ModelFormatError(
                    f"{source}: field 'dims.{key}' says {dims[key]} but the matrices give {val}"
                )
    return model


def save_model(model: ConstrainedLinearModel, path: str | Path) -> Path:
    """Write ``model.json`` atomically (temporary file, then rename)."""
    return write_atomic(path, dumps(model_to_dict(model)))


def load_model(path: str | Path) -> ConstrainedLinearModel:
    """Read a ``model.json`` (full or minimal).

    Raises
    ------
    ModelFormatError
        If the file is missing, not JSON, or a field is malformed.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "model.json"
    try:
        text = path.read_text()
    except OSError as exc:
        raise ModelFormatError(f"cannot read model file {path}: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelFormatError(
            f"{path} is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from None
    return model_from_dict(data, source=str(path))


# ----------------------------------------------------------------------------- python-control
def _labels(prefix: str, n: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(n)]


def model_to_control(model: ConstrainedLinearModel):
    """The open loop of model (9) as a python-control ``StateSpace``.

    Parameters
    ----------
    model : ConstrainedLinearModel
        ``r' = A_r r + B u + A_rho rho``, ``z = C r``.

    Returns
    -------
    control.StateSpace
        Continuous (``dt = 0``); ``A = A_r``, ``B = [B, A_rho]``, ``C = C``, ``D = 0``;
        inputs ``u[0..m-1]`` then ``rho[0..s-1]``, outputs ``z[0..p-1]``, states
        ``r[0..n-1]``; named after the model.

    Examples
    --------
    >>> from hinfwalk.model.flat_quadruped import flat_quadruped_model
    >>> sys = flat_quadruped_model().to_control()
    >>> sys.ninputs, sys.noutputs, sys.nstates
    (12, 6, 6)
    """
    control = python_control()
    if not isinstance(model, ConstrainedLinearModel):
        raise InputError(
            f"model_to_control needs a ConstrainedLinearModel; got {type(model).__name__}"
        )
    m, s, p, n = model.n_input, model.n_static, model.n_output, model.n_active
    return control.ss(
        np.array(model.A_r),
        np.hstack([model.B, model.A_rho]),
        np.array(model.C),
        np.zeros((p, m + s)),
        inputs=_labels("u", m) + _labels("rho", s),
        outputs=_labels("z", p),
        states=_labels("r", n),
        name=model.name or "model",
    )


def _infer_n_input(labels: list[str]) -> int | None:
    """``m`` if the labels are ``u[..]`` then ``rho[..]`` (as :func:`model_to_control` writes)."""
    m = 0
    while m < len(labels) and labels[m].startswith("u["):
        m += 1
    if 0 < m < len(labels) and all(lab.startswith("rho[") for lab in labels[m:]):
        return m
    return None


def from_control(
    sys: Any,
    n_input: int | None = None,
    *,
    name: str | None = None,
    uncertainty: Uncertainty | None = None,
) -> ConstrainedLinearModel:
    """A minimal model (9) from a continuous python-control ``StateSpace``.

    The system's inputs are ``[u; rho]``: the first ``n_input`` columns of its ``B`` are
    the model's ``B``, the others its ``A_rho``; its ``A`` is ``A_r`` and its ``C`` is ``C``.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous-time (``dt = 0`` or unspecified) with ``D = 0`` (the model's output
        ``z = C r`` has no feed-through).
    n_input : int, optional
        Number of actuated inputs ``m`` (``1 <= m < sys.ninputs``). May be left out when
        the input names are ``u[..]`` followed by ``rho[..]``, as
        :func:`model_to_control` writes them.
    name : str, optional
        Model name (default: the system's name).
    uncertainty : Uncertainty, optional
        Blocks ``M_i, N_i`` of (10) to attach.

    Returns
    -------
    ConstrainedLinearModel
        With only ``A_r``, ``B``, ``A_rho``, ``C`` (and ``uncertainty``): the minimal
        ``model.json``. ``N``, ``N_perp``, ``x0``, ``u0`` are unknown to python-control.

    Raises
    ------
    InputError
        If ``sys`` is not a state-space system, is discrete-time, has ``D != 0``, or
        ``n_input`` is missing or out of range.

    Examples
    --------
    >>> import control
    >>> from hinfwalk.model import from_control
    >>> sys = control.ss([[0.0, 1.0], [-2.0, -0.1]], [[0.0, 0.0], [1.0, 0.5]],
    ...                  [[1.0, 0.0], [0.0, 1.0]], 0)
    >>> model = from_control(sys, n_input=1)
    >>> model.dims
    {'n_active': 2, 'n_input': 1, 'n_static': 1, 'n_output': 2}
    """
    control = python_control()
    if not isinstance(sys, control.StateSpace):
        raise InputError(
            f"from_control needs a control.StateSpace; got {type(sys).__name__} (convert a "
            "transfer function with control.ss(sys) first, knowing that its states are then "
            "a realization of python-control's choosing)"
        )
    if sys.dt not in (0, None):
        raise InputError(
            f"from_control needs a continuous-time system (dt = 0); this one has dt = {sys.dt}. "
            "Model (9) is continuous: convert it with control.d2c or build it in continuous time"
        )
    A, B, C, D = (np.array(getattr(sys, k), dtype=float) for k in ("A", "B", "C", "D"))
    if A.shape[0] == 0:
        raise InputError("from_control: the system has no states; model (9) needs A_r (n x n)")
    total = B.shape[1]
    if n_input is None:
        n_input = _infer_n_input(list(sys.input_labels))
        if n_input is None:
            raise InputError(
                f"from_control: give n_input, the number of actuated inputs u among the "
                f"system's {total} inputs [u; rho] (its input names are not u[..] then rho[..])"
            )
    if isinstance(n_input, bool) or int(n_input) != n_input or not 1 <= n_input < total:
        raise InputError(
            f"from_control: n_input must be an integer with 1 <= n_input < {total} (the inputs "
            f"are [u; rho] and both parts are needed); got {n_input!r}"
        )
    n_input = int(n_input)
    if np.any(D != 0):
        raise InputError(
            f"from_control: the system has a feed-through D (max |D| = {np.max(np.abs(D)):.3g}); "
            "model (9) has z = C r with D = 0"
        )
    return ConstrainedLinearModel(
        name=name if name is not None else (sys.name or "from-control"),
        A_r=A,
        B=B[:, :n_input],
        A_rho=B[:, n_input:],
        C=C,
        uncertainty=uncertainty,
        parameters={"source": "python-control"},
    )
