"""Simulink's Random Number block regenerated (marths.plant.simulink_random) and its use as the DAQ's noise source.

Independent truth: the published recurrence worked by hand in plain Python integers here (seed scrambling,
Park-Miller's minimal standard generator, Marsaglia's polar method), not through the module's kernel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from marths.plant.daqmodel import Channels, DAQPlant
from marths.plant.simulink_random import scrambled_seed, simulink_normals

from test_daq import EchoPlant, drive


def _by_hand(seed: int, n: int) -> list[float]:
    s = seed % 2**32
    r, t = s >> 16, s & 32768
    s = ((((s - (r << 16)) + t) << 16) + t + r) % 2**32
    s = 1144108930 if s < 1 else min(s, 2**31 - 2)
    out = []
    while len(out) < n:
        s = 16807 * s % (2**31 - 1)
        v1 = 2 * s / (2**31 - 1) - 1
        s = 16807 * s % (2**31 - 1)
        v2 = 2 * s / (2**31 - 1) - 1
        q = v1 * v1 + v2 * v2
        if q <= 1:
            out.append(v1 * math.sqrt(-2 * math.log(q) / q))
    return out


def test_seed_scrambling_by_the_formula():
    assert scrambled_seed(0) == 1144108930              # s = 0 < 1
    assert scrambled_seed(1) == 65536                    # ((1 - 0) + 0) << 16
    assert scrambled_seed(32768) == 32768                # ((32768 + 32768) << 16) + 32768 = 2^32 + 32768
    assert scrambled_seed(2**32) == scrambled_seed(0)    # mod 2^32


@pytest.mark.parametrize("seed", [0, 1, 23341, 4294967295])
def test_the_normals_are_the_recurrences(seed):
    """The first normals of seed 0: 1.16495351, 0.62683908, 0.07508015, 0.35160690, -0.69651254 (by hand)."""
    ref = _by_hand(seed, 200)
    np.testing.assert_array_equal(simulink_normals(seed, 200), ref)
    if seed == 0:
        np.testing.assert_allclose(ref[:5], [1.16495351, 0.62683908, 0.07508015, 0.35160690, -0.69651254],
                                   atol=5e-9)


def test_unit_variance_over_a_long_draw():
    x = simulink_normals(0, 200_000)          # sampling std of the std: 0.16 %; measured -0.11 %
    assert abs(x.std() - 1.0) < 0.005 and abs(x.mean()) < 0.01


def test_the_daq_source_gives_every_group_the_seeds_sequence_at_step_k():
    """noise_source = "simulink": sample k of the sequence with the reading after step k (k = 0 at reset), the
    LVDTs' and load cells' channel c both from seed + c (as the vRTHS package's two blocks share their seed)."""
    n = 5000                                   # past one chunk of 4096: the stream goes on where it was
    daq = DAQPlant(EchoPlant(), lvdt=Channels(noise_std=0.5), load_cells=Channels(noise_std=[2.0, 3.0]), seed=11,
                   noise_source="simulink")
    out, _ = drive(daq, np.zeros((n, 2)))
    seq = {c: np.asarray(_by_hand(11 + c, n + 1)) for c in (0, 1)}
    for c in (0, 1):
        np.testing.assert_allclose(out["lvdt"][:, c], 0.5 * seq[c][1:], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out["load_cells"][:, 0], 2.0 * seq[0][1:], rtol=0, atol=1e-14)
    np.testing.assert_allclose(out["load_cells"][:, 1], 3.0 * seq[1][1:], rtol=0, atol=1e-14)


def test_the_vrths_benchmark_draws_the_packages_noise():
    """marths benchmark vrths, case 1 (the default source): J5 18.99 % against the paper's 19.0 (18.47 with numpy
    draws of the same powers), J3 11.52 against 11.5 (11.69)."""
    from marths.benchmark import vrths

    sim = vrths.run_one(1)["criteria"]
    assert abs(sim["J5"] - 19.0) < 0.05 and abs(sim["J3"] - 11.5) < 0.05
    cfg = vrths.config(1, noise="numpy")
    assert cfg["daq"]["noise_source"] == "numpy"
    assert vrths.config(1, noise="default")["daq"]["noise_source"] == "simulink"
