"""The base class of the step-wise integrators and the restoring force r(u) they evaluate."""

from __future__ import annotations

import math

import numpy as np

from ...errors import ConfigError
from ..matrices import chain_assemble_add, chain_deformation, chain_stiffness
from ..structural_model import StructuralModel
from .linalg import _Algebra, _choose_mode, _Op

__all__ = ["Integrator"]


# ========================================================================================= restoring force
class _Restoring:
    """r(u) = K u + B^T s(B u) with its own copy of the law; ``force`` is a trial, ``commit`` accepts it."""

    def __init__(self, model: StructuralModel, alg: _Algebra):
        n = model.n_dof
        self.n = n
        self.K = alg.mat(model.K)
        self.law = model.law.clone() if model.law is not None else None
        self.topology = model.topology
        self.linear = self.law is None
        if self.law is not None:
            self.d = np.zeros(self.law.size)
            self.tmp = np.zeros(n)
            if self.topology == "general":
                self.B = np.ascontiguousarray(model.B)
                self.BT = np.ascontiguousarray(model.B.T)

    def reset(self):
        if self.law is not None:
            self.law.reset()

    def force(self, u, out):
        self.K(u, out)
        law = self.law
        if law is None:
            return out
        if self.topology == "chain":
            chain_deformation(u, self.d)
            s, _ = law.force(self.d)
            chain_assemble_add(s, out)
        elif self.topology == "dof":
            s, _ = law.force(u)
            out += s
        else:
            np.dot(self.B, u, out=self.d)
            s, _ = law.force(self.d)
            np.dot(self.BT, s, out=self.tmp)
            out += self.tmp
        return out

    def commit(self):
        if self.law is not None:
            self.law.commit()

    def law_tangent_dense(self) -> np.ndarray:
        """B^T diag(k_t) B of the last trial (zero for a linear model)."""
        if self.law is None:
            return np.zeros((self.n, self.n))
        kt = self.law.kt
        if self.topology == "dof":
            return np.diag(kt)
        if self.topology == "chain":
            return chain_stiffness(kt)
        return self.B.T @ (kt[:, None] * self.B)

    def tangent_dense(self) -> np.ndarray:
        """K + B^T diag(k_t) B of the last trial."""
        return self.K.dense() + self.law_tangent_dense()


# ============================================================================================ base class
class Integrator:
    """Base class of the step-wise schemes; see the package docstring for the ordering and the options.

    Parameters common to all: ``k_exp`` (experimental stiffness estimate at the interface DOFs, scalar or
    (n_if, n_if), default 0), ``storage`` ('auto', 'dense', 'banded').

    A scheme implements ``step(p, f_if, p_next=None)``; ``p_next`` (the load at t_{k+1}) is passed only to the
    schemes with ``next_load = True`` and only when it is known, so a plug-in written as ``step(p, f_if)`` with
    ``next_load = False`` works unchanged.
    """

    name = ""
    describe = ""
    explicit = True
    order = 2
    unconditionally_stable = False
    params: dict = {}
    #: the scheme uses the load at (or inside) the end of the step when ``step_ground`` is given ``ag_next``
    next_load = False

    def __init__(self, model: StructuralModel, dt: float, *, k_exp=None, storage: str = "auto"):
        if not isinstance(model, StructuralModel):
            raise ConfigError(f"{self.name}: model must be a StructuralModel, got {type(model).__name__}")
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"{self.name}: dt = {dt!r} s must be finite and > 0")
        self.model, self.dt = model, dt
        n = model.n_dof
        self.n = n
        self.idx = model.interface_dofs.copy()
        self.n_if = self.idx.size
        KE = np.zeros((self.n_if, self.n_if)) if k_exp is None else np.asarray(k_exp, dtype=float)
        if KE.ndim == 0:
            KE = KE * np.eye(self.n_if)
        if KE.shape != (self.n_if, self.n_if):
            raise ConfigError(f"{self.name}: k_exp has shape {KE.shape}, expected ({self.n_if}, {self.n_if})")
        self.KE = KE
        self.has_KE = bool(np.any(KE))
        KEL = np.zeros((n, n))
        if self.n_if:
            KEL[np.ix_(self.idx, self.idx)] = KE
        self.KEL = KEL
        self.K0 = model.K0 + KEL  # total initial stiffness the model-based matrices use
        self.M, self.C = model.M, model.C
        mode = _choose_mode(storage, [self.M, self.C, self.K0])
        self.storage = mode
        self.alg = _Algebra(mode)
        self.rf = _Restoring(model, self.alg)
        self.Mop = self.alg.mat(self.M)
        self.Cop = self.alg.mat(self.C)
        self._Minv = None
        self.n_ground = model.n_ground
        Mg = model.ground_mass
        # -M_g iota: (n,) for one ground component (multiplied by a float), (n, n_g) for several (np.dot)
        self._miota = -(Mg @ model.iota) if self.n_ground == 1 else np.ascontiguousarray(-(Mg @ model.iota_matrix))
        self._pg, self._pgn = np.zeros(n), np.zeros(n)
        self._t1, self._t2, self._t3 = np.zeros(n), np.zeros(n), np.zeros(n)
        self.u, self.v = np.zeros(n), np.zeros(n)
        self._a = np.zeros(n)
        self._started = False
        self._build()
        self.reset()

    # -- to be provided by the schemes
    def _build(self):  # pragma: no cover
        pass

    def _reset(self):  # pragma: no cover
        pass

    def step(self, p: np.ndarray, f_if: np.ndarray, p_next: np.ndarray | None = None) -> None:  # pragma: no cover
        """One step with the load p_k, the interface force f_k measured at t_k and (``next_load`` schemes) the
        load p_{k+1} at the end of the step (None: held, p_{k+1} = p_k)."""
        raise NotImplementedError

    def _state_arrays(self) -> list[np.ndarray]:  # pragma: no cover
        raise NotImplementedError

    # -- common
    @property
    def a(self) -> np.ndarray:
        return self._a

    @property
    def Minv(self) -> _Op:
        if self._Minv is None:
            self._Minv = self.alg.inv(self.M)
        return self._Minv

    def reset(self, u0=None, v0=None) -> None:
        """Back to the initial state u0, v0 (default rest); the law returns to its virgin state."""
        self.rf.reset()
        self.u[:] = 0.0 if u0 is None else u0
        self.v[:] = 0.0 if v0 is None else v0
        self._a[:] = 0.0
        self._started = False
        self._reset()

    def ground_load(self, ag, out: np.ndarray) -> np.ndarray:
        """out = -M_g iota ag without allocation; ``ag`` a float (one component) or an (n_g,) array."""
        if self.n_ground == 1:
            np.multiply(self._miota, ag, out=out)
        else:
            try:
                np.dot(self._miota, ag, out=out)
            except (ValueError, TypeError):
                raise self._bad_ground(ag) from None
        return out

    def _bad_ground(self, ag) -> ValueError:
        return ValueError(f"{self.name}: the ground acceleration must have {self.n_ground} components "
                          f"(iota is {self.n} x {self.n_ground}), got shape {np.shape(ag)}")

    def step_ground(self, ag, f_if, ag_next=None) -> None:
        """One step under ground acceleration ``ag`` (mm/s^2) at t_k: p = -M_g iota ag.

        ``ag`` is a float (one ground component) or an (n_g,) array. ``ag_next`` (same shape) is the ground
        acceleration at t_{k+1}, known in advance from the record: the schemes that use the load inside or at the
        end of the step (``next_load``) take p_{k+1} = -M_g iota ag_next instead of holding p_k (see each class).
        """
        self.ground_load(ag, self._pg)
        if ag_next is None or not self.next_load:
            self.step(self._pg, f_if)
        else:
            self.ground_load(ag_next, self._pgn)
            self.step(self._pg, f_if, self._pgn)

    def _unbalanced(self, p, f_if, v, r, out):
        """out = p - L f_if - C v - r."""
        self.Cop(v, out)
        np.subtract(p, out, out=out)
        out -= r
        if self.n_if:
            out[self.idx] -= f_if
        return out

    def _predict_if(self, out, u_new, u_old, scale=1.0):
        """out -= scale * L K_E (u_new - u_old)_if (the interface force predictor)."""
        if self.has_KE:
            idx = self.idx
            out[idx] -= scale * (self.KE @ (u_new[idx] - u_old[idx]))

    def get_state(self) -> np.ndarray:
        """The scheme's whole internal state as one vector (for the amplification matrix)."""
        return np.concatenate([np.ravel(a) for a in self._state_arrays()])

    def set_state(self, x) -> None:
        x = np.asarray(x, dtype=float)
        i = 0
        for a in self._state_arrays():
            a[...] = x[i:i + a.size].reshape(a.shape)
            i += a.size
        self._started = True
        self._sync()

    def _sync(self) -> None:
        """Recompute what derives from the state (after :meth:`set_state`)."""

    def __repr__(self):
        return f"<{type(self).__name__} {self.name!r} n={self.n} dt={self.dt} storage={self.storage}>"


