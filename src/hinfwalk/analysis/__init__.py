"""Analysis of a fixed closed loop: exact H-infinity norms, BRL bounds, realizations,
sampled-data checks.
"""

# Submodules load on first use (PEP 562): ``hinfwalk.analysis.norms`` alone, which the
# certificate of every design needs, does not import the worst-case search and with it
# scipy.optimize (~0.2 s of a command's start).
import importlib
from typing import TYPE_CHECKING, Any

_WHERE = {
    "BrlResult": "brl",
    "brl_bound": "brl",
    "brl_lmi": "brl",
    "brl_margin": "brl",
    "balance_system": "norms",
    "hinf_norm": "norms",
    "hinf_norm_batch": "norms",
    "hinf_norm_peak": "norms",
    "is_hurwitz": "norms",
    "max_real_eig": "norms",
    "sigma_max_at": "norms",
    "validate_system": "norms",
    "closed_loop": "realizations",
    "kappa_sweep": "realizations",
    "perturbed_matrices": "realizations",
    "realization_study": "realizations",
    "sample_F": "realizations",
    "sample_realizations": "realizations",
    "delay_crossings": "sampled",
    "delay_margin": "sampled",
    "discrete_hinf_norm": "sampled",
    "discrete_hinf_norm_peak": "sampled",
    "discretize_zoh": "sampled",
    "sampled_certificate": "sampled",
    "sampled_closed_loop": "sampled",
    "spectral_radius": "sampled",
    "UncertainLoop": "worstcase",
    "WorstCase": "worstcase",
    "worst_case": "worstcase",
    "worst_case_loop": "worstcase",
}

if TYPE_CHECKING:  # (for type checkers and IDEs: the eager imports)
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


def __getattr__(name: str) -> Any:
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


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
