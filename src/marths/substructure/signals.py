"""The channels a numerical substructure declares (:class:`marths.blocks.Signals`): the ground-acceleration components
and the model's state. Re-exported by :mod:`marths.substructure.hybrid`.
"""

from __future__ import annotations

from ..blocks import Signals

__all__ = ["ground_signals", "state_signals"]


def ground_signals(n: int, unit: str = "mm/s^2", names=None) -> Signals:
    """Ground-acceleration components ("x", "y", "z" by default)."""
    names = tuple(names) if names is not None else ("x", "y", "z")[:n] if n <= 3 else tuple(f"g{i + 1}" for i in
                                                                                            range(n))
    return Signals(tuple(f"ag_{c}" for c in names), unit)


def state_signals(n: int, length_unit: str = "mm") -> Signals:
    """u1..un (length) then v1..vn (length/s)."""
    return Signals(tuple(f"u{i + 1}" for i in range(n)) + tuple(f"v{i + 1}" for i in range(n)),
                   (length_unit,) * n + (f"{length_unit}/s",) * n)
