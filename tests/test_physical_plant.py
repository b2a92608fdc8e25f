"""The physical LBCB (issue 5): rest state, stability, plant check against (5.115)-(5.120), Section 5.6.2 effects,
the steel column (elastic at 10 % El Centro, yielding at 20 %), capacity (7.24)-(7.30) at 20 % vs 60 %, supply sag,
DAQ converters and delays."""

import numpy as np
import pytest

from marths.metrics.capacity import capacity_analysis, central_velocity
from marths.plant.base import Plant
from marths.plant.column import ColumnParams, SteelColumn, column_elastic_stiffness
from marths.plant.daq import DAQParams, lsb, quantize
from marths.plant.hydraulics import LPM, PSI, ValveParams, small_lbcb_hydraulics
from marths.plant.physical import PhysicalLBCB, build_physical_plant, default_params, with_supply
from marths.plant.specimen import rod_cartesian_stiffness
from marths.plant.virtual import NoiseLevels
from marths.platform import load_preset
from marths.procedures.plant_check import (TOL_MAG_DB, TOL_PHASE_DEG, default_plant, identified_sampled_frf,
                                           physical_hybrid_run, plant_check, simulated_actuator_frf,
                                           specimen_effects)

QUIET = NoiseLevels(0.0, 0.0, 0.0)
DT = 1e-3


@pytest.fixture(scope="module")
def platform():
    return load_preset()


@pytest.fixture(scope="module")
def runs():
    """Hybrid runs on the physical plant with the steel column (ff+fb, seed 0), computed once per module."""
    cache = {}

    def get(record, scale):
        key = (record, scale)
        if key not in cache:
            cache[key] = physical_hybrid_run(record, scale, "steel-column")
        return cache[key]

    return get


# --------------------------------------------------------------------------------------------------------------------
# The plant as a block
# --------------------------------------------------------------------------------------------------------------------


def test_plant_interface_and_rest_state(platform):
    """Same interface as VirtualLBCB; the home rest state is an exact equilibrium (valve balance, null pressures)."""
    p = build_physical_plant(platform, "linear", DT, QUIET)
    assert isinstance(p, Plant)
    for name, n in (("lvdt", 6), ("sensors", 6), ("load_cells", 6), ("pose", 6), ("force", 6), ("strokes", 6),
                    ("flows", 6), ("supply_pressure", 1)):
        assert getattr(p, name).shape == (n,)
    q = np.zeros(6)
    for _ in range(2000):
        p.step(q)
    # measured after 2 s at rest: pose 3.0e-15 mm, strokes 4.7e-17 mm, load cells 0 (below one LSB)
    assert np.abs(p.pose).max() < 1e-13 and np.abs(p.strokes).max() < 1e-15 and np.abs(p.load_cells).max() < 1e-12
    ps_psi = p.supply_pressure[0] / PSI
    assert 2450.0 < ps_psi <= 2500.0          # within the manifold's regulation band (measured 2495.3 psi)
    pa, pb = p.chamber_pressures.T
    assert np.allclose(753.0 * pa, 452.0 * pb, rtol=1e-13, atol=0)  # zero net piston force; measured 1.9e-16
    # the valves' quiescent flow (pilot + null leakage) is what the supply delivers at rest (measured: equal to the
    # last digit, the dynamics keep the null state); one valve's own formula is that of a double-rod actuator, off
    # by the single rod's valve balance (measured 6.7 %)
    hyd = small_lbcb_hydraulics(platform)
    assert p.flows.sum() == pytest.approx(hyd.quiescent_flow_lpm(p.supply_pressure[0]), rel=1e-12)
    assert p.flows[0] == pytest.approx(ValveParams().quiescent_flow_lpm(p.supply_pressure[0]), rel=0.1)


def test_reset_repeats_and_noise_is_seeded(platform):
    noise = NoiseLevels(0.01, 0.02, 0.003)
    a = build_physical_plant(platform, "linear", DT, noise, seed=3)
    b = build_physical_plant(platform, "linear", DT, noise, seed=3)
    c = build_physical_plant(platform, "linear", DT, noise, seed=4)
    q = np.array([1.0, 1.0, 0.5, 0.0, 0.0, 0.0])
    ra, rb, rc = [], [], []
    for _ in range(3000):
        for p, r in ((a, ra), (b, rb), (c, rc)):
            p.step(q)
            r.append(np.concatenate([p.lvdt, p.sensors, p.load_cells]))
    ra, rb, rc = map(np.array, (ra, rb, rc))
    assert np.array_equal(ra, rb) and not np.allclose(ra, rc)
    a.reset()
    first = []
    for _ in range(3000):
        a.step(q)
        first.append(np.concatenate([a.lvdt, a.sensors, a.load_cells]))
    assert np.array_equal(np.array(first), ra)
    # LVDT noise (0.78-1.55 um LSB below it): measured within 2.2 % of 0.01 mm; the sampling error of a std from
    # 2000 samples is 1.6 %
    assert np.allclose(ra[1000:, :6].std(axis=0), 0.01, rtol=0.06)


def test_factory_and_errors(platform):
    for spec in ("none", "linear", "steel-column"):
        assert build_physical_plant(platform, spec, DT, QUIET).specimen == spec
    with pytest.raises(ValueError, match="specimen"):
        build_physical_plant(platform, "bogus", DT, QUIET)
    with pytest.raises(ValueError, match="substeps"):
        from dataclasses import replace

        PhysicalLBCB(platform, replace(default_params(platform), substeps=0), "linear", DT, QUIET)


@pytest.mark.parametrize("specimen", ["none", "linear", "steel-column"])
def test_sub_step_is_inside_the_rk4_stability_region(platform, specimen):
    """Every eigenvalue of the plant linearised at rest, Coulomb slope included, has |lambda| h well inside RK4's
    stability region (2.78 on the real axis, 2.83 on the imaginary axis)."""
    p = build_physical_plant(platform, specimen, DT, QUIET)
    ev = p.linearize(coulomb=True, spool_amplitude=0.0).eigenvalues()
    assert np.all(ev.real <= 1e-12)        # measured max real part 1.3e-14 (round-off of the rigid-body zeros)
    assert np.abs(ev).max() * p.h < 2.0    # measured 1.335 for every specimen


# --------------------------------------------------------------------------------------------------------------------
# Plant check (5.115)-(5.120) and Section 5.6.2
# --------------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def simulated_frf():
    p = default_plant()
    f, H = simulated_actuator_frf(p)
    return p, f, H


def test_plant_check_every_actuator_within_1_5_db_and_10_deg(simulated_frf):
    p, f, H = simulated_frf
    G = identified_sampled_frf(f, p.dt)
    r = H / G
    mag = np.abs(20 * np.log10(np.abs(r))).max(axis=0)
    ph = np.abs(np.degrees(np.angle(r))).max(axis=0)
    assert f.min() == pytest.approx(0.1) and f.max() == pytest.approx(20.0)
    # the identification's own criterion (1.5 dB, 10 deg); measured worst 0.82 dB (Y1) and 4.3 deg (X1)
    assert np.all(mag <= TOL_MAG_DB), mag
    assert np.all(ph <= TOL_PHASE_DEG), ph
    # the procedure's linear variant reports every actuator, in the same form
    lin = plant_check(method="linear")
    assert set(lin["actuators"]) == {"X1", "X2", "Y1", "Z1", "Z2", "Z3"} and lin["band_hz"] == [0.1, 20.0]
    assert all(v["max_mag_error_db"] < TOL_MAG_DB for v in lin["actuators"].values())


def test_linearisation_tracks_the_nonlinear_plant(simulated_frf):
    """The describing-function linearisation (secant spool gain, no Coulomb slope) is what the plant does at
    working amplitudes; the tangent at the exact null is not (one side of the spool only)."""
    p, f, H = simulated_frf
    shift = np.exp(1j * np.pi * f * p.dt)[:, None]

    def worst(lin):
        Ta, _ = lin.closed_loop(f)
        r = H / (np.einsum("kii->ki", Ta) * shift)
        return np.abs(20 * np.log10(np.abs(r))).max(), np.abs(np.degrees(np.angle(r))).max()

    mag, ph = worst(p.linearize())
    assert mag < 0.6 and ph < 7.0          # measured 0.31 dB, 5.1 deg
    mag0, _ = worst(p.linearize(spool_amplitude=0.0))
    assert mag0 > 2 * mag                  # physical statement; measured 1.32 dB, 4.3 times the secant's


def test_specimen_drops_uz_by_an_order_of_magnitude_and_adds_coupling():
    """Section 5.6.2: with the stiff column the u_z response falls to about -20 dB of the bare platform's, the other
    diagonal terms drop a little, and the coupling of u_x with the u_z and theta_y commands appears."""
    e = specimen_effects(f_hz=(0.5, 1.0, 2.0, 5.0))
    uz_b, uz_s = np.array(e["uz_bare"]), np.array(e["uz_specimen"])
    assert np.all(np.abs(uz_b - 1.0) < 0.06)                     # measured 1.0003-1.042 (5 Hz)
    # x 1/10 (-20 dB), Figure 5.11: the thesis' statement, +-3.5 dB; measured 0.0935-0.0952 (-20.6 to -20.8 dB)
    assert np.all(uz_s < 0.15) and np.all(uz_s > 0.05)
    for dof in ("ux", "uy", "rx", "ry", "rz"):
        d = np.array(e["diagonal_specimen"][dof])
        # "small reductions in magnitude" (the thesis' words); measured 0.857 (rx, 0.5 Hz) to 0.996 (ux, 5 Hz)
        assert np.all((d > 0.8) & (d < 1.05)), dof
    # the couplings appear with the specimen (physical statement); measured 4.2x (ux_per_ry, 1 Hz) to 116x
    c = e["coupling"]
    for key in ("ux_per_uz", "ux_per_ry", "uy_per_rx"):
        b, s = np.array(c[key]["bare"]), np.array(c[key]["specimen"])
        assert np.all(s[:2] > 3 * b[:2]) and s[2] > 2 * b[2], key   # 0.5, 1, 2 Hz
    assert e["largest_offdiagonal_specimen"][0] > 5 * e["largest_offdiagonal_bare"][0]


def test_uz_drop_in_the_nonlinear_plant(platform):
    """The same drop, simulated: a 1 Hz, 0.2 mm u_z command through the IKT."""
    t = np.arange(3000) * DT
    amp = {}
    for spec in ("none", "linear"):
        p = build_physical_plant(platform, spec, DT, QUIET)
        uz = []
        for tk in t:
            p.step(platform.actuators.strokes([0, 0, 0.2 * np.sin(2 * np.pi * tk), 0, 0, 0]))
            uz.append(p.pose[2])
        amp[spec] = np.ptp(uz[1000:]) / 0.4
    assert amp["none"] == pytest.approx(1.0, abs=0.005)   # measured 1.0017
    assert 0.06 < amp["linear"] < 0.13                   # -20 dB +-3.5 dB as above; measured 0.0925


# --------------------------------------------------------------------------------------------------------------------
# Steel column
# --------------------------------------------------------------------------------------------------------------------


def test_column_elastic_limit_is_the_rod_stiffness():
    assert np.allclose(column_elastic_stiffness(), rod_cartesian_stiffness(), rtol=1e-9, atol=1e-9)


def test_column_hysteresis_is_stable_and_symmetric():
    c = SteelColumn()
    my = c.params.yield_moment
    t = np.linspace(0, 3, 3001)
    P = np.zeros((len(t), 6))
    P[:, 0] = 15.0 * np.sin(2 * np.pi * t)
    F = np.empty((len(t), 6))
    M = np.empty((len(t), 4))
    F[0], M[0] = c.force(P[0]), c.moments(P[0])
    for k in range(1, len(t)):
        F[k] = c.advance(P[k - 1], P[k], 10)
        M[k] = c.moments(P[k])
    cyc = [slice(1000 * k, 1000 * (k + 1)) for k in range(3)]
    peaks = [(F[s, 0].max(), -F[s, 0].min()) for s in cyc]
    # symmetric and stable cycle to cycle: measured equal to 2e-16 relative in cycles 2 and 3 (12.3957 kN)
    assert peaks[1][0] == pytest.approx(peaks[1][1], rel=1e-12)
    assert peaks[2][0] == pytest.approx(peaks[1][0], rel=1e-12)
    m = np.abs(M[[1250, 1750], :2])                                             # both ends at +-15 mm
    # M_y plus the 3 % hardening (physical bounds: 1867 to 2037 kN mm); measured 1913-1914 kN mm
    assert np.all(m > my) and np.all(m < my + 0.05 * 227.0 * 15.0)
    work = np.sum(0.5 * (F[1:, 0] + F[:-1, 0]) * np.diff(P[:, 0]) + 0.5 * (F[1:, 4] + F[:-1, 4]) * np.diff(P[:, 4]))
    assert work > 300.0                                                         # loops dissipate: measured 605 kN mm
    c.reset()
    P[:, 0] = 4.0 * np.sin(2 * np.pi * t)                                       # well below yield: elastic
    F = c.history(P)
    assert np.abs(F[:, 0] - c.force(P[0])[0] - 0.994 * P[:, 0]).max() < 0.03 * 4.0   # measured 0.076 kN


def test_column_axial_force_from_large_lateral_displacement():
    """Section 7.6.2: the chord elongation of the bent column (0.6 delta^2 / L in double curvature) in an axially
    stiff rod: tension, and the platform must pull down (f_z < 0)."""
    c = SteelColumn()
    p = ColumnParams()
    d = 10.0
    N = c.axial_force([d, 0, 0, 0, 0, 0])
    assert N == pytest.approx(p.axial_stiffness * 0.6 * d**2 / p.length_mm, rel=1e-9)
    assert c.force([d, 0, 0, 0, 0, 0])[2] == pytest.approx(-N)
    assert c.axial_force([0, 0, 0.01, 0, 0, 0]) < 0                              # pushing up compresses it


def test_elcentro_10pct_elastic_20pct_yields(runs):
    r10, r20 = runs("elcentro_1940_ns", 0.1), runs("elcentro_1940_ns", 0.2)
    for r in (r10, r20):
        assert not r["result"].aborted
    ux10 = np.abs(r10["data"]["plant_pose"][:, 0]).max()
    ux20 = np.abs(r20["data"]["plant_pose"][:, 0]).max()
    assert 4.0 < ux10 < 6.5 and 8.5 < ux20 < 13.0   # measured 5.30 and 10.64 mm
    y = ColumnParams().yield_displacement            # 8.19 mm
    assert ux10 < 0.8 * y < y < ux20
    # 10 %: hinge states far from saturation, nothing dissipated worth the name (measured z 0.62, 0.11 kN mm)
    assert r10["plant"].column_peak_z < 0.75
    assert r10["plant"].specimen_work < 0.3
    # 20 %: the hinges reach the yield moment and the loops dissipate energy (measured z 0.9956, 46.1 kN mm)
    assert r20["plant"].column_peak_z > 0.98
    assert r20["plant"].specimen_work > 20.0
    assert r20["plant"].specimen_work > 100 * r10["plant"].specimen_work   # measured 411x


@pytest.mark.parametrize("record", ["northridge_1994_sylmar_ns", "kobe_1995_kjma_ns"])
def test_northridge_and_kobe_10pct_yield(runs, record):
    r = runs(record, 0.1)
    assert not r["result"].aborted
    # measured: z 0.9962 / 0.9998, work 58.5 / 137.5 kN mm (Northridge / Kobe)
    assert r["plant"].column_peak_z > 0.98 and r["plant"].specimen_work > 25.0


# --------------------------------------------------------------------------------------------------------------------
# Capacity (7.24)-(7.30), supply
# --------------------------------------------------------------------------------------------------------------------


def test_capacity_equations_on_a_synthetic_record():
    t = np.arange(1001) * 1e-3
    q = np.zeros((len(t), 6))
    q[:, 0] = 100.0 * t              # X1 extends at 100 mm/s
    q[:, 1] = -50.0 * t              # X2 retracts at 50 mm/s
    tau = np.zeros((len(t), 6))
    tau[:, 0] = 6.5                   # pushing
    tau[:, 1] = -4.0                  # pulling
    r = capacity_analysis({"time": t, "actuator_stroke": q, "load_cell": tau})
    assert r["actuators"]["X1"]["peak_demand_lpm"] == pytest.approx(753 * 100 / LPM, rel=1e-9)
    assert r["actuators"]["X2"]["peak_demand_lpm"] == pytest.approx(452 * 50 / LPM, rel=1e-9)
    ps = 2500 * PSI
    assert r["actuators"]["X1"]["min_capacity_lpm"] == pytest.approx(10 * np.sqrt((ps - 6500 / 753) / (1000 * PSI)))
    assert r["actuators"]["X2"]["min_capacity_lpm"] == pytest.approx(10 * np.sqrt((ps - 4000 / 452) / (1000 * PSI)))
    assert r["actuators"]["Y1"]["min_capacity_lpm"] == pytest.approx(10 * np.sqrt(2.5))
    assert r["peak_load_flow_demand_lpm"] == pytest.approx((753 * 100 + 452 * 50) / LPM)
    assert r["peak_total_demand_lpm"] == pytest.approx(r["peak_load_flow_demand_lpm"] + r["quiescent_flow_lpm"])
    assert r["pump_capacity_lpm"] == 37.85 and r["exceeds_pump"] is False
    assert np.allclose(central_velocity(q, 1e-3)[:, 0], 100.0)


def test_capacity_at_20pct_within_pump_at_60pct_exceeds_and_tracking_degrades(runs):
    r20, r60 = runs("elcentro_1940_ns", 0.2), runs("elcentro_1940_ns", 0.6)
    assert not r60["result"].aborted
    c20, c60 = capacity_analysis(r20["data"]), capacity_analysis(r60["data"])
    # measured: peak total demand 17.5 lpm (20 %) and 39.2 lpm (60 %) against the pump's 37.85; load flow 13.9 and
    # 35.6 lpm; X saturated 0 and 0.2 % of the samples; Z1 capacity down to 0 (locked); P_S 2479 and 2451 psi;
    # NPAE 7.23 and 19.8 %
    assert not c20["exceeds_pump"] and c20["peak_total_demand_lpm"] < 0.6 * c20["pump_capacity_lpm"]
    assert c60["exceeds_pump"] and c60["peak_total_demand_lpm"] > c20["pump_capacity_lpm"]
    assert c60["peak_load_flow_demand_lpm"] > 2 * c20["peak_load_flow_demand_lpm"]
    # the X actuators reach their valve capacity (Figures 7.28-7.29), Z1 is locked by the column (7.31)
    for name in ("X1", "X2"):
        assert c20["actuators"][name]["saturated_fraction"] == 0.0
        assert c60["actuators"][name]["saturated_fraction"] > 0.0
    assert c60["actuators"]["Z1"]["min_capacity_lpm"] < 1.0
    assert c60["supply_pressure_psi"] < c20["supply_pressure_psi"]
    n20, n60 = r20["metrics"]["ux"]["npae_pct"], r60["metrics"]["ux"]["npae_pct"]
    assert n60 > 2.0 * n20


def test_capacity_from_a_stored_run(runs, tmp_path):
    from marths.store import read_run, write_run

    r = runs("elcentro_1940_ns", 0.2)
    path = write_run(tmp_path / "run.h5", r["data"], r["blocks"].config, {}, {})
    assert capacity_analysis(read_run(path)) == capacity_analysis(r["data"])


def test_supply_sags_when_demand_exceeds_pump_and_tracking_degrades(platform):
    """All six actuators at 4 Hz on the bare platform draw more than the pump's 37.85 lpm: the accumulator
    discharges, P_S sags and the strokes fall short -- against the same run with an ideal supply."""
    t = np.arange(4000) * DT
    amp = np.array([15.0, 15.0, 10.0, 10.0, 10.0, 10.0])
    out = {}
    for dyn in (True, False):
        p = PhysicalLBCB(platform, with_supply(default_params(platform), dynamic=dyn), "none", DT, QUIET)
        y, ps = [], []
        for tk in t:
            p.step(amp * np.sin(2 * np.pi * 4.0 * tk) * min(tk / 0.5, 1.0))
            y.append(p.strokes.copy())
            ps.append(p.supply_pressure[0])
        y = np.array(y[2000:])
        out[dyn] = (np.ptp(y, axis=0) / (2 * amp), np.min(ps) / PSI, p.valve_saturation)
    ratio_sag, ps_min, sat = out[True]
    ratio_ideal, ps_ideal, sat_ideal = out[False]
    # measured: P_S down to 1285 psi; X strokes 0.970 / 0.958 of the command against 1.020 / 1.018 ideal
    assert ps_ideal == pytest.approx(2500.0) and ps_min < 1800.0
    assert np.all(ratio_sag[:2] < ratio_ideal[:2] - 0.03)
    assert np.all(sat[:2] > sat_ideal[:2])


# --------------------------------------------------------------------------------------------------------------------
# DAQ
# --------------------------------------------------------------------------------------------------------------------


def test_converters_quantize_to_one_lsb_and_clip():
    x = np.linspace(-60, 60, 1001)
    xq = quantize(x, 50.8)
    step = lsb(50.8)
    assert step == pytest.approx(101.6 / 65536)
    inside = np.abs(x) < 50.8 - step
    assert np.abs(xq[inside] - x[inside]).max() <= 0.5 * step + 1e-12   # closed form; measured 0.4992 LSB
    assert np.allclose(np.round(xq / step), xq / step)
    assert xq.max() < 50.8 and xq.min() == pytest.approx(-50.8)


def test_plant_readings_are_quantized(platform):
    p = build_physical_plant(platform, "linear", DT, QUIET)
    q = np.array([1.234567, 0.5, 0.25, 0.1, -0.1, 0.05])
    for _ in range(500):
        p.step(q)
    sc = DAQParams().channel_scales(platform)
    for arr, key in ((p.lvdt, "lvdt"), (p.load_cells, "load_cells"), (p.sensors, "sensors")):
        step = sc[key][:, 0] * 10.0 / 32768
        assert np.allclose(np.round(arr / step), arr / step)
    assert np.abs(p.lvdt - p.strokes).max() <= 0.5 * lsb(50.8) + 1e-12


@pytest.mark.parametrize("which", ["dac", "adc"])
def test_conversion_delays_shift_the_response_by_whole_samples(platform, which):
    from dataclasses import replace

    base = default_params(platform)
    delayed = replace(base, daq=replace(base.daq, **{f"{which}_delay_s": 2e-3}))
    a = PhysicalLBCB(platform, base, "linear", DT, QUIET)
    b = PhysicalLBCB(platform, delayed, "linear", DT, QUIET)
    ya, yb = [], []
    for k in range(600):
        q = np.array([2.0, 2.0, 1.0, 0.0, 0.0, 0.0]) * np.sin(2 * np.pi * 2.0 * k * DT)
        a.step(q)
        b.step(q)
        ya.append(a.lvdt.copy())
        yb.append(b.lvdt.copy())
    ya, yb = np.array(ya), np.array(yb)
    assert np.allclose(yb[2:], ya[:-2], atol=1e-12)
    assert np.allclose(yb[:2], 0.0, atol=1e-12)


# --------------------------------------------------------------------------------------------------------------------
# The fitted hydraulics: FITTED is the output of fit_actuator_parameters
# --------------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def refit():
    """fit_actuator_parameters() with the arguments FITTED was produced with -- its defaults, which are what
    hydraulics.FITTED's comment and docs/plant.md ("The fit") describe: simulated best linear approximation, 0.1 mm
    rms, 40 lines, four phase draws, 0.1-20 Hz, rod specimen attached, three iterations -- started from the generic
    unfitted gains and delays (so that the fit is not started at its own answer; from FITTED it lands on the same
    values to 1e-9). The full call, not a cheaper one: about 16 s."""
    from marths.plant.physical import PhysicalParams
    from marths.procedures.plant_check import fit_actuator_parameters

    return fit_actuator_parameters(params=PhysicalParams(small_lbcb_hydraulics(fitted=False)))


def test_fit_reproduces_fitted_to_its_printed_digits(refit):
    """FITTED prints K_p to 4 decimals and T_d in whole 0.1 ms sub-steps: the refit must round to them."""
    from marths.plant.hydraulics import FITTED

    assert refit["success"]
    for name, v in FITTED.items():
        got = refit["actuators"][name]
        assert got["kp_per_mm"] == pytest.approx(v["kp_per_mm"], abs=5e-5), name
        assert got["drive_delay_s"] == pytest.approx(v["drive_delay_s"], abs=1e-9), name


def test_fit_lands_near_fitted_and_meets_the_identification_tolerance(refit):
    """The refit's simulated response is within the identification's tolerance, 1.5 dB and 10 deg (measured worst
    0.77 dB, Y1; 4.4 deg, X1), and it is FITTED (K_p within 1 %, delays within one 0.1 ms sub-step)."""
    from marths.plant.hydraulics import FITTED

    assert refit["success"] and refit["band_hz"] == [0.1, 20.0] and refit["method"] == "simulation"
    for name, v in FITTED.items():
        got = refit["actuators"][name]
        assert got["kp_per_mm"] == pytest.approx(v["kp_per_mm"], rel=0.01), name
        assert abs(got["drive_delay_s"] - v["drive_delay_s"]) <= 1e-4 + 1e-12, name
        assert got["max_mag_error_db"] < TOL_MAG_DB and got["max_phase_error_deg"] < TOL_PHASE_DEG, name
