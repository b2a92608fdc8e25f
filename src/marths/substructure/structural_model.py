"""The structural model of the numerical substructure, M u'' + C u' + r(u) = p - L f_if (thesis Section 2.1,
eqs. 2.1-2.12): :class:`StructuralModel`. The conventions (ground motion, interface and Cartesian map, restoring
laws and topology) are in :mod:`marths.substructure.models`, which re-exports it.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .laws import RestoringLaw
from .matrices import (_iota, _positive_definite, _square, _symmetric, cartesian_matrix, chain_matrix, chain_stiffness,
                       natural_frequencies)

__all__ = ["StructuralModel"]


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
