"""Exact H-infinity norm of a continuous LTI system: :mod:`hinfwalk.lti.norms`.

The analysis API names these functions here; they are stated in the linear-systems
layer, below the designs that certify with them.
"""

from hinfwalk.lti.norms import (  # noqa: F401  (re-exported)
    balance_system,
    hinf_norm,
    hinf_norm_batch,
    hinf_norm_bisection,
    hinf_norm_peak,
    is_hurwitz,
    max_real_eig,
    sigma_max_at,
    validate_system,
)

__all__ = [
    "balance_system",
    "hinf_norm",
    "hinf_norm_batch",
    "hinf_norm_bisection",
    "hinf_norm_peak",
    "is_hurwitz",
    "max_real_eig",
    "sigma_max_at",
    "validate_system",
]
