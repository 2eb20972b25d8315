"""The paper's own flat-quadruped model (``hinfwalk model flat-quadruped-paper``).

Appendix A of the paper prints the flat quadruped's ``A_r``, ``A_rho``, ``B`` to two
digits, and the text that reached us lost every minus sign. The authors' public
notebook for the earlier paper of the same method family (GitHub
``Ahmad0Aldaher/Flat_Quadruped_H_infinity``, ``Flat Quadruped H infinity.ipynb``,
built with MATLAB and the SRD toolbox) prints the same three matrices with their signs
and nine significant digits; their absolute values round to Appendix A's digits. They
are stored as data in ``hinfwalk/data/flat_quadruped_paper.json`` (written by
``tools/paper_model_data.py`` from the notebook's printed outputs) and are the nominal
model here, exactly, with ``C = I6``.

The uncertainty blocks ``M_i``, ``N_i`` of (10) are not in the notebook: only
Appendix A's magnitudes are known. :func:`appendix_uncertainty` gives them a sign
pattern: ``signs="printed"`` (every entry as printed, non-negative; the default) or a
seed, which draws every sign at random (the report measures how far the results move
over such draws). LMI (15) sees the blocks only through ``M_i M_i^T`` and
``N_i^T N_i``, which the signs change.

The model carries no equilibrium ``x0``, ``u0`` nor the bases ``N``, ``N_perp`` of the
mechanics (the notebook does not print the MATLAB basis the matrices are in), so
nothing that needs the robot (the nonlinear simulation, contact offsets in metres)
applies to it; the designs and the linear analyses do.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import Any

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty

__all__ = [
    "PAPER_MODEL_NAME",
    "PROVENANCE",
    "appendix_uncertainty",
    "paper_data",
    "paper_model",
]

PAPER_MODEL_NAME = "flat-quadruped-paper"

#: Where every number of the model comes from (written to ``model.json`` ``parameters``).
PROVENANCE: dict[str, Any] = {
    "nominal": (
        "A_r, A_rho, B as printed (9 significant digits) by the authors' notebook "
        "'Flat Quadruped H infinity.ipynb' (GitHub Ahmad0Aldaher/Flat_Quadruped_H_infinity; "
        "its An, Ar, Bn); their absolute values round to Appendix A of Aldaher & Savin, "
        "Robotics 2026, 15(4), 67"
    ),
    "output": "C = I6 (the paper)",
    "uncertainty": (
        "magnitudes of Appendix A's M1, N1, M2, N2, M3, N3 (two digits); their signs are "
        "not published: see 'uncertainty_signs'"
    ),
    "basis": (
        "the matrices are in the MATLAB SRD toolbox's basis of the constraint null space, "
        "which the notebook does not print: the model has no N, N_perp, x0, u0"
    ),
    "data_file": "hinfwalk/data/flat_quadruped_paper.json",
}


@lru_cache(maxsize=1)
def _load() -> dict[str, Any]:
    text = resources.files("hinfwalk").joinpath("data/flat_quadruped_paper.json").read_text()
    return json.loads(text)


def paper_data() -> dict[str, np.ndarray]:
    """The stored data as arrays (copies).

    Returns
    -------
    dict
        ``A_r`` (6 x 6), ``A_rho`` (6 x 8), ``B`` (6 x 4): the authors' printed matrices;
        ``J`` (4 x 7) the constraint Jacobian at the pose; ``E_N`` (14 x 6), ``E_R``
        (14 x 8) the notebook's bases of the null and row space of
        ``G = [[J, 0], [dJ, J]]`` (``dJ = 0`` at rest); ``M1`` ... ``N3`` Appendix A's
        magnitudes; ``appendix_A_r``, ``appendix_A_rho``, ``appendix_B`` Appendix A's
        nominal matrices as printed (two digits, unsigned).
    """
    d = _load()
    out = {k: np.array(d[k], dtype=float) for k in ("A_r", "A_rho", "B", "J", "E_N", "E_R")}
    for k, v in d["uncertainty_magnitudes"].items():
        out[k] = np.array(v, dtype=float)
    for k, v in d["appendix_nominal"].items():
        out["appendix_" + k] = np.array(v, dtype=float)
    return out


def _signs(shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
    return rng.choice((-1.0, 1.0), size=shape)


def appendix_uncertainty(signs: str | int | np.random.Generator = "printed") -> Uncertainty:
    """Appendix A's uncertainty blocks with a sign pattern.

    Parameters
    ----------
    signs : "printed", int or numpy Generator
        ``"printed"``: every entry as printed (non-negative). An int seeds (or a
        Generator draws) an independent random sign for every entry of every block.

    Returns
    -------
    Uncertainty
        ``M1`` 6x3, ``N1`` 3x6, ``M2`` 6x2, ``N2`` 2x4, ``M3`` 6x3, ``N3`` 3x8.
    """
    d = paper_data()
    keys = ("M1", "N1", "M2", "N2", "M3", "N3")
    if isinstance(signs, str):
        if signs != "printed":
            raise InputError(f"signs must be 'printed', a seed or a Generator; got {signs!r}")
        return Uncertainty(*(d[k] for k in keys))
    if isinstance(signs, bool) or not isinstance(signs, int | np.random.Generator):
        raise InputError(f"signs must be 'printed', a seed or a Generator; got {signs!r}")
    rng = signs if isinstance(signs, np.random.Generator) else np.random.default_rng(signs)
    return Uncertainty(*(d[k] * _signs(d[k].shape, rng) for k in keys))


def paper_model(
    uncertainty: str | int | np.random.Generator | Uncertainty | None = "printed",
) -> ConstrainedLinearModel:
    """The paper's nominal flat quadruped (the authors' matrices) with ``C = I6``.

    Parameters
    ----------
    uncertainty : "printed", int, Generator, Uncertainty or None
        The blocks of (10): Appendix A's magnitudes with the signs as printed
        (default), with random signs (a seed or a Generator, see
        :func:`appendix_uncertainty`), a user's :class:`Uncertainty`, or ``None``.

    Returns
    -------
    ConstrainedLinearModel
        ``name="flat-quadruped-paper"``; ``parameters`` holds the provenance and the
        sign choice (``uncertainty_signs``).
    """
    d = paper_data()
    if uncertainty is None:
        unc, how = None, "none"
    elif isinstance(uncertainty, Uncertainty):
        unc, how = uncertainty, "user"
    else:
        unc = appendix_uncertainty(uncertainty)
        how = ("as printed (every entry non-negative)" if isinstance(uncertainty, str)
               else f"random, seed {uncertainty}" if isinstance(uncertainty, int)
               else "random (generator)")
    return ConstrainedLinearModel(
        name=PAPER_MODEL_NAME,
        A_r=d["A_r"],
        B=d["B"],
        A_rho=d["A_rho"],
        C=np.eye(6),
        uncertainty=unc,
        parameters={**PROVENANCE, "uncertainty_signs": how,
                    "l1": 0.3, "m1": 3.0, "l2": 0.3, "m2": 10.0},
    )
