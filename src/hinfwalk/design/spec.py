"""The options of an H-infinity design as data: one frozen dataclass per concern.

A design of problem (14) / (21) (continuous) or of the sampled loop (D6) / (D7) is the
plant and a :class:`DesignSpec`:

* :class:`Weights`: the method's own settings ``alpha``, ``beta``, ``objective``;
* :class:`Bounds`: ``max_gain``, ``max_torque``, ``max_cond``, ``p_max``,
  ``ellipsoid_points``, ``max_pole``, ``eta_min``, ``min_decay``;
* :class:`Sampling`: ``rate``, ``delay_samples``, ``integral`` (``None``: continuous);
* :class:`SolveOptions`: ``solver``, ``tol``, ``margin``, ``scale``, ``warm``;
* :class:`CertificateOptions`: ``rtol``, ``robust_samples``.

The two other methods have theirs: :class:`ObserverOptions` (the observer-based
baseline, :func:`hinfwalk.design.observer.design_observer`) and :class:`ClqrOptions`
(CLQR and DLQR); each also checks its values when made, and its field names are the
names of the options that method takes (:meth:`ObserverOptions.from_options`,
:meth:`ClqrOptions.names`).

Each part checks its values once, when it is made (``__post_init__``), with the messages
of :func:`hinfwalk.design.checks.positive`. The field names are the option names:
``design(model, max_gain=500.0, margin=1e-8)`` puts each keyword into the part that has
a field of that name (:meth:`DesignSpec.from_options`), and the names a design accepts
are read from the fields' metadata (:func:`option_names`), so there is one list of them.
A retry or a diagnosis is a :func:`dataclasses.replace` of one part.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hinfwalk.design.certificate import DEFAULT_RTOL
from hinfwalk.design.checks import positive
from hinfwalk.errors import InputError

__all__ = [
    "Bounds",
    "CertificateOptions",
    "ClqrOptions",
    "DesignSpec",
    "ObserverOptions",
    "PARTS",
    "Sampling",
    "SolveOptions",
    "Weights",
    "option_names",
]

#: Margin of the strict inequalities in scaled coordinates (``LMI <= -margin I``, ...).
DEFAULT_MARGIN = 1e-8
#: Where a gain bound binds, the returned ``||K||_2`` reaches this fraction of it.
DEFAULT_GAIN_FILL = 0.9
#: Default control rate of the sampled designs [Hz].
DEFAULT_RATE = 1000.0
#: Margin of the observer-based design's strict inequalities (scaled coordinates).
OBSERVER_MARGIN = 1e-7

_BOTH = ("continuous", "sampled")


def _opt(default: Any, designs: Sequence[str] = _BOTH, *, keyword: bool = False,
         doc: str = "") -> Any:
    """A field with its default, the designs it applies to, and whether ``design()``
    names it as a parameter (``keyword``) or takes it through ``**options``."""
    return field(default=default, metadata={"designs": tuple(designs), "keyword": keyword,
                                            "doc": doc})


@dataclass(frozen=True)
class Weights:
    """The method's own settings: the weights of ``alpha gamma + beta tr(U^T U) - eta``."""

    alpha: float = _opt(1.0, keyword=True, doc="weight of gamma (attenuation)")
    beta: float = _opt(1e-3, keyword=True, doc="weight of tr(U^T U) (gain regularization)")
    objective: str = _opt("paper", doc="'paper' (the weighted objective) or 'gamma' alone")

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha", positive(self.alpha, "alpha"))
        object.__setattr__(self, "beta", positive(self.beta, "beta", allow_zero=True))
        if self.objective not in ("paper", "gamma"):
            raise InputError(f"objective must be 'paper' or 'gamma', got {self.objective!r}")


@dataclass(frozen=True, eq=False)
class Bounds:
    """The bounds stated as constraints of the SDP (``docs/design.md``, B1-B5; (D8))."""

    max_gain: float | None = _opt(None, keyword=True, doc="||K||_2 <= max_gain (B1)")
    max_torque: np.ndarray | None = _opt(
        None, keyword=True, doc="|(K r)_i| <= max_torque_i over the ellipsoid (B2)")
    max_cond: float | None = _opt(None, doc="cond(P) <= max_cond (B3)")
    p_max: float | None = _opt(None, ("continuous",), doc="P <= p_max I")
    ellipsoid_points: np.ndarray | None = _opt(
        None, ("continuous",), doc="states the torque ellipsoid must contain (B4)")
    max_pole: float | None = _opt(None, ("continuous",), doc="|lambda| <= max_pole (B5)")
    eta_min: float = _opt(0.0, ("continuous",), doc="floor on eta (scaled coordinates)")
    min_decay: float | None = _opt(None, ("sampled",), doc="decay rate of the loop (D8)")
    gain_fill: float | None = _opt(
        DEFAULT_GAIN_FILL, doc="where max_gain binds, ||K||_2 >= gain_fill max_gain (outer "
        "bisection on the LMI's bound); None: the LMI's bound alone")

    def __post_init__(self) -> None:
        if self.gain_fill is not None:
            gf = positive(self.gain_fill, "gain_fill")
            if gf > 1:
                raise InputError(f"gain_fill must lie in (0, 1], got {gf}")
            object.__setattr__(self, "gain_fill", gf)
        for name in ("max_gain", "p_max", "max_pole", "min_decay"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, positive(getattr(self, name), name))
        if self.max_cond is not None:
            object.__setattr__(self, "max_cond", positive(self.max_cond, "max_cond"))
            if self.max_cond < 1:
                raise InputError(f"max_cond must be >= 1, got {self.max_cond}")
        object.__setattr__(self, "eta_min", positive(self.eta_min, "eta_min", allow_zero=True))

    def for_model(self, n: int, m: int) -> Bounds:
        """The bounds checked against a model with ``n`` active states and ``m`` inputs:
        ``max_torque`` as one value per joint, ``ellipsoid_points`` as rows of length n."""
        out = self
        if self.max_torque is not None:
            arr = np.atleast_1d(np.asarray(self.max_torque, dtype=float))
            if arr.size == 1:
                arr = np.full(m, float(arr[0]))
            if arr.shape != (m,):
                raise InputError(
                    f"max_torque must be one value or one per joint ({m}); got {arr.size} values"
                )
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise InputError(f"max_torque must be positive and finite, got {arr.tolist()}")
            out = dataclasses.replace(out, max_torque=arr)
        if self.ellipsoid_points is not None:
            pts = np.atleast_2d(np.asarray(self.ellipsoid_points, dtype=float))
            if pts.shape[1] != n or not np.all(np.isfinite(pts)):
                raise InputError(
                    f"ellipsoid_points must be finite rows of length {n}; got shape {pts.shape}"
                )
            out = dataclasses.replace(out, ellipsoid_points=pts)
        return out

    def stated(self, m: int) -> dict[str, Any]:
        """The bounds that are set, as the controller's ``options`` record them."""
        out: dict[str, Any] = {}
        if self.max_gain is not None:
            out["max_gain"] = float(self.max_gain)
        if self.max_torque is not None:
            out["max_torque"] = np.broadcast_to(np.asarray(self.max_torque, dtype=float),
                                                (m,)).tolist()
        if self.max_cond is not None:
            out["max_cond"] = float(self.max_cond)
        if self.p_max is not None:
            out["p_max"] = float(self.p_max)
        if self.ellipsoid_points is not None:
            out["ellipsoid_points"] = np.atleast_2d(self.ellipsoid_points).shape[0]
        if self.max_pole is not None:
            out["max_pole"] = float(self.max_pole)
        return out


@dataclass(frozen=True)
class Sampling:
    """The loop the law runs in: ZOH at ``rate`` Hz, one sample of delay."""

    rate: float = _opt(DEFAULT_RATE, ("sampled",), keyword=True, doc="control rate [Hz]")
    delay_samples: int = _opt(1, ("sampled",), keyword=True,
                              doc="samples of computation delay (design() fixes one)")
    integral: bool = _opt(False, ("sampled",), keyword=True,
                          doc="integral action on the position rows of r (D3)")

    def __post_init__(self) -> None:
        object.__setattr__(self, "rate", positive(self.rate, "rate"))
        if self.delay_samples != 1:
            raise InputError(f"the sampled design is stated for one sample of delay; got "
                             f"delay_samples = {self.delay_samples!r}")
        object.__setattr__(self, "integral", bool(self.integral))


@dataclass(frozen=True, eq=False)
class SolveOptions:
    """How the SDP is solved (not what it states)."""

    solver: str | Sequence[str] | None = _opt(None, keyword=True,
                                              doc="solver name or list tried in order")
    tol: float | None = _opt(None, keyword=True, doc="solver tolerance (gap, feasibility)")
    margin: float = _opt(DEFAULT_MARGIN, doc="margin of the strict inequalities (scaled)")
    scale: bool = _opt(True, ("continuous",), doc="solve in the scaled coordinates")
    warm: Any = _opt(None, ("continuous",), keyword=True,
                     doc="an earlier native solution to start from")

    def __post_init__(self) -> None:
        if self.tol is not None:
            object.__setattr__(self, "tol", positive(self.tol, "tol"))
        object.__setattr__(self, "margin", positive(self.margin, "margin", allow_zero=True))


@dataclass(frozen=True)
class CertificateOptions:
    """What the certificate of the returned gain checks beyond stability and the norm."""

    rtol: float = _opt(1e-5, doc="tolerance of hinf_norm <= gamma (1 + rtol)")
    robust_samples: int = _opt(16, doc="uncertain realizations checked (robust)")

    def __post_init__(self) -> None:
        object.__setattr__(self, "rtol", positive(self.rtol, "rtol", allow_zero=True))
        n = self.robust_samples
        if isinstance(n, bool) or int(n) != n or n < 0:
            raise InputError(f"robust_samples must be an integer >= 0, got {n!r}")
        object.__setattr__(self, "robust_samples", int(n))


#: The parts of a spec, by the attribute of :class:`DesignSpec` that holds each.
PARTS: dict[str, type] = {"weights": Weights, "bounds": Bounds, "sampling": Sampling,
                          "solve": SolveOptions, "certificate": CertificateOptions}


def option_names(design: str = "continuous", *, keyword: bool | None = None) -> frozenset[str]:
    """The option names of a ``"continuous"`` or ``"sampled"`` design.

    ``keyword=True``: those ``design()`` names as parameters; ``False``: those it takes
    through ``**options``; ``None``: all.
    """
    return frozenset(
        f.name for cls in PARTS.values() for f in dataclasses.fields(cls)
        if design in f.metadata["designs"] and (keyword is None or f.metadata["keyword"] == keyword)
    )


@dataclass(frozen=True, eq=False)
class DesignSpec:
    """Everything an H-infinity design needs besides the plant.

    ``sampling`` is ``None`` for a continuous design (problems (14) / (21)) and a
    :class:`Sampling` for a design of the sampled loop ((D6) / (D7)).
    """

    robust: bool = False
    weights: Weights = field(default_factory=Weights)
    bounds: Bounds = field(default_factory=Bounds)
    solve: SolveOptions = field(default_factory=SolveOptions)
    certificate: CertificateOptions = field(default_factory=CertificateOptions)
    sampling: Sampling | None = None

    @property
    def kind(self) -> str:
        """``"sampled"`` or ``"continuous"``."""
        return "continuous" if self.sampling is None else "sampled"

    @property
    def method(self) -> str:
        return "robust" if self.robust else "hinf"

    @classmethod
    def from_options(cls, *, robust: bool = False, sampled: bool = False,
                     **options: Any) -> DesignSpec:
        """A spec from flat keywords, each put into the part with a field of its name.

        Raises
        ------
        InputError
            A name that is no option of this kind of design (the known ones listed), or a
            value a part rejects.
        """
        kind = "sampled" if sampled else "continuous"
        known = option_names(kind)
        unknown = set(options) - known
        if unknown:
            raise InputError(
                f"unknown option(s) {', '.join(sorted(unknown))} for the {kind} design; "
                f"known: {', '.join(sorted(known))}")
        parts: dict[str, Any] = {}
        for attr, part in PARTS.items():
            if attr == "sampling" and not sampled:
                continue
            names = {f.name for f in dataclasses.fields(part)}
            parts[attr] = part(**{k: v for k, v in options.items() if k in names})
        return cls(robust=bool(robust), **parts)

    @classmethod
    def of(cls, spec: DesignSpec | None, options: dict[str, Any], *,
           sampled: bool = False) -> DesignSpec:
        """``spec`` with ``options`` (flat keywords, ``robust`` among them) applied; a new
        spec from the options alone when ``spec`` is ``None``."""
        if spec is None:
            return cls.from_options(sampled=sampled, **options)
        opts = dict(options)
        if "robust" in opts:
            spec = dataclasses.replace(spec, robust=bool(opts.pop("robust")))
        return spec.replace(**opts) if opts else spec

    def replace(self, **changes: Any) -> DesignSpec:
        """A copy with options changed by name (each routed to its part, checked again)."""
        out = self
        for attr, part in PARTS.items():
            names = {f.name for f in dataclasses.fields(part)}
            mine = {k: v for k, v in changes.items() if k in names}
            if mine:
                cur = getattr(out, attr)
                if cur is None:
                    raise InputError(f"{', '.join(mine)}: options of the sampled design")
                out = dataclasses.replace(out, **{attr: dataclasses.replace(cur, **mine)})
        rest = set(changes) - {f.name for p in PARTS.values() for f in dataclasses.fields(p)}
        if rest:
            raise InputError(f"unknown option(s) {', '.join(sorted(rest))}")
        return out


def _unknown(options: Any, known: Sequence[str], what: str) -> None:
    unknown = set(options) - set(known)
    if unknown:
        raise InputError(
            f"unknown option(s) {', '.join(sorted(unknown))} for {what}; known: "
            f"{', '.join(sorted(known))}"
        )


@dataclass(frozen=True)
class ObserverOptions:
    """The options of the observer-based design (:func:`hinfwalk.design.observer.design_observer`,
    its ``**options``; docs/observer.md).

    Attributes
    ----------
    tol : float or None
        Solver tolerance.
    decay_rate : float
        Guaranteed decay rate of the closed loop with the observer [rad/s] (0: none).
    max_cond : float or None
        ``cond(P), cond(X) <= max_cond`` (None: none).
    compensation : str
        ``"pinv"`` (``K_w = -B^+ A_w``) or ``"design"`` (``K_w`` a decision variable).
    margin : float
        Margin of the strict inequalities (scaled).
    rtol : float
        Certificate tolerance.
    scale : bool
        Solve in the scaled coordinates.
    feedback : str
        ``"estimate"`` (``u = K r_hat + K_rho rho_hat``) or ``"measured"`` (``u = K y +
        K_rho rho_hat``, LMI (O5)).
    balance : bool
        Balance ``A_r`` in the scaling.
    grid_warm_start : bool
        Warm-start each grid point's native solve from the previous point's.
    grid_workers : int or str
        ``1``, ``2`` or ``"auto"``: warm-start chains run in parallel.
    """

    tol: float | None = None
    decay_rate: float = 1.0
    max_cond: float | None = 1e4
    compensation: str = "pinv"
    margin: float = OBSERVER_MARGIN
    rtol: float = DEFAULT_RTOL
    scale: bool = True
    feedback: str = "estimate"
    balance: bool = False
    grid_warm_start: bool = True
    grid_workers: Any = "auto"

    def __post_init__(self) -> None:
        object.__setattr__(self, "decay_rate",
                           positive(self.decay_rate, "decay_rate", allow_zero=True))
        if self.max_cond is not None:
            mc = positive(self.max_cond, "max_cond")
            if mc < 1:
                raise InputError(f"max_cond must be >= 1, got {mc}")
            object.__setattr__(self, "max_cond", mc)
        if self.compensation not in ("pinv", "design"):
            raise InputError(
                f"compensation must be 'pinv' or 'design', got {self.compensation!r}")
        object.__setattr__(self, "margin", positive(self.margin, "margin"))
        object.__setattr__(self, "rtol", positive(self.rtol, "rtol"))
        if self.feedback not in ("estimate", "measured"):
            raise InputError(f"feedback must be 'estimate' or 'measured', got {self.feedback!r}")
        for name in ("scale", "balance", "grid_warm_start"):
            object.__setattr__(self, name, bool(getattr(self, name)))
        w = self.grid_workers
        if w != "auto" and (isinstance(w, bool) or w not in (1, 2)):
            raise InputError(f"grid_workers must be 1, 2 or 'auto', got {w!r}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The option names of the observer-based design."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_options(cls, **options: Any) -> ObserverOptions:
        """The options from flat keywords (an unknown name raises :class:`InputError`)."""
        _unknown(options, cls.names(), "method 'observer'")
        return cls(**options)


@dataclass(frozen=True)
class ClqrOptions:
    """The options of CLQR and DLQR (:func:`hinfwalk.design.clqr.design_clqr`,
    :func:`~hinfwalk.design.clqr.design_dlqr`) besides their weights ``Q``, ``R``.

    Attributes
    ----------
    rtol : float
        Certificate tolerance.
    q_integral : float or None
        Weight of the integral states (DLQR with integral action; None: ``Q``'s largest
        entry).
    """

    rtol: float = DEFAULT_RTOL
    q_integral: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "rtol", positive(self.rtol, "rtol", allow_zero=True))
        if self.q_integral is not None:
            object.__setattr__(self, "q_integral",
                               positive(self.q_integral, "q_integral", allow_zero=True))

    @classmethod
    def names(cls, sampled: bool = False) -> tuple[str, ...]:
        """The option names of CLQR (``sampled``: of DLQR, with ``q_integral``)."""
        return ("rtol", "q_integral") if sampled else ("rtol",)

    @classmethod
    def from_options(cls, *, sampled: bool = False, **options: Any) -> ClqrOptions:
        """The options from flat keywords (an unknown name raises :class:`InputError`)."""
        _unknown(options, cls.names(sampled), "clqr")
        return cls(**options)

    def keywords(self, sampled: bool = False) -> dict[str, Any]:
        """The keywords of ``design_clqr`` (``sampled``: ``design_dlqr``)."""
        return {k: getattr(self, k) for k in self.names(sampled)}
