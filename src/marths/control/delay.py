"""Delay and dynamics compensators of thesis Sections 2.4.1-2.4.3 and the first adaptive ones of 2.4.4.

Every compensator here acts on each DOF of the setup independently (a diagonal compensator): target ``r`` and
measurement ``y`` in, command ``u`` written in place, all in the setup's DOFs and units. Every parameter is one
number for all DOFs or a list of one number per DOF. The run-time arithmetic is compiled with numba (loops over the
DOFs inside the kernel, no Python loop per DOF) and allocates nothing.

========================  ==========================================================================================
name (``mode``)           law
========================  ==========================================================================================
``polynomial``            Horiuchi et al. (1996) polynomial extrapolation (2.76)-(2.78): u_k = sum_i a_i r(t_k - i T_d)
``lead``                  phase lead (2.79) K(s) = (T_d s + 1)/(alpha T_d s + 1), discretized by Tustin
``inverse``               inverse of a first-order model (2.80)-(2.81), or the discrete form of Chen and Ricles
                          (2.83)-(2.84) K(z) = (alpha z - (alpha - 1))/z, alpha = 1 + T_d/dt
``adaptive-delay``        polynomial extrapolation whose delay is estimated on line: Darby et al. (2.85) or
                          Ahmadizadeh et al. (2.86)-(2.87)
``afp``                   adaptive forward prediction (2.88)-(2.90) (Wallace et al. 2005): least-squares polynomial
                          fit of the recent targets, predicted P steps ahead, times an amplitude gain k_a
========================  ==========================================================================================

Select one with ``[compensation] mode = "<name>"`` and give its options in ``[compensation.<name>]``; a bad value
raises :class:`~marths.errors.ConfigError` with one line naming ``compensation.<name>.<key>`` and the allowed range.

Start-up: ``reset()`` clears the history; the first ``step`` after it fills the history with that first target
(and measurement), i.e. the compensator starts in the steady state of a constant input, so a run that does not
start at zero gets no kick from the empty history. ``lti()`` (the LTI ones: polynomial, lead, inverse, afp) gives the
compensator as one discrete python-control StateSpace at the loop step, inputs [r; y] (y unused), outputs u, from a
zero initial state: it equals the run-time law exactly when the first target is 0 (the hybrid loop starts at rest).

The polynomial extrapolations, the inverse compensators and the AFP are FIR filters on the target: fixed taps on
r_k, r_{k-1}, ... (the shifts r(t_k - i T_d) of a delay that is not a multiple of dt are interpolated linearly
between the two neighbouring samples, which is again a fixed FIR), so each is exactly LTI and its ``taps`` (one
column per DOF, row m the weight of r_{k-m}) is what runs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..blocks import Signals
from ..keys import Key, check_options, check_value
from ..errors import ConfigError

#: largest delay (s) any option takes
MAX_DELAY_S = 1.0
_INT_TOL = 1e-9     # a shift i T_d / dt within this (relative) of an integer is that integer

DEFAULT_DELAY_S = 0.01


# ---------------------------------------------------------------------------------------------- kernels (run time)

@njit(cache=True)
def _push(buf, st, r, L):
    """Push r into the doubled ring buffer (rows p .. p + L - 1 are the newest first) and return p."""
    p = st[0] - 1
    if p < 0:
        p += L
    st[0] = p
    for j in range(r.shape[0]):
        buf[p, j] = r[j]
        buf[p + L, j] = r[j]
    return p


@njit(cache=True)
def _fir_step(buf, st, W, r, u):
    """u_j = sum_m W[m, j] r_{k-m, j} on a doubled ring buffer ``buf`` (2 L, n); ``st`` = [position, primed]."""
    L = W.shape[0]
    n = r.shape[0]
    if st[1] == 0:
        for m in range(2 * L):
            for j in range(n):
                buf[m, j] = r[j]
        st[0] = 0
        st[1] = 1
    p = _push(buf, st, r, L)
    for j in range(n):
        acc = 0.0
        for m in range(L):
            acc += W[m, j] * buf[p + m, j]
        u[j] = acc


@njit(cache=True)
def _lead_step(x, st, b0, g, a1, r, u):
    """First-order section per DOF: u = b0 r + x; x <- -a1 x + g r (g = b1 - a1 b0). Primed at steady state."""
    n = r.shape[0]
    if st[1] == 0:
        for j in range(n):
            x[j] = (1.0 - b0[j]) * r[j]
        st[1] = 1
    for j in range(n):
        uj = b0[j] * r[j] + x[j]
        x[j] = -a1[j] * x[j] + g[j] * r[j]
        u[j] = uj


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
                    tau[j] += 2.0 * c1[j] * dt * (ra - ya) / dy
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


# ------------------------------------------------------------------------------------------------------- options

def _numbers(lo, hi, lo_open=False, hi_open=False, integer=False):
    """Validator of a Key: one number (integer) in the range, or a non-empty list of them (one per DOF)."""
    probe = Key("float", 0.0, "", lo, hi, lo_open, hi_open)
    rng = probe.range_text()
    what = "an integer" if integer else "a number"

    def validate(value, full):
        vals = value if isinstance(value, (list, tuple)) else [value]
        ok = bool(vals) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
        if ok and integer:
            ok = all(float(v).is_integer() for v in vals)
        if not ok:
            raise ConfigError(f"{full} = {value!r} must be {what} in {rng} or a list of them (one per DOF)")
        vals = [int(v) if integer else float(v) for v in vals]
        for v in vals:
            if not math.isfinite(v) or (lo is not None and (v <= lo if lo_open else v < lo)) \
                    or (hi is not None and (v >= hi if hi_open else v > hi)):
                raise ConfigError(f"{full} = {value!r} is out of range {rng} (one number or one per DOF)")
        return vals if isinstance(value, (list, tuple)) else vals[0]

    return validate


def _pkey(default, doc, lo=None, hi=None, lo_open=False, hi_open=False, integer=False, optional=False) -> Key:
    """A per-DOF numeric key (one number or one per DOF)."""
    return Key("any", default, doc, lo, hi, lo_open, hi_open, optional=optional,
               validate=_numbers(lo, hi, lo_open, hi_open, integer))


def _dofs(dofs) -> Signals:
    if isinstance(dofs, Signals):
        return dofs
    if isinstance(dofs, int) and not isinstance(dofs, bool) and dofs > 0:
        return Signals.numbered("dof", dofs)
    raise ConfigError(f"dofs must be a marths.blocks.Signals or a number of DOFs > 0 (got {dofs!r})")


def _param(keys: dict, name: str, value, dofs: Signals, where: str, integer: bool = False) -> np.ndarray:
    """``value`` checked against ``keys[name]`` and broadcast to one entry per DOF."""
    full = f"{where}.{name}"
    if isinstance(value, (np.ndarray, np.generic)):
        value = value.tolist()
    value = check_value(keys[name], value, full)
    n = len(dofs)
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ConfigError(f"{full} has {len(value)} values for the {n} DOFs ({', '.join(dofs.names)}); give one "
                              "number or one per DOF")
        arr = np.array(value, dtype=np.int64 if integer else float)
    else:
        arr = np.full(n, value, dtype=np.int64 if integer else float)
    return arr


def _where(ctx, default: str) -> str:
    cfg = getattr(ctx, "config", None)
    if isinstance(cfg, dict) and isinstance(cfg.get("compensation"), dict):
        mode = cfg["compensation"].get("mode")
        if isinstance(mode, str) and mode:
            return f"compensation.{mode}"
    return f"compensation.{default}"


def _dt(dt, where) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"{where}: the loop step must be > 0 s (got {dt})")
    return dt


def _listed(a: np.ndarray):
    """A per-DOF array for an info dict: a list of Python numbers."""
    return [x.item() if hasattr(x, "item") else x for x in a]


# ----------------------------------------------------------------------------------------------- FIR compensators

def lagrange_extrapolation_coefficients(order: int) -> np.ndarray:
    """a_i of (2.76): the Lagrange extrapolation one step T_d ahead from nodes 0, -T_d, ..., -n T_d.

    a_i = (-1)^i C(n+1, i+1): order 3 gives (4, -6, 4, -1) (2.77), order 4 (5, -10, 10, -5, 1) (2.78). On a pure
    delay T_d the loop y/r = 1 - (1 - e^{-j w T_d})^{n+1}: the tracking error of a sine of amplitude A is
    A (2 sin(w T_d/2))^{n+1} ~ A (w T_d)^{n+1}.
    """
    n = int(order)
    return np.array([(-1) ** i * math.comb(n + 1, i + 1) for i in range(n + 1)], dtype=float)


def _shift(s: float) -> tuple[int, float]:
    """A shift of s samples as (whole samples, fraction), snapping to an integer within the tolerance."""
    rs = round(s)
    if abs(s - rs) <= _INT_TOL * max(1.0, abs(s)):
        return int(rs), 0.0
    m = int(math.floor(s))
    return m, s - m


def polynomial_taps(order: np.ndarray, delay_s: np.ndarray, dt: float) -> np.ndarray:
    """FIR taps (L, n) of (2.76) per DOF, the shifts r(t_k - i T_d) interpolated linearly between samples."""
    n = len(order)
    parts = []
    for j in range(n):
        a = lagrange_extrapolation_coefficients(order[j])
        w = {}
        for i, ai in enumerate(a):
            m, f = _shift(i * delay_s[j] / dt)
            w[m] = w.get(m, 0.0) + ai * (1.0 - f)
            if f > 0:
                w[m + 1] = w.get(m + 1, 0.0) + ai * f
        parts.append(w)
    L = max(max(w) for w in parts) + 1
    W = np.zeros((L, n))
    for j, w in enumerate(parts):
        for m, v in w.items():
            W[m, j] = v
    return W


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


class FIRCompensator:
    """u_k = sum_m taps[m] r_{k-m} per DOF (the measurement is unused): the base of the LTI compensators here.

    ``taps`` (L, n): row m is the weight of r_{k-m}, one column per DOF.
    """

    name = "fir"

    def __init__(self, taps: np.ndarray, dofs, dt: float):
        self.dofs = _dofs(dofs)
        self.dt = float(dt)
        W = np.ascontiguousarray(np.atleast_2d(np.asarray(taps, float)))
        if W.shape[1] != len(self.dofs):
            raise ConfigError(f"{type(self).__name__}: taps for {W.shape[1]} DOFs, the setup has {len(self.dofs)}")
        self.taps = W
        self._buf = np.zeros((2 * W.shape[0], W.shape[1]))
        self._st = np.zeros(2, np.int64)

    def reset(self) -> None:
        self._buf[:] = 0.0
        self._st[:] = 0

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        _fir_step(self._buf, self._st, self.taps, r, u)

    def frequency_response(self, f_hz) -> np.ndarray:
        """K(e^{j w dt}) of every DOF at the frequencies ``f_hz``: (len(f), n) complex."""
        w = 2 * np.pi * np.atleast_1d(np.asarray(f_hz, float))
        z = np.exp(-1j * np.outer(w * self.dt, np.arange(self.taps.shape[0])))
        return z @ self.taps

    def lti(self):
        """The FIR as a python-control StateSpace, states r_{k-1} .. r_{k-L+1} of each DOF, inputs [r; y]."""
        from .lti import named_lti

        W = self.taps
        L, n = W.shape
        N = (L - 1) * n
        A = np.zeros((N, N))
        for k in range(L - 2):
            A[(k + 1) * n:(k + 2) * n, k * n:(k + 1) * n] = np.eye(n)
        B = np.zeros((N, 2 * n))
        if N:
            B[:n, :n] = np.eye(n)
        C = np.hstack([np.diag(W[m]) for m in range(1, L)]) if L > 1 else np.zeros((n, 0))
        D = np.hstack([np.diag(W[0]), np.zeros((n, n))])
        return named_lti(A, B, C, D, self.dt, self.dofs)


POLYNOMIAL_KEYS = {
    "order": _pkey(3, "order n of the Lagrange extrapolation (2.76): 3 (2.77), 4 (2.78), also 1 (linear) or 2",
                   1, 4, integer=True),
    "delay_s": _pkey(DEFAULT_DELAY_S, "T_d, s: the actuator's pure delay that the command leads by (default 0.01 s); "
                     "a delay that is not a multiple of the loop step is interpolated linearly between samples",
                     0.0, MAX_DELAY_S),
}


class PolynomialExtrapolation(FIRCompensator):
    """Horiuchi et al. (1996) delay compensation by polynomial extrapolation, thesis (2.76)-(2.78).

    u_k = sum_{i=0}^{n} a_i r(t_k - i T_d), a_i = (-1)^i C(n+1, i+1) (:func:`lagrange_extrapolation_coefficients`):
    the target predicted T_d ahead, u_k ~ r(t_k + T_d), so that a plant y(t) = u(t - T_d) tracks y_k ~ r_k.

    Parameters (each one number or one per DOF): ``order`` n in 1..4 (default 3), ``delay_s`` T_d in s, [0, 1]
    (default 0.01). The shifts r(t_k - i T_d) are interpolated linearly between the stored samples when i T_d is not
    a multiple of ``dt``; the law is then still a fixed FIR (``taps``), so :meth:`lti` is exact for any T_d. A
    signal linear in time is extrapolated exactly for every T_d, a polynomial of degree <= n exactly when T_d is a
    multiple of dt.
    """

    name = "polynomial"

    def __init__(self, dofs, dt: float, order=3, delay_s=DEFAULT_DELAY_S, *, where: str = "compensation.polynomial"):
        dofs = _dofs(dofs)
        dt = _dt(dt, where)
        self.order = _param(POLYNOMIAL_KEYS, "order", order, dofs, where, integer=True)
        self.delay_s = _param(POLYNOMIAL_KEYS, "delay_s", delay_s, dofs, where)
        super().__init__(polynomial_taps(self.order, self.delay_s, dt), dofs, dt)

    @property
    def info(self) -> dict:
        return {"compensator": self.name, "order": _listed(self.order), "delay_s": _listed(self.delay_s),
                "delay_samples": _listed(self.delay_s / self.dt), "taps": int(self.taps.shape[0])}


INVERSE_FORMS = ("first-order", "discrete")

INVERSE_KEYS = {
    "form": Key("str", "first-order", "first-order: inverse of the model b_m/(s + a_m) (2.80)-(2.81) by backward "
                "differences; discrete: K(z) = (alpha z - (alpha - 1))/z of Chen and Ricles (2.83), alpha = 1 + T_d/dt "
                "(2.84)", choices=INVERSE_FORMS),
    "delay_s": _pkey(None, "T_d, s (default 0.01 s): alpha = 1 + T_d/dt (discrete form); the first-order model's "
                     "a_m = 1/T_d when a_m is not given", 0.0, MAX_DELAY_S, optional=True),
    "a_m": _pkey(None, "a_m, rad/s: pole of the first-order model (2.80) (default 1/T_d; first-order form only)",
                 0.0, 1e7, lo_open=True, optional=True),
    "b_m": _pkey(None, "b_m, rad/s: gain of the first-order model, DC gain b_m/a_m (default a_m, unit DC gain; "
                 "first-order form only)", 0.0, 1e7, lo_open=True, optional=True),
    "difference_order": Key("int", None, "order of the backward difference for r' (first-order form only): 1 "
                            "(default), (r_k - r_{k-1})/dt, or 2, (3 r_k - 4 r_{k-1} + r_{k-2})/(2 dt)", 1, 2,
                            optional=True),
}


class InverseCompensation(FIRCompensator):
    """Inverse compensation of a first-order actuator model (2.80)-(2.82), or its discrete form (2.83)-(2.84).

    ``form = "first-order"`` (Bonnet et al. 2007): u = (r' + a_m r)/b_m, the inverse of G_m(s) = b_m/(s + a_m), with
    r' by a backward difference of order ``difference_order`` (1: (r_k - r_{k-1})/dt, 2: (3 r_k - 4 r_{k-1} +
    r_{k-2})/(2 dt)). Defaults a_m = 1/T_d and b_m = a_m (a unit-DC-gain lag with time constant T_d).

    ``form = "discrete"`` (Chen and Ricles 2009): K(z) = (alpha z - (alpha - 1))/z, alpha = 1 + T_d/dt (2.84), i.e.
    u_k = r_k + (T_d/dt)(r_k - r_{k-1}), the target extrapolated T_d ahead along its last slope. It is the
    first-order form with a_m = b_m = 1/T_d and difference order 1. alpha need not be an integer.

    Parameters (each one number or one per DOF): ``delay_s`` T_d in s, [0, 1] (default 0.01), ``a_m``, ``b_m`` in
    rad/s (> 0).
    """

    name = "inverse"

    def __init__(self, dofs, dt: float, form: str = "first-order", delay_s=None, a_m=None, b_m=None,
                 difference_order: int | None = None, *, where: str = "compensation.inverse"):
        dofs = _dofs(dofs)
        dt = _dt(dt, where)
        form = check_value(INVERSE_KEYS["form"], form, f"{where}.form")
        difference_order = check_value(INVERSE_KEYS["difference_order"], difference_order,
                                       f"{where}.difference_order")
        self.form = form
        if form == "discrete":
            for k, v in (("a_m", a_m), ("b_m", b_m)):
                if v is not None:
                    raise ConfigError(f"{where}.{k} applies to form = 'first-order' only (form = 'discrete' takes "
                                      "delay_s)")
            if difference_order is not None:
                raise ConfigError(f"{where}.difference_order applies to form = 'first-order' only")
            self.delay_s = _param(INVERSE_KEYS, "delay_s", DEFAULT_DELAY_S if delay_s is None else delay_s, dofs,
                                  where)
            self.alpha = 1.0 + self.delay_s / dt
            taps = np.vstack([self.alpha, -(self.alpha - 1.0)])
            self.a_m = self.b_m = None
        else:
            if a_m is not None and delay_s is not None:
                raise ConfigError(f"{where}.delay_s and {where}.a_m both set the model's pole; give one")
            if a_m is None:
                d = _param(INVERSE_KEYS, "delay_s", DEFAULT_DELAY_S if delay_s is None else delay_s, dofs, where)
                if np.any(d <= 0):
                    raise ConfigError(f"{where}.delay_s = 0 gives a_m = 1/T_d = inf; the first-order form needs "
                                      "delay_s in (0, 1] or a_m")
                self.a_m = 1.0 / d
            else:
                self.a_m = _param(INVERSE_KEYS, "a_m", a_m, dofs, where)
            self.b_m = self.a_m.copy() if b_m is None else _param(INVERSE_KEYS, "b_m", b_m, dofs, where)
            self.delay_s = 1.0 / self.a_m
            self.alpha = None
            difference_order = 1 if difference_order is None else int(difference_order)
            self.difference_order = difference_order
            diff = (np.array([1.0, -1.0]) if difference_order == 1 else np.array([1.5, -2.0, 0.5])) / dt
            taps = diff[:, None] / self.b_m[None, :]
            taps[0] += self.a_m / self.b_m
        super().__init__(taps, dofs, dt)

    @property
    def info(self) -> dict:
        out = {"compensator": self.name, "form": self.form, "taps": int(self.taps.shape[0]),
               "dc_gain": _listed(self.taps.sum(axis=0))}
        if self.form == "discrete":
            out.update(delay_s=_listed(self.delay_s), alpha=_listed(self.alpha))
        else:
            out.update(a_m=_listed(self.a_m), b_m=_listed(self.b_m), difference_order=self.difference_order)
        return out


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


# ------------------------------------------------------------------------------------------------------ phase lead

LEAD_KEYS = {
    "delay_s": _pkey(DEFAULT_DELAY_S, "T_d, s: the delay the lead compensates, K(s) = (T_d s + 1)/(alpha T_d s + 1) "
                     "(default 0.01 s)", 0.0, MAX_DELAY_S, lo_open=True),
    "alpha": _pkey(0.1, "alpha: phase-lead constant, 0 < alpha < 1; maximum lead arcsin((1 - alpha)/(1 + alpha)) "
                   "at w = 1/(T_d sqrt(alpha))", 0.0, 1.0, lo_open=True, hi_open=True),
}


class PhaseLead:
    """Phase-lead compensation (Zhao et al. 2003; Jung et al. 2007), thesis (2.79), on the target of every DOF.

    K(s) = (T_d s + 1)/(alpha T_d s + 1), 0 < alpha < 1, discretized by Tustin without prewarping
    (s = (2/dt)(z - 1)/(z + 1)): K(z) = (b0 + b1 z^-1)/(1 + a1 z^-1) with c = 2/dt,
    b0 = (T_d c + 1)/(alpha T_d c + 1), b1 = (1 - T_d c)/(alpha T_d c + 1), a1 = (1 - alpha T_d c)/(alpha T_d c + 1).
    The largest phase lead is arcsin((1 - alpha)/(1 + alpha)) (54.9 deg at alpha = 0.1) at w = 1/(T_d sqrt(alpha));
    Tustin keeps that maximum and moves it to (2/dt) atan(w dt/2). The DC gain is 1, the gain at high frequency
    1/alpha.

    Parameters (each one number or one per DOF): ``delay_s`` T_d in s, (0, 1] (default 0.01), ``alpha`` in (0, 1)
    (default 0.1).
    """

    name = "lead"

    def __init__(self, dofs, dt: float, delay_s=DEFAULT_DELAY_S, alpha=0.1, *, where: str = "compensation.lead"):
        self.dofs = _dofs(dofs)
        self.dt = _dt(dt, where)
        self.delay_s = _param(LEAD_KEYS, "delay_s", delay_s, self.dofs, where)
        self.alpha = _param(LEAD_KEYS, "alpha", alpha, self.dofs, where)
        c = 2.0 / self.dt
        T = self.delay_s
        den = self.alpha * T * c + 1.0
        self.b0 = (T * c + 1.0) / den
        self.b1 = (1.0 - T * c) / den
        self.a1 = (1.0 - self.alpha * T * c) / den
        self._g = self.b1 - self.a1 * self.b0
        n = len(self.dofs)
        self._x = np.zeros(n)
        self._st = np.zeros(2, np.int64)

    def reset(self) -> None:
        self._x[:] = 0.0
        self._st[:] = 0

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        _lead_step(self._x, self._st, self.b0, self._g, self.a1, r, u)

    def frequency_response(self, f_hz) -> np.ndarray:
        """K(e^{j w dt}) of every DOF at the frequencies ``f_hz``: (len(f), n) complex."""
        zi = np.exp(-1j * 2 * np.pi * np.atleast_1d(np.asarray(f_hz, float)) * self.dt)[:, None]
        return (self.b0 + self.b1 * zi) / (1.0 + self.a1 * zi)

    def lti(self):
        """One state per DOF: u = x + b0 r, x <- -a1 x + (b1 - a1 b0) r (python-control StateSpace, inputs [r; y])."""
        from .lti import named_lti

        n = len(self.dofs)
        A = np.diag(-self.a1)
        B = np.hstack([np.diag(self._g), np.zeros((n, n))])
        C = np.eye(n)
        D = np.hstack([np.diag(self.b0), np.zeros((n, n))])
        return named_lti(A, B, C, D, self.dt, self.dofs)

    @property
    def info(self) -> dict:
        phi = np.degrees(np.arcsin((1 - self.alpha) / (1 + self.alpha)))
        with np.errstate(divide="ignore"):
            wm = 1.0 / (self.delay_s * np.sqrt(self.alpha))
        return {"compensator": self.name, "delay_s": _listed(self.delay_s), "alpha": _listed(self.alpha),
                "b0": _listed(self.b0), "b1": _listed(self.b1), "a1": _listed(self.a1),
                "max_lead_deg": _listed(phi), "max_lead_hz": _listed(wm / (2 * np.pi))}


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
    points, a target at rest) or dominated by noise.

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


# --------------------------------------------------------------------------------------------------- factories

def _opts(keys, options, ctx, default):
    where = _where(ctx, default)
    return where, check_options(keys, dict(options or {}), where)


def polynomial_factory(options: dict, ctx):
    """Registry factory of :class:`PolynomialExtrapolation` (:data:`POLYNOMIAL_KEYS`); returns (compensator, info)."""
    where, o = _opts(POLYNOMIAL_KEYS, options, ctx, "polynomial")
    comp = PolynomialExtrapolation(ctx.setup.dofs, ctx.dt, o["order"], o["delay_s"], where=where)
    return comp, comp.info


def lead_factory(options: dict, ctx):
    """Registry factory of :class:`PhaseLead` (:data:`LEAD_KEYS`); returns (compensator, info)."""
    where, o = _opts(LEAD_KEYS, options, ctx, "lead")
    comp = PhaseLead(ctx.setup.dofs, ctx.dt, o["delay_s"], o["alpha"], where=where)
    return comp, comp.info


def inverse_factory(options: dict, ctx):
    """Registry factory of :class:`InverseCompensation` (:data:`INVERSE_KEYS`); returns (compensator, info)."""
    where, o = _opts(INVERSE_KEYS, options, ctx, "inverse")
    comp = InverseCompensation(ctx.setup.dofs, ctx.dt, o["form"], o["delay_s"], o["a_m"], o["b_m"],
                               o["difference_order"], where=where)
    return comp, comp.info


def adaptive_delay_factory(options: dict, ctx):
    """Registry factory of :class:`AdaptiveDelayCompensation` (:data:`ADAPTIVE_DELAY_KEYS`)."""
    where, o = _opts(ADAPTIVE_DELAY_KEYS, options, ctx, "adaptive-delay")
    comp = AdaptiveDelayCompensation(ctx.setup.dofs, ctx.dt, o["estimator"], o["order"], o["delay_s"],
                                     o["max_delay_s"], o["c_p"], o["c_v"], o["learning_gain"], o["min_change"],
                                     where=where)
    return comp, comp.info


def afp_factory(options: dict, ctx):
    """Registry factory of :class:`AdaptiveForwardPrediction` (:data:`AFP_KEYS`); returns (compensator, info)."""
    where, o = _opts(AFP_KEYS, options, ctx, "afp")
    comp = AdaptiveForwardPrediction(ctx.setup.dofs, ctx.dt, o["order"], o["points"], o["steps"], o["delay_s"],
                                     o["k_a"], where=where)
    return comp, comp.info


#: name -> (factory, option keys, one-line description)
COMPENSATORS = {
    "polynomial": (polynomial_factory, POLYNOMIAL_KEYS,
                   "polynomial extrapolation of the target T_d ahead (Horiuchi et al. 1996), thesis (2.76)-(2.78)"),
    "lead": (lead_factory, LEAD_KEYS, "phase lead (T_d s + 1)/(alpha T_d s + 1) on the target, Tustin, thesis (2.79)"),
    "inverse": (inverse_factory, INVERSE_KEYS,
                "inverse of a first-order actuator model (2.80)-(2.81) or Chen-Ricles K(z) (2.83)-(2.84)"),
    "adaptive-delay": (adaptive_delay_factory, ADAPTIVE_DELAY_KEYS,
                       "polynomial extrapolation with an on-line delay estimate: Darby (2.85) or Ahmadizadeh "
                       "(2.86)-(2.87)"),
    "afp": (afp_factory, AFP_KEYS,
            "adaptive forward prediction: least-squares polynomial fit P steps ahead times k_a (Wallace et al. "
            "2005), thesis (2.88)-(2.90)"),
}


def register_all(register) -> None:
    """Register every compensator of :data:`COMPENSATORS`: ``register("compensator", name, factory, keys=, doc=)``."""
    for name, (factory, keys, doc) in COMPENSATORS.items():
        register("compensator", name, factory, keys=keys, doc=doc)
