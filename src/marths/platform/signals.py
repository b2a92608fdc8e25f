"""Names and units of the six-DOF platform's signals (the parallel-platform setup and the LBCB plants)."""

from __future__ import annotations

from ..blocks import Signals

from .geometry import CARTESIAN_DOFS

#: Cartesian DOFs at the motion center: translations in mm, rotations in rad (yaw-pitch-roll, eq. 4.2)
PLATFORM_DOFS = Signals(CARTESIAN_DOFS, ("mm", "mm", "mm", "rad", "rad", "rad"))
#: the generalized forces conjugate to them: forces in kN, moments in kN mm
PLATFORM_FORCES = Signals(("fx", "fy", "fz", "mx", "my", "mz"), ("kN", "kN", "kN", "kN mm", "kN mm", "kN mm"))


def actuator_signals(platform) -> Signals:
    return Signals(tuple(platform.actuators.names), "mm")


def sensor_signals(platform) -> Signals:
    return Signals(tuple(platform.sensors.names), "mm")


def load_cell_signals(platform) -> Signals:
    return Signals(tuple(platform.actuators.names), "kN")
