"""A Kalman filter per DOF estimating the restoring force and its rate from noisy load-cell readings (Section 2.5).

:class:`KalmanForceEstimator`: random-walk models of order 1 or 2, vectorized over the DOFs. A library, not wired
into the loop.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ..keys import per_item
from .adaptive_base import _check_dt, _is_number, _signals


class KalmanForceEstimator:
    """A Kalman filter per DOF estimating the restoring force (and its rate) from noisy load-cell readings.

    Random-walk models, one independent filter per DOF (scalar-per-DOF; vectorized over the DOFs):

    * ``order = 2`` (default): state [f, f'], f_{k+1} = f_k + dt f'_k, f'_{k+1} = f'_k + w_k (the rate is a random
      walk: a constant-rate model), Var w = q, in (force units/s)^2 per step;
    * ``order = 1``: state f, f_{k+1} = f_k + w_k (the force is a random walk), Var w = q in force units^2 per step;
      the rate is then the difference of the estimates over dt.

    Measurement z_k = f_k + v_k, Var v = r (the load cell's noise variance, force units^2). Each ``step(z)``
    predicts then updates: x- = F x, P- = F P F^T + Q, K = P- H^T/(H P- H^T + r), x = x- + K (z - H x-),
    P = (I - K H) P-. The first reading initializes f (its variance r, the rate 0 with variance ``p0_rate``).
    In steady state (the discrete algebraic Riccati equation) the filter is a fixed low-pass whose gain gives the
    noise reduction: order 1, K = P-/(P- + r) and an output noise variance K/(2 - K) r.

    Parameters: ``dofs`` (n or :class:`Signals`), ``dt`` (s), ``q``, ``r`` (a number or one per DOF), ``order``
    (1 or 2), ``p0_rate`` (initial variance of the rate, default 1e6 (force units/s)^2).

    Attributes: ``force``, ``rate`` (n,) the estimates; ``gain`` (n, order) the last Kalman gain; ``P`` (n, order,
    order) the covariance. A library class, not wired into the loop.
    """

    def __init__(self, dofs=1, dt: float = 1e-3, *, q=1.0, r=1.0, order: int = 2, p0_rate: float = 1e6):
        self.dofs = _signals(dofs, "KalmanForceEstimator")
        n = self.n = len(self.dofs)
        self.dt = _check_dt(dt, "KalmanForceEstimator")
        if order not in (1, 2):
            raise ConfigError(f"KalmanForceEstimator: order = {order!r} is not allowed (one of 1, 2)")
        self.order = int(order)
        self.q = self._positive(q, "q", zero=True)
        self.r = self._positive(r, "r")
        if not (_is_number(p0_rate) and math.isfinite(p0_rate) and p0_rate > 0):
            raise ConfigError(f"KalmanForceEstimator: p0_rate = {p0_rate!r} is out of range (0, inf)")
        self.p0_rate = float(p0_rate)
        self.force, self.rate = np.zeros(n), np.zeros(n)
        self.gain = np.zeros((n, self.order))
        self.P = np.zeros((n, self.order, self.order))
        self.reset()

    def _positive(self, v, key, zero=False):
        """A number > 0 (>= 0 when ``zero``) or one per DOF -> (n,) (:func:`marths.keys.per_item`)."""
        return per_item(v, self.n, f"KalmanForceEstimator: {key}", self.dofs.names, lo=0.0, lo_open=not zero,
                        one_list=True)

    def reset(self) -> None:
        self.force[:] = 0.0
        self.rate[:] = 0.0
        self.gain[:] = 0.0
        self.P[:] = 0.0
        self._started = False

    def step(self, z, out=None) -> np.ndarray:
        """One load-cell reading z (n,) -> the force estimate (written into ``out`` when given)."""
        z = np.asarray(z, float)
        dt, q, r = self.dt, self.q, self.r
        if not self._started:
            self.force[:] = z
            self.rate[:] = 0.0
            self.P[:, 0, 0] = r
            if self.order == 2:
                self.P[:, 1, 1] = self.p0_rate
            self.gain[:, 0] = 1.0
            self._started = True
        elif self.order == 1:
            p = self.P[:, 0, 0] + q
            k = p / (p + r)
            f_new = self.force + k * (z - self.force)
            self.rate[:] = (f_new - self.force) / dt
            self.force[:] = f_new
            self.P[:, 0, 0] = (1.0 - k) * p
            self.gain[:, 0] = k
        else:
            P = self.P
            p11, p12, p22 = P[:, 0, 0], P[:, 0, 1], P[:, 1, 1]
            # predict
            m11 = p11 + 2.0 * dt * p12 + dt * dt * p22
            m12 = p12 + dt * p22
            m22 = p22 + q
            f = self.force + dt * self.rate
            s = m11 + r
            k1, k2 = m11 / s, m12 / s
            innov = z - f
            self.force[:] = f + k1 * innov
            self.rate[:] = self.rate + k2 * innov
            P[:, 0, 0] = (1.0 - k1) * m11
            P[:, 0, 1] = P[:, 1, 0] = (1.0 - k1) * m12
            P[:, 1, 1] = m22 - k2 * m12
            self.gain[:, 0], self.gain[:, 1] = k1, k2
        if out is None:
            return self.force.copy()
        out[:] = self.force
        return out

