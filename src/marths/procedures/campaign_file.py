"""A campaign's file and its checked tables (docs/campaigns.md): ``[campaign]``, ``[set]``, ``[grid]``, ``[random]``
and ``[benchmark]``, each key and each axis checked against the base test, refused with one line naming it.
:mod:`marths.procedures.campaign` runs a campaign.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ConfigError

CAMPAIGN_KEYS = {"base", "benchmark", "name", "seed", "samples", "noise_seeds", "description"}
DISTRIBUTIONS = ("normal", "uniform", "lognormal", "benchmark")
NOISE_SEEDS = ("run", "sample", "base")
BENCHMARK_OPTIONS = {"case", "record", "scale", "duration", "noise", "compensator"}
VRTHS_PARAMS = ("b1", "b2", "a3", "k_e")
#: the indices of a run, in the table's order (a benchmark's are its criteria)
RUN_INDICES = ("npae_pct", "nrmse_pct", "nrmse_peak_pct", "tracking_indicator", "amplitude_indicator_deg",
               "fei_amplitude", "fei_phase_deg", "delay_ms", "energy_error", "peak_measured", "peak_target")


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
        base, base_file = _run_base(head.get("base"), fixed, path, where)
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


def _run_base(cfg_path, fixed: dict, path: Path | None, where: str) -> tuple[dict, str | None]:
    """The run configuration a campaign varies, validated: ``campaign.base`` (found beside the campaign file when it is
    a relative path there) or the defaults, with the ``[set]`` table merged in; and the base file's path (or None)."""
    from ..config import load_config

    base_file = None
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
    return cfg, base_file


def _benchmark_base(kind: str, opts: dict, where: str) -> dict:
    if kind == "vrths":
        from ..benchmark import vrths

        scale = vrths.SCALE
    else:
        from ..benchmark import multiaxial

        scale = multiaxial.SCALE
    base: dict[str, Any] = {"record": "elcentro", "scale": scale, "duration": None, "noise": True,
                            "compensator": "sample" if kind == "vrths" else "ff"}
    if kind == "vrths":
        base["case"] = 1
    elif "case" in opts:
        raise ConfigError(f"{where}benchmark.case applies to the vrths benchmark only")
    base.update(opts)
    if kind == "vrths":
        from ..benchmark.vrths import case_matrices

        try:
            case_matrices(base["case"])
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

    from ..config_dialect import memory_path

    parts = memory_path(key)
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
    from ..config_dialect import memory_path

    parts = memory_path(key)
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
