"""The HTML building blocks of the run report (:mod:`marths.report.runreport`): how a value is printed (numbers to
their significant digits, None as an em dash), the table cells and tables of the page, and the page's inline style
(screen and A4 print)."""

from __future__ import annotations

import html as _html
import json
import math

import numpy as np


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
