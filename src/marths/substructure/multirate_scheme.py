"""The multi-rate interface's scheme (thesis Section 2.4.1, eq. 2.76): the Lagrange extrapolation weights through
equally spaced past model points, and the weights of each controller sub-step of a model interval (extrapolation,
then interpolation onto the new model point). :mod:`marths.substructure.multirate` describes the schedule.
"""

from __future__ import annotations

import numpy as np

_ORDERS = {"linear": 1, "quadratic": 2}


# ======================================================================================== the scheme's weights
def extrapolation_coefficients(order: int, tau: float) -> np.ndarray:
    """Lagrange weights l_i(tau), i = 0..order, of E(tau) = sum_i l_i u_{j-i} (nodes at -i, eq. 2.76)."""
    p = int(order)
    c = np.ones(p + 1)
    for i in range(p + 1):
        for m in range(p + 1):
            if m != i:
                c[i] *= (tau + m) / (m - i)
    return c


def substep_weights(ratio: int, order: int, collect: int) -> np.ndarray:
    """(ratio, order + 2) weights: the target of sub-step s is W[s] @ rows, tau = (s + 1) / ratio.

    ``collect`` < ratio: rows = [u_j+1, u_j, u_j-1, ...]; extrapolation E_j(tau) before the sub-step ``collect``,
    then interpolation from E_j(collect / ratio) onto u_j+1, reached at tau = 1.
    ``collect`` = ratio (the model one step behind): rows = [c, u_j, u_j-1, ...], c the command sent at T_j (the
    previous interval's prediction of u_j); target = E_j(tau) + (1 - tau) (c - u_j), the extrapolation through the
    newest points with the mismatch of the previous prediction interpolated away over the interval.
    """
    r, p, c = int(ratio), int(order), int(collect)
    W = np.zeros((r, p + 2))
    if c == r:
        for s in range(r):
            tau = (s + 1) / r
            W[s, 1:] = extrapolation_coefficients(p, tau)
            W[s, 0] = 1.0 - tau
            W[s, 1] -= 1.0 - tau
        return W
    tau_c = c / r
    lc = extrapolation_coefficients(p, tau_c)
    for s in range(r):
        tau = (s + 1) / r
        if s < c:
            W[s, 1:] = extrapolation_coefficients(p, tau)
        else:
            w = (tau - tau_c) / (1.0 - tau_c)
            W[s, 0] = w
            W[s, 1:] = (1.0 - w) * lc
    return W
