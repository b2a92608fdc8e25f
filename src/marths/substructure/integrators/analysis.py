"""Analysis of the linear schemes: the amplification matrix and the spectral properties on an SDOF."""

from __future__ import annotations

import numpy as np

from ..structural_model import StructuralModel
from .base import Integrator
from .registry import make_integrator

__all__ = ["amplification_matrix", "spectral_properties"]


def amplification_matrix(integ: Integrator) -> np.ndarray:
    """The one-step map of a linear scheme on its internal state (zero load), column by column."""
    x0 = integ.get_state()
    nst = x0.size
    A = np.zeros((nst, nst))
    p = np.zeros(integ.n)
    f = np.zeros(integ.n_if)
    for j in range(nst):
        e = np.zeros(nst)
        e[j] = 1.0
        integ.set_state(e)
        integ.step(p, f)
        A[:, j] = integ.get_state()
    integ.reset()
    return A


def spectral_properties(name: str, omega_dt: float, zeta: float = 0.0, **params) -> dict:
    """Spectral radius, period ratio T_bar/T and algorithmic damping ratio of ``name`` on an SDOF.

    The SDOF m = 1, k = Omega^2, c = 2 zeta Omega, dt = 1 (so omega dt = Omega). The principal roots are the
    complex pair of largest argument; ``period_ratio`` and ``damping_ratio`` are NaN when they are real.
    """
    Om = float(omega_dt)
    model = StructuralModel(np.array([[1.0]]), np.array([[Om * Om]]), np.array([[2 * zeta * Om]]))
    integ = make_integrator(name, model, 1.0, storage="dense", **params)
    lam = np.linalg.eigvals(amplification_matrix(integ))
    rho = float(np.abs(lam).max())
    cplx = lam[np.abs(lam.imag) > 1e-13 * max(1.0, rho)]
    if cplx.size:
        lp = cplx[np.argmax(np.abs(np.angle(cplx)))]
        Ob = abs(np.angle(lp))
        xi = -np.log(abs(lp)) / Ob
        return {"rho": rho, "period_ratio": Om / Ob, "damping_ratio": float(xi), "eigenvalues": lam}
    return {"rho": rho, "period_ratio": float("nan"), "damping_ratio": float("nan"), "eigenvalues": lam}
