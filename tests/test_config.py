"""Configuration: defaults, TOML files, overrides and one-line errors naming the key and the allowed range."""

import pytest

from marths.config import SCHEMA, defaults, describe, load_config
from marths.errors import ConfigError


def test_defaults_are_the_chapter_7_test():
    """The defaults are the thesis's Chapter 7 test, checked against what the thesis prints, not against the
    code's own table: the reference structure's mass and damping derived from the defaults (m = k_0 / w_n^2,
    c = 2 zeta w_n m with k_0 = k^N + k^E) are the printed m = 0.019 kN s^2/mm and c = 0.023 kN s/mm (Section 7.3;
    derived 0.0190 and 0.0239: the thesis prints c to two figures, so 5 %), k^N = 2 k^E (7.13), the loop step is
    the printed 1/1000 s, the LQG weights are those of Section 6.4.6 (rho = 1e-4, q = 10, u_o = 2.58 mm,
    theta_o = 4.47 deg, sigma_u^2 = 7e-5 mm^2, sigma_theta^2 = 2e-6 deg^2), the input shaping filter is the
    Kanai-Tajimi filter of f_f = 10 Hz, zeta_f = 0.7, the output one a 3rd-order 15 Hz Butterworth, the specimen's
    K_xx is eq. (7.4)'s 0.994 kN/mm, and the default record, scaled, has a PGA of 10 % of Table 7.1's 341.69
    cm/s^2 (the record file's PGA, measured 341.7 cm/s^2)."""
    import math

    import numpy as np

    from marths.records import load_record, prepare_record

    cfg = defaults()
    s, comp = cfg["structure"], cfg["compensation"]
    w = 2 * math.pi * s["f_n_hz"]
    m = (s["k_num"] + s["k_exp"]) / w**2
    assert m == pytest.approx(0.019, rel=0.01)                                   # derived 0.01900
    assert 2 * s["zeta"] * w * m == pytest.approx(0.023, rel=0.05)              # derived 0.0239
    assert s["k_num"] == 2 * s["k_exp"] == 2.0 and s["integrator"] == "rk4" and s["model"] == "sdof"
    assert cfg["loop"]["dt"] == 1 / 1000 and cfg["setup"]["kind"] == "platform"
    assert (comp["mode"], comp["rho"], comp["q"]) == ("ff+fb", 1e-4, 10.0)
    assert (comp["u_o_mm"], comp["theta_o_deg"]) == (2.58, 4.47)
    assert (comp["sigma_u2_mm2"], comp["sigma_theta2_deg2"]) == (7e-5, 2e-6)
    assert (comp["kt_f_hz"], comp["kt_zeta"], comp["bw_f_hz"], comp["bw_order"]) == (10.0, 0.7, 15.0, 3)
    assert cfg["specimen"]["k_ux_ux"] == 0.994
    ag = prepare_record(load_record(cfg["record"]["name"]), cfg["loop"]["dt"], cfg["record"]["scale"])
    assert np.abs(ag).max() / 10.0 == pytest.approx(0.1 * 341.69, rel=0.002)   # mm/s^2 -> cm/s^2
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
