"""The sections of the run report (:mod:`marths.report.runreport`) that say what was tested: 1 Configuration (the
ground motion, the loop, the setup, the structure, the compensation, the interlocks and their limits, the executive's
ramps), 2 Plant, 3 Compensator, and Appendix A (every configuration key with its value and meaning); each an HTML
fragment, every quantity with its unit."""

from __future__ import annotations

import json

import numpy as np

from ..store.inspect import _get
from .runreport_html import _e, _kv, _num, _table, _td, _txt, _value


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
