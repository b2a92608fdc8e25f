"""Delay and dynamics compensators of thesis Sections 2.4.1-2.4.3 and the first adaptive ones of 2.4.4.

Every compensator here acts on each DOF of the setup independently (a diagonal compensator): target ``r`` and
measurement ``y`` in, command ``u`` written in place, all in the setup's DOFs and units. Every parameter is one
number for all DOFs or a list of one number per DOF. The run-time arithmetic is compiled with numba (loops over the
DOFs inside the kernel, no Python loop per DOF) and allocates nothing.

========================  ==========================================================================================
name (``mode``)           law
========================  ==========================================================================================
``polynomial``            Horiuchi et al. (1996) polynomial extrapolation (2.76)-(2.78): u_k = sum_i a_i r(t_k - i T_d)
``lead``                  phase lead (2.79) K(s) = (T_d s + 1)/(alpha T_d s + 1), discretized by Tustin
``inverse``               inverse of a first-order model (2.80)-(2.81), or the discrete form of Chen and Ricles
                          (2.83)-(2.84) K(z) = (alpha z - (alpha - 1))/z, alpha = 1 + T_d/dt
``adaptive-delay``        polynomial extrapolation whose delay is estimated on line: Darby et al. (2.85) or
                          Ahmadizadeh et al. (2.86)-(2.87)
``afp``                   adaptive forward prediction (2.88)-(2.90) (Wallace et al. 2005): least-squares polynomial
                          fit of the recent targets, predicted P steps ahead, times an amplitude gain k_a
========================  ==========================================================================================

Select one with ``[compensation] mode = "<name>"`` and give its options in ``[compensation.<name>]``; a bad value
raises :class:`~marths.errors.ConfigError` with one line naming ``compensation.<name>.<key>`` and the allowed range.

Start-up: ``reset()`` clears the history; the first ``step`` after it fills the history with that first target
(and measurement), i.e. the compensator starts in the steady state of a constant input, so a run that does not
start at zero gets no kick from the empty history. ``lti()`` (the LTI ones: polynomial, lead, inverse, afp) gives the
compensator as one discrete python-control StateSpace at the loop step, inputs [r; y] (y unused), outputs u, from a
zero initial state: it equals the run-time law exactly when the first target is 0 (the hybrid loop starts at rest).

The polynomial extrapolations, the inverse compensators and the AFP are FIR filters on the target: fixed taps on
r_k, r_{k-1}, ... (the shifts r(t_k - i T_d) of a delay that is not a multiple of dt are interpolated linearly
between the two neighbouring samples, which is again a fixed FIR), so each is exactly LTI and its ``taps`` (one
column per DOF, row m the weight of r_{k-m}) is what runs.

The code: :mod:`marths.control.delay_options` (the per-DOF keys), :mod:`marths.control.delay_fixed` (polynomial,
lead, inverse and the FIR base), :mod:`marths.control.delay_adaptive` (adaptive-delay, afp); this module keeps the
registry factories and re-exports every name of those modules.
"""

from __future__ import annotations

# the names of the split modules, importable from here as before
from .delay_adaptive import (ADAPTIVE_DELAY_KEYS, AFP_KEYS, ESTIMATORS, _ESTIMATOR_DEFAULTS,  # noqa: F401
                             _ESTIMATOR_KEYS, AdaptiveDelayCompensation, AdaptiveForwardPrediction, _adaptive_step,
                             afp_taps)
from .delay_fixed import (INVERSE_FORMS, INVERSE_KEYS, LEAD_KEYS, POLYNOMIAL_KEYS, FIRCompensator,  # noqa: F401
                          InverseCompensation, PhaseLead, PolynomialExtrapolation, _fir_step, _lead_step, _push,
                          _shift, lagrange_extrapolation_coefficients, polynomial_taps)
from .delay_options import (_INT_TOL, DEFAULT_DELAY_S, MAX_DELAY_S, _dofs, _dt, _listed, _numbers,  # noqa: F401
                            _opts, _param, _pkey, _where)


# --------------------------------------------------------------------------------------------------- factories

def polynomial_factory(options: dict, ctx):
    """Registry factory of :class:`PolynomialExtrapolation` (:data:`POLYNOMIAL_KEYS`); returns (compensator, info)."""
    where, o = _opts(POLYNOMIAL_KEYS, options, ctx, "polynomial")
    comp = PolynomialExtrapolation(ctx.setup.dofs, ctx.dt, o["order"], o["delay_s"], where=where)
    return comp, comp.info


def lead_factory(options: dict, ctx):
    """Registry factory of :class:`PhaseLead` (:data:`LEAD_KEYS`); returns (compensator, info)."""
    where, o = _opts(LEAD_KEYS, options, ctx, "lead")
    comp = PhaseLead(ctx.setup.dofs, ctx.dt, o["delay_s"], o["alpha"], where=where)
    return comp, comp.info


def inverse_factory(options: dict, ctx):
    """Registry factory of :class:`InverseCompensation` (:data:`INVERSE_KEYS`); returns (compensator, info)."""
    where, o = _opts(INVERSE_KEYS, options, ctx, "inverse")
    comp = InverseCompensation(ctx.setup.dofs, ctx.dt, o["form"], o["delay_s"], o["a_m"], o["b_m"],
                               o["difference_order"], where=where)
    return comp, comp.info


def adaptive_delay_factory(options: dict, ctx):
    """Registry factory of :class:`AdaptiveDelayCompensation` (:data:`ADAPTIVE_DELAY_KEYS`)."""
    where, o = _opts(ADAPTIVE_DELAY_KEYS, options, ctx, "adaptive-delay")
    comp = AdaptiveDelayCompensation(ctx.setup.dofs, ctx.dt, o["estimator"], o["order"], o["delay_s"],
                                     o["max_delay_s"], o["c_p"], o["c_v"], o["learning_gain"], o["min_change"],
                                     where=where)
    return comp, comp.info


def afp_factory(options: dict, ctx):
    """Registry factory of :class:`AdaptiveForwardPrediction` (:data:`AFP_KEYS`); returns (compensator, info)."""
    where, o = _opts(AFP_KEYS, options, ctx, "afp")
    comp = AdaptiveForwardPrediction(ctx.setup.dofs, ctx.dt, o["order"], o["points"], o["steps"], o["delay_s"],
                                     o["k_a"], where=where)
    return comp, comp.info


#: name -> (factory, option keys, one-line description)
COMPENSATORS = {
    "polynomial": (polynomial_factory, POLYNOMIAL_KEYS,
                   "polynomial extrapolation of the target T_d ahead (Horiuchi et al. 1996), thesis (2.76)-(2.78)"),
    "lead": (lead_factory, LEAD_KEYS, "phase lead (T_d s + 1)/(alpha T_d s + 1) on the target, Tustin, thesis (2.79)"),
    "inverse": (inverse_factory, INVERSE_KEYS,
                "inverse of a first-order actuator model (2.80)-(2.81) or Chen-Ricles K(z) (2.83)-(2.84)"),
    "adaptive-delay": (adaptive_delay_factory, ADAPTIVE_DELAY_KEYS,
                       "polynomial extrapolation with an on-line delay estimate: Darby (2.85) or Ahmadizadeh "
                       "(2.86)-(2.87)"),
    "afp": (afp_factory, AFP_KEYS,
            "adaptive forward prediction: least-squares polynomial fit P steps ahead times k_a (Wallace et al. "
            "2005), thesis (2.88)-(2.90)"),
}


def register_all(register) -> None:
    """Register every compensator of :data:`COMPENSATORS`: ``register("compensator", name, factory, keys=, doc=)``."""
    for name, (factory, keys, doc) in COMPENSATORS.items():
        register("compensator", name, factory, keys=keys, doc=doc)
