"""The expressions of :mod:`marths.control.lti`: parsing by a restricted :mod:`ast` walker, and evaluation.

An expression is over named systems: ``+`` (parallel), ``*`` (series, as a matrix product: in ``a * b`` the right
factor acts first), unary and binary ``-``, numbers (static gains), ``/ number``, parentheses and ``feedback(a, b)``
(negative feedback of python-control, ``b`` defaults to 1); ``"none"`` is no path. Nothing is evaluated but those
operations.
"""

from __future__ import annotations

import ast
import math

import numpy as np

from ..errors import ConfigError
from .lti_compensator import _control

_MAX_EXPR = 2000         # characters of one expression
_ALLOWED = "system names, numbers, + - * / (by a number), parentheses and feedback(a, b)"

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


# ---------------------------------------------------------------------- validators of the option table (expressions)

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

