"""Speed of the whole hybrid loop of a setup: El Centro (10 %) on the virtual lab, at the loop rate given.

Prints the median and p99 microseconds per step of the whole loop (measure, compensate, inverse, interlock, record,
plant, substructure) and the real-time factor, the median over ``--repeat`` runs; ``--json FILE`` writes them. Also
prints the median cost of each block called alone, to show where the time goes.

    python benchmarks/bench_loop.py [--setup platform|actuators|coupler2] [--rate HZ] [--repeat 5] [--duration 30]
                                    [--realtime [--idle-ab] [--spin-us 50,100,300,600]] [--json out.json]

``--realtime`` paces the loop against the wall clock with the real-time settings the system permits (SCHED_FIFO,
locked memory, the last CPU, the CPUs kept out of idle states; notes where refused) and prints, per run, the deadline
misses (count and longest run), the lateness and compute percentiles and the closest and widest spacing of
consecutive plant steps. ``--idle-ab`` runs each round twice, interleaved: as ``--realtime`` does, and without the
CPU latency request (the CPUs free to halt between steps), so what keeping them awake is worth shows on a drifting
host. ``--spin-us`` runs each round at every ``[loop] spin_us`` given, interleaved.

``--setup platform`` (default) is the Chapter 7 test (six-actuator LBCB, ff+fb, 1 kHz); ``actuators`` is
examples/uniaxial.toml (one actuator, LTI plant with its DAQ, PI + phase lead; the benchmark's 4096 Hz by default);
``coupler2`` is examples/coupler2.toml. ``--rate`` overrides the loop rate.
"""

from __future__ import annotations

import argparse
import json
import os
import platform as _platform
import statistics
import time
from pathlib import Path

import numpy as np

from marths.config import load_config
from marths.loop import HybridLoop
from marths.procedures.hybrid_test import build

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CONFIGS = {"platform": None, "actuators": EXAMPLES / "uniaxial.toml", "coupler2": EXAMPLES / "coupler2.toml"}


def one_run(cfg, awake=True):
    """One run; ``awake=False`` leaves out the real-time request's CPU latency (idle states allowed)."""
    from marths.loop.executive import policy_from_config
    from marths.procedures.hybrid_test import realtime_request

    b = build(cfg)
    rt = realtime_request(cfg)
    if rt is not None and not awake:
        rt = {k: v for k, v in rt.items() if k != "cpu_latency_us"}
    loop = HybridLoop(b.substructure, b.compensator, b.setup, b.plant, b.ground_accel, cfg["loop"]["dt"],
                      pace=cfg["loop"]["pace"], policy=policy_from_config(cfg, b.setup), realtime=rt)
    res = loop.run()
    t = res.timing(cfg["loop"]["dt"])
    t["aborted"] = res.abort_reason if res.aborted else ""   # a watchdog trip is a figure too, not a crash
    return t, b


def block_costs(b, n=20000):
    """Median cost (us) of each block called alone, in batches of 1000 calls."""
    nd, na = len(b.setup.dofs), len(b.setup.actuators)
    y, u, q = np.zeros(nd), np.zeros(nd), np.zeros(na)
    ag = np.array([10.0] * b.ground_accel.shape[1])
    plant, setup, comp, sub = b.plant, b.setup, b.compensator, b.substructure
    plant.reset()
    setup.reset()
    calls = {
        f"setup.measure ({b.setup.kind})": lambda: setup.measure(plant.sensors, plant.load_cells),
        f"compensator.step ({type(comp).__name__})": lambda: comp.step(sub.target, y, u),
        f"setup.inverse ({b.setup.kind})": lambda: setup.inverse(u, q),
        f"plant.step ({type(plant).__name__})": lambda: plant.step(q),
        f"substructure.step ({getattr(sub, 'name', type(sub).__name__)})": lambda: sub.step(ag, ag, setup.f),
    }
    out = {}
    for name, fn in calls.items():
        samples = []
        for _ in range(n // 1000):
            t0 = time.perf_counter_ns()
            for _ in range(1000):
                fn()
            samples.append((time.perf_counter_ns() - t0) / 1000 / 1000)
        out[name] = statistics.median(samples)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--setup", choices=tuple(CONFIGS), default="platform")
    ap.add_argument("--rate", type=float, help="loop rate, Hz (default: the configuration's)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--realtime", action="store_true", help="pace against the wall clock with the real-time "
                    "settings the system permits, and print the deadline figures")
    ap.add_argument("--idle-ab", action="store_true", help="with --realtime: each round also runs without the CPU "
                    "latency request (the CPUs free to enter idle states), interleaved, and prints both")
    ap.add_argument("--spin-us", metavar="LIST", help="with --realtime: comma-separated [loop] spin_us values, "
                    "each round runs every one of them, interleaved (default: the configuration's, 60 %% of the "
                    "period)")
    ap.add_argument("--json", help="write the figures to this JSON file")
    args = ap.parse_args()
    if args.spin_us and not args.realtime:
        raise SystemExit("--spin-us needs --realtime")
    spins = [float(x) for x in args.spin_us.split(",")] if args.spin_us else [None]
    if args.idle_ab and not args.realtime:
        raise SystemExit("--idle-ab needs --realtime")
    over = {"record": {"duration": args.duration}}
    if args.realtime:
        over["loop"] = {"pace": True, "realtime": True}
    if args.rate:
        over.setdefault("loop", {})["dt"] = 1.0 / args.rate
    src = CONFIGS[args.setup]
    cfg = load_config(src, over)
    one_run(load_config(src, {**over, "record": {"duration": 0.5}, "loop": {**over.get("loop", {}), "pace": False,
                                                                             "realtime": False}}))  # warm up
    ways = ("awake", "idle") if args.idle_ab else ("awake",)
    variants = [w if sp is None else f"{w} spin {sp:g}" for sp in spins for w in ways]
    cfgs = {sp: cfg if sp is None else load_config(src, {**over, "loop": {**over["loop"], "spin_us": sp}})
            for sp in spins}
    runs = {v: [] for v in variants}
    for i in range(args.repeat):
        for v in variants:
            sp = None if " spin " not in v else float(v.split(" spin ")[1])
            t, b = one_run(cfgs[sp], awake=v.startswith("awake"))
            runs[v].append(t)
            label = f" ({v})" if len(variants) > 1 else ""
            print(f"  run {i + 1}{label}: median {t['step_us_median']:.1f} us, p99 {t['step_us_p99']:.1f} us, "
                  f"real-time factor {t['realtime_factor']:.1f}")
            if args.realtime:
                print(f"         deadline misses {t['deadline_misses']} (longest run {t['longest_miss_run']}), lateness "
                      f"p50/p99/max {t['lateness_us_p50']:.1f}/{t['lateness_us_p99']:.1f}/{t['lateness_us_max']:.1f} "
                      f"us, compute p50/p99/p99.9/max {t['compute_us_p50']:.1f}/{t['compute_us_p99']:.1f}/"
                      f"{t['compute_us_p999']:.1f}/{t['compute_us_max']:.1f} us, plant-step spacing min/max "
                      f"{t['step_gap_us_min']:.1f}/{t['step_gap_us_max']:.1f} us" + (f"; notes: {t['notes']}"
                                                                                     if t.get("notes") else "")
                      + (f"; ABORTED: {t['aborted']}" if t["aborted"] else ""), flush=True)
    keys = ["step_us_median", "step_us_p99", "realtime_factor"]
    if args.realtime:
        keys += ["deadline_misses", "longest_miss_run", "lateness_us_p99", "lateness_us_max", "compute_us_p99",
                 "compute_us_p999", "compute_us_max", "step_gap_us_min", "step_gap_us_max", "jitter_us_p99"]
    med = {}
    for v in variants:
        med[v] = {k: statistics.median(r[k] for r in runs[v]) for k in keys}
        med[v]["aborted_runs"] = sum(bool(r["aborted"]) for r in runs[v])
    res = med[variants[0]]
    dt = cfg["loop"]["dt"]
    period_us = 1e6 * dt
    print(f"whole loop, {args.setup} setup ({cfg['plant']['model']} plant, {cfg['compensation']['mode']} "
          f"compensation), {args.duration:g} s of El Centro 10 %, {1 / dt:g} Hz, median of {args.repeat} runs:")
    for v in variants:
        r = med[v]
        if len(variants) > 1:
            print(f" {'CPUs kept awake' if v.startswith('awake') else 'CPUs free to idle'}"
                  + (f", spin_us {v.split(' spin ')[1]}" if " spin " in v else " (the default)") + ":")
        print(f"  step median {r['step_us_median']:.1f} us   p99 {r['step_us_p99']:.1f} us   "
              f"real-time factor {r['realtime_factor']:.1f}   (period {period_us:.1f} us)")
        if args.realtime:
            print(f"  paced: misses {r['deadline_misses']:g} (longest run {r['longest_miss_run']:g}), lateness p99 "
                  f"{r['lateness_us_p99']:.1f} us, compute p99.9 {r['compute_us_p999']:.1f} us "
                  f"({100 * r['compute_us_p999'] / period_us:.1f} % of the period), plant steps at least "
                  f"{r['step_gap_us_min']:.1f} us apart; {r['aborted_runs']} of {args.repeat} runs aborted")
    blocks = block_costs(b)
    print("blocks alone (median us per call):")
    for k, v in blocks.items():
        print(f"  {k:<45} {v:6.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"benchmark": "bench_loop", "setup": args.setup, "rate_hz": 1 / dt,
                       "duration_s": args.duration, "repeat": args.repeat, **res, "blocks_us": blocks,
                       "runs": runs[variants[0]],
                       "variants": {v: {**med[v], "runs": runs[v]} for v in variants},
                       "python": _platform.python_version(), "machine": _platform.machine(),
                       "cpus": os.cpu_count()}, fh, indent=1)


if __name__ == "__main__":
    main()
