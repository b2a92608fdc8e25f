"""marths' own blocks, registered in :mod:`marths.registry` under the names the configuration uses.

One registration style for every kind, the plug-ins' own: a factory with the registry's signature ``factory(options,
ctx)`` (integrators: ``cls(model, dt, **params)``) plus its declared keys and a one-line description; the record
source ``auto`` and the DAQ model ``converters`` read their section's own keys (``[record] name``, ``[daq]
sensor_lsb``, ...), as the virtual LBCBs read theirs. :func:`ensure_registered` registers the built-ins once, then
calls the plug-ins' entry points; the configuration (:mod:`marths.config`) and the build
(:mod:`marths.assembly.build`) call it before they look a name up, so the registry itself never imports a block.
Heavy imports happen inside the factories.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

from .. import registry
from ..capabilities import SeriesCompliant
from ..errors import ConfigError
from ..plant.daqmodel import DAQ_MODEL
from ..plant.design_model import design_model
from ..plant.lbcb import build_plant, physical_keys, rig_errors


class Builtin(NamedTuple):
    """One built-in block: what :func:`marths.registry.register` is given for it."""

    kind: str
    name: str
    factory: Callable
    keys: dict
    doc: str


# ------------------------------------------------------------------------------------------------------------ plants
def _platform_of(ctx, what: str):
    from ..setup import PlatformSetup

    if not isinstance(ctx.setup, PlatformSetup):
        raise ConfigError(f"plant.model = '{what}' is a virtual LBCB: it needs a platform setup (setup.kind = "
                          f"'platform'), not setup.kind = '{ctx.config['setup']['kind']}'")
    return ctx.setup.platform


def _lbcb_plant(ctx, model: str, physical: dict | None = None):
    cfg = ctx.config
    platform = _platform_of(ctx, model)
    errors = rig_errors(cfg, ctx.setup.calibration_meta)
    if errors is not None:
        ctx.info["rig_errors"] = {"joint_mm": errors.joint_mm, "sensor_gain": errors.sensor_gain,
                                  "seed": errors.seed}
    return build_plant(cfg, platform, errors, physical)


def identified_plant(options, ctx):
    """The virtual LBCB: identified actuator transfer functions (5.115)-(5.120), rigid platform, rod specimen."""
    return _lbcb_plant(ctx, "identified")


def physical_plant(options, ctx):
    """The physics-based virtual LBCB (servo-valves, oil columns, inner loops, supply; docs/plant.md)."""
    return _lbcb_plant(ctx, "physical", options)


def lti_plant(options, ctx):
    from ..plant.lti import lti_plant_factory

    return lti_plant_factory(options, ctx)


def network_plant(options, ctx):
    """The network plant: the plant runs on a target (``marths target``, a lab's real-time box) over UDP; the model
    a compensator designs on is that of the registered plant the target serves, built here (never stepped)."""
    import copy

    from ..net.udp import NetworkPlant
    from ..registry import BuildContext

    design = options["design"]

    def build_design_plant(name):
        which = name if design == "auto" else design
        if which == "network" or which not in registry.names("plant"):
            raise ConfigError(f"the network target serves plant '{which}', which is not registered here: set "
                              "[plant.network] design = '<registered plant>', or use compensation.mode = "
                              "'none', 'lti' or a controller file")
        cfg = copy.deepcopy(ctx.config)
        cfg["plant"]["model"] = which
        sub = BuildContext(cfg, ctx.dt, setup=ctx.setup, ground=ctx.ground)
        return make("plant", cfg, sub)

    lp = ctx.config["loop"]
    paced = bool(lp["pace"] or lp["realtime"])
    lockstep = options["wait"] == "lockstep" or (options["wait"] == "auto" and not paced)
    return NetworkPlant(options["target"], options["timeout_ms"], options["stale_limit"],
                        options["hello_timeout_s"], design_source=None if design == "none" else build_design_plant,
                        lockstep=lockstep, reply_timeout_s=options["reply_timeout_s"])


def visa_daq_plant(options, ctx):
    """A Keysight 34970A/DAQ970A-family DAQ over VISA (pyvisa): D/A commands, scanned LVDTs and load cells."""
    from ..plant.drivers.visa_daq import visa_daq_factory

    return visa_daq_factory(options, ctx)


# ------------------------------------------------------------------------------------------------------- compensators
def no_compensation(options, ctx):
    from ..control.compensators import NoCompensation

    return NoCompensation(dofs=ctx.setup.dofs, dt=ctx.dt), {}


def _model_based(mode: str):
    def factory(options, ctx):
        from ..control.model_based import model_based_compensator

        return model_based_compensator(mode, ctx, design_model)

    factory.__module__ = __name__
    factory.__qualname__ = f"model_based[{mode}]"
    return factory


def lti_compensator(options, ctx):
    from ..control.lti import lti_compensator_factory

    return lti_compensator_factory(options, ctx)


# ---------------------------------------------------------------------------------------- record source, DAQ model
def auto_record(options, ctx):
    """A built-in record by name or a PEER .AT2 / one-column file: [record] name, scale, duration, units."""
    from ..records import prepare_components

    rec = ctx.config["record"]
    ag, gms = prepare_components(rec["name"], rec["scale"], ctx.dt, rec["duration"], rec["units"])
    return ag, "+".join(g.name for g in gms)


def converters_daq(options, ctx):
    """The DAQ model of converters, noise and delays around the plant: D/A, A/D, sensor noise of the [daq] keys."""
    from ..plant.daqmodel import DAQ_KEYS, daq_from_options

    cfg = ctx.config
    daq = {k: v for k, v in cfg["daq"].items() if k in DAQ_KEYS}
    return daq_from_options(ctx.plant, daq, cfg["loop"]["seed"])


# ---------------------------------------------------------------------------------------------------- the table
def _first_line(fn) -> str:
    """The first line of a factory's docstring (its one-line description in ``marths config``)."""
    return (fn.__doc__ or "").split("\n")[0]


def compliance_strategy(options, ctx):
    """Added compliance around the displacement compensator; the spring from the plant where it declares one."""
    from ..control.force_strategies import compliance_factory

    series = ctx.plant.series_stiffness if isinstance(ctx.plant, SeriesCompliant) else None
    return compliance_factory(options, ctx, series)


def builtins() -> list[Builtin]:
    """Every built-in block, in the order ``marths config`` lists them."""
    from ..control.adaptive import COMPENSATORS as ADAPTIVE
    from ..control.adaptive_mimo import ADAPTIVE_FF_KEYS, adaptive_ff_factory
    from ..control.delay import COMPENSATORS as DELAY
    from ..control.force_strategies import COMPLIANCE_KEYS, OUTER_LOOP_KEYS, outer_loop_factory
    from ..control.lti import LTI_COMPENSATOR_KEYS
    from ..control.robust import HINF_KEYS, ff_hinf_factory
    from ..net.udp import NETWORK_KEYS
    from ..plant.drivers.visa_daq import VISA_DAQ_KEYS
    from ..plant.lti import LTI_PLANT_KEYS
    from ..setup.build import SETUP_KINDS
    from ..substructure.integrators import INTEGRATORS
    from .structures import SUBSTRUCTURES

    rows = [Builtin("setup", name, f, keys, doc) for name, (f, keys, doc) in SETUP_KINDS.items()]
    rows += [
        Builtin("plant", "identified", identified_plant, {}, _first_line(identified_plant)),
        Builtin("plant", "physical", physical_plant, physical_keys(), _first_line(physical_plant)),
        Builtin("plant", "lti", lti_plant, LTI_PLANT_KEYS, "any SISO/MIMO LTI model of command -> displacement "
                "with a specimen and control-structure interaction"),
        Builtin("plant", "network", network_plant, NETWORK_KEYS, "a plant served in another process or on a lab's "
                "real-time box over UDP ('marths target'; docs/network.md)"),
        Builtin("plant", "visa-daq", visa_daq_plant, VISA_DAQ_KEYS, "a Keysight 34970A/DAQ970A-family SCPI DAQ "
                "over VISA: not real-time, a pseudo-dynamic test (docs/hardware.md)"),
    ]
    rows += [Builtin("substructure", name, f, keys, doc) for name, (f, keys, doc) in SUBSTRUCTURES.items()]
    rows += [
        Builtin("compensator", "none", no_compensation, {}, "u = r (Tables 7.2/7.3, no compensation)"),
        Builtin("compensator", "ff", _model_based("ff"), {}, "inverse-based MIMO feedforward (6.7)-(6.16)"),
        Builtin("compensator", "ff+fb", _model_based("ff+fb"), {}, "feedforward plus LQG feedback (6.19)-(6.50)"),
        Builtin("compensator", "lti", lti_compensator, LTI_COMPENSATOR_KEYS, "any LTI system u = T r + E (P r - y): "
                "transfer functions or state space, e.g. PI + phase lead"),
    ]
    rows += [Builtin("compensator", name, f, keys, doc) for name, (f, keys, doc) in DELAY.items()]
    rows += [Builtin("compensator", name, f, keys, doc) for name, (f, keys, doc) in ADAPTIVE.items()]
    rows += [
        Builtin("compensator", "adaptive-ff", adaptive_ff_factory, ADAPTIVE_FF_KEYS, "the MIMO feedforward "
                "(6.7)-(6.8) learned online by recursive least squares from its initial design (thesis 8.2.3)"),
        Builtin("compensator", "ff+hinf", ff_hinf_factory, HINF_KEYS, "feedforward plus H-infinity "
                "mixed-sensitivity feedback (hinfsyn's SLICOT SB10AD) on the plant model"),
    ]
    rows += [Builtin("integrator", name, cls, {}, cls.describe) for name, cls in INTEGRATORS.items()]
    rows += [
        Builtin("record", "auto", auto_record, {}, "a built-in record by name, or a PEER .AT2 / one-column file "
                "([record] name, scale, duration, units)"),
        Builtin("daq", DAQ_MODEL, converters_daq, {}, "the DAQ model around the plant: D/A and A/D converters, "
                "sensor noise, conversion delays (the [daq] keys)"),
        Builtin("force", "outer-loop", outer_loop_factory, OUTER_LOOP_KEYS, "force error -> displacement "
                "increment through the specimen's Cartesian stiffness, its coupling updated on line (Nakata et al. "
                "2007)"),
        Builtin("force", "compliance", compliance_strategy, COMPLIANCE_KEYS, "the outer loop on a spring in series "
                "with the specimen (added compliance: Shao and Reinhorn 2012, Chae et al. 2018)"),
    ]
    return rows


_REGISTERED = False


def ensure_registered() -> None:
    """Register the built-ins (once; a name a plug-in registered first keeps the plug-in's block), then the
    plug-ins' entry points (group ``marths.plugins``, once)."""
    global _REGISTERED
    if not _REGISTERED:
        _REGISTERED = True
        try:
            for b in builtins():
                if b.name not in registry.names(b.kind):
                    registry.register(b.kind, b.name, b.factory, keys=b.keys, doc=b.doc)
        except BaseException:
            _REGISTERED = False
            raise
    registry.load_plugins_once()


def make(kind: str, cfg: dict, ctx):
    """The block of ``kind`` that the configuration selects, built by its registered factory with its validated
    option table ``[<section>.<name>]`` (defaults filled in)."""
    from ..keys import check_options

    ensure_registered()
    sec, key = registry.SELECTORS[kind]
    name = cfg[sec][key]
    entry = registry.get(kind, name)
    given = cfg[sec].get(name)
    opts = check_options(entry.keys, given if isinstance(given, dict) else {}, f"{sec}.{name}")
    return entry.factory(opts, ctx)
