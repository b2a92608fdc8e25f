"""Excitation signals for system identification of the loading platform (thesis Section 5.6.1).

The identification test of the thesis drives every Cartesian DOF at once with "stationary, mutually uncorrelated,
random signals with a cutoff frequency of 25 Hz". :func:`band_limited_random` makes them: independent white Gaussian
sequences (one seeded stream per DOF) low-pass filtered by a zero-phase Butterworth filter, scaled to a requested RMS
per DOF and faded in and out so that the platform starts and ends at rest. Two alternatives:

* :func:`multisine` - random-phase multisines on the frequency grid of one period (no leakage when the spectra use
  segments of one period); a fresh phase realization every ``periods_per_block`` periods, so that the input
  cross-spectral matrix of six DOFs is invertible (one realization alone gives a rank-one matrix at every line);
* :func:`chirp_sequence` - linear sweeps, one DOF at a time (time division: sweeps of several DOFs at once are
  time-shifted copies of each other and as correlated as they can be).

Amplitudes are given per Cartesian DOF, translations in mm and rotations in degrees (:func:`rms_vector`); the signals
are returned in mm and rad. :func:`check_capacities` runs the trajectory through the platform's exact IKT and refuses
one whose strokes leave the actuators' stroke ranges or whose stroke rates exceed their velocity capacities, naming
the actuator, the limit and the Cartesian DOF that contributes most.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import signal

from ..errors import ConfigError
from ..platform.geometry import CARTESIAN_DOFS as DOF_NAMES

_ROT = np.array([False, False, False, True, True, True])

#: Default RMS per DOF: 0.5 mm in translation, 0.1 deg in rotation. Band-limited to 25 Hz on the small LBCB this
#: uses about a third of the actuators' velocity capacity at the peaks (350 mm/s) and a few percent of their strokes,
#: and keeps the geometric nonlinearity of the kinematics below 0.1 % while the signal stays 40-60 dB above the
#: sensors' noise in the band.
DEFAULT_RMS = (0.5, 0.5, 0.5, 0.1, 0.1, 0.1)

KINDS = ("random", "multisine", "chirp")


@dataclass(frozen=True)
class ExcitationSpec:
    """What an excitation is made of (stored with the identification data).

    Attributes
    ----------
    kind : "random", "multisine" or "chirp"
    duration_s : length of the record, s
    dt : sample period, s
    cutoff_hz : band edge, Hz (low-pass cutoff of the random signal, top line of the multisine, end of the sweep)
    rms : RMS per DOF (ux, uy, uz in mm; rx, ry, rz in deg)
    seed : seed of the random streams (one child stream per DOF)
    taper_s : length of the cosine fade-in and fade-out, s
    order : order of the Butterworth low-pass (random), applied forward and backward (zero phase)
    f_min_hz : lowest line of the multisine / start of the sweep, Hz
    period_samples : multisine period and sweep length, samples
    periods_per_block : multisine periods per phase realization
    """

    kind: str = "random"
    duration_s: float = 120.0
    dt: float = 0.001
    cutoff_hz: float = 25.0
    rms: tuple = DEFAULT_RMS
    seed: int = 0
    taper_s: float = 0.5
    order: int = 8
    f_min_hz: float = 0.1
    period_samples: int = 4096
    periods_per_block: int = 4

    def as_dict(self) -> dict:
        d = asdict(self)
        d["rms"] = list(self.rms)
        d["rms_units"] = "mm (ux, uy, uz), deg (rx, ry, rz)"
        return d


def rms_vector(rms=None) -> np.ndarray:
    """RMS per DOF in mm and rad from ``rms`` in mm and deg: a sequence of six, a dict by DOF name (``"ux"``,
    ``"rx"`` or ``"rx_deg"``; missing DOFs keep their default), a scalar (translations; rotations keep their
    default) or None (:data:`DEFAULT_RMS`)."""
    out = np.array(DEFAULT_RMS, dtype=float)
    if rms is None:
        pass
    elif isinstance(rms, dict):
        for key, val in rms.items():
            name = key[:-4] if key.endswith("_deg") else key[:-3] if key.endswith("_mm") else key
            if name not in DOF_NAMES:
                raise ConfigError(f"excitation amplitude '{key}': unknown DOF (allowed: {', '.join(DOF_NAMES)})")
            out[DOF_NAMES.index(name)] = float(val)
    elif np.isscalar(rms):
        out[:3] = float(rms)
    else:
        arr = np.asarray(rms, dtype=float)
        if arr.shape != (6,):
            raise ConfigError(f"excitation amplitudes must be six values (ux, uy, uz mm; rx, ry, rz deg), got "
                              f"shape {arr.shape}")
        out = arr.copy()
    for name, v in zip(DOF_NAMES, out):
        if not np.isfinite(v) or v < 0:
            raise ConfigError(f"excitation amplitude of {name} = {v} must be finite and >= 0")
    return np.where(_ROT, np.radians(out), out)


def _taper(n: int, dt: float, taper_s: float) -> np.ndarray:
    w = np.ones(n)
    m = min(int(round(taper_s / dt)), n // 2)
    if m > 0:
        ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(m) / m)
        w[:m] = ramp
        w[n - m:] = ramp[::-1]
    return w


def _streams(seed: int, n_dof: int):
    return [np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(n_dof)]


def _check_band(cutoff_hz: float, dt: float, what: str = "cutoff_hz"):
    if not (0 < cutoff_hz < 0.5 / dt):
        raise ConfigError(f"excitation {what} = {cutoff_hz:g} Hz is out of range (0, {0.5 / dt:g}) Hz (Nyquist)")


def _samples(duration_s: float, dt: float) -> int:
    n = int(round(duration_s / dt))
    if n < 16:
        raise ConfigError(f"excitation duration {duration_s:g} s is too short (at least 16 samples)")
    return n


def band_limited_random(duration_s: float, dt: float, cutoff_hz: float = 25.0, rms=None, seed: int = 0,
                        order: int = 8, taper_s: float = 0.5) -> np.ndarray:
    """Mutually uncorrelated band-limited Gaussian signals, one per Cartesian DOF: (n, 6) in mm and rad.

    Independent white Gaussian streams (seeded, one child seed per DOF) are filtered forward and backward by a
    Butterworth low-pass of ``order`` at ``cutoff_hz`` (zero phase; magnitude |B(f)|^2, -6 dB at the cutoff), scaled
    to the RMS of :func:`rms_vector` (``rms`` in mm and deg) over the untapered part, and faded in and out with
    ``taper_s`` cosine ramps.
    """
    _check_band(cutoff_hz, dt)
    n = _samples(duration_s, dt)
    sd = rms_vector(rms)
    sos = signal.butter(int(order), cutoff_hz, fs=1.0 / dt, output="sos")
    pad = min(n - 1, int(10.0 / (cutoff_hz * dt)))
    U = np.empty((n, 6))
    for j, rng in enumerate(_streams(seed, 6)):
        x = signal.sosfiltfilt(sos, rng.standard_normal(n), padlen=pad)
        x -= x.mean()
        U[:, j] = x / np.std(x) * sd[j]
    return U * _taper(n, dt, taper_s)[:, None]


def multisine(duration_s: float, dt: float, cutoff_hz: float = 25.0, rms=None, seed: int = 0,
              period_samples: int = 4096, f_min_hz: float = 0.1, periods_per_block: int = 4,
              taper_s: float = 0.5) -> np.ndarray:
    """Random-phase multisines, one per DOF: (n, 6) in mm and rad.

    Equal amplitudes on every line k / (period_samples dt) in [``f_min_hz``, ``cutoff_hz``], uniform random phases;
    a new phase realization (independent per DOF) every ``periods_per_block`` periods, so that the input spectral
    matrix averaged over the record has full rank when the record holds at least six blocks; consecutive
    realizations are joined by 50 ms raised-cosine crossfades (no jump in position or velocity). Scaled to the RMS
    of :func:`rms_vector` and faded in and out.
    """
    _check_band(cutoff_hz, dt)
    n = _samples(duration_s, dt)
    P = int(period_samples)
    if P < 8:
        raise ConfigError(f"multisine period of {P} samples is too short (at least 8)")
    f = np.fft.rfftfreq(P, dt)
    lines = np.flatnonzero((f >= max(f_min_hz, f[1])) & (f <= cutoff_hz))
    if lines.size == 0:
        raise ConfigError(f"multisine: no line of the period ({P} samples, {1 / (P * dt):g} Hz apart) lies in "
                          f"[{f_min_hz:g}, {cutoff_hz:g}] Hz")
    block = P * max(1, int(periods_per_block))
    fade = min(P // 8, max(1, int(round(0.05 / dt))))   # raised-cosine crossfade between realizations
    starts = np.arange(0, n, block)
    k = np.arange(n)
    sd = rms_vector(rms)
    U = np.empty((n, 6))
    for j, rng in enumerate(_streams(seed, 6)):
        x = np.zeros(n)
        for b, start in enumerate(starts):
            spec = np.zeros(P // 2 + 1, complex)
            spec[lines] = np.exp(2j * np.pi * rng.random(lines.size))
            period = np.fft.irfft(spec, P)
            # weight of realization b: 1 inside its block, crossfades of ``fade`` samples centred on its edges
            lo = start - fade // 2
            hi = start + block - fade // 2
            w = np.ones(n)
            if b > 0:
                w = np.where(k < lo, 0.0, w)
                ramp = (k >= lo) & (k < lo + fade)
                w[ramp] = 0.5 - 0.5 * np.cos(np.pi * (k[ramp] - lo) / fade)
            else:
                w = np.where(k < start, 0.0, w)
            if b < len(starts) - 1:
                w = np.where(k >= hi + fade, 0.0, w)
                ramp = (k >= hi) & (k < hi + fade)
                w[ramp] = 0.5 + 0.5 * np.cos(np.pi * (k[ramp] - hi) / fade)
            nz = w > 0
            x[nz] += w[nz] * period[(k[nz] - start) % P]
        x -= x.mean()
        U[:, j] = x / np.std(x) * sd[j]
    return U * _taper(n, dt, taper_s)[:, None]


def chirp_sequence(duration_s: float, dt: float, cutoff_hz: float = 25.0, rms=None, f_min_hz: float = 0.1,
                   sweep_samples: int = 4096, taper_s: float = 0.05) -> np.ndarray:
    """Linear sweeps from ``f_min_hz`` to ``cutoff_hz``, one DOF at a time: (n, 6) in mm and rad.

    The record is split into six equal slots; in slot j only DOF j moves, with back-to-back sweeps of
    ``sweep_samples`` each, faded in and out at the slot edges. The RMS of each DOF is that of :func:`rms_vector`
    within its slot.
    """
    _check_band(cutoff_hz, dt)
    n = _samples(duration_s, dt)
    L = int(sweep_samples)
    slot = n // 6
    if slot < L:
        raise ConfigError(f"chirp: {duration_s:g} s holds less than one sweep of {L * dt:g} s per DOF "
                          f"(need {6 * L * dt:g} s)")
    t = np.arange(L) * dt
    # each sweep faded in and out over 2 % of its length, so that back-to-back sweeps join without a jump
    sweep = signal.chirp(t, f_min_hz, t[-1], cutoff_hz, method="linear", phi=-90) * _taper(L, dt, 0.02 * L * dt)
    sd = rms_vector(rms)
    U = np.zeros((n, 6))
    w = _taper(slot, dt, taper_s)
    for j in range(6):
        x = np.tile(sweep, slot // L + 1)[:slot]
        x = x - x.mean()
        U[j * slot:(j + 1) * slot, j] = x / np.std(x) * sd[j] * w
    return U


def make_excitation(spec: ExcitationSpec) -> np.ndarray:
    """The (n, 6) trajectory (mm, rad) that ``spec`` describes."""
    if spec.kind == "random":
        return band_limited_random(spec.duration_s, spec.dt, spec.cutoff_hz, spec.rms, spec.seed, spec.order,
                                   spec.taper_s)
    if spec.kind == "multisine":
        return multisine(spec.duration_s, spec.dt, spec.cutoff_hz, spec.rms, spec.seed, spec.period_samples,
                         spec.f_min_hz, spec.periods_per_block, spec.taper_s)
    if spec.kind == "chirp":
        return chirp_sequence(spec.duration_s, spec.dt, spec.cutoff_hz, spec.rms, spec.f_min_hz,
                              spec.period_samples)
    raise ConfigError(f"excitation kind '{spec.kind}' is not allowed ({', '.join(KINDS)})")


def _culprit(J_row: np.ndarray, du: np.ndarray) -> str:
    contrib = J_row * du
    return DOF_NAMES[int(np.argmax(np.abs(contrib)))]


def check_capacities(U, platform, dt: float, utilisation: float = 1.0) -> dict:
    """Check a Cartesian trajectory ``U`` (n, 6; mm, rad) against the platform's actuator capacities.

    The strokes are the exact IKT of every pose (4.1)-(4.3); their rates are first differences over ``dt``. Raises
    :class:`~marths.errors.ConfigError` when a stroke leaves ``utilisation`` times its stroke range or a rate exceeds
    ``utilisation`` times the velocity capacity (4.12); the message names the actuator, the limit, the time and the
    Cartesian DOF that contributes most to it (through the Jacobian at home). Returns the peaks and the utilisation of
    each actuator: ``{"actuators", "stroke_peak_mm", "stroke_range_mm", "velocity_peak_mm_s", "velocity_mm_s",
    "stroke_utilisation", "velocity_utilisation"}``.
    """
    U = np.ascontiguousarray(U, dtype=float)
    if U.ndim != 2 or U.shape[1] != 6 or not np.isfinite(U).all():
        raise ConfigError(f"excitation must be a finite (n, 6) array, got shape {U.shape}")
    act = platform.actuators
    q = act.strokes(U)
    J = act.jacobian(np.zeros(6))
    lo, hi = act.stroke_range[:, 0] * utilisation, act.stroke_range[:, 1] * utilisation
    names = act.names
    for i in range(act.n):
        bad = np.flatnonzero((q[:, i] < lo[i]) | (q[:, i] > hi[i]))
        if bad.size:
            k = int(bad[np.argmax(np.abs(q[bad, i]))])
            dof = _culprit(J[i], U[k])
            raise ConfigError(f"excitation: actuator {names[i]} stroke {q[k, i]:.2f} mm at t = {k * dt:.3f} s is "
                              f"outside its limit [{lo[i]:.2f}, {hi[i]:.2f}] mm; reduce the amplitude of {dof} "
                              f"(largest contribution)")
    v = np.diff(q, axis=0) / dt if len(q) > 1 else np.zeros((1, act.n))
    vmax = np.asarray(act.velocity, float) * utilisation
    for i in range(act.n):
        k = int(np.argmax(np.abs(v[:, i])))
        if np.abs(v[k, i]) > vmax[i]:
            dof = _culprit(J[i], U[k + 1] - U[k])
            raise ConfigError(f"excitation: actuator {names[i]} velocity {abs(v[k, i]):.1f} mm/s at t = "
                              f"{(k + 1) * dt:.3f} s exceeds its capacity {vmax[i]:.1f} mm/s; reduce the amplitude "
                              f"of {dof} (largest contribution) or the cutoff frequency")
    peak_q = np.max(np.abs(q), axis=0)
    peak_v = np.max(np.abs(v), axis=0)
    rng = np.maximum(np.abs(act.stroke_range[:, 0]), np.abs(act.stroke_range[:, 1]))
    return {"actuators": list(names), "stroke_peak_mm": peak_q.tolist(), "stroke_range_mm": act.stroke_range.tolist(),
            "velocity_peak_mm_s": peak_v.tolist(), "velocity_mm_s": np.asarray(act.velocity, float).tolist(),
            "stroke_utilisation": float(np.max(peak_q / rng)),
            "velocity_utilisation": float(np.max(peak_v / np.asarray(act.velocity, float)))}
