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

import copy
import hashlib
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError

CAMPAIGN_KEYS = {"base", "benchmark", "name", "seed", "samples", "noise_seeds", "description"}
DISTRIBUTIONS = ("normal", "uniform", "lognormal", "benchmark")
NOISE_SEEDS = ("run", "sample", "base")
BENCHMARK_OPTIONS = {"case", "record", "scale", "duration", "noise", "compensator"}
VRTHS_PARAMS = ("b1", "b2", "a3", "k_e")
#: the indices of a run, in the table's order (a benchmark's are its criteria)
RUN_INDICES = ("npae_pct", "nrmse_pct", "nrmse_peak_pct", "tracking_indicator", "amplitude_indicator_deg",
               "fei_amplitude", "fei_phase_deg", "delay_ms", "energy_error", "peak_measured", "peak_target")
TABLE = "results.parquet"


# ------------------------------------------------------------------------------------------------ the campaign
@dataclass
class Campaign:
    """A parsed, validated campaign file."""

    path: Path | None
    name: str
    kind: str                      # "run", "vrths" or "marths"
    base: dict                     # the validated base configuration (kind "run") or the benchmark's options
    base_file: str | None
    seed: int
    samples: int
    noise_seeds: str
    grid: dict[str, list]
    random: dict[str, dict]
    description: str = ""
    fixed: dict = field(default_factory=dict)


def _where(path) -> str:
    return f"campaign '{path}': " if path is not None else "campaign: "


def _table(data: dict, name: str, allowed, where: str) -> dict:
    """The file's table ``[name]`` (empty when absent), each of its keys one of ``allowed``: else one line naming it."""
    t = data.get(name, {})
    if not isinstance(t, dict):
        raise ConfigError(f"{where}[{name}] must be a table")
    for k in t:
        if k not in allowed:
            raise ConfigError(f"{where}unknown key '{name}.{k}' (allowed: {', '.join(sorted(allowed))})")
    return t


def load_campaign(source, name: str | None = None) -> Campaign:
    """Read and validate a campaign file (a path, or a dict of its tables). Raises ConfigError with one line."""
    path = None
    if isinstance(source, (str, Path)):
        path = Path(source)
        from ..config import read_toml

        data = read_toml(path, "campaign", _where(path))
    elif isinstance(source, dict):
        data = copy.deepcopy(source)
    else:
        raise ConfigError("a campaign is a TOML file or a dict")
    where = _where(path)
    unknown = set(data) - {"campaign", "set", "grid", "random", "benchmark"}
    if unknown:
        raise ConfigError(f"{where}unknown table [{sorted(unknown)[0]}] (allowed: [campaign], [set], [grid], "
                          "[random], [benchmark])")
    head = _table(data, "campaign", CAMPAIGN_KEYS, where)
    if "base" in head and "benchmark" in head:
        raise ConfigError(f"{where}campaign.base and campaign.benchmark exclude each other: one base test")
    seed = head.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise ConfigError(f"{where}campaign.seed = {seed!r} must be an integer in [0, 2^32)")
    noise_seeds = head.get("noise_seeds", "run")
    if noise_seeds not in NOISE_SEEDS:
        raise ConfigError(f"{where}campaign.noise_seeds = {noise_seeds!r} is not one of {', '.join(NOISE_SEEDS)}")
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        raise ConfigError(f"{where}[set] must be a table of configuration sections")
    bench = head.get("benchmark")
    base_file = None
    if bench is not None:
        if bench not in ("vrths", "marths"):
            raise ConfigError(f"{where}campaign.benchmark = {bench!r} is not one of vrths, marths")
        kind = bench
        opts = _table(data, "benchmark", BENCHMARK_OPTIONS, where)
        if fixed:
            raise ConfigError(f"{where}[set] applies to a run configuration; a benchmark's options go in [benchmark]")
        base = _benchmark_base(kind, opts, where)
    else:
        kind = "run"
        if "benchmark" in data:
            raise ConfigError(f"{where}[benchmark] needs campaign.benchmark = \"vrths\" or \"marths\"")
        from ..config import load_config

        cfg_path = head.get("base")
        if cfg_path is not None:
            if not isinstance(cfg_path, str):
                raise ConfigError(f"{where}campaign.base = {cfg_path!r} must be the path of a run configuration")
            p = Path(cfg_path)
            if not p.is_absolute() and path is not None and (path.parent / p).exists():
                p = path.parent / p
            base_file = str(p)
            try:
                cfg = load_config(p)
            except ConfigError as exc:
                raise ConfigError(f"{where}campaign.base: {exc}") from None
        else:
            cfg = load_config(None)
        if fixed:
            try:
                cfg = load_config(_deep_merge(cfg, fixed))
            except ConfigError as exc:
                raise ConfigError(f"{where}[set]: {exc}") from None
        base = cfg
    grid = data.get("grid", {})
    rand = data.get("random", {})
    if not isinstance(grid, dict) or not isinstance(rand, dict):
        raise ConfigError(f"{where}[grid] and [random] must be tables of axes")
    for key, values in grid.items():
        _check_axis(kind, base, key, where)
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where}grid axis '{key}' must be a non-empty list of values")
    for key, spec in rand.items():
        _check_axis(kind, base, key, where)
        if key in grid:
            raise ConfigError(f"{where}axis '{key}' is both in [grid] and in [random]")
        _check_distribution(kind, base, key, spec, where)
    samples = head.get("samples", 1)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(f"{where}campaign.samples = {samples!r} must be an integer >= 1")
    stem = name or head.get("name") or (path.stem if path is not None else "campaign")
    return Campaign(path, str(stem), kind, base, base_file, int(seed), int(samples), noise_seeds, grid, rand,
                    str(head.get("description", "")), fixed)


def _benchmark_base(kind: str, opts: dict, where: str) -> dict:
    if kind == "vrths":
        from ..benchmark import vrths as bm
    else:
        from ..benchmark import multiaxial as bm
    base = {"record": "elcentro", "scale": bm.SCALE, "duration": None, "noise": True,
            "compensator": "sample" if kind == "vrths" else "ff"}
    if kind == "vrths":
        base["case"] = 1
    elif "case" in opts:
        raise ConfigError(f"{where}benchmark.case applies to the vrths benchmark only")
    base.update(opts)
    if kind == "vrths":
        try:
            bm.case_matrices(base["case"])
        except ConfigError as exc:
            raise ConfigError(f"{where}benchmark.case: {exc}") from None
    _benchmark_compensation(kind, base["compensator"], where)
    return base


def _benchmark_compensation(kind: str, name: str, where: str = "") -> dict:
    from .. import registry

    if kind == "vrths" and name == "sample":
        from ..benchmark.vrths import sample_compensation

        return sample_compensation()
    if kind == "marths" and name == "ff":
        from ..benchmark.multiaxial import default_compensation

        return default_compensation()
    if not isinstance(name, str) or name not in registry.names("compensator"):
        raise ConfigError(f"{where}compensator {name!r} is not one of: "
                          f"{'sample, ' if kind == 'vrths' else ''}{', '.join(registry.names('compensator'))}")
    return {"mode": name}


_BENCH_AXES = {"record.scale": "scale", "record.name": "record", "record.duration": "duration",
               "compensation.mode": "compensator", "loop.seed": "seed"}


def _check_axis(kind: str, base: dict, key: str, where: str) -> None:
    """An axis must be a key the base test has: refuse it with one line naming the key."""
    if not isinstance(key, str) or not key:
        raise ConfigError(f"{where}axis {key!r} must be a key name")
    if kind != "run":
        allowed = list(_BENCH_AXES) + ["benchmark.plant"]
        if kind == "vrths":
            allowed += [f"benchmark.{p}" for p in VRTHS_PARAMS] + ["benchmark.case", "benchmark.noise"]
        if key not in allowed:
            raise ConfigError(f"{where}unknown axis '{key}' for the {kind} benchmark (allowed: {', '.join(allowed)})")
        return
    from .. import registry
    from ..config import BLOCK_SECTIONS, SCHEMA

    parts = key.split(".")
    sec = parts[0]
    if sec not in SCHEMA or sec == "output":
        raise ConfigError(f"{where}unknown axis '{key}': '{sec}' is not a configuration section (allowed: "
                          f"{', '.join(s for s in SCHEMA if s != 'output')})")
    if len(parts) == 2 and parts[1] in SCHEMA[sec]:
        return
    if len(parts) == 3 and sec in BLOCK_SECTIONS and parts[1] in registry.names(BLOCK_SECTIONS[sec]):
        keys = registry.get(BLOCK_SECTIONS[sec], parts[1]).keys
        if parts[2] in keys:
            return
        raise ConfigError(f"{where}unknown axis '{key}': [{sec}.{parts[1]}] has no key '{parts[2]}' (allowed: "
                          f"{', '.join(keys) if keys else 'none'})")
    raise ConfigError(f"{where}unknown axis '{key}' (a configuration key 'section.key' or a block option "
                      "'section.block.key'; 'marths config' lists them)")


def _nominal(kind: str, base: dict, key: str):
    """The base test's value of an axis (what a relative distribution is relative to)."""
    if kind == "vrths" and key.startswith("benchmark.") and key[10:] in VRTHS_PARAMS:
        from ..benchmark.vrths import NOMINAL

        return NOMINAL[key[10:]]
    if kind != "run":
        return base.get(_BENCH_AXES.get(key, key.split(".", 1)[-1]))
    parts = key.split(".")
    if len(parts) == 2:
        return base[parts[0]].get(parts[1])
    from ..config import options

    return options(base, parts[0], parts[1]).get(parts[2])


def _check_distribution(kind: str, base: dict, key: str, spec, where: str) -> None:
    if not isinstance(spec, dict) or spec.get("dist") not in DISTRIBUTIONS:
        raise ConfigError(f"{where}random axis '{key}' must be a table with dist = one of {', '.join(DISTRIBUTIONS)}")
    d = spec["dist"]
    allowed = {"normal": {"mean", "std", "rel"}, "uniform": {"low", "high", "rel"},
               "lognormal": {"median", "sigma", "rel"}, "benchmark": set()}[d] | {"dist", "seed"}
    extra = set(spec) - allowed
    if extra:
        raise ConfigError(f"{where}random axis '{key}': unknown key '{sorted(extra)[0]}' for dist = '{d}' (allowed: "
                          f"{', '.join(sorted(allowed))})")
    if d == "benchmark":
        if key != "benchmark.plant" or kind == "run":
            raise ConfigError(f"{where}random axis '{key}': dist = 'benchmark' (the benchmark's uncertainty model) "
                              "is for the axis 'benchmark.plant' of a benchmark campaign")
        return
    for k, v in spec.items():
        if k not in ("dist",) and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise ConfigError(f"{where}random axis '{key}': {k} = {v!r} must be a finite number")
    if "seed" in spec and (not float(spec["seed"]).is_integer() or spec["seed"] < 0):
        raise ConfigError(f"{where}random axis '{key}': seed = {spec['seed']!r} must be an integer >= 0")
    need = {"normal": ("mean", "std"), "uniform": ("low", "high"), "lognormal": ("median", "sigma")}[d]
    if "rel" in spec:
        if any(k in spec for k in need) or spec["rel"] < 0:
            raise ConfigError(f"{where}random axis '{key}': rel (a relative spread about the base value, >= 0) "
                              f"replaces {' and '.join(need)}")
        nom = _nominal(kind, base, key)
        if not _numeric(nom):
            raise ConfigError(f"{where}random axis '{key}': rel needs a numeric base value (it is {nom!r}); give "
                              f"{' and '.join(need)}")
    elif not all(k in spec for k in need):
        raise ConfigError(f"{where}random axis '{key}': dist = '{d}' needs {' and '.join(need)} (or rel)")
    elif d == "uniform" and not spec["low"] <= spec["high"]:
        raise ConfigError(f"{where}random axis '{key}': low must be <= high")
    elif d == "lognormal" and not spec["median"] > 0:
        raise ConfigError(f"{where}random axis '{key}': median must be > 0")


def _numeric(v) -> bool:
    if isinstance(v, list):
        return bool(v) and all(_numeric(x) for x in v)
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _deep_merge(cfg: dict, updates: dict) -> dict:
    out = copy.deepcopy(cfg)
    for k, v in updates.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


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
    runs = []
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
            spec = RunSpec(i, j, params, seed)
            spec.id = hashlib.sha256(json.dumps([base_fp, params, seed], sort_keys=True,
                                                default=str).encode()).hexdigest()[:16]
            runs.append(spec)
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
            parts = key.split(".")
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
        plant = {}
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
    common = dict(record=a["record"], scale=float(a["scale"]), compensation=comp, noise=bool(a["noise"]),
                  seed=int(a["seed"]), duration=a["duration"], output_dir=t["dir"], name=t["stem"], write=True,
                  figures=False, overwrite=True)
    if kind == "vrths":
        from ..benchmark import vrths as bm

        plant = bm.Plant(**{k: v for k, v in t["plant"].items() if k in VRTHS_PARAMS})
        r = bm.run_one(int(a.get("case", 1)), plant=plant, **common)
        crit = {j: float(v) for j, v in r["criteria"].items()}
    else:
        from ..benchmark import multiaxial as bm

        plant = bm.perturbed_plants(1, t["plant"]["seed"])[0] if "seed" in t["plant"] else None
        r = bm.run_one(plant=plant, **common)
        crit = {f"{j}_{ch}": float(v) for j, vals in r["criteria"].items()
                for ch, v in zip(bm.CHANNELS[j], vals)}
    data = r["result"].test_data
    peak = float(np.max(np.abs(data["measured"][:, 0]))) if len(data["measured"]) else float("nan")
    out = {**crit, "peak_measured": peak, "output": str(r["output"]) if r["output"] else None,
           "stable": bool(r["stable"])}
    if r["aborted"]:
        return {**out, "status": "failed", "reason": f"aborted: {r['abort_reason']}"}
    return {**out, "status": "completed", "reason": ""}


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


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        sys.stderr.write(text + "\n")
        sys.stderr.flush()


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


def _start_client(workers: int | None, scheduler: str | None, processes: bool, quiet: bool, timeout: float,
                  dashboard: bool = True):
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
    n = workers if workers is not None else len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") \
        else (os.cpu_count() or 1)
    import importlib.util

    # the dashboard needs bokeh (a dependency of marths; without it, no dashboard and a line saying so)
    dash = "127.0.0.1:0" if dashboard and importlib.util.find_spec("bokeh") is not None else None
    where = {"host": "127.0.0.1"} if processes else {}   # threads: the in-process transport, no socket at all
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=processes, dashboard_address=dash,
                           silence_logs=logging.ERROR, **where)
    return Client(cluster, timeout=timeout), cluster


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
    _write_json(folder / "campaign.json", {
        "ident": ident, "name": c.name, "kind": c.kind, "source": str(c.path) if c.path else None,
        "base": c.base_file, "seed": c.seed, "samples": c.samples, "noise_seeds": c.noise_seeds, "grid": c.grid,
        "random": c.random, "runs": len(runs)})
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
    pending = [r for r in runs if r.index not in done]
    skipped = len(done)
    t0 = time.perf_counter()
    progress = Progress(len(pending), enabled=not quiet)
    _say(quiet, f"marths campaign '{c.name}': {len(runs)} runs ({skipped} finished before, {len(pending)} to run) "
                f"in {folder}")
    results: dict[int, dict] = {}
    dashboard = None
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
        own_client = client is None
        cluster = None
        if own_client:
            client, cluster = _start_client(workers, scheduler, processes, quiet, timeout, dashboard)
        try:
            nworkers = len(client.scheduler_info(n_workers=-1).get("workers", {})) if hasattr(client, "scheduler_info") else 0
        except TypeError:
            nworkers = len(client.scheduler_info().get("workers", {}))
        try:
            dashboard = client.dashboard_link if (cluster is None or cluster.dashboard_link) else None
        except Exception:   # no dashboard (bokeh missing)
            dashboard = None
        _say(quiet, f"  Dask: {nworkers} workers at {client.scheduler.address}"
                    + (f", dashboard {dashboard}" if dashboard else " (no dashboard: pip install bokeh)"))
        from distributed import as_completed

        tasks = [task(c, r, runs_dir) for r in pending]
        futures = client.map(execute, tasks, key=[f"marths-{c.name}-{r.index:05d}-{r.id}" for r in pending],
                             pure=False, retries=0)
        index_of = {f.key: r.index for f, r in zip(futures, pending)}
        try:
            for fut in as_completed(futures):
                try:
                    row = fut.result()
                except Exception as exc:   # the worker died (killed, out of memory): the run failed
                    i = index_of[fut.key]
                    row = {"run": i, "id": by_index[i].id, "status": "failed", "stable": False, "output": None,
                           "reason": f"worker lost: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}",
                           "wall_s": float("nan")}
                finish(row)
        finally:
            if own_client:
                client.close()
                if cluster is not None:
                    cluster.close()
    wall = time.perf_counter() - t0
    rows = [results.get(r.index) or done.get(r.index) for r in runs]
    table = build_table(c, runs, rows, folder)
    table_path = folder / TABLE
    tmp = folder / (TABLE + ".tmp")
    table.to_parquet(tmp, index=False)
    os.replace(tmp, table_path)
    summary = summarize(table, c)
    figs = []
    if figures:
        from ..report.campaign import campaign_figures

        figs = campaign_figures(table, folder, c.name, indices(c, table))
    completed = int((table["status"] == "completed").sum())      # in the table: this invocation's and earlier
    failed = int((table["status"] == "failed").sum())
    return {"runs": len(runs), "completed": completed, "failed": failed, "skipped": skipped, "ran": len(pending),
            "table": str(table_path), "figures": [str(f) for f in figs], "summary": summary,
            "folder": str(folder), "dashboard": dashboard, "wall_s": wall, "workers": nworkers,
            "runs_per_s": (len(pending) / wall) if wall > 0 and pending else None, "name": c.name,
            "kind": c.kind, "stable_fraction": stable_fraction(table)}


def indices(c: Campaign, table) -> list[str]:
    """The index columns of the table."""
    if c.kind == "run":
        return [k for k in RUN_INDICES if k in table.columns]
    skip = {"run", "id", "status", "reason", "stable", "output", "wall_s", "sample", "seed", "compensator", "scale",
            "dof"}
    params = set(c.grid) | set(c.random) | {f"benchmark.{p}" for p in VRTHS_PARAMS}
    return [k for k in table.columns if k not in skip and k not in params]


def build_table(c: Campaign, runs: list[RunSpec], rows: list[dict], folder: Path):
    """One row per run: index, id, sample, noise seed, every parameter, compensator, scale, status, reason, stable,
    the indices, the record (relative to the campaign's folder) and the run's wall time."""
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


def sequential_rows(source, output: Path) -> list[dict]:
    """Every run of a campaign, one after the other in this process, without Dask or the campaign's folder logic
    (what the tests compare the campaign's table with)."""
    c = source if isinstance(source, Campaign) else load_campaign(source)
    output.mkdir(parents=True, exist_ok=True)
    return [execute(task(c, r, output)) for r in plan(c)]
