"""Independent actuators: the uniaxial test (n = 1) and n actuators with a static gain map (kind "actuators").

The DOFs u map to the actuator commands by a constant invertible matrix, q = G u: G = diag(gains) (default identity,
each actuator is one DOF) or a full square matrix (e.g. two actuators on a stiff beam, u = (mean, difference)).
The measurement is its inverse on the actuators' displacement transducers, y = G^-1 (s - tare), and the restoring
forces follow by virtual work, f = G^T tau (tau: the load cells), so that f . du = tau . dq.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..blocks import Signals
from ..errors import ConfigError
from . import common
from .common import CONDITION_LIMIT


@njit(cache=True)
def _inverse(u, G, q, limits):
    """q = G u; the first actuator outside its stroke range (or NaN), else -1."""
    bad = -1
    n = q.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += G[i, j] * u[j]
        q[i] = acc
        if bad < 0 and not (limits[i, 0] <= acc <= limits[i, 1]):  # also catches NaN
            bad = i
    return bad


@njit(cache=True)
def _measure(s, tare, tau, Ginv, G, y, f):
    """y = G^-1 (s - tare), f = G^T tau; False when either is not finite."""
    n = y.shape[0]
    ok = True
    for i in range(n):
        acc = 0.0
        frc = 0.0
        for j in range(n):
            acc += Ginv[i, j] * (s[j] - tare[j])
            frc += G[j, i] * tau[j]
        y[i] = acc
        f[i] = frc
        if not (np.isfinite(acc) and np.isfinite(frc)):
            ok = False
    return ok


class ActuatorSetup:
    """n independent actuators (kind ``"actuators"``), n = 1 the uniaxial test.

    Keyword arguments are the keys of ``[setup.actuators]`` (all optional):

    * ``n``: number of actuators (default: from the first of names, gains, matrix, dofs that is given, else 1);
    * ``names``: actuator names (default ``A1 .. An``); ``sensor_names``, ``load_cell_names``: the displacement
      transducers and load cells, one per actuator (default: the actuator names);
    * ``dofs``: DOF names (default ``x`` for n = 1, else ``x1 .. xn``); ``forces``: force names (default ``f`` +
      the DOF name: ``fx``, ``fx1``, ...);
    * ``length_unit`` (default "mm"), ``force_unit`` (default "kN"): units of the strokes, of the DOFs and of the
      forces; ``dof_units``, ``force_units``: per DOF, where a DOF is not a length (e.g. "rad" and "kN mm" when a
      gain is a lever arm in mm/rad);
    * ``gains``: q_i = gains[i] u_i (default 1), or ``matrix``: q = matrix u (n x n, invertible); not both;
    * ``stroke_mm``: stroke range [min, max] of every actuator, or n rows, in the length unit (default [-50, 50]:
      assumed, a +-2 in class actuator; min <= 0 <= max);
    * ``force_capacity_kN`` (|tau| limit, force unit) and ``velocity_mm_s`` (|dq/dt| limit, length unit per s):
      one number or n, default unknown (inf); stored as :attr:`force_capacity` and :attr:`velocity_limit` for the
      interlocks (the setup itself does not clip).

    ``where`` is the option table named in error messages.
    """

    kind = "actuators"

    def __init__(self, n: int | None = None, *, names=None, dofs=None, forces=None, length_unit: str = "mm",
                 force_unit: str = "kN", dof_units=None, force_units=None, gains=None, matrix=None, stroke_mm=None,
                 force_capacity_kN=None, velocity_mm_s=None, sensor_names=None, load_cell_names=None,
                 where: str = "setup.actuators"):
        k = lambda name: common.key(where, name)  # noqa: E731
        if gains is not None and matrix is not None:
            raise ConfigError(f"{k('gains')} and {k('matrix')} are exclusive: give the diagonal gains or the full "
                              "matrix")
        sizes = [(name, len(v)) for name, v in (("names", names), ("gains", gains), ("matrix", matrix),
                                                ("dofs", dofs)) if v is not None]
        if n is None:
            n = sizes[0][1] if sizes else 1
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise ConfigError(f"{k('n')} = {n!r} must be an integer >= 1")
        n = int(n)
        for name, size in sizes:
            if size != n:
                raise ConfigError(f"{k(name)} has {size} entries for {n} actuators"
                                  + ("" if name == "matrix" else f" (n = {n})"))
        self.n = n
        act = common.names(names, n, tuple(f"A{i + 1}" for i in range(n)), k("names"))
        dof = common.names(dofs, n, ("x",) if n == 1 else tuple(f"x{i + 1}" for i in range(n)), k("dofs"))
        frc = common.names(forces, n, tuple(f"f{d}" for d in dof), k("forces"))
        for name, v in (("length_unit", length_unit), ("force_unit", force_unit)):
            if not isinstance(v, str):
                raise ConfigError(f"{k(name)} = {v!r} must be a string")
        du = common.units(dof_units, n, length_unit, k("dof_units"))
        fu = common.units(force_units, n, force_unit, k("force_units"))
        self.dofs = Signals(dof, du)
        self.forces = Signals(frc, fu)
        self.actuators = Signals(act, length_unit)
        self.sensor_channels = Signals(common.names(sensor_names, n, act, k("sensor_names")), length_unit)
        self.load_cell_channels = Signals(common.names(load_cell_names, n, act, k("load_cell_names")), force_unit)

        if matrix is not None:
            G = common.finite_array(matrix, k("matrix"), f"an {n} x {n} matrix of numbers")
            if G.shape != (n, n):
                raise ConfigError(f"{k('matrix')} has shape {G.shape}, it must be {n} x {n} (actuators x DOFs)")
            gkey = k("matrix")
        else:
            g = np.ones(n) if gains is None else common.finite_array(gains, k("gains"), f"{n} numbers")
            if g.shape != (n,):
                raise ConfigError(f"{k('gains')} has shape {g.shape}, it must be {n} numbers")
            if np.any(g == 0.0):
                raise ConfigError(f"{k('gains')} = {g.tolist()}: a zero gain leaves DOF "
                                  f"{dof[int(np.flatnonzero(g == 0)[0])]} uncontrolled (gains must be non-zero)")
            G = np.diag(g)
            gkey = k("gains")
        cond = float(np.linalg.cond(G))
        if not np.isfinite(cond) or cond > CONDITION_LIMIT:
            raise ConfigError(f"{gkey}: the map u -> q is singular (condition number {cond:.3g} > "
                              f"{CONDITION_LIMIT:g})")
        self.G = np.ascontiguousarray(G, dtype=float)
        self.G_inv = np.ascontiguousarray(np.diag(1.0 / np.diag(G)) if matrix is None else np.linalg.inv(G))
        self.stroke_limits = common.stroke_limits(stroke_mm, n, k("stroke_mm"), act)
        self.force_capacity = common.capacities(force_capacity_kN, n, k("force_capacity_kN"), force_unit)
        self.velocity_limit = common.capacities(velocity_mm_s, n, k("velocity_mm_s"), f"{length_unit}/s")
        self.y = np.zeros(n)
        self.f = np.zeros(n)
        self._tare = np.zeros(n)

    # -- run time ----------------------------------------------------------------------------------------------
    def reset(self, tare: np.ndarray | None = None) -> None:
        """Home: y = f = 0; ``tare`` (a transducer reading at home) is subtracted from later readings."""
        self._tare[:] = common.tare(tare, self.n)
        self.y[:] = 0.0
        self.f[:] = 0.0

    def inverse(self, u: np.ndarray, q: np.ndarray) -> int:
        """q = G u; returns the first actuator outside :attr:`stroke_limits` (or NaN), else -1."""
        return _inverse(u, self.G, q, self.stroke_limits)

    def measure(self, sensors: np.ndarray, load_cells: np.ndarray) -> bool:
        """y = G^-1 (sensors - tare), f = G^T load_cells; False when not finite."""
        return _measure(sensors, self._tare, load_cells, self.G_inv, self.G, self.y, self.f)

    # -- design time -------------------------------------------------------------------------------------------
    def strokes(self, u) -> np.ndarray:
        """Actuator strokes q = G u for u (n,) or many poses (m, n)."""
        return np.asarray(u, dtype=float) @ self.G.T

    def forward(self, q) -> np.ndarray:
        """DOFs u = G^-1 q for strokes q (n,) or (m, n)."""
        return np.asarray(q, dtype=float) @ self.G_inv.T

    def jacobian(self, u=None) -> np.ndarray:
        """dq/du = G (constant)."""
        return self.G.copy()

    def lti(self):
        """The static gain u -> q as a python-control StateSpace (no states, dt None: valid in either time)."""
        import control

        n = self.n
        return control.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((n, 0)), self.G.copy(),
                          inputs=list(self.dofs.names), outputs=list(self.actuators.names), name="setup")
