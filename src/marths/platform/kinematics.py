"""Kinematics of a parallel loading platform (thesis Chapter 4, Appendix A).

A platform is a set of n prismatic joints; joint i joins the fixed point ``a[i]`` (reaction frame) to the moving point
``b[i]`` (platform frame, relative to the motion center). A pose is the Cartesian 6-vector
``u = (ux, uy, uz, rx, ry, rz)`` in mm and rad, with R = Rz(rz) Ry(ry) Rx(rx) (yaw-pitch-roll, eq. 4.2).

All functions here are compiled with numba, take preallocated output arrays and allocate nothing, so that the loop can
call them every step. ``length`` means the joint length |s_i| (eq. 4.3); strokes (length minus the home length) are
formed by the callers.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..kernels import dense_solve

_CACHE = True


@njit(cache=_CACHE)
def rotation(rx, ry, rz, R):
    """Rotation matrix R = Rz(rz) Ry(ry) Rx(rx), thesis eq. (4.2). Writes into ``R`` (3x3)."""
    cx, sx = np.cos(rx), np.sin(rx)
    cy, sy = np.cos(ry), np.sin(ry)
    cz, sz = np.cos(rz), np.sin(rz)
    R[0, 0] = cz * cy
    R[0, 1] = cz * sy * sx - sz * cx
    R[0, 2] = cz * sy * cx + sz * sx
    R[1, 0] = sz * cy
    R[1, 1] = sz * sy * sx + cz * cx
    R[1, 2] = sz * sy * cx - cz * sx
    R[2, 0] = -sy
    R[2, 1] = cy * sx
    R[2, 2] = cy * cx


@njit(cache=_CACHE)
def _rotation_derivatives(rx, ry, rz, dR):
    """dR/drx, dR/dry, dR/drz of R = Rz Ry Rx into ``dR`` (3x3x3), thesis Appendix A (A.10)-(A.15)."""
    cx, sx = np.cos(rx), np.sin(rx)
    cy, sy = np.cos(ry), np.sin(ry)
    cz, sz = np.cos(rz), np.sin(rz)
    # d/drx
    dR[0, 0, 0] = 0.0
    dR[0, 0, 1] = cz * sy * cx + sz * sx
    dR[0, 0, 2] = -cz * sy * sx + sz * cx
    dR[0, 1, 0] = 0.0
    dR[0, 1, 1] = sz * sy * cx - cz * sx
    dR[0, 1, 2] = -sz * sy * sx - cz * cx
    dR[0, 2, 0] = 0.0
    dR[0, 2, 1] = cy * cx
    dR[0, 2, 2] = -cy * sx
    # d/dry
    dR[1, 0, 0] = -cz * sy
    dR[1, 0, 1] = cz * cy * sx
    dR[1, 0, 2] = cz * cy * cx
    dR[1, 1, 0] = -sz * sy
    dR[1, 1, 1] = sz * cy * sx
    dR[1, 1, 2] = sz * cy * cx
    dR[1, 2, 0] = -cy
    dR[1, 2, 1] = -sy * sx
    dR[1, 2, 2] = -sy * cx
    # d/drz
    dR[2, 0, 0] = -sz * cy
    dR[2, 0, 1] = -sz * sy * sx - cz * cx
    dR[2, 0, 2] = -sz * sy * cx + cz * sx
    dR[2, 1, 0] = cz * cy
    dR[2, 1, 1] = cz * sy * sx - sz * cx
    dR[2, 1, 2] = cz * sy * cx + sz * sx
    dR[2, 2, 0] = 0.0
    dR[2, 2, 1] = 0.0
    dR[2, 2, 2] = 0.0


@njit(cache=_CACHE)
def inverse_kinematics(u, a, b, lengths):
    """Joint lengths q_i = |p + R b_i - a_i| for the pose ``u``, thesis eqs. (4.1)-(4.3)."""
    R = np.empty((3, 3))
    rotation(u[3], u[4], u[5], R)
    for i in range(a.shape[0]):
        acc = 0.0
        for r in range(3):
            s = u[r] + R[r, 0] * b[i, 0] + R[r, 1] * b[i, 1] + R[r, 2] * b[i, 2] - a[i, r]
            acc += s * s
        lengths[i] = np.sqrt(acc)


@njit(cache=_CACHE)
def jacobian(u, a, b, J):
    """Analytic Jacobian J[i, s] = dq_i/du_s at the pose ``u`` (eqs. 4.7-4.8, Appendix A); rotation columns in mm/rad."""
    R = np.empty((3, 3))
    dR = np.empty((3, 3, 3))
    rotation(u[3], u[4], u[5], R)
    _rotation_derivatives(u[3], u[4], u[5], dR)
    s = np.empty(3)
    for i in range(a.shape[0]):
        acc = 0.0
        for r in range(3):
            s[r] = u[r] + R[r, 0] * b[i, 0] + R[r, 1] * b[i, 1] + R[r, 2] * b[i, 2] - a[i, r]
            acc += s[r] * s[r]
        inv = 1.0 / np.sqrt(acc)
        for r in range(3):
            J[i, r] = s[r] * inv
        for k in range(3):
            acc = 0.0
            for r in range(3):
                acc += s[r] * (dR[k, r, 0] * b[i, 0] + dR[k, r, 1] * b[i, 1] + dR[k, r, 2] * b[i, 2])
            J[i, 3 + k] = acc * inv


@njit(cache=_CACHE)
def solve6(M, rhs, x):
    """Solve the 6x6 system M x = rhs by Gaussian elimination with partial pivoting (M and rhs are overwritten).

    Returns False when M is singular to working precision.
    """
    return dense_solve(M, rhs, x, 0.0)


@njit(cache=_CACHE)
def _solve_least_squares(J, dq, du):
    """du = J^+ dq (J^{-1} when square, Moore-Penrose pseudo-inverse (J^T J)^{-1} J^T otherwise, eqs. 4.9-4.11)."""
    M = np.empty((6, 6))
    rhs = np.empty(6)
    if J.shape[0] == 6:
        for r in range(6):
            rhs[r] = dq[r]
            for c in range(6):
                M[r, c] = J[r, c]
    else:
        for r in range(6):
            acc = 0.0
            for i in range(J.shape[0]):
                acc += J[i, r] * dq[i]
            rhs[r] = acc
            for c in range(6):
                acc = 0.0
                for i in range(J.shape[0]):
                    acc += J[i, r] * J[i, c]
                M[r, c] = acc
    return solve6(M, rhs, du)


@njit(cache=_CACHE)
def lfkt_update(u, lengths_new, lengths_old, J, du):
    """Linearized forward kinematics u_{k+1} = u_k + J^+ (q_{k+1} - q_k), eqs. (4.9)-(4.10). Updates ``u`` in place.

    ``J`` is the Jacobian at u_k (constant or incremental: the caller decides when to refresh it). Returns False when
    J is singular.
    """
    dq = lengths_new - lengths_old
    ok = _solve_least_squares(J, dq, du)
    for s in range(6):
        u[s] += du[s]
    return ok


@njit(cache=_CACHE)
def forward_kinematics(lengths, a, b, u, tol, max_iter, J, q):
    """Exact forward kinematics by Gauss-Newton on eq. (4.4), starting from (and updating) the pose ``u``.

    Returns the number of iterations used; -1 when it did not converge within ``max_iter``. ``tol`` bounds the largest
    correction (mm or rad) of the last iteration. ``J`` (n x 6) and ``q`` (n) are work arrays.
    """
    du = np.empty(6)
    for it in range(max_iter):
        inverse_kinematics(u, a, b, q)
        jacobian(u, a, b, J)
        if not _solve_least_squares(J, lengths - q, du):
            return -1
        big = 0.0
        for s in range(6):
            u[s] += du[s]
            if abs(du[s]) > big:
                big = abs(du[s])
        if big < tol:
            return it + 1
    return -1


@njit(cache=_CACHE)
def force_map(J, tau, f):
    """Cartesian restoring forces f = J^T tau from joint forces, thesis eq. (4.15)."""
    for s in range(J.shape[1]):
        acc = 0.0
        for i in range(J.shape[0]):
            acc += J[i, s] * tau[i]
        f[s] = acc


@njit(cache=_CACHE)
def joint_forces(J, f, tau):
    """Joint forces tau that hold the Cartesian force f: J^T tau = f (square J; least norm J (J^T J)^-1 f otherwise)."""
    M = np.empty((6, 6))
    rhs = np.empty(6)
    n = J.shape[0]
    if n == 6:
        for r in range(6):
            rhs[r] = f[r]
            for c in range(6):
                M[r, c] = J[c, r]
        return solve6(M, rhs, tau)
    for r in range(6):
        rhs[r] = f[r]
        for c in range(6):
            acc = 0.0
            for i in range(n):
                acc += J[i, r] * J[i, c]
            M[r, c] = acc
    lam = np.empty(6)
    ok = solve6(M, rhs, lam)
    for i in range(n):
        acc = 0.0
        for c in range(6):
            acc += J[i, c] * lam[c]
        tau[i] = acc
    return ok


@njit(cache=_CACHE)
def inverse_kinematics_many(U, a, b, lengths):
    """Joint lengths for many poses: ``U`` (m, 6) -> ``lengths`` (m, n), eq. (4.3) vectorized over poses."""
    for k in range(U.shape[0]):
        inverse_kinematics(U[k], a, b, lengths[k])


@njit(cache=_CACHE)
def rate_limit(q_prev, q, v_max, dt):
    """Clip each stroke increment to |q_k - q_{k-1}| <= v_max dt, thesis eq. (4.12). Returns how many were clipped."""
    n_clipped = 0
    for i in range(q.shape[0]):
        step = v_max[i] * dt
        d = q[i] - q_prev[i]
        if d > step:
            q[i] = q_prev[i] + step
            n_clipped += 1
        elif d < -step:
            q[i] = q_prev[i] - step
            n_clipped += 1
    return n_clipped
