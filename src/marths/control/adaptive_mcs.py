"""``mcs``: minimal controller synthesis with a reference model (Lim et al. 2007), thesis eqs. (2.91)-(2.94).

The common rules of the adaptive compensators are in the notes of :mod:`marths.control.adaptive`.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .adaptive_base import INF, _Adaptive, dof_key, limits_key


MCS_KEYS = {
    "a_m": dof_key(40.0, "pole of the reference model G_m(s) = b_m/(s + a_m) (2.91), rad/s (1/a_m: its lag)", 0.0,
                   INF, lo_open=True),
    "b_m": dof_key(None, "gain of the reference model, rad/s (default a_m: unit DC gain)", 0.0, INF, lo_open=True,
                   optional=True),
    "alpha": dof_key(1.0, "integral adaptive weight alpha of (2.93)-(2.94), 1/(units^2 s)", 0.0, INF),
    "beta": dof_key(0.0, "proportional adaptive weight beta of (2.93)-(2.94), 1/units^2", 0.0, INF),
    "k_ff0": dof_key(1.0, "initial feedforward gain K_ff(0) (dimensionless)", -1e6, 1e6),
    "k_fb0": dof_key(0.0, "initial feedback gain K_fb(0) (dimensionless)", -1e6, 1e6),
    "k_ff_limits": limits_key([0.0, 10.0], "bounds of the feedforward gain K_ff (its integral is held inside: "
                              "anti-windup)", -1e6, 1e6),
    "k_fb_limits": limits_key([0.0, 10.0], "bounds of the feedback gain K_fb (its integral is held inside); a "
                              "negative K_fb is positive feedback, unstable once |K_fb| times the plant gain exceeds 1",
                              -1e6, 1e6),
}


class MCS(_Adaptive):
    """Minimal controller synthesis with a reference model (Lim et al. 2007), thesis eqs. (2.91)-(2.94).

    Per DOF, with e = r - y::

        u_k  = K_ff,k r_f,k + K_fb,k e_k,             r_f = (s + a_m)/b_m r = (r' + a_m r)/b_m        (2.92)
        K_ff,k = K_ff(0) + beta e_k r_f,k + I_ff,k,   I_ff,k = I_ff,k-1 + alpha dt e_k r_f,k            (2.93)
        K_fb,k = K_fb(0) + beta e_k y_k   + I_fb,k,   I_fb,k = I_fb,k-1 + alpha dt e_k y_k              (2.94)

    r' is the backward difference (r_k - r_{k-1})/dt; the integrals are rectangle sums at dt (including sample k).
    The r'(t) of (2.93) is taken as the feedforward signal r_f, the signal the gain K_ff multiplies (the MCS rule:
    each gain adapts with the error times the signal it weights); (2.94) adapts K_fb with e y as printed. With a
    plant equal to the reference model times a static gain g (and K_fb small), e = 0 needs K_ff = 1/g, the point
    where the adaptation stops. The gains and their integrals are held inside ``k_ff_limits`` / ``k_fb_limits``
    (the integral is clipped so that K(0) + I stays inside: no wind-up). Both laws assume a plant of positive gain.

    Options (:data:`MCS_KEYS`): ``a_m`` (rad/s, default 40: a lag of 25 ms, about that of the benchmark actuator of
    examples/uniaxial.toml; the feedforward leads the target by about 1/a_m), ``b_m`` (rad/s, default a_m), ``alpha``
    (1/(units^2 s), default 1), ``beta`` (1/units^2, default 0), ``k_ff0`` (1), ``k_fb0`` (0), ``k_ff_limits``
    ([0, 10]), ``k_fb_limits`` ([0, 10]: a negative K_fb, which (2.94) gives when the plant overshoots, is positive
    feedback; measured: K_fb -> -10 and divergence on 30/(s + 20) with the bound at -10). The adaptation rate
    scales with the square of the signal amplitude: tune alpha and beta to the test's amplitudes.

    Attributes: ``k_ff``, ``k_fb`` (n,), the current gains; ``r_f`` the last feedforward signal.
    """

    name = "mcs"
    KEYS = MCS_KEYS

    def _configure(self):
        self.a_m = self._vec("a_m")
        self.b_m = self.a_m.copy() if self.options["b_m"] is None else self._vec("b_m")
        self.alpha_w = self._vec("alpha")
        self.beta_w = self._vec("beta")
        self.k_ff0 = self._vec("k_ff0")
        self.k_fb0 = self._vec("k_fb0")
        self.ff_lo, self.ff_hi = self._lim("k_ff_limits")
        self.fb_lo, self.fb_hi = self._lim("k_fb_limits")
        for k0, lo, hi, key in ((self.k_ff0, self.ff_lo, self.ff_hi, "k_ff"), (self.k_fb0, self.fb_lo, self.fb_hi,
                                                                                "k_fb")):
            if np.any((k0 < lo) | (k0 > hi)):
                raise ConfigError(f"{self.where}.{key}0 = {k0.tolist()} is outside {self.where}.{key}_limits")
        n = self.n
        self.k_ff, self.k_fb = np.zeros(n), np.zeros(n)
        self.i_ff, self.i_fb = np.zeros(n), np.zeros(n)
        self.r_f, self.e = np.zeros(n), np.zeros(n)
        self._r_prev = np.zeros(n)
        self._tmp = np.zeros(n)

    def reset(self) -> None:
        self.k_ff[:] = self.k_ff0
        self.k_fb[:] = self.k_fb0
        self.i_ff[:] = 0.0
        self.i_fb[:] = 0.0
        self.r_f[:] = 0.0
        self.e[:] = 0.0
        self._first = True

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        dt = self.dt
        if self._first:
            self._r_prev[:] = r
            self._first = False
        np.subtract(r, y, out=self.e)
        # r_f = (r' + a_m r) / b_m
        np.subtract(r, self._r_prev, out=self.r_f)
        self.r_f /= dt
        self.r_f += self.a_m * r
        self.r_f /= self.b_m
        e, t = self.e, self._tmp
        # K_ff
        np.multiply(e, self.r_f, out=t)
        self.i_ff += self.alpha_w * dt * t
        np.clip(self.i_ff, self.ff_lo - self.k_ff0, self.ff_hi - self.k_ff0, out=self.i_ff)
        np.clip(self.k_ff0 + self.beta_w * t + self.i_ff, self.ff_lo, self.ff_hi, out=self.k_ff)
        # K_fb
        np.multiply(e, y, out=t)
        self.i_fb += self.alpha_w * dt * t
        np.clip(self.i_fb, self.fb_lo - self.k_fb0, self.fb_hi - self.k_fb0, out=self.i_fb)
        np.clip(self.k_fb0 + self.beta_w * t + self.i_fb, self.fb_lo, self.fb_hi, out=self.k_fb)
        np.multiply(self.k_ff, self.r_f, out=t)
        t += self.k_fb * e
        u[:] = t
        self._r_prev[:] = r

