"""The force loop closed around the compensator on the design model (marths.control.force_design).

Independent truths: the closed form of the loop x(k+1) = x(k) - g x(k+1-d) on a plant that is a pure delay of d
samples (critical g = 2 sin(pi / (2 (2 d - 1))), the characteristic polynomial's root on the unit circle), and the
physical virtual LBCB's own stability, measured: the gravity column with ff+fb is stable at g = 0.7, unstable at 0.8.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from marths.control.force_design import critical_gain, spectral_radius

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _delay(d: int):
    """y(k) = u(k - d) as (A, B, C, D), d >= 1 (a shift register)."""
    A = np.eye(d, k=-1)
    B = np.zeros((d, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, d))
    C[0, -1] = 1.0
    return A, B, C, np.zeros((1, 1))


_PASS = (np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[1.0, 0.0]]))   # u = r


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_critical_gain_of_a_pure_delay_is_the_closed_form(d):
    expected = 2.0 * math.sin(math.pi / (2 * (2 * d - 1)))
    gc = critical_gain(_delay(d), _PASS, np.array([[2.0]]), np.array([0]), g_max=2.5, tol=1e-7)
    assert gc == pytest.approx(min(expected, 2.5), abs=2e-6)
    assert spectral_radius(_delay(d), _PASS, np.array([[2.0]]), np.array([0]), 0.9 * expected) < 1.0


def test_the_gravity_columns_design_check_is_a_conservative_guide():
    """examples/column_gravity.toml: the design model says the loop goes unstable at g = 0.548; the rig (the
    physical virtual LBCB, measured by 6 s runs) is stable at 0.7 and trips at 0.8."""
    import marths

    blocks = marths.build(str(EXAMPLES / "column_gravity.toml"))
    force = blocks.design_info["force"]
    assert 0.3 < force["critical_gain"] < 0.7
    assert force["spectral_radius"] < 1.0                 # at the example's g = 0.5
    assert force["margin"] == pytest.approx(force["critical_gain"] / 0.5)
