"""Assessment indices of a hybrid simulation, thesis Section 2.6, eqs. (2.108)-(2.127).

Pure functions on numpy arrays; no plotting. Two families:

*Local* indices (the tracking of one boundary DOF or actuator, measured ``y`` against target ``r``):

* :func:`nrmse` -- normalized RMS error (2.116) with the three normalizations, in %;
* :func:`npae` -- normalized peak absolute error (7.22), in % (delegates to :mod:`marths.metrics.tracking`);
* :func:`tracking_indicator`, :func:`amplitude_indicator` -- Mercan & Ricles (2009): the enclosed area of the
  synchronization subspace plot (SSP, ``y`` against ``r``) and the inclination of its principal axis;
* :func:`frequency_evaluation_index` -- Guo et al. (2014), (2.108)-(2.109): amplitude and phase of the
  power-weighted transfer function from target to measured;
* :func:`delay_by_cross_correlation` -- lag of the largest cross-correlation, sub-sample refined;
* :func:`hsem` -- Mosqueda et al. (2007) hybrid simulation error monitor (2.110)-(2.115), actuator coordinates.

*Global* and *predictive* indices:

* :func:`eei` -- Ahmadizadeh & Mosqueda (2009) energy error index (2.117)-(2.123) of the whole substructured model;
* :func:`ppi`, :func:`psi` -- Maghareh et al. (2014) predictive performance and stability indicators (2.124)-(2.127)
  of an SDOF RTHS design, computed before a test; :func:`error_variance` and :func:`critical_delay` are their parts
  (in :mod:`marths.metrics.predictive`, re-exported here).

:func:`assess_run` gathers the local indices of each DOF of a run's ``data`` dict.

Units: the signals may be in any consistent units (mm, rad, ...); indices in % or degrees are dimensionless, the
tracking indicator has the signals' unit squared, energies have force x displacement units (N m = J for N and m,
N mm for N and mm), delays are in seconds unless the name says ms.

Sign conventions (one for the whole module):

* tracking error ``e = y - r`` (measured minus target), as in thesis Section 3 / 7;
* a *lag* (measured behind target) gives TI > 0, FEI phase < 0, cross-correlation delay > 0;
* the energy errors keep the printed increments of (2.114)-(2.115), ``(q_{k-1} - q_k)``, with ``t`` the restoring
  force in actuator coordinates (``r = T^T t``, the force the specimen resists with, positive with the
  displacement for a spring). Then E^error = int t^T d(q^target - q^meas): **positive when the errors remove
  (dissipate) energy, negative when they inject it** -- a displacement lag injects energy (the negative damping
  of a delay), so it gives HSEM < 0. The EEI (2.118) has the same sign: E_I - (E_K + E_D + E_S + E_E) < 0 when
  the system holds more energy than was put in. With these signs HSEM is exactly the experimental part of the EEI.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import tracking as _tracking
from .predictive import critical_delay, error_variance, ppi, psi

__all__ = [
    "nrmse", "npae", "tracking_indicator", "amplitude_indicator", "frequency_evaluation_index",
    "delay_by_cross_correlation", "EnergyIndex", "hsem", "eei", "error_variance", "ppi", "critical_delay", "psi",
    "assess_run",
]


# ---------------------------------------------------------------------------------------------------- helpers


def _pair(measured, target):
    y, r = np.asarray(measured, float), np.asarray(target, float)
    if y.shape != r.shape:
        raise ValueError(f"measured {y.shape} and target {r.shape} must have the same shape")
    if y.ndim not in (1, 2) or y.shape[0] < 2:
        raise ValueError("measured and target must be (samples,) or (samples, dofs) arrays with >= 2 samples")
    return y, r


def _cols(a):
    """As a (samples, n) array."""
    a = np.asarray(a, float)
    return a[:, None] if a.ndim == 1 else a


def _work(force, disp):
    """Cumulative work sum_i 1/2 (f_{i-1} + f_i)^T (x_i - x_{i-1}) (trapezoid rule on increments), 0 at sample 0."""
    f, x = _cols(force), _cols(disp)
    if f.shape != x.shape:
        raise ValueError(f"force {f.shape} and displacement {x.shape} histories must have the same shape")
    inc = np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(inc)])


def _strain_energy(e_strain, K, u_y):
    """E^strain (2.112) = 1/2 u_y^T K u_y, or the value given, or 0 (elastic specimen) when neither is given."""
    if e_strain is not None:
        return float(e_strain)
    if K is None or u_y is None:
        return 0.0
    uy = np.atleast_1d(np.asarray(u_y, float))
    Km = np.atleast_2d(np.asarray(K, float))
    return float(0.5 * uy @ Km @ uy)


@dataclass(frozen=True)
class EnergyIndex:
    """A normalized energy index: ``value`` (final, dimensionless), ``history`` (per sample, dimensionless),
    ``energy_error`` (E^error per sample, energy units), ``normalizer`` (E^input + E^strain, energy units) and, for
    the EEI, the energy ``components`` (per-sample histories E_I, E_K, E_D, E_S, E_E)."""

    value: float
    history: np.ndarray
    energy_error: np.ndarray
    normalizer: float
    components: dict = field(default_factory=dict)


def _normalize(e_input, e_strain, what):
    den = float(e_input) + float(e_strain)
    if not np.isfinite(den) or den <= 0.0:
        raise ValueError(f"{what}: E^input + E^strain = {den} must be positive")
    return den


# ------------------------------------------------------------------------------------------------ local indices


def nrmse(measured, target, norm: str = "rms"):
    """Normalized RMS tracking error, thesis eq. (2.116), in percent.

    ``100 sqrt(mean((y_k - r_k)^2)) / m_N`` with the normalization ``norm``:

    * ``"rms"`` (option 1, the default): m_N = sqrt(mean(r_k^2));
    * ``"peak"`` (option 2): m_N = max|r_k|;
    * ``"range"`` (option 3): m_N = |max r_k - min r_k| -- the normalization of thesis eq. (7.23); for 1-D input
      it is :func:`marths.metrics.tracking.nrmse` itself.

    Note the default differs from :func:`marths.metrics.tracking.nrmse` (range). ``measured`` (y) and ``target``
    (r) are (samples,) arrays -> float, or (samples, dofs) -> one value per column (array).
    """
    y, r = _pair(measured, target)
    if norm == "range" and y.ndim == 1:
        return _tracking.nrmse(y, r)
    err = np.sqrt(np.mean((y - r) ** 2, axis=0))
    if norm == "rms":
        m = np.sqrt(np.mean(r**2, axis=0))
    elif norm == "peak":
        m = np.max(np.abs(r), axis=0)
    elif norm == "range":
        m = np.abs(np.max(r, axis=0) - np.min(r, axis=0))
    else:
        raise ValueError(f"norm must be 'rms', 'peak' or 'range', not {norm!r}")
    out = 100.0 * err / m
    return float(out) if np.ndim(out) == 0 else out


def npae(measured, target):
    """Normalized peak absolute error ``100 max|y - r| / max|r|``, in percent, thesis eq. (7.22).

    Delegates to :func:`marths.metrics.tracking.npae`; (samples, dofs) input gives one value per column.
    """
    y, r = _pair(measured, target)
    if y.ndim == 1:
        return _tracking.npae(y, r)
    return np.array([_tracking.npae(y[:, j], r[:, j]) for j in range(y.shape[1])])


def tracking_indicator(measured, target, history: bool = False):
    """Tracking indicator TI of Mercan & Ricles (2009): the signed enclosed area of the synchronization subspace
    plot (target r on the abscissa, measured y on the ordinate), in the signals' unit squared.

    Trapezoid (shoelace) form, cumulative over the samples:

        A_k  = sum_{i<=k} 1/2 (y_i + y_{i-1}) (r_i - r_{i-1})      (= int y dr)
        TA_k = sum_{i<=k} 1/2 (r_i + r_{i-1}) (y_i - y_{i-1})      (= int r dy)
        TI_k = 1/2 (TA_k - A_k) = 1/4 sum [(y_i - y_{i-1})(r_i + r_{i-1}) - (r_i - r_{i-1})(y_i + y_{i-1})]

    i.e. 1/2 closed-integral (r dy - y dr), the area swept counter-clockwise. Convention: **TI > 0 for a lag** (y
    behind r traces the SSP counter-clockwise), TI < 0 for a lead, 0 for perfect tracking or a pure amplitude
    error. For r = a sin(wt), y = a sin(w(t - tau)) the SSP is an ellipse of area pi a^2 sin(w tau) per cycle, so
    TI grows by that much each cycle. (Mercan & Ricles write TI = (A - TA)/2 with their own A, TA; the sum printed
    without the trapezoid halves is twice this area.)

    ``measured``, ``target``: (samples,) arrays. Returns the final TI (float), or (TI, history) with ``history``
    the (samples,) array TI_k (TI_0 = 0) when ``history`` is true.
    """
    y, r = _pair(measured, target)
    if y.ndim != 1:
        raise ValueError("tracking_indicator takes one DOF: (samples,) arrays")
    a = 0.5 * (y[1:] + y[:-1]) * np.diff(r)
    ta = 0.5 * (r[1:] + r[:-1]) * np.diff(y)
    ti = np.concatenate([[0.0], np.cumsum(0.5 * (ta - a))])
    return (float(ti[-1]), ti) if history else float(ti[-1])


def amplitude_indicator(measured, target) -> float:
    """Amplitude indicator theta_pc of Mercan & Ricles (2009), in degrees: the inclination of the principal axis
    of the (r, y) cloud of the SSP, by principal component analysis (eigenvector of the largest eigenvalue of the
    covariance of the mean-removed points).

    45 deg = perfect amplitude; above 45 deg overshoot, below undershoot; for y = g r exactly atan(g). The angle is
    folded into (-90, 90] deg (an axis has no direction).
    """
    y, r = _pair(measured, target)
    if y.ndim != 1:
        raise ValueError("amplitude_indicator takes one DOF: (samples,) arrays")
    X = np.column_stack([r - r.mean(), y - y.mean()])
    w, v = np.linalg.eigh(X.T @ X)
    vx, vy = v[:, np.argmax(w)]
    ang = float(np.degrees(np.arctan2(vy, vx)))
    if ang > 90.0:
        ang -= 180.0
    elif ang <= -90.0:
        ang += 180.0
    return ang


def _default_nperseg(n: int) -> int:
    return n if n < 256 else max(256, n // 8)


def frequency_evaluation_index(measured, target, dt: float, band_hz=None, nperseg: int | None = None,
                               window: str = "hann", complex_value: bool = False):
    """Frequency evaluation index of Guo et al. (2014), thesis eqs. (2.108)-(2.109).

        FEI = sum_f w(f) S_ry(f) / S_rr(f),   w(f) = S_rr(f) / sum_f S_rr(f)   =>   FEI = sum_f S_ry / sum_f S_rr

    over the one-sided Welch frequencies f (in ``band_hz = (f_lo, f_hi)`` if given, inclusive), with S_rr the
    auto-spectrum of the target (:func:`scipy.signal.welch`) and S_ry the cross-spectrum target -> measured
    (:func:`scipy.signal.csd` (r, y) = E[conj(R) Y]), so that S_ry / S_rr is the transfer function Y/R. The weights
    are the target's power fractions: the index is the power-weighted mean transfer function. (The thesis words
    it as a ratio of auto-spectra S_yy/S_rr, which is real and has no phase; the cross-spectrum, as in Guo et al.,
    gives the phase (2.109).)

    Returns ``(A, phi_deg)``: A = |FEI| (2.108) (1 = perfect amplitude), phi = angle(FEI) in degrees in (-180, 180]
    (2.109, the four-quadrant arctan), **negative for a lag**. For y = g r(t - tau): A ~ g, phi ~ -w_bar tau with
    w_bar the power-weighted mean frequency of r; exactly g and -w tau for a sine on a Welch bin. ``complex_value``
    returns the complex FEI instead.

    ``dt`` sampling interval (s); ``nperseg`` Welch segment length (default: all samples below 256, else
    max(256, samples // 8)); ``window`` the Welch window (periodic Hann by default), segments overlap by half and
    their means are removed.
    """
    from scipy import signal

    y, r = _pair(measured, target)
    if y.ndim != 1:
        raise ValueError("frequency_evaluation_index takes one DOF: (samples,) arrays")
    nper = min(len(r), int(nperseg) if nperseg else _default_nperseg(len(r)))
    fs = 1.0 / float(dt)
    f, s_rr = signal.welch(r, fs=fs, window=window, nperseg=nper)
    _, s_ry = signal.csd(r, y, fs=fs, window=window, nperseg=nper)
    sel = np.ones(f.shape, bool)
    if band_hz is not None:
        lo, hi = band_hz
        sel = (f >= lo) & (f <= hi)
    den = np.sum(s_rr[sel])
    if not den > 0:
        raise ValueError("the target has no power in the band")
    fei = np.sum(s_ry[sel]) / den
    if complex_value:
        return complex(fei)
    return float(np.abs(fei)), float(np.degrees(np.angle(fei)))


def delay_by_cross_correlation(measured, target, dt: float, max_lag_s: float | None = None) -> float:
    """Delay (s) of ``measured`` behind ``target``: the lag of the largest cross-correlation, **positive when
    measured lags**.

    c(l) = sum_n y(n + l) r(n) of the mean-removed signals (:func:`scipy.signal.correlate`, full, by FFT; the
    ordinary biased estimate), the integer lag of its largest (positive) value within |l| <= ``max_lag_s`` (all
    lags if None), refined by the parabola through the three samples around it:
    delta = (c(l-1) - c(l+1)) / (2 (c(l-1) - 2 c(l) + c(l+1))), |delta| <= 1/2. Returns (l + delta) dt; nan when
    no lag has a positive correlation (e.g. a constant signal).
    """
    from scipy import signal

    y, r = _pair(measured, target)
    if y.ndim != 1:
        raise ValueError("delay_by_cross_correlation takes one DOF: (samples,) arrays")
    y, r = y - y.mean(), r - r.mean()
    c = signal.correlate(y, r, mode="full", method="fft")
    lags = signal.correlation_lags(len(y), len(r), mode="full")
    idx = np.arange(len(c))
    if max_lag_s is not None:
        idx = idx[np.abs(lags) <= int(np.floor(max_lag_s / dt + 1e-9))]
    k = idx[np.argmax(c[idx])]
    if not c[k] > 0.0:
        return float("nan")  # a constant signal, or no positive correlation at the lags allowed
    delta = 0.0
    if 0 < k < len(c) - 1:
        cm, c0, cp = c[k - 1], c[k], c[k + 1]
        den = cm - 2.0 * c0 + cp
        if den < 0.0:
            delta = float(np.clip(0.5 * (cm - cp) / den, -0.5, 0.5))
    return float((lags[k] + delta) * dt)


# --------------------------------------------------------------------------------------------- energy indices


def hsem(q_meas, q_target, t_meas, e_input: float | None = None, e_strain: float | None = None, *, p=None, u=None,
         K=None, u_y=None) -> EnergyIndex:
    """Hybrid simulation error monitor of Mosqueda et al. (2007), thesis eqs. (2.110)-(2.115), in actuator
    coordinates.

    Per step k (k = 1 .. N-1), with t the measured restoring force in actuator coordinates (r = T^T t):

        E^BE_k = 1/2 (t_{k-1} + t_k)^T (q^meas_{k-1}   - q^meas_k)      (2.114)
        E^E_k  = 1/2 (t_{k-1} + t_k)^T (q^target_{k-1} - q^target_k)    (2.115)
        E^error_k = E^error_{k-1} + (E^BE_k - E^E_k),  E^error_0 = 0     (2.113)

    so E^error_k = int t^T d(q^target - q^meas): **positive when the errors dissipate energy, negative when they
    inject it** (a displacement lag of a spring injects pi k a^2 sin(w tau) per cycle: E^error < 0). The history is
    aligned with the samples (E^error_k holds the increments up to sample k).

    Normalized (2.110): HSEM_k = E^error_k / (E^input + E^strain), with

    * E^input (2.111): ``e_input``, else the largest value over the record of the cumulative input energy
      int p^T du (trapezoid on increments) of the supplied ``p`` (external force, e.g. -M iota a_g) and ``u``
      (displacement of the numerical model) -- its final value when the input energy grows monotonically;
    * E^strain (2.112): ``e_strain``, else 1/2 u_y^T K u_y from ``K`` and ``u_y`` (yield displacement), else 0.

    ``q_meas``, ``q_target``, ``t_meas``: (samples,) or (samples, actuators) arrays, displacement and force in
    consistent units. Returns an :class:`EnergyIndex` (``value`` = HSEM at the last sample).
    """
    qm, qt, t = _cols(q_meas), _cols(q_target), _cols(t_meas)
    if not (qm.shape == qt.shape == t.shape) or qm.shape[0] < 2:
        raise ValueError("q_meas, q_target and t_meas must be equal (samples, actuators) arrays, >= 2 samples")
    tbar = 0.5 * (t[1:] + t[:-1])
    e_be = np.sum(tbar * (qm[:-1] - qm[1:]), axis=1)
    e_e = np.sum(tbar * (qt[:-1] - qt[1:]), axis=1)
    err = np.concatenate([[0.0], np.cumsum(e_be - e_e)])
    if e_input is None:
        if p is None or u is None:
            raise ValueError("hsem: give e_input, or p and u to compute it")
        e_input = float(np.max(_work(p, u)))
    den = _normalize(e_input, _strain_energy(e_strain, K, u_y), "hsem")
    return EnergyIndex(float(err[-1] / den), err / den, err, den)


def eei(M, C, u, v, r, p=None, *, a_g=None, iota=None, r_meas=None, u_meas=None, e_strain: float | None = None,
        K=None, u_y=None) -> EnergyIndex:
    """Energy error index of Ahmadizadeh & Mosqueda (2009), thesis eqs. (2.117)-(2.123): the unbalanced energy of
    the whole substructured model, numerical and experimental errors included.

    For the numerical substructure M u'' + C u' + r(u) + r^meas = p (relative coordinates, p = -M iota a_g for a
    ground motion), with every integral by the trapezoid rule on the increments and energies counted from the
    first sample:

        E_I = int p^T du (2.119),  E_K = 1/2 u'^T M u' - (same at sample 0) (2.120),  E_D = int (C u')^T du (2.121),
        E_S = int r^T du (2.122),  E_E = int (r^meas)^T du^meas (2.123)
        E^error = E_I - (E_K + E_D + E_S + E_E) (2.118),   EEI = E^error / (E^input + E^strain) (2.117)

    E^error < 0 when the system holds more energy than was put in (errors injecting energy, e.g. a displacement
    lag), > 0 when errors dissipate it -- the sign of :func:`hsem`. For an exact numerical integration E^error is
    int (r^meas)^T d(u - u^meas), the HSEM's error in the substructure's coordinates: the HSEM is the part of the
    EEI from the experimental errors (the "lower bound"); the EEI adds the numerical integration's energy errors.

    ``M``, ``C``: scalars or (n, n) matrices; ``u``, ``v``, ``r``: (samples,) or (samples, n) histories of the
    numerical displacement, velocity and restoring force; ``p`` the (samples, n) external force, or ``a_g`` (the
    ground acceleration history) with the influence vector ``iota`` (default ones) to form p = -M iota a_g;
    ``r_meas``, ``u_meas``: the measured experimental force and displacement, any conjugate pair of coordinates
    (actuator t, q or substructure r, u; omitted = no experimental part). E^input is the largest value of E_I over
    the record; E^strain as in :func:`hsem`. Returns an :class:`EnergyIndex` whose ``components`` hold the
    histories E_I, E_K, E_D, E_S, E_E.
    """
    U, V, R = _cols(u), _cols(v), _cols(r)
    n = U.shape[1]
    if not (U.shape == V.shape == R.shape) or U.shape[0] < 2:
        raise ValueError("u, v and r must be equal (samples, n) arrays, >= 2 samples")
    Mm = np.eye(n) * float(M) if np.ndim(M) == 0 else np.atleast_2d(np.asarray(M, float))
    Cm = np.eye(n) * float(C) if np.ndim(C) == 0 else np.atleast_2d(np.asarray(C, float))
    if p is None:
        if a_g is None:
            raise ValueError("eei: give p or a_g")
        io = np.ones(n) if iota is None else np.asarray(iota, float).reshape(n)
        P = -np.outer(np.asarray(a_g, float), Mm @ io)
    else:
        P = _cols(p)
    e_i = _work(P, U)
    kin = 0.5 * np.einsum("ki,ij,kj->k", V, Mm, V)
    e_k = kin - kin[0]
    e_d = _work(V @ Cm.T, U)
    e_s = _work(R, U)
    if (r_meas is None) != (u_meas is None):
        raise ValueError("eei: give both r_meas and u_meas, or neither")
    e_e = np.zeros(U.shape[0]) if r_meas is None else _work(r_meas, u_meas)
    err = e_i - (e_k + e_d + e_s + e_e)
    den = _normalize(float(np.max(e_i)), _strain_energy(e_strain, K, u_y), "eei")
    comps = {"E_I": e_i, "E_K": e_k, "E_D": e_d, "E_S": e_s, "E_E": e_e}
    return EnergyIndex(float(err[-1] / den), err / den, err, den, comps)


# ------------------------------------------------------------------------------------------------- run summary


def assess_run(data: dict, dt: float, dofs=None, *, names=None, mask=None, max_lag_s: float | None = None) -> dict:
    """Local assessment indices of each DOF of a run.

    ``data``: a dict with ``target`` and ``measured`` arrays of shape (samples, DOFs) (as
    ``marths.procedures.hybrid_test.run(...).data``); ``dt`` the sampling interval (s); ``mask`` an optional
    boolean (samples,) selection (e.g. the run's ``test_mask``); ``dofs``: None (every column whose target moves),
    a :class:`marths.blocks.Signals` (its moving columns, keyed by name), or a sequence of column indices or names
    (names need ``names`` or a Signals); ``names`` the column names for the keys (default: keys are the column
    indices).

    Returns ``{dof: {...}}`` with, per DOF: ``nrmse_rms_pct``, ``nrmse_peak_pct``, ``nrmse_range_pct`` (2.116),
    ``npae_pct`` (7.22), ``tracking_indicator`` (final TI, signal unit squared, > 0 lag),
    ``amplitude_indicator_deg`` (theta_pc), ``fei_amplitude``, ``fei_phase_deg`` (2.108)-(2.109), ``delay_ms``
    (cross-correlation, > 0 lag).
    """
    y, r = np.asarray(data["measured"], float), np.asarray(data["target"], float)
    if y.ndim == 1:
        y, r = y[:, None], r[:, None]
    if y.shape != r.shape:
        raise ValueError("data['measured'] and data['target'] must have the same shape")
    if mask is not None:
        mask = np.asarray(mask, bool)
        y, r = y[mask], r[mask]
    if hasattr(dofs, "names"):
        names = list(dofs.names)
        dofs = None
    moving = [j for j in range(r.shape[1]) if r.shape[0] > 1 and np.ptp(r[:, j]) > 0]
    if dofs is None:
        cols = moving
    else:
        cols = []
        for d in dofs:
            if isinstance(d, str):
                if names is None:
                    raise ValueError(f"DOF {d!r} given by name but no names")
                cols.append(list(names).index(d))
            else:
                cols.append(int(d))
    out = {}
    for j in cols:
        yj, rj = y[:, j], r[:, j]
        a, phi = frequency_evaluation_index(yj, rj, dt)
        out[names[j] if names is not None else j] = {
            "nrmse_rms_pct": nrmse(yj, rj, "rms"),
            "nrmse_peak_pct": nrmse(yj, rj, "peak"),
            "nrmse_range_pct": nrmse(yj, rj, "range"),
            "npae_pct": npae(yj, rj),
            "tracking_indicator": tracking_indicator(yj, rj),
            "amplitude_indicator_deg": amplitude_indicator(yj, rj),
            "fei_amplitude": a,
            "fei_phase_deg": phi,
            "delay_ms": 1e3 * delay_by_cross_correlation(yj, rj, dt, max_lag_s),
        }
    return out
