"""The compiled (numba) iteration of the native solver against its Python iteration.

Independent route: ``native.solve(engine="python")``, the numpy loop (itself tested
against Clarabel, the assembled Schur complement and the KKT conditions in
tests/test_native.py), on the same compiled problem. Both run the same algorithm; the
compiled one forms the Newton systems in the scaled space directly (the same systems,
other rounding), so they agree to rounding where the iteration converges normally. On
ill-conditioned runs that end without a verdict in the Python path (iteration limit,
stall) rounding decides the trajectory and the two may end differently: those are not
compared here (measured on 80 random problems: 5 such, every decisive one agrees).
"""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from test_native import CASES, FAMILIES, _check_certificate, _fq_problem, _kkt, _random_problem

from hinfwalk.design.backends import native, native_jit

pytestmark = pytest.mark.skipif(not native_jit.AVAILABLE, reason="numba not installed")

#: Objective agreement: each path stops at a relative gap of 1e-8 (DEFAULT_TOL), so two
#: stopping points may differ by up to about twice that (measured: <= 1.6e-8 where the
#: iteration counts differ by one, ~1e-12 where they are equal).
OBJ_RTOL = 3e-8


def _agree(pb, warm_py=None, warm_c=None):
    cp_ = native.compile_problem(pb)
    rp = native.solve(cp_, engine="python", warm=warm_py)
    rc = native.solve(cp_, engine="compiled", warm=warm_c)
    # the compiled kernel answered (not its fallback to the Python loop)
    assert rc.engine == "compiled" and rp.engine == "python", rc.message
    assert rc.status == rp.status, (rp.status, rc.status, rp.message, rc.message)
    # rounding decides a few iterations where the iteration nears REFINE_BELOW or a
    # stall (measured: equal on the flat quadruped, <= 1 on 47 of 48 random problems,
    # 3 on one max_pole instance). Where both ended on a stall and returned their best
    # iterate, rounding also picks which stall rule ends them, and when: max_gain seed 3
    # stopped at 26 ("no progress in 4 iterations") and 22 ("step too short"), the same
    # objective to 1e-10; there the points are compared, not the iteration counts
    stalled = all("best iterate within the acceptance" in r.message for r in (rp, rc))
    if not stalled:
        assert abs(rc.iterations - rp.iterations) <= 3, (rp.iterations, rc.iterations)
    if rp.status == "optimal":
        assert abs(rc.objective - rp.objective) <= OBJ_RTOL * max(1.0, abs(rp.objective))
        # the compiled point is an optimum by its own KKT conditions, recomputed from
        # Lmi.slack (bounds of test_native.test_kkt_residuals_and_gap). The variables
        # themselves are not compared here: where the optimum is flat in some direction
        # two stopping points within the gap tolerance lie up to ~sqrt(1e-8) apart along
        # it (P moved 1.3e-4 relative on a random max_torque problem; ~1e-10 on the
        # flat quadruped, compared there)
        k = _kkt(pb, rc)
        assert k["pmin"] >= -1e-8 and k["dmin"] >= -1e-9, k
        assert k["gap"] <= 1e-6 * max(1.0, k["obj"]) and k["stat"] <= 1e-6, k
        assert min(rc.residuals["gap_rel"], rc.residuals["gap"]) <= native.ACCEPT_GAP
    for a, b in zip(rc.s + rc.z, rp.s + rp.z, strict=True):
        assert a.shape == b.shape
    assert sorted(rc.values) == sorted(rp.values)
    return rp, rc


@pytest.mark.parametrize(("robust", "kw"), [(False, {}), (True, {}),
                                            (True, {"max_gain": 500.0})])
def test_flat_quadruped_compiled_equals_python(robust, kw):
    rp, rc = _agree(_fq_problem(robust, **kw))
    assert rc.status == "optimal"
    # same optimum to rounding where the iterations agree (measured ~1e-12 relative)
    if rc.iterations == rp.iterations:
        assert abs(rc.objective - rp.objective) <= 1e-9 * max(1.0, abs(rp.objective))
        # every coordinate: measured <= 6e-10 of max |x|
        np.testing.assert_allclose(rc.x, rp.x, rtol=0, atol=1e-7 * np.abs(rp.x).max())


def test_flat_quadruped_infeasible_bound_certificate():
    pb = _fq_problem(False, max_gain=1e-4)
    rp, rc = _agree(pb)
    assert rc.status == "infeasible" and "max_gain" in rc.infeasible_groups
    assert rc.infeasible_groups == rp.infeasible_groups
    _check_certificate(pb, rc)


@pytest.mark.parametrize("family", FAMILIES)
def test_random_families_compiled_equals_python(family):
    decisive = 0
    for seed in range(CASES):
        pb = _random_problem(family, seed)
        cp_ = native.compile_problem(pb)
        rp = native.solve(cp_, engine="python")
        if rp.status not in ("optimal", "infeasible"):
            continue  # see the module docstring
        decisive += 1
        rp, rc = _agree(pb)
        if rc.status == "infeasible":
            _check_certificate(pb, rc)
    assert decisive >= CASES // 2


def test_warm_start_compiled():
    pb = _random_problem("robust", 1)
    cold = native.solve(pb, engine="compiled")
    assert cold.status == "optimal"
    rp, rc = _agree(pb, warm_py=cold, warm_c=cold)
    assert rc.iterations < cold.iterations
    assert abs(rc.objective - cold.objective) <= 1e-7 * max(1.0, abs(cold.objective))


def test_engine_selection(monkeypatch):
    pb = _random_problem("hinf", 0)
    cp_ = native.compile_problem(pb)
    called = []
    real = native._solve_compiled

    def spy(*a, **k):
        called.append(1)
        return real(*a, **k)

    monkeypatch.setattr(native, "_solve_compiled", spy)
    monkeypatch.setattr(native_jit, "ready", lambda **k: True)  # loaded or cached on disk
    assert native_jit.prefer(cp_)
    native.solve(cp_)
    assert called == [1]  # auto: compiled on a small problem
    native.solve(cp_, engine="python")
    native.solve(cp_, verbose=True)  # auto: the numpy loop prints its iterations
    assert called == [1]
    monkeypatch.setenv("HINFWALK_NATIVE_ENGINE", "python")
    native.solve(cp_)
    assert called == [1]  # the environment switch forces the Python loop
    monkeypatch.delenv("HINFWALK_NATIVE_ENGINE")
    monkeypatch.setattr(native_jit, "AVAILABLE", False)
    r = native.solve(cp_)  # no numba: the Python loop, silently
    assert called == [1] and r.status == "optimal"
    with pytest.raises(ValueError, match="engine"):
        native.solve(cp_, engine="fast")


def test_first_compile_announced_once_and_only_without_cache(tmp_path, capsys):
    """A process with no usable on-disk cache says on stderr that it compiles (the
    first design after an install takes ~30 s); one whose kernel is loaded says nothing.
    Negative control: the same call with the kernel compiled in this process is silent."""
    import os
    import subprocess
    import sys

    code = ("from hinfwalk.design.backends import native_jit as j\n"
            "j._announce_compile(); j._announce_compile()\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                       text=True, timeout=120, check=True)
    assert r.stderr.count("compiling the native solver") == 1, r.stderr
    # this process: the kernel has run (loaded or compiled), so no announcement
    native.solve(native.compile_problem(_fq_problem(False)), engine="compiled")
    capsys.readouterr()
    native_jit._ANNOUNCED = False
    native_jit._announce_compile()
    assert "compiling" not in capsys.readouterr().err


def test_warm_up_loads_the_kernel_every_solve_runs():
    """After ``warm_up`` the flat quadruped's solve runs the kernel already loaded: no
    new specialization (a second signature would mean a second compile or load inside a
    timed solve, e.g. if the warm-up problem were packed with other array types); a
    second ``warm_up`` has nothing to do. Run alone (``-k warm_up``), a no-op
    ``warm_up`` fails the first assertion (checked once by hand)."""
    native.warm_up()
    sigs = len(native_jit._kernel.signatures)
    assert sigs >= 1
    r = native.solve(native.compile_problem(_fq_problem(True)), engine="compiled")
    assert r.engine == "compiled" and r.status == "optimal"
    assert len(native_jit._kernel.signatures) == sigs
    assert native.warm_up() == 0.0  # already loaded: nothing to do


# --------------------------------------------------------------- the kernel's pieces
# Each against an independent route: numpy / scipy factorizations and the numpy loop's
# Schur complement (tests/test_native.py compares that one with the assembled matrix).


def test_lapack_pieces_against_numpy():
    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 47, 230):
        X = rng.standard_normal((n, n))
        A = X @ X.T + n * np.eye(n)
        b = rng.standard_normal(n)
        L = A.copy()
        assert native_jit._potrf_lower(L) == 0
        # only the lower triangle is the factor; the strict upper one is A's, untouched
        np.testing.assert_allclose(np.tril(L), np.linalg.cholesky(A), rtol=0,
                                   atol=1e-13 * np.sqrt(n))
        np.testing.assert_array_equal(np.triu(L, 1), np.triu(A, 1))
        # backward stable solves: residual at rounding of ||A|| ||x||
        x = native_jit._chol_solve(L, b)
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12, atol=1e-14)
        S = (X + X.T) / 2  # indefinite
        e = np.linalg.eigvalsh(S)
        assert abs(native_jit._min_eig(S.copy()) - e[0]) <= 1e-13 * max(1.0, abs(e).max())
        if n > 1:
            B = A.copy()
            B[n // 2, n // 2] = -1.0  # not positive definite: LAPACK's info, no factor
            assert native_jit._is_pd(A) and not native_jit._is_pd(B)
            assert native_jit._potrf_lower(B) > 0
            # diag(lam) + a S >= 0 exactly up to the step -1 / lambda_min(S~) (S~ =
            # diag(lam)^-1/2 S diag(lam)^-1/2), tested on either side of it
            lam = rng.uniform(0.5, 2.0, n)
            amax = native_jit._max_step(lam, S)
            e = np.linalg.eigvalsh(S / np.sqrt(lam)[:, None] / np.sqrt(lam)[None, :])[0]
            assert amax == pytest.approx(-1.0 / e, rel=1e-12)
            assert native_jit._pd_at(lam, S, 0.99 * amax)
            assert not native_jit._pd_at(lam, S, 1.01 * amax)


def _scalings(cp_, rng):
    """The NT scaling of random positive definite (s, z) per cone, flat as the kernel
    keeps it: r, rti (r^T rti = I) and lambda."""
    nts = []
    for cn in cp_.cones:
        X, Y = rng.standard_normal((2, cn.d, cn.d))
        nts.append(native._nt(X @ X.T + 0.1 * np.eye(cn.d), Y @ Y.T + 0.1 * np.eye(cn.d)))
    return nts, np.concatenate([r.ravel() for r, _, _ in nts]), np.concatenate(
        [rti.ravel() for _, rti, _ in nts])


@pytest.mark.parametrize("family", FAMILIES)
def test_schur_from_scaled_factors_equals_numpy_loop(family):
    rng = np.random.default_rng(4)
    for seed in range(2):
        cp_ = native.compile_problem(_random_problem(family, seed))
        nts, _, rtib = _scalings(cp_, rng)
        Pt = native_jit._scaled_data(native_jit.pack(cp_), rtib)
        M = native_jit._schur(Pt, cp_.N, *native_jit._schur_buffers(Pt, cp_.N))
        Mr = cp_.schur([rti @ rti.T for _, rti, _ in nts])
        # lower triangle and diagonal only (what the factorization reads); measured
        # <= 5e-16 of max |M| (the same sums in another order)
        assert np.all(np.triu(M, 1) == 0)
        np.testing.assert_allclose(np.tril(M), np.tril(Mr), rtol=0,
                                   atol=1e-13 * np.abs(Mr).max())



_FRESH = """
import json, os, time
from hinfwalk.design.backends import native, native_jit as j

def refuse(*args, **kwargs):
    raise RuntimeError("foreground compile")

j._kernel.compile = refuse  # any compile (or cache load) of the kernel in this process
from hinfwalk.design.api import design
from hinfwalk.model.flat_quadruped import flat_quadruped_model

model = flat_quadruped_model()
t0 = time.perf_counter()
ctrl = design(model, "robust", rate=None)
seconds = time.perf_counter() - t0
out = {"seconds": seconds, "engine": ctrl.native_solution.engine, "solver": ctrl.solver.name,
       "valid": bool(ctrl.certificate.valid), "signatures": len(j._kernel.signatures),
       "cached": j.cached_on_disk(), "pid": j._BACKGROUND,
       "lock": os.path.exists(str(j._lock_path()))}
print("-- designed --", file=__import__("sys").stderr, flush=True)
try:  # negative control: the compiled engine asked for reaches the compile
    native.warm_up()
    out["forced"] = "no compile"
except RuntimeError as exc:
    out["forced"] = str(exc)
print(json.dumps(out))
"""


def test_a_fresh_install_designs_without_compiling_in_the_foreground(tmp_path):
    """A fresh interpreter with an empty numba cache (``NUMBA_CACHE_DIR`` an empty folder)
    designs the flat quadruped's robust gain through the numpy loop, with numba's compile
    of the kernel refused in that process, and leaves the compile to the background
    process it started (its lock in the cache folder; ended here, by its pid).
    Negative control: in the same process the compiled engine asked for explicitly
    (``warm_up``) reaches the refused compile."""
    import json
    import os
    import signal
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    env.pop("HINFWALK_NATIVE_ENGINE", None)
    env.pop(native_jit.BACKGROUND_ENV, None)
    r = subprocess.run([sys.executable, "-c", _FRESH], env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    pid = out["pid"]
    if pid:  # the background compile: started, then ended by the test (tens of seconds)
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGTERM)
    assert out["engine"] == "python" and out["solver"] == "NATIVE" and out["valid"]
    assert out["signatures"] == 0 and not out["cached"]
    assert pid and out["lock"]
    assert out["forced"] == "foreground compile"
    before, after = r.stderr.split("-- designed --")
    assert "compiling" not in before  # the design announced no compile ...
    assert "compiling" in after  # ... which the forced compile does


@pytest.mark.parametrize("robust", [False, True])
def test_centrality_correctors_compiled_equals_python(robust):
    """With centrality correctors asked for on a small problem (``Problem.correctors``,
    docs/solver.md "Centrality correctors on small problems") the compiled kernel runs
    the numpy loop's iteration: same status, iterations within the rounding rule of
    :func:`_agree`, same optimum. Negative control: without them the iteration counts
    differ (the option reaches both engines) and the optimum is the same."""
    pb = _fq_problem(robust)
    pb.correctors = 2
    rp, rc = _agree(pb)
    assert rc.status == "optimal"
    # the same iterates to rounding (measured: equal counts, x within 4e-7 of max |x|)
    assert rc.iterations == rp.iterations
    np.testing.assert_allclose(rc.x, rp.x, rtol=0, atol=1e-5 * np.abs(rp.x).max())
    pb0 = _fq_problem(robust)
    assert pb0.correctors is None
    r0p = native.solve(pb0, engine="python")
    r0c = native.solve(pb0, engine="compiled")
    assert r0p.iterations != rp.iterations and r0c.iterations != rc.iterations
    assert abs(r0c.objective - rc.objective) <= OBJ_RTOL * max(1.0, abs(rc.objective))
    # the Settings option overrides the problem's hint, in both engines
    st = native.Settings(engine="compiled", correctors=0)
    assert native.solve(pb, settings=st).iterations == r0c.iterations
    st = native.Settings(engine="python", correctors=0)
    assert native.solve(pb, settings=st).iterations == r0p.iterations


def _sampled_flat_hinf_problem(monkeypatch):
    """The problem the flat quadruped's sampled hinf design (1 kHz) solves."""
    from hinfwalk.design.api import design
    from hinfwalk.design.sampled import solve as sampled_solve
    from hinfwalk.model.flat_quadruped import flat_quadruped_model

    caught = []
    orig = sampled_solve.sampled_problem

    def keep(*a, **k):
        pb, bounds = orig(*a, **k)
        caught.append(pb)
        return pb, bounds

    monkeypatch.setattr(sampled_solve, "sampled_problem", keep)
    design(flat_quadruped_model(), "hinf", discrete=True, rate=1000.0)
    return caught[0]


def test_centering_hint_compiled_equals_python(monkeypatch):
    """The sampled-loop problems' factor on Mehrotra's centering parameter
    (``Problem.centering``, docs/solver.md "Why the sampled-loop problems take 17–28
    iterations") reaches both engines: with it the compiled kernel and the numpy loop
    take the same iterations to the same optimum, fewer than without it. Negative
    control: without the hint (factor 1) both take more iterations, to the same optimum."""
    from hinfwalk.design.sampled.problem import SAMPLED_CENTERING

    pb = _sampled_flat_hinf_problem(monkeypatch)
    assert pb.centering == SAMPLED_CENTERING < 1.0
    rp, rc = _agree(pb)
    assert rc.status == "optimal"
    assert rc.iterations == rp.iterations  # measured: 14 and 14
    pb.centering = None
    r0p = native.solve(pb, engine="python")
    r0c = native.solve(pb, engine="compiled")
    # measured: 20 (python) and 17 (compiled) iterations without the hint
    assert r0p.iterations > rp.iterations and r0c.iterations > rc.iterations
    assert r0c.status == "optimal"
    # the same optimum (the gap tolerance 1e-8 relative, both stopping points)
    assert abs(r0c.objective - rc.objective) <= 1e-7 * abs(rc.objective)
