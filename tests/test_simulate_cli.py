"""``hinfwalk simulate``: files written, their contents, and clear errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hinfwalk.cli import main
from hinfwalk.design import design, save_controller
from hinfwalk.model.flat_quadruped import flat_quadruped_model
from hinfwalk.model.linear import save_model


@pytest.fixture(scope="module")
def controller_path(tmp_path_factory):
    model = flat_quadruped_model()
    ctrl = design(model, "clqr", Q=200.0, R=1.0)
    path = tmp_path_factory.mktemp("ctrl") / "controller.json"
    save_controller(ctrl, path)
    return path


@pytest.mark.parametrize("engine", ["nonlinear", "mujoco"])
def test_robot_engines_write_npz_csv_png(tmp_path, controller_path, engine, capsys):
    out = tmp_path / engine
    rc = main(["simulate", "--controller", str(controller_path), "--engine", engine,
               "--scenario", "push", "--duration", "0.3", "--out", str(out)])
    assert rc == 0
    assert "peak torque" in capsys.readouterr().out
    for name in ("trajectory.npz", "trajectory.csv", "trajectory.png", "summary.json"):
        assert (out / name).stat().st_size > 0
    data = np.load(out / "trajectory.npz")
    assert data["t"].shape == (301,) and data["q"].shape == (301, 7)
    assert data["u"].shape == (301, 4) and data["forces"].shape == (301, 4)
    meta = json.loads(str(data["meta"]))
    assert meta["engine"] == engine and meta["scenario"]["name"] == "push"
    # CSV: comment lines, a header, then the same numbers as the npz
    lines = (out / "trajectory.csv").read_text().splitlines()
    assert lines[0].startswith("# hinfwalk simulate") and lines[1].startswith("# units")
    header = lines[2].split(",")
    assert header[0] == "t" and "fz_front" in header and header[-1] == "d"
    table = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=3)
    assert table.shape == (301, len(header))
    np.testing.assert_allclose(table[:, header.index("q_knee_r")], data["q"][:, 6], rtol=1e-9)
    summary = json.loads((out / "summary.json").read_text())
    assert {"ss_error", "peak_torque", "contact_feasible", "lift_or_slip_time"} <= set(
        summary["metrics"])
    assert (out / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_linear_engine_writes_files(tmp_path, controller_path):
    out = tmp_path / "lin"
    rc = main(["simulate", "--controller", str(controller_path), "--engine", "linear",
               "--scenario", "offset", "--duration", "3", "--out", str(out)])
    assert rc == 0
    data = np.load(out / "trajectory.npz")
    assert data["z"].shape[1] == 6
    meta = json.loads(str(data["meta"]))
    assert meta["metrics"]["rho_norm"] == pytest.approx(0.412)
    assert (out / "trajectory.png").exists() and (out / "trajectory.csv").exists()


def test_errors_are_clear(tmp_path, controller_path, capsys):
    base = ["simulate", "--controller", str(controller_path), "--out", str(tmp_path / "x")]
    assert main(base + ["--engine", "nonlinear", "--scenario", "moonwalk"]) == 2
    assert "unknown scenario 'moonwalk'" in capsys.readouterr().err
    assert main(base + ["--engine", "linear", "--scenario", "push"]) == 2
    assert "use --engine nonlinear or mujoco" in capsys.readouterr().err
    assert main(base + ["--engine", "nonlinear", "--duration", "-1"]) == 2
    assert "--duration" in capsys.readouterr().err
    # a controller whose K does not fit the model
    from hinfwalk.design.api import random_model

    other = random_model(0, n_dof=2)
    mpath = tmp_path / "m" / "model.json"
    save_model(other, mpath)
    assert main(base + ["--model", str(mpath), "--engine", "linear"]) == 2
    assert "needs 4 x 4" in capsys.readouterr().err
    # a model that is not the flat quadruped cannot run on the robot engines
    ok = random_model(1)
    save_model(ok, tmp_path / "m2" / "model.json")
    assert main(base + ["--model", str(tmp_path / "m2" / "model.json"),
                        "--engine", "mujoco"]) == 2
    assert "flat quadruped" in capsys.readouterr().err
    # a malformed controller file
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert main(["simulate", "--controller", str(bad), "--out", str(tmp_path / "y")]) == 2
    assert "missing" in capsys.readouterr().err


@pytest.mark.filterwarnings("ignore:clqr design is NOT stable")
def test_robot_runs_table_and_claim(controller_path):
    """The report's table: every engine x scenario x design, the claim evaluated."""
    from hinfwalk.design.types import load_controller
    from hinfwalk.experiments.robot_runs import robot_runs, table_markdown

    model = flat_quadruped_model()
    slow = load_controller(controller_path)  # LQR Q = 200 I, R = I: stable at 1 kHz
    fast = design(model, "clqr")  # the paper's CLQR: unstable sampled at 1 kHz
    res = robot_runs({"lqr200": slow, "clqr": fast}, model, quick=True,
                     scenarios=["offset"])
    rows = {(r["engine"], r["design"]): r for r in res["rows"]}
    assert set(rows) == {(e, d) for e in ("nonlinear", "mujoco") for d in ("lqr200", "clqr")}
    for e in ("nonlinear", "mujoco"):
        assert not rows[(e, "lqr200")]["diverged"]
        assert rows[(e, "clqr")]["diverged"]  # reported, not hidden
    assert res["designs"]["clqr"]["sampled_spectral_radius"] > 1
    assert res["designs"]["lqr200"]["stable_at_rate"]
    # the two engines agree while the contacts hold
    assert rows[("mujoco", "lqr200")]["mujoco_vs_nonlinear_gap"] < 1e-3
    assert rows[("nonlinear", "lqr200")]["max_drift"] < 1e-8
    # per engine: like for like, and with the integral designs
    assert set(res["claims"]) == {"nonlinear", "mujoco", "nonlinear_integral", "mujoco_integral"}
    assert "| engine |" in table_markdown(res)


def _simulated_one_step_map(A, B, K, h, delay):
    """The sampled law's one-step map, column by column, from a step-by-step simulation:
    the plant r' = A r + B u integrated over one period by scipy's DOP853 (not a matrix
    exponential) with the held torque; the controller computes K r at each sample and
    (delay 1) applies it one period later. State [r] (delay 0) or [r; u_held] (delay 1)."""
    from scipy.integrate import solve_ivp

    n, m = B.shape
    dim = n + (m if delay else 0)
    M = np.zeros((dim, dim))
    for j in range(dim):
        x = np.eye(dim)[j]
        r, held = x[:n], (x[n:] if delay else K @ x[:n])
        sol = solve_ivp(lambda t, y, u=held: A @ y + B @ u, (0.0, h), r, method="DOP853",
                        rtol=1e-12, atol=1e-14)
        M[:n, j] = sol.y[:, -1]
        if delay:
            M[n:, j] = K @ r
    return M


@pytest.mark.filterwarnings("ignore:clqr design is NOT stable")
def test_sampled_radius_matches_a_simulation_of_the_sampled_law():
    """The sampled loop's spectral radius (design certificate and the engines' own
    ``sampled_spectral_radius``) against the loop identified from a step-by-step
    simulation. The paper's CLQR at 1 kHz: measured 1.0713 without delay, 1.4395 with one
    sample (docs/simulation.md: 1.07 / 1.44); rel 1e-8 is the ODE solver's accuracy
    (tolerance 1e-12) with room. The two delays differ by 34 %: a wrong count fails."""
    from hinfwalk.simulate.nonlinear import sampled_spectral_radius

    model = flat_quadruped_model()
    ctrl = design(model, "clqr", rate=1000.0)
    cert = ctrl.certificate.extra["sampled"]
    radius = {}
    for d in (0, 1):
        M = _simulated_one_step_map(model.A_r, model.B, ctrl.K, 1e-3, d)
        radius[d] = float(np.abs(np.linalg.eigvals(M)).max())
        assert sampled_spectral_radius(ctrl, model, 1000.0, d) == pytest.approx(radius[d],
                                                                                 rel=1e-8)
    assert cert["delay_samples"] == 1
    assert cert["spectral_radius"] == pytest.approx(radius[1], rel=1e-8)
    assert radius[0] == pytest.approx(1.07, abs=5e-3) and radius[1] == pytest.approx(
        1.44, abs=5e-3)
