"""The hybrid loop that wires the blocks, with pacing and interlocks."""

from .hybrid import DESCRIPTIONS, Channel, HybridLoop, LoopResult, channel_layout

__all__ = ["HybridLoop", "LoopResult", "Channel", "channel_layout", "DESCRIPTIONS"]
