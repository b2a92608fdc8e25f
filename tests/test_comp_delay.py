"""Delay and dynamics compensators of thesis 2.4.1-2.4.4 (marths.control.delay), each against an independent truth.

Every bound is a small multiple above the figure measured when the test was written (named in the comment).
"""

from __future__ import annotations

import math
import tracemalloc
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import signal

from marths.blocks import Signals
from marths.control import delay as D
from marths.control.compensators import NoCompensation
from marths.errors import ConfigError

X = Signals(("x",), "mm")
A = 10.0                      # mm, amplitude of the test sines
W1 = 2 * np.pi                # rad/s, 1 Hz


def pure_delay(comp, r, d):
    """Loop on the plant y_k = u_{k-d} (zero before the start): measured y and commands u."""
    n = len(r)
    y, uu = np.zeros(n), np.zeros(n)
    u, yk = np.zeros(1), np.zeros(1)
    comp.reset()
    for k in range(n):
        yk[0] = uu[k - d] if k >= d else 0.0
        y[k] = yk[0]
        comp.step(r[k:k + 1], yk, u)
        uu[k] = u[0]
    return y, uu


def open_loop(comp, r):
    """The commands of a compensator fed r (and y = 0), one row per sample."""
    n = len(comp.dofs)
    r = np.asarray(r, float).reshape(len(r), -1)
    out = np.zeros((len(r), n))
    u, y = np.zeros(n), np.zeros(n)
    comp.reset()
    for k in range(len(r)):
        comp.step(np.ascontiguousarray(r[k]), y, u)
        out[k] = u
    return out


def ctx(dofs=X, dt=1 / 1024, mode="polynomial"):
    return SimpleNamespace(dt=dt, setup=SimpleNamespace(dofs=dofs), config={"compensation": {"mode": mode}})


# ----------------------------------------------------------------------------------------- polynomial (2.76)-(2.78)

def test_lagrange_coefficients_are_the_thesis_ones():
    assert D.lagrange_extrapolation_coefficients(3).tolist() == [4, -6, 4, -1]          # (2.77)
    assert D.lagrange_extrapolation_coefficients(4).tolist() == [5, -10, 10, -5, 1]     # (2.78)
    assert D.lagrange_extrapolation_coefficients(1).tolist() == [2, -1]
    assert D.lagrange_extrapolation_coefficients(2).tolist() == [3, -3, 1]


@pytest.mark.parametrize("order", [3, 4])
def test_polynomial_cancels_a_pure_delay_within_its_truncation_error(order):
    dt, d = 1 / 1024, 10                      # T_d = 10 ms rounded to 10 samples
    T = d * dt
    t = np.arange(3 * 1024) * dt
    r = A * np.sin(W1 * t)
    last = t >= 2.0                           # steady state (the FIR has (n+1) d samples of memory)
    comp = D.PolynomialExtrapolation(X, dt, order, T)
    err = np.max(np.abs(pure_delay(comp, r, d)[0] - r)[last])
    none = np.max(np.abs(pure_delay(NoCompensation(dofs=X), r, d)[0] - r)[last])
    # closed form: y/r = 1 - (1 - e^{-j w T})^{n+1}, error amplitude A (2 sin(w T/2))^{n+1} ~ A (w T)^{n+1}
    exact = A * (2 * math.sin(W1 * T / 2)) ** (order + 1)
    # measured |err/exact - 1| = 1.5e-11 (3rd) and 1.6e-8 (4th); a sampled peak can fall 4.7e-6 below the true one
    assert abs(err / exact - 1) < 1e-5
    assert abs(exact / (A * (W1 * T) ** (order + 1)) - 1) < 1e-3       # measured 6.3e-4, 7.8e-4
    # uncompensated error ~ A w T (measured 0.6135 mm = 2 A sin(w T/2) to 1.1e-14)
    assert abs(none / (2 * A * math.sin(W1 * T / 2)) - 1) < 1e-5
    # orders of magnitude below: measured err/none 2.3e-4 (3rd), 1.4e-5 (4th)
    assert err / none < {3: 5e-4, 4: 3e-5}[order]


def test_polynomial_fractional_delay_interpolates_linearly():
    dt = 1 / 1024
    T = 0.0123                                # 12.595 samples
    comp = D.PolynomialExtrapolation(X, dt, 3, T)
    t = np.arange(400) * dt
    # a ramp is extrapolated exactly whatever T (linear interpolation is exact on it): measured 8.9e-15 mm
    ramp = 2.0 + 30.0 * t
    u = open_loop(comp, ramp)[:, 0]
    k0 = int(3 * T / dt) + 2
    assert np.max(np.abs(u[k0:] - (2.0 + 30.0 * (t[k0:] + T)))) < 1e-11
    # second method: the formula (2.77) with r(t_k - i T) by numpy's linear interpolation of the samples
    r = A * np.sin(2 * np.pi * 3.0 * t)
    u = open_loop(comp, r)[:, 0]
    ref = sum(a * np.interp(t - i * T, t, r) for i, a in enumerate([4, -6, 4, -1]))
    assert np.max(np.abs(u[k0:] - ref[k0:])) < 1e-11             # measured 3.7e-14 mm
    # lti() is the same law: forced response from rest (r_0 = 0), measured 5.3e-15 mm
    import control as ct

    sys = comp.lti()
    assert sys.dt == dt and list(sys.input_labels) == ["r_x", "y_x"] and list(sys.output_labels) == ["u_x"]
    out = ct.forced_response(sys, T=t, U=np.vstack([r, np.zeros_like(r)])).outputs
    assert np.max(np.abs(np.ravel(out) - u)) < 1e-10


def test_polynomial_lti_frequency_response_is_the_closed_form():
    import control as ct

    dt, d = 1 / 1024, 7
    comp = D.PolynomialExtrapolation(X, dt, 4, d * dt)
    f = np.array([0.5, 2.0, 10.0, 50.0])
    z = np.exp(-1j * 2 * np.pi * f * d * dt)
    exact = sum(a * z ** i for i, a in enumerate([5, -10, 10, -5, 1]))     # sum a_i e^{-j w i T_d}
    resp = ct.frequency_response(comp.lti()[0, 0], 2 * np.pi * f)
    got = np.ravel(resp.magnitude) * np.exp(1j * np.ravel(resp.phase))
    assert np.max(np.abs(got - exact)) < 1e-9                                # measured 2.6e-14
    assert np.max(np.abs(comp.frequency_response(f)[:, 0] - exact)) < 1e-12


def test_per_dof_parameters_act_independently():
    dt = 1 / 1024
    two = Signals(("x", "y"), "mm")
    t = np.arange(300) * dt
    r = np.column_stack([A * np.sin(W1 * t), 3.0 * np.sin(5 * W1 * t)])
    both = open_loop(D.PolynomialExtrapolation(two, dt, [3, 2], [0.01, 0.0042]), r)
    for j, (n, T) in enumerate([(3, 0.01), (2, 0.0042)]):
        one = open_loop(D.PolynomialExtrapolation(Signals((two.names[j],), "mm"), dt, n, T), r[:, j])
        assert np.array_equal(both[:, j], one[:, 0])
    lead2 = open_loop(D.PhaseLead(two, dt, np.array([0.01, 0.02]), [0.1, 0.3]), r)
    lead1 = open_loop(D.PhaseLead(Signals(("y",), "mm"), dt, 0.02, 0.3), r[:, 1])
    assert np.array_equal(lead2[:, 1], lead1[:, 0])


def test_reset_clears_the_history_and_step_allocates_nothing():
    dt = 1 / 1024
    t = np.arange(200) * dt
    r = A * np.sin(W1 * t) + 1.0
    comps = [D.PolynomialExtrapolation(X, dt), D.PhaseLead(X, dt), D.InverseCompensation(X, dt),
             D.AdaptiveForwardPrediction(X, dt), D.AdaptiveDelayCompensation(X, dt, delay_s=0.005),
             D.AdaptiveDelayCompensation(X, dt, "darby", delay_s=0.005)]
    for c in comps:
        a = open_loop(c, r)
        b = open_loop(c, r)          # open_loop resets first
        assert np.array_equal(a, b), c.name
        assert a[0, 0] == pytest.approx((c.taps[:, 0].sum() if hasattr(c, "taps") else 1.0) * r[0])
    u, y, rk = np.zeros(1), np.zeros(1), np.ones(1)
    for c in comps:
        c.step(rk, y, u)
    tracemalloc.start()
    for k in range(2000):
        rk[0] = math.sin(k * 0.01)
        y[0] = 0.9 * rk[0]
        for c in comps:
            c.step(rk, y, u)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 2000                         # measured peak 800 B over 12 000 steps (the driving loop's floats)


# ---------------------------------------------------------------------------------------------------- lead (2.79)

def test_lead_matches_2_79_and_its_maximum_phase():
    import control as ct

    dt, T, alpha = 1 / 1024, 0.01, 0.1
    comp = D.PhaseLead(X, dt, T, alpha)
    f = np.array([0.5, 2.0, 5.0, 20.0])
    w = 2 * np.pi * f
    _, cont = signal.freqs([T, 1.0], [alpha * T, 1.0], worN=w)              # (2.79) itself
    resp = ct.frequency_response(comp.lti()[0, 0], w)
    got = np.ravel(resp.magnitude) * np.exp(1j * np.ravel(resp.phase))
    rel = np.abs(got / cont - 1)
    # small Tustin warping at low frequency: measured 2.2e-8, 1.4e-6, 2.1e-5, 8.8e-4 (<= 0.058 (w dt)^2)
    assert np.all(rel < 0.15 * (w * dt) ** 2) and rel[0] < 1e-7
    # exactly (2.79) at the warped frequency (2/dt) tan(w dt/2): measured 1.3e-15
    _, warped = signal.freqs([T, 1.0], [alpha * T, 1.0], worN=(2 / dt) * np.tan(w * dt / 2))
    assert np.max(np.abs(got - warped)) < 1e-12
    # second method: scipy's bilinear transform of (2.79), and the time-domain step against lfilter
    bz, az, _ = signal.cont2discrete(([T, 1.0], [alpha * T, 1.0]), dt, method="bilinear")
    bz = np.ravel(bz)
    _, hz = signal.freqz(bz, az, worN=w * dt)
    assert np.max(np.abs(got - hz)) < 1e-12                                  # measured 1.3e-15
    assert np.max(np.abs(comp.frequency_response(f)[:, 0] - hz)) < 1e-12
    t = np.arange(500) * dt
    r = A * np.sin(W1 * 3 * t) * np.minimum(1.0, t / 0.1)
    assert np.max(np.abs(open_loop(comp, r)[:, 0] - signal.lfilter(bz, az, r))) < 1e-11   # measured 1.4e-14 mm
    # the largest lead arcsin((1 - a)/(1 + a)) at w_m = 1/(T sqrt(a)); Tustin moves it to (2/dt) atan(w_m dt/2)
    wm = 1 / (T * math.sqrt(alpha))
    phi_max = math.asin((1 - alpha) / (1 + alpha))
    wd = np.linspace(0.2 * wm, 5 * wm, 200001)
    _, h = signal.freqz(bz, az, worN=wd * dt)
    ph = np.angle(h)
    i = int(np.argmax(ph))
    assert abs(ph[i] - phi_max) < 1e-9                                       # measured 3e-12 rad (54.90 deg)
    assert abs(wd[i] / ((2 / dt) * math.atan(wm * dt / 2)) - 1) < 1e-4       # measured 3.5e-6 (grid 2.4e-5)
    assert abs(np.angle(signal.freqs([T, 1.0], [alpha * T, 1.0], worN=[wm])[1][0]) - phi_max) < 1e-12
    assert comp.info["max_lead_deg"][0] == pytest.approx(54.9032, abs=1e-4)
    assert abs(np.sum(bz) / np.sum(az) - 1) < 1e-12                          # DC gain 1


# ---------------------------------------------------------------------------------------- inverse (2.80)-(2.84)

def test_inverse_first_order_model_on_a_first_order_plant():
    dt = 1 / 1024
    a = 2 * np.pi * 8.0
    b = 1.1 * a                               # DC gain 1.1
    Ad, Bd, Cd, _, _ = signal.cont2discrete(signal.tf2ss([b], [1.0, a]), dt, method="zoh")
    phi, gam, c = Ad[0, 0], Bd[0, 0], Cd[0, 0]

    def run(comp, r):
        x, y = 0.0, np.zeros(len(r))
        u, yk = np.zeros(1), np.zeros(1)
        comp.reset()
        for k in range(len(r)):
            yk[0] = c * x
            y[k] = yk[0]
            comp.step(r[k:k + 1], yk, u)
            x = phi * x + gam * u[0]
        return y

    t = np.arange(3 * 1024) * dt
    r = A * np.sin(W1 * t)
    last = t >= 2.0
    z = np.exp(1j * W1 * dt)
    G = c * gam / (z - phi)                                        # the zoh plant at 1 Hz
    for order, K in ((1, ((1 - 1 / z) / dt + a) / b), (2, ((1.5 - 2 / z + 0.5 / z ** 2) / dt + a) / b)):
        comp = D.InverseCompensation(X, dt, "first-order", a_m=a, b_m=b, difference_order=order)
        err = np.max(np.abs(run(comp, r) - r)[last]) / A
        exact = abs(G * K - 1)                                    # closed form of the compensated loop
        assert abs(err / exact - 1) < 1e-5                        # measured 1.9e-6, 4.7e-7 (sampled peak)
        assert err < 0.005                                        # measured 0.32 % (1st), 0.31 % (2nd)
    none = np.max(np.abs(run(NoCompensation(dofs=X), r) - r)[last]) / A
    assert abs(none / abs(G - 1) - 1) < 1e-5 and none > 0.15     # measured 3.5e-6, 16.1 %: 51x the compensated


def test_inverse_discrete_form_is_the_first_order_extrapolation():
    dt, alpha = 1 / 1024, 36.0                # Chen and Ricles' values: T_d = 35 samples (2.84)
    d = int(alpha - 1)
    T = d * dt
    comp = D.InverseCompensation(X, dt, "discrete", T)
    assert comp.taps[:, 0].tolist() == [36.0, -35.0] and comp.info["alpha"] == [36.0]
    t = np.arange(3 * 1024) * dt
    r = A * np.sin(W1 * t)
    y, _ = pure_delay(comp, r, d)
    # closed form: y_k = r(t_k - T) + T (r(t_k - T) - r(t_k - T - dt))/dt, measured 1.0e-13 mm
    k = np.arange(d + 1, len(t))
    ref = A * np.sin(W1 * (t[k] - T)) + (T / dt) * A * (np.sin(W1 * (t[k] - T)) - np.sin(W1 * (t[k] - T - dt)))
    assert np.max(np.abs(y[k] - ref)) < 1e-11
    last = t >= 2.0
    err = np.max(np.abs(y - r)[last])
    z = np.exp(1j * W1 * dt)
    exact = A * abs(1 - z ** -d * (alpha - (alpha - 1) / z))
    assert abs(err / exact - 1) < 1e-5                        # measured 2.1e-6
    # leading order: A w^2 T (T + dt)/2 (2.37 % of A), against A w T (21 %) uncompensated; measured 0.13 % apart
    assert abs(err / (A * W1 ** 2 * T * (T + dt) / 2) - 1) < 0.005
    # the first-order form with a_m = b_m = 1/T_d is the same law (an invariant)
    same = D.InverseCompensation(X, dt, "first-order", a_m=1 / T)
    assert np.allclose(same.taps, comp.taps, rtol=1e-13, atol=0)
    assert np.allclose(open_loop(same, r), open_loop(comp, r), rtol=0, atol=1e-11)


# ----------------------------------------------------------------------------------------- estimators (2.85)-(2.87)

def _estimate(comp, r, d):
    n = len(r)
    uu, tau = np.zeros(n), np.zeros(n)
    u, yk = np.zeros(1), np.zeros(1)
    comp.reset()
    for k in range(n):
        yk[0] = uu[k - d] if k >= d else 0.0
        comp.step(r[k:k + 1], yk, u)
        uu[k] = u[0]
        tau[k] = comp.delay_estimate[0]
    return tau, uu


# |tau - 8 ms| over the last 2 s of 6 s, measured: ahmadizadeh 0.013 ms (sine), 0.10 ms (chirp); darby 0.0007 ms,
# 0.0038 ms; and the time after which it stays within 0.5 ms of it (from tau_0 = 0): 0.16 s, 0.10 s, 0.62 s, 1.0 s
@pytest.mark.parametrize("estimator,target,tol_ms,settle_s", [
    ("ahmadizadeh", "sine", 0.05, 0.3), ("ahmadizadeh", "chirp", 0.3, 0.3),
    ("darby", "sine", 0.003, 1.2), ("darby", "chirp", 0.015, 2.0)])
def test_delay_estimators_converge_to_a_pure_delay(estimator, target, tol_ms, settle_s):
    dt, d = 1e-3, 8                           # the plant: 8 ms of pure delay
    t = np.arange(6000) * dt
    r = (A * np.sin(W1 * t) if target == "sine"
         else A * np.sin(2 * np.pi * (0.5 * t + (2.0 - 0.5) * t ** 2 / (2 * 6.0))))     # 0.5 -> 2 Hz
    comp = D.AdaptiveDelayCompensation(X, dt, estimator, 3, 0.0, 0.05)
    tau, uu = _estimate(comp, r, d)
    T = d * dt
    assert np.max(np.abs(tau[t >= 4.0] - T)) * 1e3 < tol_ms
    far = np.nonzero(np.abs(tau - T) > 0.5e-3)[0]
    assert t[far[-1]] < settle_s
    assert comp.delay_estimate[0] == tau[-1]


def test_estimators_guard_division_and_clamp():
    dt = 1e-3
    # target and measurement at rest with an offset r - y = 0.1: y_k - y_{k-2} = 0 and r' = 0 -> no update, no NaN
    for est in D.ESTIMATORS:
        comp = D.AdaptiveDelayCompensation(X, dt, est, 3, 0.004, 0.05)
        r, y, u = np.full(1, 3.0), np.full(1, 2.9), np.zeros(1)
        for _ in range(100):
            comp.step(r, y, u)
            assert comp.delay_estimate[0] == 0.004 and u[0] == 3.0
    # a delay beyond max_delay_s: the estimate stops at the bound
    t = np.arange(4000) * dt
    for est in D.ESTIMATORS:
        comp = D.AdaptiveDelayCompensation(X, dt, est, 3, 0.0, 0.010)
        tau, _ = _estimate(comp, A * np.sin(W1 * t), 20)
        assert tau.max() == 0.010 and tau[-1] == 0.010


# ------------------------------------------------------------------------------------------------- afp (2.88)-(2.90)

def test_afp_reduces_the_error_of_a_pure_delay():
    dt, d = 1 / 1024, 10
    t = np.arange(3 * 1024) * dt
    r = A * np.sin(W1 * t)
    last = t >= 2.0
    err = np.max(np.abs(pure_delay(D.AdaptiveForwardPrediction(X, dt, steps=d), r, d)[0] - r)[last])
    none = np.max(np.abs(pure_delay(NoCompensation(dofs=X), r, d)[0] - r)[last])
    assert none / err > 300                   # measured 1064 (err 5.8e-4 mm against 0.61 mm)


def test_afp_reproduces_a_polynomial_of_its_order_exactly():
    dt = 1 / 1024
    t = np.arange(200) * dt
    q = 1.5 - 40.0 * t + 300.0 * t ** 2                    # a quadratic target
    for order, points, P, k_a in ((2, 4, 7.3, 1.2), (2, 9, 0.0, 1.0), (1, 3, 2.5, 1.0), (3, 5, 12.0, 0.8)):
        comp = D.AdaptiveForwardPrediction(X, dt, order, points, steps=P, k_a=k_a)
        u = open_loop(comp, q if order >= 2 else 1.5 - 40.0 * t)[:, 0]
        tf = t + P * dt
        want = k_a * (1.5 - 40.0 * tf + 300.0 * tf ** 2 if order >= 2 else 1.5 - 40.0 * tf)
        assert np.max(np.abs(u[points:] - want[points:])) < 1e-10      # measured <= 3.9e-13
    # second method: N = n = 3 on 4 points one step ahead is the 3rd-order Lagrange extrapolation with T_d = dt
    afp = D.AdaptiveForwardPrediction(X, dt, 3, 4, steps=1.0)
    assert np.allclose(afp.taps, D.PolynomialExtrapolation(X, dt, 3, dt).taps, rtol=0, atol=1e-12)
    # and a cubic is not reproduced by a quadratic fit (the invariant is not vacuous)
    c = t ** 3 * 1e4
    u = open_loop(D.AdaptiveForwardPrediction(X, dt, 2, 4, steps=5.0), c)[:, 0]
    assert np.max(np.abs(u[10:] - (t[10:] + 5 * dt) ** 3 * 1e4)) > 1e-6


# ------------------------------------------------------------------------------------------ registry, runs, errors

RUNS = {   # uniaxial example (benchmark plant, ~25 ms phase delay at 1-2 Hz), 2 s of El Centro at 10 %
    "polynomial": {"order": 3, "delay_s": 0.025},
    "lead": {"delay_s": 0.025, "alpha": 0.1},
    "inverse": {"delay_s": 0.025},
    "inverse:discrete": {"form": "discrete", "delay_s": 0.025},
    "adaptive-delay": {"estimator": "ahmadizadeh"},
    "adaptive-delay:darby": {"estimator": "darby"},
    "afp": {"delay_s": 0.025},
}


@pytest.fixture(scope="module")
def uniaxial_none():
    from marths.config import load_config
    from marths.procedures import hybrid_test

    cfg = load_config("examples/uniaxial.toml", {"record": {"duration": 2.0}, "compensation": {"mode": "none"}})
    return hybrid_test.run(cfg, write=False)


@pytest.mark.parametrize("case", list(RUNS))
def test_selectable_by_name_and_runs(case, uniaxial_none):
    import control as ct

    from marths import registry
    from marths.config import load_config
    from marths.procedures import hybrid_test

    name = case.split(":")[0]
    assert name in registry.names("compensator")
    cfg = load_config("examples/uniaxial.toml", {"record": {"duration": 2.0},
                                                 "compensation": {"mode": name, name: RUNS[case]}})
    res = hybrid_test.run(cfg, write=False)
    assert not res.aborted, res.abort_reason
    comp = res.blocks.compensator
    assert comp.name == name and res.summary["compensation"] == name
    assert res.design["compensator"] == name
    # measured NRMSE: none 5.54 %; polynomial 0.64, lead 0.92, inverse 0.53 (both forms), adaptive 0.84 / 0.94,
    # afp 0.50 %
    assert res.metrics["x"]["nrmse_pct"] < 1.5 < uniaxial_none.metrics["x"]["nrmse_pct"]
    if name == "adaptive-delay":
        # the estimate meets the plant's phase delay at 1-2 Hz (python-control: 24.96 ms at 1 Hz, 24.63 at 2 Hz);
        # measured 23.72 ms (ahmadizadeh: its gain kept within the delayed update's stability bound, still
        # converging after 2 s; 25.11 ms at the uncapped G = 0.1, which is unstable on the Chapter 7 test), 23.73 ms
        # (darby, still converging after 2 s)
        G = ct.tf([2.18384863e13], [29.13, 12590.60145864, 8421777.184035512, 2328489794.427235,
                                    543546586564.9324, 21675605752000.0])
        lag = -np.angle(G(1j * W1)) / W1
        assert abs(comp.delay_estimate[0] - lag) < 0.003
    else:
        sys = comp.lti()
        assert sys.ninputs == 2 and sys.noutputs == 1 and sys.dt == cfg["loop"]["dt"]


def test_build_from_a_dict_with_an_lti_plant():
    from marths.procedures import hybrid_test

    cfg = {"setup": {"kind": "actuators", "actuators": {"names": ["A1"], "dofs": ["x"], "stroke_mm": [[-50, 50]]}},
           "plant": {"model": "lti", "lti": {"num": [1.0], "den": [0.01, 1.0]}},
           "structure": {"model": "sdof", "f_n_hz": 2.0, "zeta": 0.05, "k_exp": 1.0, "k_num": 2.0},
           "record": {"duration": 0.5},
           "compensation": {"mode": "polynomial", "polynomial": {"order": 3, "delay_s": 0.01}}}
    blocks = hybrid_test.build(cfg)
    comp = blocks.compensator
    assert isinstance(comp, D.PolynomialExtrapolation) and comp.dofs.names == ("x",)
    assert blocks.design_info["order"] == [3] and blocks.design_info["delay_s"] == [0.01]
    dt = blocks.config["loop"]["dt"]
    assert np.allclose(comp.taps[:, 0], D.polynomial_taps(np.array([3]), np.array([0.01]), dt)[:, 0])


def _one_line(exc) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_bad_options_name_the_key():
    from marths.config import load_config

    with pytest.raises(ConfigError) as e:
        load_config("examples/uniaxial.toml", {"compensation": {"mode": "lead", "lead": {"alpha": 1.5}}})
    msg = _one_line(e)
    assert "compensation.lead.alpha" in msg and "(0, 1)" in msg
    cases = [
        ("lead", D.lead_factory, {"alpha": 0.0}, "compensation.lead.alpha", "(0, 1)"),
        ("lead", D.lead_factory, {"delay_s": 0.0}, "compensation.lead.delay_s", "(0, 1]"),
        ("polynomial", D.polynomial_factory, {"order": 5}, "compensation.polynomial.order", "[1, 4]"),
        ("polynomial", D.polynomial_factory, {"delay_s": -0.01}, "compensation.polynomial.delay_s", "[0, 1]"),
        ("polynomial", D.polynomial_factory, {"delay_s": [0.01, 0.02]}, "compensation.polynomial.delay_s",
         "one per DOF"),
        ("inverse", D.inverse_factory, {"form": "discrete", "a_m": 10.0}, "compensation.inverse.a_m",
         "first-order"),
        ("inverse", D.inverse_factory, {"form": "other"}, "compensation.inverse.form", "first-order, discrete"),
        ("adaptive-delay", D.adaptive_delay_factory, {"delay_s": 0.1, "max_delay_s": 0.05},
         "compensation.adaptive-delay.delay_s", "max_delay_s"),
        ("adaptive-delay", D.adaptive_delay_factory, {"estimator": "ahmadizadeh", "c_p": 1e-4},
         "compensation.adaptive-delay.c_p", "darby"),
        ("adaptive-delay", D.adaptive_delay_factory, {"learning_gain": 2.0},
         "compensation.adaptive-delay.learning_gain", "(0, 1]"),
        ("afp", D.afp_factory, {"order": 3, "points": 3}, "compensation.afp.points", "order + 1"),
        ("afp", D.afp_factory, {"steps": 4, "delay_s": 0.01}, "compensation.afp.steps", "give one"),
    ]
    for mode, factory, opts, key, allowed in cases:
        with pytest.raises(ConfigError) as e:
            factory(opts, ctx(mode=mode))
        msg = _one_line(e)
        assert key in msg and allowed in msg, msg


def test_a_long_fir_is_not_embedded_whole_in_the_record(tmp_path):
    # a 50 ms extrapolation at 4096 Hz is a 615-state FIR: the record says so instead of storing a 3 MB dense A
    import h5py

    from marths.config import load_config
    from marths.procedures.hybrid_test import EMBED_MAX_STATES, run

    r = run(load_config("examples/uniaxial.toml", {"compensation": {"mode": "polynomial", "polynomial": {
        "delay_s": 0.05}}, "record": {"duration": 0.5}, "output": {"dir": str(tmp_path), "figures": False}}))
    with h5py.File(r.output) as f:
        g = f["compensator"]
        assert len(g.keys()) == 0 and g.attrs["states"] > EMBED_MAX_STATES


def test_adaptive_delay_finishes_the_chapter7_test_with_the_plants_delay():
    """The thesis test with adaptive-delay (Ahmadizadeh, G = 0.1): the estimate settles at the plant's phase delay
    (python-control on the identified Cartesian plant: 18.13 ms at 1 Hz, 18.12-18.21 ms over 0.5-2 Hz) and no
    interlock trips. Measured: 17.88 ms, NPAE 4.09 % (none: 23.20 %); before the gain was kept within the delayed
    update's stability bound the estimate ran to 44 ms and the commands past 350 mm/s at 2.4 s."""
    import marths
    from marths.assembly.builtins import design_model
    from marths.control import design

    res = marths.run(None, {"compensation": {"mode": "adaptive-delay"}}, write=False)
    assert res.summary["executive"]["interlock"] == "" and not res.aborted
    assert res.summary["metrics"]["ux"]["npae_pct"] < 0.3 * 23.2
    P = design.setup_plant(res.blocks.setup, design_model(res.blocks.plant), 1e-3)
    g = P.freqresp([1.0])[0][0, 0]
    lag = -np.angle(g) / (2 * np.pi)
    assert abs(res.blocks.compensator.delay_estimate[0] - lag) < 1e-3


def test_compare_reports_a_compensator_that_refuses_the_test_and_runs_the_others(tmp_path, capsys):
    """A compensator whose factory refuses the setup (one line, ConfigError) is reported as refused in
    `marths compare`, not as a run; the others run; exit 2 (marths compare --help)."""
    import json

    import marths
    from marths import registry
    from marths.cli.parser import main
    from marths.errors import ConfigError

    def refuser(options, ctx):
        raise ConfigError("refuser: this compensator serves one-actuator setups only")

    registry.register("compensator", "refuser", refuser, doc="refuses every platform test")
    try:
        rc = main(["compare", "--compensators", "none,refuser", "--duration", "0.3", "--json", "-q", "--no-figures",
                   "--output", str(tmp_path)])
    finally:
        registry.unregister("compensator", "refuser")
    out = json.loads(capsys.readouterr().out)
    assert rc == 2
    assert out["compensators"]["refuser"]["refused"] is True
    assert "one-actuator setups only" in out["compensators"]["refuser"]["reason"]
    assert out["compensators"]["none"]["npae_pct"] > 0 and "refuser" not in out
    assert marths.registry.names("compensator").count("refuser") == 0
