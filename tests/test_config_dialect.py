"""One configuration dialect (issue 22, item 5): every block's keys in its own sub-table ``[<section>.<name>]``; the
flat sections of earlier versions still load with one note per file, and ``marths config --upgrade`` writes the new
form, which loads to the same configuration and runs to the same metrics."""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import pytest
from helpers import run_marths

from marths import config_dialect as dialect
from marths import registry
from marths.config import NOTES, SCHEMA, defaults, describe_data, load_config
from marths.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "data" / "lbcb_chapter7.toml"     # examples/lbcb_chapter7.toml in the flat dialect
OLD = " the old spelling; write "          # the dialect's note (not that of an old choice's spelling)


def _notes(source, overrides=None) -> list[str]:
    NOTES.clear()
    load_config(source, overrides)
    out = [n for n in NOTES if OLD in n]
    NOTES.clear()
    return out


@pytest.fixture(scope="module")
def upgraded(tmp_path_factory):
    """The fixture upgraded by the command line into a folder of its own: (old, new, the command's JSON)."""
    work = tmp_path_factory.mktemp("upgrade")
    p = run_marths("config", "--upgrade", FIXTURE, "--output", work / "new.toml", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    return FIXTURE, Path(d["output"]), d


def test_the_upgraded_file_loads_to_the_same_configuration(upgraded):
    old, new, d = upgraded
    assert d["command"] == "config" and d["files"] == [str(new)] and d["changed"] and d["comments_kept"]
    assert new.name == "new.toml" and old.read_text() == FIXTURE.read_text()
    assert load_config(new) == load_config(old)
    text = new.read_text()
    data = tomllib.loads(text)
    assert data["structure"]["sdof"] == {"f_n_hz": 2.0, "zeta": 0.05, "k_exp": 1.0, "k_num": 2.0}
    assert set(data["structure"]) == {"model", "integrator", "interface", "sdof"}
    assert "k_exp = 1.0                   # kN/mm, k^E of the partition (7.13)" in text     # comments kept


def test_the_note_is_one_line_for_a_flat_file_and_none_for_the_new_one(upgraded):
    old, new, _ = upgraded
    assert _notes(old) == [f"config '{old}': [structure] f_n_hz, zeta, k_exp, k_num are the old spelling; write "
                           f"them in [structure.sdof] (marths config --upgrade {old} writes the new form)"]
    assert _notes(new) == []


def test_a_short_run_of_each_gives_the_same_metrics(upgraded, tmp_path):
    old, new, _ = upgraded
    out = {}
    for tag, path in (("old", old), ("new", new)):
        p = run_marths("run", path, "--duration", "1", "--no-figures", "--output", tmp_path / tag, "--json")
        assert p.returncode == 0, p.stderr
        assert p.stderr.count(OLD) == (1 if tag == "old" else 0), p.stderr
        out[tag] = json.loads(p.stdout)["metrics"]
    assert out["old"].keys() == out["new"].keys() and out["old"]
    for k, v in out["old"].items():
        w = out["new"][k]
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            assert (math.isnan(v) and math.isnan(w)) or abs(v - w) <= 1e-12 * max(1.0, abs(v)), k
        else:
            assert v == w, k


def test_upgrade_never_overwrites(tmp_path):
    old = tmp_path / "t.toml"
    old.write_text(FIXTURE.read_text())
    first = run_marths("config", "--upgrade", old, cwd=tmp_path)
    second = run_marths("config", "--upgrade", old, "--output", old, cwd=tmp_path)
    third = run_marths("config", "--upgrade", old, "--output", tmp_path / "t_upgraded.toml", cwd=tmp_path)
    assert first.returncode == second.returncode == third.returncode == 0, first.stderr + second.stderr
    assert first.stdout.strip().endswith("t_upgraded.toml") and second.stdout.strip().endswith("t_2.toml")
    assert third.stdout.strip().endswith("t_upgraded_2.toml")
    assert old.read_text() == FIXTURE.read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.toml", "t_2.toml", "t_upgraded.toml",
                                                          "t_upgraded_2.toml"]


def test_upgrade_refuses_a_file_that_does_not_load(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[structure]\nzeta = 2.0\n")
    p = run_marths("config", "--upgrade", bad, cwd=tmp_path)
    assert p.returncode == 1 and p.stderr.count("\n") == 1 and "structure.zeta = 2" in p.stderr, p.stderr
    assert [f.name for f in tmp_path.iterdir()] == ["bad.toml"]
    p = run_marths("config", "--upgrade", tmp_path / "missing.toml", cwd=tmp_path)
    assert p.returncode == 1 and "not found" in p.stderr and p.stderr.count("\n") == 1


def test_every_example_is_in_the_new_dialect():
    """Every run file of examples/ loads with no note of the old spelling (a campaign's base is one of them)."""
    checked = 0
    for path in sorted((ROOT / "examples").rglob("*.toml")):
        data = tomllib.loads(path.read_text())
        if "campaign" in data or "meta" in data:      # a campaign file, an instrument's calibration file
            continue
        NOTES.clear()
        load_config(path)
        assert NOTES == [], (path.name, NOTES)
        checked += 1
    NOTES.clear()
    assert checked >= 5


def test_the_example_of_the_docs_loads_with_no_note():
    text = (ROOT / "docs" / "cli.md").read_text()
    section = text[text.index("## Configuration files"):]
    block = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    cfg = load_config(tomllib.loads(block))
    assert (cfg["structure"]["f_n_hz"], cfg["structure"]["alpha"], cfg["noise"]["sensor_mm"]) == (2.0, -0.1, 0.009)
    assert cfg["compensation"]["rho"] == 1e-4 and cfg["specimen"]["k_ux_ux"] == 0.994


@pytest.mark.parametrize("text,match", [
    ("[structure.sdof]\nf_n_hzz = 2.0\n", r"unknown key 'structure\.sdof\.f_n_hzz' \(allowed in \[structure\.sdof\]: "
                                          r"f_n_hz, zeta, k_exp, k_num, m, c\)"),
    ("[structure.shear-building]\nstories = 0\n", r"structure\.shear-building\.stories = 0 is out of range"),
    ("[plant.physical]\nsubsteps = 10\nvalve_gian = 1.0\n", r"unknown key 'plant\.physical\.valve_gian'"),
    ('[compensation."ff+fb"]\nrho = -1.0\n', r"compensation\.ff\+fb\.rho = -1 is out of range"),
    ("[specimen.linear]\nyield_stress_MPa = 300.0\n", r"unknown key 'specimen\.linear\.yield_stress_MPa'"),
    ("[structure.sdof]\nzeta = 0.05\n[structure.matrices]\nzeta = 0.02\n",
     r"structure\.matrices\.zeta = 0\.02 and structure\.sdof\.zeta = 0\.05 are the one key structure\.zeta"),
    ("[structure]\nzeta = 0.05\n[structure.sdof]\nzeta = 0.04\n", r"are the one key structure\.zeta"),
    ("[structure]\nf_n_hzz = 2.0\n", r"unknown key 'structure\.f_n_hzz' \(allowed in \[structure\]: model, "),
])
def test_bad_sub_tables_are_refused_in_one_line_naming_the_key(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as exc:
        load_config(p)
    assert "\n" not in str(exc.value) and "bad.toml" in str(exc.value)


def test_a_typo_in_a_sub_table_exits_1_with_one_line(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[structure.sdof]\nzeat = 0.05\n")
    r = run_marths("run", p, "-q", "--duration", "1", "--no-figures", "--output", tmp_path)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "structure.sdof.zeat" in r.stderr, r.stderr


def test_sub_tables_land_where_the_flat_keys_do(tmp_path):
    """Whichever block is selected, every sub-table lands (a --plant or a campaign axis then finds its keys); the
    same value in two spellings is one key; a dict uses either spelling, silently."""
    p = tmp_path / "new.toml"
    p.write_text('[plant]\nmodel = "identified"\n[plant.physical]\nsubsteps = 20\nvalve_rise_time_s = 0.02\n'
                 '[plant.identified]\nsensor_mm = 0.01\n[specimen.steel-column]\nyield_stress_MPa = 300.0\n'
                 '[structure]\nintegrator = "hht"\n[structure.hht]\nalpha = -0.2\n[structure.sdof]\nzeta = 0.03\n'
                 '[structure.matrices]\nzeta = 0.03\n')
    cfg = load_config(p, {"plant": {"model": "physical"}})
    assert cfg["plant"]["substeps"] == 20 and cfg["noise"]["sensor_mm"] == 0.01
    assert cfg["plant"]["physical"]["valve_rise_time_s"] == 0.02 and "substeps" not in cfg["plant"]["physical"]
    assert cfg["specimen"]["yield_stress_MPa"] == 300.0 and cfg["structure"]["alpha"] == -0.2
    assert cfg["structure"]["zeta"] == 0.03 and "sdof" not in cfg["structure"] and "hht" not in cfg["structure"]
    assert _notes(p) == []
    flat = {"plant": {"substeps": 20}, "noise": {"sensor_mm": 0.01}, "structure": {"zeta": 0.03}}
    nested = {"plant": {"physical": {"substeps": 20}, "identified": {"sensor_mm": 0.01}},
              "structure": {"sdof": {"zeta": 0.03}}}
    assert _notes(flat) == _notes(None, nested) == []
    assert load_config(flat) == load_config(None, nested) == load_config(nested)
    assert load_config(load_config(p)) == load_config(p)          # an in-memory configuration reloads as it is


def test_flat_noise_and_shared_keys_move_to_the_selected_block(tmp_path):
    old = tmp_path / "old.toml"
    old.write_text('# a flat file\n[plant]\nmodel = "physical"   # the physics\nsubsteps = 12\n\n[noise]\n'
                   'sensor_mm = 0.012   # sensors\n\n[structure]\nmodel = "shear-building"\nzeta = 0.03\n'
                   'stories = 2\nrho_inf = 0.8\n\n[compensation]\nmode = "ff+fb"\nff_band_hz = [0.2, 15.0]\n'
                   'rho = 1e-3\n')
    note = _notes(old)
    assert len(note) == 1 and "[noise] sensor_mm" in note[0] and "[plant.physical]" in note[0]
    assert '[compensation."ff+fb"]' in note[0] and "[structure.hht]" in note[0]
    p = run_marths("config", "--upgrade", old, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    new = tmp_path / "old_upgraded.toml"
    data = tomllib.loads(new.read_text())
    assert "noise" not in data and data["plant"]["physical"] == {"substeps": 12, "sensor_mm": 0.012}
    assert data["structure"]["shear-building"] == {"zeta": 0.03, "stories": 2}
    assert data["structure"]["hht"] == {"rho_inf": 0.8}          # the first integrator that reads it
    assert data["compensation"]["ff+fb"] == {"ff_band_hz": [0.2, 15.0], "rho": 1e-3}
    assert "# the physics" in new.read_text() and "sensor_mm = 0.012   # sensors" in new.read_text()
    assert load_config(new) == load_config(old) and _notes(new) == []


def test_upgrade_elsewhere_keeps_the_file_names(tmp_path):
    """Relative file names are taken from the file's folder: written into another folder, they are rewritten."""
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    (a / "quake.txt").write_text("\n".join(str(0.01 * math.sin(0.1 * i)) for i in range(2000)) + "\n")
    (a / "old.toml").write_text('[record]\nname = "quake.txt"\n[structure]\nzeta = 0.04\n')
    p = run_marths("config", "--upgrade", a / "old.toml", "--output", b, "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    new = Path(d["output"])
    assert new == b / "old_upgraded.toml" and not d["comments_kept"]
    assert tomllib.loads(new.read_text())["record"]["name"] == "../a/quake.txt"
    assert Path(load_config(new)["record"]["name"]).resolve() == (a / "quake.txt").resolve()


def test_the_table_declares_registered_blocks_and_schema_keys():
    """Every block of the table is a registered block of its selector (or a specimen model), every key it declares
    a key of the schema, none also an option of the registered block (one key, one meaning), and a section's own
    keys are never moved."""
    cfg = defaults()
    for (sec, sel), group in dialect.GROUPS.items():
        assert sel in SCHEMA[sec] and not dialect.moved(sec, sel)
        allowed = SCHEMA[sec][sel].allowed()
        for block, keys in group.items():
            assert block in allowed, (sec, block)
            spelled = dialect.block_keys(sec, block)
            for name, (mem, key) in spelled.items():
                assert key in SCHEMA[mem] and key in cfg[mem], (block, name)
            kinds = [k for k, (s, key) in registry.SELECTORS.items() if (s, key) == (sec, sel)]
            if kinds and block in registry.names(kinds[0]):
                assert not set(spelled) & set(registry.get(kinds[0], block).keys), block
    for sec in ("record", "loop", "setup", "interlocks", "executive", "output", "site", "daq", "platform"):
        assert not any(dialect.moved(sec, k) for k in SCHEMA[sec]), sec
    own = {"model", "integrator", "interface", "interface_dofs", "iota", "rate_divisor", "force_correction"}
    assert not any(dialect.moved("structure", k) for k in own)


def test_config_json_lists_the_moved_keys_under_their_blocks():
    d = describe_data()["blocks"]
    assert set(d["structure"]["sdof"]["keys"]) == {"f_n_hz", "zeta", "k_exp", "k_num", "m", "c"}
    assert d["structure"]["sdof"]["keys"]["f_n_hz"]["stored"] == "structure.f_n_hz"
    assert d["plant"]["identified"]["keys"]["sensor_mm"]["stored"] == "noise.sensor_mm"
    assert "yield_stress_MPa" in d["specimen"]["steel-column"]["keys"]
    assert "rho" in d["compensation"]["ff+fb"]["keys"] and "rho" not in d["compensation"]["ff"]["keys"]
    assert set(d["integrator"]["hht"]["keys"]) == {"alpha", "rho_inf", "iterations"}
    stored = {b["keys"][k].get("stored") for blocks in d.values() for b in blocks.values()
              for k in b["keys"]}
    assert "noise.lvdt_mm" in stored and "structure.stories" in stored and "compensation.ff_band_hz" in stored
