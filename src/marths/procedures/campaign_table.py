"""A campaign's folder, its Parquet table and resuming: ``campaign.json`` (what the campaign is), each run's result
written atomically as ``runs/run_NNNNN.json``, the finished runs a rerun skips, and ``results.parquet`` built from the
runs' rows, with the summary of its indices per compensator.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .campaign_file import RUN_INDICES, VRTHS_PARAMS, Campaign
from .campaign_plan import RunSpec, compensator_label, scale_of

TABLE = "results.parquet"


def _write_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, default=_json_default, allow_nan=True))
    os.replace(tmp, path)


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def campaign_folder(c: Campaign, out_dir: Path, ident: str, overwrite: bool = False) -> Path:
    """The campaign's folder: ``DIR/<name>`` when it is free or holds this same campaign (resume), else the next
    free numbered name (``<name>_2``): another campaign's results are never overwritten."""
    from ..store.naming import safe

    stem = safe(c.name)
    k = 1
    while True:
        d = out_dir / (stem if k == 1 else f"{stem}_{k}")
        meta = d / "campaign.json"
        if not d.exists() or not any(d.iterdir()):
            return d
        if meta.exists():
            try:
                if json.loads(meta.read_text()).get("ident") == ident or overwrite:
                    return d
            except (OSError, ValueError):
                pass
        k += 1


def write_campaign_file(folder: Path, c: Campaign, ident: str, runs: int) -> None:
    """The folder's ``campaign.json``: what the campaign is (its identity, its axes, its run count); a rerun of the
    same campaign finds its folder by the identity."""
    _write_json(folder / "campaign.json", {
        "ident": ident, "name": c.name, "kind": c.kind, "source": str(c.path) if c.path else None,
        "base": c.base_file, "seed": c.seed, "samples": c.samples, "noise_seeds": c.noise_seeds, "grid": c.grid,
        "random": c.random, "runs": runs})


def finished_runs(runs: list[RunSpec], runs_dir: Path) -> dict[int, dict]:
    """The rows of the runs finished before (their result file is there, of this same run, completed): a rerun skips
    them; a failed run, a changed run and an unreadable file are run again."""
    done: dict[int, dict] = {}
    for r in runs:
        f = runs_dir / f"run_{r.index:05d}.json"
        if f.exists():
            try:
                row = json.loads(f.read_text())
            except (OSError, ValueError):
                continue
            if row.get("id") == r.id and row.get("status") == "completed":
                done[r.index] = row
    return done


def write_table(c: Campaign, runs: list[RunSpec], rows: list[dict | None], folder: Path):
    """Build the results table (:func:`build_table`) and write it atomically as the folder's ``results.parquet``;
    returns (the table, its path)."""
    table = build_table(c, runs, rows, folder)
    table_path = folder / TABLE
    tmp = folder / (TABLE + ".tmp")
    table.to_parquet(tmp, index=False)
    os.replace(tmp, table_path)
    return table, table_path


def indices(c: Campaign, table) -> list[str]:
    """The index columns of the table."""
    if c.kind == "run":
        return [k for k in RUN_INDICES if k in table.columns]
    skip = {"run", "id", "status", "reason", "stable", "output", "wall_s", "sample", "seed", "compensator", "scale",
            "dof"}
    params = set(c.grid) | set(c.random) | {f"benchmark.{p}" for p in VRTHS_PARAMS}
    return [k for k in table.columns if k not in skip and k not in params]


def build_table(c: Campaign, runs: list[RunSpec], rows: list[dict | None], folder: Path):
    """One row per run: index, id, sample, noise seed, every parameter, compensator, scale, status, reason, stable,
    the indices, the record (relative to the campaign's folder) and the run's wall time (a run whose row is None is
    ``pending``)."""
    import pandas as pd

    recs = []
    for r, row in zip(runs, rows):
        rec = {"run": r.index, "id": r.id, "sample": r.sample, "seed": -1 if r.seed is None else int(r.seed)}
        for k, v in r.params.items():
            rec[k] = json.dumps(v) if isinstance(v, (list, dict)) else v
        rec["compensator"] = compensator_label(c, r.params)
        rec["scale"] = scale_of(c, r.params)
        if row is None:
            rec.update(status="pending", reason="", stable=False)
        else:
            for k, v in row.items():
                if k in ("run", "id", "sample", "seed"):
                    continue
                rec[k] = v
            out = row.get("output")
            if out:
                try:
                    rec["output"] = str(Path(out).resolve().relative_to(folder.resolve()))
                except ValueError:
                    rec["output"] = out
        recs.append(rec)
    df = pd.DataFrame.from_records(recs)
    front = ["run", "id", "sample", "seed", *c.grid, *[k for k in df.columns if k in c.random or
                                                     k.startswith("benchmark.")], "compensator", "scale", "status",
             "reason", "stable"]
    front = list(dict.fromkeys(k for k in front if k in df.columns))
    rest = [k for k in df.columns if k not in front and k not in ("output", "wall_s")]
    tail = [k for k in ("output", "wall_s") if k in df.columns]
    df = df[front + rest + tail]
    for k in df.columns:
        if df[k].dtype == object and k not in ("id", "status", "reason", "output", "compensator", "dof"):
            vals = [v for v in df[k] if v is not None]
            if vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
                df[k] = df[k].astype(float)
            elif any(not isinstance(v, str) for v in vals):
                df[k] = df[k].map(lambda v: None if v is None else str(v))
    return df


def summarize(table, c: Campaign) -> dict:
    """{index: {compensator: {"mean", "p95", "max"}}} over the completed runs (finite values)."""
    out: dict = {}
    ok = table[table["status"] == "completed"] if "status" in table else table
    for k in indices(c, table):
        per = {}
        for comp, g in ok.groupby("compensator", sort=True):
            v = np.asarray(g[k], float)
            v = v[np.isfinite(v)]
            per[str(comp)] = ({"mean": float(v.mean()), "p95": float(np.percentile(v, 95)), "max": float(v.max())}
                              if v.size else {"mean": None, "p95": None, "max": None})
        out[k] = per
    return out


def stable_fraction(table) -> dict:
    """Per compensator: the fraction of its runs that completed with finite signals (a failed run is not stable)."""
    return {str(comp): float(np.mean(np.asarray(g["stable"], bool))) for comp, g in
            table.groupby("compensator", sort=True)}
