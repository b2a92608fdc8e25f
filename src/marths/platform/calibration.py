"""Calibration of the motion control system (thesis Section 4.4), design time, numpy only.

Two corrections make the platform go where it is told and report where it is:

* **command calibration**: the Cartesian command u and the real pose measured by a reference instrument (a Krypton
  K600 contact-less measuring machine, +-0.02 mm) are matched by the affine regression u_ref = M u + m; commanding
  A u + b with A = M^-1, b = -M^-1 m then realizes u;
* **external-sensor calibration**: the LFKT estimate y from the external string pots (eq. 4.9) and the reference are
  matched by u_ref = C y + d, and C y + d is what the loop reports.

Both regressions are fitted on the steady part of the holds of a pseudo-static ramp-hold trajectory with two cycles per
Cartesian DOF (thesis Figure 4.5). The maps are the ``command_map`` and ``measurement_map`` of
:class:`marths.platform.transforms.CartesianTransforms`; their file (JSON) is written and read by
:mod:`marths.store.calibration`.

What the maps correct, in the virtual LBCB: joint positions of the actuators and sensors off by fractions of a
millimetre (:func:`perturb_platform`), sensor gain errors, and the static gains of the identified actuators
(0.96-1.007, eqs. 5.115-5.120), which make an uncompensated command undershoot by up to 4 %.

Units: mm, rad (degrees only in names ending ``_deg``); poses are (ux, uy, uz, rx, ry, rz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import ConfigError
from .geometry import Platform


#: Accuracy of the reference instrument (Krypton K600 DMM, thesis Section 4.4), mm.
REFERENCE_ACCURACY_MM = 0.02
#: Baseline over which the reference's point accuracy is turned into a rotation accuracy, mm: the K600 measures the
#: rotation from LEDs on the platform about this far apart, so +-0.02 mm of point error is +-0.02/500 rad = 0.0023 deg.
REFERENCE_BASELINE_MM = 500.0

#: Default ramp-hold amplitudes of the procedure: 10, 10, 5 mm and 2, 2, 2 deg (inside the capacities of thesis
#: Table 3.1: 53/25.4/25.4 mm, 11.6/9.4/20.4 deg).
DEFAULT_AMPLITUDES = (10.0, 10.0, 5.0, math.radians(2.0), math.radians(2.0), math.radians(2.0))


@dataclass(frozen=True)
class GeometricErrors:
    """The errors of the real rig that the nominal geometry does not know about.

    Parameters
    ----------
    joint_mm : float
        Standard deviation of the random offsets (mm) added to every coordinate of every joint, fixed (a_i) and
        moving (b_i), of the actuators and of the external sensors.
    sensor_gain : float
        Standard deviation of the relative gain error of each external sensor (a reading is (1 + e) times the stroke).
    seed : int
        Seed of the random errors (one rig is one seed).
    """

    joint_mm: float = 0.3
    sensor_gain: float = 0.005
    seed: int = 1

    def __post_init__(self):
        for name in ("joint_mm", "sensor_gain"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"calibration errors: {name} = {v!r} must be a finite number >= 0")
        if self.sensor_gain >= 0.2:
            raise ConfigError(f"calibration errors: sensor_gain = {self.sensor_gain!r} must be < 0.2 (relative)")


def perturb_platform(platform: Platform, errors: GeometricErrors = GeometricErrors()) -> tuple[Platform, np.ndarray]:
    """The TRUE platform of a rig with geometric errors, and the gains of its external sensors.

    Every coordinate of every joint point a_i, b_i of the actuators and of the sensors gets an independent Gaussian
    offset of standard deviation ``errors.joint_mm`` (sensors that are the actuators' own joints, as a hexapod's leg
    LVDTs, get the actuators' offsets); names, stroke ranges, capacities and the control point are kept. The controller
    keeps using the nominal ``platform``; the virtual plant is built on the returned one.

    Parameters
    ----------
    platform : Platform
        Nominal geometry (what the drawings say).
    errors : GeometricErrors
        Size and seed of the errors.

    Returns
    -------
    true_platform : Platform
        Copy of ``platform`` with perturbed joint points.
    sensor_gains : (n_sensors,) ndarray
        1 + e_i, e_i Gaussian with standard deviation ``errors.sensor_gain``.
    """
    rng = np.random.default_rng(errors.seed)

    def jitter(js):
        return replace(js, a=js.a + rng.normal(0.0, errors.joint_mm, js.a.shape),
                       b=js.b + rng.normal(0.0, errors.joint_mm, js.b.shape))

    acts = jitter(platform.actuators)
    # legs that are their own sensors (a hexapod's internal LVDTs) share their joints: one set of errors
    shared = platform.sensors is platform.actuators or (
        platform.sensors.a.shape == platform.actuators.a.shape
        and np.array_equal(platform.sensors.a, platform.actuators.a)
        and np.array_equal(platform.sensors.b, platform.actuators.b))
    sens = replace(platform.sensors, a=acts.a, b=acts.b) if shared else jitter(platform.sensors)
    gains = 1.0 + rng.normal(0.0, errors.sensor_gain, platform.sensors.n)
    desc = (platform.description + " " if platform.description else "") + \
        f"[perturbed: joint_mm={errors.joint_mm:g}, sensor_gain={errors.sensor_gain:g}, seed={errors.seed}]"
    return replace(platform, actuators=acts, sensors=sens, description=desc), gains


def ramp_hold_trajectory(amplitudes=DEFAULT_AMPLITUDES, dt: float = 0.001, ramp_s: float = 2.0, hold_s: float = 2.0,
                         cycles: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """The pseudo-static calibration trajectory of thesis Figure 4.5.

    For each Cartesian DOF in turn (ux, uy, uz, rx, ry, rz), ``cycles`` cycles of 0 -> +A -> 0 -> -A -> 0, each
    change a linear ramp of ``ramp_s`` followed by a hold of ``hold_s``; the other DOFs stay at zero. One cycle is
    4 (ramp + hold) segments, the whole trajectory 6 * cycles * 4 segments.

    Parameters
    ----------
    amplitudes : 6 floats
        A per DOF, mm and rad (default 10, 10, 5 mm, 2, 2, 2 deg).
    dt : float
        Sample period, s.
    ramp_s, hold_s : float
        Duration of each ramp and of each hold, s (each a whole number of samples, at least one).
    cycles : int
        Cycles per DOF (the thesis uses two).

    Returns
    -------
    t : (n,) ndarray
        Time of each sample, s.
    U : (n, 6) ndarray
        Target pose of each sample, mm and rad.
    """
    amp = _amplitudes(amplitudes)
    n_ramp, n_hold = _segment_samples(dt, ramp_s, hold_s)
    if int(cycles) != cycles or cycles < 1:
        raise ValueError(f"cycles = {cycles!r} must be a whole number >= 1")
    cycles = int(cycles)
    levels = np.array([1.0, 0.0, -1.0, 0.0])           # where each segment of a cycle ends
    ramp = np.arange(1, n_ramp + 1) / n_ramp            # last ramp sample reaches the level
    seg = []
    prev = 0.0
    for level in np.tile(levels, cycles):
        seg.append(prev + (level - prev) * ramp)
        seg.append(np.full(n_hold, level))
        prev = level
    shape = np.concatenate(seg)                          # one DOF, unit amplitude
    m = shape.size
    U = np.zeros((6 * m, 6))
    for j in range(6):
        U[j * m:(j + 1) * m, j] = amp[j] * shape
    t = np.arange(6 * m) * float(dt)
    return t, U


def hold_mask(n: int, dt: float = 0.001, ramp_s: float = 2.0, hold_s: float = 2.0, keep: float = 0.5) -> np.ndarray:
    """Samples of :func:`ramp_hold_trajectory` in the last ``keep`` fraction of each hold (the steady state).

    Parameters
    ----------
    n : int
        Number of samples (``len(t)``; a shorter run, e.g. one that stopped early, gives the mask of its samples).
    dt, ramp_s, hold_s : float
        As given to :func:`ramp_hold_trajectory`.
    keep : float
        Fraction of each hold kept, 0 < keep <= 1 (0.5: the last half).

    Returns
    -------
    (n,) bool ndarray
    """
    if not 0.0 < keep <= 1.0:
        raise ValueError(f"keep = {keep!r} must be in (0, 1]")
    n_ramp, n_hold = _segment_samples(dt, ramp_s, hold_s)
    n_keep = max(1, int(math.floor(keep * n_hold + 1e-9)))
    phase = np.arange(int(n)) % (n_ramp + n_hold)
    return phase >= n_ramp + n_hold - n_keep


def fit_affine(X, Y) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares affine regression Y ~ X A^T + b (row i: y_i = A x_i + b), by ``numpy.linalg.lstsq``.

    Parameters
    ----------
    X : (n, 6) array
        Regressors (poses, mm and rad); they must span all 6 DOFs.
    Y : (n, m) array
        Responses.

    Returns
    -------
    A : (m, 6) ndarray
    b : (m,) ndarray

    Raises
    ------
    ValueError
        When X and Y do not have matching rows, X is not n x 6, a value is not finite, or X does not span 6 DOFs
        (the message gives the rank of the centred regressors).
    """
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if X.ndim != 2 or X.shape[1] != 6:
        raise ValueError(f"fit_affine: X must be n x 6 poses, got shape {X.shape}")
    if Y.ndim != 2 or Y.shape[0] != X.shape[0]:
        raise ValueError(f"fit_affine: Y must have the {X.shape[0]} rows of X, got shape {Y.shape}")
    if not (np.isfinite(X).all() and np.isfinite(Y).all()):
        raise ValueError("fit_affine: X and Y must be finite")
    # rank of the centred regressors, each column scaled to unit size (mm and rad differ by orders of magnitude)
    # (a column that does not move, to rounding of its mean, counts as zero)
    Xc = X - X.mean(axis=0)
    spread = np.sqrt((Xc**2).sum(axis=0))
    moves = spread > 1e-9 * np.sqrt((X**2).sum(axis=0))
    Xn = np.where(moves, Xc / np.where(moves, spread, 1.0), 0.0)
    rank = int(np.linalg.matrix_rank(Xn)) if X.shape[0] > 1 else 0
    if rank < 6:
        raise ValueError(f"fit_affine: the regressors span {rank} of 6 DOFs (rank {rank} < 6): every DOF must move")
    Xa = np.hstack([X, np.ones((X.shape[0], 1))])
    coef, *_ = np.linalg.lstsq(Xa, Y, rcond=None)
    return np.ascontiguousarray(coef[:6].T), np.ascontiguousarray(coef[6])


def command_calibration(u_cmd, u_ref) -> tuple[np.ndarray, np.ndarray]:
    """Command calibration (thesis Section 4.4 (i)): the map that makes the command realize the target.

    Fits the realized pose as an affine function of the command, u_ref ~ M u_cmd + m, and inverts it: commanding
    A u + b with A = M^-1, b = -M^-1 m realizes u (M (A u + b) + m = u).

    Parameters
    ----------
    u_cmd : (n, 6) array
        Commanded poses, uncalibrated (steady hold samples).
    u_ref : (n, 6) array
        The poses the reference instrument measured at the same samples.

    Returns
    -------
    A : (6, 6) ndarray
    b : (6,) ndarray
        The ``command_map`` of :class:`~marths.platform.transforms.CartesianTransforms`.
    """
    M, m = fit_affine(u_cmd, u_ref)
    cond = np.linalg.cond(M)
    if not np.isfinite(cond) or cond > 1e8:
        raise ValueError(f"command_calibration: the fitted map is singular (condition number {cond:.3g})")
    A = np.linalg.inv(M)
    return A, -A @ m


def measurement_calibration(u_meas, u_ref) -> tuple[np.ndarray, np.ndarray]:
    """External-sensor calibration (thesis Section 4.4 (ii)): u_ref ~ C u_meas + d.

    Parameters
    ----------
    u_meas : (n, 6) array
        LFKT estimates from the external sensors, uncalibrated (steady hold samples).
    u_ref : (n, 6) array
        The poses the reference instrument measured at the same samples.

    Returns
    -------
    C : (6, 6) ndarray
    d : (6,) ndarray
        The ``measurement_map`` of :class:`~marths.platform.transforms.CartesianTransforms`.
    """
    return fit_affine(u_meas, u_ref)


def reference_instrument(pose, rng: np.random.Generator, accuracy_mm: float = REFERENCE_ACCURACY_MM) -> np.ndarray:
    """The reference instrument, simulated: a Krypton K600 DMM of +-``accuracy_mm`` (thesis Section 4.4).

    Returns the true pose plus independent uniform noise within +-``accuracy_mm`` on each translation and within
    +-``accuracy_mm`` / :data:`REFERENCE_BASELINE_MM` rad (+-0.02 mm over a 500 mm baseline, 4e-5 rad = 0.0023 deg)
    on each rotation.

    Parameters
    ----------
    pose : (6,) or (n, 6) array
        True poses, mm and rad.
    rng : numpy.random.Generator
        Source of the noise.
    accuracy_mm : float
        Point accuracy of the instrument, mm.

    Returns
    -------
    ndarray of the shape of ``pose``
    """
    pose = np.asarray(pose, dtype=float)
    if pose.shape[-1] != 6:
        raise ValueError(f"reference_instrument: poses have 6 components, got shape {pose.shape}")
    bound = np.array([accuracy_mm] * 3 + [accuracy_mm / REFERENCE_BASELINE_MM] * 3)
    return pose + rng.uniform(-1.0, 1.0, pose.shape) * bound


def _amplitudes(amplitudes) -> np.ndarray:
    amp = np.asarray(amplitudes, dtype=float)
    if amp.shape != (6,) or not np.isfinite(amp).all() or (amp <= 0).any():
        raise ValueError(f"amplitudes must be 6 finite numbers > 0 (mm, mm, mm, rad, rad, rad), got {amplitudes!r}")
    return amp


def _segment_samples(dt, ramp_s, hold_s) -> tuple[int, int]:
    if not (dt > 0 and ramp_s > 0 and hold_s > 0):
        raise ValueError(f"dt = {dt!r}, ramp_s = {ramp_s!r} and hold_s = {hold_s!r} must be > 0")
    n_ramp, n_hold = int(round(ramp_s / dt)), int(round(hold_s / dt))
    if n_ramp < 1 or n_hold < 2:
        raise ValueError(f"ramp_s = {ramp_s!r} and hold_s = {hold_s!r} must be at least 1 and 2 samples of dt = {dt!r}")
    return n_ramp, n_hold
