"""The paper's own flat quadruped (hinfwalk.model.paper) and the authors' observer set-up
(hinfwalk.design.observer_authors).

Independent routes: the notebook's printed text (``tests/data``, parsed here, not through
the package's data), ``../shared/paper/authors-model.md`` where this checkout sits beside
it, Appendix A's printed digits, CVXPY with two solvers on the same LMI, the exact
H-infinity norm (python-control / Slycot ``linfnorm``) of the closed loop built on the
returned gains, and the notebook's printed eigenvalues.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hinfwalk.design import observer_authors as oa
from hinfwalk.model.linear import load_model
from hinfwalk.model.paper import appendix_uncertainty, paper_data, paper_model

HERE = Path(__file__).resolve().parent
PRINTED = HERE / "data" / "authors_notebook_model_output.txt"
SHARED = HERE.parents[2] / "shared" / "paper" / "authors-model.md"


def _printed(text: str, name: str, end: str | None) -> np.ndarray:
    start = text.index(name + ":") + len(name) + 1
    stop = text.index(end, start) if end else len(text)
    rows = re.findall(r"\[([^\[\]]+)\]", text[start:stop])
    return np.array([[float(v) for v in r.split()] for r in rows])


def _notebook_matrices() -> dict[str, np.ndarray]:
    t = PRINTED.read_text()
    return {"A_r": _printed(t, "An", "Ar:"), "A_rho": _printed(t, "Ar", "Bn:"),
            "B": _printed(t, "Bn", None), "J": _printed(t, "J", "dJ:")}


def _round2(x: np.ndarray, scientific: bool = False) -> np.ndarray:
    """Appendix A's printing of |x|: two decimals; with ``scientific`` (its A_rho) entries
    below 0.01 as a.bc x 10^k."""
    a = np.abs(x)
    out = np.round(a, 2)
    small = (a < 0.01) & scientific
    with np.errstate(divide="ignore"):
        k = np.floor(np.log10(np.where(a > 0, a, 1.0)))
    out[small] = np.round(a[small] / 10 ** k[small], 2) * 10 ** k[small]
    return out


def test_model_equals_the_authors_printed_matrices_exactly():
    m = paper_model()
    nb = _notebook_matrices()
    for k in ("A_r", "A_rho", "B"):
        assert np.array_equal(np.asarray(getattr(m, k)), nb[k]), k
    assert np.array_equal(m.C, np.eye(6))
    assert np.array_equal(paper_data()["J"], nb["J"])
    if SHARED.exists():  # the copy of the same printed outputs
        text = SHARED.read_text()
        for k, name in (("A_r", "A_r"), ("A_rho", "A_rho"), ("B", "B")):
            block = re.search(rf"\n{name} = \[\n(.*?)\n\]", text, re.S).group(1)
            rows = [[float(v) for v in r.strip().strip("[],").split(",") if v.strip()]
                    for r in block.strip().splitlines()]
            assert np.array_equal(np.array(rows), nb[k]), k


def test_model_rounds_to_appendix_A_and_the_sign_test_is_against_the_authors():
    d = paper_data()
    m = paper_model()
    for k in ("A_r", "A_rho", "B"):
        printed = d["appendix_" + k]
        got = _round2(np.asarray(getattr(m, k)), scientific=k == "A_rho")
        assert np.allclose(got, printed, rtol=1e-9, atol=0), k
    # negative control: a sign flipped still rounds to Appendix A (which lost the signs) ...
    flipped = np.array(m.A_r)
    flipped[2, 1] *= -1
    assert np.allclose(_round2(flipped), d["appendix_A_r"], rtol=1e-9, atol=0)
    # ... so only the authors' data can catch it
    assert not np.array_equal(flipped, _notebook_matrices()["A_r"])
    # and the rounding test does catch a wrong magnitude
    wrong = np.array(m.B)
    wrong[0, 0] *= 1.1
    assert not np.allclose(_round2(wrong), d["appendix_B"], rtol=1e-9, atol=0)


def test_uncertainty_shapes_and_signs():
    printed = appendix_uncertainty("printed")
    shapes = {k: np.shape(getattr(printed, k)) for k in ("M1", "N1", "M2", "N2", "M3", "N3")}
    assert shapes == {"M1": (6, 3), "N1": (3, 6), "M2": (6, 2), "N2": (2, 4),
                      "M3": (6, 3), "N3": (3, 8)}
    # Appendix A's N_i have unit rows (to its two digits): the reading order is right
    for k in ("N1", "N2", "N3"):
        assert np.allclose(np.linalg.norm(getattr(printed, k), axis=1), 1.0, atol=0.02), k
    a, b = appendix_uncertainty(3), appendix_uncertainty(3)
    c = appendix_uncertainty(4)
    for k in ("M1", "N3"):
        assert np.array_equal(np.abs(getattr(a, k)), getattr(printed, k))
        assert np.array_equal(getattr(a, k), getattr(b, k))
    assert not np.array_equal(a.M1, c.M1)


def test_design_cli_takes_the_built_in_name(tmp_path, capsys):
    from hinfwalk.cli import main
    from hinfwalk.design.types import load_controller

    assert main(["design", "--model", "flat-quadruped-paper", "--method", "clqr",
                 "--out", str(tmp_path / "c")]) == 0
    c = load_controller(tmp_path / "c")
    X = __import__("scipy.linalg", fromlist=["x"]).solve_continuous_are(
        paper_model().A_r, paper_model().B, 2000 * np.eye(6), 0.5 * np.eye(4))
    K = -np.linalg.solve(0.5 * np.eye(4), paper_model().B.T @ X)
    assert np.allclose(np.asarray(c.K), K, rtol=1e-6, atol=1e-8)
    # a pose option does not apply to the authors' fixed matrices
    assert main(["model", "flat-quadruped-paper", "--height", "0.4",
                 "--out", str(tmp_path / "m")]) == 2
    assert "does not apply" in capsys.readouterr().err


def test_cli_writes_the_paper_model(tmp_path):
    out = tmp_path / "m"
    r = subprocess.run([sys.executable, "-m", "hinfwalk.cli", "model", "flat-quadruped-paper",
                        "--out", str(out)], capture_output=True, text=True)
    if r.returncode != 0 and "No module named hinfwalk.cli.__main__" in r.stderr:
        pytest.skip("cli not runnable as a module")
    assert r.returncode == 0, r.stderr
    m = load_model(out)
    assert m.name == "flat-quadruped-paper"
    assert np.array_equal(m.A_rho, paper_model().A_rho)
    data = json.loads((out / "model.json").read_text())
    assert "notebook" in data["parameters"]["nominal"]
    assert data["parameters"]["uncertainty_signs"].startswith("as printed")


# ------------------------------------------------------------------ authors' observer
def test_variable_counts_369_and_397():
    for l, want in ((8, 369), (10, 397)):
        st = oa.authors_setting(l=l)
        prob, _ = oa.authors_problem(st, 0.05)
        assert sum(v.size for v in prob.variables()) == want == st.n_variables


def test_notebook_basis_reproduces_the_printed_eigenvalues():
    d = paper_data()
    E = np.hstack([d["E_N"], d["E_R"]])
    assert np.allclose(E.T @ E, np.eye(14), atol=1e-12)
    G = np.kron(np.eye(2), d["J"])
    assert np.abs(G @ d["E_N"]).max() < 1e-9
    assert oa.basis_residual(d["E_N"], d["E_R"]) < 1e-5
    # negative control: the same row space with the pairs of equal singular values in
    # the other order (scipy's order on some machines) does not give them
    R = d["E_R"][:, [1, 0, 3, 2, 5, 4, 6, 7]]
    assert oa.basis_residual(d["E_N"], R) > 0.1


def _linfnorm(cl) -> float:
    import control

    return float(control.linfnorm(control.ss(cl.A, cl.B, cl.C, cl.D))[0])


def test_notebook_point_gamma_two_solvers_and_exact_certificate():
    rec = oa.notebook_record()["best"]
    st = oa.authors_setting(l=10)
    clar = oa.solve_point(st, rec["eps"], "CLARABEL")
    scs = oa.solve_point(st, rec["eps"], "SCS")
    assert clar.status.startswith("optimal") and scs.status.startswith("optimal")
    # the notebook's MOSEK answer, and SCS (first order, 1e-4 tolerance) on the same LMI
    assert abs(clar.gamma - rec["gamma"]) / rec["gamma"] < 1e-3
    assert abs(scs.gamma - clar.gamma) / clar.gamma < 0.05
    # the returned gains: exact norm of the closed loop below gamma (Slycot's route)
    cert = oa.certify_point(st, clar.K_r, clar.L, clar.gamma)
    ex = _linfnorm(oa.authors_closed_loop(st, clar.K_r, clar.L))
    assert cert["valid"] and abs(cert["hinf_norm"] - ex) / ex < 1e-6 and ex <= clar.gamma
    # the notebook's printed gains certify too
    pr = oa.certify_point(st, rec["K_r"], rec["L"], rec["gamma"])
    assert pr["valid"] and pr["hinf_norm"] < rec["gamma"]
    # negative control: the printed gains in the other basis order do not even stabilize
    R = st.R[:, [1, 0, 3, 2, 5, 4, 6, 7]]
    other = oa.authors_setting(l=10, basis=(st.N, R))
    assert not oa.certify_point(other, rec["K_r"], rec["L"], rec["gamma"])["valid"]
    # and the same LMI in that basis has a different optimum (the re-solves' 0.176)
    alt = oa.solve_point(other, rec["eps"], "CLARABEL", max_iter=200)  # default tolerances
    assert alt.gamma > 2 * clar.gamma
    # the numbers docs/observer.md quotes are these
    doc = (HERE.parent / "docs" / "observer.md").read_text()
    for quoted in (f"{clar.gamma:.6f}", f"{alt.gamma:.4f}", f"{pr['hinf_norm']:.4f}",
                   f"{ex:.4f}"):
        assert quoted in doc, quoted


def test_closed_loop_matches_a_simulation_of_the_notebook_equations():
    """The notebook integrates x, x_hat (its sys_ode_distrubance); our [r; e] loop must give
    the same r for the same initial state and input, up to the part of A_rho outside the
    range of B (~1e-6), which the notebook's r equation drops and the loop keeps."""
    from scipy.integrate import solve_ivp

    rec = oa.notebook_record()["best"]
    st = oa.authors_setting(l=10)
    Kr, L = np.array(rec["K_r"]), np.array(rec["L"])
    K = np.hstack([Kr, st.K_q])
    w = np.ones(4)
    Ao = st.A2
    Bo = np.vstack([st.B, np.zeros((8, 4))])
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=14)
    xh0 = x0 + 0.1 * rng.normal(size=14)

    def nb(t, s):
        x, xh = s[:14], s[14:]
        u = K @ xh
        y = st.C @ st.E @ x + st.D2 @ w
        dxh = Ao @ xh + Bo @ u + L @ (y - st.C @ st.E @ xh)
        e = x - xh
        dr = st.A_r @ x[:6] + st.B @ Kr @ x[:6] - st.B @ K @ e + st.N.T @ st.D1 @ w
        return np.concatenate([dr, np.zeros(8), dxh])

    T = 2.0
    a = solve_ivp(nb, (0, T), np.concatenate([x0, xh0]), rtol=1e-10, atol=1e-12).y[:, -1]
    cl = oa.authors_closed_loop(st, Kr, L)
    from scipy.linalg import expm

    s0 = np.concatenate([x0[:6], x0 - xh0])
    n = cl.A.shape[0]
    M = expm(np.block([[cl.A, cl.B @ w[:, None]], [np.zeros((1, n + 1))]]) * T)
    s = M[:n, :n] @ s0 + M[:n, n]
    resid = np.abs((np.eye(6) - st.B @ np.linalg.pinv(st.B)) @ st.A_rho).max()
    assert 1e-8 < resid < 1e-5
    assert np.allclose(s[:6], a[:6], rtol=0, atol=1e-6)
    assert np.allclose(s[6:], a[:14] - a[14:], rtol=0, atol=1e-6)
    # negative control: a wrong sign of the feed-forward is far off
    bad = oa.authors_closed_loop(st, Kr, L)
    Mb = expm(np.block([[bad.A + 0, bad.B @ w[:, None]], [np.zeros((1, n + 1))]]) * T)
    assert np.allclose(Mb[:n, :n] @ s0 + Mb[:n, n], s)
    K_wrong = np.hstack([Kr, -st.K_q])
    Aw = np.block([[st.A_r + st.B @ Kr, -st.B @ K_wrong],
                   [np.zeros((14, 6)), st.A2 - L @ st.C @ st.E]])
    Mw = expm(np.block([[Aw, cl.B @ w[:, None]], [np.zeros((1, n + 1))]]) * T)
    assert not np.allclose((Mw[:n, :n] @ s0 + Mw[:n, n])[:6], a[:6], atol=1e-3)


# ------------------------------------------------------------ the report's section
def test_clqr_lmi_counts_60_and_gives_the_riccati_gain():
    from hinfwalk.design import design
    from hinfwalk.experiments.paper_model import clqr_lmi

    m = paper_model(None)
    res = clqr_lmi(m)
    assert res["n_variables"] == 60
    K_ric = np.asarray(design(m, "clqr").K)
    assert np.linalg.norm(res["K"] - K_ric) / np.linalg.norm(K_ric) < 1e-3
    # negative control: other weights give another gain
    other = clqr_lmi(m, Q=20.0)
    assert np.linalg.norm(other["K"] - K_ric) / np.linalg.norm(K_ric) > 0.1


def test_steady_state_range_and_joint_fit():
    from hinfwalk.experiments.paper_model import _best_direction, steady_state_range

    rng = np.random.default_rng(1)
    T1, T2 = rng.normal(size=(6, 8)), rng.normal(size=(6, 8))
    r = steady_state_range(T1, 0.412)
    sv = np.linalg.svd(T1, compute_uv=False)
    assert np.isclose(r["max"], 0.412 * sv[0]) and np.isclose(r["min_row_space"], 0.412 * sv[-1])
    assert r["min"] == 0.0 and r["rank"] == 6  # 8 columns: a null space
    # brute force over random directions never leaves the range
    u = rng.normal(size=(8, 2000))
    u /= np.linalg.norm(u, axis=0)
    vals = 0.412 * np.linalg.norm(T1 @ u, axis=0)
    assert vals.max() <= r["max"] * (1 + 1e-12)
    # a joint target that one direction reaches exactly is found; one that none does is not
    u0 = rng.normal(size=8)
    u0 /= np.linalg.norm(u0)
    target = {"a": float(0.412 * np.linalg.norm(T1 @ u0)),
              "b": float(0.412 * np.linalg.norm(T2 @ u0))}
    fit = _best_direction({"a": T1, "b": T2}, target, seed=0)
    assert fit["log_rms_misfit"] < 1e-6
    far = _best_direction({"a": T1, "b": 1e-3 * T1}, {"a": 1.0, "b": 1.0}, seed=0)
    assert far["log_rms_misfit"] > 1.0


def test_comparison_rows_render():
    from hinfwalk.experiments.paper_model import comparison_rows, render_markdown

    sec = {"available": True, "model": {"A_rho_outside_range_B": 1e-7},
           "designs": {"proposed": {"ok": True, "n_variables": 62, "gamma": 1.0,
                                    "steady": {"min": 0.0, "min_row_space": 1e-3, "max": 0.1,
                                               "ones": 0.01}}},
           "clqr_lmi": {"n_variables": 60}, "derived": {}}
    rows = comparison_rows(sec)
    assert rows[0]["agree"] is False  # no observer count: not 62 / 60 / 369
    steady = [r for r in rows if r["quantity"].startswith("||r(inf)||")]
    assert steady[0]["agree"] is None  # inside the range: left to the joint fit
    sec["rows"] = rows
    md = "\n".join(render_markdown(sec))
    assert "\\|\\|r(inf)\\|\\|" in md and "| 62 / 60 / n/a |" in md


def test_notebook_eps_grid_is_the_printed_one():
    printed = np.array(oa.notebook_record()["grid"])[:, 0]
    grid = oa.notebook_eps_grid()
    assert grid[-1] > 1 >= grid[-2]  # the notebook's loop stops after the first eps > 1
    assert np.all(np.min(np.abs(printed[:, None] - grid[None, :]), axis=1) < 1e-12)
    other = oa.notebook_eps_grid(count=999)  # negative control: another grid
    assert not np.all(np.min(np.abs(printed[:, None] - other[None, :]), axis=1) < 1e-12)
