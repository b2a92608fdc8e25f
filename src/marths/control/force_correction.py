"""The restoring-force correction of thesis Section 2.5, eq. (2.107), with a tangent stiffness estimated online.

:func:`correct_force` (g_corr = g_meas + K (u_target - u_meas)) and :class:`ForceCorrection` (K by recursive least
squares on the increments of the measured displacement and force). A library, not wired into the loop.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from .adaptive_base import _is_number, _signals


def correct_force(g_meas, u_target, u_meas, K, out=None) -> np.ndarray:
    """The corrected restoring force g_corr = g_meas + K (u_target - u_meas) (thesis eq. 2.107).

    The force the specimen would give at the target, from the force measured at the measured displacement and the
    tangent stiffness K (n x n, or one stiffness per DOF / one number for a diagonal K). The thesis prints
    g_meas + K (u_meas - u_target); for a linear specimen g_meas = K u_meas, and only u_target - u_meas gives
    g_corr = K u_target, the force at the target, so that sign is used here.
    """
    g = np.asarray(g_meas, float)
    du = np.asarray(u_target, float) - np.asarray(u_meas, float)
    K = np.asarray(K, float)
    corr = K @ du if K.ndim == 2 else K * du
    if out is None:
        return g + corr
    np.add(g, corr, out=out)
    return out


class ForceCorrection:
    """Restoring-force correction with a tangent stiffness estimated online (thesis Section 2.5, eq. 2.107).

    ``step(u_target, u_meas, g_meas, out)`` first updates the stiffness estimate with the increments of the measured
    displacement and force since the last call, then writes g_corr = g_meas + K (u_target - u_meas) (see
    :func:`correct_force` for the sign).

    Estimation: recursive least squares with exponential forgetting of dg_k = K du_k (du, dg the increments of the
    measured displacement and force, n each)::

        L = P du / (lam + du^T P du),   K <- K + (dg - K du) L^T,   P <- (P - L du^T P) / lam

    one P (n x n) shared by the rows of K (the multi-output RLS of a common regressor); ``diagonal = True`` estimates
    each DOF's stiffness alone (scalar RLS per DOF, the off-diagonal terms zero). An increment with
    |du| <= ``min_increment`` (Euclidean norm; per DOF when diagonal) leaves the estimate as it is (sensor noise, a
    specimen at rest). While trace(P)/n is above ``p0`` the division by lam is skipped, so that P cannot grow without
    bound while the motion is quiet (no covariance wind-up).

    Parameters: ``dofs`` (n or :class:`Signals`), ``k0`` the initial stiffness (number, one per DOF or an n x n
    matrix; force units per DOF unit), ``forgetting`` lam in (0, 1] (default 0.99; memory about 1/(1 - lam)
    increments), ``p0`` the initial covariance (1/units^2, default 1e6: the first increments dominate k0),
    ``min_increment`` (units, default 0), ``diagonal`` (default False).

    Attributes: ``K`` (n, n) the current estimate, ``P``; ``updates`` how many increments were used. This is a
    library class: it is not wired into the loop.
    """

    def __init__(self, dofs=1, k0=0.0, *, forgetting: float = 0.99, p0: float = 1e6, min_increment: float = 0.0,
                 diagonal: bool = False):
        self.dofs = _signals(dofs, "ForceCorrection")
        n = self.n = len(self.dofs)
        if not (_is_number(forgetting) and 0.0 < forgetting <= 1.0):
            raise ConfigError(f"ForceCorrection: forgetting = {forgetting!r} is out of range (0, 1]")
        if not (_is_number(p0) and math.isfinite(p0) and p0 > 0):
            raise ConfigError(f"ForceCorrection: p0 = {p0!r} is out of range (0, inf)")
        if not (_is_number(min_increment) and math.isfinite(min_increment) and min_increment >= 0):
            raise ConfigError(f"ForceCorrection: min_increment = {min_increment!r} is out of range [0, inf)")
        K0 = np.asarray(k0, float)
        if K0.ndim == 0:
            K0 = np.eye(n) * float(K0)
        elif K0.ndim == 1 and K0.shape == (n,):
            K0 = np.diag(K0)
        elif K0.shape != (n, n):
            raise ConfigError(f"ForceCorrection: k0 must be a number, {n} numbers or an {n} x {n} matrix "
                              f"(got shape {K0.shape})")
        if not np.all(np.isfinite(K0)):
            raise ConfigError("ForceCorrection: k0 must be finite")
        self.k0 = K0.copy()
        self.lam, self.p0, self.min_increment = float(forgetting), float(p0), float(min_increment)
        self.diagonal = bool(diagonal)
        self.K = np.zeros((n, n))
        self.P = np.zeros((n, n))
        self._pd = np.zeros(n)        # diagonal mode: one scalar P per DOF
        self._u_prev = np.zeros(n)
        self._g_prev = np.zeros(n)
        self.reset()

    def reset(self) -> None:
        self.K[:] = self.k0
        if self.diagonal:
            self.K[~np.eye(self.n, dtype=bool)] = 0.0
        self.P[:] = np.eye(self.n) * self.p0
        self._pd[:] = self.p0
        self._started = False
        self.updates = 0

    def update(self, u_meas, g_meas) -> None:
        """Take one reading: the increments since the last reading update K (none at the first reading)."""
        u = np.asarray(u_meas, float)
        g = np.asarray(g_meas, float)
        if not self._started:
            self._u_prev[:] = u
            self._g_prev[:] = g
            self._started = True
            return
        du = u - self._u_prev
        dg = g - self._g_prev
        self._u_prev[:] = u
        self._g_prev[:] = g
        lam = self.lam
        if self.diagonal:
            live = np.abs(du) > self.min_increment
            if not np.any(live):
                return
            d = np.diag(self.K).copy()
            p = self._pd
            gain = p * du / (lam + p * du * du)
            d = np.where(live, d + gain * (dg - d * du), d)
            pn = p - gain * du * p
            pn = np.where(pn > self.p0, pn, pn / lam)
            self._pd[:] = np.where(live, pn, p)
            self.K[np.diag_indices(self.n)] = d
            self.updates += 1
            return
        if float(np.linalg.norm(du)) <= self.min_increment:
            return
        P = self.P
        Pdu = P @ du
        L = Pdu / (lam + du @ Pdu)
        self.K += np.outer(dg - self.K @ du, L)
        P -= np.outer(L, Pdu)
        P[:] = 0.5 * (P + P.T)
        if np.trace(P) / self.n <= self.p0:
            P /= lam
        self.updates += 1

    def correct(self, u_target, u_meas, g_meas, out=None) -> np.ndarray:
        """g_meas + K (u_target - u_meas) with the current K."""
        return correct_force(g_meas, u_target, u_meas, self.K, out)

    def step(self, u_target, u_meas, g_meas, out=None) -> np.ndarray:
        """:meth:`update` with (u_meas, g_meas), then :meth:`correct`."""
        self.update(u_meas, g_meas)
        return self.correct(u_target, u_meas, g_meas, out)

