"""The mixed-sensitivity weights of :mod:`marths.control.robust`, the DOF scaling, and the Tustin map they are seen through.

:func:`bilinear_d2c` / :func:`bilinear_c2d` (the exact Tustin pair between the discrete plant and the continuous
design), :func:`warped_frequency`, :class:`MixedSensitivityWeights` (W1 on S, W2 on K S, W3 on T) and
:func:`output_scales` (Bryson's values of the LQG, thesis 6.4.6). Design time only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DesignError
from ..keys import per_item
from .design import _ROT, LQGParameters

# ----------------------------------------------------------------------------------------------- bilinear transform
def bilinear_d2c(A, B, C, D, dt: float):
    """Continuous equivalent of a discrete system by the inverse Tustin (bilinear) map z = (1 + s dt/2)/(1 - s dt/2).

    With h = dt/2 and N = (A + I)^-1: Ac = (1/h) N (A - I), Bc = sqrt(2/h) N B, Cc = sqrt(2/h) C N,
    Dc = D - C N B (the state scaled symmetrically; the transfer function is G_c(s) = G_d((1 + h s)/(1 - h s))).
    Needs A + I invertible (no discrete pole at z = -1, which would map to s = infinity).
    """
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D))
    n = A.shape[0]
    h = 0.5 * float(dt)
    eye = np.eye(n)
    if n == 0:
        return A, B.reshape(0, D.shape[1]), C.reshape(D.shape[0], 0), D.copy()
    Api = A + eye
    if np.linalg.cond(Api) > 1e12:
        raise DesignError("the discrete system has a pole at z = -1; its Tustin continuous equivalent is improper")
    NA = np.linalg.solve(Api, A - eye)
    NB = np.linalg.solve(Api, B)
    CN = np.linalg.solve(Api.T, C.T).T
    g = np.sqrt(2.0 / h)
    return NA / h, g * NB, g * CN, D - C @ NB


def bilinear_c2d(A, B, C, D, dt: float):
    """Discrete equivalent of a continuous system by Tustin, the inverse of :func:`bilinear_d2c`.

    With h = dt/2 and M = (I - h A)^-1: Ad = M (I + h A), Bd = sqrt(2h) M B, Cd = sqrt(2h) C M, Dd = D + h C M B;
    the transfer function is G_d(z) = G_c((2/dt)(z - 1)/(z + 1)) (scipy's ``cont2discrete(method="bilinear")`` up to
    a state scaling).
    """
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D))
    n = A.shape[0]
    h = 0.5 * float(dt)
    if n == 0:
        return A, B.reshape(0, D.shape[1]), C.reshape(D.shape[0], 0), D.copy()
    Im = np.eye(n) - h * A
    if np.linalg.cond(Im) > 1e12:
        raise DesignError(f"the continuous system has a pole at s = 2/dt = {2 / dt:g} rad/s; Tustin is singular")
    MA = np.linalg.solve(Im, np.eye(n) + h * A)
    MB = np.linalg.solve(Im, B)
    CM = np.linalg.solve(Im.T, C.T).T
    g = np.sqrt(2.0 * h)
    return MA, g * MB, g * CM, D + h * C @ MB


def warped_frequency(f_hz, dt: float) -> np.ndarray:
    """Continuous frequency (rad/s) at which a Tustin design sees the discrete frequency ``f_hz``:
    w = (2/dt) tan(pi f dt)."""
    return 2.0 / dt * np.tan(np.pi * np.asarray(f_hz, float) * dt)


# ----------------------------------------------------------------------------------------------------- the weights
def _per_dof(value, n: int, what: str) -> np.ndarray:
    """A number > 0 for every DOF or one per DOF -> (n,); a refusal is a DesignError (:func:`marths.keys.per_item`)."""
    return per_item(value, n, what, lo=0.0, lo_open=True, one_list=True, error=DesignError)


@dataclass(frozen=True)
class MixedSensitivityWeights:
    """The weights of the mixed-sensitivity problem, per kept DOF, as continuous first-order filters in s (rad/s).

    * W1 (performance, on S): W1(s) = (s/M + wb)/(s + wb/K1), |W1(0)| = K1 (``w1_dc_gain``, the integral-like
      low-frequency demand |S| <~ gamma/K1), |W1(inf)| = 1/M (``w1_peak``: |S| <~ gamma M at high frequency),
      |W1| ~ 1 at wb = 2 pi ``w1_crossover_hz`` (the bandwidth of disturbance rejection).
    * W2 (control effort, on K S): the constant ``w2`` (scaled units: command per unit error).
    * W3 (robustness, on T): W3(s) = (s/wt + k0)/(s/(wt k_inf) + 1), |W3(0)| = k0 (``w3_dc_gain``),
      |W3(inf)| = k_inf (``w3_hf_gain``), |W3| ~ 1 near wt = 2 pi ``w3_crossover_hz``: |T| <~ gamma/|W3| bounds
      the multiplicative output uncertainty the loop tolerates, |Delta(jw)| < 1/|T(jw)|.

    The arrays hold one value per kept DOF. In the discrete loop these are seen at the warped frequency
    (:func:`warped_frequency`); :meth:`magnitudes` evaluates them there.
    """

    w1_dc_gain: np.ndarray
    w1_crossover_hz: np.ndarray
    w1_peak: np.ndarray
    w2: np.ndarray
    w3_crossover_hz: np.ndarray
    w3_dc_gain: np.ndarray
    w3_hf_gain: np.ndarray

    def systems(self):
        """(W1, W2, W3) as diagonal continuous python-control StateSpace systems (m x m)."""
        import control

        m = len(self.w2)
        w1 = [control.ss(control.tf([1.0 / M, wb], [1.0, wb / K])) for K, wb, M in
              zip(self.w1_dc_gain, 2 * np.pi * self.w1_crossover_hz, self.w1_peak)]
        w3 = [control.ss(control.tf([1.0 / wt, k0], [1.0 / (wt * ki), 1.0])) for wt, k0, ki in
              zip(2 * np.pi * self.w3_crossover_hz, self.w3_dc_gain, self.w3_hf_gain)]
        W1 = control.append(*w1) if m > 1 else w1[0]
        W3 = control.append(*w3) if m > 1 else w3[0]
        W2 = control.ss([], [], [], np.diag(self.w2))
        return W1, W2, W3

    def magnitudes(self, f_hz, dt: float | None = None):
        """|W1|, |W2|, |W3| (nf, m) at ``f_hz``: at the warped frequency of a Tustin design at ``dt``, or at
        w = 2 pi f when ``dt`` is None."""
        f = np.asarray(f_hz, float)
        w = 2 * np.pi * f if dt is None else warped_frequency(f, dt)
        s = 1j * w[:, None]
        wb = 2 * np.pi * self.w1_crossover_hz
        W1 = np.abs((s / self.w1_peak + wb) / (s + wb / self.w1_dc_gain))
        wt = 2 * np.pi * self.w3_crossover_hz
        W3 = np.abs((s / wt + self.w3_dc_gain) / (s / (wt * self.w3_hf_gain) + 1.0))
        W2 = np.broadcast_to(self.w2, W1.shape).copy()
        return W1, W2, W3


def output_scales(n: int, dofs=None, output_scale=None) -> np.ndarray:
    """Scale d (n,) of each DOF for the design: y_s = y / d, u_s = u / d.

    Default (``output_scale`` None): Bryson's maximum acceptable values of the LQG (thesis 6.4.6), ``u_o_mm`` for a
    translation and ``theta_o_deg`` (in rad) for a rotation, so that one scaled unit of every DOF weighs the same; the
    rotations are told by ``dofs.rotational()`` (default the six Cartesian DOFs when n = 6, none otherwise).
    """
    if output_scale is not None:
        return _per_dof(output_scale, n, "output_scale")
    p = LQGParameters()
    if dofs is not None:
        rot = np.asarray(dofs.rotational(), bool)
    elif n == len(_ROT):
        rot = _ROT
    else:
        rot = np.zeros(n, bool)
    if rot.shape != (n,):
        raise DesignError(f"dofs has {rot.size} channels, the plant {n}")
    return np.where(rot, np.radians(p.theta_o_deg), p.u_o_mm)

