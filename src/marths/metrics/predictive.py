"""Predictive indices of an SDOF RTHS design, thesis Section 2.6.2, eqs. (2.124)-(2.127), computed before a test.

* :func:`error_variance` -- the steady-state variance of the RTHS error under white-noise ground acceleration
  (2.124)-(2.125);
* :func:`ppi` -- Maghareh et al. (2014) predictive performance indicator (2.126), dimensionless;
* :func:`critical_delay` -- the smallest critical delay (s) of the RTHS loop and its crossing frequency (rad/s);
* :func:`psi` -- Maghareh et al. (2014) predictive stability indicator (2.127), log10 of the critical delay in ms.

The structures are (m, c, k) triples in consistent units (e.g. kg, N s/m, N/m); the actuator is a delay (s), a
python-control SISO system or both; frequencies are in rad/s, delays in s. Re-exported by
:mod:`marths.metrics.assessment`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["error_variance", "ppi", "critical_delay", "psi"]


def _partition(reference, numerical, experimental):
    P = np.array([float(a) for a in reference])
    PN = np.array([float(a) for a in numerical])
    PE = P - PN if experimental is None else np.array([float(a) for a in experimental])
    if P.shape != (3,) or PN.shape != (3,) or PE.shape != (3,):
        raise ValueError("reference, numerical and experimental are (m, c, k) triples")
    return P, PN, PE


def _actuator(actuator):
    """(num, den, tau) of G_a(s) = num(s)/den(s) e^{-s tau}: a float is a pure delay tau (s); a python-control LTI
    system (SISO) a rational model; a (system, tau) pair both."""
    if actuator is None:
        return np.array([1.0]), np.array([1.0]), 0.0
    if np.isscalar(actuator):
        tau = float(actuator)
        if tau < 0:
            raise ValueError("the actuator delay must be >= 0")
        return np.array([1.0]), np.array([1.0]), tau
    tau = 0.0
    if isinstance(actuator, (tuple, list)):
        actuator, tau = actuator
        tau = float(tau)
    import control

    tf = control.tf(actuator)
    if tf.ninputs != 1 or tf.noutputs != 1 or not tf.isctime():
        raise ValueError("the actuator model must be a continuous-time SISO system")
    num = np.trim_zeros(np.atleast_1d(np.squeeze(np.asarray(tf.num[0][0], float))), "f")
    den = np.trim_zeros(np.atleast_1d(np.squeeze(np.asarray(tf.den[0][0], float))), "f")
    return num, den, tau


def _poly_at(c, s):
    return np.polyval(c, s)


def error_variance(reference, numerical, actuator, experimental=None, S_g: float = 1.0, error: str = "reference",
                   method: str = "quad", pade_order: int = 10) -> float:
    """Steady-state variance sigma^2 of the RTHS error under white-noise ground acceleration, eqs. (2.124)-(2.125).

    Model (SDOF, Maghareh et al. 2014): reference m u'' + c u' + k u = -m g; RTHS numerical substructure
    m_N u'' + c_N u' + k_N u + f_E = -m g, f_E = (m_E s^2 + c_E s + k_E) u_m, measured u_m = G_a(s) u, with
    G_a(s) = N_a(s)/D_a(s) e^{-s tau}. With P(s) = m s^2 + c s + k (and P_N, P_E alike):

    * ``error="tracking"``: e = u - u_m, H_eg = -m (1 - G_a) / (P_N + P_E G_a) -- the actuator tracking error;
    * ``error="reference"`` (default): e = u - u_ref, the RTHS response against the reference structure's,
      H_eg = -m P_E (1 - G_a) / ((P_N + P_E G_a) P) = (P_E/P) x the tracking one. This is the PPI error: it is the
      one that grows with |gamma - alpha| (P_E(j w_n) ~ k (gamma - alpha)) as Section 2.6.2 states of the PPI.

    sigma^2 = (1/2 pi) int_{-inf}^{inf} |H_eg(jw)|^2 S_g dw, S_g the two-sided PSD of g in this (1/2 pi) convention
    (units of acceleration^2 s / rad). ``method="quad"``: the integral over w >= 0 (doubled) by adaptive
    quadrature, for a pure delay or a rational model with delay; ``method="h2"``: S_g ||H_eg||_2^2 from
    python-control's H2 norm (Lyapunov), the delay replaced by its Pade approximant of ``pade_order``.
    Returns inf when the RTHS loop is unstable (tau >= the critical delay of :func:`critical_delay`, or a root of
    the delay-free loop with Re >= 0; stability switches back at larger delays are not sought).

    ``reference``, ``numerical``, ``experimental``: (m, c, k) triples (kg, N s/m, N/m or consistent units);
    experimental defaults to reference - numerical. ``actuator``: a delay tau (s), a python-control SISO system,
    or (system, tau).
    """
    P, PN, PE = _partition(reference, numerical, experimental)
    na, da, tau = _actuator(actuator)
    if error not in ("tracking", "reference"):
        raise ValueError("error must be 'tracking' or 'reference'")
    m = P[0]
    tcr, wc = critical_delay(reference, numerical, experimental, (na, da, 0.0))
    if tau > 0 and tau >= tcr:
        return float("inf")
    if tau == 0:
        char0 = np.trim_zeros(np.polyadd(np.polymul(PN, da), np.polymul(PE, na)), "f")
        if np.max(np.roots(char0).real) >= 0:
            return float("inf")
    if method == "h2":
        import control

        if tau > 0:
            pn, pd = control.pade(tau, pade_order)
            na2, da2 = np.polymul(na, pn), np.polymul(da, pd)
        else:
            na2, da2 = na, da
        num = -m * np.polysub(da2, na2)
        den = np.polyadd(np.polymul(PN, da2), np.polymul(PE, na2))
        if error == "reference":
            num, den = np.polymul(num, PE), np.polymul(den, P)
        num = np.trim_zeros(num, "f")
        den = np.trim_zeros(den, "f")
        if num.size == 0:
            return 0.0
        if len(num) >= len(den):
            return float("inf")
        return float(S_g * control.norm(control.tf(num, den), 2) ** 2)
    if method != "quad":
        raise ValueError("method must be 'quad' or 'h2'")
    from scipy import integrate

    def habs2(w):
        s = 1j * np.asarray(w, float)
        ga = _poly_at(na, s) / _poly_at(da, s) * np.exp(-s * tau)
        h = -m * (1.0 - ga) / (_poly_at(PN, s) + _poly_at(PE, s) * ga)
        if error == "reference":
            h = h * _poly_at(PE, s) / _poly_at(P, s)
        return np.abs(h) ** 2

    def h2(w):
        return float(habs2(w))

    wn = np.sqrt(P[2] / P[0])
    marks = [wn]
    if np.isfinite(wc):
        marks.append(wc)
    # the RTHS resonance moves with the delay; mark the peak of |H|^2 found on a dense scan
    grid = np.concatenate([[0.0], np.geomspace(1e-3 * wn, 1e3 * wn, 4000)])
    marks.append(grid[np.argmax(habs2(grid))])
    edges = sorted(set([0.0] + [b * f for f in marks for b in (0.5, 0.8, 0.95, 1.0, 1.05, 1.25, 2.0)]
                       + [10 * wn, 100 * wn, 1e3 * wn, 1e4 * wn]))
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        total += integrate.quad(h2, a, b, limit=500, epsabs=0.0, epsrel=1e-10)[0]
    # tail beyond 1e4 w_n: |H|^2 decays as w^-4 or faster; bound it by the last value's w^-4 extrapolation
    wl = edges[-1]
    total += h2(wl) * wl / 3.0
    return float(S_g * total / np.pi)


def ppi(reference, numerical, actuator, experimental=None, S_g: float = 1.0, error: str = "reference",
        method: str = "quad", pade_order: int = 10) -> float:
    """Predictive performance indicator of Maghareh et al. (2014), thesis eq. (2.126): PPI = w_n^3 sigma^2 / S_g,
    dimensionless.

    w_n = sqrt(k/m) of the reference (rad/s), sigma^2 the steady-state error variance under white noise of PSD S_g
    from :func:`error_variance` (same arguments; PPI does not depend on S_g). inf for an unstable RTHS loop.
    For scale: the reference structure's own displacement has w_n^3 sigma^2 / S_g = 1/(4 zeta).
    """
    P, _, _ = _partition(reference, numerical, experimental)
    wn = np.sqrt(P[2] / P[0])
    return float(wn**3 * error_variance(reference, numerical, actuator, experimental, S_g, error, method,
                                        pade_order) / S_g)


def _abs2_poly(c):
    """Coefficients (highest first, in w) of |c(jw)|^2 for real w."""
    n = len(c) - 1
    cj = np.array([c[i] * (1j) ** (n - i) for i in range(n + 1)])
    return np.real(np.polymul(cj, np.conj(cj)))


def critical_delay(reference, numerical, experimental=None, actuator_model=None):
    """Smallest critical delay tau_cr (s) of the RTHS loop and its crossing frequency w_cr (rad/s).

    Characteristic quasi-polynomial of m_N u'' + c_N u' + k_N u + (m_E u'' + c_E u' + k_E u)_measured = ground,
    with the measured displacement G(s) e^{-s tau} u (G = N_a/D_a the ``actuator_model``, default 1):

        F(s) + Q(s) e^{-s tau} = 0,   F = P_N D_a,  Q = P_E N_a,  P_N = m_N s^2 + c_N s + k_N,  P_E likewise.

    A root crosses the imaginary axis at s = jw when |F(jw)| = |Q(jw)| and e^{-j w tau} = -F(jw)/Q(jw). For the
    SDOF pure-delay case, x = w^2 solves the quadratic, in closed form,

        (m_N^2 - m_E^2) x^2 + (c_N^2 - c_E^2 - 2 k_N m_N + 2 k_E m_E) x + (k_N^2 - k_E^2) = 0;

    with a rational G the even polynomial |F(jw)|^2 - |Q(jw)|^2 is solved by its roots. For each positive crossing
    w, tau = ((-arg(-F(jw)/Q(jw))) mod 2 pi) / w, and tau_cr is the smallest over the crossings (the loop is
    assumed, and checked, stable at tau = 0: tau_cr = 0 when F + Q has a root with Re >= 0). No crossing: tau_cr =
    inf (stable for every delay), w_cr = nan. A neutral equation (deg Q = deg F, e.g. a specimen mass m_E with a
    pure delay) whose leading-coefficient ratio |q_0 / f_0| >= 1 (m_E >= m_N), or an advanced one (deg Q > deg F,
    e.g. m_N = 0), has root chains at or right of the imaginary axis for any delay: tau_cr = 0, w_cr = nan.

    ``actuator_model``: None, a python-control SISO system, or (num, den, 0) coefficient arrays. Returns
    ``(tau_cr, w_cr)``.
    """
    P, PN, PE = _partition(reference, numerical, experimental)
    if actuator_model is None:
        na, da = np.array([1.0]), np.array([1.0])
    elif isinstance(actuator_model, tuple) and len(actuator_model) == 3:
        na, da = np.asarray(actuator_model[0], float), np.asarray(actuator_model[1], float)
    else:
        na, da, t0 = _actuator(actuator_model)
        if t0:
            raise ValueError("critical_delay: the actuator model must not include a delay")
    F, Q = np.trim_zeros(np.polymul(PN, da), "f"), np.trim_zeros(np.polymul(PE, na), "f")
    if Q.size == 0:
        return float("inf"), float("nan")  # no experimental force: nothing is delayed
    if len(Q) > len(F) or (len(Q) == len(F) and abs(Q[0]) >= abs(F[0])):
        # advanced, or neutral with |q_lead / f_lead| >= 1 (e.g. m_E >= m_N for a pure delay): chains of roots
        # at or beyond the imaginary axis for any delay > 0
        return 0.0, float("nan")
    char0 = np.trim_zeros(np.polyadd(F, Q), "f")
    if len(char0) > 1 and np.max(np.roots(char0).real) >= -1e-12 * max(1.0, np.max(np.abs(np.roots(char0)))):
        return 0.0, float("nan")
    if len(na) == 1 and len(da) == 1:
        mn, cn, kn = PN
        me, ce, ke = PE * na[0] / da[0]
        a2, a1, a0 = mn**2 - me**2, cn**2 - ce**2 - 2 * kn * mn + 2 * ke * me, kn**2 - ke**2
        if a2 == 0.0:
            xs = np.array([-a0 / a1]) if a1 != 0.0 else np.array([])
        else:
            disc = a1**2 - 4 * a2 * a0
            if disc < 0:
                xs = np.array([])
            else:
                sq = np.sqrt(disc)
                q = -0.5 * (a1 + np.copysign(sq, a1))  # stable quadratic roots
                xs = np.array([q / a2, a0 / q]) if q != 0.0 else np.array([0.0])
        ws = np.sqrt(xs[xs > 0])
    else:
        d = np.trim_zeros(np.polysub(_abs2_poly(F), _abs2_poly(Q)), "f")
        if d.size == 0:
            raise ValueError("|F(jw)| = |Q(jw)| at every frequency: no isolated crossing")
        rts = np.roots(d)
        ws = np.unique(np.real(rts[(np.abs(rts.imag) <= 1e-7 * np.maximum(1.0, np.abs(rts))) & (rts.real > 0)]))
    best, wbest = float("inf"), float("nan")
    for w in ws:
        s = 1j * w
        ratio = -_poly_at(F, s) / _poly_at(Q, s)
        tau = np.mod(-np.angle(ratio), 2 * np.pi) / w
        if tau < best:
            best, wbest = float(tau), float(w)
    return best, wbest


def psi(reference, numerical, experimental=None, actuator_model=None) -> float:
    """Predictive stability indicator of Maghareh et al. (2014), thesis eq. (2.127): PSI = log10(tau_cr / 1 ms),
    tau_cr the smallest critical delay (in milliseconds) from :func:`critical_delay` (same arguments); inf when
    the loop is stable for every delay, -inf when unstable without delay."""
    tau, _ = critical_delay(reference, numerical, experimental, actuator_model)
    if tau == 0.0:
        return float("-inf")
    return float(np.log10(tau * 1e3))
