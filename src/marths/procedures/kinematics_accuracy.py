"""Accuracy of the linearized forward kinematics (LFKT) against the exact FKT (thesis Section 4.2, eq. 4.9).

The loop measures the platform pose with the LFKT of the external-sensor strokes, one update per sample:

    u_{k+1} = u_k + J^{-1} (q_{k+1} - q_k)                                              (4.9)

with the Jacobian J either kept at the home pose (``constant``) or evaluated at the last estimate (``incremental``).
This module measures how far that estimate strays from the true pose on smooth 6-DOF trajectories within the
capacities of the small LBCB (thesis Table 3.1), noise-free, so that the error seen is the error of the algorithm:

* :func:`random_trajectory`, :func:`earthquake_like_trajectory`: test motions (t, U), U (n, 6) in mm and rad;
* :func:`trajectory_summary`: how much of the Cartesian capacities, actuator strokes and velocities they use;
* :func:`lfkt_accuracy`: exact joint strokes of every pose fed sample by sample to the LFKT, error statistics;
* :func:`exact_fkt_check`: the exact FKT (:meth:`JointSet.forward`) of the same strokes, as the reference;
* :func:`accuracy_study`: both trajectories x all modes; :func:`study_table` flattens it; :func:`plot_accuracy`.

Modes of :func:`lfkt_accuracy`:

* ``"incremental"`` and ``"constant"``: :class:`~marths.platform.transforms.CartesianTransforms` itself (for the
  sensors), i.e. exactly what the loop runs. Its incremental mode takes q_k in (4.9) as the IKT of the last estimate
  (docs/architecture.md), which makes each update one Gauss-Newton step of the exact FKT;
* ``"incremental-reading"``: the incremental Jacobian with q_k = the previous reading, as (4.9) is printed. It
  integrates the increments, so its second-order truncation error accumulates: shown for the drift comparison.

For ``joints="actuators"`` (the LVDT strokes), or the ``incremental-reading`` mode, the same update is run by a small
numba loop over the kinematics kernels (:func:`lfkt_series`), which reproduces CartesianTransforms to round-off for
the two loop modes.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from numba import njit

from ..platform import kinematics as kin
from ..platform import load_preset
from ..platform.transforms import CartesianTransforms
from ..report.figures import save_figure

DEG = np.pi / 180.0
#: Capacities of the small-scale LBCB, thesis Table 3.1: +-translations (mm) and +-rotations (rad) about MC2.
CAPACITY = np.array([53.0, 25.4, 25.4, 11.6 * DEG, 9.4 * DEG, 20.4 * DEG])
#: LFKT variants accepted by :func:`lfkt_accuracy` (the first two are the loop's ``platform.jacobian`` modes).
MODES = ("incremental", "constant", "incremental-reading")
_MODE_CODE = {"constant": 0, "incremental": 1, "incremental-reading": 2}
#: Velocity capacity used when the platform gives none (mm/s): the valve's rated flow (10 lpm) over the extending
#: piston area (about 750 mm^2, from the per-actuator force 15.57 kN of Table 3.1 at 3000 psi) is about 220 mm/s
#: at the rated 1000 psi drop and about 350 mm/s at 2500 psi.
DEFAULT_VELOCITY_MM_S = 350.0


# --- trajectories --------------------------------------------------------------------------------------------------

def _time(duration_s: float, dt: float) -> np.ndarray:
    if not (duration_s > 0 and dt > 0 and duration_s >= 4 * dt):
        raise ValueError(f"need duration_s > 0 and 0 < dt << duration_s (got {duration_s}, {dt})")
    return np.arange(int(round(duration_s / dt)) + 1) * dt


def _taper(t: np.ndarray, ramp_s: float) -> np.ndarray:
    """Half-cosine ramps of ``ramp_s`` at both ends: the motion starts and ends at home, at rest."""
    w = np.ones_like(t)
    T = t[-1]
    ramp_s = min(ramp_s, T / 4)
    up, down = t < ramp_s, t > T - ramp_s
    w[up] = 0.5 * (1 - np.cos(np.pi * t[up] / ramp_s))
    w[down] = 0.5 * (1 - np.cos(np.pi * (T - t[down]) / ramp_s))
    return w


@njit(cache=True)
def joint_lengths(U, a, b, out):
    """Joint lengths of many poses: ``U`` (m, 6) -> ``out`` (m, n), the IKT (4.1)-(4.3) pose by pose."""
    for k in range(U.shape[0]):
        kin.inverse_kinematics(U[k], a, b, out[k])


def joint_strokes(jointset, U: np.ndarray) -> np.ndarray:
    """Exact strokes (mm about the home lengths) of ``jointset`` for every pose of ``U`` (m, 6)."""
    U = np.ascontiguousarray(U, dtype=float)
    L = np.empty((U.shape[0], jointset.n))
    joint_lengths(U, jointset.a, jointset.b, L)
    return L - np.linalg.norm(jointset.b - jointset.a, axis=1)


def _velocity_limits(platform) -> np.ndarray:
    """Actuator velocity capacities (mm/s, eq. 4.12): the platform's, else :data:`DEFAULT_VELOCITY_MM_S`."""
    n = platform.actuators.n
    v = np.asarray(platform.actuators.velocity, dtype=float)      # inf where unknown (ActuatorSet)
    if v.shape != (n,):
        v = np.full(n, np.inf)
    return np.where(np.isfinite(v), v, DEFAULT_VELOCITY_MM_S)


def _fit_to_platform(t, U, fraction, platform, stroke_margin):
    """Scale each DOF to peak at ``fraction`` of its capacity, then the whole motion down together, if needed, so
    that every actuator stays within ``stroke_margin`` of its stroke range and within its velocity capacity."""
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction = {fraction} must be in (0, 1] (of the Table 3.1 capacities)")
    U = U * (fraction * CAPACITY / np.maximum(np.abs(U).max(axis=0), 1e-300))
    if platform is None:
        platform = load_preset("small_lbcb")
    act = platform.actuators
    rng = np.asarray(act.stroke_range, dtype=float)
    vmax = _velocity_limits(platform)
    dt = t[1] - t[0]
    for _ in range(4):  # strokes are (mildly) nonlinear in U: a few passes settle the scale
        Q = joint_strokes(act, U)
        with np.errstate(divide="ignore", invalid="ignore"):
            use = np.maximum(np.where(Q > 0, Q / rng[:, 1], 0.0), np.where(Q < 0, Q / rng[:, 0], 0.0)).max()
        vel = np.abs(np.gradient(Q, dt, axis=0)).max(axis=0)
        s = min(1.0, stroke_margin / use if use > 0 else 1.0, float(np.min(vmax / np.maximum(vel, 1e-300))))
        if s > 0.999:
            break
        U = U * (0.999 * s)
    return U


def random_trajectory(duration_s: float = 30.0, dt: float = 0.001, seed: int = 0, fraction: float = 0.5, *,
                      band_hz=(0.1, 5.0), n_sines: int = 24, platform=None,
                      stroke_margin: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Smooth band-limited random 6-DOF motion: per DOF a sum of ``n_sines`` sines with log-uniform random
    frequencies in ``band_hz``, random phases and amplitudes ~ 1/f (a flat velocity spectrum), tapered by 2 s
    half-cosine ramps so that it starts and ends at home at rest.

    Each DOF is scaled to peak at ``fraction`` of its Table 3.1 capacity (:data:`CAPACITY`); the capacities hold per
    DOF, not all at once, so when the combined motion would take an actuator of ``platform`` (default the small LBCB)
    past ``stroke_margin`` of its stroke range or past its velocity capacity (350 mm/s), the whole trajectory is
    scaled down together (see :func:`trajectory_summary` for what it uses). Returns (t (n,), U (n, 6)), mm and rad.
    """
    t = _time(duration_s, dt)
    rng = np.random.default_rng(seed)
    lo, hi = band_hz
    U = np.zeros((t.size, 6))
    for d in range(6):
        f = np.exp(rng.uniform(np.log(lo), np.log(hi), n_sines))
        phase = rng.uniform(0.0, 2 * np.pi, n_sines)
        for fj, pj in zip(f, phase):
            U[:, d] += np.sin(2 * np.pi * fj * t + pj) / fj
    U *= _taper(t, 2.0)[:, None]
    return t, _fit_to_platform(t, U, fraction, platform, stroke_margin)


def earthquake_like_trajectory(duration_s: float = 30.0, dt: float = 0.001, seed: int = 0, fraction: float = 0.5,
                               *, f_hz: float = 2.0, zeta: float = 0.05, platform=None,
                               stroke_margin: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """A 6-DOF motion like the response of a structure to a ground motion: per DOF, seeded white noise times a
    Jennings-type envelope (rising as (t/t1)^2 to t1 = 10 % of the duration, strong until t2 = 35 %, then decaying
    exponentially to 5 % at the end) drives a lightly damped oscillator (``zeta``) tuned near ``f_hz`` (each DOF at
    a random 0.9-1.1 ``f_hz``); its displacement response is the DOF's motion, tapered over the last second.

    Scaled like :func:`random_trajectory` (each DOF to ``fraction`` of Table 3.1, then all together within the
    actuators' strokes and velocities: at 2 Hz the 350 mm/s velocity capacity is what binds for fraction 0.5).
    Returns (t (n,), U (n, 6)), mm and rad.
    """
    from scipy import signal

    t = _time(duration_s, dt)
    rng = np.random.default_rng(seed)
    T = t[-1]
    t1, t2 = 0.10 * T, 0.35 * T
    c = np.log(20.0) / (T - t2)
    env = np.where(t < t1, (t / t1) ** 2, np.where(t < t2, 1.0, np.exp(-c * (t - t2))))
    U = np.zeros((t.size, 6))
    for d in range(6):
        w = 2 * np.pi * f_hz * rng.uniform(0.9, 1.1)
        num, den = signal.bilinear([1.0], [1.0, 2 * zeta * w, w * w], fs=1.0 / dt)
        U[:, d] = signal.lfilter(num, den, rng.standard_normal(t.size) * env)
    U -= U[0]
    U *= _taper(t, 1.0)[:, None]
    return t, _fit_to_platform(t, U, fraction, platform, stroke_margin)


def trajectory_summary(t: np.ndarray, U: np.ndarray, platform=None) -> dict:
    """What a trajectory uses: peak |U| per DOF as a fraction of Table 3.1, peak Cartesian velocity, and the peak
    actuator strokes (fraction of the range) and stroke velocities (mm/s, central differences as eq. 7.24)."""
    platform = load_preset("small_lbcb") if platform is None else platform
    act = platform.actuators
    dt = t[1] - t[0]
    Q = joint_strokes(act, U)
    rng = np.asarray(act.stroke_range, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        use = np.maximum(np.where(Q > 0, Q / rng[:, 1], 0.0), np.where(Q < 0, Q / rng[:, 0], 0.0)).max(axis=0)
    vel = np.abs(np.gradient(Q, dt, axis=0)).max(axis=0)
    cart_vel = np.abs(np.gradient(U, dt, axis=0)).max(axis=0)
    return {
        "duration_s": float(t[-1]), "dt": float(dt), "samples": int(t.size),
        "peak_fraction_of_capacity": (np.abs(U).max(axis=0) / CAPACITY).tolist(),
        "peak_translation_velocity_mm_s": cart_vel[:3].tolist(),
        "peak_rotation_velocity_deg_s": (cart_vel[3:] / DEG).tolist(),
        "actuators": list(act.names),
        "peak_stroke_fraction": use.tolist(),
        "peak_stroke_velocity_mm_s": vel.tolist(),
        "velocity_capacity_mm_s": _velocity_limits(platform).tolist(),
    }


# --- the LFKT and the exact FKT along a trajectory -----------------------------------------------------------------

@njit(cache=True)
def lfkt_series(lengths, a, b, mode, U_est):
    """Run the LFKT (4.9) over joint lengths ``lengths`` (m, n), from the home pose; estimates into ``U_est`` (m, 6).

    ``mode`` 0: constant (home) Jacobian, q_k = the previous reading (CartesianTransforms ``constant``);
    1: Jacobian and q_k at the last estimate, one Gauss-Newton step of the FKT (CartesianTransforms ``incremental``);
    2: Jacobian at the last estimate, q_k = the previous reading ((4.9) as printed). Returns False on a singular J.
    """
    n = a.shape[0]
    u = np.zeros(6)
    du = np.zeros(6)
    J = np.empty((n, 6))
    q_old = np.empty(n)
    kin.jacobian(u, a, b, J)
    kin.inverse_kinematics(u, a, b, q_old)
    ok = True
    for k in range(lengths.shape[0]):
        if mode == 1:
            kin.jacobian(u, a, b, J)
            kin.inverse_kinematics(u, a, b, q_old)
        elif mode == 2:
            kin.jacobian(u, a, b, J)
        if not kin.lfkt_update(u, lengths[k], q_old, J, du):
            ok = False
        if mode != 1:
            for i in range(n):
                q_old[i] = lengths[k, i]
        for s in range(6):
            U_est[k, s] = u[s]
    return ok


def _error_stats(t: np.ndarray, U_est: np.ndarray, U: np.ndarray) -> dict:
    err = U_est - U
    err_deg = err.copy()
    err_deg[:, 3:] /= DEG
    e_t = np.linalg.norm(err[:, :3], axis=1)
    e_r = np.linalg.norm(err[:, 3:], axis=1) / DEG
    minutes = t / 60.0
    slope_t = float(np.polyfit(minutes, e_t, 1)[0]) if t.size > 1 else 0.0
    slope_r = float(np.polyfit(minutes, e_r, 1)[0]) if t.size > 1 else 0.0
    return {
        "max_translation_mm": float(e_t.max()),
        "max_rotation_deg": float(e_r.max()),
        "max_abs_error": np.abs(err_deg).max(axis=0).tolist(),  # per DOF: mm, mm, mm, deg, deg, deg
        "rms_translation_mm": float(np.sqrt(np.mean(e_t ** 2))),
        "rms_rotation_deg": float(np.sqrt(np.mean(e_r ** 2))),
        "final_translation_mm": float(e_t[-1]),
        "final_rotation_deg": float(e_r[-1]),
        "drift_translation_mm_per_min": slope_t,
        "drift_rotation_deg_per_min": slope_r,
        "t": t,
        "translation_error_mm": e_t,
        "rotation_error_deg": e_r,
        "error": err_deg,
    }


def lfkt_accuracy(platform, U: np.ndarray, jacobian_mode: str = "incremental", joints: str = "sensors",
                  t: np.ndarray | None = None, dt: float = 0.001) -> dict:
    """Error of the LFKT estimate against the true poses ``U`` (m, 6; mm, rad; U[0] should be home, where the LFKT
    starts), noise-free.

    The exact strokes of ``joints`` ("sensors" or "actuators") at every pose are fed sample by sample to the LFKT in
    ``jacobian_mode`` (one of :data:`MODES`). For the sensors in the loop's modes this is
    :meth:`CartesianTransforms.measure` itself. Returns (errors are est - true; translation errors are the norm of
    the three components in mm, rotation errors the norm of the three angle errors in deg):

    ``max_translation_mm``, ``max_rotation_deg``, ``max_abs_error`` (per DOF), ``rms_*``, ``final_*`` (error at
    the last sample), ``drift_*_per_min`` (slope of a straight-line fit to the error over time), and the series
    ``t``, ``translation_error_mm``, ``rotation_error_deg``, ``error`` (m, 6; mm and deg), ``estimate`` (m, 6).
    """
    if jacobian_mode not in MODES:
        raise ValueError(f"jacobian_mode = '{jacobian_mode}' is not one of {', '.join(MODES)}")
    if joints not in ("sensors", "actuators"):
        raise ValueError(f"joints = '{joints}' is not 'sensors' or 'actuators'")
    U = np.ascontiguousarray(U, dtype=float)
    js = platform.sensors if joints == "sensors" else platform.actuators
    S = joint_strokes(js, U)
    U_est = np.empty_like(U)
    if joints == "sensors" and jacobian_mode in ("incremental", "constant"):
        tr = CartesianTransforms(platform, jacobian=jacobian_mode)
        tr.reset()
        tau = np.zeros(platform.actuators.n)
        ok = True
        for k in range(U.shape[0]):
            ok &= bool(tr.measure(S[k], tau))
            U_est[k] = tr.y
        method = "CartesianTransforms.measure"
    else:
        L = S + np.linalg.norm(js.b - js.a, axis=1)
        ok = bool(lfkt_series(L, js.a, js.b, _MODE_CODE[jacobian_mode], U_est))
        method = "lfkt_series"
    t = np.arange(U.shape[0]) * dt if t is None else np.asarray(t, dtype=float)
    out = _error_stats(t, U_est, U)
    out.update(mode=jacobian_mode, joints=joints, method=method, ok=ok, estimate=U_est)
    return out


def exact_fkt_check(platform, U: np.ndarray, joints: str = "sensors", warm_start: bool = False,
                    stride: int = 1) -> dict:
    """The exact FKT as the reference: :meth:`JointSet.forward` of the exact strokes of every ``stride``-th pose of
    ``U``, from home (or, with ``warm_start``, from the previous solution), compared with the pose itself.

    Returns ``max_translation_mm``, ``max_rotation_deg`` (largest component error), ``poses`` (how many solved).
    """
    js = platform.sensors if joints == "sensors" else platform.actuators
    Uc = np.ascontiguousarray(U[::stride], dtype=float)
    S = joint_strokes(js, Uc)
    err = np.empty_like(Uc)
    u0 = None
    for k in range(Uc.shape[0]):
        u = js.forward(S[k], u0=u0)
        err[k] = u - Uc[k]
        if warm_start:
            u0 = u
    return {"max_translation_mm": float(np.abs(err[:, :3]).max()),
            "max_rotation_deg": float(np.abs(err[:, 3:]).max() / DEG),
            "poses": int(Uc.shape[0]), "joints": joints, "warm_start": warm_start}


# --- the study -----------------------------------------------------------------------------------------------------

#: the test motions by name: (duration_s, dt, seed, fraction, platform=...) -> (t (n,) s, U (n, 6) mm and rad)
TRAJECTORIES: dict[str, Callable[..., tuple[np.ndarray, np.ndarray]]] = {
    "random": random_trajectory, "earthquake": earthquake_like_trajectory}


def accuracy_study(duration_s: float = 30.0, dt: float = 0.001, seed: int = 0, fraction: float = 0.5,
                   platform=None, modes=MODES, joints: str = "sensors", fkt_stride: int = 10) -> dict:
    """LFKT accuracy over both trajectories (:data:`TRAJECTORIES`) and ``modes``, with the exact FKT reference.

    Returns ``{"settings", "trajectories": {name: trajectory_summary}, "exact_fkt": {name: exact_fkt_check},
    "lfkt": {name: {mode: lfkt_accuracy}}}``; :func:`study_table` gives the figures without the series.
    """
    platform = load_preset("small_lbcb") if platform is None else platform
    out = {"settings": {"duration_s": duration_s, "dt": dt, "seed": seed, "fraction": fraction,
                        "platform": platform.name, "joints": joints, "modes": list(modes)},
           "trajectories": {}, "exact_fkt": {}, "lfkt": {}}
    for name, make in TRAJECTORIES.items():
        t, U = make(duration_s, dt, seed, fraction, platform=platform)
        out["trajectories"][name] = trajectory_summary(t, U, platform)
        out["exact_fkt"][name] = exact_fkt_check(platform, U, joints, stride=fkt_stride)
        out["lfkt"][name] = {m: lfkt_accuracy(platform, U, m, joints, t=t) for m in modes}
    return out


_SCALARS = ("max_translation_mm", "max_rotation_deg", "rms_translation_mm", "rms_rotation_deg",
            "final_translation_mm", "final_rotation_deg", "drift_translation_mm_per_min", "drift_rotation_deg_per_min")


def study_table(study: dict) -> list[dict]:
    """One row per (trajectory, mode) with the scalar figures (JSON-ready), plus one "exact FKT" row per trajectory."""
    rows = []
    for name, by_mode in study["lfkt"].items():
        fkt = study["exact_fkt"][name]
        rows.append({"trajectory": name, "mode": "exact FKT", "max_translation_mm": fkt["max_translation_mm"],
                     "max_rotation_deg": fkt["max_rotation_deg"]})
        for mode, r in by_mode.items():
            rows.append({"trajectory": name, "mode": mode, **{k: r[k] for k in _SCALARS}})
    return rows


def format_table(study: dict) -> str:
    """The :func:`study_table` rows as fixed-width text."""
    lines = [f"{'trajectory':<11} {'mode':<20} {'max trans mm':>12} {'max rot deg':>12} {'final mm':>10} "
             f"{'drift mm/min':>12}"]
    for r in study_table(study):
        fin = f"{r['final_translation_mm']:10.2e}" if "final_translation_mm" in r else f"{'':10}"
        dr = f"{r['drift_translation_mm_per_min']:12.2e}" if "drift_translation_mm_per_min" in r else f"{'':12}"
        lines.append(f"{r['trajectory']:<11} {r['mode']:<20} {r['max_translation_mm']:12.2e} "
                     f"{r['max_rotation_deg']:12.2e} {fin} {dr}")
    return "\n".join(lines)


def plot_accuracy(study: dict, path: str | Path) -> Path:
    """Error time histories of the LFKT (log scale): translation and rotation error norms, one column per trajectory,
    one line per mode (constant vs incremental, and the reading-based incremental form)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(study["lfkt"])
    styles = {"constant": ("C3", "-"), "incremental": ("C0", "-"), "incremental-reading": ("C2", "--")}
    floor = 1e-12
    fig, axes = plt.subplots(2, len(names), figsize=(6.2 * len(names), 6.4), sharex="col", squeeze=False)
    for j, name in enumerate(names):
        for mode, r in study["lfkt"][name].items():
            color, ls = styles.get(mode, (None, "-"))
            step = max(1, r["t"].size // 4000)  # thin the lines; keep the envelope by taking the max per block
            n = (r["t"].size // step) * step
            tt = r["t"][:n:step]
            for i, key in enumerate(("translation_error_mm", "rotation_error_deg")):
                e = np.maximum(r[key][:n].reshape(-1, step).max(axis=1), floor)
                axes[i, j].semilogy(tt, e, color=color, ls=ls, lw=0.8, label=mode)
        label = {"earthquake": "earthquake-like"}.get(name, name)
        axes[0, j].set_title(f"{label} trajectory ({study['settings']['duration_s']:g} s, "
                             f"{1 / study['settings']['dt']:g} Hz, {study['settings']['joints']})")
        axes[0, j].set_ylabel("|translation error| (mm)")
        axes[1, j].set_ylabel("|rotation error| (deg)")
        axes[1, j].set_xlabel("time (s)")
        for ax in axes[:, j]:
            ax.grid(True, which="both", alpha=0.3)
        axes[0, j].legend(loc="lower right", fontsize=8)
    fig.suptitle("LFKT (4.9) vs exact FKT, noise-free strokes, small LBCB")
    return save_figure(fig, path)
