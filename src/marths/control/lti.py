"""Any linear compensator u = T(z) r + E(z) (P(z) r - y), realized as one discrete state space.

T acts on the target (feedforward), E on the tracking error, P is a prefilter of the target inside the error. The
vRTHS benchmark's sample controller (a PI on the error between the phase-lead-compensated target and the
measurement, u = PI (G_lead r - y)) is ``error = "pi"``, ``prefilter = "lead"``; "PI plus phase lead on the target"
is ``error = "pi"``, ``target = "lead"``.

Each of T, E, P is an expression over named systems (``systems``): ``+`` (parallel), ``*`` (series, as a matrix
product: in ``a * b`` the right factor acts first), unary and binary ``-``, numbers (static gains), ``/ number``,
parentheses and ``feedback(a, b)`` (negative feedback of python-control, ``b`` defaults to 1); ``"none"`` is no path.
Expressions are parsed with a restricted :mod:`ast` walker: nothing is evaluated but those operations.

A named system is a table with ``num``/``den`` (highest power first), or ``zeros``/``poles``/``gain`` (a complex
pair as ``[re, im]``, its conjugate implied), or ``A``/``B``/``C``/``D`` (``D`` alone: a static gain matrix), and an
optional ``dt``: absent or 0 continuous, else discrete with the loop step (another step is refused).

Discretization at the loop step ``dt`` (``method``):

* ``tustin`` (bilinear, no prewarping) and ``zoh``: :func:`scipy.signal.cont2discrete` on a state-space realization;
* ``matched`` (matched pole-zero, SISO only): every pole and finite zero s maps to z = exp(s dt); of the zeros at
  infinity (relative degree r > 0) r - 1 map to z = -1 and one stays at infinity (a strictly proper system keeps
  one sample of delay). The gain matches the low-frequency asymptote: with k = (poles at s = 0) - (zeros at s = 0),
  lim_{z->1} ((z - 1)/dt)^k G_d(z) = lim_{s->0} s^k G(s): the DC gain when k = 0, the integrator (or
  differentiator) gain when DC is a pole (zero). python-control's ``sample_system(..., "matched")`` keeps every zero
  at infinity and matches the DC gain only, so it agrees with this rule for relative degree 0 or 1 without poles or
  zeros at s = 0.

When every named system is continuous, the continuous compensator is assembled first and discretized as a whole,
path by path (r -> u: T + E P, y -> u: -E): tustin and zoh realize the whole compensator at once (the same as
each path alone), matched works on each path. When any named system is discrete, each continuous system is
discretized alone and the expressions are combined in discrete time (the same for tustin, not for zoh or matched).

SISO expressions apply to every DOF independently (a diagonal compensator); ``per_dof`` gives a DOF its own
expressions (keys it leaves out come from the top level); a MIMO system must be n_dof x n_dof and makes the
compensator MIMO (SISO parts of its expressions act on each DOF). The result is one discrete state space with
inputs [r; y] (2 n_dof) and outputs u (n_dof), reduced by python-control's ``minreal`` (option), stepped at run
time by a compiled kernel that allocates nothing.

The code: :mod:`~marths.control.lti_expressions` (parsing and evaluating the expressions),
:mod:`~marths.control.lti_systems` (the named systems), :mod:`~marths.control.lti_discretize` (the discretization),
:mod:`~marths.control.lti_build` (the assembly, :func:`build_lti_compensator`), :mod:`~marths.control.lti_compensator`
(the run-time :class:`LTICompensator`); this module keeps the option table and the registry factory and re-exports
every name of those modules.
"""

from __future__ import annotations

from ..keys import Key, check_options
# the names of the split modules, importable from here as before
from .lti_build import (_assemble, _dc_gains, _mats, _reduce, _stack_dofs,  # noqa: F401
                        build_lti_compensator)
from .lti_compensator import LTICompensator, _control, _lti_step, named_lti  # noqa: F401
from .lti_discretize import METHODS, _ORIGIN, _ss_matrices, discretize, matched_pole_zero  # noqa: F401
from .lti_expressions import (_ALLOWED, _MAX_EXPR, _as_sys, _check_expression, _check_per_dof,  # noqa: F401
                              _diag, _evaluate, _node_text, _pair, _size, _static, _walk, expression_names,
                              parse_expression)
from .lti_systems import (_DT_RTOL, _FORMS, _RESERVED, _expand_roots, _matrix, _numbers, _roots,  # noqa: F401
                          _system, check_systems)


LTI_COMPENSATOR_KEYS = {
    "systems": Key("table", {}, "named systems: each a table with num/den (highest power first), zeros/poles/gain "
                   "([re, im] for a complex pair) or A/B/C/D (D alone: static gain); optional dt (0 or absent: "
                   "continuous, else discrete at the loop step)", validate=check_systems),
    "target": Key("str", "none", "T: expression on the target, u = T r + E (P r - y); systems, numbers, + - * "
                  "/number, (), feedback(a, b); 'none': no path", validate=_check_expression),
    "error": Key("str", "none", "E: expression on the error P r - y ('none': no feedback path)",
                 validate=_check_expression),
    "prefilter": Key("str", "1", "P: expression prefiltering the target inside the error",
                     validate=_check_expression),
    "method": Key("str", "tustin", "discretization of the continuous systems at the loop step (matched: matched "
                  "pole-zero, SISO)", choices=METHODS),
    "per_dof": Key("table", {}, "per-DOF expressions: DOF name -> table with target / error / prefilter (keys "
                   "left out come from the top level); SISO systems only", validate=_check_per_dof),
    "minreal": Key("bool", True, "reduce the discrete compensator to a minimal realization (python-control "
                   "minreal)"),
}


def _where(ctx) -> str:
    cfg = getattr(ctx, "config", None)
    if isinstance(cfg, dict):
        mode = cfg.get("compensation", {}).get("mode") if isinstance(cfg.get("compensation"), dict) else None
        if isinstance(mode, str) and mode:
            return f"compensation.{mode}"
    return "compensation.lti"


def lti_compensator_factory(options: dict, ctx):
    """Registry factory: the :class:`LTICompensator` of the option table (:data:`LTI_COMPENSATOR_KEYS`).

    ``ctx.dt`` is the loop step (s), ``ctx.setup.dofs`` the setup's DOFs. Returns (compensator, info): info holds
    the method, the order of the realization, the expressions of every DOF, the DC gains from r and from y
    (``dc_gain_r``, ``dc_gain_y``; +-inf at an integrator) and the spectral radius of A.
    """
    where = _where(ctx)
    opts = check_options(LTI_COMPENSATOR_KEYS, dict(options or {}), where)
    comp = build_lti_compensator(ctx.setup.dofs, ctx.dt, opts["systems"], opts["target"], opts["error"],
                                 opts["prefilter"], opts["method"], opts["per_dof"], opts["minreal"], where)
    return comp, dict(comp.info)
