"""Configuration keys: the leaf every block imports to declare its options (no marths import but errors).

:class:`Key` declares one key (type, default, unit, range or choices, meaning); :func:`check_value` validates one
value against it and :func:`check_options` a block's whole option table. The validators of the recurring kinds
("a number > 0 or one per channel", ...) live here, one each. :mod:`marths.config` reads TOML files into validated
configurations with these.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from .errors import ConfigError

INF = math.inf

ACTION_CHOICES = ("continue", "hold", "abort")


def _no_registry(kind: str) -> tuple:
    raise ConfigError(f"no block of kind '{kind}' is registered (import marths.registry first)")


#: the names registered for a kind of block: :mod:`marths.registry` installs its ``names`` here when imported (the
#: registry imports this module, never the reverse)
_registered_names: Callable[[str], tuple] = _no_registry


def use_registry(names: Callable[[str], tuple]) -> None:
    """Take the choices of keys declared with ``registry=`` from ``names(kind)`` (called by marths.registry)."""
    global _registered_names
    _registered_names = names


#: notes for the user collected while validating (old spellings accepted); the command line prints them
NOTES: list[str] = []


@dataclass(frozen=True)
class Key:
    """One configuration key: type, default, allowed range or choices, unit and meaning.

    Kinds: ``float``, ``int``, ``bool``, ``str``, ``band`` ([low, high] in Hz), ``list`` (numbers, each in the range,
    ``length`` of them when set), ``strlist`` (strings), ``matrix`` (rows of numbers, rectangular), ``table`` (a
    TOML table) and ``any`` (any TOML value). ``validate(value, key_name)`` may check and convert further (raise
    :class:`ConfigError`). ``registry`` names a kind of :mod:`marths.registry` whose names are the choices.
    """

    kind: str
    default: Any
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None
    optional: bool = False        # None allowed (meaning: derive it)
    length: int | None = None     # list: required number of entries
    validate: Callable | None = None
    registry: str | None = None   # choices are the names registered for this kind
    path: bool = False            # a file name: relative to the configuration file's folder when it exists there

    def allowed(self) -> tuple | None:
        if self.registry:
            return _registered_names(self.registry)
        return self.choices

    def range_text(self) -> str:
        choices = self.allowed()
        if choices:
            return "one of " + ", ".join(str(c) for c in choices)
        if self.lo is None and self.hi is None:
            return ""
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None or self.hi == INF else f"{self.hi:g}"
        return f"{'(' if self.lo_open or self.lo is None else '['}{lo}, {hi}{')' if self.hi_open or self.hi in (None, INF) else ']'}"


def _positive_numbers(value, full):
    vals = value if isinstance(value, list) else [value]
    if (not vals or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
            or not all(math.isfinite(v) and v > 0 for v in vals)):
        raise ConfigError(f"{full} = {value!r} must be a number > 0 or a list of them")
    return value


def _number(value, full: str, key: Key, what: str = "a number") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{full} = {value!r} must be {what}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{full} = {value} must be finite" + (f" (allowed {key.range_text()})"
                                                                  if key.range_text() else ""))
    return value


def _in_range(value: float, full: str, key: Key) -> None:
    lo_bad = key.lo is not None and (value <= key.lo if key.lo_open else value < key.lo)
    hi_bad = key.hi is not None and (value >= key.hi if key.hi_open else value > key.hi)
    if lo_bad or hi_bad:
        raise ConfigError(f"{full} = {value:g} is out of range {key.range_text()}")


def check_value(key: Key, value: Any, full: str) -> Any:
    """Validate ``value`` for ``key`` (named ``full`` in messages); returns the cleaned value."""
    if value is None:
        if key.optional:
            return None
        raise ConfigError(f"{full} must be set ({key.kind})")
    kind = key.kind
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{full} = {value!r} must be true or false")
    elif kind == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{full} = {value!r} must be a string")
        choices = key.allowed()
        if choices and value not in choices and value.replace("_", "-") in choices:
            NOTES.append(f"{full} = '{value}' is spelled '{value.replace('_', '-')}' now (the old spelling is "
                         "accepted)")
            value = value.replace("_", "-")
        if choices and value not in choices:
            raise ConfigError(f"{full} = '{value}' is not allowed ({key.range_text()})")
    elif kind == "band":
        if (not isinstance(value, (list, tuple)) or len(value) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            raise ConfigError(f"{full} = {value!r} must be two numbers [low, high] in Hz")
        lo, hi = float(value[0]), float(value[1])
        if not (key.lo < lo < hi <= key.hi):
            raise ConfigError(f"{full} = [{lo:g}, {hi:g}] is out of range (need {key.lo:g} < low < high <= {key.hi:g})")
        value = [lo, hi]
    elif kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(f"{full} = {value!r} must be an integer")
        _in_range(value, full, key)
    elif kind == "float":
        value = _number(value, full, key)
        _in_range(value, full, key)
    elif kind == "list":
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{full} = {value!r} must be a list of numbers")
        if key.length is not None and len(value) != key.length:
            raise ConfigError(f"{full} has {len(value)} entries, {key.length} are needed")
        value = [_number(v, full, key, "a list of numbers") for v in value]
        for v in value:
            _in_range(v, full, key)
    elif kind == "strlist":
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ConfigError(f"{full} = {value!r} must be a list of strings")
        if key.length is not None and len(value) != key.length:
            raise ConfigError(f"{full} has {len(value)} entries, {key.length} are needed")
        value = list(value)
    elif kind == "matrix":
        if (not isinstance(value, (list, tuple)) or not value
                or not all(isinstance(r, (list, tuple)) for r in value)):
            raise ConfigError(f"{full} must be a matrix: a list of rows, each a list of numbers")
        if len({len(r) for r in value}) != 1:
            raise ConfigError(f"{full} must be rectangular (rows of {sorted({len(r) for r in value})} entries)")
        value = [[_number(v, full, key, "a matrix of numbers") for v in r] for r in value]
    elif kind == "table":
        if not isinstance(value, dict):
            raise ConfigError(f"{full} must be a table")
        value = copy.deepcopy(value)
    elif kind != "any":
        raise ConfigError(f"{full}: key kind '{kind}' is unknown")
    if key.validate is not None:
        value = key.validate(value, full)
    if key.path and _BASE_DIR is not None:
        value = _resolve(value)
    return value


_BASE_DIR: Path | None = None


def set_base_dir(folder: Path | None) -> None:
    """The folder relative file names are looked up in while a configuration file is read (None: none)."""
    global _BASE_DIR
    _BASE_DIR = folder


def _resolve(value):
    """A relative file name that exists beside the configuration file is taken from there."""
    if isinstance(value, list):
        return [_resolve(v) for v in value]
    if isinstance(value, str) and value and not Path(value).is_absolute():
        cand = _BASE_DIR / value
        if cand.exists():
            return str(cand)
    return value


def check_options(keys: dict, values: dict, where: str, context: str = "") -> dict:
    """Validate a block's option table ``values`` (the table ``where``, e.g. ``compensation.lti``) against its
    ``keys``; returns every key (defaults filled in). ``context`` prefixes the messages (e.g. the file)."""
    if not isinstance(values, dict):
        raise ConfigError(f"{context}{where} must be a table of keys")
    out = {}
    for name, value in values.items():
        if name not in keys:
            allowed = ", ".join(keys) if keys else "none"
            raise ConfigError(f"{context}unknown key '{where}.{name}' (allowed in [{where}]: {allowed})")
        out[name] = check_value(keys[name], value, f"{context}{where}.{name}")
    for name, key in keys.items():
        if name not in out:
            out[name] = copy.deepcopy(key.default)
    return out
