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
methods over these functions. The two converters of the open-loop model are stated
beside the model (:mod:`hinfwalk.model.linear`) and re-exported here, so that this
module sits above the model and below the designs. python-control is imported only
when a function runs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hinfwalk.errors import InputError
from hinfwalk.lti.statespace import python_control
from hinfwalk.model.linear import ConstrainedLinearModel, from_control, model_to_control

__all__ = [
    "controller_to_control",
    "from_control",
    "model_to_control",
    "sampled_loop",
    "sampling_of",
]


def _labels(prefix: str, n: int) -> list[str]:
    return [f"{prefix}[{i}]" for i in range(n)]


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
    zero-order hold (:func:`hinfwalk.lti.sampled.discretize_zoh`). With one sample of
    delay the state is ``xi[k] = [r[k]; u[k]; q[k]]``, ``u[k]`` the torque held on
    ``[t_k, t_{k+1})``::

        r[k+1] = Ad r[k] + Bd u[k] + Ed rho
        u[k+1] = K r[k] + K_u u[k] + K_i q[k]
        q[k+1] = q[k] + T r[k][rows]          (only with integral action)
        z[k]   = C r[k]

    Without ``K_u`` and integral action any whole number of delay samples is accepted
    (the entries are read by :meth:`hinfwalk.lti.sampled_law.SampledLaw.from_sampling`;
    the loop is :func:`hinfwalk.lti.sampled.sampled_closed_loop`, which assembles every
    sampled loop through :func:`hinfwalk.lti.sampled.build_sampled_loop`).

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
    from hinfwalk.lti.sampled import sampled_closed_loop
    from hinfwalk.lti.sampled_law import SampledLaw

    n, m = model.n_active, model.n_input
    K = np.asarray(K, dtype=float)
    if K.shape != (m, n):
        raise InputError(f"K has shape {K.shape}; the model needs ({m}, {n}) (inputs x states)")
    law = SampledLaw.from_sampling(K, sampling)  # every entry checked
    return sampled_closed_loop(model.A_r, model.B, model.A_rho, model.C, K, law.rate,
                               law.delay_samples, K_u=law.K_u, K_i=law.K_i, rows=law.rows)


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
    control = python_control()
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
