"""The elastic deformation of the loading assembly, corrected ahead of any displacement compensator.

An actuator's inner loop closes on its own sensor (the LVDT on the piston), but the platform is reached through the
load train (load cell, swivels, clevises and mounting), which stretches under the force the specimen takes. With
the load trains' stiffnesses k (one per actuator, diagonal K_t) and the setup's Jacobian J = dq/du at home, the
platform sits, at rest, at

    u = c - C K u,     C = (J^T K_t J)^-1,

c the pose the actuators' sensors are commanded to and K the specimen's stiffness at the setup's DOFs: the
deformation is a pose error in phase with the force, larger where the specimen is stiff and the rig soft, and it
couples the DOFs (a lateral force rotates the platform). It is the error the LBCB's operations software removes by
iterating on the external sensors in a quasi-static test (Nakata et al. 2007, "elastic deformation"). A compensator
designed on the actuators' own models (ff, ff+fb: J^+ G_q J) cannot see it, and a feedback designed for robustness at
the loop's frequencies leaves it where it is.

:class:`DeformationCorrection` turns the target r into r + C K r (``[compensation] deformation = "load-train"``):
the command that puts the platform at r once the load trains have stretched under the force of the specimen at r.
It is an open-loop feed-forward of the target, so it cannot destabilise the loop; an error in C or K leaves its
share of the deformation uncorrected. DOFs held in force control (``[force] dofs``) are left alone: their
displacement is the force loop's. C comes from the plant's load trains (:class:`~marths.capabilities
.LoadTrainCompliant`: the physical LBCB) or from ``compensation.train_stiffness`` (per actuator), K from the plant's
specimen stiffness (:class:`~marths.blocks.SpecimenStiffness`) or ``compensation.specimen_stiffness`` (the partition's
K^E or an identification, at the setup's DOFs). Units: the setup's (kN/mm per actuator for the small LBCB).
"""

from __future__ import annotations

import numpy as np

from ..blocks import HealthReporting, Linear, Monitor, Monitored, Named, Stepped
from ..errors import ConfigError


def rig_compliance(jacobian: np.ndarray, train_stiffness) -> np.ndarray:
    """C = (J^T K_t J)^-1 (n_dof x n_dof): the loading assembly's compliance at the setup's DOFs, from the Jacobian
    dq/du (n_act x n_dof) and the load trains' stiffness (one number or one per actuator); pseudo-inverse where the
    actuators do not span every DOF."""
    J = np.asarray(jacobian, float)
    k = np.broadcast_to(np.asarray(train_stiffness, float).ravel(), (J.shape[0],))
    return np.linalg.pinv(J.T @ (k[:, None] * J))


class DeformationCorrection:
    """``inner`` given r + C f_hat instead of r on the DOFs ``corrected`` (a boolean mask), f_hat = K r the
    specimen's force at the target (module docstring). :meth:`follow_forces` takes the force of force-controlled DOFs
    from their force target instead. ``correction`` (a monitor, the record's ``deformation_correction``) holds the
    last C f_hat."""

    def __init__(self, inner, C: np.ndarray, K: np.ndarray, corrected: np.ndarray):
        self.inner = inner
        self.dofs = inner.dofs
        self.name = (inner.name if isinstance(inner, Named) else None) or type(inner).__name__
        n = len(self.dofs)
        self.C = np.ascontiguousarray(np.asarray(C, float).reshape(n, n))
        self.K = np.ascontiguousarray(np.asarray(K, float).reshape(n, n))
        self.M = self.C @ self.K
        self.mask = np.asarray(corrected, bool).reshape(n)
        self.correction = np.zeros(n)
        self._r = np.zeros(n)
        self._iF = np.zeros(0, np.int64)
        self._CF = np.zeros((n, 0))
        self._F = np.zeros(0)
        if isinstance(inner, Stepped):
            self.dt = inner.dt

    def follow_forces(self, force_dofs, force_target: np.ndarray) -> None:
        """The DOFs ``force_dofs`` are force-controlled: their share of f_hat is ``force_target`` (an array the
        force loop updates in place before each step), not K times their displacement target -- which the force
        loop closes on the measured force, so K r would feed the loop's own output back into it."""
        iF = np.asarray(force_dofs, np.int64)
        self._iF, self._F = iF, force_target
        self._CF = np.ascontiguousarray(self.C[:, iF])
        Kd = self.K.copy()
        Kd[iF, :] = 0.0         # the force DOFs' forces: the target
        Kd[:, iF] = 0.0         # the force the force DOFs' displacements add elsewhere: left out (a small coupling)
        self.M = self.C @ Kd

    def __new__(cls, inner, *args, **kwargs):
        # around a linear compensator, the class that is linear too (Linear: lti())
        if cls is DeformationCorrection and isinstance(inner, Linear):
            cls = _LinearDeformationCorrection
        return super().__new__(cls)

    def reset(self) -> None:
        self.inner.reset()
        self.correction[:] = 0.0

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        np.dot(self.M, r, out=self.correction)
        if len(self._iF):
            self.correction += self._CF @ self._F
        self.correction[~self.mask] = 0.0
        np.add(r, self.correction, out=self._r)
        self.inner.step(self._r, y, u)

    def health(self):
        """The inner compensator's (:class:`HealthReporting`), else None."""
        return self.inner.health() if isinstance(self.inner, HealthReporting) else None

    def monitors(self) -> dict:
        """``deformation_correction`` (M r, the setup's DOF units) and the inner compensator's channels."""
        own = {"deformation_correction": Monitor(self.correction, self.dofs,
                                                 "elastic deformation of the loading assembly added to the target")}
        return {**(self.inner.monitors() if isinstance(self.inner, Monitored) else {}), **own}


class _LinearDeformationCorrection(DeformationCorrection):
    """A :class:`DeformationCorrection` around a :class:`~marths.blocks.Linear` compensator."""

    def lti(self):
        """The inner's system with its target inputs r taken as (I + M) r (the force targets' share, an input of
        its own, left out), inputs [r; y]."""
        import control  # design time only

        sys = self.inner.lti()
        n = len(self.dofs)
        pre = np.eye(2 * n)
        pre[:n, :n] += np.where(self.mask[:, None], self.M, 0.0)
        gain = control.ss(np.zeros((0, 0)), np.zeros((0, 2 * n)), np.zeros((2 * n, 0)), pre, sys.dt)
        out = control.series(gain, sys)
        out.input_labels, out.output_labels = sys.input_labels, sys.output_labels
        return out


def _given_or_declared(given, check, plant, capability, read, what: str, key: str) -> np.ndarray:
    """``check(given)`` when the configuration gives the value, else the plant's (``read(plant)`` when it is a
    ``capability``), else one line naming the key."""
    if given is not None:
        return check(np.asarray(given, float))
    if isinstance(plant, capability):
        return np.asarray(read(plant), float)
    raise ConfigError(f"compensation.deformation = 'load-train': the plant does not declare {what}; give "
                      f"compensation.{key}")


def deformation_correction(compensator, cfg: dict, setup, plant, force_dofs=()):
    """``compensator`` wrapped as ``[compensation] deformation`` asks ("none": returned as it is)."""
    from ..blocks import SpecimenStiffness
    from ..capabilities import LoadTrainCompliant

    cm = cfg["compensation"]
    if cm["deformation"] == "none":
        return compensator
    n, n_act = len(setup.dofs), len(setup.actuators)

    def trains(k):
        k = k.ravel()
        if k.size not in (1, n_act) or not np.all(np.isfinite(k)) or not np.all(k > 0):
            raise ConfigError(f"compensation.train_stiffness: {k.tolist()} -- give one finite stiffness > 0 or one "
                              f"per actuator ({n_act}), force units per actuator unit")
        return k

    def specimen(K):
        if K.shape != (n, n) or not np.all(np.isfinite(K)):
            raise ConfigError(f"compensation.specimen_stiffness is {'x'.join(map(str, K.shape))}, the setup has "
                              f"{n} DOFs: give an {n} x {n} matrix of finite numbers")
        return K

    k = _given_or_declared(cm["train_stiffness"], trains, plant, LoadTrainCompliant, lambda p: p.train_stiffness,
                           "its load trains' stiffness", "train_stiffness (one per actuator)")
    K = _given_or_declared(cm["specimen_stiffness"], specimen, plant, SpecimenStiffness, lambda p: p.K,
                           "its specimen's stiffness", "specimen_stiffness")
    C = rig_compliance(setup.jacobian(np.zeros(n)), k)
    mask = np.ones(n, bool)
    mask[np.asarray(list(force_dofs), np.int64)] = False
    return DeformationCorrection(compensator, C, K, mask)


__all__ = ["rig_compliance", "DeformationCorrection", "deformation_correction"]
