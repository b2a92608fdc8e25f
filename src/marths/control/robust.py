"""Robust MIMO feedback beside the LQG of thesis 6.4: H-infinity mixed sensitivity, robustness figures, perturbed plants.

The feedback here is designed from the same plant model as the LQG regulator of :func:`marths.control.design.design_lqg`
(the setup's plant J^+ G_q(z) J, eq. 5.75) and has the same interface: a strictly proper discrete system (A, B, C) with
input the tracking error e = y - r in the setup's DOFs and output the feedback command u_fb, so that
:class:`marths.control.compensators.FeedforwardFeedback` runs it unchanged (u = u_ff + u_fb).

Sign convention (identical to the LQG's): the loop is u = K(z) (y - r), y = G(z) u, so the output sensitivity is
S = (I - G K)^-1 and the complementary sensitivity T = I - S = -G K (I - G K)^-1. A controller K_std of the textbook
negative-feedback loop u = K_std (r - y) is K = -K_std here, and S = (I + G K_std)^-1.

* :func:`hinf_mixed_sensitivity` -- the H-infinity mixed-sensitivity design min || [W1 S; W2 K S; W3 T] ||_inf with
  python-control's ``augw`` + ``hinfsyn`` (SLICOT SB10AD), on the Tustin (bilinear) continuous equivalent of the
  discrete plant, the controller mapped back by Tustin at the loop's dt (exact: the bilinear map takes the unit circle
  onto the imaginary axis, so the discrete loop has the same H-infinity norm as the designed one, with the weights
  seen at the warped frequency w = (2/dt) tan(pi f dt)).
* :func:`compare_robustness` -- nominal and perturbed closed-loop stability, peak |S| and |T| and the disk margin of
  any set of controllers in this convention.
* :func:`perturb_plant` -- the uncertainty model: per-actuator gain, extra transport delay, scaled poles.
* :func:`hinf_feedback_compensator` -- the feedforward of Section 6.3 plus the H-infinity feedback, ready to run.

Design time only (python-control, slycot, scipy); the loop never imports this module.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from ..keys import Key, check_options
from ..errors import ConfigError, DesignError
from ..lti import StateSpace
from .design import _ROT, LQGParameters, condensation_matrix

#: default frequency grid of the robustness figures: 600 log-spaced points from 0.01 Hz to just below Nyquist
_N_GRID = 600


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
    v = np.asarray(value, float).ravel()
    if v.size == 1:
        v = np.full(n, float(v[0]))
    if v.size != n:
        raise DesignError(f"{what} has {v.size} values for {n} DOFs")
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise DesignError(f"{what} must be positive and finite, got {v.tolist()}")
    return v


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


# ------------------------------------------------------------------------------------------------- loop evaluation
def _as_abcd(sys):
    """(A, B, C, D, dt) of a marths StateSpace, a python-control StateSpace/TransferFunction or a tuple (A, B, C, D)."""
    if isinstance(sys, StateSpace):
        return (np.asarray(sys.A, float), np.asarray(sys.B, float), np.asarray(sys.C, float),
                np.asarray(sys.D, float), sys.dt)
    if isinstance(sys, PerturbedPlant):
        return _as_abcd(sys.plant)
    if isinstance(sys, (tuple, list)):
        if len(sys) not in (3, 4):
            raise DesignError("a controller given as a tuple is (A, B, C) or (A, B, C, D)")
        A, B, C = (np.atleast_2d(np.asarray(m, float)) for m in sys[:3])
        D = np.zeros((C.shape[0], B.shape[1])) if len(sys) == 3 else np.atleast_2d(np.asarray(sys[3], float))
        return A.reshape(B.shape[0], B.shape[0]), B, C.reshape(D.shape[0], B.shape[0]), D, None
    import control

    if isinstance(sys, control.TransferFunction):
        sys = control.ss(sys)
    if isinstance(sys, control.StateSpace):
        dt = sys.dt if sys.dt not in (True, 0, None) else None
        return (np.asarray(sys.A, float), np.asarray(sys.B, float), np.asarray(sys.C, float),
                np.asarray(sys.D, float), dt)
    raise DesignError(f"cannot read a state-space system from {type(sys).__name__}")


def _freqresp(A, B, C, D, z) -> np.ndarray:
    """C (z I - A)^-1 B + D at each z: (nf, p, m)."""
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (len(z),) + D.shape).copy()
    # one eigen-decomposition instead of a solve per frequency when A is diagonalizable and well conditioned
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e6:
        Bt = np.linalg.solve(V, B)
        Ct = C @ V
        return np.einsum("pk,fk,km->fpm", Ct, 1.0 / (z[:, None] - lam[None, :]), Bt) + D
    eye = np.eye(n)
    return np.array([C @ np.linalg.solve(zk * eye - A, B) + D for zk in z])


def loop_eigenvalues(plant, controller) -> np.ndarray:
    """Eigenvalues of the discrete loop u = K(z) (y - r), y = G(z) u with r = 0 (the convention of this module).

    Both may have direct feedthrough (the loop must then be well posed, I - D_K D_G invertible).
    """
    A, B, C, Dg, _ = _as_abcd(plant)
    Ak, Bk, Ck, Dk, _ = _as_abcd(controller)
    m = B.shape[1]
    if Ck.shape[0] != m or Bk.shape[1] != C.shape[0]:
        raise DesignError(f"the controller is {Ck.shape[0]}x{Bk.shape[1]}, the plant {C.shape[0]}x{m}")
    E = np.eye(m) - Dk @ Dg
    if np.linalg.cond(E) > 1e12:
        raise DesignError("the loop is not well posed (I - D_K D_G is singular)")
    Ei = np.linalg.inv(E)  # u = Ei (Ck xk + Dk C x)
    Acl = np.block([[A + B @ Ei @ Dk @ C, B @ Ei @ Ck],
                    [Bk @ (C + Dg @ Ei @ Dk @ C), Ak + Bk @ Dg @ Ei @ Ck]])
    return np.linalg.eigvals(Acl)


def sensitivities(plant, controller, f_hz, dt: float, input_side: bool = False):
    """(S, T, K S) at ``f_hz`` (each (nf, n, n)) of the loop u = K (y - r): S = (I - G K)^-1, T = I - S,
    K S the map from an output disturbance to the command (sign aside). With ``input_side`` the loop broken at the
    plant input instead: S_i = (I - K G)^-1, T_i = I - S_i, and G S_i."""
    z = np.exp(2j * np.pi * np.asarray(f_hz, float) * dt)
    G = _freqresp(*_as_abcd(plant)[:4], z)
    K = _freqresp(*_as_abcd(controller)[:4], z)
    if input_side:
        eye = np.eye(G.shape[2])
        S = np.linalg.inv(eye[None] - K @ G)
        return S, eye[None] - S, G @ S
    eye = np.eye(G.shape[1])
    S = np.linalg.inv(eye[None] - G @ K)
    return S, eye[None] - S, K @ S


def default_grid(dt: float, n: int = _N_GRID) -> np.ndarray:
    """``n`` log-spaced frequencies (Hz) from 0.01 Hz to 0.999 of Nyquist."""
    return np.logspace(-2.0, np.log10(0.999 * 0.5 / dt), n)


def _sigma_max(M: np.ndarray) -> np.ndarray:
    return np.linalg.svd(M, compute_uv=False)[..., 0]


# ---------------------------------------------------------------------------------------------------- H-infinity
@dataclass
class HinfDesign:
    """Result of :func:`hinf_mixed_sensitivity`: the discrete controller e -> u_fb and its checks.

    ``peak_S``/``peak_T`` are the largest singular values of S and T over ``f_hz`` in the design's scaled DOFs
    (y / ``scale``; a diagonal scaling leaves the diagonal entries unchanged, ``peak_S_diag`` is max_i |S_ii|).
    ``gamma_opt`` is the optimum of the H-infinity problem, ``gamma`` the bound of the full-order controller
    returned by the synthesis (``gamma_relax`` gamma_opt), ``gamma_achieved`` the weighted norm
    max_f sigma_max([W1 S; W2 K S; W3 T]) of the implemented (possibly reduced) discrete loop over the dense grid.
    """

    controller: StateSpace        # (A, B, C, 0): input e = y - r (n), output u_fb (n), the setup's units
    gamma: float                  # the synthesis' bound on the full-order loop, gamma_relax * gamma_opt
    gamma_opt: float              # the optimal gamma (SB10AD's bisection)
    gamma_achieved: float         # weighted norm of the implemented loop on the grid (<= gamma unless reduced)
    keep: list[int]
    scale: np.ndarray             # (n,) DOF scales of the design, y_s = y / scale
    weights: MixedSensitivityWeights
    full_order: int               # order of hinfsyn's controller plus the one-sample output delay
    peak_S: float
    peak_T: float
    peak_S_diag: float
    peak_S_hz: float
    peak_T_hz: float
    f_hz: np.ndarray = field(repr=False)
    closed_loop_eigenvalues: np.ndarray = field(repr=False)
    rcond: np.ndarray = field(repr=False, default=None)
    continuous_controller: object = field(repr=False, default=None)   # python-control, scaled DOFs, textbook sign

    @property
    def order(self) -> int:
        return self.controller.n_states

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.closed_loop_eigenvalues))) if self.closed_loop_eigenvalues.size else 0.0

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def sensitivity_bound(self, f_hz, gamma: float | None = None) -> np.ndarray:
        """gamma / |W1_i| (nf, m) at ``f_hz`` (warped): the bound the weights put on row i of the scaled S of the
        kept DOFs, ||W1 S||_inf <= gamma."""
        W1, _, _ = self.weights.magnitudes(f_hz, self.controller.dt)
        return (self.gamma if gamma is None else gamma) / W1

    def scaled_sensitivity(self, plant, f_hz) -> np.ndarray:
        """The scaled S of the kept DOFs, D^-1 S D restricted to ``keep`` (nf, m, m), of this controller on ``plant``."""
        S, _, _ = sensitivities(plant, self.controller, f_hz, self.controller.dt)
        d = self.scale
        Ss = S / d[None, :, None] * d[None, None, :]
        return Ss[:, self.keep][:, :, self.keep]


def _weighted_norm(Ps, Kd, weights, f_hz, dt):
    """max over f of sigma_max([W1 S; W2 K S; W3 T]) of the scaled discrete loop (standard sign: u = K_std (r - y))."""
    Sn, Tn, KSn = sensitivities(Ps, (Kd[0], Kd[1], -Kd[2], -Kd[3]), f_hz, dt)  # K_std -> this module's sign
    W1, W2, W3 = weights.magnitudes(f_hz, dt)
    M = np.concatenate([W1[:, :, None] * Sn, W2[:, :, None] * KSn, W3[:, :, None] * Tn], axis=1)
    return float(np.max(_sigma_max(M)))


def _synthesize(Gaug, m: int, gamma_relax: float, solver: str):
    """(K, gamma, gamma_opt, rcond) of the H-infinity problem on the augmented plant, ``m`` measurements/controls.

    ``solver = "hinfsyn"``: python-control's ``hinfsyn`` as it is (SB10AD's gamma iteration, bisection then scan,
    from gamma = 1e100), its gamma-optimal controller. ``solver = "sb10ad"`` (default): the same SLICOT routine,
    called with a finite starting gamma (the first admissible of 1, 10, 100, ... by a suboptimal solve), bisection
    to the optimum gamma_opt, then the central suboptimal controller at gamma = ``gamma_relax`` gamma_opt: the same
    problem without hinfsyn's long descent from 1e100 (minutes for a six-DOF plant), and a controller that is not at
    the optimum's edge, where the X-Riccati solution blows up and the controller gets very fast poles.
    """
    import control
    from slycot import sb10ad

    if solver == "hinfsyn":
        K, _, gam, rcond = control.hinfsyn(Gaug, m, m)
        return K, float(gam), float(gam), np.asarray(rcond)
    if solver != "sb10ad":
        raise DesignError(f"solver = '{solver}' is not known (sb10ad, hinfsyn)")
    if not gamma_relax >= 1.0:
        raise DesignError(f"gamma_relax = {gamma_relax} must be >= 1")
    n, nw, nz = Gaug.nstates, Gaug.ninputs, Gaug.noutputs
    args = (n, nw, nz, m, m)
    mats = tuple(np.asarray(x, float) for x in (Gaug.A, Gaug.B, Gaug.C, Gaug.D))
    g0, last = None, None
    for g in 10.0 ** np.arange(0, 9):
        try:
            sb10ad(*args, g, *mats, job=4)
            g0 = g
            break
        except Exception as exc:  # not admissible at this gamma (info 6-8) or a structural failure (info 1-5)
            last = exc
            if getattr(exc, "info", 6) not in (6, 7, 8, 12):
                raise
    if g0 is None:
        raise DesignError(f"hinfsyn failed: no admissible controller up to gamma = 1e8 ({last})")
    out = sb10ad(*args, g0, *mats, job=1, gtol=1e-4)
    gamma_opt = float(out[0])
    gamma = gamma_opt * float(gamma_relax)
    for _ in range(20):  # the central controller at gamma (nudged up if the Riccati solutions are borderline)
        try:
            out = sb10ad(*args, gamma, *mats, job=4)
            break
        except Exception as exc:
            if getattr(exc, "info", 0) not in (6, 7, 8, 12):
                raise
            gamma *= 1.01
    else:
        raise DesignError(f"hinfsyn failed: no central controller found near gamma = {gamma_opt:g}")
    K = control.ss(out[1], out[2], out[3], out[4])
    return K, float(gamma), gamma_opt, np.asarray(out[9])


def hinf_mixed_sensitivity(plant: StateSpace, keep: list[int] | None = None, *, w1_dc_gain=1e3,
                           w1_crossover_hz=5.0, w1_peak=2.0, w2=0.05, w3_crossover_hz=40.0, w3_dc_gain=0.1,
                           w3_hf_gain=10.0, dofs=None, output_scale=None, max_order: int = 30,
                           reduction_tolerance: float = 0.05, gamma_relax: float = 1.05, solver: str = "sb10ad",
                           f_hz=None) -> HinfDesign:
    """H-infinity mixed-sensitivity feedback on the tracking error, min_K || [W1 S; W2 K S; W3 T] ||_inf.

    Parameters
    ----------
    plant : the discrete plant in the setup's DOFs (:func:`marths.control.design.setup_plant`), strictly proper
        or not.
    keep : the DOFs kept when one is condensed (as :func:`~marths.control.design.design_lqg`); the controller of the
        kept DOFs is embedded, u_fb = T K_bar T^T e, and a condensed DOF gets no feedback.
    w1_dc_gain, w1_crossover_hz, w1_peak, w2, w3_crossover_hz, w3_dc_gain, w3_hf_gain : the weights, each a scalar
        or one value per DOF of the setup (:class:`MixedSensitivityWeights` says what each means).
    dofs : the setup's DOFs (which are rotations, for the default scaling).
    output_scale : per-DOF scale of the design (:func:`output_scales`; default Bryson's values of the LQG).
    max_order : the controller is reduced (balanced truncation of the continuous controller, ``control.balred``)
        when its order (hinfsyn's plus the m delay states) exceeds this: reduced orders are tried from
        ``max_order`` up, and the first whose loop is stable and whose weighted norm is within
        ``reduction_tolerance`` of gamma is kept (the full order when none is).
    gamma_relax, solver : how the H-infinity problem is solved (:func:`_synthesize`): by default the central
        controller at 1.05 times the optimal gamma; ``solver="hinfsyn"`` calls ``control.hinfsyn`` itself (the
        gamma-optimal controller; slow for the six-DOF plant).
    f_hz : the grid of the reported peaks (default :func:`default_grid`).

    Method
    ------
    1. The plant of the kept DOFs is scaled, P_s = D^-1 T^T G T D (D = diag(scale)), and given one more sample of
       input delay, P_d = P_s z^-1: the implemented controller is z^-1 K_d, strictly proper as
       :class:`~marths.control.compensators.FeedforwardFeedback` requires (u_fb[k] depends on e up to k-1, like the
       LQG's predictor), and the loop P_s (z^-1 K_d) is exactly the designed loop P_d K_d.
    2. P_d is mapped to continuous time by the inverse Tustin transform (:func:`bilinear_d2c`), augmented with the
       weights (``control.augw``: z = [W1 (w - P u); W2 u; W3 P u], measurement w - P u) and solved by SLICOT's
       SB10AD, the routine of ``control.hinfsyn`` (gamma bisection to the optimum, then the central controller at
       ``gamma_relax`` times it).
    3. The continuous controller is reduced if needed, mapped back by Tustin at dt (:func:`bilinear_c2d`), delayed
       one sample, unscaled and given this module's sign: K = -T D (z^-1 K_d) D^-1 T^T.

    Raises :class:`DesignError` when hinfsyn fails (its SLICOT message is passed on) or the loop on ``plant`` is not
    stable.
    """
    import control  # design time only

    dt = float(plant.dt)
    A, B, C, D = (np.asarray(x, float) for x in (plant.A, plant.B, plant.C, plant.D))
    n = B.shape[1]
    if C.shape[0] != n:
        raise DesignError(f"the plant is {C.shape[0]}x{n}; mixed sensitivity needs as many outputs as inputs")
    keep = list(range(n)) if keep is None else sorted(int(k) for k in keep)
    m = len(keep)
    Tm = condensation_matrix(keep, n)
    scale = output_scales(n, dofs, output_scale)
    dk = scale[keep]
    weights = MixedSensitivityWeights(*(_per_dof(v, n, name)[keep] for v, name in (
        (w1_dc_gain, "w1_dc_gain"), (w1_crossover_hz, "w1_crossover_hz"), (w1_peak, "w1_peak"), (w2, "w2"),
        (w3_crossover_hz, "w3_crossover_hz"), (w3_dc_gain, "w3_dc_gain"), (w3_hf_gain, "w3_hf_gain"))))
    nyq = 0.5 / dt
    for name in ("w1_crossover_hz", "w3_crossover_hz"):
        if np.any(getattr(weights, name) >= nyq):
            raise DesignError(f"{name} must be below the Nyquist frequency {nyq:g} Hz")
    # 1. scaled plant of the kept DOFs with one sample of input delay: x+ = [A Bs; 0 0] x + [0; I] u
    Bs = B @ Tm * dk[None, :]
    Cs = (Tm.T @ C) / dk[:, None]
    Ds = (Tm.T @ D @ Tm) / dk[:, None] * dk[None, :]
    ng = A.shape[0]
    Ad = np.block([[A, Bs], [np.zeros((m, ng)), np.zeros((m, m))]])
    Bd = np.vstack([np.zeros((ng, m)), np.eye(m)])
    Cd = np.hstack([Cs, Ds])
    Dd = np.zeros((m, m))
    Ps = (A, Bs, Cs, Ds)
    # 2. continuous equivalent, augmented plant, hinfsyn
    Pc = control.ss(*bilinear_d2c(Ad, Bd, Cd, Dd, dt))
    W1, W2, W3 = weights.systems()
    try:
        with warnings.catch_warnings():  # augw uses python-control's deprecated connect() internally
            warnings.simplefilter("ignore", FutureWarning)
            Gaug = control.augw(Pc, W1, W2, W3)
        Kc, gamma, gamma_opt, rcond = _synthesize(Gaug, m, gamma_relax, solver)
    except DesignError:
        raise
    except Exception as exc:  # slycot raises SlycotArithmeticError / ValueError with SLICOT's explanation
        raise DesignError(f"hinfsyn failed: {' '.join(str(exc).split())[:400]} (relax the weights: lower "
                          "w1_crossover_hz or w1_dc_gain, raise w3_crossover_hz or lower w2)") from None
    f = default_grid(dt) if f_hz is None else np.asarray(f_hz, float)
    fw = default_grid(dt)  # the weighted norm is always checked on the dense grid

    def discretize(K):
        Ak, Bk, Ck, Dk = bilinear_c2d(K.A, K.B, K.C, K.D, dt)
        nk = Ak.shape[0]
        # z^-1 K_d: states [x_k; v_prev], v = Ck x + Dk e, u = v_prev
        A2 = np.block([[Ak, np.zeros((nk, m))], [Ck, np.zeros((m, m))]])
        B2 = np.vstack([Bk, Dk])
        C2 = np.hstack([np.zeros((m, nk)), np.eye(m)])
        return A2, B2, C2, np.zeros((m, m))

    full = discretize(Kc)
    full_order = full[0].shape[0]
    chosen, Kchosen = full, Kc
    if full_order > max_order:
        target = max(max_order - m, 1)
        n_unstable = int(np.sum(np.linalg.eigvals(Kc.A).real >= 0.0))
        for r in range(max(target, n_unstable), Kc.nstates):
            try:
                Kr = control.balred(Kc, r)
            except Exception:  # ab09ad/ab09md refuse an order (e.g. splitting a complex pair): try the next one
                continue
            cand = discretize(Kr)
            if np.max(np.abs(loop_eigenvalues(Ps, (cand[0], cand[1], -cand[2], -cand[3])))) >= 1.0:
                continue
            if _weighted_norm(Ps, cand, weights, fw, dt) <= gamma * (1.0 + reduction_tolerance):
                chosen, Kchosen = cand, Kr
                break
    gamma_achieved = _weighted_norm(Ps, chosen, weights, fw, dt)
    # 3. unscale, embed, sign: K = -T D K_s D^-1 T^T
    A2, B2, C2, _ = chosen
    ctrl = StateSpace(A2, (B2 / dk[None, :]) @ Tm.T, -(Tm @ (C2 * dk[:, None])), np.zeros((n, n)), dt)
    eig = loop_eigenvalues(plant, ctrl)
    S, T, _ = sensitivities(plant, ctrl, f, dt)
    Ssc = (S / scale[None, :, None] * scale[None, None, :])[:, keep][:, :, keep]
    Tsc = (T / scale[None, :, None] * scale[None, None, :])[:, keep][:, :, keep]
    sS, sT = _sigma_max(Ssc), _sigma_max(Tsc)
    design = HinfDesign(ctrl, gamma, gamma_opt, gamma_achieved, keep, scale, weights, full_order, float(sS.max()),
                        float(sT.max()), float(np.max(np.abs(np.diagonal(Ssc, axis1=1, axis2=2)))),
                        float(f[np.argmax(sS)]), float(f[np.argmax(sT)]), f, eig, np.asarray(rcond), Kchosen)
    if not design.stable:
        raise DesignError(f"H-infinity closed loop is unstable (spectral radius {design.spectral_radius:.6f} >= 1)")
    return design


# -------------------------------------------------------------------------------------------- perturbed plants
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


# ------------------------------------------------------------------------------------------------ the comparison
def _disk(peak_s_minus_t: float):
    """Balanced disk margin alpha = 2 / ||S - T||_inf and the gain (dB) and phase (deg) variations it guarantees."""
    alpha = 2.0 / peak_s_minus_t if peak_s_minus_t > 0 else np.inf
    if alpha >= 2.0:
        gm = np.inf
    else:
        gm = float(20 * np.log10((2 + alpha) / (2 - alpha)))
    pm = float(np.degrees(2 * np.arctan(alpha / 2)))
    return float(alpha), gm, pm


def compare_robustness(plant, controllers: dict, perturbed_plants=(), f_hz=None, *, scale=None, dofs=None,
                       keep=None) -> dict:
    """Robustness figures of each feedback controller (this module's convention: input e = y - r, output u_fb).

    Parameters
    ----------
    plant : the nominal discrete plant (marths or python-control StateSpace).
    controllers : {name: controller}, each an (A, B, C[, D]) tuple, a marths StateSpace or a python-control system.
    perturbed_plants : plants of :func:`perturb_plant` (or any discrete plants of the same inputs and outputs).
    f_hz : frequency grid (Hz) of the peaks (default :func:`default_grid`). The peaks are maxima over the grid, so
        lower bounds of the H-infinity norms.
    scale, dofs : the peaks of the singular values are taken in the DOFs scaled by ``scale``
        (:func:`output_scales`, default Bryson's values of the LQG), y_s = y / scale; a diagonal scaling leaves the
        diagonal entries unchanged, reported as ``peak_S_diag``. ``keep``: the DOFs that have feedback (default
        all); S is restricted to them (a condensed DOF has S = 1 and is left out).

    Returns {name: figures}, figures a JSON-ready dict:

    * ``order``, ``spectral_radius``, ``stable``: the nominal discrete closed loop (eigenvalues of the
      interconnection; stable when all are inside the unit circle).
    * ``peak_S``, ``peak_S_hz``, ``peak_T``, ``peak_T_hz``: max over f of sigma_max of the scaled S and T;
      ``peak_S_diag``: max over f and i of |S_ii|.
    * ``modulus_margin`` = 1 / peak_S: the smallest distance of the return difference I - G K to singularity
      (the multivariable Nyquist-point distance).
    * ``disk_margin``: the stability margin reported, the balanced (skew 0) multiloop output disk margin
      alpha = 2 / max_f sigma_max(S - T) (Seiler, Packard and Gahinet 2020): the loop stays stable for simultaneous
      complex gain-phase variations of every output within that disk; ``disk_gain_margin_db`` (+/-) and
      ``disk_phase_margin_deg`` (+/-) are what it guarantees.
    * ``peak_Si``, ``input_disk_margin``, ``input_disk_gain_margin_db``, ``input_disk_phase_margin_deg``: the same
      with the loop broken at the plant input, S_i = (I - K G)^-1 (scaled alike; the inputs are in the DOFs'
      units too): the margin for the actuator-side gain and phase uncertainty of :func:`perturb_plant`.
    * ``perturbed``: per perturbed plant {``stable``, ``spectral_radius``, ``peak_S``} (peak_S of an unstable loop is
      the peak of its frequency response and means little); ``perturbed_stable_fraction``;
      ``perturbed_peak_S_median``: the median of peak_S over all perturbed plants with an unstable loop counted as
      infinite (so it is infinite when half of them or more are unstable).
    """
    A, B, C, D, pdt = _as_abcd(plant)
    dt = float(pdt if pdt is not None else getattr(plant, "dt"))
    n = B.shape[1]
    f = default_grid(dt) if f_hz is None else np.asarray(f_hz, float)
    sc = output_scales(n, dofs, scale)
    kp = list(range(n)) if keep is None else list(keep)

    def peaks(P, K):
        S, T, _ = sensitivities(P, K, f, dt)
        S = (S / sc[None, :, None] * sc[None, None, :])[:, kp][:, :, kp]
        T = (T / sc[None, :, None] * sc[None, None, :])[:, kp][:, :, kp]
        return S, T

    out = {}
    for name, K in controllers.items():
        Kabcd = _as_abcd(K)
        if Kabcd[4] is not None and abs(Kabcd[4] - dt) > 1e-12 * dt:
            raise DesignError(f"controller '{name}' is sampled at {Kabcd[4]:g} s, the plant at {dt:g} s")
        Kabcd = Kabcd[:4]
        eig = loop_eigenvalues((A, B, C, D), Kabcd)
        rho = float(np.max(np.abs(eig))) if eig.size else 0.0
        S, T = peaks((A, B, C, D), Kabcd)
        sS, sT = _sigma_max(S), _sigma_max(T)
        sST = _sigma_max(S - T)
        alpha, gm, pm = _disk(float(sST.max()))
        Si, Ti, _ = sensitivities((A, B, C, D), Kabcd, f, dt, input_side=True)
        Si = (Si / sc[None, :, None] * sc[None, None, :])[:, kp][:, :, kp]
        Ti = (Ti / sc[None, :, None] * sc[None, None, :])[:, kp][:, :, kp]
        sSi = _sigma_max(Si)
        alpha_i, gm_i, pm_i = _disk(float(_sigma_max(Si - Ti).max()))
        per = []
        for Pp in perturbed_plants:
            Pabcd = _as_abcd(Pp)[:4]
            e = loop_eigenvalues(Pabcd, Kabcd)
            r = float(np.max(np.abs(e))) if e.size else 0.0
            Sp, _ = peaks(Pabcd, Kabcd)
            per.append({"stable": bool(r < 1.0), "spectral_radius": r, "peak_S": float(_sigma_max(Sp).max())})
        vals = np.array([p["peak_S"] if p["stable"] else np.inf for p in per])
        out[name] = {
            "order": int(Kabcd[0].shape[0]), "spectral_radius": rho, "stable": bool(rho < 1.0),
            "peak_S": float(sS.max()), "peak_S_hz": float(f[np.argmax(sS)]),
            "peak_T": float(sT.max()), "peak_T_hz": float(f[np.argmax(sT)]),
            "peak_S_diag": float(np.max(np.abs(np.diagonal(S, axis1=1, axis2=2)))),
            "modulus_margin": float(1.0 / sS.max()),
            "disk_margin": alpha, "disk_gain_margin_db": gm, "disk_phase_margin_deg": pm,
            "peak_Si": float(sSi.max()), "input_disk_margin": alpha_i, "input_disk_gain_margin_db": gm_i,
            "input_disk_phase_margin_deg": pm_i,
            "perturbed": per,
            "perturbed_stable_fraction": float(np.mean([p["stable"] for p in per])) if per else float("nan"),
            "perturbed_peak_S_median": float(np.median(vals)) if per else float("nan"),
        }
    return out


# ------------------------------------------------------------------------------------------------ the compensator
def hinf_feedback_compensator(ff_coef, plant: StateSpace, dt: float, dofs=None, *, keep=None,
                              return_design: bool = False, **weights):
    """The feedforward of Section 6.3 plus the H-infinity feedback: a ready-to-run
    :class:`~marths.control.compensators.FeedforwardFeedback` (u = u_ff + u_fb, u_fb = K(z) (y - r)).

    ``ff_coef`` (n, n, 4) is the feedforward's polynomial (:func:`marths.control.design.design_feedforward`'s
    ``coef``), ``plant`` the discrete design plant in the setup's DOFs at ``dt``, ``dofs`` the setup's DOFs.
    ``keep`` (default: the DOFs whose row or column of ``ff_coef`` is not all zero, i.e. not condensed by the
    feedforward) and ``weights`` (the keywords of :func:`hinf_mixed_sensitivity`) go to the design. With
    ``return_design`` the result is (compensator, :class:`HinfDesign`).
    """
    from .compensators import FeedforwardFeedback

    if abs(float(plant.dt) - float(dt)) > 1e-12 * float(dt):
        raise DesignError(f"the plant is sampled at {plant.dt:g} s, the loop at {dt:g} s")
    coef = np.asarray(ff_coef, float)
    if keep is None:
        active = np.any(coef != 0, axis=(1, 2)) | np.any(coef != 0, axis=(0, 2))
        keep = [i for i in range(coef.shape[0]) if active[i]] or None
    design = hinf_mixed_sensitivity(plant, keep, dofs=dofs, **weights)
    c = design.controller
    comp = FeedforwardFeedback(coef, dt, c.A, c.B, c.C, dofs=dofs)
    return (comp, design) if return_design else comp


HINF_KEYS = {
    "w1_crossover_hz": Key("float", 5.0, "performance weight W1 on S: its crossover, Hz (|S| below 1 under it)", 0.0,
                           1e4, lo_open=True),
    "w1_dc_gain": Key("float", 1e3, "W1 at DC (1 / the steady-state |S| allowed)", 1.0, 1e9),
    "w1_peak": Key("float", 2.0, "largest |S| W1 allows at high frequency", 1.0, 100.0),
    "w2": Key("float", 0.05, "control-effort weight W2 on K S (constant)", 0.0, 1e6, lo_open=True),
    "w3_crossover_hz": Key("float", 40.0, "robustness weight W3 on T: its crossover, Hz", 0.0, 1e4, lo_open=True),
    "max_order": Key("int", 30, "the controller is reduced (balanced truncation) above this order", 1, 1000),
}


def ff_hinf_factory(options: dict, ctx):
    """Registry factory ``ff+hinf``: the feedforward of the plant model (as ``ff``) plus the H-infinity
    mixed-sensitivity feedback designed on the same model in the setup's DOFs."""
    from ..plant.design_model import design_model
    from . import design as _design
    from .model_based import model_based_compensator

    opts = check_options(HINF_KEYS, dict(options or {}), "compensation.ff+hinf")
    ff, info = model_based_compensator("ff", ctx, design_model)
    plant = getattr(ctx, "design_plant", None)
    if plant is None:
        cmd_map = getattr(ctx.setup, "command_map", None)
        plant = _design.setup_plant(ctx.setup, design_model(ctx.plant), ctx.dt, None if cmd_map is None else cmd_map[0])
    try:
        comp, d = hinf_feedback_compensator(ff.coef, plant, ctx.dt, ctx.setup.dofs, return_design=True, **opts)
    except DesignError as exc:
        raise ConfigError(f"compensation.ff+hinf: {exc}") from None
    comp.name = "ff+hinf"
    info.update({"mode": "ff+hinf", "hinf_gamma": d.gamma, "hinf_order": d.controller.n_states,
                 "hinf_spectral_radius": d.spectral_radius,
                 "lqg_A": d.controller.A, "lqg_B": d.controller.B, "lqg_C": d.controller.C})
    return comp, info
