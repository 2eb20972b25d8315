"""``hinfwalk simulate --controller C --engine E --scenario S --out DIR``.

Writes into ``DIR``:

* ``trajectory.npz``: every recorded array (``t``, ``q``, ``v``, ``r``, ``u``,
  ``forces``, ``d`` for the robot engines; ``t``, ``x``, ``z``, ``w``, ``d`` for the
  linear one) and ``meta`` (a JSON string: engine, scenario, method, metrics, units);
* ``trajectory.csv``: the same records side by side, ``#`` comment lines first
  (engine, scenario, units), then one header line of column names;
* ``trajectory.png``: a plot of the run;
* ``summary.json``: the metrics (steady-state error, peak torque, contact feasibility
  with the first lift/slip time, constraint drift, ...).

The model is ``--model`` (a model.json or ``flat-quadruped``) if given, else the
built-in flat quadruped when the controller was designed on it (its
``model_name``). Engines: ``linear`` (the model's closed loop,
:mod:`hinfwalk.simulate.linear`, scenarios ``offset``, ``sine``, ``square``, ``rest``),
``nonlinear`` (:mod:`hinfwalk.simulate.nonlinear`) and ``mujoco``
(:mod:`hinfwalk.simulate.mujoco_sim`), every scenario of
:mod:`hinfwalk.simulate.scenarios`.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from hinfwalk._io import dumps, write_atomic
from hinfwalk.errors import InputError

ENGINES = ("linear", "nonlinear", "mujoco")
#: Scenarios the linear model can represent, and the disturbance each one uses.
LINEAR_SCENARIOS = {"rest": "none", "offset": "none", "sine": "sines", "square": "square"}


def _clean(x):
    from hinfwalk.design.types import json_safe as clean

    return clean(x)


def resolve_model(controller, model_arg: str | None):
    """The model a controller runs on (see the module docstring)."""
    from hinfwalk.commands.design import load

    if model_arg:
        model = load(model_arg)
    else:
        name = controller.model_name or ""
        if name not in ("", "flat-quadruped"):
            raise InputError(
                f"the controller was designed on model {name!r}: give its model.json with --model"
            )
        from hinfwalk.model.flat_quadruped import flat_quadruped_model

        model = flat_quadruped_model()
    K = np.asarray(controller.K)
    if K.shape != (model.n_input, model.n_active):
        raise InputError(
            f"the controller's K is {K.shape[0]} x {K.shape[1]}, the model "
            f"{model.name!r} needs {model.n_input} x {model.n_active} (inputs x active "
            "states): give the model the controller was designed on (--model)"
        )
    # a robot's model (go2 and g1 both have 12 x 12 gains): the names must match too
    name = controller.model_name or ""
    robot_backed = "urdf" in (model.parameters or {}) or model.name == "flat-quadruped"
    if robot_backed and name and model.name and name != model.name:
        raise InputError(
            f"the controller was designed on model {name!r}, the model given is "
            f"{model.name!r}: give the model.json it was designed on (--model)"
        )
    return model


def simulate_linear_engine(controller, model, scenario: str, duration: float | None):
    """The linear closed loop of the paper's experiment: arrays and a summary."""
    from hinfwalk.simulate import linear as lin
    from hinfwalk.simulate.scenarios import ALIASES

    key = ALIASES.get(scenario, scenario)
    if key not in LINEAR_SCENARIOS:
        raise InputError(
            f"scenario {scenario!r} is not a linear-model experiment (the linear engine runs "
            f"{', '.join(LINEAR_SCENARIOS)}); use --engine nonlinear or mujoco for it"
        )
    rho = np.zeros(model.n_static) if key == "rest" else lin.static_state(model)
    r0 = np.zeros(model.n_active) if key == "rest" else lin.initial_active_state(model)
    kw = {"t_final": duration} if duration else {}
    if duration:
        kw["max_t_final"] = duration
    if getattr(controller, "sampling", None):  # the sampled law, at its own rate
        resp = lin.simulate_law(
            controller, model, rho, disturbance=LINEAR_SCENARIOS[key], r0=r0,
            direction="rho" if key != "rest" else "ones", **kw,
        )
    else:
        system = lin.closed_loop_of(controller, model)
        resp = lin.simulate(
            system, rho, disturbance=LINEAR_SCENARIOS[key], x0=r0,
            direction="rho" if key != "rest" else "ones", **kw,
        )
    arrays = {"t": resp.t, "x": resp.x, "z": resp.z, "w": resp.w, "d": resp.d, "rho": resp.rho}
    if getattr(controller, "sampling", None):
        n, m = model.n_active, model.n_input
        arrays["u"] = resp.x[:, n:n + m]  # held torque deviation u - u0
    metrics = {
        **resp.summary(),
        "ss_error": resp.z_final if key != "sine" and key != "square" else resp.z_rms_window,
        "peak_z": float(np.max(np.linalg.norm(resp.z, axis=1))),
    }
    return arrays, metrics


def _csv_text(header_lines: list[str], columns: list[str], table: np.ndarray) -> str:
    buf = io.StringIO()
    for line in header_lines:
        buf.write(f"# {line}\n")
    np.savetxt(buf, table, delimiter=",", header=",".join(columns), comments="", fmt="%.10g")
    return buf.getvalue()


def plot_robot_run(res, path: Path, title: str) -> Path:
    """PNG of a robot run: active-state error, joint angles, torques, contact forces."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = res.t
    fig, ax = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True)
    a = ax[0, 0]
    for i in range(res.r.shape[1]):
        a.plot(t, res.r[:, i], lw=1, label=f"$r_{{{i + 1}}}$")
    a.plot(t, np.linalg.norm(res.r, axis=1), "k", lw=1.8, label=r"$\|r\|$")
    a.set_ylabel("active-state error r\n(m, rad; m/s, rad/s)")
    a.legend(ncol=4, fontsize=8, loc="upper right")
    a.set_title("active states (controller's view)")
    a = ax[0, 1]
    names = ["x [m]", "z [m]", "pitch [rad]", "hip front [rad]", "knee front [rad]",
             "hip rear [rad]", "knee rear [rad]"]
    q0 = np.asarray(res.extra.get("q0_model", res.q[0]))
    if res.q.shape[1] != len(names):  # a URDF robot: its joints (tangent error, no legend)
        names = []
        dq = res.q - q0[None, :] if res.q.shape[1] == q0.size else res.q
        if res.q.shape[1] == res.v.shape[1] + 1:  # free flyer: skip the quaternion
            dq = np.delete(dq, [3, 4, 5, 6], axis=1)
        for i in range(dq.shape[1]):
            a.plot(t, dq[:, i], lw=0.8)
    for i in range(res.q.shape[1] if names else 0):
        a.plot(t, res.q[:, i] - q0[i], lw=1, label=names[i] if i < len(names) else f"q{i}")
    a.set_ylabel("q - q0 (m, rad)")
    if names:
        a.legend(ncol=2, fontsize=8, loc="upper right")
    a.set_title("configuration error")
    a = ax[1, 0]
    jn = ["hip front", "knee front", "hip rear", "knee rear"] if res.u.shape[1] == 4 else []
    for i in range(res.u.shape[1]):
        a.plot(t, res.u[:, i], lw=1, label=jn[i] if i < len(jn) else f"u{i}")
    a.set_ylabel("joint torque u [N m]")
    a.set_xlabel("time t [s]")
    a.legend(ncol=2 if res.u.shape[1] <= 4 else 4, fontsize=7, loc="upper right")
    a.set_title(f"torques (peak {res.metrics.get('peak_torque', math.nan):.3g} N m)")
    a = ax[1, 1]
    mu = res.scenario.get("friction", 0.7)
    contacts = res.extra.get("contacts") or []
    wrench = bool(contacts) and res.forces.shape[1] == 6 * len(contacts)
    for j, foot in enumerate(contacts if wrench else ()):  # 3-D robots: normal / tangential
        W = res.forces[:, 6 * j : 6 * j + 6]
        (ln,) = a.plot(t, W[:, 2], lw=1.2, label=f"{foot} $f_z$")
        a.plot(t, np.hypot(W[:, 0], W[:, 1]), "--", lw=1, color=ln.get_color(),
               label=f"{foot} $|f_t|$")
        a.plot(t, mu * W[:, 2], ":", lw=0.8, color=ln.get_color())
    for j, foot in enumerate(() if wrench else ("front", "rear")):
        if res.forces.shape[1] >= 2 * j + 2:
            (ln,) = a.plot(t, res.forces[:, 2 * j + 1], lw=1.2, label=f"{foot} normal $f_z$")
            a.plot(t, res.forces[:, 2 * j], "--", lw=1, color=ln.get_color(),
                   label=f"{foot} tangential $f_x$")
            a.plot(t, mu * res.forces[:, 2 * j + 1], ":", lw=0.8, color=ln.get_color(),
                   label=rf"{foot} cone $\pm\mu f_z$")
            a.plot(t, -mu * res.forces[:, 2 * j + 1], ":", lw=0.8, color=ln.get_color())
    tv = res.metrics.get("lift_or_slip_time")
    if tv is not None:
        for b in ax.ravel():
            b.axvline(tv, color="r", lw=1, ls="-.")
        a.text(tv, a.get_ylim()[1], " first lift/slip", color="r", va="top", fontsize=8)
    a.axhline(0, color="k", lw=0.5)
    a.set_ylabel("ground force on the robot [N]")
    a.set_xlabel("time t [s]")
    a.legend(ncol=2, fontsize=7, loc="lower right")
    feas = "feasible" if res.metrics.get("contact_feasible") else "LIFT/SLIP"
    a.set_title(f"contact forces ({feas}, mu = {mu:g})")
    for b in ax.ravel():
        b.grid(alpha=0.3)
    div = res.metrics.get("divergence")
    if res.metrics.get("diverged") and div:
        title += f": the robot FELL at t = {div['time']:.3f} s ({div['reason']})"
    else:
        title += f": steady-state error {res.metrics.get('ss_error', math.nan):.3g}"
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_linear_run(arrays: dict, metrics: dict, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, z, d = arrays["t"], arrays["z"], arrays["d"]
    fig, ax = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True,
                           gridspec_kw={"height_ratios": [3, 1]})
    for i in range(z.shape[1]):
        ax[0].plot(t, z[:, i], lw=1, label=f"$r_{i + 1}$")
    ax[0].plot(t, np.linalg.norm(z, axis=1), "k", lw=1.8, label=r"$\|r\|$")
    ax[0].set_ylabel("active-state error z = C r\n(m, rad; m/s, rad/s)")
    ax[0].legend(ncol=4, fontsize=8, loc="upper right")
    ax[0].set_title(f"linear model, ||rho|| = {metrics.get('rho_norm', math.nan):.3g}, "
                    f"||r(end)|| = {metrics.get('z_final', math.nan):.3g}")
    ax[1].plot(t, d, "C3", lw=1.2, label="d(t)")
    ax[1].set_ylabel("disturbance d(t)\n(static-state units)")
    ax[1].set_xlabel("time t [s]")
    ax[1].legend(loc="upper right")
    for b in ax:
        b.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_robot_run(res, out: Path, title: str) -> dict[str, Path]:
    """Write npz, CSV, PNG and summary.json of a robot run into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    contacts = res.extra.get("contacts") or []
    wrench = bool(contacts) and res.forces.shape[1] == 6 * len(contacts)
    meta = _clean({
        "engine": res.engine, "scenario": res.scenario, "method": res.method,
        "metrics": res.metrics,
        "units": {"t": "s", "q": "m (x, z), rad (pitch, joints)", "v": "m/s, rad/s",
                  "r": "tangent coordinates (m, rad; m/s, rad/s)", "u": "N m",
                  "forces": "N, ground on robot, [fx_front, fz_front, fx_rear, fz_rear]",
                  "d": "scaled disturbance s d(t) (static-state units)"},
    })
    if wrench:
        meta["contacts"] = list(contacts)
        meta["units"]["q"] = "Pinocchio configuration (free flyer: x y z [m], qx qy qz qw)"
        meta["units"]["v"] = "Pinocchio velocity (free flyer: base frame), m/s, rad/s"
        meta["units"]["forces"] = ("N, N m: ground on robot, [fx fy fz mx my mz] per contact "
                                   "(world axes, about the contact frame)")
    out_files = {}
    if res.extra.get("mjcf"):  # the MJCF that ran, to open in MuJoCo's viewer
        out_files["mjcf"] = out / "robot.xml"
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(out_files["mjcf"], res.extra["mjcf"])
    npz = out / "trajectory.npz"
    np.savez(npz, t=res.t, q=res.q, v=res.v, r=res.r, u=res.u, forces=res.forces, d=res.d,
             meta=json.dumps(meta))
    header = [
        f"hinfwalk simulate: engine={res.engine} scenario={res.scenario.get('name')} "
        f"method={res.method}",
        "units: t s; q_x q_z m; q_pitch and joints rad; v m/s rad/s; r tangent coordinates; "
        "u N m; f N (ground on robot); d static-state units",
    ]
    csv = out / "trajectory.csv"
    write_atomic(csv, _csv_text(header, res.columns(), res.table()))
    png = plot_robot_run(res, out / "trajectory.png", title)
    summary = out / "summary.json"
    write_atomic(summary, dumps(meta))
    return {"npz": npz, "csv": csv, "png": png, "summary": summary, **out_files}


def run_schedule(args) -> int:
    """The ``--schedule`` branch of ``hinfwalk simulate``."""
    from hinfwalk.schedule.sim import simulate_schedule

    if getattr(args, "controller", None):
        raise InputError("give either --controller or --schedule, not both")
    duration = args.duration
    if duration is not None and not (duration > 0 and math.isfinite(duration)):
        raise InputError(f"--duration must be a positive number of seconds, got {duration}")
    res, _ = simulate_schedule(args.schedule, args.engine, args.scenario, duration=duration,
                               rate=getattr(args, "rate", None) or 1000.0,
                               delay_samples=1 if getattr(args, "delay", None) is None
                               else args.delay)
    out = Path(args.out)
    title = f"gain schedule {args.schedule}, {args.engine} engine, scenario '{args.scenario}'"
    write_robot_run(res, out, title)
    with np.load(out / "trajectory.npz") as z:
        arrays = dict(z)
    np.savez(out / "trajectory.npz", **arrays, pose_reference=res.extra["pose_reference"],
             pose_measured=res.extra["pose_measured"])
    m = res.metrics
    s = m["schedule"]
    state = ("DIVERGED (fell) at t = {:.3f} s".format(m["divergence"]["time"]) if m["diverged"]
             else f"stood, ss error {m['ss_error']:.4g}")
    extra = ""
    if "height_visited" in s:
        extra = (f", height {s['height_visited'][0]:.4f} .. {s['height_visited'][1]:.4f} m "
                 f"(max |h - h_ref| {s['max_height_error']:.2e} m)")
    flag = "contacts feasible" if m["contact_feasible"] else (
        f"FOOT LIFT/SLIP at t = {m['lift_or_slip_time']:.3f} s")
    print(f"{args.engine} {args.scenario} with the schedule: {state}{extra}, peak torque "
          f"{m['peak_torque']:.4g} N m, {flag}; wrote {out}")
    return 0 if not m["diverged"] else 1


def run(args) -> int:
    from hinfwalk.design.types import load_controller
    from hinfwalk.simulate.scenarios import make_scenario

    engine = args.engine
    if engine not in ENGINES:
        raise InputError(f"unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")
    duration = args.duration
    if duration is not None and not (duration > 0 and math.isfinite(duration)):
        raise InputError(f"--duration must be a positive number of seconds, got {duration}")
    if getattr(args, "schedule", None):
        return run_schedule(args)
    if not args.controller:
        raise InputError("give --controller controller.json (or --schedule SCHEDULE_DIR)")
    from hinfwalk.commands.walk import is_periodic, run_walk

    if is_periodic(args.controller):
        return run_walk(args)
    controller = load_controller(args.controller)
    model = resolve_model(controller, args.model)
    out = Path(args.out)
    title = f"{controller.method} design, {engine} engine, scenario '{args.scenario}'"
    if engine == "linear":
        if getattr(args, "torque_limit", None) is not None:
            raise InputError("--torque-limit is a setting of the robot engines (nonlinear, "
                             "mujoco); the linear engine has no saturation")
        arrays, metrics = simulate_linear_engine(controller, model, args.scenario, duration)
        out.mkdir(parents=True, exist_ok=True)
        meta = _clean({"engine": "linear", "scenario": args.scenario,
                       "method": controller.method, "metrics": metrics})
        np.savez(out / "trajectory.npz", **arrays, meta=json.dumps(meta))
        z = arrays["z"]
        cols = ["t"] + [f"z_{i}" for i in range(z.shape[1])] + ["d"]
        table = np.column_stack([arrays["t"], z, arrays["d"]])
        header = [f"hinfwalk simulate: engine=linear scenario={args.scenario} "
                  f"method={controller.method}",
                  "units: t s; z = C r tangent coordinates (m, rad; m/s, rad/s); d static-state "
                  "units"]
        write_atomic(out / "trajectory.csv", _csv_text(header, cols, table))
        plot_linear_run(arrays, metrics, out / "trajectory.png", title)
        write_atomic(out / "summary.json", dumps(meta))
        print(f"linear {args.scenario}: ||r(end)|| = {metrics['z_final']:.4g}; wrote {out}")
        return 0
    kw = {} if duration is None else {"duration": duration}
    scenario = make_scenario(args.scenario, model, **kw)
    samp = getattr(controller, "sampling", None)
    rate = getattr(args, "rate", None)
    delay = getattr(args, "delay", None)
    if samp:  # a sampled law runs at its own rate, one sample late
        if rate is not None and abs(rate - float(samp["rate_hz"])) > 1e-9 * rate:
            raise InputError(f"--rate {rate:g}: the controller's law is designed for "
                             f"{float(samp['rate_hz']):g} Hz (omit --rate to use it)")
        if delay == 0:
            raise InputError("--delay 0: the controller's sampled law runs one sample late")
        rate = float(samp["rate_hz"])
    sim_kw = {"rate": rate or 1000.0}
    if delay is not None:
        sim_kw["delay_samples"] = delay
    lim = getattr(args, "torque_limit", None)
    if lim is not None:
        lim_arr = np.asarray(lim, dtype=float)
        if lim_arr.size not in (1, model.n_input) or not np.all(lim_arr > 0):
            raise InputError(f"--torque-limit takes one positive value or one per joint "
                             f"({model.n_input}); got {lim}")
        sim_kw["torque_limit"] = float(lim_arr[0]) if lim_arr.size == 1 else lim_arr
    if engine == "nonlinear":
        from hinfwalk.simulate.nonlinear import simulate_nonlinear

        res = simulate_nonlinear(controller, model, scenario, **sim_kw)
    else:
        from hinfwalk.simulate.mujoco_sim import simulate_mujoco

        res = simulate_mujoco(controller, model, scenario, **sim_kw)
    write_robot_run(res, out, title)
    m = res.metrics
    flag = "contacts feasible" if m["contact_feasible"] else (
        f"FOOT LIFT/SLIP at t = {m['lift_or_slip_time']:.3f} s")
    state = "DIVERGED (fell) at t = {:.3f} s".format(m["divergence"]["time"]) if m["diverged"] \
        else f"ss error {m['ss_error']:.4g}"
    if not m["contact_feasible"]:
        ev = m["contact"]["events"][0]
        flag = f"{ev['kind'].upper()} of {ev['foot']} at t = {ev['time']:.3f} s"
    print(f"{engine} {scenario.name}: {state}, peak torque {m['peak_torque']:.4g} N m, {flag}; "
          f"wrote {out}" + (f" (MJCF: {out / 'robot.xml'})" if res.extra.get("mjcf") else ""))
    return 0
