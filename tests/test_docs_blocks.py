"""docs/blocks.md is executed: every ```python block, in order, in one namespace (the page's examples cannot drift
from the code); then what its worked examples produce is checked against independent truths -- closed forms, the
reference structure solved by scipy, virtual work by finite differences."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import control
import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

DOC = Path(__file__).resolve().parents[1] / "docs" / "blocks.md"
_OPEN = re.compile(r"^(?P<indent>[ \t]*)```(?P<lang>[\w+-]*)\s*$")

# the test of docs/blocks.md section 3.1, restated here from its physical description (mm, kN, s, rad)
DT = 1e-3
M, H, ARM, K_S, K_N, ZETA, F_C = 0.019, 500.0, 500.0, 1.0, 500_000.0, 0.05, 20.0
J_ROT, L_G = M * H**2, M * H
K_TOT = K_N + K_S * ARM**2
OMEGA = math.sqrt(K_TOT / J_ROT)
C_ROT = 2 * ZETA * OMEGA * J_ROT
TAU_A = 1 / (2 * math.pi * F_C)


def fences(text: str):
    """(language, first line number of the code (1-based), code) of every fenced block, indented ones included."""
    lines = text.splitlines()
    out, i = [], 0
    while i < len(lines):
        m = _OPEN.match(lines[i])
        if not m:
            i += 1
            continue
        indent, lang = m.group("indent"), m.group("lang")
        body, j = [], i + 1
        while j < len(lines) and lines[j].strip() != "```":
            line = lines[j]
            body.append(line[len(indent):] if line.startswith(indent) else line.lstrip())
            j += 1
        if j == len(lines):
            raise AssertionError(f"{DOC.name}:{i + 1}: the ``` fence opened here is never closed")
        out.append((lang, i + 2, "\n".join(body) + "\n"))
        i = j + 1
    return out


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    """The namespace after executing every python block of the page, run in an empty folder."""
    from marths import registry

    text = DOC.read_text(encoding="utf-8")
    blocks = [(start, code) for lang, start, code in fences(text) if lang == "python"]
    work = tmp_path_factory.mktemp("blocks_md")
    ns = {"__name__": "blocks_md"}
    cwd = os.getcwd()
    os.chdir(work)
    try:
        for start, code in blocks:
            # padded so that a traceback names the line of docs/blocks.md
            exec(compile("\n" * (start - 1) + code, str(DOC), "exec"), ns)
        ns["_text"], ns["_blocks"], ns["_work"] = text, blocks, work
        yield ns
    finally:
        os.chdir(cwd)
        registry.unregister("compensator", "plead")


def test_every_python_block_runs_and_writes_nothing(doc):
    assert len(doc["_blocks"]) >= 15
    assert list(doc["_work"].iterdir()) == []          # every run of the page is write=False


def test_the_loop_ran_every_step_with_channels_sized_from_the_declarations(doc):
    res, ag = doc["res"], doc["ag"]
    n = len(ag)
    assert n == 4001 and res.steps == n and not res.aborted
    widths = {"time": 1, "ground_accel": 1, "target": 1, "command": 1, "measured": 1, "actuator_command": 1,
              "actuator_stroke": 1, "sensor_stroke": 1, "load_cell": 1, "restoring_force": 1,
              "substructure_state": 2, "servo_error": 1}
    for name, w in widths.items():
        assert res.test_data[name].shape == ((n,) if name == "time" else (n, w)), name
    assert res.channels["target"].units == ("rad",) and res.channels["restoring_force"].units == ("kN mm",)
    assert res.channels["substructure_state"].columns == ("theta", "theta_prev")


def test_the_recorded_command_is_the_compensators_law(doc):
    """u = L(z) r + kp (r - y), with L the Tustin image of (1 + (t_lead + t_f) s) / (1 + t_f s) computed here by
    python-control and applied by scipy's lfilter (max difference measured 2.3e-15 of the peak)."""
    res, comp = doc["res"], doc["comp"]
    t_lead, t_f, kp = TAU_A + DT / 2, 0.002, 0.5
    assert (comp.t_lead, comp.t_f, comp.kp) == pytest.approx((t_lead, t_f, kp), rel=1e-12)
    lead = control.sample_system(control.tf([t_lead + t_f, 1.0], [t_f, 1.0]), DT, method="tustin")
    r, y, u = res.test_data["target"][:, 0], res.test_data["measured"][:, 0], res.test_data["command"][:, 0]
    expected = signal.lfilter(lead.num[0][0], lead.den[0][0], r) + kp * (r - y)
    assert np.abs(u - expected).max() < 1e-13 * np.abs(u).max()
    # kp = 0, t_lead = 0 is u = r to the last bit
    assert np.array_equal(doc["res_none"].test_data["command"], doc["res_none"].test_data["target"])


def _reference(t, ag):
    """The reference structure J theta'' + c theta' + (k_N + k_s a^2) theta = -L ag (scipy, tight tolerances)."""
    sol = solve_ivp(lambda tt, x: [x[1], (-L_G * np.interp(tt, t, ag) - C_ROT * x[1] - K_TOT * x[0]) / J_ROT],
                    (0.0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-10, atol=1e-13, max_step=DT)
    return sol.y[0]


def test_the_compensated_hybrid_test_reproduces_the_reference_structure(doc):
    """With the lead the hybrid rotation is the reference structure's: measured RMS difference 0.146 % of the peak,
    peaks within 0.003 %. Without compensation the actuator's 8.5 ms lag acts as negative damping: measured peak
    +12.7 %, RMS difference 8.4 % of the peak."""
    res, res_none = doc["res"], doc["res_none"]
    t, ag = res.test_data["time"], res.test_data["ground_accel"][:, 0]
    ref = _reference(t, ag)
    peak = np.abs(ref).max()
    assert 0.008 < peak < 0.012                                   # rad: about 0.6 deg at 10 % of El Centro
    theta = res.test_data["target"][:, 0]
    assert np.sqrt(np.mean((theta - ref) ** 2)) < 0.005 * peak
    assert np.abs(theta).max() == pytest.approx(peak, rel=1e-4)
    theta0 = res_none.test_data["target"][:, 0]
    assert np.abs(theta0).max() > 1.06 * peak
    assert np.sqrt(np.mean((theta0 - ref) ** 2)) > 0.03 * peak


def test_the_plant_is_the_exact_first_order_step_response(doc):
    """A held command q0 from rest: x_k = q0 (1 - exp(-k dt / tau_a)) and tau = k_s x, to rounding."""
    plant = doc["ActuatorSpringPlant"](DT, n=2, f_c_hz=F_C, k_spec=[1.0, 2.5])
    plant.reset()
    q0 = np.array([3.0, -2.0])
    lvdt, load = plant.lvdt, plant.load_cells
    for k in range(1, 201):
        plant.step(q0)
        assert plant.lvdt is lvdt and plant.load_cells is load    # overwritten in place
        np.testing.assert_allclose(plant.lvdt, q0 * (1 - math.exp(-k * DT / TAU_A)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(plant.load_cells, np.array([1.0, 2.5]) * plant.lvdt, rtol=1e-15)
    np.testing.assert_array_equal(plant.sensors, plant.lvdt)


def test_the_substructure_is_the_damped_sdof_under_a_step_of_ground_acceleration(doc):
    """f = 0, ag = ag0 from t = 0: theta = theta_st (1 - e^(-zeta w t) (cos w_d t + zeta/sqrt(1-zeta^2) sin w_d t)),
    theta_st = -L ag0 / k. Central difference, w dt = 0.0103: measured max error 3.3e-5 of theta_st."""
    k, omega = K_N, math.sqrt(K_N / J_ROT)
    c = 2 * ZETA * omega * J_ROT
    sig = doc["Signals"]
    sub = doc["RockingSDOF"](DT, J_ROT, c, k, L_G, sig("theta", "rad"), sig("M", "kN mm"))
    ag0, f = np.array([1000.0]), np.zeros(1)
    n = 2000
    theta = np.zeros(n + 1)
    for i in range(n):
        sub.step(ag0, ag0, f)
        theta[i + 1] = sub.target[0]
        assert sub.state[0] == theta[i + 1] and sub.state[1] == theta[i]
    t = np.arange(n + 1) * DT
    wd = omega * math.sqrt(1 - ZETA**2)
    st = -L_G * ag0[0] / k
    exact = st * (1 - np.exp(-ZETA * omega * t) * (np.cos(wd * t) + ZETA / math.sqrt(1 - ZETA**2) * np.sin(wd * t)))
    assert np.abs(theta - exact).max() < 1e-4 * abs(st)
    sub.reset()
    assert not sub.target.any() and not sub.state.any() and sub._u_prev is None


@pytest.mark.parametrize("theta0", [-0.6, -0.05, 0.0, 0.02, 0.4])
def test_the_lever_setup_balances_virtual_work(doc, theta0):
    """f dtheta = tau dq for a small motion (central differences of the exact strokes), and J = dq/dtheta; measured
    relative differences up to 2.9e-11 (rounding of the differences at theta0 = -0.6)."""
    setup = doc["LeverSetup"](arm_mm=ARM, stroke_mm=(-400.0, 400.0))
    setup.reset()
    u, du = np.array([theta0]), np.array([1e-6])
    q = setup.strokes(u)
    assert q[0] == pytest.approx(ARM * math.sin(theta0), rel=1e-15, abs=1e-15)
    dq = setup.strokes(u + du) - setup.strokes(u - du)
    for tau in (np.array([2.0]), np.array([-7.5])):
        assert setup.measure(q, tau)
        assert setup.y[0] == pytest.approx(theta0, abs=1e-14)
        work_dof, work_act = float(setup.f @ (2 * du)), float(tau @ dq)
        assert work_dof == pytest.approx(work_act, rel=2e-10)
    assert float(setup.jacobian(u)[0, 0] * 2 * du[0]) == pytest.approx(float(dq[0]), rel=2e-10)
    out = np.zeros(1)
    assert setup.inverse(u, out) == -1 and out[0] == pytest.approx(q[0], rel=1e-15, abs=1e-15)


def test_the_lever_setup_refuses_what_it_cannot_measure_or_command(doc):
    setup = doc["LeverSetup"](arm_mm=ARM)
    setup.reset()
    q = np.zeros(1)
    assert setup.inverse(np.array([0.2]), q) == 0                 # 99 mm > 50 mm stroke
    assert setup.inverse(np.array([np.nan]), q) == 0
    assert not setup.measure(np.array([ARM]), np.zeros(1))       # |q| = a: no pose
    assert not setup.measure(np.array([np.nan]), np.zeros(1))


def test_the_configured_and_user_blocks_mix(doc):
    """ff designed by marths on the user's plant and setup tracks to 0.00016 % NRMSE (measured); the P+lead swapped
    into the configured uniaxial test cuts its NRMSE 1.97 % -> 0.039 % (measured, 50x)."""
    run_ff = doc["run_ff"]
    assert not run_ff.aborted and run_ff.summary["compensation"] == "ff" and run_ff.summary["steps"] == 4001
    assert run_ff.summary["metrics"]["theta"]["nrmse_pct"] < 0.001
    assert set(run_ff.metrics["rms_error"]) == {"theta_deg"}
    none = doc["run_none"].summary["metrics"]["x"]["nrmse_pct"]
    lead = doc["run_lead"].summary["metrics"]["x"]["nrmse_pct"]
    assert 0.5 < none < 10.0 and lead < 0.1 and lead < none / 10
    assert type(doc["run_lead"].blocks.compensator).__name__ == "PLeadCompensator"


def test_the_plugin_runs_from_toml_is_listed_and_validated(doc):
    """The TOML on the page is the TOML that ran; the plug-in's command is its law on the configured test (max
    difference measured 1.7e-15 of the peak)."""
    from marths import registry

    assert "plead" in registry.names("compensator")
    tomls = [code for lang, _, code in fences(doc["_text"]) if lang == "toml"]
    assert doc["PLEAD_TOML"].strip() in [t.strip() for t in tomls]
    r = doc["run_plugin"]
    assert r.summary["compensation"] == "plead" and r.design["plead"] == {"kp": 0.5, "t_lead_s": 0.0084577472,
                                                                          "t_f_s": 0.002}
    lead = control.sample_system(control.tf([0.0084577472 + 0.002, 1.0], [0.002, 1.0]), DT, method="tustin")
    rr, y, u = r.test_data["target"][:, 0], r.test_data["measured"][:, 0], r.test_data["command"][:, 0]
    expected = signal.lfilter(lead.num[0][0], lead.den[0][0], rr) + 0.5 * (rr - y)
    assert np.abs(u - expected).max() < 1e-13 * np.abs(u).max()
    assert "#     plead             " + doc["PLEAD_DOC"] in doc["listing"]


def test_the_refusal_shown_in_section_2_is_the_one_raised(doc):
    outside = re.sub(r"```python.*?```", "", doc["_text"], flags=re.S)
    assert doc["refusal"] in outside


def test_the_design_time_prediction_is_the_closed_form(doc):
    """r -> y at 2 Hz from python-control (page, section 4.1) against the closed form P (L + kp) / (1 + kp P),
    P = (1 - phi) / (z - phi); without the lead the delay is about tau_a + dt/2 = 8.46 ms (measured 8.44), with it
    below 0.05 ms (measured 0.023 ms) and the gain within 0.5 % of 1 (measured +0.22 %)."""
    w = 2 * math.pi * 2.0
    z = np.exp(1j * w * DT)
    phi = math.exp(-DT / TAU_A)
    P = (1 - phi) / (z - phi)
    c1, c2 = 2 * (TAU_A + DT / 2 + 0.002) / DT, 2 * 0.002 / DT
    Lz = ((c1 + 1) * z + (1 - c1)) / ((c2 + 1) * z + (1 - c2))
    T = P * (Lz + 0.5) / (1 + 0.5 * P)
    got_T = complex(control.evalfr(doc["T_lead"], z))
    got_P = complex(control.evalfr(doc["G_u"], z))
    assert abs(got_T - T) < 1e-14 and abs(got_P - P) < 1e-14     # measured 1.1e-15 and 0
    assert -np.angle(P) / w == pytest.approx(TAU_A + DT / 2, rel=0.01)
    assert abs(np.angle(T) / w) < 5e-5 and abs(abs(T) - 1) < 0.005


def test_the_blocks_steps_allocate_no_array(doc):
    """tracemalloc peaks at 10 000 channels: compensator and plant measured 152 B each, one temporary 80 200 B."""
    alloc = doc["alloc"]
    assert alloc["compensator"] < 1000 and alloc["plant"] < 1000
    assert alloc["one temporary"] > 80_000
