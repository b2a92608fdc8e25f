"""A prescribed Cartesian motion in place of a numerical substructure (calibration, characterization runs).

The hybrid loop asks its substructure for a target each step; :class:`PrescribedMotion` answers with the next sample of
a given trajectory and ignores the ground motion and the measured force. With it the loop drives the platform through
a quasi-static path such as the ramp-hold trajectory of thesis Figure 4.5 (Section 4.4).
"""

from __future__ import annotations

import numpy as np

from ..blocks import Signals


class PrescribedMotion:
    """Plays the trajectory ``U`` sample by sample: the target at step k is ``U[k]``.

    A :class:`marths.blocks.Substructure`: :meth:`reset`, :meth:`step`, and the preallocated arrays :attr:`target`
    (n_dof,) and :attr:`state` (2,), both updated in place. After the last sample the target stays at ``U[-1]``.

    Parameters
    ----------
    U : (n, n_dof) array
        Targets in the setup's DOFs, one row per loop step (default DOFs: the platform's ux..rz, mm and rad).
    dofs : the setup's DOFs (default the platform's six)

    Attributes
    ----------
    target : (6,) ndarray
        Current target r_k.
    state : (2,) ndarray
        [k, 0]: the sample index (what the loop records as ``substructure_state``).
    """

    n_state = 2

    def __init__(self, U, dofs: Signals | None = None):
        from ..platform.signals import PLATFORM_DOFS
        from .signals import ground_signals

        self.dofs = PLATFORM_DOFS if dofs is None else dofs
        nd = len(self.dofs)
        self.forces = Signals(tuple(f"f_{d}" for d in self.dofs.names), "")
        self.ground = ground_signals(1)
        self.states = Signals(("sample", "unused"), "")
        U = np.ascontiguousarray(U, dtype=float)
        if U.ndim != 2 or U.shape[1] != nd or U.shape[0] < 1:
            raise ValueError(f"a prescribed motion is an n x {nd} array of targets (n >= 1), got shape {U.shape}")
        if not np.isfinite(U).all():
            bad = int(np.flatnonzero(~np.isfinite(U).all(axis=1))[0])
            raise ValueError(f"the prescribed motion has non-finite values at sample {bad}")
        self.U = U
        self.n = U.shape[0]
        self.target = np.zeros(nd)
        self.state = np.zeros(2)
        self._k = 0
        self.reset()

    def reset(self) -> None:
        """Back to the first sample: target U[0], state [0, 0]."""
        self._k = 0
        self.target[:] = self.U[0]
        self.state[:] = 0.0

    def step(self, ag, ag_next, f: np.ndarray) -> None:
        """Advance one sample (the ground motion and ``f`` are ignored): target U[k + 1], held at U[-1] past the
        end."""
        k = self._k + 1
        self._k = k
        self.target[:] = self.U[k if k < self.n else self.n - 1]
        self.state[0] = k
