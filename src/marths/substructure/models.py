"""Structural models of the numerical substructure (thesis Section 2.1, eqs. 2.1-2.12, 7.5-7.17).

A :class:`StructuralModel` is the discretized reference or numerical structure

    M u'' + C u' + r(u) = p - L f_if,        p = -M_g iota ug''                                (2.1), (2.10)
    r(u) = K u + B^T s(B u)                  (linear part K, restoring law s on the deformations d = B u)

with the interface forces f_if measured on the experimental substructure entering at the interface DOFs
(L = the n x n_if scatter matrix of ``interface_dofs``, eq. 2.10 with g_b^N = -g_b^E, eq. 2.9).

Ground motion: ``iota`` is (n,) for one ground component or (n, n_g) for n_g <= 3 components (ug'' then has n_g
entries); ``ground_mass`` M_g is M itself by default. A numerical substructure cut from a reference structure
(:func:`partition`) carries the REFERENCE mass as M_g: the specimen on the fixed base of the laboratory does not
develop the ground inertia -M^E iota ug'' of its own mass, so the numerical part has to apply it (p^N of 2.10 is the
reference's p, while M^N = M - L M^E L^T).

Interface and the platform's Cartesian DOFs (compatibility 2.6, equilibrium 2.9)
-------------------------------------------------------------------------------
``cartesian_map`` is T, an (n_if, 6) matrix; Cartesian order (ux, uy, uz, rx, ry, rz) at the motion center:

    target_cart = T^T u_if         (the displacement commanded to the platform, 2.6)
    f_if        = T f_cart         (the measured Cartesian force, brought to the interface DOFs, 2.9)

T is the same matrix both ways, so the work f_cart . target_cart = f_if . u_if is preserved. A selection -- each
interface DOF drives one Cartesian DOF -- is given as a list of Cartesian indices (``[0]``: the interface DOF is
u_x, the Chapter 7 test) and becomes the 0/1 matrix T[i, c_i] = 1; any other (n_if, 6) matrix is a transformation
(for instance a rotated interface direction). One, several or all six Cartesian DOFs can be interface DOFs;
the Cartesian DOFs no interface DOF drives are commanded to zero.

Restoring laws and topology
---------------------------
``law`` (from :mod:`.laws`) acts on element deformations d = B u: ``B = None`` one element per DOF (d = u);
``B = "chain"`` a shear building, d_0 = u_0, d_i = u_i - u_{i-1} (story drifts), with story forces assembled as
r_i = s_i - s_{i+1}; or any (n_el, n) matrix. The chain is evaluated by numba kernels in O(n) and its tangent
B^T diag(k_t) B is tridiagonal, which the integrators exploit (see :mod:`.integrators`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from ..errors import ConfigError
from .laws import RestoringLaw

__all__ = ["StructuralModel", "Partition", "shear_building", "from_matrices", "rayleigh_damping",
           "modal_damping", "partition", "sdof_chapter7", "cartesian_matrix", "natural_frequencies"]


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


# --------------------------------------------------------------------------------------------------- the model
class StructuralModel:
    """M u'' + C u' + K u + B^T s(B u) = -M_g iota ug'' - L f_if; see the module docstring.

    Parameters
    ----------
    M : (n, n) mass matrix, or (n,) lumped masses (kN s^2/mm); symmetric positive definite
    K : (n, n) linear stiffness (kN/mm); default zero when a ``law`` is given
    C : (n, n) damping (kN s/mm); default zero
    law : :class:`~marths.substructure.laws.RestoringLaw` acting on d = B u (its state is copied per integrator)
    B : None (one element per DOF), ``"chain"`` (story drifts of a shear building) or an (n_el, n) matrix
    iota : (n,) ground-motion influence vector (one ground component), or (n, n_g) matrix for n_g <= 3 components;
        default ones (n,). ``iota`` keeps the (n,) form for one component; ``iota_matrix`` is always (n, n_g)
    ground_mass : (n, n) or (n,) lumped mass M_g of the ground load p = -M_g iota ug''; default M itself
    interface_dofs : model DOF indices that are interface DOFs (may be empty: a stand-alone model)
    cartesian_map : Cartesian index per interface DOF, or the (n_if, 6) matrix T; default DOF i -> Cartesian i
    name : label
    """

    def __init__(self, M, K=None, C=None, *, law: RestoringLaw | None = None, B=None, iota=None,
                 interface_dofs=(), cartesian_map=None, name: str = "model", ground_mass=None):
        M = _square("M", M)
        n = M.shape[0]
        _symmetric("M", M)
        _positive_definite("M", M)
        if K is None:
            if law is None:
                raise ConfigError("a structural model needs a stiffness matrix K or a restoring law")
            K = np.zeros((n, n))
        K = _square("K", K, n)
        C = np.zeros((n, n)) if C is None else _square("C", C, n)
        _symmetric("C", C)
        self.M, self.K, self.C = M, K, C
        self.law = law
        if law is not None:
            if not isinstance(law, RestoringLaw):
                raise ConfigError(f"law must be a restoring law from marths.substructure.laws, got {type(law)}")
            if B is None:
                if law.size != n:
                    raise ConfigError(f"law has {law.size} elements but the model has {n} DOFs (give B)")
                self.topology = "dof"
                self.B = None
            elif isinstance(B, str):
                if B != "chain":
                    raise ConfigError(f"B = {B!r}: expected None, 'chain' or a matrix")
                if law.size != n:
                    raise ConfigError(f"a chain (shear building) of {n} DOFs needs a law of {n} stories, "
                                      f"got {law.size}")
                self.topology = "chain"
                self.B = None
            else:
                Bm = np.asarray(B, dtype=float)
                if Bm.shape != (law.size, n):
                    raise ConfigError(f"B has shape {Bm.shape}, expected ({law.size}, {n})")
                self.topology = "general"
                self.B = Bm
        else:
            self.topology = "linear"
            self.B = None
        self.iota = _iota(iota, n)
        if ground_mass is None:
            self._ground_mass = None
        else:
            Mg = np.asarray(ground_mass, dtype=float)
            if Mg.ndim == 1:
                if Mg.shape != (n,):
                    raise ConfigError(f"ground_mass has {Mg.size} lumped masses, expected {n}")
                Mg = np.diag(Mg)
            Mg = _square("ground_mass", Mg, n)
            _symmetric("ground_mass", Mg)
            self._ground_mass = Mg
        idx = np.asarray(interface_dofs, dtype=int).ravel()
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise ConfigError(f"interface_dofs {idx.tolist()} out of range 0..{n - 1}")
        if len(set(idx.tolist())) != idx.size:
            raise ConfigError(f"interface_dofs {idx.tolist()} has repeated DOFs")
        self.interface_dofs = idx
        self.T = cartesian_matrix(cartesian_map, idx.size)
        self.name = str(name)

    # -- sizes and matrices
    @property
    def n_dof(self) -> int:
        return self.M.shape[0]

    @property
    def n_if(self) -> int:
        return self.interface_dofs.size

    @property
    def iota_matrix(self) -> np.ndarray:
        """iota as an (n, n_g) matrix, one column per ground component (a view of ``iota``)."""
        return self.iota.reshape(self.n_dof, -1)

    @property
    def n_ground(self) -> int:
        """Number of ground-acceleration components (columns of ``iota_matrix``)."""
        return 1 if self.iota.ndim == 1 else self.iota.shape[1]

    @property
    def ground_mass(self) -> np.ndarray:
        """M_g of the ground load p = -M_g iota ug'' (M itself unless given)."""
        return self.M if self._ground_mass is None else self._ground_mass

    @property
    def ground_mass_default(self) -> bool:
        """True when the ground mass is M itself (no ``ground_mass`` given)."""
        return self._ground_mass is None

    def ground_load(self, ag, out: np.ndarray | None = None) -> np.ndarray:
        """p = -M_g iota ag for one sample ``ag`` (float, or (n_g,)); not for the hot path (the integrators
        precompute -M_g iota)."""
        ag = np.asarray(ag, dtype=float).reshape(-1)
        if ag.size != self.n_ground:
            raise ConfigError(f"ground acceleration has {ag.size} components, the model has {self.n_ground}")
        p = -(self.ground_mass @ (self.iota_matrix @ ag))
        if out is None:
            return p
        out[:] = p
        return out

    @property
    def is_linear(self) -> bool:
        return self.law is None or self.law.linear

    @property
    def cartesian_map(self) -> np.ndarray:
        """T (n_if, 6): target_cart = T^T u_if, f_if = T f_cart."""
        return self.T

    def B_matrix(self) -> np.ndarray | None:
        """The deformation matrix B as a dense array (None for a linear model)."""
        if self.law is None:
            return None
        if self.topology == "dof":
            return np.eye(self.n_dof)
        if self.topology == "chain":
            return chain_matrix(self.n_dof)
        return self.B

    @property
    def K0(self) -> np.ndarray:
        """Initial tangent stiffness K + B^T diag(k0) B (eq. 7.8)."""
        if self.law is None:
            return self.K.copy()
        if self.topology == "chain":
            return self.K + chain_stiffness(self.law.k0)
        if self.topology == "dof":
            return self.K + np.diag(self.law.k0)
        return self.K + self.B.T @ (self.law.k0[:, None] * self.B)

    @property
    def L(self) -> np.ndarray:
        """(n, n_if) scatter matrix of the interface DOFs."""
        L = np.zeros((self.n_dof, self.n_if))
        L[self.interface_dofs, np.arange(self.n_if)] = 1.0
        return L

    def frequencies(self, count: int | None = None) -> np.ndarray:
        """Natural frequencies (Hz, ascending) of the initial stiffness (the lowest ``count``)."""
        return natural_frequencies(self.M, self.K0, count, vectors=False)[0] / (2 * np.pi)

    def modes(self) -> tuple[np.ndarray, np.ndarray]:
        """(omega rad/s, mass-normalized mode shapes) of the initial stiffness."""
        return natural_frequencies(self.M, self.K0)

    def replace(self, **changes) -> "StructuralModel":
        """A copy with some constructor arguments changed (M, K, C, law, B, iota, ground_mass, interface_dofs, ...).

        A default ground mass (M itself) stays the default: it follows a changed M.
        """
        args = dict(M=self.M, K=self.K, C=self.C, law=self.law, iota=self.iota, interface_dofs=self.interface_dofs,
                    cartesian_map=self.T, name=self.name, ground_mass=self._ground_mass,
                    B={"chain": "chain", "general": self.B}.get(self.topology))
        args.update(changes)
        return StructuralModel(args.pop("M"), args.pop("K"), args.pop("C"), **args)

    def __repr__(self):
        kind = "linear" if self.law is None else f"{self.law.name} ({self.topology})"
        ground = "" if self.n_ground == 1 else f", n_ground={self.n_ground}"
        return (f"StructuralModel({self.name!r}, n_dof={self.n_dof}, {kind}, "
                f"interface_dofs={self.interface_dofs.tolist()}{ground})")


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


# ------------------------------------------------------------------------------------------------ constructors
def shear_building(n_stories: int, m=1.0, k=1.0, zeta=0.05, *, law: RestoringLaw | None = None,
                   damping: str = "rayleigh", modes=(1, 2), interface_dofs=(0,), cartesian_map=None,
                   iota=None, name: str | None = None) -> StructuralModel:
    """An n-story shear building: floor masses ``m`` (scalar or per floor, kN s^2/mm), story stiffness ``k``.

    Floor i (0 = first floor) is DOF i. Linear by default: K tridiagonal, K_ii = k_i + k_{i+1}, K_i,i+1 = -k_{i+1}.
    With ``law`` (one element per story, acting on the story drifts; ``k`` is then ignored and the law's initial
    stiffness is used) the model is nonlinear with the chain topology.
    ``damping``: ``"rayleigh"`` (ratio ``zeta`` at the modes ``modes``, 1-based; the first mode only for one story),
    ``"modal"`` (``zeta`` in every mode; C becomes a full matrix) or ``"none"``. Rayleigh damping uses the initial
    stiffness. The interface defaults to the first floor driving the Cartesian u_x.
    """
    n = int(n_stories)
    if n < 1:
        raise ConfigError(f"n_stories = {n_stories!r} must be >= 1")
    mm = np.broadcast_to(np.asarray(m, float), (n,)).copy()
    if np.any(mm <= 0):
        raise ConfigError("floor masses must be > 0")
    M = np.diag(mm)
    if law is None:
        kk = np.broadcast_to(np.asarray(k, float), (n,)).copy()
        if np.any(kk <= 0):
            raise ConfigError("story stiffnesses must be > 0")
        K = chain_stiffness(kk)
        K0, Kl = K, K
    else:
        if law.size != n:
            raise ConfigError(f"law has {law.size} stories, expected {n}")
        K0 = chain_stiffness(law.k0)
        Kl = np.zeros((n, n))
    if damping == "rayleigh":
        md = [int(i) for i in modes]
        w = natural_frequencies(M, K0, max(md), vectors=False)[0]
        sel = [w[min(i, n) - 1] for i in md]
        C = rayleigh_damping(M, K0, zeta, np.array(sel) / (2 * np.pi))
    elif damping == "modal":
        C = modal_damping(M, K0, zeta)
    elif damping in ("none", None):
        C = np.zeros((n, n))
    else:
        raise ConfigError(f"damping = {damping!r}: expected 'rayleigh', 'modal' or 'none'")
    return StructuralModel(M, Kl, C, law=law, B="chain" if law is not None else None, iota=iota,
                           interface_dofs=interface_dofs, cartesian_map=cartesian_map,
                           name=name or f"{n}-story shear building")


def _load_csv(path: Path) -> np.ndarray:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"matrix file '{path}' is not a UTF-8 text file") from None
    except OSError as exc:
        raise ConfigError(f"matrix file '{path}' cannot be read: {exc.strerror or exc}") from None
    rows = []
    for lineno, line in enumerate(text.splitlines(), 1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        tokens = [t for t in s.replace(";", ",").replace("\t", ",").split(",")] if "," in s or ";" in s or \
            "\t" in s else s.split()
        try:
            rows.append([float(t) for t in tokens if t.strip() != ""])
        except ValueError:
            bad = next(t for t in tokens if not _is_float(t))
            raise ConfigError(f"matrix file '{path}' line {lineno}: {bad.strip()!r} is not a number") from None
        if len(rows[-1]) != len(rows[0]):
            raise ConfigError(f"matrix file '{path}' line {lineno}: {len(rows[-1])} columns, expected "
                              f"{len(rows[0])}")
    if not rows:
        raise ConfigError(f"matrix file '{path}' is empty")
    return np.array(rows, dtype=float)


def _is_float(t: str) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def from_matrices(path: str | os.PathLike, *, zeta: float | None = None, freqs_hz=None, iota=None,
                  interface_dofs=(0,), cartesian_map=None, name: str | None = None) -> StructuralModel:
    """A linear model from M, K (and optionally C, iota) in an ``.npz`` file or a folder of CSV files.

    NPZ: arrays ``M``, ``K``, optional ``C``, optional ``iota``. Folder: ``M.csv``, ``K.csv``, optional ``C.csv``,
    optional ``iota.csv`` (comma, semicolon, tab or space separated; ``#`` starts a comment). M may be a row of lumped
    masses; iota is n values (one ground component) or an n x n_g matrix (n_g <= 3 components, one per column).
    Without C, ``zeta`` gives Rayleigh damping at ``freqs_hz`` (default the first two modes); neither: C = 0.
    Every problem is a one-line :class:`~marths.errors.ConfigError` naming the file.
    """
    p = Path(path)
    disp = os.fspath(path)
    if not p.exists():
        raise ConfigError(f"structure file '{disp}' not found (an .npz file or a folder with M.csv and K.csv)")
    arrays: dict[str, np.ndarray] = {}
    where: dict[str, str] = {}
    if p.is_dir():
        for key in ("M", "K", "C", "iota"):
            f = p / f"{key}.csv"
            if f.is_file():
                arrays[key] = _load_csv(f)
                where[key] = f" in '{f}'"
            elif key in ("M", "K"):
                raise ConfigError(f"structure folder '{disp}' has no {key}.csv")
    else:
        try:
            with np.load(p, allow_pickle=False) as z:
                for key in ("M", "K", "C", "iota"):
                    if key in z.files:
                        arrays[key] = np.asarray(z[key], dtype=float)
                        where[key] = f" in '{disp}'"
        except (ValueError, OSError, EOFError) as exc:
            raise ConfigError(f"structure file '{disp}' is not a readable .npz file ({exc})") from None
        except TypeError as exc:
            raise ConfigError(f"structure file '{disp}': an array is not numeric ({exc})") from None
        for key in ("M", "K"):
            if key not in arrays:
                raise ConfigError(f"structure file '{disp}' has no array '{key}' (keys M, K and optional C, iota)")
    M = arrays["M"]
    if M.ndim == 2 and 1 in M.shape and M.shape != (1, 1):
        M = M.ravel()
    M = _square("M", M, where=where["M"])
    n = M.shape[0]
    K = _square("K", arrays["K"], n, where["K"])
    _symmetric("M", M, where["M"])
    _symmetric("K", K, where["K"])
    _positive_definite("M", M, where["M"])
    _positive_definite("K", K, where["K"], semi=True)
    if "C" in arrays:
        C = _square("C", arrays["C"], n, where["C"])
        _symmetric("C", C, where["C"])
        _positive_definite("C", C, where["C"], semi=True)
    elif zeta is not None:
        C = rayleigh_damping(M, K, zeta, freqs_hz)
    else:
        C = np.zeros((n, n))
    if iota is None and "iota" in arrays:
        iota = _iota(arrays["iota"], n, where["iota"])  # (n,) or (n, n_g): one column per ground component
    return StructuralModel(M, K, C, iota=iota, interface_dofs=interface_dofs, cartesian_map=cartesian_map,
                           name=name or p.stem)


# ------------------------------------------------------------------------------------------------ partitioning
@dataclass
class Partition:
    """A reference structure split into a numerical part and a linear experimental part (2.3)-(2.11), (7.12)-(7.13).

    The experimental substructure is represented by its mass ``m_exp`` (M^E), damping ``c_exp`` (C^E) and stiffness
    ``k_exp`` (K^E), each n_if x n_if at the interface DOFs; ``numerical`` carries M^N = M - L M^E L^T,
    C^N = C - L C^E L^T, K^N = K - L K^E L^T (with M^E = C^E = 0 these are (7.10)-(7.13): all of M and C stay
    numerical) and the reference's ground mass, so that numerical + g_b^E of the experimental part is the reference.
    """

    reference: StructuralModel
    numerical: StructuralModel
    k_exp: np.ndarray
    m_exp: np.ndarray | None = None
    c_exp: np.ndarray | None = None

    def __post_init__(self):
        n_if = np.shape(self.k_exp)[0]
        if self.m_exp is None:
            self.m_exp = np.zeros((n_if, n_if))
        if self.c_exp is None:
            self.c_exp = np.zeros((n_if, n_if))

    def experimental_force(self, u_if: np.ndarray, v_if: np.ndarray | None = None, a_if: np.ndarray | None = None,
                           out: np.ndarray | None = None) -> np.ndarray:
        """g_b^E = K^E u_if + C^E v_if + M^E a_if of the linear experimental substructure (2.11, 7.15).

        ``v_if`` / ``a_if`` left out count as zero; ``out`` (n_if,) receives the result without allocation when
        only ``u_if`` is given.
        """
        if out is None:
            f = self.k_exp @ u_if
        else:
            f = np.dot(self.k_exp, u_if, out=out)
        if v_if is not None and np.any(self.c_exp):
            f += self.c_exp @ v_if
        if a_if is not None and np.any(self.m_exp):
            f += self.m_exp @ a_if
        return f


def _interface_matrix(name: str, A, n_if: int, default_zero: bool = False) -> np.ndarray:
    if A is None and default_zero:
        return np.zeros((n_if, n_if))
    A = np.asarray(A, dtype=float)
    if A.ndim == 0:
        A = A * np.eye(n_if)
    if A.shape != (n_if, n_if):
        raise ConfigError(f"{name} has shape {A.shape}, expected ({n_if}, {n_if})")
    if not np.all(np.isfinite(A)):
        raise ConfigError(f"{name} has non-finite entries")
    return A


def _definite(A: np.ndarray, semi: bool) -> tuple[bool, float]:
    w = np.linalg.eigvalsh(0.5 * (A + A.T))
    scale = max(np.abs(w).max(), 1e-300)
    return ((w.min() >= -1e-9 * scale) if semi else (w.min() > 1e-12 * scale)), float(w.min())


def partition(reference: StructuralModel, k_exp, interface_dofs=None, cartesian_map=None, *, c_exp=None,
              m_exp=None) -> Partition:
    """Split ``reference`` at ``interface_dofs`` (default its own) into numerical + experimental parts (2.3)-(2.11).

    ``k_exp``, ``c_exp``, ``m_exp`` are the experimental substructure's (initial) stiffness, damping and mass at the
    interface DOFs: a scalar for one interface DOF, or an (n_if, n_if) matrix; damping and mass default to zero
    (7.12)-(7.13). They are taken off the reference: M^N = M - L M^E L^T, C^N = C - L C^E L^T, K^N = K - L K^E L^T
    (k0 = k^N + k^E, 7.13). The numerical model's ground mass is the reference's (M by default): the specimen does
    not develop the ground inertia of its own mass on the laboratory's fixed base. A restoring law of the reference
    stays in the numerical part; K^E is taken off its linear part (and its initial stiffness K0 is checked).
    Refused (ConfigError naming the matrix) when M^N is not positive definite or C^N, K^N are not positive
    semi-definite.
    """
    idx = reference.interface_dofs if interface_dofs is None else np.asarray(interface_dofs, int).ravel()
    n_if = idx.size
    if n_if == 0:
        raise ConfigError("partition needs at least one interface DOF")
    if idx.min() < 0 or idx.max() >= reference.n_dof:
        raise ConfigError(f"interface_dofs {idx.tolist()} out of range 0..{reference.n_dof - 1}")
    KE = _interface_matrix("k_exp", k_exp, n_if)
    CE = _interface_matrix("c_exp", c_exp, n_if, default_zero=True)
    ME = _interface_matrix("m_exp", m_exp, n_if, default_zero=True)
    _symmetric("c_exp", CE)
    _symmetric("m_exp", ME)
    L = np.zeros((reference.n_dof, n_if))
    L[idx, np.arange(n_if)] = 1.0
    MN = reference.M - L @ ME @ L.T
    CN = reference.C - L @ CE @ L.T
    KN = reference.K - L @ KE @ L.T
    ok, wmin = _definite(MN, semi=False)
    if not ok:
        raise ConfigError(f"m_exp is too large for the reference mass: M^N = M - L M^E L^T is not positive "
                          f"definite (smallest eigenvalue {wmin:.3g})")
    if np.any(CE):
        ok, wmin = _definite(CN, semi=True)
        if not ok:
            raise ConfigError(f"c_exp is larger than the reference damping: C^N = C - L C^E L^T is not positive "
                              f"semi-definite (smallest eigenvalue {wmin:.3g})")
    if reference.law is None:
        ok, wmin = _definite(KN, semi=True)
        what = "K^N = K - L K^E L^T"
    else:
        ok, wmin = _definite(reference.K0 - L @ KE @ L.T, semi=True)
        what = "the initial stiffness K0^N = K0 - L K^E L^T"
    if not ok:
        raise ConfigError(f"k_exp is larger than the reference stiffness: {what} is not positive semi-definite "
                          f"(smallest eigenvalue {wmin:.3g})")
    cmap = reference.T if (cartesian_map is None and interface_dofs is None) else cartesian_map
    changes = dict(K=KN, interface_dofs=idx, cartesian_map=cmap, name=f"{reference.name} (numerical part)")
    if np.any(ME):
        changes.update(M=MN, ground_mass=reference.ground_mass)
    if np.any(CE):
        changes["C"] = CN
    numerical = reference.replace(**changes)
    ref = reference.replace(interface_dofs=idx, cartesian_map=numerical.T)
    return Partition(ref, numerical, KE, ME, CE)


def sdof_chapter7(params=None, interface_dof: int = 0, reference: bool = False) -> StructuralModel:
    """The Chapter 7 SDOF as a :class:`StructuralModel` (eqs. 7.5-7.17).

    ``params`` is a :class:`~marths.substructure.sdof.SDOFParameters` (default the thesis values). The numerical
    substructure m u'' + c u' + k^N u = -m ug'' - f_meas with the interface DOF driving Cartesian ``interface_dof``
    (0 = u_x); ``reference=True`` gives the whole reference structure with k0 = k^N + k^E instead.
    """
    from .sdof import SDOFParameters

    p = SDOFParameters() if params is None else params
    k = p.k_num + p.k_exp if reference else p.k_num
    return StructuralModel(np.array([[p.mass]]), np.array([[k]]), np.array([[p.damping]]), iota=[1.0],
                           interface_dofs=[0], cartesian_map=[int(interface_dof)],
                           name="Chapter 7 reference SDOF" if reference else "Chapter 7 SDOF")
