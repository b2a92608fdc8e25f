"""Build a test: a validated configuration -> the blocks of the test, every one through the registry.

:func:`build` (= ``marths.build``) validates the configuration and builds, in order, the ground motion (the record
source of ``[record] source``), the setup, the plant (behind the DAQ model of ``[daq] model`` and the faults of
``[[faults]]``), the substructure and the compensator, each by the factory registered under the name the
configuration gives, with its validated option table and a :class:`~marths.registry.BuildContext` holding the
blocks built before it. A block given as an object is used as is. :class:`Blocks` is the assembled test, a public
value: build it, replace a block, run it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..blocks import Compensator, Named, Plant, Remote, SetupRuntime, Substructure
from ..config import load_config
from ..control.deformation import DeformationCorrection, deformation_correction
from ..control.force_loop import ForceLoop
from ..control.force_strategies import force_dofs, preload_steps
from ..errors import ConfigError
from ..plant.daqmodel import daq_enabled
from ..registry import BuildContext
from .builtins import make


@dataclass
class Blocks:
    """The blocks of one test, built from a configuration (or given), not yet run."""

    config: dict
    setup: SetupRuntime              # what check_assembly requires (a built-in setup is a whole Setup)
    plant: Plant
    substructure: Substructure
    compensator: Compensator
    ground_accel: np.ndarray          # (samples, components) in the substructure's units
    record_name: str
    design_info: dict = field(default_factory=dict)

    @property
    def transforms(self):
        """The setup (its name when the platform was the only setup)."""
        return self.setup

    @property
    def platform(self):
        """The platform geometry of a platform setup (None for other setups)."""
        from ..setup.platform import PlatformSetup

        return self.setup.platform if isinstance(self.setup, PlatformSetup) else None

    def replace(self, **changes) -> "Blocks":
        """A copy with some blocks replaced: ``blocks.replace(compensator=MyCompensator(blocks.setup.dofs))``."""
        return dataclasses.replace(self, **changes)


def make_plant(cfg: dict, ctx: BuildContext):
    """The plant of ``[plant] model`` (``ctx.setup`` built), behind the DAQ model of ``[daq]`` and the faults of
    ``[[faults]]``. A remote plant (``remote = True``: the network plant) is not wrapped here: its DAQ model and
    faults are applied where it runs (``marths target`` builds them with this same function)."""
    plant = make("plant", cfg, ctx)
    if isinstance(plant, Remote) and plant.remote:
        return plant
    if daq_enabled(cfg):       # the DAQ model of [daq] model, around the plant (ctx.plant: the inner plant)
        plant = make("daq", cfg, dataclasses.replace(ctx, plant=plant))
    if cfg["faults"]:  # outside the DAQ: a frozen reading stays exactly frozen
        from ..plant.faults import faults_from_config

        plant = faults_from_config(cfg["faults"], plant, cfg["loop"]["dt"])
    return plant


def ground_motion(cfg: dict, ctx: BuildContext, record=None) -> tuple[np.ndarray, str]:
    """(ground acceleration (samples, components), record name) of the record source ``[record] source`` (or
    ``record``, what a source returns, given as is): a source's ``(array, name)``, or a bare array named after the
    source."""
    made = record if record is not None else make("record", cfg, ctx)
    ag, name = made if isinstance(made, tuple) else (made, cfg["record"]["source"])
    if not (isinstance(ag, np.ndarray) and ag.ndim == 2 and 1 <= ag.shape[1] <= 3 and len(ag) > 0):
        what = "the record given" if record is not None else f"record.source = '{cfg['record']['source']}'"
        shape = ag.shape if isinstance(ag, np.ndarray) else ""
        raise ConfigError(f"{what} gave {type(ag).__name__} {shape}, not a ground acceleration (samples, 1 to 3 "
                          "components)")
    return ag, str(name)


def build(config=None, overrides: dict | None = None, *, setup=None, plant=None, substructure=None,
          compensator=None, record=None) -> Blocks:
    """Validate the configuration and build every block of the test; a block given as an object is used as is.
    ``substructure`` may also be a callable ``f(ctx)`` that builds it from the setup and plant built here
    (``ctx.setup``, ``ctx.plant``; ``marths site`` builds its remote client so). ``record``: the ground motion as a
    record source returns it, ``(ground_accel, name)`` or an array, instead of ``[record] source``'s."""
    cfg = load_config(config, overrides)
    dt = cfg["loop"]["dt"]
    ctx = BuildContext(cfg, dt)
    ag, record_name = ground_motion(cfg, ctx, record)
    n_pre = preload_steps(cfg, dt)
    if n_pre:       # force DOFs: still ground while their targets ramp in and hold, then the earthquake
        ag = np.vstack([np.zeros((n_pre, ag.shape[1])), ag])
    from ..substructure.hybrid import ground_signals

    ctx.ground = ground_signals(ag.shape[1], cfg["record"]["units"])
    ctx.setup = setup if setup is not None else make("setup", cfg, ctx)
    ctx.plant = plant if plant is not None else make_plant(cfg, ctx)
    plant = ctx.plant
    if substructure is None:
        substructure = make("substructure", cfg, ctx)
    elif callable(substructure) and not isinstance(substructure, Substructure):   # built from the setup and plant
        substructure = substructure(ctx)
    ctx.substructure = substructure
    info: dict = {}
    mode = cfg["compensation"]["mode"]
    if compensator is None:
        made = make("compensator", cfg, ctx)
        compensator, info = made if isinstance(made, tuple) else (made, {})
    else:  # a user object: name it by what it is, not by the configuration's mode
        mode = (compensator.name if isinstance(compensator, Named) else None) or type(compensator).__name__
    if cfg["compensation"]["deformation"] != "none":    # the load trains' stretch, ahead of the compensator
        iF = force_dofs(cfg, ctx.setup) if cfg["force"]["dofs"] else ()
        compensator = deformation_correction(compensator, cfg, ctx.setup, plant, iF)
        info["deformation"] = cfg["compensation"]["deformation"]
    if cfg["force"]["dofs"]:      # mixed mode: the force DOFs' strategy around the displacement compensator
        ctx.compensator = compensator
        compensator = make("force", cfg, ctx)
        if isinstance(ctx.compensator, DeformationCorrection) and isinstance(compensator, ForceLoop):
            ctx.compensator.follow_forces(compensator.iF, compensator.force_target)
        info["force"] = {"dofs": list(cfg["force"]["dofs"]), "strategy": cfg["force"]["strategy"],
                         "preload_s": n_pre * dt, **ctx.info.pop("force", {})}
    info = {"mode": mode, **ctx.info, **info}
    return Blocks(cfg, ctx.setup, plant, ctx.substructure, compensator, ag, record_name, info)
