"""``hinfwalk gait ROBOT --gait trot|crawl --out DIR``: DIR/gait.json, DIR/trajectory.npz."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hinfwalk.gait.reference import generate_gait, save_gait


def _figure(g, path: Path) -> None:
    """Contact schedule, normal forces and torque ratios over the period (gait.png)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 6.5))
    FigureCanvasAgg(fig)
    ax = fig.subplots(3, 1, sharex=True)
    for i, leg in enumerate(g.legs):
        on = g.contact[:, i]
        ax[0].fill_between(g.t, i - 0.4, i + 0.4, where=on, step="post", color=f"C{i}")
        ax[1].plot(g.t, g.forces[:, i, 2], color=f"C{i}", label=leg)
    ax[0].set_yticks(range(len(g.legs)), g.legs)
    ax[0].set_title(f"{g.robot} {g.gait}: stance (filled), {g.speed:g} m/s, period {g.period:g} s")
    ax[1].set_ylabel("normal force [N]")
    ax[1].legend(ncol=4, fontsize=8)
    ax[2].plot(g.t, np.abs(g.u).max(axis=1))
    ax[2].set_ylabel("max |u| [N m]")
    ax[2].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def run(args) -> int:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # small matrices: one thread is faster
        return _run(args)


def _run(args) -> int:
    g = generate_gait(
        args.robot,
        args.gait,
        speed=args.speed,
        period=args.period,
        duty=args.duty,
        step_height=args.step_height,
        rate=args.rate,
        mu=args.mu,
    )
    out = Path(args.out)
    p_json, p_npz = save_gait(g, out)
    _figure(g, out / "gait.png")
    c = g.info["check"]
    print(
        f"{g.robot} {g.gait}: {g.knots} knots at {g.rate:g} Hz, {g.speed:g} m/s, period "
        f"{g.period:g} s, duty {g.duty:g}; dynamics residual {c['dynamics_residual']:.1e}, "
        f"stance foot speed {c['stance_velocity']:.1e} m/s, friction use "
        f"{c['cone_ratio']:.2f} of mu = {g.mu:g}, torque {c['torque_ratio']:.2f} of the limits "
        f"-> {p_json}, {p_npz}"
    )
    return 0
