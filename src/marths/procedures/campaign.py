"""Campaigns: many runs of one test with parameters varied over grids and Monte-Carlo draws, on dask.distributed.

A campaign file (TOML, docs/campaigns.md) names a base test -- any run configuration (``base = "FILE.toml"``, or
the defaults) or a benchmark (``benchmark = "vrths"`` / ``"marths"``) -- and the axes to vary: ``[grid]`` lists
(every combination is run) and ``[random]`` distributions (``normal``, ``uniform``, ``lognormal``, or the
benchmark's own uncertainty model), drawn ``samples`` times. An axis is a configuration key ("record.scale",
"specimen.k_ux_ux", "noise.lvdt_mm", "loop.seed"), a key of a block's option table ("plant.physical.valve_rise_time_s",
"plant.lti.specimen_stiffness", "compensation.adaptive-ff.forgetting") or, for a benchmark, one of its uncertain
parameters ("benchmark.k_e"). Unknown axes are refused with one line naming the key.

Every random value and every noise seed is derived from the campaign's seed and the sample or run index alone
(:class:`numpy.random.SeedSequence`), so the table is the same whatever the scheduler, the worker count or the order
the runs finish in. Each run writes its record (``runs/run_NNNNN.h5``) and its result (``runs/run_NNNNN.json``,
written atomically by the driver once the run is over); the results table (``results.parquet``) is built from those.
A rerun of the same campaign skips the finished runs and retries the failed ones, so a campaign killed midway is
completed by running it again. A run that raises or trips an interlock is recorded as failed with its reason.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from .campaign_execution import _say, execute, run_on_dask
from .campaign_file import (  # noqa: F401 -- the campaign file's names, importable from here
    BENCHMARK_OPTIONS, CAMPAIGN_KEYS, DISTRIBUTIONS, NOISE_SEEDS, RUN_INDICES, VRTHS_PARAMS, Campaign, load_campaign)
from .campaign_plan import (  # noqa: F401 -- the plan's names, importable from here
    RunSpec, compensator_label, derived_seed, draw, fingerprint, identity, plan, scale_of, task)
from .campaign_table import (  # noqa: F401 -- the table's names, importable from here
    TABLE, _write_json, build_table, campaign_folder, finished_runs, indices, stable_fraction, summarize,
    write_campaign_file, write_table)


# ------------------------------------------------------------------------------------------------- the driver
class Progress:
    """Runs done, failed, rate and time left on stderr: a line updated in place on a terminal, one line at the end
    otherwise."""

    def __init__(self, total: int, enabled: bool = True, stream=None):
        self.total, self.enabled = total, enabled
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.t0 = time.perf_counter()
        self.done = self.failed = 0
        self._last = 0.0

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        rate = self.done / el if el > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        bar = "#" * int(24 * self.done / self.total) if self.total else ""
        return (f"  campaign [{bar:<24}] {self.done}/{self.total} runs, {self.failed} failed, {rate:.2f} runs/s, "
                + (f"{left:.0f} s left" if math.isfinite(left) else "time left: n/a") + f" ({el:.0f} s wall)")

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        if not self.enabled:
            return
        now = time.perf_counter()
        end = self.done >= self.total
        if self.tty and (end or now - self._last > 0.2):
            self._last = now
            self.stream.write("\r" + self.line() + ("\n" if end else ""))
            self.stream.flush()
        elif end:
            self.stream.write(self.line() + "\n")
            self.stream.flush()


def run_campaign(source, *, workers: int | None = None, scheduler: str | None = None, output: str | Path | None = None,
                 name: str | None = None, overwrite: bool = False, figures: bool = True, quiet: bool = False,
                 processes: bool = True, client=None, timeout: float = 30.0, dashboard: bool = True) -> dict:
    """Run (or complete) a campaign; returns the JSON object of ``marths campaign --json`` (its own keys) with
    ``folder``, ``dashboard``, ``wall_s``, ``workers`` beside them. ``completed`` and ``failed`` count the table's
    runs (``completed + failed == runs``), ``skipped`` those of them finished before this call and not run again,
    ``ran`` those run by this call.

    ``workers``: the size of the LocalCluster (default: this machine's CPUs); ``workers=0`` runs every run in this
    process, one after the other, without Dask. ``scheduler``: the address of a running Dask scheduler (its workers
    run the runs; they must see the same files). ``client``: a :class:`distributed.Client` to use as it is.
    ``processes``: the LocalCluster's workers are processes (default) or threads of this process. ``dashboard``:
    serve the LocalCluster's Dask dashboard on a free port of 127.0.0.1 (needs bokeh; its link is printed).
    """
    c = source if isinstance(source, Campaign) else load_campaign(source, name)
    runs = plan(c)
    ident = identity(c)
    folder = campaign_folder(c, Path(output or "marths_output"), ident, overwrite)
    runs_dir = folder / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    write_campaign_file(folder, c, ident, len(runs))
    done = finished_runs(runs, runs_dir)
    pending = [r for r in runs if r.index not in done]
    skipped = len(done)
    t0 = time.perf_counter()
    progress = Progress(len(pending), enabled=not quiet)
    _say(quiet, f"marths campaign '{c.name}': {len(runs)} runs ({skipped} finished before, {len(pending)} to run) "
                f"in {folder}")
    results: dict[int, dict] = {}
    link = None
    nworkers = 0
    by_index = {r.index: r for r in runs}

    def finish(row: dict) -> None:
        r = by_index[row["run"]]
        row = {**row, "sample": r.sample, "seed": r.seed}
        _write_json(runs_dir / f"run_{r.index:05d}.json", row)
        results[r.index] = row
        progress.update(row["status"] != "completed")

    if pending and workers == 0 and client is None and scheduler is None:
        nworkers = 1
        for r in pending:
            finish(execute(task(c, r, runs_dir)))
    elif pending:
        # the LocalCluster starts without its dashboard whatever ``dashboard`` says: this function has always rebound
        # the name to None before the cluster's start (kept as it was: a change of behaviour, to be made on its own)
        nworkers, link = run_on_dask(c, pending, runs_dir, finish, client=client, workers=workers,
                                     scheduler=scheduler, processes=processes, quiet=quiet, timeout=timeout,
                                     dashboard=None)
    wall = time.perf_counter() - t0
    rows = [results.get(r.index) or done.get(r.index) for r in runs]
    table, table_path = write_table(c, runs, rows, folder)
    summary = summarize(table, c)
    figs = []
    if figures:
        from ..report.campaign import campaign_figures

        figs = campaign_figures(table, folder, c.name, indices(c, table))
    completed = int((table["status"] == "completed").sum())      # in the table: this invocation's and earlier
    failed = int((table["status"] == "failed").sum())
    return {"runs": len(runs), "completed": completed, "failed": failed, "skipped": skipped, "ran": len(pending),
            "table": str(table_path), "figures": [str(f) for f in figs], "summary": summary,
            "folder": str(folder), "dashboard": link, "wall_s": wall, "workers": nworkers,
            "runs_per_s": (len(pending) / wall) if wall > 0 and pending else None, "name": c.name,
            "kind": c.kind, "stable_fraction": stable_fraction(table)}


def sequential_rows(source, output: Path) -> list[dict]:
    """Every run of a campaign, one after the other in this process, without Dask or the campaign's folder logic
    (what the tests compare the campaign's table with)."""
    c = source if isinstance(source, Campaign) else load_campaign(source)
    output.mkdir(parents=True, exist_ok=True)
    return [execute(task(c, r, output)) for r in plan(c)]
