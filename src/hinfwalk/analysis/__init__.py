"""Analysis of a fixed closed loop: exact H-infinity norms, BRL bounds, realizations,
sampled-data checks.
"""

# Submodules load on first use (PEP 562): ``hinfwalk.analysis.norms`` alone, which the
# certificate of every design needs, does not import the worst-case search and with it
# scipy.optimize (~0.2 s of a command's start). One table names what each offers.
import importlib
from typing import Any

_OFFERS = {
    "brl": ("BrlResult", "brl_bound", "brl_lmi", "brl_margin"),
    "norms": (
        "balance_system", "hinf_norm", "hinf_norm_batch", "hinf_norm_peak", "is_hurwitz",
        "max_real_eig", "sigma_max_at", "validate_system",
    ),
    "realizations": (
        "closed_loop", "kappa_sweep", "perturbed_matrices", "realization_study", "sample_F",
        "sample_realizations",
    ),
    "sampled": (
        "delay_crossings", "delay_margin", "discrete_hinf_norm", "discrete_hinf_norm_peak",
        "discretize_zoh", "sampled_certificate", "sampled_closed_loop", "spectral_radius",
    ),
    "worstcase": ("UncertainLoop", "WorstCase", "worst_case", "worst_case_loop"),
}
_WHERE = {name: mod for mod, names in _OFFERS.items() for name in names}
__all__ = list(_WHERE)


def __getattr__(name: str) -> Any:
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
