"""``ats``: adaptive time series compensation (Chae et al. 2013), thesis eqs. (2.97)-(2.99).

The common rules of the adaptive compensators are in the notes of :mod:`marths.control.adaptive`.
"""

from __future__ import annotations

import numpy as np

from ..keys import Key
from ..errors import ConfigError
from .adaptive_base import INF, _Adaptive, dof_key, limits_key


ATS_KEYS = {
    "q": Key("int", 500, "number of past samples in the least-squares window of (2.99)", 10, 10**7),
    "a0": dof_key(1.0, "initial a0 (dimensionless)", -1e6, 1e6),
    "a1": dof_key(0.0, "initial a1, s", -1e6, 1e6),
    "a2": dof_key(0.0, "initial a2, s^2", -1e6, 1e6),
    "a0_limits": limits_key([0.2, 5.0], "bounds of a0 (an estimate outside is clipped)", -1e6, 1e6),
    "a1_limits": limits_key([-0.1, 0.1], "bounds of a1, s", -1e6, 1e6),
    "a2_limits": limits_key([-0.01, 0.01], "bounds of a2, s^2", -1e6, 1e6),
    "ridge": Key("float", 1e-6, "Tikhonov weight pulling the estimate toward the current A, relative to the "
                 "Jacobi-scaled normal matrix (unit diagonal)", 0.0, 1.0),
    "max_cond": Key("float", 1e8, "the update is frozen while the condition number of the Jacobi-scaled normal "
                    "matrix exceeds this (collinear regressors, e.g. one sine)", 1.0, INF, lo_open=True),
    "min_rms": dof_key(1e-3, "the update is frozen while the RMS of the measured y over the window is below this, "
                       "units", 0.0, INF),
    "update_every": Key("int", 1, "solve the least squares every this many samples (the sums are updated every "
                        "sample)", 1, 10**6),
    "smoothing_s": dof_key(0.05, "time constant of the first-order lag from the least-squares estimate to the "
                           "coefficients applied (0: applied at once), s", 0.0, 60.0),
    "filter_hz": dof_key(20.0, "corner of the low-pass applied alike to the measured y and to the commands u before "
                         "the regression (two first-order sections; 0: none, the literal method), Hz", 0.0, INF),
}


class AdaptiveTimeSeries(_Adaptive):
    """Adaptive time series compensation (Chae et al. 2013), thesis eqs. (2.97)-(2.99).

    Per DOF::

        u_k = a0 r_k + a1 r'_k + a2 r''_k,  r'_k = (r_k - r_{k-1})/dt,  r''_k = (r_k - 2 r_{k-1} + r_{k-2})/dt^2
                                                                                                 (2.97)-(2.98)
        A = (X_m^T X_m)^-1 X_m^T U_c                                                             (2.99)

    Which regression: X_m holds the MEASURED responses (y, y', y'' by the same backward differences) of the last q
    samples and U_c the COMMANDS u sent at the same samples, as in Chae et al. 2013: the fit u ~ a0 y + a1 y' + a2 y''
    is the inverse model of the plant (the command that produced the measured motion), which is what (2.97) applies
    to the target. The thesis prints U_c as the "observed targets" r; regressing r on y fits the closed loop, whose
    best fit tends to [1, 0, 0] as tracking improves whatever the plant, and carries no information on the command
    needed. For a pure delay of d samples (y_k = u_{k-d}) the fit tends to the Taylor inverse of the delay in
    backward differences, z^d = (1 - nabla)^-d = 1 + d nabla + d(d+1)/2 nabla^2 + ..., i.e. a0 = 1, a1 = T_d,
    a2 = T_d^2/2 + T_d dt/2 (T_d = d dt).

    Row k pairs (y_k, y'_k, y''_k) with u_k (the command computed at the same step: see the module notes); the
    normal sums over the last q rows are updated every sample (newest added, oldest subtracted; recomputed exactly
    every q samples). Well-posedness: with D = sqrt(diag(X^T X)) and M = D^-1 X^T X D^-1 (unit diagonal), the new
    estimate solves (M + rho I) D A = D^-1 X^T U + rho D A_old (``ridge`` = rho pulls toward the current estimate in
    the directions the data do not determine); the update is frozen (A kept) while the window is not full, while the
    RMS of y over the window is below ``min_rms`` (quiet signals), while cond(M) > ``max_cond`` (collinear
    regressors: y, y', y'' of one sine span only two dimensions) or when the solution is not finite. The estimate is
    clipped to ``a0_limits``, ``a1_limits``, ``a2_limits``.

    Sensor noise enters y' and y'' amplified by ~ sqrt(2)/dt and sqrt(6)/dt^2 (errors in the regressors): the
    estimates of a1 and a2 are biased toward zero at fast sampling with a noisy sensor (and a0 moves to make up).
    ``filter_hz`` > 0 passes y and u alike through the same discrete low-pass (two first-order sections, each
    x += b (v - x), b = 1 - exp(-2 pi f dt)) before the regression: a filter applied to both sides leaves the
    relation between them (the inverse model) as it is and removes the noise above f from the differences.

    Applying a new estimate at once steps the command (the change of A times the target's derivatives); the step
    reaches y a delay later and its differences dominate the window (a self-sustained bias of the closed loop,
    measured: a0 off by 1 % in a noise-free test). The coefficients applied therefore follow the least-squares
    estimate ``A_ls`` through a first-order lag of time constant ``smoothing_s``.

    Options (:data:`ATS_KEYS`): ``q`` (500 samples), ``a0``, ``a1``, ``a2`` (initial A, default [1, 0, 0]; s, s^2),
    ``a0_limits`` ([0.2, 5]), ``a1_limits`` ([-0.1, 0.1] s), ``a2_limits`` ([-0.01, 0.01] s^2), ``ridge`` (1e-6),
    ``max_cond`` (1e8), ``min_rms`` (1e-3 units), ``update_every`` (1), ``smoothing_s`` (0.05 s), ``filter_hz``
    (20 Hz; 0: off, the literal method, which the sensor noise of examples/uniaxial.toml at 4096 Hz makes worse than
    no compensation).

    Attributes: ``A`` (n, 3) the current (applied) [a0, a1, a2] of every DOF, ``A_ls`` the least-squares estimate
    (with the ``a0``, ``a1``, ``a2`` views of ``A``); ``frozen`` (n,) whether the last update was
    frozen; ``cond`` (n,) the last condition number.
    """

    name = "ats"
    KEYS = ATS_KEYS

    def _configure(self):
        o, n = self.options, self.n
        self.q = int(o["q"])
        self.A0 = np.column_stack([self._vec("a0"), self._vec("a1"), self._vec("a2")])
        self.lo = np.column_stack([self._lim(k)[0] for k in ("a0_limits", "a1_limits", "a2_limits")])
        self.hi = np.column_stack([self._lim(k)[1] for k in ("a0_limits", "a1_limits", "a2_limits")])
        if np.any((self.A0 < self.lo) | (self.A0 > self.hi)):
            raise ConfigError(f"{self.where}: the initial a0, a1, a2 are outside a0_limits, a1_limits, a2_limits")
        self.ridge = float(o["ridge"])
        self.max_cond = float(o["max_cond"])
        self.min_ms = self._vec("min_rms") ** 2
        self.every = int(o["update_every"])
        sm = self._vec("smoothing_s")
        self._blend = np.where(sm > 0, np.minimum(1.0, self.dt / np.where(sm > 0, sm, 1.0)), 1.0)[:, None]
        self.A = np.zeros((n, 3))
        self.A_ls = np.zeros((n, 3))
        self.frozen = np.ones(n, dtype=bool)
        self.cond = np.full(n, np.inf)
        self._X = np.zeros((self.q, n, 3))
        self._U = np.zeros((self.q, n))
        self._XtX = np.zeros((n, 3, 3))
        self._XtU = np.zeros((n, 3))
        self._rh = np.zeros((3, n))       # r_k, r_k-1, r_k-2 (row 0 newest after the shift)
        self._yh = np.zeros((3, n))
        self._x = np.zeros((n, 3))
        self._d = np.zeros((n, 3))
        self._eye = np.eye(3)
        fc = self._vec("filter_hz")
        self._fb = np.where(fc > 0, -np.expm1(-2.0 * np.pi * fc * self.dt), 1.0)   # 1 where off (pass through)
        self._fy = np.zeros((2, n))
        self._fu = np.zeros((2, n))
        self._uk = np.zeros(n)

    @property
    def a0(self):
        return self.A[:, 0]

    @property
    def a1(self):
        return self.A[:, 1]

    @property
    def a2(self):
        return self.A[:, 2]

    def reset(self) -> None:
        self.A[:] = self.A0
        self.A_ls[:] = self.A0
        self.frozen[:] = True
        self.cond[:] = np.inf
        self._X[:] = 0.0
        self._U[:] = 0.0
        self._XtX[:] = 0.0
        self._XtU[:] = 0.0
        self._rows = 0     # rows added since reset
        self._k = 0
        self._first = True

    def _derivs(self, h, v, out):
        """Shift v into the history h and write [v, v', v''] (backward differences) into out (n, 3)."""
        h[2] = h[1]
        h[1] = h[0]
        h[0] = v
        dt = self.dt
        out[:, 0] = h[0]
        out[:, 1] = (h[0] - h[1]) / dt
        out[:, 2] = (h[0] - 2.0 * h[1] + h[2]) / (dt * dt)

    def _filter(self, f, v):
        """Two first-order low-pass sections (state f (2, n)) on v; returns the output (pass-through when off)."""
        f[0] += self._fb * (v - f[0])
        f[1] += self._fb * (f[0] - f[1])
        return f[1]

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        first = self._first
        if first:
            self._rh[:] = r
            self._fy[:] = y
            self._first = False
        self._derivs(self._rh, r, self._d)
        uk = self._uk
        uk[:] = np.einsum("ij,ij->i", self.A, self._d)
        u[:] = uk
        yf = self._filter(self._fy, y)
        if first:
            self._yh[:] = yf
            self._fu[:] = uk
        uf = self._filter(self._fu, uk)
        self._derivs(self._yh, yf, self._x)
        # the newest row (y_k, y'_k, y''_k) -> u_k replaces the oldest of the window
        j = self._rows % self.q
        x, old = self._x, self._X[j]
        self._XtX += x[:, :, None] * x[:, None, :] - old[:, :, None] * old[:, None, :]
        self._XtU += x * uf[:, None] - old * self._U[j][:, None]
        old[:] = x
        self._U[j] = uf
        self._rows += 1
        if j == self.q - 1:  # exact sums once per window
            self._XtX[:] = np.einsum("kni,knj->nij", self._X, self._X)
            self._XtU[:] = np.einsum("kni,kn->ni", self._X, self._U)
        self._k += 1
        if self._rows >= self.q and self._k % self.every == 0:
            self._update()
        self.A += self._blend * (self.A_ls - self.A)

    def _update(self):
        XtX, XtU = self._XtX, self._XtU
        diag = np.einsum("nii->ni", XtX)
        good = np.all(diag > 0, axis=1) & (diag[:, 0] / self.q >= self.min_ms)
        d = np.sqrt(np.where(diag > 0, diag, 1.0))
        M = XtX / (d[:, :, None] * d[:, None, :])
        ev = np.linalg.eigvalsh(M)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.cond[:] = np.where(ev[:, 0] > 0, ev[:, -1] / ev[:, 0], np.inf)
        good &= self.cond <= self.max_cond
        if not np.any(good):
            self.frozen[:] = True
            return
        rhs = XtU / d + self.ridge * d * self.A_ls
        At = np.linalg.solve(M + self.ridge * self._eye, rhs[:, :, None])[:, :, 0] / d
        good &= np.all(np.isfinite(At), axis=1)
        np.clip(At, self.lo, self.hi, out=At)
        self.A_ls[good] = At[good]
        self.frozen[:] = ~good

