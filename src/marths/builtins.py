"""marths' own blocks, registered in :mod:`marths.registry` under the names the configuration uses.

Every factory has the registry's signature ``factory(options, ctx)`` (integrators: ``cls(model, dt, **params)``), so
the built-ins are selected, validated and listed exactly like a plug-in. Heavy imports happen inside the factories.
"""

from __future__ import annotations


from .errors import ConfigError
from .registry import register


# ------------------------------------------------------------------------------------------------------------ plants
def rig_errors(cfg: dict, calibration_meta: dict | None):
    """Geometric errors of the virtual rig: the [plant] keys, else those recorded in the calibration file, else none."""
    from .platform.calibration import GeometricErrors

    pl = cfg["plant"]
    rec = (calibration_meta or {}).get("errors", {})
    joint = pl["joint_error_mm"] if pl["joint_error_mm"] is not None else rec.get("joint_mm", 0.0)
    gain = pl["sensor_gain_error"] if pl["sensor_gain_error"] is not None else rec.get("sensor_gain", 0.0)
    seed = pl["error_seed"] if pl["error_seed"] is not None else rec.get("seed", 1)
    if joint == 0 and gain == 0:
        return None
    return GeometricErrors(float(joint), float(gain), int(seed))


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
    return build_plant(cfg, platform, errors)


def build_plant(cfg: dict, platform, errors=None):
    """The virtual LBCB of ``cfg["plant"]["model"]`` (identified or physical) with the rod specimen and noise of the
    configuration, on the true geometry of a rig with ``errors`` (:class:`~marths.platform.calibration.GeometricErrors`)
    when given."""
    from .plant import NoiseLevels, SensorGainPlant, VirtualLBCB, load_actuator_models, rod_cartesian_stiffness

    model = cfg["plant"]["model"]
    gains = None
    if errors is not None:
        from .platform.calibration import perturb_platform

        platform, gains = perturb_platform(platform, errors)
    sp = cfg["specimen"]
    K = rod_cartesian_stiffness(sp["diameter_mm"], sp["length_mm"], sp["E_kN_mm2"], sp["nu"], sp["k_ux_ux"],
                                sp["k_ux_ry"], sp["k_ry_ry"])
    nz = cfg["noise"]
    noise = NoiseLevels(nz["lvdt_mm"], nz["sensor_mm"], nz["load_cell_kN"])
    if model == "physical":
        plant = _physical_plant(cfg, platform, K, noise)
    else:
        if sp["model"] == "steel-column":
            raise ConfigError("specimen.model = 'steel-column' needs plant.model = 'physical'")
        plant = VirtualLBCB(platform, load_actuator_models(), K, cfg["loop"]["dt"], noise, cfg["loop"]["seed"])
    return plant if gains is None else SensorGainPlant(plant, gains)


def physical_keys() -> dict:
    """The option table ``[plant.physical]``: the physical plant's own parameters (plant/hydraulics.py,
    plant/physical.py), each defaulting to the plant's value, so that a test or a campaign can vary the valve, the
    oil, the friction, the supply and the platform like any configuration key. ``valve_<name>`` and ``supply_<name>``
    are the valve's and the supply's parameters, ``actuator_<name>`` the same change on every actuator,
    ``platform_<name>`` the platform's; the per-actuator fitted inner-loop gains and delays are scaled by
    ``kp_scale`` and ``drive_delay_scale``."""
    import dataclasses

    from .config import INF, Key
    from .plant.hydraulics import ActuatorParams, SupplyParams, ValveParams
    from .plant.physical import PlatformParams

    keys = {}
    skip = {"name", "stroke_mm", "kp_per_mm", "drive_delay_s", "dynamic", "set_pressure_psi", "return_pressure_psi"}
    for prefix, cls, what in (("valve", ValveParams, "servo valve"), ("actuator", ActuatorParams, "every actuator"),
                              ("supply", SupplyParams, "hydraulic supply"),
                              ("platform", PlatformParams, "loading platform")):
        for f in dataclasses.fields(cls):
            if f.name in skip or f.type not in ("float", float):
                continue
            lo = None if f.name in ("polytropic",) else 0.0
            keys[f"{prefix}_{f.name}"] = Key("float", float(f.default), f"physical plant, {what}: {f.name} (the "
                                             f"default is the plant's, plant/hydraulics.py, plant/physical.py)",
                                             0.0 if lo is not None else None, INF)
    keys["kp_scale"] = Key("float", 1.0, "physical plant: factor on every actuator's fitted inner-loop gain "
                           "kp_per_mm", 0.0, INF, lo_open=True)
    keys["drive_delay_scale"] = Key("float", 1.0, "physical plant: factor on every actuator's fitted drive delay",
                                    0.0, INF)
    return keys


def physical_params(params, options: dict):
    """``params`` (:class:`~marths.plant.physical.PhysicalParams`) with the ``[plant.physical]`` options applied
    (only those that differ from the default, so an empty table is the plant as fitted)."""
    from dataclasses import replace

    if not options:
        return params
    defaults = physical_keys()
    changed = {k: v for k, v in options.items() if k in defaults and v != defaults[k].default}
    if not changed:
        return params
    groups: dict = {"valve": {}, "actuator": {}, "supply": {}, "platform": {}}
    for k, v in changed.items():
        if k in ("kp_scale", "drive_delay_scale"):
            continue
        prefix, name = k.split("_", 1)
        groups[prefix][name] = float(v)
    hyd = params.hydraulics
    acts = []
    for a in hyd.actuators:
        kw = dict(groups["actuator"])
        kw["kp_per_mm"] = a.kp_per_mm * float(options.get("kp_scale", 1.0))
        kw["drive_delay_s"] = a.drive_delay_s * float(options.get("drive_delay_scale", 1.0))
        acts.append(replace(a, **kw))
    hyd = replace(hyd, actuators=tuple(acts), valve=replace(hyd.valve, **groups["valve"]),
                  supply=replace(hyd.supply, **groups["supply"]))
    return replace(params, hydraulics=hyd, platform=replace(params.platform, **groups["platform"]))


def _physical_plant(cfg: dict, platform, K, noise):
    """The physics-based virtual LBCB (plant/physical.py) of the configuration."""
    from dataclasses import replace

    from .config import options

    from .plant.column import ColumnParams
    from .plant.daq import DAQParams
    from .plant.physical import build_physical_plant, default_params, with_supply

    if not platform.name.startswith("small_lbcb"):
        raise ConfigError("plant.model = 'physical' is parameterized for platform.preset = 'small_lbcb' only")
    pl, sp = cfg["plant"], cfg["specimen"]
    p = replace(default_params(platform), substeps=pl["substeps"],
                column=ColumnParams(sp["diameter_mm"], sp["length_mm"], sp["E_kN_mm2"], sp["nu"], sp["k_ux_ux"],
                                    sp["k_ux_ry"], sp["k_ry_ry"], yield_stress_MPa=sp["yield_stress_MPa"]),
                daq=DAQParams(dac_delay_s=pl["dac_delay_s"], adc_delay_s=pl["adc_delay_s"]))
    p = physical_params(p, options(cfg, "plant", "physical"))
    if pl["supply"] == "ideal":
        p = with_supply(p, dynamic=False)
    return build_physical_plant(platform, sp["model"], cfg["loop"]["dt"], noise, cfg["loop"]["seed"], p, stiffness=K)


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
def design_model(plant):
    """The python-control model of the plant in actuator space that a design uses (q -> strokes).

    A plant offers ``design_model()`` (the physical LBCB: the identified transfer functions it was fitted to) or
    its own ``lti()`` (q -> strokes, possibly followed by forces: the first outputs, one per actuator, are used); a
    plant with neither cannot be designed on from its model.
    """
    fn = getattr(plant, "design_model", None)
    if callable(fn):
        return fn()
    fn = getattr(plant, "lti", None)
    if callable(fn):
        sys = fn()
        n = len(plant.actuators)
        return sys[:n, :n] if sys.noutputs > n else sys
    inner = getattr(plant, "inner", None)
    if inner is not None:
        return design_model(inner)
    raise ConfigError(f"the plant ({type(plant).__name__}) offers no model to design on (lti() or design_model()); "
                      "use compensation.mode = 'none', 'lti' or a controller file")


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
