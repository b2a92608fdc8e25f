"""Compensator design and run-time blocks against independent truths (thesis Sections 5.6.4-5.6.5, 6.3-6.4)."""

import numpy as np
import pytest

from marths.control import design
from marths.control.compensators import Feedforward, FeedforwardFeedback, NoCompensation, backward_derivatives
from marths.errors import DesignError
from marths.lti import StateSpace
from marths.plant import load_actuator_models
from marths.platform import load_preset

DT = 1e-3


@pytest.fixture(scope="module")
def plant():
    J = load_preset().actuators.jacobian(np.zeros(6))
    return design.cartesian_plant(load_actuator_models(), J, DT)


@pytest.mark.parametrize("model", load_actuator_models(), ids=lambda m: m.name)
def test_discretized_actuator_dc_gain_is_b0_over_a0(model):
    A, B, C, D = model.discrete(DT)
    dc = C @ np.linalg.solve(np.eye(len(B)) - A, B) + D   # the discrete system at z = 1
    assert dc == pytest.approx(model.num[-1] / model.den[-1], rel=5e-15)   # measured <= 1.0e-15
    assert model.dc_gain == pytest.approx(dc, rel=5e-15)


@pytest.mark.parametrize("model", load_actuator_models(), ids=lambda m: m.name)
def test_discretized_actuator_matches_continuous_frequency_response(model):
    """ZOH discretization: G_d(e^{jwT}) = G(jw) * e^{-jwT/2} to O((wT)^2) at low frequency; the leading term is
    (wT)^2 / 24 = 4.11e-5 at 5 Hz (measured 4.12e-5 for every actuator)."""
    A, B, C, D = model.discrete(DT)
    ss = StateSpace(A, B[:, None], C[None, :], np.array([[D]]), DT)
    f = np.array([0.5, 2.0, 5.0])
    Gd = ss.freqresp(f)[:, 0, 0]
    Gc = model.freqresp(f) * np.exp(-1j * 2 * np.pi * f * DT / 2)
    assert np.all(np.abs(Gd - Gc) < 1e-4 * np.abs(Gc))


def test_cartesian_plant_dc_is_similarity_transform(plant):
    """Eq. (5.75) at s = 0: G_cart(0) = J^-1 diag(b0/a0) J."""
    J = load_preset().actuators.jacobian(np.zeros(6))
    dc = np.diag([m.dc_gain for m in load_actuator_models()])
    G1 = plant.freqresp([0.0])[0]
    assert np.allclose(G1.real, np.linalg.inv(J) @ dc @ J, rtol=0, atol=3e-13)  # measured 6.0e-14


def test_polynomial_fit_recovers_a_known_cubic():
    rng = np.random.default_rng(1)
    coef = rng.normal(size=(3, 3, 4)) * np.array([1.0, 1e-2, 1e-4, 1e-6])
    f = np.linspace(0.1, 20, 150)
    K = design.polynomial_response(coef, f)
    fit = design.fit_polynomial_inverse(K, f, weights=1.0 / (1 + f**2))
    assert np.allclose(fit, coef, rtol=5e-14, atol=1e-18)  # measured 8.9e-15 relative


def test_feedforward_fit_matches_the_inverse_frequency_response(plant):
    ff = design.design_feedforward(plant, (0.1, 20.0), 200)
    err = np.linalg.norm(ff.fit_frf - ff.inverse_frf, ord=2, axis=(1, 2)) / np.linalg.norm(ff.inverse_frf, ord=2,
                                                                                           axis=(1, 2))
    assert err.max() < 0.02    # measured 0.0123
    assert ff.fit_error == pytest.approx(err.max())
    # the fitted inverse times the plant is close to identity over the band (G K = I, eq. 6.5)
    G = plant.freqresp(ff.f_hz)
    GK = G @ design.polynomial_response(ff.coef, ff.f_hz)
    deg = np.array([1, 1, 1, np.pi / 180, np.pi / 180, np.pi / 180])  # compare with rotations in degrees
    GK_deg = GK / deg[None, :, None] * deg[None, None, :]
    assert np.abs(GK_deg - np.eye(6)).max() < 0.03    # measured 0.0175
    # the identified plant is well conditioned: nothing condensed
    assert ff.keep == list(range(6)) and ff.condensed == []


def test_feedforward_of_single_actuator_approaches_the_exact_inverse():
    """For one all-pole actuator, 1/G(s) = (s^3 + a2 s^2 + a1 s + a0)/b0 exactly: the fit's a and d match it
    (b, c also absorb the sampling delay of the discrete loop, so they are checked loosely)."""
    m = load_actuator_models()[0]
    A, B, C, D = m.discrete(DT)
    ss = StateSpace(A, B[:, None], C[None, :], np.array([[D]]), DT)
    f = np.linspace(0.1, 20, 200)
    Kinv = 1.0 / ss.freqresp(f)
    coef = design.fit_polynomial_inverse(Kinv, f, weights=1.0 / np.abs(Kinv[:, 0, 0]) ** 2)[0, 0]
    exact = m.den[::-1] / m.num[-1]  # (a0, a1, a2, 1)/b0
    # measured: -0.48 %, -0.013 %, (c: +3.4 %), d: +14 %
    assert coef[0] == pytest.approx(exact[0], rel=1e-2)
    assert coef[1] == pytest.approx(exact[1] + DT * 0.5 * exact[0], rel=5e-4)  # ZOH: half a sample of delay
    assert coef[3] == pytest.approx(exact[3], rel=0.3)


def test_condensation_picks_the_weakly_observable_dof(plant):
    weak = StateSpace(plant.A, plant.B, np.diag([1, 1, 1e-5, 1, 1, 1]) @ plant.C, plant.D, plant.dt)
    ff = design.design_feedforward(weak, condense="auto", condition_limit=1e3)
    assert ff.condensed == ["uz"] and ff.condition_max > 1e3
    assert np.all(ff.coef[2] == 0) and np.all(ff.coef[:, 2] == 0)
    assert np.isfinite(ff.coef).all()
    assert design.design_feedforward(plant, condense="rz").condensed == ["rz"]
    with pytest.raises(DesignError, match="condense"):
        design.design_feedforward(plant, condense="foo")
    with pytest.raises(DesignError, match="ff_band_hz"):
        design.design_feedforward(plant, band_hz=(5, 600))


@pytest.fixture(scope="module")
def lqg(plant):
    return design.design_lqg(plant)


def test_lqg_closed_loop_eigenvalues_inside_unit_circle(lqg):
    assert lqg.spectral_radius < 1.0
    assert lqg.controller.n_states == 6 * 2 + 18 + 6 * 3 + 6 * 3 + 6 * 2  # F_out + (F_in + plant + F_out) + F_in


def test_lqg_closed_loop_obeys_the_separation_principle(lqg):
    """The implemented loop (plant + filters + estimator) has exactly the eigenvalues of the LQR regulator and of
    the Kalman estimator of the augmented design, plus those of the filter copies (an independent derivation)."""
    eig = np.sort_complex(lqg.closed_loop_eigenvalues)
    F_in, F_out = design.shaping_filters(design.LQGParameters(), 6, 6, DT)
    expected = np.sort_complex(np.concatenate([lqg.regulator_eigenvalues, lqg.estimator_eigenvalues]))
    assert len(eig) == len(expected)
    assert np.allclose(eig, expected, rtol=0, atol=3e-8)  # measured 7.8e-9 (eigenvalues of a 78-state loop)


def test_lqg_condensed_design_is_stable(plant):
    d = design.design_lqg(plant, keep=[0, 1, 3, 4, 5])
    assert d.spectral_radius < 1.0
    assert np.all(d.controller.B[:, 2] == 0) and np.all(d.controller.C[2] == 0)


def test_backward_differences_are_exact_on_their_polynomials():
    """(6.14) is exact for quadratics, (6.15) for cubics, (6.16) for quartics (second-order backward formulas)."""
    h = 1e-2
    t = -h * np.arange(5)  # r[k], r[k-1], ...
    d = np.zeros((4, 3))
    hist = np.column_stack([3 * t**2 + t, 2 * t**3 + t**2, t**4 + t**3])
    backward_derivatives(hist, h, d)
    # measured: exact, 4.4e-16, 9.8e-15 relative (the round-off of dividing by h^3)
    assert d[1, 0] == pytest.approx(1.0, rel=1e-14)      # d/dt (3t^2 + t) at 0
    assert d[2, 1] == pytest.approx(2.0, rel=1e-14)      # d2/dt2 (2t^3 + t^2) at 0
    assert d[3, 2] == pytest.approx(6.0, rel=5e-14)      # d3/dt3 (t^4 + t^3) at 0


def test_feedforward_runtime_applies_the_polynomial():
    """u = a r + b r' for a ramp r = v t: after five samples u = a v t + b v exactly."""
    coef = np.zeros((6, 6, 4))
    coef[0, 0, :2] = [1.2, 0.015]
    ff = Feedforward(coef, DT)
    u = np.zeros(6)
    y = np.zeros(6)
    for k in range(10):
        r = np.array([3.0 * k * DT, 0, 0, 0, 0, 0])
        ff.step(r, y, u)
    assert u[0] == pytest.approx(1.2 * 3.0 * 9 * DT + 0.015 * 3.0, rel=1e-12)
    nc = NoCompensation()
    nc.step(r, y, u)
    assert np.array_equal(u, r)


def test_ff_fb_regulator_output_is_the_state_space_response(lqg):
    """The run-time ff+fb equals ff plus the controller simulated independently with numpy."""
    c = lqg.controller
    coef = np.zeros((6, 6, 4))
    coef[:, :, 0] = np.eye(6)
    comp = FeedforwardFeedback(coef, DT, c.A, c.B, c.C)
    rng = np.random.default_rng(0)
    x = np.zeros(c.n_states)
    u = np.zeros(6)
    for _ in range(50):
        r, y = rng.normal(size=6), rng.normal(size=6)
        comp.step(r, y, u)
        ufb = c.C @ x
        x = c.A @ x + c.B @ (y - r)
        assert np.abs(u - (r + ufb)).max() < 1e-14 * np.abs(r + ufb).max()  # measured 2.5e-15


def test_output_sensitivity_of_a_static_loop_is_closed_form(plant):
    """With a static controller u = -k e on a plant with DC gain G0, S(0) = (I + k G0)^-1 (second method)."""
    k = 0.5
    ctrl = StateSpace(np.zeros((1, 1)), np.zeros((1, 6)), np.zeros((6, 1)), -k * np.eye(6), DT)
    S = design.output_sensitivity(plant, ctrl, [0.0])[0]
    G0 = plant.freqresp([0.0])[0]
    assert np.allclose(S, np.linalg.inv(np.eye(6) + k * G0), rtol=0, atol=1e-14)  # measured 0


def test_thesis_lqg_barely_changes_the_low_frequency_sensitivity(plant, lqg):
    """With the parameters of Section 6.4.6 the regulator is gentle: |S_ux| within 5 % of 1 up to 20 Hz (the thesis
    saw no tracking gain from it either, Table 7.3); a smaller Kalman ratio q makes it act (|S_ux(1 Hz)| < 0.9)."""
    f = [0.5, 1, 2, 5, 10, 20]
    S = np.abs(design.output_sensitivity(plant, lqg.controller, f)[:, 0, 0])
    assert np.all(np.abs(S - 1) < 0.05)   # the physical statement; measured 0.015
    strong = design.design_lqg(plant, design.LQGParameters(q=0.01))
    assert np.abs(design.output_sensitivity(plant, strong.controller, [1.0])[0, 0, 0]) < 0.9   # measured 0.815
