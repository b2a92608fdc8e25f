"""Campaigns on Dask (marths campaign, docs/campaigns.md): the table against an independent sequential loop of the
same runs, the same table from a local cluster and from a separately started scheduler on loopback, failures
recorded with their reason, a campaign killed midway completed by a rerun, the CLI's JSON against its schema."""

import asyncio
import io
import json
import signal
import subprocess
import threading
import time
from contextlib import redirect_stderr, redirect_stdout
from importlib import resources
from pathlib import Path

import jsonschema
import numpy as np
import pandas as pd
import pytest

from marths.procedures.campaign import load_campaign, plan, run_campaign

from helpers import start_marths

ROOT = Path(__file__).resolve().parents[1]

# the physical plant, 1 s of El Centro at 10 % (about 0.3 s a run on the shared 2-core machine); the grid's second
# tracking limit (1e-4 mm) trips the tracking interlock at once: those runs must be recorded as failed
CAMPAIGN = """
[campaign]
seed = 11
samples = 2
[set]
record.duration = 1.0
plant.model = "physical"
interlocks.tracking = "abort"
[grid]
"compensation.mode" = ["ff", "ff+fb"]
"interlocks.tracking_limit" = [100.0, 1e-4]
[random]
"plant.physical.valve_rise_time_s" = { dist = "uniform", rel = 0.1 }
"plant.physical.actuator_bulk_modulus_MPa" = { dist = "normal", rel = 0.1, seed = 5 }
"""


def write(tmp_path, text, name="camp.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The campaign on its own local cluster (2 workers, threads of this process: a cluster start of ~1 s)."""
    d = tmp_path_factory.mktemp("local")
    f = write(d, CAMPAIGN)
    res = run_campaign(f, workers=2, processes=False, output=d / "out", quiet=True, dashboard=False)
    return f, res, pd.read_parquet(res["table"])


def test_table_matches_an_independent_sequential_loop_and_failures_are_recorded(local):
    from marths import run
    from marths.config import load_config

    f, res, table = local
    assert (res["runs"], res["completed"], res["failed"], res["skipped"]) == (8, 4, 4, 0)
    assert res["completed"] + res["failed"] == res["runs"] == len(table)
    # every grid combination once per sample; the random values within their bounds, one per sample
    assert sorted(table.groupby(["compensation.mode", "interlocks.tracking_limit"]).size().tolist()) == [2] * 4
    rise = table["plant.physical.valve_rise_time_s"]
    assert rise.between(0.018 * 0.9, 0.018 * 1.1).all() and rise.nunique() == 2
    assert table["plant.physical.actuator_bulk_modulus_MPa"].nunique() == 2
    assert table["seed"].nunique() == 8            # noise_seeds = "run": one seed per run
    failed = table[table["status"] == "failed"]
    assert (failed["interlocks.tracking_limit"] == 1e-4).all() and len(failed) == 4
    assert failed["reason"].str.contains("aborted").all() and failed["reason"].str.contains("track").all()
    assert not failed["stable"].any()
    # the truth: each completed run again, built by hand from the table's own parameters, through marths.run
    c = load_campaign(f)
    ok = table[table["status"] == "completed"]
    for _, row in ok.iterrows():
        over = {"record": {"duration": 1.0}, "plant": {"model": "physical", "physical": {
                    "valve_rise_time_s": row["plant.physical.valve_rise_time_s"],
                    "actuator_bulk_modulus_MPa": row["plant.physical.actuator_bulk_modulus_MPa"]}},
                "interlocks": {"tracking": "abort", "tracking_limit": row["interlocks.tracking_limit"]},
                "compensation": {"mode": row["compensation.mode"]}, "loop": {"seed": int(row["seed"])},
                "output": {"figures": False}}
        s = run(load_config(None, over), write=False).summary
        assert not s.get("aborted")
        assert row["npae_pct"] == s["metrics"]["ux"]["npae_pct"], row["run"]
        assert row["nrmse_pct"] == s["metrics"]["ux"]["nrmse_pct"], row["run"]
        assert row["delay_ms"] == s["assessment"]["ux"]["delay_ms"], row["run"]
    # the perturbed valves and oil change the response: no two completed runs alike (4 distinct NPAEs)
    assert ok["npae_pct"].nunique() == 4
    assert {Path(p).name for p in res["figures"]} >= {f"{c.name}_stable_fraction.png",
                                                      f"{c.name}_peak_vs_scale.png", f"{c.name}_box_npae_pct.png"}
    assert res["summary"]["npae_pct"]["ff"]["max"] == ok[ok["compensator"] == "ff"]["npae_pct"].max()
    assert res["stable_fraction"] == {"ff": 0.5, "ff+fb": 0.5}


def _scheduler_thread():
    """A distributed scheduler and one worker started here, separately from the campaign, on 127.0.0.1."""
    from distributed import Scheduler, Worker

    ready: list = []
    state: dict = {}

    def main():
        async def serve():
            stop = asyncio.Event()
            state["stop"], state["loop"] = stop, asyncio.get_running_loop()
            async with Scheduler(host="127.0.0.1", port=0, dashboard_address=None) as s:
                async with Worker(s.address, nthreads=1, host="127.0.0.1", dashboard=False):
                    ready.append(s.address)
                    await asyncio.wait_for(stop.wait(), 120)

        asyncio.run(serve())

    th = threading.Thread(target=main, daemon=True)
    th.start()
    t0 = time.monotonic()
    while not ready and time.monotonic() - t0 < 30:
        time.sleep(0.05)
    assert ready, "the scheduler did not start within 30 s"
    return ready[0], lambda: (state["loop"].call_soon_threadsafe(state["stop"].set), th.join(30))


def test_a_separately_started_scheduler_gives_the_same_table(local, tmp_path):
    f, _, table = local
    address, stop = _scheduler_thread()
    try:
        assert address.startswith("tcp://127.0.0.1:")
        res = run_campaign(f, scheduler=address, output=tmp_path / "out", quiet=True, figures=False)
    finally:
        stop()
    other = pd.read_parquet(res["table"])
    assert res["workers"] == 1
    pd.testing.assert_frame_equal(table.drop(columns="wall_s"), other.drop(columns="wall_s"))


SMALL = """
[campaign]
seed = 3
samples = 3
[set]
record.duration = 0.5
[grid]
"compensation.mode" = ["ff", "none"]
[random]
"specimen.k_ux_ux" = { dist = "lognormal", rel = 0.1 }
"""


def test_a_campaign_killed_midway_is_completed_by_a_rerun_without_redoing_finished_runs(tmp_path):
    f = write(tmp_path, SMALL)
    out = tmp_path / "out"
    runs = out / "camp" / "runs"
    p = start_marths("campaign", str(f), "--workers", "0", "-q", "--no-figures", "--output", str(out),
                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    while len(list(runs.glob("run_*.json"))) < 2 and p.poll() is None and time.monotonic() - t0 < 60:
        time.sleep(0.01)
    p.send_signal(signal.SIGKILL)
    p.wait(30)
    before = {q.name: q.stat().st_mtime_ns for q in runs.glob("run_*.json")}
    assert 2 <= len(before) < 6, (len(before), p.stderr.read()[-2000:])
    res = run_campaign(f, workers=0, output=out, quiet=True, figures=False)
    assert res["skipped"] == len(before) and res["ran"] == 6 - len(before)
    assert (res["runs"], res["completed"], res["failed"]) == (6, 6, 0)
    assert {q.name: q.stat().st_mtime_ns for q in runs.glob("run_*.json") if q.name in before} == before
    table = pd.read_parquet(res["table"])
    assert (table["status"] == "completed").all() and sorted(table["run"]) == list(range(6))
    # the same table as the campaign run without a kill
    clean = run_campaign(f, workers=0, output=tmp_path / "clean", quiet=True, figures=False)
    pd.testing.assert_frame_equal(table.drop(columns="wall_s"),
                                  pd.read_parquet(clean["table"]).drop(columns="wall_s"))
    # the same campaign again: nothing to run
    again = run_campaign(f, workers=0, output=out, quiet=True, figures=False)
    assert (again["skipped"], again["ran"]) == (6, 0)
    # one sample more: the same folder, the six runs kept, two appended (sample 3's values depend on its index alone)
    f4 = write(tmp_path, SMALL.replace("samples = 3", "samples = 4"), "camp4.toml")
    more = run_campaign(f4, workers=0, output=out, name="camp", quiet=True, figures=False)
    assert more["folder"] == again["folder"] and (more["skipped"], more["ran"], more["runs"]) == (6, 2, 8)
    t8 = pd.read_parquet(more["table"])
    pd.testing.assert_frame_equal(t8.iloc[:6].drop(columns="wall_s"), table.drop(columns="wall_s"))
    assert t8["specimen.k_ux_ux"].nunique() == 4
    # another axis value is another campaign: it would take the next folder, never this one
    from marths.procedures.campaign import campaign_folder, identity

    other = load_campaign(write(tmp_path, SMALL.replace('["ff", "none"]', '["ff", "ff+fb"]'), "camp_b.toml"), "camp")
    assert identity(other) != identity(load_campaign(f)) and campaign_folder(other, out, identity(other)).name == "camp_2"


def test_a_run_that_raises_is_a_failed_run_and_the_campaign_goes_on(tmp_path):
    f = write(tmp_path, """
[set]
record.duration = 0.5
[grid]
"record.name" = ["elcentro_1940_ns", "no_such_record.AT2"]
""")
    res = run_campaign(f, workers=0, output=tmp_path / "out", quiet=True, figures=False)
    t = pd.read_parquet(res["table"]).set_index("record.name")
    assert (res["completed"], res["failed"]) == (1, 1)
    assert t.loc["elcentro_1940_ns", "status"] == "completed"
    assert "no_such_record" in t.loc["no_such_record.AT2", "reason"]


def test_vrths_campaign_draws_the_benchmarks_uncertainty_model(tmp_path):
    from marths.benchmark.vrths import NOMINAL, SIGMA

    f = write(tmp_path, """
[campaign]
benchmark = "vrths"
seed = 4
samples = 2
[benchmark]
duration = 0.5
[grid]
"compensation.mode" = ["sample"]
[random]
"benchmark.plant" = { dist = "benchmark" }
""")
    res = run_campaign(f, workers=0, output=tmp_path / "out", quiet=True, figures=False)
    t = pd.read_parquet(res["table"])
    assert res["completed"] == 2 and t["stable"].all() and np.isfinite(t["J2"]).all()
    for p in ("b1", "b2", "a3", "k_e"):   # within 5 sigma of the nominal, two different plants
        assert (abs(t[f"benchmark.{p}"] - NOMINAL[p]) < 5 * SIGMA[p]).all() and t[f"benchmark.{p}"].nunique() == 2
    assert set(res["summary"]["J2"]) == {"sample"}


def test_multiaxial_campaign_runs_the_benchmark_on_the_plants_it_draws(tmp_path):
    """benchmark = "marths": each sample's "benchmark.plant" is the seed of one perturbed_plants draw; every row is
    what the benchmark's own run_one gives on that plant with the row's noise seed (6 s of El Centro, about 1 s a
    run), and the two samples are two different plants."""
    from marths.benchmark import multiaxial as bm

    f = write(tmp_path, """
[campaign]
benchmark = "marths"
seed = 5
samples = 2
[benchmark]
duration = 6.0
[random]
"benchmark.plant" = { dist = "benchmark" }
""")
    res = run_campaign(f, workers=0, output=tmp_path / "out", quiet=True, figures=False)
    t = pd.read_parquet(res["table"])
    assert res["completed"] == 2 and t["stable"].all() and t["benchmark.plant"].nunique() == 2
    for _, row in t.iterrows():
        plant = bm.perturbed_plants(1, int(row["benchmark.plant"]))[0]
        r = bm.run_one(duration=6.0, seed=int(row["seed"]), plant=plant, compensation=bm.default_compensation(),
                       figures=False)
        for j in ("J2", "J3", "J5", "J7"):
            for ch, v in zip(bm.CHANNELS[j], r["criteria"][j]):
                assert row[f"{j}_{ch}"] == pytest.approx(float(v), rel=1e-12), (j, ch)
    assert t["J3_A1"].iloc[0] != pytest.approx(t["J3_A1"].iloc[1], rel=1e-3)    # measured 14.81 / 17.02 %
    assert set(res["summary"]["J2_A1"]) == {"ff"}


def test_cli_json_follows_its_schema_and_unknown_axes_are_one_line(tmp_path, monkeypatch):
    from marths.cli import main

    monkeypatch.chdir(tmp_path)
    write(tmp_path, SMALL.replace("samples = 3", "samples = 1"))
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(["campaign", "camp.toml", "--workers", "0", "--json", "--no-figures"])
    assert rc == 0, err.getvalue()
    d = json.loads(out.getvalue())
    schema = json.loads((resources.files("marths") / "schemas" / "campaign.json").read_text())
    jsonschema.validate(d, schema)
    assert d["runs"] == 2 and d["completed"] == 2 and d["table"] == "marths_output/camp/results.parquet"
    assert "campaign [" in err.getvalue() and "2/2 runs" in err.getvalue()      # the progress line
    write(tmp_path, SMALL.replace('"specimen.k_ux_ux"', '"plant.physical.valve_gian"'), "bad.toml")
    err = io.StringIO()
    with redirect_stdout(io.StringIO()), redirect_stderr(err):
        rc = main(["campaign", "bad.toml", "--workers", "0"])
    assert rc == 1 and err.getvalue().count("\n") == 1 and "plant.physical.valve_gian" in err.getvalue()


def test_the_example_campaigns_plan_their_runs():
    quick = plan(load_campaign(ROOT / "examples" / "campaigns" / "campaign_quick.toml"))
    assert len(quick) == 12 and len({r.id for r in quick}) == 12
    robust = load_campaign(ROOT / "examples" / "campaigns" / "campaign_robustness_physical.toml")
    assert len(plan(robust)) == 3 * 3 * 50
    vr = load_campaign(ROOT / "examples" / "campaigns" / "campaign_vrths.toml")
    assert len(plan(vr)) == 20 * len(vr.grid["compensation.mode"])


def test_an_axis_in_the_sub_table_spelling_names_the_same_key(tmp_path):
    """`"structure.sdof.f_n_hz"` (as a run file writes `[structure.sdof] f_n_hz`) and the old flat
    `"structure.f_n_hz"` give the runs the same configuration; the results keep the spelling of the file."""
    from marths.procedures.campaign_plan import task

    base = Path(__file__).resolve().parents[1] / "examples" / "lbcb_chapter7.toml"
    cfgs = {}
    for axis in ("structure.sdof.f_n_hz", "structure.f_n_hz"):
        text = f'[campaign]\nbase = "{base.as_posix()}"\nseed = 1\n[grid]\n"{axis}" = [2.0, 2.4]\n'
        path = tmp_path / f"{axis.count('.')}.toml"
        path.write_text(text)
        c = load_campaign(path)
        runs = plan(c)
        assert [r.params[axis] for r in runs] == [2.0, 2.4]
        cfgs[axis] = [task(c, r, tmp_path)["config"]["structure"] for r in runs]
    assert [s["f_n_hz"] for s in cfgs["structure.sdof.f_n_hz"]] == [2.0, 2.4]
    assert cfgs["structure.sdof.f_n_hz"] == cfgs["structure.f_n_hz"]
