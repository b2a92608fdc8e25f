"""Configuration: defaults, TOML files, overrides and one-line errors naming the key and the allowed range."""

import pytest

from marths.config import SCHEMA, defaults, describe, load_config
from marths.errors import ConfigError


def test_defaults_are_the_chapter_7_test():
    cfg = defaults()
    assert cfg["record"]["name"] == "elcentro_1940_ns" and cfg["record"]["scale"] == 0.1
    assert cfg["compensation"]["mode"] == "ff+fb" and cfg["loop"]["dt"] == 0.001
    assert cfg["structure"]["f_n_hz"] == 2.0 and cfg["structure"]["zeta"] == 0.05
    assert cfg["compensation"]["rho"] == 1e-4 and cfg["compensation"]["q"] == 10.0   # Section 6.4.6
    assert load_config() == cfg


def test_toml_file_and_overrides(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text('[record]\nname = "kob"\nscale = 0.2\n[structure]\nzeta = 0.02\n[compensation]\n'
                 'ff_band_hz = [0.5, 15]\n')
    cfg = load_config(p, {"record": {"scale": 0.05}})
    assert cfg["record"]["name"] == "kob" and cfg["record"]["scale"] == 0.05
    assert cfg["structure"]["zeta"] == 0.02 and cfg["compensation"]["ff_band_hz"] == [0.5, 15.0]


@pytest.mark.parametrize("text,match", [
    ("[recrd]\nscale = 0.1\n", r"unknown section \[recrd\]"),
    ("[record]\nscael = 0.1\n", r"unknown key 'record.scael'"),
    ("[record]\nscale = 'big'\n", r"record.scale = 'big' must be a number"),
    ("[record]\nscale = -0.1\n", r"record.scale = -0.1 is out of range \(0, 5\]"),
    ("[structure]\nzeta = 1.0\n", r"structure.zeta = 1 is out of range \[0, 1\)"),
    ("[compensation]\nmode = 'pid'\n", r"compensation.mode = 'pid' is not allowed \(one of none, ff, ff\+fb, lti"),
    ("[compensation]\nff_band_hz = [20, 5]\n", r"compensation.ff_band_hz = \[20, 5\] is out of range"),
    ("[loop]\nseed = 1.5\n", r"loop.seed = 1.5 must be an integer"),
    ("[loop]\npace = 1\n", r"loop.pace = 1 must be true or false"),
    ("[record\nscale = 1\n", r"not valid TOML"),
])
def test_bad_files_give_one_line_errors_naming_the_key(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as exc:
        load_config(p)
    assert "\n" not in str(exc.value) and "bad.toml" in str(exc.value)


def test_missing_file_and_short_duration(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="record.duration"):
        load_config(None, {"record": {"duration": 0.002}})


def test_describe_lists_every_key():
    text = describe()
    for sec, keys in SCHEMA.items():
        assert f"[{sec}]" in text
        for name in keys:
            assert name in text
