"""hinfwalk.design: certificates, CLQR cross-checks, solver agreement, M -> 0, typed errors."""

from __future__ import annotations

import sys
import warnings

import control
import numpy as np
import pytest
import scipy.linalg

import hinfwalk
from hinfwalk.design.api import check_stabilizable, design, random_model
from hinfwalk.design.certificate import certify, require_valid
from hinfwalk.design.hinf import solve_brl
from hinfwalk.design.types import StateSpace
from hinfwalk.errors import (
    CertificateError,
    InfeasibleError,
    InputError,
    ModelFormatError,
    NotStabilizableError,
    SolverError,
)
from hinfwalk.model.linear import ConstrainedLinearModel, model_to_dict


@pytest.fixture(scope="module")
def fq():
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    # the default fitted uncertainty is beyond Theorem 1's reach (see docs/design.md);
    # a tenth of it is solvable
    return m.with_uncertainty(m.uncertainty.scaled(0.1))


def _slycot_norm(cl: StateSpace) -> float:
    """Independent route: python-control / Slycot's L-infinity norm."""
    return float(control.linfnorm(control.ss(cl.A, cl.B, cl.C, cl.D), tol=1e-10)[0])


def _check(ctrl, model):
    # (design() raises on an invalid certificate, so c.valid is not asserted: it cannot
    # fail; each of its parts is recomputed here by an independent route instead)
    c = ctrl.certificate
    eig = np.linalg.eigvals(model.A_r + model.B @ ctrl.K)
    assert eig.real.max() < 0
    np.testing.assert_allclose(c.max_real_eig, eig.real.max(), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(ctrl.closed_loop.A, model.A_r + model.B @ ctrl.K)
    ref = _slycot_norm(ctrl.closed_loop)
    np.testing.assert_allclose(c.hinf_norm, ref, rtol=1e-6)
    assert ctrl.gamma >= ref * (1 - 1e-6)
    assert ctrl.solver.wall_time_s >= ctrl.solver.solve_time_s > 0


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("method", ["hinf", "robust", "clqr"])
def test_certificate_on_random_models(method, seed):
    model = random_model(seed)
    ctrl = design(model, method, rate=None)
    _check(ctrl, model)
    if method != "clqr":
        # the LMI at the returned variables is negative definite (scaled coordinates)
        assert ctrl.certificate.extra["lmi_margin_scaled"] < 0
        assert ctrl.solver.n_variables == (62 if method == "hinf" else 65)
        assert ctrl.solver.iterations > 0 and ctrl.solver.name == "NATIVE"  # the default
        np.testing.assert_allclose(ctrl.K, ctrl.extra["U"] @ np.linalg.inv(ctrl.extra["P"]),
                                   rtol=1e-6, atol=1e-9 * np.abs(ctrl.K).max())


@pytest.mark.parametrize("method", ["hinf", "robust", "clqr"])
def test_certificate_on_flat_quadruped(fq, method):
    ctrl = design(fq, method, rate=None)
    _check(ctrl, fq)
    assert ctrl.model_name == "flat-quadruped"
    # (the robust guarantee is tested where gamma is tight: tests/test_robust_guarantee.py;
    # here gamma is ~40x the realizations' norms and a non-robust gain would pass too)


def test_callable_package_entry_point():
    model = random_model(0)
    ctrl = hinfwalk.design(model, "hinf", rate=None)
    assert ctrl.method == "hinf"
    # the same optimum as the module's function (one solver, deterministic)
    np.testing.assert_allclose(ctrl.K, design(model, "hinf", rate=None).K, rtol=1e-9)


def test_clqr_equals_scipy_and_python_control():
    model = random_model(2)
    ctrl = design(model, "clqr", rate=None)
    Q, R = 2000 * np.eye(6), 0.5 * np.eye(4)
    X = scipy.linalg.solve_continuous_are(model.A_r, model.B, Q, R)
    np.testing.assert_allclose(ctrl.K, -np.linalg.solve(R, model.B.T @ X), rtol=1e-8)
    Kc, Xc, _ = control.lqr(model.A_r, model.B, Q, R)
    # python-control uses u = -K x; hinfwalk uses u = K r
    np.testing.assert_allclose(ctrl.K, -np.asarray(Kc), rtol=1e-6)
    np.testing.assert_allclose(ctrl.extra["X"], Xc, rtol=1e-6)
    assert ctrl.certificate.extra["riccati_residual"] < 1e-10
    assert ctrl.gamma == ctrl.certificate.hinf_norm  # CLQR: gamma is the exact norm
    # custom weights
    c2 = design(model, "clqr", Q=np.diag(np.arange(1.0, 7.0)), R=2.0, rate=None)
    K2, _, _ = control.lqr(model.A_r, model.B, np.diag(np.arange(1.0, 7.0)), 2 * np.eye(4))
    np.testing.assert_allclose(c2.K, -np.asarray(K2), rtol=1e-6)


@pytest.mark.parametrize("robust", [False, True])
@pytest.mark.parametrize("which", ["random", "fq"])
def test_two_solvers_agree(fq, robust, which):
    """CLARABEL and CVXOPT (two interior-point codes) agree on the optimum of (14) / (21).

    The objective agrees to the solvers' gap (measured ~1e-8 relative): rtol 1e-6.
    gamma alone sits on a flat optimum (traded against eta and tr(U^T U)), so it agrees
    only to ~1e-5 (measured): rtol 1e-4.
    """
    model = random_model(1) if which == "random" else fq
    unc = model.uncertainty if robust else None
    kw = dict(robust=robust, alpha=1.0, beta=1e-3, max_cond=1e3)
    a = solve_brl(model.A_r, model.B, model.A_rho, model.C, unc, solver="CLARABEL", **kw)
    b = solve_brl(model.A_r, model.B, model.A_rho, model.C, unc, solver="CVXOPT", **kw)
    assert b.outcome.name == "CVXOPT"
    np.testing.assert_allclose(a.outcome.value, b.outcome.value, rtol=1e-6)
    np.testing.assert_allclose(a.gamma, b.gamma, rtol=1e-4)


def test_scaled_and_unscaled_agree():
    """The scaling is exact: the same optimum with and without it."""
    model = random_model(0)
    kw = dict(alpha=1.0, beta=1e-3, max_cond=None)
    a = solve_brl(model.A_r, model.B, model.A_rho, model.C, scale=True, **kw)
    b = solve_brl(model.A_r, model.B, model.A_rho, model.C, scale=False, **kw)
    np.testing.assert_allclose(a.outcome.value, b.outcome.value, rtol=1e-6)
    assert a.scaling.tau != 1.0


def test_robust_tends_to_nominal_as_uncertainty_shrinks(fq):
    nominal = solve_brl(fq.A_r, fq.B, fq.A_rho, fq.C, alpha=1.0, beta=1e-3, max_cond=1e3)
    gaps = []
    for f in (1.0, 0.1, 0.01, 0.001):
        r = solve_brl(fq.A_r, fq.B, fq.A_rho, fq.C, fq.uncertainty.scaled(f), robust=True,
                      alpha=1.0, beta=1e-3, max_cond=1e3)
        gaps.append(r.outcome.value - nominal.outcome.value)
    assert all(g >= -1e-6 for g in gaps)  # robust optimum >= nominal
    assert gaps[0] > gaps[1] > gaps[2] > gaps[3]
    assert gaps[-1] < 1e-2 * gaps[0] and abs(gaps[-1]) / nominal.outcome.value < 1e-3


def test_solver_fallback_recorded():
    ctrl = design(random_model(0), "hinf", solver=["MOSEK", "CLARABEL"], rate=None)
    assert ctrl.solver.tried == ["MOSEK", "CLARABEL"] and ctrl.solver.name == "CLARABEL"


def test_default_alpha_beta_and_options_recorded():
    ctrl = design(random_model(0), "robust", rate=None)
    assert ctrl.alpha == 1.0 and ctrl.beta == 1e-3
    assert ctrl.options["max_cond"] == 1e3 and ctrl.options["objective"] == "paper"
    assert len(ctrl.extra["eps"]) == 3 and min(ctrl.extra["eps"]) > 0


def test_sampled_certificate_and_warning(fq):
    pytest.importorskip("hinfwalk.analysis.sampled")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        ctrl = design(fq, "hinf", rate=1000.0)
    s = ctrl.certificate.extra["sampled"]
    assert {"rate_hz", "stable", "spectral_radius", "delay_margin_s"} <= set(s)
    if not s["stable"]:
        assert any("NOT stable" in str(x.message) for x in w)
    # a pole bound makes it survive 1 kHz, without warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        ok = design(fq, "hinf", rate=1000.0, max_pole=200.0)
    assert ok.certificate.extra["sampled"]["stable"]


# ---------------------------------------------------------------------------- errors


def test_bad_model_inputs():
    good = model_to_dict(random_model(0))
    bad = dict(good, B=np.ones((5, 4)).tolist())
    with pytest.raises(ModelFormatError, match="B"):
        design(bad, "hinf")
    nan = dict(good)
    A = np.array(good["A_r"])
    A[1, 2] = np.nan
    nan["A_r"] = A.tolist()
    with pytest.raises(ModelFormatError, match="NaN"):
        design(nan, "hinf")
    with pytest.raises(InputError, match="ConstrainedLinearModel"):
        design("model.json", "hinf")


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(method="lqg"), "method"),
        (dict(alpha=-1.0), "alpha"),
        (dict(alpha=float("nan")), "alpha"),
        (dict(beta=float("inf")), "beta"),
        (dict(max_gain=0.0), "max_gain"),
        (dict(max_torque=[1.0, 2.0]), "max_torque"),
        (dict(rate=-5.0), "rate"),
        (dict(solver="GUROBI"), "unknown SDP solver"),
        (dict(method="clqr", max_gain=10.0), "max_gain"),
        (dict(method="clqr", R=np.eye(3)), "R must be 4 x 4"),
        (dict(method="clqr", R=-np.eye(4)), "positive definite"),
        (dict(bogus=1), "unknown option"),
    ],
)
def test_bad_arguments(kw, match):
    kw = dict(kw)
    method = kw.pop("method", "hinf")
    with pytest.raises(InputError, match=match):
        design(random_model(0), method, **kw)


def test_robust_needs_uncertainty():
    with pytest.raises(InputError, match="uncertainty"):
        design(random_model(0, with_uncertainty=False), "robust")


def test_not_stabilizable():
    m = random_model(0, with_uncertainty=False)
    # an unstable mode the input cannot reach
    A = np.zeros((6, 6))
    A[:5, :5] = m.A_r[:5, :5] - 50 * np.eye(5)
    A[5, 5] = 0.3
    B = np.vstack([np.ones((5, 4)), np.zeros((1, 4))])
    bad = ConstrainedLinearModel("u", A, B, m.A_rho, m.C)
    with pytest.raises(NotStabilizableError, match="0.3"):
        design(bad, "hinf")
    with pytest.raises(NotStabilizableError):
        check_stabilizable(A, B)
    check_stabilizable(m.A_r, m.B)  # the random model is


def test_robust_with_the_default_uncertainty():
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    ctrl = design(m, "robust", rate=None)
    _check(ctrl, m)
    # docs/design.md: robust gamma 8.08, exact norm 0.206, ||K||_2 2257 at alpha = 1;
    # measured 8.0804 / 0.20611 / 2257; rel 1e-2 leaves room for the solver's flat
    # optimum (gamma moves ~1e-5, ||K|| ~1e-3 between solvers)
    assert ctrl.gamma == pytest.approx(8.08, rel=1e-2)
    assert ctrl.certificate.hinf_norm == pytest.approx(0.206, rel=1e-2)
    assert np.linalg.norm(ctrl.K, 2) == pytest.approx(2257, rel=1e-2)


def test_infeasible_robust_names_the_uncertainty_scale():
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    big = m.with_uncertainty(m.uncertainty.scaled(10.0))  # too large for (15)
    with pytest.raises(InfeasibleError, match=r"scaled by about 0\.1"):
        design(big, "robust", rate=None)


def test_solver_not_installed():
    with pytest.raises(SolverError, match="not installed"):
        design(random_model(0), "hinf", solver="MOSEK")


def test_observer_dispatch_missing_module(monkeypatch):
    monkeypatch.setitem(sys.modules, "hinfwalk.design.observer", None)
    with pytest.raises(InputError, match="observer"):
        design(random_model(0), "observer")


def test_observer_dispatch_passes_weights(monkeypatch):
    import types

    seen = {}

    def fake(model, *, alpha, beta, solver, **options):
        seen.update(alpha=alpha, beta=beta, solver=solver, **options)
        return design(model, "hinf", rate=None)

    monkeypatch.setitem(sys.modules, "hinfwalk.design.observer",
                        types.SimpleNamespace(design_observer=fake))
    design(random_model(0), "observer", alpha=2.0, solver="SCS", grid=[1.0])
    assert seen == {"alpha": 2.0, "beta": 1e-3, "solver": "SCS", "grid": [1.0]}


def test_certificate_rejects_wrong_gamma_and_unstable_loop():
    model = random_model(0)
    ctrl = design(model, "hinf", rate=None)
    cl = ctrl.closed_loop
    low = certify(cl, 0.5 * ctrl.certificate.hinf_norm)
    assert not low.valid
    with pytest.raises(CertificateError, match="exceeds the bound"):
        require_valid(low, "hinf")
    unstable = StateSpace(model.A_r, cl.B, cl.C, cl.D)
    bad = certify(unstable, 1e6)
    assert not bad.valid and bad.hinf_norm == float("inf")
    with pytest.raises(CertificateError, match="unstable"):
        require_valid(bad, "hinf")


def test_docs_design_numbers():
    """The numbers docs/design.md quotes for the flat quadruped (default pose and
    uncertainty, alpha = 1): each recomputed, the norm by Slycot, the sampled loop by its
    spectral radius, the poles by eigvals. rel 1e-2: the tables round to 3 digits and the
    optimum is flat in ||K|| (measured within 3e-3 of every quoted value)."""
    from hinfwalk.analysis.sampled import sampled_closed_loop
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    m = flat_quadruped_model()
    quoted = {  # method, options -> (gamma, exact norm, ||K||_2)
        ("hinf", ()): (5.72, 0.928, 566),
        ("clqr", ()): (None, 0.948, 286),
        ("robust", (("max_pole", 200.0),)): (8.13, 0.636, 2183),
        ("robust", (("max_gain", 500.0),)): (12.4, 1.98, 500),
    }
    for (method, opts), (gamma, norm, gain) in quoted.items():
        ctrl = design(m, method, rate=None, **dict(opts))
        if gamma is not None:
            assert ctrl.gamma == pytest.approx(gamma, rel=1e-2), (method, opts)
        assert _slycot_norm(ctrl.closed_loop) == pytest.approx(norm, rel=1e-2), (method, opts)
        assert np.linalg.norm(ctrl.K, 2) == pytest.approx(gain, rel=1e-2), (method, opts)
        poles = np.linalg.eigvals(m.A_r + m.B @ ctrl.K)
        Ad = sampled_closed_loop(m.A_r, m.B, m.A_rho, m.C, ctrl.K, rate=1000.0)[0]
        stable_1khz = np.abs(np.linalg.eigvals(Ad)).max() < 1
        if opts:
            # "max_pole=200 makes both stable at 1 kHz ... robust with max_gain=500
            # (fastest pole 78 rad/s)"; the unbounded designs are not
            assert stable_1khz, (method, opts)
            if dict(opts).get("max_gain"):
                assert np.abs(poles).max() == pytest.approx(78, rel=1e-2)
        elif method == "clqr":
            # docs/simulation.md: "a closed-loop pole at -2070 rad/s: sampled at 1 kHz its
            # loop has spectral radius 1.07 without delay and 1.44 with one sample of delay"
            assert np.abs(poles).max() == pytest.approx(2070, rel=1e-2)
            for d, rad in ((0, 1.07), (1, 1.44)):
                Ad = sampled_closed_loop(m.A_r, m.B, m.A_rho, m.C, ctrl.K, rate=1000.0,
                                         delay_samples=d)[0]
                assert np.abs(np.linalg.eigvals(Ad)).max() == pytest.approx(rad, abs=5e-3)
        else:
            assert not stable_1khz and np.abs(poles).max() > 4e3, method


def _fresh_design(then: str) -> list[str]:
    """Run ``then`` in a fresh interpreter after importing the design API and the flat
    quadruped as ``m`` (warnings off); the words it printed last."""
    import subprocess

    code = ("import sys, warnings; warnings.simplefilter('ignore');"
            "from hinfwalk.design.api import design;"
            "from hinfwalk.model.flat_quadruped import flat_quadruped_model;"
            "m = flat_quadruped_model();" + then)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    return (out.stdout.strip().splitlines() or [""])[-1].split()


def test_native_design_does_not_import_cvxpy():
    """CVXPY (~1 s and ~40 MB of import) is loaded only where a CVXPY solver is asked
    for: a native design in a fresh interpreter leaves it unimported; asking for
    Clarabel imports it (the control that the check can see an import)."""
    got = _fresh_design("design(m, 'robust', rate=None); a = 'cvxpy' in sys.modules;"
                        "design(m, 'hinf', rate=None, solver='CLARABEL');"
                        "print(a, 'cvxpy' in sys.modules)")
    assert got == ["False", "True"]


def test_design_does_not_import_the_worst_case_search():
    """``hinfwalk.analysis`` loads its submodules on first use: a design (whose
    certificate needs ``analysis.norms``) leaves the worst-case search and
    scipy.optimize unimported; asking the package for ``worst_case`` imports it (the
    control). Every name of ``__all__`` resolves to its submodule's object."""
    got = _fresh_design("design(m, 'hinf', rate=None);"
                        "a = 'hinfwalk.analysis.worstcase' in sys.modules;"
                        "b = 'scipy.optimize' in sys.modules;"
                        "import hinfwalk.analysis as an; an.worst_case;"
                        "print(a, b, 'hinfwalk.analysis.worstcase' in sys.modules)")
    assert got == ["False", "False", "True"]
    import importlib

    import hinfwalk.analysis as an

    for name in an.__all__:
        mod = importlib.import_module(f"hinfwalk.analysis.{an._WHERE[name]}")
        assert getattr(an, name) is getattr(mod, name)
    with pytest.raises(AttributeError):
        an.no_such_function  # noqa: B018
