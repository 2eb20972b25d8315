"""The report's table of the paper's claims: every section's rows, in report order."""

from __future__ import annotations

from typing import Any

from hinfwalk.experiments.sections.norms import disturbance_claims
from hinfwalk.experiments.sections.realizations import kappa_claims, realization_claims
from hinfwalk.experiments.sections.records import Claim, _get, collector
from hinfwalk.experiments.sections.robots import robot_claims, spatial_claims
from hinfwalk.experiments.sections.sweeps import alpha_claims
from hinfwalk.experiments.sections.table2 import cost_claims, table2_claims

__all__ = ["SECTIONS", "claim_records", "claims", "paper_model_claims"]


def paper_model_claims(results: dict[str, Any]) -> list[Claim]:
    """The rows of the paper's-model section (:mod:`hinfwalk.experiments.paper_model`), as
    ``paper_model_<i>``.
    """
    out: list[Claim] = []
    add = collector(out)

    pm = _get(results, "paper_model", default={}) or {}
    for i, row in enumerate(pm.get("rows") or []):
        add(f"paper_model_{i}", f"{row['quantity']} (the paper's own model)", row["paper"],
            row["paper_model"], row["agree"],
            f"{row['why']}; derived model: {row['derived_model']}")
    return out


#: The claim builders in report order (each section's rows, then the paper's model).
SECTIONS = (table2_claims, disturbance_claims, realization_claims, kappa_claims, alpha_claims,
            robot_claims, spatial_claims, cost_claims, paper_model_claims)


def claim_records(results: dict[str, Any]) -> list[Claim]:
    """Every section's :class:`~hinfwalk.experiments.sections.records.Claim`, in report order."""
    return [c for section in SECTIONS for c in section(results)]


def claims(results: dict[str, Any]) -> list[dict[str, Any]]:
    """Each row of NOTES.md's table of the paper's claims, beside our numbers.

    Parameters
    ----------
    results : dict
        :func:`hinfwalk.experiments.paper.run_all`'s results (any part may be missing:
        its rows then say why they have no verdict).

    Returns
    -------
    list of dict
        ``id``, ``claim``, ``paper``, ``ours``, ``reproduced`` (True / False / None when
        it could not be tested), ``why`` (one sentence where they differ).
    """
    return [c.to_dict() for c in claim_records(results)]
