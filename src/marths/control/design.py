"""Design-time algorithms of the outer-loop compensators (thesis Sections 5.6.5, 6.3, 6.4).

Everything here runs before a test, from a plant model: the Cartesian plant built from the actuator models and the
Jacobian (eq. 5.75), the condensation of a weakly observable DOF (5.121)-(5.123), (6.17)-(6.18), the inverse-based
feedforward fitted to k_ij(s) = a + b s + c s^2 + d s^3 (6.7)-(6.8), and the LQG regulator on the plant augmented with
the Kanai-Tajimi input filter and the Butterworth output filter (6.19)-(6.50). The loop never imports this module.

Units: Cartesian signals in mm and rad (the design parameters given in degrees are converted here).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import linalg, signal

from ..errors import DesignError
from ..lti import StateSpace, scaled_realization, zoh
from ..platform.geometry import CARTESIAN_DOFS as DOF_NAMES
from ..sysid.spectra import choose_condensation  # noqa: F401  (the condensation of 6.3.2 lives with the FRF analysis)

_ROT = np.array([False, False, False, True, True, True])


def cartesian_plant(actuators, J_act: np.ndarray, dt: float) -> StateSpace:
    """Cartesian plant G(z) = J^-1 diag(G_i(z)) J from the actuator models and the actuator Jacobian, eq. (5.75).

    Each actuator model is discretized exactly (ZOH) at ``dt``; commands go through the linearized IKT (q = J u) and
    strokes come back through the linearized FKT (u = J^-1 q). ``J_act`` is in mm/mm and mm/rad.
    """
    blocks = [m.discrete(dt) for m in actuators]
    A = linalg.block_diag(*[b[0] for b in blocks])
    Bq = linalg.block_diag(*[b[1][:, None] for b in blocks])
    Cq = linalg.block_diag(*[b[2][None, :] for b in blocks])
    Jinv = np.linalg.inv(J_act)
    return StateSpace(A, Bq @ J_act, Jinv @ Cq, np.zeros((6, 6)), dt)


def setup_plant(setup, model, dt: float, command_map=None) -> StateSpace:
    """The plant in the setup's DOFs, G_u(z) = J^+ G_q(z) J with J = dq/du at home (eq. 5.75 for any setup).

    ``model`` is the actuator-space plant q -> strokes as a python-control discrete system (``plant.lti()``) at
    ``dt``; commands go through the linearized inverse (q = J u) and strokes come back through the linearized forward
    transformation (u = J^+ q; J^-1 when square). With a command map A (calibration), the plant is G_u A.
    """
    n = len(setup.dofs)
    J = np.asarray(setup.jacobian(np.zeros(n)), float)
    if J.shape != (len(setup.actuators), n):
        raise DesignError(f"the setup's Jacobian is {J.shape}, expected ({len(setup.actuators)}, {n})")
    Jp = np.linalg.inv(J) if J.shape[0] == J.shape[1] else np.linalg.pinv(J)
    A, B, C, D = (np.asarray(m, float) for m in (model.A, model.B, model.C, model.D))
    if B.shape[1] != J.shape[0] or C.shape[0] != J.shape[0]:
        raise DesignError(f"the plant model has {B.shape[1]} inputs and {C.shape[0]} outputs, the setup "
                          f"{J.shape[0]} actuators")
    mdt = float(model.dt) if model.dt not in (None, True) else dt
    if abs(mdt - dt) > 1e-12 * dt:
        raise DesignError(f"the plant model is sampled at {mdt:g} s, the loop at {dt:g} s")
    Bu, Cu, Du = B @ J, Jp @ C, Jp @ D @ J
    if command_map is not None:
        Acm = np.asarray(command_map, float)
        Bu, Du = Bu @ Acm, Du @ Acm
    return StateSpace(A, Bu, Cu, Du, dt)


def condensation_matrix(keep: list[int], n: int = 6) -> np.ndarray:
    """T (n x len(keep)) of the kinematic constraint u = T u_bar, eq. (5.121): the DOFs not kept are held at zero."""
    T = np.zeros((n, len(keep)))
    for j, i in enumerate(keep):
        T[i, j] = 1.0
    return T


def fit_polynomial_inverse(Kinv: np.ndarray, f_hz: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Fit each entry of an inverse FRF to k_ij(s) = a + b s + c s^2 + d s^3, eqs. (6.7)-(6.8).

    Weighted least squares over the frequencies ``f_hz`` with s = j omega: the real part a - c omega^2 and the
    imaginary part b omega - d omega^3 separate into two small real problems per entry. Returns coefficients
    (n, m, 4) ordered (a, b, c, d) = (s^0, s^1, s^2, s^3).
    """
    w = 2 * np.pi * np.asarray(f_hz, float)
    sw = np.ones_like(w) if weights is None else np.sqrt(np.asarray(weights, float))
    Ar = np.column_stack([np.ones_like(w), -w**2]) * sw[:, None]
    Ai = np.column_stack([w, -w**3]) * sw[:, None]
    # scale columns for conditioning
    sr = np.linalg.norm(Ar, axis=0)
    si = np.linalg.norm(Ai, axis=0)
    n, m = Kinv.shape[1:]
    coef = np.zeros((n, m, 4))
    for i in range(n):
        for j in range(m):
            ac = np.linalg.lstsq(Ar / sr, Kinv[:, i, j].real * sw, rcond=None)[0] / sr
            bd = np.linalg.lstsq(Ai / si, Kinv[:, i, j].imag * sw, rcond=None)[0] / si
            coef[i, j] = [ac[0], bd[0], ac[1], bd[1]]
    return coef


def polynomial_response(coef: np.ndarray, f_hz) -> np.ndarray:
    """Frequency response (nf, n, m) of the polynomial matrix with coefficients (n, m, 4) ordered s^0..s^3."""
    s = 2j * np.pi * np.asarray(f_hz, float)
    powers = np.stack([np.ones_like(s), s, s**2, s**3], axis=-1)  # (nf, 4)
    return np.einsum("ijp,fp->fij", coef, powers)


@dataclass
class FeedforwardDesign:
    """Result of :func:`design_feedforward`."""

    coef: np.ndarray              # (6, 6, 4) full Cartesian polynomial gains, (a, b, c, d)
    keep: list[int]               # DOFs kept in the inverse model (all six unless one was condensed)
    f_hz: np.ndarray              # fit frequencies
    inverse_frf: np.ndarray       # (nf, k, k) inverse FRF of the (condensed) plant that was fitted
    fit_frf: np.ndarray           # (nf, k, k) the fitted polynomial's response
    condition_max: float          # largest condition number of the plant FRF over the band (rotations in deg)
    fit_error: float              # max over the band of ||fit - inverse||_2 / ||inverse||_2
    dof_names: tuple = DOF_NAMES

    @property
    def condensed(self) -> list[str]:
        return [d for i, d in enumerate(self.dof_names) if i not in self.keep]


def design_feedforward(plant: StateSpace, band_hz=(0.1, 20.0), n_freq: int = 200, condense: str = "auto",
                       condition_limit: float = 1e3, dofs=None) -> FeedforwardDesign:
    """Inverse-based MIMO feedforward (Section 6.3) from the plant's frequency response over ``band_hz``.

    The inverse FRF K(jw) = G(jw)^-1 (6.4), (6.6) of the plant, condensed if needed (6.17)-(6.18), is fitted entry by
    entry to a cubic polynomial in s (6.7)-(6.8), weighted by 1/sigma_max(K)^2 so that the fit is relative over the
    band. The condensed DOFs get no feedforward (u_ff = T K_bar T^T r).
    """
    lo, hi = float(band_hz[0]), float(band_hz[1])
    if not (0 < lo < hi < 0.5 / plant.dt):
        raise DesignError(f"compensation.ff_band_hz = [{lo}, {hi}] is out of range (0 < low < high < {0.5 / plant.dt} Hz)")
    f = np.linspace(lo, hi, int(n_freq))
    G = plant.freqresp(f)
    keep, cond = choose_condensation(G, condense, condition_limit, dofs)
    Gk = G[:, keep][:, :, keep]
    Kinv = np.linalg.inv(Gk)
    wts = 1.0 / np.linalg.norm(Kinv, ord=2, axis=(1, 2)) ** 2
    coef_k = fit_polynomial_inverse(Kinv, f, wts)
    fit = polynomial_response(coef_k, f)
    err = float(np.max(np.linalg.norm(fit - Kinv, ord=2, axis=(1, 2)) / np.linalg.norm(Kinv, ord=2, axis=(1, 2))))
    T = condensation_matrix(keep, G.shape[1])
    coef = np.einsum("ik,klp,jl->ijp", T, coef_k, T)
    return FeedforwardDesign(coef, keep, f, Kinv, fit, cond, err, DOF_NAMES if dofs is None else dofs.names)


@dataclass(frozen=True)
class LQGParameters:
    """Design parameters of the LQG regulator, thesis Section 6.4.6 (defaults as printed there)."""

    kt_f_hz: float = 10.0          # Kanai-Tajimi input filter, characteristic frequency (6.50)
    kt_zeta: float = 0.7           # Kanai-Tajimi damping
    bw_f_hz: float = 15.0          # Butterworth output filter cutoff
    bw_order: int = 3              # Butterworth order
    rho: float = 1e-4              # LQR: R = rho * Q_bar
    u_o_mm: float = 2.58           # Bryson's rule, maximum acceptable translation
    theta_o_deg: float = 4.47      # Bryson's rule, maximum acceptable rotation
    sigma_u2_mm2: float = 7e-5     # Kalman: translation variance
    sigma_theta2_deg2: float = 2e-6  # Kalman: rotation variance
    q: float = 10.0                # Kalman: R_v = q Q_w


@dataclass
class LQGDesign:
    """Result of :func:`design_lqg`: the discrete controller e -> u_fb and its checks."""

    controller: StateSpace         # (Ac, Bc, Cc, Dc): input e = y - r (6), output u_fb (6), Cartesian mm / rad
    K: np.ndarray                  # LQR gain of the augmented plant
    L: np.ndarray                  # Kalman (predictor) gain
    keep: list[int]
    closed_loop_eigenvalues: np.ndarray = field(repr=False)
    regulator_eigenvalues: np.ndarray = field(repr=False)
    estimator_eigenvalues: np.ndarray = field(repr=False)

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.closed_loop_eigenvalues)))


def shaping_filters(params: LQGParameters, n_in: int, n_out: int, dt: float):
    """Discrete Kanai-Tajimi input filters (6.50a-b) and Butterworth output filters, one per channel, block-diagonal."""
    wf = 2 * np.pi * params.kt_f_hz
    z = params.kt_zeta
    kt = zoh(np.array([[0.0, 1.0], [-wf**2, -2 * z * wf]]), np.array([[0.0], [1.0]]),
              np.array([[wf**2, 2 * z * wf]]), np.zeros((1, 1)), dt)
    b, a = signal.butter(int(params.bw_order), 2 * np.pi * params.bw_f_hz, analog=True)
    bw = zoh(*scaled_realization(b, a), dt)
    if abs(kt[3][0, 0]) > 0 or abs(bw[3][0, 0]) > 0:
        raise DesignError("shaping filters must be strictly proper")
    F_in = StateSpace(linalg.block_diag(*[kt[0]] * n_in), linalg.block_diag(*[kt[1]] * n_in),
                      linalg.block_diag(*[kt[2]] * n_in), np.zeros((n_in, n_in)), dt)
    F_out = StateSpace(linalg.block_diag(*[bw[0]] * n_out), linalg.block_diag(*[bw[1]] * n_out),
                       linalg.block_diag(*[bw[2]] * n_out), np.zeros((n_out, n_out)), dt)
    return F_in, F_out


def _riccati(fun, *args):
    """Call a python-control Riccati design with slycot, falling back to scipy's solver when slycot refuses."""
    try:
        return fun(*args, method="slycot")
    except Exception:
        return fun(*args, method="scipy")


def design_lqg(plant: StateSpace, params: LQGParameters = LQGParameters(), keep: list[int] | None = None,
               dofs=None) -> LQGDesign:
    """Discrete LQG regulator on the tracking error e = y - r (Section 6.4), designed with python-control.

    The plant (condensed to the ``keep`` DOFs when given) is augmented with the Kanai-Tajimi input filter and the
    Butterworth output filter (Figure 6.6, eqs. 6.44-6.45). LQR: ``dlqr`` with Q = C_a^T Q_bar C_a and R = rho Q_bar,
    Q_bar from Bryson's rule (6.26)-(6.29). Kalman filter: ``dlqe`` with the process noise at the augmented input,
    Q_w = diag(sigma^2) and R_v = q Q_w (6.30)-(6.37). The implemented controller is the LQG of the augmented plant
    with both filters in series, e -> F_out -> LQG -> F_in -> u_fb, so its loop with the plant model is exactly the
    designed one. Raises :class:`DesignError` when that closed loop is not stable. ``dofs`` (default the platform's
    six) says which DOFs are rotations: Bryson's rule and the noise variances use the rotation values for them
    (``theta_o_deg``, ``sigma_theta2_deg2``) and the translation values for the others, in the setup's length unit.
    """
    import control  # design time only

    n = plant.B.shape[1]
    keep = list(range(n)) if keep is None else list(keep)
    T = condensation_matrix(keep, n)
    rot = (_ROT if dofs is None else dofs.rotational())[keep]
    Ag, Bg, Cg = plant.A, plant.B @ T, T.T @ plant.C
    m = len(keep)
    F_in, F_out = shaping_filters(params, m, m, plant.dt)
    ni, ng, no = F_in.n_states, Ag.shape[0], F_out.n_states
    Aa = np.block([
        [F_in.A, np.zeros((ni, ng)), np.zeros((ni, no))],
        [Bg @ F_in.C, Ag, np.zeros((ng, no))],
        [np.zeros((no, ni)), F_out.B @ Cg, F_out.A],
    ])
    Ba = np.vstack([F_in.B, np.zeros((ng, m)), np.zeros((no, m))])
    Ca = np.hstack([np.zeros((m, ni)), np.zeros((m, ng)), F_out.C])
    qbar = np.where(rot, 1.0 / np.radians(params.theta_o_deg) ** 2, 1.0 / params.u_o_mm**2)
    Qbar = np.diag(qbar)
    Q = Ca.T @ Qbar @ Ca
    R = params.rho * Qbar
    Qw = np.diag(np.where(rot, params.sigma_theta2_deg2 * np.radians(1.0) ** 2, params.sigma_u2_mm2))
    Rv = params.q * Qw
    try:
        K, _, Ereg = _riccati(control.dlqr, Aa, Ba, Q, R)
        L, _, Eest = _riccati(control.dlqe, Aa, Ba, Ca, Qw, Rv)
    except Exception as exc:  # python-control raises several types for a failed Riccati solve
        raise DesignError(f"LQG design failed: {' '.join(str(exc).split())}") from None
    K, L = np.asarray(K), np.asarray(L)
    na = Aa.shape[0]
    Acl = Aa - Ba @ K - L @ Ca
    # controller states [x_out, x_hat, x_in]: e -> F_out -> estimator/regulator -> F_in -> u_fb
    Ac = np.block([
        [F_out.A, np.zeros((no, na)), np.zeros((no, ni))],
        [L @ F_out.C, Acl, np.zeros((na, ni))],
        [np.zeros((ni, no)), -F_in.B @ K, F_in.A],
    ])
    Bc = np.vstack([F_out.B, np.zeros((na, m)), np.zeros((ni, m))]) @ T.T
    Cc = T @ np.hstack([np.zeros((m, no)), np.zeros((m, na)), F_in.C])
    ctrl = StateSpace(Ac, Bc, Cc, np.zeros((n, n)), plant.dt)
    eig = closed_loop_eigenvalues(plant, ctrl)
    design = LQGDesign(ctrl, K, L, keep, eig, np.asarray(Ereg), np.asarray(Eest))
    if design.spectral_radius >= 1.0:
        raise DesignError(f"LQG closed loop is unstable (spectral radius {design.spectral_radius:.6f} >= 1); "
                          "increase compensation.rho or compensation.q")
    return design


def output_sensitivity(plant: StateSpace, controller: StateSpace, f_hz) -> np.ndarray:
    """Output sensitivity S = (I - G K)^-1 of the loop u = K(z) e, e = y - r, over ``f_hz``: (nf, 6, 6).

    |S| < 1 where the feedback rejects output disturbances, > 1 where it amplifies them (thesis 6.52-6.60).
    """
    G = plant.freqresp(f_hz)
    K = controller.freqresp(f_hz)
    eye = np.eye(G.shape[1])
    return np.array([np.linalg.inv(eye - g @ k) for g, k in zip(G, K)])


def closed_loop_eigenvalues(plant: StateSpace, controller: StateSpace) -> np.ndarray:
    """Eigenvalues of the discrete loop u = K(z) (y - r), y = G(z) u (r = 0); inside the unit circle when stable."""
    A, B, C = plant.A, plant.B, plant.C
    Ac, Bc, Cc, Dc = controller.A, controller.B, controller.C, controller.D
    if np.any(Dc):
        raise DesignError("controller with direct feedthrough is not supported")
    Acl = np.block([[A, B @ Cc], [Bc @ C, Ac]])
    return np.linalg.eigvals(Acl)
