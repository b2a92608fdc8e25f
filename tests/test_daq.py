"""DAQPlant against closed forms: quantization (+-LSB/2, LSB/sqrt(12)), saturation, noise levels, delays, seeds.

Bounds are a small multiple of what was measured (the measured figure is in the comment)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from marths.blocks import Signals
from marths.errors import ConfigError, InterlockError
from marths.plant.daq import quantize
from marths.plant.daqmodel import DAQ_KEYS, Channels, DAQPlant, daq_from_options
from marths.plant.lti import LTIPlant, Specimen


class EchoPlant:
    """A plant that reads back its command: lvdt = q, sensors = [q1, q2, q1 + q2], load_cells = 10 q."""

    def __init__(self, dt=1e-3):
        self.dt = dt
        self.actuators = Signals.numbered("a", 2, "mm")
        self.sensor_channels = Signals.numbered("s", 3, "mm")
        self.load_cell_channels = Signals.numbered("lc", 2, "kN")
        self.lvdt = np.zeros(2)
        self.sensors = np.zeros(3)
        self.load_cells = np.zeros(2)
        self.resets = 0
        self.last_q = np.zeros(2)

    def reset(self):
        self.resets += 1
        self.lvdt[:] = 0.0
        self.sensors[:] = 0.0
        self.load_cells[:] = 0.0

    def step(self, q):
        self.last_q[:] = q
        self.lvdt[:] = q
        self.sensors[:2] = q
        self.sensors[2] = q[0] + q[1]
        self.load_cells[:] = 10.0 * q

    def monitors(self):
        from marths.blocks import Monitor

        return {"echo": Monitor(self.lvdt, self.actuators, "the echoed command")}


def drive(daq, q):
    """Readings (lvdt, sensors, load_cells) after each step and the commands the inner plant received."""
    daq.reset()
    N = q.shape[0]
    out = {k: np.empty((N, getattr(daq, k).size)) for k in ("lvdt", "sensors", "load_cells")}
    applied = np.empty_like(q)
    for k in range(N):
        daq.step(q[k])
        applied[k] = daq.inner.last_q
        for g in out:
            out[g][k] = getattr(daq, g)
    return out, applied


def test_quantization_error_is_within_half_an_lsb_with_std_lsb_over_sqrt12():
    lsb = 0.01
    N = 200_001
    ramp = np.linspace(-1.0, 1.0, N)             # 100 samples per LSB
    q = np.column_stack([ramp, 0.37 * ramp])
    out, _ = drive(DAQPlant(EchoPlant(), lvdt=Channels(lsb=lsb)), q)
    err = out["lvdt"] - q
    assert np.max(np.abs(err)) <= lsb / 2 * (1 + 1e-9)   # measured 1.0000000000000009 LSB/2 (rounding of x/LSB)
    # measured std / (LSB/sqrt 12) = 0.999997 on both channels (the slow ramp samples the error uniformly)
    np.testing.assert_allclose(err.std(axis=0) / (lsb / np.sqrt(12)), 1.0, atol=3e-5)
    assert np.allclose(out["lvdt"] / lsb, np.round(out["lvdt"] / lsb), atol=1e-9)   # on the grid
    assert np.array_equal(out["sensors"], q[:, [0, 1, 0]] + np.column_stack([0 * q[:, :2], q[:, 1]]))  # untouched


def nearest_codes(x, step: Fraction) -> tuple[np.ndarray, np.ndarray]:
    """The codes of an ideal converter of resolution ``step`` from its definition, in exact rational arithmetic (no
    marths, no floating-point rounding of x / step): the integer nearest to x / step, a half rounding up. Second,
    the code a converter computing x / step in floating point may give as well: the other neighbour where x / step
    lies within 1e-9 of a half (a near-tie), else the same code."""
    codes, other = [], []
    for v in np.ravel(x):
        r = Fraction(float(v)) / step
        c = math.floor(r + Fraction(1, 2))
        codes.append(c)
        other.append((2 * math.floor(r) + 1 - c) if abs(r - math.floor(r) - Fraction(1, 2)) < 1e-9 else c)
    return np.reshape(codes, np.shape(x)), np.reshape(other, np.shape(x))


def ideal_converter(x, full_scale: float, bits: int) -> np.ndarray:
    """An ideal bipolar converter from its definition: LSB = 2 FS / 2^bits; the code the integer nearest to x / LSB
    (exact arithmetic, :func:`nearest_codes`), held in [-2^(bits-1), 2^(bits-1) - 1]; the output code x LSB."""
    step = Fraction(2 * full_scale) / 2**bits
    codes, _ = nearest_codes(x, step)
    half = 2 ** (bits - 1)
    return np.clip(codes, -half, half - 1).astype(float) * float(step)


def test_bits_and_full_scale_reproduce_the_16_bit_converter():
    """Commands through 16-bit converters of +-10 and +-5 mm and load cells through a 12-bit one of +-100 kN, driven
    past full scale (+-14 mm): every output is the ideal converter's, bit for bit. (Each LSB, FS / 2^(bits-1), is a
    power-of-two fraction of FS, so code x LSB is exact in floating point and the DAQ can match the exact
    arithmetic exactly; measured: 0 of the 10 000 command and 10 000 load-cell samples differ.)"""
    rng = np.random.default_rng(0)
    q = rng.uniform(-14.0, 14.0, size=(5000, 2))
    fs = np.array([10.0, 5.0])
    out, applied = drive(DAQPlant(EchoPlant(), command=Channels(bits=16, full_scale=fs),
                                  load_cells=Channels(bits=12, full_scale=100.0)), q)
    ref = np.column_stack([ideal_converter(q[:, i], fs[i], bits=16) for i in range(2)])
    assert np.array_equal(applied, ref)
    assert np.all(applied <= fs - 2 * fs / 2**16) and np.all(applied >= -fs)   # code range [-FS, FS - LSB]
    assert np.any(applied == -fs) and np.any(applied == fs - 2 * fs / 2**16)   # both ends reached (saturated)
    assert np.array_equal(out["load_cells"], ideal_converter(10.0 * applied, 100.0, bits=12))
    # marths.plant.daq.quantize, the vectorised helper of the same converter, agrees with the model bit for bit
    assert np.array_equal(applied, np.column_stack([quantize(q[:, i], fs[i], bits=16) for i in range(2)]))


def test_saturation_clips_at_the_limits_independently_of_the_resolution():
    q = np.column_stack([np.linspace(-2, 2, 4001), np.linspace(2, -2, 4001)])
    out, _ = drive(DAQPlant(EchoPlant(), lvdt=Channels(limits=[[-0.5, 0.3], [-1.0, 1.5]]),
                            sensors=Channels(lsb=0.1, limits=[-0.55, 0.55])), q)
    lo, hi = np.array([-0.5, -1.0]), np.array([0.3, 1.5])
    assert np.array_equal(out["lvdt"], np.clip(q, lo, hi))
    s_true = np.column_stack([q[:, 0], q[:, 1], q.sum(axis=1)])
    # the nearest code of an LSB of exactly 0.1 mm, times the LSB, held at the limits; at a near-tie either neighbour
    # (measured: 80 near-ties of the 12 003 samples, the ramp's odd multiples of 0.05 mm; the DAQ reads the other
    # neighbour at 1 of them, -0.55 mm, whose floating-point quotient by 0.1 is exactly -5.5: code -5)
    codes, other = nearest_codes(s_true, Fraction(1, 10))
    read = lambda c: np.clip(c * 0.1, -0.55, 0.55)  # noqa: E731
    assert np.all((out["sensors"] == read(codes)) | (out["sensors"] == read(other)))
    assert np.count_nonzero(out["sensors"] != read(codes)) <= 3
    assert out["sensors"].max() == 0.55 and out["sensors"].min() == -0.55   # exactly the limit when saturated


def test_psd_noise_has_std_sqrt_p_over_dt_and_is_white():
    dt = 1 / 1024
    P = 1.5e-7                                   # the maRTHS benchmark's noise power: sigma 0.012394 mm
    N = 100_000
    daq = DAQPlant(EchoPlant(dt), lvdt=Channels(noise_psd=P), load_cells=Channels(noise_std=[0.5, 2.0]), seed=7)
    out, _ = drive(daq, np.zeros((N, 2)))
    sigma = np.sqrt(P / dt)
    assert sigma == pytest.approx(0.012393546707863733, rel=1e-12)
    # sampling error of a std from 1e5 samples: 0.22 %; measured -0.29 %, -0.15 % (lvdt), -0.35 %, +0.18 % (load
    # cells); the bound is 4.5 sampling standard deviations
    np.testing.assert_allclose(out["lvdt"].std(axis=0) / sigma, 1.0, atol=0.01)
    np.testing.assert_allclose(out["load_cells"].std(axis=0) / [0.5, 2.0], 1.0, atol=0.01)
    n = out["lvdt"][:, 0]
    assert abs(np.corrcoef(n[:-1], n[1:])[0, 1]) < 0.015          # white (measured 0.0033; sampling std 0.0032)
    assert abs(np.corrcoef(out["lvdt"][:, 0], out["lvdt"][:, 1])[0, 1]) < 0.015   # independent (measured -0.0041)
    assert np.all(out["sensors"] == 0.0)         # the groups are independent


def test_delays_shift_by_exactly_n_samples():
    rng = np.random.default_rng(1)
    N = 300
    q = rng.standard_normal((N, 2))
    daq = DAQPlant(EchoPlant(), command=Channels(delay=[2, 0]), lvdt=Channels(delay=3),
                   sensors=Channels(delay=[0, 1, 5]), load_cells=Channels(delay=1))
    out, applied = drive(daq, q)

    def shifted(x, n):  # x delayed by n samples, zero (the value before the test) before the first
        return np.r_[np.zeros(n), x[:len(x) - n]] if n else x

    qa = np.column_stack([shifted(q[:, 0], 2), q[:, 1]])
    assert np.array_equal(applied, qa)
    assert np.array_equal(out["lvdt"], np.column_stack([shifted(qa[:, i], 3) for i in range(2)]))
    s = np.column_stack([qa[:, 0], qa[:, 1], qa[:, 0] + qa[:, 1]])
    assert np.array_equal(out["sensors"], np.column_stack([shifted(s[:, i], d) for i, d in enumerate((0, 1, 5))]))
    # the one-sample force-feedback delay: the load cells read the previous sample
    assert np.array_equal(out["load_cells"], np.column_stack([shifted(10.0 * qa[:, i], 1) for i in range(2)]))


def test_delay_line_starts_from_the_reading_at_reset():
    class Offset(EchoPlant):
        def reset(self):
            super().reset()
            self.lvdt[:] = [1.0, 2.0]

    daq = DAQPlant(Offset(), lvdt=Channels(delay=2))
    assert np.array_equal(daq.lvdt, [1.0, 2.0])
    daq.step(np.array([5.0, 6.0]))
    assert np.array_equal(daq.lvdt, [1.0, 2.0])
    daq.step(np.array([7.0, 8.0]))
    assert np.array_equal(daq.lvdt, [1.0, 2.0])
    daq.step(np.array([9.0, 9.0]))
    assert np.array_equal(daq.lvdt, [5.0, 6.0])


def test_same_seed_same_noise():
    N = 5000   # more than one noise chunk (4096)
    q = np.zeros((N, 2))
    kw = dict(lvdt=Channels(noise_std=1.0), sensors=Channels(noise_std=0.1))
    a, _ = drive(DAQPlant(EchoPlant(), seed=3, **kw), q)
    b, _ = drive(DAQPlant(EchoPlant(), seed=3, **kw), q)
    c, _ = drive(DAQPlant(EchoPlant(), seed=4, **kw), q)
    for g in ("lvdt", "sensors"):
        assert np.array_equal(a[g], b[g])
        assert not np.allclose(a[g], c[g])
    daq = DAQPlant(EchoPlant(), seed=3, **kw)
    first, _ = drive(daq, q)
    again, _ = drive(daq, q)                     # reset re-seeds
    assert np.array_equal(first["lvdt"], again["lvdt"])
    only, _ = drive(DAQPlant(EchoPlant(), seed=3, lvdt=Channels(noise_std=1.0)), q)
    assert np.array_equal(only["lvdt"], a["lvdt"])   # one group's noise does not depend on another's


def test_noise_sequence_added_cycled_or_refused(tmp_path):
    seq = np.arange(10, dtype=float) * 0.1
    N = 25
    q = np.zeros((N, 2))
    out, _ = drive(DAQPlant(EchoPlant(), lvdt=Channels(noise_sequence=seq)), q)
    # sample 0 goes with the reading at reset, sample k with the reading after step k; cycled past the end
    idx = np.arange(1, N + 1) % 10
    assert np.array_equal(out["lvdt"], np.column_stack([seq[idx], seq[idx]]))
    per = np.column_stack([seq, -2 * seq])
    np.save(tmp_path / "n.npy", per)
    np.savetxt(tmp_path / "n.csv", per, delimiter=",", header="s1,s2", comments="")
    for f in ("n.npy", "n.csv"):
        out, _ = drive(DAQPlant(EchoPlant(), load_cells=Channels(noise_sequence=tmp_path / f)), q)
        assert np.allclose(out["load_cells"], per[idx], rtol=0, atol=1e-15), f
    strict = DAQPlant(EchoPlant(), lvdt=Channels(noise_sequence=seq, cycle=False))
    for _ in range(9):
        strict.step(np.zeros(2))                 # samples 1..9
    with pytest.raises(InterlockError, match=r"lvdt noise sequence \(daq\) ended at sample 10"):
        strict.step(np.zeros(2))
    with pytest.raises(ConfigError, match=r"shape \(10, 3\)"):
        DAQPlant(EchoPlant(), lvdt=Channels(noise_sequence=np.zeros((10, 3))))


def test_long_sequence_over_several_chunks():
    rng = np.random.default_rng(5)
    seq = rng.standard_normal((9000, 3))
    N = 10_000
    out, _ = drive(DAQPlant(EchoPlant(), sensors=Channels(noise_sequence=seq)), np.zeros((N, 2)))
    idx = np.arange(1, N + 1) % 9000
    assert np.array_equal(out["sensors"], seq[idx])


def test_options_table_and_messages(tmp_path):
    inner = EchoPlant()
    daq = daq_from_options(inner, {"lvdt_lsb": 0.01, "lvdt_noise_psd": 1e-9, "load_cell_delay": 1,
                                   "sensor_bits": 16, "sensor_full_scale": [75.0, 75.0, 150.0],
                                   "command_limits": [-3.8, 3.8]}, seed=11)
    assert daq.seed == 11
    assert daq_from_options(inner, {"seed": 5}, seed=11).seed == 5
    assert set(DAQ_KEYS) >= {"command_lsb", "lvdt_noise_std", "lvdt_noise_psd", "lvdt_noise_file", "sensor_delay",
                             "load_cell_limits", "load_cell_bits", "noise_cycle", "seed"}
    with pytest.raises(ConfigError, match=r"^daq\.lvdt_lsb has 3 entries, the plant has 2 LVDT channels"):
        daq_from_options(inner, {"lvdt_lsb": [0.1, 0.1, 0.1]})
    with pytest.raises(ConfigError, match=r"^daq\.sensor_noise_psd: set one kind of noise"):
        daq_from_options(inner, {"sensor_noise_std": 0.1, "sensor_noise_psd": 1e-9})
    with pytest.raises(ConfigError, match=r"^daq\.load_cell_noise_file: noise file '.*nope\.npy' not found"):
        daq_from_options(inner, {"load_cell_noise_file": str(tmp_path / "nope.npy")})
    with pytest.raises(ConfigError, match=r"daq\.command_delay = 1\.5 must be whole numbers"):
        daq_from_options(inner, {"command_delay": 1.5})
    with pytest.raises(ConfigError, match=r"daq\.lvdt_full_scale must be set with bits"):
        daq_from_options(inner, {"lvdt_bits": 16})
    with pytest.raises(ConfigError, match=r"unknown key 'daq\.command_noise_std'"):
        daq_from_options(inner, {"command_noise_std": 0.1})
    with pytest.raises(ConfigError, match=r"daq\.lvdt_limits must have lo < hi"):
        daq_from_options(inner, {"lvdt_limits": [1.0, -1.0]})


def test_wraps_any_plant_contract_and_monitors():
    inner = EchoPlant()
    daq = DAQPlant(inner, lvdt=Channels(noise_std=0.1))
    for attr in ("dt", "actuators", "sensor_channels", "load_cell_channels"):
        assert getattr(daq, attr) == getattr(inner, attr)
    assert daq.lvdt is not inner.lvdt and daq.lvdt.shape == (2,) and daq.sensors.shape == (3,)
    assert set(daq.monitors()) == {"echo"}
    assert inner.resets == 1
    daq.reset()
    assert inner.resets == 2
    with pytest.raises(ConfigError, match="does not declare"):
        DAQPlant(object())


def test_around_the_lti_plant_force_feedback_delay():
    dt = 1e-3
    plant = LTIPlant(([1e4], [1.0, 140.0, 1e4]), dt, specimen=Specimen(stiffness=2.0, damping=0.01))
    daq = DAQPlant(plant, load_cells=Channels(delay=1), lvdt=Channels(lsb=1e-3))
    mon = daq.monitors()
    daq.reset()
    prev_f = 0.0
    for k in range(200):
        daq.step(np.array([np.sin(0.05 * k)]))
        x_true, f_true = mon["true_displacement"].array[0], mon["true_force"].array[0]
        assert daq.load_cells[0] == prev_f
        assert abs(daq.lvdt[0] - x_true) <= 0.5e-3 * (1 + 1e-9)
        prev_f = f_true
    assert daq.lti().nstates == plant.lti().nstates
    assert daq.design_model().noutputs == 1          # the inner plant's q -> strokes
