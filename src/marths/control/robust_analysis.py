"""Loop evaluation and the robustness figures of :mod:`marths.control.robust` (its sign convention: u = K (y - r)).

:func:`loop_eigenvalues`, :func:`sensitivities` (S, T, K S on a frequency grid), :func:`default_grid` and
:func:`compare_robustness` (nominal and perturbed stability, peak |S| and |T|, the disk margins) of any set of
controllers, on the nominal plant and on the perturbed plants of :func:`marths.control.robust_perturbed.perturb_plant`.
Design time only.
"""

from __future__ import annotations

import numpy as np

from ..errors import DesignError
from ..lti import StateSpace, evaluate
from .robust_perturbed import PerturbedPlant
from .robust_weights import output_scales

#: default frequency grid of the robustness figures: 600 log-spaced points from 0.01 Hz to just below Nyquist
_N_GRID = 600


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
    """C (z I - A)^-1 B + D at each z: (nf, p, m) (:func:`marths.lti.evaluate`, through the eigenvectors of A when
    their condition number is below 1e6)."""
    return evaluate(A, B, C, D, z, cond_limit=1e6)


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


def _scaled(M: np.ndarray, sc: np.ndarray, kp: list) -> np.ndarray:
    """D^-1 M D (D = diag(sc)) at every frequency, restricted to the DOFs ``kp``."""
    return (M / sc[None, :, None] * sc[None, None, :])[:, kp][:, :, kp]


def _scaled_peaks(P, K, f, dt: float, sc, kp):
    """The scaled S and T of the loop of K on P, restricted to the DOFs ``kp``."""
    S, T, _ = sensitivities(P, K, f, dt)
    return _scaled(S, sc, kp), _scaled(T, sc, kp)


def _perturbed_figures(Kabcd, perturbed_plants, f, dt: float, sc, kp) -> list:
    """{stable, spectral_radius, peak_S} of the controller on each perturbed plant."""
    per = []
    for Pp in perturbed_plants:
        Pabcd = _as_abcd(Pp)[:4]
        e = loop_eigenvalues(Pabcd, Kabcd)
        r = float(np.max(np.abs(e))) if e.size else 0.0
        Sp, _ = _scaled_peaks(Pabcd, Kabcd, f, dt, sc, kp)
        per.append({"stable": bool(r < 1.0), "spectral_radius": r, "peak_S": float(_sigma_max(Sp).max())})
    return per


def _controller_figures(P, Kabcd, perturbed_plants, f, dt: float, sc, kp) -> dict:
    """The figures of :func:`compare_robustness` of one controller (A, B, C, D) on the nominal plant P."""
    eig = loop_eigenvalues(P, Kabcd)
    rho = float(np.max(np.abs(eig))) if eig.size else 0.0
    S, T = _scaled_peaks(P, Kabcd, f, dt, sc, kp)
    sS, sT = _sigma_max(S), _sigma_max(T)
    sST = _sigma_max(S - T)
    alpha, gm, pm = _disk(float(sST.max()))
    Si, Ti, _ = sensitivities(P, Kabcd, f, dt, input_side=True)
    Si, Ti = _scaled(Si, sc, kp), _scaled(Ti, sc, kp)
    sSi = _sigma_max(Si)
    alpha_i, gm_i, pm_i = _disk(float(_sigma_max(Si - Ti).max()))
    per = _perturbed_figures(Kabcd, perturbed_plants, f, dt, sc, kp)
    vals = np.array([p["peak_S"] if p["stable"] else np.inf for p in per])
    return {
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
    out = {}
    for name, K in controllers.items():
        Kabcd = _as_abcd(K)
        if Kabcd[4] is not None and abs(Kabcd[4] - dt) > 1e-12 * dt:
            raise DesignError(f"controller '{name}' is sampled at {Kabcd[4]:g} s, the plant at {dt:g} s")
        out[name] = _controller_figures((A, B, C, D), Kabcd[:4], perturbed_plants, f, dt, sc, kp)
    return out
