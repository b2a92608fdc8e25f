"""What this machine itself gives a real-time loop, with no marths code in the way: the gaps a thread that only
reads the clock sees (the time the kernel and, on a VM, the hypervisor take the CPU), and the tail of a fixed piece
of pure-Python work paced at 1 kHz, each on one CPU, with SCHED_FIFO where the system permits it.

A loop step of c us that is hit by a gap of g us measures c + g; so the gaps' rate and size bound the compute
p99.9 any loop can show here (docs/realtime.md, docs/console.md). Run it before a test on the test's machine.

    python benchmarks/bench_host.py [--seconds 3] [--cpu N] [--work-us 45] [--json bench_host.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform as _platform
import time

import numpy as np


def _fifo() -> bool:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
        return True
    except (OSError, AttributeError):
        return False


def gaps(seconds: float, threshold_us: float = 20.0) -> dict:
    """Read the clock as fast as possible for ``seconds``: every interval between two reads longer than
    ``threshold_us`` is a gap."""
    c = time.perf_counter_ns
    thr = int(threshold_us * 1e3)
    out = []
    last = c()
    t_end = last + int(seconds * 1e9)
    while True:
        t = c()
        if t - last > thr:
            out.append(t - last)
        last = t
        if t > t_end:
            break
    g = np.asarray(out, float) / 1e3
    if not len(g):
        return {"per_s": 0.0, "threshold_us": threshold_us}
    return {"per_s": len(g) / seconds, "threshold_us": threshold_us, "median_us": float(np.median(g)),
            "p90_us": float(np.percentile(g, 90)), "max_us": float(g.max()),
            "over_100us_per_s": float(np.count_nonzero(g > 100) / seconds)}


def fixed_work(seconds: float, work_us: float, period_us: float = 1000.0) -> dict:
    """A fixed pure-Python loop (calibrated to ``work_us`` on this machine) once per period, the period busy-waited:
    the percentiles of its duration."""
    c = time.perf_counter_ns

    def work(n):
        s = 0
        for i in range(n):
            s += i
        return s

    n = 1000
    t0 = c()
    for _ in range(200):
        work(n)
    per = (c() - t0) / 200 / n          # ns per iteration
    n = max(1, int(work_us * 1e3 / per))
    steps = int(seconds * 1e6 / period_us)
    d = np.empty(steps)
    nxt = c() + int(period_us * 1e3)
    for k in range(steps):
        a = c()
        work(n)
        d[k] = (c() - a) / 1e3
        while c() < nxt:
            pass
        nxt += int(period_us * 1e3)
    p = np.percentile(d, [50, 99, 99.9])
    return {"work_us_asked": work_us, "p50_us": float(p[0]), "p99_us": float(p[1]), "p999_us": float(p[2]),
            "max_us": float(d.max()), "p999_over_p50": float(p[2] / p[0])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="seconds of each measurement (default 3)")
    ap.add_argument("--cpu", type=int, help="the CPU to run on (default: the last one this process may use)")
    ap.add_argument("--work-us", type=float, default=45.0, help="the fixed work's duration, us (default 45: a "
                    "paced Chapter 7 step)")
    ap.add_argument("--json", help="write the results to this JSON file")
    a = ap.parse_args(argv)
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    cpu = a.cpu if a.cpu is not None else (cpus[-1] if cpus else None)
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    fifo = _fifo()
    g = gaps(a.seconds)
    w = fixed_work(a.seconds, a.work_us)
    print(f"CPU {cpu}, {'SCHED_FIFO 50' if fifo else 'SCHED_OTHER (SCHED_FIFO refused)'}, {a.seconds:g} s each:")
    if g.get("median_us") is not None:
        print(f"  clock-reading thread: {g['per_s']:.0f} gaps/s over {g['threshold_us']:g} us (median "
              f"{g['median_us']:.0f} us, p90 {g['p90_us']:.0f} us, max {g['max_us']:.0f} us; "
              f"{g['over_100us_per_s']:.0f}/s over 100 us)")
    else:
        print(f"  clock-reading thread: no gap over {g['threshold_us']:g} us")
    print(f"  fixed work of {a.work_us:g} us at 1 kHz: p50 {w['p50_us']:.1f} us, p99 {w['p99_us']:.1f} us, p99.9 "
          f"{w['p999_us']:.1f} us ({w['p999_over_p50']:.1f}x the median), max {w['max_us']:.0f} us")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"benchmark": "bench_host", "cpu": cpu, "fifo": fifo, "seconds": a.seconds, "gaps": g,
                       "fixed_work": w, "platform": _platform.platform(), "cpus": len(cpus)}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
