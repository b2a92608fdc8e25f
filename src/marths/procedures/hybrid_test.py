"""The hybrid test of thesis Chapter 7 as one procedure: build the blocks, design the compensator, run, store, plot."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..config import load_config
from ..control import design
from ..control.compensators import Feedforward, FeedforwardFeedback, NoCompensation
from ..errors import ConfigError
from ..loop import HybridLoop
from ..metrics import tracking_summary
from ..plant import NoiseLevels, SensorGainPlant, VirtualLBCB, load_actuator_models, rod_cartesian_stiffness
from ..platform import load_geometry, load_preset
from ..platform.transforms import CartesianTransforms
from ..records import load_record, prepare_record
from .structures import hybrid_substructure


@dataclass
class Blocks:
    """The blocks of one test, built from a configuration but not yet run."""

    config: dict
    platform: object
    plant: VirtualLBCB
    substructure: object
    compensator: object
    transforms: CartesianTransforms
    ground_accel: np.ndarray
    record_name: str
    design_info: dict = field(default_factory=dict)


@dataclass
class RunResult:
    """What :func:`run` returns: summary, metrics, the recorded arrays and where they were written."""

    summary: dict
    metrics: dict
    data: dict
    output: Path | None
    figures: list[Path]
    aborted: bool
    abort_reason: str
    config: dict
    design: dict

    def __getitem__(self, key):
        return self.summary[key]


def load_platform(cfg: dict):
    """The platform of the configuration: ``platform.geometry`` (a TOML file) if set, else ``platform.preset``."""
    if cfg["platform"]["geometry"]:
        return load_geometry(cfg["platform"]["geometry"])
    return load_preset(cfg["platform"]["preset"])


def rig_errors(cfg: dict, calibration_meta: dict | None):
    """Geometric errors of the virtual rig: the [plant] keys, else those recorded in the calibration file, else none."""
    from ..platform.calibration import GeometricErrors

    pl = cfg["plant"]
    rec = (calibration_meta or {}).get("errors", {})
    joint = pl["joint_error_mm"] if pl["joint_error_mm"] is not None else rec.get("joint_mm", 0.0)
    gain = pl["sensor_gain_error"] if pl["sensor_gain_error"] is not None else rec.get("sensor_gain", 0.0)
    seed = pl["error_seed"] if pl["error_seed"] is not None else rec.get("seed", 1)
    if joint == 0 and gain == 0:
        return None
    return GeometricErrors(float(joint), float(gain), int(seed))


def _physical_plant(cfg: dict, platform, K, noise):
    """The physics-based virtual LBCB (plant/physical.py) of the configuration."""
    from dataclasses import replace

    from ..plant.column import ColumnParams
    from ..plant.daq import DAQParams
    from ..plant.physical import build_physical_plant, default_params, with_supply

    if not platform.name.startswith("small_lbcb"):
        raise ConfigError("plant.model = 'physical' is parameterized for platform.preset = 'small_lbcb' only")
    pl, sp = cfg["plant"], cfg["specimen"]
    p = replace(default_params(platform), substeps=pl["substeps"],
                column=ColumnParams(sp["diameter_mm"], sp["length_mm"], sp["E_kN_mm2"], sp["nu"], sp["k_ux_ux"],
                                    sp["k_ux_ry"], sp["k_ry_ry"], yield_stress_MPa=sp["yield_stress_MPa"]),
                daq=DAQParams(dac_delay_s=pl["dac_delay_s"], adc_delay_s=pl["adc_delay_s"]))
    if pl["supply"] == "ideal":
        p = with_supply(p, dynamic=False)
    return build_physical_plant(platform, sp["model"], cfg["loop"]["dt"], noise, cfg["loop"]["seed"], p, stiffness=K)


def build_plant(cfg: dict, platform, errors=None):
    """The virtual LBCB of the configuration (identified actuators, rod specimen, noise), on the true geometry of a
    rig with ``errors`` (:class:`~marths.platform.calibration.GeometricErrors`) when given."""
    gains = None
    if errors is not None:
        from ..platform.calibration import perturb_platform

        platform, gains = perturb_platform(platform, errors)
    sp = cfg["specimen"]
    K = rod_cartesian_stiffness(sp["diameter_mm"], sp["length_mm"], sp["E_kN_mm2"], sp["nu"], sp["k_ux_ux"],
                                sp["k_ux_ry"], sp["k_ry_ry"])
    nz = cfg["noise"]
    noise = NoiseLevels(nz["lvdt_mm"], nz["sensor_mm"], nz["load_cell_kN"])
    if cfg["plant"]["model"] == "physical":
        plant = _physical_plant(cfg, platform, K, noise)
        return plant if gains is None else SensorGainPlant(plant, gains)
    if sp["model"] == "steel-column":
        raise ConfigError("specimen.model = 'steel-column' needs plant.model = 'physical'")
    plant = VirtualLBCB(platform, load_actuator_models(), K, cfg["loop"]["dt"], noise, cfg["loop"]["seed"])
    return plant if gains is None else SensorGainPlant(plant, gains)


def design_compensator(cfg: dict, platform, dt: float, command_map=None):
    """The compensator of ``compensation.mode`` designed from the plant model, and a dict describing the design.

    With a command calibration the model is the plant behind the command map (G -> G A_cmd): the map already
    corrects the static gains of the actuators, and the feedforward must not correct them a second time. The
    measurement map is not part of the model: it corrects the real rig's sensor errors, which the nominal model does
    not have.
    """
    cm = cfg["compensation"]
    mode = cm["mode"]
    if mode == "none":
        return NoCompensation(), {"mode": mode}
    J = platform.actuators.jacobian(np.zeros(6))
    plant = design.cartesian_plant(load_actuator_models(), J, dt)
    if command_map is not None:
        plant.B = plant.B @ np.asarray(command_map[0])
    ff = design.design_feedforward(plant, cm["ff_band_hz"], cm["ff_n_freq"], cm["condense"], cm["condition_limit"])
    info = {"mode": mode, "ff_condensed": ff.condensed, "ff_condition_max": ff.condition_max,
            "ff_fit_error": ff.fit_error, "ff_coefficients_abcd": ff.coef}
    if mode == "ff":
        return Feedforward(ff.coef, dt), info
    p = design.LQGParameters(cm["kt_f_hz"], cm["kt_zeta"], cm["bw_f_hz"], cm["bw_order"], cm["rho"], cm["u_o_mm"],
                             cm["theta_o_deg"], cm["sigma_u2_mm2"], cm["sigma_theta2_deg2"], cm["q"])
    lqg = design.design_lqg(plant, p, ff.keep)
    c = lqg.controller
    f_s = np.array([1.0, 5.0, 10.0, 20.0])
    S = np.abs(design.output_sensitivity(plant, c, f_s)[:, 0, 0])
    info.update({"lqg_states": c.n_states, "lqg_closed_loop_spectral_radius": lqg.spectral_radius,
                 "lqg_sensitivity_ux_hz": f_s.tolist(), "lqg_sensitivity_ux_abs": S.tolist(),
                 "lqg_A": c.A, "lqg_B": c.B, "lqg_C": c.C})
    return FeedforwardFeedback(ff.coef, dt, c.A, c.B, c.C), info


def build(config=None, overrides: dict | None = None) -> Blocks:
    """Validate the configuration and build every block of the test."""
    cfg = load_config(config, overrides)
    dt = cfg["loop"]["dt"]
    gm = load_record(cfg["record"]["name"])
    ag = prepare_record(gm, dt, cfg["record"]["scale"], cfg["record"]["duration"])
    platform = load_platform(cfg)
    sub = hybrid_substructure(cfg, dt)
    cmd_map = meas_map = meta = None
    if cfg["platform"]["calibration"]:
        from ..store.calibration import load_calibration

        cmd_map, meas_map, meta = load_calibration(cfg["platform"]["calibration"])
    errors = rig_errors(cfg, meta)
    plant = build_plant(cfg, platform, errors)
    if cfg["compensation"]["controller"]:
        from ..control.compensators import controller_compensator
        from ..store.controller import load_controller

        if cmd_map is not None:
            raise ConfigError("compensation.controller and platform.calibration cannot be combined: the controller "
                              "was identified without the command map")
        path = cfg["compensation"]["controller"]
        ctrl = load_controller(path)
        comp = controller_compensator(ctrl, cfg["compensation"]["mode"], dt)
        info = {"mode": cfg["compensation"]["mode"], "controller": str(path), **ctrl[2].get("summary", {})}
    else:
        comp, info = design_compensator(cfg, platform, dt, cmd_map)
    if errors is not None:
        info["rig_errors"] = {"joint_mm": errors.joint_mm, "sensor_gain": errors.sensor_gain, "seed": errors.seed}
    tr = CartesianTransforms(platform, cfg["platform"]["jacobian"], cmd_map, meas_map,
                             cfg["platform"]["velocity_limit"], dt)
    return Blocks(cfg, platform, plant, sub, comp, tr, ag, gm.name, info)


def default_stem(cfg: dict, record_name: str) -> str:
    """<record>_<scale>pct_<mode>, e.g. elcentro_1940_ns_10pct_ff+fb -> file-system-safe."""
    pct = f"{100 * cfg['record']['scale']:g}".replace(".", "p")
    stem = f"{record_name}_{pct}pct_{cfg['compensation']['mode']}"
    return re.sub(r"[^A-Za-z0-9_.-]", "_", stem.replace("+", "_"))


def _plant_info(plant) -> dict:
    """What a physics-based plant knows about the run beyond the recorded channels."""
    out = {"model": type(plant).__name__}
    for name in ("column_peak_z", "specimen_work", "min_supply_pressure", "valve_saturation"):
        v = getattr(plant, name, None)
        if v is not None:
            out[name] = np.asarray(v).tolist()
    return out


def run(config=None, overrides: dict | None = None, progress=None, write: bool = True) -> RunResult:
    """Run one hybrid test (default: the Chapter 7 test, El Centro at 10 %, ff+fb, virtual LBCB).

    Parameters
    ----------
    config : path of a TOML file, a dict of sections, or None for the defaults
    overrides : sections of keys applied on top (what the command-line flags set)
    progress : callable(k, n) called during the run
    write : write the HDF5 record and the figures into ``output.dir``

    Returns a :class:`RunResult`; ``result.summary`` is the JSON object of ``marths run --json``.
    """
    blocks = build(config, overrides)
    cfg = blocks.config
    dt = cfg["loop"]["dt"]
    limits = blocks.platform.actuators.stroke_range
    loop = HybridLoop(blocks.substructure, blocks.compensator, blocks.transforms, blocks.plant, blocks.ground_accel,
                      dt, limits, pace=cfg["loop"]["pace"], progress=progress)
    res = loop.run()
    data = res.data
    if res.steps > 1 and np.ptp(data["target"][:, 0]) > 0:
        metrics = tracking_summary(data["measured"], data["target"], 0)
    else:
        metrics = {}
    timing = res.timing(dt)
    output, figures = None, []
    stem = cfg["output"]["name"] or default_stem(cfg, blocks.record_name)
    if write:
        from ..report import plot_ssp, plot_time_history
        from ..store import write_run

        out_dir = Path(cfg["output"]["dir"])
        info = {"timing": timing, "aborted": res.aborted, "abort_reason": res.abort_reason, "steps": res.steps,
                "record": blocks.record_name, "design": blocks.design_info,
                "fk_failures": getattr(blocks.plant, "fk_failures", 0), "marths_version": __version__,
                "plant": _plant_info(blocks.plant)}
        output = write_run(out_dir / f"{stem}.h5", data, cfg, metrics, info)
        if cfg["output"]["figures"] and res.steps > 1:
            label = f"{blocks.record_name}, {100 * cfg['record']['scale']:g} %, {cfg['compensation']['mode']}"
            figures = [plot_ssp(data, out_dir / f"{stem}_ssp.png", f"SSP: {label}"),
                       plot_time_history(data, out_dir / f"{stem}_ux.png", f"u_x: {label}")]
    summary = {
        "record": blocks.record_name,
        "scale": cfg["record"]["scale"],
        "compensation": cfg["compensation"]["mode"],
        "dt": dt,
        "steps": res.steps,
        "metrics": {k: metrics[k] for k in ("ux", "crosstalk_peak") if k in metrics},
        "timing": {k: timing[k] for k in ("step_us_median", "step_us_p99", "realtime_factor")},
        "output": str(output) if output is not None else None,
    }
    if res.aborted:
        summary["aborted"] = res.abort_reason
    design_info = {k: v for k, v in blocks.design_info.items() if not isinstance(v, np.ndarray)}
    return RunResult(summary, metrics, data, output, figures, res.aborted, res.abort_reason, cfg, design_info)
