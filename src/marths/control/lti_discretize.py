"""Discretization of a continuous system at the loop step: tustin, zoh (scipy) and matched pole-zero.

The rules (in particular the matched pole-zero's zeros at infinity and its gain) are in the notes of
:mod:`marths.control.lti`.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from .lti_compensator import _control

METHODS = ("tustin", "zoh", "matched")
_ORIGIN = 1e-9           # |s| dt below which a pole or zero is at s = 0 (matched)

# --------------------------------------------------------------------------------------------- discretization

def _ss_matrices(sys):
    ct = _control()
    s = ct.ss(sys)
    ns = s.nstates
    return (np.asarray(s.A, float).reshape(ns, ns), np.asarray(s.B, float).reshape(ns, s.ninputs),
            np.asarray(s.C, float).reshape(s.noutputs, ns), np.asarray(s.D, float).reshape(s.noutputs, s.ninputs))


def matched_pole_zero(sys, dt: float):
    """Matched pole-zero discretization of a continuous SISO system (the rule in the module docstring).

    Returns a discrete python-control TransferFunction. Raises ValueError for a MIMO system.
    """
    ct = _control()
    s = ct.ss(sys)
    if s.ninputs != 1 or s.noutputs != 1:
        raise ValueError(f"matched pole-zero works on SISO systems, this one is {s.noutputs}x{s.ninputs}")
    if s.nstates:
        s = ct.minreal(s, verbose=False)
    A, B, C, D = _ss_matrices(s)
    if s.nstates == 0:
        return ct.tf([float(D[0, 0])], [1.0], dt)
    p = np.linalg.eigvals(A)
    zs = np.atleast_1d(ct.zeros(s)) if s.nstates else np.zeros(0)
    zs = zs[np.isfinite(zs)]
    # gain K of G(s) = K prod(s - z) / prod(s - p), from G at a point away from every pole and zero
    scale = 1.0 + max(np.max(np.abs(p)), np.max(np.abs(zs)) if len(zs) else 0.0)
    s0 = scale * (1.3 + 1.7j)
    g0 = complex((C @ np.linalg.solve(s0 * np.eye(len(A)) - A, B) + D)[0, 0])
    K = (g0 * np.prod(s0 - p) / np.prod(s0 - zs)).real
    p_o, z_o = np.abs(p) * dt < _ORIGIN, np.abs(zs) * dt < _ORIGIN
    k = int(p_o.sum() - z_o.sum())
    L = K * np.prod(-zs[~z_o]) / np.prod(-p[~p_o])          # lim s^k G(s) as s -> 0
    pd, zd = np.exp(p * dt), np.exp(zs * dt)
    pd[p_o], zd[z_o] = 1.0, 1.0
    n_inf = max(len(p) - len(zs) - 1, 0)
    Ld = dt ** (-k) * np.prod(1.0 - zd[~z_o]) * 2.0**n_inf / np.prod(1.0 - pd[~p_o])
    Kd = (L / Ld).real
    num = Kd * np.real(np.poly(np.concatenate([zd, -np.ones(n_inf)])))
    den = np.real(np.poly(pd))
    return ct.tf(num, den, dt)


def discretize(sys, dt: float, method: str = "tustin"):
    """A continuous python-control system at the sample time ``dt``: a discrete StateSpace.

    tustin and zoh: :func:`scipy.signal.cont2discrete` ("bilinear" / "zoh") on the state-space realization;
    matched: :func:`matched_pole_zero` (SISO). Static systems keep their gain.
    """
    ct = _control()
    if method not in METHODS:
        raise ValueError(f"unknown discretization method '{method}' (one of {', '.join(METHODS)})")
    A, B, C, D = _ss_matrices(sys)
    if A.shape[0] == 0:
        return ct.ss(A, B, C, D, dt)
    if method == "matched":
        return ct.ss(matched_pole_zero(sys, dt))
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), dt, method="bilinear" if method == "tustin" else "zoh")
    return ct.ss(Ad, Bd, Cd, Dd, dt)

