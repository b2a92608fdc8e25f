"""Explicit schemes: central difference, explicit Newmark, Newmark-Chang, Chen-Ricles CR, Kolay-Ricles KR-alpha.

All five are explicit in the displacement: call k completes equilibrium at t_k with the load p_k and the interface
force f_k measured at u_k, then u_{k+1} follows from quantities at t_k only. None of them uses the load at t_{k+1}:
``step_ground(ag, f, ag_next)`` ignores ``ag_next`` (``next_load = False``).
"""

from __future__ import annotations

import numpy as np

from ...errors import ConfigError
from .base import Integrator

__all__ = ["CentralDifference", "NewmarkExplicit", "NewmarkChang", "CR", "KRAlpha"]


class CentralDifference(Integrator):
    """Central difference method, eqs. (2.29)-(2.34).

    u_{k+1} = (M + dt/2 C)^-1 [dt^2 (p_k - L f_k - r(u_k)) + 2 M u_k - (M - dt/2 C) u_{k-1}]  (2.32)

    with r(u_k) from the law directly. Start: u_{-1} = u_0 - dt v_0 + dt^2/2 a_0 (the thesis prints (2.33)
    without the 1/2; the Taylor expansion that (2.30)-(2.31) imply has it), a_0 from equilibrium (2.34).
    After ``step``: u = u_{k+1}; v, a are v_k, a_k (2.30)-(2.31). Load: p_k only (``ag_next`` is ignored).
    """

    name = "cdm"
    describe = ("central difference (2.29-2.34): explicit, 2nd order, conditionally stable (omega dt <= 2), "
                "no numerical dissipation")

    def _build(self):
        dt = self.dt
        self.S = self.alg.inv(self.M + 0.5 * dt * self.C)
        self.u_prev = np.zeros(self.n)
        self.r = np.zeros(self.n)

    def _reset(self):
        self.u_prev[:] = 0.0

    def _state_arrays(self):
        return [self.u, self.u_prev]

    def step(self, p, f_if, p_next=None):
        dt = self.dt
        u, up, t1, t2 = self.u, self.u_prev, self._t1, self._t2
        r = self.rf.force(u, self.r)
        self.rf.commit()
        if not self._started:
            self.Minv(self._unbalanced(p, f_if, self.v, r, t1), self._a)
            up[:] = u - dt * self.v + 0.5 * dt * dt * self._a
            self._started = True
        # rhs = dt^2 (p - L f - r) + M (2 u - u_prev) + dt/2 C u_prev
        np.subtract(p, r, out=t1)
        if self.n_if:
            t1[self.idx] -= f_if
        t1 *= dt * dt
        np.multiply(u, 2.0, out=t2)
        t2 -= up
        self.Mop(t2, self._t3)
        t1 += self._t3
        self.Cop(up, t2)
        t2 *= 0.5 * dt
        t1 += t2
        self.S(t1, t2)  # u_{k+1}
        np.subtract(t2, up, out=self.v)
        self.v *= 1.0 / (2 * dt)
        np.subtract(t2, u, out=self._a)
        self._a -= u
        self._a += up
        self._a *= 1.0 / (dt * dt)
        up[:] = u
        u[:] = t2


class NewmarkExplicit(Integrator):
    """Explicit Newmark (beta = 0, eqs. 2.35-2.36; gamma = 1/2 by default).

    Call k: (M + gamma dt C) a_k = p_k - L f_k - C v~_k - r(u_k), v_k = v~_k + gamma dt a_k, then
    u_{k+1} = u_k + dt v_k + dt^2/2 a_k and v~_{k+1} = v_k + (1 - gamma) dt a_k. After ``step``: u = u_{k+1},
    v, a = v_k, a_k. Load: p_k only (``ag_next`` is ignored).
    """

    name = "newmark-explicit"
    describe = ("Newmark explicit (beta=0, gamma=1/2; 2.35-2.36): explicit, 2nd order, conditionally stable "
                "(omega dt <= 2), no numerical dissipation")
    params = {"gamma": 0.5}

    def __init__(self, model, dt, *, gamma: float = 0.5, **kw):
        self.gamma = float(gamma)
        if self.gamma < 0.5:
            raise ConfigError(f"newmark-explicit: gamma = {gamma!r} < 1/2 is unstable")
        super().__init__(model, dt, **kw)

    def _build(self):
        self.S = self.alg.inv(self.M + self.gamma * self.dt * self.C)
        self.vt = np.zeros(self.n)
        self.r = np.zeros(self.n)

    def _reset(self):
        self.vt[:] = self.v

    def _state_arrays(self):
        return [self.u, self.vt]

    def step(self, p, f_if, p_next=None):
        dt, g = self.dt, self.gamma
        u, a, t1 = self.u, self._a, self._t1
        r = self.rf.force(u, self.r)
        self.rf.commit()
        if not self._started:
            self.Minv(self._unbalanced(p, f_if, self.v, r, t1), a)
            self._started = True
        else:
            self.S(self._unbalanced(p, f_if, self.vt, r, t1), a)
            np.multiply(a, g * dt, out=self.v)
            self.v += self.vt
        # u += dt v + dt^2/2 a ; vt = v + (1-g) dt a
        np.multiply(a, 0.5 * dt, out=t1)
        t1 += self.v
        t1 *= dt
        u += t1
        np.multiply(a, (1 - g) * dt, out=self.vt)
        self.vt += self.v


class NewmarkChang(Integrator):
    """Newmark-Chang explicit method (Chang 2002), eq. (2.41).

    u_{k+1} = u_k + dt beta1 v_k + dt^2 beta2 a_k, v_{k+1} = v_k + dt/2 (a_k + a_{k+1}), equilibrium at t_{k+1},
    with beta1 = D^-1 (M + dt/2 C), beta2 = D^-1 M / 2, D = M + dt/2 C + dt^2/4 K0 (K0: initial stiffness plus
    k_exp). For a linear system its characteristic equation is that of the average acceleration method, hence
    unconditionally stable and non-dissipative. Call k: (M + dt/2 C) a_k = p_k - L f_k - C (v_{k-1} + dt/2 a_{k-1})
    - r(u_k); after ``step`` u = u_{k+1}, v, a = v_k, a_k. Load: p_k only (``ag_next`` is ignored).
    """

    name = "chang"
    describe = ("Newmark-Chang explicit (2.41): explicit, 2nd order, unconditionally stable for linear systems, "
                "no numerical dissipation")
    unconditionally_stable = True

    def _build(self):
        dt = self.dt
        self.S = self.alg.inv(self.M + 0.5 * dt * self.C)
        self.Q = self.alg.inv(self.M + 0.5 * dt * self.C + 0.25 * dt * dt * self.K0)
        self.v_prev, self.a_prev = np.zeros(self.n), np.zeros(self.n)
        self.r = np.zeros(self.n)

    def _reset(self):
        self.v_prev[:] = 0.0
        self.a_prev[:] = 0.0

    def _state_arrays(self):
        return [self.u, self.v_prev, self.a_prev]

    def step(self, p, f_if, p_next=None):
        dt = self.dt
        u, v, a, t1, t2 = self.u, self.v, self._a, self._t1, self._t2
        r = self.rf.force(u, self.r)
        self.rf.commit()
        if not self._started:
            self.Minv(self._unbalanced(p, f_if, v, r, t1), a)
            self._started = True
        else:
            np.multiply(self.a_prev, 0.5 * dt, out=t2)
            t2 += self.v_prev
            self.S(self._unbalanced(p, f_if, t2, r, t1), a)
            np.add(self.a_prev, a, out=v)
            v *= 0.5 * dt
            v += self.v_prev
        # u += Q [M (dt v + dt^2/2 a) + dt^2/2 C v]
        np.multiply(a, 0.5 * dt, out=t1)
        t1 += v
        t1 *= dt
        self.Mop(t1, t2)
        self.Cop(v, t1)
        t1 *= 0.5 * dt * dt
        t2 += t1
        self.Q(t2, t1)
        u += t1
        self.v_prev[:] = v
        self.a_prev[:] = a


class CR(Integrator):
    """Chen-Ricles explicit algorithm, eqs. (2.53)-(2.55).

    a_k from equilibrium (2.29) with the measured f_k and r(u_k); v_{k+1} = v_k + dt alpha1 a_k,
    u_{k+1} = u_k + dt v_k + dt^2 alpha2 a_k with alpha1 = alpha2 = 4 (4M + 2 dt C + dt^2 K0)^-1 M. Since
    M a_k = g_k (the unbalanced force), alpha1 a_k = (M + dt/2 C + dt^2/4 K0)^-1 g_k: one solve, no M^-1.

    (2.53)-(2.54) imply u_{k+1} = u_k + dt v_{k+1}: CR's velocity is staggered, v_k ~ u'(t_k - dt/2). Its linear
    characteristic equation is the trapezoidal rule's (second order), but starting from v_0 itself would make a
    free vibration first-order accurate; the first step therefore uses v_0 - dt/2 a_0 (nothing changes from rest).
    After ``step``: u, v = u_{k+1}, v_{k+1} (staggered); ``a`` = a_k (computed on access). Load: p_k only
    (``ag_next`` is ignored).
    """

    name = "cr"
    describe = ("Chen-Ricles CR (2.53-2.55): explicit, 2nd order, unconditionally stable for linear and "
                "softening systems, no numerical dissipation")
    unconditionally_stable = True

    def _build(self):
        dt = self.dt
        self.Q = self.alg.inv(self.M + 0.5 * dt * self.C + 0.25 * dt * dt * self.K0)
        self.g = np.zeros(self.n)
        self.r = np.zeros(self.n)
        self.w = np.zeros(self.n)

    def _reset(self):
        self.g[:] = 0.0

    def _state_arrays(self):
        return [self.u, self.v]

    @property
    def a(self):
        return self.Minv(self.g, self._a)

    def step(self, p, f_if, p_next=None):
        dt = self.dt
        u, v, w = self.u, self.v, self.w
        r = self.rf.force(u, self.r)
        self.rf.commit()
        self._unbalanced(p, f_if, v, r, self.g)
        if not self._started:  # staggered velocity: v_0 - dt/2 a_0 (see the class docstring)
            v -= (0.5 * self.dt) * self.Minv(self.g, self._t2)
            self._unbalanced(p, f_if, v, r, self.g)
        self.Q(self.g, w)
        # u += dt v + dt^2 w ; v += dt w
        t1 = self._t1
        np.multiply(v, dt, out=t1)
        u += t1
        np.multiply(w, dt * dt, out=t1)
        u += t1
        np.multiply(w, dt, out=t1)
        v += t1
        self._started = True


class KRAlpha(Integrator):
    """Kolay-Ricles KR-alpha explicit family, eqs. (2.56)-(2.66).

    Weighted equilibrium at t_k (2.56)-(2.60): M a^_k = (1 - alpha_f) g_k + alpha_f g_{k-1}, with g the unbalanced
    force p - L f - C v - r(u), a^_k = (I - alpha3) a_k + alpha3 a_{k-1} (2.57). With alpha = M + gamma dt C +
    beta dt^2 K0 (2.64), E = alpha_m M + alpha_f (gamma dt C + beta dt^2 K0) and D = alpha - E, (2.63) gives
    I - alpha3 = alpha^-1 D, hence a_k = D^-1 (alpha M^-1 rhs_k - E a_{k-1}); then v_{k+1} = v_k + dt alpha1 a_k,
    u_{k+1} = u_k + dt v_k + dt^2 (1/2 + gamma) alpha1 a_k, alpha1 = alpha^-1 M (2.61)-(2.62). Parameters (2.65)-(2.66)
    from ``rho_inf`` in [0, 1]; rho_inf = 1 is CR. As for CR the velocity is staggered, v_k ~ u'(t_k - gamma dt),
    and the first step starts from v_0 - gamma dt a_0 (second order from any initial condition).
    After ``step``: u, v = u_{k+1}, v_{k+1} (staggered); a = a_k. Load: the weighted equilibrium at t_k uses
    p_k and (through g_{k-1}) p_{k-1}, both given by then (``ag_next`` is ignored).
    """

    name = "kr-alpha"
    describe = ("Kolay-Ricles KR-alpha (2.56-2.66): explicit, 2nd order, unconditionally stable for linear and "
                "softening systems, controllable dissipation: high-frequency spectral radius rho_inf")
    unconditionally_stable = True
    params = {"rho_inf": 0.5}

    def __init__(self, model, dt, *, rho_inf: float = 0.5, **kw):
        rho = float(rho_inf)
        if not 0.0 <= rho <= 1.0:
            raise ConfigError(f"kr-alpha: rho_inf = {rho_inf!r} out of range [0, 1]")
        self.rho_inf = rho
        self.alpha_m = (2 * rho - 1) / (rho + 1)
        self.alpha_f = rho / (rho + 1)
        self.gamma = 0.5 - self.alpha_m + self.alpha_f
        self.beta = 0.25 * (1 - self.alpha_m + self.alpha_f) ** 2
        super().__init__(model, dt, **kw)

    def _build(self):
        dt, M, C, K0 = self.dt, self.M, self.C, self.K0
        am, af, g, b = self.alpha_m, self.alpha_f, self.gamma, self.beta
        N = g * dt * C + b * dt * dt * K0
        alpha = M + N
        E = am * M + af * N
        D = alpha - E
        alg = self.alg
        if self.storage == "dense":  # a_k = P1 rhs - P2 a_{k-1}, both multiplied out
            self.P1 = alg.prod(("i", D), ("m", alpha), ("i", M))
            self.P2 = alg.prod(("i", D), ("m", E))
            self.X1 = self.Dinv = None
        else:  # a_k = D^-1 (X1 rhs - E a_{k-1}), X1 = alpha M^-1 banded when M is diagonal
            self.X1 = alg.prod(("m", alpha), ("i", M))
            self.P2 = alg.mat(E)
            self.Dinv = alg.inv(D)
        self.P3 = alg.prod(("i", alpha), ("m", M))
        self.g, self.g_prev, self.a_prev = np.zeros(self.n), np.zeros(self.n), np.zeros(self.n)
        self.r, self.w = np.zeros(self.n), np.zeros(self.n)

    def _reset(self):
        self.g_prev[:] = 0.0
        self.a_prev[:] = 0.0

    def _state_arrays(self):
        return [self.u, self.v, self.a_prev, self.g_prev]

    def step(self, p, f_if, p_next=None):
        dt, af = self.dt, self.alpha_f
        u, v, a, t1, t2, w = self.u, self.v, self._a, self._t1, self._t2, self.w
        r = self.rf.force(u, self.r)
        self.rf.commit()
        g = self._unbalanced(p, f_if, v, r, self.g)
        if not self._started:  # staggered velocity: v_0 - gamma dt a_0 (see the class docstring)
            v -= (self.gamma * dt) * self.Minv(g, t1)
            g = self._unbalanced(p, f_if, v, r, self.g)
            self.g_prev[:] = g
            self.Minv(g, self.a_prev)
            self._started = True
        np.multiply(g, 1 - af, out=t1)
        np.multiply(self.g_prev, af, out=t2)
        t1 += t2
        if self.Dinv is None:
            self.P1(t1, a)
            self.P2(self.a_prev, t2)
            a -= t2
        else:
            self.X1(t1, a)
            self.P2(self.a_prev, t2)
            a -= t2
            self.Dinv(a, a)
        self.P3(a, w)
        # u += dt v + dt^2 (1/2 + gamma) w ; v += dt w
        np.multiply(v, dt, out=t1)
        u += t1
        np.multiply(w, dt * dt * (0.5 + self.gamma), out=t1)
        u += t1
        np.multiply(w, dt, out=t1)
        v += t1
        self.a_prev[:] = a
        self.g_prev[:] = g


