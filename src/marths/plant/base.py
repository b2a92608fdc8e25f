"""The experimental side behind one boundary: the Plant contract, and what the LBCB plants declare.

The contract itself is :class:`marths.blocks.Plant` (re-exported here): ``reset()``, ``step(q)``, the reading arrays
``lvdt``, ``sensors``, ``load_cells`` and their declarations ``actuators``, ``sensor_channels``,
``load_cell_channels``. The virtual LBCB (:mod:`marths.plant.virtual`), the physics-based LBCB, the LTI plant and a
hardware backend implement the same contract, so the loop, the compensators and the setups never know which one they
drive (the OpenFresco split of experimental *setup* and *control*).
"""

from __future__ import annotations

import numpy as np

from ..blocks import Monitor, Plant, Signals
from ..platform.signals import PLATFORM_DOFS, PLATFORM_FORCES, actuator_signals, load_cell_signals, sensor_signals

__all__ = ["Plant", "PlatformPlant"]

_EXTRA = {  # attribute -> (channel name, signals factory, description)
    "pose": ("plant_pose", lambda p, a: PLATFORM_DOFS, "true platform pose (virtual plant only)"),
    "force": ("specimen_force", lambda p, a: PLATFORM_FORCES, "true Cartesian force of the specimen (virtual plant "
              "only)"),
    "supply_pressure": ("supply_pressure", lambda p, a: Signals(("supply",), "MPa"),
                        "hydraulic supply pressure (physical plant only)"),
    "flows": ("actuator_flow", lambda p, a: Signals(tuple(p.actuators.names), "lpm"),
              "flow drawn by each servo-valve (physical plant only)"),
}


class PlatformPlant:
    """Declarations of a plant that drives a six-DOF platform's joints (the virtual and physical LBCB).

    Subclasses set ``self.platform`` and call :meth:`_declare`; ``monitors()`` offers the true pose and specimen
    force, and on the physical plant the supply pressure and the valve flows, to the recorder.
    """

    def _declare(self, platform) -> None:
        self.actuators = actuator_signals(platform)
        self.sensor_channels = sensor_signals(platform)
        self.load_cell_channels = load_cell_signals(platform)

    def monitors(self) -> dict[str, Monitor]:
        out = {}
        for attr, (name, sig, desc) in _EXTRA.items():
            arr = getattr(self, attr, None)
            if isinstance(arr, np.ndarray):
                out[name] = Monitor(arr, sig(self, arr), desc)
        return out
