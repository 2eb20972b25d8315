"""Measured RMS gains of Section 5.2: simulated responses beside the H-infinity bound.

:func:`rms_gain_study` measures ``||z||_M / ||w||_M`` (Section 2) on the simulated
responses of a closed loop to the almost periodic inputs of Section 5.2, beside the
exact H-infinity norm and the design's bound ``gamma``, which it must stay under.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hinfwalk.lti.norms import hinf_norm
from hinfwalk.lti.statespace import StateSpace, settling_time
from hinfwalk.simulate.linear import rms_gain
from hinfwalk.simulate.signals import disturbance_direction, get_disturbance

__all__ = ["rms_gain_study"]


def rms_gain_study(
    system: StateSpace,
    rho: np.ndarray,
    *,
    gamma: float | None = None,
    disturbances: Sequence[str] = ("sines", "square"),
    direction: str = "rho",
    periods: int = 6,
    dt: float = 1e-3,
) -> list[dict[str, Any]]:
    """Measured ``||z||_M / ||w||_M`` on simulated responses, beside the H-infinity bound.

    For each almost periodic ``d(t)`` two inputs are measured, from rest, over a
    window of whole periods after the transients: ``w = d(t) e`` (the disturbance
    alone) and ``w = rho + d(t) e`` (on top of the static states, as in Figs. 5-8).
    The ratio of RMS norms of a stable LTI system never exceeds its H-infinity
    norm (Section 2), so ``gain <= hinf_norm <= gamma``.

    Parameters
    ----------
    system : StateSpace
        Closed loop ``w -> z``.
    rho : array (s,)
    gamma : float, optional
        The design's bound, reported beside the exact norm.
    disturbances : sequence of str
        Names in :data:`hinfwalk.simulate.signals.DISTURBANCES` (periodic ones).
    direction : {"rho", "ones"}
    periods : int
        Number of whole periods in the measuring window.
    dt : float
        Grid step [s].

    Returns
    -------
    list of dict
        ``disturbance``, ``input`` (``"d"`` or ``"rho+d"``), ``rms_z``, ``rms_w``,
        ``gain``, ``hinf_norm``, ``gamma``, ``below_bound`` (gain <= exact norm within
        1e-6 relative), ``window``.
    """
    rho = np.asarray(rho, dtype=float).ravel()
    e = disturbance_direction(rho, direction)
    norm = hinf_norm(system.A, system.B, system.C, system.D)
    ts = settling_time(system, 1e-9)
    rows = []
    for name in disturbances:
        dist = get_disturbance(name)
        if dist.period is None:
            continue
        t_start = math.ceil(min(ts, 300.0) / dist.period) * dist.period
        t_end = t_start + periods * dist.period
        for label, base in (("d", np.zeros_like(rho)), ("rho+d", rho)):
            def w_fun(t, base=base, dist=dist):
                return base[None, :] + dist(t)[:, None] * e[None, :]
            hold = "foh" if dist.smooth else "zoh"
            # the square wave's switches fall on the grid only approximately: the ZOH
            # error of one step per switch is O(dt / period) in the RMS norms
            m = rms_gain(system, w_fun, t_final=t_end, dt=dt, t_start=t_start, hold=hold)
            rows.append({
                "disturbance": name,
                "input": label,
                "rms_z": m["rms_z"],
                "rms_w": m["rms_w"],
                "gain": m["gain"],
                "hinf_norm": norm,
                "gamma": None if gamma is None else float(gamma),
                "below_bound": bool(m["gain"] <= norm * (1 + 1e-6) + 1e-15),
                "window": m["window"],
            })
    return rows
