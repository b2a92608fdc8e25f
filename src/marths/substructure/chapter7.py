"""The Chapter 7 SDOF of the validation test (thesis eqs. 7.5-7.17): its parameters (:class:`SDOFParameters`) and its
model (:func:`sdof_chapter7`). Re-exported by :mod:`marths.substructure.sdof` and :mod:`marths.substructure.models`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .structural_model import StructuralModel

__all__ = ["SDOFParameters", "sdof_chapter7"]


@dataclass(frozen=True)
class SDOFParameters:
    """Reference structure and its partition (eqs. 7.6-7.13); units kN, mm, s (mass in kN s^2/mm).

    ``m`` defaults to k0 / omega_n^2 with k0 = k_num + k_exp (7.6, 7.13) and ``c`` to 2 zeta omega_n m (7.7).
    The thesis prints m = 1.90e-2 and c = 2.30e-2; 2 zeta omega_n m is 2.387e-2, so the printed c implies
    zeta = 4.8 % (see data/models/validation_case.json); set ``c = 0.023`` to use the printed value.
    """

    f_n_hz: float = 2.0
    zeta: float = 0.05
    k_exp: float = 1.0
    k_num: float = 2.0
    m: float | None = None
    c: float | None = None

    @property
    def omega_n(self) -> float:
        return 2 * np.pi * self.f_n_hz

    @property
    def mass(self) -> float:
        return self.m if self.m is not None else (self.k_num + self.k_exp) / self.omega_n**2

    @property
    def damping(self) -> float:
        return self.c if self.c is not None else 2 * self.zeta * self.omega_n * self.mass


def sdof_chapter7(params=None, interface_dof: int = 0, reference: bool = False) -> StructuralModel:
    """The Chapter 7 SDOF as a :class:`StructuralModel` (eqs. 7.5-7.17).

    ``params`` is an :class:`SDOFParameters` (default the thesis values). The numerical substructure
    m u'' + c u' + k^N u = -m ug'' - f_meas with the interface DOF driving Cartesian ``interface_dof`` (0 = u_x);
    ``reference=True`` gives the whole reference structure with k0 = k^N + k^E instead.
    """
    p = SDOFParameters() if params is None else params
    k = p.k_num + p.k_exp if reference else p.k_num
    return StructuralModel(np.array([[p.mass]]), np.array([[k]]), np.array([[p.damping]]), iota=[1.0],
                           interface_dofs=[0], cartesian_map=[int(interface_dof)],
                           name="Chapter 7 reference SDOF" if reference else "Chapter 7 SDOF")
