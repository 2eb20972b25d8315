"""The robust H-infinity design: problem (21) with Theorem 1's LMI (15).

The Young scalars ``eps_1, eps_2, eps_3`` are decision variables (no grid search).
Stated in :mod:`hinfwalk.design.continuous.design`; the certificate additionally
evaluates the exact norm on sampled realizations ``||F_i||_2 = 1`` of the uncertainty
(they must all be stable and below gamma).
"""

from hinfwalk.design.continuous.design import design_robust

__all__ = ["design_robust"]
