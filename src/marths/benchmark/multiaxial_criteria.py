"""The multi-axial RTHS benchmark's reference response and evaluation criteria (:mod:`marths.benchmark.multiaxial`):
the reference frame's response (README section 1, departure 6), J1-J10 (README section 9, ``S5_Evaluation.m``), the
command voltages' realizability rule (section 6), the benchmark's signals from a run's channels, and the criteria
stored in a run record.
"""

from __future__ import annotations

import json
import math

import numpy as np

from ..errors import ConfigError
from .multiaxial_model import (EQ_THETA, EQ_X, FLOOR_EQS, FS_HZ, M_TO_MM, condense, coupler_setup, frame_matrices,
                               ground_influence)

#: command voltage (realizability check of S5, README section 6): V_i = (u_i / cg_i - c_i) / g_i, limit 3.8 V
VOLT_GAIN_MM_PER_V = (7.4921, 7.3907)
VOLT_OFFSET_MM = (0.0092, -0.0059)
VOLT_CG = (1.053, 1.055)
VOLT_LIMIT = 3.8

CRITERIA = ("J1", "J2", "J3", "J4", "J5", "J6", "J7", "J8", "J9", "J10")
_ACT, _IF, _FL = ("A1", "A2"), ("x", "theta"), ("x2", "theta2", "x3", "theta3")
CHANNELS = {"J1": _ACT, "J2": _ACT, "J3": _ACT, "J4": _ACT, "J5": _IF, "J6": _IF, "J7": _IF, "J8": _FL,
            "J9": _IF, "J10": _FL}
UNITS = {j: ("ms" if j in ("J1", "J4") else "%") for j in CRITERIA}
DESCRIPTIONS = {
    "J1": "tracking delay per actuator, finddelay(target stroke, measured stroke) (ms)",
    "J2": "normalized RMS tracking error per actuator, std(xa_m - xa_t) / std(xa_t)",
    "J3": "peak tracking error per actuator, max|xa_m - xa_t| / max|xa_t|",
    "J4": "the same expression as J1 (listed under estimation; the estimated strokes are the measured ones)",
    "J5": "normalized RMS error of the measured (x, theta) against the numerical substructure's targets",
    "J6": "peak error of the measured (x, theta) against the numerical substructure's targets",
    "J7": "normalized RMS error of the measured (x, theta) against the reference structure",
    "J8": "normalized RMS error of floor 2 and 3 (x, theta), numerical substructure against the reference",
    "J9": "peak error of the measured (x, theta) against the reference structure",
    "J10": "peak error of floor 2 and 3 (x, theta), numerical substructure against the reference",
}
#: columns of :func:`reference_response` (and of the numerical substructure's signals)
REFERENCE_COLUMNS = ("x", "theta", "x2", "theta2", "x3", "theta3")
REFERENCE_UNITS = ("mm", "rad", "mm", "rad", "mm", "rad")


# ------------------------------------------------------------------------------------------- reference structure
def reference_response(t, ag, method: str = "lsim") -> np.ndarray:
    """The reference frame's response to the ground acceleration ``ag`` (mm/s^2, at the times ``t``), as the
    benchmark logs it (README section 1): columns :data:`REFERENCE_COLUMNS` = xRef = U(27) (mm), rRef = -U(21) (rad),
    U(26) (mm), U(22), U(13) (mm), U(3) (rad, SAP2000's sign).

    The frame is condensed statically on its massive equations (:func:`condense`); this is exact for its Rayleigh
    damping C = a M + b K: a massless equation reads b K_s u' + K_s u = 0, i.e. K_s (u + b u') = 0, so
    u_s + K_ss^-1 K_sm u_m decays with the time constant b and stays zero from rest (also step by step in the
    Newmark scheme, whose massless rows give K_s (U + b V) = 0 at every step).

    ``method``: ``"lsim"`` (default): ``scipy.signal.lsim``, the ground acceleration interpolated linearly between
    the samples; ``"newmark"``: the benchmark's own integrator (constant average acceleration at the samples' step,
    zero initial state, the load at the end of each step, README section 7), as a discrete state space run by
    ``scipy.signal.dlsim``. They differ by ~3e-4 of the signals' std on El Centro (the scheme's period error
    (omega dt)^2 / 12 on the first mode and the interpolation of the load).
    """
    from scipy import signal

    if method not in ("lsim", "newmark"):
        raise ConfigError(f"reference_response: method = '{method}' is not 'lsim' or 'newmark'")
    M, K, C = frame_matrices("reference")
    Mm, Km, Cm, T, keep = condense(M, K, C)
    n = keep.size
    l = ground_influence()[keep]
    rows = [EQ_X - 1, EQ_THETA - 1, FLOOR_EQS[0] - 1, FLOOR_EQS[1] - 1, FLOOR_EQS[2] - 1, FLOOR_EQS[3] - 1]
    sign = np.array([M_TO_MM, -1.0, M_TO_MM, 1.0, M_TO_MM, 1.0])
    Cu = T[rows] * sign[:, None]                             # output from the master displacements
    t = np.asarray(t, float)
    a = np.asarray(ag, float).ravel() / M_TO_MM                # m/s^2
    if t.size < 2:
        return np.zeros((t.size, 6))
    if method == "lsim":
        Minv = np.linalg.inv(Mm)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ Km, -Minv @ Cm]])
        B = np.concatenate([np.zeros(n), -l])[:, None]      # M_m u'' = -M_m l a_g  ->  u'' = -l a_g
        _, y, _ = signal.lsim((A, B, np.hstack([Cu, np.zeros((6, n))]), np.zeros((6, 1))), a, t - t[0])
        return np.asarray(y, float).reshape(t.size, 6)
    h = float(np.median(np.diff(t)))
    g, b = 0.5, 0.25
    a0, a1, a2, a3, a4, a5 = 1 / (b * h * h), g / (b * h), 1 / (b * h), 1 / (2 * b) - 1, g / b - 1, h / 2 * (g / b - 2)
    Ki = np.linalg.inv(Km + a0 * Mm + a1 * Cm)
    I, Z = np.eye(n), np.zeros((n, n))
    # U1 = Ki (P1 + M (a0 U + a2 V + a3 A) + C (a1 U + a4 V + a5 A)); A1 = a0 (U1 - U) - a2 V - a3 A;
    # V1 = V + h (1 - g) A + g h A1; state (U, V, A), input a_g(t_k+1), P = -M_m l a_g
    RU = Ki @ np.hstack([a0 * Mm + a1 * Cm, a2 * Mm + a4 * Cm, a3 * Mm + a5 * Cm])
    BU = Ki @ (-Mm @ l)[:, None]
    RA = a0 * (RU - np.hstack([I, Z, Z])) - np.hstack([Z, a2 * I, a3 * I])
    BA = a0 * BU
    RV = np.hstack([Z, I, h * (1 - g) * I]) + g * h * RA
    BV = g * h * BA
    Ad, Bd = np.vstack([RU, RV, RA]), np.vstack([BU, BV, BA])
    Cx = np.hstack([Cu, np.zeros((6, 2 * n))])
    # the logged U(t_k) is the state after the step with the load at t_k: y_k = Cx (Ad x_k + Bd a_k)
    _, y, _ = signal.dlsim((Ad, Bd, Cx @ Ad, Cx @ Bd, h), a[:, None])
    return np.asarray(y, float).reshape(t.size, 6)


# ------------------------------------------------------------------------------------------------------ criteria
def finddelay(x, y) -> int:
    """MATLAB's ``finddelay(x, y)`` for two vectors: the lag (samples) at which |xcorr(x, y)| normalized by
    sqrt(sum x^2 sum y^2) is largest, positive when y lags x; among equal maxima the smallest |lag|, the positive
    delay on a tie; 0 when a signal is all zeros or the largest normalized value is below 1e-8."""
    from scipy import signal

    x, y = np.asarray(x, float).ravel(), np.asarray(y, float).ravel()
    cxx, cyy = float(np.dot(x, x)), float(np.dot(y, y))
    if x.size == 0 or y.size == 0 or cxx == 0.0 or cyy == 0.0:
        return 0
    maxlag = max(x.size, y.size) - 1
    c = np.abs(signal.correlate(x, y, mode="full", method="auto")) / math.sqrt(cxx * cyy)
    lags = np.arange(-(y.size - 1), x.size)                 # xcorr(x, y)(m) = sum x(n + m) y(n)
    keep = np.abs(lags) <= maxlag
    c, lags = c[keep], lags[keep]
    cmax = float(c.max())
    if cmax < 1e-8:
        return 0
    cand = lags[c >= cmax * (1.0 - 1e-12)]                  # equal maxima, to an FFT correlation's rounding
    best = min(cand, key=lambda m: (abs(m), m > 0))         # smallest |lag|; on a tie the negative lag (delay > 0)
    return int(-best)


def _nrms(e, r) -> float:
    d = float(np.std(r, ddof=1)) if np.size(r) > 1 else 0.0
    return 100.0 * float(np.std(e, ddof=1)) / d if d > 0 else float("nan")


def _peak(e, r) -> float:
    d = float(np.max(np.abs(r))) if np.size(r) else 0.0
    return 100.0 * float(np.max(np.abs(e))) / d if d > 0 else float("nan")


def criteria(xa_t, xa_m, est, num, ref, floors_num, floors_ref, fs: float = FS_HZ) -> dict[str, list[float]]:
    """J1-J10 of the benchmark (README section 9, S5_Evaluation.m), one value per channel (:data:`CHANNELS`).

    ``xa_t``, ``xa_m``: target and measured strokes (samples x 2, mm); ``est``: the (x, theta) estimated from the
    measured strokes (mm, rad); ``num``: the numerical substructure's (x, theta) targets; ``ref``: the reference
    structure's (x, theta); ``floors_num``, ``floors_ref``: (x2, theta2, x3, theta3) of the numerical substructure and
    the reference (any consistent units: every J but J1/J4 is a ratio, in %). std is the sample standard deviation
    and peak max|.|; J1 = J4 = finddelay(xa_t, xa_m) / fs in ms.
    """
    xa_t, xa_m, est, num, ref = (np.asarray(a, float).reshape(len(a), -1) for a in (xa_t, xa_m, est, num, ref))
    fn, fr = np.asarray(floors_num, float), np.asarray(floors_ref, float)
    J1 = [1e3 * finddelay(xa_t[:, i], xa_m[:, i]) / fs for i in range(2)]
    return {
        "J1": J1,
        "J2": [_nrms(xa_m[:, i] - xa_t[:, i], xa_t[:, i]) for i in range(2)],
        "J3": [_peak(xa_m[:, i] - xa_t[:, i], xa_t[:, i]) for i in range(2)],
        "J4": list(J1),
        "J5": [_nrms(est[:, i] - num[:, i], num[:, i]) for i in range(2)],
        "J6": [_peak(est[:, i] - num[:, i], num[:, i]) for i in range(2)],
        "J7": [_nrms(est[:, i] - ref[:, i], ref[:, i]) for i in range(2)],
        "J8": [_nrms(fn[:, i] - fr[:, i], fr[:, i]) for i in range(4)],
        "J9": [_peak(est[:, i] - ref[:, i], ref[:, i]) for i in range(2)],
        "J10": [_peak(fn[:, i] - fr[:, i], fr[:, i]) for i in range(4)],
    }


def command_voltages(u) -> np.ndarray:
    """The command voltages of the realizability check (README section 6) of actuator commands u (samples x 2, mm)."""
    u = np.asarray(u, float).reshape(-1, 2)
    return np.column_stack([(u[:, i] / VOLT_CG[i] - VOLT_OFFSET_MM[i]) / VOLT_GAIN_MM_PER_V[i] for i in range(2)])


def realizable(u) -> bool:
    """The benchmark's rule (S5): not realizable when max|V1| > 3.8 V **and** max|V2| > 3.8 V."""
    v = np.max(np.abs(command_voltages(u)), axis=0) if np.size(u) else np.zeros(2)
    return not bool(v[0] > VOLT_LIMIT and v[1] > VOLT_LIMIT)


def signals(data: dict, setup=None) -> dict:
    """The benchmark's logged signals from a run's channels (``RunResult.test_data``): ``t``, ``ag`` (mm/s^2),
    ``xa_t`` (target strokes, the setup's exact inverse of the targets), ``xa_m`` (measured strokes: the DAQ's
    sensor channels), ``est`` (the setup's (x, theta) from them), ``num`` (the targets: 1000 U_N(27), -U_N(21)),
    ``floors_num`` (U_N of equations 26, 22, 13, 3), ``u`` (actuator commands)."""
    setup = setup or coupler_setup()
    target = np.asarray(data["target"], float)
    x = np.asarray(data["substructure_state"], float)
    return {"t": np.asarray(data["time"], float), "ag": np.asarray(data["ground_accel"], float)[:, 0],
            "xa_t": setup.strokes(target) if len(target) else np.zeros((0, 2)),
            "xa_m": np.asarray(data["sensor_stroke"], float), "est": np.asarray(data["measured"], float),
            "num": target, "floors_num": x[:, [e - 1 for e in FLOOR_EQS]],
            "u": np.asarray(data["actuator_command"], float)}



def store_criteria(path, crit: dict, stable: bool, ref=None, extra: dict | None = None) -> None:
    """Add the benchmark's criteria (and the reference response) to a run record: group ``benchmark``, attributes
    ``name`` = "marths", ``stable``, ``units`` and ``channels`` (JSON), ``J1``... (one value per channel), dataset
    ``reference`` (samples x 6, :data:`REFERENCE_COLUMNS`)."""
    import h5py

    with h5py.File(path, "a") as h5:
        if "benchmark" in h5:
            del h5["benchmark"]
        g = h5.create_group("benchmark")
        g.attrs["name"] = "marths"
        g.attrs["stable"] = bool(stable)
        g.attrs["units"] = json.dumps(UNITS)
        g.attrs["channels"] = json.dumps({j: list(CHANNELS[j]) for j in CRITERIA})
        for k, v in crit.items():
            g.attrs[k] = np.asarray(v, float)
        for k, v in (extra or {}).items():
            g.attrs[k] = v
        if ref is not None:
            d = g.create_dataset("reference", data=np.asarray(ref, float))
            d.attrs["columns"] = json.dumps(list(REFERENCE_COLUMNS))
            d.attrs["units"] = json.dumps(list(REFERENCE_UNITS))
