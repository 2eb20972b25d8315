"""Synthesis: one module per method (hinf, robust, clqr, observer).

``design(model, method=...)`` lives in :mod:`hinfwalk.design.api`. This package is
itself callable, so that ``hinfwalk.design(model, method="robust")`` works although
``hinfwalk.design`` is also the name of this subpackage.
"""

import sys
import types as _types

from hinfwalk.design.types import (
    Certificate,
    Controller,
    SolverInfo,
    StateSpace,
    load_controller,
    save_controller,
)


class _CallableModule(_types.ModuleType):
    def __call__(self, *args, **kwargs):
        from hinfwalk.design.api import design

        return design(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule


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
