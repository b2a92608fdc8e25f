"""Calibration of the motion control system (thesis Section 4.4): regressions, trajectory, file, the procedure."""

from __future__ import annotations

import json

import numpy as np
import pytest

from marths.errors import ConfigError, InterlockError
from marths.plant import NoiseLevels, VirtualLBCB, load_actuator_models
from marths.platform import load_preset
from marths.platform.calibration import (DEFAULT_AMPLITUDES, GeometricErrors, command_calibration, fit_affine,
                                         hold_mask, measurement_calibration, perturb_platform, ramp_hold_trajectory,
                                         reference_instrument)
from marths.platform.transforms import CartesianTransforms
from marths.procedures.calibration import (SensorGainPlant, build_rig, error_summary, ramp_hold_pass,
                                           run_calibration)
from marths.store.calibration import load_calibration, save_calibration
from marths.substructure.prescribed import PrescribedMotion

DEG = np.pi / 180.0
RAMP, HOLD = 0.5, 0.5  # shorter than the procedure's 2 + 2 s: the actuators settle within ~0.1 s


def random_map(rng):
    return np.eye(6) + 0.05 * rng.standard_normal((6, 6)), rng.standard_normal(6) * [0.5, 0.5, 0.5, 0.01, 0.01, 0.01]


def random_poses(rng, n):
    return rng.uniform(-1, 1, (n, 6)) * [10, 10, 5, 0.035, 0.035, 0.035]


# --- regressions ---------------------------------------------------------------------------------------------------

def test_fit_affine_recovers_a_known_map_exactly():
    rng = np.random.default_rng(3)
    A, b = random_map(rng)
    X = random_poses(rng, 40)
    A_fit, b_fit = fit_affine(X, X @ A.T + b)
    assert A_fit.shape == (6, 6) and b_fit.shape == (6,)
    assert np.allclose(A_fit, A, rtol=0, atol=1e-13)  # measured 2.0e-14
    assert np.allclose(b_fit, b, rtol=0, atol=5e-15)  # measured 8.9e-16


def test_fit_affine_needs_all_six_dofs():
    rng = np.random.default_rng(4)
    X = random_poses(rng, 40)
    X[:, 4] = 0.01  # ry never moves
    with pytest.raises(ValueError, match="rank 5"):
        fit_affine(X, X)
    with pytest.raises(ValueError, match="n x 6"):
        fit_affine(X[:, :5], X)


def test_command_calibration_inverts_the_realized_map():
    rng = np.random.default_rng(5)
    M, m = random_map(rng)
    u_cmd = random_poses(rng, 60)
    A, b = command_calibration(u_cmd, u_cmd @ M.T + m)
    u = random_poses(rng, 10)
    realized = (u @ A.T + b) @ M.T + m          # M (A u + b) + m
    assert np.allclose(realized, u, rtol=0, atol=1e-13)  # measured 1.6e-14


def test_measurement_calibration_is_the_direct_fit():
    rng = np.random.default_rng(6)
    C, d = random_map(rng)
    y = random_poses(rng, 30)
    C_fit, d_fit = measurement_calibration(y, y @ C.T + d)
    # measured 3.6e-14 and 3.9e-16
    assert np.allclose(C_fit, C, rtol=0, atol=2e-13) and np.allclose(d_fit, d, rtol=0, atol=2e-15)


def test_reference_instrument_noise_is_bounded():
    rng = np.random.default_rng(7)
    pose = np.tile([1.0, -2.0, 3.0, 0.01, -0.02, 0.03], (20000, 1))
    err = reference_instrument(pose, rng) - pose
    # the Krypton K600's +-0.02 mm (Section 4.4), uniform: bounded by 0.02, std 0.02 / sqrt(3) = 0.011547 (measured
    # 0.011508, -0.34 %; the sampling error of the std is 0.18 %), mean 0 (measured -8e-6; its sampling std 2.4e-5)
    assert np.abs(err[:, :3]).max() <= 0.02 and np.abs(err[:, :3]).max() > 0.019
    assert np.abs(err[:, 3:]).max() <= 0.02 / 500 and np.abs(err[:, 3:]).max() > 0.019 / 500
    assert err[:, :3].std() == pytest.approx(0.02 / np.sqrt(3), rel=0.01)
    assert abs(err.mean()) < 1e-4


# --- trajectory ----------------------------------------------------------------------------------------------------

def runs_at(x, level):
    """Lengths of the runs of consecutive samples of x equal to level."""
    eq = np.concatenate([[False], x == level, [False]]).astype(int)
    starts, ends = np.flatnonzero(np.diff(eq) == 1), np.flatnonzero(np.diff(eq) == -1)
    return ends - starts


def test_ramp_hold_trajectory_two_cycles_per_dof():
    dt, nr, nh = 0.01, 50, 30
    t, U = ramp_hold_trajectory(DEFAULT_AMPLITUDES, dt, nr * dt, nh * dt)
    block = 2 * 4 * (nr + nh)                       # two cycles of 4 ramps + 4 holds
    assert U.shape == (6 * block, 6) and t.shape == (6 * block,)
    assert np.allclose(np.diff(t), dt)
    for j, amp in enumerate(DEFAULT_AMPLITUDES):
        seg = U[j * block:(j + 1) * block]
        others = np.delete(np.arange(6), j)
        assert np.all(seg[:, others] == 0.0)        # one DOF at a time
        x = seg[:, j]
        assert x.max() == pytest.approx(amp) and x.min() == pytest.approx(-amp)
        # two holds at +A and two at -A per DOF (the last ramp sample reaches the level), four back at zero
        assert list(runs_at(x, x.max())) == [nh + 1] * 2
        assert list(runs_at(x, x.min())) == [nh + 1] * 2
        assert list(runs_at(x, 0.0)) == [nh + 1] * 4
        assert np.abs(np.diff(x)).max() == pytest.approx(amp / nr)  # ramps, no jumps
    assert DEFAULT_AMPLITUDES[:3] == (10.0, 10.0, 5.0)
    assert np.allclose(DEFAULT_AMPLITUDES[3:], 2 * DEG)


def test_hold_mask_selects_the_last_half_of_every_hold():
    dt, nr, nh = 0.01, 50, 30
    _, U = ramp_hold_trajectory(DEFAULT_AMPLITUDES, dt, nr * dt, nh * dt)
    mask = hold_mask(len(U), dt, nr * dt, nh * dt)
    assert mask.sum() == 6 * 8 * (nh // 2)
    dU = np.abs(np.diff(U, axis=0, prepend=U[:1])).max(axis=1)
    assert np.all(dU[mask] == 0.0)                  # U does not move on the selected samples


# --- calibration file ----------------------------------------------------------------------------------------------

def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(8)
    cm, mm = random_map(rng), random_map(rng)
    path = save_calibration(tmp_path / "sub" / "cal.json", cm, mm, {"preset": "small_lbcb", "gains": np.ones(2)})
    doc = json.loads(path.read_text())
    assert doc["format"] == "marths-calibration-1" and doc["units"] == "mm, rad"
    assert set(doc) == {"format", "units", "command", "measurement", "meta"}
    cm2, mm2, meta = load_calibration(path)
    for x, y in zip(cm + mm, cm2 + mm2):
        assert np.array_equal(x, y)                 # exact: JSON floats round-trip
    assert meta == {"preset": "small_lbcb", "gains": [1.0, 1.0]}


@pytest.mark.parametrize("text, what", [
    ("{not json", "not JSON"),
    ('{"format": "other"}', "format"),
    ('{"format": "marths-calibration-1", "measurement": {"C": [], "d": []}}', "'command'"),
    ('{"format": "marths-calibration-1", "command": {"A": [[1, 2]], "b": [0, 0, 0, 0, 0, 0]}, '
     '"measurement": {"C": [], "d": []}}', "command.A"),
])
def test_malformed_calibration_file_is_one_line_naming_the_file(tmp_path, text, what):
    path = tmp_path / "bad_cal.json"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_calibration(path)
    msg = str(exc.value)
    assert "\n" not in msg and "bad_cal.json" in msg and what in msg


def test_missing_calibration_file(tmp_path):
    with pytest.raises(ConfigError, match="nothere.json.*does not exist"):
        load_calibration(tmp_path / "nothere.json")


# --- the rig -------------------------------------------------------------------------------------------------------

def test_perturb_platform_moves_joints_by_about_joint_mm():
    nominal = load_preset()
    errors = GeometricErrors(joint_mm=0.3, sensor_gain=0.005, seed=11)
    true, gains = perturb_platform(nominal, errors)
    delta = np.concatenate([(getattr(true, s).a - getattr(nominal, s).a).ravel() for s in ("actuators", "sensors")] +
                           [(getattr(true, s).b - getattr(nominal, s).b).ravel() for s in ("actuators", "sensors")])
    assert delta.size == 72 and np.all(delta != 0.0)
    # 72 normal draws of std 0.3 mm: the std's sampling error is 0.025 (measured 0.252, max 0.58)
    assert 0.2 < delta.std() < 0.4 and np.abs(delta).max() < 5 * 0.3
    for s in ("actuators", "sensors"):
        assert getattr(true, s).names == getattr(nominal, s).names
        assert np.array_equal(getattr(true, s).stroke_range, getattr(nominal, s).stroke_range)
    assert true.name == nominal.name
    assert gains.shape == (6,) and 0 < np.abs(gains - 1).max() < 5 * 0.005   # measured 0.009
    true2, gains2 = perturb_platform(nominal, errors)      # one seed, one rig
    assert np.array_equal(true2.actuators.a, true.actuators.a) and np.array_equal(gains2, gains)
    assert np.array_equal(nominal.actuators.a, load_preset().actuators.a)  # the nominal is untouched


def test_perturb_platform_keeps_legs_that_are_their_own_sensors_together():
    """A hexapod's legs are measured by their own LVDTs: one set of joint errors for both."""
    nominal = load_preset("hexapod")
    true, _ = perturb_platform(nominal, GeometricErrors(seed=3))
    assert not np.array_equal(true.actuators.a, nominal.actuators.a)
    assert np.array_equal(true.sensors.a, true.actuators.a) and np.array_equal(true.sensors.b, true.actuators.b)


def test_geometric_errors_are_validated():
    with pytest.raises(ConfigError, match="joint_mm"):
        GeometricErrors(joint_mm=-1.0)


def test_sensor_gain_plant_scales_the_sensor_readings():
    platform = load_preset()
    quiet = NoiseLevels(0.0, 0.0, 0.0)
    raw = VirtualLBCB(platform, load_actuator_models(), np.zeros((6, 6)), 1e-3, quiet)
    gains = np.array([1.01, 0.99, 1.0, 1.02, 0.98, 1.005])
    plant = SensorGainPlant(VirtualLBCB(platform, load_actuator_models(), np.zeros((6, 6)), 1e-3, quiet), gains)
    q = platform.actuators.strokes([3.0, -2.0, 1.0, 0.01, 0.005, -0.01])
    plant.reset()
    raw.reset()
    for _ in range(200):
        plant.step(q)
        raw.step(q)
    assert np.allclose(plant.sensors, gains * raw.sensors, rtol=1e-12, atol=0)
    assert np.array_equal(plant.pose, raw.pose) and np.array_equal(plant.lvdt, raw.lvdt)
    assert plant.pose is plant.inner.pose


def test_prescribed_motion_plays_its_samples():
    U = np.arange(18.0).reshape(3, 6)
    sub = PrescribedMotion(U)
    seen = [sub.target.copy()]
    for _ in range(3):
        sub.step(0.0, 0.0, np.zeros(6))
        seen.append(sub.target.copy())
    assert np.array_equal(np.array(seen), np.vstack([U, U[-1:]]))   # held at the last sample
    assert sub.state[0] == 3
    sub.reset()
    assert np.array_equal(sub.target, U[0]) and sub.state[0] == 0
    with pytest.raises(ValueError, match="n x 6"):
        PrescribedMotion(np.zeros((4, 5)))


# --- the procedure on the virtual LBCB -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    out = tmp_path_factory.mktemp("cal") / "small_lbcb_calibration.json"
    return run_calibration(errors=GeometricErrors(), ramp_s=RAMP, hold_s=HOLD, seed=0, output=out)


def test_calibration_reaches_the_thesis_accuracy(calibrated):
    s = calibrated.summary
    assert set(s) == {"command_error", "measurement_error", "before", "output"}
    # the thesis' accuracy (Section 4.4: command 0.25 mm / 0.05 deg, measurement 0.2 mm / 0.03 deg), a physical
    # statement; measured command 0.028 mm / 0.0033 deg, measurement 0.063 mm / 0.0148 deg (before: 0.130 / 0.076,
    # 0.083 / 0.038)
    assert s["command_error"]["translation_mm"] < 0.25 and s["command_error"]["rotation_deg"] < 0.05
    assert s["measurement_error"]["translation_mm"] < 0.2 and s["measurement_error"]["rotation_deg"] < 0.03
    for kind in ("command_error", "measurement_error"):
        for part in ("translation_mm", "rotation_deg"):
            assert s["before"][kind][part] > s[kind][part], (kind, part)
    assert error_summary(calibrated.command_error_after) == s["command_error"]
    assert error_summary(calibrated.measurement_error_before) == s["before"]["measurement_error"]


def test_calibration_corrects_the_actuator_static_gains(calibrated):
    """Uncalibrated commands undershoot (DC gains 0.96-1.007); the command map's diagonal makes up for it."""
    A, _ = calibrated.command_map
    assert np.all(np.diag(A) > 0.99) and np.diag(A).max() > 1.01   # measured 1.0005 to 1.038
    C, _ = calibrated.measurement_map
    s = np.asarray(DEFAULT_AMPLITUDES)             # compare in units of the amplitudes (mm vs rad)
    assert np.allclose(C * s / s[:, None], np.eye(6), rtol=0, atol=0.03)   # measured 0.0128


def test_saved_file_reproduces_the_verification(calibrated):
    assert calibrated.output.exists() and calibrated.summary["output"] == str(calibrated.output)
    cm, mm, meta = load_calibration(calibrated.output)
    assert meta["preset"] == "small_lbcb" and meta["errors"] == {"joint_mm": 0.3, "sensor_gain": 0.005, "seed": 1}
    assert meta["trajectory"]["cycles"] == 2 and meta["dt"] == 0.001
    nominal = load_preset()
    true, gains = perturb_platform(nominal, GeometricErrors(**meta["errors"]))
    _, U = ramp_hold_trajectory(meta["trajectory"]["amplitudes_mm_rad"], 0.001, RAMP, HOLD, 2)
    tr = CartesianTransforms(nominal, command_map=cm, measurement_map=mm)
    run = ramp_hold_pass(tr, build_rig(true, gains, 0.001, 1), U, 0.001, np.random.default_rng([0, 1]))
    assert np.array_equal(run["target"], U)        # PrescribedMotion played through the loop
    steady = hold_mask(len(U), 0.001, RAMP, HOLD)
    ref = run["reference"][steady]
    assert error_summary(ref - run["target"][steady]) == pytest.approx(calibrated.summary["command_error"], rel=1e-9)
    assert error_summary(ref - run["measured"][steady]) == pytest.approx(calibrated.summary["measurement_error"],
                                                                         rel=1e-9)


def test_calibration_beyond_the_strokes_stops_on_the_interlock():
    with pytest.raises(InterlockError, match="stroke command"):
        run_calibration(amplitudes=(80.0, 10.0, 5.0, 0.03, 0.03, 0.03), ramp_s=0.5, hold_s=0.2)
