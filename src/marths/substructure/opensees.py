"""The shear building in OpenSees (openseespy, optional) behind the numerical-substructure step interface.

``OpenSeesShearBuilding`` builds the same structure as :func:`marths.substructure.models.shear_building` in OpenSees —
one node per floor (1 DOF each), a zeroLength element per story with an ``Elastic``, ``Steel01`` (bilinear with
kinematic hardening) or ``BoucWen`` uniaxial material, lumped masses, Rayleigh damping on the initial stiffness at the
same two modes — and advances it one step at a time with ``analyze(1, dt)`` (Newmark average acceleration, Newton).
The ground motion is a ``UniformExcitation`` pattern on the whole record; in a hybrid test the measured interface
force is a nodal load on the first floor, replaced every step, and the specimen's k_exp is taken out of story 1 by a
parallel elastic element of stiffness -k_exp (the partition (7.12)-(7.13)).

Bouc-Wen: OpenSees integrates z in displacement units, Z' = d' (A - |Z|^n (gamma + beta sgn(d' Z))), F = alpha k Z...
with F = alpha k d + (1 - alpha) k Z; marths uses z = Z / u_y, so OpenSees's beta and gamma are marths's divided by
u_y^n (u_y = fy / k).
"""

from __future__ import annotations

import numpy as np

from ..blocks import Signals
from ..errors import ConfigError, MarthsError
from .models import natural_frequencies, rayleigh_damping, shear_building


def _ops():
    try:
        import openseespy.opensees as ops
    except Exception as exc:  # ImportError, or the shared libraries it needs are missing
        raise ConfigError(f"structure.model = 'opensees' needs openseespy (pip install openseespy): {exc}") from None
    return ops


class OpenSeesAnalysisError(MarthsError, FloatingPointError):
    """OpenSees' ``analyze`` failed on a step: a MarthsError (one line naming the step and the restoring force, no
    traceback) that is still a FloatingPointError for the stability sweeps that catch one."""


class OpenSeesShearBuilding:
    """An n-story shear building in OpenSees behind the :class:`marths.blocks.Substructure` contract (``reset``,
    ``step(ag, ag_next, f)``, ``target``, ``state`` and the declarations) and :meth:`simulate` for the reference
    response. Floor 1 drives the setup DOF ``interface`` (index or name in ``dofs``, default the first).

    Parameters
    ----------
    stories, story_mass, story_stiffness, zeta : the building (kN, mm, s), as ``shear_building``
    law : "linear", "bilinear" or "bouc-wen"; ``yield_force``, ``post_yield_ratio`` for the nonlinear laws
    ground_accel : (n,) ground acceleration at the loop step, mm/s^2 (OpenSees needs the whole record in advance)
    dt : step, s
    k_exp : stiffness taken out of story 1 for a hybrid test (0 for the reference structure)
    dofs, forces : the setup's DOFs and forces (default: one DOF "x" in mm, force "fx" in kN)
    """

    def __init__(self, stories, story_mass, story_stiffness, zeta, law="linear", yield_force=10.0,
                 post_yield_ratio=0.05, ground_accel=None, dt=1e-3, k_exp=0.0, *, dofs=None, forces=None,
                 interface=0):
        self.ops = _ops()
        self.n = int(stories)
        self.m, self.k, self.zeta = float(story_mass), float(story_stiffness), float(zeta)
        self.law, self.fy, self.alpha = law, float(yield_force), float(post_yield_ratio)
        self.dt = float(dt)
        self.k_exp = float(k_exp)
        self.ag = np.zeros(1) if ground_accel is None else np.asarray(ground_accel, float)
        self.n_dof = self.n
        self.n_state = 2 * self.n
        from .signals import ground_signals, state_signals

        self.dofs = dofs if dofs is not None else Signals(("x",), "mm")
        self.forces = forces if forces is not None else Signals(("fx",), "kN")
        self.ground = ground_signals(1, "mm/s^2")
        self.states = state_signals(self.n, "mm")
        self.interface = self.dofs.index(interface) if isinstance(interface, str) else int(interface)
        self.driven = (self.dofs.names[self.interface],)
        self.target = np.zeros(len(self.dofs))
        self.state = np.zeros(2 * self.n)
        self.name = "opensees-newmark"
        self.reset()

    @classmethod
    def from_config(cls, cfg: dict, dt: float, hybrid: bool = True, ground_accel=None, **kw):
        from ..records import prepare_components

        st = cfg["structure"]
        if ground_accel is None:
            rec = cfg["record"]
            if rec["units"] != "mm/s^2":
                raise ConfigError("structure.model = 'opensees' is built in mm, kN, s: record.units must be mm/s^2")
            ag, _ = prepare_components(rec["name"], rec["scale"], dt, rec["duration"], rec["units"])
            if ag.shape[1] != 1:
                raise ConfigError("structure.model = 'opensees' takes one ground component (record.name: one record)")
            ground_accel = ag[:, 0]
        return cls(st["stories"], st["story_mass"], st["story_stiffness"], st["zeta"], st["law"],
                   st["yield_force_kN"], st["post_yield_ratio"], ground_accel, dt, st["k_exp"] if hybrid else 0.0,
                   **kw)

    def _build(self):
        ops = self.ops
        ops.wipe()
        ops.model("basic", "-ndm", 1, "-ndf", 1)
        ops.node(0, 0.0)
        ops.fix(0, 1)
        n = self.n
        uy = self.fy / self.k
        for i in range(1, n + 1):
            ops.node(i, 0.0)  # zeroLength elements join coincident nodes
            ops.mass(i, self.m)
            if self.law == "linear":
                ops.uniaxialMaterial("Elastic", i, self.k)
            elif self.law == "bilinear":
                ops.uniaxialMaterial("Steel01", i, self.fy, self.k, self.alpha)
            elif self.law == "bouc-wen":
                beta, gamma, nn = 0.5 / uy, 0.5 / uy, 1.0  # marths BoucWen defaults beta = gamma = 0.5, n = 1
                ops.uniaxialMaterial("BoucWen", i, self.alpha, self.k, nn, gamma, beta, 1.0, 0.0, 0.0, 0.0)
            else:
                raise ConfigError(f"structure.law = '{self.law}' is not available in OpenSees here")
            ops.element("zeroLength", i, i - 1, i, "-mat", i, "-dir", 1, "-doRayleigh", 1)
        if self.k_exp:
            ops.uniaxialMaterial("Elastic", 1000, -self.k_exp)
            ops.element("zeroLength", 1000, 0, 1, "-mat", 1000, "-dir", 1)
        # Rayleigh damping on the initial stiffness, modes 1 and 2, as marths.substructure.models.shear_building
        ref = shear_building(n, self.m, self.k, self.zeta)
        M, K0 = ref.M, ref.K0
        w = natural_frequencies(M, K0, min(2, n), vectors=False)[0]
        sel = [w[0], w[min(2, n) - 1]]
        C = rayleigh_damping(M, K0, self.zeta, np.array(sel) / (2 * np.pi))
        # recover a0, a1 from C = a0 M + a1 K0 (least squares over the matrix entries)
        A = np.column_stack([M.ravel(), K0.ravel()])
        a0, a1 = np.linalg.lstsq(A, C.ravel(), rcond=None)[0]
        ops.rayleigh(float(a0), 0.0, float(a1), 0.0)
        ops.timeSeries("Path", 1, "-dt", self.dt, "-values", *self.ag.tolist(), 0.0)
        ops.pattern("UniformExcitation", 1, 1, "-accel", 1)
        ops.timeSeries("Constant", 2)
        ops.constraints("Plain")
        ops.numberer("Plain")
        ops.system("FullGeneral")
        ops.test("NormDispIncr", 1e-12, 50)
        ops.algorithm("Newton")
        ops.integrator("Newmark", 0.5, 0.25)
        ops.analysis("Transient")
        self._f_last = None

    def reset(self) -> None:
        self._build()
        self.target[:] = 0.0
        self.state[:] = 0.0
        self._k = 0

    def step(self, ag, ag_next, f_meas: np.ndarray) -> None:
        """One step of dt: the record's ground motion (OpenSees has the whole record; ``ag`` and ``ag_next`` are the
        loop's samples of it) and the measured force at the setup DOFs (floor 1 takes its interface DOF's)."""
        ops = self.ops
        f = float(f_meas[self.interface])
        if f != self._f_last:
            if self._f_last is not None:
                ops.remove("loadPattern", 2)
            ops.pattern("Plain", 2, 2)
            ops.load(1, -f)  # interface equilibrium (7.17): g_b^N = -f_meas on floor 1
            self._f_last = f
        if ops.analyze(1, self.dt) != 0:
            why = "" if np.isfinite(f) else ": the restoring force is not finite"
            raise OpenSeesAnalysisError(f"OpenSees analyze failed at step {self._k} (restoring force at floor 1 "
                                        f"f = {f:g}{why})")
        self._k += 1
        n = self.n
        for i in range(n):
            self.state[i] = ops.nodeDisp(i + 1, 1)
            self.state[n + i] = ops.nodeVel(i + 1, 1)
        self.target[self.interface] = self.state[0]

    def simulate(self) -> dict:
        """The reference response under the whole record: peak displacement per floor, stable, step time."""
        import time

        self.reset()
        steps = len(self.ag)
        U = np.zeros((steps + 1, self.n))
        zero = np.zeros(len(self.dofs))
        ns = np.zeros(steps, dtype=np.int64)
        stable = True
        for k in range(steps):
            t0 = time.perf_counter_ns()
            try:
                self.step(self.ag[k:k + 1], self.ag[k:k + 1], zero)
            except FloatingPointError:
                stable = False
                break
            ns[k] = time.perf_counter_ns() - t0
            U[k + 1] = self.state[: self.n]
        done = k + 1 if stable else k
        return {"integrator": self.name, "peak_displacement": np.abs(U[: done + 1]).max(axis=0), "u": U[: done + 1],
                "stable": stable and bool(np.isfinite(U).all()), "steps": done,
                "step_us_median": float(np.median(ns[:done]) / 1000.0) if done else float("nan")}
