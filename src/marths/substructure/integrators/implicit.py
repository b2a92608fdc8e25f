"""Implicit schemes: HHT-alpha and the Newmark family (average acceleration by default)."""

from __future__ import annotations

import numpy as np

from ...errors import ConfigError
from .base import Integrator
from .linalg import _band_lu, _band_solve, _bandwidth, _chain_tangent_add, _diag_tangent_add, _to_band

__all__ = ["HHT", "Newmark"]


class HHT(Integrator):
    """HHT-alpha (eqs. 2.37-2.40); ``alpha = 0`` with beta = 1/4, gamma = 1/2 is the average acceleration method.

    M a_{k+1} = (1 + alpha) [p - L f - C v - r]_{k+1} - alpha [p - L f - C v - r]_k  (2.37) with the Newmark updates
    (2.35)-(2.36), beta = (1 - alpha)^2 / 4, gamma = 1/2 - alpha (2.39)-(2.40), alpha in [-1/3, 0] (2.38).
    In the loop f_{k+1} = f_k + K_E (u_{k+1} - u_k)_if (predictor) and p_{k+1} is the load at the end of the step:
    ``p_next`` (``step_ground``'s ``ag_next``) when given -- the textbook scheme --, else held, p_{k+1} = p_k (a
    one-step lag of the response against the load, first order in dt). Linear models: one
    solve with the precomputed effective matrix M + (1 + alpha)(gamma dt C + beta dt^2 (K + K_E)). Nonlinear:
    Newton on a_{k+1} from a_k with the law's tangent, ``iterations`` corrections (fixed count for real time;
    ``tol`` > 0 stops when the displacement correction is below tol x max(1, |u|)); the law is then evaluated at
    the accepted u_{k+1} and committed. After ``step``: u, v, a = u_{k+1}, v_{k+1}, a_{k+1}.
    """

    name = "hht"
    describe = ("HHT-alpha (2.37-2.40), fixed Newton iterations: implicit, 2nd order, unconditionally stable, "
                "high-frequency spectral radius (1+alpha)/(1-alpha)")
    explicit = False
    unconditionally_stable = True
    next_load = True
    params = {"alpha": -0.1, "iterations": 3, "tol": 0.0}

    def __init__(self, model, dt, *, alpha: float = -0.1, rho_inf: float | None = None, iterations: int = 3,
                 tol: float = 0.0, beta: float | None = None, gamma: float | None = None, **kw):
        if rho_inf is not None:
            rho = float(rho_inf)
            if not 0.5 <= rho <= 1.0:
                raise ConfigError(f"{self.name}: rho_inf = {rho_inf!r} out of range [0.5, 1] (alpha in [-1/3, 0])")
            alpha = (rho - 1) / (rho + 1)
        alpha = float(alpha)
        if not -1 / 3 - 1e-12 <= alpha <= 0.0:
            raise ConfigError(f"{self.name}: alpha = {alpha!r} out of range [-1/3, 0] (2.38)")
        self.alpha = alpha
        self.beta = (1 - alpha) ** 2 / 4 if beta is None else float(beta)
        self.gamma = 0.5 - alpha if gamma is None else float(gamma)
        if not (0.5 <= self.gamma and self.beta >= 0):
            raise ConfigError(f"{self.name}: beta = {self.beta!r}, gamma = {self.gamma!r} need gamma >= 1/2")
        self.iterations = int(iterations)
        if self.iterations < 1:
            raise ConfigError(f"{self.name}: iterations = {iterations!r} must be >= 1")
        self.tol = float(tol)
        super().__init__(model, dt, **kw)

    def _build(self):
        dt, al = self.dt, self.alpha
        c1 = (1 + al) * self.gamma * dt
        c2 = (1 + al) * self.beta * dt * dt
        self.c1, self.c2 = c1, c2
        lin = self.rf.linear
        base = self.M + c1 * self.C + c2 * (self.model.K + self.KEL)
        self.A0 = base
        if lin:
            self.J = self.alg.inv(base)
        else:
            self._band = None
            if self.storage == "banded" and self.rf.topology in ("chain", "dof"):
                l, u = _bandwidth(base)
                if self.rf.topology == "chain":
                    l, u = max(l, 1), max(u, 1)
                self._band = (l, u, _to_band(base, l, u), np.zeros((self.n, l + u + 1)))
        self.r, self.gk = np.zeros(self.n), np.zeros(self.n)
        self.ut, self.vt, self.res, self.da = (np.zeros(self.n) for _ in range(4))
        self.un, self.vn = np.zeros(self.n), np.zeros(self.n)
        self.n_iter = 0

    def _reset(self):
        self.r[:] = 0.0

    def _state_arrays(self):
        return [self.u, self.v, self._a] if self.rf.linear else [self.u, self.v, self._a, self.r]

    def _sync(self):
        if self.rf.linear:
            self.rf.force(self.u, self.r)

    def _solve_tangent(self, rhs, out):
        law = self.rf.law
        if self._band is not None:
            l, u, R0, R = self._band
            R[:] = R0
            if self.rf.topology == "chain":
                _chain_tangent_add(R, l, law.kt, self.c2)
            else:
                _diag_tangent_add(R, l, law.kt, self.c2)
            _band_lu(R, l, u)
            _band_solve(R, l, u, rhs, out)
        else:
            out[:] = np.linalg.solve(self.A0 + self.c2 * self.rf.law_tangent_dense(), rhs)

    def step(self, p, f_if, p_next=None):
        dt, al, be, ga = self.dt, self.alpha, self.beta, self.gamma
        u, v, a = self.u, self.v, self._a
        t1, t2, ut, vt, un, vn = self._t1, self._t2, self.ut, self.vt, self.un, self.vn
        pn = p if p_next is None else p_next  # the load at t_{k+1}
        if not self._started:
            self.rf.force(u, self.r)
            self.rf.commit()
            self.Minv(self._unbalanced(p, f_if, v, self.r, t1), a)
            self._started = True
        gk = self._unbalanced(p, f_if, v, self.r, self.gk)
        # predictors
        np.multiply(a, dt * dt * (0.5 - be), out=ut)
        np.multiply(v, dt, out=t1)
        ut += t1
        ut += u
        np.multiply(a, dt * (1 - ga), out=vt)
        vt += v
        if self.rf.linear:
            # J [(1+al)(p - L f - C vt - K ut - K_E (ut - u)) - al g_k]
            self.rf.force(ut, self.r)
            self._unbalanced(pn, f_if, vt, self.r, t1)
            self._predict_if(t1, ut, u)
            t1 *= 1 + al
            np.multiply(gk, al, out=t2)
            t1 -= t2
            self.J(t1, a)
            np.multiply(a, be * dt * dt, out=un)
            un += ut
            np.multiply(a, ga * dt, out=vn)
            vn += vt
            self.rf.force(un, self.r)
        else:
            an = self.da  # Newton on a_{k+1} from a_k
            an[:] = a
            self.n_iter = 0
            for _ in range(self.iterations):
                np.multiply(an, be * dt * dt, out=un)
                un += ut
                np.multiply(an, ga * dt, out=vn)
                vn += vt
                self.rf.force(un, self.r)
                res = self._unbalanced(pn, f_if, vn, self.r, self.res)
                self._predict_if(res, un, u)
                res *= 1 + al
                np.multiply(gk, al, out=t2)
                res -= t2
                self.Mop(an, t2)
                res -= t2
                self._solve_tangent(res, t1)
                an += t1
                self.n_iter += 1
                if self.tol > 0 and be * dt * dt * np.abs(t1).max() <= self.tol * max(1.0, np.abs(un).max()):
                    break
            a[:] = an
            np.multiply(a, be * dt * dt, out=un)
            un += ut
            np.multiply(a, ga * dt, out=vn)
            vn += vt
            self.rf.force(un, self.r)
        self.rf.commit()
        u[:] = un
        v[:] = vn


class Newmark(HHT):
    """Newmark family, implicit (2.35)-(2.36); default beta = 1/4, gamma = 1/2: average acceleration (trapezoidal).

    Unconditionally stable for 1/2 <= gamma <= 2 beta; other beta > 0 (e.g. linear acceleration, beta = 1/6) are
    conditionally stable.

    The HHT machinery with alpha = 0 (see :class:`HHT` for the loop ordering, the load at t_{k+1} -- ``ag_next``
    when given, else held -- and the Newton iterations).
    """

    name = "newmark"
    describe = ("Newmark average acceleration (beta=1/4, gamma=1/2; 2.35-2.36): implicit, 2nd order, "
                "unconditionally stable, no numerical dissipation (conserves energy)")
    params = {"beta": 0.25, "gamma": 0.5, "iterations": 3, "tol": 0.0}

    def __init__(self, model, dt, *, beta: float = 0.25, gamma: float = 0.5, iterations: int = 3,
                 tol: float = 0.0, **kw):
        if not (float(gamma) >= 0.5 and float(beta) > 0):
            raise ConfigError(f"newmark: beta = {beta!r}, gamma = {gamma!r} need beta > 0 and gamma >= 1/2 "
                              "(use newmark-explicit for beta = 0)")
        super().__init__(model, dt, alpha=0.0, beta=beta, gamma=gamma, iterations=iterations, tol=tol, **kw)


