"""The calibration map of a VISA DAQ plant (:mod:`marths.plant.drivers.visa_daq`): volts <-> engineering units.

:class:`CalibrationMap` gives, per channel of the instrument (a TOML or JSON file, :func:`load_calibration`, or
inline tables, :func:`calibration_from_tables`): the setup's channel ``name``, the instrument ``channel``, ``gain``
(engineering units per volt), ``offset`` (engineering units at 0 V), ``unit`` (must be the setup's) and ``volts`` (the
valid range, V), one :class:`ChannelCal` each, grouped as the setup declares them (commands, LVDTs, sensors, load
cells). Every problem is one :class:`~marths.errors.ConfigError` line naming the file or table.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...blocks import Signals
from ...errors import ConfigError

__all__ = ["ChannelCal", "CalibrationMap", "load_calibration", "calibration_from_tables", "GROUPS", "DAC_RANGE_V",
           "DCV_RANGES_V"]

#: DAC output range of a 34907A / DAQM907A channel, V
DAC_RANGE_V = 12.0
#: DC-voltage ranges of the multiplexer inputs, V (the smallest that holds every channel's ``volts`` is configured)
DCV_RANGES_V = (0.1, 1.0, 10.0, 100.0, 300.0)

#: calibration groups: (group, the setup's declaration, words)
GROUPS = (("command", "actuators", "actuator command"), ("lvdt", "actuators", "LVDT"),
          ("sensor", "sensor_channels", "sensor"), ("load_cell", "load_cell_channels", "load cell"))
_ENTRY_KEYS = ("name", "channel", "gain", "offset", "unit", "volts")


# --------------------------------------------------------------------------------------------------- calibration
@dataclass(frozen=True)
class ChannelCal:
    """One channel's calibration: x = gain * v + offset (x in ``unit``, v in volts), valid for v in ``volts``."""

    group: str
    name: str
    channel: int
    gain: float
    offset: float
    unit: str
    volts: tuple[float, float]

    def to_volts(self, x):
        """Engineering units -> volts (the inverse of :meth:`to_eu`)."""
        return (np.asarray(x, dtype=float) - self.offset) / self.gain

    def to_eu(self, v):
        """Volts -> engineering units."""
        return self.gain * np.asarray(v, dtype=float) + self.offset

    def describe(self) -> str:
        return (f"{self.gain:g} {self.unit}/V, offset {self.offset:g} {self.unit}, range "
                f"[{self.volts[0]:g}, {self.volts[1]:g}] V")


@dataclass(frozen=True)
class CalibrationMap:
    """The channels of one instrument, each group in the order of the setup's declaration it calibrates."""

    command: tuple
    lvdt: tuple
    sensor: tuple
    load_cell: tuple
    source: str = "inline"
    meta: dict | None = None

    def group(self, name: str) -> tuple:
        return getattr(self, name)

    @property
    def inputs(self) -> tuple:
        """Every input entry (lvdt, sensor, load_cell)."""
        return self.lvdt + self.sensor + self.load_cell

    @property
    def scan(self) -> tuple:
        """The input channels, ascending (the order the instrument scans them in), each once."""
        return tuple(sorted({c.channel for c in self.inputs}))

    def as_dict(self) -> dict:
        return {g: [{"name": c.name, "channel": c.channel, "gain": c.gain, "offset": c.offset, "unit": c.unit,
                     "volts": list(c.volts)} for c in self.group(g)] for g, _, _ in GROUPS}


def _number(value, where: str, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where} = {value!r} must be {what}")
    return float(value)


def _entry(group: str, words: str, i: int, t, where: str, is_command: bool) -> ChannelCal:
    w = f"{where}[[{group}]] {i + 1}"
    if not isinstance(t, dict):
        raise ConfigError(f"{w} must be a table of {', '.join(_ENTRY_KEYS)}")
    for k in t:
        if k not in _ENTRY_KEYS:
            raise ConfigError(f"{w}: unknown key '{k}' (allowed: {', '.join(_ENTRY_KEYS)})")
    for k in ("name", "channel", "gain", "unit"):
        if k not in t:
            raise ConfigError(f"{w}: '{k}' must be set (name, channel, gain in unit/V, unit; offset, volts optional)")
    name = t["name"]
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{w}.name = {name!r} must be the setup's {words} channel name")
    w = f"{where}[[{group}]] {i + 1} ({name})"
    ch = t["channel"]
    if isinstance(ch, bool) or not isinstance(ch, int):
        raise ConfigError(f"{w}.channel = {ch!r} must be an instrument channel number such as 101 or 204")
    slot, n = divmod(ch, 100)
    if is_command and not (1 <= slot <= 3 and n in (4, 5)):
        raise ConfigError(f"{w}.channel = {ch} is not a D/A output: the DAC channels are s04 and s05 of a "
                          "34907A/DAQM907A module in slot s = 1..3 (104, 105, 204, 205, 304, 305)")
    if not is_command and not (1 <= slot <= 3 and 1 <= n <= 40):
        raise ConfigError(f"{w}.channel = {ch} is not a multiplexer input (slot 1..3, channel 01..40: 101..340)")
    gain = _number(t["gain"], f"{w}.gain", "a finite number of units per volt")
    if gain == 0.0:
        raise ConfigError(f"{w}.gain = 0 must be a finite number of units per volt other than 0")
    offset = _number(t.get("offset", 0.0), f"{w}.offset", "a finite number (units at 0 V)")
    unit = t["unit"]
    if not isinstance(unit, str) or not unit:
        raise ConfigError(f"{w}.unit = {unit!r} must be the unit of the channel (the setup's, e.g. mm or kN)")
    volts = t.get("volts", [-10.0, 10.0])
    if (not isinstance(volts, (list, tuple)) or len(volts) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in volts)
            or not volts[0] < volts[1]):
        raise ConfigError(f"{w}.volts = {volts!r} must be [low, high] in volts with low < high")
    limit = DAC_RANGE_V if is_command else DCV_RANGES_V[-1]
    if volts[0] < -limit or volts[1] > limit:
        raise ConfigError(f"{w}.volts = [{volts[0]:g}, {volts[1]:g}] is beyond the instrument's "
                          f"{'D/A output' if is_command else 'DC-voltage input'} range [-{limit:g}, {limit:g}] V")
    return ChannelCal(group, name, ch, gain, offset, unit, (float(volts[0]), float(volts[1])))


def calibration_from_tables(tables: dict, setup, where: str = "", source: str = "inline") -> CalibrationMap:
    """A :class:`CalibrationMap` for ``setup`` from tables ``{"command": [...], "lvdt": [...], "sensor": [...],
    "load_cell": [...]}`` (each a list of channel tables); ``sensor`` may be left out when the setup measures from its
    LVDTs (as many sensor channels as actuators: the LVDT channels are used). ``where`` prefixes every message."""
    if not isinstance(tables, dict):
        raise ConfigError(f"{where}the calibration must be a table of [[command]], [[lvdt]], [[sensor]], "
                          "[[load_cell]]")
    known = {g for g, _, _ in GROUPS} | {"meta"}
    for k in tables:
        if k not in known:
            raise ConfigError(f"{where}unknown calibration group '{k}' (allowed: command, lvdt, sensor, load_cell, "
                              "meta)")
    out = {}
    for group, decl, words in GROUPS:
        sig: Signals = getattr(setup, decl)
        given = tables.get(group)
        if given is None and group == "sensor" and len(setup.sensor_channels) == len(setup.actuators):
            out[group] = tuple(ChannelCal("sensor", s, c.channel, c.gain, c.offset, c.unit, c.volts)
                               for s, c in zip(setup.sensor_channels.names, out["lvdt"]))
            for s, c in zip(setup.sensor_channels.names, out[group]):
                _check_unit(c, sig, s, words, where)
            continue
        if given is None:
            raise ConfigError(f"{where}the calibration gives no [[{group}]] tables: one per {words} channel "
                              f"({', '.join(sig.names)})")
        if isinstance(given, dict):
            given = [given]
        if not isinstance(given, list):
            raise ConfigError(f"{where}[[{group}]] must be an array of tables, one per {words} channel")
        entries = [_entry(group, words, i, t, where, group == "command") for i, t in enumerate(given)]
        by_name = {}
        for e in entries:
            if e.name in by_name:
                raise ConfigError(f"{where}[[{group}]] names {words} channel '{e.name}' twice")
            if e.name not in sig.names:
                raise ConfigError(f"{where}[[{group}]] name '{e.name}' is not one of the setup's {words} channels "
                                  f"({', '.join(sig.names)})")
            by_name[e.name] = e
        missing = [n for n in sig.names if n not in by_name]
        if missing:
            raise ConfigError(f"{where}the calibration gives no [[{group}]] for {words} channel "
                              f"{', '.join(missing)} (the setup's: {', '.join(sig.names)})")
        out[group] = tuple(by_name[n] for n in sig.names)
        for n in sig.names:
            _check_unit(by_name[n], sig, n, words, where)
    dacs = [c.channel for c in out["command"]]
    if len(set(dacs)) != len(dacs):
        raise ConfigError(f"{where}two actuators are commanded through the same D/A channel ({dacs})")
    if set(dacs) & {c.channel for g in ("lvdt", "sensor", "load_cell") for c in out[g]}:
        raise ConfigError(f"{where}a D/A output channel is also listed as an input ({sorted(dacs)})")
    meta = tables.get("meta")
    return CalibrationMap(out["command"], out["lvdt"], out["sensor"], out["load_cell"], source,
                          dict(meta) if isinstance(meta, dict) else None)


def _check_unit(c: ChannelCal, sig: Signals, name: str, words: str, where: str) -> None:
    unit = sig.unit(name)
    if c.unit != unit:
        raise ConfigError(f"{where}[[{c.group}]] {name}: unit '{c.unit}' but the setup's {words} channel {name} is "
                          f"in '{unit}' (the calibration must give the setup's units)")


def load_calibration(path, setup, where: str = "") -> CalibrationMap:
    """The calibration map of a TOML or JSON file (``[[command]]``, ``[[lvdt]]``, ``[[sensor]]``, ``[[load_cell]]``,
    optional ``[meta]``) for ``setup``; every problem is one :class:`ConfigError` line naming the file."""
    p = Path(path)
    w = f"{where}calibration '{p}': "
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{where}calibration file '{p}' not found") from None
    except (IsADirectoryError, UnicodeDecodeError):
        raise ConfigError(f"{where}calibration file '{p}' is not a text file") from None
    try:
        data = json.loads(text) if p.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        kind = "JSON" if p.suffix.lower() == ".json" else "TOML"
        raise ConfigError(f"{w}not valid {kind} ({str(exc).splitlines()[0]})") from None
    return calibration_from_tables(data, setup, w, str(p))
