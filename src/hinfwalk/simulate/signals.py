"""Disturbance signals of Section 5.2 of the paper and the RMS norm of Section 2.

The paper adds a scalar signal ``d(t)`` "to the input channels ... while keeping
intact the static states" (Figs. 5-8):

* ``"none"``   : ``d(t) = 0``;
* ``"sines"``  : ``d(t) = 0.1 sin t + 0.1 sin 2t`` (almost periodic, Figs. 5-6);
* ``"square"`` : ``d(t) = 0.1 sign(sin(sin 0.2 t))`` (Figs. 7-8). Because
  ``|sin 0.2t| <= 1 < pi``, ``sin(sin 0.2t)`` has the sign of ``sin 0.2t``: this is a
  square wave of amplitude 0.1 and period ``2 pi / 0.2 = 10 pi ~ 31.4 s`` that
  switches at ``t = 5 pi k``.

How the scalar enters the 8 static-state channels is a choice the paper does not
spell out; :func:`disturbance_direction` offers two: ``"rho"`` (the default,
``w(t) = rho + d(t) rho / ||rho||``: the foot offset itself oscillates along its
physical direction) and ``"ones"`` (``w(t) = rho + d(t) 1``: the scalar is added to
every channel, as NumPy broadcasting would do).

The RMS norm of an almost periodic signal (Section 2 of the paper) is
``||f||_M = lim_{T->inf} ( (1/2T) int_{-T}^{T} f(t)^T f(t) dt )^{1/2}``; on a
simulated record :func:`rms_norm` evaluates its finite-window version with the
trapezoidal rule.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import trapezoid

from hinfwalk.errors import InputError

__all__ = [
    "Disturbance",
    "DISTURBANCES",
    "get_disturbance",
    "zero_signal",
    "sines_signal",
    "square_signal",
    "disturbance_direction",
    "rms_norm",
]


def zero_signal(t: np.ndarray | float) -> np.ndarray:
    """``d(t) = 0``."""
    return np.zeros_like(np.asarray(t, dtype=float))


def sines_signal(t: np.ndarray | float) -> np.ndarray:
    """``d(t) = 0.1 sin t + 0.1 sin 2t`` (Fig. 5 of the paper)."""
    t = np.asarray(t, dtype=float)
    return 0.1 * np.sin(t) + 0.1 * np.sin(2.0 * t)


def square_signal(t: np.ndarray | float) -> np.ndarray:
    """``d(t) = 0.1 sign(sin(sin 0.2 t))`` (Fig. 7 of the paper): a square wave of period 10 pi."""
    t = np.asarray(t, dtype=float)
    return 0.1 * np.sign(np.sin(np.sin(0.2 * t)))


@dataclass(frozen=True)
class Disturbance:
    """A named scalar disturbance ``d(t)``.

    Attributes
    ----------
    name : str
        Short name (``"none"``, ``"sines"``, ``"square"``).
    formula : str
        The formula as text (for reports and figure titles).
    fun : callable
        Vectorized ``d(t)``.
    period : float or None
        A period of the signal (``None`` for the constant zero signal); the RMS
        window of a measurement is chosen as a whole number of periods.
    smooth : bool
        Whether the signal is continuous (a first-order hold then integrates it
        to second order); the square wave is not.
    """

    name: str
    formula: str
    fun: Callable[[np.ndarray], np.ndarray]
    period: float | None
    smooth: bool

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        return self.fun(t)


DISTURBANCES: dict[str, Disturbance] = {
    "none": Disturbance("none", "d(t) = 0", zero_signal, None, True),
    "sines": Disturbance("sines", "d(t) = 0.1 sin t + 0.1 sin 2t", sines_signal, 2 * np.pi, True),
    "square": Disturbance(
        "square", "d(t) = 0.1 sign(sin(sin 0.2t))", square_signal, 2 * np.pi / 0.2, False
    ),
}


def get_disturbance(name: str | Disturbance) -> Disturbance:
    """Look up a disturbance by name (``"none"``, ``"sines"``, ``"square"``).

    Raises
    ------
    InputError
        For an unknown name.
    """
    if isinstance(name, Disturbance):
        return name
    try:
        return DISTURBANCES[name]
    except KeyError:
        raise InputError(
            f"unknown disturbance {name!r}; choose one of {sorted(DISTURBANCES)}"
        ) from None


def disturbance_direction(rho: np.ndarray, mode: str = "rho") -> np.ndarray:
    """The vector along which the scalar ``d(t)`` enters the static-state channels.

    Parameters
    ----------
    rho : array (s,)
        The constant static state.
    mode : {"rho", "ones"}
        ``"rho"``: ``rho / ||rho||`` (the foot offset oscillates along itself; the
        default); ``"ones"``: the all-ones vector (``d(t)`` added to every channel).

    Returns
    -------
    ndarray (s,)
    """
    rho = np.asarray(rho, dtype=float).ravel()
    if mode == "rho":
        nrm = float(np.linalg.norm(rho))
        if nrm == 0.0:
            raise InputError("disturbance direction 'rho' needs a nonzero rho; use mode='ones'")
        return rho / nrm
    if mode == "ones":
        return np.ones_like(rho)
    raise InputError(f"unknown disturbance direction {mode!r}; choose 'rho' or 'ones'")


def rms_norm(t: np.ndarray, f: np.ndarray, t_start: float | None = None) -> float:
    """Finite-window RMS norm ``( (1/T) int f^T f dt )^{1/2}`` over ``[t_start, t_end]``.

    Parameters
    ----------
    t : array (T,)
        Increasing sample times.
    f : array (T,) or (T, k)
        Samples of the signal.
    t_start : float, optional
        Start of the window (default: ``t[0]``).

    Returns
    -------
    float
    """
    t = np.asarray(t, dtype=float).ravel()
    f = np.asarray(f, dtype=float)
    if f.ndim == 1:
        f = f[:, None]
    if f.shape[0] != t.shape[0]:
        raise InputError(f"rms_norm: {t.shape[0]} times but {f.shape[0]} samples")
    if t_start is not None:
        keep = t >= t_start - 1e-12
        t, f = t[keep], f[keep]
    if t.size < 2 or t[-1] <= t[0]:
        raise InputError("rms_norm needs a window with at least two distinct times")
    sq = np.sum(f * f, axis=1)
    return float(np.sqrt(trapezoid(sq, t) / (t[-1] - t[0])))
