"""Campaign throughput: runs per second of ``marths campaign`` with 1 worker and with all workers of this machine.

Each measurement starts a LocalCluster of N worker processes (one thread each), warms every worker up (imports,
numba's cached kernels, one short run) outside the timing, then runs the same campaign -- the Chapter 7 test on the
identified LBCB, ``--duration`` s of El Centro, ``--runs`` runs over two compensators and Monte-Carlo specimens --
into a fresh folder and times it from submission to the last result (the table and figures excluded). It prints
runs per second for each worker count and the speed-up; ``--json`` writes them.

    python benchmarks/bench_campaign.py [--runs 24] [--duration 4] [--workers 1,2] [--json bench_campaign.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform as _platform
import tempfile
import time
from pathlib import Path


def campaign_text(runs: int, duration: float) -> str:
    return f"""
[campaign]
seed = 1
samples = {max(1, runs // 2)}
[set]
record.duration = {duration}
[grid]
"compensation.mode" = ["ff", "ff+fb"]
[random]
"specimen.k_ux_ux" = {{ dist = "normal", rel = 0.1 }}
"""


def warm(_=None):
    from marths import run

    run(None, {"record": {"duration": 0.2}, "output": {"figures": False}}, write=False)
    return os.getpid()


def measure(n: int, runs: int, duration: float) -> dict:
    import logging

    from distributed import Client, LocalCluster

    from marths.procedures.campaign import run_campaign

    with tempfile.TemporaryDirectory(prefix="bench_campaign_") as tmp:
        f = Path(tmp) / "bench.toml"
        f.write_text(campaign_text(runs, duration))
        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
        try:
            start = time.perf_counter() - t0
            client.run(warm)
            res = run_campaign(f, client=client, output=Path(tmp) / "out", quiet=True, figures=False)
        finally:
            client.close()
            cluster.close()
    return {"workers": n, "runs": res["runs"], "completed": res["completed"], "wall_s": res["wall_s"],
            "runs_per_s": res["runs"] / res["wall_s"], "cluster_start_s": start}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=24, help="runs per measurement (default 24)")
    ap.add_argument("--duration", type=float, default=4.0, help="seconds of El Centro per run (default 4)")
    ap.add_argument("--workers", default=None, help="worker counts, comma-separated (default: 1 and all CPUs)")
    ap.add_argument("--json", help="write the results to this JSON file")
    a = ap.parse_args(argv)
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    counts = [int(x) for x in a.workers.split(",")] if a.workers else sorted({1, cpus})
    out = {"machine": {"cpus": cpus, "platform": _platform.platform(), "python": _platform.python_version()},
           "runs": a.runs, "duration_s": a.duration, "results": []}
    for n in counts:
        r = measure(n, a.runs, a.duration)
        out["results"].append(r)
        print(f"{n} worker(s): {r['completed']}/{r['runs']} runs in {r['wall_s']:.2f} s = {r['runs_per_s']:.2f} "
              f"runs/s (cluster start {r['cluster_start_s']:.1f} s, not counted)", flush=True)
    base = out["results"][0]["runs_per_s"]
    for r in out["results"][1:]:
        r["speedup"] = r["runs_per_s"] / base
        print(f"speed-up with {r['workers']} workers over {out['results'][0]['workers']}: {r['speedup']:.2f}x")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
