"""The controller at its sampling rate: :mod:`hinfwalk.lti.sampled`.

The analysis API names these functions here; they are stated in the linear-systems
layer, below the designs that certify with them.
"""

from hinfwalk.lti.sampled import (  # noqa: F401  (re-exported)
    DELAY_MARGIN_MAX_STATES,
    delay_crossings,
    delay_margin,
    discrete_hinf_norm,
    discrete_hinf_norm_bisection,
    discrete_hinf_norm_peak,
    discretize_zoh,
    sampled_certificate,
    sampled_closed_loop,
    spectral_radius,
)

__all__ = [
    "delay_crossings",
    "delay_margin",
    "discrete_hinf_norm",
    "discrete_hinf_norm_bisection",
    "discrete_hinf_norm_peak",
    "discretize_zoh",
    "sampled_certificate",
    "sampled_closed_loop",
    "spectral_radius",
]
