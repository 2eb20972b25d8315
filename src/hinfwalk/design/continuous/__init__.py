"""The continuous designs: problem (14) with LMI (13) (``hinf``) and problem (21) with
Theorem 1's LMI (15) (``robust``).

Modules, the mirror of :mod:`hinfwalk.design.sampled`: ``problem`` (the LMIs and the
SDP as data), ``solve`` (scaling, retry, diagnosis), ``certificate``, ``design``.
"""
