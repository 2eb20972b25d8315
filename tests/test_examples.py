"""Every script in examples/ runs (with a reduced size where it would be slow) and
prints what its docstring promises."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_urdf import HAVE_ERD

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(name: str, *args: str) -> str:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    src = str(Path(__file__).resolve().parents[1] / "src")
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True,
                          text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout


def test_every_example_has_a_test():
    tested = {"paper_in_one_page.py", "bounded_gains.py", "python_control_roundtrip.py",
              "go2_robust_design.py"}
    assert {p.name for p in EXAMPLES.glob("*.py")} == tested


def test_paper_in_one_page():
    out = _run("paper_in_one_page.py", "--realizations", "20")
    for method in ("hinf", "robust", "clqr"):
        assert f"\n{method} " in out
    assert "20 realizations" in out and out.rstrip().endswith("True")


def test_bounded_gains():
    out = _run("bounded_gains.py", "--points", "2")
    assert "robust, ||K||_2 <= 500: achieved" in out and "at 1 kHz stable" in out
    assert "worst torque" in out and "max ||K||_2" in out


def test_python_control_roundtrip():
    out = _run("python_control_roundtrip.py")
    assert "model -> control -> model exact: True" in out
    line = next(s for s in out.splitlines() if s.startswith("H-inf norm"))
    a, b = (float(x.split()[-1]) for x in line.split(","))
    assert a == pytest.approx(b, rel=1e-6)  # python-control's norm = the certificate's


@pytest.mark.skipif(not HAVE_ERD,
                    reason="go2's URDF comes with the robots extra (example-robot-data)")
def test_go2_robust_design():
    out = _run("go2_robust_design.py", "--samples", "8")
    assert "certificate valid" in out and "(stable)" in out
    line = next(s for s in out.splitlines() if s.startswith("5 mm foot offset"))
    closed, simulated = (float(w) for w in line.replace(",", " ").split() if "e-" in w)
    assert simulated == pytest.approx(closed, rel=1e-3)
