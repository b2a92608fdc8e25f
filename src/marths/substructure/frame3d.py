"""A built-in 3-D elastic frame (thesis 8.2.1): a numerical substructure whose interface is the end of a beam-column
element, with all six DOFs of that end.

``[structure] model = "frame3d"`` builds a linear elastic 3-D frame of nodes with six DOFs each (ux, uy, uz in mm;
rx, ry, rz in rad), joined by Euler-Bernoulli frame elements with axial (EA/L), torsional (GJ/L) and biaxial bending
(EI_y, EI_z) stiffness in closed form (:func:`frame_element_stiffness`), rotated to the global axes by a local-axis
vector as OpenSees' ``geomTransf Linear`` vecxz does. Supported nodes are fixed in all six DOFs; every free node
carries a lumped translational mass m (kN s^2/mm) in x, y and z and a rotary inertia m r^2 (kN s^2 mm) about each
axis; damping is Rayleigh, C = a0 M + a1 K, with the ratio zeta at two modes. The built-in frame is one story of
2 x 2 bays whose centre column is the Chapter 7 specimen (a solid steel rod, 31.75 mm in diameter and 457.2 mm long,
E = 200 kN/mm^2, nu = 0.3), its base fixed and its top node the interface; the node masses are chosen so that the
first (lateral) period is 0.5 s, the 2 Hz of the Chapter 7 SDOF. The partition takes the column's 6 x 6 stiffness at
its top node (the closed form, or the key ``k_exp``) out of the reference frame, K^N = K - L K^E L^T, so the
numerical part is the frame without the column and the specimen supplies the column's forces fx, fy, fz (kN) and
mx, my, mz (kN mm) in the platform's Cartesian DOFs ux ... rz; M and C stay whole (7.12)-(7.13). The ground
motion has two horizontal components, x and y, acting on the translational masses: ``[record] name = [x record,
y record]`` (e.g. El Centro 1940 NS and EW, ``data/ground_motions/elcentro_1940_ew.txt``); with one record the frame
takes x alone (``[structure.frame3d] ground``). ``engine = "opensees"`` builds the same frame in OpenSees
(openseespy) with ``elasticBeamColumn`` elements and advances it one step at a time (:mod:`.frame3d_opensees`): its
periods agree with this module's to round-off and its response with marths' Newmark to about 1e-5 (OpenSees
starts from a zero acceleration, marths from equilibrium with the record's first sample: a record that does not
start at zero adds a difference of the order of that sample's response).

Axes are the frame's: z up, the column from its fixed base (i) to its top (j), so the top's coupling terms are
K[ux, ry] = -6EI/L^2 and K[uy, rx] = +6EI/L^2 (the closed form: 12EI/L^3 = 1.253 kN/mm, 6EI/L^2 = 286.4 kN); the
virtual LBCB's rod specimen (the measured stiffness of thesis eq. 7.4, in the platform's axes at its motion centre)
has them of the opposite sign and other sizes (0.994 kN/mm, 227.9 kN): ``k_exp`` sets the partition's to match.
The six interface DOFs include the column's axial one (EA/L = 346 kN/mm for the rod): on the virtual LBCB a test
without compensation (``compensation.mode = "none"``) goes unstable in uz and aborts within a second; with the
default ``ff+fb`` it runs.

Units: kN, mm, s, rad; E and G in kN/mm^2, areas mm^2, second moments mm^4. Element DOFs per node, local and global
alike: (u_x, u_y, u_z, theta_x, theta_y, theta_z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..errors import ConfigError
from .matrices import natural_frequencies
from .structural_model import StructuralModel

__all__ = ["Section", "FrameElement", "Frame3D", "BuiltFrame", "frame_element_stiffness", "local_axes",
           "frame_transformation", "element_stiffness_global", "rayleigh_coefficients", "chapter7_frame",
           "DOF_NAMES"]

#: the six DOFs of a node, in the order of every 6-block here (the platform's Cartesian order)
DOF_NAMES = ("ux", "uy", "uz", "rx", "ry", "rz")


# ---------------------------------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class Section:
    """An elastic frame section: E, G (kN/mm^2), area A (mm^2), second moments Iy, Iz about the local y and z axes
    and the torsion constant J (mm^4)."""

    E: float
    G: float
    A: float
    Iy: float
    Iz: float
    J: float

    @classmethod
    def rod(cls, diameter_mm: float, E: float, nu: float) -> "Section":
        """A solid round rod: A = pi d^2 / 4, I = pi d^4 / 64, J = pi d^4 / 32, G = E / (2 (1 + nu))."""
        d = float(diameter_mm)
        i = math.pi * d**4 / 64.0
        return cls(E, E / (2.0 * (1.0 + nu)), math.pi * d**2 / 4.0, i, i, 2.0 * i)

    @classmethod
    def rectangle(cls, width_mm: float, depth_mm: float, E: float, nu: float) -> "Section":
        """A solid rectangle, ``width`` along the local y axis and ``depth`` along the local z axis: Iy = b h^3 / 12,
        Iz = h b^3 / 12 and Saint-Venant's J = a c^3 (1/3 - 0.21 (c/a) (1 - c^4 / (12 a^4))), a >= c its sides."""
        b, h = float(width_mm), float(depth_mm)
        a, c = max(b, h), min(b, h)
        J = a * c**3 * (1.0 / 3.0 - 0.21 * (c / a) * (1.0 - c**4 / (12.0 * a**4)))
        return cls(E, E / (2.0 * (1.0 + nu)), b * h, b * h**3 / 12.0, h * b**3 / 12.0, J)


# ---------------------------------------------------------------------------------------------- one element
def frame_element_stiffness(E: float, G: float, A: float, Iy: float, Iz: float, J: float, L: float) -> np.ndarray:
    """The 12 x 12 local stiffness of an elastic Euler-Bernoulli frame element of length L (closed form).

    DOFs (u, v, w, theta_x, theta_y, theta_z) at end i, then at end j, in the local axes (x from i to j): axial EA/L,
    torsion GJ/L, bending in the local x-y plane (v, theta_z) with E Iz and in the x-z plane (w, theta_y) with E Iy:
    12EI/L^3, 6EI/L^2, 4EI/L, 2EI/L. Units follow the inputs (kN/mm^2, mm^2, mm^4, mm: kN/mm, kN, kN mm/rad).
    """
    L = float(L)
    if not L > 0:
        raise ConfigError(f"frame element length {L!r} mm must be > 0")
    k = np.zeros((12, 12))

    def put(a: int, b: int, value: float) -> None:
        k[a, b] = k[b, a] = value

    ea, gj = E * A / L, G * J / L
    for (a, b) in ((0, 6), (3, 9)):                                     # axial, torsion
        s = ea if a == 0 else gj
        put(a, a, s)
        put(b, b, s)
        put(a, b, -s)
    for (v, t, ei, s) in ((1, 5, E * Iz, 1.0), (2, 4, E * Iy, -1.0)):   # s: theta_z = dv/dx, theta_y = -dw/dx
        c12, c6, c4, c2 = 12 * ei / L**3, 6 * ei / L**2, 4 * ei / L, 2 * ei / L
        put(v, v, c12)
        put(v + 6, v + 6, c12)
        put(v, v + 6, -c12)
        put(v, t, s * c6)
        put(v, t + 6, s * c6)
        put(v + 6, t, -s * c6)
        put(v + 6, t + 6, -s * c6)
        put(t, t, c4)
        put(t + 6, t + 6, c4)
        put(t, t + 6, c2)
    return k


def local_axes(xi, xj, vecxz) -> np.ndarray:
    """R (3 x 3), rows the local x, y, z axes in global coordinates: x from node i to node j, y = vecxz x x,
    z = x x y (OpenSees' ``geomTransf Linear``: vecxz lies in the local x-z plane)."""
    d = np.asarray(xj, float) - np.asarray(xi, float)
    L = float(np.linalg.norm(d))
    if not L > 0:
        raise ConfigError("a frame element joins two nodes at the same place")
    ex = d / L
    y = np.cross(np.asarray(vecxz, float), ex)
    ny = float(np.linalg.norm(y))
    if ny < 1e-9 * max(float(np.linalg.norm(vecxz)), 1e-300):
        raise ConfigError(f"vecxz {list(vecxz)} is parallel to the element axis {ex.tolist()}")
    ey = y / ny
    return np.vstack([ex, ey, np.cross(ex, ey)])


def frame_transformation(xi, xj, vecxz) -> np.ndarray:
    """T (12 x 12) = diag(R, R, R, R): local DOFs = T @ global DOFs (R of :func:`local_axes`)."""
    R = local_axes(xi, xj, vecxz)
    T = np.zeros((12, 12))
    for b in range(4):
        T[3 * b:3 * b + 3, 3 * b:3 * b + 3] = R
    return T


def element_stiffness_global(xi, xj, section: Section, vecxz) -> np.ndarray:
    """T^T k T: the element's 12 x 12 stiffness in the global axes."""
    L = float(np.linalg.norm(np.asarray(xj, float) - np.asarray(xi, float)))
    s = section
    k = frame_element_stiffness(s.E, s.G, s.A, s.Iy, s.Iz, s.J, L)
    T = frame_transformation(xi, xj, vecxz)
    K = T.T @ k @ T
    return 0.5 * (K + K.T)


# ----------------------------------------------------------------------------------------------- the frame
@dataclass(frozen=True)
class FrameElement:
    """An elastic frame element from node ``i`` to node ``j`` (indices into the frame's nodes), its section and its
    local-axis vector ``vecxz`` (in the local x-z plane); ``name`` labels it."""

    i: int
    j: int
    section: Section
    vecxz: tuple = (0.0, 0.0, 1.0)
    name: str = ""


@dataclass
class Frame3D:
    """A 3-D frame: node coordinates (n_nodes, 3) mm, elements, the fixed (supported) nodes, and per node the
    translational mass ``mass`` (kN s^2/mm, the same in x, y, z; a scalar for all) and rotary inertia ``inertia``
    (kN s^2 mm about x, y, z: (n_nodes, 3), one per node or a scalar). Every free DOF needs a positive mass (M
    positive definite)."""

    coords: np.ndarray
    elements: list
    fixed: tuple
    mass: np.ndarray
    inertia: np.ndarray
    name: str = "3-D frame"
    _free: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        self.coords = np.asarray(self.coords, float).reshape(-1, 3)
        n = self.coords.shape[0]
        self.mass = np.broadcast_to(np.asarray(self.mass, float), (n,)).copy()
        inertia = np.asarray(self.inertia, float)
        if inertia.ndim == 1 and inertia.size == n:     # one rotary inertia per node, the same about x, y, z
            inertia = inertia[:, None]
        self.inertia = np.broadcast_to(inertia, (n, 3)).copy()
        self.fixed = tuple(sorted({int(i) for i in self.fixed}))
        for e in self.elements:
            if not (0 <= e.i < n and 0 <= e.j < n) or e.i == e.j:
                raise ConfigError(f"frame element {e.name or (e.i, e.j)} joins nodes {e.i}, {e.j} of {n}")
        fixed = np.zeros(6 * n, bool)
        for i in self.fixed:
            fixed[6 * i:6 * i + 6] = True
        self._free = np.flatnonzero(~fixed)

    @property
    def n_nodes(self) -> int:
        return self.coords.shape[0]

    @property
    def free(self) -> np.ndarray:
        """Indices of the free DOFs among the 6 n_nodes (node-major: node i's DOFs are 6 i ... 6 i + 5)."""
        return self._free

    @property
    def free_nodes(self) -> list[int]:
        return [i for i in range(self.n_nodes) if i not in self.fixed]

    def node_dofs(self, node: int) -> np.ndarray:
        """The six indices of ``node``'s DOFs in the free-DOF vector (the model's DOFs)."""
        if int(node) in self.fixed:
            raise ConfigError(f"node {node} is a support: it has no free DOFs")
        return np.searchsorted(self._free, 6 * int(node) + np.arange(6))

    def element_stiffness(self, e: FrameElement) -> np.ndarray:
        return element_stiffness_global(self.coords[e.i], self.coords[e.j], e.section, e.vecxz)

    def stiffness_all(self, skip=()) -> np.ndarray:
        """K (6 n_nodes square) of every element but those whose index is in ``skip``, before the supports."""
        n6 = 6 * self.n_nodes
        K = np.zeros((n6, n6))
        for k, e in enumerate(self.elements):
            if k in skip:
                continue
            idx = np.r_[6 * e.i:6 * e.i + 6, 6 * e.j:6 * e.j + 6]
            K[np.ix_(idx, idx)] += self.element_stiffness(e)
        return K

    def stiffness(self, skip=()) -> np.ndarray:
        """K on the free DOFs (kN/mm, kN, kN mm/rad)."""
        f = self._free
        return self.stiffness_all(skip)[np.ix_(f, f)]

    def mass_diagonal(self) -> np.ndarray:
        """The lumped masses on the free DOFs: m, m, m, I_x, I_y, I_z per node."""
        d = np.column_stack([self.mass, self.mass, self.mass, self.inertia]).ravel()
        return d[self._free]

    def iota(self, components: str = "xy") -> np.ndarray:
        """Ground influence on the free DOFs: one column per component in ``components`` ("x", "y", "z"), 1 at the
        translations in that direction ((n,) for one component)."""
        cols = []
        for c in components:
            v = np.zeros(6 * self.n_nodes)
            v["xyz".index(c)::6] = 1.0
            cols.append(v[self._free])
        return cols[0] if len(cols) == 1 else np.column_stack(cols)

    def end_stiffness(self, element: int, end: str = "j") -> np.ndarray:
        """The 6 x 6 block of an element's global stiffness at one end (the Cartesian stiffness that end shows when
        the other end is fixed): of a fixed-base column, its top node's."""
        K = self.element_stiffness(self.elements[element])
        s = slice(6, 12) if end == "j" else slice(0, 6)
        return K[s, s].copy()

    def periods(self, count: int | None = None, skip=()) -> np.ndarray:
        """The natural periods (s, descending) of the lowest ``count`` modes (``skip``: elements left out)."""
        w = natural_frequencies(np.diag(self.mass_diagonal()), self.stiffness(skip), count, vectors=False)[0]
        return 2 * np.pi / w

    def model(self, zeta: float = 0.05, modes=(1, 2), *, interface_node: int | None = None,
              ground: str = "xy", name: str | None = None) -> StructuralModel:
        """The reference :class:`StructuralModel` on the free DOFs: lumped M, K, Rayleigh C (ratio ``zeta`` at the
        1-based ``modes``), iota of the ground components; the six DOFs of ``interface_node`` are its interface,
        mapped to the Cartesian ux ... rz in order."""
        M = np.diag(self.mass_diagonal())
        K = self.stiffness()
        a0, a1 = rayleigh_coefficients(M, K, zeta, modes)
        idx = () if interface_node is None else self.node_dofs(interface_node)
        return StructuralModel(M, K, a0 * M + a1 * K, iota=self.iota(ground), interface_dofs=idx,
                               cartesian_map=None if interface_node is None else list(range(6)),
                               name=name or self.name)


def rayleigh_coefficients(M, K, zeta, modes=(1, 2)) -> tuple[float, float]:
    """(a0, a1) of C = a0 M + a1 K with ratio ``zeta`` (one, or a pair) at the 1-based ``modes`` (i, j): solves
    zeta_k = a0 / (2 w_k) + a1 w_k / 2, as :func:`marths.substructure.matrices.rayleigh_damping` does."""
    md = [int(m) for m in modes]
    if len(md) != 2 or min(md) < 1:
        raise ConfigError(f"Rayleigh modes {list(modes)} must be two mode numbers >= 1")
    n = np.shape(M)[0]
    w = natural_frequencies(np.asarray(M, float), np.asarray(K, float), min(max(md), n), vectors=False)[0]
    w1, w2 = w[min(md[0], n) - 1], w[min(md[1], n) - 1]
    z = np.atleast_1d(np.asarray(zeta, float))
    z1, z2 = z[0], z[-1]
    if w1 <= 0 or w2 <= 0:
        raise ConfigError("Rayleigh damping needs positive frequencies (is the frame supported?)")
    if np.isclose(w1, w2):
        return float(z1 * w1), float(z1 / w1)
    a0, a1 = np.linalg.solve([[1 / (2 * w1), w1 / 2], [1 / (2 * w2), w2 / 2]], [z1, z2])
    return float(a0), float(a1)


# ------------------------------------------------------------------------------------------ the built-in frame
class BuiltFrame(NamedTuple):
    """A frame with its experimental column: ``column`` (element index) and ``node`` (its top node, the
    interface)."""

    frame: Frame3D
    column: int
    node: int


def _eccentric_shares(xy: np.ndarray, plan_mm, eccentricity) -> np.ndarray:
    """Each top node's mass over the mean, varying linearly across the plan so that the centre of mass sits
    ``eccentricity`` (fractions of ``plan_mm``) from the nodes' centroid; all positive, mean 1."""
    e = np.asarray(eccentricity, float) * np.asarray(plan_mm, float)
    d = xy - xy.mean(axis=0)
    var = (d**2).mean(axis=0)
    coef = np.divide(e, var, out=np.zeros(2), where=var > 0)
    share = 1.0 + d @ coef
    if not np.all(share > 0):
        raise ConfigError(f"structure.frame3d.mass_eccentricity = {np.asarray(eccentricity, float).tolist()} needs "
                          "a negative mass at a node of the plan: each alone may be at most about "
                          f"{(var / np.abs(d).max(axis=0) / np.asarray(plan_mm, float)).round(3).tolist()}, "
                          "together less")
    return share


def chapter7_frame(bays=(2, 2), bay_mm=(1000.0, 750.0), story_height_mm: float = 457.2,
                   column_diameter_mm: float = 31.75, beam_mm=(50.0, 100.0), E: float = 200.0, nu: float = 0.3,
                   node_mass: float | None = None, period_s: float = 0.5, rotary_radius_mm: float = 100.0,
                   experimental=None, mass_eccentricity=(0.0, 0.0)) -> BuiltFrame:
    """The built-in one-story 3-D frame: (bays_x + 1) x (bays_y + 1) round rod columns of diameter
    ``column_diameter_mm`` and length ``story_height_mm`` (default the Chapter 7 rod), fixed at the base, joined at
    the top by solid rectangular beams ``beam_mm`` = (width, depth) along x and y; bays ``bay_mm`` (x, y) wide.

    Every top node has mass ``node_mass`` (kN s^2/mm) and rotary inertia m r^2 (``rotary_radius_mm``) about each
    axis; without ``node_mass`` the mass is the one that gives the first period ``period_s``. ``experimental`` is the
    grid position (i along x, j along y) of the experimental column (default the centre one).
    ``mass_eccentricity`` = (e_x, e_y), fractions of the plan's length along x and y: the centre of mass moves that
    far from the plan's centre (an accidental eccentricity, e.g. 0.05, as ASCE 7-16 Section 12.8.4.2 prescribes,
    makes a symmetric plan twist), the top nodes' masses varying linearly across the plan, m_i = m (1 + a (x_i - x_bar)
    + b (y_i - y_bar)), their total unchanged. Nodes: the bases first (fixed), then the tops, each row along x.
    """
    nx, ny = (int(b) for b in bays)
    if nx < 1 or ny < 1:
        raise ConfigError(f"frame bays {list(bays)} must be >= 1 in x and y")
    gx, gy = nx + 1, ny + 1
    ex, ey = (nx // 2, ny // 2) if experimental is None else (int(experimental[0]), int(experimental[1]))
    if not (0 <= ex < gx and 0 <= ey < gy):
        raise ConfigError(f"experimental column [{ex}, {ey}] is not on the {gx} x {gy} grid of columns")
    H = float(story_height_mm)
    grid = [(i * bay_mm[0], j * bay_mm[1]) for j in range(gy) for i in range(gx)]
    n = len(grid)
    coords = [(x, y, 0.0) for x, y in grid] + [(x, y, H) for x, y in grid]
    col = Section.rod(column_diameter_mm, E, nu)
    beam = Section.rectangle(beam_mm[0], beam_mm[1], E, nu)
    elements = [FrameElement(k, n + k, col, (1.0, 0.0, 0.0), f"column {k % gx},{k // gx}") for k in range(n)]
    for j in range(gy):
        for i in range(gx):
            top = n + j * gx + i
            if i + 1 < gx:
                elements.append(FrameElement(top, top + 1, beam, (0.0, 0.0, 1.0), f"beam x {i},{j}"))
            if j + 1 < gy:
                elements.append(FrameElement(top, top + gx, beam, (0.0, 0.0, 1.0), f"beam y {i},{j}"))
    column = ey * gx + ex
    share = _eccentric_shares(np.array(grid, float), (nx * bay_mm[0], ny * bay_mm[1]), mass_eccentricity)

    def build(m: float) -> Frame3D:
        mass = np.r_[np.zeros(n), m * share]
        inertia = np.outer(mass * float(rotary_radius_mm) ** 2, np.ones(3))
        return Frame3D(np.array(coords), elements, tuple(range(n)), mass, inertia,
                       name=f"one-story 3-D frame, {nx} x {ny} bays")

    if node_mass is None:
        t1 = build(1.0).periods(1)[0]               # every mass and inertia scale together: T ~ sqrt(m)
        node_mass = (float(period_s) / t1) ** 2
    if not node_mass > 0:
        raise ConfigError(f"frame node mass {node_mass!r} kN s^2/mm must be > 0")
    return BuiltFrame(build(float(node_mass)), column, n + column)
