"""The controller as it runs on the robot: sampled, held, delayed, clipped.

:class:`Feedback` is the law both robot engines run at every control sample: it
measures ``q`` and ``v``, knows only its model (``x0 = [0; q0]``, ``u0``, ``N``),
computes ``r = N^T [v; difference(q0, q)]`` and holds ``u = u0 + K r`` over one period,
applied one sample later by default (the computation delay of the design's
sampled-data certificate); the observer-based design runs its observer (discretized
exactly for the held input) and a design for the sampled loop its own law (D2)-(D3).
:func:`make_feedback` wraps a controller that builds its own law (a gain schedule) in
the same delay and clipping; :func:`sampled_spectral_radius` is the spectral radius of
the linear model's loop as :class:`Feedback` runs it.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from hinfwalk.errors import InputError

__all__ = ["Feedback", "make_feedback", "sampled_spectral_radius"]


class Feedback:
    """The controller as it would run on the robot, sampled at ``rate``.

    Parameters
    ----------
    controller : Controller or ndarray
        A :class:`~hinfwalk.design.types.Controller` or a bare gain ``K`` (m x n).
        An ``"observer"`` controller (``extra`` with ``K_rho`` and ``L``) runs its
        observer.
    model : ConstrainedLinearModel
        The controller's model (``N``, ``x0``, ``u0``).
    rate : float
        Control rate [Hz].
    difference : callable
        ``difference(q0, q)`` of the robot (tangent-space error).
    delay_samples : {0, 1}
        Computation delay of :meth:`__call__` / :meth:`sample`: with 1 (default) the
        torque computed from the sample at ``t_k`` is applied from ``t_{k+1}`` (the first
        sample applies its own command); with 0 at once. A controller designed for the
        sampled loop (``controller.sampling``) runs its own law
        ``u[k+1] = K r[k] + K_u u[k] + K_i zeta[k]``, ``zeta[k+1] = zeta[k] + T r[k][rows]``
        (one sample late by construction; it starts holding ``u0 + K r[0]`` and
        ``zeta[0] = 0``), and needs ``delay_samples = 1`` and its own rate.
    torque_limit : float or array, optional
        Motor saturation: every command is clipped to ``+-torque_limit`` (per joint or one
        value) before it is held; the sampled law's ``K_u`` sees the clipped command.

    Raises
    ------
    InputError
        If ``K`` does not fit the model or the model lacks ``N``/``x0``/``u0``, or a
        sampled law is run at another rate or delay.
    """

    def __init__(self, controller, model, rate: float, difference=None, *,
                 delay_samples: int = 1, torque_limit=None) -> None:
        if model.N is None or model.x0 is None or model.u0 is None:
            raise InputError("the model needs N, x0 and u0 to run a controller on the robot")
        K = np.asarray(getattr(controller, "K", controller), dtype=float)
        n, m = model.n_active, model.n_input
        if K.shape != (m, n):
            raise InputError(
                f"the controller's K is {K.shape[0]} x {K.shape[1]} but the model needs "
                f"{m} x {n} (inputs x active states): was it designed for another model?"
            )
        if not np.all(np.isfinite(K)):
            raise InputError("the controller's K contains NaN or Inf")
        self.K = K
        self.method = getattr(controller, "method", "gain")
        self.N = np.asarray(model.N, dtype=float)
        nv = self.N.shape[0] // 2
        self.nv = nv
        self.q0 = np.asarray(model.x0, dtype=float)[nv:]
        self.u0 = np.asarray(model.u0, dtype=float)
        self.rate = float(rate)
        self._diff = difference or (lambda a, b: b - a)
        extra = getattr(controller, "extra", {}) or {}
        if delay_samples not in (0, 1):
            raise InputError(f"delay_samples must be 0 or 1, got {delay_samples!r}")
        self.delay_samples = int(delay_samples)
        self.torque_limit = None
        if torque_limit is not None:
            lim = np.broadcast_to(np.asarray(torque_limit, dtype=float), (m,)).copy()
            if not np.all(lim > 0):
                raise InputError(f"torque_limit must be positive, got {lim.tolist()}")
            self.torque_limit = lim
        self.sampling = getattr(controller, "sampling", None)
        if self.sampling:
            srate = float(self.sampling["rate_hz"])
            if abs(srate - self.rate) > 1e-9 * srate:
                raise InputError(
                    f"the controller's law is designed for {srate:g} Hz; run it at that rate "
                    f"(asked {self.rate:g} Hz)"
                )
            if self.delay_samples != 1:
                raise InputError("a sampled law computes u[k+1] from r[k]: it runs one sample "
                                 "late (delay_samples=1)")
            self.K_u = np.asarray(self.sampling["K_u"], dtype=float)
            integ = self.sampling.get("integral")
            self.rows = list(integ["rows"]) if integ else []
            self.K_i = (np.asarray(integ["K_i"], dtype=float) if integ
                        else np.zeros((m, 0)))
            if self.K_u.shape != (m, m) or self.K_i.shape != (m, len(self.rows)):
                raise InputError(f"sampling.K_u {self.K_u.shape} / K_i {self.K_i.shape} do not "
                                 f"fit {m} inputs and {len(self.rows)} integral rows")
        self.observer = self.method == "observer" or ("K_rho" in extra and "L" in extra)
        if self.observer:
            if "K_rho" not in extra or "L" not in extra:
                raise InputError("an observer controller needs extra['K_rho'] and extra['L']")
            s = model.n_static
            self.K_rho = np.asarray(extra["K_rho"], dtype=float)
            L = np.asarray(extra["L"], dtype=float)
            if self.K_rho.shape != (m, s) or L.shape != (n + s, n):
                raise InputError(
                    f"observer gains K_rho {self.K_rho.shape} / L {L.shape} do not fit the model "
                    f"(need ({m}, {s}) / ({n + s}, {n}))"
                )
            opts = getattr(controller, "options", {}) or {}
            self.feedback_mode = extra.get("feedback", opts.get("feedback", "estimate"))
            A_r, B, A_rho = (np.asarray(a, dtype=float) for a in (model.A_r, model.B, model.A_rho))
            L_r, L_rho = L[:n], L[n:]
            # xi_hat = [r_hat; rho_hat]; xi_hat' = F xi_hat + E [y; u~]
            F = np.block([[A_r - L_r, A_rho], [-L_rho, np.zeros((s, s))]])
            E = np.block([[L_r, B], [L_rho, np.zeros((s, m))]])
            nx, ne = F.shape[0], E.shape[1]
            Mx = np.zeros((nx + ne, nx + ne))
            Mx[:nx, :nx], Mx[:nx, nx:] = F, E
            Md = sla.expm(Mx / self.rate)
            self._Phi, self._Gam = Md[:nx, :nx], Md[:nx, nx:]
            self._n, self._s = n, s
        self.reset()

    def reset(self) -> None:
        """Forget the observer state (estimate = the model's equilibrium), the held
        command and the integral state."""
        if self.observer:
            self.xi = np.zeros(self._n + self._s)
        self._held: np.ndarray | None = None  # the torque now held (clipped, absolute)
        if self.sampling:
            self.zeta = np.zeros(len(self.rows))

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return u if self.torque_limit is None else np.clip(u, -self.torque_limit,
                                                           self.torque_limit)

    def sample(self, r: np.ndarray) -> np.ndarray:
        """The torque applied over the period that starts at this sample (measured ``r``).

        Advances the law one period: the delay buffer, the sampled law's held torque and
        integral state, the observer.
        """
        if self.sampling:
            if self._held is None:  # start from the law at rest: u[0] = u0 + K r[0]
                self._held = self._clip(self.u0 + self.K @ r)
            applied = self._held
            nxt = self.K @ r + self.K_u @ (self._held - self.u0)  # (D2)
            if self.rows:
                nxt = nxt + self.K_i @ self.zeta
                self.zeta = self.zeta + r[self.rows] / self.rate  # (D3)
            self._held = self._clip(self.u0 + nxt)
            return applied
        cmd = self._clip(self.step(r))
        if self.delay_samples == 0:
            return cmd
        applied = cmd if self._held is None else self._held
        self._held = cmd
        return applied

    def observer_law(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The observer-based law as the dynamic controller that :meth:`step` runs, on
        ``c = [r_hat; rho_hat]``: ``(Kr, Kc, Ac, Bcy, Bcu)`` with the computed torque
        ``u~ = Kr r + Kc c`` and ``c[k+1] = Ac c + Bcy r + Bcu u~`` (the observer
        discretized exactly for the held input; the arguments of
        :func:`hinfwalk.lti.sampled_law.observer_sampled_loop`).

        Raises
        ------
        InputError
            For a controller without an observer.
        """
        if not self.observer:
            raise InputError("observer_law: the controller has no observer")
        n, m = self._n, self.K.shape[0]
        if self.feedback_mode == "measured":
            Kr, Kc = self.K, np.hstack([np.zeros((m, n)), self.K_rho])
        else:
            Kr, Kc = np.zeros((m, n)), np.hstack([self.K, self.K_rho])
        return Kr, Kc, self._Phi, self._Gam[:, :n], self._Gam[:, n:]

    def active_state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``r = N^T [v; difference(q0, q)]`` from the measured state."""
        return self.N.T @ np.concatenate([v, self._diff(self.q0, q)])

    def __call__(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One control sample: returns ``(u, r)``, ``u`` the torque applied from now on
        (:meth:`sample`: delay, sampled law, clipping)."""
        r = self.active_state(q, v)
        return self.sample(r), r

    def step(self, r: np.ndarray) -> np.ndarray:
        """The static command ``u0 + K r`` for a measured active state ``r``, without delay
        or clipping (advances the observer one period). A sampled law: use :meth:`sample`."""
        if self.sampling:
            raise InputError("a sampled law has a state (held torque, integral): use sample()")
        if not self.observer:
            return self.u0 + self.K @ r
        r_hat, rho_hat = self.xi[: self._n], self.xi[self._n :]
        base = r if self.feedback_mode == "measured" else r_hat
        du = self.K @ base + self.K_rho @ rho_hat
        self.xi = self._Phi @ self.xi + self._Gam @ np.concatenate([r, du])
        return self.u0 + du


class _HeldLaw:
    """A law object's own feedback (a gain schedule) run as :class:`Feedback` runs a gain:
    its command clipped at ``torque_limit`` and applied ``delay_samples`` samples late."""

    def __init__(self, feedback, m: int, delay_samples: int, torque_limit) -> None:
        if delay_samples not in (0, 1):
            raise InputError(f"delay_samples must be 0 or 1, got {delay_samples!r}")
        self._fb = feedback
        self.delay_samples = int(delay_samples)
        self.torque_limit = None if torque_limit is None else np.broadcast_to(
            np.asarray(torque_limit, dtype=float), (m,)).copy()
        self.sampling = None
        self._held: np.ndarray | None = None

    def __getattr__(self, name: str):  # u0, active_state, ... of the law object
        return getattr(self._fb, name)

    def reset(self) -> None:
        """Forget the held command (and the law object's own state)."""
        self._held = None
        if hasattr(self._fb, "reset"):
            self._fb.reset()

    def __call__(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u, r = self._fb(q, v)
        if self.torque_limit is not None:
            u = np.clip(u, -self.torque_limit, self.torque_limit)
        applied = u if self.delay_samples == 0 or self._held is None else self._held
        self._held = u
        return applied, r


def make_feedback(controller, model, rate: float, difference=None, *, delay_samples: int = 1,
                  torque_limit=None):
    """The law a robot engine runs: ``fb(q, v) -> (u applied over this period, r)``.

    A :class:`Feedback` for a controller (a gain, the observer, a sampled law); a
    controller that builds its own feedback (``make_feedback``, a gain schedule) gets the
    same delay and clipping around it (:class:`_HeldLaw`).
    """
    make = getattr(controller, "make_feedback", None)
    if make is None:
        return Feedback(controller, model, rate, difference, delay_samples=delay_samples,
                        torque_limit=torque_limit)
    if getattr(controller, "sampling", None):  # a sampled law: its own delay and clipping
        if delay_samples != 1:
            raise InputError("a sampled law computes u[k+1] from r[k]: it runs one sample "
                             "late (delay_samples=1)")
        return make(model, rate, difference, torque_limit=torque_limit)
    return _HeldLaw(make(model, rate, difference), np.size(model.u0), delay_samples,
                    torque_limit)


def sampled_spectral_radius(controller, model, rate: float, delay_samples: int = 1) -> float:
    """Spectral radius of the linear model's loop as :class:`Feedback` runs it.

    Plant ``r' = A_r r + B u~`` discretized exactly with zero-order hold at ``rate``;
    the controller of :class:`Feedback` (state feedback, or the sampled observer) with
    ``delay_samples`` samples of computation delay. Below 1: the sampled loop is stable.
    """
    fb = Feedback(controller, model, rate, delay_samples=1 if getattr(
        controller, "sampling", None) else delay_samples)
    if fb.sampling:  # the sampled law on [r; u; zeta] (D4), at its own rate (fb checked it)
        from hinfwalk.analysis.sampled import spectral_radius
        from hinfwalk.simulate.linear import law_loop

        return spectral_radius(law_loop(controller, model)[2].A)
    A, B = np.asarray(model.A_r, dtype=float), np.asarray(model.B, dtype=float)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M / float(rate))
    Phi, Gam = E[:n, :n], E[:n, n:]
    if not fb.observer:
        # state [r_k] (delay 0) or [r_k; u~_{k-1}] (delay 1)
        from hinfwalk.lti.sampled import build_sampled_loop

        Acl = build_sampled_loop(Phi, Gam, np.zeros((n, 0)), np.zeros((0, n)), fb.K,
                                 1.0 / float(rate), delay_samples=delay_samples)[0]
    else:
        from hinfwalk.lti.sampled_law import observer_sampled_loop

        Acl = observer_sampled_loop(Phi, Gam, np.zeros((n, 0)), np.zeros((0, n)),
                                    *fb.observer_law(), delay_samples=delay_samples)[0]
        # rho_hat components outside the row space of A_rho are never excited (eigenvalue 1
        # of an unobservable, uncontrolled direction): drop them
        ev = np.abs(np.linalg.eigvals(Acl))
        return float(np.max(ev[np.abs(ev - 1.0) > 1e-9])) if np.any(
            np.abs(ev - 1.0) > 1e-9) else 1.0
    return float(np.max(np.abs(np.linalg.eigvals(Acl))))


