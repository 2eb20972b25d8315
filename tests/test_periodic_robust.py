"""Robust periodic H-infinity along a gait: the per-knot fit, the scaled problem and its check."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from gait_common import one_blas_thread, require_robots  # noqa: F401 (fixture)

require_robots()

from hinfwalk.design import periodic as per  # noqa: E402
from hinfwalk.design import periodic_robust as pr  # noqa: E402
from hinfwalk.gait import generate_gait, save_gait  # noqa: E402
from hinfwalk.gait.linear import linearize_gait, perturbed_robot  # noqa: E402
from hinfwalk.gait.reference import gait_robot  # noqa: E402


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    g = generate_gait("go2", "trot", rate=50.0)  # 25 knots: coarse, for the algebra
    folder = tmp_path_factory.mktemp("gait")
    save_gait(g, folder)
    lin = linearize_gait(g)
    plant = per.periodic_plant(lin)
    unc = pr.fit_gait_uncertainty(g, lin, count=8, seed=0)
    gn, Kn, _, ninfo = per.periodic_hinf(plant)
    gamma, K, P, info = pr.robust_periodic_hinf(plant, unc, nominal=(gn, ninfo["gamma_lower"]),
                                                young_scalars="phase")
    return {"g": g, "folder": folder, "lin": lin, "plant": plant, "unc": unc, "gn": gn,
            "Kn": Kn, "gamma": gamma, "K": K, "P": P, "info": info}


def test_fit_covers_every_sample_with_a_unit_ball(case):
    """Each sampled change is ``M F N`` with ``||F|| <= 1``, the largest at 1 (per knot)."""
    from hinfwalk.model.uncertainty import fit_block

    g, lin, unc = case["g"], case["lin"], case["unc"]
    robot, _ = gait_robot(g.robot)
    rng = np.random.default_rng(0)  # the fit's own samples (same seed, same order)
    samples = [pr._changes(lin, linearize_gait(
        g, perturbed_robot(robot, pr.MASS_REL, rng, pr.LENGTH_REL), bases=lin)) for _ in range(8)]
    assert unc.info["uncovered_max"] < 1e-5
    for k in (0, 7, 12, 24):
        Mp, Np = np.linalg.pinv(unc.M[k]), np.linalg.pinv(unc.N[k])
        norms = []
        for s in samples:
            F = Mp @ s[k] @ Np
            assert np.abs(unc.M[k] @ F @ unc.N[k] - s[k]).max() <= 1e-5 * np.abs(s[k]).max()
            norms.append(np.linalg.norm(F, 2))
        assert max(norms) == pytest.approx(1.0, rel=1e-6)
        # the batched Gram route against the pose's fit (SVDs of the stacked samples)
        M2, N2, _ = fit_block([s[k] for s in samples])
        assert M2.shape == unc.M[k].shape and N2.shape == unc.N[k].shape
        for X, Y in ((M2 @ M2.T, unc.M[k] @ unc.M[k].T), (N2.T @ N2, unc.N[k].T @ unc.N[k])):
            assert np.abs(X - Y).max() <= 1e-3 * np.abs(X).max()  # rotation-invariant
    # negative control: a change twice the largest sample is outside the ball
    k = 7
    Mp, Np = np.linalg.pinv(unc.M[k]), np.linalg.pinv(unc.N[k])
    big = 2 * max(samples, key=lambda s: np.linalg.norm(Mp @ s[k] @ Np, 2))[k]
    assert np.linalg.norm(Mp @ big @ Np, 2) > 1.5


def _cover(unc, changes):
    """Largest ``||F_k||`` of the least-squares ``F_k`` with ``M_k F_k N_k = D_k`` and the
    largest relative part of ``D_k`` that no ``F_k`` reaches, over the knots."""
    F_max, out_max = 0.0, 0.0
    for M, N, D in zip(unc.M, unc.N, changes, strict=True):
        F = np.linalg.pinv(M) @ D @ np.linalg.pinv(N)
        F_max = max(F_max, np.linalg.norm(F, 2))
        out_max = max(out_max, np.linalg.norm(D - M @ F @ N) / np.linalg.norm(D))
    return F_max, out_max


def test_fit_along_the_gait_covers_length_perturbations(case):
    """The default fit samples masses and link lengths (as at a pose): fresh perturbed robots
    (lengths alone, and both), linearized in the nominal bases, lie in its span and near
    its unit ball; a fit to the masses alone misses the length changes (negative control)."""
    g, lin, unc = case["g"], case["lin"], case["unc"]
    robot, _ = gait_robot(g.robot)
    assert unc.info["length_rel"] == pr.LENGTH_REL > 0
    mass_only = pr.fit_gait_uncertainty(g, lin, count=8, seed=0, length_rel=0.0)
    rng = np.random.default_rng(77)  # not the fit's draws
    for mass_rel in (1e-12, pr.MASS_REL):  # lengths alone; masses and lengths
        rob = perturbed_robot(robot, mass_rel, rng, pr.LENGTH_REL)
        changes = pr._changes(lin, linearize_gait(g, rob, bases=lin))
        F, out = _cover(unc, changes)
        assert out < 1e-5 and F < 1.5  # 8 samples: a fresh one may exceed the ball a little
        F0, out0 = _cover(mass_only, changes)
        assert out0 > 1e-2 and F0 > 10
    # the mass-only fit covers a mass-only robot (the control is about the lengths)
    changes = pr._changes(lin, linearize_gait(g, perturbed_robot(robot, pr.MASS_REL, rng),
                                              bases=lin))
    F0, out0 = _cover(mass_only, changes)
    assert out0 < 1e-4 and F0 < 1.5
    # the nominal bases are the robot's own when only the masses change
    rob = perturbed_robot(robot, pr.MASS_REL, np.random.default_rng(3))
    own, nominal = linearize_gait(g, rob), linearize_gait(g, rob, bases=lin)
    assert all(np.array_equal(a, b) for a, b in zip(own.A_r, nominal.A_r, strict=True))


def _eps_knots(case):
    """The design's Young's scalar of every knot (one per phase)."""
    return np.array(case["info"]["eps_per_phase"])[case["plant"].phases]


def _scaled_lifted(plant, unc, K, eps, gamma):
    """The closed loop of the scaled problem lifted over one period (dense, with feedthrough)."""
    N = plant.knots
    blocks = [pr._knot_data(plant, unc, k, eps[k], gamma) for k in range(N)]
    nu = plant.nu
    Phi = per.closed_loop_maps(plant, K)
    Bd = [b[1][:, nu:] for b in blocks]
    Cc = [b[2] + b[3][:, :nu] @ Kk for b, Kk in zip(blocks, K, strict=True)]
    Dd = [b[3][:, nu:] for b in blocks]
    m = np.concatenate([[0], np.cumsum([B.shape[1] for B in Bd])])
    p = np.concatenate([[0], np.cumsum([C.shape[0] for C in Cc])])
    n0 = plant.dim(0)
    Cl, Dl = np.zeros((p[-1], n0)), np.zeros((p[-1], m[-1]))
    X, Y = np.eye(n0), np.zeros((n0, m[-1]))
    for k in range(N):
        Cl[p[k]:p[k + 1]] = Cc[k] @ X
        Dl[p[k]:p[k + 1]] = Cc[k] @ Y
        Dl[p[k]:p[k + 1], m[k]:m[k + 1]] += Dd[k]
        Y = Phi[k] @ Y
        Y[:, m[k]:m[k + 1]] += Bd[k]
        X = Phi[k] @ X
    return X, Y, Cl, Dl


def _sigma(A, B, C, D, t):
    """``sigma_max`` of the lifted transfer matrix at ``e^{j t}`` (Lanczos on the dense T)."""
    from scipy.sparse.linalg import svds

    RB = np.linalg.solve(np.exp(1j * t) * np.eye(A.shape[0]) - A, B)
    T = C @ RB + D
    if t == 0:
        T = T.real
    return float(svds(T, k=1, return_singular_vectors=False, tol=1e-10, random_state=0)[0])


def _peak(A, B, C, D, n):
    return max(_sigma(A, B, C, D, t) for t in np.linspace(0, np.pi, n))


def test_scaled_bound_against_the_dense_lifted_scaled_loop(case):
    """The scaled problem's loop has lifted gain <= gamma, and close to it (gamma is least)."""
    plant, unc, K, gamma = case["plant"], case["unc"], case["K"], case["gamma"]
    eps = _eps_knots(case)
    A, B, C, D = _scaled_lifted(plant, unc, K, eps, gamma)
    assert np.abs(np.linalg.eigvals(A)).max() < 1
    peak = _peak(A, B, C, D, 4)
    assert peak <= gamma * (1 + 1e-6)
    assert peak >= 0.97 * gamma  # the bisection's gamma is tight for its own loop
    # negative control: the nominal gains do not meet the scaled bound at that gamma
    assert _peak(*_scaled_lifted(plant, unc, case["Kn"], eps, gamma), 4) > gamma


def test_scaled_game_without_uncertainty_is_the_nominal_game(case):
    """``M = N = 0``: the scaled game's least gamma is the nominal periodic H-inf gamma."""
    plant, unc, gn = case["plant"], case["unc"], case["gn"]
    zero = pr.GaitUncertainty([0 * M for M in unc.M], [0 * N for N in unc.N], unc.nx)
    g0, _, _, _ = pr.robust_periodic_hinf(plant, zero, nominal=(gn, 0.5 * gn), golden_steps=0,
                                          young_scalars="period")
    assert g0 == pytest.approx(gn, rel=2e-3)
    assert case["gamma"] > 1.05 * gn  # the uncertainty costs something


def test_structured_scaled_game_is_the_dense_transcription(case):
    """The scaled game from its block-diagonal weights (the design's route) against the
    dense transcription (every knot's weight formed and inverted): the same gains, the
    same verdict below the least gamma; with the cross term ``eps N_x^T N_rho`` dropped it
    differs (negative control)."""
    plant, unc, gamma, eps = case["plant"], case["unc"], case["gamma"], _eps_knots(case)
    data = pr.scaled_data(plant, unc)
    P, K = pr.scaled_game(plant, unc, eps, 1.02 * gamma, data)
    Pd, Kd = pr._scaled_game_dense(plant, unc, eps, 1.02 * gamma)
    for a, b in ((P, Pd), (K, Kd)):
        assert max(np.abs(x - y).max() / np.abs(y).max() for x, y in zip(a, b, strict=True)) < 1e-8
    for game in (lambda g: pr.scaled_game(plant, unc, eps, g, data),
                 lambda g: pr._scaled_game_dense(plant, unc, eps, g)):
        with pytest.raises(pr.InfeasibleError):
            game(0.99 * gamma)
    broken = [{**d, "NrNx": 0 * d["NrNx"]} for d in data]
    _, Kb = pr.scaled_game(plant, unc, eps, 1.02 * gamma, broken)
    assert max(np.abs(x - y).max() / np.abs(y).max() for x, y in zip(Kb, Kd, strict=True)) > 1e-4


def test_young_scalars_per_phase_lower_gamma(case):
    """The design with one Young's scalar per phase of the gait (``--young-scalars phase``),
    searched from the best single one: its gamma is below the single scalar's, the scaled
    game is feasible at it with those scalars, and infeasible there with the single scalar
    (the control)."""
    plant, unc, info, gamma = case["plant"], case["unc"], case["info"], case["gamma"]
    assert info["young_scalars"] == "phase" and len(info["eps_per_phase"]) == 4
    assert gamma < (1 - 5e-3) * info["gamma_one_scalar"]
    eps_k = np.array(info["eps_per_phase"])[plant.phases]
    assert len(set(info["eps_per_phase"])) > 1
    pr.scaled_game(plant, unc, eps_k, gamma)  # feasible: raises otherwise
    with pytest.raises(pr.InfeasibleError):
        pr.scaled_game(plant, unc, info["eps"], gamma)
    with pytest.raises(pr.InfeasibleError):  # and tight: 1 % below it, infeasible too
        pr.scaled_game(plant, unc, eps_k, 0.99 * gamma)


def test_robust_gains_hold_on_100_realizations_and_the_nominal_do_not(case):
    plant, unc, K, gamma = case["plant"], case["unc"], case["K"], case["gamma"]
    rob = pr.check_realizations(plant, unc, K, gamma, count=100, norms=3)
    assert rob["all_stable"] and rob["floquet_radius_max"] < 1
    assert rob["all_below_gamma"] and rob["exceeding"] == 0
    assert rob["lifted_hinf_norm_max"] <= gamma * (1 + 1e-2)
    # negative control: the nominal design's gains exceed their own gamma on some realization
    nom = pr.check_realizations(plant, unc, case["Kn"], case["gn"], count=30)
    assert nom["exceeding"] > 0 and not nom["all_below_gamma"]


def test_realization_norm_against_a_sweep_of_its_lifted_loop(case):
    """The bounded-real test used on each realization against the ground truth (a sweep)."""
    plant, unc, K, gamma = case["plant"], case["unc"], case["K"], case["gamma"]
    ds = pr.uncertainty_realizations(unc, 1, np.random.default_rng(5))[0]
    pl = pr.realized_plant(plant, unc, ds)
    c = per.periodic_certificate(pl, K, rtol=1e-3, gamma_hint=gamma)
    A, B, C, D = per.lifted_system(pl, K)
    th = np.linspace(0, np.pi, 12)
    s = [_sigma(A, B, C, D, t) for t in th]
    i = int(np.argmax(s))
    peak = max([s[i]] + [_sigma(A, B, C, D, t) for t in np.linspace(
        th[max(i - 1, 0)], th[min(i + 1, len(th) - 1)], 8)])
    assert c["lifted_hinf_norm_lower"] * (1 - 1e-3) <= peak <= c["lifted_hinf_norm"] * (1 + 1e-6)
    assert pr._is_below(pl, K, peak * 1.01)[1] and not pr._is_below(pl, K, peak * 0.99)[1]
    # the realization really moves the plant (else the check would be vacuous)
    assert abs(c["lifted_hinf_norm"] - per.periodic_certificate(
        plant, K, gamma_hint=gamma)["lifted_hinf_norm"]) > 1e-4 * gamma


def test_physical_realizations_stay_below_gamma(case):
    """Fresh perturbed robots (not the fit's samples) under the robust gains."""
    r = pr.check_physical(case["g"], case["K"], case["gamma"], count=2, norms=False)
    assert r["all_stable"] and r["all_below_gamma"]


def test_cli_robust_along_a_gait(case, tmp_path, capsys, monkeypatch):
    import functools

    from hinfwalk.cli import main

    # the wiring is under test here, not the search: the grid of scalars only
    monkeypatch.setattr(pr, "robust_periodic_hinf",
                        functools.partial(pr.robust_periodic_hinf, golden_steps=0))
    out = tmp_path / "c"
    assert main(["design", "--gait", str(case["folder"]), "--method", "robust",
                 "--uncertainty-samples", "4", "--realizations", "5", "--out", str(out)]) == 0
    data = json.loads((out / "controller.json").read_text())
    cp = data["certificate"]["periodic"]
    assert data["method"] == "robust" and data["periodic"]["knots"] == 25
    assert cp["realizations"]["count"] == 5 and cp["realizations"]["all_below_gamma"]
    assert cp["floquet_radius"] < 1 and cp["lifted_hinf_norm"] <= cp["gamma"] * 1.001
    assert case["gn"] < cp["gamma"] and cp["uncertainty"]["samples"] == 4
    assert cp["young_scalars"] == pr.YOUNG_SCALARS == "period"
    assert cp["uncertainty"]["length_rel"] == pr.LENGTH_REL
    assert math.isfinite(cp["uncertainty"]["uncovered_max"])
    z = np.load(out / "gains.npz")
    assert z["K"].shape[0] == 25
    # robust is the default method along a gait too
    from hinfwalk.cli import build_parser
    from hinfwalk.commands.design_periodic import default_method

    given = build_parser().parse_args(["design", "--gait", "g", "--out", "o"]).method
    assert default_method(given) == "robust" and default_method("hinf") == "hinf"
    capsys.readouterr()
    # with the feet fed back the robust design runs (tests/test_periodic.py); a check on
    # no realization is refused
    assert main(["design", "--gait", str(case["folder"]), "--method", "robust",
                 "--realizations", "0", "--out", str(tmp_path / "e")]) != 0
    assert "--realizations" in capsys.readouterr().err
