"""Section 5.3: the realization studies (Fig. 9), the kappa sweep (Fig. 10), the worst
case over the admissible uncertainty, and their claims."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hinfwalk.experiments.sections.designs import _ok
from hinfwalk.experiments.sections.records import Claim, _f, _get, collector
from hinfwalk.experiments.sections.settings import Settings, Setup
from hinfwalk.model.linear import ConstrainedLinearModel

__all__ = ["STUDY_KAPPA", "realizations", "kappa_sweep", "share_bracket", "realization_claims",
           "kappa_claims"]


#: The ``kappa`` of the realization study (Fig. 9), whose worst-case bracket the kappa
#: sweep can take from it (:func:`share_bracket`) instead of computing it a second time.
STUDY_KAPPA = 1.0


def _study_controller(designs: dict, setup_: Setup) -> tuple[str | None, Any, str, Any, float]:
    """(name, controller, note, model, uncertainty scale) of the realization studies."""
    rob = designs.get("robust") or {}
    ctrl = _ok(designs, "robust")
    if ctrl is not None:
        scale = float(rob.get("uncertainty_scale", 1.0))
        note = ""
        if scale != 1.0:
            note = (f"problem (21) is infeasible for the model's full uncertainty; the robust "
                    f"design and the realizations use the M blocks scaled by {scale:.3g}")
        return "robust", ctrl, note, rob.get("model", setup_.model), scale
    for alt in ("proposed_conditioned", "proposed"):
        ctrl = _ok(designs, alt)
        if ctrl is not None:
            return alt, ctrl, (
                f"the robust design failed ({(rob.get('error') or '')[:200]}); the study uses "
                f"the '{alt}' design's K instead, whose gamma is a bound for the nominal model "
                "only"
            ), setup_.model, 1.0
    return None, None, "no design available", setup_.model, 1.0


def _worst_case_bracket(model: ConstrainedLinearModel, K, kappa: float,
                        settings: Settings) -> dict[str, Any]:
    """Upper and lower bounds on the worst case over ``||F_i||_2 <= kappa`` (no sampling;
    :mod:`hinfwalk.analysis.worstcase`)."""
    from hinfwalk.analysis.worstcase import uncertain_loop, worst_case_loop

    r = worst_case_loop(uncertain_loop(model, K), kappa, samples=0, seed=settings.seed,
                        restarts=2 if settings.quick else 6, solver=settings.solver,
                        margin=False)
    return {"kappa": float(kappa), "lower": r.lower, "upper": r.upper,
            "upper_method": r.upper_method, "upper_fixed_K_lmi": r.upper_fixed_K_lmi,
            "upper_mu": r.upper_mu, "peak_frequency_rad_s": r.peak_frequency_rad_s,
            "upper_fixed_K_lmi_solver": r.details["lmi"].get("solver"),
            "lower_F": [np.asarray(F).tolist() for F in r.lower_F]}


def realizations(setup_: Setup, designs: dict, settings: Settings) -> dict[str, Any]:
    """Section 5.3, Fig. 9: the design's gamma against the BRL bounds gamma_i of
    ``settings.realizations`` realizations with ``||F_i||_2 <= 1``, and the worst case over
    all of them bracketed without sampling (with the robust stability margin)."""
    from hinfwalk.analysis.realizations import realization_study

    name, ctrl, note, model, scale = _study_controller(designs, setup_)
    if ctrl is None or model.uncertainty is None:
        return {"available": False, "reason": note or "the model has no uncertainty blocks"}
    solver = settings.solver or ("CLARABEL", "CVXOPT")
    st = realization_study(model, ctrl.K, STUDY_KAPPA, settings.realizations, settings.seed,
                           solver, with_brl=True)
    g = [x for x in st["gamma_brl"] if x is not None and math.isfinite(x)]
    ex = st["hinf_norm"]
    pairs = [(gi, ei) for gi, ei in zip(st["gamma_brl"], ex, strict=True)
             if gi is not None and math.isfinite(gi)]
    gs = st["gamma_brl_stats"]
    gamma = float(ctrl.gamma)
    return {
        "available": True,
        "design": name,
        "note": note,
        "uncertainty_scale": scale,
        "kappa": STUDY_KAPPA,
        "gamma": gamma,
        "count": st["count"],
        "count_brl": len(g),
        "seed": settings.seed,
        "gammas": g,
        "exact": ex,
        "min": gs["min"], "max": gs["max"], "mean": gs["mean"], "std": gs["std"],
        "relative_spread": (gs["max"] - gs["min"]) / gs["mean"] if g else math.nan,
        "exact_stats": st["hinf_norm_stats"],
        "nominal_hinf_norm": st["nominal_hinf_norm"],
        "n_unstable": st["n_unstable"],
        "uncertainty_relative": _relative_uncertainty(model),
        "all_below_gamma": bool(g and max(g) <= gamma * (1 + 1e-6)),
        "all_above_exact": bool(pairs and all(gi >= ei * (1 - 1e-6) for gi, ei in pairs)),
        "gamma_over_mean": gamma / gs["mean"] if g else math.nan,
        "brl_failures": st["brl_failures"][:10],
        "n_brl_failures": len(st["brl_failures"]),
        "brl_solvers": st.get("brl_solvers", []),
        "worst_case": _worst_case_bracket(model, ctrl.K, STUDY_KAPPA, settings),
        "stability_margin": _stability_margin(model, ctrl.K, settings),
    }


def _stability_margin(model: ConstrainedLinearModel, K, settings: Settings) -> dict[str, Any]:
    from hinfwalk.analysis.worstcase import stability_margin, uncertain_loop

    sm = stability_margin(uncertain_loop(model, K), seed=settings.seed, solver=settings.solver)
    return {"lower": sm["lower"], "upper": sm["upper"]}


def _relative_uncertainty(model: ConstrainedLinearModel) -> dict[str, float]:
    """Largest relative change each block allows: ``||M_i|| ||N_i|| / ||nominal||`` (2-norms)."""
    unc = model.uncertainty
    out: dict[str, float] = {}
    for name, M, N, X in (("A_r", unc.M1, unc.N1, model.A_r), ("B", unc.M2, unc.N2, model.B),
                          ("A_rho", unc.M3, unc.N3, model.A_rho)):
        M, N, X = (np.asarray(v, float) for v in (M, N, X))
        if M.size and N.size and np.linalg.norm(X, 2) > 0:
            out[name] = float(np.linalg.norm(M, 2) * np.linalg.norm(N, 2) / np.linalg.norm(X, 2))
    return out


def _linear_fit(x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 2:
        return {"slope": math.nan, "intercept": math.nan, "r2": math.nan}
    A = np.vstack([x, np.ones_like(x)]).T
    (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - (a * x + b)
    tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(res**2)) / tot if tot > 0 else math.nan
    return {"slope": float(a), "intercept": float(b), "r2": r2}


def kappa_sweep(setup_: Setup, designs: dict, settings: Settings, *,
                shared_bracket: bool = False) -> dict[str, Any]:
    """Fig. 10: BRL bounds of realizations for growing ``kappa``, same K (designed for 1).

    Parameters
    ----------
    setup_ : Setup
        The model and its static states.
    designs : dict
        :func:`~hinfwalk.experiments.sections.designs.run_designs`'s entries.
    settings : Settings
        The run's settings.
    shared_bracket : bool
        Leave the worst-case bracket at ``kappa = 1`` (:data:`STUDY_KAPPA`) empty
        (``None``): the realization study computes the same one (same loop, same
        ``kappa``, same settings), and :func:`share_bracket` puts it in.
    """
    from hinfwalk.analysis.realizations import kappa_sweep as _sweep

    name, ctrl, note, model, scale = _study_controller(designs, setup_)
    if ctrl is None or model.uncertainty is None:
        return {"available": False, "reason": note or "the model has no uncertainty blocks"}
    solver = settings.solver or ("CLARABEL", "CVXOPT")
    if settings.workers or settings.scheduler:
        from hinfwalk.analysis.chunked import kappa_sweep_distributed as _sweep  # same numbers

        dist = {"workers": settings.workers, "scheduler": settings.scheduler}
    else:
        dist = {}
    sw = _sweep(model, ctrl.K, settings.kappas, settings.count_per_kappa, settings.seed,
                with_brl=True, solver=solver, **dist)
    gammas = [[x for x in st["gamma_brl"] if x is not None and math.isfinite(x)]
              for st in sw["studies"]]
    spread = [float(np.ptp(g)) if g else math.nan for g in gammas]
    kap = np.asarray(sw["kappas"], float)
    return {
        "available": True,
        "design": name,
        "note": note,
        "uncertainty_scale": scale,
        "gamma": float(ctrl.gamma),
        "kappas": sw["kappas"],
        "count_per_kappa": sw["count_per_kappa"],
        "seed": settings.seed,
        "gammas": gammas,
        "min": [min(g) if g else math.nan for g in gammas],
        "max": [max(g) if g else math.nan for g in gammas],
        "mean": [float(np.mean(g)) if g else math.nan for g in gammas],
        "spread": spread,
        "exact_spread": sw["spread"],
        "n_unstable": sw["n_unstable"],
        "fit": _linear_fit(kap, np.asarray(spread, float)),
        "fit_le1": (_linear_fit(kap[kap <= 1 + 1e-12], np.asarray(spread, float)[kap <= 1 + 1e-12])
                    if int(np.sum(kap <= 1 + 1e-12)) >= 3 else None),
        "exact_fit": _linear_fit(kap, np.asarray(sw["spread"], float)),
        "nominal_hinf_norm": sw.get("nominal_hinf_norm"),
        "brl_solvers": list(dict.fromkeys(n for st in sw["studies"]
                                          for n in st.get("brl_solvers", []))),
        "worst_case": [None if shared_bracket and k == STUDY_KAPPA else
                       _without_F(_worst_case_bracket(model, ctrl.K, k, settings))
                       for k in sw["kappas"]],
    }


def _without_F(bracket: dict[str, Any]) -> dict[str, Any]:
    """A bracket as the kappa sweep reports it (without the worst ``F``)."""
    return {k: v for k, v in bracket.items() if k != "lower_F"}


def share_bracket(sweep: dict[str, Any], study: dict[str, Any], setup_: Setup, designs: dict,
                  settings: Settings) -> dict[str, Any]:
    """The kappa sweep ``sweep`` with the brackets :func:`kappa_sweep` left empty
    (``shared_bracket=True``) filled in: from the realization study ``study`` where it
    bracketed the same loop at that ``kappa`` (the same function of the same inputs, so
    the same numbers), else computed here (the study failed or was not run)."""
    if not sweep.get("available"):
        return sweep
    wc = study.get("worst_case") if study.get("available") else None
    same = (wc is not None and study.get("design") == sweep.get("design")
            and study.get("uncertainty_scale") == sweep.get("uncertainty_scale"))
    out = []
    for k, entry in zip(sweep["kappas"], sweep["worst_case"], strict=True):
        if entry is None:
            if same and float(wc["kappa"]) == k:
                entry = _without_F(wc)
            else:
                _, ctrl, _, model, _ = _study_controller(designs, setup_)
                entry = _without_F(_worst_case_bracket(model, ctrl.K, k, settings))
        out.append(entry)
    return {**sweep, "worst_case": out}


def realization_claims(results: dict[str, Any]) -> list[Claim]:
    """The claims of Fig. 9: the gap and spread of the gamma_i, and the worst case over all
    admissible F.
    """
    out: list[Claim] = []
    add = collector(out)

    rz = _get(results, "realizations", default={}) or {}
    if rz.get("available"):
        spread = rz["relative_spread"]
        ours = (f"gamma = {_f(rz['gamma'])} ({rz['design']}); {rz['count_brl']} gamma_i in "
                f"[{_f(rz['min'], 5)}, {_f(rz['max'], 5)}], mean {_f(rz['mean'], 5)}")
        ok = bool(rz["all_below_gamma"] and rz["gamma_over_mean"] > 1.2)
        why = (f"gamma overestimates the mean gamma_i by {_f(rz['gamma_over_mean'])}x (paper "
               f"4.2x) and bounds {'every' if rz['all_below_gamma'] else 'NOT every'} gamma_i"
               + (f"; {rz['n_unstable']} realizations unstable" if rz.get("n_unstable") else ""))
        if rz.get("note"):
            why += "; " + rz["note"]
        add("realizations_gap", "the robust design's gamma significantly overestimates the "
            "realizations' bounds gamma_i (kappa = 1)", "gamma = 0.092 vs gamma_i ~ 0.0217",
            ours, ok, why)
        ok = bool(spread < 0.02)
        rel = rz.get("uncertainty_relative") or {}
        why = (f"the gamma_i spread by {_f(100 * spread)} % of their mean (paper 0.5 %)")
        if not ok and rel:
            why += ("; our uncertainty blocks (fitted to a few per cent of physical uncertainty) "
                    "allow relative changes ||M_i|| ||N_i|| / ||nominal|| of "
                    + ", ".join(f"{k} {_f(100 * v)} %" for k, v in rel.items())
                    + "; they move this closed loop's norm by that much (the paper's blocks, "
                    "Appendix A, cannot be used: their signs were lost)")
        add("realizations_spread", "the gamma_i have a narrow distribution (differ in the third "
            "significant figure)", "all gamma_i in [0.02167, 0.02178]",
            f"relative spread (max - min) / mean = {_f(spread)}", ok, why)
    else:
        for cid, claim in (("realizations_gap", "the robust design's gamma significantly "
                            "overestimates the realizations' bounds gamma_i (kappa = 1)"),
                           ("realizations_spread", "the gamma_i have a narrow distribution")):
            add(cid, claim, "gamma = 0.092; all gamma_i in [0.02167, 0.02178]", "n/a", None,
                rz.get("reason", "not run"))

    wc = rz.get("worst_case") if rz.get("available") else None
    if wc:
        g, lo, up = rz["gamma"], wc["lower"], wc["upper"]
        fin = math.isfinite(lo) and math.isfinite(up)
        ours = (f"gamma = {_f(g)}; worst case over ||F_i||_2 <= 1 in [{_f(lo, 4)}, {_f(up, 4)}] "
                f"(lower: exact norm of a worst F found; upper: {wc['upper_method']}, fixed-K "
                f"LMI (15) {_f(wc['upper_fixed_K_lmi'], 4)}, scaled small gain "
                f"{_f(wc['upper_mu'], 4)})")
        ok = bool(fin and lo <= up * (1 + 1e-6) and up <= g * (1 + 1e-6))
        if fin:
            why = (f"gamma is {_f(g / up)}x to {_f(g / lo)}x the true worst case; the "
                   f"{rz['count']} samples reach at most {_f(rz['exact_stats']['max'], 4)} "
                   f"({_f(100 * (1 - rz['exact_stats']['max'] / lo))} % below the worst case)")
        else:
            why = "the worst case is unbounded (a destabilizing F exists)"
        sm = rz.get("stability_margin") or {}
        if sm:
            why += (f"; robust stability margin kappa in [{_f(sm.get('lower'), 4)}, "
                    f"{_f(sm.get('upper'), 4)}]")
        add("worst_case", "how conservative is the design's gamma (worst case over all "
            "admissible F, not samples)", "gamma bounds every realization (Theorem 1; the "
            "paper checks it on sampled gamma_i only)", ours, ok,
            why)

    return out


def kappa_claims(results: dict[str, Any]) -> list[Claim]:
    """The claim of Fig. 10: the spread of gamma_i against kappa."""
    out: list[Claim] = []
    add = collector(out)

    kz = _get(results, "kappa_sweep", default={}) or {}
    if kz.get("available"):
        fit = kz["fit"]
        ok = bool(fit["r2"] > 0.95 and fit["slope"] > 0)
        ours = (f"spread of gamma_i over kappa {kz['kappas']}: "
                f"{', '.join(_f(s) for s in kz['spread'])}; linear fit slope {_f(fit['slope'])}, "
                f"R^2 = {_f(fit['r2'], 4)}")
        why = ("the spread grows linearly with kappa (R^2 > 0.95)" if ok else
               "the spread is not linear in kappa over the whole range (R^2 <= 0.95 or not "
               "growing)")
        f1 = kz.get("fit_le1") or {}
        if f1.get("r2") is not None and math.isfinite(float(f1["r2"])):
            why += (f"; over kappa <= 1 (inside the design's guarantee) R^2 = {_f(f1['r2'], 4)}"
                    + (" and it grows faster beyond" if not ok and f1["r2"] > 0.95 else ""))
    else:
        ok, ours, why = None, "n/a", kz.get("reason", "not run")
    add("kappa", "spread of gamma_i grows linearly with kappa (K designed for kappa = 1)",
        "Fig. 10: linear growth", ours, ok, why)

    return out
