"""The network plant over loopback: loss, lateness and round-trip time of a plant served by ``marths target``.

Starts ``marths target --port 0`` (the Chapter 7 plant: the virtual identified LBCB; another with ``--config``) in its
own process and drives it through :class:`marths.net.udp.NetworkPlant` with the actuator commands of a 2 Hz, 10 mm
u_x motion (through the IKT), one command per sample: ``--steps`` samples free-running (each step waits for its
reading), then ``--steps`` paced at dt against the wall clock (the loop's WallClock). For each: the samples, how many
readings were lost and late (and by how much, past the time-out), the round trip of the fresh ones (median, p99,
max, from the reading's echo of the command's time stamp) and the client's step call (median, p99). ``--drop`` and
``--delay-ms`` turn on the target's fault injection to check the accounting.

    python benchmarks/bench_network.py [--steps 5000] [--timeout-ms 1.0] [--drop 0] [--delay-ms 0]
                                       [--config FILE.toml] [--json bench_network.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform as _platform
import re
import select
import signal
import subprocess
import sys
import time

import numpy as np

from marths.loop.executive import WallClock
from marths.net.udp import NetworkPlant
from marths.platform import load_preset


def commands(n, dt):
    platform = load_preset()
    t = np.arange(n) * dt
    U = np.zeros((n, 6))
    U[:, 0] = 10.0 * np.sin(2 * np.pi * 2.0 * t)
    return np.ascontiguousarray(platform.actuators.strokes(U))


def start_target(args):
    cmd = [sys.executable, "-m", "marths.cli", "target", "--port", "0", "-q", "--max-idle-s", "60"]
    if args.config:
        cmd.insert(4, args.config)
    if args.drop or args.delay_ms:
        cmd += ["--drop", str(args.drop), "--delay-ms", str(args.delay_ms)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120.0
    line = b""
    while time.monotonic() < deadline and not line.endswith(b"\n"):
        ready, _, _ = select.select([p.stdout], [], [], 1.0)
        if ready:
            ch = os.read(p.stdout.fileno(), 1)
            if not ch:
                break
            line += ch
    m = re.search(rb"listening on ([0-9.]+):(\d+)", line)
    if not m:
        p.kill()
        raise SystemExit(f"marths target did not start: {line!r} {p.stderr.read()[-2000:]!r}")
    return p, f"{m.group(1).decode()}:{int(m.group(2))}"


def drive(plant, Q, paced: bool) -> dict:
    plant.prepare(len(Q) + 2)
    plant.reset()
    step = plant.step
    clock = time.perf_counter_ns
    call = np.empty(len(Q))
    wall = WallClock(plant.dt) if paced else None
    t0 = clock()
    if wall is not None:
        wall.start(t0)
    misses = 0
    for k in range(len(Q)):
        a = clock()
        step(Q[k])
        call[k] = (clock() - a) / 1e3
        if wall is not None:
            misses += wall.wait(clock())[1]
    wall_s = (clock() - t0) / 1e9
    rep = plant.report()
    rep.update({"paced": paced, "wall_s": wall_s, "step_call_us_median": float(np.median(call)),
                "step_call_us_p99": float(np.percentile(call, 99)), "deadline_misses": int(misses)})
    rep.pop("messages", None)
    return rep


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--timeout-ms", type=float, help="reading time-out, ms (default: one loop step)")
    ap.add_argument("--drop", type=float, default=0.0, help="target fault injection: drop probability")
    ap.add_argument("--delay-ms", type=float, default=0.0, help="target fault injection: reply delay, ms")
    ap.add_argument("--config", help="TOML test description the target serves (default: the Chapter 7 plant)")
    ap.add_argument("--json", default="bench_network.json", help="write the figures to this JSON file "
                    "(default bench_network.json)")
    args = ap.parse_args()
    target, address = start_target(args)
    try:
        plant = NetworkPlant(address, timeout_ms=args.timeout_ms, stale_limit=10**6, hello_timeout_s=10.0)
        Q = commands(args.steps, plant.dt)
        drive(plant, Q[:200], False)       # warm-up: both processes load their kernels
        runs = {"free-running": drive(plant, Q, False), "paced": drive(plant, Q, True)}
        plant.close()
    finally:
        target.send_signal(signal.SIGTERM)
        try:
            target.wait(timeout=20)
        except subprocess.TimeoutExpired:
            target.kill()
    t_ms = runs["paced"]["timeout_ms"]
    print(f"network plant over loopback, target {address} ({runs['paced']['plant']} plant, dt = "
          f"{1e3 * plant.dt:g} ms), time-out {t_ms:g} ms, {args.steps} samples per run"
          + (f", fault injection: drop {args.drop:g}, delay {args.delay_ms:g} ms" if args.drop or args.delay_ms
             else ""))
    print(f"  {'run':<13} {'lost':>12} {'late':>12} {'late by p50/p99 us':>19} {'RTT p50 us':>10} {'RTT p99 us':>10} "
          f"{'RTT max us':>10} {'step p50/p99 us':>16}")

    def f(x, spec=".1f"):
        return "-" if x is None else format(x, spec)

    for name, r in runs.items():
        late_by = f"{f(r['late_by_us_median'], '.0f')}/{f(r['late_by_us_p99'], '.0f')}"
        print(f"  {name:<13} {r['lost']:5d} {r['loss_pct']:5.2f}% {r['late']:5d} {r['late_pct']:5.2f}% {late_by:>19} "
              f"{f(r['rtt_us_median']):>10} {f(r['rtt_us_p99']):>10} {f(r['rtt_us_max']):>10} "
              f"{f(r['step_call_us_median'])}/{f(r['step_call_us_p99']):>7}")
    if runs["paced"]["deadline_misses"]:
        print(f"  paced: {runs['paced']['deadline_misses']} deadlines missed")
    out = {"benchmark": "bench_network", "target": address, "steps": args.steps, "timeout_ms": t_ms,
           "drop": args.drop, "delay_ms": args.delay_ms, "runs": runs, "machine": _platform.machine(),
           "python": _platform.python_version(), "cpus": os.cpu_count()}
    with open(args.json, "w") as fh:
        json.dump(out, fh, indent=1)
    print(f"  figures: {args.json}")


if __name__ == "__main__":
    main()
