"""Tracking indices, thesis eqs. (7.22)-(7.23): hand-computed values and closed forms for a delayed sine."""

from __future__ import annotations

import numpy as np
import pytest

from marths.metrics import crosstalk_peak, npae, nrmse, rms_error, tracking_summary


def test_npae_nrmse_hand_computed():
    target = [0.0, 2.0, -4.0, 1.0]
    measured = [0.5, 1.5, -3.0, 1.0]
    # by hand: errors 0.5, -0.5, 1.0, 0; max |e| = 1.0, max |r| = 4 -> NPAE = 25 %;
    # mean e^2 = 1.5 / 4 = 0.375, sqrt = 0.6123724, range 2 - (-4) = 6 -> NRMSE = 10.206207 %
    assert npae(measured, target) == pytest.approx(25.0, rel=1e-14)
    assert nrmse(measured, target) == pytest.approx(10.206207, rel=1e-7)
    assert npae(target, target) == 0.0 and nrmse(target, target) == 0.0
    assert isinstance(npae(measured, target), float) and isinstance(nrmse(measured, target), float)


@pytest.mark.parametrize("amp,tau", [(1.0, 0.005), (7.5, 0.02)])
def test_delayed_sine(amp, tau):
    # y(t) = A sin(w (t - tau)):  r - y = 2 A sin(w tau / 2) cos(w t - w tau / 2)
    f, fs, periods = 1.0, 20000.0, 10
    w = 2 * np.pi * f
    t = np.arange(0.0, periods / f, 1.0 / fs)
    r = amp * np.sin(w * t)
    y = amp * np.sin(w * (t - tau))
    amp_err = 2 * np.sin(w * tau / 2)
    assert npae(y, r) == pytest.approx(100.0 * amp_err, rel=1e-3)
    # rms of the error over whole periods = A amp_err / sqrt(2), range of r = 2 A
    assert nrmse(y, r) == pytest.approx(100.0 * amp_err / np.sqrt(2) / 2.0, rel=1e-3)
    # the indices are normalized: scale invariant
    assert npae(3 * y, 3 * r) == pytest.approx(npae(y, r), rel=1e-12)


def test_rms_error_and_crosstalk_per_column_closed_forms():
    """Errors of known shape, over whole periods sampled at 400 points per period (the peaks are samples):
    a sine of amplitude A has RMS A / sqrt(2) and peak A, a square wave +-B has RMS and peak B, a constant c has RMS
    and peak |c|, a triangle of peak P sampled at m = 200 points per half period has RMS P sqrt((1 + 2/m^2) / 3)
    (the sum of squares of the grid; P / sqrt(3) in the continuum)."""
    n = 4000
    t = np.arange(n) / 400.0                                   # 10 whole periods of 1 s
    sine = 0.3 * np.sin(2 * np.pi * t)
    square = np.where(np.arange(n) % 400 < 200, 0.2, -0.2)
    tri = 0.6 * (2 * np.abs(2 * (t % 1.0) - 1) - 1)              # -0.6 .. 0.6, peaks at samples
    target = np.column_stack([np.cos(2 * np.pi * t)] * 6)      # any target: the indices see only the error
    errors = np.column_stack([sine, square, np.full(n, -0.05), tri, 2 * sine, np.zeros(n)])
    measured = target + errors
    rms = rms_error(measured, target)
    expected = [0.3 / np.sqrt(2), 0.2, 0.05, 0.6 * np.sqrt((1 + 2 / 200**2) / 3), 0.6 / np.sqrt(2), 0.0]
    assert np.allclose(rms, expected, rtol=1e-12, atol=1e-15)
    ct = crosstalk_peak(measured, target)                      # columns 1..5 (held at zero by default)
    assert ct.shape == (5,)
    assert np.allclose(ct, [0.2, 0.05, 0.6, 0.6, 0.0], rtol=1e-12, atol=1e-15)
    assert np.allclose(crosstalk_peak(measured, target, held=(0, 3)), [0.3, 0.6], rtol=1e-12)


def test_tracking_summary_keys_and_units():
    n = 1000
    t = np.arange(n) / n                                       # one whole period, the peaks are samples
    target = np.zeros((n, 6))
    target[:, 0] = 4.0 * np.sin(2 * np.pi * t)
    measured = target.copy()
    measured[:, 0] += 0.1 * np.cos(2 * np.pi * t)
    measured[500, 1] = 0.2  # mm
    measured[100, 2] = -0.3  # mm
    measured[300, 3] = 0.01  # rad
    measured[400, 4] = -0.02  # rad
    measured[600:, 5] = 0.005  # rad
    s = tracking_summary(measured, target)
    assert set(s) >= {"ux", "crosstalk_peak", "rms_error"}
    # closed forms: peak error 0.1 of a peak target 4 -> 2.5 %; RMS error 0.1 / sqrt(2) over a range of 8
    assert s["ux"]["npae_pct"] == pytest.approx(2.5, rel=1e-12)
    assert s["ux"]["nrmse_pct"] == pytest.approx(100 * 0.1 / np.sqrt(2) / 8.0, rel=1e-12)   # 0.8838835 %
    ct = s["crosstalk_peak"]
    assert set(ct) == {"uy_mm", "uz_mm", "rx_deg", "ry_deg", "rz_deg"}
    assert ct["uy_mm"] == pytest.approx(0.2, rel=1e-14)
    assert ct["uz_mm"] == pytest.approx(0.3, rel=1e-14)
    assert ct["rx_deg"] == pytest.approx(0.5729578, rel=1e-7)  # 0.01 rad
    assert ct["ry_deg"] == pytest.approx(1.1459156, rel=1e-7)  # 0.02 rad
    assert ct["rz_deg"] == pytest.approx(0.2864789, rel=1e-7)  # 0.005 rad
    rms = s["rms_error"]
    assert set(rms) == {"ux_mm", "uy_mm", "uz_mm", "rx_deg", "ry_deg", "rz_deg"}
    assert rms["ux_mm"] == pytest.approx(0.1 / np.sqrt(2), rel=1e-12)
    assert rms["uy_mm"] == pytest.approx(0.2 / np.sqrt(n), rel=1e-12)       # one sample of n
    assert rms["rx_deg"] == pytest.approx(0.5729578 / np.sqrt(n), rel=1e-7)
    assert rms["rz_deg"] == pytest.approx(0.2864789 * np.sqrt(0.4), rel=1e-7)  # 400 samples of 1000
    assert all(isinstance(v, float) for v in list(ct.values()) + list(rms.values()))


def test_tracking_summary_other_interface_dof():
    n = 100
    target = np.zeros((n, 6))
    target[:, 2] = np.linspace(-1.0, 1.0, n)
    measured = target.copy()
    measured[:, 2] += 0.05
    measured[:, 0] += 0.01
    s = tracking_summary(measured, target, interface_dof=2)
    assert s["uz"]["npae_pct"] == pytest.approx(5.0, rel=1e-12)
    assert s["uz"]["nrmse_pct"] == pytest.approx(100 * 0.05 / 2.0, rel=1e-12)
    assert set(s["crosstalk_peak"]) == {"ux_mm", "uy_mm", "rx_deg", "ry_deg", "rz_deg"}
    assert s["crosstalk_peak"]["ux_mm"] == pytest.approx(0.01, rel=1e-12)
