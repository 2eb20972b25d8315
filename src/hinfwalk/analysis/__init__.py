"""Analysis of a fixed closed loop: exact H-infinity norms, BRL bounds, realizations,
sampled-data checks.
"""

from hinfwalk.analysis.brl import BrlResult, brl_bound, brl_lmi, brl_margin
from hinfwalk.analysis.norms import (
    balance_system,
    hinf_norm,
    hinf_norm_batch,
    hinf_norm_peak,
    is_hurwitz,
    max_real_eig,
    sigma_max_at,
    validate_system,
)
from hinfwalk.analysis.realizations import (
    closed_loop,
    kappa_sweep,
    perturbed_matrices,
    realization_study,
    sample_F,
    sample_realizations,
)
from hinfwalk.analysis.sampled import (
    delay_crossings,
    delay_margin,
    discrete_hinf_norm,
    discrete_hinf_norm_peak,
    discretize_zoh,
    sampled_certificate,
    sampled_closed_loop,
    spectral_radius,
)
from hinfwalk.analysis.worstcase import UncertainLoop, WorstCase, worst_case, worst_case_loop

__all__ = [
    "BrlResult",
    "brl_bound",
    "brl_lmi",
    "brl_margin",
    "balance_system",
    "hinf_norm",
    "hinf_norm_batch",
    "UncertainLoop",
    "WorstCase",
    "worst_case",
    "worst_case_loop",
    "hinf_norm_peak",
    "is_hurwitz",
    "max_real_eig",
    "sigma_max_at",
    "closed_loop",
    "kappa_sweep",
    "perturbed_matrices",
    "realization_study",
    "sample_F",
    "sample_realizations",
    "delay_crossings",
    "delay_margin",
    "discrete_hinf_norm",
    "discrete_hinf_norm_peak",
    "discretize_zoh",
    "sampled_certificate",
    "sampled_closed_loop",
    "spectral_radius",
    "validate_system",
]
