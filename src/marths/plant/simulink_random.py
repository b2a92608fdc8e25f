"""Simulink's Random Number block, regenerated: the unit-normal sequence of a seed (thesis benchmarks: the vRTHS
companion package's band-limited white noise is this sequence times sqrt(power / sample time)).

The block's algorithm is published (MathWorks' documentation of the Random Number and Band-Limited White Noise
blocks; the generator of Park and Miller 1988, normals by Marsaglia's polar method):

* seed scrambling: s = floor(seed) mod 2^32; r = s >> 16; t = s & 32768;
  s = ((((s - (r << 16)) + t) << 16) + t + r) mod 2^32; then s = 1144108930 if s < 1, 2^31 - 2 if s > 2^31 - 2;
* uniforms: the Park-Miller minimal standard generator, s <- 16807 s mod (2^31 - 1), u = s / (2^31 - 1);
* normals: v1 = 2u - 1, v2 = 2u - 1 (two successive uniforms), q = v1^2 + v2^2, repeated while q > 1; the normal is
  v1 sqrt(-2 ln q / q) (one per accepted pair; v2 is discarded).

:func:`simulink_normals` gives n of them; :class:`SimulinkStream` continues a sequence chunk by chunk (the DAQ
model's ``noise_source = "simulink"``). Integer arithmetic in int64 (16807 (2^31 - 1) < 2^63).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_M = 2147483647          # 2^31 - 1


def scrambled_seed(seed: int) -> int:
    """The block's initial state for ``seed`` (module docstring)."""
    s = int(math.floor(seed)) % (1 << 32)
    r = s >> 16
    t = s & 32768
    s = ((((s - (r << 16)) + t) << 16) + t + r) % (1 << 32)
    if s < 1:
        s = 1144108930
    elif s > _M - 1:
        s = _M - 1
    return s


@njit(cache=True)
def _normals(s, out):
    """Fill ``out`` with the normals that follow the state ``s``; returns the state after them."""
    for k in range(out.shape[0]):
        while True:
            s = (16807 * s) % 2147483647
            v1 = 2.0 * (s / 2147483647.0) - 1.0
            s = (16807 * s) % 2147483647
            v2 = 2.0 * (s / 2147483647.0) - 1.0
            q = v1 * v1 + v2 * v2
            if q <= 1.0 and q > 0.0:
                break
        out[k] = v1 * math.sqrt(-2.0 * math.log(q) / q)
    return s


class SimulinkStream:
    """The normal sequence of one seed, drawn in chunks: ``fill(out)`` writes the next ``len(out)`` values."""

    def __init__(self, seed: int):
        self.seed = int(seed)
        self._s = np.int64(scrambled_seed(self.seed))

    def fill(self, out: np.ndarray) -> None:
        self._s = np.int64(_normals(self._s, out))


def simulink_normals(seed: int, n: int) -> np.ndarray:
    """The first ``n`` normals of Simulink's Random Number block with ``seed``."""
    out = np.empty(int(n))
    SimulinkStream(seed).fill(out)
    return out
