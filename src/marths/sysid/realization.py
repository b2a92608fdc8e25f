"""State-space realizations of identified transfer matrices and their reduction (thesis Section 5.5, 5.6.6).

* :func:`common_denominator_realization` - the block controllable canonical form (5.93) of G(s) = N(s)/d(s) + D:
  n m states for a denominator of degree n and m inputs;
* :func:`pole_residue_realization` - the equivalent real block-modal form of G(s) = sum_k R_k / (s - p_k): m states
  per real pole, 2 m per complex pair (n m in all, as (5.93), without the ill-conditioned monomial coefficients);
* :func:`hankel_singular_values` - sigma_i = sqrt(lambda_i(Y_o X_c)) (5.98)-(5.106) from the Lyapunov equations;
* :func:`balanced_truncation` - square-root balanced truncation (5.107)-(5.112) with the bounds
  sigma_{r+1} <= ||G - G_r||_inf <= 2 sum_{i>r} sigma_i (5.109);
* :func:`minimal_realization` - balanced truncation of the states whose Hankel singular values are numerically zero
  (uncontrollable or unobservable, Theorem 5.2);
* :func:`is_stable`, :func:`continuous_freqresp`.

Everything is continuous time (the bound (5.109) is a continuous-time result); the identification procedure
discretizes the reduced model by zero-order hold (:func:`marths.lti.zoh`) for the discrete LQG design.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy import linalg

from ..lti import evaluate


def continuous_freqresp(A, B, C, D, f_hz) -> np.ndarray:
    """C (j w I - A)^-1 B + D at ``f_hz``: (nf, p, m) (:func:`marths.lti.evaluate`, through the eigenvectors of A
    when their condition number is below 1e8)."""
    return evaluate(A, B, C, D, 2j * np.pi * np.asarray(f_hz, float), cond_limit=1e8)


def is_stable(A, dt: float | None = None, margin: float = 0.0) -> bool:
    """Continuous: every eigenvalue has Re < -margin; discrete (``dt`` given): every |eigenvalue| < 1 - margin."""
    ev = np.linalg.eigvals(np.asarray(A))
    if dt is None:
        return bool(np.all(ev.real < -margin))
    return bool(np.all(np.abs(ev) < 1.0 - margin))


def common_denominator_realization(den, num, D=None):
    """Block controllable canonical form (5.93) of G(s) = N(s) / d(s) + D.

    ``den``: d(s), highest power first (made monic), degree n; ``num``: (p, m, n) coefficients of N(s), highest
    power first, degree n - 1 (strictly proper part). Returns (A, B, C, D) with n m states.
    """
    den = np.asarray(den, float)
    num = np.asarray(num, float) / den[0]
    den = den / den[0]
    n = len(den) - 1
    p, m, k = num.shape
    if k > n:
        raise ValueError(f"numerator of degree {k - 1} is not strictly proper for a denominator of degree {n}")
    if k < n:
        num = np.concatenate([np.zeros((p, m, n - k)), num], axis=2)
    I = np.eye(m)
    A = np.zeros((n * m, n * m))
    for j in range(n):
        A[:m, j * m:(j + 1) * m] = -den[j + 1] * I
    for j in range(1, n):
        A[j * m:(j + 1) * m, (j - 1) * m:j * m] = I
    B = np.zeros((n * m, m))
    B[:m] = I
    C = np.hstack([num[:, :, j] for j in range(n)])
    D = np.zeros((p, m)) if D is None else np.asarray(D, float)
    return A, B, C, D


def pole_residue_realization(poles, residues, D=None, tol: float = 1e-8):
    """Real block-modal realization of G(s) = sum_k R_k / (s - p_k) + D.

    ``poles`` closed under conjugation; ``residues`` (n, p, m), conjugate for conjugate poles. A real pole gives the
    block (p I_m, I_m, R); a pair p = sigma + j omega gives x_r' = sigma x_r - omega x_i + u, x_i' = omega x_r +
    sigma x_i, y = 2 Re(R) x_r - 2 Im(R) x_i. Returns (A, B, C, D) with n m states.
    """
    poles = np.asarray(poles, complex)
    R = np.asarray(residues, complex)
    p, m = R.shape[1:]
    I = np.eye(m)
    blocks_A, blocks_B, blocks_C = [], [], []
    scale = np.maximum(np.abs(poles), 1e-300)
    for k, pk in enumerate(poles):
        if abs(pk.imag) <= tol * scale[k]:
            blocks_A.append(pk.real * I)
            blocks_B.append(I)
            blocks_C.append(R[k].real)
        elif pk.imag > 0:
            s, w = pk.real, pk.imag
            blocks_A.append(np.block([[s * I, -w * I], [w * I, s * I]]))
            blocks_B.append(np.vstack([I, np.zeros((m, m))]))
            blocks_C.append(np.hstack([2 * R[k].real, -2 * R[k].imag]))
    A = linalg.block_diag(*blocks_A)
    B = np.vstack(blocks_B)
    C = np.hstack(blocks_C)
    D = np.zeros((p, m)) if D is None else np.asarray(D, float)
    return A, B, C, D


def gramians(A, B, C) -> tuple[np.ndarray, np.ndarray]:
    """Controllability X_c (5.100) and observability Y_o (5.98) gramians of a stable (A, B, C): python-control's
    ``gram`` (SLICOT SB03MD: A X + X A^T + B B^T = 0, A^T Y + Y A + C^T C = 0), symmetrized (the same as scipy's
    Lyapunov solver to 2e-15 relative on the coupled actuator models)."""
    if not is_stable(A):
        raise ValueError("gramians need a stable A (Hurwitz)")
    A, B, C = (np.asarray(M, float) for M in (A, B, C))
    sys = control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])))
    Xc, Yo = np.asarray(control.gram(sys, "c")), np.asarray(control.gram(sys, "o"))
    return 0.5 * (Xc + Xc.T), 0.5 * (Yo + Yo.T)


def _psd_factor(X):
    w, V = np.linalg.eigh(X)
    w = np.clip(w, 0.0, None)
    return V * np.sqrt(w)[None, :]


def hankel_singular_values(A, B, C) -> np.ndarray:
    """sigma_i = sqrt(lambda_i(Y_o X_c)) (5.106), largest first: the singular values of Lo^T Lc (Lc Lc^T = X_c,
    Lo Lo^T = Y_o). Not python-control's ``hsvd``, which takes the square roots of the eigenvalues of the product
    X_c Y_o: on a 108-state realization of the actuator models in an ill-conditioned basis it loses the small values
    (1e-4 relative error on the 18th, against 1.2e-7 here; tests/test_sysid.py)."""
    Xc, Yo = gramians(A, B, C)
    Lc, Lo = _psd_factor(Xc), _psd_factor(Yo)
    return np.linalg.svd(Lo.T @ Lc, compute_uv=False)


@dataclass
class BalancedTruncation:
    """A reduced realization (A, B, C, D) of order r, the Hankel singular values of the full one and the bounds
    sigma_{r+1} <= ||G - G_r||_inf <= 2 sum_{i>r} sigma_i (5.109)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    hsv: np.ndarray
    order: int
    lower_bound: float
    upper_bound: float
    n_full: int

    @property
    def system(self):
        return self.A, self.B, self.C, self.D


def balanced_truncation(A, B, C, D=None, order: int | None = None, tol: float | None = None) -> BalancedTruncation:
    """Square-root balanced truncation of a stable realization (5.107)-(5.112).

    Keeps ``order`` states, or (``tol``) the fewest states whose bound 2 sum_{i>r} sigma_i is below ``tol``, or
    (neither) every state with sigma_i > 1e-7 sigma_1 (a minimal realization: the gramians of a realization with
    clustered poles are accurate to about 1e-8 relative, so smaller values are numerically zero).
    With Lc Lc^T = X_c, Lo Lo^T = Y_o and Lo^T Lc = U Sigma V^T, the balancing projections are T = Lc V_r Sigma_r^-1/2 and T^-1 = Sigma_r^-1/2 U_r^T Lo^T,
    so that A_r = T^-1 A T, B_r = T^-1 B, C_r = C T, D_r = D.

    Not python-control's ``balred`` (SLICOT AB09AD, the same square-root method: the reduced models' frequency
    responses agree with these to 2e-14 of the full model's peak on the coupled actuator models), because AB09AD
    silently returns fewer states than asked when some Hankel singular values are below its own tolerance (asked for
    7 states of a system whose minimal order is 6, it returns 6), and a requested ``order`` is kept here.
    """
    A, B, C = (np.asarray(M, float) for M in (A, B, C))
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.asarray(D, float)
    Xc, Yo = gramians(A, B, C)
    Lc, Lo = _psd_factor(Xc), _psd_factor(Yo)
    U, sig, Vt = np.linalg.svd(Lo.T @ Lc)
    n = len(sig)
    tail = np.concatenate([np.cumsum(sig[::-1])[::-1], [0.0]])  # tail[r] = sum_{i >= r} sigma_i (0-based)
    if order is not None:
        r = int(order)
    elif tol is not None:
        r = next(k for k in range(n + 1) if 2 * tail[k] <= tol)
    else:
        r = int(np.sum(sig > 1e-7 * sig[0]))
    if not 0 < r <= n:
        raise ValueError(f"order {r} is out of range (1..{n})")
    Sr = sig[:r] ** -0.5
    T = Lc @ Vt[:r].T * Sr[None, :]
    Ti = (U[:, :r] * Sr[None, :]).T @ Lo.T
    Ar, Br, Cr = Ti @ A @ T, Ti @ B, C @ T
    lower = float(sig[r]) if r < n else 0.0
    return BalancedTruncation(Ar, Br, Cr, D.copy(), sig, r, lower, float(2 * tail[r]), n)


def minimal_realization(A, B, C, D=None, tol: float = 1e-7):
    """A minimal realization of a stable system: balanced truncation of the states with sigma_i <= tol sigma_1.

    Returns (A, B, C, D) of the remaining order (controllable and observable: Theorem 5.2).
    """
    A, B, C = (np.asarray(M, float) for M in (A, B, C))
    hsv = hankel_singular_values(A, B, C)
    r = max(1, int(np.sum(hsv > tol * hsv[0])))
    return balanced_truncation(A, B, C, D, order=r).system


def hinf_norm_estimate(A, B, C, D, f_hz) -> float:
    """max over ``f_hz`` of sigma_max(G(j 2 pi f)) (a lower estimate of the H-infinity norm on that grid)."""
    G = continuous_freqresp(A, B, C, D, f_hz)
    return float(np.max(np.linalg.svd(G, compute_uv=False)[:, 0]))
