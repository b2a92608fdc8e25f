"""The crash-safe, streamed run record (issue 11, item 4): :class:`marths.store.stream.RunStream` writes the layout of
``write_run`` while the run runs, in chunks, flushed (HDF5 SWMR) so that readers see the rows flushed; a writer killed
with SIGKILL leaves a file that opens, reads as "incomplete" and holds every row up to its last flush; "completed" and
"aborted" (with the reason and the state trail) are set at close."""

import json
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

from marths.blocks import Signals
from marths.errors import ConfigError
from marths.loop.hybrid import Channel
from marths.store import read_run, write_run
from marths.store.inspect import inspect, read_record
from marths.store.run import open_readable
from marths.store.stream import RunStream, swmr_available

pytestmark = pytest.mark.skipif(not swmr_available(), reason="HDF5 without SWMR")

#: a Chapter-7-like layout: 15 channels, 80 columns (the loop's channels and five plant monitors)
WIDTHS = {"ground_accel": 1, "target": 6, "command": 6, "measured": 6, "actuator_command": 6, "actuator_stroke": 6,
          "sensor_stroke": 6, "load_cell": 6, "restoring_force": 6, "substructure_state": 2, "actuator_flow": 6,
          "servo_current": 6, "chamber_a": 6, "chamber_b": 6, "delta_p": 5}
CONFIG = {"loop": {"dt": 1e-3}, "record": {"name": "el_centro", "scale": 0.5}, "plant": {"model": "physical"}}


def layout(widths=WIDTHS) -> dict:
    return {name: Channel(Signals(tuple(f"{name}_{j}" for j in range(w)), tuple(("mm", "kN")[j % 2]
                                                                                 for j in range(w))),
                          f"the channel {name}") for name, w in widths.items()}


def content(widths, n, k0=0, k1=None, rec=None):
    """The known content: rec[name][k, j] = k + (100 i + j) / 1024 (exact in float64), time = k / 1024."""
    k1 = n if k1 is None else k1
    if rec is None:
        rec = {"time": np.zeros(n), **{name: np.zeros((n, w)) for name, w in widths.items()}}
    k = np.arange(k0, k1, dtype=float)
    rec["time"][k0:k1] = k / 1024.0
    for i, (name, w) in enumerate(widths.items()):
        rec[name][k0:k1] = k[:, None] + (100 * i + np.arange(w))[None, :] / 1024.0
    return rec


def test_columns_of_the_layout():
    assert len(WIDTHS) == 15 and sum(WIDTHS.values()) == 80


@pytest.mark.parametrize("n_max, n, chunk", [(5000, 3333, 1024), (2500, 2500, 1024), (5, 5, 1024), (700, 0, 64)])
def test_completed_reads_like_write_run(tmp_path, n_max, n, chunk):
    ch = layout()
    rec = content(WIDTHS, n_max)
    info = {"steps": n, "aborted": False, "abort_reason": "", "timing": {"step_us_median": 12.0},
            "state_trail": [{"state": "armed", "t": 0.0}, {"state": "running", "t": 0.1}, {"state": "done", "t": 3.4}]}
    metrics = {"rms_error": {"ux": 0.01}, "peak": 3.0}
    groups = {"compensator": {"arrays": {"A": np.eye(3), "B": np.ones((3, 1))}, "attrs": {"class": "LTI", "dt": 1e-3,
                                                                                         "meta": {"order": 3}}}}
    s = RunStream(tmp_path / "s.h5", ch, n_max, CONFIG, chunk_rows=chunk, info={"steps": None, "setup": {}})
    k = 0
    rng = np.random.default_rng(0)
    while k < n:
        k = min(n, k + int(rng.integers(1, 300)))
        s.write(rec, k)
        if rng.random() < 0.2:
            s.flush()
    assert s.rows == n
    out = s.close("completed", metrics=metrics, info=info, groups=groups)
    assert out == tmp_path / "s.h5"
    data = {name: rec[name][:n] for name in ("time", *WIDTHS)}
    write_run(tmp_path / "w.h5", data, CONFIG, metrics, info, ch, groups)
    a, b = read_run(tmp_path / "s.h5"), read_run(tmp_path / "w.h5")
    assert a["data"].keys() == b["data"].keys() == data.keys()
    for name in data:
        assert a["data"][name].dtype == b["data"][name].dtype
        np.testing.assert_array_equal(a["data"][name], b["data"][name])
        np.testing.assert_array_equal(a["data"][name], data[name])
    assert a["channels"] == b["channels"]
    for key in ("config", "metrics", "info", "marths_version"):
        assert a[key] == b[key], key
    assert a["embedded"].keys() == b["embedded"].keys() == {"compensator"}
    for k_, v in b["embedded"]["compensator"]["arrays"].items():
        np.testing.assert_array_equal(a["embedded"]["compensator"]["arrays"][k_], v)
    assert a["embedded"]["compensator"]["attrs"] == b["embedded"]["compensator"]["attrs"]
    # time is the dimension scale of every channel, as in write_run
    with h5py.File(tmp_path / "s.h5", "r") as h5, h5py.File(tmp_path / "w.h5", "r") as w5:
        for name in WIDTHS:
            assert list(h5[name].dims[0].keys()) == ["time"]
            if n:   # (write_run of 0 rows attaches no scale)
                assert list(w5[name].dims[0].keys()) == ["time"]
        assert h5.attrs["status"] == "completed" and h5.attrs["reason"] == ""
        st = json.loads(h5.attrs["stream"])
        assert st["rows"] == st["flushed"] == n and st["flushes"] >= 1 and st["swmr"] is True
        assert h5["target"].chunks == (min(chunk, n_max), 6) and h5["target"].compression is None
    ia, ib = inspect(tmp_path / "s.h5"), inspect(tmp_path / "w.h5")
    assert ia["kind"] == "run" and ia["status"] == "completed" and ia["reason"] is None and ia["samples"] == n
    for key in ("status", "samples", "duration_s", "channels", "config", "metrics", "run", "warnings", "version"):
        assert ia[key] == ib[key], key
    assert read_record(tmp_path / "s.h5")["status"] == "completed"


def test_readable_while_written(tmp_path):
    ch = layout()
    n_max = 20000
    rec = content(WIDTHS, n_max)
    p = tmp_path / "live.h5"
    s = RunStream(p, ch, n_max, CONFIG, info={"steps": n_max})
    with h5py.File(p, "r", swmr=True) as r:          # open before any row: the layout is there, empty
        assert r.attrs["status"] == "running" and r["target"].shape == (0, 6) and r["time"].shape == (0,)
        s.write(rec, 1500)
        s.flush()
        for name, ds in r.items():
            ds.refresh()
            assert ds.shape[0] == 1500, name
        np.testing.assert_array_equal(r["measured"][()], rec["measured"][:1500])
        np.testing.assert_array_equal(r["time"][()], rec["time"][:1500])
        for k in (1700, 2100, 4096, 5000):             # across chunk boundaries, exact and not
            s.write(rec, k)
        s.flush()
        for ds in r.values():
            ds.refresh()
        assert r["delta_p"].shape == (5000, 5)
        np.testing.assert_array_equal(r["delta_p"][()], rec["delta_p"][:5000])
        np.testing.assert_array_equal(r["time"][()], rec["time"][:5000])
    # a reader that opens it now (marths inspect, read_run, read_record) sees exactly the rows flushed
    with h5py.File(p, "r", swmr=True) as r:
        assert {ds.shape[0] for ds in r.values()} == {5000}
    d = inspect(p)
    assert d["status"] == "incomplete" and "running" in d["reason"] and d["samples"] == 5000
    got = read_run(p)
    assert all(len(v) == 5000 for v in got["data"].values())
    np.testing.assert_array_equal(got["data"]["command"], rec["command"][:5000])
    assert read_record(p)["data"]["load_cell"].shape == (5000, 6)
    s.write(rec, 6000)
    s.close("completed")
    assert inspect(p)["status"] == "completed" and inspect(p)["samples"] == 6000


CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_stream import WIDTHS, CONFIG, content, layout
    from marths.store.stream import RunStream

    n_max = 120000
    rec = {{"time": np.zeros(n_max), **{{name: np.zeros((n_max, w)) for name, w in WIDTHS.items()}}}}
    s = RunStream({path!r}, layout(), n_max, CONFIG, flush_s=0.2, chunk_rows=1024, info={{"steps": n_max}})
    print("ready", flush=True)
    k = 0
    while True:
        if k < n_max:
            k1 = min(n_max, k + 100)
            content(WIDTHS, n_max, k, k1, rec)
            s.write(rec, k1)
            k = k1
        if s.due():
            s.flush()
            print(s.flushed, flush=True)
        time.sleep(0.004)
""")


def test_sigkill_leaves_an_incomplete_record_with_every_flushed_row(tmp_path):
    from pathlib import Path

    p = tmp_path / "killed.h5"
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(tests=str(Path(__file__).parent), path=str(p)))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline().strip()
        assert first == "ready", proc.stderr.read()
        time.sleep(2.3)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    flushed = [int(x) for x in proc.stdout.read().split()]
    proc.stdout.close()
    proc.stderr.close()
    assert len(flushed) >= 5 and flushed == sorted(flushed) and flushed[-1] > 0, flushed
    last = flushed[-1]
    # the file opens (marths' readers fall back to SWMR reading: the killed writer's SWMR mark stays set)
    with open_readable(p) as h5:
        assert h5.attrs["status"] == "running"
    d = inspect(p)
    assert d["kind"] == "run" and d["status"] == "incomplete" and d["samples"] >= last
    got = read_run(p)
    n = len(got["data"]["time"])
    assert n == d["samples"] >= last
    want = content(WIDTHS, n)
    for name in ("time", *WIDTHS):
        assert got["data"][name].shape[0] == n, name
        np.testing.assert_array_equal(got["data"][name], want[name], err_msg=name)   # no garbage past n
    rec = read_record(p)
    assert rec["status"] == "incomplete" and rec["data"]["target"].shape == (n, 6)
    assert got["channels"]["actuator_flow"]["columns"] == [f"actuator_flow_{j}" for j in range(6)]


def test_a_row_never_written_reads_nan_and_is_left_out(tmp_path):
    """A reader that sees an extent before the rows' data (a cache eviction before a kill) reads the fill value NaN;
    the readers drop trailing rows whose time is NaN."""
    ch = layout({"a": 2, "b": 3})
    rec = content({"a": 2, "b": 3}, 100)
    s = RunStream(tmp_path / "x.h5", ch, 100, CONFIG, chunk_rows=16)
    s.write(rec, 48)           # three whole chunks
    s.flush()
    s._set_extent(60)          # an extent over 12 rows of a chunk not written yet (what write() does before it)
    s._h5.flush()
    with h5py.File(tmp_path / "x.h5", "r", swmr=True) as r:
        assert r["time"].shape == (60,) and np.isnan(r["time"][48:]).all() and np.isnan(r["b"][48:]).all()
    got = read_run(tmp_path / "x.h5")
    assert {len(v) for v in got["data"].values()} == {48}
    assert inspect(tmp_path / "x.h5")["samples"] == 48
    assert read_record(tmp_path / "x.h5")["data"]["b"].shape == (48, 3)
    s._set_extent(48)
    s.close("completed")
    assert len(read_run(tmp_path / "x.h5")["data"]["a"]) == 48


def test_aborted_with_the_reason_and_the_state_trail(tmp_path):
    ch = layout()
    rec = content(WIDTHS, 4000)
    trail = [{"state": "armed", "t": 0.0}, {"state": "running", "t": 0.05},
             {"state": "interlock", "t": 2.1, "why": "stroke"}, {"state": "ramp", "t": 2.1}]
    reason = "interlock: actuator X1 command 55.2 mm outside its stroke [-50, 50] mm at t = 2.1 s"
    s = RunStream(tmp_path / "a.h5", ch, 4000, CONFIG, info={"steps": 4000})
    s.write(rec, 2100)
    s.close("aborted", reason, info={"steps": 2100, "state_trail": trail}, metrics={"peak": 1.0})
    d = inspect(tmp_path / "a.h5")
    assert d["status"] == "aborted" and d["reason"] == reason and d["samples"] == 2100
    r = read_run(tmp_path / "a.h5")
    assert r["info"]["state_trail"] == trail and r["info"]["aborted"] is True and r["info"]["abort_reason"] == reason
    assert r["metrics"] == {"peak": 1.0} and len(r["data"]["time"]) == 2100
    with h5py.File(tmp_path / "a.h5", "r") as h5:
        assert h5.attrs["status"] == "aborted" and h5.attrs["reason"] == reason
    # the reason of the root attribute when info has none (an operator abort of a run closed with its own info)
    s = RunStream(tmp_path / "b.h5", ch, 4000, CONFIG)
    s.write(rec, 10)
    s.close("aborted", "operator abort", info={"aborted": True})
    assert inspect(tmp_path / "b.h5")["reason"] == "operator abort"
    # as a context manager: an exception aborts the record with it as the reason
    with pytest.raises(RuntimeError):
        with RunStream(tmp_path / "c.h5", ch, 4000, CONFIG) as s:
            s.write(rec, 300)
            raise RuntimeError("sensor NaN")
    d = inspect(tmp_path / "c.h5")
    assert d["status"] == "aborted" and d["reason"] == "RuntimeError: sensor NaN" and d["samples"] == 300
    with pytest.raises(ConfigError, match="status must be one of"):
        RunStream(tmp_path / "d.h5", ch, 10, CONFIG).close("incomplete")


def test_without_swmr_plain_flushes(tmp_path):
    ch = layout({"a": 2})
    rec = content({"a": 2}, 3000)
    s = RunStream(tmp_path / "p.h5", ch, 3000, CONFIG, swmr=False)
    s.write(rec, 2500)
    s.flush()
    s.close("completed")
    r = read_run(tmp_path / "p.h5")
    np.testing.assert_array_equal(r["data"]["a"], rec["a"][:2500])
    with h5py.File(tmp_path / "p.h5", "r") as h5:
        assert json.loads(h5.attrs["stream"])["swmr"] is False


def test_cost_of_write_and_flush(tmp_path):
    """write of 100 rows of the Chapter-7-like layout and flush, as the loop calls them (a flush every 1000 rows:
    once a second at 1 kHz). Measured on the 2 shared, loaded cores of the development host (HDF5 2.0, h5py 3.16,
    /tmp on a virtual disk): write median 0.7 us (a call that completes no chunk), p99 250-400 us (the call that
    completes a chunk: 16 chunks of 1024 rows, 650 KB), max 0.3-4.4 ms, mean 0.25-0.7 us per row; flush median
    0.4 ms (idle host) to 3.3 ms (loaded), max 0.6-8 ms, nearly all of it the kernel's write of the 16 partial
    chunks (a bare os.pwrite of 16 x 64 KB took 3 ms median on the same host loaded; H5Fflush itself ~60 us, the
    extents ~1 us). h5py slicing instead
    (resize + ds[a:b] = ...) cost ~1.1 ms per 100-row call."""
    ch = layout()
    n_max, per_call, calls = 60000, 100, 500
    rec = content(WIDTHS, n_max)
    s = RunStream(tmp_path / "cost.h5", ch, n_max, CONFIG)
    tw, tf = [], []
    for c in range(calls):
        t0 = time.perf_counter()
        s.write(rec, (c + 1) * per_call)
        tw.append(time.perf_counter() - t0)
        if c % 10 == 9:
            t0 = time.perf_counter()
            s.flush()
            tf.append(time.perf_counter() - t0)
    stats = s.stats
    s.close("completed")
    tw, tf = np.array(tw) * 1e6, np.array(tf) * 1e6
    rows = calls * per_call
    print(f"\nRunStream, 15 channels / 80 columns + time: write of {per_call} rows: median {np.median(tw):.1f} us, "
          f"p99 {np.percentile(tw, 99):.0f} us, max {tw.max():.0f} us, mean per row {tw.sum() / rows:.2f} us; "
          f"flush (every {10 * per_call} rows): median {np.median(tf):.0f} us, max {tf.max():.0f} us; "
          f"stream stats: write max {stats['write_max_s'] * 1e6:.0f} us, flush max {stats['flush_max_s'] * 1e6:.0f} us")
    assert stats["writes"] == calls and stats["flushes"] == calls // 10
    assert np.median(tw) < 2000 and tw.sum() / rows < 50 and np.median(tf) < 50_000
    np.testing.assert_array_equal(read_run(tmp_path / "cost.h5")["data"]["chamber_b"], rec["chamber_b"][:rows])
