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
    if name in ("design", "Controller", "load_controller", "save_controller"):
        from hinfwalk import design as _d

        return getattr(_d, name)
    raise AttributeError(name)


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
