"""The adaptive delay compensators of thesis Section 2.4.4 (first half): adaptive delay and adaptive forward prediction.

``adaptive-delay`` (:class:`AdaptiveDelayCompensation`): the polynomial extrapolation (2.76) with its delay estimated
on line, Darby et al. (2.85) or Ahmadizadeh et al. (2.86)-(2.87), stepped by a numba kernel; ``afp``
(:class:`AdaptiveForwardPrediction`, Wallace et al. 2005, (2.88)-(2.90)): a least-squares polynomial fit of the
recent targets predicted P steps ahead, a fixed FIR (:class:`marths.control.delay_fixed.FIRCompensator`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..keys import Key, check_value
from ..errors import ConfigError
from .delay_fixed import FIRCompensator, _push, lagrange_extrapolation_coefficients
from .delay_options import DEFAULT_DELAY_S, MAX_DELAY_S, _dofs, _dt, _listed, _param, _pkey


@njit(cache=True)
def _adaptive_step(buf, st, coef, nterms, tau, tmax, dt, est, c1, c2, c3, rh, yh, r, y, u):
    """Delay update (est 0: Darby (2.85), 1: Ahmadizadeh (2.86)-(2.87)), then the extrapolation with tau.

    ``rh``, ``yh`` (2, n): r_{k-1}, r_{k-2} and y_{k-1}, y_{k-2}. ``c1, c2, c3``: C_p, C_v, - (Darby) or G, -, the
    smallest |y_k - y_{k-2}| that updates (Ahmadizadeh). ``buf`` (2 L, n) doubled ring buffer of the targets.
    """
    L = buf.shape[0] // 2
    n = r.shape[0]
    if st[1] == 0:
        for m in range(2 * L):
            for j in range(n):
                buf[m, j] = r[j]
        for j in range(n):
            rh[0, j] = r[j]
            rh[1, j] = r[j]
            yh[0, j] = y[j]
            yh[1, j] = y[j]
        st[0] = 0
        st[1] = 1
    else:
        for j in range(n):
            if est == 0:
                v = (r[j] - rh[0, j]) / dt
                tau[j] += c1[j] * math.tanh(c2[j] * v) * (rh[0, j] - yh[0, j])
            else:
                dy = y[j] - yh[1, j]
                if abs(dy) > c3[j]:
                    ra = (r[j] + rh[0, j] + rh[1, j]) / 3.0
                    ya = (y[j] + yh[0, j] + yh[1, j]) / 3.0
                    e = 2.0 * dt * (ra - ya) / dy      # the delay error, s: no larger than the largest delay
                    # the update sees its own effect D = tau/dt samples later: x(k+1) = x(k) - G x(k-D) is
                    # stable while G < 2 sin(pi/(2(2D+1))); the gain is kept within half of that
                    g = math.sin(math.pi / (2.0 * (2.0 * tau[j] / dt + 1.0)))
                    tau[j] += (c1[j] if c1[j] < g else g) * e
            if not tau[j] >= 0.0:          # also catches NaN
                tau[j] = 0.0
            elif tau[j] > tmax[j]:
                tau[j] = tmax[j]
        for j in range(n):
            rh[1, j] = rh[0, j]
            rh[0, j] = r[j]
            yh[1, j] = yh[0, j]
            yh[0, j] = y[j]
    p = _push(buf, st, r, L)
    for j in range(n):
        acc = 0.0
        step = tau[j] / dt
        for i in range(nterms[j]):
            s = i * step
            m = int(s)
            if m > L - 2:
                m = L - 2
            f = s - m
            acc += coef[i, j] * ((1.0 - f) * buf[p + m, j] + f * buf[p + m + 1, j])
        u[j] = acc


def afp_taps(order: np.ndarray, points: np.ndarray, steps: np.ndarray, k_a: np.ndarray) -> np.ndarray:
    """FIR taps (L, n) of the AFP (2.88)-(2.90): k_a x_P (X^T X)^-1 X^T over the last ``points`` samples.

    X has rows [1, t_i, ..., t_i^N] at t_i = -i dt (i = 0 .. points-1), x_P = [1, P dt, ..., (P dt)^N]; computed on
    the time axis scaled to [-1, 0] (the same projection, well conditioned).
    """
    n = len(order)
    L = int(np.max(points))
    W = np.zeros((L, n))
    for j in range(n):
        p, N = int(points[j]), int(order[j])
        scale = max(p - 1, 1)
        t = -np.arange(p) / scale
        X = np.vander(t, N + 1, increasing=True)
        xp = (steps[j] / scale) ** np.arange(N + 1)
        W[:p, j] = k_a[j] * (xp @ np.linalg.pinv(X))
    return W


AFP_KEYS = {
    "order": _pkey(2, "N: order of the least-squares polynomial fit (2.89)-(2.90)", 0, 4, integer=True),
    "points": _pkey(4, "number of recent target samples fitted, r_k .. r_{k-n} (the thesis' n + 1; at least "
                    "order + 1)", 1, 64, integer=True),
    "steps": _pkey(None, "P: samples predicted forward, need not be an integer (default delay_s/dt)", 0.0, 1e4,
                   optional=True),
    "delay_s": _pkey(None, "the prediction horizon in s instead of steps, P = delay_s/dt (default 0.01 s when "
                     "steps is not given)", 0.0, MAX_DELAY_S, optional=True),
    "k_a": _pkey(1.0, "k_a: amplitude gain on the prediction (2.88)", 0.0, 10.0, lo_open=True),
}


class AdaptiveForwardPrediction(FIRCompensator):
    """Adaptive forward prediction (AFP) of Wallace et al. (2005), thesis (2.88)-(2.90).

    At each step a polynomial of order N is fitted by least squares to the last ``points`` targets r_k .. r_{k-n}
    against time, and evaluated P steps ahead: u_k = k_a x_P theta_k, theta_k = (X^T X)^-1 X^T [r_k .. r_{k-n}],
    X rows [1, t_i, .., t_i^N] at t_i = -i dt, x_P = [1, P dt, .., (P dt)^N]. ("Adaptive": theta is refitted every
    step; P and k_a are fixed parameters here -- Wallace et al. also adapt them from the tracking error, which this
    class does not.)

    Reading of (2.89)-(2.90): the printed X_k has powers of the targets r_{k-i}, and (2.89) multiplies X_P by the
    projection without naming the data it acts on. Taken literally, a fit with regressors 1, r, r^2 has nothing to
    fit (r is regressed on functions of itself) and X_P = [1, P dt, ..] (powers of time) could not be its
    evaluation point. The consistent reading, and Wallace et al.'s, is a fit of r against time: X_k has powers of
    the sample times t_{k-i} (relative to t_k) and theta = (X^T X)^-1 X^T r, so that x_P theta is the fitted
    polynomial at t_k + P dt. That is what is implemented. Since the projection depends on the times only, the
    weights are constant: u_k is a fixed FIR of the targets (``taps``), computed once, exact as LTI (:meth:`lti`),
    and a target that is a polynomial of degree <= N is predicted exactly (times k_a).

    Parameters (each one number or one per DOF): ``order`` N in 0..4 (default 2), ``points`` n + 1 in
    [N + 1, 64] (default 4: n = 3, N = 2 as in the thesis), ``steps`` P >= 0 (default delay_s/dt), ``delay_s``
    (s, default 0.01 when steps is not given; give one of the two), ``k_a`` in (0, 10] (default 1).
    """

    name = "afp"

    def __init__(self, dofs, dt: float, order=2, points=4, steps=None, delay_s=None, k_a=1.0, *,
                 where: str = "compensation.afp"):
        dofs = _dofs(dofs)
        dt = _dt(dt, where)
        self.order = _param(AFP_KEYS, "order", order, dofs, where, integer=True)
        self.points = _param(AFP_KEYS, "points", points, dofs, where, integer=True)
        bad = np.nonzero(self.points < self.order + 1)[0]
        if len(bad):
            j = bad[0]
            raise ConfigError(f"{where}.points = {int(self.points[j])} is too few for order {int(self.order[j])} "
                              f"(DOF {dofs.names[j]}): need points >= order + 1")
        if steps is not None and delay_s is not None:
            raise ConfigError(f"{where}.steps and {where}.delay_s both set the prediction horizon; give one")
        if steps is None:
            self.delay_s = _param(AFP_KEYS, "delay_s", DEFAULT_DELAY_S if delay_s is None else delay_s, dofs, where)
            self.steps = self.delay_s / dt
        else:
            self.steps = _param(AFP_KEYS, "steps", steps, dofs, where)
            self.delay_s = self.steps * dt
        self.k_a = _param(AFP_KEYS, "k_a", k_a, dofs, where)
        super().__init__(afp_taps(self.order, self.points, self.steps, self.k_a), dofs, dt)

    @property
    def info(self) -> dict:
        return {"compensator": self.name, "order": _listed(self.order), "points": _listed(self.points),
                "steps": _listed(self.steps), "delay_s": _listed(self.delay_s), "k_a": _listed(self.k_a),
                "taps": int(self.taps.shape[0])}


# ------------------------------------------------------------------------------------------------ adaptive delay

ESTIMATORS = ("darby", "ahmadizadeh")

ADAPTIVE_DELAY_KEYS = {
    "estimator": Key("str", "ahmadizadeh", "on-line delay estimator: darby (2.85) or ahmadizadeh (2.86)-(2.87)",
                     choices=ESTIMATORS),
    "order": _pkey(3, "order n of the polynomial extrapolation (2.76) with the estimated delay", 1, 4,
                   integer=True),
    "delay_s": _pkey(0.0, "initial delay estimate tau_0, s (default 0: starts uncompensated)", 0.0, MAX_DELAY_S),
    "max_delay_s": _pkey(0.05, "the estimate is clamped to [0, max_delay_s], s (default 0.05 s)", 0.0, MAX_DELAY_S,
                         lo_open=True),
    "c_p": _pkey(None, "C_p, s per DOF unit (darby): adaptation gain on the error r_{k-1} - y_{k-1} (default 1e-4)",
                 0.0, 1.0, optional=True),
    "c_v": _pkey(None, "C_v, s per DOF unit (darby): scale of the velocity in tanh(C_v r') (default 1)", 0.0, 1e6,
                 lo_open=True, optional=True),
    "learning_gain": _pkey(None, "G (ahmadizadeh): learning gain of (2.86) (default 0.1)", 0.0, 1.0, lo_open=True,
                           optional=True),
    "min_change": _pkey(None, "ahmadizadeh: the estimate is not updated while |y_k - y_{k-2}| <= min_change, DOF "
                        "units (default 0.01; set it above the noise of y_k - y_{k-2})", 0.0, 1e6, optional=True),
}

_ESTIMATOR_KEYS = {"darby": ("c_p", "c_v"), "ahmadizadeh": ("learning_gain", "min_change")}
_ESTIMATOR_DEFAULTS = {"c_p": 1e-4, "c_v": 1.0, "learning_gain": 0.1, "min_change": 0.01}


class AdaptiveDelayCompensation:
    """Polynomial extrapolation (2.76) with its delay estimated on line, thesis (2.85)-(2.87); per DOF.

    Each step first updates the estimate tau (one per DOF), clamps it to [0, max_delay_s], then commands
    u_k = sum_i a_i r(t_k - i tau_k) (Lagrange coefficients of :class:`PolynomialExtrapolation`, the shifts
    interpolated linearly between stored targets). The current estimate is :attr:`delay_estimate` (s, one per DOF,
    updated in place).

    ``estimator = "darby"`` (Darby et al. 2002), (2.85):
    tau_k = tau_{k-1} + C_p tanh[C_v (r_k - r_{k-1})/dt] (r_{k-1} - y_{k-1}). Near convergence the error is
    r - y ~ r' (T - tau), so each step moves tau by about C_p |r'| (T - tau) while |C_v r'| >> 1: the time constant is
    ~ 1/(C_p |r'|) samples (C_p = 1e-4 s/mm at a mean |r'| of 40 mm/s: 250 samples, 0.25 s at 1 kHz). The gains
    act per step and carry the DOF's units (C_p and C_v in s per DOF unit).

    ``estimator = "ahmadizadeh"`` (Ahmadizadeh et al. 2008), (2.86)-(2.87):
    tau_k = tau_{k-1} + 2 G dt (r_avg_k - y_avg_k)/(y_k - y_{k-2}), averages over the last three samples. Since
    (y_k - y_{k-2})/(2 dt) ~ y', the step is G times the delay error (r - y)/y': unit-free, G = 0.1 by default.
    The update is skipped while |y_k - y_{k-2}| <= ``min_change`` (DOF units), where the quotient is ~0/0 (turning
    points, a target at rest) or dominated by noise. The update sees its own effect D = tau/dt samples later, so the
    estimate follows x(k+1) = x(k) - G x(k-D), stable while G < 2 sin(pi/(2(2D+1))): the gain used is
    min(G, sin(pi/(2(2D+1)))), half that bound (0.042 at the Chapter 7 actuators' 18 ms, where the thesis's G = 0.1
    made the estimate run to 44 ms and the commands past the actuators' 350 mm/s within 2.4 s).

    Parameters (each one number or one per DOF, the estimator's gains only with that estimator): ``order`` 1..4
    (default 3), ``delay_s`` the initial estimate (s, default 0), ``max_delay_s`` (s, (0, 1], default 0.05),
    ``c_p`` (default 1e-4), ``c_v`` (default 1), ``learning_gain`` G (default 0.1), ``min_change`` (default 0.01).
    Not LTI: no ``lti()``.
    """

    name = "adaptive-delay"

    def __init__(self, dofs, dt: float, estimator: str = "ahmadizadeh", order=3, delay_s=0.0, max_delay_s=0.05,
                 c_p=None, c_v=None, learning_gain=None, min_change=None, *,
                 where: str = "compensation.adaptive-delay"):
        self.dofs = _dofs(dofs)
        self.dt = _dt(dt, where)
        K = ADAPTIVE_DELAY_KEYS
        self.estimator = check_value(K["estimator"], estimator, f"{where}.estimator")
        given = {"c_p": c_p, "c_v": c_v, "learning_gain": learning_gain, "min_change": min_change}
        for est, names in _ESTIMATOR_KEYS.items():
            if est != self.estimator:
                for k in names:
                    if given[k] is not None:
                        raise ConfigError(f"{where}.{k} applies to estimator = '{est}' only (estimator = "
                                          f"'{self.estimator}' takes {', '.join(_ESTIMATOR_KEYS[self.estimator])})")
        self.order = _param(K, "order", order, self.dofs, where, integer=True)
        self.initial_delay_s = _param(K, "delay_s", delay_s, self.dofs, where)
        self.max_delay_s = _param(K, "max_delay_s", max_delay_s, self.dofs, where)
        bad = np.nonzero(self.initial_delay_s > self.max_delay_s)[0]
        if len(bad):
            j = bad[0]
            raise ConfigError(f"{where}.delay_s = {self.initial_delay_s[j]:g} s is above max_delay_s = "
                              f"{self.max_delay_s[j]:g} s (DOF {self.dofs.names[j]}); need 0 <= delay_s <= "
                              "max_delay_s")
        self.params = {k: _param(K, k, _ESTIMATOR_DEFAULTS[k] if given[k] is None else given[k], self.dofs, where)
                       for k in _ESTIMATOR_KEYS[self.estimator]}
        n = len(self.dofs)
        zero = np.zeros(n)
        if self.estimator == "darby":
            self._c = (self.params["c_p"], self.params["c_v"], zero)
            self._est = 0
        else:
            self._c = (self.params["learning_gain"], zero, self.params["min_change"])
            self._est = 1
        self._coef = np.zeros((5, n))
        for j in range(n):
            self._coef[:self.order[j] + 1, j] = lagrange_extrapolation_coefficients(self.order[j])
        self._nterms = (self.order + 1).astype(np.int64)
        L = int(math.ceil(float(np.max(self.order * self.max_delay_s)) / self.dt * (1 + 1e-12))) + 2
        self._buf = np.zeros((2 * L, n))
        self._st = np.zeros(2, np.int64)
        self._rh = np.zeros((2, n))
        self._yh = np.zeros((2, n))
        #: the current delay estimate tau_k, s, one per DOF (updated in place each step)
        self.delay_estimate = self.initial_delay_s.copy()

    def reset(self) -> None:
        self._buf[:] = 0.0
        self._st[:] = 0
        self._rh[:] = 0.0
        self._yh[:] = 0.0
        self.delay_estimate[:] = self.initial_delay_s

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        _adaptive_step(self._buf, self._st, self._coef, self._nterms, self.delay_estimate, self.max_delay_s,
                       self.dt, self._est, self._c[0], self._c[1], self._c[2], self._rh, self._yh, r, y, u)

    @property
    def info(self) -> dict:
        return {"compensator": self.name, "estimator": self.estimator, "order": _listed(self.order),
                "initial_delay_s": _listed(self.initial_delay_s), "max_delay_s": _listed(self.max_delay_s),
                **{k: _listed(v) for k, v in self.params.items()}}

