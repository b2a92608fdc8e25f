"""The assembly of :mod:`marths.control.lti`: u = T r + E (P r - y) realized as one discrete state space.

:func:`build_lti_compensator` parses the expressions of every DOF, makes the named systems, discretizes (the whole
compensator when every system is continuous, each continuous system alone when any is discrete), assembles T, E and
P into one realization from [r; y] to u, reduces it (``minreal``) and returns the :class:`LTICompensator`.
"""

from __future__ import annotations

import math

import numpy as np

from ..blocks import Signals
from ..errors import ConfigError
from .lti_compensator import LTICompensator, _control, named_lti
from .lti_discretize import METHODS, _ss_matrices, discretize
from .lti_expressions import (_as_sys, _check_per_dof, _diag, _evaluate, _size, _static, expression_names,
                              parse_expression)
from .lti_systems import _system, check_systems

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



def _dof_expressions(dofs: Signals, per_dof: dict, top: dict, where: str) -> list:
    """The parsed expressions of every DOF: per DOF {key: (text, the option that gave it, tree)}."""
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
    return exprs


def _named_systems(systems: dict, used: set, dofs: Signals, dt: float, where: str) -> dict:
    """The python-control systems the expressions use, each SISO or n x n."""
    n = len(dofs)
    env = {}
    for name in sorted(used & set(systems)):
        env[name] = _system(systems[name], dt, f"{where}.systems.{name}")
    for name, sys in env.items():
        if sys.ninputs != sys.noutputs or sys.ninputs not in (1, n):
            raise ConfigError(f"{where}.systems.{name} is {sys.noutputs}x{sys.ninputs}; a system must be SISO or "
                              f"{n}x{n} (the setup's {n} DOFs: {', '.join(dofs.names)})")
    return env


def _discretize_each(env: dict, dt: float, method: str, where: str) -> None:
    """Each continuous system of ``env`` alone at the loop step, in place (some named system is discrete)."""
    for name, sys in list(env.items()):
        if sys.dt in (0, None) and sys.nstates:
            try:
                env[name] = discretize(sys, dt, method)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise ConfigError(f"{where}.systems.{name}: cannot be discretized by {method} at dt = {dt:g} s "
                                  f"({exc})") from None
        elif sys.nstates == 0:
            env[name] = _static(sys.D, None)


def _to_discrete(A, B, C, D, dt: float, method: str, discrete: bool):
    """A continuous compensator (or one already discrete) at the loop step."""
    ct = _control()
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


def _discrete_compensator(W, what: str, dt: float, method: str, discrete: bool, minreal: bool, where: str):
    """(A, B, C, D) of the compensator W at the loop step, reduced when ``minreal``."""
    try:
        return _reduce(*_to_discrete(*W, dt, method, discrete), dt, minreal)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ConfigError(f"{where}: the compensator of {what} cannot be discretized by {method} at dt = "
                          f"{dt:g} s ({exc})") from None


def _evaluate_all(e: dict, env: dict) -> dict:
    """The values of one DOF's expressions (None for 'none')."""
    return {k: (None if tree is None else _evaluate(tree, env, full, text)) for k, (text, full, tree) in e.items()}


def _realize(exprs: list, env: dict, dofs: Signals, mimo: list, discretized):
    """(A, B, C, D) of the whole compensator: one MIMO realization, or the DOFs' SISO ones stacked.

    ``discretized(W, what)`` is the compensator W at the loop step (:func:`_discrete_compensator`).
    """
    n = len(dofs)
    if mimo:
        v = _evaluate_all(exprs[0], env)
        W = _assemble(_mats(v["target"], n), _mats(v["error"], n), _mats(v["prefilter"], n), n)
        return discretized(W, "all DOFs")
    cache = {}
    blocks = []
    for d, e in zip(dofs.names, exprs):
        sig = tuple(x[0] for x in e.values())
        if sig not in cache:
            v = _evaluate_all(e, env)
            for k, val in v.items():
                if val is not None and _size(val) > 1:
                    raise ConfigError(f"{e[k][1]} = '{e[k][0]}' is MIMO; per-DOF expressions must be SISO")
            W = _assemble(_mats(v["target"], 1), _mats(v["error"], 1), _mats(v["prefilter"], 1), 1)
            cache[sig] = discretized(W, f"DOF {d}")
        blocks.append(cache[sig])
    return _stack_dofs(blocks)


def _compensator_info(sys, A, dofs: Signals, dt: float, method: str, minreal: bool, discrete: bool, mimo: list,
                      exprs: list, systems: dict, used: set) -> dict:
    """What :attr:`LTICompensator.info` says of the compensator (see :func:`lti_compensator_factory`)."""
    n = len(dofs)
    dc = _dc_gains(sys)
    eig = np.linalg.eigvals(A) if A.shape[0] else np.zeros(0)
    return {
        "compensator": "lti", "method": method, "dt": dt, "order": int(A.shape[0]), "minreal": bool(minreal),
        "discretized": "per system" if discrete else "whole compensator",
        "mimo": bool(mimo),
        "expressions": {d: {k: x[0] for k, x in e.items()} for d, e in zip(dofs.names, exprs)},
        "systems": {k: ("discrete" if systems[k].get("dt", 0.0) > 0 else "continuous") for k in sorted(used)},
        "dc_gain_r": dc[:, :n].tolist(), "dc_gain_y": dc[:, n:].tolist(),
        "spectral_radius": float(np.max(np.abs(eig))) if len(eig) else 0.0,
    }


def build_lti_compensator(dofs: Signals, dt: float, systems: dict, target: str = "none", error: str = "none",
                          prefilter: str = "1", method: str = "tustin", per_dof: dict | None = None,
                          minreal: bool = True, where: str = "compensation.lti") -> LTICompensator:
    """The compensator u = T r + E (P r - y) of the expressions ``target`` (T), ``error`` (E), ``prefilter`` (P).

    ``systems`` and ``per_dof`` as in :data:`LTI_COMPENSATOR_KEYS`; ``where`` names the option table in messages.
    Returns an :class:`LTICompensator` whose ``info`` describes it (see :func:`lti_compensator_factory`).
    """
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
    exprs = _dof_expressions(dofs, per_dof, {"target": target, "error": error, "prefilter": prefilter}, where)
    used = set().union(*(expression_names(x[2]) for e in exprs for x in e.values()))
    env = _named_systems(systems, used, dofs, dt, where)
    mimo = sorted(k for k, s in env.items() if s.ninputs > 1)
    if mimo and per_dof:
        raise ConfigError(f"{where}.per_dof: per-DOF expressions need SISO systems, but '{mimo[0]}' is {n}x{n}")
    discrete = any(s.dt not in (0, None) for s in env.values())
    if method == "matched" and mimo:
        raise ConfigError(f"{where}.method = 'matched' works on SISO systems only; {where}.systems.{mimo[0]} is "
                          f"{n}x{n} (use tustin or zoh)")
    if discrete:  # each continuous system alone, then the expressions in discrete time
        _discretize_each(env, dt, method, where)

    def discretized(W, what):
        return _discrete_compensator(W, what, dt, method, discrete, minreal, where)

    A, B, C, D = _realize(exprs, env, dofs, mimo, discretized)
    for m in (A, B, C, D):
        if not np.all(np.isfinite(m)):
            raise ConfigError(f"{where}: the discretized compensator is not finite (check the systems)")
    sys = named_lti(A, B, C, D, dt, dofs)
    info = _compensator_info(sys, A, dofs, dt, method, minreal, discrete, mimo, exprs, systems, used)
    return LTICompensator(sys, dofs, info)
