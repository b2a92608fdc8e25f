"""Multi-rate substructure: a dense model at 250 Hz under a 1 kHz controller (issue 11, item 3).

Model: an n-story linear shear building (floor mass 0.005 kN s^2/mm, story stiffness 200 kN/mm, Rayleigh 5 %),
``storage="dense"`` (the integrator's matrices are full: every step is BLAS matvecs, ~n^2, that release the GIL),
KR-alpha at the model step ratio * dt, interface at the first floor with a linear spring specimen fed back
(f = k_e * target), El Centro at the controller rate; the default schedule (the model one step behind: the worker
has ``ratio`` controller periods for its step).

Printed:

* the model step alone (median, p90, max over ``--model-steps`` calls, in this process, BLAS at one thread);
* the controller loop, ``--steps`` steps paced to dt by busy-waiting on perf_counter (as ``HybridLoop(pace=True)``),
  each step doing a few us of other work (a 6x6 matvec, the compensator's share) and the substructure's step:
  its per-step compute time p50/p99/p99.9/max, the deadline misses, the controller's waits on the worker and the
  idle CPUs of the machine during the run -- without the model (the same wrapper around a 1-DOF model) and with
  it, for the process worker (pure busy-wait), the thread worker with a busy-wait that releases the GIL
  (time.sleep(0) at each turn) and the thread worker with a pure busy-wait (which starves it of the GIL);
* the worker's compute per model step and the waits.

On a shared host the figures depend on the other processes: the idle CPUs column says how much was left.

    python benchmarks/bench_multirate.py [--n 1200] [--ratio 4] [--dt 1e-3] [--steps 4000] [--worker all]
                                         [--repeat 1] [--json out.json]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform as _platform
import sys
import time

import numpy as np

from marths.blocks import Signals
from marths.records import load_record, prepare_record
from marths.substructure.hybrid import NumericalSubstructure
from marths.substructure.models import shear_building
from marths.substructure.multirate import MultiRateSubstructure

DOFS = Signals(("x",), "mm")
K_EXP = 20.0


def dense_building(n: int, model_dt: float, scheme: str = "kr-alpha") -> NumericalSubstructure:
    model = shear_building(n, m=0.005, k=200.0, zeta=0.05)
    return NumericalSubstructure(model, scheme, model_dt, dofs=DOFS, storage="dense", k_exp=K_EXP)


def model_step_us(sub, steps: int = 200) -> np.ndarray:
    """Wall time of ``steps`` calls of the substructure's step (us), after a warm-up."""
    f, ag = np.zeros(1), np.array([1000.0])
    sub.reset()
    for _ in range(10):
        sub.step(ag, ag, f)
    out = np.empty(steps)
    clock = time.perf_counter_ns
    for i in range(steps):
        t0 = clock()
        sub.step(ag, ag, f)
        out[i] = (clock() - t0) / 1e3
    sub.reset()
    return out


def _cpu_jiffies():
    try:
        with open("/proc/stat", encoding="ascii") as fh:
            vals = [int(v) for v in fh.readline().split()[1:]]
    except OSError:
        return None
    return sum(vals[:8]), vals[3] + vals[4]


WAITS = {"spin": "busy-wait in pure Python (HybridLoop(pace=True))",
         "spin-release": "busy-wait calling time.sleep(0) at each turn (releases the GIL)",
         "hybrid": "sleep until 200 us before the deadline, then busy-wait calling time.sleep(0)"}


def paced_run(sub, ag: np.ndarray, dt: float, steps: int, wait: str = "spin") -> dict:
    """The controller loop: ``steps`` steps at dt, waiting for each deadline as ``wait`` says (:data:`WAITS`);
    the compute time per step (us) is the step's work, not the wait."""
    agn = np.ascontiguousarray(np.vstack([ag[1:], ag[-1:]]))
    A = np.random.default_rng(0).normal(size=(6, 6)) * 0.1
    x, y = np.zeros(6), np.zeros(6)
    f = np.zeros(1)
    sub.reset()
    for k in range(min(24, steps)):  # warm-up: numba, the first BLAS calls, the worker's first touch of its pages
        sub.step(ag[k], agn[k], f)
    sub.reset()
    gc.collect()
    gc.freeze()  # a full collection of the interpreter's heap would stall the controller (the host's business)
    comp = np.zeros(steps, dtype=np.int64)
    clock = time.perf_counter_ns
    sleep = time.sleep
    period = int(round(dt * 1e9))
    misses = 0
    j0, w0 = _cpu_jiffies(), time.perf_counter()
    deadline = clock() + period
    for k in range(steps):
        t0 = clock()
        np.dot(A, x, out=y)  # the compensator's share of the step
        x[0] = y[0] * 0.5 + sub.target[0]
        f[0] = K_EXP * sub.target[0]  # the specimen: a linear spring at the target
        sub.step(ag[k], agn[k], f)
        t1 = clock()
        comp[k] = t1 - t0
        if t1 > deadline:
            misses += 1
        if wait == "spin":
            while clock() < deadline:
                pass
        else:
            if wait == "hybrid":
                rest = deadline - clock() - 200_000
                if rest > 0:
                    sleep(rest / 1e9)
            while clock() < deadline:
                sleep(0)
        deadline += period
    j1, w1 = _cpu_jiffies(), time.perf_counter()
    gc.unfreeze()
    us = comp / 1e3
    out = {"steps": steps, "compute_us_p50": float(np.percentile(us, 50)),
           "compute_us_p99": float(np.percentile(us, 99)), "compute_us_p999": float(np.percentile(us, 99.9)),
           "compute_us_max": float(us.max()),
           "deadline_misses": int(misses), "over_20pct": int((us > 0.2 * dt * 1e6).sum())}
    if j0 is not None and j1 is not None:
        hz = os.sysconf("SC_CLK_TCK")
        out["idle_cpus"] = (j1[1] - j0[1]) / hz / (w1 - w0)
    if isinstance(sub, MultiRateSubstructure):
        out.update({f"mr_{k}": v for k, v in sub.stats().items()})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1200, help="stories of the dense model (DOFs)")
    ap.add_argument("--ratio", type=int, default=4, help="controller steps per model step")
    ap.add_argument("--dt", type=float, default=1e-3, help="controller step, s")
    ap.add_argument("--steps", type=int, default=4000, help="controller steps per paced run")
    ap.add_argument("--scheme", default="kr-alpha")
    ap.add_argument("--model-steps", type=int, default=200, help="calls timed for the model step alone")
    ap.add_argument("--switch-interval", type=float, default=5e-5, help="interpreter switch interval while open, s")
    ap.add_argument("--repeat", type=int, default=1, help="paced runs with the model (the figures of each)")
    ap.add_argument("--worker", default="all", choices=["all", "process", "thread"], help="which workers to time")
    ap.add_argument("--json", help="write the results to this file")
    a = ap.parse_args(argv)
    dt, r = a.dt, a.ratio
    ag = prepare_record(load_record("elcentro"), dt, 1.0, duration=(a.steps + r + 1) * dt)[:, None]
    ag = np.ascontiguousarray(ag[: a.steps + 1])
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3

    inner = dense_building(a.n, r * dt, a.scheme)
    with MultiRateSubstructure(inner, r, threaded=False, ground_motion=ag, blas_threads=1):
        alone = model_step_us(inner, a.model_steps)  # with BLAS at one thread, as in the runs
    res = {"host": _platform.node(), "python": sys.version.split()[0], "cpus": os.cpu_count(),
           "loadavg_before": list(load), "n": a.n, "ratio": r, "dt": dt, "scheme": a.scheme,
           "switch_interval": a.switch_interval,
           "model_step_us": {"p50": float(np.median(alone)), "p90": float(np.percentile(alone, 90)),
                             "max": float(alone.max())}}
    print(f"host {res['host']}, {res['cpus']} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"model: {a.n}-story shear building, dense, {a.scheme}, model step {r * dt * 1e3:g} ms "
          f"(controller {1 / dt:g} Hz, model {1 / (r * dt):g} Hz)")
    print(f"model step alone: p50 {res['model_step_us']['p50']:.0f} us, p90 {res['model_step_us']['p90']:.0f} us, "
          f"max {res['model_step_us']['max']:.0f} us")

    small = dense_building(1, r * dt, a.scheme)
    with MultiRateSubstructure(small, r, worker="process", ground_motion=ag) as sub:
        base = paced_run(sub, ag, dt, a.steps)
    configs = [("process", "spin"), ("process", "hybrid"), ("thread", "spin-release"), ("thread", "hybrid"),
               ("thread", "spin")]
    if a.worker != "all":
        configs = [c for c in configs if c[0] == a.worker]
    runs = []
    for _ in range(a.repeat):
        for worker, wait in configs:
            with MultiRateSubstructure(inner, r, worker=worker, ground_motion=ag,
                                       switch_interval=a.switch_interval) as sub:
                d = paced_run(sub, ag, dt, a.steps, wait=wait)
            d["worker"], d["wait"] = worker, wait
            runs.append(d)
    res["without_model"] = base
    res["with_model"] = runs
    print(f"{'controller step (us)':48s} {'p50':>6s} {'p99':>8s} {'p99.9':>8s} {'max':>8s} {'misses':>6s} "
          f"{'waits':>5s} {'idle CPUs':>9s}")
    rows = [("without the model (1 DOF, process)", base)]
    rows += [(f"with the model: {d['worker']}, {d['wait']}", d) for d in runs]
    for label, d in rows:
        print(f"{label:48s} {d['compute_us_p50']:6.1f} {d['compute_us_p99']:8.1f} {d['compute_us_p999']:8.1f} "
              f"{d['compute_us_max']:8.1f} {d['deadline_misses']:6d} {d['mr_waits']:5d} "
              f"{d.get('idle_cpus', float('nan')):9.2f}")
    for key, text in WAITS.items():
        print(f"  wait {key}: {text}")
    for d in runs:
        print(f"  {d['worker']:7s} {d['wait']:12s}: {d['mr_model_steps']} model steps, worker compute p50 "
              f"{d['mr_compute_us_median']:.0f} us, p99 {d['mr_compute_us_p99']:.0f} us, max "
              f"{d['mr_compute_us_max']:.0f} us (budget {d['mr_budget_us']:.0f} us); waits {d['mr_waits']} (longest "
              f"{d['mr_wait_us_max']:.0f} us); controller steps over 20 % of dt: {d['over_20pct']}")
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=2)
        print(f"wrote {a.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
