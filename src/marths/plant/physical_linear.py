"""The physical LBCB's small-signal model at home: open loop from the valve drives, the inner P-loops with their
delays, the Cartesian response through the IKT (:meth:`~marths.plant.physical.PhysicalLBCB.linearize`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class LinearModel:
    """Small-signal model of the physical plant at home: open loop from the valve drives, the P-loop and its delays."""

    A: np.ndarray
    B: np.ndarray
    C_lvdt: np.ndarray
    C_pose: np.ndarray
    kp: np.ndarray
    delays: np.ndarray
    J: np.ndarray

    def open_loop(self, f_hz) -> np.ndarray:
        """(nf, n_out, n_act) responses of [LVDT; pose] to the valve drives (no delay, no P-loop)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        C = np.vstack([self.C_lvdt, self.C_pose])
        n = self.A.shape[0]
        out = np.empty((len(f), C.shape[0], self.B.shape[1]), dtype=complex)
        for k, fk in enumerate(f):
            out[k] = C @ np.linalg.solve(2j * np.pi * fk * np.eye(n) - self.A, self.B)
        return out

    def closed_loop(self, f_hz, kp=None, delays=None, open_loop=None) -> tuple[np.ndarray, np.ndarray]:
        """(T_act, T_pose): responses of the LVDTs (nf, n, n) and of the pose (nf, 6, n) to the stroke commands."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        kp = self.kp if kp is None else np.asarray(kp, dtype=float)
        delays = self.delays if delays is None else np.asarray(delays, dtype=float)
        P = self.open_loop(f) if open_loop is None else open_loop
        na = self.B.shape[1]
        T_act = np.empty((len(f), na, na), dtype=complex)
        T_pose = np.empty((len(f), 6, na), dtype=complex)
        for k, fk in enumerate(f):
            EK = np.diag(np.exp(-2j * np.pi * fk * delays) * kp)
            Pl, Pp = P[k, :na], P[k, na:]
            S = np.linalg.solve(np.eye(na) + Pl @ EK, np.eye(na))
            T_act[k] = Pl @ EK @ S
            T_pose[k] = Pp @ EK @ S
        return T_act, T_pose

    def cartesian(self, f_hz, **kw) -> np.ndarray:
        """(nf, 6, 6) response of the pose to Cartesian commands through the IKT at home (q = J u)."""
        _, Tp = self.closed_loop(f_hz, **kw)
        return Tp @ self.J

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of the closed inner loops without the delays (for the step-size check)."""
        K = np.diag(self.kp)
        return np.linalg.eigvals(self.A - self.B @ K @ self.C_lvdt)
