"""The physical LBCB's parameters: the platform's mass properties and the whole plant's parameter set (thesis
Sections 5.2, 7.6-7.7; the plant is :class:`~marths.plant.physical.PhysicalLBCB`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..platform import Platform
from .column import ColumnParams
from .daq import DAQParams
from .hydraulics import KG, HydraulicParams, small_lbcb_hydraulics

SPECIMENS = ("none", "linear", "steel-column")

@dataclass(frozen=True)
class PlatformParams:
    """Rigid loading platform with its fixtures (assumed: a steel crosshead of about 600 x 450 mm and the specimen's
    top fixture, "a few tens of kg").

    ``com_mm`` is the center of mass relative to the motion center (the actuators' platform joints lie 60 mm above
    MC2 in the preset); ``inertia_kg_m2`` are the principal moments about the center of mass (x, y, z).
    ``damping_*`` is a small viscous damping of the platform's motion (bearings, fixtures), zero by default.
    """

    mass_kg: float = 40.0
    com_mm: tuple = (0.0, 0.0, 40.0)
    inertia_kg_m2: tuple = (0.9, 1.3, 2.0)
    damping_translation: float = 0.0      # kN s/mm
    damping_rotation: float = 0.0         # kN s mm/rad

    def mass_matrix(self) -> np.ndarray:
        """6x6 mass matrix about the motion center in (translation, small rotation): kN s^2/mm and kN s^2 mm."""
        m = self.mass_kg * KG
        r = np.asarray(self.com_mm, dtype=float)
        S = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
        Ic = np.diag(self.inertia_kg_m2) * 1.0  # 1 kg m^2 = 1 kN s^2 mm
        M = np.zeros((6, 6))
        M[:3, :3] = m * np.eye(3)
        M[:3, 3:] = -m * S
        M[3:, :3] = m * S
        M[3:, 3:] = Ic - m * S @ S
        return M


@dataclass(frozen=True)
class PhysicalParams:
    """All parameters of the physical plant."""

    hydraulics: HydraulicParams
    platform: PlatformParams = field(default_factory=PlatformParams)
    column: ColumnParams = field(default_factory=ColumnParams)
    daq: DAQParams = field(default_factory=DAQParams)
    substeps: int = 10


def default_params(platform: Platform | None = None, **hydraulic_overrides) -> PhysicalParams:
    """The small LBCB's physical parameters (fitted hydraulics, see docs/plant.md)."""
    return PhysicalParams(small_lbcb_hydraulics(platform, **hydraulic_overrides))


def with_supply(params: PhysicalParams, **changes) -> PhysicalParams:
    """A copy of ``params`` with supply parameters changed (e.g. ``dynamic=False`` for an ideal supply)."""
    hyd = replace(params.hydraulics, supply=replace(params.hydraulics.supply, **changes))
    return replace(params, hydraulics=hyd)
