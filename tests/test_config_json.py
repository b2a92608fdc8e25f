"""`marths config --json`: every registered block of every kind with its declared keys, the same data `marths
config` prints as TOML comments (issue 22, item 5)."""

from __future__ import annotations

import json
import math

from helpers import run_marths

from marths import registry
from marths.assembly.builtins import ensure_registered
from marths.config import SCHEMA, describe, describe_data
from marths.keys import check_value

FIELDS = {"type", "default", "unit", "range", "choices", "optional", "help"}


def test_every_registered_block_is_listed_with_its_keys():
    ensure_registered()
    d = describe_data()
    json.dumps(d, allow_nan=False)       # strict JSON: infinities are written as "inf"
    for kind in registry.KINDS:
        section = "integrator" if kind == "integrator" else registry.SELECTORS[kind][0]
        assert set(d["blocks"][section]) == set(registry.names(kind)), kind
        for name, block in d["blocks"][section].items():
            entry = registry.get(kind, name)
            # its sub-table's keys: the block's registered option keys and the section's keys it reads
            assert set(block["keys"]) >= set(entry.keys), (kind, name)
            for key in block["keys"].values():
                assert set(key) - {"stored"} == FIELDS


def test_every_default_is_accepted_by_its_own_key():
    """An invariant, not a copy of the output: each declared default (where one is set) passes its key's own
    validation and lies inside the range the JSON states."""
    d = describe_data()
    checked = 0
    for sec, keys in SCHEMA.items():
        for name, key in keys.items():
            if key.default is None or key.validate is not None or key.registry:
                continue
            check_value(key, key.default, f"{sec}.{name}")
            if key.kind in ("float", "int") and key.lo is not None:
                assert key.default >= key.lo, (sec, name)
            checked += 1
            assert d["sections"][sec]["keys"][name]["type"] == key.kind
    assert checked > 50      # 150-odd keys have a plain default today


def test_units_are_read_from_the_meaning():
    d = describe_data()["sections"]
    assert d["loop"]["keys"]["dt"]["unit"] == "s"
    assert d["loop"]["keys"]["pace"]["unit"] is None       # a flag has no unit
    assert all(isinstance(k["help"], str) and k["help"] for s in d.values() for k in s["keys"].values())


def test_cli_json_is_the_same_data_as_the_text():
    p = run_marths("config", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    text = describe()
    for section, blocks in d["blocks"].items():
        for name, block in blocks.items():
            if block["keys"] and section != "integrator":
                assert f"[{section}.{name}]" in text
            for key in block["keys"]:
                assert key in text
    inf = [k for s in d["sections"].values() for k in s["keys"].values() if k["default"] == "inf"]
    assert all(isinstance(k["default"], str) for k in inf) and not any(
        isinstance(k["default"], float) and math.isinf(k["default"]) for s in d["sections"].values()
        for k in s["keys"].values())
