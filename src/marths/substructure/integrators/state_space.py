"""State-space schemes on x = (u, u'): classical RK4 and the Rosenbrock (W-) methods, with the RK4 helpers."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .base import Integrator
from .linalg import _is_diagonal

__all__ = ["RK4", "Rosenbrock2", "Rosenbrock3", "rk4_step", "rk4_lti_propagators",
           "rk4_lti_propagators_interpolated"]


# ===================================================================================== RK4 helpers
def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """One classical RK4 step of x' = f(t, x), thesis eqs. (2.67)-(2.72). Returns x(t + dt)."""
    k1 = f(t, x)
    k2 = f(t + dt / 2, x + dt / 2 * k1)
    k3 = f(t + dt / 2, x + dt / 2 * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_lti_propagators(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """RK4 of the LTI system x' = A x + B p with p held over the step, as one matrix update x+ = Phi x + Gamma p.

    Expanding the four stages of :func:`rk4_step` for f = A x + B p gives exactly
    Phi = I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24 and Gamma = h (I + hA/2 + (hA)^2/6 + (hA)^3/24) B, h = dt,
    so the loop runs RK4 at the cost of two small matrix-vector products.
    """
    n = A.shape[0]
    hA = dt * A
    I = np.eye(n)
    hA2 = hA @ hA
    hA3 = hA2 @ hA
    Phi = I + hA + hA2 / 2 + hA3 / 6 + hA3 @ hA / 24
    Gamma = dt * (I + hA / 2 + hA2 / 6 + hA3 / 24) @ B
    return Phi, Gamma


def rk4_lti_propagators_interpolated(A: np.ndarray, B: np.ndarray,
                                     dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RK4 of x' = A x + B p(t) with p linear over the step, as one update x+ = Phi x + G0 p_k + G1 p_{k+1}.

    With p(t_k + c h) = (1 - c) p_k + c p_{k+1} at the stage times c = 0, 1/2, 1/2, 1 (p_m = (p_k + p_{k+1})/2),
    the stages of :func:`rk4_step` for f = A x + B p(t) are, Z = hA, q = B p:
    k1 = A x + q_k, k2 = A x + Z/2 k1 + q_m, k3 = A x + Z/2 k2 + q_m, k4 = A x + Z k3 + q_{k+1}; collecting the
    inputs of h/6 (k1 + 2 k2 + 2 k3 + k4):

        G0 = h/6 (3 I + 2 Z + 3/4 Z^2 + 1/4 Z^3) B,    G1 = h/6 (3 I + Z + 1/4 Z^2) B,

    and Phi as in :func:`rk4_lti_propagators`. G0 + G1 is the held-input Gamma; G1 = h (I/2 + Z/6 + Z^2/24) B matches
    the exact first-order-hold integral h int_0^1 e^{(1-s)Z} s ds B through Z^2.
    """
    n = A.shape[0]
    hA = dt * A
    I = np.eye(n)
    hA2 = hA @ hA
    hA3 = hA2 @ hA
    Phi = I + hA + hA2 / 2 + hA3 / 6 + hA3 @ hA / 24
    G0 = (dt / 6) * (3 * I + 2 * hA + 0.75 * hA2 + 0.25 * hA3) @ B
    G1 = (dt / 6) * (3 * I + hA + 0.25 * hA2) @ B
    return Phi, G0, G1


class _StateSpace(Integrator):
    """Shared pieces of rk4 and the Rosenbrock schemes: x = (u, v); the interface force is held over the step
    (with the K_E predictor), the load is held or, given p_next, interpolated linearly over the step."""

    next_load = True

    def _build_common(self):
        n = self.n
        self.r = np.zeros(n)
        self.w = np.zeros(n)  # p - L f + K_E u_k at the current stage time
        self.uk = np.zeros(n)
        self.w0 = np.zeros(n)  # w at t_k (interpolated load)
        self.dp = np.zeros(n)  # p_{k+1} - p_k (interpolated load)

    def _reset(self):
        self.rf.force(self.u, self.r)
        self.rf.commit()

    def _sync(self):
        self.rf.force(self.u, self.r)

    def _inputs(self, p, f_if):
        w = self.w
        w[:] = p
        if self.n_if:
            w[self.idx] -= f_if
            if self.has_KE:
                w[self.idx] += self.KE @ self.u[self.idx]

    def _load_at(self, c):
        """w = w(t_k) + c (p_{k+1} - p_k): the inputs at the stage time t_k + c dt."""
        np.multiply(self.dp, c, out=self.w)
        self.w += self.w0

    def _mf(self, u, v, r, out, tmp):
        """M v' = w - C v - r(u) - K_E u (r given)."""
        self.Cop(v, tmp)
        np.subtract(self.w, tmp, out=out)
        out -= r
        if self.has_KE:
            out[self.idx] -= self.KE @ u[self.idx]
        return out

    @property
    def a(self):
        self._mf(self.u, self.v, self.r, self._t3, self._t2)
        return self.Minv(self._t3, self._a)

    def _state_arrays(self):
        return [self.u, self.v]


class RK4(_StateSpace):
    """Classical Runge-Kutta on the state-space form x = (u, u'), eqs. (2.67)-(2.72).

    Linear models in dense storage use the exact one-matrix form x+ = Phi x + Gamma w of the four stages
    (:func:`rk4_lti_propagators`, as the Chapter 7 substructure); for one DOF and ``step_ground`` it is the very
    arithmetic of :class:`~marths.substructure.sdof.SDOFSubstructure`. Otherwise the four stages are evaluated
    (banded operators, the law evaluated at each stage from the committed state, committed at u_{k+1}).
    After ``step``: u, v = u_{k+1}, v_{k+1}.

    Load: held over the step without ``p_next`` (``ag_next``); with it, interpolated linearly,
    p(t_k + c dt) = (1 - c) p_k + c p_{k+1} at the stage times c = 0, 1/2, 1/2, 1 -- in the one-matrix form
    x+ = Phi x + G0 p_k + G1 p_{k+1} (:func:`rk4_lti_propagators_interpolated`), which is 4th order against the
    interpolated input. The interface force stays held (with the K_E predictor).
    """

    name = "rk4"
    describe = ("classical Runge-Kutta on the state space (2.67-2.72): explicit, 4th order, conditionally stable "
                "(omega dt <= 2 sqrt 2 undamped), slightly dissipative")
    order = 4

    def _build(self):
        self._build_common()
        n, ng = self.n, self.n_ground
        model = self.model
        self.propagator = self.rf.linear and self.storage == "dense"
        if self.propagator:
            M, K, C = self.M, model.K + self.KEL, self.C
            diagM = _is_diagonal(M)
            if diagM:
                m = np.diag(M)
                A21, A22 = -(K / m[:, None]), -(C / m[:, None])
            else:
                A21, A22 = -np.linalg.solve(M, K), -np.linalg.solve(M, C)
            A = np.block([[np.zeros((n, n)), np.eye(n)], [A21, A22]])
            L = model.L
            if model.ground_mass_default:  # M^-1 M iota = iota
                giota = model.iota_matrix
            else:
                MgI = model.ground_mass @ model.iota_matrix
                giota = MgI / m[:, None] if diagM else np.linalg.solve(M, MgI)
            if diagM:
                Bg = np.concatenate([np.zeros((n, ng + self.n_if)), np.column_stack([-giota, -(L / m[:, None])])])
                Bp = np.concatenate([np.zeros((n, n)), np.diag(1.0 / m)])
            else:
                Minv = np.linalg.inv(M)
                Bg = np.concatenate([np.zeros((n, ng + self.n_if)), np.column_stack([-giota, -(Minv @ L)])])
                Bp = np.concatenate([np.zeros((n, n)), Minv])
            Phi, Gg = rk4_lti_propagators(A, Bg, self.dt)
            _, Gp = rk4_lti_propagators(A, Bp, self.dt)
            # linearly interpolated inputs: G0 (weight of p_k) and G1 (of p_{k+1}), ground and load columns at once
            _, G0, G1 = rk4_lti_propagators_interpolated(A, np.hstack([Bg[:, :ng], Bp]), self.dt)
            if self.has_KE:  # w contains + K_E u_k (held): fold it into Phi
                Phi = Phi.copy()
                Phi[:, :n] += Gp @ self.KEL
            self.Phi, self.Gg, self.Gp = Phi, Gg, Gp
            self.Gf = Gg[:, ng:].copy()
            self.gg = Gg[:, 0].copy() if ng == 1 else Gg[:, :ng].copy()
            self.gg0 = G0[:, 0].copy() if ng == 1 else G0[:, :ng].copy()
            self.gg1 = G1[:, 0].copy() if ng == 1 else G1[:, :ng].copy()
            self.Gp0, self.Gp1 = G0[:, ng:].copy(), G1[:, ng:].copy()
            self.x, self.xn, self.xb = np.zeros(2 * n), np.zeros(2 * n), np.zeros(2 * n)
            self._scalar = n == 1 and self.n_if <= 1 and ng == 1
            if self._scalar:
                (self._p00, self._p01), (self._p10, self._p11) = Phi.tolist()
                self._g00, self._g10 = Gg[0, 0], Gg[1, 0]
                self._g01 = Gg[0, 1] if self.n_if else 0.0
                self._g11 = Gg[1, 1] if self.n_if else 0.0
                self._q00, self._q10 = Gp[0, 0], Gp[1, 0]
                (self._a00, self._a10), (self._b00, self._b10) = G0[:, 0].tolist(), G1[:, 0].tolist()
                (self._c00, self._c10), (self._d00, self._d10) = G0[:, 1].tolist(), G1[:, 1].tolist()
        else:
            self.ks = [(np.zeros(n), np.zeros(n)) for _ in range(4)]
            self.us, self.vs, self.rs = np.zeros(n), np.zeros(n), np.zeros(n)
            self.mf = np.zeros(n)

    def _add_ground(self, g, ag, xn):
        """xn += g ag (g (2n,) for one ground component, (2n, n_g) for several)."""
        xb = self.xb
        if self.n_ground == 1:
            np.multiply(g, ag, out=xb)
        else:
            try:
                np.dot(g, ag, out=xb)
            except (ValueError, TypeError):
                raise self._bad_ground(ag) from None
        xn += xb

    def step_ground(self, ag, f_if, ag_next=None):
        if not self.propagator:
            return super().step_ground(ag, f_if, ag_next)
        if self._scalar:
            if isinstance(ag, np.ndarray):
                ag = ag.item()
            f = f_if[0] if self.n_if else 0.0
            u, v = self.u[0], self.v[0]
            if ag_next is None:
                self.u[0] = self._p00 * u + self._p01 * v + self._g00 * ag + self._g01 * f
                self.v[0] = self._p10 * u + self._p11 * v + self._g10 * ag + self._g11 * f
            else:
                if isinstance(ag_next, np.ndarray):
                    ag_next = ag_next.item()
                self.u[0] = self._p00 * u + self._p01 * v + self._a00 * ag + self._b00 * ag_next + self._g01 * f
                self.v[0] = self._p10 * u + self._p11 * v + self._a10 * ag + self._b10 * ag_next + self._g11 * f
            return
        x, xn, n = self.x, self.xn, self.n
        x[:n] = self.u
        x[n:] = self.v
        np.dot(self.Phi, x, out=xn)
        if ag_next is None:
            self._add_ground(self.gg, ag, xn)
        else:
            self._add_ground(self.gg0, ag, xn)
            self._add_ground(self.gg1, ag_next, xn)
        if self.n_if:
            np.dot(self.Gf, f_if, out=self.xb)
            xn += self.xb
        self.u[:] = xn[:n]
        self.v[:] = xn[n:]

    def step(self, p, f_if, p_next=None):
        n = self.n
        if self.propagator:
            if self._scalar:
                f = f_if[0] if self.n_if else 0.0
                u, v, pp = self.u[0], self.v[0], p[0]
                if p_next is None:
                    self.u[0] = self._p00 * u + self._p01 * v + self._q00 * pp + self._g01 * f
                    self.v[0] = self._p10 * u + self._p11 * v + self._q10 * pp + self._g11 * f
                else:
                    pn = p_next[0]
                    self.u[0] = self._p00 * u + self._p01 * v + self._c00 * pp + self._d00 * pn + self._g01 * f
                    self.v[0] = self._p10 * u + self._p11 * v + self._c10 * pp + self._d10 * pn + self._g11 * f
                return
            x, xn, xb = self.x, self.xn, self.xb
            x[:n] = self.u
            x[n:] = self.v
            np.dot(self.Phi, x, out=xn)
            if p_next is None:
                np.dot(self.Gp, p, out=xb)
                xn += xb
            else:
                np.dot(self.Gp0, p, out=xb)
                xn += xb
                np.dot(self.Gp1, p_next, out=xb)
                xn += xb
            if self.n_if:
                np.dot(self.Gf, f_if, out=xb)
                xn += xb
            self.u[:] = xn[:n]
            self.v[:] = xn[n:]
            return
        dt = self.dt
        self._inputs(p, f_if)
        interp = p_next is not None
        if interp:  # w(t_k + c dt) = w_k + c (p_{k+1} - p_k), c = 0, 1/2, 1/2, 1
            self.w0[:] = self.w
            np.subtract(p_next, p, out=self.dp)
        u, v, us, vs, rs, tmp = self.u, self.v, self.us, self.vs, self.rs, self._t1
        cs = (0.0, 0.5, 0.5, 1.0)
        for i, (ku, kv) in enumerate(self.ks):
            if i == 0:
                us[:] = u
                vs[:] = v
                rs[:] = self.r
            else:
                pku, pkv = self.ks[i - 1]
                np.multiply(pku, cs[i] * dt, out=us)
                us += u
                np.multiply(pkv, cs[i] * dt, out=vs)
                vs += v
                self.rf.force(us, rs)
                if interp and i != 2:
                    self._load_at(cs[i])
            ku[:] = vs
            self.Minv(self._mf(us, vs, rs, self.mf, tmp), kv)
        (k1u, k1v), (k2u, k2v), (k3u, k3v), (k4u, k4v) = self.ks
        for x, k1, k2, k3, k4 in ((u, k1u, k2u, k3u, k4u), (v, k1v, k2v, k3v, k4v)):
            np.add(k2, k3, out=tmp)
            tmp *= 2.0
            tmp += k1
            tmp += k4
            tmp *= dt / 6.0
            x += tmp
        self.rf.force(u, self.r)
        self.rf.commit()


_G2 = 1.0 - 1.0 / math.sqrt(2.0)
_G3 = 0.43586652150845899942  # root of 6 g^3 - 18 g^2 + 9 g - 1 = 0 (L-stability of the 3-stage, 3rd order)


def _ros3_coefficients(g=_G3):
    b1, b2, b3 = 0.25, 0.375, 0.375
    a21, a31, a32 = 2 / 3, 2 / 3, 0.0
    g21 = 0.0
    g32 = (1 / 6 - g + g * g) / (b3 * (a21 + g21))
    g31 = (-g - b2 * g21) / b3 - g32
    return g, [[], [a21], [a31, a32]], [[], [g21], [g31, g32]], [b1, b2, b3]


class _Rosenbrock(_StateSpace):
    """s-stage Rosenbrock (W-) method (2.73)-(2.75) with the Jacobian frozen at the initial stiffness.

    (I - g dt J) k_i = dt f(x_k + sum_j a_ij k_j) + dt J sum_j g_ij k_j,  x_{k+1} = x_k + sum b_i k_i,
    J = [[0, I], [-M^-1 (K0 + K_E), -M^-1 C]]. The 2n x 2n stage solve is reduced to one n x n solve with
    S = M + g dt C + g^2 dt^2 (K0 + K_E) (precomputed, banded or dense): k_v = S^-1 (M b_v - g dt K b_u),
    k_u = b_u + g dt k_v. The law is evaluated at each stage point from the committed state, committed at u_{k+1}.

    Load: held over the step without ``p_next`` (``ag_next``). With it, the load is linear over the step and the
    stages are those of the non-autonomous method (Hairer-Wanner IV.7, 7.4'): f is evaluated at the stage times
    t_k + alpha_i dt, alpha_i = sum_j a_ij, and the time derivative f_t = (0, M^-1 (p_{k+1} - p_k)/dt) enters as
    + gamma_i dt^2 f_t, gamma_i = g + sum_j g_ij, i.e. + gamma_i dt (p_{k+1} - p_k) in M b_v. This keeps the order of
    the method with the exact Jacobian (3 for rosenbrock3 on a linear model); the interface force stays held.
    """

    explicit = False
    unconditionally_stable = True

    def _build(self):
        self._build_common()
        dt, n = self.dt, self.n
        g = self.g
        self.S = self.alg.inv(self.M + g * dt * self.C + (g * dt) ** 2 * self.K0)
        self.KJ = self.alg.mat(self.K0)
        s = len(self.b)
        self.ks = [(np.zeros(n), np.zeros(n)) for _ in range(s)]
        self.us, self.vs, self.rs, self.mf = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        self.yu, self.yv, self.bu = np.zeros(n), np.zeros(n), np.zeros(n)
        # stages whose evaluation point equals the previous stage's (f reused)
        self._reuse = [i > 0 and self.A[i] == (self.A[i - 1] + [0.0]) for i in range(s)]
        self._alpha = [float(sum(a)) for a in self.A]  # stage times t_k + alpha_i dt
        self._gamma = [g + float(sum(gi)) for gi in self.G]  # weights of the f_t term

    def step(self, p, f_if, p_next=None):
        dt, g = self.dt, self.g
        self._inputs(p, f_if)
        u, v = self.u, self.v
        us, vs, rs, mf, yu, yv, bu = self.us, self.vs, self.rs, self.mf, self.yu, self.yv, self.bu
        t1, t2, t3 = self._t1, self._t2, self._t3
        interp = p_next is not None
        if interp:
            self.w0[:] = self.w
            np.subtract(p_next, p, out=self.dp)
        for i, (ku, kv) in enumerate(self.ks):
            if i == 0:
                us[:] = u
                vs[:] = v
                rs[:] = self.r
                self._mf(us, vs, rs, mf, t1)
            elif not self._reuse[i]:
                us[:] = u
                vs[:] = v
                for j, aij in enumerate(self.A[i]):
                    if aij:
                        np.multiply(self.ks[j][0], aij, out=t1)
                        us += t1
                        np.multiply(self.ks[j][1], aij, out=t1)
                        vs += t1
                self.rf.force(us, rs)
                if interp:
                    self._load_at(self._alpha[i])
                self._mf(us, vs, rs, mf, t1)
            yu[:] = 0.0
            yv[:] = 0.0
            for j, gij in enumerate(self.G[i]):
                if gij:
                    np.multiply(self.ks[j][0], gij, out=t1)
                    yu += t1
                    np.multiply(self.ks[j][1], gij, out=t1)
                    yv += t1
            # b_u = dt (v_s + y_v);  M b_v - g dt K b_u = dt (mf - C y_v) - K (dt y_u + g dt b_u)
            np.add(vs, yv, out=bu)
            bu *= dt
            self.Cop(yv, t1)
            np.subtract(mf, t1, out=t1)
            t1 *= dt
            if interp and self._gamma[i]:  # + gamma_i dt^2 M f_t = gamma_i dt (p_{k+1} - p_k)
                np.multiply(self.dp, self._gamma[i] * dt, out=t3)
                t1 += t3
            np.multiply(bu, g * dt, out=t2)
            np.multiply(yu, dt, out=t3)
            t2 += t3
            self.KJ(t2, kv)
            t1 -= kv
            self.S(t1, kv)
            np.multiply(kv, g * dt, out=ku)
            ku += bu
        for bi, (ku, kv) in zip(self.b, self.ks):
            np.multiply(ku, bi, out=t1)
            u += t1
            np.multiply(kv, bi, out=t1)
            v += t1
        if interp:
            self._load_at(1.0)  # the inputs of t_{k+1} (for ``a``)
        self.rf.force(u, self.r)
        self.rf.commit()


class Rosenbrock2(_Rosenbrock):
    """Two-stage L-stable Rosenbrock / W-method (in the spirit of LSRT2), Jacobian frozen at the start.

    Coefficients: g = 1 - 1/sqrt(2), a21 = 1, g21 = -2 g, b1 = b2 = 1/2. Justification:
    * order 2 for ANY matrix J (W-method conditions b1 + b2 = 1, b2 a21 = 1/2, g + b2 g21 = 0), so the frozen
      Jacobian of the initial stiffness keeps second order on nonlinear models (what LSRT2 is designed for);
    * stability function R(z) = (1 + (1 - 2g) z + (g^2 - 2g + 1/2) z^2) / (1 - g z)^2; L-stability needs
      2g^2 - 4g + 1 = 0, g = 1 -+ 1/sqrt(2); both are A-stable (g >= 1/4); the smaller root is taken for its
      smaller error constant (ROS2 of Verwer et al. uses the larger one for positivity, not needed here).
    Spectral radius -> 0 as omega dt -> inf (asymptotic annihilation of spurious high modes).
    """

    name = "rosenbrock2"
    describe = ("2-stage L-stable Rosenbrock/W-method, frozen Jacobian (2.73-2.75, LSRT2-like): linearly implicit, "
                "2nd order (also with an inexact Jacobian), unconditionally stable, rho_inf = 0")
    g = _G2
    A = [[], [1.0]]
    G = [[], [-2.0 * _G2]]
    b = [0.5, 0.5]


class Rosenbrock3(_Rosenbrock):
    """Three-stage L-stable Rosenbrock method of order 3 (in the spirit of LSRT3), Jacobian frozen at the start.

    g = 0.435866521508459 (the root of 6g^3 - 18g^2 + 9g - 1 = 0 that makes the order-3 stability function
    R(z) = P(z)/(1 - g z)^3 L-stable; A-stable), b = (1/4, 3/8, 3/8), a21 = a31 = 2/3, a32 = 0 (stage 3 reuses the
    force evaluation of stage 2), g21 = 0, g32 = (1/6 - g + g^2)/(b3 a21), g31 = -g/b3 - g32. Conditions met:
    sum b = 1, sum b_i a_i = 1/2, sum b_i a_i^2 = 1/3, sum b_i g_ij = -g (W-method order 2: the frozen Jacobian keeps
    2nd order on nonlinear models) and sum b_i (a_ij + g_ij)(a_j + g_j) = 1/6 - g + g^2 (order 3 with the exact
    Jacobian, i.e. on linear models). rho_inf = 0.
    """

    name = "rosenbrock3"
    describe = ("3-stage L-stable Rosenbrock, frozen Jacobian (2.73-2.75, LSRT3-like): linearly implicit, 3rd order "
                "(2nd with an inexact Jacobian), unconditionally stable, rho_inf = 0")
    order = 3
    g, A, G, b = _ros3_coefficients()


