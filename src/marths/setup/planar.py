"""A rigid node in a plane moved by n >= 2 actuators (kinds "coupler2" and "planar3").

The node's pose is (x, y, theta) in mm and rad, theta counter-clockwise, R(theta) the plane rotation. Actuator i is
attached at ``a_i`` (node frame, relative to the node, mm) and acts along the unit direction ``e_i`` (from its base
towards the node: a positive stroke pushes the node along e_i); ``L_i`` is its length at home, so its base (reaction
frame) is b_i = a_i - L_i e_i. With the displacement of the attachment point d_i = c + R(theta) a_i - a_i its stroke is

* finite length: q_i = |c + R a_i - b_i| - L_i = |L_i e_i + d_i| - L_i, computed as
  (2 L_i e_i . d_i + d_i . d_i) / (|L_i e_i + d_i| + L_i) (the same number without the cancellation);
* infinite length (the actuator stays parallel to e_i, a long actuator or one guided on a slide): q_i = e_i . d_i,
  the limit of the former as L_i -> inf.

The controlled DOFs are a subset of the pose; the others are held at zero:

* ``coupler2``: (x, theta), y = 0; two actuators on a stiff coupler, the multi-axial RTHS benchmark (Condori Uribe
  et al. 2023; data/benchmarks/marths_bmk, section 4): attachments (266.7, -127) and (266.7, +127) mm, horizontal
  actuators e = (1, 0) of infinite length, which gives its closed form xa_i = x + d_v (cos(theta + alpha_i) -
  cos alpha_i), d_v = 295.394 mm, alpha_i = -+25.4633 deg;
* ``planar3``: (x, y, theta), three actuators; default one horizontal actuator at the node and two vertical ones
  500 mm apart, all 1000 mm long (an illustrative layout, not a lab's rig).

Run time: :meth:`PlanarSetup.inverse` is the exact inverse above with the stroke-limit check; :meth:`measure` is the
exact forward kinematics of the measured strokes by Gauss-Newton from the last estimate (Newton when there are as
many actuators as DOFs, least squares when there are more) until the step is below 1e-12 mm per 100 mm of the
layout's size (rotations times that size: 3e-12 mm and 1e-14 rad for the coupler; 3-4 iterations from the last
estimate), and the forces f = J(y)^T tau with J = dq/du over the controlled DOFs. Kernels are numba-compiled and
allocate nothing.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..blocks import Signals
from ..errors import ConfigError, KinematicsError
from ..kernels import dense_solve
from . import common
from .common import CONDITION_LIMIT

POSE = ("x", "y", "theta")
POSE_FORCES = ("fx", "fy", "mz")
POSE_UNITS = ("mm", "mm", "rad")
POSE_FORCE_UNITS = ("kN", "kN", "kN mm")

#: controlled pose components of each kind (indices into POSE)
KINDS = {"coupler2": (0, 2), "planar3": (0, 1, 2)}
#: actuator count each kind is built with from TOML (the class itself takes any n >= the DOFs)
ACTUATOR_COUNT = {"coupler2": 2, "planar3": 3}

#: the benchmark's coupler (marths_bmk README section 4, fcn_coupler_geometry.m): x_v = 266.7 mm, y_v = -+127 mm
BENCHMARK_XV_MM = 266.7
BENCHMARK_YV_MM = 127.0

DEFAULTS = {
    "coupler2": {
        "attachments_mm": [[BENCHMARK_XV_MM, -BENCHMARK_YV_MM], [BENCHMARK_XV_MM, BENCHMARK_YV_MM]],
        "directions": [[1.0, 0.0], [1.0, 0.0]],
        "lengths_mm": "inf",
    },
    "planar3": {
        "attachments_mm": [[0.0, 0.0], [-250.0, 0.0], [250.0, 0.0]],
        "directions": [[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]],
        "lengths_mm": [1000.0, 1000.0, 1000.0],
    },
}

#: Gauss-Newton of the measurement: largest step (mm; rotations times the layout size) that counts as converged, per
#: 100 mm of layout size (at least 1e-12 mm), and the iteration cap
TOL_PER_100MM = 1e-12
MAX_ITER = 20
#: a pivot below this fraction of the largest entry of the (scaled) normal matrix counts as singular
PIVOT_REL = 1e-13


# -- kernels (numba, allocation-free) ---------------------------------------------------------------------------
@njit(cache=True)
def _pose_of(u, idx):
    x = 0.0
    y = 0.0
    th = 0.0
    for j in range(idx.shape[0]):
        k = idx[j]
        if k == 0:
            x = u[j]
        elif k == 1:
            y = u[j]
        else:
            th = u[j]
    return x, y, th


@njit(cache=True)
def _strokes(x, y, th, geom, q):
    """Strokes q (n) at the pose (x, y, th); geom rows (a_x, a_y, e_x, e_y, L), L = inf: infinite length."""
    s = math.sin(th)
    h = math.sin(0.5 * th)
    cm1 = -2.0 * h * h  # cos(th) - 1 without cancellation
    for i in range(geom.shape[0]):
        ax = geom[i, 0]
        ay = geom[i, 1]
        ex = geom[i, 2]
        ey = geom[i, 3]
        L = geom[i, 4]
        dx = x + cm1 * ax - s * ay
        dy = y + s * ax + cm1 * ay
        ed = ex * dx + ey * dy
        if L == np.inf:
            q[i] = ed
        else:
            px = L * ex + dx
            py = L * ey + dy
            q[i] = (2.0 * L * ed + dx * dx + dy * dy) / (math.sqrt(px * px + py * py) + L)


@njit(cache=True)
def _jacobian(x, y, th, geom, idx, J):
    """J[i, j] = dq_i / du_j over the controlled pose components ``idx``."""
    c = math.cos(th)
    s = math.sin(th)
    h = math.sin(0.5 * th)
    cm1 = -2.0 * h * h
    for i in range(geom.shape[0]):
        ax = geom[i, 0]
        ay = geom[i, 1]
        L = geom[i, 4]
        rx = c * ax - s * ay
        ry = s * ax + c * ay
        if L == np.inf:
            nx = geom[i, 2]
            ny = geom[i, 3]
        else:
            px = L * geom[i, 2] + x + cm1 * ax - s * ay
            py = L * geom[i, 3] + y + s * ax + cm1 * ay
            r = math.sqrt(px * px + py * py)
            nx = px / r
            ny = py / r
        for j in range(idx.shape[0]):
            k = idx[j]
            if k == 0:
                J[i, j] = nx
            elif k == 1:
                J[i, j] = ny
            else:
                J[i, j] = ny * rx - nx * ry  # n . dR/dth a


@njit(cache=True)
def _inverse(u, geom, idx, q, limits):
    """Exact strokes q of the DOF command u; the first actuator outside its stroke range (or NaN), else -1."""
    x, y, th = _pose_of(u, idx)
    _strokes(x, y, th, geom, q)
    bad = -1
    for i in range(q.shape[0]):
        if bad < 0 and not (limits[i, 0] <= q[i] <= limits[i, 1]):  # also catches NaN
            bad = i
    return bad


@njit(cache=True)
def _forward(s, tare, tau, geom, idx, scale, est, y, f, J, M, t, qm, rhs, du, tol, max_iter):
    """Forward kinematics of the strokes s - tare by Gauss-Newton from ``est``, then f = J(y)^T tau.

    Works in scaled DOFs (rotations times the layout size, ``scale`` = 1 / size), so that the pivot test and the
    step tolerance ``tol`` (mm) mean the same for translations and rotations. On success ``est`` takes the solution;
    otherwise ``est`` keeps the previous estimate and y holds the last iterate. Returns True when converged with a
    finite pose and force.
    """
    na = geom.shape[0]
    nd = idx.shape[0]
    for i in range(na):
        t[i] = s[i] - tare[i]
    for j in range(nd):
        y[j] = est[j]
    converged = False
    for _ in range(max_iter):
        x, yy, th = _pose_of(y, idx)
        _strokes(x, yy, th, geom, qm)
        _jacobian(x, yy, th, geom, idx, J)
        if na == nd:
            for r in range(na):
                rhs[r] = t[r] - qm[r]
                for c in range(nd):
                    M[r, c] = J[r, c] * scale[c]
        else:
            for r in range(nd):
                acc = 0.0
                for i in range(na):
                    acc += J[i, r] * (t[i] - qm[i])
                rhs[r] = acc * scale[r]
                for c in range(nd):
                    acc = 0.0
                    for i in range(na):
                        acc += J[i, r] * J[i, c]
                    M[r, c] = acc * scale[r] * scale[c]
        if not dense_solve(M, rhs, du, PIVOT_REL):
            break
        step = 0.0
        for j in range(nd):
            y[j] += du[j] * scale[j]
            a = abs(du[j])
            if a != a:  # NaN
                step = np.inf
            elif a > step:
                step = a
        if step <= tol:
            converged = True
            break
        if step == np.inf:
            break
    x, yy, th = _pose_of(y, idx)
    _jacobian(x, yy, th, geom, idx, J)
    ok = converged
    for j in range(nd):
        acc = 0.0
        for i in range(na):
            acc += J[i, j] * tau[i]
        f[j] = acc
        if not (np.isfinite(f[j]) and np.isfinite(y[j])):
            ok = False
    if ok:
        for j in range(nd):
            est[j] = y[j]
    return ok


# -- construction helpers ---------------------------------------------------------------------------------------
def parse_lengths(value, n: int, full: str) -> np.ndarray:
    """Actuator lengths (mm): one value for all or n; each a number > 0 or infinite ("inf", TOML inf, or a number
    >= 1e12 mm, all meaning an actuator that stays parallel to its direction)."""
    items = [value] * n if isinstance(value, (str, int, float)) and not isinstance(value, bool) else value
    if not isinstance(items, (list, tuple, np.ndarray)):
        raise ConfigError(f"{full} = {value!r} must be a length in mm, \"inf\", or a list of {n} of them")
    if len(items) != n:
        raise ConfigError(f"{full} has {len(items)} entries for {n} actuators")
    out = np.empty(n)
    for i, v in enumerate(items):
        if isinstance(v, str) and v.strip().lower() in ("inf", "+inf", "infinite", "infinity"):
            out[i] = np.inf
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise ConfigError(f"{full}[{i}] = {v!r} must be a length in mm or \"inf\"")
        v = float(v)
        if math.isnan(v) or v == -math.inf:
            raise ConfigError(f"{full}[{i}] = {v} must be a length > 0 mm or \"inf\"")
        if not v > 0.0:
            raise ConfigError(f"{full}[{i}] = {v:g}: a zero-length actuator (the length must be > 0 mm, or \"inf\")")
        out[i] = np.inf if v >= 1e12 else v
    return out


class PlanarSetup:
    """A rigid node in a plane moved by n >= (number of controlled DOFs) actuators; ``kind`` "coupler2" (x, theta)
    or "planar3" (x, y, theta).

    Keyword arguments are the keys of ``[setup.coupler2]`` / ``[setup.planar3]`` (all optional, defaults the kind's
    layout, :data:`DEFAULTS`):

    * ``attachments_mm``: n rows (x, y), the attachment points in the node frame about the node, mm;
    * ``directions``: n rows, each actuator's line of action (base -> node; normalized here, not zero);
    * ``lengths_mm``: home lengths, mm, one for all or n; "inf" (or >= 1e12) for an infinitely long actuator;
    * ``stroke_mm``: [min, max] for all or n rows (default [-50, 50], assumed: the benchmark gives no stroke; its
      command range +-3.8 V is +-30.0 / +-29.6 mm at its calibration factors);
    * ``names``: actuator names (default A1 .. An); ``sensor_names``, ``load_cell_names`` (default the same):
      the actuators' own displacement transducers and load cells;
    * ``force_capacity_kN``, ``velocity_mm_s``: one or n, default unknown (inf); for the interlocks.

    ``where`` is the option table named in error messages (default ``setup.<kind>``).
    """

    def __init__(self, kind: str = "planar3", *, attachments_mm=None, directions=None, lengths_mm=None,
                 stroke_mm=None, names=None, sensor_names=None, load_cell_names=None, force_capacity_kN=None,
                 velocity_mm_s=None, max_iter: int = MAX_ITER, where: str | None = None):
        if kind not in KINDS:
            raise ConfigError(f"planar setup kind '{kind}' is unknown (one of {', '.join(KINDS)})")
        where = f"setup.{kind}" if where is None else where
        k = lambda name: common.key(where, name)  # noqa: E731
        d = DEFAULTS[kind]
        A = common.finite_array(d["attachments_mm"] if attachments_mm is None else attachments_mm,
                                k("attachments_mm"), "n rows [x, y] in mm")
        idx = KINDS[kind]
        if A.ndim != 2 or A.shape[1] != 2:
            raise ConfigError(f"{k('attachments_mm')} has shape {A.shape}: it must be n rows [x, y] (mm)")
        n = A.shape[0]
        if n < len(idx):
            raise ConfigError(f"{k('attachments_mm')} has {n} actuators; {kind} controls "
                              f"{', '.join(POSE[i] for i in idx)} and needs at least {len(idx)}")
        E = common.finite_array(d["directions"] if directions is None else directions, k("directions"),
                                "n rows [e_x, e_y]")
        if E.ndim != 2 or E.shape[1] != 2 or E.shape[0] != n:
            raise ConfigError(f"{k('directions')} has shape {E.shape} for {n} attachments: it must be {n} rows "
                              "[e_x, e_y]")
        norm = np.hypot(E[:, 0], E[:, 1])
        zero = np.flatnonzero(~(norm > 1e-12))
        if zero.size:
            raise ConfigError(f"{k('directions')} row {int(zero[0])} = {E[zero[0]].tolist()}: a zero direction "
                              "(the line of action must be a non-zero vector)")
        E = E / norm[:, None]
        L = parse_lengths(d["lengths_mm"] if lengths_mm is None else lengths_mm, n, k("lengths_mm"))
        act = common.names(names, n, tuple(f"A{i + 1}" for i in range(n)), k("names"))

        self.kind = kind
        self.n = n
        self.attachments = np.ascontiguousarray(A)
        self.directions = np.ascontiguousarray(E)
        self.lengths = L
        self.bases = np.where(np.isfinite(L)[:, None], A - np.where(np.isfinite(L), L, 0.0)[:, None] * E, np.nan)
        self._geom = np.ascontiguousarray(np.column_stack([A, E, L]))
        self._idx = np.array(idx, dtype=np.int64)
        # the layout's size: its largest attachment radius (at least 1 mm); rotations are scaled by it
        self.size_mm = float(max(1.0, np.max(np.hypot(A[:, 0], A[:, 1]))))
        self._scale = np.array([1.0 / self.size_mm if i == 2 else 1.0 for i in idx])
        self.tol_mm = TOL_PER_100MM * max(1.0, self.size_mm / 100.0)
        self.max_iter = int(max_iter)

        self.dofs = Signals(tuple(POSE[i] for i in idx), tuple(POSE_UNITS[i] for i in idx))
        self.forces = Signals(tuple(POSE_FORCES[i] for i in idx), tuple(POSE_FORCE_UNITS[i] for i in idx))
        self.actuators = Signals(act, "mm")
        self.sensor_channels = Signals(common.names(sensor_names, n, act, k("sensor_names")), "mm")
        self.load_cell_channels = Signals(common.names(load_cell_names, n, act, k("load_cell_names")), "kN")
        self.stroke_limits = common.stroke_limits(stroke_mm, n, k("stroke_mm"), act)
        self.force_capacity = common.capacities(force_capacity_kN, n, k("force_capacity_kN"), "kN")
        self.velocity_limit = common.capacities(velocity_mm_s, n, k("velocity_mm_s"), "mm/s")

        nd = len(idx)
        self.y = np.zeros(nd)
        self.f = np.zeros(nd)
        self._est = np.zeros(nd)
        self._tare = np.zeros(n)
        self._J = np.zeros((n, nd))
        self._M = np.zeros((nd, nd))
        self._t = np.zeros(n)
        self._qm = np.zeros(n)
        self._rhs = np.zeros(nd)
        self._du = np.zeros(nd)

        cond = self.condition_number()
        if not np.isfinite(cond) or cond > CONDITION_LIMIT:
            Js = self.jacobian(np.zeros(nd)) * self._scale
            weak = self.dofs.names[int(np.argmax(np.abs(np.linalg.svd(Js)[2][-1])))]
            raise ConfigError(f"{k('attachments_mm')} / {k('directions')}: the layout is singular at home "
                              f"(condition number {cond:.3g} > {CONDITION_LIMIT:g}; the actuators cannot move "
                              f"{weak})")

    def condition_number(self, u=None) -> float:
        """Condition number of dq/du at u (default home), rotations scaled by the layout size (mm per rad of it)."""
        J = self.jacobian(np.zeros(len(self._idx)) if u is None else u) * self._scale
        sv = np.linalg.svd(J, compute_uv=False)
        return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")

    # -- run time ----------------------------------------------------------------------------------------------
    def reset(self, tare: np.ndarray | None = None) -> None:
        """Home: the forward-kinematics estimate starts at u = 0; ``tare`` (a stroke reading at home) is subtracted
        from later readings."""
        self._tare[:] = common.tare(tare, self.n)
        self._est[:] = 0.0
        self.y[:] = 0.0
        self.f[:] = 0.0

    def inverse(self, u: np.ndarray, q: np.ndarray) -> int:
        """Exact actuator strokes q (mm) for the DOF command u; returns the first actuator outside
        :attr:`stroke_limits` (or NaN), else -1."""
        return _inverse(u, self._geom, self._idx, q, self.stroke_limits)

    def measure(self, sensors: np.ndarray, load_cells: np.ndarray) -> bool:
        """Forward kinematics of the measured strokes from the last estimate -> :attr:`y`, and f = J(y)^T tau.

        Returns False when Gauss-Newton does not converge in ``max_iter`` iterations, the Jacobian is singular, or
        the pose or force is not finite (the estimate then stays at the last good one)."""
        return _forward(sensors, self._tare, load_cells, self._geom, self._idx, self._scale, self._est, self.y,
                        self.f, self._J, self._M, self._t, self._qm, self._rhs, self._du, self.tol_mm,
                        self.max_iter)

    # -- design time -------------------------------------------------------------------------------------------
    def strokes(self, u) -> np.ndarray:
        """Exact strokes (mm) for u (n_dof,) or many (m, n_dof)."""
        u = np.asarray(u, dtype=float)
        flat = np.ascontiguousarray(u.reshape(-1, len(self._idx)))
        out = np.empty((flat.shape[0], self.n))
        for r in range(flat.shape[0]):
            x, y, th = _pose_of(flat[r], self._idx)
            _strokes(x, y, th, self._geom, out[r])
        return out.reshape(u.shape[:-1] + (self.n,))

    def forward(self, q, u0=None) -> np.ndarray:
        """Exact forward kinematics: the DOFs whose strokes are ``q`` (least squares when n_act > n_dof), by
        Gauss-Newton from ``u0`` (default home). Raises :class:`KinematicsError` when it does not converge."""
        q = np.ascontiguousarray(q, dtype=float)
        if q.shape != (self.n,):
            raise KinematicsError(f"forward kinematics needs {self.n} strokes, got shape {q.shape}")
        nd, n = len(self._idx), self.n
        est = np.zeros(nd) if u0 is None else np.array(u0, dtype=float)
        y, f = np.zeros(nd), np.zeros(nd)
        ok = _forward(q, np.zeros(n), np.zeros(n), self._geom, self._idx, self._scale, est, y, f, np.zeros((n, nd)),
                      np.zeros((nd, nd)), np.zeros(n), np.zeros(n), np.zeros(nd), np.zeros(nd), self.tol_mm,
                      max(self.max_iter, 50))
        if not ok:
            raise KinematicsError(f"forward kinematics of strokes {q.tolist()} mm did not converge (singular pose or "
                                  "strokes out of reach)")
        return y

    def jacobian(self, u) -> np.ndarray:
        """dq/du (n_act x n_dof; mm/mm and mm/rad) at u."""
        u = np.ascontiguousarray(u, dtype=float)
        J = np.empty((self.n, len(self._idx)))
        x, y, th = _pose_of(u, self._idx)
        _jacobian(x, y, th, self._geom, self._idx, J)
        return J
