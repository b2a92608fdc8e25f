"""Parallel-platform kinematics: geometry and presets, IKT, Jacobian, LFKT/FKT, force map (thesis Chapter 4)."""

from .geometry import (CARTESIAN_DOFS, PRESETS, FKResult, JointSet, Platform, check_jointset, load_geometry,
                       load_preset, platform_from_dict, stewart_gough, transform_pose, transform_wrench)

__all__ = ["CARTESIAN_DOFS", "PRESETS", "FKResult", "JointSet", "Platform", "check_jointset", "load_geometry",
           "load_preset", "platform_from_dict", "stewart_gough", "transform_pose", "transform_wrench"]
