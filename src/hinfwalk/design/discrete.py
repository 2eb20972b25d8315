"""Synthesis for the loop the robot runs, under the name the design API has always had.

The sampled design is stated in :mod:`hinfwalk.design.sampled` (``plant`` (D1)-(D5),
``problem`` (D6)-(D8), ``solve``, ``certificate``, ``design``), the mirror of
:mod:`hinfwalk.design.continuous`; ``docs/sampled.md`` derives it. This module keeps
the names under which the sampled design was first published (``design_discrete``,
``solve_discrete``, ``discrete_certificate``, ``DISCRETE_SOLVERS``, ...).
"""

from hinfwalk.design.sampled.certificate import law_certificate as discrete_certificate
from hinfwalk.design.sampled.certificate import robust_law_samples as robust_discrete_samples
from hinfwalk.design.sampled.design import DEFAULT_INTEGRAL_DECAY, sampling_dict
from hinfwalk.design.sampled.design import design_sampled as design_discrete
from hinfwalk.design.sampled.plant import (
    AugmentedPlant,
    DeltaChannel,
    augmented_plant,
    delta_uncertainty,
    exact_realization,
    integral_rows,
    law_closed_loop,
)
from hinfwalk.design.sampled.problem import (
    gain_bound_delta_specs,
    gain_bound_lmis_delta,
    lmi_decay,
    lmi_decay_spec,
    lmi_delta,
    lmi_delta_robust,
    lmi_delta_robust_spec,
    lmi_delta_spec,
    sampled_problem,
)
from hinfwalk.design.sampled.problem import scaled_data as _scaled  # noqa: F401
from hinfwalk.design.sampled.solve import SAMPLED_SOLVERS as DISCRETE_SOLVERS
from hinfwalk.design.sampled.solve import TAU_FACTORS
from hinfwalk.design.sampled.solve import SampledSolution as DiscreteSolution
from hinfwalk.design.sampled.solve import solve_sampled as solve_discrete
from hinfwalk.design.spec import DEFAULT_MARGIN, DEFAULT_RATE
from hinfwalk.lti.sampled import phi1

__all__ = [
    "DEFAULT_INTEGRAL_DECAY",
    "DEFAULT_MARGIN",
    "DEFAULT_RATE",
    "DISCRETE_SOLVERS",
    "TAU_FACTORS",
    "AugmentedPlant",
    "DeltaChannel",
    "DiscreteSolution",
    "augmented_plant",
    "delta_uncertainty",
    "design_discrete",
    "discrete_certificate",
    "exact_realization",
    "gain_bound_delta_specs",
    "gain_bound_lmis_delta",
    "integral_rows",
    "law_closed_loop",
    "lmi_decay",
    "lmi_decay_spec",
    "lmi_delta",
    "lmi_delta_robust",
    "lmi_delta_robust_spec",
    "lmi_delta_spec",
    "phi1",
    "robust_discrete_samples",
    "sampled_problem",
    "sampling_dict",
    "solve_discrete",
]
