"""System identification of the loading platform (thesis Sections 5.3-5.6): from measured data to models.

* :mod:`.excitation` - stationary, mutually uncorrelated, band-limited random signals (and multisine, chirp) per
  Cartesian DOF, scaled and checked against the platform's stroke and velocity capacities (Section 5.6.1);
* :mod:`.spectra` - Welch cross-spectral matrices, H1/H2/Hv estimates (5.44), (5.49), (5.51), (5.64)-(5.65), ordinary
  and multiple coherence (5.52), (5.67), singular values and condition number (5.114), truncation of weakly
  observable DOFs (5.6.3);
* :mod:`.fitting` - SISO transfer functions by weighted nonlinear least squares (5.72) and the MIMO transfer matrix
  with a common denominator (5.78), started from the similarity transform of the actuator models (5.75) with the
  kinematic constraint (5.121)-(5.123);
* :mod:`.realization` - transfer matrix to state space, minimal realization, balanced truncation with Hankel singular
  values and the bound (5.109).

The whole test (excitation through the hybrid loop, estimation, fitting, realization, files, figures) is
:func:`marths.procedures.identification.identify`; the design from its file is
:func:`marths.procedures.design.design_from_sysid`. This package imports neither (it sits below both).
"""

from .excitation import (DEFAULT_RMS, ExcitationSpec, band_limited_random, check_capacities, chirp_sequence,
                         make_excitation, multisine, rms_vector)
from .fitting import (MimoFit, SisoFit, entry_errors, fit_mimo, fit_siso, partial_fractions, pole_residue_response,
                      similarity_model, siso_response, stabilized)
from .realization import (BalancedTruncation, balanced_truncation, common_denominator_realization,
                          continuous_freqresp, gramians, hankel_singular_values, hinf_norm_estimate, is_stable,
                          minimal_realization, pole_residue_realization)
from .spectra import (DEFAULT_CONDITION_LIMIT, Spectra, choose_condensation, condition_number, cross_spectral_matrix,
                      estimate_delay, h1, h1_siso, h2, h2_siso, hv, hv_siso, inverse_h1, multiple_coherence,
                      multiple_coherence_det, noise_spectra, ordinary_coherence, rotation_scale, scale_frf,
                      singular_values, truncate, truncation, weak_direction, welch_spectra)

__all__ = [
    "DEFAULT_RMS", "ExcitationSpec", "band_limited_random", "check_capacities", "chirp_sequence", "make_excitation",
    "multisine", "rms_vector",
    "DEFAULT_CONDITION_LIMIT", "Spectra", "choose_condensation", "condition_number", "cross_spectral_matrix",
    "estimate_delay", "inverse_h1", "h1", "h1_siso", "h2", "h2_siso", "hv", "hv_siso",
    "multiple_coherence", "multiple_coherence_det", "noise_spectra", "ordinary_coherence", "rotation_scale", "scale_frf",
    "singular_values", "truncate", "truncation", "weak_direction", "welch_spectra",
    "MimoFit", "SisoFit", "entry_errors", "fit_mimo", "fit_siso", "partial_fractions", "pole_residue_response",
    "similarity_model", "siso_response", "stabilized",
    "BalancedTruncation", "balanced_truncation", "common_denominator_realization", "continuous_freqresp",
    "gramians", "hankel_singular_values", "hinf_norm_estimate", "is_stable", "minimal_realization",
    "pole_residue_realization",
]
