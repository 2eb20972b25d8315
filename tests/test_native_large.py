"""What the native solver does differently on large problems (``BATCHED_N`` coordinates
and more): centrality correctors and the BLAS threads around the factorization.

The large designs themselves (talos-full: N = 3044) take seconds, so the paths are
forced onto small random problems (``BATCHED_N = 0``), whose optimum is checked against
Clarabel in ``test_native.py``; here against the same solve without the correctors.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_native import _random_problem

from hinfwalk.design.backends import native

threadpoolctl = pytest.importorskip("threadpoolctl")


def _jordan(S: np.ndarray, Z: np.ndarray) -> np.ndarray:
    return (S @ Z + Z @ S) / 2


@pytest.mark.parametrize("seed", range(3))
def test_centrality_rhs_moves_the_trial_spectrum_into_the_band(seed):
    """The corrector's right-hand side commutes with the trial point's Jordan product
    ``v`` and moves each eigenvalue ``e`` of it to ``clip(e, lo, hi)`` (those above
    ``2 hi`` down by ``hi`` only): checked on the eigenvalues of ``v + C`` computed
    here from the trial point, not from the function's decomposition."""
    rng = np.random.default_rng(seed)
    d = 7
    lam = np.exp(rng.uniform(-4, 1, size=d))
    A = rng.normal(size=(d, d))
    B = rng.normal(size=(d, d))
    dst, dzt = (A + A.T) / 2, (B + B.T) / 2
    a, lo, hi = 0.4, 0.05, 0.2
    C = native._centrality_rhs(lam, dst.copy(), dzt.copy(), a, lo, hi)
    np.testing.assert_allclose(C, C.T, atol=1e-13)
    v = _jordan(np.diag(lam) + a * dst, np.diag(lam) + a * dzt)
    e = np.linalg.eigvalsh(v)
    want = np.where(e > 2 * hi, e - hi, np.clip(e, lo, hi))
    np.testing.assert_allclose(np.linalg.eigvalsh(v + C), np.sort(want), atol=1e-12)
    assert np.abs(v @ C - C @ v).max() <= 1e-12 * max(1.0, np.abs(v).max()) ** 2
    # the spectrum must have been outside the band somewhere for this to test anything
    assert np.abs(C).max() > 1e-3


def test_centrality_rhs_is_zero_on_a_centred_point():
    """Negative control: a trial point whose Jordan product is already within the band
    gets no correction."""
    lam = np.array([0.3, 0.5, 0.7])
    zero = np.zeros((3, 3))
    C = native._centrality_rhs(lam, zero.copy(), zero.copy(), 0.9, 0.05, 1.0)
    assert np.abs(C).max() == 0.0


def _solve_all(pbs, monkeypatch, correctors: int):
    monkeypatch.setattr(native, "BATCHED_N", 0)
    monkeypatch.setattr(native, "CORRECTORS", correctors)
    return [native.solve(pb, engine="python") for pb in pbs]


@pytest.mark.parametrize("family", ["hinf", "robust", "max_torque"])
def test_correctors_same_optimum_fewer_iterations(monkeypatch, family):
    """The large-problem iteration with and without its centrality correctors: the same
    statuses and optima (to the solver's 1e-7), and fewer iterations with them
    (measured over 25 random problems per family: 27-36 % fewer; talos-full 33 -> 22
    robust, 27 -> 19 hinf). A corrector pointing the wrong way is rejected by its step
    test, so the negative control of this test is the iteration count."""
    pbs = [_random_problem(family, seed) for seed in range(5)]
    n_corr = native.CORRECTORS
    assert n_corr > 0
    plain = _solve_all(pbs, monkeypatch, 0)
    corr = _solve_all(pbs, monkeypatch, n_corr)
    it0 = it1 = 0
    for r0, r1 in zip(plain, corr, strict=True):
        if (r0.status, r1.status) == ("optimal_inaccurate", "optimal"):
            continue  # (the correctors reach the tolerances where the plain path stalls)
        assert r1.status == r0.status, (r0.status, r1.status, r1.message)
        if r0.status == "optimal":
            assert abs(r1.objective - r0.objective) <= 1e-7 * max(1.0, abs(r0.objective))
            assert max(r1.residuals["primal"], r1.residuals["dual"]) <= native.ACCEPT_FEAS
            it0 += r0.iterations
            it1 += r1.iterations
    assert it0 > 0
    assert it1 <= 0.85 * it0, (it0, it1)


def _blas_threads() -> int:
    return max(lib["num_threads"] for lib in threadpoolctl.threadpool_info()
               if lib["user_api"] == "blas")


@pytest.mark.parametrize(("probe", "want"), [((1.0, 0.5), 2), ((1.0, 0.9), 1)])
def test_blas_threads_many_for_the_factorization_one_elsewhere(monkeypatch, probe, want):
    """With two BLAS threads configured, a large solve factors the Schur complement with
    two where the probe factorization says they pay (else one: the control) and does
    everything else with one, and leaves two configured after it, also when it ends in
    an exception."""
    monkeypatch.setattr(native, "_probe_factor_times", lambda blas: probe)
    pb = _random_problem("hinf", 0)
    cp_ = native.compile_problem(pb)
    seen: dict[str, set] = {"potrf": set(), "forward": set()}
    potrf, forward = native._potrf, cp_.forward

    def rec_potrf(*a, **k):
        seen["potrf"].add(_blas_threads())
        return potrf(*a, **k)

    def rec_forward(x, terms=None):
        seen["forward"].add(_blas_threads())
        return forward(x, terms)

    monkeypatch.setattr(native, "_potrf", rec_potrf)
    monkeypatch.setattr(cp_, "forward", rec_forward)
    monkeypatch.setattr(native, "BATCHED_N", 0)
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        if _blas_threads() < 2:
            pytest.skip("this BLAS does not take two threads")
        res = native.solve(cp_, engine="python")
        assert res.status == "optimal"
        assert seen["potrf"] == {want} and seen["forward"] == {1}, seen
        assert _blas_threads() == 2

        calls = []

        def boom(x, terms=None):
            calls.append(1)
            if len(calls) > 3:
                raise RuntimeError("stop")
            return forward(x, terms)

        monkeypatch.setattr(cp_, "forward", boom)
        with pytest.raises(RuntimeError):
            native.solve(cp_, engine="python")
        assert _blas_threads() == 2


def test_probe_times_both_thread_counts_and_leaves_one():
    """The probe itself: two positive timings, one thread set afterwards."""
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        if _blas_threads() < 2:
            pytest.skip("this BLAS does not take two threads")
        blas = native._BlasThreads()
        assert blas.big == 2 and blas.probe is not None
        assert all(t > 0 for t in blas.probe)
        assert blas.factor_threads in (1, 2)
        assert _blas_threads() == 1
        blas.restore()
        assert _blas_threads() == 2


def test_one_blas_thread_inside_restored_after():
    """The small problems' compiled solves run with one BLAS thread (``one_blas_thread``):
    one inside, the configured two after, also after an exception; and the compiled
    engine enters it (recorded by a stand-in)."""
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        if _blas_threads() < 2:
            pytest.skip("this BLAS does not take two threads")
        with native.one_blas_thread():
            assert _blas_threads() == 1
        assert _blas_threads() == 2
        with pytest.raises(RuntimeError), native.one_blas_thread():
            raise RuntimeError("stop")
        assert _blas_threads() == 2


_LATE_BLAS = """
import threadpoolctl
from hinfwalk.design.backends import native
from hinfwalk.design.backends.native import threads

def most():
    return max(lib["num_threads"] for lib in threadpoolctl.threadpool_info()
               if lib["user_api"] == "blas")

threads._blas_libs()  # the first solve's search, before the module below is imported
import slycot  # noqa: E402,F401 - brings an OpenBLAS of its own
with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
    before = most()
    with native.one_blas_thread():
        inside = most()
print(before, inside)
"""


def test_one_blas_thread_reaches_a_blas_loaded_after_the_first_solve():
    """A BLAS that an import loads after the first solve (slycot's OpenBLAS, imported by
    python-control's routines: ``hinfwalk analyze``) gets one thread inside
    ``one_blas_thread`` too (before, the list of libraries was found once, and a test that
    ran such a verb first saw two threads there); in a fresh process, so that the import
    comes after the first search."""
    import subprocess
    import sys

    pytest.importorskip("slycot")
    out = subprocess.run([sys.executable, "-c", _LATE_BLAS], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    before, inside = map(int, out.stdout.split())
    if before < 2:
        pytest.skip("this BLAS does not take two threads")
    assert inside == 1, (before, inside)


def test_compiled_engine_solves_with_one_blas_thread(monkeypatch):
    import contextlib

    from hinfwalk.design.backends import native_jit

    if not native_jit.AVAILABLE:
        pytest.skip("numba not installed")
    entered = []

    @contextlib.contextmanager
    def rec():
        entered.append(1)
        yield

    monkeypatch.setattr(native, "one_blas_thread", rec)
    res = native.solve(_random_problem("hinf", 0), engine="compiled")
    assert res.engine == "compiled" and res.status == "optimal"
    assert entered == [1]


# -- single-precision factorizations far from the optimum (MIXED_ABOVE) and the solves


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_chol_solve_matches_cho_solve(dtype):
    """The two-trsv solve against scipy's cho_solve (LAPACK potrs), one and two
    right-hand sides, on a factor in the solver's storage (Fortran order, lower)."""
    rng = np.random.default_rng(0)
    n = 60
    A = rng.normal(size=(n, n))
    M = A @ A.T + n * np.eye(n)
    L = np.asfortranarray(np.linalg.cholesky(M).astype(dtype))
    b = rng.normal(size=(n, 2))
    want = np.linalg.solve(M, b)
    rtol = 1e-12 if dtype == np.float64 else 1e-5
    for v, w in ((b[:, 0], want[:, 0]), (b, want)):
        got = native._chol_solve(L, v)
        assert got.shape == w.shape
        np.testing.assert_allclose(got, w, rtol=rtol, atol=rtol * np.abs(w).max())
    # negative control: the factor's transpose in the wrong place gives another answer
    wrong = native._TRSV[L.dtype](L, native._TRSV[L.dtype](L, b[:, 0], lower=1), lower=1)
    assert np.abs(wrong - want[:, 0]).max() > 1e-3 * np.abs(want[:, 0]).max()


def test_upper_residual_reads_the_upper_triangle_only():
    """``_upper_residual`` against the residual computed with the full matrix, on a
    C-ordered buffer whose lower triangle is garbage (as in the solver)."""
    rng = np.random.default_rng(1)
    n = 30
    A = rng.normal(size=(n, n))
    M = A + A.T
    buf = np.triu(M) + np.tril(rng.normal(size=(n, n)) * 1e3, -1)
    y = rng.normal(size=(n, 2))
    b = M @ y + 1e-3 * rng.normal(size=(n, 2))
    want = max(np.linalg.norm(M @ y[:, j] - b[:, j]) / np.linalg.norm(b[:, j])
               for j in range(2))
    assert native._upper_residual(buf, y, b) == pytest.approx(want, rel=1e-10)
    assert native._upper_residual(buf, y, M @ y) < 1e-13

    # the weighted residual is the equilibrated system's: (W M W) (y / w) - W b
    w = np.exp(rng.uniform(-3, 3, size=n))
    Ms = w[:, None] * M * w[None, :]
    want_w = max(np.linalg.norm(Ms @ (y[:, j] / w) - w * b[:, j]) / np.linalg.norm(w * b[:, j])
                 for j in range(2))
    assert native._upper_residual(buf, y, b, w) == pytest.approx(want_w, rel=1e-10)
    # negative control: the unweighted residual is another number here
    assert abs(want_w - want) > 1e-2 * want


def test_upper_to_single_equilibrates_the_upper_triangle():
    """``_upper_to_single`` writes ``diag(d) M diag(d)`` in float32 on the upper triangle
    (what ``spotrf`` reads of the C-ordered buffer), over several row blocks, reading
    only the upper triangle of ``M`` (NaN below it); the factor of its result solves the original
    system through the equilibration, as the solver uses it."""
    rng = np.random.default_rng(2)
    n = 45
    A = rng.normal(size=(n, n))
    d = np.exp(rng.uniform(-4, 4, size=n))
    M = (A @ A.T + n * np.eye(n)) / d[:, None] / d[None, :]  # badly scaled, SPD
    buf = np.triu(M) + np.tril(np.full((n, n), np.nan), -1)  # lower triangle unread
    dinv = 1.0 / np.sqrt(np.diag(M))
    out = np.zeros((n, n), dtype=np.float32)
    native._upper_to_single(buf, dinv, out, rows=8)
    want = dinv[:, None] * M * dinv[None, :]
    iu = np.triu_indices(n)
    np.testing.assert_allclose(out[iu], want[iu], rtol=1e-6)
    np.testing.assert_allclose(np.diag(out), 1.0, rtol=1e-6)
    L, info = native._spotrf(out.T, lower=1, overwrite_a=0, clean=0)
    assert info == 0
    b = rng.normal(size=n)
    y = native._chol_solve(np.asfortranarray(L), b / (1.0 / dinv)) / (1.0 / dinv)
    assert np.linalg.norm(M @ y - b) / np.linalg.norm(b) < 1e-4
    # negative control: the unscaled matrix in single precision is another matrix
    assert np.abs(np.triu(M.astype(np.float32)) - np.triu(out)).max() > 1.0


def test_min_eig_reads_the_lower_triangle():
    """``_min_eig`` (one eigenvalue by syevr) against the full ``eigvalsh``, on matrices
    whose strict upper triangle is garbage (``eigvalsh`` reads the lower one)."""
    rng = np.random.default_rng(4)
    for d in (1, 2, 7, 60):
        G = rng.normal(size=(d, d))
        X = np.tril(G) + np.tril(G, -1).T
        Y = X.copy()
        Y[np.triu_indices(d, 1)] = 50.0
        want = np.linalg.eigvalsh(X)[0]
        assert native._min_eig(Y) == pytest.approx(want, abs=1e-12 * (1 + abs(want)))
        if d > 1:  # negative control: the upper triangle would give another number
            assert abs(np.linalg.eigvalsh(Y, UPLO="U")[0] - want) > 1e-3


def _batched(pbs, monkeypatch, **consts):
    monkeypatch.setattr(native, "BATCHED_N", 0)
    for k, v in consts.items():
        monkeypatch.setattr(native, k, v)
    return [native.solve(pb, engine="python") for pb in pbs]


@pytest.mark.parametrize("family", ["hinf", "robust", "max_torque", "max_gain"])
def test_single_precision_iterations_same_answer(monkeypatch, family):
    """The large-problem iteration with its single-precision factorizations far from the
    optimum and without them (``MIXED_ABOVE = 0``): the same statuses (infeasible ones
    included) and optima to 1e-7; the single-precision path must have been taken."""
    pbs = [_random_problem(family, seed) for seed in range(5)]
    dbl = _batched(pbs, monkeypatch, MIXED_ABOVE=0.0)
    mix = _batched(pbs, monkeypatch, MIXED_ABOVE=1e-3)
    assert all(r.single_iterations == 0 for r in dbl)
    assert sum(r.single_iterations for r in mix) >= len(pbs)
    for r0, r1 in zip(dbl, mix, strict=True):
        assert r1.status == r0.status, (r0.status, r1.status, r1.message)
        if r0.status == "optimal":
            assert abs(r1.objective - r0.objective) <= 1e-7 * max(1.0, abs(r0.objective))
            assert max(r1.residuals["primal"], r1.residuals["dual"]) <= native.ACCEPT_FEAS


def test_wrong_single_factor_is_caught_and_refactored_in_double(monkeypatch):
    """Negative control of the residual check: a single-precision factor of the wrong
    matrix (1.5 M) fails the check on its first solve; the iteration is refactored in
    double and the answer is the double one. Without the check the corrupted
    directions would be used (``single_iterations > 0``)."""
    real = native._spotrf

    def corrupt(a, **kw):
        return real(1.5 * a, **kw)

    pbs = [_random_problem("robust", seed) for seed in range(3)]
    dbl = _batched(pbs, monkeypatch, MIXED_ABOVE=0.0)
    monkeypatch.setattr(native, "_spotrf", corrupt)
    bad = _batched(pbs, monkeypatch, MIXED_ABOVE=1e-3)
    for r0, r1 in zip(dbl, bad, strict=True):
        assert r1.single_iterations == 0
        assert r1.status == r0.status
        assert r1.iterations == r0.iterations
        if r0.status == "optimal":
            assert abs(r1.objective - r0.objective) <= 1e-9 * max(1.0, abs(r0.objective))


def test_short_single_precision_step_is_redone_in_double(monkeypatch):
    """With every single-precision step counted as short (``MIXED_MIN_STEP`` above 1),
    each such iteration is redone in double from the same point: no single-precision
    iteration remains, one extra iteration is spent, and the answer is the double one."""
    pbs = [_random_problem("hinf", seed) for seed in range(3)]
    dbl = _batched(pbs, monkeypatch, MIXED_ABOVE=0.0)
    redo = _batched(pbs, monkeypatch, MIXED_ABOVE=1e-3, MIXED_MIN_STEP=2.0)
    for r0, r1 in zip(dbl, redo, strict=True):
        assert r1.single_iterations == 0
        assert r1.status == r0.status
        assert r1.iterations == r0.iterations + 1
        if r0.status == "optimal":
            assert abs(r1.objective - r0.objective) <= 1e-9 * max(1.0, abs(r0.objective))


def test_large_problems_do_not_load_the_compiled_kernel():
    """``engine="auto"`` imports the compiled kernel (numba) only below ``BATCHED_N``:
    its own size rule must lie below that, or a problem it would take runs the numpy
    loop instead. Checked in a fresh interpreter on a problem forced over the limit."""
    import subprocess
    import sys

    from hinfwalk.design.backends import native_jit

    assert native_jit.AUTO_MAX_N < native.BATCHED_N
    code = (
        "import sys\n"
        "sys.path.insert(0, 'tests')\n"
        "from test_native import _random_problem\n"
        "from hinfwalk.design.backends import native\n"
        "native.BATCHED_N = {n}\n"
        "r = native.solve(_random_problem('hinf', 0))\n"
        "print(r.engine, 'numba' in sys.modules)\n"
    )
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1]
    out = {}
    for n in (0, 1000):
        res = subprocess.run([sys.executable, "-c", code.format(n=n)], cwd=root,
                             capture_output=True, text=True, timeout=300, check=True)
        out[n] = res.stdout.split()
    assert out[0] == ["python", "False"]
    # negative control: a small problem on "auto" does load it
    assert out[1000][1] == "True"


def test_schur_and_factor_times_are_parts_of_the_solve(monkeypatch):
    """The numpy loop reports the seconds it spent forming and factoring the Schur
    complement (large path forced, and the small path): positive, and together less
    than the whole solve; the compiled loop reports none."""
    pb = _random_problem("robust", 0)
    for batched in (0, 10**9):
        monkeypatch.setattr(native, "BATCHED_N", batched)
        r = native.solve(pb, engine="python")
        assert r.status == "optimal"
        assert r.schur_time_s > 0 and r.factor_time_s > 0
        assert r.schur_time_s + r.factor_time_s < r.solve_time_s
    rc = native.solve(pb, engine="compiled")
    assert rc.engine == "compiled" and rc.schur_time_s == rc.factor_time_s == 0.0


def test_single_precision_ends_where_the_dual_residual_stops_falling(monkeypatch):
    """Infeasible gain bounds: the iteration heads for a certificate, where the
    residuals normalized by tau stay large and single precision alone would stay on and
    stall ``||A^* z||``. The dual-residual test (MIXED_FALL) ends the single-precision
    phase: the certificate in at most two iterations more than in double precision.
    Negative control: without the test (MIXED_FALL = None) the same certificates take
    over ten iterations more (measured 37-44 against 19-26)."""
    pbs = [_random_problem("max_gain", seed) for seed in (13, 14, 24)]
    dbl = _batched(pbs, monkeypatch, MIXED_ABOVE=0.0)
    mix = _batched(pbs, monkeypatch, MIXED_ABOVE=1e-3)
    off = _batched(pbs, monkeypatch, MIXED_ABOVE=1e-3, MIXED_FALL=None)
    for r0, r1, r2 in zip(dbl, mix, off, strict=True):
        assert r0.status == r1.status == r2.status == "infeasible"
        assert 0 < r1.single_iterations < r1.iterations
        assert r1.iterations <= r0.iterations + 2
        assert r2.iterations >= r0.iterations + 10
