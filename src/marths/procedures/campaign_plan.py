"""A campaign's plan of runs: every random value and every noise seed derived from the campaign's seed and the sample
or run index alone (:class:`numpy.random.SeedSequence`), the runs in index order with their identities, and what a
worker needs for each run (:func:`task`, plain data).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config_dialect import memory_path
from .campaign_file import _BENCH_AXES, VRTHS_PARAMS, Campaign, _deep_merge, _nominal


# ----------------------------------------------------------------------------------------------------- seeds
def _key_seed(text: str) -> int:
    """A stable integer of a name (the axis), whatever Python's hash randomization."""
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little")


def derived_seed(*entropy: int) -> int:
    """A 32-bit seed derived from the campaign seed and indices (numpy's SeedSequence)."""
    return int(np.random.SeedSequence([int(e) for e in entropy]).generate_state(1)[0])


def _scale_value(nominal, factor):
    if isinstance(nominal, list):
        return [_scale_value(v, factor) for v in nominal]
    return float(nominal) * factor


def draw(c: Campaign, key: str, spec: dict, sample: int):
    """The value of random axis ``key`` for Monte-Carlo sample ``sample``: from its own generator, seeded by the
    axis's ``seed`` (default: the campaign seed and the axis name) and the sample index alone."""
    seed = int(spec["seed"]) if "seed" in spec else derived_seed(c.seed, _key_seed(key))
    rng = np.random.default_rng(np.random.SeedSequence([seed, sample]))
    d = spec["dist"]
    if d == "benchmark":
        if c.kind == "vrths":
            from ..benchmark.vrths import NOMINAL, SIGMA

            e = rng.standard_normal(len(VRTHS_PARAMS))
            return {p: float(NOMINAL[p] + SIGMA[p] * e[i]) for i, p in enumerate(VRTHS_PARAMS)}
        return int(rng.integers(2**32 - 1))     # the multi-axial benchmark: the seed of its perturbed_plants draw
    rel = spec.get("rel")
    nom = _nominal(c.kind, c.base, key) if rel is not None else None
    if d == "normal":
        z = float(rng.standard_normal())
        return _scale_value(nom, 1.0 + rel * z) if rel is not None else float(spec["mean"] + spec["std"] * z)
    if d == "uniform":
        u = float(rng.uniform(-1.0, 1.0))
        if rel is not None:
            return _scale_value(nom, 1.0 + rel * u)
        return float(spec["low"] + (spec["high"] - spec["low"]) * (u + 1.0) / 2.0)
    z = float(rng.standard_normal())
    if rel is not None:
        return _scale_value(nom, math.exp(rel * z))
    return float(spec["median"] * math.exp(spec["sigma"] * z))


# ------------------------------------------------------------------------------------------------------ plan
@dataclass
class RunSpec:
    index: int
    sample: int
    params: dict          # axis -> value (the table's parameter columns)
    seed: int | None      # the noise seed (None: the base's)
    id: str = ""


def plan(c: Campaign) -> list[RunSpec]:
    """Every run of the campaign, in index order: each Monte-Carlo sample, then every grid combination."""
    keys = list(c.grid)
    combos = list(itertools.product(*(c.grid[k] for k in keys))) if keys else [()]
    runs: list[RunSpec] = []
    base_fp = fingerprint(c)
    for j in range(c.samples):
        drawn = {}
        for key, spec in c.random.items():
            v = draw(c, key, spec, j)
            if isinstance(v, dict):   # the vRTHS benchmark's plant: its four uncertain parameters
                drawn.update({f"benchmark.{p}": x for p, x in v.items()})
            else:
                drawn[key] = v
        for combo in combos:
            i = len(runs)
            params = {**dict(zip(keys, combo)), **drawn}
            if "loop.seed" in params:
                seed = int(params["loop.seed"])
            elif c.noise_seeds == "run":
                seed = derived_seed(c.seed, 1, i)
            elif c.noise_seeds == "sample":
                seed = derived_seed(c.seed, 2, j)
            else:
                seed = None
            run = RunSpec(i, j, params, seed)
            run.id = hashlib.sha256(json.dumps([base_fp, params, seed], sort_keys=True,
                                               default=str).encode()).hexdigest()[:16]
            runs.append(run)
    return runs


def fingerprint(c: Campaign) -> str:
    """What the base test is, as a short hash (a changed base makes every run a new one)."""
    base = {k: v for k, v in c.base.items() if k != "output"} if c.kind == "run" else c.base
    return hashlib.sha256(json.dumps([c.kind, base], sort_keys=True, default=str).encode()).hexdigest()[:16]


def identity(c: Campaign) -> str:
    """The campaign's identity: its base test, seeds and axes, not its number of samples. Runs are numbered sample
    by sample and each sample's values depend on its index alone, so more samples append runs to the same folder
    (the runs done before are kept) and fewer leave the others' files unused."""
    what = [fingerprint(c), c.seed, c.noise_seeds, [[k, v] for k, v in c.grid.items()], c.random]
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()[:16]


def compensator_label(c: Campaign, params: dict) -> str:
    if "compensation.mode" in params:
        return str(params["compensation.mode"])
    if c.kind == "run":
        return str(c.base["compensation"]["mode"])
    return str(c.base["compensator"])


def scale_of(c: Campaign, params: dict) -> float:
    s = params.get("record.scale", c.base["record"]["scale"] if c.kind == "run" else c.base["scale"])
    return float(s[0] if isinstance(s, list) else s)


def task(c: Campaign, r: RunSpec, runs_dir: Path) -> dict:
    """What a worker needs for run ``r`` (plain data: picklable and independent of the driver's state)."""
    stem = f"run_{r.index:05d}"
    out = {"kind": c.kind, "index": r.index, "id": r.id, "dir": str(runs_dir.resolve()), "stem": stem}
    if c.kind == "run":
        over: dict = {}
        for key, v in r.params.items():
            parts = memory_path(key)          # [structure.sdof] f_n_hz is kept as structure.f_n_hz
            node = over
            for p in parts[:-1]:
                node = node.setdefault(p, {})
            node[parts[-1]] = v
        if r.seed is not None:
            over.setdefault("loop", {})["seed"] = int(r.seed)
        cfg = _deep_merge(c.base, over)
        cfg["output"] = {**cfg["output"], "dir": out["dir"], "name": stem, "overwrite": True, "figures": False}
        out["config"] = _absolute_paths(cfg)
    else:
        args = {k: v for k, v in c.base.items()}
        plant: dict[str, int | float] = {}   # the seed of a drawn plant, or its parameters
        for key, v in r.params.items():
            if key in _BENCH_AXES:
                args[_BENCH_AXES[key]] = v
            elif key == "benchmark.plant":
                plant["seed"] = int(v)
            elif key in ("benchmark.case", "benchmark.noise"):
                args[key[10:]] = v
            else:
                plant[key[10:]] = float(v)
        if r.seed is not None and "loop.seed" not in r.params:
            args["seed"] = int(r.seed)
        args.setdefault("seed", 0)
        out.update(args=args, plant=plant)
    return out


def _absolute_paths(cfg: dict) -> dict:
    """The configuration with its file names absolute (a worker may run in another folder)."""
    from ..config import SCHEMA

    out = copy.deepcopy(cfg)
    for sec, keys in SCHEMA.items():
        if sec == "output" or sec not in out:
            continue
        for k, key in keys.items():
            v = out[sec].get(k)
            if key.path and isinstance(v, str) and v and Path(v).exists():
                out[sec][k] = str(Path(v).resolve())
            elif key.path and isinstance(v, list):
                out[sec][k] = [str(Path(x).resolve()) if isinstance(x, str) and Path(x).exists() else x for x in v]
    return out
