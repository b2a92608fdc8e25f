"""Cost of one numerical-substructure step against the number of DOFs, and the largest model that fits 1 ms.

Model: an n-story linear shear building (floor mass 0.1 kN s^2/mm, story stiffness 100 kN/mm, Rayleigh 5 % at the
first and the last mode, so that no mode is over-damped), interface at the first floor, driven by a 2 Hz ground
acceleration with a random interface force -- the call the hybrid loop makes, ``integrator.step_ground(ag, f)``.

Columns: an explicit (``--explicit``, default kr-alpha and cr) and an implicit scheme (``--implicit``, default
newmark) in the automatic storage (banded for a shear building: O(n) per step), the same explicit/implicit schemes
with ``storage="dense"`` (what a general full M, K from a file costs: BLAS matvecs, ~n^2), and a Bouc-Wen building
(kr-alpha explicit, hht with 3 Newton iterations, tangent re-factorized per iteration, banded).
Then, for each configuration, the largest n whose median step is <= 1 ms (doubling, then bisection, up to
``--max-n``). Anchor: a 2010 study reached 255 DOFs at 1280 Hz (0.78 ms per step); the goal is >= 1000 DOFs within
1 ms for the explicit schemes. If openseespy imports, the same building is timed in OpenSees (one ``analyze(1, dt)``
per step, Newmark and explicit KR-alpha, BandGeneral) and the ratio printed.

    python benchmarks/bench_substructure.py [--sizes 10,20,50,100,200,500,1000,2000] [--steps 2000] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform as _platform
import statistics
import time

import numpy as np

from marths.substructure.laws import BoucWen
from marths.substructure.models import shear_building
from marths.substructure.integrators import make_integrator

DT = 1e-3


def building(n: int, nonlinear: bool = False):
    modes = (1, n) if n > 1 else (1, 1)
    if nonlinear:
        return shear_building(n, 0.1, law=BoucWen(100.0, 800.0, 0.1, size=n), zeta=0.05, modes=modes)
    return shear_building(n, 0.1, 100.0, 0.05, modes=modes)


def us_per_step(integ, steps: int, batches: int = 5) -> float:
    """Median over ``batches`` of the mean step time (us), after a warm-up that compiles/loads the kernels."""
    rng = np.random.default_rng(0)
    f = np.zeros(integ.n_if)
    ag = 2000.0 * np.sin(2 * np.pi * 2.0 * DT * np.arange(steps))
    fs = rng.normal(size=(steps, integ.n_if)) * 0.01
    integ.reset()
    for k in range(min(200, steps)):
        integ.step_ground(ag[k], f)
    out = []
    per = max(1, steps // batches)
    for b in range(batches):
        integ.reset()
        t0 = time.perf_counter_ns()
        for k in range(per):
            f[:] = fs[k]
            integ.step_ground(ag[k], f)
        out.append((time.perf_counter_ns() - t0) / per / 1000.0)
    if not np.all(np.isfinite(integ.u)):
        raise RuntimeError(f"{integ.name} diverged on the benchmark model (n = {integ.n})")
    return statistics.median(out)


def time_config(name, n, storage="auto", nonlinear=False, steps=2000, **params):
    model = building(n, nonlinear)
    integ = make_integrator(name, model, DT, storage=storage, **params)
    return us_per_step(integ, steps), integ.storage


def largest_within(name, storage, nonlinear, limit_us, n_start, max_n, steps, **params):
    """Largest n with step <= limit_us: doubling from n_start (halving if it is too slow), then bisection.

    Returns (n, us at n, capped), capped = still under the limit at ``max_n``.
    """
    lo, lo_us = None, None
    n = n_start
    hi = None
    while n > 10:  # find a size under the limit
        us, _ = time_config(name, n, storage, nonlinear, steps, **params)
        if us <= limit_us:
            break
        hi = n
        n //= 2
    while n <= max_n and (hi is None or n < hi):
        us, _ = time_config(name, n, storage, nonlinear, steps, **params)
        if us <= limit_us:
            lo, lo_us = n, us
            n *= 2
        else:
            hi = n
            break
    if lo is None:
        return None, None, False
    if hi is None:
        return lo, lo_us, True  # still under the limit at the cap
    hi = max(hi, lo + 1)
    while hi - lo > max(8, lo // 20):
        mid = (lo + hi) // 2
        us, _ = time_config(name, mid, storage, nonlinear, steps, **params)
        if us <= limit_us:
            lo, lo_us = mid, us
        else:
            hi = mid
    return lo, lo_us, False


def opensees_us_per_step(n: int, integrator: str, steps: int) -> float | None:
    try:
        import openseespy.opensees as ops
    except Exception:  # noqa: BLE001 - any import failure means "not available"
        return None
    model = building(n)
    w = 2 * np.pi * model.frequencies()
    w1, w2 = w[0], w[-1]
    a0, a1 = np.linalg.solve([[1 / (2 * w1), w1 / 2], [1 / (2 * w2), w2 / 2]], [0.05, 0.05])
    ops.wipe()
    ops.model("basic", "-ndm", 1, "-ndf", 1)
    ops.node(0, 0.0)
    ops.fix(0, 1)
    ops.uniaxialMaterial("Elastic", 1, 100.0)
    for i in range(1, n + 1):
        ops.node(i, 0.0)  # zeroLength elements join coincident nodes
        ops.mass(i, 0.1)
        ops.element("zeroLength", i, i - 1, i, "-mat", 1, "-dir", 1)
    ag = 2000.0 * np.sin(2 * np.pi * 2.0 * DT * np.arange(steps + 10))
    ops.timeSeries("Path", 1, "-dt", DT, "-values", *ag.tolist())
    ops.pattern("UniformExcitation", 1, 1, "-accel", 1)
    ops.rayleigh(a0, 0.0, a1, 0.0)
    ops.constraints("Plain")
    ops.numberer("Plain")
    ops.system("BandGeneral")
    if integrator == "newmark":
        ops.test("NormDispIncr", 1e-8, 10)
        ops.algorithm("Linear")
        ops.integrator("Newmark", 0.5, 0.25)
    else:
        ops.algorithm("Linear")
        ops.integrator("KRAlphaExplicit", 0.5)
    ops.analysis("Transient")
    for _ in range(10):
        ops.analyze(1, DT)
    t0 = time.perf_counter_ns()
    for _ in range(steps):
        ops.analyze(1, DT)
    us = (time.perf_counter_ns() - t0) / steps / 1000.0
    ops.wipe()
    return us


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="10,20,50,100,200,500,1000,2000")
    ap.add_argument("--explicit", default="kr-alpha,cr")
    ap.add_argument("--implicit", default="newmark")
    ap.add_argument("--steps", type=int, default=2000, help="timed steps per configuration")
    ap.add_argument("--max-n", type=int, default=8000, help="cap of the largest-model search (banded)")
    ap.add_argument("--max-n-dense", type=int, default=4000, help="cap of the largest-model search (dense)")
    ap.add_argument("--no-search", action="store_true", help="skip the largest-model search")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    explicit = args.explicit.split(",")
    implicit = args.implicit.split(",")

    cols = ([(f"{e} auto", e, "auto", False, {}) for e in explicit] +
            [(f"{i} auto", i, "auto", False, {}) for i in implicit] +
            [(f"{e} dense", e, "dense", False, {}) for e in explicit] +
            [(f"{implicit[0]} dense", implicit[0], "dense", False, {}),
             ("kr-alpha BW", "kr-alpha", "auto", True, {}),
             ("hht BW 3 it", "hht", "auto", True, {"iterations": 3})])
    print(f"numerical substructure step, us (median of 5 batches of {args.steps // 5} steps), dt = 1 ms")
    print(f"host: {_platform.processor() or _platform.machine()}, {os.cpu_count()} CPUs, python "
          f"{_platform.python_version()}, numpy {np.__version__}")
    head = f"{'DOFs':>6} " + " ".join(f"{c[0]:>16}" for c in cols)
    print(head)
    rows = []
    for n in sizes:
        row = {"n": n}
        cells = []
        for label, name, storage, nl, params in cols:
            us, st = time_config(name, n, storage, nl, args.steps, **params)
            row[label] = {"us": us, "storage": st}
            cells.append(f"{us:>10.1f} ({st[0]})   ")
        rows.append(row)
        print(f"{n:>6} " + " ".join(f"{c:>16}" for c in cells), flush=True)
    print("(b) banded storage, (d) dense storage")

    largest = {}
    if not args.no_search:
        print("\nlargest model within a 1 ms step:")
        for label, name, storage, nl, params in cols:
            cap = args.max_n_dense if storage == "dense" else args.max_n
            n_max, us, capped = largest_within(name, storage, nl, 1000.0, max(sizes[-1] // 2, 10), cap, args.steps,
                                               **params)
            largest[label] = {"n": n_max, "us": us, "capped": capped}
            if n_max is None:
                print(f"  {label:>16}: none (even n = {max(sizes[-1] // 2, 10)} exceeds 1 ms)")
            else:
                note = f" (search cap {cap}: the dense model matrices, not the step, limit the size)" if capped \
                    else ""
                print(f"  {label:>16}: {'>= ' if capped else ''}{n_max} DOFs ({us:.0f} us/step){note}")
        print("  anchor: 255 DOFs at 1280 Hz (2010); goal: >= 1000 DOFs within 1 ms for the explicit schemes")

    osees = {}
    us_os = {n: {k: opensees_us_per_step(n, k, min(args.steps, 1000)) for k in ("newmark", "kr-alpha")}
             for n in (10, 100, 1000)}
    if us_os[10]["newmark"] is None:
        print("\nopenseespy: not importable (optional; `pip install openseespy`, needs libblas3/liblapack3): skipped")
    else:
        print("\nOpenSees (openseespy, BandGeneral, one analyze(1, dt) per step) on the same building, us/step:")
        for n, d in us_os.items():
            ours_n = time_config("newmark", n, "auto", False, min(args.steps, 1000))[0]
            ours_k = time_config("kr-alpha", n, "auto", False, min(args.steps, 1000))[0]
            osees[n] = {"opensees_newmark": d["newmark"], "opensees_kr_alpha": d["kr-alpha"],
                        "marths_newmark": ours_n, "marths_kr_alpha": ours_k}
            print(f"  n = {n:>5}: newmark {d['newmark']:8.1f} vs marths {ours_n:7.1f} (x{d['newmark'] / ours_n:.1f}); "
                  f"KR-alpha {d['kr-alpha']:8.1f} vs marths {ours_k:7.1f} (x{d['kr-alpha'] / ours_k:.1f})")

    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"dt": DT, "columns": [c[0] for c in cols], "rows": rows, "largest_within_1ms": largest,
                       "opensees": osees, "host": {"cpus": os.cpu_count(), "python": _platform.python_version()}},
                      fh, indent=2)
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
