"""The large studies in independent tasks, serial or on Dask (:mod:`hinfwalk.distributed`).

* :func:`realization_study_chunked`: the realizations of
  :func:`~hinfwalk.analysis.realizations.realization_study` in chunks of
  ``chunk_size``; chunk ``c`` draws its realizations from the ``c``-th child of
  ``numpy.random.SeedSequence(seed)``, so the result depends on ``seed`` and
  ``chunk_size`` only, never on where or in which order the chunks ran: serial, two
  workers or a cluster give the same numbers (bit for bit with single-threaded BLAS).
  (The chunked draws are not the draws of one unchunked ``realization_study`` with the
  same seed: a different stream per chunk.)
* :func:`kappa_sweep_distributed`: one task per ``kappa`` of
  :func:`~hinfwalk.analysis.realizations.kappa_sweep` (the same seed at every
  ``kappa``, as there), merged into its result.
* :func:`alpha_sweep_distributed`: one task per ``alpha`` of
  :func:`~hinfwalk.analysis.sweeps.alpha_sweep`, merged into its result.

Each takes an open :class:`~hinfwalk.distributed.Executor` (``executor``) or
``workers`` / ``scheduler`` to open one.
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from hinfwalk.distributed import Executor, TaskResult, raise_first_failure
from hinfwalk.errors import InputError
from hinfwalk.model.linear import ConstrainedLinearModel

__all__ = ["DEFAULT_CHUNK", "chunk_seeds", "realization_study_chunked",
           "kappa_sweep_distributed", "alpha_sweep_distributed"]

#: Realizations per task of :func:`realization_study_chunked`.
DEFAULT_CHUNK = 1000


def chunk_seeds(seed: int | None, n_chunks: int) -> list[np.random.SeedSequence]:
    """The seed of every chunk: the children of ``SeedSequence(seed)``."""
    return np.random.SeedSequence(seed).spawn(int(n_chunks))


@contextlib.contextmanager
def _executor(executor: Executor | None, workers: int | None, scheduler: str | None):
    if executor is not None:
        yield executor
        return
    with Executor(workers, scheduler) as ex:
        yield ex


def _run(ex: Executor, fn, tasks, progress: str | None) -> list[TaskResult]:
    order = {k: i for i, (k, _) in enumerate(tasks)}
    res = sorted(ex.map(fn, tasks, progress=progress), key=lambda r: order[r.key])
    raise_first_failure(res, progress or "tasks")
    return res


# ---------------------------------------------------------------------- realizations
def _study_chunk(model, K, kappa, count, seed_seq, solver, kw) -> dict[str, Any]:
    from hinfwalk.analysis.realizations import realization_study

    return realization_study(model, K, kappa, count, seed_seq, solver, **kw)


def realization_study_chunked(
    model: ConstrainedLinearModel,
    K,
    kappa: float = 1.0,
    count: int = 100,
    seed: int | None = 0,
    solver: str | Sequence[str] = ("CLARABEL", "CVXOPT"),
    *,
    chunk_size: int = DEFAULT_CHUNK,
    with_brl: bool = False,
    on_boundary: bool = False,
    radial: str = "uniform",
    brl_options: dict | None = None,
    executor: Executor | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: str | None = "realization chunks",
) -> dict[str, Any]:
    """:func:`~hinfwalk.analysis.realizations.realization_study` in chunks, anywhere.

    Parameters
    ----------
    model, K, kappa, count, solver, with_brl, on_boundary, radial, brl_options
        As in :func:`~hinfwalk.analysis.realizations.realization_study` (``with_brl``
        defaults to False here: 10^5 exact norms are the study this is for).
    seed : int or None
        Root of the chunks' seeds (:func:`chunk_seeds`).
    chunk_size : int
        Realizations per task (the last chunk may be smaller).
    executor, workers, scheduler
        Where the chunks run (see the module docstring).

    Returns
    -------
    dict
        The keys of ``realization_study`` over all ``count`` realizations in chunk
        order (``brl_failures`` renumbered), plus ``chunk_size``, ``chunks`` and
        ``workers`` (the worker of each chunk).
    """
    from hinfwalk.analysis.realizations import _stats

    if int(count) != count or count < 0:
        raise InputError(f"argument 'count' must be a non-negative integer; got {count}")
    if int(chunk_size) != chunk_size or chunk_size < 1:
        raise InputError(f"argument 'chunk_size' must be a positive integer; got {chunk_size}")
    count, chunk_size = int(count), int(chunk_size)
    n_chunks = max(1, math.ceil(count / chunk_size))
    sizes = [min(chunk_size, count - c * chunk_size) for c in range(n_chunks)]
    seeds = chunk_seeds(seed, n_chunks)
    K = np.asarray(K, dtype=float)
    kw = {"with_brl": with_brl, "on_boundary": on_boundary, "radial": radial,
          "brl_options": brl_options}
    tasks = [(c, (model, K, kappa, sizes[c], seeds[c], solver, kw)) for c in range(n_chunks)]
    with _executor(executor, workers, scheduler) as ex:
        res = _run(ex, _study_chunk, tasks, progress)
    parts = [r.value for r in res]
    out: dict[str, Any] = {k: parts[0][k] for k in ("kappa", "on_boundary", "radial",
                                                   "nominal_hinf_norm")}
    out.update(count=count, seed=seed, chunk_size=chunk_size, chunks=n_chunks)
    for key in ("hinf_norm", "gamma_brl", "max_real_eig", "F_norms"):
        out[key] = [v for p in parts for v in p[key]]
    failures, offset = [], 0
    for p, n in zip(parts, sizes, strict=True):
        for msg in p["brl_failures"]:
            failures.append(re.sub(r"^realization (\d+)",
                                   lambda m, o=offset: f"realization {int(m.group(1)) + o}", msg))
        offset += n
    out["hinf_norm_stats"] = _stats(out["hinf_norm"])
    out["gamma_brl_stats"] = _stats([g for g in out["gamma_brl"] if g is not None])
    out["n_unstable"] = int(sum(p["n_unstable"] for p in parts))
    out["brl_failures"] = failures
    out["brl_solvers"] = list(dict.fromkeys(n for p in parts for n in p.get("brl_solvers", [])))
    out["workers"] = [r.worker for r in res]
    return out


# ---------------------------------------------------------------------- sweeps
def _kappa_point(model, K, kappa, count, seed, kw) -> dict[str, Any]:
    from hinfwalk.analysis.realizations import kappa_sweep

    return kappa_sweep(model, K, [kappa], count, seed, **kw)


def _merge(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """Concatenate the per-point lists of one-point sweeps; scalars from the first."""
    out = dict(parts[0])
    for key, val in parts[0].items():
        if isinstance(val, list):
            out[key] = [v for p in parts for v in p[key]]
    return out


def kappa_sweep_distributed(
    model: ConstrainedLinearModel, K, kappas: Sequence[float], count_per_kappa: int = 50,
    seed: int | None = 0, *, with_brl: bool = False,
    solver: str | Sequence[str] = ("CLARABEL", "CVXOPT"), on_boundary: bool = False,
    executor: Executor | None = None, workers: int | None = None,
    scheduler: str | None = None, progress: str | None = "kappa sweep",
) -> dict[str, Any]:
    """:func:`~hinfwalk.analysis.realizations.kappa_sweep`, one task per ``kappa``.

    Equal to the serial ``kappa_sweep`` with the same arguments (each ``kappa`` is an
    independent study with the same ``seed`` there too).
    """
    kw = {"with_brl": with_brl, "solver": solver, "on_boundary": on_boundary}
    K = np.asarray(K, dtype=float)
    tasks = [(i, (model, K, float(k), count_per_kappa, seed, kw)) for i, k in enumerate(kappas)]
    if not tasks:
        raise InputError("kappas is empty")
    with _executor(executor, workers, scheduler) as ex:
        res = _run(ex, _kappa_point, tasks, progress)
    return _merge([r.value for r in res])


def _alpha_point(model, alpha, beta, kw) -> dict[str, Any]:
    from hinfwalk.analysis.sweeps import alpha_sweep

    return alpha_sweep(model, [alpha], beta, **kw)


def alpha_sweep_distributed(
    model: ConstrainedLinearModel, alphas: Sequence[float], beta: float, *,
    executor: Executor | None = None, workers: int | None = None,
    scheduler: str | None = None, progress: str | None = "alpha sweep", **kw: Any,
) -> dict[str, Any]:
    """:func:`~hinfwalk.analysis.sweeps.alpha_sweep`, one design per task.

    ``kw`` are the keyword arguments of ``alpha_sweep`` (``method``, ``rho``,
    design options; no ``designer`` or ``progress`` callables: they would have to
    travel to the workers).
    """
    if "designer" in kw:
        raise InputError("alpha_sweep_distributed: a custom designer cannot be sent to workers")
    kw.pop("progress", None)
    tasks = [(i, (model, float(a), float(beta), kw)) for i, a in enumerate(alphas)]
    if not tasks:
        raise InputError("alphas is empty")
    with _executor(executor, workers, scheduler) as ex:
        res = _run(ex, _alpha_point, tasks, progress)
    return _merge([r.value for r in res])
