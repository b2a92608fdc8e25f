"""LTIPlant against independent truths: scipy.signal (cont2discrete + dlsim, lsim), scipy.integrate.solve_ivp,
closed loops formed by hand, and the benchmark numbers of src/marths/data/benchmarks/README.md.

Bounds are a small multiple of what was measured (the measured figure is in the comment)."""

from __future__ import annotations

import json
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import integrate, io, signal

from marths.blocks import Signals
from marths.errors import ConfigError
from marths.plant.lti import LTI_PLANT_KEYS, LTIModel, LTIPlant, Specimen, lti_plant_factory
from marths.plant.model_files import load_model
from marths.substructure import laws

TWO_PI = 2.0 * np.pi

# vRTHS benchmark (Silva et al. 2020): nominal G_P, specimen inside; SI units (m, N)
GP_NUM = [2.18384863e13]
GP_DEN = [29.13, 12590.60145864, 8421777.184035512, 2328489794.427235, 543546586564.9324, 21675605752000]
M_E, K_E = 29.13, 1190e3
C_E = 2 * 0.0097 * np.sqrt(M_E * K_E)


def marths_zpk():
    """The maRTHS benchmark's 2x2 control plant (README section 5), roots in rad/s."""
    pf = complex(-50, 63) * TWO_PI
    z1 = [-120 * TWO_PI, -90 * TWO_PI]
    p1 = [pf, pf.conjugate(), -2.65 * TWO_PI, -40 * TWO_PI]
    p2 = [pf, pf.conjugate(), -3.5 * TWO_PI, -18.5 * TWO_PI]
    zeros = [[z1, [-3 * TWO_PI]], [z1, [-5 * TWO_PI]]]
    poles = [[p1, p2], [p1, p2]]
    gain = [[2165.2, 4.5394e6], [349.95, 1.9238e7]]
    return zeros, poles, gain


def run(plant, q):
    """Readings after each step: (N, n) arrays of lvdt and load_cells."""
    q = np.atleast_2d(np.asarray(q, float).T).T if np.ndim(q) == 1 else np.asarray(q, float)
    plant.reset()
    x = np.empty((q.shape[0], plant.lvdt.size))
    f = np.empty((q.shape[0], plant.load_cells.size))
    for k in range(q.shape[0]):
        plant.step(np.ascontiguousarray(q[k]))
        x[k] = plant.lvdt
        f[k] = plant.load_cells
    return x, f


def ctx_for(n, dt, units="mm"):
    acts = Signals.numbered("a", n, units)
    setup = SimpleNamespace(actuators=acts, sensor_channels=Signals.numbered("s", n, units),
                            load_cell_channels=Signals.numbered("lc", n, "kN"))
    return SimpleNamespace(dt=dt, setup=setup, config={"loop": {"seed": 0}})


def random_walk(n_steps, n_ch=1, seed=1, scale=0.01):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.standard_normal((n_steps, n_ch)), axis=0) * scale


SISO_NUM, SISO_DEN = [300.0, 4e4], [1.0, 30.0, 4e4]   # a zero and a lightly damped pair (32 Hz)


# ---- SISO: zoh and foh against cont2discrete + dlsim and against lsim ------------------------------------------------


def test_siso_zoh_matches_dlsim_and_lsim():
    dt, N = 1e-3, 2000
    q = random_walk(N)[:, 0]
    x, f = run(LTIPlant((SISO_NUM, SISO_DEN), dt), q)
    A, B, C, D = signal.tf2ss(SISO_NUM, SISO_DEN)
    sysd = signal.cont2discrete((A, B, C, D), dt, method="zoh")
    _, yd, _ = signal.dlsim(sysd, np.r_[q, 0.0])
    t = np.arange(N + 1) * dt
    _, yc, _ = signal.lsim((A, B, C, D), np.r_[q, q[-1]], t, interp=False)   # exact for the held input
    scale = np.max(np.abs(yd))
    # reading after step(q_k) is y(t_k+1); measured 2.2e-15 (dlsim) and 1.7e-15 (lsim)
    assert np.max(np.abs(x[:, 0] - yd[1:, 0])) / scale < 1e-14
    assert np.max(np.abs(x[:, 0] - yc[1:])) / scale < 1e-14
    assert np.all(f == 0.0)


def test_siso_foh_matches_dlsim_and_lsim():
    dt, N = 1e-3, 2000
    q = random_walk(N, seed=2)[:, 0]
    x, _ = run(LTIPlant((SISO_NUM, SISO_DEN), dt, discretization="foh"), q)
    A, B, C, D = signal.tf2ss(SISO_NUM, SISO_DEN)
    # the command ramps from q_k-1 at t_k to q_k at t_k+1: the triangle hold of the sequence u_j = q_j-1
    u = np.r_[0.0, q]
    sysd = signal.cont2discrete((A, B, C, D), dt, method="foh")
    _, yd, _ = signal.dlsim(sysd, u)
    _, yc, _ = signal.lsim((A, B, C, D), u, np.arange(N + 1) * dt, interp=True)
    scale = np.max(np.abs(yd))
    # measured 1.7e-15 (dlsim) and 1.8e-15 (lsim)
    assert np.max(np.abs(x[:, 0] - yd[1:, 0])) / scale < 1e-14
    assert np.max(np.abs(x[:, 0] - yc[1:])) / scale < 1e-14


def test_feedthrough_reading_uses_the_applied_command():
    dt, N = 1e-3, 300
    A, B, C, D = np.array([[-50.0]]), np.array([[50.0]]), np.array([[1.0]]), np.array([[0.3]])
    q = random_walk(N, seed=3)[:, 0]
    x, _ = run(LTIPlant((A, B, C, D), dt), q)
    Ad, Bd, _, _, _ = signal.cont2discrete((A, B, C, D), dt, method="zoh")
    z = np.zeros(1)
    ref = np.empty(N)
    for k in range(N):
        z = Ad @ z + Bd[:, 0] * q[k]
        ref[k] = (C @ z)[0] + D[0, 0] * q[k]      # at t_k+1 while q_k is still applied
    assert np.max(np.abs(x[:, 0] - ref)) < 1e-14  # measured 0


def test_discrete_model_must_have_the_loop_dt():
    dt, N = 1e-3, 500
    sysd = signal.cont2discrete(signal.tf2ss(SISO_NUM, SISO_DEN), dt, method="zoh")
    A, B, C, D, _ = sysd
    q = random_walk(N, seed=4)[:, 0]
    x, _ = run(LTIPlant(LTIModel.from_ss(A, B, C, D, dt=dt), dt), q)
    _, yd, _ = signal.dlsim(sysd, np.r_[q, 0.0])
    assert np.max(np.abs(x[:, 0] - yd[1:, 0])) / np.max(np.abs(yd)) < 4e-15   # measured 6.8e-16
    with pytest.raises(ConfigError, match=r"plant\.lti\.dt = 0\.002"):
        lti_plant_factory({"A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "dt": 2e-3}, ctx_for(1, dt))


# ---- MIMO: the maRTHS benchmark plant --------------------------------------------------------------------------------


def test_marths_benchmark_zpk_dc_gains_and_response():
    zeros, poles, gain = marths_zpk()
    model = LTIModel.from_zpk(zeros, poles, gain)
    assert model.n_states == 8   # one 4th-order denominator per input column
    dt = 1 / 1024
    plant = LTIPlant(model, dt)
    dc = plant.lti().dcgain()[:2]   # outputs [x1, x2, f1, f2]
    # README: H11 0.8638, H21 0.1396, H12 0.1311, H22 0.9258 (derived 0.86381, 0.13961, 0.13107, 0.92579)
    np.testing.assert_allclose(dc, [[0.8638, 0.1311], [0.1396, 0.9258]], rtol=0, atol=5e-5)
    np.testing.assert_allclose(dc, [[0.86381, 0.13107], [0.13961, 0.92579]], rtol=0, atol=5e-6)
    # response against each entry simulated on its own (scipy ZerosPolesGain + lsim, zoh), summed over inputs
    N = 1500
    q = random_walk(N, 2, seed=5, scale=0.05)
    x, _ = run(plant, q)
    t = np.arange(N + 1) * dt
    ref = np.zeros((N + 1, 2))
    for i in range(2):
        for j in range(2):
            sys_ij = signal.ZerosPolesGain(zeros[i][j], poles[i][j], gain[i][j])
            _, y, _ = signal.lsim(sys_ij, np.r_[q[:, j], q[-1, j]], t, interp=False)
            ref[:, i] += y
    err = np.max(np.abs(x - ref[1:])) / np.max(np.abs(ref))
    assert err < 5e-15   # measured 1.0e-15


def test_marths_stored_state_space_is_the_same_plant():
    from importlib import resources

    text = (resources.files("marths") / "data" / "benchmarks" / "marths_bmk" / "parameters.json").read_text()
    par = json.loads(text)["control_plant"]
    ss = par["stored_state_space"]
    dt = 1 / 1024
    zeros, poles, gain = marths_zpk()
    a = LTIPlant(LTIModel.from_zpk(zeros, poles, gain), dt)
    b = LTIPlant(LTIModel.from_ss(ss["A"], ss["B"], ss["C"], ss["D"]), dt)
    q = random_walk(800, 2, seed=6, scale=0.05)
    xa, _ = run(a, q)
    xb, _ = run(b, q)
    assert np.max(np.abs(xa - xb)) / np.max(np.abs(xa)) < 4e-14   # measured 8.5e-15


# ---- vRTHS G_P: DC gain and the force computed from the state --------------------------------------------------------


def test_vrths_gp_dc_gain_and_specimen_force():
    dt = 1 / 4096
    plant = LTIPlant((GP_NUM, GP_DEN), dt, specimen=Specimen(stiffness=K_E, damping=C_E, mass=M_E))
    dc = plant.lti().dcgain()
    assert abs(dc[0, 0] - 1.0075) < 5e-5          # README: DC gain ~ 1.0075 (1.00751446)
    assert abs(dc[1, 0] - 1.0075 * K_E) < 5e-5 * K_E
    N = 2000
    t = np.arange(N + 1) * dt
    q = 1e-3 * np.sin(TWO_PI * 5.0 * t[:-1]) + random_walk(N, seed=7, scale=1e-5)[:, 0]
    x, f = run(plant, q)
    _, yx, _ = signal.lsim((GP_NUM, GP_DEN), np.r_[q, q[-1]], t, interp=False)
    # the specimen's force transfer function G_P (m s^2 + c s + k): still strictly proper (relative degree 3)
    fnum = np.polymul(GP_NUM, [M_E, C_E, K_E])
    _, yf, _ = signal.lsim((fnum, GP_DEN), np.r_[q, q[-1]], t, interp=False)
    assert np.max(np.abs(x[:, 0] - yx[1:])) / np.max(np.abs(yx)) < 1e-14   # measured 1.8e-15
    assert np.max(np.abs(f[:, 0] - yf[1:])) / np.max(np.abs(yf)) < 1e-14   # measured 1.6e-15


def test_form_a_refuses_damping_and_mass_without_the_relative_degree():
    dt = 1e-3
    first_order = ([100.0], [1.0, 100.0])            # C B != 0
    with pytest.raises(ConfigError, match="specimen_damping.*C·B"):
        LTIPlant(first_order, dt, specimen=Specimen(stiffness=1.0, damping=0.1))
    second_order = ([1e4], [1.0, 140.0, 1e4])         # C B = 0, C A B != 0
    LTIPlant(second_order, dt, specimen=Specimen(stiffness=1.0, damping=0.1))   # damping is fine
    with pytest.raises(ConfigError, match="specimen_mass.*C·A·B"):
        LTIPlant(second_order, dt, specimen=Specimen(mass=0.1))
    with pytest.raises(ConfigError, match=r"plant\.lti\.specimen_mass"):
        lti_plant_factory({"num": [1e4], "den": [1.0, 140.0, 1e4], "specimen_mass": 0.1}, ctx_for(1, dt))
    # a discrete model has no velocity
    A, B, C, D, _ = signal.cont2discrete(signal.tf2ss(*second_order), dt)
    with pytest.raises(ConfigError, match="specimen_damping.*continuous"):
        LTIPlant(LTIModel.from_ss(A, B, C, D, dt), dt, specimen=Specimen(damping=0.1))


# ---- SISO model on n actuators ---------------------------------------------------------------------------------------


def test_siso_model_applies_to_each_actuator():
    dt, N = 1e-3, 400
    q = random_walk(N, 3, seed=8)
    plant = LTIPlant((SISO_NUM, SISO_DEN), dt, actuators=Signals.numbered("a", 3),
                     specimen=Specimen(stiffness=[1.0, 2.0, 3.0]))
    x, f = run(plant, q)
    single = LTIPlant((SISO_NUM, SISO_DEN), dt)
    for j in range(3):
        xj, _ = run(single, q[:, j])
        assert np.max(np.abs(x[:, j] - xj[:, 0])) < 1e-13   # measured 0
        assert np.max(np.abs(f[:, j] - (j + 1) * xj[:, 0])) < 2e-15   # measured 2.2e-16


def test_sizes_refused_naming_the_key():
    ctx = ctx_for(2, 1e-3)
    opts = {"A": [[-1.0, 0, 0], [0, -2.0, 0], [0, 0, -3.0]], "B": np.eye(3).tolist(), "C": np.eye(3)[:2].tolist()}
    with pytest.raises(ConfigError, match=r"^plant\.lti\.B has 3 columns, the setup has 2 actuators"):
        lti_plant_factory(opts, ctx)
    opts = {"A": [[-1.0, 0], [0, -2.0]], "B": np.eye(2).tolist(), "C": np.ones((3, 2)).tolist()}
    with pytest.raises(ConfigError, match=r"^plant\.lti\.C has 3 rows, the setup has 2 actuators"):
        lti_plant_factory(opts, ctx)
    with pytest.raises(ConfigError, match=r"plant\.lti\.specimen_stiffness has 3 entries, the setup has 2"):
        lti_plant_factory({"num": [1.0], "den": [1.0, 1.0], "specimen_stiffness": [1, 2, 3]}, ctx)
    with pytest.raises(ConfigError, match=r"plant\.lti\.num has 3 columns \(inputs\), the setup has 2 actuators"):
        lti_plant_factory({"num": [[[1.0], [1.0], [1.0]]] * 2, "den": [1.0, 1.0]}, ctx)
    with pytest.raises(ConfigError, match=r"plant\.lti: give one model"):
        lti_plant_factory({"num": [1.0], "den": [1.0, 1.0], "A": [[1.0]], "B": [[1.0]], "C": [[1.0]]}, ctx)
    with pytest.raises(ConfigError, match=r"plant\.lti\.den must be set"):
        lti_plant_factory({"num": [1.0]}, ctx)
    with pytest.raises(ConfigError, match=r"unknown key 'plant\.lti\.bogus'"):
        lti_plant_factory({"num": [1.0], "den": [1.0, 1.0], "bogus": 1}, ctx)
    with pytest.raises(ConfigError, match="conjugate pairs"):
        lti_plant_factory({"zeros": [], "poles": ["-1+2j", -3.0], "gain": 1.0}, ctx)


# ---- control-structure interaction: force input, closed loop by hand -------------------------------------------------

MA, MS, KS, CS, KP, TAU = 1e-4, 2e-4, 1.0, 0.05, 20.0, 1e-3   # mm, kN, s


def servo_model():
    """A force servo (first-order lag tau on kp (q - x)) driving a piston of mass ma; inputs [q, f], output x."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / MA], [-KP / TAU, 0.0, -1.0 / TAU]])
    B = np.array([[0.0, 0.0], [0.0, -1.0 / MA], [KP / TAU, 0.0]])
    C = np.array([[1.0, 0.0, 0.0]])
    return A, B, C, np.zeros((1, 2))


def hand_closed_loop():
    """(ma + m) x'' = Fa - k x - c x'; f = k x + c x' + m x''."""
    M = MA + MS
    A = np.array([[0.0, 1.0, 0.0], [-KS / M, -CS / M, 1.0 / M], [-KP / TAU, 0.0, -1.0 / TAU]])
    B = np.array([[0.0], [0.0], [KP / TAU]])
    C = np.array([[1.0, 0.0, 0.0], [KS - MS * KS / M, CS - MS * CS / M, MS / M]])
    return A, B, C, np.zeros((2, 1))


@pytest.mark.parametrize("method", ["zoh", "foh"])
def test_force_input_linear_specimen_is_the_exact_closed_loop(method):
    dt, N = 1e-3, 1500
    plant = LTIPlant(servo_model(), dt, force_input=True, discretization=method,
                     specimen=Specimen(stiffness=KS, damping=CS, mass=MS))
    t = np.arange(N + 1) * dt
    q = np.sin(TWO_PI * 3.0 * t[:-1]) + random_walk(N, seed=9, scale=0.02)[:, 0]
    x, f = run(plant, q)
    if method == "zoh":
        _, y, _ = signal.lsim(hand_closed_loop(), np.r_[q, q[-1]], t, interp=False)
    else:
        _, y, _ = signal.lsim(hand_closed_loop(), np.r_[0.0, q], t, interp=True)
    y = y[1:]
    # measured 1.0e-15 / 7e-16 (x) and 4.3e-15 / 3.0e-15 (f), zoh / foh
    assert np.max(np.abs(x[:, 0] - y[:, 0])) / np.max(np.abs(y[:, 0])) < 5e-15
    assert np.max(np.abs(f[:, 0] - y[:, 1])) / np.max(np.abs(y[:, 1])) < 2.5e-14
    # lti(): q -> [x; f], its output at k is the reading after step(q_k-1)
    _, ylti = __import__("control").forced_response(plant.lti(), U=np.r_[q, 0.0])
    assert np.max(np.abs(ylti[0, 1:] - x[:, 0])) < 4e-15 * np.max(np.abs(x))
    assert np.max(np.abs(ylti[1, 1:] - f[:, 0])) < 2e-14 * np.max(np.abs(f))


def test_force_input_siso_model_on_two_actuators_with_a_coupled_specimen():
    dt, N = 1e-3, 600
    A, B, C, D = servo_model()
    # the same actuators written by hand as one MIMO model with inputs [q1, q2, f1, f2]
    Z = np.zeros_like(A)
    Am = np.block([[A, Z], [Z, A]])
    Bm = np.zeros((6, 4))
    Bm[:3, 0], Bm[3:, 1], Bm[:3, 2], Bm[3:, 3] = B[:, 0], B[:, 0], B[:, 1], B[:, 1]
    Cm = np.zeros((2, 6))
    Cm[0, :3], Cm[1, 3:] = C[0], C[0]
    K = np.array([[1.5, -0.5], [-0.5, 1.0]])
    spec = Specimen(stiffness=K, damping=[CS, 2 * CS], mass=MS)
    two = LTIPlant((A, B, C, D), dt, actuators=Signals.numbered("a", 2), force_input=True, specimen=spec)
    mimo = LTIPlant((Am, Bm, Cm, np.zeros((2, 4))), dt, force_input=True, specimen=spec)
    q = random_walk(N, 2, seed=15)
    xa, fa = run(two, q)
    xb, fb = run(mimo, q)
    assert np.max(np.abs(xa - xb)) < 1e-13 * np.max(np.abs(xb))   # measured 0
    assert np.max(np.abs(fa - fb)) < 1e-13 * np.max(np.abs(fb))
    q = np.column_stack([np.zeros(N), np.sin(TWO_PI * np.arange(N) * dt)])   # actuator 2 only, slowly
    _, f1 = run(two, q)
    # actuator 1 (held near 0 by its servo) feels K12 x2 = -0.5 x2 through the specimen (measured ratio 0.40)
    assert 0.3 < np.max(np.abs(f1[:, 0])) / np.max(np.abs(f1[:, 1])) < 0.55


def test_force_input_refuses_mass_when_the_force_enters_the_velocity():
    # a first-order servo x' = (q - x)/tau - f/kh: C B_q != 0 and C B_f != 0
    A, B, C = np.array([[-1 / TAU]]), np.array([[1 / TAU, -1.0]]), np.array([[1.0]])
    LTIPlant((A, B, C, np.zeros((1, 2))), 1e-3, force_input=True, specimen=Specimen(stiffness=KS))   # fine
    with pytest.raises(ConfigError, match="specimen_damping.*C·B"):
        LTIPlant((A, B, C, np.zeros((1, 2))), 1e-3, force_input=True, specimen=Specimen(damping=CS))
    # relative degree 3 from q but 1 from f: the mass's force would need f'
    A3 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1e6, -3e4, -300.0]])
    B3 = np.array([[0.0, -0.01], [0.0, 0.0], [1e6, 0.0]])
    with pytest.raises(ConfigError, match="specimen_mass.*C·B_f"):
        LTIPlant((A3, B3, np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 2))), 1e-3, force_input=True,
                 specimen=Specimen(mass=MS))
    LTIPlant((A3, B3, np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 2))), 1e-3, force_input=True,
             specimen=Specimen(damping=CS))   # damping: C B_f f is algebraic, fine


# ---- restoring law with force input: sub-steps against solve_ivp -----------------------------------------------------

BW = dict(k=KS, fy=0.5, alpha=0.1, beta=0.5, gamma=0.5, n=1.0)


def bouc_wen_truth(q, dt, ramp=False):
    """The continuous servo + Bouc-Wen specimen (with damping and mass), the command held over each step (or, with
    ``ramp``, ramping from q_k-1 to q_k over step k, as the plant's foh)."""
    uy = BW["fy"] / BW["k"]
    M = MA + MS

    def rhs(t, s, qk, q0, t0):
        if ramp:
            qk = q0 + (qk - q0) * (t - t0) / dt
        x, v, Fa, z = s
        r = BW["alpha"] * BW["k"] * x + (1 - BW["alpha"]) * BW["k"] * uy * z
        a = (Fa - r - CS * v) / M
        zdot = v * (1.0 - abs(z) ** BW["n"] * (BW["beta"] * np.sign(v * z) + BW["gamma"])) / uy
        return [v, a, (KP * (qk - x) - Fa) / TAU, zdot]

    s = np.zeros(4)
    xs, fs = [], []
    for k, qk in enumerate(q):
        q0 = q[k - 1] if k else 0.0
        sol = integrate.solve_ivp(rhs, (k * dt, (k + 1) * dt), s, args=(qk, q0, k * dt), method="DOP853",
                                  rtol=1e-11, atol=1e-14)
        s = sol.y[:, -1]
        x, v, Fa, z = s
        r = BW["alpha"] * BW["k"] * x + (1 - BW["alpha"]) * BW["k"] * uy * z
        a = (Fa - r - CS * v) / M
        xs.append(x)
        fs.append(r + CS * v + MS * a)
    return np.array(xs), np.array(fs)


def test_force_input_bouc_wen_substeps_against_solve_ivp():
    dt, N = 1e-3, 400
    t = np.arange(N) * dt
    q = 2.0 * np.sin(TWO_PI * 2.5 * t)          # up to 2 mm = 4 u_y: well into the hysteresis
    xt, ft = bouc_wen_truth(q, dt)
    errs = {}
    for nsub in (10, 40):
        law = laws.BoucWen(BW["k"], BW["fy"], BW["alpha"], BW["beta"], BW["gamma"], BW["n"])
        plant = LTIPlant(servo_model(), dt, force_input=True, substeps=nsub,
                         specimen=Specimen(damping=CS, mass=MS, law=law))
        x, f = run(plant, q)
        errs[nsub] = (np.max(np.abs(x[:, 0] - xt)) / np.max(np.abs(xt)),
                      np.max(np.abs(f[:, 0] - ft)) / np.max(np.abs(ft)))
    # measured: 10 sub-steps 5.0e-5 (x), 4.8e-4 (f); 40 sub-steps 1.2e-5, 1.2e-4 (first order in the sub-step)
    assert errs[10][0] < 1.5e-4 and errs[10][1] < 1.5e-3
    assert errs[40][0] < 4e-5 and errs[40][1] < 4e-4
    assert 3.0 < errs[10][1] / errs[40][1] < 5.0      # the one-sub-step lag: error ~ 1 / substeps (measured 4.0)


def test_force_input_bouc_wen_foh_against_solve_ivp():
    dt, N = 1e-3, 400
    q = 2.0 * np.sin(TWO_PI * 2.5 * np.arange(N) * dt)
    xt, ft = bouc_wen_truth(q, dt, ramp=True)
    law = laws.BoucWen(BW["k"], BW["fy"], BW["alpha"], BW["beta"], BW["gamma"], BW["n"])
    plant = LTIPlant(servo_model(), dt, force_input=True, discretization="foh",
                     specimen=Specimen(damping=CS, mass=MS, law=law))
    x, f = run(plant, q)
    # measured 5.0e-5 (x), 4.8e-4 (f) with 10 sub-steps, as for the zoh
    assert np.max(np.abs(x[:, 0] - xt)) / np.max(np.abs(xt)) < 1.5e-4
    assert np.max(np.abs(f[:, 0] - ft)) / np.max(np.abs(ft)) < 1.5e-3
    lin = plant.lti()   # the linearization at the initial stiffness k0 = k
    ref = LTIPlant(servo_model(), dt, force_input=True, discretization="foh",
                   specimen=Specimen(stiffness=BW["k"], damping=CS, mass=MS)).lti()
    assert np.allclose(lin.A, ref.A, rtol=0, atol=1e-14) and np.allclose(lin.C, ref.C, rtol=0, atol=1e-12)


def test_form_a_law_is_applied_to_the_exact_displacement():
    dt, N = 1 / 4096, 1200
    t = np.arange(N + 1) * dt
    q = 4e-3 * np.sin(TWO_PI * 8.0 * t[:-1])
    law = laws.Bilinear(K_E, 2000.0, 0.05)
    plant = LTIPlant((GP_NUM, GP_DEN), dt, specimen=Specimen(damping=C_E, mass=M_E, law=law))
    x, f = run(plant, q)
    u = np.r_[q, q[-1]]
    _, y0, _ = signal.lsim((GP_NUM, GP_DEN), u, t, interp=False)
    _, y1, _ = signal.lsim((np.polymul(GP_NUM, [1, 0]), GP_DEN), u, t, interp=False)
    _, y2, _ = signal.lsim((np.polymul(GP_NUM, [1, 0, 0]), GP_DEN), u, t, interp=False)
    ref_law = laws.Bilinear(K_E, 2000.0, 0.05)
    ref = np.empty(N)
    for k in range(N):
        r, _ = ref_law.force(np.array([y0[k + 1]]))
        ref_law.commit()
        ref[k] = r[0] + C_E * y1[k + 1] + M_E * y2[k + 1]
    assert np.max(np.abs(ref_law.up_c)) > 1e-4                # it yielded (plastic deformation 8.4e-4 m)
    # measured 1.8e-15 (relative to the peak force)
    assert np.max(np.abs(f[:, 0] - ref)) / np.max(np.abs(ref)) < 1e-14


# ---- loaders ---------------------------------------------------------------------------------------------------------


def test_loaders_give_the_inline_system(tmp_path):
    dt = 1 / 1024
    zeros, poles, gain = marths_zpk()
    inline = LTIPlant(LTIModel.from_zpk(zeros, poles, gain), dt)
    q = random_walk(300, 2, seed=10, scale=0.05)
    x_ref, _ = run(inline, q)
    sys = inline.model
    strs = [[[str(complex(r)) for r in e] for e in row] for row in poles]
    files = {}
    files["zpk.json"] = json.dumps({"zeros": zeros, "poles": strs, "gain": gain, "description": "maRTHS"})
    files["ss.json"] = json.dumps({"A": sys.A.tolist(), "B": sys.B.tolist(), "C": sys.C.tolist()})
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    np.savez(tmp_path / "ss.npz", A=sys.A, B=sys.B, C=sys.C, D=sys.D)
    io.savemat(tmp_path / "ss.mat", {"A": sys.A, "B": sys.B, "C": sys.C, "D": sys.D})
    for name in ("zpk.json", "ss.json", "ss.npz", "ss.mat"):
        x, _ = run(LTIPlant(load_model(tmp_path / name), dt), q)
        assert np.max(np.abs(x - x_ref)) / np.max(np.abs(x_ref)) < 3e-14, name   # measured 0 (same realization)
    # num/den: JSON, NPZ (3-D, padded with leading zeros), MAT cell arrays as tfdata writes them
    dts = 1 / 4096
    siso = LTIPlant((GP_NUM, GP_DEN), dts)
    qs = random_walk(300, seed=11, scale=1e-4)
    xs_ref, _ = run(siso, qs)
    (tmp_path / "tf.json").write_text(json.dumps({"num": GP_NUM, "den": GP_DEN}))
    np.savez(tmp_path / "tf.npz", num=np.array([[[0, 0, 0, 0, 0] + GP_NUM]]), den=np.array([[GP_DEN]]))
    cell = np.empty((1, 1), dtype=object)
    cell[0, 0] = np.array([GP_NUM])
    dcell = np.empty((1, 1), dtype=object)
    dcell[0, 0] = np.array([GP_DEN])
    io.savemat(tmp_path / "tf.mat", {"num": cell, "den": dcell, "Ts": 0.0})
    io.savemat(tmp_path / "tf_plain.mat", {"num": np.array(GP_NUM), "den": np.array(GP_DEN)})
    for name in ("tf.json", "tf.npz", "tf.mat", "tf_plain.mat"):
        xs, _ = run(LTIPlant(load_model(tmp_path / name), dts), qs)
        assert np.max(np.abs(xs - xs_ref)) / np.max(np.abs(xs_ref)) < 3e-14, name   # measured 0
    # through the option table
    plant = lti_plant_factory({"file": str(tmp_path / "ss.npz")}, ctx_for(2, dt))
    x, _ = run(plant, q)
    assert np.max(np.abs(x - x_ref)) / np.max(np.abs(x_ref)) < 3e-14


def test_loader_errors_name_the_file_and_the_key(tmp_path):
    (tmp_path / "a.json").write_text(json.dumps({"A": [[-1.0]], "C": [[1.0]]}))
    with pytest.raises(ConfigError, match=r"^model file '.*a\.json': key 'B' is missing"):
        load_model(tmp_path / "a.json")
    (tmp_path / "b.json").write_text(json.dumps({"A": [[-1.0, 0.0]], "B": [[1.0]], "C": [[1.0]]}))
    with pytest.raises(ConfigError, match=r"^model file '.*b\.json': A must be square"):
        load_model(tmp_path / "b.json")
    (tmp_path / "c.json").write_text(json.dumps({"num": [1.0], "den": "abc"}))
    with pytest.raises(ConfigError, match=r"^model file '.*c\.json': den"):
        load_model(tmp_path / "c.json")
    np.savez(tmp_path / "d.npz", num=np.array([1.0]))
    with pytest.raises(ConfigError, match=r"^model file '.*d\.npz': key 'den' is missing"):
        load_model(tmp_path / "d.npz")
    io.savemat(tmp_path / "e.mat", {"foo": np.eye(2)})
    with pytest.raises(ConfigError, match=r"^model file '.*e\.mat': no model"):
        load_model(tmp_path / "e.mat")
    with pytest.raises(ConfigError, match=r"^model file '.*nope\.json' not found"):
        load_model(tmp_path / "nope.json")
    (tmp_path / "f.json").write_text(json.dumps({"num": [1.0], "den": [1.0, 2.0], "Dt": 0.1}))
    with pytest.raises(ConfigError, match=r"unknown key 'Dt'"):
        load_model(tmp_path / "f.json")
    (tmp_path / "g.json").write_text(json.dumps({"num": [1.0, 2.0, 3.0], "den": [1.0, 2.0]}))
    with pytest.raises(ConfigError, match=r"improper"):
        load_model(tmp_path / "g.json")
    # a model that does not fit the setup names the file's key
    (tmp_path / "h.json").write_text(json.dumps({"A": [[-1.0]], "B": [[1.0, 1.0, 1.0]], "C": [[1.0]]}))
    with pytest.raises(ConfigError, match=r"^model file '.*h\.json': B has 3 columns, the setup has 2 actuators"):
        lti_plant_factory({"file": str(tmp_path / "h.json")}, ctx_for(2, 1e-3))


# ---- option table, python-control objects, monitors, speed -----------------------------------------------------------


def test_option_table_builds_the_vrths_plant_with_specimen():
    dt = 1 / 4096
    opts = {"num": GP_NUM, "den": GP_DEN, "specimen_stiffness": K_E, "specimen_damping": C_E,
            "specimen_mass": M_E}
    plant = lti_plant_factory(opts, ctx_for(1, dt, "m"))
    direct = LTIPlant((GP_NUM, GP_DEN), dt, specimen=Specimen(K_E, C_E, M_E))
    q = random_walk(200, seed=12, scale=1e-4)[:, 0]
    xa, fa = run(plant, q)
    xb, fb = run(direct, q)
    assert np.array_equal(xa, xb) and np.array_equal(fa, fb)
    assert plant.actuators.units == ("m",) and plant.load_cell_channels.names == ("lc1",)
    assert set(LTI_PLANT_KEYS) >= {"num", "den", "zeros", "poles", "gain", "A", "B", "C", "D", "file", "dt",
                                   "discretization", "force_input", "specimen_mass", "specimen_damping",
                                   "specimen_stiffness", "specimen_law", "substeps"}
    # Hz roots, a bilinear law from the table
    p = lti_plant_factory({"zeros": [], "poles": [-10.0, -20.0], "gain": 4 * np.pi ** 2 * 200.0,
                           "roots_unit": "Hz", "specimen_law": "bilinear", "specimen_stiffness": 1.0,
                           "specimen_yield_force": 0.2}, ctx_for(2, 1e-3))
    assert abs(p.lti().dcgain()[0, 0] - 1.0) < 1e-12
    with pytest.raises(ConfigError, match=r"plant\.lti\.specimen_yield_force must be set"):
        lti_plant_factory({"num": [1.0], "den": [1, 1], "specimen_law": "bouc-wen", "specimen_stiffness": 1.0},
                          ctx_for(1, 1e-3))


def test_python_control_and_scipy_systems():
    import control

    dt, N = 1e-3, 300
    q = random_walk(N, seed=13)[:, 0]
    ref, _ = run(LTIPlant((SISO_NUM, SISO_DEN), dt), q)
    for sys in (control.tf(SISO_NUM, SISO_DEN), control.ss(control.tf(SISO_NUM, SISO_DEN)),
                signal.TransferFunction(SISO_NUM, SISO_DEN), signal.lti(SISO_NUM, SISO_DEN).to_zpk()):
        x, _ = run(LTIPlant(sys, dt), q)
        assert np.max(np.abs(x - ref)) / np.max(np.abs(ref)) < 1e-14, type(sys).__name__   # measured <= 1.9e-15
    sysd = control.c2d(control.tf(SISO_NUM, SISO_DEN), dt)
    x, _ = run(LTIPlant(sysd, dt), q)
    assert np.max(np.abs(x - ref)) / np.max(np.abs(ref)) < 2.5e-14   # measured 4.6e-15
    with pytest.raises(ConfigError, match="dt"):
        LTIPlant(sysd, 2 * dt)


def test_contract_monitors_and_model_force_outputs():
    dt = 1e-3
    plant = LTIPlant((SISO_NUM, SISO_DEN), dt, specimen=Specimen(stiffness=2.0))
    assert plant.lvdt is not plant.sensors
    mon = plant.monitors()
    assert set(mon) == {"true_displacement", "true_force"}
    plant.step(np.array([1.0]))
    assert mon["true_displacement"].array[0] == plant.lvdt[0] == plant.sensors[0]
    assert mon["true_force"].array[0] == plant.load_cells[0] == 2.0 * plant.lvdt[0]
    plant.reset()
    assert np.all(plant.lvdt == 0) and np.all(plant.load_cells == 0)
    full, strokes = plant.lti(), plant.design_model()   # the design uses q -> strokes only
    assert (full.noutputs, strokes.noutputs) == (2, 1)
    assert np.array_equal(strokes.C, full.C[:1]) and np.array_equal(strokes.A, full.A)
    # a model with outputs [x; f] and no specimen
    A, B, C, D = signal.tf2ss(SISO_NUM, SISO_DEN)
    both = LTIPlant((A, B, np.vstack([C, 3.0 * C]), np.zeros((2, 1))), dt)
    both.step(np.array([1.0]))
    assert both.load_cells[0] == pytest.approx(3.0 * both.lvdt[0], rel=1e-14)


def test_warnings_free_construction():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        LTIPlant((SISO_NUM, SISO_DEN), 1e-3)
        LTIModel.from_zpk(*marths_zpk())


def test_roots_in_hz_apply_to_a_model_file_too(tmp_path):
    """roots_unit = "Hz" scales the roots of a zeros/poles/gain file as it does inline ones: a pole at 10 Hz is at
    -2 pi 10 rad/s, so the DC gain of k / (s + 2 pi 10) is k / (20 pi)."""
    from marths.config import check_options
    from marths.plant.lti import LTI_PLANT_KEYS, _model_from_options

    path = tmp_path / "p.json"
    path.write_text(json.dumps({"zeros": [], "poles": [-10.0], "gain": 100.0}))
    for unit, pole in (("rad/s", -10.0), ("Hz", -2 * np.pi * 10.0)):
        opts = check_options(LTI_PLANT_KEYS, {"file": str(path), "roots_unit": unit}, "plant.lti")
        m = _model_from_options(opts, "plant.lti.")
        dc = LTIPlant(m, 1e-3).lti(strokes_only=True).dcgain()
        assert float(np.squeeze(dc)) == pytest.approx(100.0 / -pole, rel=1e-9)
