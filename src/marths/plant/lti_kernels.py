"""The LTI plant's numerics: exact discretization of its closed loop and its run-time kernels (numba).

:func:`discretize` is the exact zoh / foh discretization of z' = A z + Bq q + Br r over a step; ``_lin_step`` is one
step of a linear plant (state update and every reading, one call, allocation-free); ``_law_step`` one step of a plant
whose specimen has a restoring law from :mod:`marths.substructure.laws` (sub-steps, the law's force held over each).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy import linalg

from ..kernels import ss_advance, ss_output
from ..substructure import laws as _laws

__all__ = ["discretize"]


# --------------------------------------------------------------------------------------------------------------------
# discretization


def discretize(A, Bq, Br, h: float, method: str = "zoh"):
    """Exact discretization over a step h of z' = A z + Bq q + Br r, with r held (zero-order hold) and q held
    (``"zoh"``) or ramping linearly from q_a at the start to q_b at the end of the step (``"foh"``):
    z(h) = Phi z(0) + G1 q_a + G2 (q_b - q_a) + Gr r. Returns (Phi, G1, G2, Gr); G2 = 0 for ``"zoh"``.

    G1 = int_0^h e^(A s) ds Bq, G2 = (1/h) int_0^h e^(A s) (h - s) ds Bq, from one matrix exponential.
    """
    n, mq, mr = A.shape[0], Bq.shape[1], Br.shape[1]
    size = n + 2 * mq + mr
    F = np.zeros((size, size))
    F[:n, :n] = A * h
    F[:n, n:n + mq] = Bq * h
    F[:n, n + 2 * mq:] = Br * h
    F[n:n + mq, n + mq:n + 2 * mq] = np.eye(mq)   # q(t) = q_a + (q_b - q_a) t / h
    E = linalg.expm(F)
    Phi = E[:n, :n]
    G1 = E[:n, n:n + mq]
    G2 = E[:n, n + mq:n + 2 * mq] if method == "foh" else np.zeros((n, mq))
    Gr = E[:n, n + 2 * mq:]
    return Phi, G1, G2, Gr


# --------------------------------------------------------------------------------------------------------------------
# run-time kernels


@njit(cache=True)
def _lin_step(Ad, Bd, Cout, Dout, z, tmp, q, out):
    """z <- Ad z + Bd q, then out = Cout z + Dout q (the output after the step; :mod:`marths.kernels`)."""
    ss_advance(Ad, Bd, z, q, tmp)
    ss_output(Cout, Dout, z, q, out)


@njit(cache=True)
def _law_eval(code, d, P, S, max_iter, tol, r, kt):
    """Trial force of the restoring law ``code`` (1 bilinear, 2 Bouc-Wen) at ``d`` and commit it."""
    if code == 1:
        _laws._bilinear_kernel(d, P[0], P[1], P[2], S[0], S[1], S[2], S[3], r, kt)
        for i in range(d.shape[0]):
            S[0, i] = S[2, i]
            S[1, i] = S[3, i]
    else:
        _laws._boucwen_kernel(d, P[0], P[1], P[2], P[3], P[4], P[5], P[6], S[0], S[1], S[2], r, kt, max_iter, tol)
        for i in range(d.shape[0]):
            S[0, i] = d[i]
            S[1, i] = S[2, i]


@njit(cache=True)
def _law_step(Phi, G1, G2, Gr, Cx, Dx, Cf, Df, Fr, z, tmp, q, qprev, qa, qb, nsub, ramp, code, P, S, max_iter, tol,
              x, r, kt, out):
    """One loop step of the plant with a restoring law: ``nsub`` sub-steps, the law's force r held over each one
    and re-evaluated at its end (one-sub-step lag); the linear part exact (zoh, or foh when ``ramp``)."""
    nz = z.shape[0]
    m = q.shape[0]
    n = x.shape[0]
    for j in range(nsub):
        for i in range(m):
            if ramp:
                qa[i] = qprev[i] + (q[i] - qprev[i]) * (j / nsub)
                qb[i] = qprev[i] + (q[i] - qprev[i]) * ((j + 1) / nsub)
            else:
                qa[i] = q[i]
                qb[i] = q[i]
        for i in range(nz):
            acc = 0.0
            for c in range(nz):
                acc += Phi[i, c] * z[c]
            for c in range(m):
                acc += G1[i, c] * qa[c] + G2[i, c] * (qb[c] - qa[c])
            for c in range(n):
                acc += Gr[i, c] * r[c]
            tmp[i] = acc
        for i in range(nz):
            z[i] = tmp[i]
        for i in range(n):
            acc = 0.0
            for c in range(nz):
                acc += Cx[i, c] * z[c]
            for c in range(m):
                acc += Dx[i, c] * qb[c]
            x[i] = acc
        _law_eval(code, x, P, S, max_iter, tol, r, kt)
    if ramp:
        for i in range(m):
            qprev[i] = q[i]
    # outputs [x_true, f_true, lvdt, sensors, load_cells]
    for i in range(n):
        acc = 0.0
        for c in range(nz):
            acc += Cf[i, c] * z[c]
        for c in range(m):
            acc += Df[i, c] * q[c]
        for c in range(n):
            acc += Fr[i, c] * r[c]
        out[i] = x[i]
        out[n + i] = acc
        out[2 * n + i] = x[i]
        out[3 * n + i] = x[i]
        out[4 * n + i] = acc
