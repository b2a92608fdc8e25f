"""Interface DOFs held in force control, seen from the numerical substructure (thesis 8.2.2).

A DOF of the interface that the loop holds in force control (``[force] dofs``) gives the model no displacement to
follow: the specimen is there because it is too stiff to be driven in displacement (the Chapter 7 column's axial
EA/L = 346 kN/mm against the frame's beams). The model treats it as a support: the DOF is held at zero
(:func:`hold_dofs` removes it from the model's free DOFs, an axially rigid column as frame analysis often assumes), and
the force the specimen must give there is the support's demand, from the row of the equation of motion that was
removed (the held DOF's own displacement, velocity and acceleration are zero):

    f_p = p_p(t) - K_pf u_f - C_pf v_f - M_pf a_f,      p_p = -(M_g iota)_p a_g

the force the model asks of the specimen at the held DOF (gravity and the overturning of the frame; the measured
force at that DOF is not fed back: the model has no displacement there for it to act on). With ``[force] source =
"model"`` the force loop's target is the test's own (the gravity preload ramped in, ``[force] target``) plus f_p:
the axial force of the modelled column. Without it the model still holds the DOF, so the preload held by the force
loop does not push the model's node (it would drift by preload / K^N there and take the rotations with it).

Units: the model's (kN, mm, s).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .structural_model import StructuralModel


class HeldReaction:
    """The rows of the removed DOFs: ``force(u, v, ag, out)`` writes f_p (one per held DOF) from the kept DOFs'
    displacement u and velocity v and the ground accelerations ag (one per component)."""

    def __init__(self, K_pf: np.ndarray, C_pf: np.ndarray, G_p: np.ndarray):
        self.K_pf = np.ascontiguousarray(K_pf, float)
        self.C_pf = np.ascontiguousarray(C_pf, float)
        self.G_p = np.ascontiguousarray(G_p, float)          # (n_held, n_ground): p_p = -G_p ag
        self._w = np.zeros(self.K_pf.shape[0])

    def force(self, u, v, ag, out: np.ndarray) -> np.ndarray:
        np.dot(self.K_pf, u, out=out)
        np.dot(self.C_pf, v, out=self._w)
        out += self._w
        np.dot(self.G_p, np.atleast_1d(ag), out=self._w)
        out += self._w
        np.negative(out, out=out)
        return out


def hold_dofs(model: StructuralModel, held: list[int]) -> tuple[StructuralModel, HeldReaction]:
    """``model`` without its DOFs ``held`` (indices into its DOFs), and the reaction of those DOFs
    (:class:`HeldReaction`). The model must be linear with a mass matrix that does not couple a held DOF to the
    others (lumped masses: the built-in models)."""
    held = sorted(set(int(i) for i in held))
    if not held:
        raise ValueError("no DOF to hold")
    if model.law is not None:
        raise ConfigError(f"force DOFs on a nonlinear model ({model.name}): holding a DOF of the model needs a "
                          "linear one")
    n = model.n_dof
    keep = [i for i in range(n) if i not in set(held)]
    if not keep:
        raise ConfigError(f"force DOFs on {model.name}: every DOF of the model would be held (a force-controlled "
                          "DOF is a support of the model; the model needs a DOF of its own)")
    M, K, C = (np.asarray(A, float) for A in (model.M, model.K, model.C))
    if np.any(M[np.ix_(held, keep)] != 0):
        raise ConfigError(f"force DOFs on {model.name}: its mass matrix couples a held DOF to the others (only lumped "
                          "masses can be held)")
    sub = np.ix_(keep, keep)
    iface = [keep.index(i) for i in model.interface_dofs.tolist() if i not in set(held)]
    Mg = np.asarray(model.ground_mass, float)
    Mg = np.diag(Mg) if Mg.ndim == 1 else Mg
    G = Mg @ np.asarray(model.iota_matrix, float)
    default_ground = Mg.shape == M.shape and np.array_equal(Mg, M)
    reduced = StructuralModel(M[sub], K[sub], C[sub], iota=np.asarray(model.iota_matrix, float)[keep],
                              interface_dofs=iface, name=f"{model.name}, {len(held)} DOF held",
                              ground_mass=None if default_ground else Mg[sub])
    return reduced, HeldReaction(K[np.ix_(held, keep)], C[np.ix_(held, keep)], G[held])
