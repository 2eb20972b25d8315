"""Synthesis for the loop the robot runs: sampled at rate ``f``, one sample late.

The plant (9) is sampled with a zero-order hold at ``T = 1/f`` (``rho`` held as well)::

    r[k+1] = Ad r[k] + Bd u[k] + Ed rho[k]                                     (D1)

``u[k]`` is the torque held on ``[t_k, t_{k+1})``. The controller measures ``r[k]`` at
``t_k`` and, knowing its own last command, computes the torque of the next period::

    u[k+1] = K r[k] + K_u u[k] (+ K_i zeta[k])                                 (D2)
    zeta[k+1] = zeta[k] + T S r[k]            (integral action, optional)      (D3)

``S`` selects the position rows of ``r``. With ``xi = [r; u; zeta]`` and the
controller's output ``v[k] = u[k+1]`` this is state feedback on the augmented loop::

    xi[k+1] = A xi[k] + B v[k] + E rho[k],   z[k] = C_xi xi[k],   v = Kxi xi    (D4)

    A = [[Ad, Bd, 0], [0, 0, 0], [T S, 0, I]],  B = [0; I; 0],  E = [Ed; 0; 0],
    C_xi = [C, 0, 0],  Kxi = [K, K_u, K_i].

The LMIs are stated in the delta operator ``delta = (q - 1)/T`` (Middleton & Goodwin):
``A_d = (A - I)/T``, ``B_d = B/T``, ``E_d = E/T`` (D5), whose plant part
``[A_delta, B_delta, E_delta] = Phi_1(A_r T) [A_r, B, A_rho]`` with
``Phi_1(X) = sum_k X^k/(k+1)!`` tends to the continuous data as ``T -> 0``. The
Bounded-Real LMI (D6, :func:`lmi_delta`) is an exact congruence of the shift form
``[[P_s, A P_s + B Y_s, E, 0], [., P_s, 0, P_s C^T], [., ., gamma I, 0], [., ., ., gamma I]] > 0``
with ``P_s = T P``, ``Y_s = T Y`` (``docs/sampled.md`` gives the congruence); it tends to
(13) as ``T -> 0`` and its margins stay O(1) at high rates, where the shift form's
shrink like ``T``. The robust LMI (D7, :func:`lmi_delta_robust`) adds the uncertainty
carried through the discretization (:func:`delta_uncertainty`) with Young's relation,
as (15) does. Each LMI is stated once as data (the ``*_spec`` functions, a
:class:`~hinfwalk.design.problem.Lmi`); :func:`sampled_problem` assembles the SDP that
the native solver and CVXPY both solve, and the numeric builders (:func:`lmi_delta`, ...)
evaluate the same description with numbers or CVXPY expressions, like
:mod:`hinfwalk.design.lmi`.

The certificate is computed on the returned gain and the exactly discretized loop:
Schur stability, the exact discrete H-infinity norm rho -> z
(:func:`hinfwalk.lti.sampled.discrete_hinf_norm`) and the LMI's margin; for the
robust design also realizations of the uncertainty discretized exactly.

Modules, the mirror of :mod:`hinfwalk.design.continuous`: ``plant`` (D1)-(D5),
``problem`` (D6)-(D8) and the SDP, ``solve``, ``certificate``, ``design``.
"""
