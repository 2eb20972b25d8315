"""Synthesis: one module per method (hinf, robust, clqr, observer).

``design(model, method=...)`` lives in :mod:`hinfwalk.design.api`.
"""

from hinfwalk.design.types import (
    Certificate,
    Controller,
    SolverInfo,
    StateSpace,
    load_controller,
    save_controller,
)


def __getattr__(name: str):
    if name == "design":
        from hinfwalk.design.api import design

        return design
    raise AttributeError(name)


__all__ = [
    "Certificate",
    "Controller",
    "SolverInfo",
    "StateSpace",
    "design",
    "load_controller",
    "save_controller",
]
