"""Mixed-mode control: some DOFs of a setup hold a force while the others follow displacements (thesis 8.2.2).

A :class:`ForceLoop` wraps the displacement compensator of a test. Each step it replaces the displacement target of
every force-controlled DOF by the displacement that gives the force target, and hands the whole target to the inner
compensator (ff, ff+fb, adaptive, ... keep working on every DOF, so the force DOFs' displacements are tracked with the
same compensation). Per step k, with F the force DOFs, D the displacement DOFs, f the measured restoring forces:

    r_F(k) = r_F(k-1) + K_FF^-1 [ dF*(k) + g (F*(k) - f_F(k)) - K_FD dr_D(k) ]

the outer loop in the manner of Nakata et al. (2007, "Mixed displacement/force control for multi-axial quasi-static
testing"): the force error becomes a displacement increment through an estimate of the specimen's Cartesian
stiffness K (K_FF on the force DOFs, from the plant's specimen stiffness or the file), a feed-forward of the force
target's own increment dF*, and the coupling: the force the displacement DOFs' target increments dr_D would add is
taken out beforehand. The coupling row K_FD is updated on line by recursive least squares with forgetting on the
increments (the force increment less K_FF times the force DOFs' target increment, against the displacement DOFs'
target increments ``coupling_delay`` steps earlier), started from the initial stiffness: it follows a coupling that
changes with the state, like the chord elongation of a column drifting sideways (Section 7.6.2). K_FF itself is
not re-estimated: in closed loop its least-squares estimate is biased toward zero (measured on the Chapter 7 column:
53 kN/mm against EA/L = 346 kN/mm, which makes the loop unstable).

Stability. With the compensated displacement loop a delay of d samples, the loop of one force DOF is
x(k+1) = x(k) - rho x(k-d) with rho = g k/k_hat: stable while rho < 2 sin(pi / (2 (2 d + 1))) (1.0 for d = 1, 0.62
for d = 2). On the Chapter 7 rig with ff+fb (d ~ 1) g = 0.7 is stable and 1.0 is not; the default g = 0.5 leaves a
margin for k_hat 30 % below the specimen's stiffness. A stiffer specimen than estimated raises rho: estimate K from
the partition or an identification, never from a guess above it.

Added compliance (Shao and Reinhorn 2012; Chae et al. 2018): a spring of known stiffness k_s in series with the
specimen on a force DOF. The loop is the same with k_hat = 1 / (1/k_s + 1/k_spec); the force is then set by a
displacement of the spring, k_spec/k_hat times larger than the specimen's own, so displacement errors cost
k_spec/k_hat times less force error (docs/mixed_mode.md).

Safety: the loop refuses to command a force DOF beyond ``displacement_limit``, faster than ``velocity_limit``, or to
run on with a force error beyond ``error_limit`` after the ramp-in (a specimen that broke or softened): its
:meth:`health` names the DOF, and the executive holds the rig at the last command sent (``[interlocks] force_dof``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..blocks import HealthReporting, Monitor, Monitored, Signals

#: kinds of a force-loop trip (code = kind * 10000 + force DOF index)
DISPLACEMENT, VELOCITY, ERROR = 1, 2, 3


@njit(cache=True)
def _force_step(k, target, f, r, iF, iD, Ft, dFt, rF, Kinv, Kff, g, theta, P, hist, fprev, lam, d, rls, p_max,
                lim_u, lim_v, lim_e, check_e, dt, x, z, Px):
    """One step of the outer loop (module docstring): ``r`` gets ``target`` with the force DOFs' displacements
    replaced; returns -1, or the trip code of the first limit broken."""
    nF, nD, H = iF.shape[0], iD.shape[0], hist.shape[0]
    if rls and k > d + 1:                       # the coupling row, from the increments d steps back
        a, b = (k - 1 - d) % H, (k - 2 - d) % H
        xx = 0.0
        for j in range(nD):
            x[j] = hist[a, iD[j]] - hist[b, iD[j]]
            xx += x[j] * x[j]
        if xx > 0.0:
            for i in range(nF):
                z[i] = f[iF[i]] - fprev[i]
                for j in range(nF):
                    z[i] -= Kff[i, j] * (hist[a, iF[j]] - hist[b, iF[j]])
            den = lam
            for i in range(nD):
                s = 0.0
                for j in range(nD):
                    s += P[i, j] * x[j]
                Px[i] = s
                den += x[i] * s
            for i in range(nF):
                e = z[i]
                for j in range(nD):
                    e -= theta[i, j] * x[j]
                for j in range(nD):
                    theta[i, j] += Px[j] / den * e
            for i in range(nD):
                for j in range(nD):
                    P[i, j] = (P[i, j] - Px[i] * Px[j] / den) / lam
            for i in range(nD):                 # a direction never excited: its variance would grow without bound
                if P[i, i] > p_max:
                    s = np.sqrt(p_max / P[i, i])
                    for j in range(nD):
                        P[i, j] *= s
                        P[j, i] *= s
    prev = (k - 1) % H
    for i in range(nF):
        z[i] = dFt[i] + g * (Ft[i] - f[iF[i]])
        for j in range(nD):
            z[i] -= theta[i, j] * (target[iD[j]] - (hist[prev, iD[j]] if k > 0 else 0.0))
        fprev[i] = f[iF[i]]
    code = -1
    for i in range(nF):
        du = 0.0
        for j in range(nF):
            du += Kinv[i, j] * z[j]
        rF[i] += du
        if code < 0:
            if abs(rF[i]) > lim_u[i]:
                code = DISPLACEMENT * 10000 + i
            elif abs(du) > lim_v[i] * dt:
                code = VELOCITY * 10000 + i
            elif check_e and abs(Ft[i] - f[iF[i]]) > lim_e[i]:
                code = ERROR * 10000 + i
    for j in range(r.shape[0]):
        r[j] = target[j]
    for i in range(nF):
        r[iF[i]] = rF[i]
    cur = k % H
    for j in range(r.shape[0]):
        hist[cur, j] = r[j]
    return code


class ForceLoop:
    """The compensator ``inner`` with the DOFs ``force_dofs`` (indices into ``setup.dofs``) in force control
    (module docstring). ``schedule`` (steps, n_force): the force target of every step of the test (held at its last
    row after it), to which ``model_force`` (an array per setup DOF the substructure updates, or None) adds its
    entries at the force DOFs; ``stiffness`` (n_force, n_dof): the initial Cartesian stiffness rows of the force
    DOFs (force units per DOF unit); ``setup.f`` is read live (the measured restoring forces). ``ramp_steps``: the
    steps of the ramp-in and hold before the earthquake (the force error is not an interlock there). Limits per force
    DOF: displacement (DOF units), velocity (DOF units/s), force error (force units)."""

    def __init__(self, inner, setup, force_dofs, schedule, stiffness, dt, *, model_force=None, gain=0.5,
                 coupling="rls", forgetting=0.95, coupling_delay=1, displacement_limit=1.0, velocity_limit=10.0,
                 error_limit=None, ramp_steps=0, strategy="outer-loop", filter_hz=None):
        self.inner, self.setup, self.dt = inner, setup, float(dt)
        self.dofs = inner.dofs
        self.name = f"{_name(inner)}+force:{strategy}"
        self.strategy = strategy
        n = len(setup.dofs)
        self.iF = np.asarray(force_dofs, np.int64)
        self.force_dofs = self.iF                 # ForceControlling
        self.iD = np.asarray([i for i in range(n) if i not in set(self.iF.tolist())], np.int64)
        nF, nD = len(self.iF), len(self.iD)
        self.schedule = np.ascontiguousarray(np.asarray(schedule, float).reshape(-1, nF))
        K = np.asarray(stiffness, float).reshape(nF, n)
        self.Kff = np.ascontiguousarray(K[:, self.iF])
        self.Kinv = np.ascontiguousarray(np.linalg.inv(self.Kff))
        self.theta0 = np.ascontiguousarray(K[:, self.iD])
        self.g, self.lam, self.d = float(gain), float(forgetting), int(coupling_delay)
        self.rls = coupling == "rls"
        self.use_coupling = coupling != "none"
        self.lim_u = _vec(displacement_limit, nF)
        self.lim_v = _vec(velocity_limit, nF)
        peak = np.max(np.abs(self.schedule), axis=0) if len(self.schedule) else np.zeros(nF)
        self.lim_e = _vec(error_limit, nF) if error_limit is not None else np.maximum(0.5 * peak, 1e-9)
        self.ramp_steps = int(ramp_steps)
        self.model_force = model_force          # None, or the substructure's demand per setup DOF (read live)
        self._row = np.zeros(nF)
        # the force DOFs' displacement targets smoothed by two first-order stages (a compensator with an inverse
        # model differentiates them: the load cell's noise through a soft k_hat would reach the actuators)
        self.a_f = 1.0 - np.exp(-2.0 * np.pi * float(filter_hz) * self.dt) if filter_hz else 1.0
        self.rF1, self.rF2 = np.zeros(nF), np.zeros(nF)
        self.r = np.zeros(n)
        self.rF = np.zeros(nF)
        self.theta = np.zeros((nF, nD))
        self.P = np.zeros((nD, nD))
        self.hist = np.zeros((self.d + 3, n))
        self.fprev = np.zeros(nF)
        self.Ft, self.dFt = np.zeros(nF), np.zeros(nF)
        self._x, self._z, self._Px = np.zeros(nD), np.zeros(max(nF, 1)), np.zeros(nD)
        self.force_target = np.zeros(nF)        # monitors: the force target and the force DOFs' displacement targets
        self.force_command = np.zeros(nF)
        self.k = 0
        self.code = -1
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        self.k = 0
        self.code = -1
        self.rF[:] = 0.0
        self.theta[:] = self.theta0 if self.use_coupling else 0.0
        self.P[:] = np.eye(len(self.iD)) * 1e3 if len(self.iD) else 0.0
        self.hist[:] = 0.0
        self.fprev[:] = 0.0
        self.Ft[:] = 0.0
        self.force_target[:] = 0.0
        self.force_command[:] = 0.0
        self.rF1[:] = 0.0
        self.rF2[:] = 0.0

    def step(self, target: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        k, sch = self.k, self.schedule
        row = sch[k] if k < len(sch) else sch[-1]
        if self.model_force is not None:        # [force] source = "model": the test's target plus the model's demand
            np.add(row, self.model_force[self.iF], out=self._row)
            row = self._row
        np.subtract(row, self.Ft, out=self.dFt)
        self.Ft[:] = row
        code = _force_step(k, target, self.setup.f, self.r, self.iF, self.iD, self.Ft, self.dFt, self.rF, self.Kinv,
                           self.Kff, self.g, self.theta, self.P, self.hist, self.fprev, self.lam, self.d, self.rls,
                           1e3, self.lim_u, self.lim_v, self.lim_e, k >= self.ramp_steps, self.dt, self._x, self._z,
                           self._Px)
        if code >= 0 and self.code < 0:
            self.code = code
        if self.a_f < 1.0:
            a = self.a_f
            self.rF1 += a * (self.rF - self.rF1)
            self.rF2 += a * (self.rF1 - self.rF2)
            self.r[self.iF] = self.rF2
        self.force_target[:] = row
        self.force_command[:] = self.r[self.iF]
        self.k = k + 1
        self.inner.step(self.r, y, u)

    def health(self):
        """(interlock, one-line reason) of the first limit the force loop broke, else the inner compensator's, or None
        (:class:`HealthReporting`)."""
        if self.code < 0:
            return self.inner.health() if isinstance(self.inner, HealthReporting) else None
        kind, i = divmod(self.code, 10000)
        dof = self.setup.dofs.names[int(self.iF[i])]
        unit = self.setup.dofs.units[int(self.iF[i])]
        funit = self.setup.forces.units[int(self.iF[i])]
        if kind == DISPLACEMENT:
            return ("force-dof", f"force DOF {dof}: the force loop's displacement {self.rF[i]:.4g} {unit} is beyond "
                    f"its limit {self.lim_u[i]:g} {unit} (force.displacement_limit)")
        if kind == VELOCITY:
            return ("force-dof", f"force DOF {dof}: the force loop's velocity is beyond its limit {self.lim_v[i]:g} "
                    f"{unit}/s (force.velocity_limit)")
        return ("force-dof", f"force DOF {dof}: force error {self.Ft[i] - self.fprev[i]:.4g} {funit} beyond its "
                f"limit {self.lim_e[i]:g} {funit} (force.error_limit; the specimen softened or broke?)")

    def monitors(self) -> dict:
        """The record's extra channels: the inner compensator's, ``force_target`` and ``force_command`` (the force
        DOFs' displacement targets the outer loop gave the inner compensator)."""
        names = tuple(self.setup.dofs.names[int(i)] for i in self.iF)
        funits = tuple(self.setup.forces.units[int(i)] for i in self.iF)
        units = tuple(self.setup.dofs.units[int(i)] for i in self.iF)
        inner = self.inner.monitors() if isinstance(self.inner, Monitored) else {}
        return {**inner, "force_target": Monitor(self.force_target, Signals(names, funits),
                                        "force target of each force-controlled DOF"),
                "force_command": Monitor(self.force_command, Signals(names, units),
                                         "displacement target the force loop gave each force-controlled DOF")}


def _name(inner) -> str:
    from ..blocks import Named

    return (inner.name if isinstance(inner, Named) else None) or type(inner).__name__


def _vec(value, n: int) -> np.ndarray:
    arr = np.asarray(value, float).ravel()
    arr = np.full(n, float(arr[0])) if arr.size == 1 else arr
    return np.ascontiguousarray(np.where(np.isfinite(arr) & (arr > 0), arr, np.inf))
