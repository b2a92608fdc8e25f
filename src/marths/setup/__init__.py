"""Setups: the kinematic transformation between a test's DOFs and its actuators (marths.blocks.Setup).

* :class:`ActuatorSetup` (kind "actuators"): 1..n independent actuators, q = G u (the uniaxial test for n = 1);
* :class:`PlanarSetup` (kinds "coupler2", "planar3"): a rigid node in a plane moved by n actuators, exact
  finite-length or infinitely long actuators;
* :class:`PlatformSetup` (kind "platform"): the six-DOF parallel platform, a wrapper of
  :class:`marths.platform.transforms.CartesianTransforms`.

:mod:`marths.setup.build` holds the TOML option keys of each kind and the registry factories.
"""

from .actuators import ActuatorSetup
from .planar import PlanarSetup
from .platform import PlatformSetup

__all__ = ["ActuatorSetup", "PlanarSetup", "PlatformSetup"]
