"""Periodic gains along a gait and their certificates, each against an independent route."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
import scipy.linalg as sla
from gait_common import one_blas_thread, require_robots  # noqa: F401 (fixture)

require_robots()

from hinfwalk.design import periodic as per  # noqa: E402
from hinfwalk.gait import generate_gait, save_gait  # noqa: E402
from hinfwalk.gait.linear import linearize_gait  # noqa: E402


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    g = generate_gait("go2", "trot", rate=50.0)  # 25 knots: coarse, for the algebra
    folder = tmp_path_factory.mktemp("gait")
    save_gait(g, folder)
    plant = per.periodic_plant(linearize_gait(g))
    P, K, _ = per.periodic_dlqr(plant)
    return g, folder, plant, P, K


def _simulate(maps, x0, periods):
    x, norms = x0, [np.linalg.norm(x0)]
    for _ in range(periods):
        for M in maps:
            x = M @ x
        norms.append(np.linalg.norm(x))
    return np.array(norms)


def test_floquet_radius_is_the_growth_rate(case):
    _, _, plant, _, K = case
    rng = np.random.default_rng(0)
    for gains, stable in ((K, True), ([0 * Kk for Kk in K], False)):  # open loop: control
        c = per.periodic_certificate(plant, gains)
        assert c["stable"] == stable
        norms = _simulate(per.closed_loop_maps(plant, gains), rng.standard_normal(plant.dim(0)), 20)
        rate = (norms[20] / norms[10]) ** 0.1
        assert rate == pytest.approx(c["floquet_radius"], rel=0.05)
        assert (norms[20] < norms[0]) == stable


def _sweep(A, B, C, D, n=160):
    """Peak of sigma_max(T(e^{j theta})) over [0, pi], from the eigenvalues of T^H T."""
    CC, CD, DD = C.T @ C, C.T @ D, D.T @ D
    eye = np.eye(A.shape[0])

    def sigma(t):
        RB = np.linalg.solve(np.exp(1j * t) * eye - A, B)
        X = CD.T @ RB
        TT = RB.conj().T @ CC @ RB + X + X.conj().T + DD
        top = sla.eigh(TT, eigvals_only=True, subset_by_index=[TT.shape[0] - 1] * 2)
        return float(np.sqrt(max(0.0, top[0])))

    th = np.linspace(0, np.pi, n)
    s = [sigma(t) for t in th]
    i = int(np.argmax(s))
    fine = np.linspace(th[max(i - 1, 0)], th[min(i + 1, n - 1)], 30)
    sf = [sigma(t) for t in fine]
    j = int(np.argmax(sf))
    return sf[j], fine[j]


def test_lifted_norm_against_a_sweep_and_a_worst_input(case):
    _, _, plant, _, K = case
    c = per.periodic_certificate(plant, K)
    A, B, C, D = per.lifted_system(plant, K)
    peak, th = _sweep(A, B, C, D)
    assert c["lifted_hinf_norm_lower"] * (1 - 1e-3) <= peak <= c["lifted_hinf_norm"] * (1 + 1e-6)
    # time domain: the worst input found, repeated over 150 periods through the per-knot maps
    T = C @ np.linalg.solve(np.exp(1j * th) * np.eye(A.shape[0]) - A, B) + D
    v = sla.eigh(T.conj().T @ T)[1][:, -1]  # the top right singular vector
    if th < 1e-9:
        v = sla.eigh(T.real.T @ T.real)[1][:, -1]
    Phi = per.closed_loop_maps(plant, K)
    Cc = [Ck + Dk @ Kk for Ck, Dk, Kk in zip(plant.C, plant.D, K, strict=True)]
    m = np.cumsum([0] + [E.shape[1] for E in plant.E])
    x = np.zeros(plant.dim(0))
    ez = ed = 0.0
    for j in range(150):
        rho = (v * np.exp(1j * th * j)).real
        for k in range(plant.knots):
            d = rho[m[k]:m[k + 1]]
            z = Cc[k] @ x
            if j >= 50:  # after the transient
                ez, ed = ez + z @ z, ed + d @ d
            x = Phi[k] @ x + plant.E[k] @ d
    lower = np.sqrt(ez / ed)
    assert 0.97 * peak <= lower <= c["lifted_hinf_norm"] * (1 + 1e-6)
    # negative controls: the bounded-real tests fail just below the norm, pass above; the
    # plain recursion from zero (the slow route) agrees with the period's DARE (the fast one)
    for test in (per.lifted_gain_below, per.lifted_gain_below_fast):
        assert test(plant, K, 0.99 * c["lifted_hinf_norm_lower"]) is None
        assert test(plant, K, 1.01 * c["lifted_hinf_norm"]) is not None


def _lifted_open_loop(plant):
    """The open loop lifted over one period with the inputs w_0 .. w_{N-1} (for the DARE)."""
    N, nu, n0 = plant.knots, plant.nu, plant.dim(0)
    X, Y = np.eye(n0), np.zeros((n0, N * nu))
    Cs, Ds = [], []
    for k in range(N):
        Dk = np.zeros((plant.C[k].shape[0], N * nu))
        Dk[:, k * nu:(k + 1) * nu] = plant.D[k]
        Cs.append(plant.C[k] @ X)
        Ds.append(plant.C[k] @ Y + Dk)
        Y = plant.F[k] @ Y
        Y[:, k * nu:(k + 1) * nu] += plant.G[k]
        X = plant.F[k] @ X
    return X, Y, np.vstack(Cs), np.vstack(Ds)


def test_periodic_dlqr_is_the_lifted_dare(case):
    _, _, plant, P, K = case
    A, B, C, D = _lifted_open_loop(plant)
    Q, R, S = C.T @ C, D.T @ D, C.T @ D
    X = sla.solve_discrete_are(A, B, Q, R, s=S)
    KL = -np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A + S.T)
    assert np.abs(X - P[0]).max() <= 1e-6 * np.abs(X).max()
    assert np.abs(KL[:plant.nu] - K[0]).max() <= 1e-6 * np.abs(K[0]).max()
    # negative control: one backward sweep from zero (not periodic) is a different cost
    one, _, _ = per._sweeps(plant, np.zeros_like(P[0]), lambda k, Pn: _dlqr_step(plant, k, Pn),
                            np.inf, 1, "one sweep")
    assert np.abs(one[0] - X).max() > 1e-3 * np.abs(X).max()


def _dlqr_step(plant, k, Pn):
    F, G, C, D = plant.F[k], plant.G[k], plant.C[k], plant.D[k]
    H = D.T @ D + G.T @ Pn @ G
    L = G.T @ Pn @ F + D.T @ C
    Kk = -np.linalg.solve(H, L)
    return C.T @ C + F.T @ Pn @ F + L.T @ Kk, Kk


def test_periodic_hinf_beats_dlqr_and_meets_its_gamma(case):
    _, _, plant, _, K = case
    c_lqr = per.periodic_certificate(plant, K)
    gamma, Kh, _, info = per.periodic_hinf(plant, gamma_max=1.2 * c_lqr["lifted_hinf_norm"])
    c = per.periodic_certificate(plant, Kh)
    assert c["stable"] and c["lifted_hinf_norm_lower"] <= gamma
    # the exact norm of the H-infinity gains sits at gamma (to the bisections' tolerances)
    assert c["lifted_hinf_norm"] == pytest.approx(gamma, rel=3e-3)
    # negative control: the DLQR gains exceed this gamma
    assert c_lqr["lifted_hinf_norm_lower"] > gamma
    zero = np.zeros((plant.dim(0),) * 2)
    for game in (per._game, per._game_fast):  # sweeps to periodicity, and the period's DARE
        with pytest.raises(per.InfeasibleError):
            game(plant, 0.98 * info["gamma_lower"], zero, 1e-9, 400)
    # the two routes give the same periodic solution and gains above the optimum
    P1, K1, _ = per._game(plant, 1.05 * gamma, zero, 1e-11, 2000)
    P2, K2, _ = per._game_fast(plant, 1.05 * gamma)
    assert np.abs(P1[0] - P2[0]).max() <= 1e-6 * np.abs(P1[0]).max()
    assert np.abs(K1[0] - K2[0]).max() <= 1e-6 * np.abs(K1[0]).max()


def _slack(plant, P, gamma):
    """Least over the knots of ``eig(gamma^2 I - E^T P_{k+1} E) / gamma^2``."""
    N = plant.knots
    return min(np.linalg.eigvalsh(gamma**2 * np.eye(plant.E[k].shape[1])
                                  - plant.E[k].T @ P[(k + 1) % N] @ plant.E[k]).min()
               for k in range(N) if plant.E[k].shape[1]) / gamma**2


def test_gamma_margin_keeps_the_gains_bounded(case):
    """At the least gamma the game's concavity condition is nearly singular and the
    saddle-point gains grow; 5 % above it they are the DLQR's size, at a certified norm
    between the optimum and the design's gamma."""
    _, _, plant, _, K = case
    big = max(np.abs(Kk).max() for Kk in K)
    g0, K0, P0, i0 = per.periodic_hinf(plant)
    g1, K1, P1, i1 = per.periodic_hinf(plant, margin=0.05)
    assert i1["gamma_optimal"] == g0 and g1 == pytest.approx(1.05 * g0, rel=1e-12)
    m0, m1 = (max(np.abs(Kk).max() for Kk in KK) for KK in (K0, K1))
    assert m0 > 1.4 * big  # measured 120 against the DLQR's 75 (50 Hz trot)
    assert m1 < 1.1 * big  # 76
    # the cause: the concavity slack is nearly zero at the optimum, not with the margin
    s0, s1 = _slack(plant, P0, g0), _slack(plant, P1, g1)
    assert s0 < 0.05 < s1
    c = per.periodic_certificate(plant, K1, gamma_hint=g1)
    assert i1["gamma_lower"] <= c["lifted_hinf_norm_lower"] and c["lifted_hinf_norm"] <= g1
    assert c["lifted_hinf_norm"] > g0  # above the optimum: the price of the margin


def test_design_cli_writes_the_periodic_controller(case, tmp_path):
    from hinfwalk.cli import main

    g, folder, plant, _, K = case
    out = tmp_path / "c"
    assert main(["design", "--gait", str(folder), "--method", "clqr", "--out", str(out),
                 "-q"]) == 0
    d = json.loads((out / "controller.json").read_text())
    assert d["periodic"]["knots"] == g.knots and d["periodic"]["gains"] == "gains.npz"
    cp = d["certificate"]["periodic"]
    assert cp["floquet_radius"] < 1 and cp["lifted_hinf_norm"] == pytest.approx(d["gamma"])
    z = np.load(out / "gains.npz")
    n0 = int(z["n_active"][0])
    assert np.allclose(z["K"][0, :, :n0], K[0][:, :n0]) and z["K_u"].shape == (g.knots, 12, 12)
    assert main(["design", "--gait", str(folder), "--method", "observer", "--out",
                 str(tmp_path / "r"), "-q"]) == 2  # robust: tests/test_periodic_robust.py


def test_static_states_fed_back_stabilize_the_full_loop(case):
    """With rho exogenous the full loop (rho's own update included) grows; fed back, not."""
    g, _, plant, _, K = case
    c = per.periodic_certificate(plant, K)
    assert c["floquet_radius"] < 1 < c["floquet_radius_with_static_states"]
    lin = linearize_gait(g)
    fp = per.periodic_plant(lin, static="feedback")
    _, Kf, _ = per.periodic_dlqr(fp)
    cf = per.periodic_certificate(fp, Kf)
    assert cf["floquet_radius"] < 1 and cf["floquet_radius_with_static_states"] == \
        cf["floquet_radius"]
    # the full loop's growth rate, simulated (the exogenous design's full loop as control)
    rng = np.random.default_rng(1)
    norms = _simulate(per.closed_loop_maps(fp, Kf), rng.standard_normal(fp.dim(0)), 20)
    assert (norms[20] / norms[10]) ** 0.1 == pytest.approx(cf["floquet_radius"], rel=0.05)
    full = [np.vstack([np.hstack([P, E]), S]) for P, E, S in
            zip(per.closed_loop_maps(plant, K), plant.E, plant.S, strict=True)]
    norms = _simulate(full, rng.standard_normal(full[0].shape[1]), 20)
    assert (norms[20] / norms[10]) ** 0.1 == pytest.approx(
        c["floquet_radius_with_static_states"], rel=0.05)


def test_gains_on_mass_realizations(case):
    """Realizations of the per-knot model error (+-2 % masses and inertias, 4 samples)."""
    from hinfwalk.gait.linear import perturbed_robot
    from hinfwalk.gait.reference import gait_robot

    g, _, plant, _, K = case
    robot, _ = gait_robot("go2")
    rng = np.random.default_rng(0)
    nominal = per.periodic_certificate(plant, K)
    radii = []
    for _ in range(4):
        pr = per.periodic_plant(linearize_gait(g, perturbed_robot(robot, 0.02, rng)))
        c = per.periodic_certificate(pr, K)
        radii.append(c["floquet_radius"])
        assert c["stable"]
        # the same bases: the gains apply unchanged, and the plant did change
        assert 0 < np.abs(pr.F[3] - plant.F[3]).max() < 0.1 * np.abs(plant.F[3]).max()
    assert max(abs(r - nominal["floquet_radius"]) for r in radii) < 0.1
    # control of the machinery: with rel = 0 the realization is the nominal plant
    same = per.periodic_plant(linearize_gait(g, perturbed_robot(robot, 0.0, rng)))
    assert np.abs(same.F[3] - plant.F[3]).max() < 1e-9


def test_robust_law_for_the_engines_is_the_cli_design(case, tmp_path):
    """``design_law(g, "robust")`` (the walking comparison's) gives the gains and the
    certificate of ``hinfwalk design --method robust`` on the same gait."""
    from hinfwalk.cli import main
    from hinfwalk.errors import InputError
    from hinfwalk.simulate.periodic import design_law, load_periodic

    g, folder, *_ = case
    law = design_law(g, "robust", realizations=5)
    assert main(["design", "--gait", str(folder), "--method", "robust", "--realizations", "5",
                 "--out", str(tmp_path / "c"), "-q"]) == 0
    cli, _ = load_periodic(tmp_path / "c")
    assert np.abs(law.K - cli.K).max() <= 1e-9 * np.abs(cli.K).max()
    assert np.allclose(law.K_u, cli.K_u, rtol=0, atol=1e-9)
    cert = law.certificate["extra"]["periodic"]
    d = json.loads((tmp_path / "c" / "controller.json").read_text())["certificate"]["periodic"]
    assert cert["gamma"] == pytest.approx(d["gamma"], rel=1e-12)
    assert cert["realizations"]["all_below_gamma"] and cert["realizations"]["count"] == 5
    assert cert["gamma"] > cert["gamma_nominal"]  # the price of robustness
    with pytest.raises(InputError):
        design_law(g, "robust-open")


def test_robust_design_with_the_feet_fed_back(case):
    """The per-knot uncertainty moved onto the plant of ``static="feedback"`` (the columns
    on rho act on the state): the robust gains stay below their gamma on 10 realizations,
    the nominal H-infinity gains of that plant exceed theirs (negative control)."""
    from hinfwalk.design import periodic_robust as pr

    g, *_ = case
    lin = linearize_gait(g)
    fp = per.periodic_plant(lin, static="feedback")
    gn, Kn, _, ni = per.periodic_hinf(fp)
    unc = pr.feedback_uncertainty(pr.fit_gait_uncertainty(g, lin), fp)
    assert all(N.shape[1] == fp.F[k].shape[1] + fp.E[k].shape[1] for k, N in enumerate(unc.N))
    gamma, K, _, _ = pr.robust_periodic_hinf(fp, unc, nominal=(gn, ni["gamma_lower"]))
    rz = pr.check_realizations(fp, unc, K, gamma, count=10)
    assert rz["all_stable"] and rz["all_below_gamma"] and gamma > gn
    assert pr.check_realizations(fp, unc, Kn, gn, count=10)["exceeding"] > 0


def test_low_rank_composition_and_dare_start_match_the_dense_routes(case):
    """The Woodbury composition of the knots' maps equals the dense one (:func:`_compose`),
    and the DLQR started from the period's DARE equals the sweeps from zero."""
    _, _, plant, P, K = case
    Phi, CtC, _ = per._loop(plant, K)
    g2 = 1.1 * per.periodic_certificate(plant, K)["lifted_hinf_norm"] ** 2
    S = [np.eye(E.shape[1]) / g2 for E in plant.E]
    fast = per._period_map(Phi, plant.E, S, CtC, Sinv=[g2 * np.eye(len(s)) for s in S])
    dense = None
    for k in range(plant.knots - 1, -1, -1):
        t = (Phi[k], plant.E[k] @ plant.E[k].T / g2, CtC[k])
        dense = t if dense is None else per._compose(t, dense)
    for a, b in zip(fast, dense, strict=True):
        assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max()
    # the certificate's own composition (products of the disturbance's width)
    PE = [np.hstack([P_, E]) for P_, E in zip(Phi, plant.E, strict=True)]
    for a, b in zip(per._brl_period_map(PE, plant.E, CtC, g2), dense, strict=True):
        assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max()
    # the worst-disturbance loop's monodromy (per knot, from the periodic solution X_0)
    # is the period map's closed loop (I - G X_0)^-1 A, whose radius the oracle takes
    X = X0 = per.lifted_gain_below_fast(plant, K, np.sqrt(g2))
    worst = []
    for k in range(plant.knots - 1, -1, -1):
        E = plant.E[k]
        Lk = np.linalg.solve(g2 * np.eye(E.shape[1]) - E.T @ X @ E, E.T @ X @ Phi[k])
        worst.append(Phi[k] + E @ Lk)
        X = CtC[k] + Phi[k].T @ X @ Phi[k] + (E.T @ X @ Phi[k]).T @ Lk
    mono = per.monodromy(worst[::-1])
    A_, G_, _ = dense
    closed = np.linalg.solve(np.eye(A_.shape[0]) - G_ @ X0, A_)
    assert np.abs(closed - mono).max() <= 1e-8 * np.abs(mono).max()
    assert np.abs(closed - A_).max() > 1e-3 * np.abs(mono).max()  # the disturbance matters
    # negative control: the composition with the knots' disturbance dropped differs
    bare = per._period_map(Phi, [E[:, :0] for E in plant.E], [s[:0, :0] for s in S], CtC)
    assert np.abs(bare[2] - dense[2]).max() > 1e-3 * np.abs(dense[2]).max()
    # the DLQR: from the DARE (the default) against the sweeps from zero
    Pz, Kz, sz = per.periodic_dlqr(plant, start="zero", tol=1e-13, max_sweeps=2000)
    Pd, Kd, sd = per.periodic_dlqr(plant, tol=1e-13, max_sweeps=2000)
    assert sd < sz
    for a, b in zip(Kd, Kz, strict=True):
        assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max()
    # negative control: the DARE start alone, unchecked by sweeps, is not returned as is
    # when it is perturbed: one sweep from a perturbed start is rejected by the test
    with pytest.raises(per.InfeasibleError):
        per._sweeps(plant, 1.01 * Pd[0], lambda k, Pn: _dlqr_step(plant, k, Pn), 1e-10, 1,
                    "one sweep")


@pytest.mark.parametrize("static", ["exogenous", "feedback"])
def test_lifted_norm_is_python_controls_norm_of_the_dense_lifted_system(case, static):
    """The certificate's norm (the period's DARE, bisected) against slycot's H-infinity norm
    (``control.linfnorm``) of the loop lifted over the 25 knots as one dense system."""
    plant = case[2] if static == "exogenous" else per.periodic_plant(
        linearize_gait(case[0]), static="feedback")
    K = case[4] if static == "exogenous" else per.periodic_dlqr(plant)[1]
    c = per.periodic_certificate(plant, K, rtol=1e-7)
    A, B, C, D = per.lifted_system(plant, K)
    # [C D] = Q R: R keeps every output's norm at every frequency, with fewer rows
    R = np.linalg.qr(np.hstack([C, D]), mode="r")
    C, D = R[:, :A.shape[0]], R[:, A.shape[0]:]
    ref = control.linfnorm(control.ss(A, B, C, D, 1.0), tol=1e-10)[0]
    assert c["lifted_hinf_norm_lower"] * (1 - 1e-6) <= ref <= c["lifted_hinf_norm"] * (1 + 1e-6)
    # negative controls: the oracle rejects just below the reference norm, accepts above
    assert per.lifted_gain_below_fast(plant, K, ref * (1 - 1e-4)) is None
    assert per.lifted_gain_below_fast(plant, K, ref * (1 + 1e-4)) is not None


def test_certificate_search_checks_the_bound_it_returns(case, monkeypatch):
    """The certificate's search takes the DARE's verdicts unchecked and checks the bound it
    returns: it equals the search with every verdict checked; and with a provisional oracle
    that calls everything feasible (a broken DARE) the final check falls back to it."""
    _, _, plant, _, K = case
    checked = per._bracket_norm(lambda g: per.lifted_gain_below_fast(plant, K, g), None, 1e-3)
    c = per.periodic_certificate(plant, K)
    assert (c["lifted_hinf_norm"], c["lifted_hinf_norm_lower"]) == checked
    real = per.lifted_gain_below_fast

    def lying(pl, gains, gamma, *, loop=None, check=True):
        return real(pl, gains, gamma, loop=loop) if check else np.eye(pl.dim(0))

    monkeypatch.setattr(per, "lifted_gain_below_fast", lying)
    c2 = per.periodic_certificate(plant, K)
    assert (c2["lifted_hinf_norm"], c2["lifted_hinf_norm_lower"]) == checked
    # negative control: the unchecked search alone would have returned a bound far too low
    assert per._bracket_norm(lambda g: lying(plant, K, g, check=False), None, 1e-3)[0] < \
        1e-3 * checked[0]
