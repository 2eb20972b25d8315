"""The robust H-infinity design: problem (21) with Theorem 1's LMI (15).

The Young scalars ``eps_1, eps_2, eps_3`` are decision variables (no grid search).
The SDP core is :func:`hinfwalk.design.hinf.solve_brl` with ``robust=True``; the
certificate additionally evaluates the exact norm on sampled realizations
``||F_i||_2 = 1`` of the uncertainty (they must all be stable and below gamma).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from hinfwalk.design.hinf import brl_controller
from hinfwalk.design.spec import DesignSpec
from hinfwalk.design.types import Controller
from hinfwalk.errors import InputError

__all__ = ["design_robust"]


def design_robust(model, spec: DesignSpec | None = None, **options: Any) -> Controller:
    """Robust design, problem (21). See :func:`hinfwalk.design.design`.

    ``spec`` or the options by name (:class:`~hinfwalk.design.spec.DesignSpec`).

    Raises
    ------
    InputError
        If the model has no uncertainty blocks.
    """
    if model.uncertainty is None:
        raise InputError(
            f"model '{model.name}' has no uncertainty blocks (M1..N3); the robust design "
            "needs them: add 'uncertainty' to model.json or use method='hinf'"
        )
    spec = DesignSpec.of(spec, options)
    return brl_controller(model, dataclasses.replace(spec, robust=True))
