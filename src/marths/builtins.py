"""marths' own blocks, registered in :mod:`marths.registry` under the names the configuration uses.

Every factory has the registry's signature ``factory(options, ctx)`` (integrators: ``cls(model, dt, **params)``), so
the built-ins are selected, validated and listed exactly like a plug-in. Heavy imports happen inside the factories.
"""

from __future__ import annotations


from .errors import ConfigError
from .plant.design_model import design_model
from .plant.lbcb import build_plant, physical_keys, rig_errors
from .registry import register


# ------------------------------------------------------------------------------------------------------------ plants
def _platform_of(ctx, what: str):
    platform = getattr(ctx.setup, "platform", None)
    if platform is None:
        raise ConfigError(f"plant.model = '{what}' is a virtual LBCB: it needs a platform setup (setup.kind = "
                          f"'platform'), not setup.kind = '{getattr(ctx.setup, 'kind', '?')}'")
    return platform


def _lbcb_plant(ctx, model: str):
    cfg = ctx.config
    platform = _platform_of(ctx, model)
    errors = rig_errors(cfg, getattr(ctx.setup, "calibration_meta", None))
    if errors is not None:
        ctx.info["rig_errors"] = {"joint_mm": errors.joint_mm, "sensor_gain": errors.sensor_gain,
                                  "seed": errors.seed}
    physical = None
    if model == "physical":
        from .config import options

        physical = options(cfg, "plant", "physical")
    return build_plant(cfg, platform, errors, physical)


def identified_plant(options, ctx):
    """The virtual LBCB: identified actuator transfer functions (5.115)-(5.120), rigid platform, rod specimen."""
    return _lbcb_plant(ctx, "identified")


def physical_plant(options, ctx):
    """The physics-based virtual LBCB (servo-valves, oil columns, inner loops, supply; docs/plant.md)."""
    return _lbcb_plant(ctx, "physical")


def lti_plant(options, ctx):
    from .plant.lti import lti_plant_factory

    return lti_plant_factory(options, ctx)


def network_plant(options, ctx):
    """The network plant: the plant runs on a target (``marths target``, a lab's real-time box) over UDP."""
    from .net.udp import network_plant_factory

    return network_plant_factory(options, ctx)


def visa_daq_plant(options, ctx):
    """A Keysight 34970A/DAQ970A-family DAQ over VISA (pyvisa): D/A commands, scanned LVDTs and load cells."""
    from .plant.drivers.visa_daq import visa_daq_factory

    return visa_daq_factory(options, ctx)


# ----------------------------------------------------------------------------------------------------- substructures
def structure_factory(options, ctx):
    from .procedures.structures import hybrid_substructure

    return hybrid_substructure(ctx.config, ctx.dt, ctx.setup, ctx.ground)


# ------------------------------------------------------------------------------------------------------- compensators
def no_compensation(options, ctx):
    from .control.compensators import NoCompensation

    return NoCompensation(dofs=ctx.setup.dofs, dt=ctx.dt), {}


def _model_based(mode: str):
    def factory(options, ctx):
        from .control.model_based import model_based_compensator

        return model_based_compensator(mode, ctx, design_model)

    factory.__module__ = __name__
    return factory


def lti_compensator(options, ctx):
    from .control.lti import lti_compensator_factory

    return lti_compensator_factory(options, ctx)


# ---------------------------------------------------------------------------------------------------- registration
def _register_all():
    from .control.lti import LTI_COMPENSATOR_KEYS
    from .plant.lti import LTI_PLANT_KEYS
    from .setup.build import SETUP_KINDS
    from .substructure.integrators import INTEGRATORS

    for kind, (factory, keys, doc) in SETUP_KINDS.items():
        register("setup", kind, factory, keys=keys, doc=doc)
    register("plant", "identified", identified_plant, doc=identified_plant.__doc__.split("\n")[0])
    register("plant", "physical", physical_plant, keys=physical_keys(), doc=physical_plant.__doc__.split("\n")[0])
    register("plant", "lti", lti_plant, keys=LTI_PLANT_KEYS,
             doc="any SISO/MIMO LTI model of command -> displacement with a specimen and control-structure interaction")
    from .net.udp import NETWORK_KEYS

    register("plant", "network", network_plant, keys=NETWORK_KEYS,
             doc="a plant served in another process or on a lab's real-time box over UDP ('marths target'; "
                 "docs/network.md)")
    from .plant.drivers.visa_daq import VISA_DAQ_KEYS

    register("plant", "visa-daq", visa_daq_plant, keys=VISA_DAQ_KEYS,
             doc="a Keysight 34970A/DAQ970A-family SCPI DAQ over VISA: not real-time, a pseudo-dynamic test "
                 "(docs/hardware.md)")
    for name, doc in (("sdof", "the Chapter 7 SDOF (7.5)-(7.21)"),
                      ("shear-building", "n-story shear building, linear, bilinear or Bouc-Wen stories"),
                      ("matrices", "M, K (C) from a file or from the configuration"),
                      ("opensees", "the shear building built and stepped in OpenSees (openseespy)")):
        register("substructure", name, structure_factory, doc=doc)
    register("compensator", "none", no_compensation, doc="u = r (Tables 7.2/7.3, no compensation)")
    register("compensator", "ff", _model_based("ff"), doc="inverse-based MIMO feedforward (6.7)-(6.16)")
    register("compensator", "ff+fb", _model_based("ff+fb"), doc="feedforward plus LQG feedback (6.19)-(6.50)")
    register("compensator", "lti", lti_compensator, keys=LTI_COMPENSATOR_KEYS,
             doc="any LTI system u = T r + E (P r - y): transfer functions or state space, e.g. PI + phase lead")
    from .control.delay import register_all as _register_delay
    _register_delay(register)
    from .control.adaptive import register_all as _register_adaptive
    _register_adaptive(register)
    from .control.adaptive_mimo import ADAPTIVE_FF_KEYS, adaptive_ff_factory

    register("compensator", "adaptive-ff", adaptive_ff_factory, keys=ADAPTIVE_FF_KEYS,
             doc="the MIMO feedforward (6.7)-(6.8) learned online by recursive least squares from its initial design "
                 "(thesis 8.2.3)")
    from .control.robust import HINF_KEYS, ff_hinf_factory

    register("compensator", "ff+hinf", ff_hinf_factory, keys=HINF_KEYS,
             doc="feedforward plus H-infinity mixed-sensitivity feedback (hinfsyn's SLICOT SB10AD) on the plant model")
    for name, cls in INTEGRATORS.items():
        register("integrator", name, cls, doc=cls.describe)


_register_all()
