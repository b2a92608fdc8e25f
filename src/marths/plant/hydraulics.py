"""Servo-hydraulic physics of the small-scale LBCB: servo valve, orifice flow, chambers, supply (thesis 5.2, 7.7).

Units inside marths: mm, kN, s, rad; here in addition **pressure in MPa = N/mm^2 = 1e-3 kN/mm^2** and **flow in
mm^3/s**. A pressure times an area (MPa * mm^2) is a force in N, so hydraulic forces carry an explicit factor 1e-3 to
kN; a bulk modulus over a volume (MPa / mm^3) times a flow (mm^3/s) is a pressure rate in MPa/s. Masses are in
kN s^2/mm (1 kg = 1e-6 kN s^2/mm). Pressures in psi and flows in lpm appear only in names ending ``_psi`` / ``_lpm``.

The model of one actuator (Figure 5.1, 5.2 of the thesis, with the extensions this project needs):

* **Inner loop** (5.14): proportional control on the LVDT, i_c = K_p (q_cmd - x_p), plus the valve balance (the null
  bias that holds a single-rod piston at rest with zero error), clipped to the rated current (|i| <= 1), delayed by
  the servo controller and valve driver (a transport delay T_d).
* **Servo valve** (5.1): spool position x_v (normalised, |x_v| <= 1) follows the drive through a first-order lag
  tau_v = t_r / ln 9, the 10-90 % rise time t_r = 18 ms of the Moog G631 (Section 5.2.1).
* **Orifice flow** (5.2)/(5.3): a critically lapped four-way spool; each metering edge passes
  Q = K_v x g(dP) with g(dP) = dP / sqrt(|dP| + delta) (turbulent sqrt law, laminar near dP = 0 so that the flow is
  smooth). K_v is set so that the valve passes its rated flow Q_R = 10 lpm at the rated valve drop
  dP_R = 1000 psi, i.e. dP_R / 2 per metering edge as in (5.3) for a symmetric load. A laminar null leakage per edge
  (internal leakage of the valve) and a cross-port (piston seal) leakage C_l complete the flow balance.
* **Chambers** (5.5, one equation per chamber): dP_A/dt = beta / V_A(x) (Q_A - A_ext x' - C_l (P_A - P_B)),
  dP_B/dt = beta / V_B(x) (Q_B + A_ret x' + C_l (P_A - P_B)), with V_A = V_0A + A_ext (L/2 + x) and
  V_B = V_0B + A_ret (L/2 - x). Extending (cap-side) and retracting (rod-side) areas (7.26)-(7.27):
  A_ext = 753 mm^2 and A_ret = 452 mm^2 from the Table 3.1 forces (15.57 / 9.34 kN) at 3000 psi.
* **Piston** (5.8): m_p x'' = 1e-3 (A_ext P_A - A_ret P_B) - F_s(x') - F_stop(x, x') - tau, with seal friction
  F_s = F_c x' / sqrt(x'^2 + v_s^2) + c_v x' (Coulomb, smoothed over v_s, plus viscous), cushioned end stops beyond
  the stroke, and tau the force of the load train (load cell, swivels, mounting: a spring k_s and damper c_s in
  series between the piston rod and the platform joint). The load cell reads tau; the LVDT reads x_p.
* **Supply** (Section 7.7): the service manifold's pressure node P_S, fed by the pump (37.85 lpm) through the
  manifold's regulation to 2500 psi (full pump flow 50 psi below the set point), buffered by the manifold's gas
  accumulator (polytropic) and the line compliance: C(P_S) dP_S/dt = Q_pump(P_S) - sum Q_drawn. When the six valves
  draw more than the pump delivers, the accumulator discharges and P_S sags.

The numba kernels here are called by :mod:`marths.plant.physical` inside its sub-stepped integrator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit

PSI = 6.894757e-3          # MPa per psi
LPM = 1.0e6 / 60.0         # mm^3/s per lpm (1 l = 1e6 mm^3)
KG = 1.0e-6                # kN s^2/mm per kg
LITRE = 1.0e6              # mm^3 per litre


def psi_to_mpa(p_psi):
    return np.asarray(p_psi) * PSI if np.ndim(p_psi) else float(p_psi) * PSI


def mpa_to_psi(p_mpa):
    return np.asarray(p_mpa) / PSI if np.ndim(p_mpa) else float(p_mpa) / PSI


# --------------------------------------------------------------------------------------------------------------------
# Parameters (every default says where it comes from)
# --------------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ValveParams:
    """Moog G631-3002B two-stage servo valve (thesis Section 5.2.1, Figure 5.5; data/models/lbcb_specs.json).

    * ``rated_flow_lpm`` = 10 at ``rated_drop_psi`` = 1000 (valve drop): thesis Section 5.2.1 / Figure 5.5.
    * ``rise_time_s`` = 0.018: nominal rise time reported by Moog (Section 5.2.1). It is read as the 10-90 % rise time
      of the first-order lag (5.1), so tau_v = t_r / ln 9 = 8.19 ms. (Taken literally as a time constant, 18 ms
      cannot reproduce the identified poles (5.115)-(5.120): the closed-loop complex pair at Re(s) ~ -60 rad/s needs
      1/tau_v of about 120 rad/s.)
    * ``null_leakage_lpm`` = 0.15: total internal leakage at null and 2500 psi (assumption, typical of a small
      two-stage valve); it sets the null pressure gain (about 0.9 of P_S per 1 % opening).
    * ``pilot_flow_lpm`` = 0.45 at ``pilot_ref_psi`` = 3000: the continuous flow of the flapper-nozzle pilot stage
      from P to T (assumption; it does not act on the chambers, it is drawn from the supply whatever the spool
      does, proportional to sqrt(P_S)). Moog's selection guidance: "the flow capacity should include the
      continuous pilot flow".
    * ``laminar_band_MPa`` = 0.3: pressure drop below which an edge's flow turns laminar (numerical smoothing of the
      sqrt law at dP = 0; the rated point is unaffected because K_v is scaled to it).
    """

    rated_flow_lpm: float = 10.0
    rated_drop_psi: float = 1000.0
    rise_time_s: float = 0.018
    null_leakage_lpm: float = 0.15
    pilot_flow_lpm: float = 0.45
    pilot_ref_psi: float = 3000.0
    laminar_band_MPa: float = 0.3

    @property
    def tau_s(self) -> float:
        """Time constant of the first-order spool lag (5.1): 10-90 % rise time / ln 9."""
        return self.rise_time_s / math.log(9.0)

    def edge_leakage(self, ps_MPa: float) -> float:
        """Laminar null-leakage coefficient of one metering edge, mm^3/s per MPa: at null the two supply edges
        leak ``null_leakage_lpm`` in total at the supply pressure ``ps_MPa``."""
        return self.null_leakage_lpm * LPM / ps_MPa

    @property
    def pilot_coefficient(self) -> float:
        """Pilot flow per sqrt(MPa) of supply pressure, mm^3/s / sqrt(MPa)."""
        return self.pilot_flow_lpm * LPM / math.sqrt(self.pilot_ref_psi * PSI)

    def quiescent_flow_lpm(self, ps_MPa: float, cn: float | None = None) -> float:
        """Flow one valve draws at null, lpm: pilot stage plus spool null leakage (chambers at P_S / 2; the exact
        rest draw of a given actuator, with its valve balance, is :meth:`HydraulicParams.quiescent_flow_lpm`)."""
        cn = self.edge_leakage(ps_MPa) if cn is None else cn
        return (self.pilot_coefficient * math.sqrt(ps_MPa) + cn * ps_MPa) / LPM

    @property
    def edge_drop_MPa(self) -> float:
        """Rated drop per metering edge: half the rated valve drop (two edges in series, as in (5.3))."""
        return 0.5 * self.rated_drop_psi * PSI

    @property
    def Kv(self) -> float:
        """Edge coefficient, mm^3/s per unit opening per sqrt(MPa): Q_R at dP_R / 2 through g(dP)."""
        dp = self.edge_drop_MPa
        return self.rated_flow_lpm * LPM / (dp / math.sqrt(dp + self.laminar_band_MPa))


@dataclass(frozen=True)
class ActuatorParams:
    """One servo-hydraulic actuator of the small LBCB with its load train.

    Taken from the thesis: areas from Table 3.1 at 3000 psi (753 / 452 mm^2, i.e. bore 30.96 mm, rod 19.58 mm, the
    A_ext / A_ret of (7.26)-(7.27)); strokes (Section 3.3: 101.6 mm for X1/X2, 50.8 mm for the others).
    Assumed (plausible values for a 31 mm bore actuator, documented in docs/plant.md): dead volumes, bulk modulus,
    piston mass, friction, end stops. Fitted (see :mod:`marths.procedures.plant_check`): ``kp_per_mm`` and
    ``drive_delay_s`` per actuator to the identified transfer functions (5.115)-(5.120); ``train_stiffness_kN_mm``
    to the u_z drop of Section 5.6.2.
    """

    name: str = "X1"
    area_ext_mm2: float = 753.0            # Table 3.1: 15.57 kN / 3000 psi
    area_ret_mm2: float = 452.0            # Table 3.1: 9.34 kN / 3000 psi
    stroke_mm: float = 101.6               # full stroke (Section 3.3)
    dead_volume_mm3: float = 8000.0        # each side: valve manifold passages and ports (assumed)
    bulk_modulus_MPa: float = 1400.0       # effective (oil 1.5-1.7 GPa, less hose/chamber compliance; assumed)
    cross_leakage: float = 2.0             # piston-seal leakage, mm^3/s per MPa (assumed, ~0.002 lpm at 1000 psi)
    piston_mass_kg: float = 3.0            # piston, rod, load cell, rod-end swivel (assumed)
    coulomb_kN: float = 0.08               # seal friction (about 0.5 % of the force capacity; assumed)
    friction_vs_mm_s: float = 2.0          # smoothing velocity of the Coulomb term
    viscous_kN_s_mm: float = 0.001         # viscous seal friction, c_t of (5.8)
    train_stiffness_kN_mm: float = 13.0    # load cell + swivels + mounting in series (fitted to Sec. 5.6.2)
    train_damping_kN_s_mm: float = 0.002   # damping of the load train (about 5 % on the platform modes)
    stop_stiffness_kN_mm: float = 20.0     # end-of-stroke cushions
    stop_damping_kN_s_mm: float = 0.02
    kp_per_mm: float = 0.15                # inner-loop proportional gain, rated current per mm of error (fitted)
    drive_delay_s: float = 0.0025          # servo controller + valve driver transport delay (fitted)

    @property
    def half_stroke_mm(self) -> float:
        return 0.5 * self.stroke_mm

    @property
    def bore_mm(self) -> float:
        return math.sqrt(4.0 * self.area_ext_mm2 / math.pi)

    @property
    def rod_mm(self) -> float:
        return math.sqrt(4.0 * (self.area_ext_mm2 - self.area_ret_mm2) / math.pi)

    def hydraulic_stiffness(self, x_mm: float = 0.0) -> float:
        """Oil-column stiffness beta (A_ext^2 / V_A + A_ret^2 / V_B) at the stroke x, kN/mm (5.10 for two chambers)."""
        va = self.dead_volume_mm3 + self.area_ext_mm2 * (self.half_stroke_mm + x_mm)
        vb = self.dead_volume_mm3 + self.area_ret_mm2 * (self.half_stroke_mm - x_mm)
        return 1e-3 * self.bulk_modulus_MPa * (self.area_ext_mm2**2 / va + self.area_ret_mm2**2 / vb)


@dataclass(frozen=True)
class SupplyParams:
    """Hydraulic power supply and service manifold (thesis Sections 3.3, 7.7; data/models/lbcb_specs.json).

    * ``pump_flow_lpm`` = 37.85 (10 gpm, Section 7.7); ``set_pressure_psi`` = 2500 (P_S adjusted at the service
      manifold, Section 7.6 / eq. 7.29).
    * ``regulation_band_psi`` = 50: the manifold holds P_S within 50 psi of the set point up to the full pump flow
      (assumed; a proportional droop).
    * Accumulator on the manifold's pressure line: ``accumulator_L`` = 1.0 gas volume, ``precharge_psi`` = 1000,
      polytropic exponent 1.4 (assumed; Shore Western HSM pressure accumulators are of this size).
    * ``line_volume_L`` = 0.6 of oil under pressure between the manifold and the valves (hoses, assumed), compliance
      V / beta.
    * ``dynamic`` = False gives an ideal constant supply at the set point (the assumption of Section 5.2).
    """

    pump_flow_lpm: float = 37.85
    set_pressure_psi: float = 2500.0
    regulation_band_psi: float = 50.0
    accumulator_L: float = 1.0
    precharge_psi: float = 1000.0
    polytropic: float = 1.4
    line_volume_L: float = 0.6
    line_bulk_modulus_MPa: float = 1400.0
    return_pressure_psi: float = 0.0
    dynamic: bool = True

    @property
    def set_pressure_MPa(self) -> float:
        return self.set_pressure_psi * PSI

    def capacitance(self, p_MPa: float) -> float:
        """dV/dP of the supply node at P_S, mm^3/MPa (accumulator gas + line oil)."""
        return float(_supply_capacitance(p_MPa, self.accumulator_L * LITRE, self.precharge_psi * PSI,
                                         self.polytropic, self.line_volume_L * LITRE / self.line_bulk_modulus_MPa))

    def pump_flow(self, p_MPa: float) -> float:
        """Flow the manifold lets through at P_S, mm^3/s."""
        return float(_pump_flow(p_MPa, self.pump_flow_lpm * LPM, self.set_pressure_MPa,
                                self.regulation_band_psi * PSI))


# Fitted per-actuator parameters: procedures.plant_check.fit_actuator_parameters() (simulated best linear
# approximation at 0.1 mm rms, 0.1-20 Hz, rod specimen attached; delays as realised at h = 0.1 ms). See docs/plant.md.
# Refreshed 2026-12-15 from the committed fit (the earlier table did not reproduce: K_p 0.05-0.38 % lower, Z2's delay
# one sub-step shorter); tests/test_physical_plant.py reruns the fit and checks these digits.
FITTED = {
    "X1": {"kp_per_mm": 0.1585, "drive_delay_s": 0.00185},
    "X2": {"kp_per_mm": 0.1369, "drive_delay_s": 0.00285},
    "Y1": {"kp_per_mm": 0.1909, "drive_delay_s": 0.00195},
    "Z1": {"kp_per_mm": 0.1652, "drive_delay_s": 0.00275},
    "Z2": {"kp_per_mm": 0.1893, "drive_delay_s": 0.00245},
    "Z3": {"kp_per_mm": 0.2021, "drive_delay_s": 0.00205},
}


@dataclass(frozen=True)
class HydraulicParams:
    """Everything hydraulic of the LBCB: one :class:`ActuatorParams` per actuator, the valve, the supply."""

    actuators: tuple[ActuatorParams, ...]
    valve: ValveParams = field(default_factory=ValveParams)
    supply: SupplyParams = field(default_factory=SupplyParams)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.actuators)

    def quiescent_flow_lpm(self, ps_MPa: float | None = None) -> float:
        """Total flow the valves draw with every actuator at rest (pilot stages, null leakage, the valve balance of
        the single-rod pistons), lpm, at the supply pressure ``ps_MPa`` (default the set point)."""
        ps = self.supply.set_pressure_MPa if ps_MPa is None else float(ps_MPa)
        pt = self.supply.return_pressure_psi * PSI
        cn = self.valve.edge_leakage(self.supply.set_pressure_MPa)
        q = sum(null_state(a, self.valve, ps, pt, cn)[3] for a in self.actuators)
        q += len(self.actuators) * self.valve.pilot_coefficient * math.sqrt(ps)
        return q / LPM

    def with_actuator(self, name: str, **changes) -> HydraulicParams:
        """A copy with the named actuator's parameters changed."""
        acts = tuple(replace(a, **changes) if a.name == name else a for a in self.actuators)
        if acts == self.actuators and not any(a.name == name for a in self.actuators):
            raise KeyError(f"no actuator named {name!r} (have {', '.join(self.names)})")
        return replace(self, actuators=acts)

    def with_all(self, **changes) -> HydraulicParams:
        """A copy with the same change applied to every actuator."""
        return replace(self, actuators=tuple(replace(a, **changes) for a in self.actuators))


def small_lbcb_hydraulics(platform=None, fitted: bool = True, **overrides) -> HydraulicParams:
    """The hydraulics of the small LBCB: strokes from the platform's stroke ranges (default the preset's), fitted
    gains and delays (``fitted=False``: the generic defaults). ``overrides`` apply to every actuator."""
    if platform is None:
        from ..platform import load_preset

        platform = load_preset("small_lbcb")
    acts = []
    for name, rng in zip(platform.actuators.names, platform.actuators.stroke_range):
        kw = dict(name=name, stroke_mm=float(rng[1] - rng[0]))
        if fitted and name in FITTED:
            kw.update(FITTED[name])
        kw.update(overrides)
        acts.append(ActuatorParams(**kw))
    return HydraulicParams(tuple(acts))


# --------------------------------------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def orifice(dp, delta):
    """Signed flow function of one metering edge: dP / sqrt(|dP| + delta), ~ sign(dP) sqrt(|dP|) (eq. 5.2)."""
    return dp / np.sqrt(abs(dp) + delta)


@njit(cache=True, inline="always")
def valve_flows(xv, pa, pb, ps, pt, kv, cn, delta):
    """Flows of a critically lapped four-way spool into chamber A and B and drawn from the supply (mm^3/s).

    ``xv`` > 0 connects P->A and B->T, ``xv`` < 0 P->B and A->T (eq. 5.2 per edge); ``cn`` is the laminar null
    leakage of each edge (mm^3/s per MPa).
    """
    if xv >= 0.0:
        fa = kv * xv * orifice(ps - pa, delta)
        qa = fa
        qb = -kv * xv * orifice(pb - pt, delta)
        qs = fa
    else:
        fb = -kv * xv * orifice(ps - pb, delta)
        qa = kv * xv * orifice(pa - pt, delta)
        qb = fb
        qs = fb
    la = cn * (ps - pa)
    lb = cn * (ps - pb)
    qa += la - cn * (pa - pt)
    qb += lb - cn * (pb - pt)
    qs += la + lb
    return qa, qb, qs


@njit(cache=True, inline="always")
def _supply_capacitance(p, v0, p0, n, c_line):
    """dV/dP of a gas accumulator (V0 gas at precharge p0, polytropic n) plus a line compliance, mm^3/MPa."""
    if p <= p0:
        return c_line + 1e-3 * v0 / p0  # accumulator empty: a small residual so that dP/dt stays bounded
    return c_line + (v0 / n) * (p0 ** (1.0 / n)) * p ** (-1.0 / n - 1.0)


@njit(cache=True, inline="always")
def _pump_flow(p, q_max, p_set, band):
    """Pump flow admitted by the manifold's regulation: full below p_set - band, zero at p_set."""
    r = (p_set - p) / band
    if r <= 0.0:
        return 0.0
    if r >= 1.0:
        return q_max
    return q_max * r


def capacity_flow_lpm(dp_MPa, valve: ValveParams = ValveParams()):
    """Load-flow capacity of a valve at the valve drop dP, eq. (7.30): Q_R sqrt(dP / dP_R) (lpm)."""
    dp = np.clip(np.asarray(dp_MPa, dtype=float), 0.0, None)
    return valve.rated_flow_lpm * np.sqrt(dp / (valve.rated_drop_psi * PSI))


def null_state(act: ActuatorParams, valve: ValveParams, ps_MPa: float, pt_MPa: float = 0.0, cn: float | None = None):
    """Rest state of one actuator with zero load and zero error: (P_A, P_B, x_v0, Q_drawn).

    At rest the piston force balance A_ext P_A = A_ret P_B and zero net flow into either chamber fix the chamber
    pressures and the spool offset x_v0 that the valve balance (null bias) must supply.
    """
    from scipy.optimize import fsolve

    kv, d = valve.Kv, valve.laminar_band_MPa
    if cn is None:
        cn = valve.edge_leakage(ps_MPa)
    r = act.area_ret_mm2 / act.area_ext_mm2
    cl = act.cross_leakage
    scale = kv * math.sqrt(ps_MPa)  # flows scaled to O(1) for the solver

    def residual(z):
        pb, xv = z[0] * ps_MPa, z[1] * 1e-3
        pa = r * pb
        qa, qb, _ = valve_flows(xv, pa, pb, ps_MPa, pt_MPa, kv, cn, d)
        return [(qa - cl * (pa - pb)) / scale * 1e3, (qb + cl * (pa - pb)) / scale * 1e3]

    z, info, ok, msg = fsolve(residual, [0.8, -1.0 if r < 1 else 1.0], full_output=True, xtol=1e-13)
    if ok != 1:
        raise RuntimeError(f"actuator {act.name}: no rest state of the valve ({msg})")
    pb, xv = z[0] * ps_MPa, z[1] * 1e-3
    pa = r * pb
    qs = valve_flows(xv, pa, pb, ps_MPa, pt_MPa, kv, cn, d)[2]
    return pa, pb, xv, qs
