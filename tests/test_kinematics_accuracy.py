"""Accuracy of the LFKT (thesis eq. 4.9) against the exact FKT on trajectories within the small LBCB's capacities."""

from __future__ import annotations

import numpy as np
import pytest

from marths.platform import load_preset
from marths.procedures import kinematics_accuracy as ka

DT = 0.001


@pytest.fixture(scope="module")
def platform():
    return load_preset("small_lbcb")


@pytest.fixture(scope="module")
def quake(platform):
    return ka.earthquake_like_trajectory(30.0, DT, seed=0, fraction=0.5, platform=platform)


@pytest.fixture(scope="module")
def random_traj(platform):
    return ka.random_trajectory(30.0, DT, seed=0, fraction=0.5, platform=platform)


def _dominant_hz(t, x):
    spec = np.abs(np.fft.rfft(x * np.hanning(x.size)))
    return np.fft.rfftfreq(x.size, t[1] - t[0])[np.argmax(spec)]


# --- trajectories --------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["random", "earthquake"])
def test_trajectories_within_capacities(platform, quake, random_traj, which):
    t, U = random_traj if which == "random" else quake
    assert t.shape == (30001,) and U.shape == (30001, 6) and np.isfinite(U).all()
    assert t[1] - t[0] == pytest.approx(DT)
    assert np.abs(U[0]).max() < 1e-9 and np.abs(U[-1]).max() < 1e-9  # starts and ends at home
    s = ka.trajectory_summary(t, U, platform)
    frac = np.array(s["peak_fraction_of_capacity"])
    # the generator's limits (half of Table 3.1, 95 % of each stroke, the 350 mm/s capacity); measured: fractions
    # 0.489 (random) / 0.337 (earthquake), strokes 0.948 / 0.526 of the range, 82 / 349.7 mm/s, steps 0.350 mm
    assert (frac <= 0.5 + 1e-9).all()                          # Table 3.1, each DOF
    assert np.ptp(frac) < 1e-9 and frac[0] > 0.25              # the DOFs scaled together, not to nothing
    assert max(s["peak_stroke_fraction"]) <= 0.95 + 1e-3       # every actuator within its stroke range
    assert max(s["peak_stroke_velocity_mm_s"]) <= 350.0 + 1.0  # and its velocity capacity
    # smooth: no step larger than the velocity capacity allows
    assert np.abs(np.diff(ka.joint_strokes(platform.actuators, U), axis=0)).max() <= 0.36


def test_trajectories_character(platform, quake, random_traj):
    t, U = random_traj
    assert ka.trajectory_summary(t, U, platform)["peak_fraction_of_capacity"][0] > 0.45  # strokes bind little
    t, U = quake
    assert 1.6 < _dominant_hz(t, U[:, 0]) < 2.4                   # ~2 Hz dominant
    env = np.abs(U[:, 0])
    third = t.size // 3
    assert env[third: 2 * third].max() > 0.5 * env.max() > env[-3000:].max()  # rises, then decays
    _, U2 = ka.earthquake_like_trajectory(30.0, DT, seed=0, fraction=0.5, platform=platform)
    np.testing.assert_array_equal(U, U2)                          # seeded
    assert not np.allclose(U, ka.earthquake_like_trajectory(30.0, DT, seed=1, platform=platform)[1])


# --- the exact FKT reference and the LFKT ----------------------------------------------------------------------------

def test_exact_fkt_returns_the_poses(platform, quake):
    r = ka.exact_fkt_check(platform, quake[1], stride=5)
    assert r["poses"] == 6001
    assert r["max_translation_mm"] < 3e-13 and r["max_rotation_deg"] < 5e-14   # measured 5.3e-14 mm, 1.3e-14 deg


def test_incremental_lfkt_tracks_exact_fkt_on_earthquake(platform, quake):
    t, U = quake
    inc = ka.lfkt_accuracy(platform, U, "incremental", t=t)
    assert inc["ok"] and inc["method"] == "CartesianTransforms.measure"
    assert inc["max_translation_mm"] < 2e-3    # measured 6.1e-4 mm
    assert inc["max_rotation_deg"] < 5e-4      # measured 2.0e-4 deg
    assert inc["final_translation_mm"] < 1e-13  # back at home: nothing accumulated (measured 2.3e-14)
    con = ka.lfkt_accuracy(platform, U, "constant", t=t)
    print(f"\nearthquake-like 30 s @ 1 kHz: incremental {inc['max_translation_mm']:.2e} mm "
          f"{inc['max_rotation_deg']:.2e} deg; constant {con['max_translation_mm']:.2e} mm "
          f"{con['max_rotation_deg']:.2e} deg")
    # physical statement (the constant J is only the linearization at home); measured 3.16 mm and 0.84 deg
    assert con["max_translation_mm"] > 10 * inc["max_translation_mm"]
    assert con["max_rotation_deg"] > 10 * inc["max_rotation_deg"]
    # (4.9) with a constant J telescopes: a function of the pose, no drift (measured 3.8e-14)
    assert con["final_translation_mm"] < 2e-13


def test_reading_based_incremental_form_drifts(platform, quake):
    t, U = quake
    r = ka.lfkt_accuracy(platform, U, "incremental-reading", t=t)
    # (4.9) with q_k = the previous reading integrates its truncation error: still off when back at home (measured
    # 1.86 of a largest 1.87 mm)
    assert r["final_translation_mm"] > 0.5 * r["max_translation_mm"] > 1e-3


def test_kernel_loop_reproduces_cartesian_transforms(platform, random_traj):
    t, U = random_traj
    U = U[:5000]
    L = ka.joint_strokes(platform.sensors, U) + np.linalg.norm(platform.sensors.b - platform.sensors.a, axis=1)
    for mode, code in (("constant", 0), ("incremental", 1)):
        ref = ka.lfkt_accuracy(platform, U, mode)["estimate"]
        est = np.empty_like(U)
        assert ka.lfkt_series(L, platform.sensors.a, platform.sensors.b, code, est)
        np.testing.assert_allclose(est, ref, rtol=0, atol=1e-14)   # measured 0: the same kernel


def test_actuator_lfkt_and_random_trajectory(platform, random_traj):
    t, U = random_traj
    for joints in ("sensors", "actuators"):
        inc = ka.lfkt_accuracy(platform, U, "incremental", joints=joints, t=t)
        con = ka.lfkt_accuracy(platform, U, "constant", joints=joints, t=t)
        # measured 5.2e-5 mm / 1.2e-5 deg (sensors), 3.8e-5 mm / 2.5e-6 deg (actuators); constant 10.0 / 4.3 mm;
        # drift 2.7e-6 / 4.0e-6 mm per minute, final 6.6e-13 / 1.1e-13 mm
        assert inc["max_translation_mm"] < 2e-4 and inc["max_rotation_deg"] < 5e-5
        assert con["max_translation_mm"] > inc["max_translation_mm"]
        assert inc["error"].shape == (len(t), 6) and inc["translation_error_mm"].shape == t.shape
        assert abs(inc["drift_translation_mm_per_min"]) < 1e-5 and inc["final_translation_mm"] < 3e-12


def test_bad_arguments(platform, quake):
    with pytest.raises(ValueError):
        ka.lfkt_accuracy(platform, quake[1][:10], "secant")
    with pytest.raises(ValueError):
        ka.lfkt_accuracy(platform, quake[1][:10], "constant", joints="lvdt")
    with pytest.raises(ValueError):
        ka.random_trajectory(0.0, DT, 0)
    with pytest.raises(ValueError):
        ka.earthquake_like_trajectory(1.0, DT, 0, fraction=1.5)


def test_study_table_and_plot(platform, tmp_path):
    study = ka.accuracy_study(duration_s=2.0, dt=DT, seed=3, platform=platform, fkt_stride=50)
    rows = ka.study_table(study)
    assert {(r["trajectory"], r["mode"]) for r in rows} == {
        (n, m) for n in ka.TRAJECTORIES for m in ("exact FKT", *ka.MODES)}
    assert all(np.isfinite(r["max_translation_mm"]) for r in rows)
    assert "exact FKT" in ka.format_table(study)
    out = ka.plot_accuracy(study, tmp_path / "acc.png")
    assert out.exists() and out.stat().st_size > 10_000
