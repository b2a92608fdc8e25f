"""Partition of a reference structure into numerical + experimental parts with mass, damping and stiffness (2.3-2.11).

* the matrices: M^N + L M^E L^T = M, C^N + L C^E L^T = C, K^N + L K^E L^T = K on a random SPD 4-DOF reference with two
  interface DOFs and full 2 x 2 experimental matrices; refusals name the matrix;
* the ground-mass rule: the numerical part, fed back at every step with the exact force m_e u'' + c_e u' + k_e u of a
  linear experimental part (computed from the numerical model's own u, v, a), is the reference structure under the
  ground motion -- step for step the same integrator on the reference, and close to scipy.signal.lsim of the
  reference's state space. With the numerical part's own mass as its ground mass (the error the rule prevents) it
  is not.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from marths.errors import ConfigError
from marths.substructure.integrators import make_integrator
from marths.substructure.models import StructuralModel, partition

IDX = [1, 3]
DT = 1e-3


def _spd(rng, n, lo, hi):
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    A = Q @ np.diag(rng.uniform(lo, hi, n)) @ Q.T
    return 0.5 * (A + A.T)


@pytest.fixture(scope="module")
def pieces():
    """A reference assembled from known numerical and experimental parts (full, non-diagonal matrices)."""
    rng = np.random.default_rng(11)
    L = np.zeros((4, 2))
    L[IDX, [0, 1]] = 1.0
    MN, CN, KN = _spd(rng, 4, 0.5, 1.5), _spd(rng, 4, 0.2, 1.0), _spd(rng, 4, 50.0, 300.0)
    ME, CE, KE = _spd(rng, 2, 0.1, 0.3), _spd(rng, 2, 0.05, 0.2), _spd(rng, 2, 20.0, 60.0)
    ref = StructuralModel(MN + L @ ME @ L.T, KN + L @ KE @ L.T, CN + L @ CE @ L.T, iota=[1.0, 1.0, 0.8, 1.2],
                          interface_dofs=IDX, cartesian_map=[0, 1], name="random 4-DOF")
    return ref, L, (MN, CN, KN), (ME, CE, KE)


def test_numerical_plus_experimental_is_the_reference(pieces):
    ref, L, (MN, CN, KN), (ME, CE, KE) = pieces
    part = partition(ref, KE, interface_dofs=IDX, cartesian_map=[0, 1], c_exp=CE, m_exp=ME)
    num = part.numerical
    for name, N, E, R, truth in (("M", num.M, part.m_exp, ref.M, MN), ("C", num.C, part.c_exp, ref.C, CN),
                                 ("K", num.K, part.k_exp, ref.K, KN)):
        # measured: 0 and <= 1.1e-16 (absolute; one rounding of the subtraction at most)
        assert np.abs(N + L @ E @ L.T - R).max() <= 1e-15 * np.abs(R).max(), name
        assert np.abs(N - truth).max() <= 1e-15 * np.abs(R).max(), name
    assert np.array_equal(num.ground_mass, ref.M)  # the reference's mass drives the ground load
    assert not num.ground_mass_default and ref.ground_mass_default
    assert num.interface_dofs.tolist() == IDX and num.T[1].tolist() == [0, 1, 0, 0, 0, 0]
    # g_E = K^E u + C^E v + M^E a, by hand for one interface DOF: 40*2 + 3*5 + 0.5*4 = 97
    one = partition(StructuralModel([[2.0]], [[100.0]], [[10.0]], interface_dofs=[0]), 40.0, c_exp=3.0, m_exp=0.5)
    assert one.experimental_force(np.array([2.0]), np.array([5.0]), np.array([4.0])) == pytest.approx([97.0])
    assert one.experimental_force(np.array([2.0])) == pytest.approx([80.0])
    assert one.numerical.M[0, 0] == 1.5 and one.numerical.C[0, 0] == 7.0 and one.numerical.K[0, 0] == 60.0


def test_defaults_keep_mass_and_damping_numerical(pieces):
    ref = pieces[0]
    part = partition(ref, 10.0 * np.eye(2), interface_dofs=IDX, cartesian_map=[0, 1])
    assert np.array_equal(part.numerical.M, ref.M) and np.array_equal(part.numerical.C, ref.C)
    assert not part.m_exp.any() and not part.c_exp.any() and part.m_exp.shape == (2, 2)
    assert part.numerical.ground_mass_default  # M^N = M: nothing to correct


def test_refusals_name_the_matrix(pieces):
    ref = pieces[0]
    with pytest.raises(ConfigError, match=r"M\^N = M - L M\^E L\^T is not positive definite"):
        partition(ref, 1.0, interface_dofs=[1], m_exp=10.0)
    with pytest.raises(ConfigError, match=r"C\^N = C - L C\^E L\^T is not positive semi-definite"):
        partition(ref, 1.0, interface_dofs=[1], c_exp=10.0)
    with pytest.raises(ConfigError, match=r"K\^N = K - L K\^E L\^T is not positive semi-definite"):
        partition(ref, 1e4, interface_dofs=[1])
    with pytest.raises(ConfigError, match=r"m_exp has shape \(3,\), expected \(2, 2\)"):
        partition(ref, np.eye(2), interface_dofs=IDX, m_exp=[1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="c_exp is not symmetric"):
        partition(ref, np.eye(2), interface_dofs=IDX, c_exp=[[0.1, 0.05], [0.0, 0.1]])


def _hybrid_cdm(part, ag, numerical=None):
    """The numerical part with the central difference, f_k = K^E u_k + C^E v_k + M^E a_k of its own state.

    CDM's v_k, a_k come out of the step that u_k enters (they involve u_{k+1}) and the step is affine in f:
    g(f) = g(0) + B f. B is measured once by trial steps from rest, and each step solves f = g(0) + B f from one
    trial step with f = 0 before it is taken with f. Returns the displacements and the largest |g(f) - f| / max|f|.
    """
    num = part.numerical if numerical is None else numerical
    integ = make_integrator("cdm", num, DT)
    idx = num.interface_dofs
    n_if = idx.size
    zero = np.zeros(n_if)

    def measured(agk, f, x0, u_if):
        integ.set_state(x0)
        integ.step_ground(agk, f)
        return part.experimental_force(u_if, integ.v[idx].copy(), integ.a[idx].copy())

    rest = np.zeros_like(integ.get_state())
    B = np.column_stack([measured(0.0, e, rest, zero) for e in np.eye(n_if)])
    IB = np.eye(n_if) - B
    integ.reset()
    U = np.zeros((ag.size, num.n_dof))
    integ.step_ground(ag[0], zero)  # at rest with ag_0 = 0: u_0 = v_0 = a_0 = 0, f_0 = 0 exactly
    U[1] = integ.u
    worst, fmax = 0.0, 0.0
    for k in range(1, ag.size - 1):
        x0, u_if = integ.get_state(), integ.u[idx].copy()
        f = np.linalg.solve(IB, measured(ag[k], zero, x0, u_if))
        worst = max(worst, np.abs(measured(ag[k], f, x0, u_if) - f).max())
        fmax = max(fmax, np.abs(f).max())
        U[k + 1] = integ.u
    return U, worst / fmax


def test_exact_experimental_force_reproduces_the_reference_under_ground_motion(pieces):
    ref, L, _, (ME, CE, KE) = pieces
    part = partition(ref, KE, interface_dofs=IDX, cartesian_map=[0, 1], c_exp=CE, m_exp=ME)
    t = DT * np.arange(3001)
    ag = 2000 * np.sin(2 * np.pi * 1.7 * t) * np.sin(np.pi * t / t[-1])  # ag_0 = 0
    hyb, residual = _hybrid_cdm(part, ag)
    assert residual < 3e-11  # the force is the experimental force of the step it enters (measured: 5.6e-12)

    cdm = make_integrator("cdm", part.reference, DT)
    U = np.zeros_like(hyb)
    for k in range(ag.size - 1):
        cdm.step_ground(ag[k], np.zeros(2))
        U[k + 1] = cdm.u
    scale = np.abs(U).max()
    # the same integrator on the reference: equal to round-off (measured: 9.5e-12 relative over 3000 steps)
    assert np.abs(hyb - U).max() < 5e-11 * scale

    n = 4
    M, C, K = ref.M, ref.C, ref.K
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    B = np.concatenate([np.zeros(n), -ref.iota])[:, None]  # M^-1 (-M iota)
    _, y, _ = signal.lsim((A, B, np.hstack([np.eye(n), np.zeros((n, n))]), np.zeros((n, 1))), ag, t)
    # the reference's exact response: CDM at omega_max dt = 0.012 (measured: 5.8e-5 relative)
    assert np.abs(hyb - y).max() < 2e-4 * np.abs(y).max()

    # the numerical part's own mass as its ground mass misses -M^E iota ag at the interface (measured: 15 %)
    wrong, _ = _hybrid_cdm(part, ag, part.numerical.replace(ground_mass=part.numerical.M))
    assert np.abs(wrong - U).max() > 0.05 * scale


def test_nonlinear_reference_checks_the_initial_stiffness():
    from marths.substructure.laws import Bilinear
    from marths.substructure.models import shear_building

    ref = shear_building(3, 0.1, law=Bilinear([100.0, 90.0, 80.0], [10.0, 9.0, 8.0], 0.05), zeta=0.05)
    part = partition(ref, 40.0, interface_dofs=[0], cartesian_map=[0], m_exp=0.02)
    assert part.numerical.K0[0, 0] == pytest.approx(ref.K0[0, 0] - 40.0)
    assert part.numerical.M[0, 0] == pytest.approx(0.08) and part.numerical.ground_mass[0, 0] == 0.1
    with pytest.raises(ConfigError, match=r"initial stiffness K0\^N = K0 - L K\^E L\^T is not positive semi-def"):
        partition(ref, 150.0, interface_dofs=[0])
