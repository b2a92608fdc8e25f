"""The virtual LBCB against its own physics: actuator DC gains, kinematics, statics, noise (thesis 4.2-4.3, 5.6.4)."""

import numpy as np
import pytest

from marths.plant import NoiseLevels, VirtualLBCB, load_actuator_models, rod_cartesian_stiffness
from marths.platform import load_preset
from marths.platform.transforms import CartesianTransforms

DT = 1e-3
QUIET = NoiseLevels(0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def platform():
    return load_preset()


def make(platform, noise=QUIET, seed=0):
    return VirtualLBCB(platform, load_actuator_models(), rod_cartesian_stiffness(), DT, noise, seed)


def test_rod_stiffness_closed_form():
    K = rod_cartesian_stiffness()
    d, L, E = 31.75, 457.2, 200.0
    assert K[2, 2] == pytest.approx(E * np.pi * d**2 / 4 / L)
    assert K[5, 5] == pytest.approx(E / 2.6 * np.pi * d**4 / 32 / L)
    assert K[0, 0] == 0.994 and K[0, 4] == 227.9 and K[4, 4] == 75540.0  # thesis eq. (7.4)
    assert np.allclose(K, K.T)
    assert np.all(np.linalg.eigvalsh(K) > 0)


def test_held_command_settles_at_the_actuator_dc_gains(platform):
    """A held stroke command settles at b0/a0 times the command in every actuator; the pose is the FKT of that."""
    plant = make(platform)
    u_cmd = np.array([2.0, -1.0, 0.5, 0.01, -0.005, 0.008])
    q_cmd = platform.actuators.strokes(u_cmd)
    for _ in range(3000):
        plant.step(q_cmd)
    dc = np.array([m.dc_gain for m in load_actuator_models()])
    # measured after 3 s: 4.9e-15 mm from b0/a0 q; the pose's IKT 8.5e-14 mm from the strokes
    assert np.allclose(plant.strokes, dc * q_cmd, rtol=0, atol=2e-14)
    assert np.array_equal(plant.lvdt, plant.strokes)  # noise-free LVDTs read the strokes
    assert np.allclose(platform.actuators.strokes(plant.pose), plant.strokes, rtol=0, atol=5e-13)


def test_measurement_chain_recovers_pose_and_force(platform):
    """Noise-free sensors through the LFKT give the true pose; load cells through J^T tau give K u (statics)."""
    plant = make(platform)
    tr = CartesianTransforms(platform)
    tr.reset()
    t = np.arange(2000) * DT
    path = np.outer(np.sin(2 * np.pi * 1.5 * t), [4.0, 1.0, 0.2, 0.01, 0.02, -0.015])
    q = np.zeros(6)
    worst_pose = worst_force = 0.0
    for u in path:
        tr.inverse(u, q)
        plant.step(q)
        tr.measure(plant.sensors, plant.load_cells)
        worst_pose = max(worst_pose, np.abs(tr.y - plant.pose).max())
        worst_force = max(worst_force, np.abs(tr.f - plant.K @ plant.pose).max())
    # one Gauss-Newton step per sample: second order in the step, ~(0.04 mm)^2 / 75 mm; measured 1.5e-5 mm
    assert worst_pose < 5e-5
    assert worst_force < 3e-9 * np.abs(plant.K).max()  # measured 9.7e-10 of max |K| (7.3e-5 kN)


def test_noise_is_seeded_and_has_the_configured_level(platform):
    noise = NoiseLevels(0.01, 0.02, 0.003)
    a, b, c = make(platform, noise, 7), make(platform, noise, 7), make(platform, noise, 8)
    q = np.zeros(6)
    ra, rb, rc = [], [], []
    for _ in range(5000):
        for p, r in ((a, ra), (b, rb), (c, rc)):
            p.step(q)
            r.append(np.concatenate([p.lvdt, p.sensors, p.load_cells]))
    ra, rb, rc = map(np.array, (ra, rb, rc))
    assert np.array_equal(ra, rb)
    assert not np.allclose(ra, rc)
    std = ra.std(axis=0)
    # the sampling error of a std from 5000 samples is 1 %: 5 % is five of them; measured 1.7 % (LVDT), 1.0 %
    # (sensors), 2.5 % (load cells)
    assert np.allclose(std[:6], 0.01, rtol=0.05)
    assert np.allclose(std[6:12], 0.02, rtol=0.05)
    assert np.allclose(std[12:], 0.003, rtol=0.05)
    a.reset()
    a.step(q)
    first = np.concatenate([a.lvdt, a.sensors, a.load_cells])
    assert np.array_equal(first, ra[0])  # reset re-seeds: the run repeats
