"""The run files of docs/setups.md and docs/lti.md load, build and run, so that the documents cannot drift from the code.

A run file is a ```toml fenced block whose first line starts with ``# run file``:

* ``# run file: examples/NAME.toml`` -- the block is that example (compared key by key with the file);
* ``# run file (needs NAME)`` -- the block reads NAME, the ```json title="NAME" block of the same document.

Every run file is loaded with :func:`marths.config.load_config` and run for 1 s with ``write=False``; it must not
stop early. The option tables of the documents must name every key of the blocks' option tables.
"""

from __future__ import annotations

import re
import tomllib
import warnings
from pathlib import Path

import pytest

import marths
from marths.config import SCHEMA, load_config

ROOT = Path(__file__).resolve().parents[1]
DOCS = ("setups.md", "lti.md")
FENCE = re.compile(r"^```(\w+)([^\n]*)\n(.*?)^```\s*$", re.S | re.M)


def _blocks(doc: str):
    """(language, info string, body) of every fenced block of a document."""
    return [(m.group(1), m.group(2).strip(), m.group(3)) for m in FENCE.finditer((ROOT / "docs" / doc).read_text())]


def _run_files():
    out = []
    for doc in DOCS:
        blocks = _blocks(doc)
        files = {}
        for lang, info, body in blocks:
            m = re.match(r'title="([^"]+)"', info)
            if lang == "json" and m:
                files[m.group(1)] = body
        n = 0
        for lang, _, body in blocks:
            first = body.splitlines()[0] if body.strip() else ""
            if lang == "toml" and first.startswith("# run file"):
                n += 1
                out.append(pytest.param(doc, first, body, files, id=f"{doc}-{n}"))
    return out


RUN_FILES = _run_files()


def test_the_documents_hold_their_run_files():
    counts = {doc: sum(1 for p in RUN_FILES if p.values[0] == doc) for doc in DOCS}
    # setups.md: beam, planar3, platform; lti.md: uniaxial, coupler2, force input, Bouc-Wen, file, MIMO, per DOF
    assert counts == {"setups.md": 3, "lti.md": 7}, counts


@pytest.mark.parametrize("doc,first,body,files", RUN_FILES)
def test_run_file_loads_builds_and_runs(doc, first, body, files, tmp_path):
    m = re.match(r"# run file: (\S+)", first)
    if m:  # the block is an example of the repository: the same keys and values
        assert tomllib.loads(body) == tomllib.loads((ROOT / m.group(1)).read_text()), m.group(1)
    for name in re.findall(r"needs (\S+?)\)", first):
        assert name in files, f"{doc}: no json block titled {name}"
        (tmp_path / name).write_text(files[name])
    path = tmp_path / "run.toml"
    path.write_text(body)
    cfg = load_config(path)
    assert cfg["setup"]["kind"] in ("actuators", "coupler2", "planar3", "platform")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control's deprecation warnings
        res = marths.run(path, overrides={"record": {"duration": 1.0}, "output": {"dir": str(tmp_path / "out")}},
                         write=False)
    assert not res.aborted, res.abort_reason
    assert res.summary["steps"] >= round(1.0 / cfg["loop"]["dt"])   # 1 s of samples (both ends)
    assert res.summary["metrics"], "no tracking indices"


def _named(doc: str, key: str) -> bool:
    text = (ROOT / "docs" / doc).read_text()
    if f"`{key}`" in text:
        return True
    # the DAQ's keys are written once for every group: `<g>_lsb` stands for command_lsb, lvdt_lsb, ...
    for g in ("command", "lvdt", "sensor", "load_cell"):
        if key.startswith(g + "_") and f"`<g>_{key[len(g) + 1:]}`" in text:
            return True
    return False


def test_the_option_tables_name_every_key():
    from marths.control.lti import LTI_COMPENSATOR_KEYS
    from marths.plant.lti import LTI_PLANT_KEYS
    from marths.setup.build import ACTUATORS_KEYS, COUPLER2_KEYS, PLANAR3_KEYS

    tables = {"setups.md": [ACTUATORS_KEYS, COUPLER2_KEYS, PLANAR3_KEYS, SCHEMA["platform"]],
              "lti.md": [LTI_PLANT_KEYS, SCHEMA["daq"], LTI_COMPENSATOR_KEYS]}
    missing = [(doc, key) for doc, keys in tables.items() for table in keys for key in table
               if not _named(doc, key)]
    assert not missing, missing
