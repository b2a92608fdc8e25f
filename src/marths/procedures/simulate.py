"""Run a numerical model alone under a ground motion: the reference response a hybrid test is compared against.

``simulate(model, "kr-alpha", ag, dt)`` integrates the model with no experimental substructure (f_if = 0): give it
the whole reference structure (e.g. ``partition(...).reference`` or ``sdof_chapter7(reference=True)``). With a
:class:`~marths.substructure.models.Partition` it runs the numerical part coupled to the ideal linear experimental
part, f_if = K^E u_if measured at the displacement the scheme sends -- an ideal-platform hybrid simulation.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import ConfigError
from ..substructure.models import Partition, StructuralModel
from ..substructure.integrators import make_integrator

__all__ = ["simulate"]


def model_ground(model) -> int:
    return int((model if isinstance(model, StructuralModel) else model.numerical).n_ground)


def simulate(model, integrator: str, ag, dt: float, *, bound: float = 1e6, record: bool = True, progress=None,
             **params) -> dict:
    """Integrate ``model`` under the ground acceleration ``ag`` (mm/s^2, one sample per step ``dt``).

    Parameters
    ----------
    model : StructuralModel (f_if = 0) or Partition (numerical part + linear experimental part: K^E u, and C^E v +
        M^E a when the partition has them, with the scheme's velocity and acceleration)
    integrator : scheme name (see :data:`marths.substructure.schemes.INTEGRATORS`)
    ag : (n,) or (n, components) ground acceleration at t_k = k dt, mm/s^2 (the model's iota has one column per
        component); schemes that use the load within or at the end of a step get it from the next sample
    dt : step, s
    bound : |u| above this (mm) counts as unstable and stops the run
    record : keep the displacement and velocity histories
    progress : callable(k, n), called every 1000 steps and at the end
    **params : the scheme's parameters (with a Partition, ``k_exp`` defaults to its K^E)

    Returns
    -------
    dict with ``peak_displacement`` (n_dof,), ``peak_interface_force`` (n_if,), ``step_us_median``, ``stable``,
    ``steps`` (taken), ``t`` (n+1,), ``u`` and ``v`` ((n+1, n_dof) from t = 0, the displacement the scheme sends
    and its velocity), ``integrator``, ``describe``, ``dt``.
    """
    part = None
    if isinstance(model, Partition):
        part = model
        model = part.numerical
        params.setdefault("k_exp", part.k_exp)
    if not isinstance(model, StructuralModel):
        raise ConfigError(f"simulate: model must be a StructuralModel or a Partition, got {type(model).__name__}")
    ag = np.ascontiguousarray(ag, dtype=float)
    if ag.ndim == 2 and ag.shape[1] == 1:
        ag = ag[:, 0]
    if ag.ndim not in (1, 2) or (ag.ndim == 2 and ag.shape[1] != model_ground(model)):
        raise ConfigError(f"simulate: the ground motion has shape {ag.shape}, the model takes "
                          f"{model_ground(model)} component(s)")
    if not np.all(np.isfinite(ag)):
        raise ConfigError("simulate: the ground acceleration has non-finite samples")
    integ = make_integrator(integrator, model, dt, **params)
    n, nd, idx = ag.shape[0], model.n_dof, model.interface_dofs
    f = np.zeros(idx.size)
    peak_f = np.zeros(idx.size)
    U = np.zeros((n + 1, nd)) if record else None
    V = np.zeros((n + 1, nd)) if record else None
    peak_u = np.zeros(nd)
    step_ns = np.zeros(n, dtype=np.int64)
    clock = time.perf_counter_ns
    integ.reset()
    stable, k = True, 0
    has_cm = part is not None and bool(np.any(part.c_exp) or np.any(part.m_exp))
    for k in range(n):
        if part is not None:
            np.dot(part.k_exp, integ.u[idx], out=f)
            if has_cm:  # the experimental part's damping and mass: K^E u + C^E v + M^E a (7.15)
                f += part.c_exp @ integ.v[idx] + part.m_exp @ integ.a[idx]
            np.maximum(peak_f, np.abs(f), out=peak_f)
        t0 = clock()
        integ.step_ground(ag[k], f, ag[k + 1] if k + 1 < n else ag[k])
        step_ns[k] = clock() - t0
        u = integ.u
        if U is not None and V is not None:   # record
            U[k + 1] = u
            V[k + 1] = integ.v
        np.maximum(peak_u, np.abs(u), out=peak_u)
        if not (np.all(np.isfinite(u)) and peak_u.max() <= bound):
            stable = False
            break
        if progress is not None and k % 1000 == 0:
            progress(k, n)
    else:
        k = n
    if progress is not None:
        progress(k, n)
    steps = k + 1 if not stable else n
    out = {
        "integrator": integ.name,
        "describe": integ.describe,
        "dt": float(dt),
        "steps": int(steps),
        "stable": bool(stable),
        "peak_displacement": peak_u,
        "peak_interface_force": peak_f,
        "step_us_median": float(np.median(step_ns[:steps]) / 1000.0) if steps else float("nan"),
        "t": float(dt) * np.arange(n + 1),
    }
    if record:
        out["u"] = U
        out["v"] = V
    return out


def write_simulation(path, res: dict, ag, cfg: dict, info: dict | None = None):
    """Write a simulation as a run record (kind ``run``, ``info.procedure = "simulate"``): the ground acceleration
    and the displacement (and velocity) of every DOF at t_k, k = 0 .. n-1, with names and units."""
    from ..blocks import Signals
    from ..loop.hybrid import Channel
    from ..store import write_run

    ag = np.asarray(ag, float)
    ag = ag[:, None] if ag.ndim == 1 else ag
    n = int(res.get("steps", ag.shape[0]))
    n = min(n, ag.shape[0])
    units = cfg["record"]["units"]
    length = units.split("/")[0] if units != "g" else "mm"
    data = {"time": float(res["dt"]) * np.arange(n), "ground_accel": ag[:n]}
    channels = {"ground_accel": Channel(Signals(tuple(f"ag_{c}" for c in "xyz"[:ag.shape[1]]), units),
                                        "ground acceleration at t_k")}
    u = np.asarray(res["u"])
    nd = u.shape[1]
    data["displacement"] = u[:n]
    channels["displacement"] = Channel(Signals(tuple(f"u{i + 1}" for i in range(nd)), length),
                                       "displacement of every DOF at t_k (what the scheme sends)")
    if res.get("v") is not None:
        data["velocity"] = np.asarray(res["v"])[:n]
        channels["velocity"] = Channel(Signals(tuple(f"v{i + 1}" for i in range(nd)), f"{length}/s"),
                                       "velocity of every DOF at t_k")
    meta = {"procedure": "simulate", "steps": n, "aborted": not res["stable"],
            "abort_reason": "" if res["stable"] else "the integration became unstable",
            "integrator": res["integrator"], "timing": {"step_us_median": res["step_us_median"]}, **(info or {})}
    metrics = {"peak_displacement": np.asarray(res["peak_displacement"]).tolist()}
    return write_run(path, data, cfg, metrics, meta, channels)
