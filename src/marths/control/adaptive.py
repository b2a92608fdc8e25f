"""Adaptive compensators of thesis Section 2.4.4 (second half) and the force corrections of Section 2.5.

Four run-time compensators, each selectable by name (``[compensation] mode = "<name>"``, options in
``[compensation.<name>]``):

* ``mcs`` -- :class:`MCS`, minimal controller synthesis (Lim et al. 2007), eqs. (2.91)-(2.94);
* ``adaptive-inverse`` -- :class:`AdaptiveInverse`, adaptive inverse compensation (Chen and Ricles 2010),
  eqs. (2.95)-(2.96), with the tracking indicator of Mercan and Ricles (2009);
* ``ats`` -- :class:`AdaptiveTimeSeries`, adaptive time series (Chae et al. 2013), eqs. (2.97)-(2.99);
* ``self-tuning-ff`` -- :class:`SelfTuningFeedforward`, self-tuning model-based feedforward (Chen et al. 2015),
  eqs. (2.101)-(2.103), with parameter projection onto the Routh-Hurwitz region.

Two library classes for the coupling force (not wired into the loop): :class:`ForceCorrection` (eq. 2.107 with a
tangent stiffness estimated online by recursive least squares) and :class:`KalmanForceEstimator` (a Kalman filter
per DOF estimating the restoring force and its rate from noisy load-cell readings).

Common rules of the compensators
--------------------------------
* Signals are in the setup's DOF units ("units" below: mm or rad for the built-in setups); times in s.
* Every numeric option is one number for all DOFs or a list with one value per DOF; a ``*_limits`` option is one
  pair ``[low, high]`` for all DOFs or a list of pairs, one per DOF. A bad value raises
  :class:`marths.errors.ConfigError` with one line naming ``compensation.<name>.<key>`` and the allowed range.
* Every DOF adapts independently (diagonal compensators); the arithmetic is numpy, vectorized over the DOFs, on
  arrays allocated at construction (the least-squares solve of ``ats`` allocates small temporaries).
* ``reset()`` restores the initial parameters and clears every history. The loop starts at rest: at the first step
  after ``reset()`` the histories of the backward differences are filled with the first sample (no derivative
  spike from a first target that is not zero).
* The current adapted parameters are attributes (``k_ff``, ``k_fb``; ``alpha``, ``delta_alpha``, ``ti``; ``A``;
  ``theta``), arrays with one entry (or one row) per DOF, updated in place.
* In the loop, ``step(r, y, u)`` at sample k gets the target r_k and the measurement y_k, which responds to the
  commands up to u_{k-1}. The identification laws (``ats``, ``self-tuning-ff``) pair u_k with y_k, so the inverse
  model they identify includes the loop's own sample of delay (and the half sample of the zero-order hold): this
  is the delay the command must lead for y_k to follow r_k.

The constructors take ``(dt, dofs, *, where=None, **options)``: ``dt`` the loop step (s), ``dofs`` the setup's DOFs
(:class:`marths.blocks.Signals`, or a number n for ``dof1 ... dofn``), ``where`` the option table named in
messages (default ``compensation.<name>``) and the options of the compensator's key table (``MCS_KEYS``, ...).
"""

from __future__ import annotations

import math

import numpy as np

from ..blocks import Signals
from ..keys import Key, check_options
from ..errors import ConfigError
from .compensators import backward_derivatives
from .delay import _where

INF = math.inf


# ----------------------------------------------------------------------------------------------- option helpers
def _range_text(lo, hi, lo_open=False, hi_open=False) -> str:
    return Key("float", 0.0, "", lo, hi, lo_open, hi_open).range_text()


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _in(v: float, lo, hi, lo_open, hi_open) -> bool:
    if not math.isfinite(v):
        return False
    if lo is not None and (v <= lo if lo_open else v < lo):
        return False
    if hi is not None and hi != INF and (v >= hi if hi_open else v > hi):
        return False
    return True


def dof_key(default, doc: str, lo=None, hi=None, lo_open=False, hi_open=False, optional=False) -> Key:
    """A key holding one number for all DOFs or a list of numbers, one per DOF, each in the range."""
    rng = _range_text(lo, hi, lo_open, hi_open)

    def validate(value, full):
        vals = value if isinstance(value, (list, tuple)) else [value]
        if not vals or not all(_is_number(v) for v in vals):
            raise ConfigError(f"{full} = {value!r} must be a number in {rng} or a list of them, one per DOF")
        for v in vals:
            if not _in(float(v), lo, hi, lo_open, hi_open):
                raise ConfigError(f"{full} = {float(v):g} is out of range {rng}")
        return [float(v) for v in vals] if isinstance(value, (list, tuple)) else float(value)

    return Key("any", default, doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, optional=optional,
               validate=validate)


def limits_key(default, doc: str, lo=None, hi=None) -> Key:
    """A key holding one pair [low, high] (low < high, both in the range) or a list of pairs, one per DOF."""
    rng = _range_text(lo, hi)

    def validate(value, full):
        pairs = value if (isinstance(value, (list, tuple)) and value
                          and all(isinstance(p, (list, tuple)) for p in value)) else [value]
        for p in pairs:
            if (not isinstance(p, (list, tuple)) or len(p) != 2 or not all(_is_number(v) for v in p)):
                raise ConfigError(f"{full} = {value!r} must be a pair [low, high] in {rng} or a list of pairs, "
                                  "one per DOF")
            a, b = float(p[0]), float(p[1])
            if not (_in(a, lo, hi, False, False) and _in(b, lo, hi, False, False) and a < b):
                raise ConfigError(f"{full} = [{a:g}, {b:g}] is out of range (need low < high, both in {rng})")
        out = [[float(p[0]), float(p[1])] for p in pairs]
        return out if pairs is value else out[0]

    return Key("any", default, doc, lo=lo, hi=hi, validate=validate)


def _per_dof(value, n: int, full: str, dofs: Signals) -> np.ndarray:
    """One number or one per DOF -> array (n,)."""
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ConfigError(f"{full} has {len(value)} entries for the {n} DOFs ({', '.join(dofs.names)}); give one "
                              "number or one per DOF")
        return np.array(value, dtype=float)
    return np.full(n, float(value))


def _per_dof_limits(value, n: int, full: str, dofs: Signals):
    """One pair or one pair per DOF -> (low (n,), high (n,))."""
    if value and isinstance(value[0], (list, tuple)):
        if len(value) != n:
            raise ConfigError(f"{full} has {len(value)} pairs for the {n} DOFs ({', '.join(dofs.names)}); give one "
                              "pair or one per DOF")
        arr = np.array(value, dtype=float)
    else:
        arr = np.tile(np.array(value, dtype=float), (n, 1))
    return arr[:, 0].copy(), arr[:, 1].copy()


def _signals(dofs, where: str) -> Signals:
    if isinstance(dofs, Signals):
        return dofs
    if isinstance(dofs, int) and not isinstance(dofs, bool) and dofs >= 1:
        return Signals.numbered("dof", dofs)
    raise ConfigError(f"{where}: dofs must be a marths.blocks.Signals or a number of DOFs >= 1 (got {dofs!r})")


def _check_dt(dt, where: str) -> float:
    if not _is_number(dt) or not math.isfinite(dt) or dt <= 0:
        raise ConfigError(f"{where}: the loop step dt must be a number > 0 s (got {dt!r})")
    return float(dt)




class _Adaptive:
    """Shared construction: options validated against ``KEYS``, per-DOF arrays, ``info()``."""

    name = ""
    KEYS: dict = {}

    def __init__(self, dt, dofs=1, *, where: str | None = None, **options):
        self.where = where or f"compensation.{self.name}"
        self.options = check_options(self.KEYS, dict(options), self.where)
        self.dt = _check_dt(dt, self.where)
        self.dofs = _signals(dofs, self.where)
        self.n = len(self.dofs)
        self._configure()
        self.reset()

    def _vec(self, key: str) -> np.ndarray:
        return _per_dof(self.options[key], self.n, f"{self.where}.{key}", self.dofs)

    def _lim(self, key: str):
        return _per_dof_limits(self.options[key], self.n, f"{self.where}.{key}", self.dofs)

    def _configure(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def info(self) -> dict:
        """What the record says of the compensator: its name, loop step, DOFs and options."""
        return {"compensator": self.name, "dt": self.dt, "dofs": list(self.dofs.names),
                "options": {k: v for k, v in self.options.items()}}


# -------------------------------------------------------------------------------------------------------- MCS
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


# ----------------------------------------------------------------------------------------------- adaptive inverse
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


# ------------------------------------------------------------------------------------------------------------ ATS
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


# ------------------------------------------------------------------------------------------- force corrections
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
        arr = np.atleast_1d(np.asarray(v, float))
        if arr.shape not in ((1,), (self.n,)) or not np.all(np.isfinite(arr)) or \
                not np.all(arr >= 0 if zero else arr > 0):
            raise ConfigError(f"KalmanForceEstimator: {key} = {v!r} must be a number in "
                              f"{'[0' if zero else '(0'}, inf) or one per DOF ({self.n})")
        return np.broadcast_to(arr, (self.n,)).copy()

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


# ------------------------------------------------------------------------------------------------------ registry
def _factory(cls):
    def factory(options: dict, ctx):
        comp = cls(ctx.dt, ctx.setup.dofs, where=_where(ctx, cls.name), **dict(options or {}))
        return comp, comp.info()

    factory.__name__ = f"{cls.__name__.lower()}_factory"
    factory.__qualname__ = factory.__name__
    factory.__doc__ = f"Registry factory of :class:`{cls.__name__}` (options: the keys of its table)."
    return factory


mcs_factory = _factory(MCS)
adaptive_inverse_factory = _factory(AdaptiveInverse)
ats_factory = _factory(AdaptiveTimeSeries)
self_tuning_ff_factory = _factory(SelfTuningFeedforward)

#: name -> (factory, keys, one-line description) of the adaptive compensators
COMPENSATORS = {
    "mcs": (mcs_factory, MCS_KEYS, "minimal controller synthesis with a reference model (2.91)-(2.94), Lim et al."),
    "adaptive-inverse": (adaptive_inverse_factory, AI_KEYS,
                         "adaptive inverse compensation (2.95)-(2.96), Chen and Ricles, with an SSP tracking "
                         "indicator"),
    "ats": (ats_factory, ATS_KEYS, "adaptive time series (2.97)-(2.99), Chae et al.: least-squares inverse model"),
    "self-tuning-ff": (self_tuning_ff_factory, STFF_KEYS,
                       "self-tuning model-based feedforward (2.101)-(2.103), Chen et al., Routh projection"),
}


def register_all(register) -> None:
    """Register every adaptive compensator: ``register("compensator", name, factory, keys=KEYS, doc=doc)``."""
    for name, (factory, keys, doc) in COMPENSATORS.items():
        register("compensator", name, factory, keys=keys, doc=doc)
