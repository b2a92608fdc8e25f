"""Platform kinematics (thesis Chapter 4, Appendix A): checks against the thesis and independent constructions."""

from __future__ import annotations

import copy
import json
from importlib import resources

import numpy as np
import pytest

from marths.errors import ConfigError
from marths.platform import kinematics as kin
from marths.platform import load_preset, platform_from_dict
from marths.platform.transforms import CartesianTransforms

DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def platform():
    return load_preset("small_lbcb")


@pytest.fixture(scope="module")
def preset_dict():
    return json.loads((resources.files("marths") / "data" / "presets" / "small_lbcb.json").read_text())


def random_poses(rng, n, umax=20.0, tmax=0.15):
    return np.hstack([rng.uniform(-umax, umax, (n, 3)), rng.uniform(-tmax, tmax, (n, 3))])


def elementary_rotation(rx, ry, rz):
    """R = Rz Ry Rx from the three elementary rotations (independent of marths)."""
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


# --- thesis data ---------------------------------------------------------------------------------------------------

def independent_lengths(a, b, u):
    """Joint lengths |p + R b_i - a_i| computed here (R from the elementary rotations), no marths kinematics."""
    return np.linalg.norm(np.asarray(u[:3]) + b @ elementary_rotation(*u[3:]).T - a, axis=1)


def fd_jacobian_per_deg(a, b):
    """Central finite differences of independent_lengths at home, rotation columns per degree."""
    J = np.empty((a.shape[0], 6))
    for s, h in enumerate([1e-4] * 3 + [1e-6] * 3):
        e = np.zeros(6)
        e[s] = h
        J[:, s] = (independent_lengths(a, b, e) - independent_lengths(a, b, -e)) / (2 * h)
    return J * np.array([1, 1, 1, DEG, DEG, DEG])


def test_preset_sensors_reproduce_figure_4_4_regression_of_the_derivation(platform):
    """Regression of the derivation, not an independent check of the kinematics: the preset's sensor joints were
    derived FROM Figure 4.4 (tools/derive_small_lbcb_preset.py: each printed row gives the line's direction and
    moment). What this checks: the joints stored in the preset, through lengths computed here from first principles
    and central finite differences (no marths kinematics), give back the printed figure within its printing
    precision (half a unit of the second decimal, 0.005). Measured 0.0027 (Y1's u_y entry: the derivation normalises
    the printed [0, 0.96, 0.27], of norm 0.9972). The analytic Jacobian against finite differences is
    test_analytic_jacobian_vs_central_differences."""
    data = json.loads((resources.files("marths") / "data" / "models" / "jacobian_mc2.json").read_text())
    assert data["rows"] == ["X1", "X2", "Y1", "Z1", "Z2", "Z3"]
    assert data["columns"] == ["UX", "UY", "UZ", "RX", "RY", "RZ"]
    J_thesis = np.array(data["J"])  # mm/mm and mm/deg
    assert list(platform.sensors.names) == data["rows"]
    J = fd_jacobian_per_deg(platform.sensors.a, platform.sensors.b)
    assert np.max(np.abs(J - J_thesis)) < 0.005
    # Sec. 4.2 text: dq_X1 = dq_X2 = -0.95 mm for du_x = 1 mm
    assert J[0, 0] == pytest.approx(-0.95, abs=0.005) and J[1, 0] == pytest.approx(-0.95, abs=0.005)


def test_actuator_layout_section_3_3(platform):
    act = platform.actuators
    assert act.names == ("X1", "X2", "Y1", "Z1", "Z2", "Z3")
    J = act.jacobian(np.zeros(6))
    # translation part of each row is the unit joint direction
    assert np.allclose(np.linalg.norm(J[:, :3], axis=1), 1.0, atol=1e-12)
    for i, axis in enumerate([0, 0, 1, 2, 2, 2]):
        assert abs(J[i, axis]) > 0.9, (act.names[i], J[i, :3])
    # strokes of Section 3.3: +-50.8 mm for the two long X actuators, +-25.4 mm for the others
    assert np.allclose(act.stroke_range[:2], [[-50.8, 50.8]] * 2)
    assert np.allclose(act.stroke_range[2:], [[-25.4, 25.4]] * 4)


# --- rotation, Jacobian ----------------------------------------------------------------------------------------------

def test_rotation_matches_elementary_product():
    rng = np.random.default_rng(1)
    R = np.empty((3, 3))
    for rx, ry, rz in rng.uniform(-np.pi, np.pi, (50, 3)):
        kin.rotation(rx, ry, rz, R)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-13)
        assert np.allclose(R, elementary_rotation(rx, ry, rz), atol=1e-15)


def test_rotation_derivatives_against_finite_differences():
    rng = np.random.default_rng(2)
    dR = np.empty((3, 3, 3))
    Rp, Rm = np.empty((3, 3)), np.empty((3, 3))
    h = 1e-6
    for ang in rng.uniform(-1.0, 1.0, (10, 3)):
        kin._rotation_derivatives(ang[0], ang[1], ang[2], dR)
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            kin.rotation(*(ang + e), Rp)
            kin.rotation(*(ang - e), Rm)
            assert np.allclose(dR[k], (Rp - Rm) / (2 * h), atol=1e-9)


@pytest.mark.parametrize("which", ["actuators", "sensors"])
def test_analytic_jacobian_vs_central_differences(platform, which):
    js = getattr(platform, which)
    rng = np.random.default_rng(3)
    steps = np.array([1e-5, 1e-5, 1e-5, 1e-7, 1e-7, 1e-7])  # mm, rad
    for u in random_poses(rng, 20):
        J = js.jacobian(u)
        Jfd = np.empty_like(J)
        for s in range(6):
            e = np.zeros(6)
            e[s] = steps[s]
            Jfd[:, s] = (js.lengths(u + e) - js.lengths(u - e)) / (2 * steps[s])
        # measured 5.4e-9 (actuators), 9.9e-10 (sensors) of max |J|: the differences' round-off
        assert np.abs(J - Jfd).max() < 2e-8 * np.abs(J).max()


# --- forward kinematics ----------------------------------------------------------------------------------------------

def cosine_path(u_final, fs=1000.0, T=2.0):
    t = np.arange(0.0, T + 0.5 / fs, 1.0 / fs)
    s = 0.5 * (1.0 - np.cos(np.pi * t / T))
    return s[:, None] * np.asarray(u_final)[None, :]


def run_lfkt(platform, path, mode):
    tr = CartesianTransforms(platform, mode)
    tr.reset(platform.sensors.strokes(np.zeros(6)))
    est = np.empty_like(path)
    tau = np.zeros(platform.actuators.n)
    for k, u in enumerate(path):
        assert tr.measure(platform.sensors.strokes(u), tau)
        est[k] = tr.y
    return est


def test_ikt_then_incremental_lfkt_tracks_path(platform):
    u_final = np.array([5.0, -3.0, 2.0, 2 * DEG, -1.5 * DEG, 1 * DEG])
    path = cosine_path(u_final)
    assert np.allclose(path[0], 0.0) and np.allclose(path[-1], u_final)
    est = run_lfkt(platform, path, "incremental")
    err = est - path
    # measured over the path 3.3e-7 mm and 9.8e-8 deg (one Gauss-Newton step per 1 ms sample); 2.0e-13 mm and
    # 6.2e-14 deg at the end, where the path holds
    assert np.max(np.abs(err[:, :3])) < 1e-6  # mm, every sample
    assert np.max(np.abs(err[:, 3:])) < 3e-7 * DEG  # rad, every sample
    assert np.max(np.abs(err[-1, :3])) < 1e-12 and np.max(np.abs(err[-1, 3:])) < 3e-13 * DEG

    # constant (home) Jacobian: the same path is estimated worse (the map is only linearized at home; measured
    # 0.54 mm)
    err_c = run_lfkt(platform, path, "constant") - path
    assert np.max(np.abs(err_c)) > np.max(np.abs(err))
    assert np.max(np.abs(err_c[:, :3])) > np.max(np.abs(err[:, :3]))


def test_constant_lfkt_is_home_jacobian_inverse(platform):
    """Constant mode telescopes to u_k = J0^-1 (q_k - q_0) (class docstring)."""
    J0 = platform.sensors.jacobian(np.zeros(6))
    path = cosine_path(np.array([2.0, 1.0, -1.0, 0.01, 0.005, -0.01]), T=0.05)
    est = run_lfkt(platform, path, "constant")
    for k in (10, 30, len(path) - 1):
        expect = np.linalg.solve(J0, platform.sensors.strokes(path[k]))
        assert np.allclose(est[k], expect, rtol=0, atol=2e-15)  # measured 4.4e-16


def test_exact_forward_kinematics_inverts_ikt(platform):
    rng = np.random.default_rng(4)
    for js in (platform.actuators, platform.sensors):
        for u in random_poses(rng, 20):
            u_fk = js.forward(js.strokes(u))
            assert np.max(np.abs(u_fk[:3] - u[:3])) < 5e-13  # mm, measured 1.2e-13
            assert np.max(np.abs(u_fk[3:] - u[3:])) < 3e-15  # rad, measured 6.2e-16


def test_forward_kinematics_non_square_least_squares(platform):
    """n > 6 joints (pseudo-inverse branch, eq. 4.11): actuators and sensors stacked as one 12-joint set."""
    a = np.vstack([platform.actuators.a, platform.sensors.a])
    b = np.vstack([platform.actuators.b, platform.sensors.b])
    rng = np.random.default_rng(5)
    for u in random_poses(rng, 5):
        q = np.empty(12)
        kin.inverse_kinematics(u, a, b, q)
        x = np.zeros(6)
        it = kin.forward_kinematics(q, a, b, x, 1e-11, 50, np.empty((12, 6)), np.empty(12))
        assert it > 0
        assert np.allclose(x, u, rtol=0, atol=3e-13)  # measured 5.8e-14


# --- forces ----------------------------------------------------------------------------------------------------------

def test_virtual_work_and_joint_forces(platform):
    rng = np.random.default_rng(6)
    for js in (platform.actuators, platform.sensors):
        for u in random_poses(rng, 10):
            J = js.jacobian(u)
            tau = rng.normal(size=js.n)
            du = rng.normal(size=6) * np.array([0.1, 0.1, 0.1, 1e-3, 1e-3, 1e-3])
            f = np.empty(6)
            kin.force_map(J, tau, f)
            # measured (relative): f against J^T tau 8.4e-16, the work 1.5e-17, f from tau2 3.5e-16, tau2 1.8e-15
            assert np.allclose(f, J.T @ tau, rtol=5e-15, atol=0)
            w_cart, w_joint = f @ du, tau @ (J @ du)
            assert abs(w_cart - w_joint) <= 1e-15 * max(abs(w_joint), np.abs(f).max() * np.abs(du).max())
            tau2 = np.empty(js.n)
            assert kin.joint_forces(J, f, tau2)
            f2 = np.empty(6)
            kin.force_map(J, tau2, f2)
            assert np.abs(f2 - f).max() < 2e-15 * np.abs(f).max()
            assert np.abs(tau2 - tau).max() < 1e-14 * np.abs(tau).max()  # square J: unique


def test_joint_forces_least_norm_for_redundant_set():
    rng = np.random.default_rng(7)
    J = rng.normal(size=(9, 6))
    f = rng.normal(size=6)
    tau = np.empty(9)
    assert kin.joint_forces(J, f, tau)
    assert np.allclose(J.T @ tau, f, rtol=0, atol=1e-14)  # measured 1.0e-15
    assert np.allclose(tau, np.linalg.pinv(J.T) @ f, rtol=0, atol=1e-14)  # minimum-norm solution; measured 1.8e-15


def test_solve6_against_numpy():
    rng = np.random.default_rng(8)
    for _ in range(10):
        M = rng.normal(size=(6, 6))
        rhs = rng.normal(size=6)
        x = np.empty(6)
        assert kin.solve6(M.copy(), rhs.copy(), x)
        ref = np.linalg.solve(M, rhs)
        assert np.abs(x - ref).max() < 2e-13 * np.abs(ref).max()  # measured 4.2e-14
    assert not kin.solve6(np.zeros((6, 6)), np.ones(6), np.empty(6))


def test_transforms_inverse_and_force_map(platform):
    tr = CartesianTransforms(platform)
    tr.reset()
    rng = np.random.default_rng(9)
    q = np.empty(6)
    for u in random_poses(rng, 20):
        tr.inverse(u, q)
        assert np.allclose(q, platform.actuators.strokes(u), rtol=0, atol=1e-12)  # measured 0 (the same kernel)
    # measured force: f = J_act(y)^T tau at the measured pose (eq. 4.15)
    u = np.array([3.0, -2.0, 1.0, 0.01, -0.02, 0.015])
    tau = rng.normal(size=6)
    for _ in range(5):  # let the estimate converge on the pose
        tr.measure(platform.sensors.strokes(u), tau)
    assert np.allclose(tr.y, u, rtol=0, atol=5e-14)  # measured 8.8e-15
    assert np.allclose(tr.f, platform.actuators.jacobian(u).T @ tau, rtol=1e-14, atol=0)  # measured 1.3e-16


# --- errors ----------------------------------------------------------------------------------------------------------

def test_unknown_preset_raises():
    with pytest.raises(ConfigError):
        load_preset("nope")


def test_singular_layout_raises(preset_dict):
    d = copy.deepcopy(preset_dict)
    for i, e in enumerate(d["actuators"]):  # six actuators all parallel to x
        y, z = 100.0 * (i % 3 - 1), 50.0 * (i // 3)
        e["b_mm"] = [0.0, y, z]
        e["a_mm"] = [-500.0, y, z]
    with pytest.raises(ConfigError, match="singular"):
        platform_from_dict(d)


def test_preset_dict_roundtrip(preset_dict, platform):
    p = platform_from_dict(copy.deepcopy(preset_dict))
    assert np.array_equal(p.actuators.a, platform.actuators.a)
    assert np.array_equal(p.sensors.b, platform.sensors.b)
    assert np.allclose(p.load_cell_capacity, 13.34)
