"""SDOF numerical substructure and RK4 (thesis Sections 2.3, 7.3): closed forms and the printed equations."""

from __future__ import annotations

import numpy as np
import pytest

from marths.substructure import SDOFParameters, SDOFSubstructure, rk4_lti_propagators, rk4_step, state_space


def test_default_parameters_chapter_7():
    p = SDOFParameters()
    w = 2 * np.pi * 2.0  # f_n = 2 Hz
    m = 3.0 / w**2  # k0 = k_num + k_exp = 3 kN/mm, eq. (7.6)
    assert p.omega_n == pytest.approx(4 * np.pi, rel=1e-15)
    assert p.mass == pytest.approx(3.0 / (4 * np.pi) ** 2, rel=1e-12)
    assert p.mass == pytest.approx(m, rel=1e-12)
    assert round(p.mass, 4) == 0.0190  # thesis: m = 1.90e-2 kN s^2/mm
    assert p.damping == pytest.approx(2 * 0.05 * 4 * np.pi * m, rel=1e-12)  # eq. (7.7)
    assert p.k_num == 2.0 and p.k_exp == 1.0
    # explicit values override the derived ones (the thesis prints c = 2.30e-2)
    q = SDOFParameters(m=0.02, c=0.023)
    assert q.mass == 0.02 and q.damping == 0.023


def test_state_space_eqs_7_18_to_7_21():
    m, c, k = 0.019, 0.023, 2.0
    A, B, C, D = state_space(m, c, k)
    assert np.array_equal(A, [[0, 1], [-k / m, -c / m]])
    assert np.array_equal(B, [[0, 0], [-1, -1 / m]])
    assert np.array_equal(C, [[1, 0], [0, 1], [-k / m, -c / m]])
    assert np.array_equal(D, [[0, 0], [0, 0], [0, -1 / m]])
    # invariant: third output is the absolute acceleration u'' + ug'' with u'' from m u'' + c u' + k u = -m ug'' - f
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, p = rng.normal(size=2), rng.normal(size=2)
        udd = (-m * p[0] - p[1] - c * x[1] - k * x[0]) / m
        assert np.allclose(A @ x + B @ p, [x[1], udd], rtol=1e-14)
        assert np.allclose(C @ x + D @ p, [x[0], x[1], udd + p[0]], rtol=1e-13)


@pytest.mark.parametrize("dt", [1e-3, 4e-3, 2e-2])
def test_rk4_lti_propagators_equal_generic_rk4(dt):
    rng = np.random.default_rng(1)
    A, B, _, _ = state_space(0.019, 0.0239, 20.0)
    A3 = rng.normal(size=(3, 3))  # a generic (non-SDOF) system as well
    B3 = rng.normal(size=(3, 2))
    for A_, B_ in ((A, B), (A3, B3)):
        Phi, Gamma = rk4_lti_propagators(A_, B_, dt)
        for _ in range(5):
            x, p = rng.normal(size=A_.shape[0]), rng.normal(size=2)
            ref = rk4_step(lambda t, z: A_ @ z + B_ @ p, 0.3, x, dt)
            got = Phi @ x + Gamma @ p
            assert np.abs(got - ref).max() < 5e-15 * np.abs(ref).max()  # measured <= 1.3e-15 relative


def test_rk4_step_is_fourth_order_on_nonautonomous_ode():
    """x' = cos(t) x (exact x = exp(sin t)) -- rk4_step itself, independent of the LTI shortcut."""
    errs = []
    for n in (50, 100):
        x, dt = np.array([1.0]), 1.0 / n
        for i in range(n):
            x = rk4_step(lambda t, z: np.cos(t) * z, i * dt, x, dt)
        errs.append(abs(x[0] - np.exp(np.sin(1.0))))
    assert abs(np.log2(errs[0] / errs[1]) - 4) < 0.05  # measured 4.0026


def free_vibration(params, dt, T=2.0, u0=1.0):
    sub = SDOFSubstructure(params, dt)
    sub.reset()
    sub._u = u0
    n = int(round(T / dt))
    f = np.zeros(6)
    u = np.empty(n)
    for i in range(n):
        sub.step(0.0, 0.0, f)
        u[i] = sub.state[0]
    t = dt * np.arange(1, n + 1)
    m, c, k = params.mass, params.damping, params.k_num
    w = np.sqrt(k / m)
    zeta = c / (2 * np.sqrt(k * m))
    wd = w * np.sqrt(1 - zeta**2)
    exact = np.exp(-zeta * w * t) * (u0 * np.cos(wd * t) + zeta * w * u0 / wd * np.sin(wd * t))
    return np.max(np.abs(u - exact)) / abs(u0)


@pytest.mark.parametrize("params,tol", [(SDOFParameters(), 1e-9),
                                        (SDOFParameters(k_num=200.0, m=0.019, c=0.0239), None)])  # w = 103 rad/s
def test_rk4_free_vibration_closed_form_and_order(params, tol):
    e1, e2, e4 = (free_vibration(params, dt) for dt in (1e-3, 2e-3, 4e-3))
    if tol is not None:
        assert e1 < tol  # measured 5.6e-10 (Chapter 7 SDOF, 1 ms)
    # measured slopes 4.0007, 4.0012 (Chapter 7) and 3.9997, 3.9917 (w = 103 rad/s)
    assert abs(np.log2(e2 / e1) - 4) < 0.05
    assert abs(np.log2(e4 / e2) - 4) < 0.05


def test_static_response_to_constant_force_and_ground_acceleration():
    p = SDOFParameters()
    dt = 1e-3
    F, ag = 0.5, 300.0  # kN, mm/s^2
    for ag_, F_, u_static in ((0.0, F, -F / p.k_num), (ag, 0.0, -p.mass * ag / p.k_num)):
        sub = SDOFSubstructure(p, dt)
        f = np.zeros(6)
        f[0] = F_
        f[1:] = 7.0  # the other Cartesian forces must be ignored
        for _ in range(int(30.0 / dt)):
            sub.step(ag_, ag_, f)
        # measured after 30 s (60 periods at 5 % damping): 5.0e-9 relative, velocity 3.2e-9 u_static omega_n
        assert sub.state[0] == pytest.approx(u_static, rel=2e-8)
        assert abs(sub.state[1]) < 1e-8 * abs(u_static) * p.omega_n


def test_target_vector_and_reset():
    sub = SDOFSubstructure(SDOFParameters(), 1e-3)
    f = np.zeros(6)
    for i in range(20):
        f[0] = 0.1 * np.sin(i)
        sub.step(500.0, 500.0, f)
        assert sub.target[0] == sub.state[0]
        assert np.all(sub.target[1:] == 0.0)
    assert sub.state[0] != 0.0
    sub.reset()
    assert np.all(sub.state == 0.0) and np.all(sub.target == 0.0)


def test_target_other_interface_dof():
    sub = SDOFSubstructure(SDOFParameters(), 1e-3, interface_dof=2)
    f = np.zeros(6)
    f[2] = 1.0
    for _ in range(10):
        sub.step(0.0, 0.0, f)
    assert sub.target[2] == sub.state[0] and sub.state[0] < 0.0
    assert np.all(np.delete(sub.target, 2) == 0.0)
