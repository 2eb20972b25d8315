"""``hinfwalk design``: controller.json with every key, built-in model, errors."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest

from hinfwalk.cli import main
from hinfwalk.design.api import random_model
from hinfwalk.design.types import load_controller
from hinfwalk.model.linear import save_model

KEYS = {"method", "K", "gamma", "alpha", "beta", "closed_loop", "certificate", "solver"}
CERT = {"max_real_eig", "hinf_norm", "lmi_margin", "cond_P"}
SOLVER = {"name", "status", "solve_time_s", "wall_time_s", "iterations", "n_variables"}


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("m")
    return save_model(random_model(0), d / "model.json")


@pytest.mark.parametrize("method", ["hinf", "robust", "clqr"])
def test_writes_controller_json_with_all_keys(model_file, tmp_path, capsys, method):
    out = tmp_path / "c"
    rc = main(["design", "--model", str(model_file), "--method", method, "--out", str(out),
               "--rate", "1000"])
    assert rc == 0
    d = json.loads((out / "controller.json").read_text())
    assert KEYS <= set(d) and d["method"] == method
    assert {"A", "B", "C", "D"} <= set(d["closed_loop"])
    assert CERT <= set(d["certificate"]) and SOLVER <= set(d["solver"])
    K = np.array(d["K"])
    assert K.shape == (4, 6)
    A = np.array(d["closed_loop"]["A"])
    m = random_model(0)
    np.testing.assert_allclose(A, m.A_r + m.B @ K, rtol=1e-10, atol=1e-10)
    # the file's numbers against an independent route (Slycot on the file's K), not the
    # certificate's own gamma >= hinf_norm (which design() enforces before writing)
    ref = control.linfnorm(control.ss(m.A_r + m.B @ K, m.A_rho, m.C, 0), tol=1e-10)[0]
    assert d["certificate"]["hinf_norm"] == pytest.approx(float(ref), rel=1e-6)
    if method != "clqr":
        assert d["solver"]["n_variables"] == (62 if method == "hinf" else 65)
    ctrl = load_controller(out)  # round trip through the library's reader
    np.testing.assert_allclose(ctrl.K, K)
    text = capsys.readouterr().out
    assert method in text and "controller.json" in text


def test_builtin_flat_quadruped_with_bounds(tmp_path, capsys):
    out = tmp_path / "fq"
    rc = main(["design", "--model", "flat-quadruped", "--method", "hinf", "--max-gain", "300",
               "--max-torque", "80", "--out", str(out), "--rate", "1000", "--max-pole", "200"])
    assert rc == 0
    d = json.loads((out / "controller.json").read_text())
    assert np.linalg.norm(np.array(d["K"]), 2) <= 300
    assert max(d["certificate"]["worst_torque"]) <= 80
    assert d["options"]["max_gain"] == 300 and d["options"]["max_torque"] == [80.0] * 4
    assert d["options"]["rate"] == 1000
    if "sampled" in d["certificate"]:
        assert d["certificate"]["sampled"]["stable"] is True


def test_per_joint_torque_and_solver_list(model_file, tmp_path):
    out = tmp_path / "t"
    rc = main(["design", "--model", str(model_file), "--method", "hinf", "--max-torque", "9",
               "8", "9", "8", "--solver", "MOSEK,CLARABEL", "--out", str(out)])
    assert rc == 0
    d = json.loads((out / "controller.json").read_text())
    assert d["solver"]["tried"] == ["MOSEK", "CLARABEL"] and d["solver"]["name"] == "CLARABEL"
    assert all(w <= u for w, u in zip(d["certificate"]["worst_torque"], [9, 8, 9, 8],
                                      strict=True))


def test_errors_exit_2_with_a_message(model_file, tmp_path, capsys):
    rc = main(["design", "--model", str(tmp_path / "nope.json"), "--out", str(tmp_path / "x")])
    assert rc == 2 and "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"A_r": [[1.0]], "B": [[1.0, 2.0]], "A_rho": [[1.0]]}))
    rc = main(["design", "--model", str(bad), "--out", str(tmp_path / "x")])
    assert rc == 2 and "C" in capsys.readouterr().err
    rc = main(["design", "--model", str(model_file), "--method", "hinf", "--max-gain", "0.01",
               "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and "max_gain" in err and "loosen" in err
    assert not (tmp_path / "x" / "controller.json").exists()


def test_rate_warning_on_stderr(tmp_path, capsys):
    pytest.importorskip("hinfwalk.analysis.sampled")
    rc = main(["design", "--model", "flat-quadruped", "--method", "clqr", "--rate", "1000",
               "--out", str(tmp_path / "w")])
    assert rc == 0
    cap = capsys.readouterr()
    d = json.loads((tmp_path / "w" / "controller.json").read_text())
    if not d["certificate"]["sampled"]["stable"]:
        assert "NOT stable" in cap.err


def test_no_method_is_the_library_default(tmp_path, capsys, monkeypatch):
    """``hinfwalk design`` without --method gives what ``hinfwalk.design(model)`` gives: the
    robust design of the sampled loop at 1 kHz, its gain bounded by 500; a named method
    alone (the negative control) gives the continuous design, which has no sampled law.

    Both designs run on one engine of the native solver: on ``"auto"`` the compiled kernel
    takes over once its background compile is done, and the two engines' optima differ by
    about 1e-5 relative in K (both certified), more than the 1e-8 compared here."""
    import hinfwalk

    monkeypatch.setenv("HINFWALK_NATIVE_ENGINE", "python")

    model = random_model(1, n_dof=2, m=2, s=3)
    save_model(model, tmp_path / "m" / "model.json")
    assert main(["design", "--model", str(tmp_path / "m"), "--out", str(tmp_path / "c")]) == 0
    cli = load_controller(tmp_path / "c" / "controller.json")
    lib = hinfwalk.design(model)
    assert cli.method == lib.method == "robust"
    assert cli.sampling is not None and cli.sampling["rate_hz"] == lib.sampling["rate_hz"] == 1e3
    np.testing.assert_allclose(cli.K, lib.K, rtol=1e-8, atol=1e-10 * np.abs(lib.K).max())
    np.testing.assert_allclose(cli.sampling["K_u"], lib.sampling["K_u"], rtol=1e-8,
                               atol=1e-10 * np.abs(lib.sampling["K_u"]).max() + 1e-300)
    assert np.linalg.norm(cli.K, 2) <= 500 * (1 + 1e-6)  # the sampled designs' gain bound
    assert "sampled law at 1000 Hz" in capsys.readouterr().out
    assert main(["design", "--model", str(tmp_path / "m"), "--method", "robust",
                 "--out", str(tmp_path / "r")]) == 0
    cont = load_controller(tmp_path / "r" / "controller.json")
    assert cont.sampling is None and cont.method == "robust"
    assert not np.allclose(cont.K, cli.K, rtol=1e-3)
