"""Small compiled kernels shared by the blocks' run-time code (numba, no allocation)."""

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
