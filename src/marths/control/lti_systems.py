"""The named systems of :mod:`marths.control.lti`: the ``systems`` table checked, and each made a python-control system.

A named system is a table with ``num``/``den`` (highest power first), or ``zeros``/``poles``/``gain`` (a complex
pair as ``[re, im]``, its conjugate implied), or ``A``/``B``/``C``/``D`` (``D`` alone: a static gain matrix), and an
optional ``dt``: absent or 0 continuous, else discrete with the loop step (another step is refused).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from .lti_compensator import _control
from .lti_expressions import _static

_RESERVED = ("none", "feedback")
_DT_RTOL = 1e-9          # a discrete system's dt must be the loop step to this relative tolerance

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

