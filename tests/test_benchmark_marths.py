"""The multi-axial RTHS benchmark built in (marths.benchmark.multiaxial): its data against the numbers the benchmark's
README derives (src/marths/data/benchmarks/marths_bmk/README.md), its kinematics, criteria and uncertainty against
hand-made cases, and the hybrid test against an independent numpy emulation of the benchmark's own loop (README
section 7)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import linalg

from marths.benchmark import multiaxial as mb
from marths.errors import ConfigError
from marths.records import load_record, prepare_record

from helpers import run_marths


# ------------------------------------------------------------------------------------------- an independent emulation
def _newmark(M, K, C, dt):
    """The benchmark's Newmark step (README section 7, displacement form, any M), SI."""
    g, b = 0.5, 0.25
    a0, a1, a2, a3 = 1 / (b * dt * dt), g / (b * dt), 1 / (b * dt), 1 / (2 * b) - 1
    a4, a5 = g / b - 1, dt / 2 * (g / b - 2)
    Ki = np.linalg.inv(K + a0 * M + a1 * C)

    def step(U, V, A, P):
        U1 = Ki @ (P + M @ (a0 * U + a2 * V + a3 * A) + C @ (a1 * U + a4 * V + a5 * A))
        A1 = a0 * (U1 - U) - a2 * V - a3 * A
        return U1, V + dt * (1 - g) * A + g * dt * A1, A1
    return step


def emulate(ag_m_s2, dt=mb.DT, feedback=True):
    """The benchmark's loop, sample by sample, as README section 7 lists it, with compensation none and no noise:
    y = C x_p; inverse kinematics as the diagram computes it; f = K5 q + C5 q' + M5 q'' with backward differences;
    Newmark of the numerical substructure with -M l a_g - F (F27 = f1, F21 = -f2, F29 = -f3) and of the reference;
    targets, forward kinematics, u = xa_t; the stored state space of the plant, exact for the held command.
    Everything from parameters.json and the CSV files, SI."""
    P = mb.parameters()
    ss = P["control_plant"]["stored_state_space"]
    A, B, Cp = (np.array(ss[k], float) for k in "ABC")
    F = np.zeros((10, 10))
    F[:8, :8], F[:8, 8:] = A * dt, B * dt
    E = linalg.expm(F)
    Phi, G = E[:8, :8], E[:8, 8:]
    sp = P["specimen_feedback_model"]["derived"]
    K5, C5, M5, S = (np.array(sp[k], float) for k in ("K5", "C5", "M5_diag", "slave_map_S"))
    M5 = np.diag(M5)
    dv, al = np.array(P["coupler"]["dv_m"]), np.radians(P["coupler"]["alpha_deg"])
    l = np.zeros(29)
    l[[12, 25, 26]] = 1.0
    MN, KN, CN = mb.frame_matrices("numerical")
    MR, KR, CR = mb.frame_matrices("reference")
    stepN, stepR = _newmark(MN, KN, CN, dt), _newmark(MR, KR, CR, dt)
    xp = np.zeros(8)
    UN, VN, AN, UR, VR, AR = (np.zeros(29) for _ in range(6))
    q0, qd0 = np.zeros(5), np.zeros(5)
    n = len(ag_m_s2)
    out = {k: np.zeros((n, 2)) for k in ("xa_t", "xa_m", "est", "num", "ref")}
    out["nf"], out["rf"] = np.zeros((n, 4)), np.zeros((n, 4))
    for k in range(n):
        y = Cp @ xp
        a = y / 1000.0
        s = (a[0] - a[1]) / (2 * dv[1] * np.sin(al[1]))
        th, x = np.arcsin(s), a[0] - dv[0] * (np.cos(al[0] + s) - np.cos(al[0]))
        q = np.concatenate([[x, th], S @ [x, th]])
        qd = np.zeros(5) if k == 0 else (q - q0) / dt
        qdd = np.zeros(5) if k == 0 else (qd - qd0) / dt
        q0, qd0 = q, qd
        f = K5 @ q + C5 @ qd + M5 @ qdd
        Fb = np.zeros(29)
        if feedback:
            Fb[26], Fb[20], Fb[28] = f[0], -f[1], -f[2]
        UN, VN, AN = stepN(UN, VN, AN, -MN @ l * ag_m_s2[k] - Fb)
        UR, VR, AR = stepR(UR, VR, AR, -MR @ l * ag_m_s2[k])
        xt, tt = UN[26], -UN[20]
        xa = 1000.0 * (xt + dv * (np.cos(tt + al) - np.cos(al)))
        out["xa_t"][k], out["xa_m"][k], out["est"][k] = xa, y, (1000 * x, th)
        out["num"][k], out["ref"][k] = (1000 * xt, tt), (1000 * UR[26], -UR[20])
        out["nf"][k], out["rf"][k] = UN[[25, 21, 12, 2]], UR[[25, 21, 12, 2]]
        xp = Phi @ xp + G @ xa
    return out


def _rel(a, b):
    return float(np.std(np.asarray(a) - np.asarray(b)) / np.std(b))


def _ag(duration=None, scale=mb.SCALE):
    return prepare_record(load_record("elcentro_1940_ns_chopra"), mb.DT, scale, duration)   # mm/s^2


# ------------------------------------------------------------------------------------------------------------ data
def test_control_plant_dc_gains_are_the_published_ones():
    G = mb.dc_gains()
    # README section 5 / shared/data/benchmarks/README.md section 2: H11 0.8638, H21 0.1396, H12 0.1311, H22 0.9258
    assert G[0, 0] == pytest.approx(0.8638, abs=5e-5) and G[1, 0] == pytest.approx(0.1396, abs=5e-5)
    assert G[0, 1] == pytest.approx(0.1311, abs=5e-5) and G[1, 1] == pytest.approx(0.9258, abs=5e-5)
    # the benchmark's stored state space (plantFRAME_SS) is the same transfer matrix: DC gain -C A^-1 B, and the
    # response at a few frequencies (measured 1.5e-13 relative)
    ss = mb.parameters()["control_plant"]["stored_state_space"]
    A, B, C = (np.array(ss[k], float) for k in "ABC")
    assert np.allclose(-C @ np.linalg.solve(A, B), G, rtol=1e-9, atol=0)
    f = np.array([0.5, 2.3, 20.0, 100.0])
    H = np.array([C @ np.linalg.solve(2j * np.pi * fi * np.eye(8) - A, B) for fi in f])
    assert np.allclose(mb.Plant().frequency_response(f), H, rtol=1e-9, atol=0)
    # README: phase at 2.3 Hz, H11 -43.7 deg, H22 -17.7 deg
    ph = np.degrees(np.angle(mb.Plant().frequency_response(2.3)[0]))
    assert ph[0, 0] == pytest.approx(-43.7, abs=0.05) and ph[1, 1] == pytest.approx(-17.7, abs=0.05)


def test_the_built_plant_is_the_control_plant():
    from marths.procedures.hybrid_test import build

    blocks = build(mb.config(noise=False, duration=1.0, compensation={"mode": "none"}))
    sys = blocks.plant.lti(strokes_only=True)           # discrete, zoh at 1/1024 s
    A, B, C = (np.asarray(getattr(sys, k)) for k in "ABC")
    assert A.shape == (8, 8) and sys.dt == pytest.approx(mb.DT)
    dc = C @ np.linalg.solve(np.eye(8) - A, B)
    assert np.allclose(dc, mb.dc_gains(), rtol=1e-8)     # the specimen is inside the identified plant (form a)
    # the load cells read J^-T K_u J^-1 x: back in (x, theta) the specimen's condensed stiffness (README: 2.324e6 N/m)
    setup = blocks.setup
    J = setup.jacobian(np.zeros(2))
    Kq = np.asarray(mb.plant_options()["specimen_stiffness"])
    assert np.allclose(J.T @ Kq @ J, mb.to_marths(mb.specimen().K), rtol=1e-12)
    # examples/coupler2.toml (tools/derive_coupler2_example.py): the same actuator-space stiffness
    assert np.allclose(Kq, [[20.804028, -16.251291], [-16.251291, 14.02267]], atol=1e-6)


def test_frame_frequencies_after_static_condensation():
    # README section 1: 2.2913, 12.7480, 26.2803, 26.5352, 29.9124, 50.1198 Hz; section 2: numerical first 2.2257 Hz
    assert np.allclose(mb.natural_frequencies("reference"), [2.2913, 12.7480, 26.2803, 26.5352, 29.9124, 50.1198],
                       atol=1e-4)
    fn = mb.natural_frequencies("numerical")
    assert fn[0] == pytest.approx(2.2257, abs=1e-4)
    assert np.allclose(fn, mb.parameters()["partition_ideal_physical_bay"]["derived_numerical_natural_frequencies_hz"],
                       atol=1e-4)
    M, K, C = mb.frame_matrices("reference")
    assert np.trace(M) == pytest.approx(61285.255, abs=1e-3) and (~(np.diag(M) > 0)).sum() == 14
    # Rayleigh, 5 % at 13.493 and 165.125 rad/s (README: a = 1.2473724, b = 5.5985399e-4)
    a, b = 1.2473724, 5.5985399e-4
    assert np.allclose(C, a * M + b * K, rtol=1e-6, atol=1e-6 * np.abs(C).max())
    for w in (13.493, 165.125):
        assert a / (2 * w) + b * w / 2 == pytest.approx(0.05, abs=1e-7)
    Mn, _, _ = mb.frame_matrices("numerical")
    assert Mn[26, 26] == pytest.approx(6778.376, abs=1e-3)   # README: M_N(27,27) = 7680.9 - 902.527


def test_specimen_model_is_the_benchmarks():
    sp = mb.specimen()
    # README section 3: M5 diagonal, circular frequencies, lateral stiffness with theta1 held (theta2-4 condensed)
    assert np.allclose(np.diag(sp.M5), [8.45399, 0.89044, 0.89044, 0.40905, 0.40905], atol=1e-5)
    w = np.sqrt(linalg.eigh(sp.K5, sp.M5, eigvals_only=True))
    assert np.allclose(w, [357.2, 927.1, 1102.7, 1629.8, 2061.4], atol=0.06)
    assert sp.K[0, 0] == pytest.approx(2.324e6, rel=1e-3)
    assert np.allclose(sp.S, -np.linalg.solve(sp.K5[2:, 2:], sp.K5[2:, :2]), rtol=1e-12)
    # the slave rows of K5 [I; S] vanish: the moment at joint 6 (F29 = -f3) has no stiffness part
    assert np.max(np.abs(sp.K5[2:, :2] + sp.K5[2:, 2:] @ sp.S)) < 1e-9 * np.abs(sp.K5).max()
    # modal damping, 5 % in every mode (README: C5 = M Phi diag(2 zeta w_i / m_i) Phi^T M)
    w2, phi = linalg.eigh(sp.K5, sp.M5)
    z = np.diag(phi.T @ sp.C5 @ phi) / (2 * np.sqrt(w2))
    assert np.allclose(z, 0.05, atol=2e-5)


def test_coupler_kinematics_inverse_then_forward_is_the_identity():
    setup = mb.coupler_setup()
    P = mb.parameters()["coupler"]
    dv, al = np.array(P["dv_m"]) * 1e3, np.radians(P["alpha_deg"])
    rng = np.random.default_rng(3)
    for x, th in zip(rng.uniform(-20, 20, 25), rng.uniform(-0.05, 0.05, 25)):
        q = setup.strokes([x, th])
        # README section 4: xa_i = x + d_v (cos(theta + alpha_i) - cos alpha_i); alpha rounded to 1e-4 deg there
        assert np.allclose(q, x + dv * (np.cos(th + al) - np.cos(al)), atol=5e-6)
        assert np.allclose(setup.forward(q), [x, th], atol=1e-10)
    J = setup.jacobian(np.zeros(2))
    assert np.allclose(J, [[1.0, 127.0], [1.0, -127.0]])       # linearized: xa1 = x + 0.127 theta (m), README


# -------------------------------------------------------------------------------------------------------- criteria
def test_finddelay_is_matlabs():
    # MATLAB's documented examples: Y delayed by two samples; Y advanced by three
    assert mb.finddelay([1, 2, 3], [0, 0, 1, 2, 3]) == 2
    assert mb.finddelay([0, 0, 0, 1, 2, 3, 0, 0], [1, 2, 3, 0]) == -3
    assert mb.finddelay(np.zeros(10), np.arange(10.0)) == 0
    # periodic: several lags fit, the smallest |lag| is returned; a sign-inverted copy counts (|xcorr|)
    t = np.arange(4096) / mb.FS_HZ
    x = np.sin(2 * np.pi * 8 * t)
    assert mb.finddelay(x, np.roll(x, 3)) == 3
    assert mb.finddelay(x, -np.roll(x, 5)) == 5
    # against the definition, c(m) = sum_n x(n + m) y(n), d = -argmax |c| (random signals of unequal lengths)
    rng = np.random.default_rng(1)
    for nx, ny in ((50, 50), (40, 57), (63, 31)):
        a, b = rng.standard_normal(nx), rng.standard_normal(ny)
        lags = np.arange(-(ny - 1), nx)
        c = [sum(a[n + m] * b[n] for n in range(ny) if 0 <= n + m < nx) for m in lags]
        m = lags[int(np.argmax(np.abs(c)))]
        if abs(m) <= max(nx, ny) - 1:
            assert mb.finddelay(a, b) == -m


def test_criteria_of_hand_made_signals():
    t = np.arange(0, 6, mb.DT)
    s = np.sin(2 * np.pi * 1.3 * t) * np.where((t > 0.5) & (t < 5.0), np.sin(np.pi * (t - 0.5) / 4.5) ** 2, 0.0)
    xa_t = np.column_stack([s, 2 * s])
    lag = 7
    xa_m = np.vstack([np.zeros((lag, 2)), xa_t[:-lag]])          # a pure 7-sample delay on both actuators
    num = np.column_stack([3 * s, 0.01 * s])
    fl = np.column_stack([s, 0.1 * s, 2 * s, 0.2 * s])
    c = mb.criteria(xa_t, xa_m, num, num, num, fl, fl)
    assert c["J1"] == pytest.approx([1e3 * lag / mb.FS_HZ] * 2) and c["J4"] == c["J1"]
    assert c["J5"] == [0.0, 0.0] and c["J8"] == [0.0] * 4
    # gain errors: 10 % on the measured strokes, the estimate 5 % off the targets, the reference 2 % below them,
    # the floors 4 % off the reference
    ref = num / 1.02
    c = mb.criteria(xa_t, 1.1 * xa_t, 1.05 * num, num, ref, 1.04 * fl, fl)
    assert c["J1"] == [0.0, 0.0]
    for j, v in (("J2", 10.0), ("J3", 10.0), ("J5", 5.0), ("J6", 5.0), ("J7", 100 * (1.05 * 1.02 - 1)),
                 ("J9", 100 * (1.05 * 1.02 - 1)), ("J8", 4.0), ("J10", 4.0)):
        assert c[j] == pytest.approx([v] * len(mb.CHANNELS[j]), rel=1e-9), j
    # std is the sample std of the difference, peak the largest |difference|: an offset counts in J3, not in J2
    c = mb.criteria(xa_t, xa_t + 0.1, num, num, num, fl, fl)
    assert c["J2"] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert c["J3"] == pytest.approx([100 * 0.1 / np.abs(xa_t[:, i]).max() for i in range(2)])
    assert set(c) == set(mb.CRITERIA) and all(len(c[j]) == len(mb.CHANNELS[j]) for j in mb.CRITERIA)
    assert mb.UNITS["J1"] == mb.UNITS["J4"] == "ms" and mb.UNITS["J10"] == "%"


def test_realizability_rule():
    # README section 6: V_i = (u_i / cg_i - c_i) / g_i; not realizable when both channels exceed 3.8 V
    v = mb.command_voltages([[1.053 * (3.8 * 7.4921 + 0.0092), 0.0]])
    assert v[0, 0] == pytest.approx(3.8) and v[0, 1] == pytest.approx(0.0059 / 7.3907)
    assert mb.realizable([[40.0, 0.0], [0.0, 0.0]]) and mb.realizable([[0.0, -40.0]])
    assert not mb.realizable([[40.0, 0.0], [0.0, -40.0]])


# -------------------------------------------------------------------------------------------------- uncertainty
def test_perturbed_plants_follow_the_benchmarks_uncertainty():
    nom = mb.Plant()
    plants = mb.perturbed_plants(400, seed=5)
    assert plants[0] == mb.perturbed_plants(1, seed=5)[0] and plants[0] != nom
    for p in plants[:20]:
        assert np.allclose(p.dc_gains(), nom.dc_gains(), rtol=1e-12)       # gains rescaled to the nominal DC gain
    # r -> r (1 + sigma N(0, 1)): relative changes of each root group have std sigma (400 draws: +-3.5 sigma/sqrt(2n))
    groups = {"z1": [(p.z1[i] / nom.z1[i] - 1) for p in plants for i in range(2)],
              "p1": [(p.p1[i] / nom.p1[i] - 1) for p in plants for i in range(2)],
              "frame": [(complex(p.frame) / complex(nom.frame)).real - 1 for p in plants],
              "z12": [p.z12 / nom.z12 - 1 for p in plants], "z22": [p.z22 / nom.z22 - 1 for p in plants],
              "p2": [(p.p2[i] / nom.p2[i] - 1) for p in plants for i in range(2)]}
    for name, d in groups.items():
        d = np.asarray(d)
        sd = mb.SIGMA[name]
        assert abs(d.std() / sd - 1) < 3.5 / np.sqrt(2 * d.size), (name, d.std())
        assert abs(d.mean()) < 3.5 * sd / np.sqrt(d.size), name
    # README: 0.055 (H11/H21 zeros), 0.06 (their real poles), 0.05 (frame pair), 0.03 (column-2 zeros and poles)
    assert mb.SIGMA == {"z1": 0.055, "p1": 0.06, "frame": 0.05, "z12": 0.03, "p2": 0.03, "z22": 0.03}
    # the frame pair is scaled as a whole (its angle kept): real and imaginary parts by the same factor
    f = np.array([complex(p.frame) for p in plants])
    assert np.allclose(f.imag / f.real, 63.0 / -50.0, rtol=1e-12)


# -------------------------------------------------------------------------------- the substructures against truths
def test_numerical_substructure_in_marths_is_the_benchmarks_newmark():
    # marths' newmark on the 29-equation model (massless rotations given 1e-9, equation 21 flipped, mm kN) against
    # the benchmark's Newmark with the singular M, SI: measured 2.3e-11 relative over 10 s
    from marths.substructure.integrators import make_integrator
    from marths.substructure.models import StructuralModel

    ag = _ag(10.0)
    sub = mb.numerical_substructure()
    integ = make_integrator("newmark", StructuralModel(sub["M"], sub["K"], sub["C"], iota=sub["iota"]), mb.DT)
    MN, KN, CN = mb.frame_matrices("numerical")
    step = _newmark(MN, KN, CN, mb.DT)
    l = mb.ground_influence()
    U, V, A = np.zeros(29), np.zeros(29), np.zeros(29)
    scale = np.where(mb.rotation_equations(), 1.0, 1e3)
    scale[20] = -1.0
    um, ue = np.zeros((ag.size, 29)), np.zeros((ag.size, 29))
    for k in range(ag.size):
        U, V, A = step(U, V, A, -MN @ l * ag[k] / 1e3)
        ue[k] = U * scale
        if k + 1 < ag.size:
            integ.step_ground(ag[k], np.zeros(0), ag[k + 1])
            um[k + 1] = integ.u
    err = np.std(um - ue, axis=0) / np.std(ue, axis=0)
    assert err.max() < 1e-8


def test_reference_response_newmark_and_lsim():
    ag = _ag(12.0)
    t = np.arange(ag.size) * mb.DT
    nm, ls = mb.reference_response(t, ag, "newmark"), mb.reference_response(t, ag)
    assert nm.shape == (ag.size, 6)
    # the benchmark's reference: Newmark of all 29 equations (singular M): measured 1.2e-11 of the peaks
    MR, KR, CR = mb.frame_matrices("reference")
    step = _newmark(MR, KR, CR, mb.DT)
    l = mb.ground_influence()
    U, V, A = np.zeros(29), np.zeros(29), np.zeros(29)
    ref = np.zeros((ag.size, 6))
    for k in range(ag.size):
        U, V, A = step(U, V, A, -MR @ l * ag[k] / 1e3)
        ref[k] = [1e3 * U[26], -U[20], 1e3 * U[25], U[21], 1e3 * U[12], U[2]]
    assert np.max(np.abs(nm - ref)) < 1e-9 * np.max(np.abs(ref))
    # lsim of the condensed frame: measured 2-3e-4 of the std from the Newmark step at 1024 Hz
    assert all(_rel(ls[:, i], nm[:, i]) < 1e-3 for i in range(6))
    with pytest.raises(ConfigError):
        mb.reference_response(t, ag, "euler")


def test_hybrid_test_matches_an_emulation_of_the_benchmarks_loop():
    # 12 s of El Centro x 0.4, compensation none, no noise. Measured: signals 4.5-6.5e-4 of their std apart, every J
    # within 0.045 points (departures of the module docstring: loop order with the force predictor, the specimen's
    # mass and the joint-6 moment left out, exact kinematics); without the predictor the signals are 6e-3 apart
    dur = 12.0
    o = emulate(_ag(dur) / 1e3)
    r = mb.run_one(compensation={"mode": "none"}, noise=False, duration=dur, reference="newmark")
    s = r["signals"]
    assert r["stable"] and not r["aborted"] and s["t"].size == o["num"].shape[0] == 12289
    for i in range(2):
        assert _rel(s["num"][:, i], o["num"][:, i]) < 2e-3
        assert _rel(s["xa_m"][:, i], o["xa_m"][:, i]) < 2e-3
        assert _rel(s["est"][:, i], o["est"][:, i]) < 2e-3
    for i in range(4):
        assert _rel(s["floors_num"][:, i] * (1e-3 if i % 2 == 0 else 1.0), o["nf"][:, i]) < 2e-3
    ref = r["reference"]
    assert np.allclose(ref[:, :2], o["ref"], rtol=0, atol=1e-9 * np.abs(o["ref"]).max())
    je = mb.criteria(o["xa_t"], o["xa_m"], o["est"], o["num"], o["ref"], o["nf"], o["rf"])
    for j in mb.CRITERIA:
        assert np.allclose(r["criteria"][j], je[j], atol=0.15), (j, r["criteria"][j], je[j])


# ------------------------------------------------------------------------------------------------------ the runs
# Measured, the full El Centro x 0.4 record (42169 steps, 2-4 s a run here), seed 0, per channel:
#   none : J1 40.04/23.44  J2 53.02/32.51  J5 39.43/11.79  J7 36.00/10.70  J8 6.31/6.67/6.32/6.52
#   ff   : J1 0.98/1.95    J2 4.31/5.24    J5 4.84/6.79    J7 10.46/8.14   J8 4.93/4.71/4.68/4.63
#   ff+fb: J1 0.98/1.95    J2 4.22/5.11    J5 4.73/6.60    J7 10.37/8.08   J8 4.98/4.73/4.72/4.66
EXPECTED = {"none": {"J2": [53.02, 32.51], "J7": [36.00, 10.70], "J8": [6.31, 6.67, 6.32, 6.52]},
            "ff": {"J2": [4.31, 5.24], "J7": [10.46, 8.14], "J8": [4.93, 4.71, 4.68, 4.63]},
            "ff+fb": {"J2": [4.22, 5.11], "J7": [10.37, 8.08], "J8": [4.98, 4.73, 4.72, 4.66]}}


@pytest.mark.parametrize("mode", ["none", "ff", "ff+fb"])
def test_compensators_run_the_full_record(mode):
    r = mb.run_one(compensation={"mode": mode})
    assert r["stable"] and not r["aborted"] and r["realizable"]
    assert r["signals"]["t"].size == 42169 and r["signals"]["t"][-1] == pytest.approx(42168 / 1024)
    c = r["criteria"]
    assert all(len(c[j]) == len(mb.CHANNELS[j]) and np.all(np.isfinite(c[j])) for j in mb.CRITERIA)
    for j, v in EXPECTED[mode].items():       # the noise draw moves them by a few 0.01 (seeds 0-3)
        assert np.allclose(c[j], v, atol=0.3), (mode, j, c[j])
    if mode != "none":
        assert max(c["J1"]) <= 2.0 and max(c["J2"]) < 6.0      # J1 within 2 samples, against 40 ms without
    # the benchmark's noise: one sequence, sigma 0.012394 mm, on both measured strokes
    d = r["signals"]["xa_m"] - r["result"].test_data["actuator_stroke"]
    assert np.allclose(d[:, 0], d[:, 1], rtol=0, atol=1e-12) and np.std(d[:, 0]) == pytest.approx(0.012394, rel=0.02)


def test_force_noise_is_the_specimen_model_of_the_stroke_noise():
    nz, tau = mb.noise_sequences(5000, seed=2)
    assert np.std(nz) == pytest.approx(mb.noise_sigma_mm(), rel=0.05) and mb.noise_sigma_mm() == pytest.approx(
        np.sqrt(1.5e-7 * 1024))
    J = mb.coupler_setup().jacobian(np.zeros(2))
    f = tau @ J                                             # f = J^T tau, row-wise
    nu = np.column_stack([nz, np.zeros_like(nz)])          # identical strokes: x moves, theta does not
    dnu = np.vstack([np.zeros((1, 2)), np.diff(nu, axis=0)]) / mb.DT
    sp = mb.specimen()
    assert np.allclose(f, nu @ mb.to_marths(sp.K).T + dnu @ mb.to_marths(sp.C).T, rtol=1e-10, atol=1e-14)


def test_run_benchmark_with_perturbed_plants_and_its_record(tmp_path):
    import h5py

    d = mb.run_benchmark(duration=8.0, perturbed=3, output_dir=str(tmp_path), figures=True)
    assert d["benchmark"] == "marths" and d["compensator"] == "ff" and d["record"] == "elcentro_1940_ns_chopra"
    assert d["stable"] and not d["aborted"] and d["units"] == mb.UNITS
    assert set(d["criteria"]) == set(mb.CRITERIA)
    p = d["perturbed"]
    assert p["count"] == 3 and len(p["plants"]) == 3 and 0.0 <= p["stable_fraction"] <= 1.0
    for j in mb.CRITERIA:
        n = len(mb.CHANNELS[j])
        assert len(p[j]["mean"]) == n and len(p[j]["max"]) == n
        assert all(mx >= mn for mn, mx in zip(p[j]["mean"], p[j]["max"]))
    assert p["stable_fraction"] == 1.0                      # 0.1-30 Hz: 70 perturbed plants drawn, all stable
    json.loads(json.dumps(d, default=str))
    with h5py.File(d["output"]) as h5:
        g = h5["benchmark"]
        assert g.attrs["name"] == "marths" and bool(g.attrs["stable"])
        assert np.allclose(g.attrs["J2"], d["criteria"]["J2"]) and len(g.attrs["J8"]) == 4
        assert g["reference"].shape == (8193, 6)
        assert json.loads(g.attrs["units"])["J1"] == "ms"
    assert any(str(f).endswith("_floors.png") for f in d["figures"])


def test_config_is_an_ordinary_configuration(tmp_path):
    from marths.config import load_config

    cfg = load_config(mb.config(output_dir=str(tmp_path), duration=6.0))
    st = cfg["structure"]
    assert cfg["loop"]["dt"] == 1 / 1024 and cfg["setup"]["kind"] == "coupler2" and st["integrator"] == "newmark"
    assert st["interface_dofs"] == [26, 20] and st["interface"] == ["x", "theta"] and st["force_predictor"]
    assert cfg["compensation"]["mode"] == "ff" and cfg["compensation"]["ff_band_hz"] == [0.1, 30.0]
    assert np.flatnonzero(st["iota"]).tolist() == [12, 25, 26]
    assert cfg["daq"]["sensor_noise_file"].endswith(".npy")
    c = mb.config(noise="independent", compensation={"mode": "ff", "ff_band_hz": [0.1, 20.0]})
    assert c["daq"] == {"enabled": True, "sensor_noise_psd": 1.5e-7} and c["compensation"]["ff_band_hz"] == [0.1, 20.0]
    assert "daq" not in mb.config(noise=False)
    with pytest.raises(ConfigError):
        mb.config(noise="loud")


# ------------------------------------------------------------------------------------------ the command line
def test_cli_json_of_the_multiaxial_benchmark(tmp_path):
    import json
    from importlib import resources

    import jsonschema

    p = run_marths("benchmark", "marths", "--duration", "8", "--perturbed", "2", "--json", "-q", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    d = json.loads(p.stdout)
    jsonschema.validate(d, json.loads((resources.files("marths") / "schemas" / "benchmark.json").read_text()))
    assert d["benchmark"] == "marths" and d["compensator"] == "ff" and d["config"]["dt"] == 1 / 1024
    assert len(d["criteria"]["J1"]) == 2 and len(d["criteria"]["J8"]) == 4 and "J10" in d["criteria"]
    assert d["perturbed"]["count"] == 2 and len(d["perturbed"]["J2"]["mean"]) == 2
    assert all((tmp_path / f).exists() for f in d["files"])


@pytest.mark.parametrize("args,name", [(["--case", "2"], "--case"), (["--compensator", "sample"], "sample")])
def test_cli_multiaxial_bad_input_is_one_line(tmp_path, args, name):
    p = run_marths("benchmark", "marths", *args, cwd=tmp_path)
    assert p.returncode == 1 and p.stderr.count("\n") == 1 and name in p.stderr, p.stderr
