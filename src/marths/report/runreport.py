"""The report of a test (``marths report RUN.h5``): one self-contained HTML page per run record, and its PDF where a
headless Chromium is installed (:mod:`marths.report.pdf`).

What the page holds, in order (every number read from the record, every quantity with its unit):

* the **status** at the top — completed, ABORTED with the reason and the interlock, or incomplete (a record cut
  short) — and the result at a glance (NPAE and NRMSE (7.22)-(7.23) of each driven DOF, steps, deadline misses);
* **1 Configuration**: the ground motion, the loop, the setup, the structure, the compensation, the interlocks and
  their limits, the executive's ramps (every key of the configuration is in Appendix A);
* **2 Plant**: model and class, specimen, noise, DAQ, the channels with their units, what the plant reported;
* **3 Compensator**: mode and class, the design figures (condition numbers, fit, states, spectral radius, ...), the
  embedded state space, the controller file a run used;
* **4 Tracking**: the assessment indices of thesis 2.6 per driven DOF (``info.assessment``: NRMSE with its three
  normalizations, NPAE, tracking and amplitude indicators, FEI amplitude and phase, delay), the thesis's Table
  7.2/7.3 beside them for its scenario, the cross-talk and RMS errors of every DOF (``metrics``), HSEM and EEI
  (``info.energy``);
* **5 Figures** (PNG, embedded): per driven DOF the time history, the synchronization subspace plot, the hysteresis
  of the specimen, the tracking error and the frequency response (:func:`marths.report.plot.plot_record`); every
  DOF of the setup (the held ones show the cross-talk); the flow demand against the pump and the valves
  (:func:`marths.report.capacity.plot_capacity`) for a run on the physical plant;
* **6 Timing**: step compute time (median, p99, p99.9, max), real-time factor, deadline misses, lateness and jitter
  of a paced run, the real-time settings it asked for and those the system refused, and the figure of the per-step
  compute time and lateness (channel ``step_timing``);
* **7 Executive**: the final state, the interlock that ended or held the run, the interlock events and the state
  trail (every transition with its step, time and reason);
* **Appendix A**: every configuration key with its value and meaning.

Self-contained: one file, the figures embedded as base64 PNG, the style inline, no script, no reference to another
file or to the network; readable on screen and printed (A4, its own print style).

Files (:func:`report_paths`): ``<record stem>_report.html`` beside the record (``--output DIR``: in DIR; ``--name``:
that stem; an ``--output`` ending in ``.html``: that file), the PDF of the same stem beside it; an existing file is
never overwritten: the first stem free for both the HTML and the PDF is taken (``_report_2``), unless
``overwrite``.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html as _html
import json
import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._version import __version__
from ..errors import ConfigError, MarthsError
from ..store.inspect import _get

__all__ = ["REPORT_SUFFIX", "build_report", "report_paths", "write_report", "write_reports", "check_run_file"]

#: the stem added to the record's for the default report name
REPORT_SUFFIX = "_report"

_STATE_CODES = {2: "ramp-in", 3: "running", 4: "holding", 5: "ramp-out"}
_NORMAL_REASONS = ("blocks reset, first reading taken", "start", "ramped in", "end of the record", "at rest")

#: (key of info.assessment, header, unit: None = the DOF's unit squared)
_ASSESSMENT = (
    ("npae_pct", "NPAE (7.22)", "%"),
    ("nrmse_range_pct", "NRMSE range (7.23)", "%"),
    ("nrmse_rms_pct", "NRMSE rms (2.116)", "%"),
    ("nrmse_peak_pct", "NRMSE peak (2.116)", "%"),
    ("tracking_indicator", "tracking indicator TI", None),
    ("amplitude_indicator_deg", "amplitude indicator θpc", "deg"),
    ("fei_amplitude", "FEI amplitude A (2.108)", "–"),
    ("fei_phase_deg", "FEI phase φ (2.109)", "deg"),
    ("delay_ms", "delay (cross-correlation)", "ms"),
)

_TIMING = (
    ("step_us_median", "loop step compute time, median", "µs"),
    ("step_us_p99", "loop step compute time, p99", "µs"),
    ("compute_us_p999", "loop step compute time, p99.9", "µs"),
    ("compute_us_max", "loop step compute time, max", "µs"),
    ("realtime_factor", "real-time factor (test time / compute time)", "–"),
    ("deadline_misses", "deadlines missed", "steps"),
    ("longest_miss_run", "longest run of consecutive misses", "steps"),
    ("lateness_us_p50", "lateness of the step start, median", "µs"),
    ("lateness_us_p99", "lateness of the step start, p99", "µs"),
    ("lateness_us_max", "lateness of the step start, max", "µs"),
    ("step_gap_us_min", "spacing of consecutive steps, min", "µs"),
    ("step_gap_us_max", "spacing of consecutive steps, max", "µs"),
    ("jitter_us_p99", "jitter |spacing − period|, p99", "µs"),
)

#: interlock -> (its limit key, the limit's unit)
_INTERLOCKS = (
    ("stroke", None, "the setup's stroke ranges"),
    ("velocity", "velocity_limit", "stroke units/s"),
    ("force", "force_limit", "load-cell units"),
    ("tracking", "tracking_limit", "DOF units (rotations deg)"),
    ("non_finite", None, ""),
    ("stuck_sensor", "stuck_samples", "samples"),
    ("plant_health", None, "the plant's own"),
    ("deadline", "deadline_misses", "consecutive misses"),
)

#: what a plant reports of a run (info.plant), with units
_PLANT_INFO = {"model": ("plant class", ""), "column_peak_z": ("largest |z| of the column's hinges", "–"),
               "specimen_work": ("work done on the specimen", "kN mm = J"),
               "min_supply_pressure": ("lowest supply pressure", "MPa"),
               "valve_saturation": ("fraction of the sub-steps each valve drive spent at its ±100 % limit",
                                    "– (per actuator)")}


# ------------------------------------------------------------------------------------------------------ helpers
def _e(x) -> str:
    return _html.escape(str(x), quote=True)


def _num(v, digits: int = 4) -> str:
    """A value as printed in the report: numbers to ``digits`` significant digits, None as an em dash."""
    if v is None:
        return "—"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return f"{v:.{digits}g}" if math.isfinite(v) else "n/a"
    if isinstance(v, (list, tuple)):
        return ", ".join(_num(x, digits) for x in v) if len(v) else "none"
    return str(v)


def _value(v) -> str:
    """Any configuration value as text (lists and tables as compact JSON)."""
    if v is None:
        return "(derived)"
    if isinstance(v, (dict, list)):
        return json.dumps(v, separators=(", ", ": "), default=str)
    return _num(v, 6) if isinstance(v, (float, int)) and not isinstance(v, bool) else _num(v)


def _td(v, key: str | None = None, cls: str = "num", digits: int = 4) -> str:
    k = f' data-key="{_e(key)}"' if key else ""
    return f'<td class="{cls}"{k}>{_e(_num(v, digits))}</td>'


def _table(head, rows, cls: str = "", caption: str | None = None) -> str:
    h = "".join(f"<th>{c}</th>" for c in head)
    body = "".join(f"<tr>{''.join(r)}</tr>" for r in rows)
    cap = f"<caption>{caption}</caption>" if caption else ""
    return f'<table class="{cls}">{cap}<thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>'


def _kv(rows, cls: str = "kv") -> str:
    """A table of (quantity, value html, unit) rows."""
    out = [[f"<th>{_e(q)}</th>", v, f'<td class="unit">{_e(u)}</td>'] for q, v, u in rows]
    return _table(["quantity", "value", "unit"], out, cls)


def _txt(v) -> str:
    return f"<td>{_e(_num(v))}</td>"


def _unit_sq(unit: str) -> str:
    return f"{unit}²" if unit else "–"


def _display_unit(unit: str) -> str:
    return "deg" if unit == "rad" else unit


def check_run_file(path) -> Path:
    """``path`` when it is a marths run record; else :class:`~marths.errors.ConfigError`, one line naming the file
    (missing, not a marths file, an identification, controller or calibration file)."""
    from ..store.common import KIND_RUN, KINDS
    from ..store.inspect import file_kind

    path = Path(path)
    kind = file_kind(path)
    if kind != KIND_RUN:
        raise ConfigError(f"'{path}' is a marths {KINDS[kind].label}, not a run record: marths report takes the "
                          "record of a test (written by marths run, compare, site or benchmark)")
    return path


# ------------------------------------------------------------------------------------------------------ figures
@dataclass
class _Figure:
    id: str
    caption: str
    png: bytes
    wide: bool = True


@dataclass
class _Figures:
    items: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    notes_only: bool = False     # --no-figures: the analyses without their figures

    def add(self, fid: str, caption: str, path: Path, wide: bool = True) -> None:
        self.items.append(_Figure(fid, caption, Path(path).read_bytes(), wide))


def _fig_dofs(rec: dict) -> list[str]:
    names = list(rec["dofs"])
    act = [d for d in rec["active_dofs"] if d in names]
    return act or names[:1]


_KIND_CAPTIONS = {
    "time": "{d} time history: target, command and measured, with a close-up of the largest peak",
    "ssp": "{d} synchronization subspace plot: measured against target (the diagonal is perfect tracking)",
    "hysteresis": "{d} hysteresis of the specimen: force against displacement, true and measured, with the energy "
                  "each loop encloses",
    "error": "{d} tracking error y − r against time, with NPAE and NRMSE",
    "frf": "{d} frequency response of the loop, measured / target (H1, Welch), with the coherence",
}


def _draw_all_dofs(rec: dict, path: Path, title: str) -> Path | None:
    """Target and measured of every DOF of the setup, one panel each (the held DOFs show the cross-talk)."""
    from .figures import _pyplot, save_figure

    data, ch = rec["data"], rec["channels"]
    if "target" not in data or "measured" not in data:
        return None
    r, y = np.asarray(data["target"], float), np.asarray(data["measured"], float)
    t = np.asarray(data["time"], float)[: len(r)]
    names = list(ch.get("target", {}).get("columns") or rec["dofs"])
    units = list(ch.get("target", {}).get("units") or [""] * len(names))
    n = min(r.shape[1], len(names))
    if n < 2:
        return None
    plt = _pyplot()
    rows = (n + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(10, 1.9 * rows + 0.9), sharex=True, squeeze=False)
    active = set(rec["active_dofs"])
    for j in range(rows * 2):
        ax = axes[j // 2, j % 2]
        if j >= n:
            ax.set_visible(False)
            continue
        unit = units[j] if j < len(units) else ""
        s = 180.0 / np.pi if unit == "rad" else 1.0
        ax.plot(t, s * r[:, j], "k", lw=0.9, label="target")
        ax.plot(t, s * y[:, j], "C0", lw=0.7, label="measured")
        du = _display_unit(unit)
        ax.set_ylabel(f"{names[j]} ({du})" if du else names[j], fontsize=8)
        ax.set_title(f"{names[j]}: {'driven' if names[j] in active else 'held'}", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("Time (s)", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, path, dpi=100)


def _draw_timing(rec: dict, path: Path, title: str) -> Path | None:
    """Per-step compute time against time and its histogram, with the period; the lateness of a paced run."""
    from .figures import _pyplot, save_figure

    st = rec["data"].get("step_timing")
    if st is None or np.size(st) == 0:
        return None
    st = np.asarray(st, float)
    cols = list(rec["channels"].get("step_timing", {}).get("columns") or [])
    jc = cols.index("compute") if "compute" in cols else 0
    jl = cols.index("lateness") if "lateness" in cols else (1 if st.shape[1] > 1 else None)
    t = np.asarray(rec["data"]["time"], float)[: len(st)]
    c = st[:, jc]
    ok = np.isfinite(c)
    if not ok.any():
        return None
    dt = _get(rec["config"], "loop", "dt")
    period = 1e6 * float(dt) if dt else None
    paced = bool(_get(rec["config"], "loop", "pace"))
    plt = _pyplot()
    ncol = 3 if paced and jl is not None else 2
    fig, axes = plt.subplots(1, ncol, figsize=(11, 3.4), squeeze=False)
    a0, a1 = axes[0, 0], axes[0, 1]
    a0.plot(t[ok], c[ok], ".", ms=1.2, color="C0")
    a0.set(xlabel="Time (s)", ylabel="compute time of the step (µs)", yscale="log")
    a0.set_title("compute time per step", fontsize=9)
    cc = c[ok]
    hi = max(float(cc.max()), period or 0.0)
    bins = np.logspace(np.log10(max(float(cc.min()), 0.1)), np.log10(max(hi, 1.0) * 1.05), 60)
    a1.hist(cc, bins=bins, color="C0", alpha=0.8)
    a1.set(xscale="log", yscale="log", xlabel="compute time of the step (µs)", ylabel="steps")
    for q, ls in ((50, "-"), (99, "--"), (99.9, ":")):
        v = float(np.percentile(cc, q))
        a1.axvline(v, color="k", ls=ls, lw=0.8, label=f"p{q:g} {v:.3g} µs")
    if period:
        a0.axhline(period, color="r", lw=1.0, label=f"period {period:g} µs")
        a1.axvline(period, color="r", lw=1.0, label=f"period {period:g} µs")
        a0.legend(fontsize=7, loc="upper right")
    a1.legend(fontsize=7, loc="upper right")
    a1.set_title("distribution of the compute time", fontsize=9)
    if ncol == 3:
        a2 = axes[0, 2]
        lat = st[:, jl]
        good = np.isfinite(lat)
        a2.plot(t[good], lat[good], ".", ms=1.2, color="C3")
        a2.set(xlabel="Time (s)", ylabel="lateness of the step start (µs)")
        a2.set_title("lateness against the deadline (paced)", fontsize=9)
    for a in axes[0]:
        a.grid(True, which="both", alpha=0.3)
        a.tick_params(labelsize=7)
    fig.suptitle(title, fontsize=9)
    return save_figure(fig, path, dpi=100)


def _capacity(rec: dict, figs: _Figures, tmp: Path, stem: str) -> dict | None:
    """The capacity analysis and its figure of a physical-plant run (None for another plant)."""
    if _get(rec["config"], "plant", "model") != "physical":
        return None
    from ..metrics.capacity import capacity_analysis
    from .capacity import plot_capacity

    data = rec["data"]
    if "actuator_stroke" not in data or "load_cell" not in data or len(data.get("time", [])) < 3:
        figs.notes.append("capacity: the record has no actuator strokes and load cells to analyse")
        return None
    try:
        res = capacity_analysis(data)
        if figs is not None and not figs.notes_only:
            p = plot_capacity(data, None, tmp / "capacity.png", f"{stem}: flow demand against capacity")
            figs.add("capacity", "Flow demand of the physical plant against the pump's supply and each servo-valve's "
                     "flow-pressure capacity (thesis 7.24-7.30, Figures 7.27-7.33)", p)
    except (ValueError, ConfigError) as exc:
        figs.notes.append(f"capacity: not analysed ({exc})")
        return None
    return res


def _draw_figures(path: Path, rec: dict, figures: bool) -> tuple[_Figures, dict | None]:
    """Every figure of the report (PNG bytes), and the capacity analysis of a physical-plant run."""
    from .plot import plot_record

    figs = _Figures(notes_only=not figures)
    n = len(rec["data"].get("time", []))
    stem = path.stem
    with tempfile.TemporaryDirectory(prefix="marths-report-") as tmpd:
        tmp = Path(tmpd)
        if not figures:
            figs.notes.append("no figures drawn (--no-figures)")
            return figs, _capacity(rec, figs, tmp, stem)
        if n < 2:
            figs.notes.append(f"the record holds {n} sample(s): nothing to plot")
            return figs, None
        dofs = _fig_dofs(rec)
        drawn: dict = {}
        for kind in ("time", "ssp", "hysteresis", "error", "frf"):
            try:
                drawn[kind] = plot_record(path, kind, output_dir=tmp, name=kind, dofs=dofs)
            except ConfigError as exc:
                figs.notes.append(f"{kind}: not drawn ({exc})")
        for i, d in enumerate(dofs):
            for kind, files in drawn.items():
                if i < len(files):
                    figs.add(f"{kind}-{d}", _KIND_CAPTIONS[kind].format(d=d), files[i],
                             wide=kind in ("time", "error"))
        p = _draw_all_dofs(rec, tmp / "dofs.png", f"{stem}: every DOF of the setup")
        if p is not None:
            figs.add("dofs", "Every DOF of the setup: target and measured (a held DOF's deviation from zero is the "
                     "cross-talk)", p)
        cap = _capacity(rec, figs, tmp, stem)
        p = _draw_timing(rec, tmp / "timing.png", f"{stem}: timing of the loop")
        if p is not None:
            figs.add("deadline", "Timing of every step: compute time against the period, its distribution with "
                     "p50, p99 and p99.9" + (", and the lateness of each step's start (paced)"
                                            if _get(rec["config"], "loop", "pace") else ""), p)
    return figs, cap


# ------------------------------------------------------------------------------------------------------ sections
def _status_banner(rec: dict, info: dict) -> str:
    st = rec["status"]
    ex = info.get("executive") or {}
    holds = [t for t in ex.get("trail") or [] if t.get("to") == "holding"]
    held = f" The test was held {len(holds)} time(s)." if holds else ""
    if st == "completed":
        steps = info.get("steps")
        text = ("<strong>COMPLETED</strong> — the test ran to the end of the record"
                + (f" ({steps} steps)" if steps is not None else "") + " and came to rest." + held)
        return f'<div class="status ok" id="status" data-status="completed">{text}</div>'
    if st == "aborted":
        il = ex.get("interlock")
        trip = next((t for t in ex.get("trail") or [] if t.get("to") == "ramp-out"
                     and t.get("reason") not in _NORMAL_REASONS), None)
        when = f" at t = {_num(trip['t_s'])} s (step {trip['step']})" if trip else ""
        who = ("" if not il else f" by the <strong>{_e(il)}</strong>"
               + ("" if il in ("operator", "substructure") else " interlock"))
        return (f'<div class="status bad" id="status" data-status="aborted"><strong>ABORTED</strong>{who}'
                f'{_e(when)}: <span class="reason">{_e(rec["reason"])}</span>. '
                f"The commands were ramped to rest; the record keeps every sample taken.{_e(held)}</div>")
    return (f'<div class="status warn" id="status" data-status="{_e(st)}"><strong>{_e(str(st).upper())}</strong>: '
            f'<span class="reason">{_e(rec["reason"] or "")}</span></div>')


def _glance(rec: dict, info: dict, cfg: dict) -> str:
    m = rec["metrics"] or {}
    rows = []
    for d in [k for k in m if k not in ("crosstalk_peak", "rms_error")]:
        if isinstance(m[d], dict):
            rows.append((f"{d}: NPAE (7.22)", _td(m[d].get("npae_pct"), f"glance.{d}.npae_pct"), "%"))
            rows.append((f"{d}: NRMSE (7.23)", _td(m[d].get("nrmse_pct"), f"glance.{d}.nrmse_pct"), "%"))
    dur = np.asarray(rec["data"].get("time", []), float).reshape(-1)
    rows.append(("steps of the test / samples recorded", f"<td class=num>{_e(_num(info.get('steps')))} / "
                 f"{_e(_num(len(dur)))}</td>", "–"))
    if len(dur) > 1:
        rows.append(("time recorded", _td(float(dur[-1] - dur[0])), "s"))
    t = info.get("timing") or {}
    if _get(cfg, "loop", "pace"):
        rows.append(("deadlines missed (paced)", _td(t.get("deadline_misses"), "glance.deadline_misses"), "steps"))
    else:
        rows.append(("real-time factor (free-running, not paced)", _td(t.get("realtime_factor")), "–"))
    ex = info.get("executive") or {}
    rows.append(("final state of the executive", _txt(ex.get("state")), ""))
    return _kv(rows, "kv glance")


def _section_config(rec: dict, d: dict, cfg: dict, info: dict) -> str:
    c = d.get("config") or {}
    rc = cfg.get("record") or {}
    lp = cfg.get("loop") or {}
    dofs = _get(info, "blocks", "setup", "dofs") or {}
    dof_text = ", ".join(f"{n} ({u})" for n, u in
                         zip(dofs.get("names", []), dofs.get("units", [])))
    scale = rc.get("scale")
    scales = scale if isinstance(scale, list) else [scale]
    rows = [
        ("ground motion", _txt(c.get("record")), ""),
        ("scale of the record", f"<td class=num>{_e(' + '.join(_num(100 * s) for s in scales if s is not None))}</td>",
         "% of PGA"),
        ("duration of the record run", _txt(rc.get("duration") if rc.get("duration") is not None else "all of it"),
         "s"),
        ("ground acceleration given to the model in", _txt(rc.get("units")), ""),
        ("loop step dt", _td(1e3 * lp["dt"] if lp.get("dt") else None), "ms"),
        ("loop rate", _td(1.0 / lp["dt"] if lp.get("dt") else None), "Hz"),
        ("clock", _txt("paced against the wall clock" + (" (real-time settings)" if lp.get("realtime") else "")
                       if lp.get("pace") else "free-running (as fast as possible)"), ""),
        ("noise seed", _txt(c.get("seed")), ""),
        ("setup", _txt(c.get("setup")), ""),
        ("platform preset", _txt(c.get("platform")), ""),
        ("setup DOFs (unit)", _txt(dof_text or None), ""),
        ("driven DOFs", _txt(", ".join(rec["active_dofs"]) or None), ""),
        ("numerical substructure", _txt(c.get("structure")), ""),
        ("integrator", _txt(c.get("integrator")), ""),
        ("compensation", _txt(c.get("compensation")), ""),
        ("controller file", _txt(c.get("controller")), ""),
        ("calibration file", _txt(c.get("calibration")), ""),
        ("plant", _txt(c.get("plant")), ""),
        ("specimen", _txt(c.get("specimen")), ""),
    ]
    left = _kv(rows)
    out = []
    il = cfg.get("interlocks") or {}
    if il:
        irows = []
        for name, lim, unit in _INTERLOCKS:
            if name not in il:
                continue
            v = il.get(lim) if lim else None
            limit = _value(v) if lim else "—"
            if lim and v is None:
                limit = {"velocity_limit": "the setup's velocity capacities", "force_limit":
                         "the setup's load-cell capacities", "tracking_limit": "none"}.get(lim, "(derived)")
            irows.append([f"<th>{_e(name)}</th>", _txt(il[name]), f"<td>{_e(limit)}</td>",
                          f'<td class="unit">{_e(unit)}</td>'])
        out.append("<h3>Interlocks</h3>")
        out.append(_table(["interlock", "action", "limit", "unit"], irows, "kv"))
    ex = cfg.get("executive") or {}
    if ex:
        out.append("<h3>Executive (the ramps to rest)</h3>")
        out.append(_kv([("ramp rate", _txt(_value(ex.get("ramp_rate"))), "stroke units/s"),
                        ("ramp acceleration", _txt(_value(ex.get("ramp_accel"))), "stroke units/s²"),
                        ("ramp-in", _td(ex.get("ramp_in_s")), "s"),
                        ("hold time-out", _td(ex.get("hold_timeout_s")), "s"),
                        ("unload (ramp home after a stop)", _txt(ex.get("unload")), ""),
                        ("settle at rest", _td(ex.get("settle_s")), "s")]))
    return (f'<div class="cols"><div>{left}</div><div>{"".join(out)}</div></div>'
            '<p class="note">Every key of the configuration, with its meaning and unit: '
            '<a href="#appendix">Appendix A</a>.</p>')


def _signals_table(blocks: dict) -> str:
    rows = []
    for role in ("setup", "plant", "substructure", "compensator"):
        b = blocks.get(role) or {}
        for k, v in b.items():
            if isinstance(v, dict) and "names" in v:
                units = v.get("units") or []
                rows.append([f"<th>{_e(role)}</th>", f"<td>{_e(k.replace('_', ' '))}</td>",
                             f"<td>{_e(', '.join(v['names']))}</td>",
                             f"<td>{_e(', '.join(dict.fromkeys(units)))}</td>"])
    return _table(["block", "signals", "names", "units"], rows, "kv") if rows else ""


def _section_plant(rec: dict, d: dict, cfg: dict, info: dict) -> str:
    blocks = info.get("blocks") or {}
    c = d.get("config") or {}
    rows = [("plant", _txt(c.get("plant")), ""), ("class", _txt(_get(blocks, "plant", "class")), ""),
            ("specimen", _txt(c.get("specimen")), ""),
            ("DAQ model [daq]", _txt(_daq_on(cfg)), "")]
    out = [_kv(rows)]
    right = []
    pl = info.get("plant") or {}
    extra = [(k, v) for k, v in pl.items() if k not in ("model", "report")]
    if extra:
        out.append("<h3>What the plant reported</h3>")
        out.append(_kv([(_PLANT_INFO.get(k, (k.replace("_", " "), ""))[0], _td(v, f"plant.{k}"),
                         _PLANT_INFO.get(k, ("", ""))[1]) for k, v in extra]))
    rep = pl.get("report") or {}
    if rep:
        out.append("<h3>Plant report</h3>")
        out.append(_kv([(k.replace("_", " "), _td(v) if isinstance(v, (int, float)) else _txt(_value(v)),
                         "µs" if k.endswith("_us") or "_us_" in k else "") for k, v in rep.items()]))
    sig = _signals_table(blocks)
    if sig:
        right.append("<h3>Channels of the blocks</h3>")
        right.append(sig)
    keys = [f"<div><h3>{title} <span class=sub>[{sec}]</span></h3>{_config_compact(cfg[sec])}</div>"
            for sec, title in (("specimen", "Specimen"), ("plant", "Plant options"), ("noise", "Sensor noise"))
            if cfg.get(sec)]
    return (f'<div class="cols"><div>{"".join(out)}</div><div>{"".join(right)}</div></div>'
            f'<div class="cols3">{"".join(keys)}</div>')


def _schema() -> dict:
    """Every configuration key (:data:`marths.config.SCHEMA`, its sections that live with their blocks included)."""
    from ..config import SCHEMA, defaults

    defaults()   # fills in the sections defined by the blocks ([daq])
    return SCHEMA


def _daq_on(cfg: dict) -> str | None:
    from ..config import daq_enabled

    _schema()
    try:
        return "on" if daq_enabled(cfg) else "off"
    except Exception:   # an older record's configuration
        return None


def _design_rows(design: dict) -> list:
    rows = []
    for k, v in (design or {}).items():
        if k == "mode":
            continue
        if isinstance(v, (str, bool, int, float)) or v is None:
            rows.append((k, v))
        elif isinstance(v, list) and len(v) <= 12 and all(isinstance(x, (str, int, float, bool)) for x in v):
            rows.append((k, v))
        elif isinstance(v, list):
            a = np.asarray(v, dtype=object)
            rows.append((k, f"array {' x '.join(str(s) for s in a.shape)} (in the record's info.design)"))
    return rows


def _section_compensator(rec: dict, d: dict, cfg: dict, info: dict) -> str:
    blocks = info.get("blocks") or {}
    comp = blocks.get("compensator") or {}
    c = d.get("config") or {}
    rows = [("compensation", _txt(c.get("compensation")), ""), ("class", _txt(comp.get("class")), ""),
            ("controller file", _txt(c.get("controller")), "")]
    out = [_kv(rows)]
    right = []
    design = _design_rows(info.get("design") or {})
    if design:
        right.append("<h3>Design <span class=sub>(info.design)</span></h3>")
        right.append(_table(["figure of the design", "value"], [[f"<th><code>{_e(k)}</code></th>", _txt(v)]
                                                                for k, v in design], "kv"))
    emb = rec.get("embedded") or {}
    g = emb.get("compensator")
    if g:
        shp = g.get("datasets", {})
        a = shp.get("A")
        out.append("<h3>Embedded state space <span class=sub>(group compensator)</span></h3>")
        out.append(_kv([("states", _txt(a[0] if a else g.get("states")), ""),
                        ("inputs [r; y]", _txt(", ".join(g.get("inputs") or []) or None), ""),
                        ("outputs u", _txt(", ".join(g.get("outputs") or []) or None), ""),
                        ("sample time", _td(1e3 * g["dt"] if g.get("dt") else None), "ms"),
                        ("description", _txt(g.get("description")), "")]))
    ctl = emb.get("controller")
    if ctl:
        out.append("<h3>Embedded controller file <span class=sub>(group controller)</span></h3>")
        out.append(_kv([("source", _txt(ctl.get("source")), ""),
                        ("datasets", _txt(", ".join(f"{k} {'x'.join(map(str, v))}" for k, v in
                                                    (ctl.get("datasets") or {}).items())), "")]))
    if cfg.get("compensation"):
        out.append("<h3>Compensation options <span class=sub>[compensation]</span></h3>")
        out.append(_config_compact(cfg["compensation"]))
    return f'<div class="cols"><div>{"".join(out)}</div><div>{"".join(right)}</div></div>'


def _thesis_reference(cfg: dict, info: dict):
    """(table name, NPAE, NRMSE) of thesis Table 7.2/7.3 when the run is that scenario (platform setup, all of El
    Centro at 3 or 10 %, a compensation mode of the table)."""
    from ..metrics.thesis import THESIS_TABLE_7_2, THESIS_TABLE_7_3

    if (_get(info, "setup", "kind", default="platform") != "platform" or info.get("record") != "elcentro_1940_ns"
            or _get(cfg, "record", "duration") is not None or _get(cfg, "compensation", "controller")):
        return None
    scale = _get(cfg, "record", "scale")
    mode = _get(info, "design", "mode") or _get(cfg, "compensation", "mode")
    if isinstance(scale, list) or scale is None:
        return None
    for s, name, table in ((0.10, "Table 7.3", THESIS_TABLE_7_3), (0.03, "Table 7.2", THESIS_TABLE_7_2)):
        if abs(scale - s) < 1e-12 and mode in table:
            return name, *table[mode]
    return None


def _section_tracking(rec: dict, cfg: dict, info: dict) -> str:
    out = []
    assess = info.get("assessment") or {}
    units = dict(zip(_get(rec["channels"], "target", "columns") or [], _get(rec["channels"], "target", "units")
                     or []))
    if assess:
        sq_units = {_unit_sq(units.get(d, "")) for d in assess}
        sq_head = sq_units.pop() if len(sq_units) == 1 else "unit²"
        head = ["DOF"] + [f"{h} [{u if u else sq_head}]" for _, h, u in _ASSESSMENT]
        rows = []
        for dof, idx in assess.items():
            r = [f"<th>{_e(dof)}</th>"]
            for key, _, u in _ASSESSMENT:
                r.append(_td(idx.get(key), f"assessment.{dof}.{key}"))
            rows.append(r)
        sq = ", ".join(f"{d}: {_unit_sq(units.get(d, ''))}" for d in assess)
        out.append(_table(head, rows, "wide idx", "Assessment indices of thesis 2.6 per driven DOF "
                                                  "(<code>info.assessment</code>)"))
        out.append(f'<p class="note">Measured y against target r over the rows of the test (ramp-in and running). '
                   f"NRMSE normalized by the range (7.23, the thesis's tables), the RMS and the peak of the target; "
                   f"TI: the signed area the SSP encloses, in the DOF's unit squared ({_e(sq)}), &gt; 0 for a lag; "
                   f"θpc: inclination of the SSP's principal axis (45° = amplitude match); FEI: amplitude and phase "
                   f"of the power-weighted transfer function target → measured; delay &gt; 0: measured behind "
                   f"target.</p>")
    else:
        out.append('<p class="note">The record holds no assessment indices (a run that took fewer than 8 steps, '
                   "or a record written before they were stored).</p>")
    m = rec["metrics"] or {}
    act = [k for k in m if k not in ("crosstalk_peak", "rms_error") and isinstance(m[k], dict)]
    ref = _thesis_reference(cfg, info)
    if act:
        head = ["DOF", "NPAE (7.22) [%]", "NRMSE (7.23) [%]"] + ([f"thesis {ref[0]}: NPAE / NRMSE [%]"] if ref else [])
        rows = []
        for dof in act:
            r = [f"<th>{_e(dof)}</th>", _td(m[dof].get("npae_pct"), f"metrics.{dof}.npae_pct"),
                 _td(m[dof].get("nrmse_pct"), f"metrics.{dof}.nrmse_pct")]
            if ref:
                r.append(f"<td class=num>{ref[1]:.2f} / {ref[2]:.2f}</td>")
            rows.append(r)
        out.append(_table(head, rows, "idx", "Tracking indices (<code>metrics</code>)"))
    ct, rms = m.get("crosstalk_peak") or {}, m.get("rms_error") or {}
    if ct or rms:
        keys = list(dict.fromkeys([*rms, *ct]))
        rows = []
        for k in keys:
            dof, unit = k.rsplit("_", 1) if "_" in k else (k, "")
            rows.append([f"<th>{_e(dof)}</th>", _td(ct.get(k), f"metrics.crosstalk_peak.{k}"),
                         _td(rms.get(k), f"metrics.rms_error.{k}"), f'<td class="unit">{_e(unit)}</td>'])
        out.append(_table(["DOF", "cross-talk: peak |y − r| of a held DOF", "RMS error y − r", "unit"], rows, "idx",
                          "Cross-talk and RMS tracking error of every DOF (<code>metrics</code>)"))
    en = info.get("energy") or {}
    if en:
        lc = _get(rec["channels"], "load_cell", "units") or []
        st = _get(rec["channels"], "actuator_stroke", "units") or []
        eu = f"{lc[0]} {st[0]}" if lc and st else "force × stroke"
        eu = eu + " = J" if eu == "kN mm" else eu
        rows = [("energy error of the tracking (HSEM, 2.110-2.115; < 0: the errors put energy in)",
                 _td(en.get("energy_error"), "energy.energy_error"), eu),
                ("input energy of the ground motion into the model", _td(en.get("input_energy"),
                                                                         "energy.input_energy"), eu),
                ("HSEM = energy error / input energy", _td(en.get("hsem"), "energy.hsem"), "–"),
                ("EEI, energy error index of the substructured model (2.117-2.123)", _td(en.get("eei"), "energy.eei"),
                 "–"),
                ("EEI unbalanced energy", _td(en.get("eei_energy_error"), "energy.eei_energy_error"), eu)]
        for k, v in (en.get("eei_components") or {}).items():
            rows.append((f"EEI component {k} at the end of the record", _td(v, f"energy.eei_components.{k}"), eu))
        out.append("<h3>Energy <span class=sub>(info.energy)</span></h3>")
        out.append(_kv(rows))
    return "".join(out)


def _figure_html(f: _Figure, number: int) -> str:
    b64 = base64.b64encode(f.png).decode("ascii")
    cls = "fig wide" if f.wide else "fig half"
    return (f'<figure class="{cls}" id="fig-{_e(f.id)}" data-figure="{_e(f.id)}">'
            f'<img alt="{_e(f.caption)}" src="data:image/png;base64,{b64}">'
            f"<figcaption>Figure {number}. {_e(f.caption)}</figcaption></figure>")


def _section_figures(figs: _Figures) -> str:
    out = [_figure_html(f, i) for i, f in enumerate([f for f in figs.items if f.id != "deadline"], 1)]
    body = f'<div class="figs">{"".join(out)}</div>' if out else ""
    notes = "".join(f"<li>{_e(n)}</li>" for n in figs.notes)
    return body + (f'<ul class="note">{notes}</ul>' if notes else "")


def _section_capacity(cap: dict | None) -> str:
    if not cap:
        return ""
    rows = [("peak total flow demand (7.28)", _td(cap.get("peak_total_demand_lpm"), "capacity.peak_total_demand_lpm"),
             "lpm"),
            ("pump capacity", _td(cap.get("pump_capacity_lpm"), "capacity.pump_capacity_lpm"), "lpm"),
            ("demand exceeds the pump", _txt(cap.get("exceeds_pump")), "")]
    acts = cap.get("actuators") or {}
    arows = [[f"<th>{_e(n)}</th>", _td(a.get("peak_demand_lpm")), _td(a.get("min_capacity_lpm")),
              _td(100 * a["saturated_fraction"] if a.get("saturated_fraction") is not None else None)]
             for n, a in acts.items()]
    return ("<h3>Capacity of the loading assembly (physical plant, thesis 7.7)</h3>" + _kv(rows)
            + (_table(["actuator", "peak demand [lpm]", "least capacity (7.30) [lpm]", "saturated [% of samples]"],
                      arows, "idx") if arows else ""))


def _section_timing(cfg: dict, info: dict, figs: _Figures) -> str:
    t = info.get("timing") or {}
    fig = "".join(_figure_html(f, i) for i, f in enumerate(figs.items, 1) if f.id == "deadline")
    if not t:
        return '<p class="note">The record holds no timing.</p>' + fig
    paced = bool(_get(cfg, "loop", "pace"))
    dt = _get(cfg, "loop", "dt")
    rows = [("period (dt)", _td(1e6 * dt if dt else None), "µs")]
    for key, label, unit in _TIMING:
        if key in t:
            if not paced and key in ("deadline_misses", "longest_miss_run") or not paced and key.startswith("lateness"):
                continue
            rows.append((label, _td(t[key], f"timing.{key}"), unit))
    if paced:
        rows.append(("real-time settings asked", f'<td data-key="loop.realtime">{_e(_realtime_asked(cfg))}</td>', ""))
    note = ("paced against the wall clock: each step starts at its deadline, a late one re-bases the deadlines "
            "(docs/realtime.md)" if paced else "free-running (not paced): the loop ran as fast as it could, so "
            "deadlines do not apply; the compute time against the period says whether it could run in real time")
    refused = "".join(f"<li>{_e(n)}</li>" for n in t.get("notes") or [])
    refused = (f'<p class="note">Refused by the system (the run went on without them):</p>'
               f'<ul class="refused">{refused}</ul>' if refused else "")
    return (_kv(rows) + f'<p class="note">{_e(note)}</p>' + refused
            + (f'<div class="figs">{fig}</div>' if fig else ""))


def _realtime_asked(cfg: dict) -> str:
    """What the run's ``[loop]`` asked of the system, in words (``realtime_request``'s rules)."""
    lp = cfg.get("loop") or {}
    explicit = [f"{k} = {lp[k]}" for k in ("cpu", "priority", "cpu_latency_us") if lp.get(k) is not None]
    if lp.get("lock_memory"):
        explicit.append("lock_memory = true")
    if explicit:
        out = ", ".join(explicit)
    elif lp.get("realtime"):
        out = ("realtime: SCHED_FIFO 50, locked memory, the last CPU, the CPUs kept out of idle states, where "
               "permitted")
    else:
        out = "none (paced only)"
    spin = lp.get("spin_us")
    if spin is not None:
        out += f"; spin_us = {spin:g}"
    if lp.get("shield"):
        out += "; shield: the other processes off the loop's CPU"
    return out


def _section_executive(info: dict) -> str:
    ex = info.get("executive") or {}
    if not ex:
        return ('<p class="note">The record holds no state of the executive (a record cut short, or written before '
                'the executive).</p>')
    out = [_kv([("final state", _txt(ex.get("state")), ""),
                ("interlock that ended or held the run", _txt(ex.get("interlock") or "none"), ""),
                ("reason", _txt(ex.get("reason") or info.get("abort_reason") or "—"), "")])]
    trail = ex.get("trail") or []
    events = [t for t in trail if t.get("to") == "holding" or t.get("from") == "holding"
              or t.get("to") == "aborted" or (t.get("to") == "ramp-out" and t.get("reason") not in _NORMAL_REASONS)]
    out.append("<h3>Interlock events</h3>")
    if events:
        rows = []
        for t in events:
            reason = str(t.get("reason", ""))
            name = reason.split(":", 1)[0] if ":" in reason else "—"
            action = {"holding": "hold", "ramp-out": "abort (ramp to rest)", "aborted": "at rest, aborted",
                      "ramp-in": "resume"}.get(t.get("to"), t.get("to"))
            rows.append([_td(t.get("step"), cls="num"), _td(t.get("t_s"), digits=6), f"<td>{_e(name)}</td>",
                         f"<td>{_e(action)}</td>", f"<td>{_e(reason)}</td>"])
        out.append(_table(["step", "t [s]", "interlock", "action", "reason"], rows, "trail events"))
    else:
        out.append('<p class="note" id="no-events">No interlock tripped: the run went from start to rest without a '
                   "hold or an abort.</p>")
    out.append("<h3>State trail</h3>")
    rows = [[_td(i, cls="num"), _td(t.get("step")), _td(t.get("t_s"), digits=6), f"<td>{_e(t.get('from'))}</td>",
             f"<td>{_e(t.get('to'))}</td>", f"<td>{_e(t.get('reason'))}</td>"] for i, t in enumerate(trail, 1)]
    out.append(_table(["#", "step", "t [s]", "from", "to", "reason"], rows, "trail", None) if rows else
               '<p class="note">The trail is empty.</p>')
    return "".join(out)


def _config_compact(values: dict) -> str:
    """key | value of a configuration section (the meanings and units: Appendix A)."""
    rows = [[f"<th><code>{_e(k)}</code></th>", f'<td class="val"><code>{_e(_value(v))}</code></td>']
            for k, v in values.items()]
    return _table(["key", "value"], rows, "cfg compact")


def _config_keys(section: str, values: dict) -> str:
    keys = _schema().get(section, {})
    rows = []
    for k, v in values.items():
        doc = keys[k].doc if k in keys else ""
        rows.append([f"<th><code>{_e(k)}</code></th>", f'<td class="val"><code>{_e(_value(v))}</code></td>',
                     f"<td class=doc>{_e(doc)}</td>"])
    return _table(["key", "value", "meaning (unit)"], rows, "cfg")


def _appendix(cfg: dict, info: dict) -> str:
    out = []
    for sec, values in cfg.items():
        if sec == "site" and "site" not in info:
            continue
        if sec == "daq" and _daq_on(cfg) == "off":
            out.append('<h3><code>[daq]</code></h3><p class="note">DAQ model off: its keys are unused.</p>')
            continue
        if isinstance(values, dict):
            out.append(f"<h3><code>[{_e(sec)}]</code></h3>" + (_config_keys(sec, values) if values else
                                                               '<p class="note">(empty)</p>'))
        else:
            out.append(f"<h3><code>{_e(sec)}</code></h3><pre>{_e(json.dumps(values, indent=1, default=str))}</pre>")
    return "".join(out)


_CSS = """
:root { --ink: #1b1f24; --mute: #57606a; --line: #d0d7de; --band: #f6f8fa; --ok: #1a7f37; --bad: #cf222e;
        --warn: #9a6700; }
* { box-sizing: border-box; }
body { font-family: "DejaVu Sans", "Liberation Sans", Arial, Helvetica, sans-serif; color: var(--ink);
       margin: 0 auto; padding: 18px 28px 40px; max-width: 1180px; font-size: 14px; line-height: 1.4; }
h1 { font-size: 24px; margin: 0 0 2px; }
h2 { font-size: 19px; margin: 26px 0 8px; padding-bottom: 3px; border-bottom: 2px solid var(--ink); }
h3 { font-size: 15px; margin: 16px 0 6px; }
.sub { color: var(--mute); font-weight: normal; font-size: 13px; }
.file { color: var(--mute); margin: 0 0 10px; }
.status { padding: 10px 14px; border-radius: 6px; margin: 8px 0 12px; font-size: 16px; border: 2px solid; }
.status.ok { background: #dafbe1; border-color: var(--ok); }
.status.bad { background: #ffebe9; border-color: var(--bad); }
.status.warn { background: #fff8c5; border-color: var(--warn); }
.top, .cols { display: grid; grid-template-columns: 1fr 1fr; gap: 0 22px; align-items: start; }
.cols3 { display: grid; grid-template-columns: 1fr 1fr 1fr; gap: 0 16px; align-items: start; }
.cols > div, .cols3 > div { min-width: 0; }
table { border-collapse: collapse; margin: 4px 0 10px; font-size: 13px; }
caption { text-align: left; font-weight: bold; padding: 4px 0; }
th, td { border: 1px solid var(--line); padding: 3px 7px; vertical-align: top; text-align: left; }
thead th { background: var(--band); font-size: 12px; }
tbody th { font-weight: normal; background: #fbfbfc; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.unit { color: var(--mute); white-space: nowrap; }
table.kv td.num { text-align: left; }
table.kv td { overflow-wrap: anywhere; }
table.kv td.unit, table.kv th { overflow-wrap: normal; }
.cols table.kv, .top table.kv { width: 100%; }
table.idx thead th { text-align: center; }
table.wide { width: 100%; }
table.cfg { width: 100%; font-size: 12px; }
table.cfg td.val { max-width: 380px; word-break: break-word; }
table.compact { font-size: 11.5px; }
table.compact td.val { max-width: 200px; }
table.cfg td.doc { color: var(--mute); }
table.trail td:nth-child(6), table.events td:nth-child(5) { max-width: 620px; }
code { font-family: "DejaVu Sans Mono", "Liberation Mono", monospace; font-size: 12px; }
.note { color: var(--mute); font-size: 12.5px; margin: 4px 0 10px; }
nav ol { margin: 4px 0; padding-left: 22px; columns: 2; font-size: 13px; }
a { color: #0969da; text-decoration: none; }
.figs { display: flex; flex-wrap: wrap; gap: 10px 2%; }
figure { margin: 0 0 8px; }
figure.wide { width: 100%; }
figure.half { width: 49%; }
figure img { width: 100%; height: auto; border: 1px solid var(--line); }
figure.wide img { max-width: 980px; display: block; }
figcaption { font-size: 12px; color: var(--mute); margin-top: 2px; }
footer { margin-top: 30px; border-top: 1px solid var(--line); padding-top: 6px; color: var(--mute); font-size: 12px; }
@page { size: A4; margin: 12mm; }
@media print {
  body { max-width: none; padding: 0; font-size: 10.5pt; }
  * { -webkit-print-color-adjust: exact; print-color-adjust: exact; }
  h2 { break-after: avoid; page-break-after: avoid; }
  h3 { break-after: avoid; page-break-after: avoid; }
  figure, .status, tr { break-inside: avoid; page-break-inside: avoid; }
  nav, .toc { display: none; }
  a { color: inherit; }
  .top, .cols { grid-template-columns: 1fr; }
  figure.half { width: 49%; }
}
"""


def _embedded_groups(path: Path) -> dict:
    """{group: {"datasets": {name: shape}, attribute: value}} of the groups a run record embeds (the compensator's
    state space, the controller file); JSON attributes decoded."""
    import h5py

    from ..store.run import open_readable

    out = {}
    with open_readable(path) as h5:
        for name, g in h5.items():
            if not isinstance(g, h5py.Group):
                continue
            entry = {"datasets": {k: [int(x) for x in v.shape] for k, v in g.items() if isinstance(v, h5py.Dataset)}}
            for k, v in g.attrs.items():
                if isinstance(v, bytes):
                    v = v.decode(errors="replace")
                if isinstance(v, str) and v[:1] in "[{":
                    try:
                        v = json.loads(v)
                    except ValueError:
                        pass
                entry[k] = v.item() if isinstance(v, np.generic) else v
            out[name] = entry
    return out


# ------------------------------------------------------------------------------------------------------- the page
def build_report(path, figures: bool = True) -> tuple[str, dict]:
    """The HTML page of the run record ``path`` and what it holds: ``{"status", "reason", "figures": [ids],
    "notes": [...], "capacity": bool}``.

    Raises :class:`~marths.errors.ConfigError`, one line naming the file, when ``path`` is not a run record.
    """
    from ..store.inspect import inspect, read_record

    path = check_run_file(path)
    rec = read_record(path)
    d = inspect(path)
    rec["embedded"] = _embedded_groups(path)
    info, cfg = rec["info"] or {}, rec["config"] or {}
    figs, cap = _draw_figures(path, rec, figures)
    title = f"marths test report: {path.stem}"
    made = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z").strip()
    sections = [("configuration", "Configuration", _section_config(rec, d, cfg, info)),
                ("plant", "Plant", _section_plant(rec, d, cfg, info)),
                ("compensator", "Compensator", _section_compensator(rec, d, cfg, info)),
                ("tracking", "Tracking", _section_tracking(rec, cfg, info)),
                ("figures", "Figures", _section_figures(figs) + _section_capacity(cap)),
                ("timing", "Timing", _section_timing(cfg, info, figs)),
                ("executive", "Executive: interlock events and state trail", _section_executive(info)),
                ("appendix", "Appendix A: every configuration key", _appendix(cfg, info))]
    nav = "".join(f'<li><a href="#{sid}">{_e(name)}</a></li>' for sid, name, _ in sections)
    body = []
    for i, (sid, name, html) in enumerate(sections, 1):
        num = f"{i} " if sid != "appendix" else ""
        body.append(f'<section id="{sid}"><h2>{num}{_e(name)}</h2>{html}</section>')
    from ..store.inspect import record_title

    what = record_title(rec)
    written = rec.get("version") or info.get("marths_version") or "?"
    head = (f'<header><h1>Hybrid test report</h1><p class="file"><strong>{_e(path.name)}</strong> — {_e(what)}</p>'
            f"{_status_banner(rec, info)}"
            f'<div class="top"><div><h3>Result at a glance</h3>{_glance(rec, info, cfg)}</div>'
            f'<div><h3 class="toc">Contents</h3><nav><ol>{nav}</ol></nav>'
            f'<p class="note">Record written by marths {_e(written)}; this report by marths {_e(__version__)} on '
            f"{_e(made)}. One self-contained file: every figure is embedded; print it as it is (A4).</p>"
            f"</div></div></header>")
    page = (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f'<meta name="generator" content="marths {_e(__version__)}"><title>{_e(title)}</title>'
            f"<style>{_CSS}</style></head><body>{head}<main>{''.join(body)}</main>"
            f"<footer>{_e(path.name)}: {_e(what)}. Status {_e(rec['status'])}"
            f"{(': ' + _e(rec['reason'])) if rec.get('reason') else ''}. marths {_e(__version__)}.</footer>"
            f"</body></html>\n")
    meta = {"status": rec["status"], "reason": rec["reason"], "figures": [f.id for f in figs.items],
            "notes": list(figs.notes), "capacity": cap is not None}
    return page, meta


# ------------------------------------------------------------------------------------------------------- files
def report_paths(run, output=None, name=None, overwrite: bool = False, taken=()) -> tuple[Path, Path]:
    """(HTML, PDF) paths of the report of ``run``: ``<run stem>_report.html`` beside it (``output``: a folder, or a
    file ending in .html; ``name``: the stem), the PDF of the same stem; never an existing file (nor one of
    ``taken``, the files this command already wrote) unless ``overwrite``: the first stem free for both."""
    from ..store.naming import numbered, output_file

    run = Path(run)
    html = output_file(output, name, run.parent, f"{run.stem}{REPORT_SUFFIX}", ".html")
    taken = {Path(p) for p in taken}

    def busy(p: Path) -> bool:
        return p in taken or p.with_suffix(".pdf") in taken or (
            not overwrite and (p.exists() or p.with_suffix(".pdf").exists()))

    cand, n = html, 2
    while busy(cand):
        cand, n = numbered(html, n), n + 1
    return cand, cand.with_suffix(".pdf")


def write_report(run, html_path, pdf_path=None, converter: str | None = None, figures: bool = True) -> dict:
    """Write the report of ``run`` to ``html_path`` (and print it to ``pdf_path`` with ``converter`` when both are
    given); returns ``{"run", "html", "pdf", "status", "reason", "figures", "notes", "bytes", "seconds"}``."""
    from .pdf import html_to_pdf

    t0 = time.perf_counter()
    page, meta = build_report(run, figures=figures)
    html_path = Path(html_path)
    html_path.parent.mkdir(parents=True, exist_ok=True)
    html_path.write_text(page, encoding="utf-8")
    pdf = None
    if pdf_path is not None and converter:
        pdf = html_to_pdf(html_path, pdf_path, converter)
    return {"run": str(run), "html": str(html_path), "pdf": str(pdf) if pdf else None, "status": meta["status"],
            "reason": meta["reason"], "figures": meta["figures"], "notes": meta["notes"],
            "capacity": meta["capacity"], "bytes": html_path.stat().st_size, "seconds": time.perf_counter() - t0}


def write_reports(runs, output=None, name=None, overwrite: bool = False, pdf: bool | None = None,
                  figures: bool = True, say=None) -> dict:
    """One report per run record of ``runs`` (``marths report``).

    ``pdf``: None (a PDF where a converter is found, a note on ``say`` where not), True (a PDF, or
    :class:`~marths.errors.MarthsError` before anything is written when no converter is found), False (HTML only).
    Every file is checked first: a missing file, a file that is not a marths run record is
    :class:`~marths.errors.ConfigError`, one line naming it, and nothing is written. ``say``: a callable for the
    progress messages (stderr). Returns ``{"reports": [...], "pdf": {"requested", "converter", "written"},
    "files": [...], "seconds"}``.
    """
    from .pdf import CONVERTERS, find_converter, html_to_pdf

    say = say or (lambda s: None)
    runs = [Path(r) for r in runs]
    if not runs:
        raise ConfigError("marths report: give at least one run record (RUN.h5)")
    if len(runs) > 1 and name:
        raise ConfigError(f"--name {name} names one report: give one RUN.h5 with it (without --name each report is "
                          "<record stem>_report.html)")
    if len(runs) > 1 and output and str(output).lower().endswith(".html"):
        raise ConfigError(f"--output {output} is one file: give one RUN.h5 with it, or a folder")
    for r in runs:
        check_run_file(r)
    converter = find_converter() if pdf is not False else None
    if pdf is True and converter is None:
        raise MarthsError(f"--pdf: no HTML-to-PDF converter found on PATH (looked for {', '.join(CONVERTERS)}; "
                          "Debian: apt-get install chromium); without --pdf the report is written as HTML only")
    if pdf is None and converter is None:
        say(f"marths report: no PDF converter found ({', '.join(CONVERTERS)} on PATH; Debian: apt-get install "
            "chromium): writing HTML only")
    t0 = time.perf_counter()
    reports, files = [], []
    for r in runs:
        html, pdf_path = report_paths(r, output, name, overwrite, taken=files)
        say(f"marths report: {r} -> {html}" + (" (+ PDF)" if converter else ""))
        t_rep = time.perf_counter()
        rep = write_report(r, html, None, None, figures)
        if converter:
            try:
                rep["pdf"] = str(html_to_pdf(html, pdf_path, converter))
            except MarthsError as exc:
                if pdf is True:
                    raise
                say(f"marths report: {exc}: the HTML is written, the PDF is not")   # an automatic PDF that failed
            rep["seconds"] = time.perf_counter() - t_rep
        reports.append(rep)
        files += [rep["html"]] + ([rep["pdf"]] if rep["pdf"] else [])
        say(f"  {rep['status']}: {len(rep['figures'])} figures, {rep['bytes'] / 1024:.0f} KB"
            + (f", PDF {rep['pdf']}" if rep["pdf"] else "") + f" ({rep['seconds']:.1f} s)")
    return {"reports": reports, "pdf": {"requested": pdf, "converter": converter,
                                        "written": sum(1 for x in reports if x["pdf"])},
            "files": files, "seconds": time.perf_counter() - t0}
