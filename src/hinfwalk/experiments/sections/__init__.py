"""The sections of the report of ``hinfwalk reproduce``, one module each.

Each module holds one section's experiments (functions returning plain data) and the
claim rows it decides (:class:`~hinfwalk.experiments.sections.records.Claim`, one
function per section); :mod:`hinfwalk.experiments.paper` re-exports them and chains
them in :func:`~hinfwalk.experiments.paper.run_all`.

* :mod:`.settings`: the run's settings, the designs compared, the paper's numbers, the set-up;
* :mod:`.designs`: the designs of Table 2;
* :mod:`.responses`: the responses of Figs. 3-8;
* :mod:`.table2`: Table 2 with its solver columns, and the cost claim;
* :mod:`.norms`: measured RMS gains and the BRL bound beside the exact norm;
* :mod:`.realizations`: the realization studies (Fig. 9, Fig. 10) and the worst case;
* :mod:`.sweeps`: the alpha sweeps (Figs. 11-12) and the gain / torque front;
* :mod:`.robots`: the nonlinear-robot / MuJoCo section and the spatial quadruped;
* :mod:`.records`: the claim record and the formatting helpers of the claim texts;
* :mod:`.claims`: every section's claims in report order.
"""
