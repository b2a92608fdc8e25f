"""Options of the delay compensators (:mod:`marths.control.delay`): per-DOF keys, their validation and broadcast.

Every parameter of a delay compensator is one number for all DOFs or a list of one number per DOF; a bad value
raises :class:`~marths.errors.ConfigError` with one line naming ``compensation.<name>.<key>`` and the allowed range.
"""

from __future__ import annotations

import math

import numpy as np

from ..blocks import Signals
from ..keys import Key, check_options, check_value
from ..errors import ConfigError

#: largest delay (s) any option takes
MAX_DELAY_S = 1.0
_INT_TOL = 1e-9     # a shift i T_d / dt within this (relative) of an integer is that integer

DEFAULT_DELAY_S = 0.01

def _numbers(lo, hi, lo_open=False, hi_open=False, integer=False):
    """Validator of a Key: one number (integer) in the range, or a non-empty list of them (one per DOF)."""
    probe = Key("float", 0.0, "", lo, hi, lo_open, hi_open)
    rng = probe.range_text()
    what = "an integer" if integer else "a number"

    def validate(value, full):
        vals = value if isinstance(value, (list, tuple)) else [value]
        ok = bool(vals) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
        if ok and integer:
            ok = all(float(v).is_integer() for v in vals)
        if not ok:
            raise ConfigError(f"{full} = {value!r} must be {what} in {rng} or a list of them (one per DOF)")
        vals = [int(v) if integer else float(v) for v in vals]
        for v in vals:
            if not math.isfinite(v) or (lo is not None and (v <= lo if lo_open else v < lo)) \
                    or (hi is not None and (v >= hi if hi_open else v > hi)):
                raise ConfigError(f"{full} = {value!r} is out of range {rng} (one number or one per DOF)")
        return vals if isinstance(value, (list, tuple)) else vals[0]

    return validate


def _pkey(default, doc, lo=None, hi=None, lo_open=False, hi_open=False, integer=False, optional=False) -> Key:
    """A per-DOF numeric key (one number or one per DOF)."""
    return Key("any", default, doc, lo, hi, lo_open, hi_open, optional=optional,
               validate=_numbers(lo, hi, lo_open, hi_open, integer))


def _dofs(dofs) -> Signals:
    if isinstance(dofs, Signals):
        return dofs
    if isinstance(dofs, int) and not isinstance(dofs, bool) and dofs > 0:
        return Signals.numbered("dof", dofs)
    raise ConfigError(f"dofs must be a marths.blocks.Signals or a number of DOFs > 0 (got {dofs!r})")


def _param(keys: dict, name: str, value, dofs: Signals, where: str, integer: bool = False) -> np.ndarray:
    """``value`` checked against ``keys[name]`` and broadcast to one entry per DOF."""
    full = f"{where}.{name}"
    if isinstance(value, (np.ndarray, np.generic)):
        value = value.tolist()
    value = check_value(keys[name], value, full)
    n = len(dofs)
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ConfigError(f"{full} has {len(value)} values for the {n} DOFs ({', '.join(dofs.names)}); give one "
                              "number or one per DOF")
        arr = np.array(value, dtype=np.int64 if integer else float)
    else:
        arr = np.full(n, value, dtype=np.int64 if integer else float)
    return arr


def _where(ctx, default: str) -> str:
    cfg = getattr(ctx, "config", None)
    if isinstance(cfg, dict) and isinstance(cfg.get("compensation"), dict):
        mode = cfg["compensation"].get("mode")
        if isinstance(mode, str) and mode:
            return f"compensation.{mode}"
    return f"compensation.{default}"


def _dt(dt, where) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"{where}: the loop step must be > 0 s (got {dt})")
    return dt


def _listed(a: np.ndarray):
    """A per-DOF array for an info dict: a list of Python numbers."""
    return [x.item() if hasattr(x, "item") else x for x in a]



def _opts(keys, options, ctx, default):
    """The option table ``where`` of a registry factory and its options checked against ``keys``."""
    where = _where(ctx, default)
    return where, check_options(keys, dict(options or {}), where)
