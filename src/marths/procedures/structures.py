"""The numerical substructure of a configuration: moved to :mod:`marths.assembly.structures` (the assembly layer);
these names stay importable from here."""

from ..assembly.structures import (REFERENCE_MODELS, SUBSTRUCTURES, experimental_matrices,  # noqa: F401
                                   hybrid_substructure, integrator_params, interface_dofs, numerical_part,
                                   reference_model, sdof_parameters)
