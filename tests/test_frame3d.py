"""The built-in 3-D elastic frame (marths.substructure.frame3d, thesis 8.2.1): the frame element's stiffness against
its closed form, its symmetry and rigid-body modes, the built-in frame and its partition at the experimental column,
and the frame against OpenSees' elasticBeamColumn model of the same frame (periods; a short hybrid simulation).
OpenSees runs in a subprocess (it prints on exit and keeps global state), once for the whole file."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from importlib.resources import files

import numpy as np
import pytest

from marths.errors import ConfigError
from marths.substructure.frame3d import (Section, chapter7_frame, element_stiffness_global, frame_element_stiffness,
                                         local_axes)

E, G, A, IY, IZ, J, L = 200.0, 76.9, 800.0, 5.0e4, 2.0e4, 7.0e4, 457.2
EW = str(files("marths") / "data" / "ground_motions" / "elcentro_1940_ew.txt")


def _k():
    return frame_element_stiffness(E, G, A, IY, IZ, J, L)


# ------------------------------------------------------------------------------------------------ the element
def test_cantilever_tip_stiffness_is_the_closed_form():
    """End i fixed: the tip (end j) flexibility inverted gives 3EI/L^3 across both planes, EA/L, GJ/L, and the tip
    rotation under a tip moment EI/L."""
    Kjj = _k()[6:, 6:]
    F = np.linalg.inv(Kjj)                      # tip flexibility: u = F f
    assert 1 / F[0, 0] == pytest.approx(E * A / L, rel=1e-12)
    assert 1 / F[1, 1] == pytest.approx(3 * E * IZ / L**3, rel=1e-12)   # v: bending about z
    assert 1 / F[2, 2] == pytest.approx(3 * E * IY / L**3, rel=1e-12)   # w: bending about y
    assert 1 / F[3, 3] == pytest.approx(G * J / L, rel=1e-12)
    assert 1 / F[4, 4] == pytest.approx(E * IY / L, rel=1e-12)
    assert 1 / F[5, 5] == pytest.approx(E * IZ / L, rel=1e-12)
    assert F[1, 5] == pytest.approx(L**2 / (2 * E * IZ), rel=1e-12)     # a tip force turns the tip by PL^2/2EI
    assert F[2, 4] == pytest.approx(-L**2 / (2 * E * IY), rel=1e-12)    # theta_y = -dw/dx


def test_fixed_fixed_terms_are_the_closed_form():
    k = _k()
    assert k[1, 1] == k[7, 7] == pytest.approx(12 * E * IZ / L**3) and k[1, 7] == pytest.approx(-12 * E * IZ / L**3)
    assert k[2, 2] == pytest.approx(12 * E * IY / L**3) and k[2, 8] == pytest.approx(-12 * E * IY / L**3)
    assert k[1, 5] == k[1, 11] == pytest.approx(6 * E * IZ / L**2)
    assert k[7, 5] == k[7, 11] == pytest.approx(-6 * E * IZ / L**2)
    assert k[2, 4] == k[2, 10] == pytest.approx(-6 * E * IY / L**2)
    assert k[8, 4] == k[8, 10] == pytest.approx(6 * E * IY / L**2)
    assert k[5, 5] == pytest.approx(4 * E * IZ / L) and k[5, 11] == pytest.approx(2 * E * IZ / L)
    assert k[4, 4] == pytest.approx(4 * E * IY / L) and k[4, 10] == pytest.approx(2 * E * IY / L)
    assert k[0, 6] == pytest.approx(-E * A / L) and k[3, 9] == pytest.approx(-G * J / L)
    # nothing couples axial, torsion and the two bending planes
    groups = [(0, 6), (3, 9), (1, 5, 7, 11), (2, 4, 8, 10)]
    for a in groups:
        for b in groups:
            if a != b:
                assert not np.any(k[np.ix_(a, b)])


@pytest.mark.parametrize("xj, vecxz", [((457.2, 0, 0), (0, 0, 1)), ((300.0, -200.0, 400.0), (1.0, 2.0, 0.5)),
                                       ((0, 0, 457.2), (1, 0, 0))])
def test_free_element_is_symmetric_with_six_rigid_body_modes(xj, vecxz):
    """In any orientation: K = K^T, exactly 6 zero eigenvalues (the others > 0), and the rigid-body motions
    u = t + theta x r, rotations theta, are among them."""
    xi = np.array([10.0, 20.0, -5.0])
    xj = xi + np.asarray(xj, float)
    K = element_stiffness_global(xi, xj, Section(E, G, A, IY, IZ, J), vecxz)
    assert np.array_equal(K, K.T)
    w = np.linalg.eigvalsh(K)
    scale = w.max()
    assert np.sum(np.abs(w) < 1e-10 * scale) == 6 and np.sum(w > 1e-10 * scale) == 6
    rng = np.random.default_rng(3)
    for _ in range(4):
        t, th = rng.normal(size=3), rng.normal(size=3) * 1e-2
        r = np.r_[t + np.cross(th, xi), th, t + np.cross(th, xj), th]
        assert np.abs(K @ r).max() < 1e-9 * scale * np.abs(r).max()


def test_local_axes_follow_opensees_geomtransf_linear():
    """y = vecxz x x, z = x x y: a beam along X with vecxz = Z has y = Y, z = Z; a column along Z with vecxz = X has
    y = -Y, z = X."""
    assert np.allclose(local_axes((0, 0, 0), (1000, 0, 0), (0, 0, 1)), np.eye(3))
    assert np.allclose(local_axes((0, 0, 0), (0, 0, 457.2), (1, 0, 0)), [[0, 0, 1], [0, -1, 0], [1, 0, 0]])
    with pytest.raises(ConfigError, match="parallel"):
        local_axes((0, 0, 0), (0, 0, 1), (0, 0, 2))


def test_rod_and_rectangle_sections():
    rod = Section.rod(31.75, 200.0, 0.3)
    assert rod.A == pytest.approx(math.pi * 31.75**2 / 4) and rod.Iy == rod.Iz == pytest.approx(math.pi * 31.75**4 / 64)
    assert rod.J == pytest.approx(2 * rod.Iy) and rod.G == pytest.approx(200.0 / 2.6)
    sq = Section.rectangle(50.0, 50.0, 200.0, 0.3)
    assert sq.J == pytest.approx(0.1406 * 50.0**4, rel=2e-3)   # a square's torsion constant, 0.1406 a^4


# --------------------------------------------------------------------------------------- the built-in frame
def test_builtin_frame_and_its_partition():
    """2 x 2 bays, 9 rod columns and 12 beams; the first period is 0.5 s; the experimental column (the centre one)
    shows at its top the fixed-guided rod's closed form; K^N = K - L K^E L^T is the frame without that column."""
    b = chapter7_frame()
    f = b.frame
    assert (f.n_nodes, len(f.elements), f.free.size) == (18, 21, 54) and b.column == 4 and b.node == 13
    assert f.periods(1)[0] == pytest.approx(0.5, rel=1e-12)
    rod = Section.rod(31.75, 200.0, 0.3)
    ei, H = rod.E * rod.Iy, 457.2
    KE = f.end_stiffness(b.column)
    assert KE[0, 0] == KE[1, 1] == pytest.approx(12 * ei / H**3)            # 1.253 kN/mm
    assert KE[0, 4] == pytest.approx(-6 * ei / H**2) and KE[1, 3] == pytest.approx(6 * ei / H**2)
    assert KE[3, 3] == KE[4, 4] == pytest.approx(4 * ei / H)
    assert KE[2, 2] == pytest.approx(rod.E * rod.A / H) and KE[5, 5] == pytest.approx(rod.G * rod.J / H)

    from marths.config import load_config
    from marths.procedures.structures import experimental_matrices, interface_dofs, numerical_part, reference_model

    cfg = load_config(overrides={"structure": {"model": "frame3d"}, "record": {"name": ["elcentro_1940_ns", EW]}})
    idx = interface_dofs(cfg)
    assert idx == list(range(24, 30))
    assert np.array_equal(experimental_matrices(cfg, 6)[0], KE)
    ref, num = reference_model(cfg), numerical_part(cfg)
    assert ref.n_ground == num.n_ground == 2 and np.array_equal(num.C, ref.C)
    assert np.allclose(num.K, f.stiffness(skip=(b.column,)), rtol=0, atol=1e-9 * np.abs(ref.K).max())
    w = ref.frequencies(3)                                              # Rayleigh: zeta at modes 1 and 2
    phi = ref.modes()[1][:, :2]
    z = np.diag(phi.T @ ref.C @ phi) / (2 * 2 * np.pi * w[:2])
    assert z == pytest.approx([0.05, 0.05], rel=1e-9)


def test_frame3d_options_and_ground_components():
    from marths.assembly.build import build
    from marths.config import load_config
    from marths.procedures.structures import reference_model

    cfg = load_config(overrides={"structure": {"model": "frame3d", "frame3d": {"bays": [1, 3], "node_mass": 0.01,
                                                                              "experimental_column": [0, 0]}}})
    ref = reference_model(cfg)
    assert ref.n_dof == 6 * 8 and np.all(np.diag(ref.M)[:3] == 0.01)
    with pytest.raises(ConfigError, match="bays"):
        load_config(overrides={"structure": {"model": "frame3d", "frame3d": {"bays": [1.5, 2]}}})
    with pytest.raises(ConfigError, match="takes 2 ground component"):
        build(overrides={"structure": {"model": "frame3d", "frame3d": {"ground": "xy"}},
                         "compensation": {"mode": "none"}, "record": {"duration": 1.0}})
    one = build(overrides={"structure": {"model": "frame3d"}, "compensation": {"mode": "none"},
                           "record": {"duration": 1.0}})      # ground = "auto": one record, the x component
    assert one.substructure.ground.names == ("ag_x",) and one.substructure.model.n_ground == 1
    b = build(overrides={"structure": {"model": "frame3d", "integrator": "newmark"}, "compensation": {"mode": "none"},
                         "record": {"name": ["elcentro_1940_ns", EW], "scale": [0.1, 0.1], "duration": 1.0}})
    s = b.substructure
    assert s.n_dof == 54 and s.ground.names == ("ag_x", "ag_y") and b.ground_accel.shape == (1001, 2)
    assert s.driven == ("ux", "uy", "uz", "rx", "ry", "rz")
    k_exp = (2.0 * np.eye(6)).tolist()
    b2 = build(overrides={"structure": {"model": "frame3d", "frame3d": {"k_exp": k_exp}},
                          "compensation": {"mode": "none"}, "record": {"duration": 0.5}})
    assert np.array_equal(b2.substructure.model.K, reference_model(load_config(overrides={"structure": {
        "model": "frame3d"}})).K - np.pad(2.0 * np.eye(6), ((24, 24), (24, 24))))
    with pytest.raises(ConfigError, match="k_exp is not supported"):
        build(overrides={"structure": {"model": "frame3d", "frame3d": {"engine": "opensees", "k_exp": k_exp}},
                         "compensation": {"mode": "none"}, "record": {"duration": 0.5}})


def test_el_centro_ew_component_is_shipped():
    from marths.records import load_record

    gm = load_record(EW)
    assert (gm.dt, gm.npts) == (0.01, 4000) and gm.pga_g == pytest.approx(0.2148, abs=1e-4)
    assert "I-ELC270" in gm.header["source"]


# ------------------------------------------------------------------------------------------------- OpenSees
OPENSEES_SCRIPT = """
import json, sys, numpy as np
from marths.blocks import Signals
from marths.records import prepare_components
from marths.substructure.frame3d import chapter7_frame
from marths.substructure.frame3d_opensees import Frame3DOpenSees, opensees_periods
from marths.substructure.hybrid import NumericalSubstructure
from marths.substructure.partition import partition
EW = sys.argv[1]
b = chapter7_frame()
f = b.frame
out = {"periods": f.periods(12).tolist(), "periods_ops": opensees_periods(f, 12).tolist(),
       "periods_num": f.periods(12, skip=(b.column,)).tolist(),
       "periods_num_ops": opensees_periods(f, 12, skip=b.column).tolist()}
dt = 1e-3
ag, _ = prepare_components(["elcentro_1940_ns", EW], [0.1, 0.1], dt, 2.0)
ag[0] = 0.0     # OpenSees starts at rest with zero acceleration; marths starts in equilibrium with ag[0]
KE = f.end_stiffness(b.column)
num = partition(f.model(0.05, (1, 2), interface_node=b.node), KE).numerical
dofs = Signals(("ux", "uy", "uz", "rx", "ry", "rz"), ("mm", "mm", "mm", "rad", "rad", "rad"))
ns = NumericalSubstructure(num, "newmark", dt, dofs=dofs)
ops = Frame3DOpenSees(b, 0.05, (1, 2), ag, dt)
r = ops.simulate(lambda u_if: KE @ u_if)        # an ideal linear specimen: f = K^E u_if, held over the step
U = np.zeros_like(r["u"])
for k in range(len(ag)):
    ns.step(ag[k], ag[min(k + 1, len(ag) - 1)], KE @ ns.state[ops.idx])
    U[k + 1] = ns.state[:ns.n_dof]
out.update(stable=r["stable"], peak=float(np.abs(r["u"]).max()), err=float(np.abs(U - r["u"]).max()),
           target_ok=bool(np.allclose(ops.target, r["u"][-1][ops.idx])))
from marths.assembly.build import build
blk = build(overrides={"structure": {"model": "frame3d", "frame3d": {"engine": "opensees"}},
                       "compensation": {"mode": "none"},
                       "record": {"name": ["elcentro_1940_ns", EW], "scale": [0.1, 0.1], "duration": 0.5}})
out["built"] = type(blk.substructure).__name__
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def opensees():
    p = subprocess.run([sys.executable, "-c", OPENSEES_SCRIPT, EW], capture_output=True, text=True)
    assert p.returncode == 0, ("OpenSees did not run (pip install openseespy; on Debian apt-get install libblas3 "
                               f"liblapack3): {p.stderr.strip()[-600:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_periods_agree_with_opensees_elastic_beam_column(opensees):
    """The 12 longest periods of the reference frame and of its numerical part (the column taken off; in OpenSees by
    a negative copy of the column) within 0.5 % (measured: to round-off, < 1e-9)."""
    for ours, theirs in (("periods", "periods_ops"), ("periods_num", "periods_num_ops")):
        assert np.allclose(opensees[ours], opensees[theirs], rtol=5e-3, atol=0)
        assert np.allclose(opensees[ours], opensees[theirs], rtol=1e-9, atol=0)
    assert opensees["periods"][0] == pytest.approx(0.5)


def test_hybrid_simulation_agrees_with_opensees(opensees):
    """2 s of El Centro NS + EW at 10 % on the numerical part with an ideal specimen (f = K^E u_if held over the
    step): marths' Newmark and OpenSees' Newmark average acceleration agree within 1e-4 of the peak (measured
    1.1e-5); the OpenSees engine builds from the configuration."""
    assert opensees["stable"] and opensees["peak"] > 1.0
    assert opensees["err"] < 1e-4 * opensees["peak"]
    assert opensees["target_ok"] and opensees["built"] == "Frame3DOpenSees"


def test_mass_eccentricity_moves_the_centre_of_mass_and_keeps_the_total():
    """[structure.frame3d] mass_eccentricity = (e_x, e_y): the floor's centre of mass sits e times the plan's length
    off its centre (the nodes' own masses, summed, are the truth) and the total mass is that of the symmetric
    frame."""
    sym = chapter7_frame(node_mass=1e-3)
    ecc = chapter7_frame(node_mass=1e-3, mass_eccentricity=(0.1, 0.05))
    m_sym, m_ecc = np.asarray(sym.frame.mass), np.asarray(ecc.frame.mass)
    xy = np.asarray(ecc.frame.coords)[:, :2]
    assert m_ecc.sum() == pytest.approx(m_sym.sum(), rel=1e-12)
    centre = (m_ecc[:, None] * xy).sum(axis=0) / m_ecc.sum()
    plan_centre = (m_sym[:, None] * xy).sum(axis=0) / m_sym.sum()
    np.testing.assert_allclose(centre - plan_centre, [0.1 * 2000.0, 0.05 * 1500.0], rtol=1e-12)
    with pytest.raises(ConfigError, match="eccentricity"):
        chapter7_frame(mass_eccentricity=(0.3, 0.3))
