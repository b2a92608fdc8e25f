"""The ``marths`` command: parses, calls the library, prints. Errors are one line on stderr and a non-zero exit."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from . import __version__
from .errors import MarthsError

THESIS_TABLE_7_3 = {"none": (27.18, 1.94), "ff": (5.28, 0.41), "ff+fb": (5.31, 0.41)}  # El Centro 10 %, Table 7.3
THESIS_TABLE_7_2 = {"none": (27.13, 2.49), "ff": (5.25, 1.00), "ff+fb": (5.23, 1.01)}  # El Centro 3 %, Table 7.2
STRATEGY = {"none": "No compensation", "ff": "Feedforward", "ff+fb": "Feedforward-Feedback"}


class _Progress:
    """A one-line progress bar on stderr (only when stderr is a terminal, or once at the end otherwise)."""

    def __init__(self, dt: float, enabled: bool = True):
        self.dt = dt
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self._last = 0.0

    def __call__(self, k: int, n: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        done = k >= n
        if not done and (not self.tty or now - self._last < 0.2):
            return
        self._last = now
        frac = k / n if n else 1.0
        bar = "#" * int(30 * frac)
        msg = f"\r  running [{bar:<30}] {k * self.dt:7.2f} / {n * self.dt:.2f} s  ({now - self.t0:5.1f} s wall)"
        if self.tty:
            sys.stderr.write(msg + ("\n" if done else ""))
        elif done:
            sys.stderr.write(msg.lstrip("\r") + "\n")
        sys.stderr.flush()


def _overrides(args) -> dict:
    o: dict = {}

    def put(sec, key, val):
        if val is not None:
            o.setdefault(sec, {})[key] = val

    put("record", "name", getattr(args, "record", None))
    put("record", "scale", getattr(args, "scale", None))
    put("record", "duration", getattr(args, "duration", None))
    put("compensation", "mode", getattr(args, "compensation", None))
    put("loop", "seed", getattr(args, "seed", None))
    put("output", "dir", getattr(args, "output", None))
    if getattr(args, "no_figures", False):
        put("output", "figures", False)
    if getattr(args, "pace", False):
        put("loop", "pace", True)
    put("plant", "model", getattr(args, "plant", None))
    put("specimen", "model", getattr(args, "specimen", None))
    put("structure", "integrator", getattr(args, "integrator", None))
    put("compensation", "controller", getattr(args, "controller", None))
    return o


def _fmt(x: float, spec: str = ".2f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def _thesis_reference(summary: dict, config: dict, table=None):
    """Table 7.2/7.3 of the thesis when the run is that scenario (platform setup, El Centro at 3 or 10 %)."""
    if (summary.get("setup", {}).get("kind", "platform") != "platform" or summary["record"] != "elcentro_1940_ns"
            or config["record"]["duration"] is not None):
        return None
    scale = summary["scale"]
    if isinstance(scale, list):
        return None
    if abs(scale - 0.10) < 1e-12:
        return ("Table 7.3", THESIS_TABLE_7_3 if table is None else table[0])
    if abs(scale - 0.03) < 1e-12:
        return ("Table 7.2", THESIS_TABLE_7_2 if table is None else table[1])
    return None


def _scale_text(scale) -> str:
    return " + ".join(f"{100 * x:g} %" for x in scale) if isinstance(scale, list) else f"{100 * scale:g} %"


def _dof_unit(dofs, name: str) -> str:
    u = dofs.unit(name)
    return "deg" if u == "rad" else u


def _print_table(result) -> None:
    s = result.summary
    mode = s["compensation"]
    m = s["metrics"]
    dofs = result.blocks.setup.dofs if result.blocks is not None else None
    active = [k for k in m if k != "crosstalk_peak"]
    print()
    print(f"Tracking of {', '.join(active) or 'no moving DOF'}: {s['record']} at {_scale_text(s['scale'])} of PGA, "
          f"{s['setup']['kind']} setup, {result.config['plant']['model']} plant, dt = {1000 * s['dt']:g} ms, "
          f"{s['steps']} steps")
    ref = _thesis_reference(s, result.config)
    head = f"  {'DOF':<8} {'Control strategy':<22} {'NPAE [%]':>9} {'NRMSE [%]':>10}"
    if ref:
        head += f"   thesis {ref[0]}: NPAE / NRMSE [%]"
    print(head)
    for d in active:
        line = (f"  {d:<8} {STRATEGY.get(mode, mode):<22} {_fmt(m[d]['npae_pct']):>9} "
                f"{_fmt(m[d]['nrmse_pct']):>10}")
        if ref and mode in ref[1]:
            line += f"   {ref[1][mode][0]:.2f} / {ref[1][mode][1]:.2f}"
        print(line)
    ct = m.get("crosstalk_peak", {})
    if ct:
        print("  cross-talk (peak |y - r|): " + ", ".join(f"{k.rsplit('_', 1)[0]} {v:.4g} {k.rsplit('_', 1)[1]}"
                                                          for k, v in ct.items()))
    rms = result.metrics.get("rms_error", {})
    if rms:
        print("  RMS tracking error: " + ", ".join(f"{k.rsplit('_', 1)[0]} {v:.4g} {k.rsplit('_', 1)[1]}"
                                                   for k, v in rms.items()))
    t = s["timing"]
    print(f"  loop step: median {_fmt(t['step_us_median'], '.1f')} us, p99 {_fmt(t['step_us_p99'], '.1f')} us, "
          f"real-time factor {_fmt(t['realtime_factor'], '.1f')}")
    if result.aborted:
        print(f"  ABORTED: {result.abort_reason} (the record keeps the {s['steps']} samples taken)")
    if s["output"]:
        print(f"  record: {s['output']}")
    for f in result.figures:
        print(f"  figure: {f}")


def _banner(cfg: dict, mode: str | None = None) -> str:
    rec = cfg["record"]
    names = rec["name"] if isinstance(rec["name"], str) else " + ".join(rec["name"])
    return (f"marths {__version__}: {names} at {_scale_text(rec['scale'])} of PGA, compensation "
            f"{mode or cfg['compensation']['mode']}, {cfg['setup']['kind']} setup, {cfg['plant']['model']} plant\n")


def cmd_run(args) -> int:
    from .config import load_config
    from .procedures.hybrid_test import run

    cfg = load_config(args.config, _overrides(args))
    progress = _Progress(cfg["loop"]["dt"], enabled=not args.quiet)
    if not args.quiet:
        sys.stderr.write(_banner(cfg))
    result = run(cfg, progress=progress)
    if args.json:
        sys.stdout.write(json.dumps(result.summary) + "\n")
    else:
        _print_table(result)
    return 2 if result.aborted else 0


def cmd_compare(args) -> int:
    """Run the three compensation modes of Tables 7.2/7.3 on the same scenario and print the table."""
    from pathlib import Path

    from .config import load_config
    from .procedures.hybrid_test import default_stem, run
    from .report import plot_ssp_comparison

    base = _overrides(args)
    results = {}
    for mode in ("none", "ff", "ff+fb"):
        o = {sec: dict(v) for sec, v in base.items()}
        o.setdefault("compensation", {})["mode"] = mode
        cfg = load_config(args.config, o)
        if not args.quiet:
            sys.stderr.write(_banner(cfg, mode))
        results[mode] = run(cfg, progress=_Progress(cfg["loop"]["dt"], enabled=not args.quiet))
    first = results["none"]
    active = [k for k in first.summary["metrics"] if k != "crosstalk_peak"]
    dof = active[0] if active else first.blocks.setup.dofs.names[0]
    dofs = first.blocks.setup.dofs
    fig = None
    if first.config["output"]["figures"] and all(r.summary["steps"] > 1 for r in results.values()):
        stem = default_stem(first.config, first.summary["record"]).replace("_none", "", 1)
        fig = plot_ssp_comparison({STRATEGY[m]: r.data for m, r in results.items()},
                                  Path(first.config["output"]["dir"]) / f"{stem}_ssp_compare.png",
                                  f"{first.summary['record']}, {_scale_text(first.summary['scale'])} of PGA", dof,
                                  dofs)
    if args.json:
        out = {m: r.summary for m, r in results.items()}
        out["figure"] = str(fig) if fig else None
        sys.stdout.write(json.dumps(out) + "\n")
        return 2 if any(r.aborted for r in results.values()) else 0
    s = first.summary
    ref = _thesis_reference(s, first.config, (THESIS_TABLE_7_3, THESIS_TABLE_7_2))
    print()
    pm = first.config["plant"]["model"]
    print(f"Error indices for {dof} reference tracking, {s['record']} at {_scale_text(s['scale'])} of PGA "
          f"({s['setup']['kind']} setup, {pm} plant, {first.config['specimen']['model']} specimen)")
    head = f"  {'Control strategy':<22} {'NPAE [%]':>9} {'NRMSE [%]':>10}  {'max cross-talk':>22}"
    if ref:
        head += f"   thesis {ref[0]} NPAE / NRMSE"
    print(head)
    for mode, r in results.items():
        m = r.summary["metrics"]
        if dof not in m:
            print(f"  {STRATEGY[mode]:<22} aborted: {r.abort_reason}")
            continue
        ct = m["crosstalk_peak"]
        by_unit: dict = {}
        for k, v in ct.items():
            u = k.rsplit("_", 1)[1]
            by_unit[u] = max(by_unit.get(u, 0.0), v)
        cross = " ".join(f"{v:8.4g} {u}" for u, v in by_unit.items()) or "-"
        line = (f"  {STRATEGY[mode]:<22} {m[dof]['npae_pct']:9.2f} {m[dof]['nrmse_pct']:10.2f}  {cross:>22}")
        if ref:
            line += f"   {ref[1][mode][0]:.2f} / {ref[1][mode][1]:.2f}"
        if r.aborted:
            line += f"  (ABORTED: {r.abort_reason})"
        print(line)
    for r in results.values():
        if r.output:
            print(f"  record: {r.output}")
    if fig:
        print(f"  figure: {fig}")
    return 2 if any(r.aborted for r in results.values()) else 0


def _platform_from_args(args):
    from .platform import load_geometry, load_preset

    if getattr(args, "geometry", None):
        return load_geometry(args.geometry)
    return load_preset(args.preset or "small_lbcb")


def _parse_pose(text: str):
    import numpy as np

    parts = [p for p in text.replace(" ", "").split(",") if p != ""]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise MarthsError(f"--pose '{text}': six numbers ux,uy,uz,rx,ry,rz are needed (mm and degrees)") from None
    if len(vals) != 6 or not all(math.isfinite(v) for v in vals):
        raise MarthsError(f"--pose '{text}': six finite numbers ux,uy,uz,rx,ry,rz are needed (mm and degrees)")
    u = np.array(vals)
    u[3:] = np.radians(u[3:])
    return u


def cmd_kinematics(args) -> int:
    """Strokes, Jacobian (rotation columns in mm/deg, as Figure 4.4) and condition number at a pose."""
    import numpy as np

    platform = _platform_from_args(args)
    if args.control_point:
        c = _parse_pose(args.control_point + ",0,0,0")[:3] if args.control_point.count(",") == 2 else None
        if c is None:
            raise MarthsError(f"--control-point '{args.control_point}': three numbers dx,dy,dz in mm are needed")
        platform = platform.with_control_point(c)
    js = platform.actuators if args.joints == "actuators" else platform.sensors
    u = _parse_pose(args.pose)
    strokes = js.strokes(u)
    J = js.jacobian(u)
    J[:, 3:] *= np.pi / 180.0
    cond = float(np.linalg.cond(J))
    out_of_range = [n for n, q, (lo, hi) in zip(js.names, strokes, js.stroke_range) if not lo <= q <= hi]
    if args.json:
        d = {"strokes_mm": strokes.tolist(), "jacobian": J.tolist(), "condition_number": cond}
        sys.stdout.write(json.dumps(d) + "\n")
        return 0
    ud = np.concatenate([u[:3], np.degrees(u[3:])])
    print(f"{platform.name}, {args.joints} at pose ux, uy, uz = {ud[0]:g}, {ud[1]:g}, {ud[2]:g} mm; "
          f"rx, ry, rz = {ud[3]:g}, {ud[4]:g}, {ud[5]:g} deg")
    print(f"  {'joint':<6} {'stroke mm':>10}   Jacobian: {'UX':>7} {'UY':>7} {'UZ':>7} {'RX':>7} {'RY':>7} {'RZ':>7}")
    for name, q, row in zip(js.names, strokes, J):
        print(f"  {name:<6} {q:10.4f}             " + " ".join(f"{v:7.3f}" for v in row))
    print("  (UX..UZ in mm/mm, RX..RZ in mm/deg)")
    print(f"  condition number {cond:.3f}")
    if out_of_range:
        print(f"  outside the stroke range: {', '.join(out_of_range)}")
    return 0


def cmd_calibrate(args) -> int:
    """Calibrate the command and the external sensors of the virtual LBCB (thesis Section 4.4)."""
    from pathlib import Path

    from .platform.calibration import GeometricErrors
    from .procedures.calibration import run_calibration

    errors = GeometricErrors(args.joint_error, args.gain_error, args.error_seed)
    preset = args.preset or "small_lbcb"
    output = Path(args.output) if args.output else Path("marths_output") / f"calibration_{preset}.json"
    if not args.quiet:
        sys.stderr.write(f"marths {__version__}: calibrating the virtual {preset} (joint errors {errors.joint_mm:g} mm, "
                         f"sensor gain errors {100 * errors.sensor_gain:g} %, rig seed {errors.seed})\n")
    res = run_calibration(preset, errors, seed=args.seed, output=output,
                          progress=_Progress(1e-3, enabled=not args.quiet))
    s = res.summary
    if args.json:
        sys.stdout.write(json.dumps({k: s[k] for k in ("command_error", "measurement_error", "output")}) + "\n")
        return 0
    b = s["before"]
    print()
    print(f"Calibration of the virtual {preset} (ramp-hold, two cycles per DOF; max |error| over the holds)")
    print(f"  {'':<22} {'before':>18} {'after':>18}   thesis after (Figs 4.6-4.7)")
    for key, label, lim in (("command_error", "command", (0.25, 0.05)), ("measurement_error", "measurement", (0.2, 0.03))):
        print(f"  {label + ' translation':<22} {b[key]['translation_mm']:15.3f} mm {s[key]['translation_mm']:15.3f} mm"
              f"   < {lim[0]} mm")
        print(f"  {label + ' rotation':<22} {b[key]['rotation_deg']:14.4f} deg {s[key]['rotation_deg']:14.4f} deg"
              f"   < {lim[1]} deg")
    print(f"  calibration file: {s['output']}  (use it with [platform] calibration = \"{s['output']}\")")
    return 0


def cmd_simulate(args) -> int:
    """The numerical model alone under a record: the reference response a hybrid test is compared against."""
    import numpy as np

    from .config import load_config
    from .procedures.simulate import simulate
    from . import registry
    from .procedures.structures import experimental_matrices, integrator_params, interface_dofs, reference_model
    from .records import prepare_components
    from .substructure.models import partition

    if args.integrator == "list":
        for e in registry.entries("integrator"):
            print(f"  {e.name:<17} {e.doc}" + ("" if e.origin == "built-in" else f"  [{e.origin}]"))
        return 0
    o = _overrides(args)
    st = o.setdefault("structure", {})
    for key, val in (("model", args.structure), ("stories", args.stories), ("integrator", args.integrator),
                     ("rho_inf", args.rho_inf)):
        if val is not None:
            st[key] = val
    if args.dt is not None:
        o.setdefault("loop", {})["dt"] = args.dt
    cfg = load_config(args.config, o)
    dt = cfg["loop"]["dt"]
    rec = cfg["record"]
    ag, _ = prepare_components(rec["name"], rec["scale"], dt, rec["duration"], rec["units"])
    sc = cfg["structure"]
    if sc["model"] == "opensees":
        from .substructure.opensees import OpenSeesShearBuilding

        res = OpenSeesShearBuilding.from_config(cfg, dt, hybrid=False).simulate()
        res["peak_interface_force"] = np.array([sc["k_exp"] * res["peak_displacement"][0]])
        name, dof = res["integrator"], sc["stories"]
    else:
        ref = reference_model(cfg)
        idx = interface_dofs(cfg)
        KE, CE, ME = experimental_matrices(cfg, len(idx))
        part = partition(ref, KE, interface_dofs=idx, c_exp=CE, m_exp=ME)
        params = integrator_params(cfg)
        params.setdefault("k_exp", KE)  # the ideal linear experimental part is exactly K^E
        res = simulate(part, sc["integrator"], ag, dt, record=False, **params)
        name, dof = sc["integrator"], ref.n_dof
    out = {"integrator": name, "dof": int(dof), "peak_displacement": np.asarray(res["peak_displacement"]).tolist(),
           "peak_interface_force": np.asarray(res["peak_interface_force"]).tolist(),
           "step_us_median": float(res["step_us_median"]), "stable": bool(res["stable"])}
    if args.json:
        sys.stdout.write(json.dumps(out) + "\n")
        return 0 if out["stable"] else 2
    names = rec["name"] if isinstance(rec["name"], str) else " + ".join(rec["name"])
    print(f"{sc['model']} ({dof} DOF), {names} at {_scale_text(rec['scale'])} of PGA, {name}, dt = {1000 * dt:g} ms")
    peaks = ", ".join(f"{v:.3f}" for v in out["peak_displacement"][:10])
    more = " ..." if dof > 10 else ""
    print(f"  peak displacement per DOF (mm): {peaks}{more}")
    print(f"  peak interface force (kN): {', '.join(f'{v:.3f}' for v in out['peak_interface_force'])}")
    print(f"  step: median {out['step_us_median']:.1f} us;  {'stable' if out['stable'] else 'UNSTABLE'}")
    return 0 if out["stable"] else 2


def cmd_capacity(args) -> int:
    """Flow demand against the pump and each servo-valve's capacity (thesis 7.24-7.30) from a recorded run."""
    from pathlib import Path

    from .metrics.capacity import capacity_analysis
    from .report.capacity import plot_capacity
    from .store import read_run

    try:   # a missing file, another kind of file: one line from read_run (a MarthsError)
        rec = read_run(args.run)
    except (OSError, KeyError) as exc:
        raise MarthsError(f"run file '{args.run}' cannot be read as a marths record ({exc})") from None
    res = capacity_analysis(rec)
    fig = None
    if not args.no_figure:
        fig = plot_capacity(rec["data"], None, args.figure or str(Path(args.run).with_suffix("")) + "_capacity.png",
                            Path(args.run).stem)
    if args.json:
        sys.stdout.write(json.dumps({k: res[k] for k in ("peak_total_demand_lpm", "pump_capacity_lpm",
                                                          "exceeds_pump", "actuators")}) + "\n")
        return 0
    print(f"Flow demand of {args.run}")
    print(f"  total: peak {res['peak_total_demand_lpm']:.2f} lpm against the pump's {res['pump_capacity_lpm']:.2f} lpm"
          f" -> {'EXCEEDS the pump' if res['exceeds_pump'] else 'within the pump'}")
    print(f"  {'actuator':<9} {'peak demand lpm':>16} {'min capacity lpm':>17} {'saturated':>10}")
    for name, a in res["actuators"].items():
        print(f"  {name:<9} {a['peak_demand_lpm']:16.2f} {a['min_capacity_lpm']:17.2f} "
              f"{100 * a['saturated_fraction']:9.2f}%")
    if fig:
        print(f"  figure: {fig}")
    return 0


def cmd_plant_check(args) -> int:
    """Small-signal response of each physical actuator against its identified transfer function (5.115)-(5.120)."""
    from .procedures.plant_check import plant_check

    res = plant_check(method=args.method)
    if args.json:
        sys.stdout.write(json.dumps({"actuators": res["actuators"], "band_hz": res["band_hz"]}) + "\n")
        return 0 if res["pass"] else 1
    tol = res["tolerance"]
    print(f"Physical plant vs identified transfer functions, {res['band_hz'][0]:g}-{res['band_hz'][1]:g} Hz "
          f"({res['method']}; tolerance {tol['mag_db']} dB, {tol['phase_deg']} deg)")
    for name, a in res["actuators"].items():
        print(f"  {name:<4} max |magnitude error| {a['max_mag_error_db']:5.2f} dB   "
              f"max |phase error| {a['max_phase_error_deg']:5.2f} deg")
    print("  PASS" if res["pass"] else "  FAIL")
    return 0 if res["pass"] else 1


def cmd_identify(args) -> int:
    """Random multi-input test on the virtual LBCB, FRFs, coherence, fitted models (thesis Chapter 5)."""
    from .procedures.identification import DEFAULT_DURATION, identify

    o = {}
    if args.output_dir:
        o["output"] = {"dir": args.output_dir}
    duration = DEFAULT_DURATION if args.duration is None else args.duration
    if not (math.isfinite(duration) and duration > 0):
        raise MarthsError(f"--duration = {duration:g} s is out of range (0, inf)")
    if not args.quiet:
        sys.stderr.write(f"marths {__version__}: identification test on the {args.plant} virtual LBCB "
                         f"({args.specimen} specimen), {duration:g} s of random excitation"
                         f"{' (the default)' if args.duration is None else ''}\n")
    res = identify(o or None, duration, seed=args.seed, output=args.output, plant=args.plant, specimen=args.specimen,
                   progress=_Progress(1e-3, enabled=not args.quiet))
    s = res.summary
    if args.json:
        sys.stdout.write(json.dumps(s) + "\n")
        return 0
    print()
    print(f"Identification of the {args.plant} virtual LBCB ({args.specimen} specimen)")
    print(f"  minimum multiple coherence 0-20 Hz: {s['min_multiple_coherence_0_20hz']:.4f}")
    print(f"  largest condition number of the FRF: {s['condition_number_max']:.2f}")
    print(f"  fitted model vs data: {s['fit']['max_mag_error_db']:.3f} dB, {s['fit']['max_phase_error_deg']:.2f} deg")
    print(f"  file: {s['output']}   (next: marths design {s['output']})")
    return 0


def cmd_design(args) -> int:
    """Feedforward and LQG designed from identification data (thesis Chapter 6)."""
    from .procedures.design import design_from_sysid

    res = design_from_sysid(args.sysid, output=args.output, ltr_q=args.ltr_q)
    s = res.summary
    if args.json:
        sys.stdout.write(json.dumps(s) + "\n")
        return 0 if s["closed_loop_stable"] else 2
    print(f"Controller designed from {args.sysid}")
    print(f"  closed loop stable: {'yes' if s['closed_loop_stable'] else 'NO'}")
    print(f"  feedforward tracking bandwidth: {s['ff_tracking_bandwidth_hz']:.1f} Hz")
    print(f"  file: {s['output']}   (next: marths run --controller {s['output']})")
    return 0 if s["closed_loop_stable"] else 2


def cmd_config(args) -> int:
    from .config import describe

    print(describe())
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="marths", description="Multi-axial real-time hybrid simulation (maRTHS) "
                                "with a virtual LBCB (thesis Chapter 7 test by default).")
    p.add_argument("--version", action="version", version=f"marths {__version__}")
    sub = p.add_subparsers(dest="command")

    r = sub.add_parser("run", help="run a hybrid test (default: El Centro 10 %%, ff+fb, virtual LBCB)",
                       description="Run a hybrid test. With no arguments: the thesis Chapter 7 test, El Centro at "
                       "10 %% of PGA, feedforward-feedback compensation, on the virtual small-scale LBCB.")
    r.add_argument("config", nargs="?", help="TOML test description (every key: 'marths config')")
    r.add_argument("--record", help="built-in record (elcentro_1940_ns, northridge_1994_sylmar_ns, kobe_1995_kjma_ns; "
                   "aliases elc, nor, kob) or a PEER .AT2 / one-column file")
    r.add_argument("--scale", type=float, help="factor on the record's accelerations (0.1 = 10 %% of PGA)")
    r.add_argument("--compensation", help="outer-loop compensation: none, ff, ff+fb (default), lti, or a plug-in")
    r.add_argument("--duration", type=float, help="seconds of the record to run")
    r.add_argument("--seed", type=int, help="seed of the plant's sensor noise")
    r.add_argument("--output", help="folder for the record and the figures (default marths_output)")
    r.add_argument("--plant", help="plant: identified (default) or physical virtual LBCB, lti, or a plug-in "
                   "('marths config' lists them)")
    r.add_argument("--specimen", choices=("linear", "steel-column"), help="specimen (steel-column: physical plant)")
    r.add_argument("--integrator", help="integration scheme of the numerical substructure (default rk4; "
                   "'marths simulate --integrator list')")
    r.add_argument("--controller", help="controller file from 'marths design' (compensators designed from data)")
    r.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    r.add_argument("--pace", action="store_true", help="pace the loop against the wall clock")
    r.add_argument("--no-figures", action="store_true", help="do not write the PNG figures")
    r.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    r.set_defaults(func=cmd_run)

    cmp_ = sub.add_parser("compare", help="run none, ff and ff+fb on the same scenario and print Table 7.2/7.3",
                          description="Run the three compensation modes of thesis Tables 7.2/7.3 on one scenario.")
    cmp_.add_argument("config", nargs="?", help="TOML test description")
    for flag, kw in (("--record", {}), ("--scale", {"type": float}), ("--duration", {"type": float}),
                     ("--seed", {"type": int}), ("--output", {}), ("--plant", {}),
                     ("--specimen", {"choices": ("linear", "steel-column")})):
        cmp_.add_argument(flag, **kw)
    cmp_.add_argument("--json", action="store_true", help="print one JSON object {mode: summary, ...}")
    cmp_.add_argument("--no-figures", action="store_true")
    cmp_.add_argument("--quiet", "-q", action="store_true")
    cmp_.set_defaults(func=cmd_compare)

    k = sub.add_parser("kinematics", help="strokes, Jacobian and condition number of a platform at a pose",
                       description="Inverse kinematics and Jacobian (thesis Chapter 4) at a Cartesian pose.")
    g = k.add_mutually_exclusive_group()
    g.add_argument("--preset", choices=("small_lbcb", "full_scale_lbcb", "hexapod"), help="platform preset")
    g.add_argument("--geometry", help="TOML file with a platform geometry")
    k.add_argument("--joints", choices=("actuators", "sensors"), default="actuators")
    k.add_argument("--pose", default="0,0,0,0,0,0", help="ux,uy,uz,rx,ry,rz in mm and degrees (default home)")
    k.add_argument("--control-point", help="dx,dy,dz (mm): control the platform about this point, offset from the "
                   "preset's motion center in the platform frame (e.g. 0,0,-228.6 for mid-height of the specimen)")
    k.add_argument("--json", action="store_true")
    k.set_defaults(func=cmd_kinematics)

    cal = sub.add_parser("calibrate", help="calibrate command and sensors of the virtual LBCB (Section 4.4)",
                         description="Run the ramp-hold calibration of thesis Section 4.4 on a virtual LBCB with "
                         "geometric errors, fit the command and sensor corrections and write the calibration file.")
    cal.add_argument("--preset", choices=("small_lbcb", "full_scale_lbcb", "hexapod"), help="platform preset")
    cal.add_argument("--output", help="calibration file (default marths_output/calibration_<preset>.json)")
    cal.add_argument("--joint-error", type=float, default=0.3, help="std of the rig's joint-position errors, mm "
                     "(default 0.3)")
    cal.add_argument("--gain-error", type=float, default=0.005, help="std of the sensors' relative gain errors "
                     "(default 0.005)")
    cal.add_argument("--error-seed", type=int, default=1, help="seed of the rig's errors (default 1)")
    cal.add_argument("--seed", type=int, default=0, help="seed of the measurement noise (default 0)")
    cal.add_argument("--json", action="store_true")
    cal.add_argument("--quiet", "-q", action="store_true")
    cal.set_defaults(func=cmd_calibrate)

    sm = sub.add_parser("simulate", help="run the numerical model alone under a record (reference response)",
                        description="Integrate the reference structure under a ground motion with any integrator.")
    sm.add_argument("config", nargs="?", help="TOML test description")
    sm.add_argument("--structure", help="sdof, shear-building, matrices, opensees (or a plug-in)")
    sm.add_argument("--stories", type=int, help="stories of the shear building")
    sm.add_argument("--integrator", help="scheme name, or 'list' to print them")
    sm.add_argument("--rho-inf", type=float, help="spectral radius at infinity (kr-alpha, hht, alpha-os)")
    sm.add_argument("--record")
    sm.add_argument("--scale", type=float)
    sm.add_argument("--duration", type=float)
    sm.add_argument("--dt", type=float, help="step, s (default 0.001)")
    sm.add_argument("--json", action="store_true")
    sm.set_defaults(func=cmd_simulate)

    cp = sub.add_parser("capacity", help="flow demand vs pump and valve capacity of a recorded run (7.24-7.30)")
    cp.add_argument("run", help="HDF5 record of a run (best with --plant physical)")
    cp.add_argument("--json", action="store_true")
    cp.add_argument("--figure", help="PNG path (default <run>_capacity.png)")
    cp.add_argument("--no-figure", action="store_true")
    cp.set_defaults(func=cmd_capacity)

    pc = sub.add_parser("plant-check", help="physical plant's actuators vs their identified transfer functions")
    pc.add_argument("--method", choices=("simulation", "linear"), default="simulation",
                    help="simulated small multisines through the nonlinear model (default) or its linearization")
    pc.add_argument("--json", action="store_true")
    pc.set_defaults(func=cmd_plant_check)

    idf = sub.add_parser("identify", help="random test on the virtual LBCB, FRFs and fitted models (Chapter 5)",
                         description="Run the multi-input random test, estimate the MIMO FRF and coherence, fit and "
                         "realize the Cartesian model, and write SYSID.h5 with its figures.")
    idf.add_argument("--plant", choices=("identified", "physical"), default="identified")
    idf.add_argument("--specimen", choices=("linear", "steel-column"), default="linear")
    idf.add_argument("--duration", type=float, help="seconds of random excitation (default 300)")
    idf.add_argument("--seed", type=int, default=0)
    idf.add_argument("--output", help="SYSID.h5 path (default marths_output/sysid.h5)")
    idf.add_argument("--output-dir", help=argparse.SUPPRESS)
    idf.add_argument("--json", action="store_true")
    idf.add_argument("--quiet", "-q", action="store_true")
    idf.set_defaults(func=cmd_identify)

    dsg = sub.add_parser("design", help="feedforward and LQG from an identification file (Chapter 6)",
                         description="Design the inverse-based feedforward and the LQG regulator from SYSID.h5.")
    dsg.add_argument("sysid", help="file written by 'marths identify'")
    dsg.add_argument("--output", help="CONTROLLER.h5 path (default <sysid>_controller.h5)")
    dsg.add_argument("--ltr-q", type=float, help="loop-transfer-recovery parameter q (6.47)-(6.49)")
    dsg.add_argument("--json", action="store_true")
    dsg.set_defaults(func=cmd_design)

    c = sub.add_parser("config", help="print every configuration key with its default and allowed range")
    c.set_defaults(func=cmd_config)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return args.func(args)
    except MarthsError as exc:
        sys.stderr.write(f"marths: error: {' '.join(str(exc).split())}\n")
        return 1
    except KeyboardInterrupt:
        sys.stderr.write("marths: interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())
