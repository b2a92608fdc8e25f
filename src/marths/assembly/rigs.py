"""The rigs of the procedures that test a plant outside a configured hybrid test, and the blocks they run with.

:func:`~marths.assembly.build.build` turns a configuration into the blocks of a hybrid test through the registry.
Identification, the plant check and calibration (:mod:`marths.procedures.identification`,
:mod:`~marths.procedures.plant_check`, :mod:`~marths.procedures.calibration`) also run plants that no configuration
describes; they are built here, so that those procedures construct nothing by name:

* the physical LBCB without a specimen (identification's bare platform, Figures 5.14-5.15): :func:`bare_physical_plant`;
* the physical LBCB of the plant check (noise-free, seed 0): :func:`quiet_physical_plant`; with a specimen, the noise
  and seed of a configuration, recording what only it knows: :func:`recording_physical_plant` (:class:`RecordingPlant`);
* the calibration rig (thesis Section 4.4): nominal and true platforms :func:`calibration_platforms`, the virtual LBCB
  on the true one :func:`build_rig`, the transformations :func:`cartesian_transforms` and their setup
  :func:`platform_setup`;
* the open-loop blocks of a random or ramp-hold test, prescribed motion and no compensation: :func:`open_loop`;
* a built test with the compensator of a controller file of ``marths design``: :func:`with_controller`;
* the exact Cartesian models (5.75) of the identified actuators: :func:`exact_cartesian_plant`,
  :func:`identified_cartesian_model`.

These plants are variants that the configuration has no key for (no specimen; a rig's own true geometry without a
specimen; a given :class:`~marths.plant.physical.PhysicalParams`), and a controller file may be given as arrays, so
each block is built by its class with the same arguments the procedures gave it, and every number stays what it
was.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..blocks import SetupRuntime
from ..plant import NoiseLevels, SensorGainPlant

if TYPE_CHECKING:
    from ..control.compensators import NoCompensation
    from ..plant.physical import PhysicalLBCB, PhysicalParams
    from ..platform.calibration import GeometricErrors
    from ..platform.geometry import Platform
    from ..platform.transforms import CartesianTransforms
    from ..substructure.prescribed import PrescribedMotion
    from .build import Blocks


#: The noise levels of the plant check's physical plant: none (the converters stay on).
QUIET = NoiseLevels(0.0, 0.0, 0.0)


# ------------------------------------------------------------------------------------------------- physical LBCB
def bare_physical_plant(cfg: dict, platform: Platform, dt: float) -> PhysicalLBCB:
    """The physical LBCB of the configuration ``cfg`` without a specimen (the bare platform of Figures 5.14-5.15):
    its ``[plant]`` sub-steps, converter delays (s) and supply, its ``[noise]`` levels and ``[loop] seed``, at the
    loop step ``dt`` (s)."""
    from ..plant.daq import DAQParams
    from ..plant.physical import build_physical_plant, default_params, with_supply

    pl, nz = cfg["plant"], cfg["noise"]
    p = replace(default_params(platform), substeps=pl["substeps"],
                daq=DAQParams(dac_delay_s=pl["dac_delay_s"], adc_delay_s=pl["adc_delay_s"]))
    if pl["supply"] == "ideal":
        p = with_supply(p, dynamic=False)
    noise = NoiseLevels(nz["lvdt_mm"], nz["sensor_mm"], nz["load_cell_kN"])
    return build_physical_plant(platform, "none", dt, noise, cfg["loop"]["seed"], p)


def quiet_physical_plant(specimen: str = "linear", params: PhysicalParams | None = None,
                         platform: Platform | None = None, dt: float = 1e-3) -> PhysicalLBCB:
    """The physical plant of the plant check: ``specimen`` ("linear", "steel-column" or "none"), noise-free
    (:data:`QUIET`; the converters stay on), seed 0, loop step ``dt`` (s); ``params`` default the fitted plant's,
    ``platform`` the small LBCB."""
    from ..plant.physical import build_physical_plant

    return build_physical_plant(platform, specimen, dt, QUIET, 0, params)


class RecordingPlant:
    """Wraps a :class:`~marths.plant.physical.PhysicalLBCB` for the loop and records, per step, what only the
    physical plant knows: the supply pressure (MPa), each valve's supply flow (lpm), the true specimen force (kN,
    kN mm) and the column's hinge states. Everything else (readings, ``pose``) is the wrapped plant's own arrays.

    It passes through, by name, what the loop reads of a plant: the declarations (``actuators``,
    ``sensor_channels``, ``load_cell_channels``) and the wrapped plant's optional capabilities
    (:class:`~marths.blocks.Monitored`, :class:`~marths.blocks.DesignModeled`,
    :class:`~marths.blocks.CountsFkFailures`); anything else is read on ``plant``."""

    def __init__(self, plant: PhysicalLBCB, n_steps: int):
        self.plant = plant
        self.dt = plant.dt
        na = len(plant.lvdt)
        n = int(n_steps) + 1
        self.extra = {"supply_pressure": np.zeros(n), "actuator_flow": np.zeros((n, na)),
                      "specimen_force": np.zeros((n, 6)), "column_state": np.zeros((n, 4))}
        self._k = 0

    # The readings are the wrapped plant's own arrays, looked up each time: ``prepare`` may re-pack them.
    lvdt = property(lambda self: self.plant.lvdt)
    sensors = property(lambda self: self.plant.sensors)
    load_cells = property(lambda self: self.plant.load_cells)
    pose = property(lambda self: self.plant.pose)
    force = property(lambda self: self.plant.force)
    strokes = property(lambda self: self.plant.strokes)
    actuators = property(lambda self: self.plant.actuators)
    sensor_channels = property(lambda self: self.plant.sensor_channels)
    load_cell_channels = property(lambda self: self.plant.load_cell_channels)
    fk_failures = property(lambda self: self.plant.fk_failures)
    K = property(lambda self: self.plant.K)
    train_stiffness = property(lambda self: self.plant.train_stiffness)

    def monitors(self) -> dict:
        """The wrapped plant's extra channels (:class:`~marths.blocks.Monitored`)."""
        return self.plant.monitors()

    def design_model(self):
        """The wrapped plant's q -> strokes model (:class:`~marths.blocks.DesignModeled`)."""
        return self.plant.design_model()

    def prepare(self, n_steps: int) -> None:
        """The next run takes at most ``n_steps`` samples (ramps included): room for them in the plant and here."""
        self.plant.prepare(n_steps)
        n = int(n_steps) + 1
        if n > len(self.extra["supply_pressure"]):
            self.extra = {k: np.zeros((n,) + v.shape[1:]) for k, v in self.extra.items()}

    def reset(self) -> None:
        self.plant.reset()
        self._k = 0
        self._store()

    def _store(self):
        k = self._k
        e = self.extra
        if k < len(e["supply_pressure"]):
            e["supply_pressure"][k] = self.plant.supply_pressure[0]
            e["actuator_flow"][k] = self.plant.flows
            e["specimen_force"][k] = self.plant.force
            e["column_state"][k] = self.plant.column_state

    def step(self, q_cmd) -> None:
        self.plant.step(q_cmd)
        self._k += 1
        self._store()


def recording_physical_plant(cfg: dict, platform: Platform, specimen: str, n_steps: int,
                             noise: NoiseLevels | None = None, params: PhysicalParams | None = None) -> RecordingPlant:
    """The physical LBCB with ``specimen`` at the loop step (s) and noise seed of the configuration ``cfg``, inside a
    :class:`RecordingPlant` with room for ``n_steps`` samples (``.plant`` is the physical plant). ``noise``
    (:class:`~marths.plant.virtual.NoiseLevels`) defaults to the configuration's ``[noise]`` levels, ``params``
    to the fitted plant's."""
    from ..plant.physical import build_physical_plant

    if noise is None:
        nz = cfg["noise"]
        noise = NoiseLevels(nz["lvdt_mm"], nz["sensor_mm"], nz["load_cell_kN"])
    plant = build_physical_plant(platform, specimen, cfg["loop"]["dt"], noise, cfg["loop"]["seed"], params)
    return RecordingPlant(plant, n_steps)


# --------------------------------------------------------------------------------------------- the calibration rig
def calibration_platforms(preset: str, errors: GeometricErrors) -> tuple[Platform, Platform, np.ndarray]:
    """(nominal platform of ``preset``, the TRUE platform of a rig with the geometric ``errors``, its external
    sensors' gains): :func:`~marths.platform.calibration.perturb_platform` of the preset."""
    from ..platform import load_preset
    from ..platform.calibration import perturb_platform

    nominal = load_preset(preset)
    true_platform, gains = perturb_platform(nominal, errors)
    return nominal, true_platform, gains


def build_rig(true_platform: Platform, sensor_gains, dt: float, seed: int) -> SensorGainPlant:
    """The virtual LBCB of a rig: the true geometry, identified actuators, no specimen, default noise, sensor gains;
    loop step ``dt`` (s), noise seed ``seed``."""
    from ..plant import VirtualLBCB, load_actuator_models

    plant = VirtualLBCB(true_platform, load_actuator_models(), np.zeros((6, 6)), dt, NoiseLevels(), seed)
    return SensorGainPlant(plant, sensor_gains)


def cartesian_transforms(platform: Platform, command_map=None, measurement_map=None) -> CartesianTransforms:
    """The platform's transformations (thesis Sections 4.2-4.3) on ``platform``, with the calibration maps
    ``command_map`` (A, b) and ``measurement_map`` (C, d) when given."""
    from ..platform.transforms import CartesianTransforms

    return CartesianTransforms(platform, command_map=command_map, measurement_map=measurement_map)


def platform_setup(transforms) -> SetupRuntime:
    """The setup of ``transforms``: a :class:`~marths.blocks.SetupRuntime` as it is, else the platform setup around
    the :class:`~marths.platform.transforms.CartesianTransforms` (same object, same arrays)."""
    from ..setup.platform import PlatformSetup

    return transforms if isinstance(transforms, SetupRuntime) else PlatformSetup.around(transforms)


def open_loop(U, dofs=None) -> tuple[PrescribedMotion, NoCompensation]:
    """(substructure, compensator) of an open-loop test: the prescribed motion of the targets ``U`` (n, n_dof; mm
    and rad) and no compensation (u = r), both in ``dofs`` (default the platform's six Cartesian DOFs)."""
    from ..control.compensators import NoCompensation
    from ..substructure.prescribed import PrescribedMotion

    return PrescribedMotion(U, dofs=dofs), NoCompensation(dofs=dofs)


def with_controller(blocks: Blocks, controller, mode: str = "ff+fb") -> Blocks:
    """``blocks`` with the compensator of a controller file of ``marths design`` (a path, or ``(coef, (A, B, C),
    meta)`` as :func:`marths.store.controller.load_controller` returns it) in ``mode`` ("none", "ff" or "ff+fb");
    a :class:`~marths.errors.ConfigError` when the controller was designed for another step than the loop's
    ``[loop] dt`` (s)."""
    from ..control.compensators import controller_compensator

    comp = controller_compensator(controller, mode, blocks.config["loop"]["dt"])
    source = str(controller) if isinstance(controller, (str, Path)) else "given"
    return blocks.replace(compensator=comp, design_info={"mode": mode, "controller": source})


# ------------------------------------------------------------------------------------------------- exact models
def exact_cartesian_plant(plant, platform: Platform, dt: float, cfg: dict):
    """The exact discrete Cartesian plant (5.75) at the loop step ``dt`` (s) of ``plant`` when it is an identified
    virtual LBCB without rig errors or calibration (``cfg``'s ``[platform] calibration`` empty), else None."""
    from ..control import design
    from ..plant import VirtualLBCB

    if type(plant) is not VirtualLBCB or cfg["platform"]["calibration"]:
        return None
    J = platform.actuators.jacobian(np.zeros(6))
    return design.cartesian_plant(plant.actuator_models, J, dt)


def identified_cartesian_model(dt: float):
    """The exact discrete Cartesian model (5.75) at ``dt`` (s) of the identified actuator models (5.115)-(5.120) on
    the small LBCB at home."""
    from ..control import design
    from ..plant import load_actuator_models
    from ..platform import load_preset

    J = load_preset().actuators.jacobian(np.zeros(6))
    return design.cartesian_plant(load_actuator_models(), J, dt)
