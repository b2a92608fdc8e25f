"""The adaptive MIMO feedforward (issue 12, thesis 8.2.3): the advance of the learned inverse against e^{s dt}, the
recursive least squares against the known inverse of a plant, its guards, and the Chapter 7 test on the physical
LBCB with the steel column started from a design without the specimen."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from marths.blocks import Signals
from marths.config import load_config
from marths.control.adaptive_mimo import AdaptiveFeedforward, _advance, retard
from marths.errors import ConfigError
from marths.procedures.hybrid_test import run

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DT = 1e-3


def test_advance_is_the_taylor_polynomial_of_a_one_sample_advance():
    rng = np.random.default_rng(1)
    theta = rng.normal(size=(2, 2, 4)) * np.array([1.0, 1e-2, 1e-4, 1e-6])
    coef = np.zeros_like(theta)
    _advance(theta, np.ones(4), DT, coef)
    assert np.allclose(retard(coef, DT), theta, rtol=0, atol=1e-15)          # retard inverts it exactly
    from math import factorial

    for f in (1.0, 5.0, 20.0):     # C(jw) = Theta(jw) e^{jw dt} less the dropped terms T_p s^p (s dt)^q / q!, p + q > 3
        s = 2j * np.pi * f
        poly = lambda c: sum(c[..., p] * s**p for p in range(4))  # noqa: E731
        dropped = sum(theta[..., p] * s**p * (s * DT) ** q / factorial(q)
                      for p in range(4) for q in range(4 - p, 30))
        assert np.allclose(poly(coef), poly(theta) * np.exp(s * DT) - dropped, rtol=0, atol=1e-13)


def _siso_loop(comp, n_steps, plant_num, plant_den, target):
    """A plant G (zoh at DT) in closed loop with the compensator; y_k is the reading after u_{k-1}."""
    A, B, C, D = signal.cont2discrete(signal.tf2ss(plant_num, plant_den), DT, method="zoh")[:4]
    x = np.zeros(A.shape[0])
    u, y = np.zeros(1), np.zeros(1)
    ys, rs = np.zeros(n_steps), np.zeros(n_steps)
    comp.reset()
    for k in range(n_steps):
        r = np.array([target(k * DT)])
        y[0] = (C @ x)[0]
        comp.step(r, y, u)
        x = A @ x + B[:, 0] * u[0]
        ys[k], rs[k] = y[0], r[0]
    return rs, ys


def multisine(t):
    return 2.0 * np.sin(2 * np.pi * 0.7 * t) + 1.0 * np.sin(2 * np.pi * 2.3 * t + 1.0) + 0.5 * np.sin(2 * np.pi * 5.1 * t)


def test_rls_learns_the_inverse_of_a_second_order_plant_from_a_wrong_design():
    # G = w^2 / (s^2 + 2 zeta w s + w^2), w = 2 pi 12 Hz, zeta = 0.6: its inverse is the polynomial
    # 1 + (2 zeta / w) s + s^2 / w^2, the true design; the initial design is that of a 30 Hz plant (a bare rig
    # stiffer than the rig with its specimen)
    w, z = 2 * np.pi * 12, 0.6
    true = np.array([1.0, 2 * z / w, 1 / w**2, 0.0])
    w0 = 2 * np.pi * 30
    wrong = np.array([1.0, 2 * z / w0, 1 / w0**2, 0.0])
    dofs = Signals(("x",), "mm")
    adaptive = AdaptiveFeedforward(wrong.reshape(1, 1, 4), DT, dofs=dofs, forgetting=0.9995, bound=5.0)
    fixed = AdaptiveFeedforward(wrong.reshape(1, 1, 4), DT, dofs=dofs, start_s=1e6)     # never adapts
    n = 30000
    r, y = _siso_loop(adaptive, n, [w**2], [1, 2 * z * w, w**2], multisine)
    _, y0 = _siso_loop(fixed, n, [w**2], [1, 2 * z * w, w**2], multisine)
    last = slice(n - 5000, n)
    e_ad, e_fix = np.std(y[last] - r[last]), np.std(y0[last] - r[last])
    # measured: rms error 0.0062 (adaptive) against 0.180 (the wrong design), 29 times smaller
    assert e_ad < 0.1 * e_fix
    # the learned coefficients of the velocity and acceleration terms are the plant's inverse (with the backward
    # differences' and the zoh's half-sample lags absorbed): measured a 1.0000, b 0.0164 (true 0.0159), c 1.69e-4
    # (1.76e-4)
    got = adaptive.coef[0, 0]
    assert got[0] == pytest.approx(true[0], abs=0.02)
    assert got[1] == pytest.approx(true[1], rel=0.1) and got[2] == pytest.approx(true[2], rel=0.2)
    s = adaptive.summary()
    assert s["updates"] > 0.9 * n and s["outliers"] == 0 and s["adapt_dofs"] == ["x"]


def test_guards_quiet_target_outlier_and_bounds():
    dofs = Signals(("x",), "mm")
    c0 = np.array([1.0, 0.01, 1e-4, 0.0]).reshape(1, 1, 4)
    # a target at rest after a short motion: no update while quiet (poor excitation)
    comp = AdaptiveFeedforward(c0, DT, dofs=dofs, start_s=0.0)
    _siso_loop(comp, 4000, [1.0], [0.01, 1.0], lambda t: np.sin(2 * np.pi * t) if t < 1.0 else 0.0)
    s = comp.summary()
    assert s["quiet_samples"] > 2000                     # measured 2947 of the 3000 samples at rest
    # a sensor spike is refused as an outlier and does not move the coefficients
    comp = AdaptiveFeedforward(c0, DT, dofs=dofs, start_s=0.0)
    comp.reset()
    u, y = np.zeros(1), np.zeros(1)
    for k in range(3000):
        r = np.array([np.sin(2 * np.pi * k * DT)])
        y[0] = u[0]                                       # a perfect, delay-free plant ...
        if k == 2500:
            y[0] += 50.0                                  # ... and one 50 mm spike
        before = comp.coef.copy()
        comp.step(r, y, u)
    assert comp.summary()["outliers"] >= 1
    assert np.all(np.isfinite(comp.coef)) and np.max(np.abs(comp.coef - before)) < 1e-3
    # the box: a plant four times too soft drives the static gain to the bound 1 + 0.5 and no further
    comp = AdaptiveFeedforward(c0, DT, dofs=dofs, start_s=0.0, bound=0.5)
    _siso_loop(comp, 6000, [0.25], [0.01, 1.0], multisine)
    assert comp.coef[0, 0, 0] == pytest.approx(1.5, abs=1e-12) and comp.summary()["clipped_coefficients"] > 0


def test_watchdog_rolls_back_and_freezes_when_the_adaptation_would_overdrive_the_specimen():
    # a displacement sensor that slips (its gain falls from 1 to 0.5 between 6 and 11 s) on the 12 Hz plant whose
    # inverse is the initial design: adaptation would learn the slip, doubling the command, so the true displacement
    # becomes twice the target (measured: relative rms error of the true displacement 0.99 over the last 5 s). The
    # watchdog sees the measured tracking degrade (0.048 and 0.114 against a best window of 0.0005), restores the
    # coefficients of the best window and freezes: the true displacement stays on target (measured 0.00054)
    w, z = 2 * np.pi * 12, 0.6
    c0 = np.array([1.0, 2 * z / w, 1 / w**2, 0.0]).reshape(1, 1, 4)
    A, B, C, _ = signal.cont2discrete(signal.tf2ss([w**2], [1, 2 * z * w, w**2]), DT, method="zoh")[:4]

    def slipping(comp, n=24000):
        x, u, y = np.zeros(A.shape[0]), np.zeros(1), np.zeros(1)
        true, rs = np.zeros(n), np.zeros(n)
        comp.reset()
        for k in range(n):
            t = k * DT
            r = np.array([multisine(t)])
            true[k] = (C @ x)[0]
            y[0] = true[k] * (1.0 if t < 6 else max(0.5, 1 - 0.1 * (t - 6)))
            comp.step(r, y, u)
            x = A @ x + B[:, 0] * u[0]
            rs[k] = r[0]
        last = slice(n - 5000, n)
        return np.std(true[last] - rs[last]) / np.std(rs[last])

    dofs = Signals(("x",), "mm")
    guarded = AdaptiveFeedforward(c0, DT, dofs=dofs, bound=2.0)
    unguarded = AdaptiveFeedforward(c0, DT, dofs=dofs, bound=2.0, diverge=0.0)
    assert slipping(guarded) < 0.005 and slipping(unguarded) > 0.5
    s = guarded.summary()
    assert s["rollbacks"] == 1 and 6.0 < s["frozen_at_s"] < 12.0
    assert guarded.coef[0, 0, 0] == pytest.approx(1.0, abs=0.01) and unguarded.coef[0, 0, 0] > 1.8


def test_bad_options_are_one_line():
    with pytest.raises(ConfigError, match="adapt_dofs"):
        AdaptiveFeedforward(np.zeros((1, 1, 4)), DT, dofs=Signals(("x",), "mm"), adapt_dofs=["y"])
    with pytest.raises(ConfigError, match="filter_hz"):
        AdaptiveFeedforward(np.zeros((1, 1, 4)), DT, dofs=Signals(("x",), "mm"), filter_hz=600.0)
    with pytest.raises(ConfigError, match="supply"):
        run(load_config(None, {"compensation": {"mode": "adaptive-ff", "adaptive-ff": {"disturbances": ["supply"]}},
                               "record": {"duration": 0.5}}), write=False)


def test_chapter7_steel_column_learned_from_a_design_without_the_specimen():
    # examples/adaptive_ff.toml: the physical LBCB with the steel column, El Centro 10 %. The initial design is the
    # feedforward of the identified actuator models alone (no specimen): fixed, it gives NPAE 4.63 % (measured);
    # adapted, 1.90 % (seeds 1, 2: 1.85, 1.85 %); the goal is <= 2.5 %. Without the supply pressure fed forward the
    # polynomial inverse alone reaches 3.7 %: the rest of the error follows the supply's sag (correlation -0.93).
    ad = run(load_config(EXAMPLES / "adaptive_ff.toml"), write=False)
    fixed = run(load_config(EXAMPLES / "adaptive_ff.toml", {"compensation": {"mode": "ff"}}), write=False)
    assert not ad.aborted and not fixed.aborted
    assert ad.metrics["ux"]["npae_pct"] <= 2.5
    assert ad.metrics["ux"]["npae_pct"] < 0.6 * fixed.metrics["ux"]["npae_pct"]
    comp = ad.blocks.compensator
    assert comp.summary()["adapt_dofs"] == ["ux"] and comp.summary()["updates"] > 40000
