"""The uncertainty model of :mod:`marths.control.robust`: perturbed plants around the discrete nominal one.

:func:`perturb_plant` draws one plant P~(z) = z^-d P_c(z) Gamma (per-actuator gains, an extra transport delay, the
continuous poles scaled by :func:`scale_poles`), returned as a :class:`PerturbedPlant`. Design time only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from ..errors import DesignError
from ..lti import StateSpace


@dataclass
class PerturbedPlant:
    """A plant of the uncertainty model of :func:`perturb_plant` and the draw that made it."""

    plant: StateSpace
    gains: np.ndarray             # (n_act,) actuator gains g_j
    input_gain: np.ndarray        # (n, n) Gamma = J^+ diag(g) J (diag(g) without a Jacobian): P~(1) = P(1) Gamma
    delay_samples: int            # extra input delay d
    pole_scale: float             # continuous poles scaled by this factor (dynamics faster when > 1)

    # the perturbed plant is read where a plant is expected
    @property
    def A(self):
        return self.plant.A

    @property
    def B(self):
        return self.plant.B

    @property
    def C(self):
        return self.plant.C

    @property
    def D(self):
        return self.plant.D

    @property
    def dt(self):
        return self.plant.dt

    def freqresp(self, f_hz):
        return self.plant.freqresp(f_hz)


def scale_poles(A: np.ndarray, B: np.ndarray, factor: float):
    """(A', B') of the discrete plant whose continuous poles are ``factor`` times the original ones, DC gain kept.

    For a ZOH plant A = exp(Ac dt), B = (A - I) Ac^-1 Bc, scaling the generator and the input alike
    (Ac' = c Ac, Bc' = c Bc: the time scaling G'(s) = G(s / c)) gives A' = A^c (principal matrix power) and
    B' = (A' - I)(A - I)^-1 B, and C (I - A')^-1 B' = C (I - A)^-1 B.

    Discrete poles with no continuous generator -- at z = 0 (delay states) or on the negative real axis -- are kept:
    in the real Schur form A = U [T11 T12; 0 T22] U^T ordered with the poles that can be scaled in T11, the
    subsystem x1+ = T11 x1 + [T12 B1] [x2; u] is time-scaled as above as seen from its inputs [x2; u]
    (T11' = T11^c, [T12' B1'] = (T11' - I)(T11 - I)^-1 [T12 B1]) and x2+ = T22 x2 + B2 u is left alone. So a delay
    at the input stays a delay (the relative degree is kept) and the steady state, hence the DC gain, is unchanged
    for any C. A pole at z = 1 (an integrator) is refused.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[0]
    if factor == 1.0 or n == 0:
        return A.copy(), B.copy()
    lam = np.linalg.eigvals(A)
    if np.any(np.abs(lam - 1.0) < 1e-9):
        raise DesignError("scale_poles: the plant has a discrete pole at z = 1 (an integrator); use pole_sigma = 0")
    tol = 1e-9 * max(1.0, float(np.max(np.abs(lam))))

    def scalable(re, im):
        return not (np.hypot(re, im) <= tol or (abs(im) <= tol and re <= 0.0))

    T, U, k = linalg.schur(A, output="real", sort=scalable)
    if k == 0:
        return A.copy(), B.copy()
    Bs = U.T @ B
    T11 = T[:k, :k]
    F11 = np.real(linalg.fractional_matrix_power(T11, float(factor)))
    G = (F11 - np.eye(k)) @ np.linalg.inv(T11 - np.eye(k))
    F = T.copy()
    F[:k, :k] = F11
    F[:k, k:] = G @ T[:k, k:]
    Bs[:k] = G @ Bs[:k]
    return U @ F @ U.T, U @ Bs


def perturb_plant(plant: StateSpace, rng, gain_sigma: float = 0.1, delay_samples=(0, 2), pole_sigma: float = 0.05,
                  jacobian=None) -> PerturbedPlant:
    """One plant of the uncertainty model around the discrete nominal ``plant`` (the setup's DOFs):

        P~(z) = z^-d  P_c(z)  Gamma,      Gamma = J^+ diag(g) J

    * actuator gains g_j = exp(gain_sigma xi_j), xi_j ~ N(0, 1), one per actuator channel (log-normal: positive,
      median 1, relative spread ~ gain_sigma). With ``jacobian`` J (n_act x n, dq/du at home) the gain acts on the
      actuator commands q = J u, Gamma = J^+ diag(g) J (exact for a square J, as the LBCB's; for a redundant setup it
      is the gain seen through the least-squares forward map); without it, on the plant's input channels (n_act = n,
      Gamma = diag(g)).
    * an extra transport delay of d samples on every input, d drawn uniformly from the integers
      delay_samples[0] .. delay_samples[1] (both included).
    * the continuous poles scaled by c = exp(pole_sigma xi), one xi ~ N(0, 1) for the plant (all actuators faster or
      slower together, :func:`scale_poles`; the DC gain is unchanged).

    At DC z = 1 the delay and the pole scaling drop out, so P~(1) = P(1) Gamma exactly. ``rng`` is a
    ``numpy.random.Generator`` (or a seed).
    """
    rng = np.random.default_rng(rng)
    A, B, C, D = (np.asarray(x, float) for x in (plant.A, plant.B, plant.C, plant.D))
    n = B.shape[1]
    if jacobian is None:
        J, Jp = np.eye(n), np.eye(n)
    else:
        J = np.asarray(jacobian, float)
        if J.ndim != 2 or J.shape[1] != n:
            raise DesignError(f"the Jacobian is {J.shape}, the plant has {n} inputs")
        Jp = np.linalg.inv(J) if J.shape[0] == J.shape[1] else np.linalg.pinv(J)
    g = np.exp(float(gain_sigma) * rng.standard_normal(J.shape[0]))
    Gam = Jp @ (g[:, None] * J)
    lo, hi = (int(delay_samples), int(delay_samples)) if np.isscalar(delay_samples) else map(int, delay_samples)
    if lo < 0 or hi < lo:
        raise DesignError(f"delay_samples = {delay_samples} is not a range of non-negative integers")
    d = int(rng.integers(lo, hi + 1))
    c = float(np.exp(float(pole_sigma) * rng.standard_normal())) if pole_sigma > 0 else 1.0
    Ap, Bp = scale_poles(A, B, c)
    Bp, Dp = Bp @ Gam, D @ Gam
    if d > 0:  # delay line at the input: w[k+1] = [u; w_1..w_{d-1}], the plant sees w_d
        ng = A.shape[0]
        nd = d * n
        Sh = np.zeros((nd, nd))
        for k in range(d - 1):
            Sh[(k + 1) * n:(k + 2) * n, k * n:(k + 1) * n] = np.eye(n)
        last = np.zeros((n, nd))
        last[:, (d - 1) * n:] = np.eye(n)
        Ap = np.block([[Ap, Bp @ last], [np.zeros((nd, ng)), Sh]])
        Bp = np.vstack([np.zeros((ng, n)), np.eye(nd)[:, :n]])
        C = np.hstack([C, Dp @ last])
        Dp = np.zeros_like(Dp)
    return PerturbedPlant(StateSpace(Ap, Bp, C, Dp, plant.dt), g, Gam, d, c)

