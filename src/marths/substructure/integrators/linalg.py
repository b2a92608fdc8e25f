"""Linear algebra of the integrators: numba band kernels, the operators y = A x and the storage choice.

Every constant matrix of a scheme is turned into an operator once, at construction, by :class:`_Algebra` in one
storage mode: ``"banded"`` (band storage, numba kernels, inverses never formed: banded LU solves factorized once) or
``"dense"`` (chains multiplied out into one matrix, BLAS matvec). Diagonal matrices are applied elementwise in both.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...errors import ConfigError

# ============================================================================================ band kernels
@njit(cache=True)
def _band_matvec(R, l, x, y):
    """y = A x, A in row band storage R[i, j - i + l] = A[i, j]."""
    n = x.shape[0]
    w = R.shape[1]
    for i in range(n):
        j0 = i - l
        k0 = 0 if j0 >= 0 else -j0
        k1 = w if j0 + w <= n else n - j0
        s = 0.0
        for kk in range(k0, k1):
            s += R[i, kk] * x[j0 + kk]
        y[i] = s


@njit(cache=True)
def _diag_matvec(D, l, x, y):
    """y = A x, A stored by diagonals D[kk, i] = A[i, i + kk - l] (contiguous inner loops)."""
    n = x.shape[0]
    for i in range(n):
        y[i] = 0.0
    for kk in range(D.shape[0]):
        off = kk - l
        i0 = 0 if off >= 0 else -off
        i1 = n - off if off >= 0 else n
        for i in range(i0, i1):
            y[i] += D[kk, i] * x[i + off]


@njit(cache=True)
def _tri_matvec(lo, di, up, x, y):
    """y = A x for a tridiagonal A (lo[i] = A[i, i-1], up[i] = A[i, i+1])."""
    n = x.shape[0]
    if n == 1:
        y[0] = di[0] * x[0]
        return
    y[0] = di[0] * x[0] + up[0] * x[1]
    for i in range(1, n - 1):
        y[i] = lo[i] * x[i - 1] + di[i] * x[i] + up[i] * x[i + 1]
    y[n - 1] = lo[n - 1] * x[n - 2] + di[n - 1] * x[n - 1]


@njit(cache=True)
def _tri_factor(lo, di, up, cp, inv):
    """Thomas factors of a tridiagonal matrix (no pivoting): cp (modified upper), inv (1 / modified pivot)."""
    n = di.shape[0]
    pmin = abs(di[0])
    inv[0] = 1.0 / di[0]
    cp[0] = up[0] * inv[0] if n > 1 else 0.0
    for i in range(1, n):
        den = di[i] - lo[i] * cp[i - 1]
        if abs(den) < pmin:
            pmin = abs(den)
        inv[i] = 1.0 / den
        cp[i] = up[i] * inv[i] if i < n - 1 else 0.0
    return pmin


@njit(cache=True)
def _tri_solve(lo, cp, inv, b, x):
    """Thomas solve with the factors of :func:`_tri_factor`; x may be b."""
    n = b.shape[0]
    x[0] = b[0] * inv[0]
    for i in range(1, n):
        x[i] = (b[i] - lo[i] * x[i - 1]) * inv[i]
    for i in range(n - 2, -1, -1):
        x[i] -= cp[i] * x[i + 1]


@njit(cache=True)
def _band_lu(R, l, u):
    """In-place LU (no pivoting) of a band matrix; returns the smallest |pivot|."""
    n = R.shape[0]
    pmin = np.inf
    for k in range(n):
        piv = R[k, l]
        if abs(piv) < pmin:
            pmin = abs(piv)
        if piv == 0.0:
            return 0.0
        i1 = min(n, k + l + 1)
        j1 = min(n, k + u + 1)
        for i in range(k + 1, i1):
            f = R[i, k - i + l] / piv
            R[i, k - i + l] = f
            if f != 0.0:
                for j in range(k + 1, j1):
                    R[i, j - i + l] -= f * R[k, j - k + l]
    return pmin


@njit(cache=True)
def _band_solve(LU, l, u, b, x):
    """Solve (LU) x = b in band storage; x may be b."""
    n = b.shape[0]
    for i in range(n):
        s = b[i]
        for j in range(max(0, i - l), i):
            s -= LU[i, j - i + l] * x[j]
        x[i] = s
    for i in range(n - 1, -1, -1):
        s = x[i]
        for j in range(i + 1, min(n, i + u + 1)):
            s -= LU[i, j - i + l] * x[j]
        x[i] = s / LU[i, l]


@njit(cache=True)
def _chain_tangent_add(R, l, kt, c):
    """R += c * B^T diag(kt) B for the chain (tridiagonal)."""
    n = kt.shape[0]
    for i in range(n):
        kn = kt[i + 1] if i + 1 < n else 0.0
        R[i, l] += c * (kt[i] + kn)
        if i + 1 < n:
            R[i, l + 1] -= c * kn
            R[i + 1, l - 1] -= c * kn


@njit(cache=True)
def _diag_tangent_add(R, l, kt, c):
    for i in range(kt.shape[0]):
        R[i, l] += c * kt[i]


def _bandwidth(A: np.ndarray) -> tuple[int, int]:
    i, j = np.nonzero(A)
    if i.size == 0:
        return 0, 0
    return int(max(0, (i - j).max())), int(max(0, (j - i).max()))


def _to_band(A: np.ndarray, l: int, u: int) -> np.ndarray:
    n = A.shape[0]
    R = np.zeros((n, l + u + 1))
    for kk in range(l + u + 1):
        off = kk - l  # j - i
        if off >= 0:
            d = np.diagonal(A, off)
            R[: n - off, kk] = d
        else:
            d = np.diagonal(A, off)
            R[-off:, kk] = d
    return R


def _is_diagonal(A: np.ndarray) -> bool:
    return not np.any(A - np.diag(np.diag(A)))


# ============================================================================================== operators
class _Op:
    """y = A x (``__call__(x, out)``); ``out`` must not be ``x`` unless the op says so."""

    kind = "op"


class _Zero(_Op):
    kind = "zero"

    def __init__(self, n):
        self.n = n

    def __call__(self, x, out):
        out[:] = 0.0
        return out

    def dense(self):
        return np.zeros((self.n, self.n))


class _Diag(_Op):
    kind = "diag"

    def __init__(self, d):
        self.d = np.ascontiguousarray(d, dtype=float)
        self.n = self.d.size

    def __call__(self, x, out):
        np.multiply(self.d, x, out=out)
        return out

    def dense(self):
        return np.diag(self.d)


class _Dense(_Op):
    kind = "dense"

    def __init__(self, A):
        self.A = np.ascontiguousarray(A, dtype=float)
        self.n = self.A.shape[0]

    def __call__(self, x, out):
        np.dot(self.A, x, out=out)
        return out

    def dense(self):
        return self.A


class _Band(_Op):
    """Banded matvec: tridiagonal kernel, or by diagonals (SIMD-friendly inner loops)."""

    kind = "band"

    def __init__(self, A, l=None, u=None):
        ll, uu = _bandwidth(A)
        self.l, self.u = (ll if l is None else l), (uu if u is None else u)
        self.n = A.shape[0]
        self._A = A
        self.tri = self.l <= 1 and self.u <= 1 and self.n > 1
        if self.tri:
            n = self.n
            self.lo = np.zeros(n)
            self.lo[1:] = np.diagonal(A, -1)
            self.di = np.diagonal(A).copy()
            self.up = np.zeros(n)
            self.up[:-1] = np.diagonal(A, 1)
        else:
            self.D = np.ascontiguousarray(_to_band(A, self.l, self.u).T)

    def __call__(self, x, out):
        if self.tri:
            _tri_matvec(self.lo, self.di, self.up, x, out)
        else:
            _diag_matvec(self.D, self.l, x, out)
        return out

    def dense(self):
        return self._A


class _BandInv(_Op):
    """x = A^-1 b by a banded LU factorized once (may act in place)."""

    kind = "bandinv"

    def __init__(self, A):
        self.l, self.u = _bandwidth(A)
        self.n = n = A.shape[0]
        self.tri = self.l <= 1 and self.u <= 1 and n > 1
        if self.tri:
            self.lo = np.zeros(n)
            self.lo[1:] = np.diagonal(A, -1)
            di = np.diagonal(A).copy()
            up = np.zeros(n)
            up[:-1] = np.diagonal(A, 1)
            self.cp, self.inv = np.zeros(n), np.zeros(n)
            pmin = _tri_factor(self.lo, di, up, self.cp, self.inv)
        else:
            self.LU = _to_band(A, self.l, self.u)
            pmin = _band_lu(self.LU, self.l, self.u)
        scale = np.abs(np.diag(A)).max()
        if not pmin > 1e-13 * scale:
            raise np.linalg.LinAlgError("banded LU without pivoting met a tiny pivot")
        self._A = A

    def __call__(self, x, out):
        if self.tri:
            _tri_solve(self.lo, self.cp, self.inv, x, out)
        else:
            _band_solve(self.LU, self.l, self.u, x, out)
        return out

    def dense(self):
        return np.linalg.inv(self._A)


class _Chain(_Op):
    """ops[0] @ ops[1] @ ... @ ops[-1] applied right to left with private buffers."""

    kind = "chain"

    def __init__(self, ops):
        self.ops = list(ops)
        self.n = self.ops[0].n
        self.buf = [np.zeros(self.n) for _ in range(2)]

    def __call__(self, x, out):
        src = x
        for i, op in enumerate(reversed(self.ops)):
            dst = out if i == len(self.ops) - 1 else self.buf[i % 2]
            op(src, dst)
            src = dst
        return out

    def dense(self):
        D = np.eye(self.n)
        for op in self.ops:
            D = D @ op.dense()
        return D


class _Algebra:
    """Builds operators in one storage mode ('dense' or 'banded')."""

    def __init__(self, mode: str):
        self.mode = mode

    def mat(self, A) -> _Op:
        A = np.asarray(A, dtype=float)
        if not np.any(A):
            return _Zero(A.shape[0])
        if _is_diagonal(A):
            return _Diag(np.diag(A).copy())
        if self.mode == "banded":
            return _Band(A)
        return _Dense(A)

    def inv(self, A) -> _Op:
        A = np.asarray(A, dtype=float)
        if _is_diagonal(A):
            d = np.diag(A)
            if np.any(d == 0):
                raise ConfigError("an effective matrix of the integrator is singular")
            return _Diag(1.0 / d)
        if self.mode == "banded":
            try:
                return _BandInv(A)
            except np.linalg.LinAlgError:
                pass
        try:
            return _Dense(np.linalg.inv(A))
        except np.linalg.LinAlgError:
            raise ConfigError("an effective matrix of the integrator is singular") from None

    def prod(self, *factors) -> _Op:
        """Product of factors ('m', A) (A) and ('i', A) (A^-1), left to right.

        Dense mode multiplies everything out once. Banded mode multiplies adjacent matrix factors (sparse
        products, still banded) and keeps the inverses as banded solves: A^-1 B C -> [solve(A), matvec(B C)].
        """
        if self.mode == "banded":
            merged: list = []
            for kind, A in factors:
                A = np.asarray(A, dtype=float)
                if kind == "i" and _is_diagonal(A) and np.all(np.diag(A) != 0):
                    kind, A = "m", np.diag(1.0 / np.diag(A))
                if kind == "m" and merged and merged[-1][0] == "m":
                    merged[-1] = ("m", _sparse_product(merged[-1][1], A))
                else:
                    merged.append((kind, A))
            factors = merged
        ops = [self.mat(A) if kind == "m" else self.inv(A) for kind, A in factors]
        ops = [op for op in ops if not (op.kind == "diag" and np.all(op.d == 1.0))] or ops[:1]
        if any(op.kind == "zero" for op in ops):
            return _Zero(ops[0].n)
        if all(op.kind == "diag" for op in ops):
            d = np.ones(ops[0].n)
            for op in ops:
                d = d * op.d
            return _Diag(d)
        if len(ops) == 1:
            return ops[0]
        if self.mode == "dense":
            D = np.eye(ops[0].n)
            for op in ops:
                D = D @ op.dense()
            return self.mat(D)
        return _Chain(ops)


def _sparse_product(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B of two banded matrices through scipy.sparse (O(n b^2) instead of a dense O(n^3) product)."""
    from scipy import sparse

    return (sparse.csr_matrix(A) @ sparse.csr_matrix(B)).toarray()


def _choose_mode(storage: str, mats) -> str:
    if storage in ("dense", "banded"):
        return storage
    if storage != "auto":
        raise ConfigError(f"storage = {storage!r}: expected 'auto', 'dense' or 'banded'")
    n = mats[0].shape[0]
    bw = max(max(_bandwidth(A)) for A in mats)
    return "banded" if (n >= 24 and 2 * bw + 1 <= n / 4) else "dense"

