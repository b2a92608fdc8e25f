"""The dialect of configuration files: every block's keys in its own sub-table ``[<section>.<name>]``.

A file names the block a section selects and writes that block's keys in the block's own sub-table::

    [structure]
    model = "sdof"                # the selector: which block
    integrator = "rk4"
    interface = ["ux"]            # the section's own keys

    [structure.sdof]              # the keys of the block sdof, validated with its declared keys
    f_n_hz = 2.0
    zeta = 0.05

In memory nothing changes: the configuration is one flat table per section and every consumer reads
``cfg["structure"]["f_n_hz"]``; :data:`GROUPS` declares, in one table, which keys of a section each block reads, and
a key of a sub-table lands where the flat key lands (validated with the same :class:`~marths.keys.Key`). A key that
several blocks of a section read (``zeta``: sdof, shear-building, matrices, opensees) is declared by each. The keys
that are the section's own stay in the section: the selectors (``model``, ``integrator``, ``kind``, ``mode``), the
interface and the partition of the structure (``interface``, ``interface_dofs``, ``iota``, ``*_exp_matrix``), its
multi-rate and force-compensation keys, the controller file (``compensation.controller``, which replaces the design of
any mode).

* ``[specimen]`` selects the virtual LBCB's specimen: ``[specimen.linear]`` and ``[specimen.steel-column]`` hold the
  rod's keys (both read the geometry and the stiffness; the steel column also its yield stress).
* The sensor noise is part of the virtual plant (the identified and the physical LBCB add it to their readings; a
  network, LTI or hardware plant has its own), so its keys are written in ``[plant.identified]`` and
  ``[plant.physical]`` and kept in memory in the section ``noise`` as before (``cfg["noise"]["sensor_mm"]``).
* The integrators' parameters are written in the integrator's sub-table: ``[structure.hht] alpha = -0.1``.

Every sub-table lands, whichever block the section selects (as the flat keys always did): a ``--plant`` or a campaign
axis that selects another block finds its keys, and a typo in any sub-table is refused with one line naming the key.
As a shared key is one value in memory, two sub-tables that give it different values are refused (one line naming
both). The flat spelling of today still loads; read from a file it gives one note per file naming the new spelling,
and ``marths config --upgrade OLD.toml`` writes the new form (:func:`upgrade_data`, :func:`upgrade_text`). A dict
(overrides from the command line or Python, campaign grids) may use either spelling, silently.
"""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
from pathlib import Path
from typing import Any, Callable

from . import registry
from .errors import ConfigError
from .keys import check_options, check_value

_SDOF = ("f_n_hz", "zeta", "k_exp", "k_num", "m", "c")
_SHEAR = ("stories", "story_mass", "story_stiffness", "law", "yield_force_kN", "post_yield_ratio", "zeta", "k_exp")
_MATRICES = ("matrices", "mass_matrix", "stiffness_matrix", "damping_matrix", "zeta", "k_exp")
_RIG = ("joint_error_mm", "sensor_gain_error", "error_seed", "noise.lvdt_mm", "noise.sensor_mm", "noise.load_cell_kN")
_ROD = ("diameter_mm", "length_mm", "E_kN_mm2", "nu", "k_ux_ux", "k_ux_ry", "k_ry_ry")
_FF = ("ff_band_hz", "ff_n_freq", "condense", "condition_limit")
_LQG = ("kt_f_hz", "kt_zeta", "bw_f_hz", "bw_order", "rho", "u_o_mm", "theta_o_deg", "sigma_u2_mm2",
        "sigma_theta2_deg2", "q")

#: (section, selector key) -> {block the selector picks: the keys it reads}; a key is ``name`` (kept in memory in
#: the section) or ``section.name`` (kept in that section: the noise of the virtual plants)
GROUPS: dict[tuple[str, str], dict[str, tuple[str, ...]]] = {
    ("structure", "model"): {"sdof": _SDOF, "shear-building": _SHEAR, "matrices": _MATRICES, "opensees": _SHEAR},
    ("structure", "integrator"): {"newmark": ("iterations",), "hht": ("alpha", "rho_inf", "iterations"),
                                  "alpha-os": ("alpha", "rho_inf"), "kr-alpha": ("rho_inf",)},
    ("plant", "model"): {"identified": _RIG, "physical": ("substeps", "supply", "dac_delay_s", "adc_delay_s") + _RIG},
    ("specimen", "model"): {"linear": _ROD, "steel-column": ("yield_stress_MPa",) + _ROD},
    ("compensation", "mode"): {"ff": _FF, "ff+fb": _FF + _LQG, "adaptive-ff": _FF, "ff+hinf": _FF},
}

#: sections whose keys all live with blocks of another section (written there, kept here in memory)
MOVED_SECTIONS = ("noise",)

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _stored(section: str, key: str) -> tuple[str, str]:
    sec, _, name = key.rpartition(".")
    return (sec or section, name)


def block_keys(section: str, name: str) -> dict[str, tuple[str, str]] | None:
    """The keys of the sub-table ``[section.name]``: file key -> (section, key) in memory; None when ``name`` is no
    block of :data:`GROUPS`."""
    for (sec, _), blocks in GROUPS.items():
        if sec == section and name in blocks:
            return {_stored(section, k)[1]: _stored(section, k) for k in blocks[name]}
    return None


def memory_path(key: str) -> list[str]:
    """A dotted key as the configuration holds it in memory: ``section.block.key`` of a block's sub-table in this
    dialect (``structure.sdof.f_n_hz``, ``plant.identified.sensor_mm``) becomes where the key is kept
    (``structure.f_n_hz``, ``noise.sensor_mm``); anything else is split as it is."""
    parts = key.split(".")
    if len(parts) >= 3:
        found = (block_keys(parts[0], parts[1]) or {}).get(".".join(parts[2:]))
        if found is not None:
            return [found[0], found[1]]
    return parts


def blocks(section: str) -> list[str]:
    """The blocks of ``section`` that have a sub-table here."""
    return [b for (sec, _), group in GROUPS.items() if sec == section for b in group]


def owners(section: str, key: str) -> list[tuple[str, str, str]]:
    """(file section, selector, block) of every block that reads the in-memory key ``section.key``."""
    out = []
    for (sec, sel), group in GROUPS.items():
        for block, names in group.items():
            if any(_stored(sec, k) == (section, key) for k in names):
                out.append((sec, sel, block))
    return out


def moved(section: str, key: str) -> bool:
    """Whether the flat key ``[section] key`` is written in a block's sub-table now."""
    return bool(owners(section, key))


def table_name(section: str, block: str) -> str:
    """``[section.block]`` as TOML spells it (``[compensation."ff+fb"]``)."""
    return f"[{section}.{_toml_key(block)}]"


def target(section: str, key: str, selected: Callable[[str, str], Any]) -> tuple[str, str]:
    """The sub-table the flat key ``section.key`` is written in: the selected block's when it reads the key, else
    the first block that does. ``selected(section, selector)`` is the block a selector picks."""
    found = owners(section, key)
    for sec, sel, block in found:
        if selected(sec, sel) == block:
            return sec, block
    return found[0][0], found[0][2]


def declared(schema: dict, section: str, name: str) -> dict:
    """The keys of ``[section.name]`` this table declares, with their :class:`~marths.keys.Key` (file key -> Key)."""
    return {k: schema[sec][kk] for k, (sec, kk) in (block_keys(section, name) or {}).items()}


def describe_blocks(schema: dict, key_lines: Callable[[dict], list[str]]) -> list[str]:
    """``marths config``'s sub-tables: every block with keys, its declared keys then its registered options."""
    lines = []
    rows = [(kind, registry.SELECTORS[kind][0], e.name, e.keys)
            for kind in ("setup", "plant", "compensator", "substructure", "integrator", "record", "daq", "force")
            for e in registry.entries(kind)]
    rows += [("specimen", "specimen", name, {}) for name in blocks("specimen")]
    for kind, sec, name, options in rows:
        keys = {**declared(schema, sec, name), **options}
        if keys:
            head = table_name(sec, name)
            plain = f"[{sec}.{name}]"
            lines.append(f"{head:<30} # keys of {kind} '{name}'" + (f" ({plain} quoted)" if plain != head else ""))
            lines += key_lines(keys)
            lines.append("")
    return lines


def moved_section_line(section: str) -> str:
    """``marths config``'s line for a section whose keys are all written with blocks (``[noise]``)."""
    where = sorted({table_name(sec, block) for k in _section_keys(section) for sec, _, block in owners(section, k)})
    return f"# [{section}]: its keys are written in {', '.join(where)} (kept as {section}.<key> in memory)"


def _section_keys(section: str) -> list[str]:
    return [_stored(sec, k)[1] for (sec, _), group in GROUPS.items() for names in group.values() for k in names
            if _stored(sec, k)[0] == section]


def block_data(schema: dict, section: str, name: str, key_data: Callable) -> dict:
    """``marths config --json``: the section keys of a block (in its ``keys``): each declared key's data and where it
    is kept in memory (``stored``: ``section.key``)."""
    return {k: {**key_data(schema[sec][kk]), "stored": f"{sec}.{kk}"}
            for k, (sec, kk) in (block_keys(section, name) or {}).items()}


# -------------------------------------------------------------------------------------------------------- loading
class Landing:
    """The keys of one source (a file, a dict) landing in a configuration: each in-memory key remembers the spelling
    that gave it, so that two spellings of one key that disagree are refused."""

    def __init__(self, cfg: dict, schema: dict, where: str):
        self.cfg, self.schema, self.where = cfg, schema, where
        self.seen: dict[tuple[str, str], tuple[str, Any]] = {}

    def put(self, section: str, key: str, value: Any, spelling: str) -> None:
        """``cfg[section][key] = value`` (validated already), refusing a second spelling with another value."""
        before = self.seen.get((section, key))
        if before is not None and before[1] != value:
            names = ", ".join(b for _, _, b in owners(section, key))
            raise ConfigError(f"{self.where}{spelling} = {value!r} and {before[0]} = {before[1]!r} are the one key "
                              f"{section}.{key} (read by {names}): give it once")
        self.seen[(section, key)] = (spelling, value)
        self.cfg[section][key] = value

    def sub_table(self, section: str, name: str, table: dict, kind: str | None) -> bool:
        """Land the sub-table ``[section.name]`` of a block of :data:`GROUPS`; False when ``name`` is none. Its block
        keys land in memory where the flat keys do; the rest is the registered block's option table (validated with
        its declared keys, kept as ``cfg[section][name]`` as before)."""
        spelled = block_keys(section, name)
        if spelled is None or not isinstance(table, dict):
            return False
        entry = registry.get(kind, name) if kind and name in registry.names(kind) else None
        options = entry.keys if entry is not None else {}
        rest = {}
        for key, value in table.items():
            if key in spelled:
                sec, k = spelled[key]
                full = f"{section}.{name}.{key}"
                self.put(sec, k, check_value(self.schema[sec][k], value, f"{self.where}{full}"), full)
            elif key in options:
                rest[key] = value
            else:
                allowed = ", ".join(list(spelled) + [k for k in options if k not in spelled])
                raise ConfigError(f"{self.where}unknown key '{section}.{name}.{key}' (allowed in "
                                  f"{table_name(section, name)}: {allowed})")
        if entry is not None and (rest or not table):
            self.cfg[section][name] = check_options(options, rest, f"{section}.{name}", self.where)
        return True


def old_spelling_note(path, data: dict, cfg: dict) -> str | None:
    """The one note of a file that writes block keys flat: which keys, and the sub-tables they belong in."""
    olds, where_to = [], []

    def selected(sec, sel):
        return cfg.get(sec, {}).get(sel)

    for sec, keys in data.items():
        if not isinstance(keys, dict):
            continue
        flat = [k for k, v in keys.items() if not isinstance(v, dict) and moved(sec, k)]
        if flat:
            olds.append(f"[{sec}] {', '.join(flat)}")
            for k in flat:
                t = table_name(*target(sec, k, selected))
                if t not in where_to:
                    where_to.append(t)
    if not olds:
        return None
    one = len(olds) == 1 and "," not in olds[0]
    return (f"config '{path}': {'; '.join(olds)} {'is' if one else 'are'} the old spelling; write "
            f"{'it' if one else 'them'} in {', '.join(where_to)} (marths config --upgrade {path} writes the new form)")


# -------------------------------------------------------------------------------------------------------- upgrade
def upgrade_data(data: dict, cfg: dict) -> dict:
    """The tables of a file in the new dialect: every flat block key moved into its block's sub-table (the selected
    block's, else the first that reads it, as ``cfg``, the file's configuration, selects), every other table as it
    is. The new form loads to the same configuration."""
    out = {sec: (dict(v) if isinstance(v, dict) else v) for sec, v in data.items()}

    def selected(sec, sel):
        return cfg.get(sec, {}).get(sel)

    for sec, keys in data.items():
        if not isinstance(keys, dict):
            continue
        for k, v in keys.items():
            if isinstance(v, dict) or not moved(sec, k):
                continue
            tsec, block = target(sec, k, selected)
            del out[sec][k]
            table = out.setdefault(tsec, {})
            sub = table.get(block)
            if not isinstance(sub, dict):
                table[block] = sub = {}
            sub.setdefault(k, v)
    for sec in MOVED_SECTIONS:
        if sec in out and out[sec] == {}:
            del out[sec]
    return out


def relocate_paths(data: dict, schema: dict, old_dir: Path, new_dir: Path) -> bool:
    """Rewrite, in place, the relative file names of ``data`` (the path keys) that exist beside the old file so that
    they name the same file from ``new_dir``; whether any changed."""
    if Path(old_dir).resolve() == Path(new_dir).resolve():
        return False
    changed = False

    def fix(value):
        nonlocal changed
        if isinstance(value, list):
            return [fix(v) for v in value]
        if isinstance(value, str) and value and not Path(value).is_absolute() and (Path(old_dir) / value).exists():
            changed = True
            return os.path.relpath(Path(old_dir).resolve() / value, Path(new_dir).resolve())
        return value

    for sec, table in data.items():
        if not isinstance(table, dict) or sec not in schema:
            continue
        kind = {registry.SELECTORS[k][0]: k for k in registry.KINDS if k != "integrator"}.get(sec)
        for k, v in list(table.items()):
            if isinstance(v, dict):
                spelled = block_keys(sec, k) or {}
                opts = registry.get(kind, k).keys if kind and k in registry.names(kind) else {}
                for kk, vv in list(v.items()):
                    key = schema[spelled[kk][0]][spelled[kk][1]] if kk in spelled else opts.get(kk)
                    if key is not None and key.path:
                        v[kk] = fix(vv)
            elif k in schema[sec] and schema[sec][k].path:
                table[k] = fix(v)
    return changed


def _toml_key(name: str) -> str:
    return name if _BARE.match(name) else json.dumps(name)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else "nan" if math.isnan(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise ConfigError(f"cannot write {value!r} in TOML")


def dump_toml(data: dict, head: str = "") -> str:
    """``data`` (the tables of a file) as TOML: tables as ``[a.b]`` headers, arrays of tables as ``[[a]]``."""
    lines = [head] if head else []

    def table(path: list[str], t: dict):
        plain = {k: v for k, v in t.items() if not isinstance(v, dict) and not _tables(v)}
        if path and (plain or not any(isinstance(v, dict) or _tables(v) for v in t.values())):
            lines.extend(["", "[" + ".".join(_toml_key(p) for p in path) + "]"])
        lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in plain.items())
        for k, v in t.items():
            if isinstance(v, dict):
                table(path + [k], v)
            elif _tables(v):
                for item in v:
                    lines.extend(["", "[[" + ".".join(_toml_key(p) for p in path + [k]) + "]]"])
                    lines.extend(f"{_toml_key(kk)} = {_toml_value(vv)}" for kk, vv in item.items())

    table([], data)
    return "\n".join(lines).lstrip("\n") + "\n"


def _tables(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


_HEADER = re.compile(r"^\s*\[")
_STATEMENT = re.compile(r"^\s*(?:[A-Za-z0-9_-]+|\"[^\"]*\"|'[^']*')\s*=")


def _segments(lines: list[str]) -> list[dict]:
    """The file cut at its table headers: each segment its header's path (None before the first), whether it is an
    array of tables, its lines (the header first) and its statements ``(key, first line, end line)``."""
    segs = [{"path": None, "array": False, "lines": [], "stmts": []}]
    i = 0
    while i < len(lines):
        line, seg = lines[i], segs[-1]
        path = _header(line)
        if path is not None:
            segs.append({"path": path, "array": line.lstrip().startswith("[["), "lines": [line], "stmts": []})
            i += 1
            continue
        found = _statement(lines, i) if _STATEMENT.match(line) else None
        if found is None:
            seg["lines"].append(line)
            i += 1
            continue
        key, end = found
        n0 = len(seg["lines"])
        seg["lines"].extend(lines[i:end])
        seg["stmts"].append((key, n0, n0 + end - i))
        i = end
    return segs


def _header(line: str) -> tuple | None:
    """The path of a table header line (``[a.b]``, ``[[a]]``), else None."""
    if not _HEADER.match(line):
        return None
    try:
        node = tomllib.loads(line)
    except tomllib.TOMLDecodeError:
        return None
    path = []
    while isinstance(node, dict) and len(node) == 1:
        k = next(iter(node))
        path.append(k)
        node = node[k]
        if isinstance(node, list):
            node = node[0] if node else {}
    return tuple(path) or None


def _statement(lines: list[str], i: int) -> tuple[str, int] | None:
    """(key, end line) of the statement that starts at line ``i`` (a value may span lines), else None."""
    for j in range(i, min(len(lines), i + 500)):
        try:
            parsed = tomllib.loads("\n".join(lines[i:j + 1]))
        except tomllib.TOMLDecodeError:
            continue
        return (next(iter(parsed)), j + 1) if len(parsed) == 1 else None
    return None


def upgrade_text(text: str, new: dict) -> str | None:
    """``text`` (a file in the flat dialect) with its flat block keys moved, their comments with them, into the
    sub-tables of ``new`` (what :func:`upgrade_data` made of it), every other line kept; None where the text cannot
    be transformed line by line (then :func:`dump_toml` writes ``new``)."""
    segs = _segments(text.splitlines())
    moves: dict[tuple[str, str], list[str]] = {}
    for seg in segs:
        path = seg["path"]
        if path is None or len(path) != 1 or seg["array"]:
            continue
        gone: set[int] = set()
        for key, a, b in seg["stmts"]:
            if moved(path[0], key):
                dest = _destination(new, path[0], key)
                if dest is None:
                    return None
                moves.setdefault(dest, []).extend(seg["lines"][a:b])
                gone.update(range(a, b))
        seg["lines"] = [ln for n, ln in enumerate(seg["lines"]) if n not in gone]
        seg["dropped"] = path[0] not in new and len(gone) == sum(b - a for _, a, b in seg["stmts"])
    for (sec, block), body in moves.items():
        sub = next((s for s in segs if s["path"] == (sec, block) and not s["array"]), None)
        if sub is not None:
            n = _core_end(sub["lines"])
            sub["lines"][n:n] = body
            continue
        host = next((s for s in segs if s["path"] == (sec,) and not s["array"]), None)
        host = host or next((s for s in segs if s.get("dropped")), None)
        if host is None:
            return None
        host.setdefault("after", []).extend(["", table_name(sec, block)] + body)
    out: list[str] = []
    for seg in segs:
        lines, after = seg["lines"], seg.get("after", [])
        n = _core_end(lines)
        if seg.get("dropped"):      # a section whose keys all moved: its sub-tables take its place
            lines, n, after = lines[n:], 0, after[1:]
        out.extend(lines[:n] + after + lines[n:])
    result = "\n".join(out).strip("\n") + "\n"
    try:
        return result if tomllib.loads(result) == new else None
    except tomllib.TOMLDecodeError:
        return None


def _destination(new: dict, sec: str, key: str) -> tuple[str, str] | None:
    for tsec, _, block in owners(sec, key):
        sub = new.get(tsec, {}).get(block)
        if isinstance(sub, dict) and key in sub:
            return tsec, block
    return None


def _core_end(lines: list[str]) -> int:
    """The end of ``lines`` without its trailing blank lines."""
    n = len(lines)
    while n > 0 and not lines[n - 1].strip():
        n -= 1
    return n
