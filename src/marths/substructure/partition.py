"""A reference structure partitioned into a numerical part and a linear experimental part (thesis eqs. 2.3-2.11,
7.12-7.13): :class:`Partition` and :func:`partition`. Re-exported by :mod:`marths.substructure.models`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .matrices import _symmetric
from .structural_model import StructuralModel

__all__ = ["Partition", "partition"]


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
