"""What the adaptive compensators of :mod:`marths.control.adaptive` share: option keys, their broadcast, the base class.

Every numeric option is one number for all DOFs or a list with one value per DOF (:func:`dof_key`); a ``*_limits``
option is one pair ``[low, high]`` for all DOFs or a list of pairs, one per DOF (:func:`limits_key`). A bad value
raises :class:`marths.errors.ConfigError` with one line naming ``compensation.<name>.<key>`` and the allowed range.
"""

from __future__ import annotations

import math

import numpy as np

from ..blocks import Signals
from ..keys import (Key, _outside, check_options, is_number, numbers_key, pair_per_item, pairs_key, per_item,
                    range_text)
from ..errors import ConfigError

INF = math.inf


# ----------------------------------------------------------------------------------------------- option helpers
def _range_text(lo, hi, lo_open=False, hi_open=False) -> str:
    return range_text(lo, hi, lo_open, hi_open)


_is_number = is_number


def _in(v: float, lo, hi, lo_open, hi_open) -> bool:
    """Whether ``v`` is finite and in the range (an infinite ``hi`` is no bound)."""
    return not _outside(v, lo, hi, lo_open, hi_open, True)


def dof_key(default, doc: str, lo=None, hi=None, lo_open=False, hi_open=False, optional=False) -> Key:
    """A key holding one number for all DOFs or a list of numbers, one per DOF, each in the range
    (:func:`marths.keys.numbers_key`)."""
    return numbers_key(default, doc, lo, hi, lo_open, hi_open, optional=optional)


def limits_key(default, doc: str, lo=None, hi=None) -> Key:
    """A key holding one pair [low, high] (low < high, both in the range) or a list of pairs, one per DOF
    (:func:`marths.keys.pairs_key`)."""
    return pairs_key(default, doc, lo, hi)


def _per_dof(value, n: int, full: str, dofs: Signals) -> np.ndarray:
    """One number or one per DOF -> array (n,) (:func:`marths.keys.per_item`)."""
    return per_item(value, n, full, dofs.names)


def _per_dof_limits(value, n: int, full: str, dofs: Signals):
    """One pair or one pair per DOF -> (low (n,), high (n,)) (:func:`marths.keys.pair_per_item`)."""
    return pair_per_item(value, n, full, dofs.names)


def _signals(dofs, where: str) -> Signals:
    if isinstance(dofs, Signals):
        return dofs
    if isinstance(dofs, int) and not isinstance(dofs, bool) and dofs >= 1:
        return Signals.numbered("dof", dofs)
    raise ConfigError(f"{where}: dofs must be a marths.blocks.Signals or a number of DOFs >= 1 (got {dofs!r})")


def _check_dt(dt, where: str) -> float:
    if not _is_number(dt) or not math.isfinite(dt) or dt <= 0:
        raise ConfigError(f"{where}: the loop step dt must be a number > 0 s (got {dt!r})")
    return float(dt)




class _Adaptive:
    """Shared construction: options validated against ``KEYS``, per-DOF arrays, ``info()``."""

    name = ""
    KEYS: dict = {}

    def __init__(self, dt, dofs=1, *, where: str | None = None, **options):
        self.where = where or f"compensation.{self.name}"
        self.options = check_options(self.KEYS, dict(options), self.where)
        self.dt = _check_dt(dt, self.where)
        self.dofs = _signals(dofs, self.where)
        self.n = len(self.dofs)
        self._configure()
        self.reset()

    def _vec(self, key: str) -> np.ndarray:
        return _per_dof(self.options[key], self.n, f"{self.where}.{key}", self.dofs)

    def _lim(self, key: str):
        return _per_dof_limits(self.options[key], self.n, f"{self.where}.{key}", self.dofs)

    def _configure(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def info(self) -> dict:
        """What the record says of the compensator: its name, loop step, DOFs and options."""
        return {"compensator": self.name, "dt": self.dt, "dofs": list(self.dofs.names),
                "options": {k: v for k, v in self.options.items()}}

