"""The six-DOF parallel platform (LBCB presets, hexapod, a lab's geometry) as a Setup (kind "platform").

A thin wrapper around :class:`marths.platform.transforms.CartesianTransforms`: :meth:`PlatformSetup.inverse`,
:meth:`measure` and :meth:`reset` are that class's own (same kernels, same arrays: ``y``, ``f`` and
``stroke_limits`` are the transforms' arrays), so the Chapter 7 numerics are unchanged. This module adds the Setup
declarations and the design-time companions from the geometry (:class:`marths.platform.geometry.JointSet`).

Note the run-time measurement is the transforms' LFKT: in incremental mode one Gauss-Newton step of the exact FKT
per sample from the last estimate (thesis 4.9), so a held reading converges to the exact pose over a few samples,
not within one call.
"""

from __future__ import annotations

import numpy as np

from ..blocks import Signals
from ..errors import ConfigError
from ..platform.geometry import Platform, load_preset
from ..platform.signals import PLATFORM_DOFS as DOFS
from ..platform.signals import PLATFORM_FORCES as FORCES
from ..platform.transforms import CartesianTransforms


class PlatformSetup:
    """A six-DOF loading platform (kind ``"platform"``).

    Parameters are those of :class:`CartesianTransforms`: ``platform`` (a :class:`Platform` or a preset name),
    ``jacobian`` ("incremental" or "constant"), ``command_map`` and ``measurement_map`` (calibration, (A, b) and
    (C, d), None = identity), ``rate_limit`` (CartesianTransforms' ``velocity_limit`` flag: rate-limit the stroke
    commands to the actuators' velocity capacity, eq. 4.12) and ``dt`` (loop step, s).

    Attributes beyond the Setup contract: :attr:`transforms` (the CartesianTransforms doing the work),
    :attr:`platform`, :attr:`force_capacity` (kN, the actuators' load-cell capacities), :attr:`force_range`
    (n x 2, kN, the actuators' retract/extend force capacities), :attr:`velocity_limit` (mm/s, the actuators'
    velocity capacities; an array as in the other setups, while the rate-limit flag is :attr:`rate_limit`).
    """

    kind = "platform"

    def __init__(self, platform: Platform | str = "small_lbcb", jacobian: str = "incremental", command_map=None,
                 measurement_map=None, rate_limit: bool = False, dt: float = 1e-3):
        if isinstance(platform, str):
            platform = load_preset(platform)
        if not isinstance(platform, Platform):
            raise ConfigError(f"platform must be a marths.platform.Platform or a preset name, not "
                              f"{type(platform).__name__}")
        try:
            tr = CartesianTransforms(platform, jacobian, command_map, measurement_map, rate_limit, dt)
        except ValueError as exc:  # CartesianTransforms raises ValueError for a bad mode or map
            raise ConfigError(str(exc)) from None
        self._adopt(tr)

    @classmethod
    def around(cls, transforms: CartesianTransforms) -> "PlatformSetup":
        """The setup of an existing :class:`CartesianTransforms` (same object, same arrays)."""
        obj = cls.__new__(cls)
        obj._adopt(transforms)
        return obj

    def _adopt(self, tr: CartesianTransforms) -> None:
        self.transforms = tr
        platform = tr.platform
        self.platform = platform
        # the run-time calls are the transforms' own bound methods (no extra call layer on the loop)
        self.reset = tr.reset
        self.inverse = tr.inverse
        self.measure = tr.measure
        act, sen = platform.actuators, platform.sensors
        self.dofs = DOFS
        self.forces = FORCES
        self.actuators = Signals(act.names, "mm")
        self.sensor_channels = Signals(sen.names, "mm")
        self.load_cell_channels = Signals(act.names, "kN")
        self.stroke_limits = tr.stroke_limits  # the same arrays as the transforms': updated in place
        self.y = tr.y
        self.f = tr.f
        self.force_capacity = np.asarray(platform.load_cell_capacity, dtype=float).copy()
        self.force_range = np.asarray(act.force_range, dtype=float).copy()
        self.velocity_limit = np.asarray(act.velocity, dtype=float).copy()

    @property
    def rate_limit(self) -> bool:
        """Whether stroke commands are rate-limited to :attr:`velocity_limit` (CartesianTransforms.velocity_limit)."""
        return self.transforms.velocity_limit

    @property
    def dt(self) -> float:
        return self.transforms.dt

    def set_calibration(self, command_map=None, measurement_map=None) -> None:
        """Replace the command map (A, b) and the measurement map (C, d); None is the identity."""
        self.transforms.set_calibration(command_map, measurement_map)

    # -- run time (CartesianTransforms' own) --------------------------------------------------------------------
    def reset(self, tare: np.ndarray | None = None) -> None:
        """Start the LFKT at home; ``tare`` (a sensor reading at home) is subtracted from later readings."""
        self.transforms.reset(tare)

    def inverse(self, u: np.ndarray, q: np.ndarray) -> int:
        """Stroke commands q (mm) for the Cartesian command u (mm, rad), exact IKT; the first actuator outside
        :attr:`stroke_limits` (or NaN), else -1."""
        return self.transforms.inverse(u, q)

    def measure(self, sensors: np.ndarray, load_cells: np.ndarray) -> bool:
        """One LFKT update of :attr:`y` from the sensor strokes, f = J_act(y)^T tau; False when not finite or the
        sensor Jacobian is singular."""
        return self.transforms.measure(sensors, load_cells)

    # -- design time (the geometry's exact kinematics, through the command map) -------------------------------
    def _command(self, u) -> np.ndarray:
        tr = self.transforms
        return np.asarray(u, dtype=float) @ tr._cA.T + tr._cb

    def strokes(self, u) -> np.ndarray:
        """Actuator strokes (mm) that :meth:`inverse` commands for u (6,) or (m, 6): IKT of A u + b."""
        return self.platform.actuators.strokes(self._command(u))

    def forward(self, q) -> np.ndarray:
        """Exact FKT of the actuator strokes q (mm), through the inverse of the command map: the u whose
        :meth:`strokes` are q. Raises :class:`marths.errors.KinematicsError` near a singular pose."""
        tr = self.transforms
        p = self.platform.actuators.forward(np.asarray(q, dtype=float))
        return np.linalg.solve(tr._cA, p - tr._cb)

    def jacobian(self, u) -> np.ndarray:
        """Actuator Jacobian dq/du (n_act x 6; mm/mm, mm/rad) at u, through the command map (J(A u + b) A)."""
        return self.platform.actuators.jacobian(self._command(u)) @ self.transforms._cA
