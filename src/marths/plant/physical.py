"""Physics-based virtual LBCB: servo-hydraulic actuators on one rigid platform, a specimen, a supply, a DAQ.

Behind the same :class:`~marths.plant.base.Plant` interface as :class:`~marths.plant.virtual.VirtualLBCB` (same
attributes ``dt, lvdt, sensors, load_cells, pose, force, strokes``, ``reset()``, ``step(q_cmd)``), with the
identified transfer functions replaced by physics (thesis Sections 5.2, 5.6, 7.6-7.7):

1. **Actuators** (:mod:`marths.plant.hydraulics`): per actuator the inner P-loop on the LVDT (5.14) with its
   transport delay, the servo valve's first-order spool lag (5.1), the nonlinear orifice flows (5.2)-(5.3), the two
   compressible chambers with leakage (5.5) of a piston with extending and retracting areas (7.26)-(7.27), the piston
   equilibrium with seal friction and end stops (5.8), and the load train (load cell, swivels: a spring and damper in
   series) between the piston rod and the platform. The LVDT reads the piston, the load cell the load-train force.
2. **Platform**: one rigid body (mass, center of mass above MC2, inertia) in the Cartesian coordinates of the
   kinematics library (translation of the motion center and yaw-pitch-roll angles, small-rotation dynamics with the
   constant mass matrix about MC2), driven by the load-train forces through the actuator Jacobian,
   M u'' = J(u)^T tau - f_specimen(u) (- C u'). The joint lengths are the exact IKT at the start of each loop step and
   its first-order update J (u - u_k) within the step. Coupling between the Cartesian DOFs comes out of the physics:
   inertial (the center of mass is off MC2), elastic (the specimen) and through the actuators' own dynamics.
3. **Specimen** at the motion center: none (bare platform), the linear 6x6 stiffness, or the nonlinear steel column
   (:mod:`marths.plant.column`).
4. **Supply**: the service manifold's pressure node with the pump's 37.85 lpm, the regulation to 2500 psi and the
   accumulator; P_S sags when the valves draw more than the pump delivers (Section 7.7).
5. **DAQ** (:mod:`marths.plant.daq`): 16-bit D/A of the stroke commands and A/D of LVDTs, string pots and load cells
   over +-10 V with engineering-unit scaling, white noise on each channel (seeded) before the A/D, configurable
   conversion delays.

Integration: the whole loop step runs in one numba kernel: ``substeps`` fixed RK4 sub-steps per loop step
(default 10, h = 0.1 ms at dt = 1 ms; the fastest mode, the piston on its oil column and load train at about
700 Hz, has |lambda| h < 0.5 and the stiffest real eigenvalue |lambda| h < 1.5, inside RK4's stability region of 2.8).
The spool drive is sampled and held per sub-step; its delay line runs at the sub-step rate.

Units: mm, kN, s, rad; pressures MPa (N/mm^2), flows mm^3/s inside, lpm at the ``flows`` output.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit

from ..platform import Platform
from ..platform import kinematics as kin
from .base import PlatformPlant
from .column import N_STATES as NZ
from .column import ColumnParams, column_force_at, column_rates_at
from .daq import DAQParams, convert
from .hydraulics import (KG, LPM, PSI, HydraulicParams, _pump_flow, _supply_capacitance, null_state,
                         small_lbcb_hydraulics, valve_flows)
from .virtual import NoiseLevels

_NOISE_CHUNK = 4096

# per-actuator parameter columns
(A1, A2, LH, VDA, VDB, BETA, CL, MP_, FC, VS, CV, KS, CS, KSTOP, CSTOP, KV, CN, TAUV, KP, BIAS, DELTA,
 NDEL, KPIL) = range(23)
NAP = 23
# global parameters
(PT, QPUMP, PSET, BAND, V0, P0, NPOLY, CLINE, DYN, H, HC, VR, DAQON, CSUP) = range(14)
NGP = 14
# integer parameters
(I_NSUB, I_SPEC, I_DAC, I_ADCS, I_ADCM, I_RD, I_RC, I_RA) = range(8)
NIP = 8
# counters (in the int buffer after the integer parameters)
C_K, C_PTR, C_NOISE = NIP, NIP + 1, NIP + 2
_SEC0 = NIP + 3   # section table: offset, rows, cols of each float section
(X_, AP_, GP_, AACT_, BACT_, AS_, BS_, L0_, J0_, G0_, MP_S, CP_, W_, AUX_, DRING_, CRING_, ARING_, DSO_, SIG_, IO_,
 ST_, NOISE_) = range(22)
N_SECTIONS = 22
# statistics
S_ZMAX, S_PSMIN, S_SAT0 = 0, 1, 2

SPECIMENS = ("none", "linear", "steel-column")
_SPEC_CODE = {"none": 0, "linear": 1, "steel-column": 2}


@dataclass(frozen=True)
class PlatformParams:
    """Rigid loading platform with its fixtures (assumed: a steel crosshead of about 600 x 450 mm and the specimen's
    top fixture, "a few tens of kg").

    ``com_mm`` is the center of mass relative to the motion center (the actuators' platform joints lie 60 mm above
    MC2 in the preset); ``inertia_kg_m2`` are the principal moments about the center of mass (x, y, z).
    ``damping_*`` is a small viscous damping of the platform's motion (bearings, fixtures), zero by default.
    """

    mass_kg: float = 40.0
    com_mm: tuple = (0.0, 0.0, 40.0)
    inertia_kg_m2: tuple = (0.9, 1.3, 2.0)
    damping_translation: float = 0.0      # kN s/mm
    damping_rotation: float = 0.0         # kN s mm/rad

    def mass_matrix(self) -> np.ndarray:
        """6x6 mass matrix about the motion center in (translation, small rotation): kN s^2/mm and kN s^2 mm."""
        m = self.mass_kg * KG
        r = np.asarray(self.com_mm, dtype=float)
        S = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
        Ic = np.diag(self.inertia_kg_m2) * 1.0  # 1 kg m^2 = 1 kN s^2 mm
        M = np.zeros((6, 6))
        M[:3, :3] = m * np.eye(3)
        M[:3, 3:] = -m * S
        M[3:, :3] = m * S
        M[3:, 3:] = Ic - m * S @ S
        return M


@dataclass(frozen=True)
class PhysicalParams:
    """All parameters of the physical plant."""

    hydraulics: HydraulicParams
    platform: PlatformParams = field(default_factory=PlatformParams)
    column: ColumnParams = field(default_factory=ColumnParams)
    daq: DAQParams = field(default_factory=DAQParams)
    substeps: int = 10


def default_params(platform: Platform | None = None, **hydraulic_overrides) -> PhysicalParams:
    """The small LBCB's physical parameters (fitted hydraulics, see docs/plant.md)."""
    return PhysicalParams(small_lbcb_hydraulics(platform, **hydraulic_overrides))


# --------------------------------------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------------------------------------


@njit(cache=True, fastmath=True, error_model="numpy")
def _deriv(x, d, AP, GP, spec, J0, g0, MP, CP, dx, tau, qs, fs, F):
    """State derivative dx of the whole plant for the (held) valve drives d. Also fills the load-train forces tau,
    the supply draws qs, the specimen force fs. F is work space (6)."""
    na = AP.shape[0]
    ub = 5 * na
    wb = ub + 6
    ip = wb + 6
    zb = ip + 1
    ps = x[ip]
    sps = np.sqrt(ps) if ps > 0.0 else 0.0
    pt = GP[PT]
    qtot = 0.0
    for i in range(na):
        sj = g0[0, i]
        qd = 0.0
        for j in range(6):
            sj += J0[i, j] * (x[ub + j] - g0[1, j])
            qd += J0[i, j] * x[wb + j]
        o = 5 * i
        xv = x[o]
        pa = x[o + 1]
        pb = x[o + 2]
        xp = x[o + 3]
        vp = x[o + 4]
        t = AP[i, KS] * (xp - sj) + AP[i, CS] * (vp - qd)
        tau[i] = t
        qa, qb, qsi = valve_flows(xv, pa, pb, ps, pt, AP[i, KV], AP[i, CN], AP[i, DELTA])
        qsi += AP[i, KPIL] * sps
        qs[i] = qsi
        qtot += qsi
        ql = AP[i, CL] * (pa - pb)
        va = AP[i, VDA] + AP[i, A1] * (AP[i, LH] + xp)
        vb = AP[i, VDB] + AP[i, A2] * (AP[i, LH] - xp)
        dx[o + 1] = AP[i, BETA] / va * (qa - AP[i, A1] * vp - ql)
        dx[o + 2] = AP[i, BETA] / vb * (qb + AP[i, A2] * vp + ql)
        fh = 1e-3 * (AP[i, A1] * pa - AP[i, A2] * pb)
        ff = AP[i, FC] * vp / np.sqrt(vp * vp + AP[i, VS] * AP[i, VS]) + AP[i, CV] * vp
        fst = 0.0
        if xp > AP[i, LH]:
            fst = AP[i, KSTOP] * (xp - AP[i, LH]) + AP[i, CSTOP] * vp
        elif xp < -AP[i, LH]:
            fst = AP[i, KSTOP] * (xp + AP[i, LH]) + AP[i, CSTOP] * vp
        dx[o + 3] = vp
        dx[o + 4] = (fh - ff - fst - t) / AP[i, MP_]
        dx[o] = (d[i] - xv) / AP[i, TAUV]
    # specimen at the motion center
    if spec == 1:
        for r in range(6):
            acc = 0.0
            for c in range(6):
                acc += MP[r, 6 + c] * x[ub + c]
            fs[r] = acc
        for k in range(NZ):
            dx[zb + k] = 0.0
    elif spec == 2:
        column_force_at(x, ub, x, zb, CP, fs)
        column_rates_at(x, wb, x, zb, CP, dx, zb)
    else:
        for r in range(6):
            fs[r] = 0.0
        for k in range(NZ):
            dx[zb + k] = 0.0
    # platform: M u'' = J^T tau - f_specimen - C u'
    pw = 0.0
    for r in range(6):
        acc = -fs[r] - MP[r, 12] * x[wb + r]
        for i in range(na):
            acc += J0[i, r] * tau[i]
        F[r] = acc
        pw += fs[r] * x[wb + r]
    for r in range(6):
        acc = 0.0
        for c in range(6):
            acc += MP[r, c] * F[c]
        dx[wb + r] = acc
        dx[ub + r] = x[wb + r]
    dx[zb + NZ] = pw  # work done on the specimen
    # supply
    if GP[DYN] != 0.0:
        qin = _pump_flow(ps, GP[QPUMP], GP[PSET], GP[BAND])
        dx[ip] = (qin - qtot) / GP[CSUP]  # capacitance at the step's start (see _advance)
    else:
        dx[ip] = 0.0


@njit(cache=True)
def _geometry(x, na, a_act, b_act, L0a, J0, g0, tmp):
    """Actuator Jacobian and joint strokes at the current pose (start of a loop step)."""
    ub = 5 * na
    u = x[ub:ub + 6]
    kin.jacobian(u, a_act, b_act, J0)
    kin.inverse_kinematics(u, a_act, b_act, tmp)
    for i in range(na):
        g0[0, i] = tmp[i] - L0a[i]
    for j in range(6):
        g0[1, j] = u[j]


@njit(cache=True, inline="always")
def _sec(F, I, k):
    o = I[_SEC0 + 3 * k]
    r = I[_SEC0 + 3 * k + 1]
    c = I[_SEC0 + 3 * k + 2]
    return F[o:o + r * c].reshape((r, c))


@njit(cache=True, error_model="numpy")
def _advance(q_cmd, F, I):
    """One loop step: D/A of the command, ``substeps`` RK4 sub-steps, A/D of the readings into ``io``.

    All buffers live in one float array ``F`` and one int array ``I`` (sections, see :class:`PhysicalLBCB`): the
    call from Python unboxes three arrays instead of two dozen.
    """
    x = _sec(F, I, X_)[0]
    AP = _sec(F, I, AP_)
    GP = _sec(F, I, GP_)[0]
    IP = I
    ctr = I
    a_act = _sec(F, I, AACT_)
    b_act = _sec(F, I, BACT_)
    a_s = _sec(F, I, AS_)
    b_s = _sec(F, I, BS_)
    L0 = _sec(F, I, L0_)
    J0 = _sec(F, I, J0_)
    g0 = _sec(F, I, G0_)
    MP = _sec(F, I, MP_S)
    CP = _sec(F, I, CP_)[0]
    W = _sec(F, I, W_)
    aux = _sec(F, I, AUX_)
    dring = _sec(F, I, DRING_)
    cring = _sec(F, I, CRING_)
    aring = _sec(F, I, ARING_)
    dso = _sec(F, I, DSO_)
    sig = _sec(F, I, SIG_)[0]
    io = _sec(F, I, IO_)[0]
    st = _sec(F, I, ST_)[0]
    noise = _sec(F, I, NOISE_)[I[C_NOISE]]
    I[C_NOISE] += 1
    na = AP.shape[0]
    ns = a_s.shape[0]
    N = x.shape[0]
    ub = 5 * na
    ip = ub + 12
    zb = ip + 1
    nsub = IP[I_NSUB]
    spec = IP[I_SPEC]
    h = GP[H]
    hc = GP[HC]
    vr = GP[VR]
    daq_on = GP[DAQON] != 0.0
    k = ctr[C_K]
    RC = IP[I_RC]
    RD = IP[I_RD]
    RA = IP[I_RA]
    Ddac = IP[I_DAC]
    s_adc = IP[I_ADCS]
    d = aux[0]
    tau = aux[1]
    qs = aux[2]
    fs = aux[3]
    F = aux[4]
    tmp = aux[5]
    k1 = W[0]
    k2 = W[1]
    k3 = W[2]
    k4 = W[3]
    xt = W[4]
    # D/A of the new command
    row = k % RC
    for i in range(na):
        if daq_on:
            cring[row, i] = convert(q_cmd[i], dso[na + ns + na + i, 0], dso[na + ns + na + i, 1], hc, vr)
        else:
            cring[row, i] = q_cmd[i]
    _geometry(x, na, a_act, b_act, L0[0], J0, g0, tmp)
    # the accumulator's capacitance changes on the time scale of the supply sag (>> dt): once per loop step
    GP[CSUP] = _supply_capacitance(x[ip], GP[V0], GP[P0], GP[NPOLY], GP[CLINE])
    ptr = ctr[C_PTR]
    for s in range(nsub):
        gsrc = k * nsub + s - Ddac
        src_row = -1
        if gsrc >= 0:
            src_row = (gsrc // nsub) % RC
        for i in range(na):
            r = 0.0 if src_row < 0 else cring[src_row, i]
            dr = AP[i, BIAS] + AP[i, KP] * (r - x[5 * i + 3])
            if dr > 1.0:
                dr = 1.0
                st[S_SAT0 + i] += 1.0
            elif dr < -1.0:
                dr = -1.0
                st[S_SAT0 + i] += 1.0
            dring[i, ptr % RD] = dr
            d[i] = dring[i, (ptr - int(AP[i, NDEL])) % RD]
        ptr += 1
        # RK4
        _deriv(x, d, AP, GP, spec, J0, g0, MP, CP, k1, tau, qs, fs, F)
        for n in range(N):
            xt[n] = x[n] + 0.5 * h * k1[n]
        _deriv(xt, d, AP, GP, spec, J0, g0, MP, CP, k2, tau, qs, fs, F)
        for n in range(N):
            xt[n] = x[n] + 0.5 * h * k2[n]
        _deriv(xt, d, AP, GP, spec, J0, g0, MP, CP, k3, tau, qs, fs, F)
        for n in range(N):
            xt[n] = x[n] + h * k3[n]
        _deriv(xt, d, AP, GP, spec, J0, g0, MP, CP, k4, tau, qs, fs, F)
        for n in range(N):
            x[n] += h / 6.0 * (k1[n] + 2.0 * k2[n] + 2.0 * k3[n] + k4[n])
        for i in range(na):  # no pressure below vapour (cavitation), spool within its travel
            if x[5 * i + 1] < 0.0:
                x[5 * i + 1] = 0.0
            if x[5 * i + 2] < 0.0:
                x[5 * i + 2] = 0.0
        if x[ip] < 0.0:
            x[ip] = 0.0
        for m in range(NZ):
            az = abs(x[zb + m])
            if az > st[S_ZMAX]:
                st[S_ZMAX] = az
        if x[ip] < st[S_PSMIN]:
            st[S_PSMIN] = x[ip]
        if s + 1 == s_adc and s + 1 < nsub:
            _deriv(x, d, AP, GP, spec, J0, g0, MP, CP, k1, tau, qs, fs, F)
            _snapshot(x, tau, na, aring, k % RA)
    ctr[C_PTR] = ptr
    # end of the step: true state
    _deriv(x, d, AP, GP, spec, J0, g0, MP, CP, k1, tau, qs, fs, F)
    if s_adc == nsub:
        _snapshot(x, tau, na, aring, k % RA)
    # io layout: lvdt(na) sensors(ns) load_cells(na) pose(6) force(6) strokes(na) flows(na) supply(1) joint(na)
    o_l = 0
    o_s = na
    o_c = na + ns
    o_p = o_c + na
    o_f = o_p + 6
    o_x = o_f + 6
    o_q = o_x + na
    o_ps = o_q + na
    o_j = o_ps + 1
    for r in range(6):
        io[o_p + r] = x[ub + r]
        io[o_f + r] = fs[r]
    for i in range(na):
        io[o_x + i] = x[5 * i + 3]
        io[o_q + i] = qs[i] / LPM
        sj = g0[0, i]
        for j in range(6):
            sj += J0[i, j] * (x[ub + j] - g0[1, j])
        io[o_j + i] = sj
    io[o_ps] = x[ip]
    # readings of the delayed sample
    arow = (k - IP[I_ADCM]) % RA
    for i in range(na):
        v = aring[arow, i] + sig[0] * noise[i]
        io[o_l + i] = convert(v, dso[i, 0], dso[i, 1], hc, vr) if daq_on else v
        v = aring[arow, na + i] + sig[2] * noise[na + ns + i]
        io[o_c + i] = convert(v, dso[na + ns + i, 0], dso[na + ns + i, 1], hc, vr) if daq_on else v
    pose = aring[arow, 2 * na:2 * na + 6]
    kin.inverse_kinematics(pose, a_s, b_s, tmp)
    for i in range(ns):
        v = tmp[i] - L0[1, i] + sig[1] * noise[na + i]
        io[o_s + i] = convert(v, dso[na + i, 0], dso[na + i, 1], hc, vr) if daq_on else v
    ctr[C_K] = k + 1


@njit(cache=True)
def _snapshot(x, tau, na, aring, row):
    for i in range(na):
        aring[row, i] = x[5 * i + 3]
        aring[row, na + i] = tau[i]
    for r in range(6):
        aring[row, 2 * na + r] = x[5 * na + r]


# --------------------------------------------------------------------------------------------------------------------
# The plant
# --------------------------------------------------------------------------------------------------------------------


class PhysicalLBCB(PlatformPlant):
    """Physics-based virtual LBCB behind the :class:`~marths.plant.base.Plant` interface.

    Parameters
    ----------
    platform : Platform
        Geometry of the actuator and sensor joints (the kinematics library's).
    params : PhysicalParams
        Hydraulics (one :class:`~marths.plant.hydraulics.ActuatorParams` per actuator, in the platform's order),
        platform mass properties, column parameters, DAQ, sub-steps. Default: :func:`default_params`.
    specimen : "none" | "linear" | "steel-column"
        The specimen at the motion center: none (bare platform), the linear stiffness ``stiffness`` (default: the
        rod of Section 7.2, :func:`~marths.plant.specimen.rod_cartesian_stiffness`), or the nonlinear column.
    dt : float
        Loop sample period, s.
    noise : NoiseLevels
        White noise on the LVDT, string-pot and load-cell channels (before the A/D).
    seed : int
        Seed of the noise generator.

    Attributes (read after each step): ``lvdt`` (mm), ``sensors`` (mm), ``load_cells`` (kN) through the DAQ;
    true values ``pose`` (mm, rad), ``force`` (specimen, kN / kN mm), ``strokes`` (piston strokes, mm),
    ``joint_strokes`` (platform joint length minus home, mm), ``flows`` (supply flow drawn by each valve, lpm),
    ``supply_pressure`` (1-array, MPa); ``valve_saturation`` (sub-steps each drive spent at its limit),
    ``column_peak_z`` (largest |z| of the column's hinges), ``specimen_work`` (kN mm done on the specimen).
    """

    def __init__(self, platform: Platform, params: PhysicalParams | None = None, specimen: str = "linear",
                 dt: float = 1e-3, noise: NoiseLevels = NoiseLevels(), seed: int = 0, stiffness=None):
        if specimen not in _SPEC_CODE:
            raise ValueError(f"specimen = {specimen!r} is not allowed ({', '.join(SPECIMENS)})")
        params = default_params(platform) if params is None else params
        hyd = params.hydraulics
        na, ns = platform.actuators.n, platform.sensors.n
        if len(hyd.actuators) != na:
            raise ValueError(f"{len(hyd.actuators)} actuator parameter sets for {na} actuator joints")
        if not dt > 0:
            raise ValueError(f"dt = {dt} must be > 0")
        nsub = int(params.substeps)
        if nsub < 1:
            raise ValueError(f"substeps = {nsub} must be >= 1")
        self.platform = platform
        self._declare(platform)
        self.params = params
        self.specimen = specimen
        self.dt = float(dt)
        self.h = self.dt / nsub
        self.noise = noise
        self.seed = int(seed)
        if stiffness is None:
            from .specimen import rod_cartesian_stiffness

            stiffness = rod_cartesian_stiffness()
        self.K = np.ascontiguousarray(stiffness, dtype=float)
        if self.K.shape != (6, 6):
            raise ValueError("stiffness must be 6x6")
        self.n_state = 5 * na + 12 + 1 + NZ + 1

        valve, sup = hyd.valve, hyd.supply
        pset = sup.set_pressure_MPa
        pt = sup.return_pressure_psi * PSI
        cn = valve.edge_leakage(pset)
        # rest state: the supply pressure where the pump's admitted flow equals the valves' null leakage
        ps = pset
        for _ in range(20 if sup.dynamic else 0):
            leak = sum(null_state(a, valve, ps, pt, cn)[3] + valve.pilot_coefficient * np.sqrt(ps)
                       for a in hyd.actuators)
            ps_new = pset - sup.regulation_band_psi * PSI * leak / (sup.pump_flow_lpm * LPM)
            if abs(ps_new - ps) < 1e-12:
                ps = ps_new
                break
            ps = ps_new
        self._ps0 = ps
        AP = np.zeros((na, NAP))
        x0 = np.zeros(self.n_state)
        for i, a in enumerate(hyd.actuators):
            pa, pb, xv0, _ = null_state(a, valve, ps, pt, cn)
            AP[i, A1], AP[i, A2], AP[i, LH] = a.area_ext_mm2, a.area_ret_mm2, a.half_stroke_mm
            AP[i, VDA] = AP[i, VDB] = a.dead_volume_mm3
            AP[i, BETA], AP[i, CL], AP[i, MP_] = a.bulk_modulus_MPa, a.cross_leakage, a.piston_mass_kg * KG
            AP[i, FC], AP[i, VS], AP[i, CV] = a.coulomb_kN, a.friction_vs_mm_s, a.viscous_kN_s_mm
            AP[i, KS], AP[i, CS] = a.train_stiffness_kN_mm, a.train_damping_kN_s_mm
            AP[i, KSTOP], AP[i, CSTOP] = a.stop_stiffness_kN_mm, a.stop_damping_kN_s_mm
            AP[i, KV], AP[i, CN], AP[i, TAUV] = valve.Kv, cn, valve.tau_s
            AP[i, KP], AP[i, BIAS], AP[i, DELTA] = a.kp_per_mm, xv0, valve.laminar_band_MPa
            AP[i, NDEL] = max(0, int(round(a.drive_delay_s / self.h - 0.5)))
            AP[i, KPIL] = valve.pilot_coefficient
            x0[5 * i:5 * i + 5] = (xv0, pa, pb, 0.0, 0.0)
        x0[5 * na + 12] = ps
        self._AP = AP
        self._x0 = x0
        self.x = x0.copy()
        GP = np.zeros(NGP)
        GP[PT], GP[QPUMP], GP[PSET], GP[BAND] = pt, sup.pump_flow_lpm * LPM, pset, sup.regulation_band_psi * PSI
        GP[V0], GP[P0], GP[NPOLY] = sup.accumulator_L * 1e6, sup.precharge_psi * PSI, sup.polytropic
        GP[CLINE] = sup.line_volume_L * 1e6 / sup.line_bulk_modulus_MPa
        GP[DYN] = 1.0 if sup.dynamic else 0.0
        GP[H] = self.h
        daq = params.daq
        GP[HC], GP[VR], GP[DAQON] = daq.half_counts, daq.v_range, 1.0 if daq.enabled else 0.0
        GP[CSUP] = _supply_capacitance(ps, GP[V0], GP[P0], GP[NPOLY], GP[CLINE])
        self._GP = GP
        sc = daq.channel_scales(platform)
        self._dso = np.ascontiguousarray(np.vstack([sc["lvdt"], sc["sensors"], sc["load_cells"], sc["command"]]))
        d_dac = int(round(daq.dac_delay_s / self.h))
        d_adc = int(round(daq.adc_delay_s / self.h))
        s_adc = (nsub - d_adc) % nsub
        if s_adc == 0:
            s_adc = nsub
        m_adc = (d_adc + s_adc - nsub) // nsub
        max_del = int(AP[:, NDEL].max()) if na else 0
        IP = np.zeros(NIP, dtype=np.int64)
        IP[I_NSUB], IP[I_SPEC], IP[I_DAC] = nsub, _SPEC_CODE[specimen], d_dac
        IP[I_ADCS], IP[I_ADCM] = s_adc, m_adc
        IP[I_RD] = max_del + 1
        IP[I_RC] = d_dac // nsub + 2
        IP[I_RA] = m_adc + 1
        self._IP = IP
        M = params.platform.mass_matrix()
        MP = np.zeros((6, 13))
        MP[:, :6] = np.linalg.inv(M)
        MP[:, 6:12] = self.K
        MP[:3, 12] = params.platform.damping_translation
        MP[3:, 12] = params.platform.damping_rotation
        self._MP = MP
        self._CP = params.column.packed()
        act, sen = platform.actuators, platform.sensors
        self._a_act, self._b_act = np.ascontiguousarray(act.a), np.ascontiguousarray(act.b)
        self._a_s, self._b_s = np.ascontiguousarray(sen.a), np.ascontiguousarray(sen.b)
        w = max(na, ns, 6)
        self._L0 = np.zeros((2, w))
        self._L0[0, :na] = act.home_lengths
        self._L0[1, :ns] = sen.home_lengths
        self._J0 = np.zeros((na, 6))
        self._g0 = np.zeros((2, w))
        self._W = np.zeros((5, self.n_state))
        self._aux = np.zeros((6, w))
        self._dring = np.zeros((na, IP[I_RD]))
        self._cring = np.zeros((IP[I_RC], na))
        self._aring = np.zeros((IP[I_RA], 2 * na + 6))
        self._sig = np.array([noise.lvdt_mm, noise.sensor_mm, noise.load_cell_kN], dtype=float)
        self._st = np.zeros(2 + na)
        self._io = np.zeros(na + ns + na + 6 + 6 + na + na + 1 + na)
        self._noise_rows = _NOISE_CHUNK
        self._pack()
        self._bind_io()
        self.fk_failures = 0
        self.reset()

    def _bind_io(self):
        """The reading and true-value attributes: views into the packed I/O section."""
        na, ns = self.platform.actuators.n, self.platform.sensors.n
        io = self._io
        o = 0
        self.lvdt = io[o:o + na]
        o += na
        self.sensors = io[o:o + ns]
        o += ns
        self.load_cells = io[o:o + na]
        o += na
        self.pose = io[o:o + 6]
        o += 6
        self.force = io[o:o + 6]
        o += 6
        self.strokes = io[o:o + na]
        o += na
        self.flows = io[o:o + na]
        o += na
        self.supply_pressure = io[o:o + 1]
        o += 1
        self.joint_strokes = io[o:o + na]

    def prepare(self, n_steps: int) -> None:
        """The next run takes at most ``n_steps`` samples: make room for all of their noise, drawn at reset, so that
        no step pays for it (the same sequence as drawn in chunks)."""
        rows = max(_NOISE_CHUNK, int(n_steps) + 2)
        if rows != self._noise_rows:
            self._noise_rows = rows
            self._pack()
            self._bind_io()

    def _pack(self):
        """Move every buffer into one float array and one int array; the attributes become views into them."""
        na, ns = self.platform.actuators.n, self.platform.sensors.n
        names = ["x", "_AP", "_GP", "_a_act", "_b_act", "_a_s", "_b_s", "_L0", "_J0", "_g0", "_MP", "_CP", "_W",
                 "_aux", "_dring", "_cring", "_aring", "_dso", "_sig", "_io", "_st", "_noise"]
        self._noise = np.zeros((self._noise_rows, 2 * na + ns))
        arrays = [np.atleast_2d(getattr(self, n)) for n in names]
        assert len(arrays) == N_SECTIONS
        sizes = [a.size for a in arrays]
        F = np.zeros(int(sum(sizes)))
        I = np.zeros(_SEC0 + 3 * N_SECTIONS, dtype=np.int64)
        I[:NIP] = self._IP
        o = 0
        for k, (n, a) in enumerate(zip(names, arrays)):
            I[_SEC0 + 3 * k:_SEC0 + 3 * k + 3] = (o, a.shape[0], a.shape[1])
            view = F[o:o + a.size].reshape(a.shape)
            view[:] = a
            orig = getattr(self, n)
            setattr(self, n, view if orig.ndim == 2 else view[0])
            o += a.size
        self._F, self._I = F, I
        self._IP = I[:NIP]

    # ---------------------------------------------------------------------------------------------------------------
    def _refill_noise(self):
        self._noise[:] = self._rng.standard_normal(self._noise.shape)
        self._I[C_NOISE] = 0

    def reset(self) -> None:
        """Home pose at the hydraulic rest state, delay lines cleared, noise re-seeded, first measurement taken."""
        self._rng = np.random.default_rng(self.seed)
        self._refill_noise()
        self.x[:] = self._x0
        self._I[C_K] = self._I[C_PTR] = 0
        self._dring[:] = self._AP[:, BIAS][:, None]
        self._cring[:] = 0.0
        self._aring[:] = 0.0
        self._st[:] = 0.0
        self._st[S_PSMIN] = self._x0[5 * self.platform.actuators.n + 12]
        self._io[:] = 0.0
        self.supply_pressure[0] = self._ps0
        # first reading: home (noise and converters applied)
        na, ns = self.platform.actuators.n, self.platform.sensors.n
        nz = self._noise[0]
        self._I[C_NOISE] = 1
        from .daq import convert_many

        hc, vr = self._GP[HC], self._GP[VR]
        raw_l = self._sig[0] * nz[:na]
        raw_s = self._sig[1] * nz[na:na + ns]
        raw_c = self._sig[2] * nz[na + ns:]
        if self._GP[DAQON]:
            convert_many(raw_l, self._dso[:na], hc, vr, self.lvdt)
            convert_many(raw_s, self._dso[na:na + ns], hc, vr, self.sensors)
            convert_many(raw_c, self._dso[na + ns:na + ns + na], hc, vr, self.load_cells)
        else:
            self.lvdt[:], self.sensors[:], self.load_cells[:] = raw_l, raw_s, raw_c

    def step(self, q_cmd: np.ndarray) -> None:
        """Apply the stroke commands (mm about home) for one sample, advance dt, take the next measurement."""
        if self._I[C_NOISE] >= self._noise_rows:
            self._refill_noise()
        _advance(q_cmd, self._F, self._I)

    def set_supply_fraction(self, fraction: float, dump: bool = True) -> None:
        """Fault-injection hook (:mod:`marths.plant.faults`, kind ``supply-loss``): the supply delivers ``fraction``
        (0..1) of its nominal pressure from the next step on; ``set_supply_fraction(1.0)`` restores it.

        The kernel reads the regulator's set pressure ``GP[PSET]``: it becomes ``fraction`` x the nominal set pressure,
        so the pump admits no flow until P_S is below the new set point. ``dump=True`` also vents the supply node at
        once to ``fraction`` x the rest pressure (the manifold's unloading valve: a sudden loss); ``dump=False``
        lets P_S fall as the valves draw the accumulator down (a regulator failure: seconds at rest). With an ideal
        (constant) supply, P_S is set to ``fraction`` x the rest pressure either way. Restoring (1.0) lets the pump
        refill a dynamic supply. ``reset()`` does not restore the set pressure: call ``set_supply_fraction(1.0)``.
        """
        f = float(fraction)
        if not 0.0 <= f <= 1.0:
            raise ValueError(f"supply fraction {fraction} must be in [0, 1]")
        self._GP[PSET] = f * self.params.hydraulics.supply.set_pressure_MPa
        ip = 5 * self.platform.actuators.n + 12
        target = f * self._ps0
        if not self.params.hydraulics.supply.dynamic or (dump and self.x[ip] > target):
            self.x[ip] = target
            self.supply_pressure[0] = target

    def design_model(self):
        """What a model-based design uses for this plant: the identified actuator transfer functions (5.115)-(5.120)
        that its actuators were fitted to (docs/plant.md), discretized by ZOH at dt -- as the lab designs on the
        identified models, not on the rig itself (python-control, actuator space)."""
        from ..lti import block_diagonal_lti
        from .actuators import load_actuator_models

        return block_diagonal_lti([m.discrete(self.dt) for m in load_actuator_models()], self.dt,
                                  self.actuators.names)

    # ---------------------------------------------------------------------------------------------------------------
    @property
    def supply_pressure_psi(self) -> float:
        return float(self.supply_pressure[0] / PSI)

    @property
    def chamber_pressures(self) -> np.ndarray:
        """(n, 2) chamber pressures P_A, P_B, MPa (true)."""
        na = self.platform.actuators.n
        return self.x[:5 * na].reshape(na, 5)[:, 1:3].copy()

    @property
    def valve_openings(self) -> np.ndarray:
        na = self.platform.actuators.n
        return self.x[:5 * na].reshape(na, 5)[:, 0].copy()

    @property
    def column_state(self) -> np.ndarray:
        zb = 5 * self.platform.actuators.n + 13
        return self.x[zb:zb + NZ].copy()

    @property
    def column_peak_z(self) -> float:
        return float(self._st[S_ZMAX])

    @property
    def specimen_work(self) -> float:
        return float(self.x[-1])

    @property
    def min_supply_pressure(self) -> float:
        return float(self._st[S_PSMIN])

    @property
    def valve_saturation(self) -> np.ndarray:
        """Fraction of the sub-steps since reset that each valve drive spent at its +-100 % limit."""
        n = max(1, int(self._I[C_K]) * int(self._IP[I_NSUB]))
        return self._st[S_SAT0:] / n

    @property
    def drive_delays_s(self) -> np.ndarray:
        """Effective inner-loop delay of each actuator as realised: (delay sub-steps + 1/2 for the hold) h."""
        return (self._AP[:, NDEL] + 0.5) * self.h

    # ---------------------------------------------------------------------------------------------------------------
    def derivative(self, x=None, drive=None, coulomb: bool = True) -> np.ndarray:
        """The state derivative at ``x`` (default: the current state) with held valve drives ``drive`` (default: the
        valve balance), with the platform geometry frozen at the current pose. ``coulomb=False`` drops the Coulomb
        friction (for a describing-function linearisation: see :meth:`linearize`)."""
        na = self.platform.actuators.n
        x = self.x if x is None else np.asarray(x, dtype=float)
        d = self._AP[:, BIAS].copy() if drive is None else np.asarray(drive, dtype=float)
        AP = self._AP if coulomb else _no_coulomb(self._AP)
        _geometry(self.x, na, self._a_act, self._b_act, self._L0[0], self._J0, self._g0, self._aux[5])
        dx = np.zeros(self.n_state)
        aux = np.zeros_like(self._aux)
        _deriv(x, d, AP, self._GP, int(self._IP[I_SPEC]), self._J0, self._g0, self._MP, self._CP, dx, aux[1],
               aux[2], aux[3], aux[4])
        return dx

    def linearize(self, coulomb: bool = False, spool_amplitude: float = 0.015) -> LinearModel:
        """Linear model about the rest state at home: dx' = A dx + B dd, with the drive dd = K_p (dr - C_lvdt dx)
        delayed by each actuator's inner-loop delay.

        Two describing-function choices make it the model of what the plant does at working amplitudes rather than
        at its exact rest point:

        * the spool's flow gain is the secant slope over +-``spool_amplitude`` (normalised opening) about the null
          offset: a critically lapped spool on a single-rod piston has different flow gains on the two sides of its
          null (sqrt(P_S - P_A) vs sqrt(P_A) into chamber A), and any command above ~0.02 mm crosses the null.
          ``spool_amplitude=0`` gives the tangent at the rest point (one side only; about 1-2 dB off near 20 Hz).
        * the smoothed Coulomb friction is left out (``coulomb=False``): its slope at zero velocity, F_c / v_s, is
          the small-amplitude limit of a friction that any signal above v_s / omega saturates.
        """
        na = self.platform.actuators.n
        x0 = self._x0.copy()
        d0 = self._AP[:, BIAS].copy()
        saved = self.x.copy()
        self.x[:] = x0
        n = self.n_state
        scale = np.ones(n)
        for i in range(na):
            scale[5 * i:5 * i + 5] = (1e-6, 1e-4, 1e-4, 1e-6, 1e-4)
        scale[5 * na:5 * na + 12] = 1e-6
        scale[5 * na + 12] = 1e-4
        scale[5 * na + 13:] = 1e-6
        for i in range(na):
            if spool_amplitude > 0:
                scale[5 * i] = spool_amplitude
        A = np.zeros((n, n))
        for j in range(n):
            e = np.zeros(n)
            e[j] = scale[j]
            A[:, j] = (self.derivative(x0 + e, d0, coulomb) - self.derivative(x0 - e, d0, coulomb)) / (2 * scale[j])
        for i in range(na):  # the spool's own lag is linear: keep its exact slope
            A[5 * i, 5 * i] = -1.0 / self._AP[i, TAUV]
        B = np.zeros((n, na))
        for j in range(na):
            e = np.zeros(na)
            e[j] = 1e-6
            B[:, j] = (self.derivative(x0, d0 + e, coulomb) - self.derivative(x0, d0 - e, coulomb)) / 2e-6
        self.x[:] = saved
        C_lvdt = np.zeros((na, n))
        for i in range(na):
            C_lvdt[i, 5 * i + 3] = 1.0
        C_pose = np.zeros((6, n))
        C_pose[:, 5 * na:5 * na + 6] = np.eye(6)
        # drop the work integrator (not part of the dynamics)
        keep = n - 1
        return LinearModel(A[:keep, :keep], B[:keep], C_lvdt[:, :keep], C_pose[:, :keep], self._AP[:, KP].copy(),
                           self.drive_delays_s, self.platform.actuators.jacobian(np.zeros(6)))


def _no_coulomb(AP):
    out = AP.copy()
    out[:, FC] = 0.0
    return out


@dataclass
class LinearModel:
    """Small-signal model of the physical plant at home: open loop from the valve drives, the P-loop and its delays."""

    A: np.ndarray
    B: np.ndarray
    C_lvdt: np.ndarray
    C_pose: np.ndarray
    kp: np.ndarray
    delays: np.ndarray
    J: np.ndarray

    def open_loop(self, f_hz) -> np.ndarray:
        """(nf, n_out, n_act) responses of [LVDT; pose] to the valve drives (no delay, no P-loop)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        C = np.vstack([self.C_lvdt, self.C_pose])
        n = self.A.shape[0]
        out = np.empty((len(f), C.shape[0], self.B.shape[1]), dtype=complex)
        for k, fk in enumerate(f):
            out[k] = C @ np.linalg.solve(2j * np.pi * fk * np.eye(n) - self.A, self.B)
        return out

    def closed_loop(self, f_hz, kp=None, delays=None, open_loop=None) -> tuple[np.ndarray, np.ndarray]:
        """(T_act, T_pose): responses of the LVDTs (nf, n, n) and of the pose (nf, 6, n) to the stroke commands."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        kp = self.kp if kp is None else np.asarray(kp, dtype=float)
        delays = self.delays if delays is None else np.asarray(delays, dtype=float)
        P = self.open_loop(f) if open_loop is None else open_loop
        na = self.B.shape[1]
        T_act = np.empty((len(f), na, na), dtype=complex)
        T_pose = np.empty((len(f), 6, na), dtype=complex)
        for k, fk in enumerate(f):
            EK = np.diag(np.exp(-2j * np.pi * fk * delays) * kp)
            Pl, Pp = P[k, :na], P[k, na:]
            S = np.linalg.solve(np.eye(na) + Pl @ EK, np.eye(na))
            T_act[k] = Pl @ EK @ S
            T_pose[k] = Pp @ EK @ S
        return T_act, T_pose

    def cartesian(self, f_hz, **kw) -> np.ndarray:
        """(nf, 6, 6) response of the pose to Cartesian commands through the IKT at home (q = J u)."""
        _, Tp = self.closed_loop(f_hz, **kw)
        return Tp @ self.J

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the closed inner loops without the delays (for the step-size check)."""
        K = np.diag(self.kp)
        return np.linalg.eigvals(self.A - self.B @ K @ self.C_lvdt)


def build_physical_plant(platform: Platform | None = None, specimen: str = "linear", dt: float = 1e-3,
                         noise: NoiseLevels | None = None, seed: int = 0, params: PhysicalParams | None = None,
                         stiffness=None) -> PhysicalLBCB:
    """The physical small LBCB with its fitted hydraulics.

    ``specimen``: "linear" (the rod's Cartesian stiffness, eq. 7.4; or ``stiffness``), "steel-column" (nonlinear,
    yielding) or "none" (bare platform). ``noise`` defaults to the identified plant's levels; pass
    ``NoiseLevels(0, 0, 0)`` for a noise-free plant.
    """
    if platform is None:
        from ..platform import load_preset

        platform = load_preset("small_lbcb")
    if noise is None:
        noise = NoiseLevels()
    return PhysicalLBCB(platform, params, specimen, dt, noise, seed, stiffness)


def with_supply(params: PhysicalParams, **changes) -> PhysicalParams:
    """A copy of ``params`` with supply parameters changed (e.g. ``dynamic=False`` for an ideal supply)."""
    hyd = replace(params.hydraulics, supply=replace(params.hydraulics.supply, **changes))
    return replace(params, hydraulics=hyd)
