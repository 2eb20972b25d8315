"""Exchange with python-control: models and closed loops in and out.

hinfwalk keeps its own small state-space types (``StateSpace`` in
:mod:`hinfwalk.design.types`, :class:`~hinfwalk.model.linear.ConstrainedLinearModel`);
python-control's :class:`control.StateSpace` is what the rest of the field uses for
``norm``, ``bode``, ``step_response``, ``lqr``. This module converts both ways:

* :func:`model_to_control`: the open loop of model (9), ``r' = A_r r + B u + A_rho rho``,
  ``z = C r``, as a continuous system with inputs ``[u; rho]`` (named ``u[i]``,
  ``rho[j]``), output ``z`` (``z[k]``) and states ``r[i]``;
* :func:`from_control`: the reverse, a minimal model (``A_r``, ``B``, ``A_rho``, ``C``)
  from a continuous ``StateSpace`` whose first ``n_input`` inputs are ``u``;
* :func:`controller_to_control`: the closed loop ``rho -> z`` of a controller. A
  continuous design gives its ``closed_loop`` as it is; a sampled-data controller (a
  ``sampling`` entry with ``rate_hz``, ``delay_samples``, ``K_u``, ``integral``) gives
  the discrete loop with ``dt = 1 / rate_hz`` (see :func:`sampled_loop`).

``Controller.to_control()`` and ``ConstrainedLinearModel.to_control()`` are thin
methods over these functions. python-control is imported only when a function runs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.model.linear import ConstrainedLinearModel, Uncertainty

__all__ = [
    "controller_to_control",
    "from_control",
    "model_to_control",
    "sampled_loop",
    "sampling_of",
]


def _labels(prefix: str, n: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(n)]


def _control():
    try:
        import control
    except ImportError:  # pragma: no cover - control is a dependency
        raise InputError(
            "python-control is not installed: pip install control (it is a dependency of "
            "hinfwalk; the installation looks incomplete)"
        ) from None
    return control


def model_to_control(model: ConstrainedLinearModel):
    """The open loop of model (9) as a python-control ``StateSpace``.

    Parameters
    ----------
    model : ConstrainedLinearModel
        ``r' = A_r r + B u + A_rho rho``, ``z = C r``.

    Returns
    -------
    control.StateSpace
        Continuous (``dt = 0``); ``A = A_r``, ``B = [B, A_rho]``, ``C = C``, ``D = 0``;
        inputs ``u[0..m-1]`` then ``rho[0..s-1]``, outputs ``z[0..p-1]``, states
        ``r[0..n-1]``; named after the model.

    Examples
    --------
    >>> from hinfwalk.model.flat_quadruped import flat_quadruped_model
    >>> sys = flat_quadruped_model().to_control()
    >>> sys.ninputs, sys.noutputs, sys.nstates
    (12, 6, 6)
    """
    control = _control()
    if not isinstance(model, ConstrainedLinearModel):
        raise InputError(
            f"model_to_control needs a ConstrainedLinearModel; got {type(model).__name__}"
        )
    m, s, p, n = model.n_input, model.n_static, model.n_output, model.n_active
    return control.ss(
        np.array(model.A_r),
        np.hstack([model.B, model.A_rho]),
        np.array(model.C),
        np.zeros((p, m + s)),
        inputs=_labels("u", m) + _labels("rho", s),
        outputs=_labels("z", p),
        states=_labels("r", n),
        name=model.name or "model",
    )


def _infer_n_input(labels: list[str]) -> int | None:
    """``m`` if the labels are ``u[..]`` then ``rho[..]`` (as :func:`model_to_control` writes)."""
    m = 0
    while m < len(labels) and labels[m].startswith("u["):
        m += 1
    if 0 < m < len(labels) and all(lab.startswith("rho[") for lab in labels[m:]):
        return m
    return None


def from_control(
    sys: Any,
    n_input: int | None = None,
    *,
    name: str | None = None,
    uncertainty: Uncertainty | None = None,
) -> ConstrainedLinearModel:
    """A minimal model (9) from a continuous python-control ``StateSpace``.

    The system's inputs are ``[u; rho]``: the first ``n_input`` columns of its ``B`` are
    the model's ``B``, the others its ``A_rho``; its ``A`` is ``A_r`` and its ``C`` is ``C``.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous-time (``dt = 0`` or unspecified) with ``D = 0`` (the model's output
        ``z = C r`` has no feed-through).
    n_input : int, optional
        Number of actuated inputs ``m`` (``1 <= m < sys.ninputs``). May be left out when
        the input names are ``u[..]`` followed by ``rho[..]``, as
        :func:`model_to_control` writes them.
    name : str, optional
        Model name (default: the system's name).
    uncertainty : Uncertainty, optional
        Blocks ``M_i, N_i`` of (10) to attach.

    Returns
    -------
    ConstrainedLinearModel
        With only ``A_r``, ``B``, ``A_rho``, ``C`` (and ``uncertainty``): the minimal
        ``model.json``. ``N``, ``N_perp``, ``x0``, ``u0`` are unknown to python-control.

    Raises
    ------
    InputError
        If ``sys`` is not a state-space system, is discrete-time, has ``D != 0``, or
        ``n_input`` is missing or out of range.

    Examples
    --------
    >>> import control
    >>> from hinfwalk.model import from_control
    >>> sys = control.ss([[0.0, 1.0], [-2.0, -0.1]], [[0.0, 0.0], [1.0, 0.5]],
    ...                  [[1.0, 0.0], [0.0, 1.0]], 0)
    >>> model = from_control(sys, n_input=1)
    >>> model.dims
    {'n_active': 2, 'n_input': 1, 'n_static': 1, 'n_output': 2}
    """
    control = _control()
    if not isinstance(sys, control.StateSpace):
        raise InputError(
            f"from_control needs a control.StateSpace; got {type(sys).__name__} (convert a "
            "transfer function with control.ss(sys) first, knowing that its states are then "
            "a realization of python-control's choosing)"
        )
    if sys.dt not in (0, None):
        raise InputError(
            f"from_control needs a continuous-time system (dt = 0); this one has dt = {sys.dt}. "
            "Model (9) is continuous: convert it with control.d2c or build it in continuous time"
        )
    A, B, C, D = (np.array(getattr(sys, k), dtype=float) for k in ("A", "B", "C", "D"))
    if A.shape[0] == 0:
        raise InputError("from_control: the system has no states; model (9) needs A_r (n x n)")
    total = B.shape[1]
    if n_input is None:
        n_input = _infer_n_input(list(sys.input_labels))
        if n_input is None:
            raise InputError(
                f"from_control: give n_input, the number of actuated inputs u among the "
                f"system's {total} inputs [u; rho] (its input names are not u[..] then rho[..])"
            )
    if isinstance(n_input, bool) or int(n_input) != n_input or not 1 <= n_input < total:
        raise InputError(
            f"from_control: n_input must be an integer with 1 <= n_input < {total} (the inputs "
            f"are [u; rho] and both parts are needed); got {n_input!r}"
        )
    n_input = int(n_input)
    if np.any(D != 0):
        raise InputError(
            f"from_control: the system has a feed-through D (max |D| = {np.max(np.abs(D)):.3g}); "
            "model (9) has z = C r with D = 0"
        )
    return ConstrainedLinearModel(
        name=name if name is not None else (sys.name or "from-control"),
        A_r=A,
        B=B[:, :n_input],
        A_rho=B[:, n_input:],
        C=C,
        uncertainty=uncertainty,
        parameters={"source": "python-control"},
    )


def sampling_of(controller: Any) -> dict | None:
    """The ``sampling`` entry of a controller (``controller.json``), or ``None``.

    Looked up as an attribute ``sampling`` first, then as ``extra["sampling"]``; a
    continuous design has none.
    """
    samp = getattr(controller, "sampling", None)
    if samp is None:
        extra = getattr(controller, "extra", None) or {}
        samp = extra.get("sampling") if isinstance(extra, Mapping) else None
    if samp is None:
        return None
    if not isinstance(samp, Mapping):
        raise InputError(
            f"the controller's 'sampling' entry must be an object with rate_hz, delay_samples, "
            f"K_u, integral; got {type(samp).__name__}"
        )
    return dict(samp)


def sampled_loop(
    model: ConstrainedLinearModel, K, sampling: Mapping
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The discrete closed loop ``rho -> z`` of a sampled-data law.

    Rate ``f = rate_hz``, period ``T = 1/f``; the plant and ``rho`` are discretized with a
    zero-order hold (:func:`hinfwalk.analysis.sampled.discretize_zoh`). With one sample of
    delay the state is ``xi[k] = [r[k]; u[k]; q[k]]``, ``u[k]`` the torque held on
    ``[t_k, t_{k+1})``::

        r[k+1] = Ad r[k] + Bd u[k] + Ed rho
        u[k+1] = K r[k] + K_u u[k] + K_i q[k]
        q[k+1] = q[k] + T r[k][rows]          (only with integral action)
        z[k]   = C r[k]

    Without ``K_u`` and integral action any whole number of delay samples is accepted
    (:func:`hinfwalk.analysis.sampled.sampled_closed_loop`).

    Parameters
    ----------
    model : ConstrainedLinearModel
    K : array_like, shape (m, n)
    sampling : mapping
        ``rate_hz`` (required), ``delay_samples`` (default 1), ``K_u`` (m x m, default
        0), ``integral`` (``None`` or ``{"K_i": (m x len(rows)), "rows": [...]}``).

    Returns
    -------
    Ad, Bd, Cd, Dd : ndarray

    Raises
    ------
    InputError
        A missing or malformed entry (named), or ``K_u`` / integral action with a delay
        other than one sample.
    """
    from hinfwalk.analysis.sampled import sampled_closed_loop

    if "rate_hz" not in sampling:
        raise InputError("the 'sampling' entry needs 'rate_hz' (the control rate in Hz)")
    rate = float(sampling["rate_hz"])
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"sampling.rate_hz must be a positive number; got {sampling['rate_hz']}")
    d = sampling.get("delay_samples", 1)
    if isinstance(d, bool) or int(d) != d or d < 0:
        raise InputError(f"sampling.delay_samples must be an integer >= 0; got {d!r}")
    d = int(d)
    n, m = model.n_active, model.n_input
    K = np.asarray(K, dtype=float)
    if K.shape != (m, n):
        raise InputError(f"K has shape {K.shape}; the model needs ({m}, {n}) (inputs x states)")
    K_u = sampling.get("K_u")
    K_u = np.zeros((m, m)) if K_u is None else np.asarray(K_u, dtype=float)
    if K_u.shape != (m, m):
        raise InputError(f"sampling.K_u has shape {K_u.shape}; expected ({m}, {m})")
    integral = sampling.get("integral")
    Ad, Bd, Cd, Dd = sampled_closed_loop(model.A_r, model.B, model.A_rho, model.C, K, rate, d)
    if not np.any(K_u) and not integral:
        return Ad, Bd, Cd, Dd
    if d != 1:
        raise InputError(
            f"sampling.delay_samples = {d}: a law with K_u or integral action is defined for "
            "one sample of delay (u[k+1] = K r[k] + K_u u[k] + ...)"
        )
    Ad = Ad.copy()
    Ad[n:n + m, n:n + m] = K_u  # u[k+1] = K r[k] + K_u u[k]
    if integral:
        if not isinstance(integral, Mapping) or "K_i" not in integral or "rows" not in integral:
            raise InputError("sampling.integral must be null or an object with 'K_i' and 'rows'")
        rows = [int(i) for i in integral["rows"]]
        if any(not 0 <= i < n for i in rows):
            raise InputError(f"sampling.integral.rows must index r (0..{n - 1}); got {rows}")
        ni = len(rows)
        K_i = np.asarray(integral["K_i"], dtype=float)
        if K_i.shape != (m, ni):
            raise InputError(f"sampling.integral.K_i has shape {K_i.shape}; expected ({m}, {ni})")
        N0 = Ad.shape[0]
        A2 = np.zeros((N0 + ni, N0 + ni))
        A2[:N0, :N0] = Ad
        A2[n:n + m, N0:] = K_i  # ... + K_i q[k]
        A2[N0:, N0:] = np.eye(ni)  # q[k+1] = q[k] + T r[k][rows]
        A2[N0 + np.arange(ni), rows] = 1.0 / rate
        Bd = np.vstack([Bd, np.zeros((ni, Bd.shape[1]))])
        Cd = np.hstack([Cd, np.zeros((Cd.shape[0], ni))])
        Ad = A2
    return Ad, Bd, Cd, Dd


def controller_to_control(controller: Any, model: ConstrainedLinearModel | None = None):
    """The closed loop ``rho -> z`` of a controller as a python-control ``StateSpace``.

    Parameters
    ----------
    controller : Controller
        A continuous design gives its ``closed_loop`` (state ``r``, or ``[r; r_hat; w_hat]``
        for the observer-based design), ``dt = 0``. A sampled-data controller (a
        ``sampling`` entry, see :func:`sampling_of`) gives its discrete loop with
        ``dt = 1 / rate_hz`` on ``xi = [r; u; zeta]``: its ``closed_loop`` when that is the
        augmented loop (as a design for the sampled loop stores it), else
        :func:`sampled_loop` built from ``model``.
    model : ConstrainedLinearModel, optional
        Needed only for a sampled-data controller whose ``closed_loop`` is not the
        augmented loop.

    Returns
    -------
    control.StateSpace
        Inputs ``rho[j]``, outputs ``z[k]``; its ``norm(sys, "inf")`` is the certificate's
        H-infinity norm (``certificate.hinf_norm``, or the discrete one of a sampled law).

    Raises
    ------
    InputError
        A sampled-data controller without a stored loop and no ``model``, or one that
        does not fit the model.
    """
    control = _control()
    samp = sampling_of(controller)
    name = f"{getattr(controller, 'method', 'controller')}-closed-loop"
    if samp is None:
        cl = controller.closed_loop
        A, B, C, D = (np.array(getattr(cl, k), dtype=float) for k in ("A", "B", "C", "D"))
        n = np.asarray(controller.K).shape[1]
        states = _labels("r", n) if A.shape[0] == n else _labels("x", A.shape[0])
        return control.ss(A, B, C, D, inputs=_labels("rho", B.shape[1]),
                          outputs=_labels("z", C.shape[0]), states=states, name=name)
    rate = samp.get("rate_hz")
    if rate is None or not (math.isfinite(float(rate)) and float(rate) > 0):
        raise InputError(f"sampling.rate_hz must be a positive number; got {rate!r}")
    K = np.asarray(controller.K)
    m, n = K.shape
    d = int(samp.get("delay_samples", 1))
    integral = samp.get("integral") or {}
    ni = len(integral.get("rows", ())) if isinstance(integral, Mapping) else 0
    nx = n + d * m + ni  # the size of xi = [r; u; zeta]
    cl = getattr(controller, "closed_loop", None)
    stored = samp.get("closed_loop")
    if stored is None and cl is not None and np.asarray(cl.A).shape == (nx, nx):
        stored = {k: getattr(cl, k) for k in ("A", "B", "C", "D")}  # a discrete design's loop
    if stored is not None:
        A, B, C, D = (np.asarray(stored[k], dtype=float) for k in ("A", "B", "C", "D"))
        states = (_labels("r", n) + _labels("u", d * m) + _labels("q", ni)
                  if A.shape[0] == nx else _labels("x", A.shape[0]))
    else:
        if model is None:
            raise InputError(
                "this controller is sampled-data: give the model it was designed on "
                "(controller.to_control(model)) to build its discrete closed loop"
            )
        A, B, C, D = sampled_loop(model, controller.K, samp)
        states = _labels("r", n) + _labels("u", d * m) + _labels("q", ni)
    return control.ss(A, B, C, D, dt=1.0 / float(rate), inputs=_labels("rho", B.shape[1]),
                      outputs=_labels("z", C.shape[0]), states=states, name=name)
