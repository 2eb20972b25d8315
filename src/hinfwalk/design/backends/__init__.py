"""Backends that solve a :class:`hinfwalk.design.problem.Problem`.

* :mod:`~hinfwalk.design.backends.native`: the interior-point method made for these
  LMIs (default, ``solver="native"``);
* :mod:`~hinfwalk.design.backends.cvxpy_backend`: the same description as CVXPY
  constraints, for every SDP solver CVXPY has (CLARABEL, SCS, CVXOPT, MOSEK).
"""
