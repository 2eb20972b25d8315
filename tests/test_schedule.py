"""``hinfwalk schedule``: serial = local cluster = scheduler, interpolation on the physical
state, failing points, --resume after a kill, the midpoint check, an unreachable scheduler.

Everything binds to and talks to 127.0.0.1 only.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import hinfwalk
from hinfwalk.analysis.norms import hinf_norm
from hinfwalk.cli import main
from hinfwalk.design import design
from hinfwalk.design.types import load_controller
from hinfwalk.model.linear import ConstrainedLinearModel, load_model
from hinfwalk.schedule import GainSchedule, check_law, point_law, point_model
from hinfwalk.schedule.build import _coverage

# 3 x 3 flat-quadruped grid, nominal H-inf designs with poles |lambda| <= 200 rad/s (stable
# at 1 kHz), models without uncertainty blocks (hinf does not use them): ~0.1 s a point
GRID = ["height=0.40:0.46:3", "pitch=-0.1:0.1:3"]
ARGS = ["--model", "flat-quadruped", "--grid", *GRID, "--method", "hinf", "--max-pole", "200",
        "--no-uncertainty"]
# the same designs on a grid whose top row cannot be reached (legs of 2 x 0.3 m, body at
# 0.61 m)
BAD_GRID = ["height=0.40,0.45,0.61", "pitch=-0.1,0,0.1"]
BAD_ARGS = ["--model", "flat-quadruped", "--grid", *BAD_GRID, *ARGS[5:]]
SRC = str(Path(hinfwalk.__file__).resolve().parents[1])


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = SRC + os.pathsep + env.get("PYTHONPATH", "")
    env["OMP_NUM_THREADS"] = "1"
    return env


def _gains(out: Path) -> dict[tuple[int, ...], np.ndarray]:
    data = json.loads((out / "schedule.json").read_text())
    return {tuple(p["index"]): load_controller(out / p["dir"]).K
            for p in data["points"] if p["status"] == "ok"}


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("sched") / "serial"
    assert main(["schedule", *ARGS, "--out", str(out)]) == 0
    return out


def _same_schedule(a: Path, b: Path) -> None:
    ga, gb = _gains(a), _gains(b)
    assert set(ga) == set(gb) and len(ga) == 9
    for idx in ga:
        # the same task on the same inputs, single-threaded BLAS: equal up to round-off
        np.testing.assert_allclose(gb[idx], ga[idx], rtol=0, atol=1e-12 * np.abs(ga[idx]).max())


def test_serial_schedule_files_and_certificates(serial):
    data = json.loads((serial / "schedule.json").read_text())
    assert {"axes", "method", "options", "points", "midpoints", "coverage"} <= set(data)
    assert data["complete"] and data["method"] == "hinf" and len(data["points"]) == 9
    assert data["axes"]["height"] == pytest.approx([0.40, 0.43, 0.46])
    assert data["options"]["max_pole"] == 200 and data["options"]["rate"] == 1000
    for p in data["points"]:
        assert p["status"] == "ok" and p["certificate_valid"] and p["worker"] == "local"
        assert p["sampled_stable"] is True and p["wall_time_s"] > 0
        model = load_model(serial / p["dir"] / "model.json")
        assert model.pose["pitch"] == pytest.approx(p["pose"]["pitch"])
        assert model.pose["body"][1] == pytest.approx(p["pose"]["height"])
        ctrl = load_controller(serial / p["dir"])
        # the certificate's exact norm, recomputed on the stored K and model
        A = model.A_r + model.B @ ctrl.K
        assert hinf_norm(A, model.A_rho, model.C) == pytest.approx(p["hinf_norm"], rel=1e-8)
        assert p["hinf_norm"] <= p["gamma"] * (1 + 1e-6)
    assert len(data["midpoints"]) == 4
    assert data["coverage"]["cells"] == 4 and data["coverage"]["share_stable"] == 1.0


def test_local_cluster_equals_serial(serial, tmp_path):
    out = tmp_path / "w2"
    assert main(["schedule", *ARGS, "--workers", "2", "--out", str(out)]) == 0
    _same_schedule(serial, out)
    data = json.loads((out / "schedule.json").read_text())
    workers = set(data["execution"]["workers"])
    assert data["execution"]["mode"] == "local-cluster" and len(workers) == 2
    assert all(w.startswith("tcp://127.0.0.1:") for w in workers)
    assert {p["worker"] for p in data["points"]} <= workers
    assert all(p["certificate_valid"] for p in data["points"])
    ref = json.loads((serial / "schedule.json").read_text())["midpoints"]
    for m, r in zip(data["midpoints"], ref, strict=True):
        assert m["worker"] in workers and m["hinf_norm"] == pytest.approx(r["hinf_norm"], rel=1e-12)


def _start(cmd: list[str], pattern: str, log: Path, timeout: float = 60.0):
    fh = log.open("w")
    proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=_env(),
                            cwd=str(log.parent))
    t0 = time.time()
    while time.time() - t0 < timeout:
        m = re.search(pattern, log.read_text())
        if m:
            return proc, m.group(1)
        if proc.poll() is not None:
            break
        time.sleep(0.2)
    proc.kill()
    raise AssertionError(f"{cmd[2:4]} did not start: {log.read_text()[-2000:]}")


def test_running_scheduler_equals_serial_and_names_its_worker(serial, tmp_path, monkeypatch,
                                                              capsys):
    py = [sys.executable, "-m", "dask"]
    sched, addr = _start([*py, "scheduler", "--host", "127.0.0.1", "--port", "0",
                          "--no-dashboard"], r"Scheduler at:\s+(tcp://127\.0\.0\.1:\d+)",
                         tmp_path / "scheduler.log")
    worker = None
    try:
        worker, waddr = _start([*py, "worker", addr, "--host", "127.0.0.1", "--nthreads", "1",
                                "--nworkers", "1", "--no-dashboard"],
                               r"Start worker at:\s+(tcp://127\.0\.0\.1:\d+)",
                               tmp_path / "worker.log")
        out = tmp_path / "remote"
        assert main(["schedule", *ARGS, "--scheduler", addr, "--out", str(out)]) == 0
        # a client of another version is refused before anything is written
        monkeypatch.setattr(hinfwalk, "__version__", "9.9.9")
        assert main(["schedule", *ARGS, "--scheduler", addr, "--out", str(tmp_path / "v")]) == 2
        err = capsys.readouterr().err
        assert "another hinfwalk version than this one (9.9.9)" in err and waddr in err
        assert not (tmp_path / "v").exists()
    finally:
        for proc in (worker, sched):
            if proc is not None:
                proc.send_signal(signal.SIGTERM)
        for proc in (worker, sched):
            if proc is not None:
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
    _same_schedule(serial, out)
    data = json.loads((out / "schedule.json").read_text())
    assert data["execution"]["mode"] == "scheduler" and data["execution"]["scheduler"] == addr
    # the address the worker printed when it started is the one recorded for every task
    assert {p["worker"] for p in data["points"]} == {waddr}
    assert {m["worker"] for m in data["midpoints"]} == {waddr}
    assert all(p["certificate_valid"] for p in data["points"])


def test_unreachable_scheduler_clear_error_nothing_written(tmp_path, capsys):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there now
    out = tmp_path / "never"
    t0 = time.perf_counter()
    rc = main(["schedule", *ARGS, "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(out)])
    assert time.perf_counter() - t0 < 10
    assert rc == 2 and not out.exists()
    err = capsys.readouterr().err
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in err
    assert main(["schedule", *ARGS, "--scheduler", "not an address", "--out", str(out)]) == 2
    assert "expected an address like tcp://" in capsys.readouterr().err and not out.exists()


# ---------------------------------------------------------------- interpolation
def test_interpolation_at_grid_points_and_between(serial):
    sched = GainSchedule.load(serial)
    data = json.loads((serial / "schedule.json").read_text())
    laws = {}
    for p in data["points"]:
        model = load_model(serial / p["dir"] / "model.json")
        K = load_controller(serial / p["dir"]).K
        law = sched.law(**p["pose"])
        own = point_law(model, K)
        np.testing.assert_allclose(law.Kx, own.Kx, rtol=0, atol=1e-12 * np.abs(own.Kx).max())
        np.testing.assert_allclose(law.x0, model.x0, atol=1e-15)
        np.testing.assert_allclose(law.u0, model.u0, atol=1e-12)
        # back on the point's own active states: K N^T N = K (N orthonormal)
        np.testing.assert_allclose(law.gain_on(model), K, atol=1e-9 * np.abs(K).max())
        laws[tuple(p["index"])] = own
    # between points: the bilinear formula written out by hand
    h, pt = 0.41, 0.02
    th, tp = (h - 0.40) / 0.03, (pt - 0.0) / 0.1
    want = ((1 - th) * (1 - tp) * laws[0, 1].Kx + th * (1 - tp) * laws[1, 1].Kx
            + (1 - th) * tp * laws[0, 2].Kx + th * tp * laws[1, 2].Kx)
    np.testing.assert_allclose(sched.law(height=h, pitch=pt).Kx, want, atol=1e-9)
    # negative control: neighbouring points' laws do differ, so the equalities above bite
    assert np.abs(laws[0, 1].Kx - laws[1, 1].Kx).max() > 1e-3 * np.abs(laws[0, 1].Kx).max()
    with pytest.raises(hinfwalk.InputError, match="outside the schedule's range"):
        sched.law(height=0.5, pitch=0.0)


def _rotated(model: ConstrainedLinearModel, R: np.ndarray) -> ConstrainedLinearModel:
    """The same model in the basis N R: r' = R^T r (C = I, so z' = R^T z, same norms)."""
    return ConstrainedLinearModel(
        name=model.name, A_r=R.T @ model.A_r @ R, B=R.T @ model.B, A_rho=R.T @ model.A_rho,
        C=np.eye(model.n_active), N=model.N @ R, N_perp=model.N_perp, x0=model.x0,
        u0=model.u0, parameters=model.parameters, pose=model.pose)


def test_rotated_null_space_bases_give_the_same_physical_law():
    m0 = point_model("flat-quadruped", {"height": 0.42}, {"uncertainty": None})
    m1 = point_model("flat-quadruped", {"height": 0.44}, {"uncertainty": None})
    R, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(6, 6)))
    m1r = _rotated(m1, R)
    np.testing.assert_allclose(m1r.N.T @ m1r.N, np.eye(6), atol=1e-13)
    k0 = design(m0, "hinf", max_pole=200).K
    k1 = design(m1, "hinf", max_pole=200).K
    k1r = design(m1r, "hinf", max_pole=200).K
    # the design itself is basis-free: on the rotated model it gives K R (to solver accuracy)
    np.testing.assert_allclose(k1r, k1 @ R, atol=1e-4 * np.abs(k1).max())
    assert np.abs(k1r - k1).max() > 0.1 * np.abs(k1).max()  # the raw gains differ
    axes = {"height": [0.42, 0.44]}
    plain = GainSchedule(axes, {(0,): point_law(m0, k0), (1,): point_law(m1, k1)})
    turned = GainSchedule(axes, {(0,): point_law(m0, k0), (1,): point_law(m1r, k1 @ R)})
    for h in (0.42, 0.425, 0.43, 0.44):
        a, b = plain.law(height=h), turned.law(height=h)
        np.testing.assert_allclose(b.Kx, a.Kx, atol=1e-11 * np.abs(a.Kx).max())
        np.testing.assert_allclose(b.u0, a.u0, atol=1e-12)
    # negative control: interpolating K itself mixes two bases and is another feedback
    naive = 0.5 * (k0 + k1 @ R) @ m0.N.T
    assert np.abs(naive - plain.law(height=0.43).Kx).max() > 0.1 * np.abs(naive).max()


# ---------------------------------------------------------------- midpoint check
def _toy(p: float) -> ConstrainedLinearModel:
    """r' = u + A_rho rho (A_r = 0, B = I): the closed loop is A_r + B K = K."""
    Q, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(4, 4)))
    return ConstrainedLinearModel(
        name="toy", A_r=np.zeros((2, 2)), B=np.eye(2), A_rho=0.1 * np.ones((2, 2)),
        C=np.eye(2), N=Q[:, :2], N_perp=Q[:, 2:], x0=np.array([0, 0, p, 0.0]), u0=np.zeros(2))


def test_midpoint_check_detects_an_unstable_interpolated_law():
    ka = np.array([[-1.0, 10.0], [0.0, -1.0]])  # stable (eigenvalues -1, -1)
    kb = np.array([[-1.0, 0.0], [10.0, -1.0]])  # stable
    axes = {"p": [0.0, 1.0]}
    for idx, K in ((0, ka), (1, kb)):
        assert check_law(_toy(float(idx)), point_law(_toy(float(idx)), K))["stable"]
    sched = GainSchedule(axes, {(0,): point_law(_toy(0.0), ka), (1,): point_law(_toy(1.0), kb)})
    (cell, pose), = sched.cells()
    assert pose == {"p": 0.5}
    mid = check_law(_toy(0.5), sched.law(**pose), rate=1000.0)
    # closed form: (ka + kb) / 2 = [[-1, 5], [5, -1]] has the eigenvalues 4 and -6
    assert mid["stable"] is False and mid["stable_continuous"] is False
    assert mid["max_real_eig"] == pytest.approx(4.0, abs=1e-12)
    assert mid["hinf_norm"] == np.inf
    # sampled with one sample of delay, per eigenvalue lam of K: r+ = r + T v, v+ = lam r,
    # so z^2 - z - T lam = 0 and the largest root is (1 + sqrt(1 + 4 T lam)) / 2
    assert mid["spectral_radius"] == pytest.approx((1 + np.sqrt(1 + 4e-3 * 4.0)) / 2, rel=1e-12)
    cov = _coverage(1, [{"status": "ok", **mid}])
    assert cov["unstable"] == 1 and cov["share_stable"] == 0.0
    # negative control: the same grid with one gain everywhere is stable at the centre
    same = GainSchedule(axes, {(0,): point_law(_toy(0.0), ka), (1,): point_law(_toy(1.0), ka)})
    ok = check_law(_toy(0.5), same.law(p=0.5), rate=1000.0)
    assert ok["stable"] and ok["max_real_eig"] == pytest.approx(-1.0, abs=1e-6)


def test_midpoint_check_at_a_grid_point_is_the_design_certificate(serial):
    data = json.loads((serial / "schedule.json").read_text())
    p = data["points"][4]
    model = load_model(serial / p["dir"] / "model.json")
    ctrl = load_controller(serial / p["dir"])
    res = check_law(model, GainSchedule.load(serial).law(**p["pose"]), rate=1000.0)
    assert res["static_leak"] < 1e-9 * np.abs(ctrl.K).max()  # K N^T N_perp = 0
    assert res["bias_torque"] < 1e-9 and res["equilibrium_shift"] < 1e-9
    assert res["hinf_norm"] == pytest.approx(ctrl.certificate.hinf_norm, rel=1e-8)
    sampled = ctrl.certificate.extra["sampled"]
    assert res["spectral_radius"] == pytest.approx(sampled["spectral_radius"], rel=1e-10)
    assert res["hinf_norm_discrete"] == pytest.approx(sampled["hinf_norm_discrete"], rel=1e-6)


# ---------------------------------------------------------------- failures and --resume
@pytest.fixture(scope="module")
def bad_serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("bad") / "s"
    assert main(["schedule", *BAD_ARGS, "--out", str(out)]) == 1  # some points failed
    return out


def test_unreachable_pose_recorded_rest_complete(bad_serial):
    data = json.loads((bad_serial / "schedule.json").read_text())
    assert data["complete"]
    by = {tuple(p["index"]): p for p in data["points"]}
    for (i, _j), p in by.items():
        if i == 2:
            assert p["status"] == "error" and p["error_type"] == "RobotError"
            assert "reaches" in p["error"] and not (bad_serial / p["dir"] / "model.json").exists()
        else:
            assert p["status"] == "ok" and p["certificate_valid"]
            assert (bad_serial / p["dir"] / "controller.json").is_file()
    mids = {tuple(m["cell"]): m for m in data["midpoints"]}
    assert mids[0, 0]["status"] == mids[0, 1]["status"] == "ok"
    assert mids[1, 0]["status"] == mids[1, 1]["status"] == "skipped"
    assert data["coverage"]["checked"] == 2 and data["coverage"]["not_checked"] == 2
    with pytest.raises(hinfwalk.InputError, match="no law at point"):
        GainSchedule.load(bad_serial).law(height=0.5, pitch=0.0)


def test_resume_after_kill_gives_the_same_schedule(bad_serial, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "hinfwalk", "schedule", *BAD_ARGS, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=_env())
    t0 = time.time()
    while len(list(out.glob("points/*/point.json"))) < 2 and time.time() - t0 < 120:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = {p.parent.name: p.stat().st_mtime_ns for p in out.glob("points/*/point.json")}
    assert 2 <= len(written) < 9, "the run was not killed mid-way"
    part = json.loads((out / "schedule.json").read_text())  # whole, thanks to atomic writes
    assert part["complete"] is False and len(part["points"]) <= len(written)
    assert main(["schedule", *BAD_ARGS, "--out", str(out)]) == 2  # exists: needs --resume
    assert main(["schedule", *BAD_ARGS, "--resume", "--out", str(out)]) == 1
    data = json.loads((out / "schedule.json").read_text())
    assert data["complete"] and data["execution"]["points_resumed"] == len(written)
    for name, mtime in written.items():  # not designed again
        assert (out / "points" / name / "point.json").stat().st_mtime_ns == mtime
    ref = json.loads((bad_serial / "schedule.json").read_text())
    ga, gb = _gains(bad_serial), _gains(out)
    assert set(ga) == set(gb) and len(ga) == 6
    for idx in ga:
        np.testing.assert_allclose(gb[idx], ga[idx], rtol=0, atol=1e-12 * np.abs(ga[idx]).max())
    assert [p["status"] for p in data["points"]] == [p["status"] for p in ref["points"]]
    assert [m["status"] for m in data["midpoints"]] == [m["status"] for m in ref["midpoints"]]
    for m, r in zip(data["midpoints"], ref["midpoints"], strict=True):
        if r["status"] == "ok":
            assert m["hinf_norm"] == pytest.approx(r["hinf_norm"], rel=1e-12)
    # other settings are refused on resume
    other = [a if a != "hinf" else "robust" for a in BAD_ARGS]
    assert main(["schedule", *other, "--resume", "--out", str(out)]) == 2


# ---------------------------------------------------------------- simulate --schedule
@pytest.mark.parametrize("engine", ["nonlinear", "mujoco"])
def test_simulate_schedule_sweeps_the_height_and_stands(serial, tmp_path, engine, capsys):
    out = tmp_path / engine
    rc = main(["simulate", "--schedule", str(serial), "--engine", engine, "--scenario",
               "sweep-height", "--duration", "2", "--out", str(out)])
    assert rc == 0 and "stood" in capsys.readouterr().out
    z = np.load(out / "trajectory.npz")
    meta = json.loads(str(z["meta"]))
    m = meta["metrics"]
    assert not m["diverged"] and m["completed"] and m["contact_feasible"]
    assert meta["scenario"]["name"] == "sweep-height"
    # the reference written out by hand: 0.40 -> 0.46 -> 0.40 m, (1 - cos) profile over 2 s
    t, h = z["t"], z["q"][:, 1]
    h_ref = 0.40 + 0.06 * 0.5 * (1 - np.cos(2 * np.pi * t / 2.0))
    np.testing.assert_allclose(z["pose_reference"][:, 0], h_ref, atol=1e-12)
    # measured: 0.6 mm on both engines (2 s sweep); a schedule without its u0 leaves 2.7 mm
    assert np.abs(h - h_ref).max() < 1.2e-3
    assert h.min() < 0.401 and h.max() > 0.459  # the whole grid's range was visited


def test_simulate_schedule_without_its_feedforward_tracks_worse(serial):
    """Negative control of the test above: every point keeps one u0 (no scheduled gravity
    compensation); the same sweep then misses the reference by more than the bound."""
    import dataclasses

    from hinfwalk.schedule.feedback import ScheduledController, start_pose, sweep_reference
    from hinfwalk.simulate.mujoco_sim import simulate_mujoco
    from hinfwalk.simulate.scenarios import make_scenario

    s = GainSchedule.load(serial)
    u0 = s.laws[0, 1].u0
    bad = GainSchedule(s.axes, {k: dataclasses.replace(v, u0=u0) for k, v in s.laws.items()})
    model = point_model("flat-quadruped", start_pose(s), {"uncertainty": None})
    ctrl = ScheduledController(bad, sweep_reference(bad, 2.0))
    res = simulate_mujoco(ctrl, model, make_scenario("rest", model, duration=2.0))
    h_ref = np.asarray(ctrl.feedbacks[-1].log["reference"])[: res.t.size, 0]
    assert np.abs(res.q[:, 1] - h_ref).max() > 1.2e-3


# ---------------------------------------------------------------- options
def test_design_options_are_forwarded_generically():
    """An option the design verb gains later (here a made-up --discrete) reaches design()."""
    import argparse

    from hinfwalk.cli import _schedule_parser, build_parser
    from hinfwalk.commands.schedule import design_options

    p = argparse.ArgumentParser()
    sub = p.add_subparsers(dest="verb")
    d = sub.add_parser("design")
    for opt in ("--model", "--out"):
        d.add_argument(opt)
    d.add_argument("--discrete", action="store_true")
    d.add_argument("--rate", type=float, default=1000.0)
    d.add_argument("--seed", type=int)  # clashes with the schedule's own --seed: not copied
    _schedule_parser(sub, d)
    args = p.parse_args(["schedule", "--model", "go2", "--grid", "height=0.3", "--discrete",
                         "--seed", "4", "--design-option", "robust_samples=4", "--out", "x"])
    assert design_options(args) == {"discrete": True, "rate": 1000.0, "robust_samples": 4}
    assert args.seed == 4
    args = build_parser().parse_args(["schedule", "--model", "flat-quadruped", "--grid",
                                      "height=0.4", "--max-torque", "30", "--no-max-cond",
                                      "--method", "hinf", "--out", "x"])
    assert design_options(args) == {"rate": 1000.0, "max_torque": 30.0, "max_cond": None}
    assert args.method == "hinf"


def test_bad_grids_are_refused(tmp_path, capsys):
    for grid, msg in (("height", "expected NAME="), ("height=0.5:0.4:3", "strictly increasing"),
                      ("height=0.4:0.5:x", "COUNT a positive integer"),
                      ("knee=0:1:2", "not a pose option of flat-quadruped")):
        assert main(["schedule", "--model", "flat-quadruped", "--grid", grid,
                     "--out", str(tmp_path / "x")]) == 2
        assert msg in capsys.readouterr().err
    assert main(["schedule", "--model", "flat-quadruped", "--grid", "height=0.4,0.45",
                 "--method", "observer", "--out", str(tmp_path / "x")]) == 2
    assert "state feedbacks" in capsys.readouterr().err and not (tmp_path / "x").exists()


# a 1 x 2 grid of sampled-data designs (D6) at 1 kHz: ~2.5 s a point
SAMPLED_ARGS = ["--model", "flat-quadruped", "--grid", "height=0.40,0.46", "--method", "hinf",
                "--discrete", "--rate", "1000", "--no-uncertainty"]


@pytest.fixture(scope="module")
def sampled_sched(tmp_path_factory):
    out = tmp_path_factory.mktemp("sched") / "sampled"
    assert main(["schedule", *SAMPLED_ARGS, "--out", str(out)]) == 0
    return out


def _points(out: Path):
    data = json.loads((out / "schedule.json").read_text())
    return [(p, load_model(out / p["dir"] / "model.json"), load_controller(out / p["dir"]))
            for p in data["points"]]


def test_sampled_data_integral_designs_are_refused(tmp_path, capsys):
    """Sampled-data designs are interpolated as (K N^T, K_u, x0, u0) (the tests below); with
    integral action the integrator state is not: refused up front (nothing written) and in
    point_law. point_law of a sampled controller returns its sampled law; a static design
    gives a static law (control)."""
    from types import SimpleNamespace

    from hinfwalk.errors import InputError

    out = tmp_path / "s"
    assert main(["schedule", *SAMPLED_ARGS, "--integral", "--out", str(out)]) == 2
    assert "integral action" in capsys.readouterr().err and not out.exists()
    model = point_model("flat-quadruped", {"height": 0.43, "pitch": 0.0},
                        {"uncertainty": None})
    sampled = design(model, "hinf", discrete=True, rate=1000.0)
    assert np.abs(sampled.sampling["K_u"]).max() > 0
    law = point_law(model, sampled)
    assert law.sampled and law.rate_hz == 1000.0
    assert np.array_equal(law.K_u, np.asarray(sampled.sampling["K_u"]))
    assert np.allclose(law.Kx, sampled.K @ model.N.T)
    integ = SimpleNamespace(K=sampled.K, sampling={**sampled.sampling, "integral": {
        "K_i": np.zeros((model.n_input, 1)).tolist(), "rows": [0]}})
    with pytest.raises(InputError, match="integral action"):
        point_law(model, integ)
    static = design(model, "hinf", max_pole=200.0, rate=None)
    slaw = point_law(model, static)
    assert not slaw.sampled and np.allclose(slaw.Kx, static.K @ model.N.T)
    # one schedule, one rate (and not sampled and static laws mixed)
    other = point_law(model, SimpleNamespace(K=sampled.K, sampling={**sampled.sampling,
                                                                     "rate_hz": 500.0}))
    for bad in (other, slaw):
        with pytest.raises(InputError, match="one rate"):
            GainSchedule({"height": [0.43, 0.44]}, {(0,): law, (1,): bad})


def test_sampled_schedule_law_and_midpoint_check(sampled_sched):
    """At a grid point the interpolated law is that point's (K N^T, K_u, x0, u0), and the
    midpoint check of it on that point's model reproduces the design's own certificate
    (``certificate.discrete``: spectral radius and exact discrete H-inf norm of (D4)).
    Between the points the law is the weighted mean. Negative control: the same check with
    K_u dropped gives another radius (the check is sensitive to K_u)."""
    sched = GainSchedule.load(sampled_sched)
    assert sched.sampling == {"rate_hz": 1000.0, "delay_samples": 1}
    pts = _points(sampled_sched)
    assert len(pts) == 2 and all(p["status"] == "ok" for p, _, _ in pts)
    for p, model, ctrl in pts:
        law = sched.law(**p["pose"])
        assert np.allclose(law.Kx, ctrl.K @ model.N.T, rtol=1e-12, atol=1e-12)
        assert np.array_equal(law.K_u, np.asarray(ctrl.sampling["K_u"]))
        assert np.allclose(law.x0, model.x0) and np.allclose(law.u0, model.u0)
        res = check_law(model, law, rate=1000.0)
        cert = ctrl.certificate.extra["discrete"]
        # same loop, same eigen-solver: rounding only; the norm's bisection tolerance ~1e-8
        assert res["stable"] and res["static_leak"] < 1e-9
        assert res["spectral_radius"] == pytest.approx(cert["spectral_radius"], rel=1e-10)
        assert res["hinf_norm_discrete"] == pytest.approx(cert["hinf_norm"], rel=1e-6)
        assert res["bias_torque"] < 1e-9 and res["equilibrium_shift"] < 1e-9
        no_ku = type(law)(law.Kx, law.x0, law.u0, np.zeros_like(law.K_u), law.rate_hz)
        off = check_law(model, no_ku, rate=1000.0)
        # the slow mode (radius ~0.9994) moves by ~3e-5 without K_u: 1e5 x the tolerance above
        assert abs(off["spectral_radius"] - cert["spectral_radius"]) > 1e-6
    (p0, _, c0), (p1, _, c1) = pts
    mid = sched.law(height=0.43)
    assert np.allclose(mid.K_u, 0.5 * (np.asarray(c0.sampling["K_u"]) +
                                       np.asarray(c1.sampling["K_u"])))
    data = json.loads((sampled_sched / "schedule.json").read_text())
    m = data["midpoints"][0]
    true = point_model("flat-quadruped", m["pose"], {"uncertainty": None})
    again = check_law(true, mid, rate=1000.0)
    assert m["stable"] is True and m["hinf_norm"] is None  # no continuous law to check
    assert m["spectral_radius"] == pytest.approx(again["spectral_radius"], rel=1e-12)
    assert 0 < m["spectral_radius"] < 1 and m["bias_torque"] > 0  # x0, u0 interpolated


def test_sampled_schedule_feedback_runs_the_designs_law(sampled_sched):
    """The scheduled feedback of a sampled schedule, held at a grid point, gives the same
    torques sample by sample as the engines' Feedback running that point's controller
    (one sample of delay, K_u on the clipped held torque) on a random state sequence;
    clipped too. Negative control: the schedule's law with K_u dropped gives other torques."""
    from hinfwalk.schedule.feedback import ScheduledController
    from hinfwalk.simulate.nonlinear import Feedback, make_feedback

    sched = GainSchedule.load(sampled_sched)
    p, model, ctrl = _points(sampled_sched)[1]
    nv = model.N.shape[0] // 2
    q0 = np.asarray(model.x0, float)[nv:]
    rng = np.random.default_rng(3)
    states = [(q0 + 0.01 * rng.standard_normal(nv), 0.1 * rng.standard_normal(nv))
              for _ in range(30)]

    def run(fb):
        return np.array([fb(q, v)[0] for q, v in states])

    for lim in (None, 25.0):
        sc = ScheduledController(sched, lambda t: dict(p["pose"]), measure=lambda q, r: r)
        got = run(make_feedback(sc, model, 1000.0, torque_limit=lim))
        want = run(Feedback(ctrl, model, 1000.0, torque_limit=lim))
        # same arithmetic up to the order of the products (K N^T e vs K (N^T e))
        assert np.allclose(got, want, rtol=1e-10, atol=1e-9)
    assert np.abs(want).max() == pytest.approx(25.0)  # the limit is active
    laws = {k: type(v)(v.Kx, v.x0, v.u0, np.zeros_like(v.K_u), v.rate_hz)
            for k, v in sched.laws.items()}
    broken = GainSchedule(sched.axes, laws, method=sched.method)
    sc = ScheduledController(broken, lambda t: dict(p["pose"]), measure=lambda q, r: r)
    assert not np.allclose(run(make_feedback(sc, model, 1000.0)),
                           run(Feedback(ctrl, model, 1000.0)), rtol=1e-3, atol=1e-3)


def test_simulate_sampled_schedule_stands_on_the_nonlinear_robot(sampled_sched, tmp_path,
                                                                  capsys):
    """A short height sweep (0.5 s) of the sampled schedule on the nonlinear robot; at
    another rate than its laws' it is refused."""
    from hinfwalk.errors import InputError
    from hinfwalk.schedule.sim import simulate_schedule

    res, sc = simulate_schedule(sampled_sched, "nonlinear", duration=0.5)
    m = res.metrics
    assert sc.feedbacks[-1].sampling
    assert not m["diverged"] and m["completed"] and m["contact_feasible"]
    # the sweep reaches both ends of the grid within 5 mm
    assert m["schedule"]["height_visited"][0] == pytest.approx(0.40, abs=5e-3)
    assert m["schedule"]["height_visited"][1] == pytest.approx(0.46, abs=5e-3)
    with pytest.raises(InputError, match="1000 Hz"):
        simulate_schedule(sampled_sched, "nonlinear", duration=0.1, rate=500.0)
