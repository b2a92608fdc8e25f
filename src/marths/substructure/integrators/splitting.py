"""Operator splitting: alpha-OS (Combescure-Pegon) and OS (Nakashima), an explicit predictor with a linear corrector."""

from __future__ import annotations

import numpy as np

from ...errors import ConfigError
from .base import Integrator

__all__ = ["AlphaOS", "OS"]


class AlphaOS(Integrator):
    """alpha-OS (Combescure-Pegon), eqs. (2.42)-(2.52); ``alpha = 0`` is the OS method (beta = 1/4, gamma = 1/2).

    The displacement sent is the predictor u~_k (2.42); with the force f~_k measured there and the law evaluated
    there (explicit part), the corrector (2.44)-(2.45) solves
        M* a_k = (1 + alpha) (p_k - L f~_k - C v~_k - r(u~_k)) - alpha h_{k-1},
        M* = M + (1 + alpha)(gamma dt C + beta dt^2 K^I)                                   (2.50)-(2.51)
    with K^I = K0 + K_E (initial stiffness, implicit part) and h_k = p_k - L f~_k - C v_k - K^I (u_k - u~_k) -
    r(u~_k) the weighted unbalanced force. For a linear model with f = 0 it is Newmark (2.52), HHT-alpha for
    alpha != 0. After ``step``: u, v = the predictors u~_{k+1}, v~_{k+1} (u is what is sent); the corrected state
    of t_k is in ``u_corrected``, ``v_corrected``, a = a_k.

    Load: call k corrects at t_k with the load p_k it is given and the predictor u~_{k+1} (2.42) needs no load, so
    nothing is held and the load at t_{k+1} is never needed (``next_load = False``: ``ag_next`` is ignored).
    """

    name = "alpha-os"
    describe = ("alpha-OS (2.42-2.52, Combescure-Pegon): explicit predictor + linear implicit corrector, 2nd order, "
                "unconditionally stable for linear and softening systems, rho_inf = (1+alpha)/(1-alpha)")
    unconditionally_stable = True
    params = {"alpha": -0.1}

    def __init__(self, model, dt, *, alpha: float = -0.1, rho_inf: float | None = None, **kw):
        if rho_inf is not None:
            rho = float(rho_inf)
            if not 0.5 <= rho <= 1.0:
                raise ConfigError(f"{self.name}: rho_inf = {rho_inf!r} out of range [0.5, 1]")
            alpha = (rho - 1) / (rho + 1)
        alpha = float(alpha)
        if not -1 / 3 - 1e-12 <= alpha <= 0.0:
            raise ConfigError(f"{self.name}: alpha = {alpha!r} out of range [-1/3, 0]")
        self.alpha = alpha
        self.beta = (1 - alpha) ** 2 / 4
        self.gamma = 0.5 - alpha
        super().__init__(model, dt, **kw)

    def _build(self):
        dt, al = self.dt, self.alpha
        self.Ms = self.alg.inv(self.M + (1 + al) * (self.gamma * dt * self.C + self.beta * dt * dt * self.K0))
        n = self.n
        self.h_prev, self.q, self.r = np.zeros(n), np.zeros(n), np.zeros(n)
        self.u_corrected, self.v_corrected = np.zeros(n), np.zeros(n)

    def _reset(self):
        self.h_prev[:] = 0.0
        self.u_corrected[:] = self.u
        self.v_corrected[:] = self.v

    def _state_arrays(self):
        return [self.u, self.v, self.h_prev] if self.alpha != 0.0 else [self.u, self.v]

    def step(self, p, f_if, p_next=None):
        dt, al, be, ga = self.dt, self.alpha, self.beta, self.gamma
        ut, vt, a, t1, t2 = self.u, self.v, self._a, self._t1, self._t2
        r = self.rf.force(ut, self.r)
        self.rf.commit()
        q = self._unbalanced(p, f_if, vt, r, self.q)
        uc, vc = self.u_corrected, self.v_corrected
        if not self._started:  # t_0: the initial state is exact, no correction
            self.Minv(q, a)
            self.h_prev[:] = q
            uc[:] = ut
            vc[:] = vt
            self._started = True
        else:
            np.multiply(q, 1 + al, out=t1)
            if al != 0.0:
                np.multiply(self.h_prev, al, out=t2)
                t1 -= t2
            self.Ms(t1, a)
            if al != 0.0:  # h_k = (M a_k + alpha h_{k-1}) / (1 + alpha)
                self.Mop(a, t1)
                np.multiply(self.h_prev, al, out=t2)
                t1 += t2
                np.multiply(t1, 1 / (1 + al), out=self.h_prev)
            np.multiply(a, be * dt * dt, out=uc)
            uc += ut
            np.multiply(a, ga * dt, out=vc)
            vc += vt
        # next predictors (2.42)-(2.43)
        np.multiply(a, 0.5 * dt * dt * (1 - 2 * be), out=ut)
        np.multiply(vc, dt, out=t1)
        ut += t1
        ut += uc
        np.multiply(a, dt * (1 - ga), out=vt)
        vt += vc


class OS(AlphaOS):
    """Operator splitting (Nakashima 1990), eqs. (2.42)-(2.52) with beta = 1/4, gamma = 1/2 (alpha-OS, alpha = 0)."""

    name = "os"
    describe = ("operator splitting (2.42-2.52, beta=1/4, gamma=1/2): explicit predictor + linear implicit corrector, "
                "2nd order, unconditionally stable for linear and softening systems, no numerical dissipation")
    params = {}

    def __init__(self, model, dt, **kw):
        super().__init__(model, dt, alpha=0.0, **kw)


