"""The fixed delay compensators of thesis Sections 2.4.1-2.4.3: polynomial extrapolation, phase lead, inverse.

``polynomial`` (:class:`PolynomialExtrapolation`, Horiuchi et al. 1996, (2.76)-(2.78)) and ``inverse``
(:class:`InverseCompensation`, (2.80)-(2.84)) are FIR filters on the target (:class:`FIRCompensator`, also the base
of the AFP of :mod:`marths.control.delay_adaptive`); ``lead`` (:class:`PhaseLead`, (2.79)) is one first-order
section per DOF. The run-time kernels are compiled with numba and allocate nothing. The module notes of
:mod:`marths.control.delay` hold the common rules (start-up, ``lti()``, ``taps``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..keys import Key, check_value
from ..errors import ConfigError
from .delay_options import _INT_TOL, DEFAULT_DELAY_S, MAX_DELAY_S, _dofs, _dt, _listed, _param, _pkey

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
        from .lti_compensator import named_lti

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
        from .lti_compensator import named_lti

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

