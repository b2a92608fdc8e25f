"""Cost of each run-time block called alone: setups (inverse + measure), the LTI plant, the DAQ model, the LTI
compensator. Prints the median (over --repeat passes) microseconds per call; --json FILE writes them.

    python benchmarks/bench_blocks.py [--repeat 5] [--calls 20000] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform as _platform
import statistics
import time

import numpy as np

from marths.blocks import Signals
from marths.control.lti import build_lti_compensator
from marths.plant import Channels, DAQPlant, LTIPlant, Specimen
from marths.setup.actuators import ActuatorSetup
from marths.setup.planar import PlanarSetup
from marths.setup.platform import PlatformSetup


def per_call_us(fn, calls: int, repeat: int) -> float:
    for _ in range(min(calls, 2000)):
        fn()
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(samples)


def cases():
    out = {}
    for name, setup, u in (("setup actuators (1)", ActuatorSetup(1), np.array([1.0])),
                           ("setup coupler2", PlanarSetup("coupler2"), np.array([1.0, 0.001])),
                           ("setup planar3", PlanarSetup("planar3"), np.array([1.0, 0.5, 0.001])),
                           ("setup platform (small LBCB)", PlatformSetup("small_lbcb"),
                            np.array([1.0, 0, 0, 0, 0, 0]))):
        q = np.zeros(len(setup.actuators))
        s = np.zeros(len(setup.sensor_channels))
        tau = np.zeros(len(setup.load_cell_channels))
        setup.reset()
        setup.inverse(u, q)
        s[: len(q)] = q

        def call(setup=setup, u=u, q=q, s=s, tau=tau):
            setup.inverse(u, q)
            setup.measure(s, tau)

        out[f"{name}: inverse + measure"] = call
    poles = [-5.0 + 80j, -5.0 - 80j, -30.0 + 200j, -30.0 - 200j, -400.0, -900.0]
    plant = LTIPlant(([], poles, float(np.prod(np.abs(poles)))), 1e-3, specimen=Specimen(stiffness=2.0))
    q1 = np.array([0.1])
    out["LTI plant, 6 states, spring specimen: step"] = lambda: plant.step(q1)
    daq = DAQPlant(LTIPlant(([1e4], [1.0, 140.0, 1e4]), 1e-3, specimen=Specimen(stiffness=2.0)),
                   command=Channels(bits=16, full_scale=10.0), lvdt=Channels(lsb=1e-3, noise_std=1e-3),
                   sensors=Channels(lsb=1e-3, noise_std=1e-3), load_cells=Channels(noise_std=1e-3, delay=1))
    out["DAQ on every group + 2-state LTI plant: step"] = lambda: daq.step(q1)
    comp = build_lti_compensator(Signals(("x",), "mm"), 1 / 4096,
                                 {"pi": {"num": [2.0, 95.0], "den": [1.0, 0.0]},
                                  "lead": {"num": [50.8316, 8570.397], "den": [1.0, 8570.397]}},
                                 error="pi", prefilter="lead")
    r, y, u = np.array([1.0]), np.array([0.9]), np.zeros(1)
    out["LTI compensator PI(lead r - y), 1 DOF: step"] = lambda: comp.step(r, y, u)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--json", help="write the figures to this JSON file")
    args = ap.parse_args()
    res = {name: per_call_us(fn, args.calls, args.repeat) for name, fn in cases().items()}
    print(f"median of {args.repeat} passes of {args.calls} calls (us per call):")
    for k, v in res.items():
        print(f"  {k:<50} {v:7.2f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"benchmark": "bench_blocks", "us_per_call": res, "repeat": args.repeat, "calls": args.calls,
                       "python": _platform.python_version(), "machine": _platform.machine(),
                       "cpus": os.cpu_count()}, fh, indent=1)


if __name__ == "__main__":
    main()
