"""Result types of a synthesis: :class:`Controller` and its parts.

``controller.json`` is :meth:`Controller.to_dict` written as JSON. Its keys are a
contract other tools read: ``method``, ``K``, ``gamma``, ``alpha``, ``beta``,
``closed_loop`` (``A``, ``B``, ``C``, ``D``), ``certificate`` (``max_real_eig``,
``hinf_norm``, ``lmi_margin``, ``cond_P``, ...) and ``solver`` (``name``,
``status``, ``solve_time_s``, ``wall_time_s``, ``iterations``, ``n_variables``) and
``sampling`` (``null`` for a continuous design; for a design of the sampled loop
``rate_hz``, ``delay_samples``, ``K_u``, ``integral``; its certificate then has
``discrete`` with ``spectral_radius``, ``hinf_norm``, ``lmi_margin``).
Extend compatibly: add keys, never rename or remove.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hinfwalk._io import dumps, read_json, write_atomic
from hinfwalk.errors import ModelFormatError
from hinfwalk.lti.statespace import StateSpace


def json_safe(value: Any) -> Any:
    """Make a value JSON-serialisable (arrays to lists, non-finite floats to strings)."""
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return "inf" if value > 0 else ("-inf" if value < 0 else "nan")
    return value


#: The former name of :func:`json_safe`.
_clean = json_safe


def _num(value: Any) -> float:
    if isinstance(value, str):
        return float(value)
    return float(value)


@dataclass(frozen=True)
class SolverInfo:
    """What the SDP solver did.

    ``n_variables`` is CVXPY's count of scalar decision variables (Table 2 of the
    paper). ``tried`` lists every solver attempted in order; ``name`` is the one
    whose answer was used.
    """

    name: str
    status: str
    solve_time_s: float
    wall_time_s: float
    iterations: int | None
    n_variables: int
    tried: list[str] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    n_solves: int = 1


@dataclass(frozen=True)
class Certificate:
    """A-posteriori evidence computed on the returned gain.

    Attributes
    ----------
    max_real_eig : float
        Largest real part of the closed loop's eigenvalues (must be < 0).
    hinf_norm : float
        Exact H-infinity norm rho -> z of the nominal closed loop (Hamiltonian bisection).
    lmi_margin : float
        Largest eigenvalue of the synthesis LMI evaluated at the returned (P, U, gamma)
        (must be < 0; more negative is a wider margin).
    cond_P : float
        Condition number of the Lyapunov matrix P.
    gamma : float
        The design's bound, repeated here for convenience.
    valid : bool
        Whether every check passed.
    extra : dict
        Further checks (achieved gain norm, worst torque, sampled-data results, ...).
    """

    max_real_eig: float
    hinf_norm: float
    lmi_margin: float
    cond_P: float
    gamma: float
    valid: bool
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Controller:
    """A synthesized gain with its evidence.

    ``u = u0 + K r`` for state-feedback methods; for ``"observer"`` the closed loop
    includes the observer's states, and ``extra`` holds the observer gains.
    """

    method: str
    K: np.ndarray
    gamma: float
    alpha: float | None
    beta: float | None
    closed_loop: StateSpace
    certificate: Certificate
    solver: SolverInfo
    model_name: str = ""
    options: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    #: The sampled law of a design for the sampled loop (``None`` for a continuous one):
    #: ``rate_hz``, ``delay_samples``, ``K_u`` and ``integral`` (``{"K_i", "rows"}`` or
    #: ``None``); see :mod:`hinfwalk.design.discrete`. ``closed_loop`` is then the
    #: discrete loop on ``xi = [r; u; zeta]``.
    sampling: dict | None = None
    #: The native solver's final iterate (:class:`~hinfwalk.design.backends.native.NativeResult`)
    #: of a continuous hinf / robust design solved natively, else ``None``; it warm-starts a
    #: later design (``design(..., warm_start=ctrl)``). Kept in memory only: not part of
    #: controller.json.
    native_solution: Any = field(default=None, repr=False, compare=False)

    def to_control(self, model=None):
        """The closed loop ``rho -> z`` as a python-control ``StateSpace``.

        Continuous for a continuous design; discrete with ``dt = 1 / rate_hz`` for a
        sampled-data controller (pass its ``model`` unless the ``sampling`` entry stores
        the loop). See :func:`hinfwalk.interop.controller_to_control`.
        """
        from hinfwalk.interop import controller_to_control

        return controller_to_control(self, model)

    def to_dict(self) -> dict[str, Any]:
        cert = asdict(self.certificate)
        cert.update(cert.pop("extra"))
        return json_safe(
            {
                "format": "hinfwalk.controller",
                "format_version": 1,
                "method": self.method,
                "model_name": self.model_name,
                "K": np.asarray(self.K),
                "gamma": self.gamma,
                "alpha": self.alpha,
                "beta": self.beta,
                "options": self.options,
                "closed_loop": self.closed_loop.to_dict(),
                "certificate": cert,
                "solver": asdict(self.solver),
                "extra": self.extra,
                "sampling": self.sampling,
            }
        )

    @classmethod
    def from_dict(cls, d: dict, source: str = "controller") -> Controller:
        try:
            cert = dict(d["certificate"])
            base = {
                k: cert.pop(k)
                for k in ("max_real_eig", "hinf_norm", "lmi_margin", "cond_P", "gamma", "valid")
                if k in cert
            }
            certificate = Certificate(
                max_real_eig=_num(base["max_real_eig"]),
                hinf_norm=_num(base["hinf_norm"]),
                lmi_margin=_num(base.get("lmi_margin", "nan")),
                cond_P=_num(base.get("cond_P", "nan")),
                gamma=_num(base.get("gamma", d["gamma"])),
                valid=bool(base.get("valid", True)),
                extra=cert,
            )
            s = d["solver"]
            solver = SolverInfo(**s)
            return cls(
                method=d["method"],
                K=np.asarray(d["K"], dtype=float),
                gamma=_num(d["gamma"]),
                alpha=d.get("alpha"),
                beta=d.get("beta"),
                closed_loop=StateSpace.from_dict(d["closed_loop"]),
                certificate=certificate,
                solver=solver,
                model_name=d.get("model_name", ""),
                options=d.get("options", {}),
                extra=d.get("extra", {}),
                sampling=_sampling(d.get("sampling"), source),
            )
        except KeyError as exc:
            raise ModelFormatError(f"{source}: required field {exc} is missing") from None
        except (TypeError, ValueError) as exc:
            raise ModelFormatError(f"{source}: malformed controller file: {exc}") from None


def _sampling(value: Any, source: str) -> dict | None:
    """Validate the ``"sampling"`` entry of controller.json (``None`` when absent)."""
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ModelFormatError(f"{source}: 'sampling' must be an object or null")
    for key in ("rate_hz", "delay_samples", "K_u"):
        if key not in value:
            raise ModelFormatError(f"{source}: sampling.{key} is missing")
    out = dict(value)
    out["rate_hz"] = _num(value["rate_hz"])
    if not (math.isfinite(out["rate_hz"]) and out["rate_hz"] > 0):
        raise ModelFormatError(f"{source}: sampling.rate_hz must be positive")
    if value["delay_samples"] != 1:
        raise ModelFormatError(f"{source}: sampling.delay_samples must be 1 (the sampled law "
                               f"computes u[k+1] from r[k]); got {value['delay_samples']}")
    integ = value.get("integral")
    if integ is not None and (not isinstance(integ, dict) or "K_i" not in integ
                              or "rows" not in integ):
        raise ModelFormatError(f"{source}: sampling.integral must be null or {{K_i, rows}}")
    return out


def save_controller(ctrl: Controller, path: str | Path) -> Path:
    """Write ``controller.json`` atomically."""
    return write_atomic(path, dumps(ctrl.to_dict()))


def load_controller(path: str | Path) -> Controller:
    """Read ``controller.json``."""
    path = Path(path)
    if path.is_dir():
        path = path / "controller.json"
    data = read_json(path, "controller file", ModelFormatError)
    return Controller.from_dict(data, source=str(path))
