"""LTI compensators (marths.control.lti) and the lti() of the run-time compensators, against independent truths.

Truths: python-control's sample_system (its transfer-function path; our discretization goes through a state-space
realization and scipy), hand-written difference equations and closed forms, control.forced_response of the
python-control system, and the existing run-time step of Feedforward / FeedforwardFeedback. Error figures measured
on the development machine are in the comments; the bounds are about 5x the largest measured figure (over the
parametrized cases), measured again for issue 10.
"""

import types
import warnings

import control
import numpy as np
import pytest

from marths.blocks import Signals
from marths.config import check_options
from marths.control.compensators import CARTESIAN_DOFS, Feedforward, FeedforwardFeedback, NoCompensation
from marths.control.lti import (LTI_COMPENSATOR_KEYS, LTICompensator, build_lti_compensator, discretize,
                                lti_compensator_factory, matched_pole_zero)
from marths.errors import ConfigError

DT = 1e-3
F_HZ = np.array([0.5, 5.0, 50.0, 200.0])
ONE = Signals(("ux",), "mm")
KP, KI = 2.0, 30.0
SYSTEMS = {"pi": {"num": [KP, KI], "den": [1.0, 0.0]},
           "lead": {"num": [0.05, 1.0], "den": [0.005, 1.0]}}
PI = control.tf([KP, KI], [1.0, 0.0])
LEAD = control.tf([0.05, 1.0], [0.005, 1.0])
WN = 2 * np.pi * 10.0
SECOND = control.tf([WN**2], [1.0, 2 * 0.3 * WN, WN**2])
LOWPASS = control.tf([50.0], [1.0, 50.0])


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's deprecation/future warnings
        yield


def H(sys, f_hz=F_HZ):
    """Frequency response of a discrete python-control system at f_hz: (nf, n_out, n_in), python-control's own."""
    return np.array([np.atleast_2d(sys(np.exp(2j * np.pi * f * DT), squeeze=False)) for f in f_hz])


def Hmat(A, B, C, D, f_hz=F_HZ):
    """C (zI - A)^-1 B + D from the matrices (numpy, independent of python-control's evaluation)."""
    n = A.shape[0]
    return np.array([C @ np.linalg.solve(np.exp(2j * np.pi * f * DT) * np.eye(n) - A, B) + D for f in f_hz])


def rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))


def run(comp, R, Y):
    n, N = R.shape
    u = np.zeros(n)
    U = np.zeros((n, N))
    for k in range(N):
        comp.step(R[:, k], Y[:, k], u)
        U[:, k] = u
    return U


def ctx(dofs=ONE, mode="lti"):
    return types.SimpleNamespace(dt=DT, setup=types.SimpleNamespace(dofs=dofs),
                                 config={"compensation": {"mode": mode}})


def dofs(n):
    return Signals(CARTESIAN_DOFS.names[:n], CARTESIAN_DOFS.units[:n])


# ------------------------------------------------------------------------------------------- discretizations

@pytest.mark.parametrize("method", ["tustin", "zoh"])
@pytest.mark.parametrize("name,g", [("lead", LEAD), ("pi", PI), ("second", SECOND)])
def test_discretization_matches_sample_system(method, name, g):
    """scipy cont2discrete on a state-space realization == python-control sample_system of the transfer function.
    Measured: tustin 9e-16 (lead), 5.8e-15 (PI), 1.3e-14 (2nd order, 10 Hz, zeta 0.3); zoh 7e-16, 7e-16, 2.7e-14."""
    ours = discretize(g, DT, method)
    theirs = control.sample_system(g, DT, method)
    assert rel(H(ours), H(theirs)) < 1.3e-13


@pytest.mark.parametrize("name,g", [("lead", LEAD), ("lowpass", LOWPASS)])
def test_matched_agrees_with_sample_system_at_relative_degree_0_and_1(name, g):
    """No pole or zero at s = 0 and relative degree <= 1: python-control's matched rule is ours.
    Measured 2.2e-15 (lead), 2.4e-15 (lowpass)."""
    assert rel(H(discretize(g, DT, "matched")), H(control.sample_system(g, DT, "matched"))) < 1.2e-14


def test_matched_pi_matches_the_integrator_gain():
    """PI = (Kp s + Ki)/s -> Kd (z - exp(-a dt))/(z - 1), a = Ki/Kp, Kd = Ki dt / (1 - exp(-a dt)) (low-frequency
    asymptote Ki/s matched; python-control's matched fails on a pole at s = 0)."""
    g = matched_pole_zero(PI, DT)
    a = KI / KP
    Kd = KI * DT / (1 - np.exp(-a * DT))
    num, den = np.asarray(g.num[0][0], float), np.asarray(g.den[0][0], float)
    num, den = num / den[0], den / den[0]
    assert np.allclose(num, [Kd, -Kd * np.exp(-a * DT)], rtol=1e-12, atol=0)
    assert np.allclose(den, [1.0, -1.0], rtol=0, atol=1e-14)
    # the discrete integrator gain: (z - 1)/dt * G_d(z) -> Ki at z = 1
    assert Kd * (1 - np.exp(-a * DT)) / DT == pytest.approx(KI, rel=1e-12)


def test_matched_second_order_maps_poles_and_puts_one_zero_at_minus_one():
    """wn^2/(s^2 + 2 zeta wn s + wn^2): poles exp(p dt) (as python-control's), one of the two zeros at infinity at
    z = -1, DC gain 1: G_d = (1 - p1)(1 - p2)/2 (z + 1)/((z - p1)(z - p2))."""
    g = matched_pole_zero(SECOND, DT)
    pd = np.exp(np.roots(SECOND.den[0][0]) * DT)
    theirs = control.sample_system(SECOND, DT, "matched")
    assert np.allclose(np.sort_complex(g.poles()), np.sort_complex(theirs.poles()), rtol=1e-12)
    assert np.allclose(g.zeros(), [-1.0], atol=1e-12)
    hand = control.tf(np.real((1 - pd[0]) * (1 - pd[1]) / 2) * np.array([1.0, 1.0]), np.real(np.poly(pd)), DT)
    assert rel(H(g), H(hand)) < 2e-15        # measured 3.8e-16
    assert complex(g(1.0)).real == pytest.approx(1.0, rel=1e-10)


# --------------------------------------------------------------------------------------------- run time

def test_stepping_equals_forced_response_of_lti_and_reset_zeroes_the_state():
    """PI (lead r - y): the compiled step == control.forced_response of lti(). Measured 9.7e-17 relative."""
    comp = build_lti_compensator(ONE, DT, SYSTEMS, error="pi", prefilter="lead")
    rng = np.random.default_rng(0)
    R, Y = rng.normal(size=(1, 400)), rng.normal(size=(1, 400))
    U = run(comp, R, Y)
    resp = control.forced_response(comp.lti(), np.arange(400) * DT, np.vstack([R, Y]))
    assert rel(U, resp.outputs.reshape(1, -1)) < 5e-16
    assert np.any(comp.x != 0)
    comp.reset()
    assert np.all(comp.x == 0)
    assert np.array_equal(run(comp, R, Y), U)


def test_tustin_pi_is_the_textbook_difference_equation():
    """u_k = u_{k-1} + (Kp + Ki dt/2) e_k + (Ki dt/2 - Kp) e_{k-1}, e = r - y. Measured 1.1e-15 relative."""
    comp = build_lti_compensator(ONE, DT, SYSTEMS, error="pi")
    rng = np.random.default_rng(1)
    R, Y = rng.normal(size=(1, 400)), rng.normal(size=(1, 400))
    U = run(comp, R, Y)
    e = R[0] - Y[0]
    uh = np.zeros(400)
    for k in range(400):
        uh[k] = (uh[k - 1] if k else 0.0) + (KP + KI * DT / 2) * e[k] + ((KI * DT / 2 - KP) * e[k - 1] if k else 0.0)
    assert rel(U[0], uh) < 5e-15


@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_pi_on_lead_target_minus_measurement_equals_python_control_by_hand(method):
    """u = PI (G_lead r - y): r -> u is sample_system(pi*lead), y -> u is -sample_system(pi) (vRTHS sample
    controller). Measured: frequency responses r -> u 1.3e-13, y -> u 7.6e-14 (tustin), 3.6e-13 and 3.6e-14 (zoh);
    stepped outputs 2.1e-15 (tustin), 1.2e-14 (zoh). The largest errors are at 0.5 Hz, next to the integrator."""
    comp = build_lti_compensator(ONE, DT, SYSTEMS, error="pi", prefilter="lead", method=method)
    gr, gy = control.sample_system(PI * LEAD, DT, method), -control.sample_system(PI, DT, method)
    Hc = H(comp.lti())
    assert comp.order == 2
    assert rel(Hc[:, 0, 0], H(gr)[:, 0, 0]) < 1.8e-12
    assert rel(Hc[:, 0, 1], H(gy)[:, 0, 0]) < 4e-13
    hand = control.ss(control.tf([[gr.num[0][0], gy.num[0][0]]], [[gr.den[0][0], gy.den[0][0]]], DT))
    rng = np.random.default_rng(2)
    R, Y = rng.normal(size=(1, 300)), rng.normal(size=(1, 300))
    ref = control.forced_response(hand, np.arange(300) * DT, np.vstack([R, Y])).outputs.reshape(1, -1)
    assert rel(run(comp, R, Y), ref) < 6e-14


def test_matched_compensator_discretizes_each_path():
    """matched: the y path is -matched(PI) (closed form above), the r path matched(PI lead); order 2 after minreal.
    Measured 1.8e-13 (y path), 1.7e-12 (r path)."""
    comp = build_lti_compensator(ONE, DT, SYSTEMS, error="pi", prefilter="lead", method="matched")
    Hc = H(comp.lti())
    assert comp.order == 2
    assert rel(Hc[:, 0, 1], -H(matched_pole_zero(PI, DT))[:, 0, 0]) < 9e-13
    assert rel(Hc[:, 0, 0], H(matched_pole_zero(PI * LEAD, DT))[:, 0, 0]) < 9e-12
    assert comp.info["method"] == "matched"


def test_pi_plus_lead_on_target():
    """'PI plus phase lead on the target': u = lead r + PI (r - y). Measured 5.8e-13 (r path), 1.6e-14."""
    comp = build_lti_compensator(ONE, DT, SYSTEMS, target="lead", error="pi")
    Hc = H(comp.lti())
    assert rel(Hc[:, 0, 0], H(control.sample_system(LEAD + PI, DT, "tustin"))[:, 0, 0]) < 3e-12
    assert rel(Hc[:, 0, 1], -H(control.sample_system(PI, DT, "tustin"))[:, 0, 0]) < 8e-14


def test_direct_feedthrough_static_gain_plus_lead():
    """error = K + lead (K static): D != 0, u_0 = D [r_0; y_0] at the first step; r -> u = sample_system(K + lead).
    Measured 9.2e-16."""
    systems = dict(SYSTEMS, K={"num": [3.0], "den": [1.0]})
    comp = build_lti_compensator(ONE, DT, systems, error="K + lead")
    ref = control.sample_system(3.0 + LEAD, DT, "tustin")
    assert rel(H(comp.lti())[:, 0, 0], H(ref)[:, 0, 0]) < 5e-15
    d0 = float(ref.num[0][0][0] / ref.den[0][0][0])
    assert comp.D[0, 0] == pytest.approx(d0, rel=1e-12) and comp.D[0, 1] == pytest.approx(-d0, rel=1e-12)
    u = np.zeros(1)
    comp.step(np.array([0.7]), np.array([0.2]), u)
    assert u[0] == pytest.approx(d0 * 0.5, rel=1e-12)
    # a number in the expression is the same static gain
    comp2 = build_lti_compensator(ONE, DT, SYSTEMS, error="3 + lead")
    assert rel(H(comp2.lti()), H(comp.lti())) < 1e-15    # measured 0


def test_discrete_system_at_the_loop_step_combines_in_discrete_time():
    """A discrete lead (tustin coefficients, dt = loop step) gives the continuous lead's tustin compensator.
    Measured 1.7e-14."""
    ld = control.sample_system(LEAD, DT, "tustin")
    systems = dict(SYSTEMS, ld={"num": list(ld.num[0][0]), "den": list(ld.den[0][0]), "dt": DT})
    a = build_lti_compensator(ONE, DT, systems, error="pi", prefilter="ld")
    b = build_lti_compensator(ONE, DT, SYSTEMS, error="pi", prefilter="lead")
    assert a.info["discretized"] == "per system"
    assert rel(H(a.lti()), H(b.lti())) < 9e-14
    systems["ld"]["dt"] = 2 * DT
    with pytest.raises(ConfigError, match=r"compensation\.lti\.systems\.ld\.dt = 0\.002 s is not the loop step"):
        build_lti_compensator(ONE, DT, systems, error="pi", prefilter="ld")


def test_feedback_expression_is_python_controls_feedback():
    """error = feedback(pi, lead): PI / (1 + PI lead), then tustin. Measured 5.7e-13."""
    comp = build_lti_compensator(ONE, DT, SYSTEMS, error="feedback(pi, lead)")
    ref = control.sample_system(control.feedback(PI, LEAD), DT, "tustin")
    assert rel(H(comp.lti())[:, 0, 1], -H(ref)[:, 0, 0]) < 3e-12


def test_siso_expressions_act_on_every_dof_diagonally():
    """Three DOFs with SISO expressions: the 1-DOF compensator on the diagonal, zero across DOFs, 3x the order."""
    d3 = dofs(3)
    comp = build_lti_compensator(d3, DT, SYSTEMS, error="pi", prefilter="lead")
    one = H(build_lti_compensator(ONE, DT, SYSTEMS, error="pi", prefilter="lead").lti())
    Hc = H(comp.lti())
    assert comp.order == 6 and comp.lti().input_labels == ["r_ux", "r_uy", "r_uz", "y_ux", "y_uy", "y_uz"]
    assert comp.lti().output_labels == ["u_ux", "u_uy", "u_uz"]
    for i in range(3):
        assert rel(Hc[:, i, [i, 3 + i]], one[:, 0, :]) < 1e-15     # measured 0
    off = Hc.copy()
    for i in range(3):
        off[:, i, [i, 3 + i]] = 0
    assert np.max(np.abs(off)) == 0


def test_mimo_error_system_with_siso_prefilter():
    """E a continuous 2x2 state space (coupled), P = lead on each DOF: r -> u = tustin(E diag(lead)), y -> u =
    -tustin(E), built by hand with python-control. Measured 2.9e-14 (r), 6.4e-14 (y)."""
    A = [[-5.0, 1.0], [0.0, -8.0]]
    B = [[1.0, 0.5], [0.0, 2.0]]
    C = [[3.0, 0.0], [1.0, 1.0]]
    D = [[0.2, 0.0], [0.1, 0.4]]
    systems = dict(SYSTEMS, G={"A": A, "B": B, "C": C, "D": D})
    d2 = dofs(2)
    comp = build_lti_compensator(d2, DT, systems, error="G", prefilter="lead")
    G = control.ss(A, B, C, D)
    gr = control.sample_system(G * control.append(control.ss(LEAD), control.ss(LEAD)), DT, "tustin")
    gy = control.sample_system(-G, DT, "tustin")
    Hc = H(comp.lti())
    assert comp.info["mimo"] and comp.order == 4
    assert rel(Hc[:, :, :2], H(gr)) < 1.5e-13
    assert rel(Hc[:, :, 2:], H(gy)) < 3.2e-13
    with pytest.raises(ConfigError, match=r"compensation\.lti\.systems\.G is 2x2; a system must be SISO or 3x3"):
        build_lti_compensator(dofs(3), DT, systems, error="G")
    with pytest.raises(ConfigError, match=r"method = 'matched' works on SISO systems only.*systems\.G"):
        build_lti_compensator(d2, DT, systems, error="G", method="matched")


def test_per_dof_expressions():
    """per_dof: uy gets its own error and target, rz its own prefilter; ux keeps the top level."""
    d3 = Signals(("ux", "uy", "rz"), ("mm", "mm", "rad"))
    per = {"uy": {"error": "2*pi", "target": "lead"}, "rz": {"prefilter": "lead"}}
    comp, info = lti_compensator_factory({"systems": SYSTEMS, "error": "pi", "per_dof": per}, ctx(d3))
    Hc = H(comp.lti())
    refs = [build_lti_compensator(ONE, DT, SYSTEMS, error="pi"),
            build_lti_compensator(ONE, DT, SYSTEMS, error="2*pi", target="lead"),
            build_lti_compensator(ONE, DT, SYSTEMS, error="pi", prefilter="lead")]
    for i, ref in enumerate(refs):
        assert rel(Hc[:, i, [i, 3 + i]], H(ref.lti())[:, 0, :]) < 1e-15   # measured <= 1.8e-16
    assert info["expressions"]["uy"] == {"target": "lead", "error": "2*pi", "prefilter": "1"}
    assert info["order"] == 1 + 2 + 2
    with pytest.raises(ConfigError, match=r"compensation\.lti\.per_dof\.uz: no DOF named 'uz'"):
        lti_compensator_factory({"systems": SYSTEMS, "error": "pi", "per_dof": {"uz": {"error": "pi"}}}, ctx(d3))


def test_factory_info_and_options():
    comp, info = lti_compensator_factory({"systems": SYSTEMS, "error": "pi", "prefilter": "lead"}, ctx())
    assert isinstance(comp, LTICompensator) and comp.dofs == ONE and comp.dt == DT
    assert info["method"] == "tustin" and info["order"] == 2
    assert info["expressions"] == {"ux": {"target": "none", "error": "pi", "prefilter": "lead"}}
    assert info["dc_gain_r"] == [[np.inf]] and info["dc_gain_y"] == [[-np.inf]]   # the PI's integrator
    _, info2 = lti_compensator_factory({"systems": SYSTEMS, "target": "lead", "method": "zoh"}, ctx())
    assert info2["dc_gain_r"][0][0] == pytest.approx(1.0, rel=1e-9) and info2["dc_gain_y"] == [[0.0]]
    opts = check_options(LTI_COMPENSATOR_KEYS, {}, "compensation.lti")
    assert (opts["target"], opts["error"], opts["prefilter"], opts["method"], opts["minreal"]) == \
        ("none", "none", "1", "tustin", True)
    with pytest.raises(ConfigError, match="target and error are both 'none'"):
        lti_compensator_factory({"systems": SYSTEMS}, ctx())


# ------------------------------------------------------------------------------ refusals, one line naming the key

UNSAFE = [
    "__import__('os').system('echo unsafe')",
    "pi.num",
    "pi[0]",
    "pi ** 2",
    "lambda: pi",
    "open('x')",
    "pi if 1 else lead",
    "[pi, lead]",
    "'pi'",
    "pi < lead",
    "feedback(pi, lead, sign=1)",
    "feedback(pi, lead, 1)",
    "feedback",
    "pi @ lead",
    "True * pi",
    "1e999 * pi",
]
BAD = [
    ("pi +", "not a valid expression"),
    ("(pi * lead", "not a valid expression"),
    ("pi lead", "not a valid expression"),
    ("kp * pi", "'kp' is not a system"),
    ("pi / lead", "division by a system"),
    ("pi / 0", "division by zero"),
    ("pi; lead", "not a valid expression"),
    ("", "is empty"),
    ("none * pi", "'none' stands alone"),
]


@pytest.mark.parametrize("expr", UNSAFE)
def test_unsafe_expressions_are_refused_naming_the_key(expr):
    with pytest.raises(ConfigError) as exc:
        lti_compensator_factory({"systems": SYSTEMS, "error": expr}, ctx())
    msg = str(exc.value)
    assert msg.startswith("compensation.lti.error") and "\n" not in msg


@pytest.mark.parametrize("expr,why", BAD)
def test_bad_expressions_are_refused_naming_the_key(expr, why):
    with pytest.raises(ConfigError) as exc:
        lti_compensator_factory({"systems": SYSTEMS, "target": "1", "prefilter": expr, "error": "pi"},
                                ctx(mode="my-lti"))
    msg = str(exc.value)
    assert msg.startswith("compensation.my-lti.prefilter") and why in msg and "\n" not in msg


@pytest.mark.parametrize("spec,why", [
    ({"num": [1.0, 2.0, 3.0], "den": [1.0, 1.0]}, "improper"),
    ({"zeros": [-1.0, -2.0], "poles": [-3.0], "gain": 1.0}, "improper"),
    ({"num": [1.0], "den": [1.0, 1.0], "A": [[1.0]]}, "exactly one of"),
    ({"num": [1.0]}, "'den' is missing"),
    ({"num": [1.0], "den": [1.0], "tau": 1.0}, "unknown key 'tau'"),
    ({"A": [[1.0, 0.0]], "B": [[1.0]], "C": [[1.0]]}, "A must be square"),
    ({"num": ["a"], "den": [1.0]}, "must be a list of numbers"),
    ({"num": [1.0], "den": [1.0, 1.0], "dt": -1.0}, "must be a number >= 0"),
])
def test_bad_systems_are_refused_naming_the_key(spec, why):
    with pytest.raises(ConfigError) as exc:
        check_options(LTI_COMPENSATOR_KEYS, {"systems": {"g": spec}}, "compensation.lti")
    msg = str(exc.value)
    assert msg.startswith("compensation.lti.systems.g") and why in msg and "\n" not in msg


def test_bad_system_names_and_keys():
    with pytest.raises(ConfigError, match=r"compensation\.lti\.systems\.feedback: a system name"):
        check_options(LTI_COMPENSATOR_KEYS, {"systems": {"feedback": {"num": [1.0], "den": [1.0]}}},
                      "compensation.lti")
    with pytest.raises(ConfigError, match=r"compensation\.lti\.method = 'bilinear' is not allowed"):
        check_options(LTI_COMPENSATOR_KEYS, {"method": "bilinear"}, "compensation.lti")
    with pytest.raises(ConfigError, match=r"unknown key 'compensation\.lti\.per_dof\.ux\.gain'"):
        check_options(LTI_COMPENSATOR_KEYS, {"per_dof": {"ux": {"gain": "pi"}}}, "compensation.lti")
    with pytest.raises(ConfigError, match=r"compensation\.lti\.prefilter = 'lead' acts inside the error"):
        lti_compensator_factory({"systems": SYSTEMS, "target": "pi", "prefilter": "lead"}, ctx())


def test_zpk_and_complex_pairs():
    """zeros/poles/gain with a complex pair [re, im] == the same system as num/den."""
    p = -0.3 * WN + 1j * WN * np.sqrt(1 - 0.09)
    systems = {"g": {"zeros": [], "poles": [[p.real, p.imag]], "gain": WN**2},
               "h": {"num": list(SECOND.num[0][0]), "den": list(SECOND.den[0][0])}}
    a = build_lti_compensator(ONE, DT, systems, target="g")
    b = build_lti_compensator(ONE, DT, systems, target="h")
    assert rel(H(a.lti()), H(b.lti())) < 1e-15    # measured 0


# --------------------------------------------------------------------------- lti() of the existing compensators

def test_no_compensation_lti_is_static_identity():
    nc = NoCompensation()
    assert nc.dofs == CARTESIAN_DOFS
    s = nc.lti()
    assert s.nstates == 0 and np.array_equal(s.D, np.hstack([np.eye(6), np.zeros((6, 6))]))
    assert s.input_labels[:2] == ["r_ux", "r_uy"] and s.input_labels[6] == "y_ux"
    assert NoCompensation(dofs=ONE, dt=DT).lti().dt == DT


def test_feedforward_lti_equals_stepping():
    """Random coefficients scaled as the thesis' (a, b, c, d ~ 1, 1e-2, 1e-4, 1e-6), random r: the exact FIR system
    of order 4 n == Feedforward.step. Measured 3.2e-16 relative."""
    rng = np.random.default_rng(3)
    coef = rng.normal(size=(6, 6, 4)) * np.array([1.0, 1e-2, 1e-4, 1e-6])
    ff = Feedforward(coef, DT)
    assert ff.dofs == CARTESIAN_DOFS
    R = rng.normal(size=(6, 300))
    U = run(ff, R, np.zeros((6, 300)))
    s = ff.lti()
    assert s.nstates == 24 and s.dt == DT
    out = control.forced_response(s, np.arange(300) * DT, np.vstack([R, rng.normal(size=(6, 300))])).outputs
    assert rel(out, U) < 2e-15


def test_feedforward_feedback_lti_equals_stepping():
    """Feedforward plus a random stable strictly proper regulator on e = y - r. Measured 5.0e-16 relative
    (stepping), 3.2e-15 (matrices)."""
    rng = np.random.default_rng(4)
    coef = rng.normal(size=(6, 6, 4)) * np.array([1.0, 1e-2, 1e-4, 1e-6])
    A = rng.normal(size=(10, 10))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    B, C = rng.normal(size=(10, 6)), rng.normal(size=(6, 10))
    comp = FeedforwardFeedback(coef, DT, A, B, C)
    R, Y = rng.normal(size=(6, 300)), rng.normal(size=(6, 300))
    U = run(comp, R, Y)
    s = comp.lti()
    assert s.nstates == 34
    out = control.forced_response(s, np.arange(300) * DT, np.vstack([R, Y])).outputs
    assert rel(out, U) < 2.5e-15
    # the matrices, evaluated independently: the regulator alone at f (coef = 0)
    zero = FeedforwardFeedback(np.zeros((6, 6, 4)), DT, A, B, C)
    Hz = H(zero.lti())
    Hc = Hmat(A, B, C, np.zeros((6, 6)))
    assert rel(Hz[:, :, 6:], Hc) < 1.6e-14 and rel(Hz[:, :, :6], -Hc) < 1.6e-14


def test_compensator_dofs_keyword():
    d2 = dofs(2)
    ff = Feedforward(np.zeros((2, 2, 4)), DT)
    assert ff.dofs == d2                                   # sized to the coefficients
    assert Feedforward(np.zeros((2, 2, 4)), DT, dofs=ONE.__class__(("a", "b"), "mm")).dofs.names == ("a", "b")
    with pytest.raises(ConfigError, match="1 DOFs"):
        Feedforward(np.zeros((2, 2, 4)), DT, dofs=ONE)
    assert NoCompensation(dofs=d2).lti().D.shape == (2, 4)


def test_designed_ff_fb_lti_equals_stepping():
    """The Chapter 7 design (thesis feedforward fit + LQG from the plant model): lti() == step for a smooth
    multi-sine target (the backward differences cancel most there). Measured 3.2e-14 relative."""
    from marths.control import design
    from marths.plant import load_actuator_models
    from marths.platform import load_preset

    plant = design.cartesian_plant(load_actuator_models(), load_preset().actuators.jacobian(np.zeros(6)), DT)
    ff = design.design_feedforward(plant, (0.1, 20.0), 200)
    c = design.design_lqg(plant, keep=ff.keep).controller
    comp = FeedforwardFeedback(ff.coef, DT, c.A, c.B, c.C)
    t = np.arange(2000) * DT
    R = np.vstack([np.sin(2 * np.pi * f * t) for f in (1, 2, 3, 4, 5, 6)])
    Y = 0.9 * np.roll(R, 3, axis=1)
    U = run(comp, R, Y)
    out = control.forced_response(comp.lti(), t, np.vstack([R, Y])).outputs
    assert rel(out, U) < 1.5e-13


def test_a_pole_at_2_over_dt_cannot_be_tustin_discretized():
    """Tustin maps s = 2/dt to z = infinity: refused naming the key, not a numpy error."""
    systems = {"g": {"num": [1.0], "den": [1.0, -2.0 / DT]}}
    with pytest.raises(ConfigError, match=r"compensation\.lti: the compensator of DOF ux cannot be discretized"):
        build_lti_compensator(ONE, DT, systems, error="g")
