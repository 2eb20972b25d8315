"""The worst case over all admissible uncertainty, without sampling.

For a fixed gain ``K`` and the norm-bounded uncertainty (10) with ``||F_i||_2 <= kappa``,
this module brackets

    gamma_wc = sup_{||F_i|| <= kappa} ||G_F||_inf        (G_F: rho -> z of realization F)

between an **upper bound** (two of them, the smaller reported):

* ``upper_fixed_K_lmi``: Theorem 1's LMI (15) with ``U = K P`` (``K`` given), minimized over
  ``P > 0``, ``gamma`` and the Young scalars ``eps_i`` -- an SDP, rigorous;
* ``upper_mu``: the scaled small-gain (a mu upper bound) of the three full blocks and a
  full performance block, with one positive scaling per block, computed on a frequency
  grid refined around its peak (rigorous at the grid points; between them a grid bound);

and a **lower bound**: the exact H-infinity norm of a realization found by a search over
admissible real ``F_i`` (gradient ascent on ``sigma_max`` at the peak frequency of the
current realization, with restarts) -- attained by construction, its ``F`` is returned.
The search runs first: where it finds a destabilizing ``F`` the worst case is infinite, no
upper bound can be finite, and neither SDP nor grid is computed (both reported ``inf``).

The **robust stability margin** ``kappa_rs`` (the largest ``kappa`` for which every
admissible ``F`` keeps the loop stable) is bracketed the same way: the lower bound is the
largest ``kappa`` for which the quadratic-stability LMI (the stability part of (15)) is
feasible, found by bisection; the upper bound is the size ``max_i ||F_i||`` of a
destabilizing realization found by gradient ascent on the spectral abscissa, placed
exactly on the stability boundary along its direction.

Everything works on an :class:`UncertainLoop` -- the closed loop as a linear fractional
transformation in ``F = diag(F_1, F_2, F_3)`` -- continuous (``dt = None``) or discrete
(``dt`` > 0, the unit circle). :func:`uncertain_loop` builds it from a model and ``K``;
a sampled-data closed loop can be passed as its discrete matrices
(:func:`discrete_uncertain_loop`). See ``docs/analysis.md``, Section 5.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hinfwalk.analysis.fixed_k import fixed_k_lmi_bound
from hinfwalk.analysis.lft import (
    UncertainLoop,
    check_loop,
    discrete_uncertain_loop,
    realization,
    realization_norm,
    sampled_uncertain_loop,
    uncertain_loop,
)
from hinfwalk.analysis.margin import stability_margin
from hinfwalk.analysis.mu import mu_bound_at, mu_upper_bound
from hinfwalk.analysis.realizations import sample_F
from hinfwalk.analysis.worst_f import worst_F_search
from hinfwalk.errors import InputError
from hinfwalk.lti.norms import hinf_norm_batch
from hinfwalk.lti.sampled import discrete_hinf_norm_batch, discrete_hinf_norm_peak, spectral_radius
from hinfwalk.lti.sampled_law import SampledLaw, law_loop, law_loop_realization

__all__ = [
    "UncertainLoop",
    "WorstCase",
    "uncertain_loop",
    "discrete_uncertain_loop",
    "sampled_loop_figures",
    "sampled_realization_norm",
    "sampled_uncertain_loop",
    "realization",
    "realization_norm",
    "sample_norms",
    "sample_norms_on",
    "fixed_k_lmi_bound",
    "mu_upper_bound",
    "mu_bound_at",
    "worst_F_search",
    "stability_margin",
    "worst_case",
    "worst_case_loop",
]



# ----------------------------------------------------------------------------------------
# Sampling (a function over a chunk, so that it can be distributed)
# ----------------------------------------------------------------------------------------


def sample_norms(L: UncertainLoop, kappa: float, seed: int, start: int, count: int) -> np.ndarray:
    """Exact norms of samples ``start .. start + count - 1`` of the realization sampler.

    Sample ``i`` draws its ``F_i`` (:func:`~hinfwalk.analysis.realizations.sample_F`,
    uniform radius) from ``numpy.random.default_rng((seed, i))``: the values do not depend
    on how the index range is cut into chunks, so chunks can run anywhere (one call per
    worker) and be concatenated. ``inf`` for an unstable sample.
    """
    if count <= 0:
        return np.zeros(0)
    As, Bs, Cs, Ds = [], [], [], []
    for i in range(int(start), int(start) + int(count)):
        rng = np.random.default_rng((int(seed), i))
        Fs = [sample_F(a, b, kappa, rng) for a, b in zip(L.w_sizes, L.q_sizes, strict=True)]
        A, B, C, D = realization(L, Fs)
        As.append(A)
        Bs.append(B)
        Cs.append(C)
        Ds.append(D)
    if L.discrete:
        return np.array([discrete_hinf_norm_peak(A, B, C, D)[0]
                         for A, B, C, D in zip(As, Bs, Cs, Ds, strict=True)])
    return hinf_norm_batch(np.array(As), np.array(Bs), np.array(Cs), np.array(Ds))[0]


#: Samples per task when the sampling runs on a Dask cluster.
SAMPLE_CHUNK = 1000


def sample_norms_on(L: UncertainLoop, kappa: float, seed: int, count: int, *,
                    workers: int | None = None, scheduler: str | None = None,
                    chunk: int = SAMPLE_CHUNK) -> np.ndarray:
    """:func:`sample_norms` of samples ``0 .. count - 1``, in chunks on a Dask cluster.

    Without ``workers`` / ``scheduler`` one in-process call. Otherwise the index range is
    cut into chunks of ``chunk`` samples, each one task of
    :class:`hinfwalk.distributed.Executor` (a local cluster of ``workers`` processes, or
    the running scheduler at ``scheduler``), and the chunks are put back in index order.
    Sample ``i`` depends only on ``(seed, i)``, so the result equals the serial one
    whatever the number of workers or the chunk size.

    Raises
    ------
    HinfwalkError
        A chunk that failed on its worker (the first one is named).
    """
    count = int(count)
    if workers is None and scheduler is None:
        return sample_norms(L, kappa, seed, 0, count)
    from hinfwalk.distributed import Executor, raise_first_failure

    chunk = max(1, int(chunk))
    tasks = [(start, (L, kappa, seed, start, min(chunk, count - start)))
             for start in range(0, count, chunk)]
    with Executor(workers, scheduler) as ex:
        results = list(ex.map(sample_norms, tasks, progress="realizations"))
    raise_first_failure(results, "sampling chunks")
    parts = sorted(results, key=lambda r: r.key)
    return np.concatenate([np.asarray(r.value, dtype=float) for r in parts]) if parts \
        else np.zeros(0)



# ----------------------------------------------------------------------------------------
# The whole analysis
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WorstCase:
    """Result of :func:`worst_case`. :meth:`to_dict` is the ``analysis.json`` contract."""

    kappa: float
    design_gamma: float
    upper: float
    upper_method: str
    upper_fixed_K_lmi: float
    upper_mu: float
    lower: float
    lower_F: list[np.ndarray]
    peak_frequency_rad_s: float
    margin_lower: float
    margin_upper: float
    margin_F: list[np.ndarray] | None
    samples: np.ndarray
    details: dict = field(default_factory=dict)
    loop: dict | None = None

    @property
    def ratio_upper_lower(self) -> float:
        if self.lower > 0 and math.isfinite(self.lower):
            return self.upper / self.lower
        return math.nan

    def to_dict(self) -> dict[str, Any]:
        def fdict(Fs):
            if Fs is None:
                return None
            return {f"F{i + 1}": np.asarray(F).tolist() for i, F in enumerate(Fs)}

        fin = self.samples[np.isfinite(self.samples)]
        out: dict[str, Any] = {
            "kappa": self.kappa,
            "design_gamma": self.design_gamma,
            "worst_case": {
                "upper": self.upper,
                "upper_method": self.upper_method,
                "upper_fixed_K_lmi": self.upper_fixed_K_lmi,
                "upper_mu": self.upper_mu,
                "lower": self.lower,
                "lower_F": fdict(self.lower_F),
                "peak_frequency_rad_s": self.peak_frequency_rad_s,
                "ratio_upper_lower": self.ratio_upper_lower,
            },
            "stability_margin": {"lower": self.margin_lower, "upper": self.margin_upper,
                                 "F": fdict(self.margin_F)},
            "samples": {
                "count": int(self.samples.size),
                "max": float(self.samples.max()) if self.samples.size else math.nan,
                "mean": float(fin.mean()) if fin.size else math.nan,
                "min": float(self.samples.min()) if self.samples.size else math.nan,
            },
        }
        if self.loop is not None:
            out["loop"] = self.loop
        return out


def _positive_kappa(kappa) -> float:
    try:
        k = float(kappa)
    except (TypeError, ValueError):
        raise InputError(f"kappa must be a positive number; got {kappa!r}") from None
    if not (math.isfinite(k) and k > 0):
        raise InputError(f"kappa must be a positive finite number (the bound on ||F_i||_2); "
                         f"got {kappa!r}")
    return k


def worst_case_loop(L: UncertainLoop, kappa: float = 1.0, *, design_gamma: float = math.nan,
                    samples: int = 200, seed: int = 0, restarts: int = 6, solver=None,
                    margin: bool = True, progress=None, workers: int | None = None,
                    scheduler: str | None = None, delta_form: bool = False) -> WorstCase:
    """:func:`worst_case` on an :class:`UncertainLoop` (continuous or discrete; on a
    discrete loop the fixed-K LMI bound only with ``delta_form``, its delta form
    :func:`hinfwalk.analysis.fixed_k.fixed_k_delta_lmi`)."""
    kappa = _positive_kappa(kappa)
    if int(samples) != samples or samples < 0:
        raise InputError(f"samples must be an integer >= 0; got {samples}")
    check_loop(L)

    def say(msg):
        if progress is not None:
            progress(msg)

    say(f"sampling {samples} realizations")
    sampled = sample_norms_on(L, kappa, seed, int(samples), workers=workers,
                              scheduler=scheduler)
    finite = sampled[np.isfinite(sampled)]
    # the search starts also from the three worst samples
    say("worst-F search")
    order = np.argsort(-np.where(np.isfinite(sampled), sampled, np.inf))[:3]
    starts = []
    for i in order[: min(3, sampled.size)]:
        rng = np.random.default_rng((int(seed), int(i)))
        starts.append([sample_F(a, b, kappa, rng) for a, b in zip(L.w_sizes, L.q_sizes,
                                                                     strict=True)])
    low = worst_F_search(L, kappa, restarts=restarts, seed=seed, starts=starts)
    if math.isfinite(low["lower"]):
        say("fixed-K LMI (15)")
        lmi = fixed_k_lmi_bound(L, kappa, solver=solver, delta_form=delta_form)
        say("scaled small gain on a frequency grid")
        mu = mu_upper_bound(L, kappa)
    else:
        # an admissible F destabilizes the loop: the worst case is infinite and no upper
        # bound can be finite (a finite one would be below the attained lower bound), so
        # neither is solved
        why = "not solved: an admissible F destabilizes the loop (the worst case is infinite)"
        lmi = {"gamma": math.inf, "status": why, "solver": None, "lmi_margin": math.nan,
               "eps": [], "message": why}
        mu = {"gamma": math.inf, "frequency_rad_s": math.nan, "scalings": [],
              "grid_points": 0, "status": why}
    ups = {"fixed_K_lmi": lmi["gamma"], "mu": mu["gamma"]}
    finite_ups = {k: v for k, v in ups.items() if v is not None and math.isfinite(v)}
    if finite_ups:
        method = min(finite_ups, key=finite_ups.get)
        upper = finite_ups[method]
    else:
        method, upper = "none", math.inf
    if math.isfinite(low["lower"]) and upper < low["lower"] * (1 - 1e-6):
        # cannot happen for a correct bound; say so rather than hide it
        raise ArithmeticError(f"upper bound {upper} below the attained lower bound "
                              f"{low['lower']}: a numerical failure of the {method} bound")
    if margin:
        say("robust stability margin")
        sm = stability_margin(L, seed=seed, solver=solver)
    else:
        sm = {"lower": math.nan, "upper": math.nan, "F": None, "lower_method": "skipped"}
    return WorstCase(
        kappa=kappa, design_gamma=float(design_gamma), upper=float(upper),
        upper_method=method, upper_fixed_K_lmi=float(lmi["gamma"]), upper_mu=float(mu["gamma"]),
        lower=low["lower"], lower_F=low["F"], peak_frequency_rad_s=low["peak_frequency_rad_s"],
        margin_lower=float(sm["lower"]), margin_upper=float(sm["upper"]), margin_F=sm["F"],
        samples=sampled,
        details={"lmi": lmi, "mu": mu, "search_evaluations": low["evaluations"],
                 "margin_lower_method": sm.get("lower_method"),
                 "samples_unstable": int(sampled.size - finite.size)},
    )


def _check_controller(model, controller) -> np.ndarray:
    K = getattr(controller, "K", controller)
    K = np.asarray(K, dtype=float)
    if K.shape != (model.n_input, model.n_active):
        raise InputError(
            f"the controller's K has shape {K.shape} but the model has {model.n_input} inputs "
            f"and {model.n_active} active states: a controller for another model?")
    cl = getattr(controller, "closed_loop", None)
    method = getattr(controller, "method", "")
    if cl is not None and method != "observer":
        Acl = np.asarray(cl.A, dtype=float)
        ref = model.A_r + model.B @ K
        if Acl.shape != ref.shape or not np.allclose(Acl, ref, rtol=1e-8,
                                                    atol=1e-10 * max(1.0, np.abs(ref).max())):
            raise InputError(
                "the controller's closed loop A_r + B K does not match this model's: the "
                "controller was designed for another model "
                f"({getattr(controller, 'model_name', '')!r} vs {getattr(model, 'name', '')!r})")
    return K


def _sampled_law(model, controller) -> SampledLaw | None:
    """The law of a sampled controller (its ``sampling`` entry), checked against the model
    (shapes, and the stored discrete closed loop where there is one); ``None`` for a
    continuous controller or a bare ``K``."""
    from hinfwalk.interop import sampling_of

    samp = sampling_of(controller) if hasattr(controller, "K") else None
    if not samp:
        return None
    K = np.asarray(controller.K, dtype=float)
    if K.shape != (model.n_input, model.n_active):
        raise InputError(
            f"the controller's K has shape {K.shape} but the model has {model.n_input} inputs "
            f"and {model.n_active} active states: a controller for another model?")
    law = SampledLaw.from_sampling(K, samp)
    cl = getattr(controller, "closed_loop", None)
    if cl is not None:
        Acl = np.asarray(cl.A, dtype=float)
        ref = law_loop(model.A_r, model.B, model.A_rho, model.C, law)[0]
        if Acl.shape != ref.shape or not np.allclose(Acl, ref, rtol=1e-8,
                                                    atol=1e-10 * max(1.0, np.abs(ref).max())):
            raise InputError(
                "the controller's sampled closed loop does not match this model's sampled at "
                f"{law.rate:g} Hz: the controller was designed for another model "
                f"({getattr(controller, 'model_name', '')!r} vs {getattr(model, 'name', '')!r})")
    return law


def sampled_realization_norm(model, law: SampledLaw, Fs) -> float:
    """Exact discrete norm of the sampled loop of ``law`` on the realization ``Fs`` of (10),
    its plant discretized exactly (:func:`hinfwalk.lti.sampled_law.law_loop_realization`;
    ``inf`` where that loop is not Schur stable)."""
    A, B, C, D = law_loop_realization(model.A_r, model.B, model.A_rho, model.C, law,
                                      model.uncertainty, Fs)
    if not spectral_radius(A) < 1.0:
        return math.inf
    return float(discrete_hinf_norm_peak(A, B, C, D)[0])


def sampled_loop_figures(model, law: SampledLaw, wc: WorstCase, L: UncertainLoop, *,
                         seed: int, samples: int) -> dict[str, Any]:
    """What the worst case of a sampled law adds to :meth:`WorstCase.to_dict` (``loop``).

    ``nominal_hinf_norm``: the exact discrete norm of the nominal sampled loop
    (:func:`hinfwalk.lti.sampled_law.law_loop`); ``lower_exact_zoh``: the exact norm of
    the worst ``F`` found with its plant discretized exactly (an attained value of the
    exactly sampled uncertain loop: a lower bound on its worst case, as ``lower`` is on
    the first-order LFT's); ``samples_exact_zoh``: the same realizations as ``samples``,
    each discretized exactly, with their largest difference from the LFT's values.
    """
    A, B, C, D = law_loop(model.A_r, model.B, model.A_rho, model.C, law)
    rad = spectral_radius(A)
    nominal = float(discrete_hinf_norm_peak(A, B, C, D)[0]) if rad < 1.0 else math.inf
    loops = []
    for i in range(int(samples)):
        rng = np.random.default_rng((int(seed), i))
        Fs = [sample_F(a, b, wc.kappa, rng) for a, b in zip(L.w_sizes, L.q_sizes, strict=True)]
        loops.append(law_loop_realization(model.A_r, model.B, model.A_rho, model.C, law,
                                          model.uncertainty, Fs))
    exact = np.full(len(loops), math.inf)
    if loops:
        As = np.stack([lp[0] for lp in loops])
        ok = np.flatnonzero(np.abs(np.linalg.eigvals(As)).max(axis=1) < 1.0)
        if ok.size:
            exact[ok] = discrete_hinf_norm_batch(
                As[ok], np.stack([loops[i][1] for i in ok]), np.stack([loops[i][2] for i in ok]),
                np.stack([loops[i][3] for i in ok]))[0]
    both = np.isfinite(exact) & np.isfinite(wc.samples)
    fin = exact[np.isfinite(exact)]
    return {
        "kind": "sampled",
        "rate_hz": law.rate,
        "delay_samples": law.delay_samples,
        "integral_rows": list(law.rows),
        "held_input_feedback": bool(law.K_u is not None and np.any(law.K_u)),
        "nominal_hinf_norm": nominal,
        "nominal_spectral_radius": float(rad),
        "lower_exact_zoh": (sampled_realization_norm(model, law, wc.lower_F) if wc.lower_F
                            else math.nan),
        "samples_exact_zoh": {
            "count": int(exact.size),
            "max": float(exact.max()) if exact.size else math.nan,
            "mean": float(fin.mean()) if fin.size else math.nan,
            "min": float(exact.min()) if exact.size else math.nan,
            "max_relative_difference_to_lft": float(np.max(
                np.abs(exact[both] - wc.samples[both]) / exact[both])) if both.any()
            else math.nan,
        },
        "uncertainty_in_the_bracket": (
            "the ZOH plant with (10) to first order in T (its (T/2) terms included) as an LFT; "
            "the exact ZOH of each realization differs at O(T^3 ||dA||) and O(||dG||^2)"),
    }


def worst_case(model, controller, kappa: float = 1.0, *, samples: int = 200, seed: int = 0,
               restarts: int = 6, solver=None, margin: bool = True,
               progress=None, workers: int | None = None,
               scheduler: str | None = None) -> WorstCase:
    """Upper and lower bounds on the worst-case gain over ``||F_i||_2 <= kappa``.

    A continuous controller (or a bare ``K``) is analysed on the loop ``u = K r``
    (:func:`uncertain_loop`); a sampled controller (one with a ``sampling`` entry:
    ``design(..., discrete=True)``) on its sampled loop (D4) with ``K_u``, the delay and
    integral action (:func:`hinfwalk.analysis.lft.sampled_uncertain_loop`, on the unit
    circle), with the exact figures of :func:`sampled_loop_figures` beside the bracket.

    Parameters
    ----------
    model : ConstrainedLinearModel
        With uncertainty blocks (10).
    controller : Controller or array_like
        A state-feedback controller (its ``K``, and its sampled law where it has one; the
        closed loop it stores must be this model's), or ``K`` itself.
    kappa : float
        Size of the uncertainty set (``kappa = 1``: the model's).
    samples : int
        Random realizations (:func:`sample_norms`) for comparison; the search also starts
        from the three worst.
    seed : int
        Seed of the samples and of the search's restarts.
    restarts : int
        Random starts of the worst-F search.
    solver
        SDP solver(s) of the LMI bounds (CVXPY names).
    margin : bool
        Also bracket the robust stability margin.
    progress : callable, optional
        Called with a short message before each stage.
    workers, scheduler
        Evaluate the samples on a local Dask cluster of ``workers`` processes or on the
        running scheduler at ``scheduler`` (:func:`sample_norms_on`); the values equal the
        serial ones.

    Returns
    -------
    WorstCase
        ``to_dict()`` gives the ``analysis.json`` document; a sampled controller's has a
        ``loop`` entry besides (``kind: "sampled"``, the rate, the nominal exact discrete
        norm and the exact-ZOH figures of :func:`sampled_loop_figures`).

    Raises
    ------
    InputError
        ``kappa <= 0``, a model without uncertainty blocks, a controller for another model.
    """
    kappa = _positive_kappa(kappa)
    if getattr(model, "uncertainty", None) is None:
        raise InputError("the model has no uncertainty blocks (M1..N3): nothing to analyse; "
                         "give a model.json with an 'uncertainty' entry")
    if getattr(controller, "method", "") == "observer":
        raise InputError("worst_case analyses state feedback u = K r; the observer-based "
                         "controller's closed loop has other states")
    gamma = float(getattr(controller, "gamma", math.nan))
    law = _sampled_law(model, controller)
    if law is not None:
        L = sampled_uncertain_loop(model, law)
    else:
        K = _check_controller(model, controller)
        L = uncertain_loop(model, K)
    wc = worst_case_loop(L, kappa, design_gamma=gamma, samples=samples, seed=seed,
                         restarts=restarts, solver=solver, margin=margin, progress=progress,
                         workers=workers, scheduler=scheduler, delta_form=law is not None)
    if law is None:
        return wc
    if progress is not None:
        progress("exact ZOH of the realizations")
    return dataclasses.replace(wc, loop=sampled_loop_figures(model, law, wc, L, seed=seed,
                                                             samples=samples))
