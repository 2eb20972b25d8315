"""A :class:`~hinfwalk.design.problem.Problem` as a CVXPY problem (any SDP solver)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import cvxpy as cp
import numpy as np

from hinfwalk.design.problem import Problem

__all__ = ["to_cvxpy"]


def to_cvxpy(pb: Problem, given: Mapping[str, Any] | None = None
             ) -> tuple[cp.Problem, dict[str, Any]]:
    """The CVXPY problem stating ``pb``, and its variables by name.

    Each LMI is :meth:`~hinfwalk.design.problem.Lmi.value` evaluated on CVXPY
    variables (the same blocks the native solver and the certificate read); a 1 x 1
    LMI becomes a scalar inequality.

    Parameters
    ----------
    pb : Problem
        The problem.
    given : mapping, optional
        Values of some of ``pb``'s variables, used in their place (numbers, or CVXPY
        parameters: a problem solved at many values of one of them is then compiled
        once, CVXPY's parametrized solve); they are not in the returned variables.
    """
    vs: dict[str, Any] = {}
    given = dict(given or {})
    for v in pb.variables:
        if v.name in given:
            continue
        if v.kind == "scalar":
            vs[v.name] = cp.Variable(name=v.name)
        elif v.kind == "symmetric":
            vs[v.name] = cp.Variable(v.shape, symmetric=True, name=v.name)
        else:
            vs[v.name] = cp.Variable(v.shape, name=v.name)
    at = {**vs, **given}
    cons = []
    for lm in pb.lmis:
        F = lm.value(at)
        if lm.dim == 1:
            f = F if not hasattr(F, "shape") or F.shape == () else F[0, 0]
            cons.append(f <= -lm.margin if lm.sense == "<<" else f >= lm.margin)
            continue
        Fs = (F + F.T) / 2
        eye = np.eye(lm.dim)
        cons.append(Fs << -lm.margin * eye if lm.sense == "<<" else Fs >> lm.margin * eye)
    return cp.Problem(cp.Minimize(pb.objective(at)), cons), vs


def values(vs: dict[str, Any]) -> dict[str, Any]:
    """Numeric values of the CVXPY variables (``None`` where the solver gave none)."""
    out: dict[str, Any] = {}
    for k, v in vs.items():
        val = v.value
        if val is None:
            out[k] = None
        elif np.ndim(val) == 0:
            out[k] = float(val)
        else:
            out[k] = np.asarray(val, dtype=float)
    return out
