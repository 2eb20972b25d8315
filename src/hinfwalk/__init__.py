"""hinfwalk: robust H-infinity control design for walking robots.

Pipeline: robot description -> :class:`ConstrainedLinearModel` -> :func:`design`
-> :class:`Controller` -> analysis / simulation -> report.
"""

from hinfwalk.errors import (
    CertificateError,
    DesignError,
    HinfwalkError,
    InaccurateSolutionError,
    InfeasibleError,
    InputError,
    ModelFormatError,
    NotStabilizableError,
    RobotError,
    SolverError,
)
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty, load_model, save_model

__version__ = "0.1.0"


def __getattr__(name: str):  # lazy: keep `import hinfwalk` light
    import importlib

    if name == "design":  # the subpackage, callable as design(model, method=...)
        return importlib.import_module("hinfwalk.design")
    if name in ("Controller", "load_controller", "save_controller"):
        return getattr(importlib.import_module("hinfwalk.design.types"), name)
    raise AttributeError(f"module 'hinfwalk' has no attribute {name!r}")


__all__ = [
    "CertificateError",
    "ConstrainedLinearModel",
    "DesignError",
    "HinfwalkError",
    "InaccurateSolutionError",
    "InfeasibleError",
    "InputError",
    "ModelFormatError",
    "NotStabilizableError",
    "RobotError",
    "SolverError",
    "Uncertainty",
    "load_model",
    "save_model",
]
