"""Adaptive compensators of thesis Section 2.4.4 (second half) and the force corrections of Section 2.5.

Four run-time compensators, each selectable by name (``[compensation] mode = "<name>"``, options in
``[compensation.<name>]``):

* ``mcs`` -- :class:`MCS`, minimal controller synthesis (Lim et al. 2007), eqs. (2.91)-(2.94);
* ``adaptive-inverse`` -- :class:`AdaptiveInverse`, adaptive inverse compensation (Chen and Ricles 2010),
  eqs. (2.95)-(2.96), with the tracking indicator of Mercan and Ricles (2009);
* ``ats`` -- :class:`AdaptiveTimeSeries`, adaptive time series (Chae et al. 2013), eqs. (2.97)-(2.99);
* ``self-tuning-ff`` -- :class:`SelfTuningFeedforward`, self-tuning model-based feedforward (Chen et al. 2015),
  eqs. (2.101)-(2.103), with parameter projection onto the Routh-Hurwitz region.

Two library classes for the coupling force (not wired into the loop): :class:`ForceCorrection` (eq. 2.107 with a
tangent stiffness estimated online by recursive least squares) and :class:`KalmanForceEstimator` (a Kalman filter
per DOF estimating the restoring force and its rate from noisy load-cell readings).

Common rules of the compensators
--------------------------------
* Signals are in the setup's DOF units ("units" below: mm or rad for the built-in setups); times in s.
* Every numeric option is one number for all DOFs or a list with one value per DOF; a ``*_limits`` option is one
  pair ``[low, high]`` for all DOFs or a list of pairs, one per DOF. A bad value raises
  :class:`marths.errors.ConfigError` with one line naming ``compensation.<name>.<key>`` and the allowed range.
* Every DOF adapts independently (diagonal compensators); the arithmetic is numpy, vectorized over the DOFs, on
  arrays allocated at construction (the least-squares solve of ``ats`` allocates small temporaries).
* ``reset()`` restores the initial parameters and clears every history. The loop starts at rest: at the first step
  after ``reset()`` the histories of the backward differences are filled with the first sample (no derivative
  spike from a first target that is not zero).
* The current adapted parameters are attributes (``k_ff``, ``k_fb``; ``alpha``, ``delta_alpha``, ``ti``; ``A``;
  ``theta``), arrays with one entry (or one row) per DOF, updated in place.
* In the loop, ``step(r, y, u)`` at sample k gets the target r_k and the measurement y_k, which responds to the
  commands up to u_{k-1}. The identification laws (``ats``, ``self-tuning-ff``) pair u_k with y_k, so the inverse
  model they identify includes the loop's own sample of delay (and the half sample of the zero-order hold): this
  is the delay the command must lead for y_k to follow r_k.

The constructors take ``(dt, dofs, *, where=None, **options)``: ``dt`` the loop step (s), ``dofs`` the setup's DOFs
(:class:`marths.blocks.Signals`, or a number n for ``dof1 ... dofn``), ``where`` the option table named in
messages (default ``compensation.<name>``) and the options of the compensator's key table (``MCS_KEYS``, ...).

The code: one module per compensator (:mod:`~marths.control.adaptive_mcs`, :mod:`~marths.control.adaptive_inverse`,
:mod:`~marths.control.adaptive_ats`, :mod:`~marths.control.adaptive_self_tuning`), their shared options and base
class in :mod:`~marths.control.adaptive_base`, the force corrections in :mod:`~marths.control.force_correction` and
:mod:`~marths.control.kalman_force`; this module keeps the registration and re-exports every name of those modules.
"""

from __future__ import annotations

from .delay_options import _where
# the names of the split modules, importable from here as before
from .adaptive_base import (INF, _Adaptive, _check_dt, _in, _is_number, _per_dof, _per_dof_limits,  # noqa: F401
                            _range_text, _signals, dof_key, limits_key)
from .adaptive_ats import ATS_KEYS, AdaptiveTimeSeries
from .adaptive_inverse import AI_KEYS, AdaptiveInverse
from .adaptive_mcs import MCS_KEYS, MCS
from .adaptive_self_tuning import STFF_KEYS, SelfTuningFeedforward, _theta0  # noqa: F401
from .force_correction import ForceCorrection, correct_force  # noqa: F401
from .kalman_force import KalmanForceEstimator  # noqa: F401


# ------------------------------------------------------------------------------------------------------ registry
def _factory(cls):
    def factory(options: dict, ctx):
        comp = cls(ctx.dt, ctx.setup.dofs, where=_where(ctx, cls.name), **dict(options or {}))
        return comp, comp.info()

    factory.__name__ = f"{cls.__name__.lower()}_factory"
    factory.__qualname__ = factory.__name__
    factory.__doc__ = f"Registry factory of :class:`{cls.__name__}` (options: the keys of its table)."
    return factory


mcs_factory = _factory(MCS)
adaptive_inverse_factory = _factory(AdaptiveInverse)
ats_factory = _factory(AdaptiveTimeSeries)
self_tuning_ff_factory = _factory(SelfTuningFeedforward)

#: name -> (factory, keys, one-line description) of the adaptive compensators
COMPENSATORS = {
    "mcs": (mcs_factory, MCS_KEYS, "minimal controller synthesis with a reference model (2.91)-(2.94), Lim et al."),
    "adaptive-inverse": (adaptive_inverse_factory, AI_KEYS,
                         "adaptive inverse compensation (2.95)-(2.96), Chen and Ricles, with an SSP tracking "
                         "indicator"),
    "ats": (ats_factory, ATS_KEYS, "adaptive time series (2.97)-(2.99), Chae et al.: least-squares inverse model"),
    "self-tuning-ff": (self_tuning_ff_factory, STFF_KEYS,
                       "self-tuning model-based feedforward (2.101)-(2.103), Chen et al., Routh projection"),
}


def register_all(register) -> None:
    """Register every adaptive compensator: ``register("compensator", name, factory, keys=KEYS, doc=doc)``."""
    for name, (factory, keys, doc) in COMPENSATORS.items():
        register("compensator", name, factory, keys=keys, doc=doc)
