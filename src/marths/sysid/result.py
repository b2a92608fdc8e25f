"""The result of an identification (thesis Sections 5.3-5.6): the plain data value that the procedure
(:func:`marths.procedures.identification.identify`) returns, the store writes (:func:`marths.store.sysid.write_sysid`)
and the report draws (:func:`marths.report.sysid.sysid_figures`). It lives here, below all three, so that none of
them imports another to name it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..lti import StateSpace
from . import fitting, realization, spectra


@dataclass
class IdentificationResult:
    """What :func:`marths.procedures.identification.identify` returns.

    Attributes
    ----------
    summary : the JSON object of ``marths identify --json``: ``min_multiple_coherence_0_20hz``,
        ``condition_number_max``, ``fit`` {``max_mag_error_db``, ``max_phase_error_deg``}, ``output``
    report : everything else worth printing (JSON-able): truncation, SISO coefficients and errors, fit errors of the
        initial and final models, Hankel singular values and bounds, comparison with the truth when it is known,
        timing, capacity use of the excitation
    f_hz : (nf,) Welch frequencies; cartesian, actuator : :class:`~marths.sysid.spectra.Spectra`
    H1, H2, Hv : (nf, 6, 6) Cartesian FRF estimates (mm, rad); coherence (nf, 6, 6); multiple_coherence (nf, 6)
    actuator_H1 : (nf, 6, 6) actuator-space FRF; actuator_coherence : (nf, 6) multiple coherence of the strokes
    keep : Cartesian DOFs kept by the truncation
    siso : list of :class:`~marths.sysid.fitting.SisoFit`, one per actuator
    mimo : :class:`~marths.sysid.fitting.MimoFit`
    full : (A, B, C, D) continuous realization of the fit (mm, rad); reduced : BalancedTruncation (mm and deg)
    model : discrete (ZOH) :class:`~marths.lti.StateSpace` of the reduced model, 6x6 (the LQG design plant)
    truth : discrete StateSpace of the true plant when it is known (identified virtual LBCB), else None
    data : the recorded channels used
    output : HDF5 file written (or None); figures : PNG files written
    """

    summary: dict
    report: dict
    f_hz: np.ndarray
    cartesian: spectra.Spectra
    actuator: spectra.Spectra
    H1: np.ndarray
    H2: np.ndarray
    Hv: np.ndarray
    coherence: np.ndarray
    multiple_coherence: np.ndarray
    actuator_H1: np.ndarray
    actuator_coherence: np.ndarray
    keep: list
    siso: list
    mimo: fitting.MimoFit
    full: tuple
    reduced: realization.BalancedTruncation
    model: StateSpace
    truth: StateSpace | None
    data: dict
    output: Path | None = None
    figures: list = field(default_factory=list)

    def __getitem__(self, key):
        return self.summary[key]
