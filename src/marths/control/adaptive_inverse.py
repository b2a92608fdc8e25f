"""``adaptive-inverse``: adaptive inverse compensation (Chen and Ricles 2010), thesis eqs. (2.95)-(2.96), with the
tracking indicator of Mercan and Ricles (2009).

The common rules of the adaptive compensators are in the notes of :mod:`marths.control.adaptive`.
"""

from __future__ import annotations

import numpy as np

from ..keys import Key
from ..errors import ConfigError
from .adaptive_base import INF, _Adaptive, dof_key


AI_KEYS = {
    "delay_s": dof_key(0.0, "initial estimate of the actuator delay, s: alpha_es = 1 + delay_s/dt (2.95)", 0.0, 1.0),
    "k_p": dof_key(0.2, "proportional gain k_p of the adaptive law (2.96), per unit of TI (normalized: "
                   "dimensionless, samples per sample of lag)", 0.0, 1e6),
    "k_i": dof_key(2.0, "integral gain k_i of the adaptive law (2.96), per unit of TI and s (normalized: 1/s)",
                   0.0, 1e6),
    "window_s": dof_key(0.5, "length of the sliding window of the tracking indicator, s (at least two samples)",
                        0.0, 60.0, lo_open=True),
    "normalize": Key("bool", True, "TI in samples of lag (the window's SSP area divided by its value per sample "
                     "of lag); false: the raw enclosed area of Mercan and Ricles, units^2"),
    "min_rate": dof_key(1e-3, "below this RMS target rate over the window the indicator is 0 (no adaptation "
                        "while the target is quiet), units/s", 0.0, INF),
    "max_delay_s": dof_key(0.1, "the compensated delay alpha_es + d_alpha - 1 is held in [0, max_delay_s/dt] "
                           "samples, s", 0.0, 1.0, lo_open=True),
}


class AdaptiveInverse(_Adaptive):
    """Adaptive inverse compensation (Chen and Ricles 2010), thesis eqs. (2.95)-(2.96).

    Per DOF, with alpha_k = alpha_es + d_alpha_k::

        K(z) = (alpha z - (alpha - 1))/z:   u_k = alpha_k r_k - (alpha_k - 1) r_{k-1}                  (2.95)
        d_alpha_k = k_p TI_k + k_i I_k,     I_k = I_{k-1} + dt TI_k,   d_alpha_0 = 0                     (2.96)

    so u_k = r_k + (alpha_k - 1)(r_k - r_{k-1}): a linear extrapolation alpha_k - 1 samples ahead, the inverse of the
    first-order discrete actuator model z/(alpha z - (alpha - 1)) whose lag is about alpha - 1 samples.
    ``alpha_es = 1 + delay_s/dt``.

    Tracking indicator (Mercan and Ricles 2009, thesis 2.6.1): the area enclosed by the synchronization subspace plot
    (SSP, measured y against target r). The area swept from the origin between two samples is the triangle

        dA_k = 0.5 (r_{k-1} y_k - r_k y_{k-1})

    (Mercan and Ricles' TI = 0.5 (A - TA), with A and TA the trapezoid-rule areas under the SSP curve taken along
    each axis, 0.5 sum (y_k + y_{k-1})(r_k - r_{k-1}) and 0.5 sum (r_k + r_{k-1})(y_k - y_{k-1}), changes by -dA_k
    per sample: the same area; the sign here is chosen positive when y lags r). Over a sliding window of
    N = round(window_s/dt) samples, S_A = sum dA. With ``normalize`` (default) the indicator is in samples of lag::

        TI_k = S_A / S_D,   S_D = sum 0.5 (r_{k-1}^2 - r_k r_{k-2})

    S_D is dS_A/d(lag) at zero lag (y_k = r_k - tau (r_k - r_{k-1})). For one sine r = sin(w t) and y = M sin(w t - phi)
    both sums are exact at every sample, dA = 0.5 M sin(phi) sin(w dt) and dD = 0.5 sin^2(w dt), so
    TI = M sin(phi)/sin(w dt): the lag in samples (times the amplitude ratio) with no dependence on the window's
    phase; for several sines the cross terms average out over the window. While S_D < 0.5 N (min_rate dt)^2 (a quiet
    target) TI = 0 and the law holds. ``normalize = false`` uses TI = S_A (units^2), Mercan and Ricles' raw area.
    The sums are kept by adding the newest and subtracting the oldest term, recomputed exactly every N samples.
    alpha_k - 1 is held in [0, max_delay_s/dt] (I_k is clipped so that it holds: no wind-up).

    Options (:data:`AI_KEYS`): ``delay_s`` (s, default 0), ``k_p`` (0.2), ``k_i`` (2 1/s), ``window_s`` (0.5 s),
    ``normalize`` (true), ``min_rate`` (1e-3 units/s), ``max_delay_s`` (0.1 s).

    Attributes: ``alpha`` (n,) the current alpha_es + d_alpha, ``delta_alpha``, ``ti`` (the last indicator),
    ``alpha_es``; ``delay_samples`` = alpha - 1.
    """

    name = "adaptive-inverse"
    KEYS = AI_KEYS

    def _configure(self):
        dt = self.dt
        self.alpha_es = 1.0 + self._vec("delay_s") / dt
        self.k_p, self.k_i = self._vec("k_p"), self._vec("k_i")
        w = self._vec("window_s")
        if np.any(w != w[0]):
            raise ConfigError(f"{self.where}.window_s must be one number for all DOFs (got {w.tolist()})")
        self.N = max(2, int(round(w[0] / dt)))
        self.normalize = bool(self.options["normalize"])
        self.d_min = 0.5 * self.N * (self._vec("min_rate") * dt) ** 2
        self.hi = self._vec("max_delay_s") / dt
        if np.any(self.alpha_es - 1.0 > self.hi):
            raise ConfigError(f"{self.where}.delay_s is above {self.where}.max_delay_s")
        n = self.n
        self._dA = np.zeros((self.N, n))
        self._dD = np.zeros((self.N, n))
        self.S_A, self.S_D = np.zeros(n), np.zeros(n)
        self.ti, self.integral = np.zeros(n), np.zeros(n)
        self.delta_alpha, self.alpha = np.zeros(n), np.zeros(n)
        self._r1, self._r2, self._y1 = np.zeros(n), np.zeros(n), np.zeros(n)
        self._t = np.zeros(n)

    @property
    def delay_samples(self) -> np.ndarray:
        """The lead of the compensator, alpha - 1 samples."""
        return self.alpha - 1.0

    def reset(self) -> None:
        self._dA[:] = 0.0
        self._dD[:] = 0.0
        self.S_A[:] = 0.0
        self.S_D[:] = 0.0
        self.ti[:] = 0.0
        self.integral[:] = 0.0
        self.delta_alpha[:] = 0.0
        self.alpha[:] = self.alpha_es
        self._k = 0
        self._first = True

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        if self._first:
            self._r1[:] = r
            self._r2[:] = r
            self._y1[:] = y
            self._first = False
        j = self._k % self.N
        t = self._t
        # the newest SSP area and its value per sample of lag
        np.multiply(self._r1, y, out=t)
        t -= r * self._y1
        t *= 0.5
        self.S_A += t - self._dA[j]
        self._dA[j] = t
        np.multiply(self._r1, self._r1, out=t)
        t -= r * self._r2
        t *= 0.5
        self.S_D += t - self._dD[j]
        self._dD[j] = t
        self._k += 1
        if j == self.N - 1:  # exact sums once per window (no drift of the running sums)
            np.sum(self._dA, axis=0, out=self.S_A)
            np.sum(self._dD, axis=0, out=self.S_D)
        if self.normalize:
            live = self.S_D > self.d_min
            np.divide(self.S_A, np.where(live, self.S_D, 1.0), out=self.ti)
            self.ti[~live] = 0.0
        else:
            self.ti[:] = self.S_A
        self.integral += self.dt * self.ti
        lo, hi = 1.0 - self.alpha_es, self.hi + 1.0 - self.alpha_es   # bounds of d_alpha
        np.multiply(self.k_p, self.ti, out=t)
        t += self.k_i * self.integral
        over = (t > hi) | (t < lo)
        if np.any(over):  # hold the integral where the bound holds d_alpha (anti-windup)
            clipped = np.clip(t, lo, hi)
            ki = np.where(self.k_i > 0, self.k_i, 1.0)
            self.integral[:] = np.where(over & (self.k_i > 0), (clipped - self.k_p * self.ti) / ki, self.integral)
            t[:] = clipped
        self.delta_alpha[:] = t
        np.add(self.alpha_es, t, out=self.alpha)
        # u = alpha r - (alpha - 1) r_{k-1}
        np.subtract(r, self._r1, out=t)
        t *= self.alpha - 1.0
        t += r
        u[:] = t
        self._r2[:] = self._r1
        self._r1[:] = r
        self._y1[:] = y

