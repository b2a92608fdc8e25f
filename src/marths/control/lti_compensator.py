"""The run-time side of :mod:`marths.control.lti`: one discrete state space from [r; y] to u, stepped by numba.

:class:`LTICompensator` (u = C x + D [r; y], x <- A x + B [r; y], a compiled kernel that allocates nothing) and
:func:`named_lti` (the python-control StateSpace with the inputs and outputs named after the DOFs), which the other
LTI compensators' ``lti()`` use too.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..blocks import Signals
from ..kernels import ss_advance, ss_output
from ..errors import ConfigError



def _control():
    import control  # design time only

    return control


# --------------------------------------------------------------------------------------------------- run time

@njit(cache=True)
def _lti_step(A, B, C, D, x, xn, w, r, y, u):
    """w = [r; y]; u = C x + D w; x <- A x + B w (:mod:`marths.kernels`)."""
    n = r.shape[0]
    for j in range(n):
        w[j] = r[j]
        w[n + j] = y[j]
    ss_output(C, D, x, w, u)
    ss_advance(A, B, x, w, xn)


def named_lti(A, B, C, D, dt, dofs: Signals):
    """The python-control StateSpace with inputs r_<dof>, y_<dof> and outputs u_<dof>."""
    ct = _control()
    names = dofs.names
    return ct.ss(A, B, C, D, dt, inputs=[f"r_{d}" for d in names] + [f"y_{d}" for d in names],
                 outputs=[f"u_{d}" for d in names])


class LTICompensator:
    """A compensator that is one discrete state space from [r; y] to u: u = C x + D [r; y], x <- A x + B [r; y].

    ``system``: a discrete python-control system (or anything ``control.ss`` takes) with 2 n inputs [r; y] and n
    outputs u, n = len(dofs), dt > 0 the loop step. Build one from expressions with :func:`build_lti_compensator`.
    """

    name = "lti"

    def __init__(self, system, dofs: Signals, info: dict | None = None):
        ct = _control()
        sys = ct.ss(system)
        n = len(dofs)
        if sys.ninputs != 2 * n or sys.noutputs != n:
            raise ConfigError(f"LTI compensator: the system has {sys.ninputs} inputs and {sys.noutputs} outputs; "
                              f"{len(dofs)} DOFs need {2 * n} inputs [r; y] and {n} outputs")
        if sys.dt is None or sys.dt is True or not sys.dt > 0:
            raise ConfigError(f"LTI compensator: the system must be discrete with the loop step (dt = {sys.dt})")
        self.dofs = dofs
        self.dt = float(sys.dt)
        self.A = np.ascontiguousarray(sys.A, dtype=float).reshape(sys.nstates, sys.nstates)
        self.B = np.ascontiguousarray(sys.B, dtype=float).reshape(sys.nstates, 2 * n)
        self.C = np.ascontiguousarray(sys.C, dtype=float).reshape(n, sys.nstates)
        self.D = np.ascontiguousarray(sys.D, dtype=float).reshape(n, 2 * n)
        for m in (self.A, self.B, self.C, self.D):
            if not np.all(np.isfinite(m)):
                raise ConfigError("LTI compensator: the state-space matrices are not finite")
        self.x = np.zeros(sys.nstates)
        self._xn = np.zeros(sys.nstates)
        self._w = np.zeros(2 * n)
        self.info = dict(info or {})

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def reset(self) -> None:
        self.x[:] = 0.0

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        _lti_step(self.A, self.B, self.C, self.D, self.x, self._xn, self._w, r, y, u)

    def lti(self):
        """The compensator as a python-control StateSpace (dt = loop step), inputs [r; y], outputs u."""
        return named_lti(self.A, self.B, self.C, self.D, self.dt, self.dofs)

