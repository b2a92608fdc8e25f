"""A campaign's execution: one run on a worker (:func:`execute`, which never raises: a run that raises or trips an
interlock is a failed run with its reason), and the pending runs on dask.distributed -- a LocalCluster started here,
a running scheduler, or a client given -- each result handed to the driver as it finishes.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..loop.shield import allowed_cpus
from .campaign_file import RUN_INDICES, VRTHS_PARAMS, Campaign, _benchmark_compensation
from .campaign_plan import RunSpec, task


# ---------------------------------------------------------------------------------------------------- one run
def execute(t: dict) -> dict:
    """Run one task (on a worker): never raises; returns the run's row (status, reason, indices, output)."""
    t0 = time.perf_counter()
    row = {"run": t["index"], "id": t["id"], "status": "failed", "reason": "", "stable": False,
           "output": None}
    try:
        if t["kind"] == "run":
            row.update(_execute_run(t))
        else:
            row.update(_execute_benchmark(t))
    except BaseException as exc:   # a run that raises is a failed run, never the campaign's end
        if isinstance(exc, (KeyboardInterrupt, SystemExit)):
            raise
        row.update(status="failed", reason=f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:500],
                   stable=False)
    finally:
        from ..config import NOTES

        NOTES.clear()
    row["wall_s"] = time.perf_counter() - t0
    return row


def _execute_run(t: dict) -> dict:
    from .hybrid_test import run

    res = run(t["config"], write=True)
    assert res.blocks is not None   # run() returns the blocks it ran
    s = res.summary
    data = res.test_data
    dofs = list(res.blocks.setup.dofs.names)
    active = [d for d in dofs if d in s["metrics"]] or list(s["assessment"])
    ind: dict = {k: float("nan") for k in RUN_INDICES}
    d = active[0] if active else None
    if d is not None:
        ind.update({k: v for k, v in s["metrics"].get(d, {}).items() if k in ind})
        ind.update({k: v for k, v in s["assessment"].get(d, {}).items() if k in ind})
        j = dofs.index(d)
        if len(data["measured"]):
            ind["peak_measured"] = float(np.max(np.abs(data["measured"][:, j])))
            ind["peak_target"] = float(np.max(np.abs(data["target"][:, j])))
    e = s.get("energy", {}).get("energy_error")
    ind["energy_error"] = float("nan") if e is None else float(e)
    finite = bool(len(data["measured"]) and np.all(np.isfinite(data["measured"])))
    ind = {k: (float(v) if v is not None else float("nan")) for k, v in ind.items()}
    out = {"dof": d, **ind, "output": str(res.output) if res.output else None}
    if res.aborted:
        return {**out, "status": "failed", "reason": f"aborted: {res.abort_reason}", "stable": False}
    return {**out, "status": "completed", "reason": "", "stable": finite}


def _execute_benchmark(t: dict) -> dict:
    a = dict(t["args"])
    kind = t["kind"]
    comp = _benchmark_compensation(kind, a["compensator"])
    noise = a["noise"]
    on = noise not in (False, "none")
    common = dict(record=a["record"], scale=float(a["scale"]), compensation=comp, noise=on,
                  seed=int(a["seed"]), duration=a["duration"], output_dir=t["dir"], name=t["stem"], write=True,
                  figures=False, overwrite=True)
    if kind == "vrths":     # a campaign's noise is drawn per run (numpy, the run's seed) unless it names a source
        common["noise"] = noise if isinstance(noise, str) else ("numpy" if on else "none")
        from ..benchmark import vrths

        vplant = vrths.Plant(**{k: v for k, v in t["plant"].items() if k in VRTHS_PARAMS})
        r = vrths.run_one(int(a.get("case", 1)), plant=vplant, **common)
        crit = {j: float(v) for j, v in r["criteria"].items()}
    else:
        from ..benchmark import multiaxial

        mplant = multiaxial.perturbed_plants(1, t["plant"]["seed"])[0] if "seed" in t["plant"] else None
        r = multiaxial.run_one(plant=mplant, **common)
        crit = {f"{j}_{ch}": float(v) for j, vals in r["criteria"].items()
                for ch, v in zip(multiaxial.CHANNELS[j], vals)}
    data = r["result"].test_data
    peak = float(np.max(np.abs(data["measured"][:, 0]))) if len(data["measured"]) else float("nan")
    out = {**crit, "peak_measured": peak, "output": str(r["output"]) if r["output"] else None,
           "stable": bool(r["stable"])}
    if r["aborted"]:
        return {**out, "status": "failed", "reason": f"aborted: {r['abort_reason']}"}
    return {**out, "status": "completed", "reason": ""}


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        sys.stderr.write(text + "\n")
        sys.stderr.flush()


def _start_client(workers: int | None, scheduler: str | None, processes: bool, quiet: bool, timeout: float,
                  dashboard: bool | None = True):
    import logging

    from distributed import Client, LocalCluster

    for name in ("distributed", "distributed.worker", "distributed.scheduler", "distributed.nanny",
                 "distributed.http.proxy", "bokeh"):
        logging.getLogger(name).setLevel(logging.ERROR)
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"--scheduler {scheduler}: no Dask scheduler answered ({type(exc).__name__}: "
                              f"{' '.join(str(exc).split())[:200]})") from None
        return client, None
    n = workers if workers is not None else len(allowed_cpus()) or (os.cpu_count() or 1)
    import importlib.util

    # the dashboard needs bokeh (a dependency of marths; without it, no dashboard and a line saying so)
    dash = "127.0.0.1:0" if dashboard and importlib.util.find_spec("bokeh") is not None else None
    where = {"host": "127.0.0.1"} if processes else {}   # threads: the in-process transport, no socket at all
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=processes, dashboard_address=dash,
                           silence_logs=logging.ERROR, **where)
    return Client(cluster, timeout=timeout), cluster


def run_on_dask(c: Campaign, pending: list[RunSpec], runs_dir: Path, finish, *, client=None, workers: int | None = None,
                scheduler: str | None = None, processes: bool = True, quiet: bool = False, timeout: float = 30.0,
                dashboard: bool | None = None) -> tuple[int, str | None]:
    """Run ``pending`` on dask.distributed, handing each run's row to ``finish`` as it completes (a lost worker makes
    a failed run with its reason); returns (the number of workers, the dashboard's link or None). ``client``: used
    as it is and left open; else a client of the ``scheduler`` at that address or of a LocalCluster of ``workers``,
    closed at the end (``dashboard``: the LocalCluster serves its dashboard)."""
    own_client = client is None
    cluster = None
    if own_client:
        client, cluster = _start_client(workers, scheduler, processes, quiet, timeout, dashboard)
    try:
        nworkers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
    except TypeError:
        nworkers = len(client.scheduler_info().get("workers", {}))
    try:
        link = client.dashboard_link if (cluster is None or cluster.dashboard_link) else None
    except Exception:   # no dashboard (bokeh missing)
        link = None
    _say(quiet, f"  Dask: {nworkers} workers at {client.scheduler.address}"
                + (f", dashboard {link}" if link else " (no dashboard: pip install bokeh)"))
    from distributed import as_completed

    tasks = [task(c, r, runs_dir) for r in pending]
    futures = client.map(execute, tasks, key=[f"marths-{c.name}-{r.index:05d}-{r.id}" for r in pending],
                         pure=False, retries=0)
    spec_of = {f.key: r for f, r in zip(futures, pending)}
    try:
        for fut in as_completed(futures):
            try:
                row = fut.result()
            except Exception as exc:   # the worker died (killed, out of memory): the run failed
                r = spec_of[fut.key]
                row = {"run": r.index, "id": r.id, "status": "failed", "stable": False, "output": None,
                       "reason": f"worker lost: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}",
                       "wall_s": float("nan")}
            finish(row)
    finally:
        if own_client:
            client.close()
            if cluster is not None:
                cluster.close()
    return nworkers, link
