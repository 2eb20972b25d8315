"""The design families of the trade-off fronts, their knobs and the settings of a run
(:mod:`hinfwalk.experiments.fronts`)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from hinfwalk.errors import InputError

__all__ = ["FAMILIES", "FIGURE", "Family", "FrontSettings", "family_design"]

#: File name of the fronts' figure.
FIGURE = "fig17_tradeoff_fronts.png"


@dataclasses.dataclass(frozen=True)
class Family:
    """One design family and its knob.

    Attributes
    ----------
    name, label : str
        Key and legend text.
    method : str
        Method of :func:`hinfwalk.design`.
    integral : bool
        Integral action (D3) (or, for the observer, its estimate of ``rho``: both remove
        the constant offset's error).
    knob : str
        Name of the swept setting.
    low, high : float
        Knob range; ``points`` values are spread geometrically over it.
    """

    name: str
    label: str
    method: str
    integral: bool
    knob: str
    low: float
    high: float

    def values(self, points: int) -> list[float]:
        """The knob's ``points`` values, geometrically spaced from :attr:`low` to :attr:`high`."""
        if points < 1:
            raise InputError(f"points must be >= 1, got {points}")
        if points == 1:
            return [float(math.sqrt(self.low * self.high))]
        return [float(v) for v in np.geomspace(self.low, self.high, int(points))]


#: The families of the fronts (a DLQR weight above ~1e7 makes the loop's fastest mode
#: faster than the rate can follow; a gain bound below ~400 leaves the robust LMI (D7)
#: infeasible on the flat quadruped).
FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("dlqr", "DLQR", "clqr", False, "Q scale", 2e2, 2e6),
    Family("dlqr_integral", "DLQR + integral", "clqr", True, "Q scale", 2e2, 2e6),
    Family("hinf", "H-inf (min gamma)", "hinf", False, "max_gain", 150.0, 1000.0),
    Family("robust", "robust H-inf", "robust", False, "max_gain", 400.0, 1000.0),
    Family("robust_integral", "robust H-inf + integral", "robust", True, "max_gain", 400.0,
           1000.0),
    Family("observer", "observer-based (continuous, run sampled)", "observer", True, "alpha",
           0.01, 100.0),
)}


@dataclasses.dataclass(frozen=True)
class FrontSettings:
    """Every choice of a fronts run.

    Attributes
    ----------
    points : int
        Points per family (its knob's values: :meth:`Family.values`).
    families : tuple of str
        Keys of :data:`FAMILIES`.
    rate : float
        Control rate [Hz]; one sample of delay.
    torque_limit : float or None
        Motor saturation [N m] of the engine runs.
    engines : tuple of str
        Robot engines run on :attr:`engine_points` points per family.
    engine_points : int
        Points per family run on the engines (the lowest and highest effort first, then
        spread between); 0: none. The engine fronts are compared at matched effort only
        with :data:`~hinfwalk.experiments.fronts_compare.MIN_ENGINE_POINTS` or more.
    worst_case_points : int
        Points per family whose worst case over the uncertainty set is bracketed.
    quick : bool
        The engines' short horizons.
    solver : str or None
        SDP solver of the H-infinity designs (``None``: the library's order).
    seed : int
        Seed of the worst-case search.
    ranges : dict or None
        Family name -> ``(low, high)`` of its knob, replacing the family's own range.
    engine_families : tuple of str or None
        The families with engine points (``None``: every family).
    """

    points: int = 5
    families: tuple[str, ...] = tuple(FAMILIES)
    rate: float = 1000.0
    torque_limit: float | None = 50.0
    engines: tuple[str, ...] = ("nonlinear", "mujoco")
    engine_points: int = 3
    worst_case_points: int = 2
    quick: bool = False
    solver: str | None = None
    seed: int = 0
    ranges: dict[str, tuple[float, float]] | None = None
    engine_families: tuple[str, ...] | None = None

    def family(self, name: str) -> Family:
        """The family ``name`` with its knob range from :attr:`ranges` where given."""
        fam = FAMILIES[name]
        if self.ranges and name in self.ranges:
            lo, hi = self.ranges[name]
            fam = dataclasses.replace(fam, low=float(lo), high=float(hi))
        return fam

    @classmethod
    def make(cls, *, quick: bool = False, **kw: Any) -> FrontSettings:
        """The defaults of a full or a ``quick`` run (2 points per family in the feasible
        part of each range, engines on one point of the H-inf and the DLQR family only --
        fewer than :data:`~hinfwalk.experiments.fronts_compare.MIN_ENGINE_POINTS`, so no
        verdict rests on them in either case: they check that the engine path runs --, no
        worst case), overridden by ``kw``."""
        base: dict[str, Any] = {"quick": quick}
        if quick:
            base.update(points=2, engine_points=1, worst_case_points=0,
                        engine_families=("hinf", "dlqr"),
                        ranges={"hinf": (250.0, 1000.0), "robust": (500.0, 1000.0),
                                "robust_integral": (500.0, 1000.0)})
        base.update(kw)
        return cls(**base)


# ------------------------------------------------------------------------------ designs
def family_design(model, family: Family, value: float, *, rate: float = 1000.0,
                  solver: str | None = None):
    """The design of ``family`` at knob ``value`` through :func:`hinfwalk.design`."""
    from hinfwalk.design import design

    kw: dict[str, Any] = {} if solver is None or family.method == "clqr" else {"solver": solver}
    if family.method == "clqr":
        return design(model, "clqr", discrete=True, rate=rate, integral=family.integral,
                      Q=float(value) * np.eye(model.n_active))
    if family.method == "observer":
        return design(model, "observer", alpha=float(value), rate=rate, **kw)
    extra = {"objective": "gamma"} if family.method == "hinf" else {}
    # gain_fill=None: the LMI's own bound, no outer bisection (the front's abscissa is the
    # measured ||K||_2, not the bound)
    return design(model, family.method, discrete=True, rate=rate, integral=family.integral,
                  max_gain=float(value), gain_fill=None, **extra, **kw)
