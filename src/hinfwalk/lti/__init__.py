"""Linear time-invariant systems: the layer every other stage builds on.

* :mod:`~hinfwalk.lti.statespace`: :class:`StateSpace`, steady state, settling time;
* :mod:`~hinfwalk.lti.norms`: the exact continuous H-infinity norm (level set), Hurwitz
  tests, balancing;
* :mod:`~hinfwalk.lti.sampled`: the ZOH, the one sampled closed-loop builder
  (:func:`build_sampled_loop`), the exact discrete H-infinity norm, the delay margin and
  the sampled certificate of a continuous gain;
* :mod:`~hinfwalk.lti.sampled_law`: the sampled loop of a sampled controller (its law,
  the nominal loop, a realization of the uncertainty discretized exactly, the LFT).

Nothing here knows a robot model or a design: the functions take matrices. Submodules
load on first use (PEP 562), so that ``import hinfwalk`` stays light.
"""

import importlib
from typing import Any

_OFFERS = {
    "statespace": (
        "StateSpace", "check_system", "python_control", "settling_time", "steady_state",
    ),
    "norms": (
        "balance_system", "hinf_norm", "hinf_norm_batch", "hinf_norm_bisection",
        "hinf_norm_peak", "is_hurwitz", "max_real_eig", "sigma_max_at", "validate_system",
    ),
    "sampled": (
        "build_sampled_loop", "delay_crossings", "delay_margin", "discrete_hinf_norm",
        "discrete_hinf_norm_batch", "discrete_hinf_norm_bisection", "discrete_hinf_norm_peak",
        "discretize_zoh", "phi1",
        "sampled_certificate", "sampled_closed_loop", "spectral_radius",
    ),
    "sampled_law": (
        "LawLft", "SampledLaw", "law_lft", "law_loop", "law_loop_realization",
        "observer_sampled_loop", "perturbed_plant", "zoh_plant",
    ),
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
