"""Compensation of the measured coupling force before the numerical substructure takes it (thesis 2.5).

A wrapper around any substructure (:class:`ForceCompensated`): each step, the restoring force the setup measured is

* optionally rid of a payload's inertial force M_p a (:mod:`marths.substructure.inertia`, thesis 8.2.6: the platform
  carries a specimen with mass; a from the measured DOFs' second difference or from the plant's accelerometer), then
* optionally filtered by a Kalman estimator (:class:`marths.control.adaptive.KalmanForceEstimator`, a random-walk
  model of the force and its rate per DOF: the load cell's noise does not reach the model), then
* corrected for the tracking error with an estimated tangent stiffness, g = g_meas + K_t (u_target - u_meas)
  (eq. 2.107; :class:`marths.control.adaptive.ForceCorrection`, K_t by recursive least squares on the increments of
  the measured force and displacement, started from the experimental stiffness of the partition): the force the
  specimen would give at the displacement the model asked for, not at the one the actuators reached. The estimate
  takes the force and displacement low-passed alike (``force_correction_filter_hz``): the increments of a noisy
  displacement at a high sample rate are mostly noise, and least squares on them is biased toward zero stiffness
  (errors in the regressor; measured on the vRTHS benchmark: K_t 1.19 -> 0.00 kN/mm without the filter).

``[structure] force_correction = "tangent"`` and/or ``force_estimator = "kalman"`` select them (docs/compensators.md),
``[structure.<model>] inertia_correction`` the first (docs/inertial.md). The record keeps the force as measured
(``restoring_force``); with an inertia correction the wrapper also logs the force it gave the model and the inertial
force it took off (``model_log()``: ``model_force``, ``inertial_force``, one row per step, embedded in the record as
the group ``model_rate``), unless the inner logs its own (a multi-rate model: its ``model_force`` is the corrected
force, at the model's rate).

The loop sees the wrapper as the substructure: the Substructure contract (the inner's declarations and arrays) and
each optional capability of :mod:`marths.blocks` the inner has (:class:`~marths.blocks.Named`,
:class:`~marths.blocks.Kinded`, :class:`~marths.blocks.Stepped`, :class:`~marths.blocks.Driven`,
:class:`~marths.blocks.MultiRate`, :class:`~marths.blocks.GroundAware`, :class:`~marths.blocks.Starting`,
:class:`~marths.blocks.Ending`, :class:`~marths.blocks.Closing`), so that ``isinstance(wrapper, P)`` is
``isinstance(inner, P)``; and the inner's ``model`` and ``model_log`` where it has them
(:class:`~marths.blocks.Modeled`, :class:`~marths.blocks.ModelLogging`: the record's energy index and the multi-rate
model's own signals; with an inertia correction the wrapper is ModelLogging whatever the inner is). Around an
:class:`~marths.blocks.Ending` substructure the wrapper is of a subclass that reads its ending live, so no member is
there that the inner lacks (also where ``isinstance`` looks members up statically, Python 3.12 and later).
"""

from __future__ import annotations

import numpy as np

from ..blocks import (Closing, Driven, Ending, GroundAware, Kinded, Modeled, ModelLogging, MultiRate, Named, Signals,
                      Starting, Stepped)
from ..control.adaptive_mimo import _biquad_chain
from ..capabilities import ModelForces
from .inertia import InertiaLog


#: the optional capabilities a wrapper takes from its inner, once (each protocol's one member, fixed when built)
_COPIED = ((Named, "name"), (Kinded, "kind"), (Stepped, "dt"), (Driven, "driven"), (MultiRate, "multirate"),
           (GroundAware, "set_ground"), (Starting, "start"), (Closing, "close"), (Modeled, "model"),
           (ModelLogging, "model_log"), (ModelForces, "model_force"))


class ForceCompensated:
    """``inner`` with its force input corrected (module docstring). ``setup`` gives the measured DOFs ``y``."""

    def __init__(self, inner, setup, *, correction=None, estimator=None, filter_hz=None, dt=None, inertia=None):
        self.inner = inner
        self._setup = setup
        self.correction = correction
        self.estimator = estimator
        self.inertia = inertia
        n = len(setup.dofs)
        self._g = np.zeros(n)
        self.force_in = np.zeros(n)       # the force given to the model at the last step
        self._sos = None
        if filter_hz:
            from scipy import signal

            self._sos = signal.butter(2, float(filter_hz), fs=1.0 / float(dt), output="sos")
            self._zu = np.zeros((self._sos.shape[0], 2, n))
            self._zg = np.zeros((self._sos.shape[0], 2, n))
        self._uf, self._gf = np.zeros(n), np.zeros(n)
        # the optional capabilities the inner has, checked once (values it fixes when it is built)
        for proto, member in _COPIED:
            if isinstance(inner, proto):
                setattr(self, member, getattr(inner, member))
        self._log = None
        if inertia is not None and not isinstance(inner, ModelLogging):
            self._log = InertiaLog(n, dt)
            self.model_log = self._log.model_log       # ModelLogging: the forces given to the model, in the record

    def __new__(cls, inner, *args, **kwargs):
        # around a substructure that can end the test itself, the class that reads its ending live
        if cls is ForceCompensated and isinstance(inner, Ending):
            cls = _EndingForceCompensated
        return super().__new__(cls)

    # -- the Substructure contract: the inner's declarations and the same arrays (read live)
    @property
    def dofs(self) -> Signals:
        return self.inner.dofs

    @property
    def forces(self) -> Signals:
        return self.inner.forces

    @property
    def ground(self) -> Signals:
        return self.inner.ground

    @property
    def states(self) -> Signals:
        return self.inner.states

    @property
    def target(self) -> np.ndarray:
        """The inner's target (setup's DOFs), the same array."""
        return self.inner.target

    @property
    def state(self) -> np.ndarray:
        """The inner's state, the same array."""
        return self.inner.state

    def reset(self) -> None:
        self.inner.reset()
        for block in (self.correction, self.estimator, self.inertia, self._log):
            if block is not None:
                block.reset()
        self._g[:] = 0.0
        self.force_in[:] = 0.0
        if self._sos is not None:
            self._zu[:] = 0.0
            self._zg[:] = 0.0

    def step(self, ag, ag_next, f) -> None:
        g = self._g
        g[:] = f
        if self.inertia is not None:
            self.inertia.correct(g)
        if self.estimator is not None:
            g[:] = self.estimator.step(g)
        if self.correction is not None:
            y = self._setup.y
            if self._sos is None:
                self.correction.update(y, g)
            else:
                _biquad_chain(self._sos, self._zu, np.ascontiguousarray(y, float), self._uf)
                _biquad_chain(self._sos, self._zg, g, self._gf)
                self.correction.update(self._uf, self._gf)
            self.correction.correct(self.inner.target, y, g, out=g)
        self.force_in[:] = g
        if self._log is not None:
            self._log.add(g, self.inertia.inertial_force)
        self.inner.step(ag, ag_next, g)


class _EndingForceCompensated(ForceCompensated):
    """A :class:`ForceCompensated` around a substructure that can end the test itself (:class:`~marths.blocks.Ending`:
    a remote client): its ``finished``, ``finish_reason`` and ``fault`` change during the run and are read live."""

    @property
    def finished(self) -> bool:
        return self.inner.finished

    @property
    def finish_reason(self) -> str:
        return self.inner.finish_reason

    @property
    def fault(self) -> str:
        return self.inner.fault


def from_config(cfg: dict, inner, setup, dt: float, k_exp=None, inertia=None):
    """``inner`` wrapped as ``[structure] force_correction`` / ``force_estimator`` ask and with the payload's inertia
    correction ``inertia`` (an :class:`~marths.substructure.inertia.InertiaCorrection`, or None); ``inner``
    unchanged when none applies. ``k_exp(n)``: the experimental stiffness K_E of the partition at its ``n``
    interface DOFs (the tangent correction's initial stiffness; zero when not given)."""
    st = cfg["structure"]
    if st["force_correction"] == "none" and st["force_estimator"] == "none":
        if inertia is None:
            return inner
        return ForceCompensated(inner, setup, dt=dt, inertia=inertia)
    from ..control.adaptive import ForceCorrection, KalmanForceEstimator

    dofs = setup.dofs
    correction = estimator = None
    if st["force_correction"] == "tangent":
        correction = ForceCorrection(dofs, _initial_stiffness(k_exp, inner, len(dofs)),
                                     forgetting=st["force_correction_forgetting"],
                                     min_increment=st["force_correction_min_increment"])
    if st["force_estimator"] == "kalman":
        r = st["force_noise_var"]
        if r is None:
            sd = cfg.get("daq", {}).get("load_cell_noise_std") or 1e-3
            r = float(np.max(np.atleast_1d(sd))) ** 2
        estimator = KalmanForceEstimator(dofs, dt, q=st["force_rate_var"], r=r, order=2)
    return ForceCompensated(inner, setup, correction=correction, estimator=estimator,
                            filter_hz=st["force_correction_filter_hz"] or None, dt=dt, inertia=inertia)


def _initial_stiffness(k_exp, inner, n: int) -> np.ndarray:
    """The experimental stiffness of the partition in the setup's DOFs, T^T K_E T (virtual work); zero when the
    substructure does not say how its interface maps to the setup."""
    T = getattr(inner, "T", None)
    if T is None or k_exp is None:
        return np.zeros((n, n))
    T = np.asarray(T, float)
    K_E = k_exp(T.shape[0])
    return T.T @ K_E @ T
