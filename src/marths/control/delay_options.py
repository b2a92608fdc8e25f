"""Options of the delay compensators (:mod:`marths.control.delay`): per-DOF keys, their validation and broadcast.

Every parameter of a delay compensator is one number for all DOFs or a list of one number per DOF; a bad value
raises :class:`~marths.errors.ConfigError` with one line naming ``compensation.<name>.<key>`` and the allowed range.
"""

from __future__ import annotations

import math

import numpy as np

from ..blocks import Signals
from ..keys import Key, check_options, check_value, numbers, numbers_key, per_item
from ..errors import ConfigError

#: largest delay (s) any option takes
MAX_DELAY_S = 1.0
_INT_TOL = 1e-9     # a shift i T_d / dt within this (relative) of an integer is that integer

DEFAULT_DELAY_S = 0.01

def _numbers(lo, hi, lo_open=False, hi_open=False, integer=False):
    """Validator of a Key: one number (integer) in the range, or a non-empty list of them (one per DOF)
    (:func:`marths.keys.numbers`)."""
    def validate(value, full):
        return numbers(value, full, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, integer=integer)

    return validate


def _pkey(default, doc, lo=None, hi=None, lo_open=False, hi_open=False, integer=False, optional=False) -> Key:
    """A per-DOF numeric key (one number or one per DOF; :func:`marths.keys.numbers_key`)."""
    return numbers_key(default, doc, lo, hi, lo_open, hi_open, integer=integer, optional=optional)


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
    return per_item(check_value(keys[name], value, full), len(dofs), full, dofs.names, integer=integer)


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
