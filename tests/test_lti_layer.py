"""One linear layer (issue 22 item 6): one frequency-response evaluator of a state-space system
(:func:`marths.lti.evaluate`) checked against python-control's, the gramians from python-control checked against
their Lyapunov equations and scipy's solver, and the balanced truncation against python-control's ``balred``."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy import linalg

from marths.lti import StateSpace, evaluate, unit_circle
from marths.sysid import realization


def _stable(n, m, p, seed, dt=None):
    """A random stable MIMO system (python-control's drss/rss draw it), as arrays."""
    np.random.seed(seed)    # python-control's rss/drss draw from numpy's global generator
    sys = control.drss(n, p, m, dt=dt) if dt else control.rss(n, p, m)
    return (np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D)), sys


F_HZ = np.linspace(0.1, 200.0, 97)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_discrete_response_is_python_controls(seed):
    (A, B, C, D), sys = _stable(8, 3, 2, seed, dt=1e-3)
    ref = np.moveaxis(sys.frequency_response(2 * np.pi * F_HZ).complex, -1, 0)     # (nf, p, m)
    mine = StateSpace(A, B, C, D, 1e-3).freqresp(F_HZ)
    fast = evaluate(A, B, C, D, unit_circle(F_HZ, 1e-3), cond_limit=1e8)
    scale = np.abs(ref).max()
    assert np.abs(mine - ref).max() < 1e-12 * scale          # measured 4e-15 to 7.2e-14
    assert np.abs(fast - ref).max() < 1e-12 * scale          # the eigen path: measured 2.8e-15 to 1.9e-14


@pytest.mark.parametrize("seed", [0, 1])
def test_the_continuous_response_is_python_controls(seed):
    (A, B, C, D), sys = _stable(10, 2, 3, seed)
    ref = np.moveaxis(sys.frequency_response(2 * np.pi * F_HZ).complex, -1, 0)
    got = realization.continuous_freqresp(A, B, C, D, F_HZ)
    assert np.abs(got - ref).max() < 1e-12 * np.abs(ref).max()       # measured 2.6e-14, 7.0e-14


def test_a_system_without_states_is_its_feedthrough():
    D = np.array([[1.0, 2.0]])
    out = evaluate(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), D, unit_circle(F_HZ, 1e-3))
    assert out.shape == (F_HZ.size, 1, 2) and np.all(out == D)


def test_gramians_solve_their_lyapunov_equations():
    (A, B, C, _), _ = _stable(12, 3, 2, 4)
    Xc, Yo = realization.gramians(A, B, C)
    # the equations themselves (an invariant), and scipy's solver (a second method)
    assert np.abs(A @ Xc + Xc @ A.T + B @ B.T).max() < 1e-10 * np.abs(Xc).max() * np.abs(A).max()
    assert np.abs(A.T @ Yo + Yo @ A + C.T @ C).max() < 1e-10 * np.abs(Yo).max() * np.abs(A).max()
    assert np.abs(Xc - linalg.solve_continuous_lyapunov(A, -B @ B.T)).max() < 1e-10 * np.abs(Xc).max()
    assert np.abs(Yo - linalg.solve_continuous_lyapunov(A.T, -C.T @ C)).max() < 1e-10 * np.abs(Yo).max()


@pytest.mark.parametrize("order", [3, 6, 9])
def test_balanced_truncation_is_python_controls_balred(order):
    """The same square-root method: the reduced models' responses agree (measured 1.1e-13 to 1.5e-13 of the full
    model's peak), and the bound (5.109) holds on the grid."""
    (A, B, C, D), sys = _stable(12, 2, 2, 7)
    bt = realization.balanced_truncation(A, B, C, D, order=order)
    red = control.balred(sys, order, method="truncate")
    assert bt.A.shape == (order, order) == red.A.shape
    G = realization.continuous_freqresp(*bt.system, F_HZ)
    Gc = realization.continuous_freqresp(red.A, red.B, red.C, red.D, F_HZ)
    Gf = realization.continuous_freqresp(A, B, C, D, F_HZ)
    assert np.abs(G - Gc).max() < 1e-11 * np.abs(Gf).max()
    err = np.linalg.svd(G - Gf, compute_uv=False)[:, 0].max()
    assert err <= bt.upper_bound * (1 + 1e-9)          # 2 sum_{i>r} sigma_i (5.109)
