"""Small compiled kernels shared by the blocks' run-time code (numba, no allocation).

:func:`ss_output` and :func:`ss_advance` are the one run-time discrete state-space kernel (y = C x + D w;
x <- A x + B w): the LTI compensator, the LQG feedback of ff+fb, the LTI plant and the virtual LBCB's identified
actuators step through them, each in its own order (output first for a compensator, state first for a plant's output
after the step).
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def dense_solve(M, rhs, x, rel):
    """Solve M x = rhs (M, rhs overwritten) by Gaussian elimination with partial pivoting; False when a pivot is
    below ``rel`` times the largest |entry| of M (singular)."""
    n = M.shape[0]
    big = 0.0
    for r in range(n):
        for c in range(n):
            if abs(M[r, c]) > big:
                big = abs(M[r, c])
    if not big > 0.0:
        return False
    tol = rel * big
    for c in range(n):
        p = c
        pv = abs(M[c, c])
        for r in range(c + 1, n):
            if abs(M[r, c]) > pv:
                pv = abs(M[r, c])
                p = r
        if not pv > tol:
            return False
        if p != c:
            for k in range(n):
                tmp = M[c, k]
                M[c, k] = M[p, k]
                M[p, k] = tmp
            tmp = rhs[c]
            rhs[c] = rhs[p]
            rhs[p] = tmp
        for r in range(c + 1, n):
            fac = M[r, c] / M[c, c]
            if fac != 0.0:
                for k in range(c, n):
                    M[r, k] -= fac * M[c, k]
                rhs[r] -= fac * rhs[c]
    for r in range(n - 1, -1, -1):
        acc = rhs[r]
        for k in range(r + 1, n):
            acc -= M[r, k] * x[k]
        x[r] = acc / M[r, r]
    return True


@njit(cache=True)
def ss_output(C, D, x, w, y):
    """y = C x + D w (a ``D`` with no columns, e.g. ``C[:, :0]``: y = C x, a strictly proper system)."""
    for i in range(C.shape[0]):
        acc = 0.0
        for k in range(x.shape[0]):
            acc += C[i, k] * x[k]
        for k in range(D.shape[1]):
            acc += D[i, k] * w[k]
        y[i] = acc


@njit(cache=True)
def ss_advance(A, B, x, w, xn):
    """x <- A x + B w (``xn``: scratch of x's size, holding the new state as well)."""
    n = x.shape[0]
    for i in range(n):
        acc = 0.0
        for k in range(n):
            acc += A[i, k] * x[k]
        for k in range(B.shape[1]):
            acc += B[i, k] * w[k]
        xn[i] = acc
    for i in range(n):
        x[i] = xn[i]
