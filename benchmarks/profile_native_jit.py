"""Where the compiled iteration of the native solver spends its time: not a test.

Runs ``hinfwalk.design`` on a model through an instrumented copy of
:mod:`hinfwalk.design.backends.native.kernel` (clock reads at the section boundaries of
``_kernel``, through ``numba.objmode``; the copy is compiled in this process, uncached,
~40 s) and prints the kernel's CPU time (``time.process_time``) per iteration split by
section: residuals, NT scaling, scaled data, Schur complement, equilibration + Cholesky,
the setup of the second right-hand side, the right-hand sides, the Newton solves,
iterative refinement, the step lengths, the centrality correctors, the step's ``ds, dz``
and the back-off. The clock's own cost (measured) is subtracted.

    python benchmarks/profile_native_jit.py flat-quadruped:hinf [go2:robust ...] [--runs 5]
    python benchmarks/profile_native_jit.py flat-quadruped:robust:sampled:integral \\
        go2:robust:sampled

A section whose anchor line is no longer in the kernel is reported as missing (update
``SECTIONS`` with the kernel).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import pathlib
import re
import sys
import tempfile
import time
import warnings

import numpy as np

#: (start of the kernel's line that opens the section, name); in the kernel's order
SECTIONS = [
    ("        Ax = _forward(P, x)", "residuals"),
    ("        # -- NT scaling (native._nt)", "NT scaling"),
    ("        Pt = _scaled_data(P, rtib)", "scaled data"),
    ("        Ms = _schur(Pt, N", "Schur"),
    ("        dM = np.diag(Ms).copy()", "equil+chol"),
    ("        C0t = Pt[10]", "dx2 setup"),
    ("            rc = np.zeros(C0b.size)", "rhs"),
    ("            dx, dst, dzt, dtau, dkap = _solve_full(", "Newton solve"),
    ("            for _ in range(nref):", "refinement"),
    ("            al = 1.0 if phase == 0 else 1.0 / stepf", "step length"),
    ("        n_done = 0", "correctors"),
    ("        a = min(1.0, stepf * al)", "step (ds, dz)"),
    ("        s_new = s.copy()", "back-off"),
    ("    return (code, it, x, s, z", "end"),
]


def instrumented_source(src: str) -> tuple[str, list[str]]:
    """The module's source with the clock reads; returns it and the missing anchors."""
    src = src.replace("cache=True", "cache=False")
    src = src.replace('__all__ = [', f'PROF = []\nNAMES = {[n for _, n in SECTIONS]!r}\n'
                      '__all__ = [', 1)
    marker = "# " + "-" * 76 + " kernels"
    if marker not in src:
        raise SystemExit(f"no {marker!r} line in native/kernel.py: update this script")
    src = src.replace(marker, "@_njit\ndef _now():\n    with numba.objmode(t='float64'):\n"
                      "        t = time.process_time()\n    return t\n\n\n" + marker, 1)
    out, inkern, seen = [], False, set()
    for ln in src.split("\n"):
        if ln.startswith("def _kernel("):
            inkern = True
        if inkern:
            for i, (anchor, _) in enumerate(SECTIONS):
                if ln.startswith(anchor) and i not in seen:
                    seen.add(i)
                    ind = re.match(r"\s*", ln).group(0)
                    out.append(f"{ind}_t1 = _now(); _tacc[_sec] += _t1 - _t0; "
                               f"_tcnt[_sec] += 1; _sec = {i}; _t0 = _t1")
                    break
            if ln.startswith("    for it in range(max_iter + 1):"):
                out.append(f"    _tacc = np.zeros({len(SECTIONS)}); "
                           f"_tcnt = np.zeros({len(SECTIONS)}); _sec = {len(SECTIONS) - 1}; "
                           "_t0 = _now()")
        out.append(ln)
    src = "\n".join(out)
    ret = "    return (code, it, x, s, z, tau, kap, res, bscore, bx, bs, bz, bres, bit)"
    src = src.replace(ret, ret[:-1] + ", _tacc, _tcnt)")
    call = "    return _kernel(P, x, s, z, tau, kap, prm)"
    if call not in src:
        raise SystemExit(f"no {call.strip()!r} line in native/kernel.py: update this script")
    src = src.replace(call, "    out = _kernel(P, x, s, z, tau, kap, prm)\n"
                      "    PROF.append((int(out[1]), out[-2], out[-1]))\n    return out[:-2]")
    missing = [n for i, (_, n) in enumerate(SECTIONS) if i not in seen]
    return src, missing


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("rows", nargs="+",
                   help="model:method[:sampled[:integral]], e.g. go2:robust, "
                        "flat-quadruped:robust:sampled:integral (the sampled design at 1 kHz)")
    p.add_argument("--runs", type=int, default=5)
    a = p.parse_args()
    warnings.simplefilter("ignore")
    # the instrumented copy is not in numba's on-disk cache, which "auto" asks for
    os.environ["HINFWALK_NATIVE_ENGINE"] = "compiled"
    sys.path.insert(0, str(pathlib.Path(__file__).parent))
    import hinfwalk.design.backends as backends
    from hinfwalk.design import api
    from hinfwalk.design.backends import native_jit

    src, missing = instrumented_source(pathlib.Path(native_jit.__file__).read_text())
    if missing:
        print(f"anchors missing in the kernel (sections merged into the previous one): "
              f"{missing}")
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / "native_jit_profiled.py"
        path.write_text(src)
        spec = importlib.util.spec_from_file_location(native_jit.__name__, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[native_jit.__name__] = mod
        spec.loader.exec_module(mod)
        backends.native_jit = mod
        backends.native.kernel = mod  # the name the driver imports
        from bench_design import _model

        @mod._njit
        def _clock_cost(n):
            t0 = mod._now()
            s = 0.0
            for _ in range(n):
                s += mod._now()
            return (mod._now() - t0) / n

        _clock_cost(10)
        ov = _clock_cost(20000)
        for row in a.rows:
            name, meth, *how = row.split(":")
            m = _model(name)
            kw = (dict(discrete=True, rate=1000.0, integral="integral" in how)
                  if "sampled" in how else dict(rate=None))
            api.design(m, meth, **kw)  # compile / warm up
            mod.PROF.clear()
            walls = []
            for _ in range(a.runs):
                t = time.process_time()
                api.design(m, meth, **kw)
                walls.append(time.process_time() - t)
            its = sum(q[0] for q in mod.PROF)
            tot = sum(q[1] for q in mod.PROF) - sum(q[2] for q in mod.PROF) * ov
            print(f"{row}: {len(mod.PROF) // a.runs} solve(s), {its / a.runs:.0f} iterations "
                  f"per design; kernel {tot.sum() / a.runs * 1e3:.3f} ms per design, "
                  f"design (with the clocks) median CPU {np.median(walls) * 1e3:.2f} ms; "
                  f"clock {ov * 1e6:.2f} us per read, subtracted")
            for n, t in zip(mod.NAMES[:-1], tot[:-1], strict=True):
                print(f"    {n:14s} {t / its * 1e3:8.4f} ms/it  {100 * t / tot.sum():5.1f} %")
            print(f"    {'total':14s} {tot.sum() / its * 1e3:8.4f} ms/it")


if __name__ == "__main__":
    main()
