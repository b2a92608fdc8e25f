"""The linear layer's helpers shared by the plant models, the identification and the compensator design (no
run-time use).

python-control's ``StateSpace``/``TransferFunction`` are the design-time type at every block boundary (``lti()``,
``design_model()``). :class:`StateSpace` here is the one adapter where marths needs more than python-control gives
cheaply: a discrete system as four arrays with an exact, vectorised frequency response, what the feedforward fit and
the LQG design iterate over. :func:`evaluate` is the one frequency-response evaluator of a state-space system, used
by :class:`StateSpace`, the identification (:func:`marths.sysid.realization.continuous_freqresp`) and the robustness
analyses (``marths.control.robust_analysis``, ``marths.control.from_data``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, signal


@dataclass
class StateSpace:
    """Discrete-time state space x+ = A x + B u, y = C x + D u with sample period dt."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def freqresp(self, f_hz, cond_limit: float | None = None) -> np.ndarray:
        """Frequency response G(e^{j omega dt}) at ``f_hz``: array (nf, n_out, n_in), one solve per frequency
        (``cond_limit``: through the eigenvectors of A when they are better conditioned than that, :func:`evaluate`)."""
        return evaluate(self.A, self.B, self.C, self.D, unit_circle(f_hz, self.dt), cond_limit)


def unit_circle(f_hz, dt: float) -> np.ndarray:
    """z = e^{j 2 pi f dt} at the frequencies ``f_hz`` (Hz) of a system sampled at ``dt`` (s)."""
    return np.exp(2j * np.pi * np.asarray(f_hz, float) * dt)


def evaluate(A, B, C, D, points, cond_limit: float | None = None) -> np.ndarray:
    """C (p I - A)^-1 B + D at each complex point p of ``points`` (s = j w for a continuous system, z = e^{j w dt},
    :func:`unit_circle`, for a discrete one): array (n_points, n_out, n_in).

    ``cond_limit`` None: one exact solve per point. A number: when A is diagonalizable with eigenvectors V of
    condition number below it, through one eigen-decomposition, C V diag(1 / (p - lambda)) V^-1 B + D (hundreds of
    points for the cost of one), else the solves. A system without states is its D at every point.
    """
    A, B, C, D = (np.asarray(M) for M in (A, B, C, D))
    points = np.asarray(points)
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D.astype(complex), (len(points),) + D.shape).copy()
    if cond_limit is not None:
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) < cond_limit:
            CV, WB = C @ V, np.linalg.solve(V, B)
            return np.einsum("pk,fk,km->fpm", CV, 1.0 / (points[:, None] - lam[None, :]), WB) + D
    eye = np.eye(n)
    out = np.empty((len(points), C.shape[0], B.shape[1]), complex)
    for k, pk in enumerate(points):
        out[k] = C @ np.linalg.solve(pk * eye - A, B) + D
    return out


def scaled_realization(num, den):
    """A well-scaled continuous realization (A, B, C, D) of the SISO transfer function num(s)/den(s).

    For an all-pole model the states are the output and its scaled derivatives, x_k = y^(k) / w^k with
    w = |a0|^(1/n), which keeps every entry of A near w; otherwise the controllable canonical form, balanced by a
    diagonal similarity (scipy.linalg.matrix_balance).
    """
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, float)), "f")
    den = np.asarray(den, float)
    num, den = num / den[0], den / den[0]
    n = len(den) - 1
    if len(num) == 1 and den[-1] != 0:
        w = abs(den[-1]) ** (1.0 / n)
        A = np.zeros((n, n))
        for k in range(n - 1):
            A[k, k + 1] = w
        for k in range(n):  # y^(n) = -sum_k a_k y^(k) + b0 u, den = [1, a_{n-1}, ..., a_0]
            A[n - 1, k] = -den[n - k] / w ** (n - 1 - k)
        B = np.zeros((n, 1))
        B[n - 1, 0] = num[0] / w ** (n - 1)
        C = np.zeros((1, n))
        C[0, 0] = 1.0
        return A, B, C, np.zeros((1, 1))
    A, B, C, D = signal.tf2ss(num, den)
    _, (scale, _) = linalg.matrix_balance(A, permute=False, separate=True)
    return A * scale[None, :] / scale[:, None], B / scale[:, None], C * scale[None, :], D


def zoh(A, B, C, D, dt):
    """Exact discretization for inputs held over each step (zero-order hold)."""
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), dt, method="zoh")
    return Ad, Bd, Cd, Dd


def block_diagonal_lti(blocks, dt: float, names=None):
    """A python-control discrete StateSpace of independent SISO channels, each given as (A, B, C, D) with B a
    column (or 1-D) and C a row (or 1-D): channel i's input drives only channel i's output."""
    import control

    A = linalg.block_diag(*[np.atleast_2d(b[0]) for b in blocks])
    B = linalg.block_diag(*[np.reshape(b[1], (-1, 1)) for b in blocks])
    C = linalg.block_diag(*[np.reshape(b[2], (1, -1)) for b in blocks])
    D = np.diag([float(np.asarray(b[3]).ravel()[0]) for b in blocks])
    kw = {}
    if names is not None:
        kw = {"inputs": [f"q_{n}" for n in names], "outputs": [f"s_{n}" for n in names]}
    return control.ss(A, B, C, D, dt, **kw)


def embed(ss: StateSpace, keep, n: int = 6) -> StateSpace:
    """A model of the kept channels ``keep`` as an n x n StateSpace: the inputs not kept do nothing and the outputs
    not kept are 0, i.e. (A, B T^T, T C, T D T^T) with T (n x len(keep)) of the kinematic constraint u = T u_bar
    (5.121). ``ss`` itself when every channel is kept."""
    keep = list(keep)
    if len(keep) == n:
        return ss
    T = np.zeros((n, len(keep)))
    T[keep, np.arange(len(keep))] = 1.0
    return StateSpace(ss.A, ss.B @ T.T, T @ ss.C, T @ ss.D @ T.T, ss.dt)
