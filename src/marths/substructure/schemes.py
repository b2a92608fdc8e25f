"""compatibility: the integrators live in marths.substructure.integrators"""

from .integrators import (CR, HHT, INTEGRATORS, OS, RK4, UNCONDITIONALLY_STABLE, AlphaOS, CentralDifference,
                          Integrator, KRAlpha, Newmark, NewmarkChang, NewmarkExplicit, Rosenbrock2, Rosenbrock3,
                          amplification_matrix, describe, make_integrator, rk4_lti_propagators,
                          rk4_lti_propagators_interpolated, rk4_step, spectral_properties)

__all__ = ["Integrator", "INTEGRATORS", "make_integrator", "describe", "amplification_matrix",
           "spectral_properties", "UNCONDITIONALLY_STABLE", "rk4_step", "rk4_lti_propagators",
           "rk4_lti_propagators_interpolated", "CentralDifference", "NewmarkExplicit", "NewmarkChang", "CR",
           "KRAlpha", "HHT", "Newmark", "AlphaOS", "OS", "RK4", "Rosenbrock2", "Rosenbrock3"]
