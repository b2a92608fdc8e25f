"""What the adaptive compensators of :mod:`marths.control.adaptive` share: option keys, their broadcast, the base class.

Every numeric option is one number for all DOFs or a list with one value per DOF (:func:`dof_key`); a ``*_limits``
option is one pair ``[low, high]`` for all DOFs or a list of pairs, one per DOF (:func:`limits_key`). A bad value
raises :class:`marths.errors.ConfigError` with one line naming ``compensation.<name>.<key>`` and the allowed range.
"""

from __future__ import annotations

import math

import numpy as np

from ..blocks import Signals
from ..keys import Key, check_options
from ..errors import ConfigError

INF = math.inf


# ----------------------------------------------------------------------------------------------- option helpers
def _range_text(lo, hi, lo_open=False, hi_open=False) -> str:
    return Key("float", 0.0, "", lo, hi, lo_open, hi_open).range_text()


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _in(v: float, lo, hi, lo_open, hi_open) -> bool:
    if not math.isfinite(v):
        return False
    if lo is not None and (v <= lo if lo_open else v < lo):
        return False
    if hi is not None and hi != INF and (v >= hi if hi_open else v > hi):
        return False
    return True


def dof_key(default, doc: str, lo=None, hi=None, lo_open=False, hi_open=False, optional=False) -> Key:
    """A key holding one number for all DOFs or a list of numbers, one per DOF, each in the range."""
    rng = _range_text(lo, hi, lo_open, hi_open)

    def validate(value, full):
        vals = value if isinstance(value, (list, tuple)) else [value]
        if not vals or not all(_is_number(v) for v in vals):
            raise ConfigError(f"{full} = {value!r} must be a number in {rng} or a list of them, one per DOF")
        for v in vals:
            if not _in(float(v), lo, hi, lo_open, hi_open):
                raise ConfigError(f"{full} = {float(v):g} is out of range {rng}")
        return [float(v) for v in vals] if isinstance(value, (list, tuple)) else float(value)

    return Key("any", default, doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, optional=optional,
               validate=validate)


def limits_key(default, doc: str, lo=None, hi=None) -> Key:
    """A key holding one pair [low, high] (low < high, both in the range) or a list of pairs, one per DOF."""
    rng = _range_text(lo, hi)

    def validate(value, full):
        pairs = value if (isinstance(value, (list, tuple)) and value
                          and all(isinstance(p, (list, tuple)) for p in value)) else [value]
        for p in pairs:
            if (not isinstance(p, (list, tuple)) or len(p) != 2 or not all(_is_number(v) for v in p)):
                raise ConfigError(f"{full} = {value!r} must be a pair [low, high] in {rng} or a list of pairs, "
                                  "one per DOF")
            a, b = float(p[0]), float(p[1])
            if not (_in(a, lo, hi, False, False) and _in(b, lo, hi, False, False) and a < b):
                raise ConfigError(f"{full} = [{a:g}, {b:g}] is out of range (need low < high, both in {rng})")
        out = [[float(p[0]), float(p[1])] for p in pairs]
        return out if pairs is value else out[0]

    return Key("any", default, doc, lo=lo, hi=hi, validate=validate)


def _per_dof(value, n: int, full: str, dofs: Signals) -> np.ndarray:
    """One number or one per DOF -> array (n,)."""
    if isinstance(value, (list, tuple)):
        if len(value) != n:
            raise ConfigError(f"{full} has {len(value)} entries for the {n} DOFs ({', '.join(dofs.names)}); give one "
                              "number or one per DOF")
        return np.array(value, dtype=float)
    return np.full(n, float(value))


def _per_dof_limits(value, n: int, full: str, dofs: Signals):
    """One pair or one pair per DOF -> (low (n,), high (n,))."""
    if value and isinstance(value[0], (list, tuple)):
        if len(value) != n:
            raise ConfigError(f"{full} has {len(value)} pairs for the {n} DOFs ({', '.join(dofs.names)}); give one "
                              "pair or one per DOF")
        arr = np.array(value, dtype=float)
    else:
        arr = np.tile(np.array(value, dtype=float), (n, 1))
    return arr[:, 0].copy(), arr[:, 1].copy()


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

