"""Restoring-force laws and structural models (thesis Sections 2.1, 7.3): hand values, ODE references, closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from marths.errors import ConfigError
from marths.substructure import SDOFParameters
from marths.substructure.laws import Bilinear, BoucWen, Linear
from marths.substructure.models import (StructuralModel, cartesian_matrix, chain_assemble, chain_deformation,
                                        chain_matrix, from_matrices, modal_damping, natural_frequencies, partition,
                                        rayleigh_damping, sdof_chapter7, shear_building)


# ------------------------------------------------------------------------------------------------------ laws
def drive(law, path):
    """Impose a deformation path, committing after every point; returns forces and tangents."""
    law.reset()
    rs, ks = [], []
    for d in path:
        r, k = law.force(np.atleast_1d(np.asarray(d, float)))
        rs.append(r.copy())
        ks.append(k.copy())
        law.commit()
    return np.array(rs), np.array(ks)


def test_bilinear_kinematic_hardening_cycle_by_hand():
    # k = 2 kN/mm, fy = 1 kN (u_y = 0.5 mm), alpha = 0.1 (post-yield 0.2 kN/mm), H = alpha k / (1 - alpha) = 2/9
    law = Bilinear(2.0, 1.0, 0.1)
    path = [0.25, 0.5, 1.5, 0.5, -1.5, -0.5, 0.0]
    r, k = drive(law, path)
    # 0.25: elastic 0.5; 0.5: at yield 1.0; 1.5: 1 + 0.2 * 1 = 1.2 (back force q = 0.2);
    # unload 1 mm elastically: 1.2 - 2 = -0.8 = q - fy, on the reversed yield surface;
    # to -1.5: -0.8 - 0.2 * 2 = -1.2 (q = -0.2); reload elastically to q + fy = 0.8 at -0.5; 0.0: 0.8 + 0.2*0.5 = 0.9
    assert r[:, 0] == pytest.approx([0.5, 1.0, 1.2, -0.8, -1.2, 0.8, 0.9], abs=1e-14)
    assert k[:, 0] == pytest.approx([2.0, 2.0, 0.2, 2.0, 0.2, 2.0, 0.2], abs=1e-14)
    law.reset()  # virgin again: elastic from the origin
    assert law.force(np.array([0.1]))[0][0] == pytest.approx(0.2)


def test_laws_vectorized_with_per_element_parameters():
    law = Bilinear([2.0, 4.0], [1.0, 1.0], [0.1, 0.0])
    r, _ = law.force(np.array([1.5, 1.5]))
    assert r == pytest.approx([1.2, 1.0])  # the second is elastic-perfectly plastic
    lin = Linear([1.0, 2.0, 3.0])
    assert lin.force(np.array([1.0, 1.0, 1.0]))[0] == pytest.approx([1, 2, 3])
    assert BoucWen(3.0, 1.0, size=4).size == 4
    with pytest.raises(ConfigError, match="has 2 values, expected 1 or 3"):
        Bilinear([1.0, 2.0], [1.0, 1.0, 1.0])
    with pytest.raises(ConfigError, match="alpha"):
        Bilinear(1.0, 1.0, 1.0)
    with pytest.raises(ConfigError, match="n must be >= 1"):
        BoucWen(1.0, 1.0, n=0.5)


def test_trial_commit_discipline():
    law = BoucWen([100.0, 50.0], [200.0, 100.0], 0.1, n=2.0)
    law.reset()
    r1 = law.force(np.array([1.0, -0.5]))[0].copy()
    law.force(np.array([3.0, 2.0]))  # another trial from the same committed state (Newton iterate)
    r2 = law.force(np.array([1.0, -0.5]))[0].copy()
    assert np.array_equal(r1, r2)
    law.commit()
    z = law.z.copy()
    assert np.all(z != 0)
    c = law.clone()  # fresh state, same parameters
    assert np.all(c.z == 0) and np.array_equal(c.k, law.k)
    law.reset()
    assert np.all(law.z == 0)


def bouc_wen_ode(d_of_t, ddot_of_t, t, k, fy, alpha, beta, gamma, n):
    uy = fy / k

    def rhs(tt, z):
        dd = ddot_of_t(tt)
        return [(dd - beta * abs(dd) * abs(z[0]) ** (n - 1) * z[0] - gamma * dd * abs(z[0]) ** n) / uy]

    sol = solve_ivp(rhs, (t[0], t[-1]), [0.0], method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t, max_step=1e-3)
    z = sol.y[0]
    return alpha * k * d_of_t(t) + (1 - alpha) * k * uy * z


@pytest.mark.parametrize("n,beta,gamma", [(1.0, 0.5, 0.5), (2.0, 0.5, 0.5), (1.5, 0.9, 0.1)])
def test_bouc_wen_against_ode_for_prescribed_displacement(n, beta, gamma):
    k, fy, alpha = 100.0, 400.0, 0.1  # u_y = 4 mm
    w = 2 * np.pi * 1.0
    d = lambda t: 12.0 * t / 3.0 * np.sin(w * t)  # growing cycles up to 3 u_y
    dd = lambda t: 12.0 / 3.0 * (np.sin(w * t) + t * w * np.cos(w * t))
    t = np.linspace(0, 3.0, 3001)  # 1 ms steps: increments up to 0.25 mm = u_y / 16
    ref = bouc_wen_ode(d, dd, t, k, fy, alpha, beta, gamma, n)
    law = BoucWen(k, fy, alpha, beta, gamma, n)
    r, _ = drive(law, d(t))
    assert np.abs(r[:, 0] - ref).max() < 5e-5 * fy  # measured 1.6e-5 (n = 1), 1.1e-5 (n = 2), 9.1e-6 (n = 1.5)
    assert np.abs(ref).max() > fy  # well into the hysteresis


@pytest.mark.parametrize("law,states", [
    (Linear(3.0), [0.0, 1.0]),
    (Bilinear(2.0, 1.0, 0.1), [0.2, 0.9]),  # elastic trial, plastic trial
    (BoucWen(100.0, 400.0, 0.1, n=1.0), [1.0, 6.0, -3.0]),
    (BoucWen(100.0, 400.0, 0.05, beta=0.8, gamma=0.2, n=2.0), [2.0, 7.0, -1.0]),
])
def test_tangent_equals_finite_difference(law, states):
    """k_t is the derivative of force(d) from the committed state (consistent tangent)."""
    law.reset()
    for d_c in [0.0] + states:
        law.force(np.array([d_c]))
        law.commit()
        for inc in (0.37, -0.23, 1.7, -2.5):  # (no increment lands on a yield kink)
            d = np.array([d_c + inc])
            _, kt = law.force(d)
            kt = kt[0]
            h = 1e-6
            rp = law.force(d + h)[0][0]
            rm = law.force(d - h)[0][0]
            # measured <= 3.1e-9 relative: the finite difference's round-off (eps |r| / h)
            assert kt == pytest.approx((rp - rm) / (2 * h), rel=1e-8, abs=1e-9), (law.name, d_c, inc)
        law.force(np.array([d_c]))


def test_bouc_wen_k0_and_saturation():
    law = BoucWen(50.0, 100.0, 0.1)  # u_y = 2 mm
    assert law.k0 == pytest.approx([50.0])
    r, k = drive(law, np.linspace(0, 40.0, 4001))
    # far beyond yield: r -> alpha k d + (1 - alpha) fy, tangent -> alpha k; at 20 u_y (n = 1, z -> 1 like
    # exp(-d/u_y)) measured 6.4e-10 and 1.9e-8 from the limits
    assert r[-1, 0] == pytest.approx(0.1 * 50 * 40 + 0.9 * 100, rel=3e-9)
    assert k[-1, 0] == pytest.approx(5.0, rel=5e-8)


# ----------------------------------------------------------------------------------------------- models
def test_chain_kernels_match_drift_matrix():
    rng = np.random.default_rng(0)
    u = rng.normal(size=7)
    B = chain_matrix(7)
    d = np.empty(7)
    chain_deformation(u, d)
    assert d == pytest.approx(B @ u, rel=1e-15)
    r = np.empty(7)
    chain_assemble(d, r)
    assert r == pytest.approx(B.T @ d, rel=1e-14)


def test_shear_building_two_story_closed_form():
    m, k = 0.2, 50.0
    model = shear_building(2, m, k, damping="none")
    assert np.array_equal(model.K, [[100.0, -50.0], [-50.0, 50.0]])
    w = 2 * np.pi * model.frequencies()
    assert w**2 == pytest.approx((k / m) * np.array([(3 - np.sqrt(5)) / 2, (3 + np.sqrt(5)) / 2]), rel=1e-14)  # 4e-16


def test_shear_building_uniform_n_story_closed_form():
    n, m, k = 6, 0.1, 80.0
    w = 2 * np.pi * shear_building(n, m, k).frequencies()
    j = np.arange(1, n + 1)
    # measured 1.6e-15
    assert w == pytest.approx(2 * np.sqrt(k / m) * np.sin((2 * j - 1) * np.pi / (2 * (2 * n + 1))), rel=1e-14)


def test_nonlinear_shear_building_initial_stiffness():
    law = BoucWen([120.0, 100.0, 80.0], [300.0, 250.0, 200.0], 0.1)
    model = shear_building(3, [0.1, 0.1, 0.08], law=law)
    assert model.topology == "chain" and not model.is_linear
    assert model.K0 == pytest.approx(shear_building(3, [0.1, 0.1, 0.08], [120.0, 100.0, 80.0]).K)


def modal_zetas(M, K, C):
    w, phi = natural_frequencies(M, K)
    return np.diag(phi.T @ C @ phi) / (2 * w), w


def test_rayleigh_damping_hits_target_at_both_frequencies():
    model = shear_building(5, 0.1, 100.0, damping="none")
    M, K = model.M, model.K
    f = model.frequencies()
    C = rayleigh_damping(M, K, 0.05, (f[0], f[2]))
    z, _ = modal_zetas(M, K, C)
    assert z[0] == pytest.approx(0.05, rel=1e-12) and z[2] == pytest.approx(0.05, rel=1e-12)
    assert z[1] < 0.05 < z[3]  # below between the two frequencies, above outside
    C2 = rayleigh_damping(M, K, (0.02, 0.04), (f[0], f[1]))
    z2, _ = modal_zetas(M, K, C2)
    assert z2[:2] == pytest.approx([0.02, 0.04], rel=1e-12)
    # default: the first two modes; one DOF: c = 2 zeta omega m
    zd, _ = modal_zetas(M, K, rayleigh_damping(M, K, 0.03))
    assert zd[:2] == pytest.approx([0.03, 0.03], rel=1e-12)
    p = SDOFParameters()
    c = rayleigh_damping([[p.mass]], [[p.k_num + p.k_exp]], 0.05)
    assert c[0, 0] == pytest.approx(p.damping, rel=1e-12)
    assert shear_building(5, 0.1, 100.0, 0.05).C == pytest.approx(rayleigh_damping(M, K, 0.05))


def test_modal_damping_every_mode():
    model = shear_building(4, 0.1, 100.0, damping="none")
    zetas = [0.01, 0.02, 0.03, 0.04]
    C = modal_damping(model.M, model.K, zetas)
    w, phi = natural_frequencies(model.M, model.K)
    assert phi.T @ C @ phi == pytest.approx(np.diag(2 * np.array(zetas) * w), abs=1e-14)  # measured 1.8e-15
    assert modal_zetas(model.M, model.K, shear_building(4, 0.1, 100.0, 0.05, damping="modal").C)[0] == \
        pytest.approx([0.05] * 4, rel=1e-14)  # measured 6.7e-16


# ----------------------------------------------------------------------------------------------- files
def _mats():
    model = shear_building(4, [0.1, 0.1, 0.1, 0.05], [100.0, 90.0, 80.0, 70.0], 0.05)
    return model.M, model.K, model.C


def test_npz_round_trip(tmp_path):
    M, K, C = _mats()
    p = tmp_path / "s.npz"
    np.savez(p, M=M, K=K, C=C)
    model = from_matrices(p, interface_dofs=[1], cartesian_map=[2])
    assert np.array_equal(model.M, M) and np.array_equal(model.K, K) and np.array_equal(model.C, C)
    assert model.interface_dofs.tolist() == [1] and model.T[0].tolist() == [0, 0, 1, 0, 0, 0]
    np.savez(tmp_path / "noC.npz", M=np.diag(M), K=K)  # lumped masses as a vector; Rayleigh from zeta
    m2 = from_matrices(tmp_path / "noC.npz", zeta=0.05)
    assert np.array_equal(m2.M, M) and m2.C == pytest.approx(rayleigh_damping(M, K, 0.05))
    assert not from_matrices(tmp_path / "noC.npz").C.any()


def test_csv_folder_round_trip(tmp_path):
    M, K, C = _mats()
    for name, A in (("M", M), ("K", K), ("C", C)):
        np.savetxt(tmp_path / f"{name}.csv", A, delimiter=",", fmt="%.17g", header="units kN mm s")
    model = from_matrices(tmp_path)
    assert np.array_equal(model.M, M) and np.array_equal(model.K, K) and np.array_equal(model.C, C)
    (tmp_path / "M.csv").write_text(",".join(f"{x:.17g}" for x in np.diag(M)) + "\n")  # one row: lumped
    assert np.array_equal(from_matrices(tmp_path).M, M)


@pytest.mark.parametrize("setup,match", [
    (lambda d: None, "not found"),
    (lambda d: np.savez(d / "x.npz", M=np.eye(2)), r"has no array 'K'"),
    (lambda d: np.savez(d / "x.npz", M=np.eye(2), K=np.ones((2, 3))), "K in '.*x.npz' must be a square matrix"),
    (lambda d: np.savez(d / "x.npz", M=np.eye(2), K=np.eye(3)), r"K in '.*x.npz' is 3 x 3, expected 2 x 2"),
    (lambda d: np.savez(d / "x.npz", M=np.eye(2), K=[[2.0, 1.0], [0.0, 2.0]]), "K in '.*x.npz' is not symmetric"),
    (lambda d: np.savez(d / "x.npz", M=-np.eye(2), K=np.eye(2)), "M in '.*x.npz' is not positive definite"),
    (lambda d: np.savez(d / "x.npz", M=np.eye(2), K=[[1.0, np.nan], [np.nan, 1.0]]), "non-finite"),
    (lambda d: (d / "x.npz").write_bytes(b"not a zip"), "not a readable .npz"),
])
def test_npz_errors(tmp_path, setup, match):
    setup(tmp_path)
    with pytest.raises(ConfigError, match=match) as exc:
        from_matrices(tmp_path / "x.npz")
    assert "\n" not in str(exc.value) and "x.npz" in str(exc.value)


def test_csv_errors(tmp_path):
    with pytest.raises(ConfigError, match="has no M.csv"):
        from_matrices(tmp_path)
    (tmp_path / "M.csv").write_text("1,0\n0,1\n")
    with pytest.raises(ConfigError, match="has no K.csv"):
        from_matrices(tmp_path)
    (tmp_path / "K.csv").write_text("2,-1\n-1,abc\n")
    with pytest.raises(ConfigError, match=r"K.csv' line 2: 'abc' is not a number"):
        from_matrices(tmp_path)
    (tmp_path / "K.csv").write_text("2,-1\n-1\n")
    with pytest.raises(ConfigError, match=r"K.csv' line 2: 1 columns, expected 2"):
        from_matrices(tmp_path)
    (tmp_path / "K.csv").write_text("# nothing\n")
    with pytest.raises(ConfigError, match=r"K.csv' is empty"):
        from_matrices(tmp_path)
    (tmp_path / "K.csv").write_text("2,-1\n-1,1\n")
    (tmp_path / "C.csv").write_text("1,0,0\n0,1,0\n0,0,1\n")
    with pytest.raises(ConfigError, match=r"C in '.*C.csv' is 3 x 3, expected 2 x 2"):
        from_matrices(tmp_path)


def test_model_validation_errors():
    with pytest.raises(ConfigError, match="interface_dofs"):
        StructuralModel(np.eye(2), np.eye(2), interface_dofs=[2])
    with pytest.raises(ConfigError, match="out of range 0..5"):
        StructuralModel(np.eye(2), np.eye(2), interface_dofs=[0], cartesian_map=[6])
    with pytest.raises(ConfigError, match="maps two interface DOFs"):
        StructuralModel(np.eye(2), np.eye(2), interface_dofs=[0, 1], cartesian_map=[0, 0])
    with pytest.raises(ConfigError, match="stiffness matrix K or a restoring law"):
        StructuralModel(np.eye(2))
    with pytest.raises(ConfigError, match="law has 3 elements"):
        StructuralModel(np.eye(2), law=Linear(1.0, size=3))
    with pytest.raises(ConfigError, match="iota"):
        StructuralModel(np.eye(2), np.eye(2), iota=[1, 1, 1])


def test_cartesian_map_all_six_and_transformation():
    T = cartesian_matrix([3, 0, 5, 1, 2, 4], 6)  # all six Cartesian DOFs are interface DOFs
    assert np.array_equal(T @ np.arange(6.0), [3, 0, 5, 1, 2, 4])
    assert np.linalg.matrix_rank(T) == 6
    R = np.zeros((1, 6))
    R[0, :2] = (np.cos(0.4), np.sin(0.4))
    assert np.array_equal(cartesian_matrix(R, 1), R)
    with pytest.raises(ConfigError, match="shape"):
        cartesian_matrix(np.zeros((2, 5)), 2)


# --------------------------------------------------------------------------------------------- partition
def test_partition_7_12_7_13():
    ref = shear_building(3, 0.1, 100.0, 0.05)
    part = partition(ref, 40.0, interface_dofs=[0])
    L = np.zeros((3, 1))
    L[0, 0] = 1
    assert part.numerical.K + L @ part.k_exp @ L.T == pytest.approx(ref.K, abs=1e-14)  # k0 = k^N + k^E
    assert np.array_equal(part.numerical.M, ref.M) and np.array_equal(part.numerical.C, ref.C)  # (7.10)-(7.11)
    assert part.experimental_force(np.array([2.0])) == pytest.approx([80.0])
    with pytest.raises(ConfigError, match="not positive semi-definite"):
        partition(ref, 1e4, interface_dofs=[2])
    p2 = partition(ref, [[30.0, 0.0], [0.0, 20.0]], interface_dofs=[0, 2], cartesian_map=[0, 1])
    assert p2.numerical.K[2, 2] == pytest.approx(ref.K[2, 2] - 20.0)


def test_sdof_chapter7_and_its_partition():
    p = SDOFParameters()
    num, full = sdof_chapter7(p), sdof_chapter7(p, reference=True)
    assert num.M[0, 0] == p.mass and num.C[0, 0] == p.damping and num.K[0, 0] == p.k_num
    assert full.K[0, 0] == p.k_num + p.k_exp
    assert full.frequencies()[0] == pytest.approx(p.f_n_hz, rel=1e-12)  # m = k0 / omega_n^2 (7.6)
    part = partition(full, p.k_exp)
    assert part.numerical.K[0, 0] == pytest.approx(p.k_num)
    assert np.array_equal(sdof_chapter7(p, interface_dof=2).T[0], [0, 0, 1, 0, 0, 0])


# ------------------------------------------------------------------------- ground components and ground mass
def test_iota_one_or_several_ground_components():
    K = np.diag([2.0, 2.0, 2.0])
    one = StructuralModel(np.eye(3), K)
    assert one.n_ground == 1 and one.iota.shape == (3,) and one.iota_matrix.shape == (3, 1)
    col = StructuralModel(np.eye(3), K, iota=[[1.0], [0.5], [0.0]])  # a column is one component
    assert col.n_ground == 1 and col.iota.tolist() == [1.0, 0.5, 0.0]
    two = StructuralModel(np.eye(3), K, iota=[[1, 0], [0, 1], [0.5, 0.5]])
    assert two.n_ground == 2 and two.iota_matrix.tolist() == [[1, 0], [0, 1], [0.5, 0.5]]
    assert StructuralModel([[1.0]], [[1.0]], iota=[[1.0, 0.0, 0.3]]).n_ground == 3  # one DOF, three components
    with pytest.raises(ConfigError, match=r"iota has shape \(3, 4\)"):
        StructuralModel(np.eye(3), K, iota=np.ones((3, 4)))
    with pytest.raises(ConfigError, match="iota has 2 entries, expected 3"):
        StructuralModel(np.eye(3), K, iota=[1.0, 1.0])
    assert "n_ground=2" in repr(two) and "n_ground" not in repr(one)


def test_ground_mass_default_lumped_and_replace():
    M = np.diag([2.0, 1.0])
    m = StructuralModel(M, np.eye(2), iota=[1.0, 1.0])
    assert m.ground_mass_default and m.ground_mass is m.M
    assert m.ground_load(10.0) == pytest.approx([-20.0, -10.0])  # -M iota ag by hand
    g = m.replace(ground_mass=[3.0, 0.5], iota=[[1.0, 0.0], [0.0, 1.0]])
    assert not g.ground_mass_default and np.array_equal(g.ground_mass, np.diag([3.0, 0.5]))
    assert g.ground_load([10.0, 4.0]) == pytest.approx([-30.0, -2.0])
    assert np.array_equal(g.replace(K=2 * np.eye(2)).ground_mass, np.diag([3.0, 0.5]))  # carried
    assert g.replace(K=2 * np.eye(2)).n_ground == 2
    assert np.array_equal(m.replace(M=2 * M).ground_mass, 2 * M)  # the default follows M
    with pytest.raises(ConfigError, match="ground_mass has 3 lumped masses, expected 2"):
        m.replace(ground_mass=[1.0, 1.0, 1.0])
    with pytest.raises(ConfigError, match="ground_mass is not symmetric"):
        m.replace(ground_mass=[[1.0, 0.2], [0.0, 1.0]])
    with pytest.raises(ConfigError, match="ground acceleration has 1 components, the model has 2"):
        g.ground_load(1.0)


def test_iota_with_ground_components_from_npz_and_csv(tmp_path):
    M, K, C = _mats()
    iota = np.array([[1.0, 0.0], [1.0, 0.2], [0.5, 1.0], [0.0, 1.0]])
    np.savez(tmp_path / "s.npz", M=M, K=K, C=C, iota=iota)
    model = from_matrices(tmp_path / "s.npz")
    assert model.n_ground == 2 and np.array_equal(model.iota_matrix, iota)
    for name, A in (("M", M), ("K", K), ("iota", iota)):
        np.savetxt(tmp_path / f"{name}.csv", A, delimiter=",", fmt="%.17g")
    assert np.array_equal(from_matrices(tmp_path).iota_matrix, iota)
    np.savetxt(tmp_path / "iota.csv", iota[:, :1], delimiter=",")  # one column: one component
    assert from_matrices(tmp_path).n_ground == 1
    np.savetxt(tmp_path / "iota.csv", np.ones((4, 4)), delimiter=",")
    with pytest.raises(ConfigError, match=r"iota in '.*iota.csv' has shape \(4, 4\)"):
        from_matrices(tmp_path)
