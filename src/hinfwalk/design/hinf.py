"""The continuous designs' SDP core under the name the design API has always had.

Stated in :mod:`hinfwalk.design.continuous` (``problem``, ``solve``, ``certificate``,
``design``), the mirror of :mod:`hinfwalk.design.sampled`.
"""

from hinfwalk.design.continuous.certificate import certify_brl
from hinfwalk.design.continuous.design import brl_controller, design_hinf
from hinfwalk.design.continuous.solve import (
    BRL_TOL,
    COND_WARN,
    DEFAULT_MARGIN,
    BrlSolution,
    solve_brl,
)

__all__ = [
    "BRL_TOL",
    "COND_WARN",
    "DEFAULT_MARGIN",
    "BrlSolution",
    "brl_controller",
    "certify_brl",
    "design_hinf",
    "solve_brl",
]
