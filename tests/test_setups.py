"""Setups (marths.setup): exactness of the kinematics, virtual work, the benchmark's coupler, the TOML refusals.

Independent truths: the benchmark's own closed form of the coupler (marths_bmk README section 4), distances between
points for finite-length actuators, central finite differences of the strokes for the force map, and the
CartesianTransforms the platform setup wraps. Bounds are a small multiple of the measured error (named in comments,
measured on x86-64, numpy/numba of the project's environment).
"""

from __future__ import annotations

import math
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

from marths.blocks import Setup, Signals
from marths.config import check_options
from marths.errors import ConfigError
from marths.platform.transforms import CartesianTransforms
from marths.setup import ActuatorSetup, PlanarSetup, PlatformSetup
from marths.setup import build

CTX = SimpleNamespace(dt=1e-3, config={})

# the multi-axial RTHS benchmark's coupler (Condori Uribe et al. 2023; marths_bmk README section 4):
# x_v = 0.2667 m, y_v = -+0.127 m; d_v = sqrt(x_v^2 + y_v^2) = 0.295394 m,
# alpha = -+atan(0.127 / 0.2667) = -+25.4633 deg
XV, YV = 266.7, 127.0
DV_PRINTED, ALPHA_PRINTED_DEG = 295.394, 25.4633


def _rot(th):
    return np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])


# name -> (constructor, half-range of the random poses per DOF)
CASES = {
    "actuators_gains": (lambda: ActuatorSetup(names=["A1", "A2", "A3"], gains=[2.0, -0.5, 1.5],
                                              stroke_mm=[[-100.0, 100.0]]), [20.0, 20.0, 20.0]),
    "actuators_matrix": (lambda: ActuatorSetup(matrix=[[1.0, 127.0], [1.0, -127.0]], dofs=["x", "theta"],
                                               dof_units=["mm", "rad"], force_units=["kN", "kN mm"]), [20.0, 0.1]),
    "coupler2_inf": (lambda: PlanarSetup("coupler2"), [20.0, 0.1]),
    "coupler2_finite": (lambda: PlanarSetup("coupler2", lengths_mm=[800.0, 600.0]), [20.0, 0.1]),
    "planar3": (lambda: PlanarSetup("planar3"), [20.0, 20.0, 0.05]),
    "planar3_redundant": (lambda: PlanarSetup("planar3", attachments_mm=[[0, 0], [-250, 0], [250, 0], [0, 100]],
                                              directions=[[1, 0], [0, 1], [0, 1], [1, 1]],
                                              lengths_mm=[1000, 1000, 1000, "inf"]), [20.0, 20.0, 0.05]),
    "platform_small_lbcb": (lambda: PlatformSetup("small_lbcb"), [10.0, 10.0, 10.0, 0.02, 0.02, 0.02]),
}


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    make, half = CASES[request.param]
    return request.param, make(), np.array(half)


def _poses(half, n, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (n, len(half))) * half


def _sensors(setup, u, q):
    """What the plant's sensors read at the pose u: the platform's external sensors, else the actuators' own."""
    if isinstance(setup, PlatformSetup):
        return setup.platform.sensors.strokes(u)
    return q.copy()


def _measure_converged(setup, s, tau, calls=1):
    ok = True
    for _ in range(calls):
        ok = setup.measure(s, tau) and ok
    return ok


def _calls(setup):
    # the platform's LFKT does one Gauss-Newton step per sample: hold the reading a few samples (4 needed, measured)
    return 8 if isinstance(setup, PlatformSetup) else 1


def _platform(setup):
    return isinstance(setup, PlatformSetup)


def test_declarations(case):
    name, s, _ = case
    assert isinstance(s, Setup)
    for attr in ("dofs", "forces", "actuators", "sensor_channels", "load_cell_channels"):
        assert isinstance(getattr(s, attr), Signals), attr
    nd, na = len(s.dofs), len(s.actuators)
    assert len(s.forces) == nd and len(s.load_cell_channels) == na and s.stroke_limits.shape == (na, 2)
    assert s.y.shape == (nd,) and s.f.shape == (nd,)
    assert s.force_capacity.shape == (na,) and s.velocity_limit.shape == (na,)
    assert np.all(s.stroke_limits[:, 0] <= 0) and np.all(s.stroke_limits[:, 1] >= 0)
    assert s.jacobian(np.zeros(nd)).shape == (na, nd)


def test_forward_inverts_strokes(case):
    name, s, half = case
    U = _poses(half, 40)
    Q = s.strokes(U)
    assert Q.shape == (40, len(s.actuators))
    err = np.array([s.forward(q) - u for q, u in zip(Q, U)])
    rot = s.dofs.rotational()
    # measured: planar and actuators <= 7.1e-15 mm, 2.8e-17 rad; platform (geometry's FKT) 9.0e-14 mm, 7.6e-16 rad
    tol_mm, tol_rad = (5e-13, 5e-15) if _platform(s) else (5e-14, 2e-16)
    assert np.max(np.abs(err[:, ~rot])) < tol_mm
    if rot.any():
        assert np.max(np.abs(err[:, rot])) < tol_rad


def test_runtime_path_identity(case):
    name, s, half = case
    na = len(s.actuators)
    q = np.zeros(na)
    tau = np.random.default_rng(1).normal(size=na)
    worst = 0.0
    for u in _poses(half, 25, seed=2):
        s.reset()
        assert s.inverse(u, q) == -1
        # the run-time inverse is the design-time one (measured: identical)
        assert np.max(np.abs(q - s.strokes(u))) < 1e-13
        assert _measure_converged(s, _sensors(s, u, q), tau, _calls(s))
        worst = max(worst, float(np.max(np.abs(s.y - u))))
    # measured: planar / actuators <= 5.3e-15 (Gauss-Newton from home: 4 iterations), platform 2.1e-14 (4 samples)
    assert worst < (1e-13 if _platform(s) else 3e-14)


def test_runtime_tracks_a_trajectory_from_the_last_estimate(case):
    """A slowly moving pose, one reading per step: the estimate follows from the last one."""
    name, s, half = case
    na = len(s.actuators)
    q = np.zeros(na)
    s.reset()
    t = np.linspace(0.0, 1.0, 2000 if _platform(s) else 200)
    worst = 0.0
    for k, tk in enumerate(t):
        u = half * np.sin(2 * np.pi * tk * (1 + np.arange(len(half))) / 2)
        assert s.inverse(u, q) == -1
        assert s.measure(_sensors(s, u, q), np.ones(na))
        if k > 0:
            worst = max(worst, float(np.max(np.abs(s.y - u))))
    if _platform(s):
        # one Gauss-Newton step per sample: the lag is second order in the step, here up to 0.1 mm per sample
        # (measured 2.3e-5 mm; 2.3e-3 with 10x larger steps)
        assert worst < 1e-4
    else:
        assert worst < 5e-14  # measured 1.1e-14


def _fd_jacobian(s, u, half):
    """Central finite differences of the design-time strokes (h: 1e-3 mm, 1e-5 rad)."""
    rot = s.dofs.rotational()
    J = np.empty((len(s.actuators), len(u)))
    for j in range(len(u)):
        h = 1e-5 if rot[j] else 1e-3
        e = np.zeros(len(u))
        e[j] = h
        J[:, j] = (s.strokes(u + e) - s.strokes(u - e)) / (2 * h)
    return J


def test_virtual_work(case):
    """f from the measured forces: f . du = tau . dq for small du (finite differences of the strokes)."""
    name, s, half = case
    rng = np.random.default_rng(3)
    na = len(s.actuators)
    q = np.zeros(na)
    worst_f = worst_w = 0.0
    for u in _poses(half, 10, seed=4):
        tau = rng.normal(scale=5.0, size=na)  # kN
        s.reset()
        s.inverse(u, q)
        assert _measure_converged(s, _sensors(s, u, q), tau, _calls(s))
        Jfd = _fd_jacobian(s, u, half)
        scale = np.abs(Jfd).T @ np.abs(tau)
        worst_f = max(worst_f, float(np.max(np.abs(s.f - Jfd.T @ tau) / scale)))
        du = rng.normal(size=len(u)) * half * 1e-4
        dq = s.strokes(u + du / 2) - s.strokes(u - du / 2)
        worst_w = max(worst_w, abs(s.f @ du - tau @ dq) / (np.abs(s.f) @ np.abs(du)))
    # measured, relative: f against J_fd^T tau 1.8e-11 (planar), 9.9e-11 (platform); the work f.du against tau.dq
    # 8.2e-12 (planar), 1.1e-10 (platform): the finite differences' round-off
    assert worst_f < 5e-10
    assert worst_w < 5e-10


def test_coupler2_strokes_are_the_benchmarks_closed_form():
    s = PlanarSetup("coupler2")
    U = np.column_stack([np.linspace(-40, 40, 81), np.linspace(-0.15, 0.12, 81)])
    Q = s.strokes(U)
    x, th = U[:, 0], U[:, 1]
    # d_v and alpha derived from x_v, y_v as the README does (d_v = sqrt(x_v^2 + y_v^2), alpha = atan(y_v / x_v))
    dv = math.sqrt(XV ** 2 + YV ** 2)
    for i, alpha in enumerate((-math.atan(YV / XV), math.atan(YV / XV))):
        xa = x + dv * (np.cos(th + alpha) - np.cos(alpha))
        assert np.max(np.abs(Q[:, i] - xa)) < 2e-13  # measured 3.6e-14 mm
    # with the printed constants (d_v = 295.394 mm, alpha = -+25.4633 deg): their rounding only
    for i, sign in enumerate((-1.0, 1.0)):
        a = sign * math.radians(ALPHA_PRINTED_DEG)
        xa = x + DV_PRINTED * (np.cos(th + a) - np.cos(a))
        assert np.max(np.abs(Q[:, i] - xa)) < 2e-4  # measured 6.5e-5 mm at |theta| <= 0.15 rad
    # the linearization the README gives: xa1 = x + 127 theta, xa2 = x - 127 theta
    J = s.jacobian(np.zeros(2))
    assert np.allclose(J, [[1.0, YV], [1.0, -YV]], rtol=0, atol=1e-12)


def test_coupler2_forward_against_the_benchmarks_inverse():
    """The benchmark's diagram: s = (a1 - a2) / (2 d_v sin alpha2), theta = asin(s) (exact for this geometry),
    x = a1 - d_v (cos(alpha1 + theta) - cos alpha1)."""
    s = PlanarSetup("coupler2")
    dv, a2 = math.sqrt(XV ** 2 + YV ** 2), math.atan(YV / XV)
    worst = np.zeros(2)
    for u in _poses([30.0, 0.12], 30, seed=5):
        q = s.strokes(u)
        th = math.asin((q[0] - q[1]) / (2 * dv * math.sin(a2)))
        x = q[0] - dv * (math.cos(-a2 + th) - math.cos(-a2))
        worst = np.maximum(worst, np.abs(s.forward(q) - [x, th]))
    assert worst[0] < 2e-13 and worst[1] < 2e-16  # measured 2.8e-14 mm, 2.8e-17 rad


@pytest.mark.parametrize("make", [
    lambda: PlanarSetup("coupler2", lengths_mm=[800.0, 600.0]),
    lambda: PlanarSetup("planar3"),
    lambda: PlanarSetup("planar3", attachments_mm=[[0, 50], [-250, -30], [300, 10]],
                        directions=[[1, 0.2], [0.1, 1], [-0.2, 1]], lengths_mm=[900, 1100, 700]),
], ids=["coupler2_finite", "planar3_default", "planar3_skew"])
def test_finite_length_strokes_are_distances(make):
    """Stroke = distance from the fixed base to the moved attachment point, minus the home length."""
    s = make()
    worst = 0.0
    half = [20.0, 0.1] if s.kind == "coupler2" else [20.0, 20.0, 0.08]
    for u in _poses(half, 40, seed=6):
        pose = dict(zip(s.dofs.names, u))
        c = np.array([pose.get("x", 0.0), pose.get("y", 0.0)])
        R = _rot(pose.get("theta", 0.0))
        q = s.strokes(u)
        for i, (a, e, L) in enumerate(zip(s.attachments, s.directions, s.lengths)):
            base = a - L * e / np.linalg.norm(e)
            moved = c + R @ a
            worst = max(worst, abs(q[i] - (np.linalg.norm(moved - base) - L)))
    assert worst < 2e-12  # measured 4.6e-13 mm (the distances' own cancellation, ~L eps)


def test_long_finite_actuators_tend_to_the_infinite_ones():
    u = np.array([15.0, 0.08])
    q_inf = PlanarSetup("coupler2").strokes(u)
    q_long = PlanarSetup("coupler2", lengths_mm=1e9).strokes(u)
    # the finite-length correction is about |d_perp|^2 / (2 L) (d_perp: the attachment's motion across the line of
    # action, ~21 mm here): 2.2e-7 mm for L = 1e9 mm (measured 2.4e-7)
    assert np.max(np.abs(q_long - q_inf)) < 1e-6


def test_limits_nan_and_tare():
    s = PlanarSetup("coupler2")
    q = np.zeros(2)
    assert s.inverse(np.array([45.0, 0.0]), q) == -1
    assert s.inverse(np.array([45.0, 0.05]), q) == 0  # A1: x + 127 theta > 50
    assert s.inverse(np.array([45.0, -0.05]), q) == 1
    assert s.inverse(np.array([np.nan, 0.0]), q) == 0
    a = ActuatorSetup(names=["A1", "A2"], gains=[1.0, 2.0])
    assert a.inverse(np.array([10.0, 30.0]), q) == 1
    assert a.inverse(np.array([np.nan, 0.0]), q) == 0
    # NaN reading: refused, and the next good reading is measured from the last good estimate
    u = np.array([10.0, 0.02])
    s.reset()
    s.inverse(u, q)
    assert s.measure(q, np.zeros(2))
    assert not s.measure(np.array([np.nan, 1.0]), np.zeros(2))
    assert not s.measure(q, np.array([np.inf, 0.0]))
    assert s.measure(q, np.zeros(2)) and np.allclose(s.y, u, rtol=0, atol=1e-12)
    # a reading no pose gives (both 100 mm actuators shorter than zero length): not converged, estimate kept
    short = PlanarSetup("coupler2", lengths_mm=100.0)
    short.reset()
    assert not short.measure(np.array([-150.0, -150.0]), np.zeros(2))
    assert np.array_equal(short._est, [0.0, 0.0])
    # tare: a reading at home subtracted from later readings
    tare = np.array([0.3, -0.2])
    for setup in (s, ActuatorSetup(names=["A1", "A2"])):
        setup.reset(tare)
        setup.inverse(u, q)
        assert setup.measure(q + tare, np.zeros(2))
        assert np.allclose(setup.y, setup.forward(q), rtol=0, atol=1e-12)


def test_actuator_lti_is_the_gain():
    s = ActuatorSetup(matrix=[[1.0, 127.0], [1.0, -127.0]])
    sys = s.lti()
    assert sys.nstates == 0 and np.allclose(sys.dcgain(), s.G)
    assert list(sys.input_labels) == ["x1", "x2"] and list(sys.output_labels) == ["A1", "A2"]
    one = ActuatorSetup()
    assert one.dofs.names == ("x",) and one.forces.names == ("fx",) and one.actuators.names == ("A1",)
    assert one.dofs.units == ("mm",) and one.load_cell_channels.units == ("kN",)


def test_platform_is_cartesian_transforms():
    """Same numbers as the CartesianTransforms it wraps, bit for bit, over a noisy trajectory."""
    s = PlatformSetup("small_lbcb")
    ref = CartesianTransforms(s.platform)
    rng = np.random.default_rng(7)
    q1, q2 = np.zeros(6), np.zeros(6)
    s.reset()
    ref.reset()
    for k in range(50):
        u = np.array([5, -3, 1, 0.01, -0.005, 0.02]) * math.sin(0.1 * k)
        assert s.inverse(u, q1) == ref.inverse(u, q2)
        assert np.array_equal(q1, q2)
        sens = s.platform.sensors.strokes(u) + rng.normal(scale=0.01, size=6)
        tau = rng.normal(size=6)
        assert s.measure(sens, tau) == ref.measure(sens, tau)
        assert np.array_equal(s.y, ref.y) and np.array_equal(s.f, ref.f)
    assert s.actuators.names == s.platform.actuators.names
    assert s.sensor_channels.names == s.platform.sensors.names
    assert s.forces.units[3:] == ("kN mm",) * 3
    assert np.array_equal(s.velocity_limit, s.platform.actuators.velocity) and s.rate_limit is False


def test_kernels_do_not_allocate():
    """The run-time kernels, called in a compiled loop, allocate nothing (numba's NRT allocation counter; the module
    is part of every numba the project accepts, numba>=0.59: imported unconditionally, no skip)."""
    from numba import njit
    from numba.core.runtime import _nrt_python as nrt
    from numba.core.runtime import rtsys

    from marths.setup import actuators as act_mod
    from marths.setup import planar as pl

    @njit
    def drive(n, s, u, q, lim, G, Gi, y, f, tare):
        for _ in range(n):
            pl._inverse(u, s[0], s[1], q, lim)
            pl._forward(q, tare, q, s[0], s[1], s[2], s[3], y, f, s[4], s[5], s[6], s[7], s[8], s[9], 1e-12, 20)
            act_mod._inverse(y, G, y, lim)
            act_mod._measure(y, y, y, Gi, G, y, f)

    p = PlanarSetup("planar3")
    st = (p._geom, p._idx, p._scale, p._est, p._J, p._M, p._t, p._qm, p._rhs, p._du)
    a = ActuatorSetup(n=3)
    args = (st, np.array([5.0, 3.0, 0.02]), np.zeros(3), p.stroke_limits, a.G, a.G_inv, p.y, p.f, np.zeros(3))
    drive(1, *args)
    was = nrt.memsys_stats_enabled()
    nrt.memsys_enable_stats()
    try:
        s0 = rtsys.get_allocation_stats()
        drive(1, *args)
        s1 = rtsys.get_allocation_stats()
        drive(1000, *args)
        s2 = rtsys.get_allocation_stats()
    finally:
        if not was:
            nrt.memsys_disable_stats()
    # the same count for 1 and 1000 iterations: only the call's own argument handling allocates
    assert (s2.alloc - s1.alloc) == (s1.alloc - s0.alloc)
    assert (s2.mi_alloc - s1.mi_alloc) == (s1.mi_alloc - s0.mi_alloc)


# -- TOML builders ---------------------------------------------------------------------------------------------
def _build(kind, options):
    factory, keys, _ = build.SETUP_KINDS[kind]
    return factory(check_options(keys, options, f"setup.{kind}"), CTX)


def test_builders_defaults_and_toml():
    c = _build("coupler2", {})
    assert c.kind == "coupler2" and c.dofs.names == ("x", "theta") and c.forces.units == ("kN", "kN mm")
    assert np.all(np.isinf(c.lengths)) and np.array_equal(c.stroke_limits, [[-50, 50], [-50, 50]])
    p3 = _build("planar3", {})
    assert p3.dofs.names == ("x", "y", "theta") and np.array_equal(p3.lengths, [1000.0] * 3)
    a = _build("actuators", {"gains": [2.0]})
    assert a.dofs.names == ("x",) and a.G[0, 0] == 2.0
    a = _build("actuators", {"names": ["A1", "A2"], "length_unit": "in", "force_unit": "kip"})
    assert a.dofs.names == ("x1", "x2") and a.dofs.units == ("in", "in") and a.forces.units == ("kip", "kip")
    plat = _build("platform", {})
    assert isinstance(plat, PlatformSetup) and plat.platform.name == "small_lbcb" and plat.dt == CTX.dt
    ctx = SimpleNamespace(dt=1 / 1024, config={"platform": {"preset": "hexapod", "jacobian": "constant",
                                                             "velocity_limit": True}})
    hexa = build.platform_setup({}, ctx)
    assert hexa.actuators.names == tuple(f"L{i}" for i in range(1, 7)) and hexa.rate_limit and hexa.dt == 1 / 1024
    assert not hexa.transforms.incremental
    text = """
    [coupler2]
    lengths_mm = ["inf", 800.0]
    stroke_mm = [[-30, 30], [-29.6, 29.6]]
    force_capacity_kN = [9.34]
    [planar3]
    lengths_mm = inf
    """
    d = tomllib.loads(text)
    c = _build("coupler2", d["coupler2"])
    assert np.isinf(c.lengths[0]) and c.lengths[1] == 800.0 and np.array_equal(c.force_capacity, [9.34, 9.34])
    opts = check_options(build.PLANAR3_KEYS, d["planar3"], "setup.planar3")
    assert opts["lengths_mm"] == "inf"  # normalized: JSON-safe in the record
    assert np.all(np.isinf(build.planar3_setup(opts, CTX).lengths))


REFUSALS = [
    ("coupler2", {"attachments_mm": [[266.7, 0.0], [266.7, 0.0]]}, "setup.coupler2.attachments_mm", "singular"),
    ("coupler2", {"attachments_mm": [[266.7, 1e-7], [266.7, -1e-7]]}, "setup.coupler2.attachments_mm",
     "condition number"),
    ("planar3", {"directions": [[1, 0], [1, 0], [1, 0]]}, "setup.planar3.directions", "cannot move"),
    ("planar3", {"lengths_mm": [0.0, 1000.0, 1000.0]}, "setup.planar3.lengths_mm", "zero-length"),
    ("planar3", {"lengths_mm": -5.0}, "setup.planar3.lengths_mm", "zero-length"),
    ("planar3", {"directions": [[0, 0], [0, 1], [0, 1]]}, "setup.planar3.directions", "zero direction"),
    ("coupler2", {"stroke_mm": [[10.0, 50.0]]}, "setup.coupler2.stroke_mm", "min <= 0 <= max"),
    ("coupler2", {"stroke_mm": [[50.0, -50.0]]}, "setup.coupler2.stroke_mm", "min < max"),
    ("planar3", {"stroke_mm": [[-50, 50], [-50, 50]]}, "setup.planar3.stroke_mm", "3 rows"),
    ("coupler2", {"attachments_mm": [[266.7, -127], [266.7, 127], [0, 0]], "directions": [[1, 0]] * 3},
     "setup.coupler2.attachments_mm", "exactly 2"),
    ("planar3", {"attachments_mm": [[0, 0], [100, 0]], "directions": [[1, 0], [0, 1]]},
     "setup.planar3.attachments_mm", "exactly 3"),
    ("planar3", {"directions": [[1, 0], [0, 1]]}, "setup.planar3.directions", "3 rows"),
    ("planar3", {"lengths_mm": [1000, 1000]}, "setup.planar3.lengths_mm", "2 entries for 3"),
    ("coupler2", {"velocity_mm_s": [100.0, 200.0, 300.0]}, "setup.coupler2.velocity_mm_s", "3 entries for 2"),
    ("coupler2", {"names": ["A1", "A2", "A3"]}, "setup.coupler2.names", "3 names for 2"),
    ("coupler2", {"names": ["A 1", "A2"]}, "setup.coupler2.names", "without spaces"),
    ("coupler2", {"attachments_mm": [[math.nan, 0.0], [266.7, 127.0]]}, "setup.coupler2.attachments_mm", "finite"),
    ("coupler2", {"directions": [[math.inf, 0.0], [1.0, 0.0]]}, "setup.coupler2.directions", "finite"),
    ("coupler2", {"lengths_mm": math.nan}, "setup.coupler2.lengths_mm", "inf"),
    ("coupler2", {"lengths_mm": "long"}, "setup.coupler2.lengths_mm", "inf"),
    ("coupler2", {"foo": 1}, "setup.coupler2.foo", "unknown key"),
    ("actuators", {"names": ["A1", "A2"], "gains": [1.0, 2.0, 3.0]}, "setup.actuators.gains", "3 entries for 2"),
    ("actuators", {"gains": [1.0, 0.0]}, "setup.actuators.gains", "zero gain"),
    ("actuators", {"matrix": [[1.0, 2.0], [2.0, 4.0]]}, "setup.actuators.matrix", "singular"),
    ("actuators", {"names": ["A1", "A2"], "matrix": [[1.0, 2.0]]}, "setup.actuators.matrix", "1 entries for 2"),
    ("actuators", {"matrix": [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0]]}, "setup.actuators.matrix", "2 x 2"),
    ("actuators", {"gains": [1.0], "matrix": [[1.0]]}, "setup.actuators.gains", "exclusive"),
    ("actuators", {"stroke_mm": [[0.0, 0.0]]}, "setup.actuators.stroke_mm", "min < max"),
    ("actuators", {"force_capacity_kN": [0.0]}, "setup.actuators.force_capacity_kN", "must be > 0"),
    ("actuators", {"stroke_mm": [10.0, 50.0]}, "setup.actuators.stroke_mm", "the home stroke 0 must be in range"),
    ("actuators", {"n": 2, "dofs": ["x"]}, "setup.actuators.dofs", "1 entries for 2"),
    ("actuators", {"gains": [1.0, math.inf]}, "setup.actuators.gains", "finite"),
]


@pytest.mark.parametrize("kind,options,key,reason", REFUSALS,
                         ids=[f"{k}-{'-'.join(o)}-{r.split()[0]}" for k, o, _, r in REFUSALS])
def test_refusals_name_the_key(kind, options, key, reason):
    with pytest.raises(ConfigError) as exc:
        _build(kind, options)
    msg = str(exc.value)
    assert key in msg and reason in msg and "\n" not in msg, msg


def test_the_coupler_estimate_follows_a_trajectory_one_reading_per_step():
    """inverse + measure once per step along a trajectory: the last estimate is the last pose (the cost per step is
    measured by benchmarks/bench_blocks.py, not asserted here)."""
    s = PlanarSetup("coupler2")
    n = 20000
    U = np.column_stack([20 * np.sin(np.linspace(0, 20, n)), 0.05 * np.sin(np.linspace(0, 13, n))])
    q, tau = np.zeros(2), np.array([1.0, -1.0])
    s.reset()
    s.inverse(U[0], q)
    s.measure(q, tau)
    for k in range(n):
        s.inverse(U[k], q)
        s.measure(q, tau)
    worst = float(np.max(np.abs(s.y - U[-1])))
    assert worst < 1e-15   # the last estimate is the last pose (measured 3.5e-18)


def test_platform_design_time_through_the_command_map():
    """With a calibration command map (A, b), strokes/forward/jacobian describe what inverse() commands."""
    rng = np.random.default_rng(8)
    A = np.eye(6) + rng.normal(scale=0.01, size=(6, 6))
    b = rng.normal(scale=0.1, size=6) * [1, 1, 1, 0.001, 0.001, 0.001]
    s = PlatformSetup("small_lbcb", command_map=(A, b))
    q = np.zeros(6)
    half = np.array(CASES["platform_small_lbcb"][1])
    worst_q = worst_u = worst_j = 0.0
    for u in _poses(half, 10, seed=9):
        assert s.inverse(u, q) == -1
        worst_q = max(worst_q, float(np.max(np.abs(s.strokes(u) - q))))
        worst_u = max(worst_u, float(np.max(np.abs(s.forward(q) - u))))
        J = _fd_jacobian(s, u, half)
        worst_j = max(worst_j, float(np.max(np.abs(s.jacobian(u) - J) / (1 + np.abs(J)))))
    # measured: identical strokes, 9.2e-14 (mm, rad), 2.5e-9 (relative; the finite differences)
    assert worst_q < 1e-13 and worst_u < 5e-13 and worst_j < 1e-8
