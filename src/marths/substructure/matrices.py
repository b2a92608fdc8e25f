"""Matrices of the structural models (thesis Section 2.1, eqs. 2.1-2.12): the shear building's chain kernels, the
interface's Cartesian map T, the checks of M, K, C, the natural frequencies and the damping matrices.

Units are the models': masses kN s^2/mm, stiffnesses kN/mm, damping kN s/mm (any consistent set works); circular
frequencies in rad/s, frequencies in Hz where the name says so. Re-exported by :mod:`marths.substructure.models`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import ConfigError

__all__ = ["chain_deformation", "chain_assemble", "chain_assemble_add", "chain_stiffness", "chain_matrix",
           "cartesian_matrix", "natural_frequencies", "rayleigh_damping", "modal_damping"]


# ---------------------------------------------------------------------------------------------------- kernels
@njit(cache=True)
def chain_deformation(u, d):
    """Story drifts of a shear building: d_0 = u_0, d_i = u_i - u_{i-1}."""
    d[0] = u[0]
    for i in range(1, u.shape[0]):
        d[i] = u[i] - u[i - 1]


@njit(cache=True)
def chain_assemble(s, r):
    """DOF forces of story forces s: r_i = s_i - s_{i+1} (s_n = 0)."""
    n = s.shape[0]
    for i in range(n - 1):
        r[i] = s[i] - s[i + 1]
    r[n - 1] = s[n - 1]


@njit(cache=True)
def chain_assemble_add(s, r):
    """r += B^T s for the chain."""
    n = s.shape[0]
    for i in range(n - 1):
        r[i] += s[i] - s[i + 1]
    r[n - 1] += s[n - 1]


def chain_stiffness(k: np.ndarray) -> np.ndarray:
    """B^T diag(k) B of the chain: the tridiagonal shear-building stiffness of story stiffnesses k."""
    k = np.asarray(k, dtype=float)
    n = k.size
    K = np.zeros((n, n))
    kn = np.append(k[1:], 0.0)
    K[np.arange(n), np.arange(n)] = k + kn
    K[np.arange(n - 1), np.arange(1, n)] = -k[1:]
    K[np.arange(1, n), np.arange(n - 1)] = -k[1:]
    return K


def chain_matrix(n: int) -> np.ndarray:
    """The (n, n) drift matrix B of the chain (dense; for building matrices, not for the hot path)."""
    B = np.eye(n)
    B[np.arange(1, n), np.arange(n - 1)] = -1.0
    return B


# ----------------------------------------------------------------------------------------------------- helpers
def cartesian_matrix(cartesian_map, n_if: int) -> np.ndarray:
    """T (n_if, 6) from a list of Cartesian indices (one per interface DOF) or an (n_if, 6) matrix."""
    if cartesian_map is None:
        if n_if > 6:
            raise ConfigError(f"{n_if} interface DOFs need an explicit cartesian_map (the platform has 6 DOFs)")
        T = np.zeros((n_if, 6))
        T[np.arange(n_if), np.arange(n_if)] = 1.0
        return T
    a = np.asarray(cartesian_map)
    if a.ndim == 1:
        if a.size != n_if:
            raise ConfigError(f"cartesian_map has {a.size} entries for {n_if} interface DOFs")
        if not np.issubdtype(a.dtype, np.integer) and not np.all(a == np.round(a)):
            raise ConfigError("cartesian_map as a list must hold Cartesian DOF indices 0..5")
        idx = a.astype(int)
        if np.any(idx < 0) or np.any(idx > 5):
            raise ConfigError(f"cartesian_map indices {idx.tolist()} out of range 0..5 (ux, uy, uz, rx, ry, rz)")
        if len(set(idx.tolist())) != idx.size:
            raise ConfigError(f"cartesian_map {idx.tolist()} maps two interface DOFs to one Cartesian DOF")
        T = np.zeros((n_if, 6))
        T[np.arange(n_if), idx] = 1.0
        return T
    T = np.asarray(a, dtype=float)
    if T.shape != (n_if, 6):
        raise ConfigError(f"cartesian_map has shape {T.shape}, expected ({n_if}, 6)")
    if not np.all(np.isfinite(T)):
        raise ConfigError("cartesian_map has non-finite entries")
    if n_if and np.linalg.matrix_rank(T) < n_if:
        raise ConfigError("cartesian_map is rank deficient: two interface DOFs drive the same Cartesian motion")
    return T


def _square(name: str, A, n: int | None = None, where: str = "") -> np.ndarray:
    A = np.asarray(A, dtype=float)
    if A.ndim == 1 and name in ("M",):
        A = np.diag(A)
    if A.ndim == 0:
        A = A.reshape(1, 1)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ConfigError(f"{name}{where} must be a square matrix, got shape {A.shape}")
    if n is not None and A.shape[0] != n:
        raise ConfigError(f"{name}{where} is {A.shape[0]} x {A.shape[1]}, expected {n} x {n} (the size of M)")
    if not np.all(np.isfinite(A)):
        raise ConfigError(f"{name}{where} has non-finite entries")
    return A


def _symmetric(name: str, A: np.ndarray, where: str = "", rtol: float = 1e-8) -> None:
    scale = np.abs(A).max() if A.size else 0.0
    if scale > 0 and np.abs(A - A.T).max() > rtol * scale:
        raise ConfigError(f"{name}{where} is not symmetric (max |A - A^T| = {np.abs(A - A.T).max():.3g})")


def _positive_definite(name: str, A: np.ndarray, where: str = "", semi: bool = False) -> None:
    if not np.any(A - np.diag(np.diag(A))):  # diagonal: read it
        w = np.diag(A)
    elif not semi:
        try:
            np.linalg.cholesky(0.5 * (A + A.T))
            return
        except np.linalg.LinAlgError:
            w = np.linalg.eigvalsh(0.5 * (A + A.T))
    else:
        w = np.linalg.eigvalsh(0.5 * (A + A.T))
    scale = max(np.abs(w).max(), 1e-300)
    if (w.min() < -1e-10 * scale) if semi else (w.min() <= 1e-14 * scale):
        what = "positive semi-definite" if semi else "positive definite"
        raise ConfigError(f"{name}{where} is not {what} (smallest eigenvalue {w.min():.3g})")


def natural_frequencies(M: np.ndarray, K: np.ndarray, count: int | None = None,
                        vectors: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Circular natural frequencies (rad/s, ascending) and mass-normalized mode shapes (columns) of (K, M).

    ``count`` limits the result to the lowest modes; without ``vectors`` a diagonal M and tridiagonal K (a shear
    building) are solved in O(n count) by ``scipy.linalg.eigh_tridiagonal``.
    """
    from scipy.linalg import eigh, eigh_tridiagonal

    n = M.shape[0]
    sel = None if count is None else (0, min(count, n) - 1)
    Ks = 0.5 * (K + K.T)
    diagM = not np.any(M - np.diag(np.diag(M)))
    if not vectors and diagM and n > 2 and not np.any(np.triu(Ks, 2)):
        s = 1.0 / np.sqrt(np.diag(M))
        d = np.diag(Ks) * s * s
        e = np.diagonal(Ks, 1) * s[:-1] * s[1:]
        w2 = eigh_tridiagonal(d, e, eigvals_only=True, select="a" if sel is None else "i", select_range=sel)
        return np.sqrt(np.clip(w2, 0.0, None)), None
    if not vectors:
        w2 = eigh(Ks, 0.5 * (M + M.T), eigvals_only=True, subset_by_index=sel)
        return np.sqrt(np.clip(w2, 0.0, None)), None
    w2, phi = eigh(Ks, 0.5 * (M + M.T), subset_by_index=sel)
    return np.sqrt(np.clip(w2, 0.0, None)), phi


def _iota(iota, n: int, where: str = "") -> np.ndarray:
    """iota as (n,) (one ground component) or (n, n_g), n_g = 2 or 3; a row or a column of n values is (n,)."""
    if iota is None:
        return np.ones(n)
    a = np.asarray(iota, dtype=float)
    if a.ndim == 2 and a.shape[0] == n and 1 <= a.shape[1] <= 3:
        a = a[:, 0].copy() if a.shape[1] == 1 else a.copy()
    elif a.ndim <= 1 or (a.ndim == 2 and 1 in a.shape):
        a = a.ravel()
        if a.size != n:
            raise ConfigError(f"iota{where} has {a.size} entries, expected {n} (or an ({n}, n_g) matrix, n_g <= 3)")
    else:
        raise ConfigError(f"iota{where} has shape {a.shape}, expected ({n},) or ({n}, n_g) with n_g <= 3 ground "
                          "components")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"iota{where} has non-finite entries")
    return a


# -------------------------------------------------------------------------------------------- damping helpers
def rayleigh_damping(M, K, zeta, freqs_hz=None) -> np.ndarray:
    """C = a0 M + a1 K with damping ratio ``zeta`` at the two frequencies ``freqs_hz`` = (f1, f2).

    ``zeta`` is one ratio for both or a pair (zeta1, zeta2); ``freqs_hz`` defaults to the first two natural
    frequencies (the first alone for one DOF, which gives c = 2 zeta omega m).
    Solves zeta_i = a0 / (2 w_i) + a1 w_i / 2.
    """
    M = np.asarray(M, float)
    K = np.asarray(K, float)
    if freqs_hz is None:
        w = natural_frequencies(M, K, 2, vectors=False)[0]
        w1, w2 = (w[0], w[1]) if w.size > 1 else (w[0], w[0])
    else:
        f = np.atleast_1d(np.asarray(freqs_hz, float))
        w1, w2 = 2 * np.pi * f[0], 2 * np.pi * f[-1]
    z = np.atleast_1d(np.asarray(zeta, float))
    z1, z2 = z[0], z[-1]
    if w1 <= 0 or w2 <= 0:
        raise ConfigError("Rayleigh damping needs positive frequencies")
    if np.isclose(w1, w2):
        a0, a1 = z1 * w1, z1 / w1
    else:
        a0, a1 = np.linalg.solve([[1 / (2 * w1), w1 / 2], [1 / (2 * w2), w2 / 2]], [z1, z2])
    return a0 * M + a1 * K


def modal_damping(M, K, zetas) -> np.ndarray:
    """C = M Phi diag(2 zeta_i omega_i) Phi^T M (Phi mass-normalized): ratio zeta_i in every mode i.

    ``zetas`` is one ratio for all modes or one per mode. The result is in general a full matrix.
    """
    M = np.asarray(M, float)
    w, phi = natural_frequencies(M, np.asarray(K, float))
    z = np.broadcast_to(np.asarray(zetas, float), w.shape)
    Mphi = M @ phi
    C = Mphi @ np.diag(2 * z * w) @ Mphi.T
    return 0.5 * (C + C.T)
