"""A gain bound that is met: the outer bisection on the LMI's own gain bound.

The gain bounds of the SDPs ((B1): ``P >= eta I``, ``||U||_2 <= k eta``; (B1'):
``P >= e Er Er^T``, ``||Y||_2 <= k sqrt(e)``) imply ``||K||_2 <= k`` but are not equivalent
to it: at the optimum the returned gain can lie far below the asked bound (the bound
"binds" in the LMI while ``||K||_2`` does not reach it). :func:`meet_gain_bound` solves the
design again with the LMI's bound ``k' >= k`` moved until the returned gain lies in
``[gain_fill k, k]`` (docs/design.md, "Gain bounds that are met"). Every candidate is a
complete, certified design; the one returned satisfies ``||K||_2 <= k`` exactly on its
gain, and its ``options`` record both the asked bound and the LMI's bound that gave it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from hinfwalk.design.spec import DEFAULT_GAIN_FILL
from hinfwalk.design.types import Controller
from hinfwalk.errors import BoundInfeasibleError, DesignError

__all__ = ["MAX_FIT_SOLVES", "MAX_RELAX", "bound_infeasibility", "meet_gain_bound"]

#: Most solves the outer bisection adds to the first one.
MAX_FIT_SOLVES = 10
#: The bisection on a bound that fails looks up to this factor above the asked value.
MAX_RELAX = 1024.0
# the largest factor the LMI's bound is moved by in one step of the bracketing
_MAX_STEP = 8.0
# the first guess of d log ||K|| / d log k' (the gain grows slower than the LMI's bound)
_SLOPE0 = 0.5


def _gain(ctrl: Controller) -> float:
    return float(np.linalg.norm(ctrl.K, 2))


def meet_gain_bound(solve: Callable[[float], Controller], k: float, *,
                    fill: float | None = DEFAULT_GAIN_FILL,
                    max_solves: int = MAX_FIT_SOLVES) -> Controller:
    """The design at the asked gain bound ``k`` with ``||K||_2`` in ``[fill k, k]`` where
    the bound binds.

    Parameters
    ----------
    solve
        ``solve(k_lmi)``: the certified design with the LMI's gain bound at ``k_lmi``.
    k
        The asked bound on ``||K||_2``.
    fill
        The fraction of ``k`` the returned gain must reach where the bound binds
        (``None``: one solve, the LMI's bound alone).
    max_solves
        Most solves added to the first one.

    Returns
    -------
    Controller
        The first design when its gain already reaches ``fill k`` (or the bound does not
        bind: relaxing the LMI's bound leaves the gain below ``fill k``); otherwise the
        design of largest ``||K||_2 <= k`` found, with ``options["max_gain"] = k``,
        ``options["max_gain_lmi"]`` the LMI's bound that gave it and the solves counted
        in ``solver.n_solves``.
    """
    first = solve(k)
    if fill is None:
        return first
    g0 = _gain(first)
    if g0 >= fill * k:
        return first
    best, gbest, kbest = first, g0, k
    target = 0.5 * (1.0 + fill) * k  # aim at the middle of [fill k, k]
    lo, glo, hi, ghi = k, g0, math.inf, math.inf
    g, n = g0, 0
    kprev: float | None = None
    gprev = 0.0
    last_err: str | None = None
    while n < max_solves:
        if math.isinf(hi):  # bracket: extrapolate log g against log k' (slope 1/2 at first)
            slope = _SLOPE0
            if kprev is not None and glo > gprev > 0:
                slope = min(max(math.log(glo / gprev) / math.log(lo / kprev), 0.05), 1.0)
            step = (target / max(glo, 1e-300)) ** (1.0 / slope)
            kk = lo * min(max(step, 1.25), _MAX_STEP)
        elif math.isfinite(ghi) and ghi > glo > 0:  # log-log secant, kept inside the bracket
            t = math.log(target / glo) / math.log(ghi / glo)
            kk = lo * (hi / lo) ** min(max(t, 0.1), 0.9)
        else:
            kk = math.sqrt(lo * hi)
        n += 1
        try:
            c = solve(kk)
        except DesignError as exc:  # a failed solve above k: search below it
            last_err = f"{type(exc).__name__}: {str(exc)[:120]}"
            hi, ghi = kk, math.inf
            continue
        g_new = _gain(c)
        if g_new > k:
            hi, ghi = kk, g_new
        else:
            if g_new > gbest:
                best, gbest, kbest = c, g_new, kk
            if g_new >= fill * k:
                break
            if math.isinf(hi) and g_new <= g * (1 + 1e-3) and kk >= 4.0 * k:
                # relaxing the LMI's bound no longer moves the gain: the bound does not bind
                return first
            kprev, gprev = lo, glo
            lo, glo = kk, g_new
        g = g_new
    if best is first:
        return first
    msg = (f"gain bound met by an outer bisection on the LMI's bound: asked max_gain = {k:.6g}, "
           f"LMI bound {kbest:.6g} gives ||K||_2 = {gbest:.6g} ({n + 1} solves"
           + (f"; {last_err}" if last_err else "") + ")")
    cert = best.certificate
    cert = dataclasses.replace(cert, extra={**cert.extra, "max_gain": float(k),
                                            "max_gain_lmi": float(kbest)})
    info = dataclasses.replace(best.solver, n_solves=best.solver.n_solves + n,
                               messages=[*best.solver.messages, msg])
    options = {**best.options, "max_gain": float(k), "max_gain_lmi": float(kbest)}
    return dataclasses.replace(best, certificate=cert, solver=info, options=options)


def bound_infeasibility(solve: Callable[[float], Controller], k: float, exc: DesignError, *,
                        what: str, steps: int = 3, bound: str = "max_gain",
                        factor: float = 4.0,
                        options_at: Callable[[float], dict[str, float]] | None = None
                        ) -> BoundInfeasibleError | None:
    """Where the design fails at ``bound = k``: the bisection on the bound that shows
    where it becomes feasible, as a :class:`~hinfwalk.errors.BoundInfeasibleError`.

    The bound is relaxed by powers of ``factor`` up to :data:`MAX_RELAX` until ``solve``
    succeeds, then bisected (geometric) ``steps`` times between the last failure and the
    first success. ``None`` when no relaxed bound succeeds (the failure is not the bound's).
    The error's ``design`` attribute is the certified design at ``feasible_at``.
    ``options_at(v)`` gives the design options at the bound's value ``v`` where ``bound``
    stands for several (the error's ``feasible_options``; default ``{bound: v}``).
    """
    lo, hi, ok = k, None, None
    f = factor
    while f <= MAX_RELAX:
        try:
            ok = solve(k * f)
            hi = k * f
            break
        except DesignError:
            lo = k * f
            f *= factor
    if hi is None or ok is None:
        return None
    for _ in range(steps):
        mid = math.sqrt(lo * hi)
        try:
            ok = solve(mid)
            hi = mid
        except DesignError:
            lo = mid
    g = float(np.linalg.norm(ok.K, 2))
    opts = options_at(hi) if options_at is not None else {bound: hi}
    give = ", ".join(f"{name} >= {v:.6g}" for name, v in opts.items())
    err = BoundInfeasibleError(
        f"{what}: no design meets {bound} = {k:.6g} ({type(exc).__name__}: "
        f"{str(exc)[:160]}). A bisection on the bound: it fails at {lo:.6g} and succeeds at "
        f"{hi:.6g} (||K||_2 = {g:.6g}, gamma = {ok.gamma:.6g}, certified), so the bound must be "
        f"loosened by a factor between {lo / k:.3g} and {hi / k:.3g}: give {give}",
        bound=bound, asked=k, feasible_at=hi, failed_at=lo, feasible_options=opts)
    err.design = ok  # type: ignore[attr-defined]  # the certified design at feasible_at
    return err
