"""H-infinity mixed sensitivity, robustness figures and perturbed plants (marths.control.robust).

The truths are independent of the module: python-control's own ``feedback``/``poles`` and ``frequency_response``,
scipy's Tustin ``cont2discrete``, and closed forms (a first-order actuator with a delay, the DC gain of a perturbed
plant).
"""

import warnings

import control
import numpy as np
import pytest
from scipy import signal

from marths.control import robust
from marths.errors import DesignError
from marths.lti import StateSpace

warnings.filterwarnings("ignore", category=FutureWarning)

DT = 1e-3


def first_order_actuator(f_hz=10.0, delay=2, gain=1.0, dt=DT) -> StateSpace:
    """ZOH discretization of gain/(tau s + 1), tau = 1/(2 pi f), with ``delay`` more samples at its input (SISO)."""
    a = np.exp(-2 * np.pi * f_hz * dt)
    n = 1 + delay
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    A[0, 0] = a
    if delay:
        A[0, n - 1] = gain * (1 - a)   # x+ = a x + g (1 - a) w_d
        B[1, 0] = 1.0                  # w_1+ = u, w_(k+1)+ = w_k
        for k in range(1, delay):
            A[k + 1, k] = 1.0
    else:
        B[0, 0] = gain * (1 - a)
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    return StateSpace(A, B, C, np.zeros((1, 1)), dt)


def coupled_plant(n=3, seed=1, dt=DT) -> StateSpace:
    """J^-1 diag(first-order actuators, 1 sample of delay) J: a square MIMO plant with coupling."""
    rng = np.random.default_rng(seed)
    blocks = [first_order_actuator(f, 1, 1.0, dt) for f in np.linspace(8.0, 14.0, n)]
    from scipy import linalg

    A = linalg.block_diag(*[b.A for b in blocks])
    Bq = linalg.block_diag(*[b.B for b in blocks])
    Cq = linalg.block_diag(*[b.C for b in blocks])
    J = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    return StateSpace(A, Bq @ J, np.linalg.inv(J) @ Cq, np.zeros((n, n)), dt), J


def ct_ss(sys, dt=DT):
    return control.ss(sys.A, sys.B, sys.C, sys.D, dt)


def ct_loop_poles(P, K):
    """Poles of the loop u = K y (this module's sign, r = 0) by python-control: feedback(P, K, sign=+1)."""
    return control.feedback(ct_ss(P), ct_ss(K), sign=+1).poles()


def ct_sensitivity(P, K, f_hz):
    """S = (I - P K)^-1 by python-control: feedback(I, P K, sign=+1), its frequency response (nf, n, n)."""
    n = P.C.shape[0]
    L = ct_ss(P) * ct_ss(K)
    S = control.feedback(control.ss([], [], [], np.eye(n), DT), L, sign=+1)
    resp = control.frequency_response(S, 2 * np.pi * np.asarray(f_hz), squeeze=False)
    return np.moveaxis(np.asarray(resp.complex), -1, 0)


# ------------------------------------------------------------------------------------------------------- bilinear
def test_bilinear_transforms_match_scipy_and_invert():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((4, 4)) - 3 * np.eye(4)
    B, C, D = rng.standard_normal((4, 2)), rng.standard_normal((2, 4)), rng.standard_normal((2, 2))
    ref = signal.cont2discrete((A, B, C, D), DT, method="bilinear")[:4]
    mine = robust.bilinear_c2d(A, B, C, D, DT)
    z = np.exp(1j * np.array([0.01, 0.3, 1.0, 3.0]))
    assert np.allclose(robust._freqresp(*mine, z), robust._freqresp(*ref, z), atol=1e-12)
    back = robust.bilinear_d2c(*mine, DT)
    s = 1j * np.array([0.1, 10.0, 1e3, 1e4])
    assert np.allclose(robust._freqresp(*back, s), robust._freqresp(A, B, C, D, s), atol=1e-10)
    f = np.array([1.0, 100.0, 400.0])   # the discrete response at f is the continuous one at the warped frequency
    assert np.allclose(robust._freqresp(*mine, np.exp(2j * np.pi * f * DT)),
                       robust._freqresp(A, B, C, D, 1j * robust.warped_frequency(f, DT)), atol=1e-10)


# ---------------------------------------------------------------------------------------------- SISO H-infinity
@pytest.fixture(scope="module")
def siso():
    P = first_order_actuator(10.0, 2)
    h = robust.hinf_mixed_sensitivity(P, w1_dc_gain=100.0, w1_crossover_hz=2.0, w2=0.1, w3_crossover_hz=40.0)
    return P, h


def test_siso_hinf_gamma_and_closed_loop_stability(siso):
    P, h = siso
    assert h.gamma_opt <= 1.0 and h.gamma <= 1.05 * 1.0
    assert h.gamma == pytest.approx(1.05 * h.gamma_opt, rel=0.02)
    # python-control's verdict on the same loop
    poles = ct_loop_poles(P, h.controller)
    assert np.max(np.abs(poles)) < 1.0
    assert np.max(np.abs(poles)) == pytest.approx(h.spectral_radius, abs=1e-6)
    # strictly proper: runs in FeedforwardFeedback
    assert not np.any(h.controller.D)
    # the implemented discrete loop meets the continuous design's bound (Tustin preserves the H-infinity norm)
    assert h.gamma_achieved <= h.gamma * (1 + 1e-3)
    # integral-like action: |S| at 0.05 Hz below gamma / |W1|, which is ~ gamma / 100 there
    S = ct_sensitivity(P, h.controller, [0.05])
    assert abs(S[0, 0, 0]) <= h.sensitivity_bound([0.05])[0, 0] * (1 + 1e-6)
    assert abs(S[0, 0, 0]) < 0.05


def test_siso_hinfsyn_solver_finds_the_same_optimum(siso):
    P, h = siso
    h2 = robust.hinf_mixed_sensitivity(P, w1_dc_gain=100.0, w1_crossover_hz=2.0, w2=0.1, w3_crossover_hz=40.0,
                                       solver="hinfsyn")
    assert h2.gamma_opt == pytest.approx(h.gamma_opt, rel=1e-2)
    assert np.max(np.abs(ct_loop_poles(P, h2.controller))) < 1.0


def test_weights_that_cannot_be_met_still_give_a_controller_or_a_design_error():
    P = first_order_actuator(10.0, 2)
    with pytest.raises(DesignError):
        robust.hinf_mixed_sensitivity(P, w1_crossover_hz=600.0)       # above Nyquist
    h = robust.hinf_mixed_sensitivity(P, w1_crossover_hz=60.0, w3_crossover_hz=20.0)  # conflicting: gamma > 1
    assert h.gamma_opt > 1.0 and h.stable


# ------------------------------------------------------------------------------------------ compare_robustness
def test_compare_robustness_agrees_with_python_control_siso(siso):
    P, h = siso
    f = np.logspace(-1, np.log10(450.0), 200)
    Kp = (np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.array([[-0.5]]))   # proportional, stable
    Kbad = (np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.array([[-30.0]]))  # gain 30, 3 delays
    Kint = (np.eye(1), np.array([[1.0]]), np.array([[-0.02]]), np.zeros((1, 1)))     # integrator, u = -0.02 sum e
    ctr = {"hinf": h.controller, "p": Kp, "bad": Kbad, "int": Kint}
    res = robust.compare_robustness(P, ctr, [], f)
    for name, K in ctr.items():
        Kss = K if isinstance(K, StateSpace) else StateSpace(*K, DT)
        ref_stable = bool(np.max(np.abs(ct_loop_poles(P, Kss))) < 1.0)
        assert res[name]["stable"] == ref_stable, name
        S = np.abs(ct_sensitivity(P, Kss, f)[:, 0, 0])
        assert res[name]["peak_S"] == pytest.approx(S.max(), rel=1e-9), name
        assert res[name]["peak_T"] == pytest.approx(np.abs(1 - ct_sensitivity(P, Kss, f)[:, 0, 0]).max(), rel=1e-9)
        assert res[name]["modulus_margin"] == pytest.approx(1 / S.max())
    assert res["p"]["stable"] and not res["bad"]["stable"] and res["int"]["stable"]
    # SISO balanced disk margin: 2 / max |S - T| = 2 / max |2 S - 1|
    S = ct_sensitivity(P, h.controller, f)[:, 0, 0]
    assert res["hinf"]["disk_margin"] == pytest.approx(2 / np.abs(2 * S - 1).max(), rel=1e-9)


def test_compare_robustness_agrees_with_python_control_mimo():
    P, J = coupled_plant(3)
    f = np.logspace(-1, np.log10(450.0), 120)
    Ki = (np.eye(3), 0.05 * np.eye(3), -np.eye(3), np.zeros((3, 3)))  # a decentralized integrator on the DOFs
    rng = np.random.default_rng(3)
    pert = [robust.perturb_plant(P, rng, 0.3, (0, 4), 0.2, jacobian=J) for _ in range(6)]
    res = robust.compare_robustness(P, {"i": Ki}, pert, f, scale=np.ones(3))["i"]
    Kss = StateSpace(*Ki, DT)
    assert res["stable"] == bool(np.max(np.abs(ct_loop_poles(P, Kss))) < 1.0)
    S = ct_sensitivity(P, Kss, f)
    assert res["peak_S"] == pytest.approx(np.linalg.svd(S, compute_uv=False)[:, 0].max(), rel=1e-9)
    for p, r in zip(pert, res["perturbed"]):
        assert r["stable"] == bool(np.max(np.abs(ct_loop_poles(p.plant, Kss))) < 1.0)
        Sp = ct_sensitivity(p.plant, Kss, f)
        assert r["peak_S"] == pytest.approx(np.linalg.svd(Sp, compute_uv=False)[:, 0].max(), rel=1e-9)
    assert res["perturbed_stable_fraction"] == pytest.approx(np.mean([r["stable"] for r in res["perturbed"]]))


def test_condensed_dof_gets_no_feedback():
    P, _ = coupled_plant(3)
    h = robust.hinf_mixed_sensitivity(P, keep=[0, 2], w1_crossover_hz=2.0)
    assert np.allclose(h.controller.B[:, 1], 0) and np.allclose(h.controller.C[1], 0)
    assert np.max(np.abs(ct_loop_poles(P, h.controller))) < 1.0


# ------------------------------------------------------------------------------------------ perturbed plants
def test_perturbed_plant_dc_gain_is_the_stated_gain():
    P, J = coupled_plant(3, seed=2)
    rng = np.random.default_rng(7)
    p = robust.perturb_plant(P, rng, gain_sigma=0.2, delay_samples=(2, 2), pole_sigma=0.1, jacobian=J)
    assert p.delay_samples == 2 and p.pole_scale != 1.0
    Gam = np.linalg.inv(J) @ np.diag(p.gains) @ J
    assert np.allclose(p.input_gain, Gam)
    G0 = P.freqresp([0.0])[0].real
    assert np.allclose(p.plant.freqresp([0.0])[0].real, G0 @ Gam, rtol=1e-9, atol=1e-12)
    # the same draw again from the same seed
    q = robust.perturb_plant(P, np.random.default_rng(7), 0.2, (2, 2), 0.1, jacobian=J)
    assert np.allclose(q.gains, p.gains) and q.pole_scale == p.pole_scale


def test_perturbation_delay_and_pole_scaling_closed_forms():
    P = first_order_actuator(10.0, 0, gain=1.0)
    a = P.A[0, 0]
    p = robust.perturb_plant(P, np.random.default_rng(0), gain_sigma=0.0, delay_samples=3, pole_sigma=0.0)
    f = np.array([1.0, 20.0, 100.0])
    assert np.allclose(p.plant.freqresp(f)[:, 0, 0], np.exp(-2j * np.pi * f * DT * 3) * P.freqresp(f)[:, 0, 0])
    # poles scaled by c: the first-order pole a = exp(-w dt) becomes a^c, the DC gain stays 1
    p = robust.perturb_plant(P, np.random.default_rng(1), gain_sigma=0.0, delay_samples=0, pole_sigma=0.3)
    c = p.pole_scale
    assert np.allclose(p.plant.A, [[a**c]])
    z = np.exp(2j * np.pi * f * DT)
    assert np.allclose(p.plant.freqresp(f)[:, 0, 0], (1 - a**c) / (z - a**c))
    # with two samples of delay the delay stays, the first-order part alone is scaled: z^-2 (1 - a^c)/(z - a^c)
    P2 = first_order_actuator(10.0, 2)
    p = robust.perturb_plant(P2, np.random.default_rng(1), gain_sigma=0.0, delay_samples=0, pole_sigma=0.3)
    assert p.pole_scale == c
    assert np.allclose(p.plant.freqresp(f)[:, 0, 0], (1 - a**c) / (z - a**c) / z**2)


# --------------------------------------------------------------------------------------------- Chapter 7 plant
@pytest.fixture(scope="module")
def chapter7():
    from marths.plant.design_model import design_model
    from marths.control import design
    from marths.procedures import hybrid_test

    b = hybrid_test.build(None)
    dt = b.config["loop"]["dt"]
    P = design.setup_plant(b.setup, design_model(b.plant), dt)
    return b, P, robust.hinf_mixed_sensitivity(P, dofs=b.setup.dofs)


def test_chapter7_hinf_is_stable_and_meets_the_weights(chapter7):
    b, P, h = chapter7
    assert h.order <= 30 < h.full_order                      # reduced by balanced truncation
    poles = ct_loop_poles(P, h.controller)
    assert np.max(np.abs(poles)) < 1.0
    assert np.max(np.abs(poles)) == pytest.approx(h.spectral_radius, abs=1e-6)
    # |S| <= gamma / |W1| at every frequency (scaled DOFs, S from python-control); the reduced controller within
    # the reduction tolerance
    f = np.logspace(-2, np.log10(490.0), 150)
    S = ct_sensitivity(P, h.controller, f)
    d = h.scale
    Ss = S / d[None, :, None] * d[None, None, :]
    sig = np.linalg.svd(Ss, compute_uv=False)[:, 0]
    bound = h.sensitivity_bound(f)[:, 0]                      # the same W1 on every DOF
    assert np.all(sig <= bound * 1.05 * (1 + 1e-6))
    assert h.gamma_achieved <= 1.05 * h.gamma
    assert sig.max() == pytest.approx(h.peak_S, rel=0.02)


def test_hinf_feedback_compensator_runs_the_designed_controller():
    P, _ = coupled_plant(3)
    coef = np.zeros((3, 3, 4))
    coef[:, :, 0] = np.eye(3)    # u_ff = r
    comp, h = robust.hinf_feedback_compensator(coef, P, P.dt, w1_crossover_hz=2.0, return_design=True)
    assert comp.name == "ff+fb" and h.keep == [0, 1, 2] and np.allclose(comp.A, h.controller.A)
    # u = r + K(z)(y - r): compare with python-control's simulation of the controller
    rng = np.random.default_rng(0)
    n = 40
    r = 0.1 * rng.standard_normal((n, 3))
    y = r + 0.01 * rng.standard_normal((n, 3))
    comp.reset()
    u = np.zeros(3)
    out = np.zeros((n, 3))
    for k in range(n):
        comp.step(r[k], y[k], u)
        out[k] = u
    sim = control.forced_response(ct_ss(h.controller), U=(y - r).T).outputs.T
    assert np.allclose(out, r + sim, atol=1e-10)
    # a DOF without feedforward is taken as condensed: no feedback either
    coef[1, 1, 0] = 0.0
    comp = robust.hinf_feedback_compensator(coef, P, P.dt, w1_crossover_hz=2.0)
    assert np.allclose(comp.B[:, 1], 0) and np.allclose(comp.C[1], 0)


def test_ff_hinf_is_a_registered_compensator():
    # the Chapter 7 test with the feedforward plus the H-infinity feedback designed on the plant model
    # (compensation.mode = "ff+hinf"); measured: gamma 0.71, NPAE 0.50 % over 10 s against ff's 0.52 %
    from marths.config import load_config
    from marths.procedures.hybrid_test import run

    res = run(load_config(None, {"compensation": {"mode": "ff+hinf"}, "record": {"duration": 3.0}}), write=False)
    assert not res.aborted and res.design["mode"] == "ff+hinf"
    assert res.design["hinf_gamma"] < 1.0 and res.design["hinf_spectral_radius"] < 1.0
    assert res.metrics["ux"]["npae_pct"] < 1.0
