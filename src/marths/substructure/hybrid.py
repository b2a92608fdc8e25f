"""The numerical substructure as the hybrid loop sees it (thesis Section 2.1, Figure 2.4; eqs. 2.6, 2.9, 2.10).

:class:`NumericalSubstructure` wraps a :class:`~marths.substructure.models.StructuralModel` and one of the
integrators of :mod:`marths.substructure.integrators` behind the :class:`marths.blocks.Substructure` contract::

    sub.reset()
    sub.step(ag, ag_next, f)   # ground acceleration at t_k and t_k+1 (one per component), forces at the setup's DOFs
    sub.target                 # (n_dof,) target in the setup's DOFs, updated in place: T^T u_if  (compatibility, 2.6)
    sub.state                  # (2 n,) updated in place: u then v of the numerical model

The model's interface DOFs drive setup DOFs chosen by name (``interface``); a setup DOF that no interface DOF drives
gets a target of zero (it is held). Inside ``step``: f_if = T f (equilibrium, 2.9), p = -M_g iota ag, the integrator
advances one step with p - L f_if (2.10), and the interface displacements it will command next go into ``target``.
"""

from __future__ import annotations

import numpy as np

from ..blocks import Signals
from ..errors import ConfigError
from .integrators.base import Integrator
from .integrators.registry import make_integrator
from .signals import ground_signals, state_signals
from .structural_model import StructuralModel

__all__ = ["NumericalSubstructure", "interface_matrix", "ground_signals", "state_signals"]


def interface_matrix(dofs: Signals, n_if: int, interface=None, model_T=None) -> np.ndarray:
    """T (n_if, n_dof): which setup DOF each interface DOF of the model drives.

    ``interface`` lists one setup DOF name (or index) per interface DOF; default: the model's own map when it has
    one of the setup's width, else the first n_if DOFs of the setup.
    """
    n = len(dofs)
    if interface is None and model_T is not None and np.shape(model_T) == (n_if, n):
        return np.asarray(model_T, float)
    if interface is None:
        if n_if > n:
            raise ConfigError(f"the model has {n_if} interface DOFs, the setup only {n} ({', '.join(dofs.names)})")
        interface = list(range(n_if))
    if len(interface) != n_if:
        raise ConfigError(f"structure.interface lists {len(interface)} setup DOFs for {n_if} interface DOFs of the "
                          f"model")
    T = np.zeros((n_if, n))
    seen = set()
    for i, d in enumerate(interface):
        j = dofs.index(d) if isinstance(d, str) else int(d)
        if not 0 <= j < n:
            raise ConfigError(f"structure.interface entry {d!r} is not a DOF of the setup ({', '.join(dofs.names)})")
        if j in seen:
            raise ConfigError(f"structure.interface drives setup DOF '{dofs.names[j]}' twice")
        seen.add(j)
        T[i, j] = 1.0
    return T


class NumericalSubstructure:
    """A structural model and an integrator behind the :class:`marths.blocks.Substructure` contract.

    Parameters
    ----------
    model : the numerical substructure (its ``interface_dofs`` are the DOFs the setup imposes)
    integrator_name : a registered integrator (``"rk4"``, ``"kr-alpha"``, a plug-in, ...)
    dt : step (s), the loop's sample time
    dofs : the setup's DOFs (``setup.dofs``)
    forces : the setup's forces (``setup.forces``); default ``f_<dof>`` without units
    interface : setup DOF (name or index) driven by each interface DOF of the model (default: the first ones)
    ground : names/units of the ground components (default ``ag_x`` ... in mm/s^2, one per column of the model's iota)
    held : (setup DOF indices, :class:`~marths.substructure.held.HeldReaction`) of DOFs the model holds as supports
        (force-controlled interface DOFs, :mod:`marths.substructure.held`): ``model_force`` (one entry per setup DOF,
        NaN where the model asks none) carries the force the model asks of the specimen there after each step
        (:class:`~marths.capabilities.ModelForces`)
    **params : the scheme's parameters (``rho_inf``, ``alpha``, ``iterations``, ``k_exp``, ``storage``, ...)
    """

    def __init__(self, model: StructuralModel, integrator_name: str, dt: float, *, dofs: Signals,
                 forces: Signals | None = None, interface=None, ground: Signals | None = None, held=None,
                 **params):
        self.model = model
        self.dt = float(dt)
        self.integrator: Integrator = make_integrator(integrator_name, model, dt, **params)
        self.name = self.integrator.name
        n = model.n_dof
        self.n_dof = n
        self.n_state = 2 * n
        self.dofs = dofs
        self.forces = forces if forces is not None else Signals(tuple(f"f_{d}" for d in dofs.names), "")
        n_g = int(getattr(model, "n_ground", 1))
        self.ground = ground if ground is not None else ground_signals(n_g)
        if len(self.ground) != n_g:
            raise ConfigError(f"the model takes {n_g} ground components, {len(self.ground)} are given")
        self._single = n_g == 1
        lu = dofs.units[0] if dofs.units and dofs.units[0] not in ("rad", "") else "mm"
        self.states = state_signals(n, lu)
        self.target = np.zeros(len(dofs))
        self.state = np.zeros(2 * n)
        self.idx = model.interface_dofs.copy()
        T = interface_matrix(dofs, self.idx.size, interface, getattr(model, "T", None))
        self.T = T
        self.driven = tuple(d for j, d in enumerate(dofs.names) if np.any(T[:, j] != 0))
        # a pure selection (one 1 per row, distinct columns) is applied by indexing
        sel = T.shape[0] > 0 and np.all((T == 0) | (T == 1)) and np.all(T.sum(axis=1) == 1) and \
            np.all(T.sum(axis=0) <= 1)
        self._sel = np.argmax(T, axis=1) if sel else None
        self._TT = np.ascontiguousarray(T.T)
        self._f_if = np.zeros(T.shape[0])
        self.model_force = np.full(len(dofs), np.nan)
        self._held = None if held is None else (np.asarray(held[0], np.int64), held[1])
        if self._held is not None:
            self._fp = np.zeros(len(self._held[0]))
        self.reset()

    @property
    def u(self) -> np.ndarray:
        return self.integrator.u

    @property
    def v(self) -> np.ndarray:
        return self.integrator.v

    def reset(self) -> None:
        self.integrator.reset()
        self.target[:] = 0.0
        self.state[:] = 0.0
        if self._held is not None:
            self.model_force[self._held[0]] = 0.0

    def interface_force(self, f: np.ndarray) -> np.ndarray:
        """f_if = T f (eq. 2.9 brought to the interface DOFs)."""
        if self._sel is not None:
            self._f_if[:] = f[self._sel]
        elif self._f_if.size:
            np.dot(self.T, f, out=self._f_if)
        return self._f_if

    def step(self, ag, ag_next, f: np.ndarray) -> None:
        """Advance one step: ground accelerations at t_k and t_k+1 (one per component), forces f at the setup DOFs."""
        integ = self.integrator
        if self._single:
            integ.step_ground(ag[0], self.interface_force(f), ag_next[0])
        else:
            integ.step_ground(ag, self.interface_force(f), ag_next)
        u = integ.u
        n = self.n_dof
        if self._sel is not None:
            self.target[self._sel] = u[self.idx]
        elif self.idx.size:
            np.dot(self._TT, u[self.idx], out=self.target)
        self.state[:n] = u
        self.state[n:] = integ.v
        if self._held is not None:
            idx, reaction = self._held
            self.model_force[idx] = reaction.force(u, integ.v, ag_next, self._fp)
