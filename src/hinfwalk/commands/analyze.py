"""``hinfwalk analyze --model M --controller C [--kappa 1] [--samples 200] [--seed 0] --out A``.

Brackets the worst-case gain of the controller over the admissible uncertainty
``||F_i||_2 <= kappa`` (:func:`hinfwalk.analysis.worst_case`: a sampled controller on its
sampled loop, with ``K_u``, the delay and integral action; a continuous one on
``u = K r``) and writes
``A/analysis.json`` and ``A/analysis.png`` (the sampled gains' histogram with the lower and
upper bounds and the design's gamma). Non-finite numbers are written as the strings
``"inf"`` / ``"nan"`` (strict JSON, as in controller.json). Progress goes to stderr, a summary
to stdout.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hinfwalk._io import write_atomic
from hinfwalk.design.types import json_safe
from hinfwalk.errors import InputError


def _fmt(x) -> str:
    return "nan" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.4g}"


def histogram_figure(result, path: Path) -> Path:
    """The sampled gains with the bracket and the design's gamma (log axis)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    s = np.asarray(result.samples, dtype=float)
    s = s[np.isfinite(s)]
    fig, ax = plt.subplots(figsize=(7, 4))
    vals = [v for v in (result.lower, result.upper, result.design_gamma, *(s.tolist() or [1.0]))
            if math.isfinite(v) and v > 0]
    lo, hi = min(vals) / 1.5, max(vals) * 1.5
    if s.size:
        ax.hist(s, bins=np.geomspace(max(s.min() / 1.05, lo), s.max() * 1.05, 30),
                color="#9ecae1", edgecolor="#3182bd", label=f"{s.size} sampled realizations")
    for v, style, lab in ((result.lower, "-", "lower bound (worst F found)"),
                          (result.upper, "--", f"upper bound ({result.upper_method})"),
                          (result.design_gamma, ":", "design gamma")):
        if math.isfinite(v):
            ax.axvline(v, linestyle=style, color="k" if style != ":" else "#d62728", label=lab)
    ax.set_xscale("log")
    ax.set_xlim(lo, hi)
    ax.set_xlabel(r"$\|G_F\|_\infty$ ($\rho \to z$)")
    ax.set_ylabel("count")
    ax.set_title(f"Worst case over $\\|F_i\\|_2 \\leq {result.kappa:g}$: "
                 f"[{_fmt(result.lower)}, {_fmt(result.upper)}]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)
    return path


def run(args) -> int:
    from hinfwalk._progress import say
    from hinfwalk.analysis.worstcase import worst_case
    from hinfwalk.commands.design import load
    from hinfwalk.design.types import load_controller

    model = load(args.model)
    cpath = Path(args.controller)
    if cpath.is_dir():
        cpath = cpath / "controller.json"
    if not cpath.exists():
        raise InputError(f"--controller {args.controller}: no such file (give a controller.json "
                         "written by 'hinfwalk design')")
    ctrl = load_controller(cpath)
    res = worst_case(model, ctrl, args.kappa, samples=args.samples, seed=args.seed,
                     workers=getattr(args, "workers", None),
                     scheduler=getattr(args, "scheduler", None),
                     progress=lambda m: say(f"hinfwalk analyze: {m}"))
    out = Path(args.out)
    doc = res.to_dict()
    # strict JSON: non-finite numbers as the strings "inf" / "nan" (as controller.json)
    jpath = write_atomic(out / "analysis.json",
                         json.dumps(json_safe(doc), indent=2, allow_nan=False) + "\n")
    fpath = histogram_figure(res, out / "analysis.png")
    wc, sm, lp = doc["worst_case"], doc["stability_margin"], doc.get("loop")
    sampled_line = [] if lp is None else [
        f"sampled loop at {lp['rate_hz']:g} Hz, {lp['delay_samples']} sample(s) late"
        + (", integral action" if lp["integral_rows"] else "")
        + f": nominal exact discrete norm {_fmt(lp['nominal_hinf_norm'])}; the worst F with "
        f"its plant discretized exactly: {_fmt(lp['lower_exact_zoh'])}"]
    print("\n".join([
        *sampled_line,
        f"worst case over ||F_i||_2 <= {res.kappa:g} for {model.name}: "
        f"[{_fmt(wc['lower'])}, {_fmt(wc['upper'])}] (upper from {wc['upper_method']}: "
        f"fixed-K LMI {_fmt(wc['upper_fixed_K_lmi'])}, scaled small gain {_fmt(wc['upper_mu'])}; "
        f"ratio {_fmt(wc['ratio_upper_lower'])}), peak at {_fmt(wc['peak_frequency_rad_s'])} "
        "rad/s",
        (f"  design gamma {_fmt(res.design_gamma)} = {_fmt(res.design_gamma / res.upper)}x the "
         "upper bound" if math.isfinite(res.upper) else
         "  no upper bound proven: neither bound certifies this kappa, and no destabilizing F "
         f"was found below kappa = {_fmt(res.margin_upper)}"
         if math.isfinite(res.margin_upper) and res.margin_upper > res.kappa else
         "  the worst case is unbounded: an admissible F destabilizes the loop (kappa beyond "
         "the stability margin)")
        + f"; {doc['samples']['count']} samples reach at most {_fmt(doc['samples']['max'])}",
        "  worst F: " + ", ".join(
            f"||F{i + 1}|| = {_fmt(float(np.linalg.norm(F, 2)))}"
            for i, F in enumerate(res.lower_F)),
        f"  robust stability margin kappa in [{_fmt(sm['lower'])}, {_fmt(sm['upper'])}]",
        f"  -> {jpath}, {fpath}",
    ]))
    return 0
