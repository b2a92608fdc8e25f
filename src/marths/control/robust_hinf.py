"""The H-infinity mixed-sensitivity design of :mod:`marths.control.robust`: min_K || [W1 S; W2 K S; W3 T] ||_inf.

:func:`hinf_mixed_sensitivity` (python-control's ``augw`` and SLICOT's SB10AD on the Tustin continuous equivalent of
the discrete plant, the controller mapped back by Tustin, reduced by balanced truncation when needed) and its result
:class:`HinfDesign`. Design time only.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import DesignError
from ..lti import StateSpace
from .design import condensation_matrix
from .robust_analysis import _scaled, _sigma_max, default_grid, loop_eigenvalues, sensitivities
from .robust_weights import MixedSensitivityWeights, _per_dof, bilinear_c2d, bilinear_d2c, output_scales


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


def _design_weights(n: int, keep: list[int], dt: float, values) -> MixedSensitivityWeights:
    """The weights of the kept DOFs from ``values`` ((value, name) in the order of the fields), each checked."""
    weights = MixedSensitivityWeights(*(_per_dof(v, n, name)[keep] for v, name in values))
    nyq = 0.5 / dt
    for name in ("w1_crossover_hz", "w3_crossover_hz"):
        if np.any(getattr(weights, name) >= nyq):
            raise DesignError(f"{name} must be below the Nyquist frequency {nyq:g} Hz")
    return weights


def _scaled_delayed_plant(A, B, C, D, Tm, dk):
    """Step 1: the scaled plant of the kept DOFs Ps = (A, Bs, Cs, Ds), and Ps with one sample of input delay,
    x+ = [A Bs; 0 0] x + [0; I] u (Ad, Bd, Cd, Dd)."""
    m = len(dk)
    Bs = B @ Tm * dk[None, :]
    Cs = (Tm.T @ C) / dk[:, None]
    Ds = (Tm.T @ D @ Tm) / dk[:, None] * dk[None, :]
    ng = A.shape[0]
    Ad = np.block([[A, Bs], [np.zeros((m, ng)), np.zeros((m, m))]])
    Bd = np.vstack([np.zeros((ng, m)), np.eye(m)])
    Cd = np.hstack([Cs, Ds])
    Dd = np.zeros((m, m))
    return (A, Bs, Cs, Ds), (Ad, Bd, Cd, Dd)


def _continuous_synthesis(Pd, dt: float, weights: MixedSensitivityWeights, m: int, gamma_relax: float,
                          solver: str):
    """Step 2: the continuous equivalent of the delayed plant ``Pd``, augmented with the weights, solved:
    (K, gamma, gamma_opt, rcond) of :func:`_synthesize`."""
    import control  # design time only

    Pc = control.ss(*bilinear_d2c(*Pd, dt))
    W1, W2, W3 = weights.systems()
    try:
        with warnings.catch_warnings():  # augw uses python-control's deprecated connect() internally
            warnings.simplefilter("ignore", FutureWarning)
            Gaug = control.augw(Pc, W1, W2, W3)
        return _synthesize(Gaug, m, gamma_relax, solver)
    except DesignError:
        raise
    except Exception as exc:  # slycot raises SlycotArithmeticError / ValueError with SLICOT's explanation
        raise DesignError(f"hinfsyn failed: {' '.join(str(exc).split())[:400]} (relax the weights: lower "
                          "w1_crossover_hz or w1_dc_gain, raise w3_crossover_hz or lower w2)") from None


def _delayed_discrete(K, dt: float, m: int):
    """Step 3's map of a continuous controller: Tustin at dt, then z^-1 K_d, states [x_k; v_prev],
    v = Ck x + Dk e, u = v_prev: (A, B, C, 0)."""
    Ak, Bk, Ck, Dk = bilinear_c2d(K.A, K.B, K.C, K.D, dt)
    nk = Ak.shape[0]
    A2 = np.block([[Ak, np.zeros((nk, m))], [Ck, np.zeros((m, m))]])
    B2 = np.vstack([Bk, Dk])
    C2 = np.hstack([np.zeros((m, nk)), np.eye(m)])
    return A2, B2, C2, np.zeros((m, m))


def _reduced_controller(Kc, Ps, weights, fw, dt: float, m: int, gamma: float, max_order: int,
                        reduction_tolerance: float):
    """The implemented controller: (discrete (A, B, C, D), its continuous K, the full order). Above ``max_order``
    the lowest balanced truncation from ``max_order`` up whose loop is stable and whose weighted norm is within
    ``reduction_tolerance`` of gamma (the full order when none is)."""
    import control  # design time only

    full = _delayed_discrete(Kc, dt, m)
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
            cand = _delayed_discrete(Kr, dt, m)
            if np.max(np.abs(loop_eigenvalues(Ps, (cand[0], cand[1], -cand[2], -cand[3])))) >= 1.0:
                continue
            if _weighted_norm(Ps, cand, weights, fw, dt) <= gamma * (1.0 + reduction_tolerance):
                chosen, Kchosen = cand, Kr
                break
    return chosen, Kchosen, full_order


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
    weights = _design_weights(n, keep, dt, (
        (w1_dc_gain, "w1_dc_gain"), (w1_crossover_hz, "w1_crossover_hz"), (w1_peak, "w1_peak"), (w2, "w2"),
        (w3_crossover_hz, "w3_crossover_hz"), (w3_dc_gain, "w3_dc_gain"), (w3_hf_gain, "w3_hf_gain")))
    Ps, Pd = _scaled_delayed_plant(A, B, C, D, Tm, dk)                                       # 1.
    Kc, gamma, gamma_opt, rcond = _continuous_synthesis(Pd, dt, weights, m, gamma_relax, solver)   # 2.
    f = default_grid(dt) if f_hz is None else np.asarray(f_hz, float)
    fw = default_grid(dt)  # the weighted norm is always checked on the dense grid
    chosen, Kchosen, full_order = _reduced_controller(Kc, Ps, weights, fw, dt, m, gamma, max_order,
                                                      reduction_tolerance)
    gamma_achieved = _weighted_norm(Ps, chosen, weights, fw, dt)
    # 3. unscale, embed, sign: K = -T D K_s D^-1 T^T
    A2, B2, C2, _ = chosen
    ctrl = StateSpace(A2, (B2 / dk[None, :]) @ Tm.T, -(Tm @ (C2 * dk[:, None])), np.zeros((n, n)), dt)
    eig = loop_eigenvalues(plant, ctrl)
    S, T, _ = sensitivities(plant, ctrl, f, dt)
    Ssc, Tsc = _scaled(S, scale, keep), _scaled(T, scale, keep)
    sS, sT = _sigma_max(Ssc), _sigma_max(Tsc)
    design = HinfDesign(ctrl, gamma, gamma_opt, gamma_achieved, keep, scale, weights, full_order, float(sS.max()),
                        float(sT.max()), float(np.max(np.abs(np.diagonal(Ssc, axis1=1, axis2=2)))),
                        float(f[np.argmax(sS)]), float(f[np.argmax(sT)]), f, eig, np.asarray(rcond), Kchosen)
    if not design.stable:
        raise DesignError(f"H-infinity closed loop is unstable (spectral radius {design.spectral_radius:.6f} >= 1)")
    return design
