"""The SDOF numerical substructure of the Chapter 7 validation test (thesis eqs. 7.5-7.21)."""

from __future__ import annotations

import numpy as np

from ..blocks import Signals
from .chapter7 import SDOFParameters  # noqa: F401  (re-exported: its home was here)
from .integrators.state_space import rk4_lti_propagators
from .signals import ground_signals, state_signals


def state_space(m: float, c: float, k: float):
    """(A, B, C, D) of eqs. (7.18)-(7.21): x = [u, u'], p = [ug'', f_meas], y = [u, u', u''_abs]."""
    A = np.array([[0.0, 1.0], [-k / m, -c / m]])
    B = np.array([[0.0, 0.0], [-1.0, -1.0 / m]])
    C = np.array([[1.0, 0.0], [0.0, 1.0], [-k / m, -c / m]])
    D = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, -1.0 / m]])
    return A, B, C, D


class SDOFSubstructure:
    """Numerical SDOF m u'' + c u' + k^N u = -m ug'' - f_meas (7.14, 7.17), advanced by RK4 one step at a time, with
    the ground acceleration held over the step (as the thesis's Simulink model samples it).

    Behind the :class:`marths.blocks.Substructure` contract: the interface DOF is the setup DOF ``interface_dof``
    (default the first: the Cartesian u_x of the platform, 7.16); :attr:`target` has one entry per setup DOF and
    :meth:`step` takes the measured forces at the setup DOFs (``dofs``, default the platform's six).
    """

    n_state = 2

    def __init__(self, params: SDOFParameters, dt: float, interface_dof: int = 0, *, dofs: Signals | None = None,
                 forces: Signals | None = None):
        from ..platform.signals import PLATFORM_DOFS, PLATFORM_FORCES

        self.dofs = PLATFORM_DOFS if dofs is None else dofs
        self.forces = (PLATFORM_FORCES if dofs is None else Signals(tuple(f"f_{d}" for d in self.dofs.names), "")) \
            if forces is None else forces
        self.ground = ground_signals(1, "mm/s^2")
        self.states = state_signals(1, "mm")
        self.params = params
        self.dt = float(dt)
        self.m, self.c, self.k = params.mass, params.damping, params.k_num
        self.A, self.B, self.C, self.D = state_space(self.m, self.c, self.k)
        Phi, Gamma = rk4_lti_propagators(self.A, self.B, self.dt)
        (self._p00, self._p01), (self._p10, self._p11) = Phi.tolist()
        (self._g00, self._g01), (self._g10, self._g11) = Gamma.tolist()
        self.interface_dof = int(interface_dof)
        self.driven = (self.dofs.names[self.interface_dof],)
        self.target = np.zeros(len(self.dofs))
        self.state = np.zeros(2)
        self.reset()

    def reset(self) -> None:
        self._u = 0.0
        self._v = 0.0
        self.target[:] = 0.0
        self.state[:] = 0.0

    def step(self, ag, ag_next, f_meas: np.ndarray) -> None:
        """Advance one step with ground acceleration ``ag`` (mm/s^2, held; ``ag_next`` unused) and the measured
        forces at the setup DOFs."""
        ag = float(np.asarray(ag).ravel()[0])
        f = f_meas[self.interface_dof]
        u, v = self._u, self._v
        self._u = self._p00 * u + self._p01 * v + self._g00 * ag + self._g01 * f
        self._v = self._p10 * u + self._p11 * v + self._g10 * ag + self._g11 * f
        self.target[self.interface_dof] = self._u
        self.state[0] = self._u
        self.state[1] = self._v
