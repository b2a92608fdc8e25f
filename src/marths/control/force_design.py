"""The force loop designed with the compensated displacement loop closed (thesis 8.2.2): its stability on the design
model.

The outer force loop (:mod:`marths.control.force_loop`) turns the force error into displacement targets that the
displacement compensator tracks on the plant; whether it is stable depends on the whole chain. At design time the
chain is linear: the plant's design model P (commands -> measured DOFs, the model the compensator was designed on),
the compensator C ([r; y] -> commands, :class:`~marths.blocks.Linear`), the force model f = K y with the loop's own
stiffness rows, and the loop with the earthquake's targets at rest,

    r_F(k) = r_F(k-1) - g K_FF^-1 f_F(k),

whose closed loop has the state [x_P(k), x_C(k), r_F(k-1)]. :func:`spectral_radius` gives its largest eigenvalue
modulus for a gain g, :func:`critical_gain` the gain where it reaches 1 (bisection on (0, 2]). For a plant that is a
pure delay of d samples and no compensation the closed form is 2 sin(pi / (2 (2d + 1))) (tests/test_force_design.py).
On the Chapter 7 column (`examples/column_gravity.toml`, ff+fb) the design model gives 0.55 where the physical virtual
LBCB is stable at 0.7 and unstable at 0.8: the design model has neither the specimen's interaction with the load
trains nor the platform's modes, so the figure is a guide (``info.design.force.critical_gain``), not a limit.
Design time only (numpy; python-control for the compensator's realization).
"""

from __future__ import annotations

import numpy as np


def _closed_loop(P, C, K_rows: np.ndarray, iF: np.ndarray, g: float) -> np.ndarray:
    """The closed loop's state matrix (module docstring). ``P``: (A, B, C, D) of the plant model, commands -> y, D = 0;
    ``C``: (A, B, C, D) of the compensator, [r; y] -> commands; ``K_rows`` (n_force, n): the force model's rows."""
    Ap, Bp, Cp, Dp = (np.atleast_2d(np.asarray(x, float)) for x in P)
    n = Cp.shape[0]
    nf = len(iF)
    Dc = np.asarray(C[3], float).reshape(-1, 2 * n)
    Bc = np.asarray(C[1], float).reshape(-1, 2 * n)          # (states, 2n): a static compensator has none
    nc = Bc.shape[0]
    Ac = np.asarray(C[0], float).reshape(nc, nc)
    Cc = np.asarray(C[2], float).reshape(Dc.shape[0], nc)
    if np.any(Dp != 0):
        raise ValueError("the plant model must be strictly proper (the measurement of step k does not see its command)")
    Br, By, Dr, Dy = Bc[:, :n], Bc[:, n:], Dc[:, :n], Dc[:, n:]
    S = np.zeros((n, nf))
    S[np.asarray(iF, np.int64), np.arange(nf)] = 1.0
    G = -float(g) * np.linalg.solve(K_rows[:, iF], K_rows @ Cp)        # r_F(k) = r_F(k-1) + G x_P(k)
    top = np.hstack([Ap + Bp @ (Dy @ Cp + Dr @ S @ G), Bp @ Cc, Bp @ Dr @ S])
    mid = np.hstack([By @ Cp + Br @ S @ G, Ac, Br @ S])
    bot = np.hstack([G, np.zeros((nf, nc)), np.eye(nf)])
    return np.vstack([top, mid, bot])


def spectral_radius(P, C, K_rows, iF, g: float) -> float:
    """Largest |eigenvalue| of the closed force loop at gain ``g`` (module docstring)."""
    return float(np.max(np.abs(np.linalg.eigvals(_closed_loop(P, C, np.asarray(K_rows, float), iF, g)))))


def critical_gain(P, C, K_rows, iF, g_max: float = 2.0, tol: float = 1e-4) -> float:
    """The gain in (0, g_max] where the closed force loop's spectral radius reaches 1 (bisection; ``g_max`` when it
    stays below, 0 when the loop is unstable already at a vanishing gain: the compensated loop itself is)."""
    def unstable(g):
        return spectral_radius(P, C, K_rows, iF, g) >= 1.0

    if unstable(tol):
        return 0.0
    if not unstable(g_max):
        return float(g_max)
    lo, hi = tol, float(g_max)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return lo


def design_check(plant, compensator_lti, K_rows, iF, g: float) -> dict:
    """{critical_gain, spectral_radius (at g), margin (critical / g)} of the force loop on the design model
    ``plant`` (a marths StateSpace with A, B, C, D) with the compensator's python-control realization."""
    import control  # design time only

    P = (plant.A, plant.B, plant.C, plant.D)
    C = tuple(np.asarray(x) for x in control.ssdata(compensator_lti))
    gc = critical_gain(P, C, K_rows, iF)
    return {"critical_gain": gc, "spectral_radius": spectral_radius(P, C, K_rows, iF, g),
            "margin": gc / float(g) if g > 0 else float("inf"),
            "description": "the force loop closed around the compensator on the design model (plant model, "
                           "compensator, f = K y with the loop's stiffness rows): the gain where it goes unstable "
                           "there, its spectral radius at the gain used, their ratio; the design model has no "
                           "specimen-load train interaction and no platform modes: a guide, not a limit"}
