"""``self-tuning-ff``: self-tuning model-based feedforward (Chen et al. 2015), thesis eqs. (2.101)-(2.103), with
parameter projection onto the Routh-Hurwitz region.

The common rules of the adaptive compensators are in the notes of :mod:`marths.control.adaptive`.
"""

from __future__ import annotations

import math

import numpy as np

from ..keys import Key
from ..errors import ConfigError
from .adaptive_base import INF, _Adaptive, _is_number, dof_key, limits_key
from .compensators import backward_derivatives


# ----------------------------------------------------------------------------------------- self-tuning feedforward
def _theta0(value, full):
    rows = value if (isinstance(value, list) and value and all(isinstance(v, list) for v in value)) else [value]
    for row in rows:
        if not isinstance(row, list) or len(row) != 4 or not all(_is_number(v) and math.isfinite(v) for v in row):
            raise ConfigError(f"{full} = {value!r} must be [a3, a2, a1, a0] (s^3, s^2, s, 1) or a list of them, "
                              "one per DOF")
        if min(row[:3]) < 0 or row[3] <= 0 or row[2] * row[1] < row[0] * row[3]:
            raise ConfigError(f"{full} = {row!r} is outside the Routh region (need a3, a2, a1 >= 0, a0 > 0, "
                              "a2 a1 >= a3 a0)")
    return [[float(v) for v in r] for r in rows] if rows is value else [float(v) for v in value]


STFF_KEYS = {
    "theta0": Key("any", [0.0, 0.0, 0.0, 1.0], "initial [a3, a2, a1, a0] of K_ff(s) = a3 s^3 + a2 s^2 + a1 s + a0 "
                  "(s^3, s^2, s, 1), or one such list per DOF (default the identity)", validate=_theta0),
    "gamma": dof_key(200.0, "adaptive gain: Gamma = gamma diag(tau^6, tau^4, tau^2, 1) on [a3, a2, a1, a0] "
                     "(gamma on the coefficients scaled by tau = 1/(2 pi filter_hz)), 1/s", 0.0, INF),
    "alpha": dof_key(1.0, "normalization m_s^2 = 1 + alpha w^T w (w scaled by tau), 1/units^2", 0.0, INF,
                     lo_open=True),
    "filter_hz": dof_key(5.0, "corner of the regressor filter 1/(tau s + 1)^3 and the time scale tau, Hz", 0.0,
                         INF, lo_open=True),
    "regressor": Key("str", "filtered", "w and z: filtered (u and y through 1/(tau s + 1)^3, derivatives from the "
                     "filter's states) or differences (backward differences of y, z = u)",
                     choices=("filtered", "differences")),
    "a0_limits": limits_key([0.2, 5.0], "bounds of a0 (projection)", 0.0, 1e6),
    "routh_margin": dof_key(0.01, "a3 a0 <= (1 - routh_margin) a2 a1 (projection)", 0.0, 1.0, hi_open=True),
}


class SelfTuningFeedforward(_Adaptive):
    """Self-tuning model-based feedforward (Chen et al. 2015), thesis eqs. (2.101)-(2.103).

    Per DOF::

        u_k = a3 r'''_k + a2 r''_k + a1 r'_k + a0 r_k,  K_ff(s) = a3 s^3 + a2 s^2 + a1 s + a0         (2.101)
        theta' = Gamma eps w,  eps = (z - theta^T w)/m_s^2,  m_s^2 = 1 + alpha w^T w                    (2.102-3)

    with theta = [a3, a2, a1, a0] and the derivatives of the target by the second-order backward differences of
    thesis eqs. (6.14)-(6.16) (:func:`marths.control.compensators.backward_derivatives`).

    Estimation (the "known signals" z and w): the inverse model maps the measured motion to the command that caused
    it, u = K_ff(s) y. With ``regressor = "filtered"`` (default) both sides pass through the same stable filter
    1/Lambda(s), Lambda = (tau s + 1)^3, tau = 1/(2 pi filter_hz) (the standard parametric model of normalized
    gradient laws, Ioannou and Sun), so that no measurement is differentiated::

        z = u/Lambda,   w = [s^3, s^2, s, 1] y/Lambda

    the derivatives coming from the states of the filter (discretized exactly by the zero-order hold, u and y as
    staircases alike; the s^3 term uses y_k, the right limit at t_k). With ``regressor = "differences"``: z = u_k and
    w = [y''', y'', y', y] by the same backward differences of the measured y (noise amplified ~ 1/dt^3).

    Scaling: the law runs on the coefficients scaled by the time scale tau, theta~ = [a3/tau^3, a2/tau^2, a1/tau,
    a0], w~ = [tau^3 w3, tau^2 w2, tau w1, w0], with Gamma~ = gamma I: in the coefficients, Gamma = gamma diag(tau^6,
    tau^4, tau^2, 1); m_s^2 = 1 + alpha w~^T w~. Discretized by forward Euler: theta~ += dt gamma eps w~. Row k
    pairs u_k (computed first, with the current theta) with y_k (module notes); the updated theta acts from k+1.

    Projection (Routh-Hurwitz): K_ff(s) (the inverse of the plant model) must have no root in the right half plane;
    for a3 s^3 + a2 s^2 + a1 s + a0: all coefficients > 0 and a2 a1 > a3 a0. After every update, a3, a2, a1 are
    clipped at 0 and a0 to ``a0_limits`` (an exact projection onto that box for the diagonal Gamma), then a3 is
    clipped to (1 - routh_margin) a2 a1 / a0 (the projection along a3 onto the bilinear constraint). theta thus stays
    in the closed Routh region (a_i >= 0, a0 > 0, (1 - margin) a2 a1 >= a3 a0) at every step. A projection by
    freezing the whole update that would leave the set stalls at the default start, the identity [0, 0, 0, 1]:
    it lies on the boundary (a2 a1 = a3 a0 = 0) and after a small step a2 a1 is second order while a3 a0 is first
    order, so every update would be frozen; clipping a3 is the smallest change that stays inside.

    Options (:data:`STFF_KEYS`): ``theta0`` (default [0, 0, 0, 1]), ``gamma`` (200 1/s; the discrete law needs
    dt gamma < 2 alpha), ``alpha`` (1 1/units^2), ``filter_hz`` (5 Hz; about the band of the motion, so that the
    scaled regressors are of similar size), ``regressor`` ("filtered"; "differences" is the literal reading, much
    noisier and slower), ``a0_limits`` ([0.2, 5]), ``routh_margin`` (0.01).

    Attributes: ``theta`` (n, 4) the current [a3, a2, a1, a0] of every DOF; ``eps`` (n,) the last normalized error;
    ``projected`` (n,) how many updates the projection changed since reset.
    """

    name = "self-tuning-ff"
    KEYS = STFF_KEYS

    def _configure(self):
        o, n, dt = self.options, self.n, self.dt
        th = np.array(o["theta0"], dtype=float)
        if th.ndim == 1:
            th = np.tile(th, (n, 1))
        elif th.shape[0] != n:
            raise ConfigError(f"{self.where}.theta0 has {th.shape[0]} rows for the {n} DOFs "
                              f"({', '.join(self.dofs.names)}); give one [a3, a2, a1, a0] or one per DOF")
        self.theta0 = th
        self.gamma = self._vec("gamma")
        self.alpha_n = self._vec("alpha")
        bad = dt * self.gamma >= 2.0 * self.alpha_n
        if np.any(bad):
            raise ConfigError(f"{self.where}.gamma = {self.gamma[bad][0]:g} is out of range for the loop step "
                              f"(need dt gamma < 2 alpha: gamma < {2.0 * self.alpha_n[bad][0] / dt:g} 1/s)")
        self.tau = 1.0 / (2.0 * np.pi * self._vec("filter_hz"))
        self.mode = o["regressor"]
        self.a0_lo, self.a0_hi = self._lim("a0_limits")
        self.margin = self._vec("routh_margin")
        if np.any((th[:, 3] < self.a0_lo) | (th[:, 3] > self.a0_hi)):
            raise ConfigError(f"{self.where}.theta0: a0 is outside {self.where}.a0_limits")
        # scaling of the coefficients [a3, a2, a1, a0] by tau^[3, 2, 1, 0]
        self._sc = self.tau[:, None] ** np.array([3.0, 2.0, 1.0, 0.0])[None, :]
        # the filter 1/(tau s + 1)^3 on the scaled state [xi, tau xi', tau^2 xi''], exact zero-order hold
        from scipy.linalg import expm

        self._Phi = np.zeros((n, 3, 3))
        self._Gam = np.zeros((n, 3))
        Ac = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -3.0, -3.0]])
        Bc = np.array([0.0, 0.0, 1.0])
        for i in range(n):
            Maug = np.zeros((4, 4))
            Maug[:3, :3] = Ac * (dt / self.tau[i])
            Maug[:3, 3] = Bc * (dt / self.tau[i])
            E = expm(Maug)
            self._Phi[i], self._Gam[i] = E[:3, :3], E[:3, 3]
        self.theta = np.zeros((n, 4))
        self.eps = np.zeros(n)
        self.projected = np.zeros(n, dtype=np.int64)
        self._xy = np.zeros((n, 3))
        self._xu = np.zeros((n, 3))
        self._w = np.zeros((n, 4))
        self._rhist = np.zeros((5, n))
        self._yhist = np.zeros((5, n))
        self._d = np.zeros((4, n))
        self._dy = np.zeros((4, n))

    def reset(self) -> None:
        self.theta[:] = self.theta0
        self.eps[:] = 0.0
        self.projected[:] = 0
        self._xy[:] = 0.0
        self._xu[:] = 0.0
        self._first = True
        self._init_u = True

    @staticmethod
    def in_routh_region(theta: np.ndarray) -> np.ndarray:
        """Whether each row [a3, a2, a1, a0] is in the closed Routh region (a_i >= 0, a0 > 0, a2 a1 >= a3 a0)."""
        t = np.atleast_2d(theta)
        return (np.all(t[:, :3] >= 0, axis=1) & (t[:, 3] > 0) & (t[:, 2] * t[:, 1] >= t[:, 0] * t[:, 3]))

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        if self._first:
            self._rhist[:] = r
            self._yhist[:] = y
            # the filters start at rest at the first sample (their DC state)
            self._xy[:, 0] = y
            self._xy[:, 1:] = 0.0
            self._first = False
        h = self._rhist
        h[1:] = h[:-1].copy()
        h[0] = r
        backward_derivatives(h, self.dt, self._d)      # rows r, r', r'', r'''
        th = self.theta
        u[:] = th[:, 3] * self._d[0] + th[:, 2] * self._d[1] + th[:, 1] * self._d[2] + th[:, 0] * self._d[3]
        if self._init_u:  # the command filter starts at the DC state of the first command
            self._xu[:, 0] = u
            self._xu[:, 1:] = 0.0
            self._init_u = False
        w = self._w
        if self.mode == "filtered":
            xy = self._xy
            w[:, 0] = y - xy[:, 0] - 3.0 * xy[:, 1] - 3.0 * xy[:, 2]   # tau^3 s^3 y/Lambda
            w[:, 1] = xy[:, 2]                                          # tau^2 s^2 y/Lambda
            w[:, 2] = xy[:, 1]                                          # tau s y/Lambda
            w[:, 3] = xy[:, 0]                                          # y/Lambda
            z = self._xu[:, 0]
        else:
            hy = self._yhist
            hy[1:] = hy[:-1].copy()
            hy[0] = y
            backward_derivatives(hy, self.dt, self._dy)
            w[:, 0] = self._dy[3] * self._sc[:, 0]
            w[:, 1] = self._dy[2] * self._sc[:, 1]
            w[:, 2] = self._dy[1] * self._sc[:, 2]
            w[:, 3] = self._dy[0]
            z = u
        ts = th / self._sc                                    # scaled coefficients
        m2 = 1.0 + self.alpha_n * np.einsum("ij,ij->i", w, w)
        self.eps[:] = (z - np.einsum("ij,ij->i", ts, w)) / m2
        ts += (self.dt * self.gamma * self.eps)[:, None] * w
        new = ts * self._sc
        self._project(new)
        th[:] = new
        if self.mode == "filtered":  # advance the filters with y_k and u_k
            self._xy[:] = np.einsum("nij,nj->ni", self._Phi, self._xy) + self._Gam * y[:, None]
            self._xu[:] = np.einsum("nij,nj->ni", self._Phi, self._xu) + self._Gam * u[:, None]

    def _project(self, t: np.ndarray) -> None:
        before = t.copy()
        np.maximum(t[:, :3], 0.0, out=t[:, :3])
        np.clip(t[:, 3], self.a0_lo, self.a0_hi, out=t[:, 3])
        # (1 - 1e-12): the inequality holds in floating point also with routh_margin = 0
        cap = (1.0 - self.margin) * (1.0 - 1e-12) * t[:, 1] * t[:, 2] / t[:, 3]
        np.minimum(t[:, 0], cap, out=t[:, 0])
        self.projected += np.any(t != before, axis=1)

