"""Gain schedules over poses: a certified design per grid point, interpolated on the
physical state, with a check at the centre of every cell (see docs/schedule.md).

* :func:`build_schedule` (``hinfwalk schedule``): the grid's designs, in-process or on a
  Dask cluster, written to a folder;
* :class:`GainSchedule`: ``GainSchedule.load("s").law(height=0.41, pitch=0.02)`` gives
  the :class:`PhysicalLaw` ``u = u0 + Kx [v - v0; q (-) q0]`` there;
* :func:`check_law`: what a law does on a model (stability, exact H-infinity norm,
  the sampled loop's spectral radius).
"""

from hinfwalk.schedule.build import build_schedule, check_midpoint, design_point
from hinfwalk.schedule.grid import parse_axis, parse_grid, point_model
from hinfwalk.schedule.law import GainSchedule, PhysicalLaw, check_law, point_law

__all__ = [
    "GainSchedule",
    "PhysicalLaw",
    "build_schedule",
    "check_law",
    "check_midpoint",
    "design_point",
    "parse_axis",
    "parse_grid",
    "point_law",
    "point_model",
]
