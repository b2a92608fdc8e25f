"""The ``marths`` command: parses, calls the library, prints. One convention for every command (docs/cli.md).

* ``--output DIR`` is always a folder and ``--name STEM`` the file stem; an ``--output`` that ends in the file's
  suffix (``.h5``, ``.json``) keeps meaning that file. An existing file is never overwritten: the next free numbered
  name is taken (``<stem>_2``) unless ``--overwrite`` is given. ``--no-figures`` and ``-q`` on every command.
* ``--json`` prints one object on stdout: ``command``, ``version``, ``output`` (the main file written, or null),
  ``files`` (every file written, figures included), ``config`` (what was tested), ``timing``, the command's own
  results, and ``pass`` where the command checks something. Progress and messages go to stderr.
* Exit status: 0 done; 1 bad input, or a check that failed; 2 a run aborted by an interlock or by the operator.
  Usage errors are one line with a pointer to ``--help``; a closed pipe ends quietly.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from ._version import __version__
from .errors import MarthsError

THESIS_TABLE_7_3 = {"none": (27.18, 1.94), "ff": (5.28, 0.41), "ff+fb": (5.31, 0.41)}  # El Centro 10 %, Table 7.3
THESIS_TABLE_7_2 = {"none": (27.13, 2.49), "ff": (5.25, 1.00), "ff+fb": (5.23, 1.01)}  # El Centro 3 %, Table 7.2
STRATEGY = {"none": "No compensation", "ff": "Feedforward", "ff+fb": "Feedforward-Feedback"}
PRESETS = ("small-lbcb", "full-scale-lbcb", "hexapod")


# --------------------------------------------------------------------------------------------------- conventions
class _Progress:
    """A one-line progress bar on stderr (only when stderr is a terminal, or once at the end otherwise)."""

    def __init__(self, dt: float, enabled: bool = True, what: str = "running", unit: str = "s"):
        self.dt = dt
        self.unit = unit
        self.enabled = enabled
        self.what = what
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
        span = (f"{k * self.dt:7.2f} / {n * self.dt:.2f} s" if self.unit == "s" else f"{k} / {n} {self.unit}")
        msg = f"\r  {self.what} [{bar:<30}] {span}  ({now - self.t0:5.1f} s wall)"
        if self.tty:
            sys.stderr.write(msg + ("\n" if done else ""))
        elif done:
            sys.stderr.write(msg.lstrip("\r") + "\n")
        sys.stderr.flush()


def _say(args, text: str) -> None:
    """A message on stderr unless -q."""
    if not getattr(args, "quiet", False):
        sys.stderr.write(text.rstrip("\n") + "\n")
        sys.stderr.flush()


def _notes(args) -> None:
    """Notes collected by the configuration (old spellings accepted)."""
    from .config import NOTES

    for n in dict.fromkeys(NOTES):
        _say(args, f"marths: note: {n}")
    NOTES.clear()


_ANNOUNCED = False


def _announce_compile(args) -> None:
    """Say once that the numerical kernels are compiled on their first use (numba's cache is then empty)."""
    global _ANNOUNCED
    if _ANNOUNCED or getattr(args, "quiet", False):
        return
    _ANNOUNCED = True
    cache = Path(__file__).resolve().parent / "platform" / "__pycache__"
    if not any(cache.glob("kinematics.*.nbi")):
        _say(args, "marths: compiling the numerical kernels for their first use (about 20 s, once per installation)")


def _clean(obj):
    """JSON-safe: NaN and infinities become null, numpy values plain numbers, paths strings."""
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _config_summary(cfg: dict | None) -> dict:
    """What was tested, for every command's JSON: record, scale, setup, plant, specimen, compensation (or the
    controller), integrator, structure, seed."""
    if cfg is None:
        return {}
    return {"record": cfg["record"]["name"], "scale": cfg["record"]["scale"], "setup": cfg["setup"]["kind"],
            "plant": cfg["plant"]["model"], "specimen": cfg["specimen"]["model"],
            "compensation": cfg["compensation"]["mode"], "controller": cfg["compensation"]["controller"],
            "integrator": cfg["structure"]["integrator"], "structure": cfg["structure"]["model"],
            "seed": cfg["loop"]["seed"], "dt": cfg["loop"]["dt"]}


def _emit(command: str, results: dict, *, output=None, files=(), config=None, timing=None, passed=None) -> None:
    """Print the one JSON object of a command (module docstring); the command's own keys keep their places."""
    d = {"command": command, "version": __version__}
    d.update(results)
    d.setdefault("output", str(output) if output is not None else None)
    d["files"] = [str(f) for f in files if f is not None]
    full = isinstance(config, dict) and isinstance(config.get("record"), dict)
    d["config"] = _config_summary(config) if full else (config or {})
    d.setdefault("timing", timing or {})
    if passed is not None:
        d["pass"] = bool(passed)
    sys.stdout.write(json.dumps(_clean(d)) + "\n")
    sys.stdout.flush()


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
    put("output", "name", getattr(args, "name", None))
    if getattr(args, "overwrite", False):
        put("output", "overwrite", True)
    if getattr(args, "no_figures", False):
        put("output", "figures", False)
    if getattr(args, "pace", False):
        put("loop", "pace", True)
    if getattr(args, "realtime", False):
        put("loop", "pace", True)
        put("loop", "realtime", True)
    if getattr(args, "shield", False):
        put("loop", "shield", True)
    put("plant", "model", getattr(args, "plant", None))
    put("specimen", "model", getattr(args, "specimen", None))
    put("structure", "integrator", getattr(args, "integrator", None))
    put("compensation", "controller", getattr(args, "controller", None))
    put("setup", "kind", getattr(args, "setup", None))
    if getattr(args, "target", None) is not None:   # --target HOST:PORT: the network plant (docs/network.md)
        if o.get("plant", {}).get("model", "network") != "network":
            from .errors import ConfigError

            raise ConfigError(f"--target {args.target} drives the network plant; --plant {o['plant']['model']} runs "
                              "here (give --plant network, or leave --plant out)")
        put("plant", "model", "network")
    return o


def _fmt(x: float, spec: str = ".2f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def _thesis_reference(summary: dict, config: dict, table=None):
    """Table 7.2/7.3 of the thesis when the run is that scenario (platform setup, all of El Centro at 3 or 10 %)."""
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


def _banner(cfg: dict, mode: str | None = None) -> str:
    rec = cfg["record"]
    names = rec["name"] if isinstance(rec["name"], str) else " + ".join(rec["name"])
    ctl = cfg["compensation"]["controller"]
    comp = f"controller {Path(ctl).name} ({mode or cfg['compensation']['mode']})" if ctl else \
        f"compensation {mode or cfg['compensation']['mode']}"
    spec = f", {cfg['specimen']['model']} specimen" if cfg["plant"]["model"] in ("identified", "physical") else ""
    return (f"marths {__version__}: {names} at {_scale_text(rec['scale'])} of PGA, {comp}, {cfg['setup']['kind']} "
            f"setup, {cfg['plant']['model']} plant{spec}, {cfg['structure']['model']} structure "
            f"({cfg['structure']['integrator']})")


def _run_timing(result) -> dict:
    return dict(result.summary["timing"])


# -------------------------------------------------------------------------------------------------- run, compare
def _print_table(result) -> None:
    s = result.summary
    mode = s["compensation"]
    m = s["metrics"]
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
    if "deadline_misses" in t:
        print(f"  paced against the wall clock: {t['deadline_misses']} deadlines missed (longest run "
              f"{t.get('longest_miss_run')}), lateness p99 {_fmt(t.get('lateness_us_p99'), '.1f')} us, compute "
              f"p99.9 {_fmt(t.get('compute_us_p999'), '.1f')} us of the {1e6 * s['dt']:g} us period")
    net = s.get("plant_report") or {}
    if "stale" in net and "target" in net:   # the network plant (docs/network.md)
        print(f"  network target {net['target']}: {net['sent']} commands, {net['stale']} stale samples ({net['lost']} "
              f"lost, {net['late']} late, {net['malformed']} refused), round trip median "
              f"{_fmt(net['rtt_us_median'], '.1f')} us, p99 {_fmt(net['rtt_us_p99'], '.1f')} us")
    ex = s.get("executive", {})
    if ex.get("interlock"):
        print(f"  executive: {ex.get('state')} ({ex.get('interlock')}); states: "
              + " -> ".join([ex["trail"][0]["from"]] + [t["to"] for t in ex.get("trail", [])]))
    if result.aborted:
        print(f"  ABORTED: {result.abort_reason} (the record keeps the {s['steps']} samples taken)")
    if s["output"]:
        print(f"  record: {s['output']}")
    for f in result.figures:
        print(f"  figure: {f}")


def cmd_run(args) -> int:
    from .config import load_config
    from .procedures.hybrid_test import run

    o = _overrides(args)
    if getattr(args, "live", False):          # a console watches in real time: the loop is paced
        o.setdefault("loop", {})["pace"] = True
    cfg = load_config(args.config, o)
    if getattr(args, "target", None) is not None:
        from .net.udp import with_target

        cfg = with_target(cfg, args.target)
    _notes(args)
    live, executive = _live_console(args, cfg)
    try:
        _announce_compile(args)
        _say(args, _banner(cfg))
        result = run(cfg, progress=_Progress(cfg["loop"]["dt"], enabled=not args.quiet), executive=executive,
                     live=live)
    finally:
        if live is not None:
            live.close()
    for n in result.summary["timing"].get("notes", ()):    # real-time settings the system refused
        _say(args, f"marths: note: {n}")
    if live is not None:     # what publishing for the console cost the loop
        result.summary["console"] = live.publish_stats()
    if args.json:
        _emit("run", dict(result.summary), files=[result.output, *result.figures], config=cfg,
              timing=_run_timing(result))
    else:
        _print_table(result)
    return 2 if result.aborted else 0


def _live_console(args, cfg):
    """``run --live``: the operator's console of the run (docs/console.md) and the executive it acts through,
    waiting for the operator's arm and start unless ``--autostart``; (None, None) without --live."""
    from .errors import ConfigError

    if not getattr(args, "live", False):
        for flag, default in (("live_port", None), ("live_host", None), ("autostart", False)):
            if getattr(args, flag, default) not in (None, False):
                raise ConfigError(f"--{flag.replace('_', '-')} needs --live")
        return None, None
    from .console import LiveConsole
    from .loop.executive import Executive

    gated = not args.autostart

    def announce(urls):   # always said (on stderr): the operator needs the URL and its token
        sys.stderr.write(f"marths console: {urls['control']}  (control: arm, start, hold, resume, abort)\n"
                         f"marths console: {urls['watch']}  (read-only)\n")
        if gated:
            sys.stderr.write("marths console: waiting for the operator's arm and start on the page\n")
        sys.stderr.flush()

    port = 8050 if args.live_port is None else args.live_port
    console = LiveConsole(args.live_host or "127.0.0.1", port, cfg["output"]["dir"], announce=announce,
                          title=_banner(cfg))
    executive = Executive()
    executive.gated = gated
    return console, executive


def cmd_console(args) -> int:
    """The operator's console without a run: the browser of a folder's run records (docs/console.md)."""
    from .console import browse
    from .errors import ConfigError

    runs = Path(args.runs)
    if not runs.is_dir():
        raise ConfigError(f"--runs {args.runs}: no such folder (the folder of the run records; 'marths run' writes "
                          "into marths_output)")

    def announce(urls):   # always said (on stderr): the URL carries the token
        sys.stderr.write(f"marths console: {urls['watch']}  (the run browser of {runs}; Ctrl-C stops it)\n")
        sys.stderr.flush()

    browse(runs, args.host, args.port, announce=announce)
    return 0


def cmd_site(args) -> int:
    """Serve the experimental side of a test to one OpenFresco client (OpenSees genericClient)."""
    from .config import load_config
    from .procedures.site import serve

    o = _overrides(args)
    for key in ("host", "port", "mode"):
        v = getattr(args, key, None)
        if v is not None:
            o.setdefault("site", {})[key] = v
    cfg = load_config(args.config, o)
    _notes(args)
    _announce_compile(args)

    def listening(host, port):   # always said (on stderr): a client needs the port, --port 0 picks one
        sys.stderr.write(f"marths site: listening on {host}:{port} ({cfg['site']['mode']} mode; the experimental "
                         f"side: {cfg['setup']['kind']} setup, {cfg['plant']['model']} plant, "
                         f"{cfg['compensation']['mode']} compensation)\n")
        sys.stderr.flush()

    result = serve(cfg, on_listen=listening)
    site = result.summary["site"]
    if args.json:
        _emit("site", dict(result.summary), files=[result.output, *result.figures], config=cfg,
              timing=_run_timing(result))
    else:
        _say(args, f"marths site: client {site['client']}: {site['trials']} trial displacements, "
                   f"{site['commits']} commits, {site['refused']} messages refused; {site['ended']}")
        _print_table(result)
    return 2 if result.aborted else 0


def cmd_compare(args) -> int:
    """Run the three compensation modes of Tables 7.2/7.3 on the same scenario and print the table."""
    from .config import load_config
    from .procedures.hybrid_test import default_stem, run
    from .report import plot_ssp_comparison
    from .store.naming import free_path, safe

    base = _overrides(args)
    base.get("output", {}).pop("name", None)
    modes = _compensator_list(args.compensators)
    source = args.config
    if args.benchmark:
        from .benchmark import vrths

        if args.config:
            from .errors import ConfigError

            raise ConfigError("compare: give a CONFIG file or --benchmark, not both")
        source = vrths.config(1, output_dir=base.get("output", {}).get("dir", "marths_output"))
        if "record" in base and "name" in base["record"]:
            base["record"]["name"] = vrths.record_name(base["record"]["name"])
    results = {}
    for mode in modes:
        o = {sec: dict(v) for sec, v in base.items()}
        o.setdefault("compensation", {})["mode"] = mode
        if args.name:
            o.setdefault("output", {})["name"] = f"{args.name}_{mode}"
        cfg = load_config(source, o)
        _notes(args)
        _announce_compile(args)
        _say(args, _banner(cfg, mode))
        results[mode] = run(cfg, progress=_Progress(cfg["loop"]["dt"], enabled=not args.quiet))
    first = results[modes[0]]
    active = [k for k in first.summary["metrics"] if k != "crosstalk_peak"]
    dofs = first.blocks.setup.dofs
    dof = active[0] if active else dofs.names[0]
    table = {m: _compare_row(r, dof) for m, r in results.items()}
    fig = None
    if first.config["output"]["figures"] and all(r.summary["steps"] > 1 for r in results.values()):
        stem = args.name or default_stem(first.config, first.summary["record"]).replace(f"_{safe(modes[0])}", "", 1)
        path = free_path(Path(first.config["output"]["dir"]) / f"{stem}_ssp_compare.png", args.overwrite)
        fig = plot_ssp_comparison({STRATEGY.get(m, m): r.data for m, r in results.items()}, path,
                                  f"{first.summary['record']}, {_scale_text(first.summary['scale'])} of PGA", dof,
                                  dofs)
    aborted = any(r.aborted for r in results.values())
    if args.json:
        out = {m: r.summary for m, r in results.items()}
        out["compensators"] = table
        out["dof"] = dof
        out["figure"] = str(fig) if fig else None
        files = [f for r in results.values() for f in (r.output, *r.figures)] + [fig]
        _emit("compare", out, output=fig, files=files, config=first.config,
              timing={m: r.summary["timing"] for m, r in results.items()})
        return 2 if aborted else 0
    s = first.summary
    ref = _thesis_reference(s, first.config, (THESIS_TABLE_7_3, THESIS_TABLE_7_2))
    print()
    pm = first.config["plant"]["model"]
    print(f"Error indices for {dof} reference tracking, {s['record']} at {_scale_text(s['scale'])} of PGA "
          f"({s['setup']['kind']} setup, {pm} plant, {first.config['specimen']['model']} specimen)")
    head = (f"  {'Compensator':<22} {'NPAE [%]':>9} {'NRMSE [%]':>10} {'TI':>9} {'A':>6} {'phi [deg]':>9} "
            f"{'delay [ms]':>10}  {'max cross-talk':>22}  stable")
    if ref:
        head += f"   thesis {ref[0]} NPAE / NRMSE"
    print(head)
    for mode, r in results.items():
        row = table[mode]
        label = STRATEGY.get(mode, mode)
        if row["npae_pct"] is None:
            print(f"  {label:<22} aborted before any tracking: {r.abort_reason}")
            continue
        m = r.summary["metrics"]
        by_unit: dict = {}
        for k, v in m.get("crosstalk_peak", {}).items():
            u = k.rsplit("_", 1)[1]
            by_unit[u] = max(by_unit.get(u, 0.0), v)
        cross = " ".join(f"{v:8.4g} {u}" for u, v in by_unit.items()) or "-"
        line = (f"  {label:<22} {row['npae_pct']:9.2f} {row['nrmse_pct']:10.2f} {_fmt(row['tracking_indicator'], '9.3g')} "
                f"{_fmt(row['fei_amplitude'], '6.3f')} {_fmt(row['fei_phase_deg'], '9.2f')} "
                f"{_fmt(row['delay_ms'], '10.2f')}  {cross:>22}  {'yes' if row['stable'] else 'NO'}")
        if ref and mode in ref[1]:
            line += f"   {ref[1][mode][0]:.2f} / {ref[1][mode][1]:.2f}"
        if r.aborted:
            line += f"  (stopped by the executive: {r.abort_reason})"
        print(line)
    for r in results.values():
        if r.output:
            print(f"  record: {r.output}")
    if fig:
        print(f"  figure: {fig}")
    return 2 if aborted else 0


def _compensator_list(text: str | None) -> list[str]:
    """--compensators a,b,c: registered compensator names (default none, ff, ff+fb: thesis Tables 7.2/7.3)."""
    from . import registry
    from .errors import ConfigError

    if not text:
        return ["none", "ff", "ff+fb"]
    names = [t.strip() for t in text.split(",") if t.strip()]
    known = registry.names("compensator")
    for n in names:
        if n not in known:
            raise ConfigError(f"--compensators: {n!r} is not a registered compensator (one of {', '.join(known)})")
    if len(set(names)) != len(names) or not names:
        raise ConfigError(f"--compensators {text!r}: give distinct compensator names separated by commas")
    return names


def _compare_row(result, dof: str) -> dict:
    """One compensator's line of the comparison: NPAE, NRMSE, and the assessment indices of thesis 2.6 on ``dof``."""
    import numpy as np

    from .metrics.assessment import assess_run
    from .procedures.hybrid_test import rows_of_test

    m = result.summary["metrics"].get(dof)
    row = {"npae_pct": None, "nrmse_pct": None, "tracking_indicator": None, "amplitude_indicator_deg": None,
           "fei_amplitude": None, "fei_phase_deg": None, "delay_ms": None, "crosstalk_peak": None,
           "stable": False, "aborted": bool(result.aborted), "reason": result.abort_reason or None}
    if m is None:
        return row
    data = rows_of_test(result.data)
    dofs = result.blocks.setup.dofs
    j = list(dofs.names).index(dof)
    finite = bool(np.all(np.isfinite(data["measured"])))
    idx = assess_run({"target": data["target"][:, [j]], "measured": data["measured"][:, [j]]},
                     result.config["loop"]["dt"], dofs=[dof], names=[dof])[dof]
    cross = result.summary["metrics"].get("crosstalk_peak") or {}
    row.update({"npae_pct": m["npae_pct"], "nrmse_pct": m["nrmse_pct"],
                "tracking_indicator": idx["tracking_indicator"], "amplitude_indicator_deg":
                idx["amplitude_indicator_deg"], "fei_amplitude": idx["fei_amplitude"],
                "fei_phase_deg": idx["fei_phase_deg"], "delay_ms": idx["delay_ms"],
                "crosstalk_peak": max(cross.values()) if cross else None,
                "stable": finite and not result.aborted})
    return row


# ------------------------------------------------------------------------------------------------------ target
def cmd_target(args) -> int:
    """Serve the plant of a configuration over UDP to 'marths run --plant network --target HOST:PORT'."""
    from .config import load_config
    from .errors import ConfigError
    from .procedures.target import serve

    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port {args.port} is out of range [0, 65535] (0: any free port)")
    o = _overrides(args)
    o.pop("output", None)
    cfg = load_config(args.config, o)
    _notes(args)
    _announce_compile(args)

    def listening(host, port, d):   # always said, once: a client needs the port (--port 0 picks one)
        out = sys.stderr if args.json else sys.stdout
        out.write(f"marths target: listening on {host}:{port} (protocol {d['protocol']}, {d['plant']} plant, "
                  f"{d['actuators']} actuators, {d['sensors']} sensors, {d['load_cells']} load cells, dt = "
                  f"{1e3 * d['dt']:g} ms)\n")
        out.flush()

    res = serve(cfg, args.host, args.port, max_idle_s=args.max_idle_s, drop=args.drop, delay_ms=args.delay_ms,
                faults_from_s=args.faults_from, fault_seed=args.fault_seed, on_listen=listening,
                log=(lambda s: None) if args.quiet else None)
    if args.json:
        _emit("target", res, config=cfg, timing={"wall_s": res["wall_s"]})
        return 0
    print(f"marths target: stopped ({res['stopped']}) after {res['sessions']} sessions, {res['commands']} commands, "
          f"{res['refused']} datagrams refused" + (f", {res['dropped']} replies dropped and {res['delayed']} delayed "
                                                   "(fault injection)" if args.drop or args.delay_ms else ""))
    return 0


# ---------------------------------------------------------------------------------------------------- simulate
def cmd_simulate(args) -> int:
    """The numerical model alone under a record: the reference response a hybrid test is compared against."""
    import numpy as np

    from . import registry
    from .config import load_config
    from .procedures.simulate import simulate, write_simulation
    from .procedures.structures import experimental_matrices, integrator_params, interface_dofs, reference_model
    from .records import prepare_components
    from .store.naming import free_path, output_file, safe
    from .substructure.models import partition

    if args.integrator == "list":
        for e in registry.entries("integrator"):
            print(f"  {e.name:<17} {e.doc}" + ("" if e.origin == "built-in" else f"  [{e.origin}]"))
        return 0
    o = _overrides(args)
    o.pop("output", None)
    st = o.setdefault("structure", {})
    for key, val in (("model", args.structure), ("stories", args.stories), ("integrator", args.integrator),
                     ("rho_inf", args.rho_inf)):
        if val is not None:
            st[key] = val
    if args.dt is not None:
        o.setdefault("loop", {})["dt"] = args.dt
    cfg = load_config(args.config, o)
    _notes(args)
    _announce_compile(args)
    dt = cfg["loop"]["dt"]
    rec = cfg["record"]
    ag, gms = prepare_components(rec["name"], rec["scale"], dt, rec["duration"], rec["units"])
    sc = cfg["structure"]
    names = " + ".join(g.name for g in gms)
    _say(args, f"marths {__version__}: simulate {sc['model']} ({sc['integrator']}) under {names} at "
               f"{_scale_text(rec['scale'])} of PGA, dt = {1000 * dt:g} ms")
    if sc["model"] == "opensees":
        from .substructure.opensees import OpenSeesShearBuilding

        res = OpenSeesShearBuilding.from_config(cfg, dt, hybrid=False).simulate()
        res["peak_interface_force"] = np.array([sc["k_exp"] * res["peak_displacement"][0]])
        res["dt"] = dt
        name, dof = res["integrator"], sc["stories"]
    else:
        ref = reference_model(cfg)
        idx = interface_dofs(cfg)
        KE, CE, ME = experimental_matrices(cfg, len(idx))
        part = partition(ref, KE, interface_dofs=idx, c_exp=CE, m_exp=ME)
        params = integrator_params(cfg)
        params.setdefault("k_exp", KE)  # the ideal linear experimental part is exactly K^E
        res = simulate(part, sc["integrator"], ag, dt, record=True,
                       progress=_Progress(dt, enabled=not args.quiet, what="integrating"), **params)
        name, dof = sc["integrator"], ref.n_dof
    files = []
    path = None
    if not args.no_record:
        stem = safe(f"simulate_{'+'.join(g.name for g in gms)}_{sc['model']}_{name}")
        path = free_path(output_file(args.output, args.name, "marths_output", stem, ".h5"), args.overwrite)
        write_simulation(path, res, ag, cfg, {"structure": sc["model"], "dof": int(dof)})
        files.append(path)
    out = {"integrator": name, "dof": int(dof), "peak_displacement": np.asarray(res["peak_displacement"]).tolist(),
           "peak_interface_force": np.asarray(res["peak_interface_force"]).tolist(),
           "step_us_median": float(res["step_us_median"]), "stable": bool(res["stable"])}
    if args.json:
        _emit("simulate", out, output=path, files=files, config=cfg,
              timing={"step_us_median": out["step_us_median"]}, passed=out["stable"])
        return 0 if out["stable"] else 1
    print(f"{sc['model']} ({dof} DOF), {names} at {_scale_text(rec['scale'])} of PGA, {name}, dt = {1000 * dt:g} ms")
    peaks = ", ".join(f"{v:.3f}" for v in out["peak_displacement"][:10])
    more = " ..." if dof > 10 else ""
    print(f"  peak displacement per DOF (mm): {peaks}{more}")
    print(f"  peak interface force (kN): {', '.join(f'{v:.3f}' for v in out['peak_interface_force'])}")
    print(f"  step: median {out['step_us_median']:.1f} us;  {'stable' if out['stable'] else 'UNSTABLE'}")
    if path:
        print(f"  record: {path}")
    return 0 if out["stable"] else 1


# ----------------------------------------------------------------------------------------- kinematics, calibrate
def _preset(args) -> str:
    p = args.preset or "small-lbcb"
    if "_" in p:
        _say(args, f"marths: note: --preset {p} is spelled {p.replace('_', '-')} now (the old spelling is accepted)")
    return p.replace("_", "-")


def _platform_from_args(args):
    from .platform import load_geometry, load_preset

    if getattr(args, "geometry", None):
        return load_geometry(args.geometry)
    return load_preset(_preset(args))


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

    from .platform.signals import PLATFORM_DOFS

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
        d = {"strokes_mm": strokes.tolist(), "jacobian": J.tolist(), "condition_number": cond,
             "joints": list(js.names), "dofs": list(PLATFORM_DOFS.names),
             "jacobian_units": ["mm/mm"] * 3 + ["mm/deg"] * 3, "out_of_range": out_of_range,
             "platform": platform.name}
        _emit("kinematics", d, config={"platform": platform.name, "joints": args.joints})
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


#: thesis Figures 4.6-4.7: the largest errors after calibration (translation mm, rotation deg)
CALIBRATION_LIMITS = {"command_error": (0.25, 0.05), "measurement_error": (0.2, 0.03)}


def cmd_calibrate(args) -> int:
    """Calibrate the command and the external sensors of the virtual LBCB (thesis Section 4.4)."""
    from .platform.calibration import GeometricErrors
    from .procedures.calibration import run_calibration
    from .store.naming import free_path, output_file

    errors = GeometricErrors(args.joint_error, args.gain_error, args.error_seed)
    preset = _preset(args)
    output = free_path(output_file(args.output, args.name, "marths_output", f"calibration_{preset}", ".json"),
                       args.overwrite)
    _announce_compile(args)
    _say(args, f"marths {__version__}: calibrating the virtual {preset} (joint errors {errors.joint_mm:g} mm, "
               f"sensor gain errors {100 * errors.sensor_gain:g} %, rig seed {errors.seed})")
    res = run_calibration(preset.replace("-", "_"), errors, seed=args.seed, output=output,
                          progress=_Progress(1e-3, enabled=not args.quiet))
    s = res.summary
    ok = all(s[k]["translation_mm"] < lim[0] and s[k]["rotation_deg"] < lim[1]
             for k, lim in CALIBRATION_LIMITS.items())
    if args.json:
        d = {k: s[k] for k in ("command_error", "measurement_error", "output", "before")}
        d["limits"] = {k: {"translation_mm": v[0], "rotation_deg": v[1]} for k, v in CALIBRATION_LIMITS.items()}
        _emit("calibrate", d, files=[s["output"]],
              config={"preset": preset, "joint_error_mm": errors.joint_mm, "sensor_gain_error": errors.sensor_gain,
                      "error_seed": errors.seed, "seed": args.seed}, passed=ok)
        return 0 if ok else 1
    b = s["before"]
    print()
    print(f"Calibration of the virtual {preset} (ramp-hold, two cycles per DOF; max |error| over the holds)")
    print(f"  {'':<22} {'before':>18} {'after':>18}   thesis after (Figs 4.6-4.7)")
    for key, label in (("command_error", "command"), ("measurement_error", "measurement")):
        lim = CALIBRATION_LIMITS[key]
        print(f"  {label + ' translation':<22} {b[key]['translation_mm']:15.3f} mm {s[key]['translation_mm']:15.3f} mm"
              f"   < {lim[0]} mm")
        print(f"  {label + ' rotation':<22} {b[key]['rotation_deg']:14.4f} deg {s[key]['rotation_deg']:14.4f} deg"
              f"   < {lim[1]} deg")
    print(f"  {'PASS' if ok else 'FAIL'}: calibration file {s['output']}  (use it with [platform] calibration = "
          f"\"{s['output']}\")")
    return 0 if ok else 1


# --------------------------------------------------------------------------------- capacity, plant-check, sysid
def cmd_capacity(args) -> int:
    """Flow demand against the pump and each servo-valve's capacity (thesis 7.24-7.30) from a recorded run."""
    from .metrics.capacity import capacity_analysis
    from .report.capacity import plot_capacity
    from .store import read_run
    from .store.naming import free_path

    rec = read_run(args.run)  # a missing file, another kind of file: one line (a MarthsError)
    res = capacity_analysis(rec)
    fig = None
    if not (args.no_figures or args.no_figure):
        if args.figure:
            path = Path(args.figure)
        else:
            folder = Path(args.output) if args.output else Path(args.run).parent
            path = folder / f"{args.name or Path(args.run).stem + '_capacity'}.png"
        fig = plot_capacity(rec["data"], None, free_path(path, args.overwrite), Path(args.run).stem)
    ok = not res["exceeds_pump"]
    if args.json:
        _emit("capacity", {k: res[k] for k in ("peak_total_demand_lpm", "pump_capacity_lpm", "exceeds_pump",
                                                "actuators")},
              output=fig, files=[fig], config=rec.get("config"), passed=ok)
        return 0 if ok else 1
    print(f"Flow demand of {args.run}")
    print(f"  total: peak {res['peak_total_demand_lpm']:.2f} lpm against the pump's {res['pump_capacity_lpm']:.2f} lpm"
          f" -> {'EXCEEDS the pump' if res['exceeds_pump'] else 'within the pump'}")
    print(f"  {'actuator':<9} {'peak demand lpm':>16} {'min capacity lpm':>17} {'saturated':>10}")
    for name, a in res["actuators"].items():
        print(f"  {name:<9} {a['peak_demand_lpm']:16.2f} {a['min_capacity_lpm']:17.2f} "
              f"{100 * a['saturated_fraction']:9.2f}%")
    if fig:
        print(f"  figure: {fig}")
    return 0 if ok else 1


def cmd_plant_check(args) -> int:
    """Small-signal response of each physical actuator against its identified transfer function (5.115)-(5.120)."""
    from .procedures.plant_check import plant_check

    _announce_compile(args)
    _say(args, f"marths {__version__}: plant-check ({args.method}): each physical actuator against its identified "
               "transfer function, 0.1-20 Hz (about half a minute)")
    t0 = time.perf_counter()
    res = plant_check(method=args.method)
    wall = time.perf_counter() - t0
    if args.json:
        _emit("plant-check", {"actuators": res["actuators"], "band_hz": res["band_hz"],
                              "tolerance": res["tolerance"], "method": res["method"]},
              config={"plant": "physical", "method": res["method"]}, timing={"wall_s": wall}, passed=res["pass"])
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
    from .store.naming import free_path, output_file, safe

    duration = DEFAULT_DURATION if args.duration is None else args.duration
    if not (math.isfinite(duration) and duration > 0):
        raise MarthsError(f"--duration = {duration:g} s is out of range (0, inf)")
    stem = "sysid" + "".join(f"_{v}" for v, d in ((args.plant, "identified"), (args.specimen, "linear")) if v != d)
    if args.seed:
        stem += f"_seed{args.seed}"
    folder = args.output_dir or "marths_output"
    output = free_path(output_file(args.output, args.name, folder, safe(stem), ".h5"), args.overwrite)
    _announce_compile(args)
    _say(args, f"marths {__version__}: identification test on the {args.plant} virtual LBCB ({args.specimen} "
               f"specimen), {duration:g} s of random excitation{' (the default)' if args.duration is None else ''}")
    o = {"output": {"dir": str(output.parent), "figures": not args.no_figures}}
    res = identify(o, duration, seed=args.seed, output=output, plant=args.plant, specimen=args.specimen,
                   progress=_Progress(1e-3, enabled=not args.quiet), figures=not args.no_figures)
    s = res.summary
    if args.json:
        _emit("identify", dict(s), files=[s["output"], *res.figures],
              config={"plant": args.plant, "specimen": args.specimen, "duration_s": duration, "seed": args.seed})
        return 0
    print()
    print(f"Identification of the {args.plant} virtual LBCB ({args.specimen} specimen)")
    print(f"  minimum multiple coherence 0-20 Hz: {s['min_multiple_coherence_0_20hz']:.4f}")
    print(f"  largest condition number of the FRF: {s['condition_number_max']:.2f}")
    print(f"  fitted model vs data: {s['fit']['max_mag_error_db']:.3f} dB, {s['fit']['max_phase_error_deg']:.2f} deg")
    print(f"  file: {s['output']}   (next: marths design {s['output']})")
    for f in res.figures:
        print(f"  figure: {f}")
    return 0


def cmd_design(args) -> int:
    """Feedforward and LQG designed from identification data (thesis Chapter 6)."""
    from .procedures.design import design_from_sysid
    from .store.naming import free_path, output_file

    sysid = Path(args.sysid)
    output = free_path(output_file(args.output, args.name, sysid.parent, f"{sysid.stem}_controller", ".h5"),
                       args.overwrite)
    _say(args, f"marths {__version__}: designing the feedforward and the LQG from {sysid} (a few seconds)")
    t0 = time.perf_counter()
    res = design_from_sysid(args.sysid, output=output, ltr_q=args.ltr_q, figures=not args.no_figures,
                            feedback=args.feedback)
    s = res.summary
    ok = bool(s["closed_loop_stable"])
    if args.json:
        _emit("design", dict(s), files=[s["output"], *getattr(res, "figures", [])],
              config={"sysid": str(sysid), "ltr_q": args.ltr_q, "feedback": args.feedback}, timing={"wall_s": time.perf_counter() - t0},
              passed=ok)
        return 0 if ok else 1
    print(f"Controller designed from {args.sysid}")
    print(f"  closed loop stable: {'yes' if ok else 'NO'}")
    print(f"  feedforward tracking bandwidth: {s['ff_tracking_bandwidth_hz']:.1f} Hz")
    print(f"  file: {s['output']}   (next: marths run --controller {s['output']})")
    for f in getattr(res, "figures", []):
        print(f"  figure: {f}")
    return 0 if ok else 1


# ---------------------------------------------------------------------------------------- inspect, plot, config
def cmd_inspect(args) -> int:
    """What a marths file is: kind, status, configuration, channels, samples, metrics, figures."""
    from .store.inspect import format_inspect, inspect

    d = inspect(args.file)
    if args.json:
        _emit("inspect", d, output=None, config=d.get("config"))
        return 0
    print(format_inspect(d))
    return 0


def cmd_plot(args) -> int:
    """Re-plot a stored record (time histories, SSP, hysteresis, tracking error, FRF)."""
    from .report.plot import plot_record

    channels = None
    if args.channels:
        channels = [c for part in args.channels for c in part.split(",") if c]
    files = plot_record(args.file, args.kind, channels, args.output, args.name)
    if args.json:
        _emit("plot", {"kind": args.kind, "figures": [str(f) for f in files]}, output=files[0] if files else None,
              files=files)
        return 0
    for f in files:
        print(f"  figure: {f}")
    return 0


def cmd_report(args) -> int:
    """One self-contained HTML report per run record (and its PDF where a converter is installed): docs/report.md."""
    from .report.runreport import write_reports

    res = write_reports(args.runs, output=args.output, name=args.name, overwrite=args.overwrite, pdf=args.pdf,
                        figures=not args.no_figures, say=lambda s: _say(args, s))
    reps = res["reports"]
    if args.json:
        _emit("report", {"reports": reps, "pdf": res["pdf"]}, output=reps[0]["html"], files=res["files"],
              config={"runs": [r["run"] for r in reps], "pdf": args.pdf, "figures": not args.no_figures},
              timing={"wall_s": res["seconds"], "report_s": [r["seconds"] for r in reps]})
        return 0
    for r in reps:
        print(f"  report of {r['run']} ({r['status']}): {r['html']}" + (f"  PDF: {r['pdf']}" if r["pdf"] else ""))
    return 0


def cmd_campaign(args) -> int:
    """Many runs of one test over grids and Monte-Carlo draws, on dask.distributed (docs/campaigns.md)."""
    from .errors import ConfigError
    from .procedures.campaign import run_campaign

    if args.workers is not None and args.workers < 0:
        raise ConfigError(f"--workers {args.workers} is out of range: 0 (in this process) or more")
    if args.workers is not None and args.scheduler:
        raise ConfigError("--workers sizes the local cluster; with --scheduler the scheduler's workers run the runs")
    _announce_compile(args)
    res = run_campaign(args.campaign, workers=args.workers, scheduler=args.scheduler, output=args.output,
                       name=args.name, overwrite=args.overwrite, figures=not args.no_figures, quiet=args.quiet)
    files = [res["table"], *res["figures"]]
    own = {k: res[k] for k in ("runs", "completed", "failed", "skipped", "table", "figures", "summary",
                               "stable_fraction", "dashboard")}
    if args.json:
        _emit("campaign", own, output=res["table"], files=files,
              config={"campaign": args.campaign, "name": res["name"], "base": res["kind"], "folder": res["folder"],
                      "workers": res["workers"], "scheduler": args.scheduler},
              timing={"wall_s": res["wall_s"], "runs_per_s": res["runs_per_s"]})
        return 0
    print(f"campaign {res['name']}: {res['runs']} runs, {res['completed']} completed, {res['failed']} failed, "
          f"{res['skipped']} finished before")
    for comp, f in res["stable_fraction"].items():
        print(f"  {comp:<14} stable {100 * f:5.1f} %")
    for idx, per in res["summary"].items():
        cells = "  ".join(f"{c} {_fmt(v['mean'], '.3g')}/{_fmt(v['p95'], '.3g')}/{_fmt(v['max'], '.3g')}"
                          for c, v in per.items())
        print(f"  {idx:<24} mean/p95/max: {cells}")
    for f in files:
        print(f"  file: {f}")
    return 0


def cmd_config(args) -> int:
    from .config import describe

    print(describe())
    return 0


# ------------------------------------------------------------------------------------------------------- parser
_ARGV: list = []


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line with a pointer to --help, exit status 1 (bad input)."""

    def error(self, message):
        prog = self.prog
        if prog == "marths":  # an unknown option of a command is reported by the top parser: point to the command
            cmd = next((a for a in _ARGV if not a.startswith("-")), None)
            if cmd in _COMMANDS:
                prog = f"marths {cmd}"
        self.exit(1, f"marths: error: {message} (see '{prog} --help')\n")


def _benchmark_compensation(name: str):
    """--compensator: ``sample`` (the benchmark's own), ``none``, a registered compensator, or a TOML file whose
    [compensation] section (with its option tables) is used."""
    from . import registry
    from .errors import ConfigError

    if name == "sample":
        return None
    if name.endswith(".toml"):
        import tomllib

        path = Path(name)
        if not path.is_file():
            raise ConfigError(f"--compensator {name}: no such file")
        try:
            table = tomllib.loads(path.read_text()).get("compensation")
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"--compensator {name}: not a TOML file ({exc})") from None
        if not isinstance(table, dict):
            raise ConfigError(f"--compensator {name}: the file has no [compensation] section")
        return table
    if name not in registry.names("compensator"):
        raise ConfigError(f"--compensator {name!r} is not one of: sample, {', '.join(registry.names('compensator'))}, "
                          f"or a TOML file with a [compensation] section")
    return {"mode": name}


def cmd_benchmark(args) -> int:
    """The community's RTHS benchmarks (docs/benchmarks.md): vrths (one actuator, J1-J9) and marths (the two-actuator
    coupler on a planar frame, J1-J10 per channel)."""
    from .errors import ConfigError

    name = args.benchmark
    if args.perturbed < 0:
        raise ConfigError(f"--perturbed {args.perturbed} is out of range: 0 or more perturbed plants")
    if name == "vrths":
        from .benchmark import vrths as bm

        case = 1 if args.case is None else args.case
        bm.case_matrices(case)   # a bad --case is one line before anything runs
        label = args.compensator or "sample"
        title = f"vRTHS benchmark (Silva et al. 2020), case {case}"
        fs = bm.FS_HZ
    else:
        from .benchmark import multiaxial as bm

        if args.case is not None:
            raise ConfigError("--case applies to the vrths benchmark only (the multi-axial benchmark has one "
                              "partition)")
        case = None
        label = args.compensator or "ff"
        if label == "sample":
            raise ConfigError("--compensator sample: the multi-axial benchmark's sample controller is not public "
                              "(docs/benchmarks.md); use ff (default), ff+fb or any registered compensator")
        title = "multi-axial RTHS benchmark (Condori Uribe et al. 2023)"
        fs = 1.0 / bm.DT
    comp = _benchmark_compensation(label)
    scale = bm.SCALE if args.scale is None else args.scale
    record = args.record or "elcentro"
    _announce_compile(args)
    _say(args, f"{title}: {bm.record_name(record)} x {scale:g}, compensator {label}, noise {args.noise}, {fs:g} Hz")
    pct = f"{100 * scale:g}".replace(".", "p")
    head = f"vrths_case{case}" if name == "vrths" else "marths_bmk"
    stem = args.name or f"{head}_{Path(bm.record_name(record)).stem}_{pct}pct_{Path(label).stem}"
    kw = dict(record=record, scale=scale, compensation=comp, compensator=label, noise=args.noise != "none",
              seed=args.seed or 0, perturbed=args.perturbed, duration=args.duration,
              output_dir=args.output or "marths_output", name=stem, figures=not args.no_figures,
              overwrite=args.overwrite, progress=_Progress(1.0 / fs, enabled=not args.quiet),
              plant_progress=_Progress(1.0, enabled=not args.quiet, what="perturbed plants", unit="plants"))
    res = bm.run_benchmark(case, **kw) if name == "vrths" else bm.run_benchmark(**kw)
    files = [res["output"], *res["figures"]]
    cfg = {"benchmark": name, "case": case, "record": res["record"], "scale": scale, "compensator": label,
           "noise": args.noise, "seed": args.seed or 0, "dt": 1.0 / fs}
    if args.json:
        keep = {k: v for k, v in res.items() if k not in ("output", "figures")}
        _emit("benchmark", keep, output=res["output"], files=files, config=cfg, passed=res["stable"])
        return 2 if res["aborted"] else 0
    ref = res.get("table3")
    where = f", case {case}" if case else ""
    print(f"{title}{where}, {res['record']} x {scale:g}, compensator {label}"
          + (" (ABORTED: " + str(res["abort_reason"]) + ")" if res["aborted"] else ""))
    print(f"  {'':4} {'value':>22} {'unit':>4}" + (f" {'Table 3':>8}" if ref else "") + "  criterion")

    def fmt(v):
        if isinstance(v, (list, tuple)):
            return " ".join(_fmt(x, ".2f") for x in v)
        return _fmt(v, ".2f")

    for j in bm.CRITERIA:
        line = f"  {j:4} {fmt(res['criteria'][j]):>22} {bm.UNITS[j]:>4}"
        if ref:
            line += f" {ref[j]:8.1f}"
        chans = getattr(bm, "CHANNELS", {}).get(j)
        print(line + f"  {bm.DESCRIPTIONS[j]}" + (f" [{', '.join(chans)}]" if chans else ""))
    print(f"  stable: {'yes' if res['stable'] else 'NO'}")
    pert = res.get("perturbed")
    if pert:
        print(f"  {pert['count']} perturbed plants: stable {100 * pert['stable_fraction']:.0f} %")
        for j in bm.CRITERIA:
            print(f"    {j:4} mean {fmt(pert[j]['mean']):>22}  max {fmt(pert[j]['max']):>22} {bm.UNITS[j]}")
    for f in files:
        if f is not None:
            print(f"  file: {f}")
    return 2 if res["aborted"] else 0

def _writes(p, what: str, default_dir: str = "marths_output", figures: bool = True, json_help: str | None = None):
    """The options every command that writes files has."""
    p.add_argument("--output", metavar="DIR", help=f"folder for {what} (default {default_dir}); a path ending in the "
                   "file's suffix is that file")
    p.add_argument("--name", metavar="STEM", help="file stem (default: one that encodes every choice of the test)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file of the same name (default: "
                   "the next free numbered name, STEM_2, STEM_3, ...)")
    if figures:
        p.add_argument("--no-figures", action="store_true", help="write no PNG figures")
    p.add_argument("--json", action="store_true", help=json_help or "print one JSON object on stdout (docs/cli.md)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress or messages on stderr")


def _scenario(p):
    p.add_argument("config", nargs="?", help="TOML test description (every key: 'marths config')")
    p.add_argument("--record", help="built-in record (elcentro_1940_ns, northridge_1994_sylmar_ns, kobe_1995_kjma_ns; "
                   "aliases elc, nor, kob) or a PEER .AT2 / one-column file")
    p.add_argument("--scale", type=float, help="factor on the record's accelerations (0.1 = 10 %% of PGA)")
    p.add_argument("--duration", type=float, help="seconds of the record to run (default: all of it)")
    p.add_argument("--seed", type=int, help="seed of the plant's sensor noise (default 0)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="marths", description="Real-time hybrid simulation (RTHS, maRTHS) of structures with a "
                "virtual lab behind every block; the thesis Chapter 7 test by default. docs/cli.md describes the "
                "conventions every command follows.")
    p.add_argument("--version", action="version", version=f"marths {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("run", help="run a hybrid test (default: El Centro 10 %%, ff+fb, virtual LBCB)",
                       description="Run a hybrid test. With no arguments: the thesis Chapter 7 test, El Centro at "
                       "10 % of PGA, feedforward-feedback compensation, on the virtual small-scale LBCB. A TOML file "
                       "describes any test (examples/); the flags override it.")
    _scenario(r)
    r.add_argument("--compensation", help="outer-loop compensation: none, ff, ff+fb (default), lti, or a plug-in")
    r.add_argument("--controller", help="controller file from 'marths design' (compensators designed from data)")
    r.add_argument("--setup", help="setup: platform (default), actuators, coupler2, planar3, or a plug-in")
    r.add_argument("--plant", help="plant: identified (default) or physical virtual LBCB, lti, network, or a "
                   "plug-in")
    r.add_argument("--target", metavar="HOST:PORT", help="the network plant's target ('marths target' or a lab's "
                   "real-time box, docs/network.md); implies --plant network")
    r.add_argument("--specimen", help="specimen of the virtual LBCB: linear (default) or steel-column (physical "
                   "plant)")
    r.add_argument("--integrator", help="integration scheme of the numerical substructure (default rk4; "
                   "'marths simulate --integrator list')")
    r.add_argument("--pace", action="store_true", help="pace the loop against the wall clock (each step at its "
                   "deadline, re-based after a miss)")
    r.add_argument("--realtime", action="store_true", help="--pace with the real-time settings the system permits "
                   "(SCHED_FIFO, locked memory, a CPU of its own, the CPUs kept out of idle states; docs/realtime.md)")
    r.add_argument("--shield", action="store_true", help="with --realtime: move every other process off the loop's "
                   "CPU while the run lasts, put back after (a machine without an isolated core; docs/realtime.md)")
    r.add_argument("--live", action="store_true", help="serve the operator's console of the run (docs/console.md): "
                   "prints its URL with its token on stderr, paces the loop and waits for the operator's arm and "
                   "start on the page")
    r.add_argument("--live-port", type=int, metavar="P", help="with --live: the console's TCP port (default 8050; "
                   "0: any free port, printed)")
    r.add_argument("--live-host", metavar="H", help="with --live: the address the console listens on (default "
                   "127.0.0.1, loopback only)")
    r.add_argument("--autostart", action="store_true", help="with --live: start at once instead of waiting for the "
                   "operator")
    _writes(r, "the record and the figures")
    r.set_defaults(func=cmd_run)

    tg = sub.add_parser("target", help="serve a plant over UDP to 'marths run --plant network' (the real-time "
                        "network target)",
                        description="Serve the plant of a test (its [plant] model: identified, physical, lti or a "
                        "plug-in, with its [daq] and [[faults]]) to one network client at a time over UDP, in the "
                        "message of docs/network.md (protocol version 1): a hello resets the plant, each command "
                        "advances it one sample and is answered with its readings and a status word. Prints "
                        "'marths target: listening on HOST:PORT ...' once listening; stops on SIGTERM or Ctrl-C, or "
                        "after --max-idle-s without a datagram.")
    tg.add_argument("config", nargs="?", help="TOML test description (the same file the client runs)")
    tg.add_argument("--port", type=int, default=47300, help="UDP port (default 47300; 0: any free port, printed)")
    tg.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1, loopback only)")
    tg.add_argument("--max-idle-s", type=float, help="stop after this many seconds without a datagram (default: "
                    "never)")
    tg.add_argument("--plant", help="plant served: identified (default), physical, lti or a plug-in")
    tg.add_argument("--specimen", help="specimen of the virtual LBCB: linear (default) or steel-column")
    tg.add_argument("--setup", help="setup the plant is built for (default platform)")
    tg.add_argument("--seed", type=int, help="seed of the plant's sensor noise (default 0)")
    tg.add_argument("--drop", type=float, default=0.0, help="fault injection: drop each reply with this "
                    "probability, 0-1 (default 0)")
    tg.add_argument("--delay-ms", type=float, default=0.0, help="fault injection: send each reply that is not "
                    "dropped this many ms late (default 0)")
    tg.add_argument("--faults-from", type=float, default=0.0, metavar="S", help="fault injection: from this time "
                    "of each session's plant time, s (default 0: from the first command)")
    tg.add_argument("--fault-seed", type=int, default=0, help="seed of the dropped replies (default 0)")
    tg.add_argument("--json", action="store_true", help="print one JSON object on stdout when it stops (the "
                    "listening line then goes to stderr)")
    tg.add_argument("--quiet", "-q", action="store_true", help="no messages on stderr (the listening line is "
                    "still printed)")
    tg.set_defaults(func=cmd_target)

    cmp_ = sub.add_parser("compare", help="run several compensators on the same test (default none, ff, ff+fb: "
                          "Tables 7.2/7.3)",
                          description="Run each compensator on one test (the Chapter 7 test or a TOML file) and print "
                          "one table: NPAE, NRMSE, tracking indicator, FEI amplitude and phase, delay, peak "
                          "cross-talk, stable; the default three are the modes of thesis Tables 7.2/7.3, printed "
                          "beside the thesis's figures where the scenario is the thesis's.")
    _scenario(cmp_)
    cmp_.add_argument("--compensators", metavar="A,B,C", help="registered compensators to compare, separated by "
                      "commas (default none,ff,ff+fb); their options come from the file's [compensation.<name>]")
    cmp_.add_argument("--benchmark", choices=("vrths",), help="compare on a built-in benchmark's test instead "
                      "(vrths case 1; its sample controller is 'lti'; docs/benchmarks.md)")
    cmp_.add_argument("--plant", help="plant (default identified)")
    cmp_.add_argument("--specimen", help="specimen (default linear)")
    cmp_.add_argument("--setup", help="setup (default platform)")
    cmp_.add_argument("--integrator", help="integration scheme (default rk4)")
    _writes(cmp_, "the records and the comparison figure", json_help="print one JSON object {mode: summary, ..., "
            "compensators: {name: {npae_pct, nrmse_pct, delay_ms, fei_amplitude, fei_phase_deg, stable, ...}}, figure, "
            "command, version, files, config}")
    cmp_.set_defaults(func=cmd_compare)

    st = sub.add_parser("site", help="serve the experimental side of a test to OpenSees (genericClient) over "
                        "OpenFresco's protocol", description="Listen for one OpenFresco client (OpenSees's "
                        "genericClient element, openseespy included) and serve it the experimental side of a test: "
                        "setup, compensator, plant, executive and record, as in 'marths run'. Each trial "
                        "displacement is imposed (step: ramp and hold; realtime: one loop step) and the measured "
                        "forces go back. Default: the Chapter 7 test's u_x (mm, kN) to a one-DOF client "
                        "(docs/openfresco.md).")
    st.add_argument("config", nargs="?", help="TOML test description; its [site] section maps the client's DOFs "
                    "('marths config')")
    st.add_argument("--port", type=int, help="TCP port (default 8090; 0: any free port, printed)")
    st.add_argument("--host", help="address to listen on (default 127.0.0.1, loopback only)")
    st.add_argument("--mode", choices=("step", "realtime"), help="step (ramp and hold each trial, default) or "
                    "realtime (each trial one loop step)")
    st.add_argument("--plant", help="plant (default identified)")
    st.add_argument("--compensation", help="outer-loop compensation (default ff+fb)")
    st.add_argument("--seed", type=int, help="seed of the plant's sensor noise (default 0)")
    _writes(st, "the record and the figures", json_help="print one JSON object on stdout: the run summary of "
            "'marths run --json' with 'site' (client, sizes, dofs, map, stiffness, actions, trials, commits, "
            "refused, ended)")
    st.set_defaults(func=cmd_site)

    co = sub.add_parser("console", help="the operator's console: browse the run records of a folder in a local "
                        "web page", description="Serve the operator's console without a run: a local web page "
                        "that lists the run records of a folder, shows one record's figures, metrics, "
                        "configuration and status (what 'marths inspect' prints) and overlays several runs. Prints "
                        "its URL, with its token, on stderr; a request without the token is refused. 'marths run "
                        "--live' serves the same page with the live view of a run (docs/console.md).")
    co.add_argument("--runs", default="marths_output", metavar="DIR", help="folder of the run records (default "
                    "marths_output)")
    co.add_argument("--port", type=int, default=8050, help="TCP port (default 8050; 0: any free port, printed)")
    co.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1, loopback only)")
    co.set_defaults(func=cmd_console)

    sm = sub.add_parser("simulate", help="run the numerical model alone under a record (reference response)",
                        description="Integrate the reference structure under a ground motion with any integrator "
                        "and write its record.")
    _scenario(sm)
    sm.add_argument("--structure", help="sdof, shear-building, matrices, opensees (or a plug-in)")
    sm.add_argument("--stories", type=int, help="stories of the shear building")
    sm.add_argument("--integrator", help="scheme name, or 'list' to print them")
    sm.add_argument("--rho-inf", type=float, help="spectral radius at infinity (kr-alpha, hht, alpha-os)")
    sm.add_argument("--dt", type=float, help="step, s (default 0.001)")
    sm.add_argument("--no-record", action="store_true", help="write no record")
    _writes(sm, "the record", figures=False)
    sm.set_defaults(func=cmd_simulate)

    idf = sub.add_parser("identify", help="random test on the virtual LBCB, FRFs and fitted models (Chapter 5)",
                         description="Run the multi-input random test, estimate the MIMO FRF and coherence, fit and "
                         "realize the Cartesian model, and write the identification file (SYSID.h5) with its "
                         "figures.")
    idf.add_argument("--plant", choices=("identified", "physical"), default="identified",
                     help="virtual LBCB to identify (default identified)")
    idf.add_argument("--specimen", choices=("linear", "steel-column", "none"), default="linear",
                     help="specimen on the platform (default linear; none: the bare platform)")
    idf.add_argument("--duration", type=float, help="seconds of random excitation (default 300)")
    idf.add_argument("--seed", type=int, default=0, help="seed of the excitation and the noise (default 0)")
    idf.add_argument("--output-dir", help=argparse.SUPPRESS)
    _writes(idf, "the identification file and its figures")
    idf.set_defaults(func=cmd_identify)

    dsg = sub.add_parser("design", help="feedforward and LQG from an identification file (Chapter 6)",
                         description="Design the inverse-based feedforward and the LQG regulator from SYSID.h5 and "
                         "write the controller file (default next to it: <sysid>_controller.h5).")
    dsg.add_argument("sysid", help="file written by 'marths identify'")
    dsg.add_argument("--ltr-q", type=float, help="loop-transfer-recovery parameter q (6.47)-(6.49)")
    dsg.add_argument("--feedback", choices=("lqg", "hinf"), default="lqg", help="the feedback designed on the "
                     "identified model: lqg (Section 6.4, default) or hinf (H-infinity mixed sensitivity; "
                     "docs/compensators.md)")
    _writes(dsg, "the controller file and its figures", default_dir="the identification file's folder")
    dsg.set_defaults(func=cmd_design)

    cal = sub.add_parser("calibrate", help="calibrate command and sensors of the virtual LBCB (Section 4.4)",
                         description="Run the ramp-hold calibration of thesis Section 4.4 on a virtual LBCB with "
                         "geometric errors, fit the command and sensor corrections and write the calibration file.")
    cal.add_argument("--preset", help="platform preset: small-lbcb (default), full-scale-lbcb, hexapod")
    cal.add_argument("--joint-error", type=float, default=0.3, help="std of the rig's joint-position errors, mm "
                     "(default 0.3)")
    cal.add_argument("--gain-error", type=float, default=0.005, help="std of the sensors' relative gain errors "
                     "(default 0.005)")
    cal.add_argument("--error-seed", type=int, default=1, help="seed of the rig's errors (default 1)")
    cal.add_argument("--seed", type=int, default=0, help="seed of the measurement noise (default 0)")
    _writes(cal, "the calibration file (default calibration_<preset>.json)", figures=False)
    cal.set_defaults(func=cmd_calibrate)

    k = sub.add_parser("kinematics", help="strokes, Jacobian and condition number of a platform at a pose",
                       description="Inverse kinematics and Jacobian (thesis Chapter 4) of a platform's actuators or "
                       "sensors at a Cartesian pose.")
    g = k.add_mutually_exclusive_group()
    g.add_argument("--preset", help="platform preset: small-lbcb (default), full-scale-lbcb, hexapod")
    g.add_argument("--geometry", help="TOML file with a platform geometry")
    k.add_argument("--joints", choices=("actuators", "sensors"), default="actuators", help="which joints (default "
                   "actuators)")
    k.add_argument("--pose", default="0,0,0,0,0,0", help="ux,uy,uz,rx,ry,rz in mm and degrees (default home)")
    k.add_argument("--control-point", help="dx,dy,dz (mm): control the platform about this point, offset from the "
                   "preset's motion center in the platform frame (e.g. 0,0,-228.6 for mid-height of the specimen)")
    k.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    k.add_argument("--quiet", "-q", action="store_true", help="no messages on stderr")
    k.set_defaults(func=cmd_kinematics)

    cp = sub.add_parser("capacity", help="flow demand vs pump and valve capacity of a recorded run (7.24-7.30)",
                        description="The flow each servo-valve and the pump must deliver for a recorded run (thesis "
                        "eqs. 7.24-7.30), against their capacities; best on a physical-plant run.")
    cp.add_argument("run", help="HDF5 record of a run")
    cp.add_argument("--figure", help=argparse.SUPPRESS)      # the old spelling of --output/--name
    cp.add_argument("--no-figure", action="store_true", help=argparse.SUPPRESS)
    _writes(cp, "the figure", default_dir="the record's folder")
    cp.set_defaults(func=cmd_capacity)

    pc = sub.add_parser("plant-check", help="physical plant's actuators vs their identified transfer functions",
                        description="Small-signal frequency response of each actuator of the physics-based virtual "
                        "LBCB against its identified transfer function (5.115)-(5.120); exit 1 when one is out of "
                        "tolerance.")
    pc.add_argument("--method", choices=("simulation", "linear"), default="simulation",
                    help="simulated small multisines through the nonlinear model (default) or its linearization")
    pc.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    pc.add_argument("--quiet", "-q", action="store_true", help="no messages on stderr")
    pc.set_defaults(func=cmd_plant_check)

    ins = sub.add_parser("inspect", help="what a marths file is: kind, status, configuration, channels, metrics",
                         description="Print what a marths file (run record, identification, controller or "
                         "calibration file) is: kind, status and reason, configuration, channels with their units "
                         "and columns, samples, metrics, figures.")
    ins.add_argument("file", help="a file written by marths")
    ins.add_argument("--json", action="store_true", help="print one JSON object on stdout (docs/cli.md)")
    ins.add_argument("--quiet", "-q", action="store_true", help="no messages on stderr")
    ins.set_defaults(func=cmd_inspect)

    pl = sub.add_parser("plot", help="re-plot a stored record (time, ssp, hysteresis, error, frf)",
                        description="Re-plot any stored run: time histories of chosen channels, synchronization "
                        "subspace plots, hysteresis of the specimen, tracking error, frequency response.")
    pl.add_argument("file", help="a run record (or an identification file, --kind frf)")
    pl.add_argument("--kind", choices=("time", "ssp", "hysteresis", "error", "frf"), default="time",
                    help="what to plot (default time)")
    pl.add_argument("--channels", nargs="+", help="channels (or channel:column) for --kind time")
    _writes(pl, "the figures", default_dir="the record's folder", figures=False)
    pl.set_defaults(func=cmd_plot)

    rp = sub.add_parser("report", help="one self-contained HTML report per run record (and PDF where Chromium is "
                        "installed)", description="Write the report of each test: one self-contained HTML file "
                        "(figures embedded, no external resource; readable on screen and printed) with the status and "
                        "the abort reason, configuration, plant, compensator, the tracking table with the thesis's "
                        "indices, every figure, timing and deadline statistics, interlock events and the state "
                        "trail; and its PDF where a headless Chromium is on PATH (docs/report.md).")
    rp.add_argument("runs", nargs="+", metavar="RUN.h5", help="run records (one report each)")
    rp.add_argument("--pdf", action=argparse.BooleanOptionalAction, default=None, help="--pdf: also print each "
                    "report to PDF (exit 1 when no chromium, chromium-browser or google-chrome is on PATH); "
                    "--no-pdf: HTML only; default: a PDF where one is found")
    rp.add_argument("--no-figures", action="store_true", help="embed no figures (a quick report of the numbers)")
    _writes(rp, "the reports (<record stem>_report.html)", default_dir="the record's folder", figures=False)
    rp.set_defaults(func=cmd_report)

    bm = sub.add_parser("benchmark", help="the community's RTHS benchmarks built in: vrths (Silva et al. 2020), "
                        "marths (Condori Uribe et al. 2023)",
                        description="Run a public RTHS benchmark with its own plant, DAQ, structure and criteria: "
                        "vrths, the virtual RTHS benchmark (one actuator, a 3-story frame, four partitioning cases, "
                        "J1-J9), or marths, the multi-axial RTHS benchmark (two actuators on a coupler driving a node "
                        "of a planar frame, J1-J10 per channel); docs/benchmarks.md. Any marths compensator can be "
                        "run on either.")
    bm.add_argument("benchmark", choices=("vrths", "marths"), help="which benchmark")
    bm.add_argument("--case", type=int, help="vrths: partitioning case 1-4 (default 1)")
    bm.add_argument("--record", help="elcentro (default), kobe, morganhill (the benchmark's records) or a file")
    bm.add_argument("--scale", type=float, help="factor on the record (default 0.4, as the paper's Table 3)")
    bm.add_argument("--compensator", help="vrths: sample (its PI + phase lead, default); marths: ff (default; its "
                    "sample controller is not public); or none, a registered compensator (lti, ff+fb, mcs, ...), or "
                    "a TOML file with a [compensation] section")
    bm.add_argument("--noise", choices=("default", "none"), default="default", help="the DAQ's sensor and "
                    "load-cell noise (default: the package's powers)")
    bm.add_argument("--seed", type=int, help="seed of the noise and of the perturbed plants (default 0)")
    bm.add_argument("--perturbed", type=int, default=0, help="also run N plants drawn from the benchmark's "
                    "parametric uncertainty and give each criterion's mean and max")
    bm.add_argument("--duration", type=float, help="seconds of the record to run (default: all of it)")
    _writes(bm, "the record and the figures")
    bm.set_defaults(func=cmd_benchmark)

    cg = sub.add_parser("campaign", help="many runs of one test over grids and Monte-Carlo draws, on Dask "
                        "(docs/campaigns.md)",
                        description="Run a campaign file: a base test (a run configuration or a benchmark) and the "
                        "axes to vary (grid lists, Monte-Carlo distributions) on dask.distributed; one record per "
                        "run, one results table (Parquet), summary figures. A rerun skips the finished runs and "
                        "retries the failed ones.")
    cg.add_argument("campaign", help="campaign file (TOML; docs/campaigns.md)")
    cg.add_argument("--workers", type=int, help="workers of the local Dask cluster (default: this machine's CPUs; "
                    "0: every run in this process, without Dask)")
    cg.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (tcp://HOST:PORT) whose "
                    "workers run the runs, instead of a local cluster")
    _writes(cg, "the campaign's folder (DIR/NAME: records, results table, figures)")
    cg.set_defaults(func=cmd_campaign)

    c = sub.add_parser("config", help="every configuration key with its default and allowed range",
                       description="Print every configuration key with its default, unit and allowed range, and "
                       "every registered setup, plant, substructure, compensator and integrator with its options.")
    c.set_defaults(func=cmd_config)
    return p


_COMMANDS = ("run", "compare", "simulate", "identify", "design", "calibrate", "kinematics", "capacity",
             "plant-check", "inspect", "plot", "config", "target", "site", "report", "campaign", "console")


def main(argv=None) -> int:
    from .config import NOTES

    NOTES.clear()        # a command says its own notes, not those of whatever ran before it in this process
    parser = build_parser()
    _ARGV[:] = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 0
        return args.func(args)
    except MarthsError as exc:
        sys.stderr.write(f"marths: error: {' '.join(str(exc).split())}\n")
        return 1
    except KeyboardInterrupt:
        sys.stderr.write("marths: interrupted\n")
        return 130
    except BrokenPipeError:  # `marths ... | head`: the reader has gone; end quietly
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except OSError:
            pass
        return 0


if __name__ == "__main__":
    sys.exit(main())
