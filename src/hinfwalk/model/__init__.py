"""Mechanics to linear model: robots, contacts, linearization, uncertainty."""

from hinfwalk.model.linear import (
    ConstrainedLinearModel,
    Uncertainty,
    from_control,
    load_model,
    model_from_dict,
    model_to_dict,
    save_model,
)
from hinfwalk.model.paper import paper_model

__all__ = [
    "ConstrainedLinearModel",
    "Uncertainty",
    "from_control",
    "load_model",
    "model_from_dict",
    "model_to_dict",
    "paper_model",
    "save_model",
]
