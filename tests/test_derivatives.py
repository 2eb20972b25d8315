"""The analytical linearization (Pinocchio's derivatives, implicit KKT differentiation).

Independent routes:

* central finite differences of the package's own KKT solve, at the steps h and 2h, the
  agreement judged against their Richardson error estimate;
* complex-step derivatives (exact to rounding) of a planar Lagrangian of the flat
  quadruped written here in closed form, with Coriolis and contact drift terms, no
  Pinocchio (Pinocchio's C++ routines are compiled for real scalars only, so the
  complex step cannot go through them);
* Pinocchio's own ``computeConstraintDynamicsDerivatives`` (a separate C++
  implementation of the contact-dynamics derivatives) for the spatial robots.

Negative controls: the drift term's derivative (the contact frames' acceleration) left
out, and the contact wrench held in the body instead of in world axes, are both caught.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg as sla
from test_urdf import needs_erd

from hinfwalk.errors import InputError
from hinfwalk.model import derivatives as dmod
from hinfwalk.model import robots
from hinfwalk.model.derivatives import constrained_dynamics_derivatives
from hinfwalk.model.flat_quadruped import (
    FlatQuadrupedParams,
    Pose,
    flat_quadruped_model,
    flat_quadruped_robot,
)
from hinfwalk.model.linearize import (
    constraint_bases,
    default_linearization,
    linearization,
    linearize,
    solve_statics,
)

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


_ROBOTS: dict = {}


def _robot(name):
    """(robot, q0, u0) of a robot standing in its default pose (cached per module)."""
    if name not in _ROBOTS:
        if name == "flat-quadruped":
            robot, q0 = flat_quadruped_robot()
        else:
            robot, q0, _ = robots.builtin_robot(name)
        _ROBOTS[name] = (robot, q0, solve_statics(robot, q0).u0)
    return _ROBOTS[name]


def _states(robot, q0, u0, count, seed):
    """``count`` poses near ``q0`` (not equilibria: torques off the statics), each at rest
    and with a perturbed velocity."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        q = q0 if i == 0 else pin.integrate(robot.model, q0, 0.08 * rng.normal(size=robot.nv))
        u = u0 + (0.0 if i == 0 else 2.0) * rng.normal(size=robot.nu)
        out.append((q, np.zeros(robot.nv), u))
        out.append((q, 0.6 * rng.normal(size=robot.nv), u))
    return out


def _fd_agreement(robot, q, v, u):
    """(max |analytical - fd|, Richardson estimate of the fd error, max |entry|)."""
    A, B, _ = linearize(robot, q, u, v0=v, method="analytical")
    Af, Bf, rich = linearize(robot, q, u, v0=v, method="fd")
    diff = max(np.abs(A - Af).max(), np.abs(B - Bf).max())
    return diff, rich, max(np.abs(Af).max(), np.abs(Bf).max())


def _agrees(diff, rich, big):
    # the fd error is the Richardson estimate (truncation) plus rounding ~ eps |f| / h
    return diff <= 10.0 * rich + 1e-9 * big and diff <= 1e-6 * big


# robots at full count (5 poses, each at rest and moving) and the lighter ones (2 poses)
_FULL = [("flat-quadruped", 5), ("go2", 5)]
_LIGHT = [("solo12", 2), ("g1", 2), ("talos", 2), ("talos-full", 1)]


@pytest.mark.parametrize(
    "name,count",
    [pytest.param(n, c, marks=() if n == "flat-quadruped" else needs_erd) for n, c in _FULL]
    + [pytest.param(n, c, marks=needs_erd) for n, c in _LIGHT],
)
def test_analytical_equals_central_differences(name, count):
    robot, q0, u0 = _robot(name)
    for q, v, u in _states(robot, q0, u0, count, seed=len(name)):
        diff, rich, big = _fd_agreement(robot, q, v, u)
        assert rich < 1e-6 * big  # the fd reference itself is good to ~1e-6 relative
        assert _agrees(diff, rich, big), (name, v.any(), diff, rich, big)


def test_negative_control_drift_derivative_left_out(monkeypatch):
    """The frame-acceleration derivative of the drift term ``Jdot v`` dropped: caught as
    soon as the robot moves (at rest with equilibrium torques, qdd = 0 and v = 0 make
    that term vanish, so only a moving state can see it)."""
    robot, q0, u0 = _robot("flat-quadruped")
    (q, v0, u), (_, v, _) = _states(robot, q0, u0, 2, seed=3)[2:4]
    assert _agrees(*_fd_agreement(robot, q, v, u))
    real = dmod.contact_rate_derivatives

    def no_frame_acceleration(robot, q, v, a, data=None):
        dJv, dac_dq, dac_dv = real(robot, q, v, a, data)
        return dJv, np.zeros_like(dac_dq), np.zeros_like(dac_dv)

    monkeypatch.setattr(dmod, "contact_rate_derivatives", no_frame_acceleration)
    diff, rich, big = _fd_agreement(robot, q, v, u)
    assert not _agrees(diff, rich, big)
    assert diff > 1e3 * rich  # far outside the fd error, not a marginal miss


def _dlam_dq_error(robot, q, v, u):
    """max |dlam/dq (analytical) - central differences| and the differences' own scale."""
    d = constrained_dynamics_derivatives(robot, q, v, u)
    h = 1e-6

    def lam(x):
        return robot.constrained_dynamics(pin.integrate(robot.model, q, x), v, u)[1]

    ref = np.array([(lam(h * e) - lam(-h * e)) / (2 * h) for e in np.eye(robot.nv)]).T
    return np.abs(d.dlam_dq - ref).max(), np.abs(ref).max()


def test_negative_control_wrench_held_in_the_body(monkeypatch):
    """``J^T lam`` differentiated with ``lam`` fixed in the body (Pinocchio's ``fext``
    convention) instead of in world axes. The difference lies in ``range(J^T)``, which
    the multipliers absorb: ``A`` does not see it, ``dlam/dq`` does."""
    robot, q0, u0 = _robot("flat-quadruped")
    v = np.zeros(robot.nv)
    err, scale = _dlam_dq_error(robot, q0, v, u0)
    assert err < 1e-6 * scale

    class _Pin:  # the module's pin, with the frame Jacobian of the correction term zeroed
        def __getattr__(self, name):
            return getattr(pin, name)

        @staticmethod
        def getFrameJacobian(model, data, fid, rf):
            J = pin.getFrameJacobian(model, data, fid, rf)
            return 0.0 * J if rf == pin.ReferenceFrame.LOCAL else J

    A, _, _ = linearize(robot, q0, u0)
    monkeypatch.setattr(dmod, "pin", _Pin())
    err, scale = _dlam_dq_error(robot, q0, v, u0)
    assert err > 0.1 * scale
    A_body, _, _ = linearize(robot, q0, u0)
    np.testing.assert_allclose(A_body, A, atol=1e-9 * np.abs(A).max())


# --- complex step through an independent planar Lagrangian -----------------------------
_P = FlatQuadrupedParams()


def _planar_terms(q, v):
    """Per body: mass, rotational inertia, COM position, COM Jacobian, ``Jdot v`` and the
    angle's coefficient row; and the feet's position, Jacobian and ``Jdot v``.

    Closed form (complex-safe): a point ``c + sum_j a_j u(phi_j)`` with ``phi_j = n_j . q``
    has Jacobian ``dc + sum_j a_j u'(phi_j) n_j`` and ``Jdot v = -sum_j a_j u(phi_j)
    (n_j . v)^2`` (``u'' = -u`` for a unit vector turning at unit rate).
    """
    p = _P
    n_th = np.eye(7)[2]

    def rod(th):  # the body's axis: (cos th, -sin th) in (x, z)
        return np.array([np.cos(th), -np.sin(th)]), np.array([-np.sin(th), -np.cos(th)])

    def leg(phi):  # a link at angle phi: (-sin phi, -cos phi)
        return np.array([-np.sin(phi), -np.cos(phi)]), np.array([-np.cos(phi), np.sin(phi)])

    base = np.zeros((2, 7), dtype=complex)
    base[0, 0] = base[1, 1] = 1.0

    def point(terms):
        pos = np.array([q[0], q[1]], dtype=complex)
        J = base.copy()
        drift = np.zeros(2, dtype=complex)
        for a, (u, du), n in terms:
            pos = pos + a * u
            J = J + a * np.outer(du, n)
            drift = drift - a * u * (n @ v) ** 2
        return pos, J, drift

    e = rod(q[2])
    bodies = [(p.m2, p.m2 * p.l2**2 / 12, *point([]), n_th)]
    feet = []
    for i, s in enumerate((1.0, -1.0)):
        n1 = n_th + np.eye(7)[3 + 2 * i]
        n2 = n1 + np.eye(7)[4 + 2 * i]
        hip = [(s * p.l2 / 2, e, n_th)]
        l1, l2 = leg(n1 @ q), leg(n2 @ q)
        inertia = p.m1 * p.l1**2 / 12
        bodies.append((p.m1, inertia, *point(hip + [(p.l1 / 2, l1, n1)]), n1))
        bodies.append((p.m1, inertia, *point(hip + [(p.l1, l1, n1), (p.l1 / 2, l2, n2)]), n2))
        feet.append(point(hip + [(p.l1, l1, n1), (p.l1, l2, n2)]))
    return bodies, feet


def _planar_dynamics(q, v, u):
    """``[qdd; lam]`` of ``sum_k m_k J_k^T (J_k qdd + Jdot_k v) + I_k n_k n_k^T qdd + g
    = S u + J_f^T lam``, ``J_f qdd + Jdot_f v = 0`` (d'Alembert for planar rigid bodies)."""
    bodies, feet = _planar_terms(q, v)
    M = np.zeros((7, 7), dtype=complex)
    h = np.zeros(7, dtype=complex)
    for m, inertia, _, J, drift, n in bodies:
        M = M + m * J.T @ J + inertia * np.outer(n, n)
        h = h + m * J.T @ drift + m * _P.gravity * J[1]
    Jf = np.vstack([f[1] for f in feet])
    df = np.concatenate([f[2] for f in feet])
    S = np.eye(7)[:, 3:]
    kkt = np.block([[M, -Jf.T], [Jf, np.zeros((4, 4))]])
    return np.linalg.solve(kkt, np.concatenate([S @ u - h, -df]))


def _complex_step(fun, x, h=1e-30):
    x = np.asarray(x, dtype=complex)
    return np.array([np.imag(fun(x + 1j * h * e)) / h for e in np.eye(x.size)]).T


def test_planar_lagrangian_is_the_robot():
    """The closed-form model gives the package's qdd and lam (so its derivatives are a
    fair reference)."""
    robot, q0, u0 = _robot("flat-quadruped")
    for q, v, u in _states(robot, q0, u0, 3, seed=5):
        qdd, lam = robot.constrained_dynamics(q, v, u)
        ref = np.real(_planar_dynamics(q, v, u))
        np.testing.assert_allclose(qdd, ref[:7], atol=1e-9 * np.abs(ref).max())
        np.testing.assert_allclose(lam, ref[7:], rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_analytical_equals_complex_step_of_planar_lagrangian():
    robot, q0, u0 = _robot("flat-quadruped")
    for q, v, u in _states(robot, q0, u0, 5, seed=11):
        d = constrained_dynamics_derivatives(robot, q, v, u)
        # planar base: q (+) dq = q + dq, so the complex step acts on q itself
        ref_q = _complex_step(lambda x, v=v, u=u: _planar_dynamics(x, v, u), q)
        ref_v = _complex_step(lambda x, q=q, u=u: _planar_dynamics(q, x, u), v)
        ref_u = _complex_step(lambda x, q=q, v=v: _planar_dynamics(q, v, x), u)
        got = np.vstack([
            np.hstack([d.dqdd_dq, d.dqdd_dv, d.dqdd_dtau]),
            np.hstack([d.dlam_dq, d.dlam_dv, d.dlam_dtau]),
        ])
        ref = np.hstack([ref_q, ref_v, ref_u])
        # complex step is exact to rounding: the agreement is rounding (cond(KKT) ~ 1e3),
        # three orders below the finite differences' error
        np.testing.assert_allclose(got, ref, atol=1e-10 * np.abs(ref).max())


# --- Pinocchio's own constraint-dynamics derivatives -----------------------------------
def _pinocchio_route(robot, q, v, u):
    model = robot.model
    models = []
    for c, fid in zip(robot.contacts, robot.frame_ids, strict=True):
        fr = model.frames[fid]
        kind = pin.ContactType.CONTACT_3D if c.kind == "point" else pin.ContactType.CONTACT_6D
        models.append(pin.RigidConstraintModel(kind, model, fr.parentJoint, fr.placement, _LWA))
    models = pin.StdVec_RigidConstraintModel(models)
    datas = pin.StdVec_RigidConstraintData([m.createData() for m in models])
    data = model.createData()
    pin.initConstraintDynamics(model, data, models, datas)
    prox = pin.ProximalSettings(1e-12, 1e-12, 0.0, 1)
    qdd = pin.constraintDynamics(model, data, q, v, robot.S @ u, models, datas, prox)
    out = pin.computeConstraintDynamicsDerivatives(model, data, models, datas, prox)
    # the results are views into ``data``: copy them before it goes
    return qdd.copy(), data.lambda_c.copy(), tuple(np.array(x, copy=True) for x in out)


@needs_erd
@pytest.mark.parametrize("name", ["go2", "talos"])
def test_analytical_equals_pinocchio_constraint_dynamics_derivatives(name):
    """Point contacts (CONTACT_3D) at any velocity; flat feet (CONTACT_6D) at rest and at
    velocities that keep the feet still (``J v = 0``): Pinocchio's 6-D constraint holds
    the *spatial* acceleration, which differs from the classical one by ``w x v`` of the
    foot, zero with its derivatives when the foot does not move."""
    robot, q0, u0 = _robot(name)
    rng = np.random.default_rng(2)
    flat = robot.contacts[0].kind == "flat"
    for i in range(3):
        q = pin.integrate(robot.model, q0, 0.05 * rng.normal(size=robot.nv))
        v = 0.5 * rng.normal(size=robot.nv) if i else np.zeros(robot.nv)
        if flat:
            Z = sla.null_space(robot.constraint_jacobian(q))
            v = Z @ (Z.T @ v)
        u = u0 + rng.normal(size=robot.nu)
        d = constrained_dynamics_derivatives(robot, q, v, u)
        qdd, lam, (ddq_dq, ddq_dv, ddq_dtau, dl_dq, dl_dv, dl_dtau) = _pinocchio_route(
            robot, q, v, u
        )
        for got, ref in [
            (d.qdd, qdd), (d.lam, lam), (d.dqdd_dq, ddq_dq), (d.dqdd_dv, ddq_dv),
            (d.dqdd_dtau, ddq_dtau @ robot.S), (d.dlam_dq, dl_dq), (d.dlam_dv, dl_dv),
            (d.dlam_dtau, dl_dtau @ robot.S),
        ]:
            np.testing.assert_allclose(got, ref, atol=1e-10 * max(np.abs(ref).max(), 1.0))


# --- Baumgarte terms, moving bases, the option ------------------------------------------
@pytest.mark.parametrize("name", ["flat-quadruped", pytest.param("talos", marks=needs_erd)])
def test_baumgarte_derivatives_equal_central_differences(name):
    """The simulation's stabilized acceleration constraint, ``J qdd + Jdot v = -kd J v -
    kp h(q)``, away from the contact targets."""
    robot, q0, u0 = _robot(name)
    rng = np.random.default_rng(4)
    q = pin.integrate(robot.model, q0, 0.05 * rng.normal(size=robot.nv))
    v = 0.5 * rng.normal(size=robot.nv)
    u = u0 + rng.normal(size=robot.nu)
    bg = (400.0, 40.0)
    d = constrained_dynamics_derivatives(robot, q, v, u, baumgarte=bg)

    def f(q, v):
        return np.concatenate(robot.constrained_dynamics(q, v, u, baumgarte=bg))

    h = 1e-6
    Fq = np.array([
        (f(pin.integrate(robot.model, q, h * e), v) - f(pin.integrate(robot.model, q, -h * e), v))
        / (2 * h)
        for e in np.eye(robot.nv)
    ]).T
    Fv = np.array([(f(q, v + h * e) - f(q, v - h * e)) / (2 * h) for e in np.eye(robot.nv)]).T
    got = np.vstack([np.hstack([d.dqdd_dq, d.dqdd_dv]), np.hstack([d.dlam_dq, d.dlam_dv])])
    ref = np.hstack([Fq, Fv])
    np.testing.assert_allclose(got, ref, atol=1e-6 * np.abs(ref).max())
    d0 = constrained_dynamics_derivatives(robot, q, v, u)  # the terms do matter here
    assert np.abs(d0.dqdd_dv - d.dqdd_dv).max() > 1e-2 * np.abs(ref).max()


@pytest.mark.parametrize("name", ["flat-quadruped", pytest.param("g1", marks=needs_erd)])
def test_constraint_bases_with_velocity(name):
    """``d(J v)/dq`` of ``G`` from Pinocchio's velocity derivatives equals central
    differences; the bases still span ``null(G)`` and its complement."""
    robot, q0, _ = _robot(name)
    v = 0.4 * np.random.default_rng(6).normal(size=robot.nv)
    G, N, Np = constraint_bases(robot, q0, v, method="analytical")
    Gf, _, _ = constraint_bases(robot, q0, v, method="fd")
    np.testing.assert_allclose(G, Gf, atol=1e-7 * np.abs(Gf).max())
    np.testing.assert_allclose(G @ N, 0.0, atol=1e-10 * np.abs(G).max())
    np.testing.assert_allclose(N.T @ Np, 0.0, atol=1e-12)
    assert N.shape[1] + Np.shape[1] == 2 * robot.nv


def test_linearization_option():
    robot, q0, u0 = _robot("flat-quadruped")
    assert default_linearization() == "analytical"
    with linearization("fd"):
        assert default_linearization() == "fd"
        _, _, err = linearize(robot, q0, u0)
        assert 1e-10 < err < 1e-7  # a Richardson estimate, not a rounding one
    assert default_linearization() == "analytical"
    _, _, err = linearize(robot, q0, u0)
    assert err < 1e-10
    with pytest.raises(InputError, match="analytical, fd"):
        linearize(robot, q0, u0, method="complex")
    with pytest.raises(InputError, match="v0 needs 7"):
        linearize(robot, q0, u0, v0=np.zeros(3))


# --- the models: unchanged to the finite-difference error -------------------------------
@pytest.fixture(scope="module")
def fq_both():
    pose = Pose(height=0.43, pitch=0.03)  # not cached by other tests
    return (
        flat_quadruped_model(pose, linearization="analytical"),
        flat_quadruped_model(pose, linearization="fd"),
    )


def test_flat_quadruped_model_equals_the_finite_difference_model(fq_both):
    an, fd = fq_both
    assert an.parameters["linearization"]["kind"] == "analytical"
    assert fd.parameters["linearization"]["kind"] == "fd"
    err = fd.parameters["linearization"]["error_estimate"]
    for k in ("A_r", "B", "A_rho"):
        a, b = getattr(an, k), getattr(fd, k)
        assert np.abs(a - b).max() <= 10 * err, k
    np.testing.assert_allclose(an.N, fd.N, atol=1e-12)
    np.testing.assert_allclose(an.u0, fd.u0, atol=1e-12)
    # the uncertainty blocks of the same seed: the same fit of samples that differ by
    # the finite differences' error
    for k in ("M1", "N1", "M2", "N2", "M3", "N3"):
        a, b = getattr(an.uncertainty, k), getattr(fd.uncertainty, k)
        assert a.shape == b.shape
        assert np.abs(a - b).max() <= 1e-6 * np.abs(b).max(), k
    # negative control of the comparison: another seed is not "the same blocks"
    other = flat_quadruped_model(Pose(height=0.43, pitch=0.03), seed=1)
    assert np.abs(other.uncertainty.M1 - an.uncertainty.M1).max() > 1e-3 * np.abs(
        an.uncertainty.M1
    ).max()


@needs_erd
def test_urdf_uncertainty_on_the_fast_path():
    """The URDF robots' default uncertainty goes through the shared :func:`linearize`:
    the analytical fit equals the finite-difference one (same seed, 4 samples)."""
    from hinfwalk.model.urdf import default_urdf_uncertainty

    robot, q0, _ = _robot("go2")
    an, _ = default_urdf_uncertainty(robot, q0, count=4, seed=3)
    with linearization("fd"):
        fd, _ = default_urdf_uncertainty(robot, q0, count=4, seed=3)
    for k in ("M1", "N1", "M2", "N2", "M3", "N3"):
        a, b = getattr(an, k), getattr(fd, k)
        assert a.shape == b.shape
        assert np.abs(a - b).max() <= 1e-5 * np.abs(b).max(), k


@needs_erd
def test_model_caches_keep_the_methods_apart():
    """A model built under ``linearization("fd")`` is not answered from the analytical
    model's cache entry (and the other way round)."""
    an = robots.builtin_model("solo12", samples=2, seed=5)
    with linearization("fd"):
        fd = robots.builtin_model("solo12", samples=2, seed=5)
    assert an.parameters["linearization"]["kind"] == "analytical"
    assert fd.parameters["linearization"]["kind"] == "fd"
    assert robots.builtin_model("solo12", samples=2, seed=5) is an
    np.testing.assert_allclose(an.A_r, fd.A_r, atol=10 * fd.parameters["linearization"][
        "error_estimate"])


def test_cli_linearization_flag(tmp_path, capsys):
    """``hinfwalk model --linearization fd|analytical``: the route is the one recorded in
    model.json, and the two models agree to the finite differences' error."""
    import json

    from hinfwalk.cli import main
    from hinfwalk.model.linear import load_model

    out = {}
    for method in ("analytical", "fd"):
        d = tmp_path / method
        argv = ["model", "flat-quadruped", "--height", "0.44", "--pitch", "-0.02",
                "--linearization", method, "--out", str(d)]
        assert main(argv) == 0
        raw = json.loads((d / "model.json").read_text())
        assert raw["parameters"]["linearization"]["kind"] == method
        out[method] = load_model(d / "model.json")
    an, fd = out["analytical"], out["fd"]
    err = fd.parameters["linearization"]["error_estimate"]
    assert 1e-10 < err < 1e-7  # a Richardson estimate: the flag reached the linearization
    assert an.parameters["linearization"]["error_estimate"] < 1e-10
    diff = np.abs(an.A_r - fd.A_r).max()
    assert 0 < diff <= 10 * err  # two routes (not one model twice), the same matrices
    # without the flag: the analytical default, as before
    assert main(["model", "flat-quadruped", "--height", "0.44", "--pitch", "-0.02",
                 "--out", str(tmp_path / "default")]) == 0
    default = load_model(tmp_path / "default" / "model.json")
    np.testing.assert_array_equal(default.A_r, an.A_r)
    capsys.readouterr()
    # the authors' printed matrices are not linearized here: the flag is refused
    assert main(["model", "flat-quadruped-paper", "--linearization", "fd",
                 "--out", str(tmp_path / "p")]) == 2
    assert "--linearization does not apply" in capsys.readouterr().err
