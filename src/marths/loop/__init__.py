"""The hybrid loop that wires the blocks, with pacing and interlocks.

:mod:`~marths.loop.hybrid` builds and drives a run (:class:`HybridLoop`), :mod:`~marths.loop.step` is the arithmetic
of one step, :mod:`~marths.loop.channels` what a run records and returns; :mod:`~marths.loop.executive` owns the run
(states, interlocks' actions, ramps, clock), with its pieces :mod:`~marths.loop.states`, :mod:`~marths.loop.kernels`,
:mod:`~marths.loop.policy`, :mod:`~marths.loop.clock` and :mod:`~marths.loop.shield`.
"""

from .hybrid import DESCRIPTIONS, Channel, HybridLoop, LoopResult, channel_layout

__all__ = ["HybridLoop", "LoopResult", "Channel", "channel_layout", "DESCRIPTIONS"]
