"""Tests of the sampled-loop designs (hinfwalk.design.discrete, DLQR) and of the sampled
law as the engines run it. Each computed quantity is checked against an independent
route: scipy's cont2discrete, a step-by-step simulation, Slycot and a unit-circle grid,
scipy / python-control Riccati solvers, simulated RMS gains, realizations discretized
exactly."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as ss

from hinfwalk.analysis.sampled import discrete_hinf_norm
from hinfwalk.design.api import design
from hinfwalk.design.clqr import design_dlqr
from hinfwalk.design.discrete import (
    augmented_plant,
    delta_uncertainty,
    design_discrete,
    exact_realization,
    integral_rows,
    law_closed_loop,
    lmi_delta,
    phi1,
    robust_discrete_samples,
)
from hinfwalk.design.types import Controller
from hinfwalk.errors import InputError
from hinfwalk.model.flat_quadruped import flat_quadruped_model
from hinfwalk.simulate.linear import simulate_law
from hinfwalk.simulate.nonlinear import Feedback

RATE = 1000.0


@pytest.fixture(scope="module")
def model():
    return flat_quadruped_model()


@pytest.fixture(scope="module")
def hinf_law(model):
    # the CLI's default sampled hinf design (max_gain 500)
    return design(model, "hinf", discrete=True, rate=RATE)


@pytest.fixture(scope="module")
def dlqr_int(model):
    # DLQR with integral action, integral weight raised so that it settles within seconds
    return design_dlqr(model, rate=RATE, integral=True, q_integral=2e5)


def _Kxi(ctrl):
    s = ctrl.sampling
    Ki = np.asarray(s["integral"]["K_i"]) if s["integral"] else np.zeros((ctrl.K.shape[0], 0))
    return np.hstack([ctrl.K, np.asarray(s["K_u"]), Ki])


# ----------------------------------------------------------------------------- plant
def test_discretization_against_cont2discrete(model):
    pl = augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    ref = ss.cont2discrete((model.A_r, np.hstack([model.B, model.A_rho]), model.C, 0),
                           1 / RATE, method="zoh")
    m = model.n_input
    # both exact: the difference is rounding of expm of a norm-0.1 matrix
    assert np.allclose(pl.Ad, ref[0], rtol=0, atol=1e-13)
    assert np.allclose(pl.Bd, ref[1][:, :m], rtol=0, atol=1e-13)
    assert np.allclose(pl.Ed, ref[1][:, m:], rtol=0, atol=1e-13)
    # the delta data tend to the continuous ones: Phi_1(AT) = I + AT/2 + O(T^2)
    P1 = phi1(model.A_r, 1 / RATE)
    assert np.linalg.norm(P1 - np.eye(6) - model.A_r / (2 * RATE)) < (
        np.linalg.norm(model.A_r, 2) / RATE) ** 2


def test_augmented_loop_against_step_by_step_law(model, dlqr_int):
    """xi[k+1] = (A + B Kxi) xi[k] + E rho equals the ZOH plant driven by Feedback.sample."""
    ctrl = dlqr_int
    pl = augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE, integral_rows(model))
    cl = law_closed_loop(pl, _Kxi(ctrl))
    rho = 0.05 * np.ones(model.n_static)
    r0 = 0.01 * np.arange(1, 7)
    fb = Feedback(ctrl, model, RATE)
    r = r0.copy()
    xi = np.concatenate([r0, ctrl.K @ r0, np.zeros(3)])
    for _ in range(300):
        u = fb.sample(r) - fb.u0
        assert np.allclose(u, xi[6:10], rtol=1e-10, atol=1e-12)
        r = pl.Ad @ r + pl.Bd @ u + pl.Ed @ rho
        xi = cl.A @ xi + cl.B @ rho
        assert np.allclose(r, xi[:6], rtol=1e-9, atol=1e-13)


def test_integral_rows_are_positions(model):
    assert integral_rows(model) == (3, 4, 5)


# ----------------------------------------------------------------------------- LMI
def test_delta_lmi_is_a_congruence_of_the_shift_form(model):
    rng = np.random.default_rng(3)
    pl = augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    T, nx, s, p = pl.T, pl.nx, pl.s, 6
    X = rng.normal(size=(nx, nx))
    P = X @ X.T + np.eye(nx)
    Y = rng.normal(size=(4, nx))
    g = 0.7
    Ld = lmi_delta(pl.Ad_aug, pl.Bd_aug, pl.Ed_aug, pl.C, T, P, Y, g)
    Ps, Ys = T * P, T * Y
    Z = np.zeros
    S = np.block([  # shift-form BRL (> 0), rows [x+; x; w; z]
        [Ps, pl.A @ Ps + pl.B @ Ys, pl.E, Z((nx, p))],
        [(pl.A @ Ps + pl.B @ Ys).T, Ps, Z((nx, s)), Ps @ pl.C.T],
        [pl.E.T, Z((s, nx)), g * np.eye(s), Z((s, p))],
        [Z((p, nx)), pl.C @ Ps, Z((p, s)), g * np.eye(p)],
    ])
    I = np.eye(nx)
    M = sla.block_diag(np.block([[I / T, Z((nx, nx))], [-I / T, I / math.sqrt(T)]]),
                       np.eye(s), np.eye(p))
    G = np.diag(np.concatenate([np.ones(nx), -np.ones(nx + s), np.ones(p)]))
    ref = -G @ M.T @ S @ M @ G
    # entries up to 1/T^2 * T = 1e3: rounding of the products
    assert np.allclose(Ld, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    # negative control: the congruence without the sqrt(T) row scaling does not match
    M2 = M.copy()
    M2[nx:2 * nx, nx:2 * nx] = I
    assert not np.allclose(Ld, -G @ M2.T @ S @ M2 @ G, atol=1e-3)


def test_uncertainty_through_discretization_first_order(model):
    """The channels of delta_uncertainty against realizations discretized exactly."""
    unc = model.uncertainty
    pl = augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    chans = delta_uncertainty(pl, model.A_r, model.B, model.A_rho, unc)
    rng = np.random.default_rng(0)
    n, m = 6, 4
    worst = 0.0
    for _ in range(20):
        Fs = []
        for M_, N_ in ((unc.M1, unc.N1), (unc.M2, unc.N2), (unc.M3, unc.N3)):
            F = rng.normal(size=(M_.shape[1], N_.shape[0]))
            Fs.append(F / np.linalg.norm(F, 2))
        Ai, Bi, Ri = exact_realization(model.A_r, model.B, model.A_rho, unc, *Fs)
        pi = augmented_plant(Ai, Bi, Ri, model.C, RATE)
        exact = np.hstack([pi.A_delta - pl.A_delta, pi.B_delta - pl.B_delta,
                           pi.E_delta - pl.E_delta])
        F1 = sla.block_diag(Fs[0], Fs[0])
        lin = np.zeros_like(exact)
        for ch, F in zip(chans, (F1, Fs[1], Fs[2]), strict=True):
            H = np.hstack([ch.Hx[:, :n + m], ch.Hw])
            lin += ch.Em[:n] @ F @ H
        rel = np.linalg.norm(exact - lin) / np.linalg.norm(exact)
        worst = max(worst, rel)
        # without the (T/2) dA G term of channel 1 the model misses a first-order part
        H0 = np.hstack([chans[0].Hx[:3, :n + m], chans[0].Hw[:3]])
        lin0 = lin - chans[0].Em[:n] @ F1 @ np.hstack([chans[0].Hx[:, :n + m], chans[0].Hw]) \
            + chans[0].Em[:n, :3] @ Fs[0] @ H0
        assert np.linalg.norm(exact - lin0) / np.linalg.norm(exact) > 10 * rel
    # remainder O((T ||A||)^2 + ||dA||): measured 1e-4 on the flat quadruped
    assert worst < 1e-3


# ----------------------------------------------------------------------------- norms
def test_discrete_norm_against_slycot_and_grid():
    """>= 100 random Schur-stable systems: discrete_hinf_norm, Slycot's linfnorm, a grid."""
    rng = np.random.default_rng(11)
    th = np.linspace(0, math.pi, 2001)
    z = np.exp(1j * th)
    for i in range(100):
        n, mi, po = 2 + i % 4, 1 + i % 2, 1 + (i // 2) % 2
        A = rng.normal(size=(n, n))
        A *= rng.uniform(0.3, 0.98) / max(np.abs(np.linalg.eigvals(A)))
        B, C = rng.normal(size=(n, mi)), rng.normal(size=(po, n))
        D = rng.normal(size=(po, mi)) * (i % 3 == 0)
        h = discrete_hinf_norm(A, B, C, D)
        sly = control.linfnorm(control.ss(A, B, C, D, 1.0), tol=1e-10)[0]
        assert h == pytest.approx(sly, rel=1e-6)  # both bisections to <= 1e-8
        Gz = C[None] @ np.linalg.solve(z[:, None, None] * np.eye(n)[None] - A[None], B[None])
        grid = float(np.linalg.svd(Gz + D[None], compute_uv=False)[:, 0].max())
        # the grid is a lower bound (up to the bisection's rtol 1e-8: measured 1.1e-8 above);
        # 2001 points on [0, pi] get within 2 % of the peak
        assert grid <= h * (1 + 1e-7) and grid >= 0.98 * h


# ----------------------------------------------------------------------------- DLQR
def test_dlqr_against_riccati_and_python_control(model):
    ctrl = design_dlqr(model, rate=RATE)
    pl = augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE)
    Q = np.zeros((10, 10))
    Q[:6, :6] = 2000 * np.eye(6)
    R = 0.5 * np.eye(4)
    X = sla.solve_discrete_are(pl.A, pl.B, Q, R)
    K = -np.linalg.solve(R + pl.B.T @ X @ pl.B, pl.B.T @ X @ pl.A)
    Kc, _, _ = control.dlqr(pl.A, pl.B, Q, R)  # Slycot: u = -Kc x
    Kxi = _Kxi(ctrl)
    scale = np.abs(K).max()
    assert np.allclose(Kxi, K, atol=1e-9 * scale)
    assert np.allclose(Kxi, -Kc, atol=1e-6 * scale)  # two Riccati solvers: cond ~ 1e6
    assert ctrl.certificate.valid and ctrl.certificate.extra["discrete"]["spectral_radius"] < 1
    # the certificate's norm is the exact discrete norm of the law's loop
    cl = law_closed_loop(pl, Kxi)
    assert ctrl.certificate.hinf_norm == pytest.approx(discrete_hinf_norm(cl.A, cl.B, cl.C),
                                                       rel=1e-9)


# ----------------------------------------------------------------------------- certificate
def test_hinf_law_certificate_and_rms_gain(model, hinf_law):
    c = hinf_law
    d = c.certificate.extra["discrete"]
    assert c.certificate.valid and d["spectral_radius"] < 1
    assert d["hinf_norm"] <= c.gamma * (1 + 1e-5)
    assert np.linalg.norm(c.K, 2) <= 500 * (1 + 1e-6)  # the default gain bound
    plant, Kxi = augmented_plant(model.A_r, model.B, model.A_rho, model.C, RATE), _Kxi(c)
    cl = law_closed_loop(plant, Kxi)
    assert d["hinf_norm"] == pytest.approx(discrete_hinf_norm(cl.A, cl.B, cl.C), rel=1e-9)
    # RMS gain on almost-periodic inputs (sum of two incommensurate sines in the worst
    # input direction at low frequency, where this loop peaks): below gamma, and close to
    # the norm (so the check is not vacuous)
    Gdc = cl.C @ np.linalg.solve(np.eye(cl.A.shape[0]) - cl.A, cl.B)
    v = np.linalg.svd(Gdc)[2][0]
    k = np.arange(200_000)
    w = (np.sin(2 * math.pi * 0.011 * k / RATE) + np.sin(math.sqrt(2) * 2 * math.pi * 0.013 * k
                                                          / RATE))[:, None] * v[None, :]
    xs = np.zeros(cl.A.shape[0])
    zs = np.zeros((k.size, 6))
    for i in range(k.size):
        zs[i] = cl.C @ xs
        xs = cl.A @ xs + cl.B @ w[i]
    half = k.size // 2
    gain = math.sqrt(np.mean(np.sum(zs[half:] ** 2, 1)) / np.mean(np.sum(w[half:] ** 2, 1)))
    assert gain <= c.gamma and gain <= d["hinf_norm"] * (1 + 1e-3)
    assert gain >= 0.9 * d["hinf_norm"]


@pytest.fixture(scope="module")
def tight_pair(model):
    """Minimum-gamma sampled designs (gamma tight): nominal and robust."""
    nom = design_discrete(model, "hinf", rate=RATE, objective="gamma", max_cond=1e3,
                          robust_samples=0)
    rob = design_discrete(model, "robust", rate=RATE, objective="gamma", robust_samples=0)
    return nom, rob


def test_robust_law_on_100_exact_realizations(model, tight_pair):
    nom, rob = tight_pair
    rs = robust_discrete_samples(model, _Kxi(rob), rob.gamma, RATE, n=100, seed=5)
    assert rs["all_stable"] and rs["max_hinf_norm"] <= rob.gamma
    # negative control: the nominal law's gamma is tight; uncertain plants exceed it
    rn = robust_discrete_samples(model, _Kxi(nom), nom.gamma, RATE, n=100, seed=5)
    assert rn["max_hinf_norm"] > nom.gamma * (1 + 1e-4)


# ----------------------------------------------------------------------------- integral
def test_integral_action_zero_steady_state_linear(model, dlqr_int):
    from hinfwalk.simulate.linear import initial_active_state, static_state

    rho = static_state(model)
    resp = simulate_law(dlqr_int, model, rho, r0=initial_active_state(model), t_final=5.0)
    assert resp.z_steady < 1e-12  # closed form: (I - A)^-1 E rho has r = 0
    assert resp.z_final < 1e-9
    # negative control: the same DLQR without the integral leaves an error
    plain = design_dlqr(model, rate=RATE)
    assert simulate_law(plain, model, rho, t_final=5.0).z_final > 1e-3


def test_integral_action_nonlinear_robot(model, dlqr_int):
    from hinfwalk.simulate.nonlinear import simulate_nonlinear
    from hinfwalk.simulate.scenarios import make_scenario

    sc = make_scenario("offset", model, duration=4.0)
    res = simulate_nonlinear(dlqr_int, model, sc)
    assert not res.metrics["diverged"]
    # settling tolerance of the run: the mean ||r|| over the last 0.5 s
    assert res.metrics["ss_error"] < 1e-4
    plain = simulate_nonlinear(design_dlqr(model, rate=RATE), model, sc)
    assert plain.metrics["ss_error"] > 100 * res.metrics["ss_error"]


# ----------------------------------------------------------------------------- engines
def _check_law(res, ctrl, rows, lim=None):
    """u[k+1] - u0 = clip(K r[k] + K_u (u[k] - u0) + K_i zeta[k]) for every recorded k."""
    s = ctrl.sampling
    K, Ku = ctrl.K, np.asarray(s["K_u"])
    Ki = np.asarray(s["integral"]["K_i"]) if s["integral"] else np.zeros((4, 0))
    u0 = res.extra["u0_model"]
    du = res.u - u0
    zeta = np.cumsum(res.r[:, rows], axis=0) / RATE
    zeta = np.vstack([np.zeros((1, len(rows))), zeta[:-1]])
    pred = res.r[:-1] @ K.T + du[:-1] @ Ku.T + zeta[:-1] @ Ki.T
    if lim is not None:
        pred = np.clip(pred + u0, -lim, lim) - u0
    return np.max(np.abs(du[1:] - pred))


@pytest.mark.parametrize("engine", ["nonlinear", "mujoco"])
def test_engines_apply_the_sampled_law_exactly(model, dlqr_int, engine):
    from hinfwalk.simulate.scenarios import make_scenario

    if engine == "nonlinear":
        from hinfwalk.simulate.nonlinear import simulate_nonlinear as sim
    else:
        pytest.importorskip("mujoco")
        from hinfwalk.simulate.mujoco_sim import simulate_mujoco as sim
    sc = make_scenario("offset", model, duration=0.1)
    res = sim(dlqr_int, model, sc)
    assert res.metrics["sampled_law"]
    err = _check_law(res, dlqr_int, [3, 4, 5])
    assert err < 1e-9 * np.abs(res.u).max()  # the same arithmetic: rounding only
    # the first sample holds u0 + K r[0]
    assert np.allclose(res.u[0] - res.extra["u0_model"], dlqr_int.K @ res.r[0])
    # negative controls: the law without K_u, or without the delay, does not fit the record
    no_ku = Controller(**{**dlqr_int.__dict__, "sampling": {
        **dlqr_int.sampling, "K_u": np.zeros((4, 4)).tolist()}})
    assert _check_law(res, no_ku, [3, 4, 5]) > 1e-3 * np.abs(res.u - res.u[0]).max()
    u0 = res.extra["u0_model"]
    instant = (res.r @ dlqr_int.K.T)[1:] + (res.u[:-1] - u0) @ np.asarray(
        dlqr_int.sampling["K_u"]).T
    assert np.max(np.abs(res.u[1:] - u0 - instant)) > 1e-3 * np.abs(res.u - res.u[0]).max()


def test_torque_limit_clips_and_law_sees_clipped(model, dlqr_int):
    from hinfwalk.simulate.nonlinear import simulate_nonlinear
    from hinfwalk.simulate.scenarios import make_scenario

    sc = make_scenario("offset", model, duration=0.05)
    free = simulate_nonlinear(dlqr_int, model, sc)
    lim = 0.9 * float(np.abs(free.u).max())
    res = simulate_nonlinear(dlqr_int, model, sc, torque_limit=lim)
    assert np.abs(res.u).max() <= lim + 1e-12
    assert np.isclose(np.abs(res.u).max(), lim)  # the limit is active
    assert _check_law(res, dlqr_int, [3, 4, 5], lim=lim) < 1e-9 * lim
    assert res.metrics["torque_limit"] == [lim] * 4


def test_feedback_rejects_other_rate_and_delay(model, dlqr_int):
    with pytest.raises(InputError, match="designed for 1000 Hz"):
        Feedback(dlqr_int, model, 500.0)
    with pytest.raises(InputError, match="one sample"):
        Feedback(dlqr_int, model, RATE, delay_samples=0)


def test_controller_json_round_trip(tmp_path, hinf_law):
    from hinfwalk.design.types import load_controller, save_controller

    p = save_controller(hinf_law, tmp_path / "controller.json")
    back = load_controller(p)
    assert back.sampling["rate_hz"] == RATE and back.sampling["delay_samples"] == 1
    assert np.allclose(back.sampling["K_u"], hinf_law.sampling["K_u"])
    assert back.sampling["integral"] is None
    d = back.certificate.extra["discrete"]
    assert set(d) >= {"spectral_radius", "hinf_norm", "lmi_margin"}
    for key in ("method", "K", "gamma", "closed_loop", "certificate", "solver"):
        assert key in hinf_law.to_dict()


def test_default_design_stands_at_its_rate(model):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning
        ctrl = design(model)
    assert ctrl.method == "robust" and ctrl.sampling["rate_hz"] == 1000.0
    assert ctrl.certificate.valid
    assert ctrl.certificate.extra["discrete"]["spectral_radius"] < 1
    assert ctrl.certificate.extra["robust_samples"]["all_stable"]


def test_errors(model):
    with pytest.raises(InputError, match="discrete=True"):
        design(model, "robust", integral=True)
    with pytest.raises(InputError, match="observer"):
        design(model, "observer", discrete=True)
    with pytest.raises(InputError, match="unknown option"):
        design(model, "hinf", discrete=True, max_pole=10.0)


def test_robot_claims_compare_at_the_same_rate():
    """Like for like: integral against integral, at matched effort (||K||_2 within
    ``MATCHED_EFFORT``), else no verdict."""
    from hinfwalk.experiments.robot_runs import MATCHED_EFFORT, _claims

    def row(design, method, ss, integral=False, diverged=False):
        return {"engine": "nonlinear", "scenario": "offset", "design": design, "method": method,
                "ss_error": None if diverged else ss, "diverged": diverged,
                "integral": integral, "rate_hz": 1000.0}

    rows = [row("hinf_sampled", "hinf", 0.022), row("robust_sampled_integral", "robust", 1e-3,
                                                    integral=True),
            row("clqr", "clqr", None, diverged=True), row("dlqr", "clqr", 0.020),
            row("dlqr_integral", "clqr", 5e-3, integral=True)]
    gains = {"hinf_sampled": 300.0, "dlqr": 287.0, "robust_sampled_integral": 500.0,
             "dlqr_integral": 450.0}
    designs = {k: {"gain_norm_2": v} for k, v in gains.items()}
    c = _claims(rows, designs)
    like = c["nonlinear"]
    assert like["clqr_design"] == "dlqr" and like["best_hinf"] == "hinf_sampled"
    assert like["ratio_clqr_over_hinf"] == pytest.approx(0.020 / 0.022)
    assert like["matched_effort"] and like["effort_ratio"] == pytest.approx(300 / 287)
    assert like["holds"] is False and like["hinf_beats_lqr"] is False
    withi = c["nonlinear_integral"]  # the integral H-inf design against the integral DLQR
    assert withi["best_hinf"] == "robust_sampled_integral"
    assert withi["clqr_design"] == "dlqr_integral" and withi["holds"] is True
    assert withi["ratio_clqr_over_hinf"] == pytest.approx(5.0)
    # the negative control: the same errors at unmatched effort give no verdict
    far = {**designs, "dlqr_integral": {"gain_norm_2": 500.0 * MATCHED_EFFORT * 1.01}}
    unmatched = _claims(rows, far)["nonlinear_integral"]
    assert unmatched["matched_effort"] is False and unmatched["holds"] is None
    # no LQR design stood: nothing to compare (not a win for H-infinity)
    c2 = _claims([r for r in rows if r["design"] != "dlqr"], designs)
    assert c2["nonlinear"]["holds"] is None


def test_cli_design_discrete_and_simulate(tmp_path, capsys):
    """The contract: --discrete writes 'sampling' and certificate.discrete; every engine
    of simulate runs the law at its rate; --torque-limit clips."""
    import json

    from hinfwalk.cli import main

    out = tmp_path / "c"
    assert main(["design", "--model", "flat-quadruped", "--method", "clqr", "--discrete",
                 "--integral", "--rate", "1000", "--out", str(out)]) == 0
    d = json.loads((out / "controller.json").read_text())
    assert d["sampling"]["rate_hz"] == 1000.0 and d["sampling"]["delay_samples"] == 1
    assert d["sampling"]["integral"]["rows"] == [3, 4, 5]
    assert set(d["certificate"]["discrete"]) >= {"spectral_radius", "hinf_norm", "lmi_margin"}
    assert "sampled law at 1000 Hz" in capsys.readouterr().out
    s = tmp_path / "s"
    assert main(["simulate", "--controller", str(out), "--engine", "linear", "--out",
                 str(s)]) == 0
    meta = json.loads((s / "summary.json").read_text())
    assert meta["metrics"]["rate_hz"] == 1000.0 and meta["metrics"]["z_final"] < 1e-9
    assert main(["simulate", "--controller", str(out), "--engine", "nonlinear", "--duration",
                 "0.05", "--torque-limit", "15", "--out", str(tmp_path / "n")]) == 0
    meta = json.loads((tmp_path / "n" / "summary.json").read_text())
    assert meta["metrics"]["sampled_law"] and meta["metrics"]["torque_limit"] == [15.0] * 4
    assert meta["metrics"]["peak_torque"] <= 15.0
    assert main(["simulate", "--controller", str(out), "--engine", "nonlinear", "--rate", "500",
                 "--out", str(tmp_path / "x")]) != 0
    assert "designed for 1000 Hz" in capsys.readouterr().err
