"""Robust MIMO feedback beside the LQG of thesis 6.4: H-infinity mixed sensitivity, robustness figures, perturbed plants.

The feedback here is designed from the same plant model as the LQG regulator of :func:`marths.control.design.design_lqg`
(the setup's plant J^+ G_q(z) J, eq. 5.75) and has the same interface: a strictly proper discrete system (A, B, C) with
input the tracking error e = y - r in the setup's DOFs and output the feedback command u_fb, so that
:class:`marths.control.compensators.FeedforwardFeedback` runs it unchanged (u = u_ff + u_fb).

Sign convention (identical to the LQG's): the loop is u = K(z) (y - r), y = G(z) u, so the output sensitivity is
S = (I - G K)^-1 and the complementary sensitivity T = I - S = -G K (I - G K)^-1. A controller K_std of the textbook
negative-feedback loop u = K_std (r - y) is K = -K_std here, and S = (I + G K_std)^-1.

* :func:`hinf_mixed_sensitivity` -- the H-infinity mixed-sensitivity design min || [W1 S; W2 K S; W3 T] ||_inf with
  python-control's ``augw`` + ``hinfsyn`` (SLICOT SB10AD), on the Tustin (bilinear) continuous equivalent of the
  discrete plant, the controller mapped back by Tustin at the loop's dt (exact: the bilinear map takes the unit circle
  onto the imaginary axis, so the discrete loop has the same H-infinity norm as the designed one, with the weights
  seen at the warped frequency w = (2/dt) tan(pi f dt)).
* :func:`compare_robustness` -- nominal and perturbed closed-loop stability, peak |S| and |T| and the disk margin of
  any set of controllers in this convention.
* :func:`perturb_plant` -- the uncertainty model: per-actuator gain, extra transport delay, scaled poles.
* :func:`hinf_feedback_compensator` -- the feedforward of Section 6.3 plus the H-infinity feedback, ready to run.

Design time only (python-control, slycot, scipy); the loop never imports this module.

The code: :mod:`~marths.control.robust_weights` (the Tustin map, the weights, the DOF scaling),
:mod:`~marths.control.robust_hinf` (the synthesis), :mod:`~marths.control.robust_analysis` (loop evaluation and the
robustness figures), :mod:`~marths.control.robust_perturbed` (the uncertainty model); this module keeps the
compensator and its registry factory and re-exports every name of those modules.
"""

from __future__ import annotations

import numpy as np

from ..keys import Key, check_options
from ..errors import ConfigError, DesignError
from ..lti import StateSpace
# the names of the split modules, importable from here as before
from .robust_analysis import (_N_GRID, _as_abcd, _disk, _freqresp, _sigma_max, compare_robustness,  # noqa: F401
                              default_grid, loop_eigenvalues, sensitivities)
from .robust_hinf import HinfDesign, _synthesize, _weighted_norm, hinf_mixed_sensitivity  # noqa: F401
from .robust_perturbed import PerturbedPlant, perturb_plant, scale_poles  # noqa: F401
from .robust_weights import (MixedSensitivityWeights, _per_dof, bilinear_c2d, bilinear_d2c,  # noqa: F401
                             output_scales, warped_frequency)


# ------------------------------------------------------------------------------------------------ the compensator
def hinf_feedback_compensator(ff_coef, plant: StateSpace, dt: float, dofs=None, *, keep=None,
                              return_design: bool = False, **weights):
    """The feedforward of Section 6.3 plus the H-infinity feedback: a ready-to-run
    :class:`~marths.control.compensators.FeedforwardFeedback` (u = u_ff + u_fb, u_fb = K(z) (y - r)).

    ``ff_coef`` (n, n, 4) is the feedforward's polynomial (:func:`marths.control.design.design_feedforward`'s
    ``coef``), ``plant`` the discrete design plant in the setup's DOFs at ``dt``, ``dofs`` the setup's DOFs.
    ``keep`` (default: the DOFs whose row or column of ``ff_coef`` is not all zero, i.e. not condensed by the
    feedforward) and ``weights`` (the keywords of :func:`hinf_mixed_sensitivity`) go to the design. With
    ``return_design`` the result is (compensator, :class:`HinfDesign`).
    """
    from .compensators import FeedforwardFeedback

    if abs(float(plant.dt) - float(dt)) > 1e-12 * float(dt):
        raise DesignError(f"the plant is sampled at {plant.dt:g} s, the loop at {dt:g} s")
    coef = np.asarray(ff_coef, float)
    if keep is None:
        active = np.any(coef != 0, axis=(1, 2)) | np.any(coef != 0, axis=(0, 2))
        keep = [i for i in range(coef.shape[0]) if active[i]] or None
    design = hinf_mixed_sensitivity(plant, keep, dofs=dofs, **weights)
    c = design.controller
    comp = FeedforwardFeedback(coef, dt, c.A, c.B, c.C, dofs=dofs)
    return (comp, design) if return_design else comp


HINF_KEYS = {
    "w1_crossover_hz": Key("float", 5.0, "performance weight W1 on S: its crossover, Hz (|S| below 1 under it)", 0.0,
                           1e4, lo_open=True),
    "w1_dc_gain": Key("float", 1e3, "W1 at DC (1 / the steady-state |S| allowed)", 1.0, 1e9),
    "w1_peak": Key("float", 2.0, "largest |S| W1 allows at high frequency", 1.0, 100.0),
    "w2": Key("float", 0.05, "control-effort weight W2 on K S (constant)", 0.0, 1e6, lo_open=True),
    "w3_crossover_hz": Key("float", 40.0, "robustness weight W3 on T: its crossover, Hz", 0.0, 1e4, lo_open=True),
    "max_order": Key("int", 30, "the controller is reduced (balanced truncation) above this order", 1, 1000),
}


def ff_hinf_factory(options: dict, ctx):
    """Registry factory ``ff+hinf``: the feedforward of the plant model (as ``ff``) plus the H-infinity
    mixed-sensitivity feedback designed on the same model in the setup's DOFs."""
    from ..plant.design_model import design_model
    from . import design as _design
    from .model_based import model_based_compensator

    opts = check_options(HINF_KEYS, dict(options or {}), "compensation.ff+hinf")
    ff, info = model_based_compensator("ff", ctx, design_model)
    plant = getattr(ctx, "design_plant", None)
    if plant is None:
        cmd_map = getattr(ctx.setup, "command_map", None)
        plant = _design.setup_plant(ctx.setup, design_model(ctx.plant), ctx.dt, None if cmd_map is None else cmd_map[0])
    try:
        comp, d = hinf_feedback_compensator(ff.coef, plant, ctx.dt, ctx.setup.dofs, return_design=True, **opts)
    except DesignError as exc:
        raise ConfigError(f"compensation.ff+hinf: {exc}") from None
    comp.name = "ff+hinf"
    info.update({"mode": "ff+hinf", "hinf_gamma": d.gamma, "hinf_order": d.controller.n_states,
                 "hinf_spectral_radius": d.spectral_radius,
                 "lqg_A": d.controller.A, "lqg_B": d.controller.B, "lqg_C": d.controller.C})
    return comp, info
