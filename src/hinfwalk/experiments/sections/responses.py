"""Figs. 3-8: every design's response to ``rho`` alone and with each disturbance."""

from __future__ import annotations

from typing import Any

from hinfwalk.experiments.sections.settings import Settings, Setup
from hinfwalk.simulate.linear import closed_loop_of, simulate
from hinfwalk.simulate.signals import DISTURBANCES

__all__ = ["responses"]


def responses(setup_: Setup, designs: dict, settings: Settings) -> dict[str, dict[str, Any]]:
    """Figs. 3-8: every design's response to ``rho`` alone and with each disturbance.

    Returns
    -------
    dict
        name -> disturbance -> ``{"t", "z", "w", "d" (arrays), "summary" (dict),
        "label", "formula"}``.
    """
    out: dict[str, dict[str, Any]] = {}
    for name, entry in designs.items():
        ctrl = entry.get("controller")
        if ctrl is None:
            continue
        system = closed_loop_of(ctrl, setup_.model)
        out[name] = {}
        for dname, dist in DISTURBANCES.items():
            if settings.quick and dname != "none" and name not in ("proposed", "clqr"):
                continue  # quick: the disturbed runs of the figures only
            res = simulate(system, setup_.rho, disturbance=dname, direction=settings.direction,
                           x0=setup_.r0, t_final=20.0 if dname == "none" else 60.0,
                           dt=settings.dt)
            out[name][dname] = {
                "t": res.t, "z": res.z, "w": res.w, "d": res.d,
                "summary": res.summary(), "label": entry["label"], "formula": dist.formula,
            }
    return out

