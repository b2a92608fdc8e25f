"""The integrator library (thesis Section 2.3) against theory on the SDOF and against scipy references on MDOF models.

* order of accuracy: error slope of damped free vibration against the closed form, dt = 8, 4, 2, 1 ms;
* spectral radius and period elongation of the amplification matrix (built numerically from each scheme's one-step
  map) against published closed forms: CDM unstable beyond omega dt = 2, average acceleration rho = 1 and
  T/T0 = Omega / (2 atan(Omega/2)), HHT rho_inf = (1 + alpha)/(1 - alpha), KR-alpha rho_inf, RK4
  |R(i Omega)|^2 = 1 - Omega^6/72 + Omega^8/576, Rosenbrock |R(i Omega)| of their stability functions;
* energy conservation of the average acceleration method;
* a 3-story shear building under El Centro against a fine-step solve_ivp reference (peak roof within 1 %), a
  Bouc-Wen shear building against solve_ivp with z in the state (within 2 %);
* the hybrid adapter: the Chapter 7 SDOF with rk4 is bit-for-bit the existing SDOFSubstructure; a partitioned
  structure coupled to an ideal linear experimental part reproduces the reference structure.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from marths.errors import ConfigError
from marths.procedures.simulate import simulate
from marths.records import load_record, prepare_record
from marths.substructure import SDOFParameters, SDOFSubstructure
from marths.substructure.hybrid import NumericalSubstructure
from marths.substructure.laws import BoucWen
from marths.substructure.models import StructuralModel, partition, sdof_chapter7, shear_building
from marths.substructure.schemes import (INTEGRATORS, UNCONDITIONALLY_STABLE, describe, make_integrator,
                                         spectral_properties)

NAMES = list(INTEGRATORS)
ORDER = {name: INTEGRATORS[name].order for name in NAMES}


def test_registry_names_and_descriptions():
    assert NAMES == ["cdm", "newmark", "newmark-explicit", "hht", "chang", "os", "alpha-os", "cr", "kr-alpha",
                     "rk4", "rosenbrock2", "rosenbrock3"]
    for name, text in describe().items():
        assert "\n" not in text and "order" in text and "stable" in text, name
    assert set(UNCONDITIONALLY_STABLE) == {"newmark", "hht", "chang", "os", "alpha-os", "cr", "kr-alpha",
                                           "rosenbrock2", "rosenbrock3"}
    model = sdof_chapter7()
    with pytest.raises(ConfigError, match="unknown integrator 'rk5'"):
        make_integrator("rk5", model, 1e-3)
    with pytest.raises(ConfigError, match="has no parameter 'rho'"):
        make_integrator("kr-alpha", model, 1e-3, rho=0.5)
    with pytest.raises(ConfigError, match="rho_inf"):
        make_integrator("kr-alpha", model, 1e-3, rho_inf=1.5)
    with pytest.raises(ConfigError, match=r"alpha = -0.5 out of range \[-1/3, 0\]"):
        make_integrator("hht", model, 1e-3, alpha=-0.5)
    with pytest.raises(ConfigError, match="dt"):
        make_integrator("cr", model, 0.0)


# ------------------------------------------------------------------------------------ free vibration, order
M1, W1, Z1 = 1.0, 4 * np.pi, 0.05  # f_n = 2 Hz, 5 % damping
SDOF = StructuralModel([[M1]], [[W1 * W1 * M1]], [[2 * Z1 * W1 * M1]])


def free_vibration_error(name, dt, T=2.0, u0=1.0, v0=0.5, **params):
    it = make_integrator(name, SDOF, dt, **params)
    it.reset(u0=[u0], v0=[v0])
    n = int(round(T / dt))
    p, f = np.zeros(1), np.zeros(0)
    u = np.empty(n)
    for i in range(n):
        it.step(p, f)
        u[i] = it.u[0]
    t = dt * np.arange(1, n + 1)
    wd = W1 * np.sqrt(1 - Z1**2)
    exact = np.exp(-Z1 * W1 * t) * (u0 * np.cos(wd * t) + (v0 + Z1 * W1 * u0) / wd * np.sin(wd * t))
    return np.abs(u - exact).max() / u0


# max error over 2 s at dt = 1 ms (omega dt = 0.0126) against the closed form, relative to u0 (measured); the slopes
# over dt = 8, 4, 2, 1 ms are within 0.014 of the order for every scheme (kr-alpha rho_inf 0.5: 2.014, 2.007, 2.004)
FREE_VIBRATION = [("cdm", {}, 4.99e-5), ("newmark", {}, 9.72e-5), ("newmark-explicit", {}, 4.99e-5),
                  ("hht", {}, 1.22e-4), ("chang", {}, 9.72e-5), ("os", {}, 9.90e-5), ("alpha-os", {}, 1.24e-4),
                  ("cr", {}, 9.64e-5), ("kr-alpha", {}, 1.45e-4), ("rk4", {}, 1.54e-9),
                  ("rosenbrock2", {}, 4.72e-5), ("rosenbrock3", {}, 3.79e-7), ("kr-alpha", {"rho_inf": 0.0}, 5.34e-4),
                  ("kr-alpha", {"rho_inf": 1.0}, 9.64e-5), ("hht", {"alpha": -1 / 3}, 1.46e-4),
                  ("alpha-os", {"alpha": -1 / 3}, 1.50e-4)]


def test_free_vibration_table_covers_every_scheme():
    assert {name for name, _, _ in FREE_VIBRATION} == set(NAMES)


@pytest.mark.parametrize("name,params,measured", FREE_VIBRATION)
def test_order_of_accuracy_and_closed_form_free_vibration(name, params, measured):
    errs = [free_vibration_error(name, dt, **params) for dt in (8e-3, 4e-3, 2e-3, 1e-3)]
    slopes = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(slopes - ORDER[name]) < 0.05), (name, slopes)
    assert errs[-1] < 3 * measured, (name, errs[-1])


# ------------------------------------------------------------------------------------- spectral analysis
def rho(name, Om, **kw):
    return spectral_properties(name, Om, **kw)["rho"]


@pytest.mark.parametrize("name", ["cdm", "newmark-explicit"])
def test_cdm_spectral_radius_and_stability_limit(name):
    for Om in np.linspace(0.01, 1.99, 25):
        sp = spectral_properties(name, Om)
        # measured: rho 3.3e-16, period ratio 6.1e-13 (cdm) / 4.4e-16 (newmark-explicit) from the closed forms
        assert sp["rho"] == pytest.approx(1.0, abs=1e-14)
        assert sp["period_ratio"] == pytest.approx(Om / (2 * np.arcsin(Om / 2)), rel=3e-12)  # period shortening
    for Om in (2.01, 2.5, 4.0, 10.0):  # published: |lambda| = Omega^2/2 - 1 + Omega sqrt(Omega^2/4 - 1) > 1
        assert rho(name, Om) == pytest.approx(Om**2 / 2 - 1 + Om * np.sqrt(Om**2 / 4 - 1), rel=1e-14)  # measured 0
        assert rho(name, Om) > 1.0


def test_cdm_time_domain_unstable_beyond_omega_dt_2():
    for Om, grows in ((1.95, False), (2.05, True)):
        it = make_integrator("cdm", StructuralModel([[1.0]], [[Om**2]]), 1.0)
        it.reset(u0=[1.0])
        peak = 0.0
        for _ in range(400):
            it.step(np.zeros(1), np.zeros(0))
            peak = max(peak, abs(it.u[0]))
        assert (peak > 1e6) == grows and (peak < 2.0 or grows)


@pytest.mark.parametrize("name", ["newmark", "chang", "os", "cr"])
def test_average_acceleration_family_no_dissipation_and_period(name):
    """rho = 1 for every Omega; T/T0 = Omega / (2 atan(Omega/2)), the trapezoidal rule's closed form (measured:
    rho within 1.6e-15, the period ratio within 1.5e-12 (newmark), 2.4e-13 (chang), 4.4e-16 (os, cr))."""
    for Om in np.logspace(-2, 4, 25):
        sp = spectral_properties(name, Om)
        assert sp["rho"] == pytest.approx(1.0, abs=1e-14), (name, Om)
        if Om < 50:
            assert sp["period_ratio"] == pytest.approx(Om / (2 * np.arctan(Om / 2)), rel=5e-12), (name, Om)


def test_newmark_linear_acceleration_stability_limit():
    """beta = 1/6, gamma = 1/2 (linear acceleration): stable for Omega <= 2 sqrt(3)."""
    lim = 2 * np.sqrt(3)
    assert rho("newmark", lim - 1e-3, beta=1 / 6) <= 1 + 1e-12 < rho("newmark", lim + 1e-3, beta=1 / 6)
    with pytest.raises(ConfigError, match="newmark-explicit"):
        make_integrator("newmark", SDOF, 1e-3, beta=0.0)


@pytest.mark.parametrize("name", ["hht", "alpha-os"])
@pytest.mark.parametrize("alpha", [0.0, -0.05, -0.1, -0.2, -1 / 3])
def test_hht_rho_inf(name, alpha):
    # Omega = 1e7 stands for infinity: measured within 1.7e-5 of the limit (alpha = -1/3), 1e-13 otherwise
    assert rho(name, 1e7, alpha=alpha) == pytest.approx((1 + alpha) / (1 - alpha), abs=5e-5)
    r = [rho(name, Om, alpha=alpha) for Om in np.logspace(-3, 7, 41)]
    # monotone decreasing: dissipation grows with Omega (measured: max rho - 1 = 4.4e-16, increments <= 1.3e-15)
    assert max(r) <= 1 + 1e-14 and np.all(np.diff(r) <= 1e-14)


@pytest.mark.parametrize("rho_inf", [0.0, 0.25, 0.5, 0.75, 1.0])
def test_kr_alpha_rho_inf(rho_inf):
    # Omega = 1e7 stands for infinity: measured within 2.2e-5 of the limit
    assert rho("kr-alpha", 1e7, rho_inf=rho_inf) == pytest.approx(rho_inf, abs=5e-5)
    # rho_inf = 1: alpha3 = I/2 gives a spurious root at -1 for every Omega, which meets the principal pair near -1
    # at large Omega; eigvals resolves that nearly triple root to ~eps^(1/3) only (measured max rho - 1 = 8.1e-8;
    # below 1 for rho_inf < 1)
    r = [rho("kr-alpha", Om, rho_inf=rho_inf) for Om in np.logspace(-3, 5, 33)]
    assert max(r) <= 1 + (1e-12 if rho_inf < 1 else 3e-7)
    # rho_inf = 1 is CR (2.56-2.66): no dissipation (measured min rho - 1 = -1.1e-16)
    if rho_inf == 1.0:
        assert min(r) == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize("name", UNCONDITIONALLY_STABLE)
@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_unconditionally_stable_schemes(name, zeta):
    r = [rho(name, Om, zeta=zeta) for Om in np.logspace(-3, 7, 51)]
    assert max(r) <= 1 + 1e-13, name  # measured max rho - 1 <= 1.6e-15


def test_rk4_spectral_radius_closed_form():
    for Om in np.linspace(0.05, 3.2, 40):
        assert rho("rk4", Om) == pytest.approx(np.sqrt(1 - Om**6 / 72 + Om**8 / 576), rel=3e-15)  # measured 6.7e-16
    assert rho("rk4", 2 * np.sqrt(2) - 1e-3) < 1 < rho("rk4", 2 * np.sqrt(2) + 1e-3)


def _ros_R(name, z):
    if name == "rosenbrock2":
        g = 1 - 1 / np.sqrt(2)
        return (1 + (1 - 2 * g) * z + (g * g - 2 * g + 0.5) * z * z) / (1 - g * z) ** 2
    g = 0.43586652150845899942
    c = [1, 1 - 3 * g, 0.5 - 3 * g + 3 * g * g, 1 / 6 - 1.5 * g + 3 * g * g - g**3]
    return (c[0] + c[1] * z + c[2] * z**2 + c[3] * z**3) / (1 - g * z) ** 3


@pytest.mark.parametrize("name", ["rosenbrock2", "rosenbrock3"])
def test_rosenbrock_stability_function_and_l_stability(name):
    for Om in np.logspace(-2, 3, 30):
        # measured 8.1e-12 (rosenbrock2), 2.2e-11 (rosenbrock3) relative
        assert rho(name, Om) == pytest.approx(abs(_ros_R(name, 1j * Om)), rel=1e-10, abs=1e-12)
    assert abs(_ros_R(name, -1e12)) < 1e-9  # the published function is L-stable: R(-inf) = 0
    assert rho(name, 1e7) < 2e-6  # ~ 1/Omega: measured 4.8e-7 (rosenbrock2), 2.9e-7 (rosenbrock3)


def test_period_elongation_average_acceleration_from_free_vibration():
    Om = 0.3
    it = make_integrator("newmark", StructuralModel([[1.0]], [[Om**2]]), 1.0)
    it.reset(u0=[1.0])
    u = [1.0]
    for _ in range(2200):
        it.step(np.zeros(1), np.zeros(0))
        u.append(it.u[0])
    u = np.array(u)
    i = np.flatnonzero((u[:-1] > 0) & (u[1:] <= 0))  # downward zero crossings, linearly interpolated
    tc = i + u[i] / (u[i] - u[i + 1])
    T_num = (tc[-1] - tc[0]) / (len(tc) - 1)
    # = 1.00747; measured 1.1e-6 relative (the linear interpolation of the zero crossings)
    assert T_num / (2 * np.pi / Om) == pytest.approx(Om / (2 * np.arctan(Om / 2)), rel=5e-6)


def test_average_acceleration_conserves_energy():
    model = shear_building(3, 0.1, 100.0, damping="none")
    M, K = model.M, model.K
    it = make_integrator("newmark", model, 0.01)  # omega_3 dt = 0.57
    it.reset(u0=[1.0, -2.0, 3.0], v0=[10.0, 0.0, -5.0])

    def energy():
        return 0.5 * it.v @ M @ it.v + 0.5 * it.u @ K @ it.u

    E0 = energy()
    drift = 0.0
    for _ in range(20000):
        it.step(np.zeros(3), np.zeros(1))
        drift = max(drift, abs(energy() - E0) / E0)
    assert drift < 5e-14  # measured 1.3e-14 over 20000 steps: round-off only


# --------------------------------------------------------------------------------- shear buildings, El Centro
DT = 1e-3


@pytest.fixture(scope="module")
def elcentro():
    return prepare_record(load_record("elcentro_1940_ns"), DT, 1.0, duration=10.0)


def _reference(model, ag, z_law=None, rtol=1e-10):
    """solve_ivp (DOP853) with ag linear between the samples; for Bouc-Wen stories z is in the state."""
    n = model.n_dof
    C, K = model.C, model.K
    minv = 1.0 / np.diag(model.M)  # lumped masses, iota = 1
    slope = np.diff(ag) / DT
    out = np.empty(2 * n if z_law is None else 3 * n)

    def rhs(t, x):
        i = min(int(t / DT), ag.size - 2)
        a_g = ag[i] + slope[i] * (t - i * DT)
        u, v = x[:n], x[n:2 * n]
        out[:n] = v
        if z_law is None:
            out[n:] = -a_g - minv * (C @ v + K @ u)
        else:
            k, uy, al, be, ga, ne = z_law
            z = x[2 * n:]
            s = al * k * np.diff(u, prepend=0.0) + (1 - al) * k * uy * z  # story forces of the drifts
            dd = np.diff(v, prepend=0.0)
            az = np.abs(z)
            out[n:2 * n] = -a_g - minv * (C @ v + s - np.append(s[1:], 0.0))
            out[2 * n:] = (dd - be * np.abs(dd) * az ** (ne - 1) * z - ga * dd * az ** ne) / uy
        return out.copy()

    t = DT * np.arange(ag.size)
    sol = solve_ivp(rhs, (0, t[-1]), np.zeros(out.size), method="DOP853", rtol=rtol, atol=rtol, t_eval=t)
    assert sol.status == 0
    return np.abs(sol.y[:n]).max(axis=1)


@pytest.fixture(scope="module")
def linear_building(elcentro):
    model = shear_building(3, 0.1, 100.0, 0.05)  # f = 2.24, 6.28, 9.07 Hz; Rayleigh 5 % at modes 1, 2
    return model, _reference(model, elcentro)


# largest relative error of the three peak floor displacements at dt = 1 ms (measured); the issue asked for 1 %
LINEAR_PEAK_ERR = {"cdm": 1.32e-5, "newmark": 9.61e-5, "newmark-explicit": 1.32e-5, "hht": 1.18e-4, "chang": 1.48e-4,
                   "os": 1.48e-4, "alpha-os": 1.81e-4, "cr": 1.48e-4, "kr-alpha": 2.29e-4, "rk4": 1.1e-8,
                   "rosenbrock2": 4.65e-5, "rosenbrock3": 9.52e-7}


@pytest.mark.parametrize("name", NAMES)
def test_three_story_linear_elcentro_peak_roof(name, linear_building, elcentro):
    model, ref = linear_building
    res = simulate(model, name, elcentro, DT)
    assert res["stable"]
    err = np.abs(res["peak_displacement"] / ref - 1)
    assert np.all(err < 3 * LINEAR_PEAK_ERR[name]), (name, err)


BW = (100.0, 8.0, 0.1, 0.5, 0.5, 1.0)  # k (kN/mm), u_y = fy/k (mm), alpha, beta, gamma, n


@pytest.fixture(scope="module")
def bouc_wen_building(elcentro):
    k, uy, al, be, ga, ne = BW
    law = BoucWen(k, k * uy, al, be, ga, ne, size=3)
    model = shear_building(3, 0.1, law=law, zeta=0.05)
    ag = elcentro[:8001]  # the peaks are at t = 2.2 s
    return model, ag, _reference(model, ag, BW, rtol=1e-9)


# largest relative error of the three peaks against the reference (measured); the issue asked for 2 %
BOUC_WEN_PEAK_ERR = {"cdm": 1.49e-5, "newmark": 1.05e-5, "newmark-explicit": 1.49e-5, "hht": 1.02e-5,
                     "chang": 4.49e-5, "os": 4.41e-5, "alpha-os": 5.54e-5, "cr": 4.41e-5, "kr-alpha": 8.07e-5,
                     "rk4": 3.23e-6, "rosenbrock2": 1.98e-5, "rosenbrock3": 6.27e-6}


@pytest.mark.parametrize("name", NAMES)
def test_bouc_wen_building_against_fine_reference(name, bouc_wen_building):
    model, ag, ref = bouc_wen_building
    res = simulate(model, name, ag, DT)
    assert res["stable"]
    assert ref[0] > 3 * BW[1]  # the first story yields well beyond u_y (drift 30.5 mm = 3.8 u_y)
    err = np.abs(res["peak_displacement"] / ref - 1)
    assert np.all(err < 3 * BOUC_WEN_PEAK_ERR[name]), (name, err)


def test_newton_iterations_converge_on_bouc_wen(bouc_wen_building):
    model, ag, _ = bouc_wen_building
    a = simulate(model, "hht", ag[:4000], DT, iterations=3)
    b = simulate(model, "hht", ag[:4000], DT, iterations=10)
    assert np.abs(a["u"] - b["u"]).max() < 1e-14 * np.abs(b["u"]).max()  # measured 1.1e-15: converged in 3


@pytest.mark.parametrize("storage", ["dense", "banded"])
@pytest.mark.parametrize("name", NAMES)
def test_banded_and_dense_storage_agree(name, storage):
    law = BoucWen(100.0, 200.0, 0.1, size=30)
    ag = 2000 * np.sin(2 * np.pi * 1.3 * DT * np.arange(1500))
    ref = None
    for model in (shear_building(30, 0.1, 100.0, 0.05), shear_building(30, 0.1, law=law, zeta=0.05)):
        res = simulate(model, name, ag, DT, storage=storage)
        res_d = simulate(model, name, ag, DT, storage="dense")
        ref = res_d["u"]
        # measured (banded against dense, relative): 5.3e-12 (cdm), 2.6e-14 (rk4), <= 1.2e-15 for the others
        tol = {"cdm": 2e-11, "rk4": 1e-13}.get(name, 5e-15)
        assert np.abs(res["u"] - ref).max() <= tol * np.abs(ref).max()


# ---------------------------------------------------------------------------------------- hybrid adapter
@pytest.mark.parametrize("params,dof", [(SDOFParameters(), 0), (SDOFParameters(c=0.023), 2)])
def test_chapter7_rk4_adapter_is_the_sdof_substructure_bit_for_bit(params, dof):
    """With the ground acceleration held over the step (ag_next = ag) the loop's adapter is the Chapter 7 RK4
    substructure; the interpolated and the held propagators agree to rounding (measured 2e-16 relative)."""
    from marths.platform.signals import PLATFORM_DOFS

    old = SDOFSubstructure(params, DT, interface_dof=dof)
    new = NumericalSubstructure(sdof_chapter7(params, dof), "rk4", DT, dofs=PLATFORM_DOFS)
    assert new.n_state == old.n_state == 2
    ag = prepare_record(load_record("elcentro"), DT, 0.1, duration=8.0)
    rng = np.random.default_rng(3)
    for k in range(ag.size):
        f = rng.normal(size=6) * 0.2
        a = ag[k:k + 1]
        old.step(a, a, f)
        new.step(a, a, f)
        assert np.allclose(old.target, new.target, rtol=1e-12, atol=1e-14), k
        assert np.allclose(old.state, new.state, rtol=1e-12, atol=1e-12), k
    new.reset()
    assert not new.target.any() and not new.state.any()


def test_adapter_cartesian_transformation_compatibility_and_equilibrium():
    """Two interface DOFs driving rotated Cartesian directions: target = T^T u_if, f_if = T f_cart."""
    c, s = np.cos(0.3), np.sin(0.3)
    T = np.zeros((2, 6))
    T[0, :2] = (c, s)
    T[1, 5] = 1.0  # second interface DOF drives r_z
    from marths.platform.signals import PLATFORM_DOFS

    model = shear_building(3, 0.1, 100.0, 0.05, interface_dofs=[0, 2], cartesian_map=T)
    sub = NumericalSubstructure(model, "cr", DT, dofs=PLATFORM_DOFS)
    integ = make_integrator("cr", model, DT)
    rng = np.random.default_rng(0)
    for _ in range(200):
        f_cart = rng.normal(size=6)
        ag = rng.normal() * 100
        sub.step(np.array([ag]), np.array([ag]), f_cart)
        integ.step_ground(ag, T @ f_cart)
        assert np.allclose(sub.state[:3], integ.u, rtol=1e-14, atol=0)
        assert np.allclose(sub.target, T.T @ integ.u[[0, 2]], rtol=1e-14, atol=1e-300)
    # power is preserved through the map: f_cart . target = f_if . u_if
    assert f_cart @ sub.target == pytest.approx((T @ f_cart) @ sub.u[[0, 2]], rel=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_partitioned_structure_with_ideal_experimental_part_reproduces_reference(name, elcentro):
    """Compatibility (2.6) and equilibrium (2.9): numerical part + f_if = K^E u_if is the reference structure."""
    ref_model = shear_building(3, 0.1, 100.0, 0.05, interface_dofs=[0])
    part = partition(ref_model, k_exp=40.0)  # 40 of the 100 kN/mm first story is the specimen (7.12)-(7.13)
    ag = elcentro[:6000]
    ref = simulate(part.reference, name, ag, DT)
    hyb = simulate(part, name, ag, DT)  # k_exp defaults to K^E: the predictor of implicit schemes is exact
    # measured <= 2.3e-15 relative for every scheme: f_if = K^E u_if closes the loop exactly
    assert np.abs(hyb["u"] - ref["u"]).max() < 1e-14 * np.abs(ref["u"]).max()


def test_lagged_interface_force_still_tracks_reference(elcentro):
    """Without a stiffness estimate (k_exp = 0) the implicit schemes hold f over the step: a one-step lag of the
    specimen force, i.e. negative damping ~ (k^E/k0) omega dt / 2 = 0.3 %: the peaks grow (measured: newmark
    +1.37 to +1.42 %, rk4 and rosenbrock2 +0.67 to +0.69 % on the three floors)."""
    part = partition(shear_building(3, 0.1, 100.0, 0.05), k_exp=40.0)
    ag = elcentro[:6000]
    ref = simulate(part.reference, "newmark", ag, DT)["peak_displacement"]
    for name, measured in (("newmark", 0.0142), ("rk4", 0.0069), ("rosenbrock2", 0.0069)):
        growth = simulate(part, name, ag, DT, k_exp=0.0)["peak_displacement"] / ref - 1
        assert np.all(growth > 0) and np.all(growth < 2 * measured), (name, growth)


def test_simulate_reports_instability():
    model = shear_building(3, 0.1, 1e6, 0.0, damping="none")  # omega_3 dt >> 2 for the CDM
    res = simulate(model, "cdm", np.full(500, 100.0), DT)
    assert not res["stable"] and res["steps"] < 500
    ok = simulate(model, "cr", np.full(500, 100.0), DT)
    assert ok["stable"] and ok["step_us_median"] > 0


# ---------------------------------------------------------------- the load at the end of the step (ag_next)
M2 = np.array([[2.0, 0.3], [0.3, 1.0]])  # full mass: the dense RK4 propagator and the stage path both run
K2 = np.array([[300.0, -120.0], [-120.0, 120.0]])  # omega = 6.35, 16.7 rad/s
MODEL2 = StructuralModel(M2, K2, 0.02 * K2 + 0.1 * M2, iota=[1.0, 0.5])


def _lsim_reference(model, ag, dt):
    """scipy.signal.lsim of M u'' + C u' + K u = -M_g iota ag(t), ag linear between the samples (its default)."""
    from scipy import signal

    n = model.n_dof
    M, C, K = model.M, model.C, model.K
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    ng = model.iota_matrix.shape[1]
    B = np.vstack([np.zeros((n, ng)), -np.linalg.solve(M, model.ground_mass @ model.iota_matrix)])
    t = dt * np.arange(ag.shape[0])
    _, y, _ = signal.lsim((A, B, np.hstack([np.eye(n), np.zeros((n, n))]), np.zeros((n, ng))), ag, t)
    return y.reshape(ag.shape[0], n)


def _ground_run(name, model, ag, dt, interpolate, **params):
    it = make_integrator(name, model, dt, **params)
    U = np.zeros((ag.shape[0], model.n_dof))
    f = np.zeros(model.n_if)
    for k in range(ag.shape[0] - 1):
        it.step_ground(ag[k], f, ag[k + 1] if interpolate else None)
        U[k + 1] = it.u
    return U


def _ag(t):
    return 1000 * (np.sin(2 * np.pi * 1.5 * t) + 0.6 * np.sin(2 * np.pi * 3.7 * t + 0.4))


def _errors(name, interpolate, dts=(0.01, 0.005, 0.0025), T=3.0, **params):
    out = []
    for dt in dts:
        ag = _ag(dt * np.arange(int(round(T / dt)) + 1))
        y = _lsim_reference(MODEL2, ag, dt)
        out.append(np.abs(_ground_run(name, MODEL2, ag, dt, interpolate, **params) - y).max() / np.abs(y).max())
    out = np.array(out)
    return out, np.log2(out[:-1] / out[1:])


# scheme, params, order with ag_next (measured slopes over dt = 10, 5, 2.5 ms), error at 2.5 ms (measured)
INTERPOLATED = [
    ("rk4", {"storage": "dense"}, 4, 6.0e-9),  # the one-matrix form x+ = Phi x + G0 p_k + G1 p_k+1: 4.02, 4.01
    ("rk4", {"storage": "banded"}, 4, 6.0e-9),  # the four stages at c = 0, 1/2, 1/2, 1: 4.02, 4.01
    ("rosenbrock3", {}, 3, 6.9e-7),  # 2.99, 3.00 (2 without the f_t term: 1.0e-5 at 2.5 ms)
    ("rosenbrock2", {}, 2, 7.5e-5),  # 2.00, 2.00
    ("newmark", {}, 2, 1.6e-4),  # 2.00, 2.00
    ("hht", {}, 2, 2.0e-4),  # 2.00, 2.00
]


@pytest.mark.parametrize("name,params,order,err", INTERPOLATED)
def test_ag_next_against_lsim_of_the_interpolated_input(name, params, order, err):
    """lsim interpolates the input linearly between samples: exactly the input the schemes see with ag_next.

    Held (no ag_next) the load lags: first order, 1.05e-2 (rk4) to 2.1e-2 (newmark) at 2.5 ms (measured)."""
    e, slope = _errors(name, True, **params)
    assert np.all(np.abs(slope - order) < 0.1), (name, e, slope)  # measured within 0.018 of the order
    assert e[-1] < 3 * err, (name, e)
    held, hslope = _errors(name, False, **params)
    assert np.all(np.abs(hslope - 1) < 0.05), (name, held, hslope)  # measured 0.9997-1.0124
    # the ratio falls as dt (2nd order) or faster; at 2.5 ms measured 0.011 (hht), 0.0074 (newmark), 7e-3 (ros2),
    # 6.5e-5 (ros3)
    assert e[-1] < 0.03 * held[-1], (name, e, held)
    if order == 4:
        assert e[-1] < 2e-6 * held[-1]  # measured 5.7e-7


@pytest.mark.parametrize("name", ["cdm", "newmark-explicit", "chang", "cr", "kr-alpha", "os", "alpha-os"])
def test_ag_next_is_ignored_by_schemes_that_use_the_load_at_t_k(name):
    ag = _ag(0.005 * np.arange(400))
    a = _ground_run(name, MODEL2, ag, 0.005, False)
    b = _ground_run(name, MODEL2, ag, 0.005, True)
    assert np.array_equal(a, b) and not make_integrator(name, MODEL2, 0.005).next_load


# ---------------------------------------------------------------------------- several ground components
@pytest.mark.parametrize("mass", ["lumped", "full"])
def test_two_ground_components_against_lsim_with_two_inputs(mass):
    """iota (3, 2): two ground components (x, y) acting on three DOFs, with a ground mass other than M."""
    M = np.diag([0.2, 0.15, 0.1]) if mass == "lumped" else np.array([[0.2, 0.02, 0], [0.02, 0.15, 0.01],
                                                                       [0, 0.01, 0.1]])
    K = np.array([[150.0, -60.0, 0.0], [-60.0, 110.0, -50.0], [0.0, -50.0, 50.0]])
    iota = np.array([[1.0, 0.0], [1.0, 0.5], [0.2, 1.0]])
    model = StructuralModel(M, K, 0.01 * K, iota=iota, ground_mass=[0.25, 0.15, 0.12])
    assert model.n_ground == 2 and model.iota.shape == (3, 2)
    dt = 0.002
    t = dt * np.arange(2001)
    ag = np.column_stack([_ag(t), 800 * np.sin(2 * np.pi * 2.3 * t) * np.cos(2 * np.pi * 0.7 * t)])
    y = _lsim_reference(model, ag, dt)
    scale = np.abs(y).max()
    # relative error at dt = 2 ms, omega_max dt = 0.07 (measured for the lumped / full mass)
    for name, params, interpolate, bound in (("rk4", {}, True, 1e-7),  # 3.0e-8 / 2.7e-8
                                             ("rk4", {"storage": "banded"}, True, 1e-7),  # 3.0e-8 / 2.7e-8
                                             ("rosenbrock3", {}, True, 1e-5),  # 3.1e-6 / 3.4e-6
                                             ("newmark", {}, True, 1.5e-3),  # 4.1e-4 / 4.5e-4
                                             ("cr", {}, False, 1.5e-3),  # 4.7e-4 / 4.9e-4
                                             ("rk4", {}, False, 3e-2)):  # held: 1.1e-2 / 1.0e-2
        err = np.abs(_ground_run(name, model, ag, dt, interpolate, **params) - y).max() / scale
        assert err < bound, (name, params, interpolate, err)
    it = make_integrator("rk4", model, dt)
    with pytest.raises(ValueError, match="2 components"):
        it.step_ground(1.0, np.zeros(0))


# ------------------------------------------------------------------------------------ plug-in integrators
def test_make_integrator_with_a_registered_plug_in():
    import marths.registry
    from marths.substructure.integrators import CentralDifference

    class MyScheme(CentralDifference):
        name = "my-scheme"
        describe = "a plug-in: the central difference under another name (explicit, 2nd order, conditionally stable)"

        def __init__(self, model, dt, *, gain: float = 1.0, **kw):
            self.gain = float(gain)
            super().__init__(model, dt, **kw)

    model = sdof_chapter7()
    with pytest.raises(ConfigError, match="unknown integrator 'my-scheme'"):
        make_integrator("my-scheme", model, 1e-3)
    marths.registry.register_integrator("my-scheme", MyScheme)
    try:
        it = make_integrator("my-scheme", model, 1e-3, gain=2.0, storage="dense")
        assert type(it) is MyScheme and it.gain == 2.0 and it.storage == "dense"
        assert describe("my-scheme") == MyScheme.describe
        ag = prepare_record(load_record("elcentro"), DT, 0.1, duration=1.0)
        ref = make_integrator("cdm", model, 1e-3)
        for k in range(ag.size):
            it.step_ground(ag[k], np.zeros(1))
            ref.step_ground(ag[k], np.zeros(1))
        assert np.array_equal(it.u, ref.u)
        with pytest.raises(ConfigError, match="has no parameter 'bogus'"):
            make_integrator("my-scheme", model, 1e-3, bogus=1)
        with pytest.raises(ConfigError, match=r"unknown integrator 'rk5' \(known: cdm, .*rosenbrock3, my-scheme\)"):
            make_integrator("rk5", model, 1e-3)
        assert type(make_integrator("RK4", model, 1e-3)).__name__ == "RK4"  # built-in names come first
    finally:
        marths.registry.unregister("integrator", "my-scheme")
    assert "my-scheme" not in marths.registry.names("integrator")
    with pytest.raises(ConfigError, match="unknown integrator 'my-scheme'"):
        make_integrator("my-scheme", model, 1e-3)
