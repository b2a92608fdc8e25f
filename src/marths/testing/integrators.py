"""The check of an integrator: the smallest loop of its kind, the Chapter 7 reference SDOF (f_n = 2 Hz, 5 %) for one
second under a step of ground acceleration from rest, against its closed form.

m u'' + c u' + k u = -m A (t >= 0), from rest: u(t) = -(m A / k) [1 - e^(-zeta w t) (cos w_d t + zeta / sqrt(1 -
zeta^2) sin w_d t)], w = sqrt(k / m), w_d = w sqrt(1 - zeta^2). Units kN, mm, s (A in mm/s^2).
"""

from __future__ import annotations

import math

import numpy as np

from ..blocks import Named
from .results import CheckFailure

#: the ground acceleration of the step, mm/s^2 (0.1 g)
STEP_ACCEL = 981.0
#: the largest difference from the closed form allowed, a fraction of its peak (the built-in schemes at 1 ms are
#: within 0.5 %: numerical damping and period error at w dt = 0.0126)
TOLERANCE = 0.01


def reference_sdof():
    """The Chapter 7 reference SDOF (k0 = k_num + k_exp), a :class:`~marths.substructure.models.StructuralModel`."""
    from ..substructure.models import sdof_chapter7

    return sdof_chapter7(reference=True)


def closed_form(model, t: np.ndarray, accel: float = STEP_ACCEL) -> np.ndarray:
    """u(t) (mm) of ``model`` (one DOF) from rest under a step of ground acceleration ``accel`` (mm/s^2)."""
    m, c, k = float(model.M[0, 0]), float(model.C[0, 0]), float(model.K0[0, 0])
    w = math.sqrt(k / m)
    zeta = c / (2.0 * math.sqrt(k * m))
    wd = w * math.sqrt(1.0 - zeta**2)
    decay = np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1.0 - zeta**2) * np.sin(wd * t))
    return -(m * accel / k) * (1.0 - decay)


def _fail(text: str):
    raise CheckFailure(text)


def _contract(integ) -> str:
    have = set(dir(integ))
    missing = [m for m in ("u", "reset", "step") if m not in have]
    if missing:
        _fail(f"not an integrator: it lacks {', '.join(missing)} (see marths.substructure.integrators.Integrator)")
    return f"{type(integ).__name__}" + (f" '{integ.name}'" if isinstance(integ, Named) and integ.name else "")


def _simulate(integ, model, n: int, f_if: np.ndarray) -> np.ndarray:
    """u at t_1 .. t_n: each call advances one step (after it, ``u`` is the displacement of the next sample)."""
    p = -(model.M @ model.iota) * STEP_ACCEL
    u = integ.u
    out = np.empty(n)
    for k in range(n):
        integ.step(p, f_if)
        if integ.u is not u:
            _fail(f"u is a new array after step {k}: write it in place")
        out[k] = u[0]
    return out


def _one_second(integ, model, dt: float) -> str:
    n = int(round(1.0 / dt))
    integ.reset()
    f_if = np.zeros(len(model.interface_dofs))
    u = _simulate(integ, model, n, f_if)
    if not np.all(np.isfinite(u)):
        _fail(f"u is not finite at t = {(int(np.flatnonzero(~np.isfinite(u))[0]) + 1) * dt:g} s")
    exact = closed_form(model, dt * np.arange(1, n + 1))
    err = np.abs(u - exact).max() / np.abs(exact).max()
    if not err < TOLERANCE:
        _fail(f"1 s of the SDOF under a step of {STEP_ACCEL:g} mm/s^2 differs from the closed form by {100 * err:.3g} "
              f"% of its peak (allowed {100 * TOLERANCE:g} %)")
    return f"1 s, {n} steps: {100 * err:.2g} % of the peak from the closed form"


def _reset(integ, model) -> str:
    f_if = np.zeros(len(model.interface_dofs))
    integ.reset()
    first = _simulate(integ, model, 10, f_if)
    integ.reset()
    if np.any(integ.u != 0.0):
        _fail("u is not at rest after reset()")
    again = _simulate(integ, model, 10, f_if)
    if not np.array_equal(first, again):
        _fail("the steps after a second reset() differ from those after the first")
    bad = f_if.copy()
    bad[0] = math.nan
    integ.step(-(model.M @ model.iota) * STEP_ACCEL, bad)
    integ.reset()
    after = _simulate(integ, model, 10, f_if)
    if not np.array_equal(first, after):
        _fail("reset() after a NaN interface force does not bring back the steps from rest")
    integ.reset()
    return "10 steps repeated to the bit, also after a NaN interface force"


def integrator_checks() -> list:
    """[(name, check(integ, model, dt))] of an integrator."""
    return [("contract", lambda integ, model, dt: _contract(integ)),
            ("reset", lambda integ, model, dt: _reset(integ, model)),
            ("run", _one_second)]
