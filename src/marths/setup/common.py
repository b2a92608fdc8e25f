"""Checks shared by the setups' constructors: every refusal is a one-line ConfigError naming the key.

The constructors' keyword arguments are named as the TOML keys of their option tables, and ``where`` is the table
(``setup.coupler2``), so that a message names ``setup.coupler2.stroke_mm`` whether the setup came from a TOML file or
from Python.
"""

from __future__ import annotations

import numpy as np

from ..blocks import Signals
from ..errors import ConfigError
from ..keys import pair_per_item, per_item

#: a layout whose (scaled) Jacobian at home has a condition number above this is refused as singular
CONDITION_LIMIT = 1e8
#: default stroke range of the actuators and planar kinds, mm (assumed: a +-2 in class servo-hydraulic actuator;
#: the small LBCB's actuators have +-50.8 mm, the benchmark does not state a stroke)
DEFAULT_STROKE_MM = (-50.0, 50.0)


def key(where: str, name: str) -> str:
    return f"{where}.{name}" if where else name


def names(value, n: int, default: tuple, full: str) -> tuple:
    """``n`` channel names: ``value`` (a list of strings) or ``default``."""
    if value is None:
        return tuple(default)
    if isinstance(value, str) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{full} = {value!r} must be a list of {n} names")
    value = tuple(value)
    if len(value) != n:
        raise ConfigError(f"{full} has {len(value)} names for {n} channels")
    try:
        Signals(value)  # unique, non-empty, no spaces
    except ConfigError as exc:
        raise ConfigError(f"{full}: {exc}") from None
    return value


def units(value, n: int, default: str, full: str) -> tuple:
    """``n`` unit strings: ``value`` (one string for all, or a list of n) or ``default`` for every channel."""
    if value is None:
        return (default,) * n
    if isinstance(value, str):
        return (value,) * n
    if not all(isinstance(v, str) for v in value) or len(value) != n:
        raise ConfigError(f"{full} = {value!r} must be one unit or a list of {n} units")
    return tuple(value)


def finite_array(value, full: str, what: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{full} = {value!r} must be {what}") from None
    if not np.isfinite(arr).all():
        raise ConfigError(f"{full} = {value!r} must be finite ({what})")
    return arr


def stroke_limits(value, n: int, full: str, actuators: tuple) -> np.ndarray:
    """(n, 2) stroke ranges [min, max] with min <= 0 <= max and min < max, from ``value``: None (the default range
    for every actuator), one [min, max] pair (for every actuator) or n rows (a list of one row: every actuator)."""
    if value is None:
        value = [list(DEFAULT_STROKE_MM)]
    lo, hi = pair_per_item(value, n, full, actuators, one_list=True, labels=("min", "max"), item="actuator")
    bad = np.flatnonzero(~((lo <= 0.0) & (hi >= 0.0)))
    if bad.size:
        i = int(bad[0])
        raise ConfigError(f"{full} row {i} (actuator {actuators[i]}) = [{lo[i]:g}, {hi[i]:g}] must be "
                          "[min, max] with min <= 0 <= max and min < max (the home stroke 0 must be in range)")
    return np.ascontiguousarray(np.column_stack((lo, hi)), dtype=float)


def capacities(value, n: int, full: str, unit: str) -> np.ndarray:
    """(n,) positive capacities (force in kN, velocity in mm/s; inf: no limit) from ``value``: None (unknown:
    inf), one number (every actuator) or one per actuator (a list of one number: every actuator)."""
    if value is None:
        return np.full(n, np.inf)
    arr = per_item(value, n, full, finite=False, one_list=True, item="actuator")
    if not np.all(arr > 0):
        raise ConfigError(f"{full} = {arr.tolist()} must be > 0 ({unit}; leave it out when unknown)")
    return arr


def tare(value, n: int) -> np.ndarray:
    if value is None:
        return np.zeros(n)
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise ConfigError(f"tare has shape {arr.shape}, the setup has {n} sensor channels")
    return arr
