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
"""

from __future__ import annotations

import ast
import math

import numpy as np
from numba import njit
from scipy import signal

from ..blocks import Signals
from ..keys import Key, check_options
from ..errors import ConfigError

METHODS = ("tustin", "zoh", "matched")
_RESERVED = ("none", "feedback")
_DT_RTOL = 1e-9          # a discrete system's dt must be the loop step to this relative tolerance
_ORIGIN = 1e-9           # |s| dt below which a pole or zero is at s = 0 (matched)
_MAX_EXPR = 2000         # characters of one expression
_ALLOWED = "system names, numbers, + - * / (by a number), parentheses and feedback(a, b)"


def _control():
    import control  # design time only

    return control


# --------------------------------------------------------------------------------------------------- run time

@njit(cache=True)
def _lti_step(A, B, C, D, x, xn, w, r, y, u):
    """w = [r; y]; u = C x + D w; x <- A x + B w."""
    n = r.shape[0]
    for j in range(n):
        w[j] = r[j]
        w[n + j] = y[j]
    ns = A.shape[0]
    nw = w.shape[0]
    for i in range(C.shape[0]):
        acc = 0.0
        for k in range(ns):
            acc += C[i, k] * x[k]
        for k in range(nw):
            acc += D[i, k] * w[k]
        u[i] = acc
    for i in range(ns):
        acc = 0.0
        for k in range(ns):
            acc += A[i, k] * x[k]
        for k in range(nw):
            acc += B[i, k] * w[k]
        xn[i] = acc
    for i in range(ns):
        x[i] = xn[i]


def named_lti(A, B, C, D, dt, dofs: Signals):
    """The python-control StateSpace with inputs r_<dof>, y_<dof> and outputs u_<dof>."""
    ct = _control()
    names = dofs.names
    return ct.ss(A, B, C, D, dt, inputs=[f"r_{d}" for d in names] + [f"y_{d}" for d in names],
                 outputs=[f"u_{d}" for d in names])


class LTICompensator:
    """A compensator that is one discrete state space from [r; y] to u: u = C x + D [r; y], x <- A x + B [r; y].

    ``system``: a discrete python-control system (or anything ``control.ss`` takes) with 2 n inputs [r; y] and n
    outputs u, n = len(dofs), dt > 0 the loop step. Build one from expressions with :func:`build_lti_compensator`.
    """

    name = "lti"

    def __init__(self, system, dofs: Signals, info: dict | None = None):
        ct = _control()
        sys = ct.ss(system)
        n = len(dofs)
        if sys.ninputs != 2 * n or sys.noutputs != n:
            raise ConfigError(f"LTI compensator: the system has {sys.ninputs} inputs and {sys.noutputs} outputs; "
                              f"{len(dofs)} DOFs need {2 * n} inputs [r; y] and {n} outputs")
        if sys.dt is None or sys.dt is True or not sys.dt > 0:
            raise ConfigError(f"LTI compensator: the system must be discrete with the loop step (dt = {sys.dt})")
        self.dofs = dofs
        self.dt = float(sys.dt)
        self.A = np.ascontiguousarray(sys.A, dtype=float).reshape(sys.nstates, sys.nstates)
        self.B = np.ascontiguousarray(sys.B, dtype=float).reshape(sys.nstates, 2 * n)
        self.C = np.ascontiguousarray(sys.C, dtype=float).reshape(n, sys.nstates)
        self.D = np.ascontiguousarray(sys.D, dtype=float).reshape(n, 2 * n)
        for m in (self.A, self.B, self.C, self.D):
            if not np.all(np.isfinite(m)):
                raise ConfigError("LTI compensator: the state-space matrices are not finite")
        self.x = np.zeros(sys.nstates)
        self._xn = np.zeros(sys.nstates)
        self._w = np.zeros(2 * n)
        self.info = dict(info or {})

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def reset(self) -> None:
        self.x[:] = 0.0

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
        _lti_step(self.A, self.B, self.C, self.D, self.x, self._xn, self._w, r, y, u)

    def lti(self):
        """The compensator as a python-control StateSpace (dt = loop step), inputs [r; y], outputs u."""
        return named_lti(self.A, self.B, self.C, self.D, self.dt, self.dofs)


# --------------------------------------------------------------------------------------------- discretization

def _ss_matrices(sys):
    ct = _control()
    s = ct.ss(sys)
    ns = s.nstates
    return (np.asarray(s.A, float).reshape(ns, ns), np.asarray(s.B, float).reshape(ns, s.ninputs),
            np.asarray(s.C, float).reshape(s.noutputs, ns), np.asarray(s.D, float).reshape(s.noutputs, s.ninputs))


def matched_pole_zero(sys, dt: float):
    """Matched pole-zero discretization of a continuous SISO system (the rule in the module docstring).

    Returns a discrete python-control TransferFunction. Raises ValueError for a MIMO system.
    """
    ct = _control()
    s = ct.ss(sys)
    if s.ninputs != 1 or s.noutputs != 1:
        raise ValueError(f"matched pole-zero works on SISO systems, this one is {s.noutputs}x{s.ninputs}")
    if s.nstates:
        s = ct.minreal(s, verbose=False)
    A, B, C, D = _ss_matrices(s)
    if s.nstates == 0:
        return ct.tf([float(D[0, 0])], [1.0], dt)
    p = np.linalg.eigvals(A)
    zs = np.atleast_1d(ct.zeros(s)) if s.nstates else np.zeros(0)
    zs = zs[np.isfinite(zs)]
    # gain K of G(s) = K prod(s - z) / prod(s - p), from G at a point away from every pole and zero
    scale = 1.0 + max(np.max(np.abs(p)), np.max(np.abs(zs)) if len(zs) else 0.0)
    s0 = scale * (1.3 + 1.7j)
    g0 = complex((C @ np.linalg.solve(s0 * np.eye(len(A)) - A, B) + D)[0, 0])
    K = (g0 * np.prod(s0 - p) / np.prod(s0 - zs)).real
    p_o, z_o = np.abs(p) * dt < _ORIGIN, np.abs(zs) * dt < _ORIGIN
    k = int(p_o.sum() - z_o.sum())
    L = K * np.prod(-zs[~z_o]) / np.prod(-p[~p_o])          # lim s^k G(s) as s -> 0
    pd, zd = np.exp(p * dt), np.exp(zs * dt)
    pd[p_o], zd[z_o] = 1.0, 1.0
    n_inf = max(len(p) - len(zs) - 1, 0)
    Ld = dt ** (-k) * np.prod(1.0 - zd[~z_o]) * 2.0**n_inf / np.prod(1.0 - pd[~p_o])
    Kd = (L / Ld).real
    num = Kd * np.real(np.poly(np.concatenate([zd, -np.ones(n_inf)])))
    den = np.real(np.poly(pd))
    return ct.tf(num, den, dt)


def discretize(sys, dt: float, method: str = "tustin"):
    """A continuous python-control system at the sample time ``dt``: a discrete StateSpace.

    tustin and zoh: :func:`scipy.signal.cont2discrete` ("bilinear" / "zoh") on the state-space realization;
    matched: :func:`matched_pole_zero` (SISO). Static systems keep their gain.
    """
    ct = _control()
    if method not in METHODS:
        raise ValueError(f"unknown discretization method '{method}' (one of {', '.join(METHODS)})")
    A, B, C, D = _ss_matrices(sys)
    if A.shape[0] == 0:
        return ct.ss(A, B, C, D, dt)
    if method == "matched":
        return ct.ss(matched_pole_zero(sys, dt))
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), dt, method="bilinear" if method == "tustin" else "zoh")
    return ct.ss(Ad, Bd, Cd, Dd, dt)


# ----------------------------------------------------------------------------------------------- expressions

def _node_text(node) -> str:
    if isinstance(node, ast.Attribute):
        return f"attribute access '.{node.attr}'"
    if isinstance(node, ast.Call):
        f = node.func
        return f"the call of '{f.id}'" if isinstance(f, ast.Name) else "a call"
    if isinstance(node, ast.Subscript):
        return "indexing"
    if isinstance(node, ast.BinOp):
        return f"the operator {type(node.op).__name__}"
    if isinstance(node, ast.UnaryOp):
        return f"the operator {type(node.op).__name__}"
    if isinstance(node, ast.Constant):
        return f"the constant {node.value!r}"
    return f"a {type(node).__name__} node"


def _walk(node, text: str, full: str) -> None:
    bad = None
    if isinstance(node, ast.BinOp):
        if isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div)):
            _walk(node.left, text, full)
            _walk(node.right, text, full)
            return
        bad = _node_text(node)
    elif isinstance(node, ast.UnaryOp):
        if isinstance(node.op, (ast.USub, ast.UAdd)):
            _walk(node.operand, text, full)
            return
        bad = _node_text(node)
    elif isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            if not math.isfinite(float(v)):
                raise ConfigError(f"{full} = '{text}': the number {v!r} is not finite")
            return
        bad = _node_text(node)
    elif isinstance(node, ast.Name):
        if node.id == "feedback":
            raise ConfigError(f"{full} = '{text}': feedback must be called, feedback(a, b)")
        if node.id == "none":
            raise ConfigError(f"{full} = '{text}': 'none' stands alone (no path), it is not a system")
        return
    elif isinstance(node, ast.Call):
        f = node.func
        if isinstance(f, ast.Name) and f.id == "feedback":
            if node.keywords or not 1 <= len(node.args) <= 2 or any(isinstance(a, ast.Starred) for a in node.args):
                raise ConfigError(f"{full} = '{text}': feedback takes one or two systems, feedback(a, b)")
            for a in node.args:
                _walk(a, text, full)
            return
        bad = _node_text(node)
    else:
        bad = _node_text(node)
    raise ConfigError(f"{full} = '{text}': {bad} is not allowed (only {_ALLOWED})")


def parse_expression(text: str, full: str):
    """The checked syntax tree of an expression, or None for "none"; ConfigError naming ``full`` otherwise."""
    if not isinstance(text, str):
        raise ConfigError(f"{full} = {text!r} must be a string expression")
    t = text.strip()
    if t == "none":
        return None
    if not t:
        raise ConfigError(f"{full} is empty (an expression, or 'none')")
    if len(t) > _MAX_EXPR or any(c in t for c in "\n\r\x00"):
        raise ConfigError(f"{full}: the expression must be one line of at most {_MAX_EXPR} characters")
    try:
        tree = ast.parse(t, mode="eval")
    except SyntaxError as exc:
        raise ConfigError(f"{full} = '{t}': not a valid expression ({exc.msg}, column {exc.offset})") from None
    except (ValueError, RecursionError, MemoryError):
        raise ConfigError(f"{full} = '{t}': not a valid expression") from None
    try:
        _walk(tree.body, t, full)
    except RecursionError:
        raise ConfigError(f"{full} = '{t}': the expression is nested too deeply") from None
    return tree.body


def expression_names(tree) -> set:
    """The system names an expression tree uses."""
    if tree is None:
        return set()
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)} - {"feedback"}


def _static(K, dt=None):
    ct = _control()
    K = np.atleast_2d(np.asarray(K, float))
    return ct.ss(np.zeros((0, 0)), np.zeros((0, K.shape[1])), np.zeros((K.shape[0], 0)), K, dt=dt)


def _size(v) -> int:
    return 0 if isinstance(v, float) else v.ninputs


def _diag(sys, n):
    ct = _control()
    return sys if sys.ninputs == n else ct.append(*([sys] * n))


def _as_sys(v, m):
    return _static(v * np.eye(m)) if isinstance(v, float) else v


def _pair(a, b):
    m = max(_size(a), _size(b))
    a, b = _as_sys(a, m), _as_sys(b, m)
    return _diag(a, m), _diag(b, m)


def _evaluate(tree, env: dict, full: str, text: str):
    """Value of a checked expression: a float (static scalar gain) or a square python-control StateSpace."""

    def ev(node):
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id not in env:
                known = ", ".join(sorted(env)) or "none defined"
                raise ConfigError(f"{full} = '{text}': '{node.id}' is not a system (systems: {known})")
            return env[node.id]
        if isinstance(node, ast.UnaryOp):
            v = ev(node.operand)
            return v if isinstance(node.op, ast.UAdd) else (-v if isinstance(v, float) else _mul(-1.0, v))
        if isinstance(node, ast.BinOp):
            a, b = ev(node.left), ev(node.right)
            if isinstance(node.op, ast.Div):
                if not isinstance(b, float):
                    raise ConfigError(f"{full} = '{text}': division by a system is not supported (use feedback)")
                if b == 0.0:
                    raise ConfigError(f"{full} = '{text}': division by zero")
                return _mul(a, 1.0 / b)
            if isinstance(node.op, ast.Mult):
                return _mul(a, b)
            if isinstance(node.op, ast.Sub):
                b = -b if isinstance(b, float) else _mul(-1.0, b)
            if isinstance(a, float) and isinstance(b, float):
                return a + b
            a, b = _pair(a, b)
            return a + b
        if isinstance(node, ast.Call):  # feedback, checked by the walker
            ct = _control()
            a = ev(node.args[0])
            b = ev(node.args[1]) if len(node.args) > 1 else 1.0
            if isinstance(a, float) and isinstance(b, float):
                if a * b == -1.0:
                    raise ConfigError(f"{full} = '{text}': feedback(a, b) with a b = -1 is an algebraic loop")
                return a / (1.0 + a * b)
            a, b = _pair(a, b)
            return ct.feedback(a, b, sign=-1)
        raise ConfigError(f"{full} = '{text}': {_node_text(node)} is not allowed (only {_ALLOWED})")

    def _mul(a, b):
        if isinstance(a, float) and isinstance(b, float):
            return a * b
        a, b = _pair(a, b)
        return a * b

    try:
        return ev(tree)
    except ConfigError:
        raise
    except Exception as exc:  # python-control refuses an interconnection (algebraic loop, ...)
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{full} = '{text}': {msg}") from None


# ----------------------------------------------------------------------------------------------- named systems

_FORMS = {"tf": ("num", "den"), "zpk": ("zeros", "poles", "gain"), "ss": ("A", "B", "C", "D")}


def _numbers(v, full):
    if not isinstance(v, (list, tuple)) or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                    for x in v):
        raise ConfigError(f"{full} must be a list of numbers")
    out = [float(x) for x in v]
    if not all(math.isfinite(x) for x in out):
        raise ConfigError(f"{full} must hold finite numbers")
    return out


def _roots(v, full):
    if not isinstance(v, (list, tuple)):
        raise ConfigError(f"{full} must be a list of numbers or [re, im] pairs")
    out = []
    for x in v:
        if isinstance(x, (list, tuple)):
            pair = _numbers(x, full)
            if len(pair) != 2:
                raise ConfigError(f"{full}: a complex root is a pair [re, im], got {list(x)}")
            out.append(pair)
        else:
            out.append(_numbers([x], full)[0])
    return out


def _matrix(v, full):
    if not isinstance(v, (list, tuple)) or not v or not all(isinstance(r, (list, tuple)) for r in v):
        raise ConfigError(f"{full} must be a matrix: a list of rows, each a list of numbers")
    rows = [_numbers(r, full) for r in v]
    if len({len(r) for r in rows}) != 1 or not rows[0]:
        raise ConfigError(f"{full} must be rectangular and non-empty")
    return rows


def check_systems(value, full: str) -> dict:
    """Validate the ``systems`` table (name -> table); returns it cleaned (floats, lists)."""
    if not isinstance(value, dict):
        raise ConfigError(f"{full} must be a table of named systems")
    out = {}
    for name, spec in value.items():
        where = f"{full}.{name}"
        if not isinstance(name, str) or not name.isidentifier() or name in _RESERVED or name.startswith("__"):
            raise ConfigError(f"{where}: a system name must be an identifier (letters, digits, _), not "
                              f"{', '.join(_RESERVED)}")
        if not isinstance(spec, dict):
            raise ConfigError(f"{where} must be a table (num/den, zeros/poles/gain or A/B/C/D, optional dt)")
        unknown = [k for k in spec if k not in ("dt",) + sum(_FORMS.values(), ())]
        if unknown:
            raise ConfigError(f"{where}: unknown key '{unknown[0]}' (allowed: num, den, zeros, poles, gain, A, B, "
                              "C, D, dt)")
        forms = [f for f, keys in _FORMS.items() if any(k in spec for k in keys)]
        if len(forms) != 1:
            raise ConfigError(f"{where}: give exactly one of num/den, zeros/poles/gain or A/B/C/D"
                              + (f" (got {' and '.join('/'.join(_FORMS[f]) for f in forms)})" if forms else ""))
        form = forms[0]
        clean = {}
        if "dt" in spec:
            dt = spec["dt"]
            if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt < 0:
                raise ConfigError(f"{where}.dt = {dt!r} must be a number >= 0 (0: continuous)")
            clean["dt"] = float(dt)
        if form == "tf":
            for k in ("num", "den"):
                if k not in spec:
                    raise ConfigError(f"{where}: '{k}' is missing (a transfer function needs num and den)")
            num = np.trim_zeros(np.array(_numbers(spec["num"], f"{where}.num")), "f")
            den = np.trim_zeros(np.array(_numbers(spec["den"], f"{where}.den")), "f")
            if len(den) == 0:
                raise ConfigError(f"{where}.den is zero")
            if len(num) > len(den):
                raise ConfigError(f"{where}: improper transfer function (num of degree {len(num) - 1} > den of "
                                  f"degree {len(den) - 1})")
            clean["num"] = num.tolist() or [0.0]
            clean["den"] = den.tolist()
        elif form == "zpk":
            for k in ("zeros", "poles", "gain"):
                if k not in spec:
                    raise ConfigError(f"{where}: '{k}' is missing (zeros, poles and gain are needed)")
            zeros = _roots(spec["zeros"], f"{where}.zeros")
            poles = _roots(spec["poles"], f"{where}.poles")
            gain = _numbers([spec["gain"]], f"{where}.gain")[0] if not isinstance(spec["gain"], list) else None
            if gain is None:
                raise ConfigError(f"{where}.gain must be a number")
            nz = sum(2 if isinstance(z, list) and z[1] != 0 else 1 for z in zeros)
            npl = sum(2 if isinstance(p, list) and p[1] != 0 else 1 for p in poles)
            if nz > npl:
                raise ConfigError(f"{where}: improper ({nz} zeros > {npl} poles)")
            clean.update(zeros=zeros, poles=poles, gain=gain)
        else:
            if "D" not in spec and not all(k in spec for k in "ABC"):
                raise ConfigError(f"{where}: a state space needs A, B and C (and D), or D alone (a static gain)")
            if any(k in spec for k in "ABC") and not all(k in spec for k in "ABC"):
                raise ConfigError(f"{where}: give A, B and C together")
            mats = {k: np.array(_matrix(spec[k], f"{where}.{k}")) for k in "ABCD" if k in spec}
            if "A" in mats:
                A, B, C = mats["A"], mats["B"], mats["C"]
                nx = A.shape[0]
                if A.shape != (nx, nx):
                    raise ConfigError(f"{where}.A must be square, got {A.shape[0]}x{A.shape[1]}")
                if B.shape[0] != nx or C.shape[1] != nx:
                    raise ConfigError(f"{where}: B must have {nx} rows and C {nx} columns (A is {nx}x{nx})")
                D = mats.get("D", np.zeros((C.shape[0], B.shape[1])))
                if D.shape != (C.shape[0], B.shape[1]):
                    raise ConfigError(f"{where}.D must be {C.shape[0]}x{B.shape[1]}, got {D.shape[0]}x{D.shape[1]}")
            for k, m in mats.items():
                clean[k] = m.tolist()
        out[name] = clean
    return out


def _expand_roots(roots):
    out = []
    for r in roots:
        if isinstance(r, list):
            out.extend([complex(r[0], r[1]), complex(r[0], -r[1])] if r[1] != 0 else [complex(r[0], 0.0)])
        else:
            out.append(complex(r, 0.0))
    return np.array(out, complex)


def _system(spec: dict, dt_loop: float, where: str):
    """The python-control StateSpace of one checked system table, with dt 0 (continuous) or the loop step."""
    ct = _control()
    dt = spec.get("dt", 0.0)
    if dt > 0:
        if abs(dt - dt_loop) > _DT_RTOL * dt_loop:
            raise ConfigError(f"{where}.dt = {dt:g} s is not the loop step {dt_loop:g} s (discrete systems must "
                              "run at the loop step; give a continuous system to have it discretized)")
        dt = dt_loop
    else:
        dt = 0
    try:
        if "num" in spec:
            return ct.ss(ct.tf(spec["num"], spec["den"], dt))
        if "gain" in spec:
            z, p = _expand_roots(spec["zeros"]), _expand_roots(spec["poles"])
            num = spec["gain"] * np.real(np.poly(z)) if len(z) else np.array([spec["gain"]])
            den = np.real(np.poly(p)) if len(p) else np.array([1.0])
            return ct.ss(ct.tf(num, den, dt))
        D = np.array(spec["D"], float) if "D" in spec else None
        if "A" not in spec:
            return _static(D, dt)
        A, B, C = (np.array(spec[k], float) for k in "ABC")
        return ct.ss(A, B, C, D if D is not None else np.zeros((C.shape[0], B.shape[1])), dt)
    except Exception as exc:
        raise ConfigError(f"{where}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None


# ------------------------------------------------------------------------------------------------- assembly

def _mats(v, m):
    """(A, B, C, D) of an expression value as an m x m system (SISO values on the diagonal), or None."""
    if v is None:
        return None
    return _ss_matrices(_diag(_as_sys(v, m), m))


def _assemble(T, E, P, m):
    """u = T r + E (P r - y) from the (A, B, C, D) of T, E, P (m x m each, T or E may be None): (A, B, C, D)."""
    Z = np.zeros
    if E is None:
        P = None
    N = sum(x[0].shape[0] for x in (T, E, P) if x is not None)
    A = Z((N, N))
    B = Z((N, 2 * m))
    C = Z((m, N))
    D = Z((m, 2 * m))
    o = 0
    if T is not None:
        At, Bt, Ct, Dt = T
        k = At.shape[0]
        A[o:o + k, o:o + k] = At
        B[o:o + k, :m] = Bt
        C[:, o:o + k] = Ct
        D[:, :m] += Dt
        o += k
    if E is not None:
        Ae, Be, Ce, De = E
        Ap, Bp, Cp, Dp = P if P is not None else (Z((0, 0)), Z((0, m)), Z((m, 0)), np.eye(m))
        ke, kp = Ae.shape[0], Ap.shape[0]
        oe, op = o, o + ke
        A[oe:oe + ke, oe:oe + ke] = Ae
        A[oe:oe + ke, op:op + kp] = Be @ Cp
        A[op:op + kp, op:op + kp] = Ap
        B[oe:oe + ke, :m] = Be @ Dp
        B[oe:oe + ke, m:] = -Be
        B[op:op + kp, :m] = Bp
        C[:, oe:oe + ke] = Ce
        C[:, op:op + kp] = De @ Cp
        D[:, :m] += De @ Dp
        D[:, m:] = -De
    return A, B, C, D


def _stack_dofs(blocks):
    """One n x 2n system from n SISO-DOF systems (A_i, B_i, C_i, D_i), each 1 x 2 (inputs r_i, y_i)."""
    n = len(blocks)
    N = sum(b[0].shape[0] for b in blocks)
    A, B, C, D = np.zeros((N, N)), np.zeros((N, 2 * n)), np.zeros((n, N)), np.zeros((n, 2 * n))
    o = 0
    for i, (Ai, Bi, Ci, Di) in enumerate(blocks):
        k = Ai.shape[0]
        A[o:o + k, o:o + k] = Ai
        B[o:o + k, i] = Bi[:, 0]
        B[o:o + k, n + i] = Bi[:, 1]
        C[i, o:o + k] = Ci[0]
        D[i, i] = Di[0, 0]
        D[i, n + i] = Di[0, 1]
        o += k
    return A, B, C, D


def _reduce(A, B, C, D, dt, minreal: bool):
    ct = _control()
    sys = ct.ss(A, B, C, D, dt)
    if minreal and sys.nstates:
        sys = ct.minreal(sys, verbose=False)
    return _ss_matrices(sys)


def _dc_gains(sys):
    """DC gain of every channel of a discrete system (+-inf at an integrator): (n_out, n_in) array."""
    ct = _control()
    out = np.zeros((sys.noutputs, sys.ninputs))
    for i in range(sys.noutputs):
        for j in range(sys.ninputs):
            s = sys[i, j]
            if s.nstates:
                s = ct.minreal(s, verbose=False)
            A, B, C, D = _ss_matrices(s)
            if A.shape[0] and np.min(np.abs(np.linalg.eigvals(A) - 1.0)) < 1e-9:
                near = complex((C @ np.linalg.solve((1 + 1e-6) * np.eye(len(A)) - A, B) + D)[0, 0]).real
                out[i, j] = math.copysign(math.inf, near) if near != 0 else 0.0
            elif A.shape[0]:
                out[i, j] = float((C @ np.linalg.solve(np.eye(len(A)) - A, B) + D)[0, 0])
            else:
                out[i, j] = float(D[0, 0])
    return out


def build_lti_compensator(dofs: Signals, dt: float, systems: dict, target: str = "none", error: str = "none",
                          prefilter: str = "1", method: str = "tustin", per_dof: dict | None = None,
                          minreal: bool = True, where: str = "compensation.lti") -> LTICompensator:
    """The compensator u = T r + E (P r - y) of the expressions ``target`` (T), ``error`` (E), ``prefilter`` (P).

    ``systems`` and ``per_dof`` as in :data:`LTI_COMPENSATOR_KEYS`; ``where`` names the option table in messages.
    Returns an :class:`LTICompensator` whose ``info`` describes it (see :func:`lti_compensator_factory`).
    """
    ct = _control()
    dt = float(dt)
    if not dt > 0:
        raise ConfigError(f"{where}: the loop step must be > 0 (got {dt})")
    if method not in METHODS:
        raise ConfigError(f"{where}.method = '{method}' is not allowed (one of {', '.join(METHODS)})")
    n = len(dofs)
    systems = check_systems(systems or {}, f"{where}.systems")
    per_dof = _check_per_dof(per_dof or {}, f"{where}.per_dof")
    for d in per_dof:
        if d not in dofs.names:
            raise ConfigError(f"{where}.per_dof.{d}: no DOF named '{d}' (the setup's DOFs: {', '.join(dofs.names)})")
    top = {"target": target, "error": error, "prefilter": prefilter}
    # expressions of every DOF, with the key that gave each
    exprs = []
    for d in dofs.names:
        own = per_dof.get(d, {})
        e = {}
        for k in ("target", "error", "prefilter"):
            full = f"{where}.per_dof.{d}.{k}" if k in own else f"{where}.{k}"
            text = own.get(k, top[k]).strip()
            e[k] = (text, full, parse_expression(text, full))
        if e["target"][2] is None and e["error"][2] is None:
            raise ConfigError(f"{where}: target and error are both 'none' for DOF {d} (u = 0); give at least one")
        if e["error"][2] is None and e["prefilter"][0] != "1":
            raise ConfigError(f"{e['prefilter'][1]} = '{e['prefilter'][0]}' acts inside the error, but error = 'none'")
        exprs.append(e)
    used = set().union(*(expression_names(x[2]) for e in exprs for x in e.values()))
    env = {}
    for name in sorted(used & set(systems)):
        env[name] = _system(systems[name], dt, f"{where}.systems.{name}")
    for name, sys in env.items():
        if sys.ninputs != sys.noutputs or sys.ninputs not in (1, n):
            raise ConfigError(f"{where}.systems.{name} is {sys.noutputs}x{sys.ninputs}; a system must be SISO or "
                              f"{n}x{n} (the setup's {n} DOFs: {', '.join(dofs.names)})")
    mimo = sorted(k for k, s in env.items() if s.ninputs > 1)
    if mimo and per_dof:
        raise ConfigError(f"{where}.per_dof: per-DOF expressions need SISO systems, but '{mimo[0]}' is {n}x{n}")
    discrete = any(s.dt not in (0, None) for s in env.values())
    if method == "matched" and mimo:
        raise ConfigError(f"{where}.method = 'matched' works on SISO systems only; {where}.systems.{mimo[0]} is "
                          f"{n}x{n} (use tustin or zoh)")
    if discrete:  # each continuous system alone, then the expressions in discrete time
        for name, sys in list(env.items()):
            if sys.dt in (0, None) and sys.nstates:
                try:
                    env[name] = discretize(sys, dt, method)
                except (ValueError, np.linalg.LinAlgError) as exc:
                    raise ConfigError(f"{where}.systems.{name}: cannot be discretized by {method} at dt = {dt:g} s "
                                      f"({exc})") from None
            elif sys.nstates == 0:
                env[name] = _static(sys.D, None)

    def evaluate(e):
        return {k: (None if tree is None else _evaluate(tree, env, full, text))
                for k, (text, full, tree) in e.items()}

    def to_discrete(A, B, C, D):
        """A continuous compensator (or one already discrete) at the loop step."""
        if discrete or A.shape[0] == 0:
            return A, B, C, D
        if method != "matched":
            return _ss_matrices(discretize(ct.ss(A, B, C, D), dt, method))
        paths = [_ss_matrices(discretize(ct.ss(A, B[:, [j]], C, D[:, [j]]), dt, "matched"))
                 for j in range(B.shape[1])]
        # stack the SISO paths r -> u and y -> u side by side (one output)
        N = sum(p[0].shape[0] for p in paths)
        Ad, Bd, Cd, Dd = np.zeros((N, N)), np.zeros((N, len(paths))), np.zeros((1, N)), np.zeros((1, len(paths)))
        o = 0
        for j, (Aj, Bj, Cj, Dj) in enumerate(paths):
            k = Aj.shape[0]
            Ad[o:o + k, o:o + k], Bd[o:o + k, j], Cd[:, o:o + k], Dd[0, j] = Aj, Bj[:, 0], Cj, Dj[0, 0]
            o += k
        return Ad, Bd, Cd, Dd

    def discrete_compensator(W, what):
        try:
            return _reduce(*to_discrete(*W), dt, minreal)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise ConfigError(f"{where}: the compensator of {what} cannot be discretized by {method} at dt = "
                              f"{dt:g} s ({exc})") from None

    if mimo:
        v = evaluate(exprs[0])
        W = _assemble(_mats(v["target"], n), _mats(v["error"], n), _mats(v["prefilter"], n), n)
        A, B, C, D = discrete_compensator(W, "all DOFs")
    else:
        cache = {}
        blocks = []
        for d, e in zip(dofs.names, exprs):
            sig = tuple(x[0] for x in e.values())
            if sig not in cache:
                v = evaluate(e)
                for k, val in v.items():
                    if val is not None and _size(val) > 1:
                        raise ConfigError(f"{e[k][1]} = '{e[k][0]}' is MIMO; per-DOF expressions must be SISO")
                W = _assemble(_mats(v["target"], 1), _mats(v["error"], 1), _mats(v["prefilter"], 1), 1)
                cache[sig] = discrete_compensator(W, f"DOF {d}")
            blocks.append(cache[sig])
        A, B, C, D = _stack_dofs(blocks)
    for m in (A, B, C, D):
        if not np.all(np.isfinite(m)):
            raise ConfigError(f"{where}: the discretized compensator is not finite (check the systems)")
    sys = named_lti(A, B, C, D, dt, dofs)
    dc = _dc_gains(sys)
    eig = np.linalg.eigvals(A) if A.shape[0] else np.zeros(0)
    info = {
        "compensator": "lti", "method": method, "dt": dt, "order": int(A.shape[0]), "minreal": bool(minreal),
        "discretized": "per system" if discrete else "whole compensator",
        "mimo": bool(mimo),
        "expressions": {d: {k: x[0] for k, x in e.items()} for d, e in zip(dofs.names, exprs)},
        "systems": {k: ("discrete" if systems[k].get("dt", 0.0) > 0 else "continuous") for k in sorted(used)},
        "dc_gain_r": dc[:, :n].tolist(), "dc_gain_y": dc[:, n:].tolist(),
        "spectral_radius": float(np.max(np.abs(eig))) if len(eig) else 0.0,
    }
    return LTICompensator(sys, dofs, info)


# ------------------------------------------------------------------------------------------- option table

def _check_expression(value, full):
    parse_expression(value, full)
    return value.strip()


def _check_per_dof(value, full):
    if not isinstance(value, dict):
        raise ConfigError(f"{full} must be a table: DOF name -> table with target / error / prefilter")
    out = {}
    for dof, table in value.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{full}.{dof} must be a table with target, error and/or prefilter")
        clean = {}
        for k, v in table.items():
            if k not in ("target", "error", "prefilter"):
                raise ConfigError(f"unknown key '{full}.{dof}.{k}' (allowed: target, error, prefilter)")
            clean[k] = _check_expression(v, f"{full}.{dof}.{k}")
        out[str(dof)] = clean
    return out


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
