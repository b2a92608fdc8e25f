"""The visa-daq driver (marths.plant.drivers.visa_daq, docs/hardware.md) against the simulated DAQ970A (pyvisa-sim).

The independent truths: the calibration's closed form x = gain V + offset and its inverse; the instrument's own
readback of its D/A outputs (``SOUR:VOLT? (@ch)``, answered by the simulator from what it holds); the volts the test
bench puts on the simulated inputs (``SIM:READ``, written here literally in the instrument's answer format, not with
the driver's code); the loop's record.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import marths
from marths.config import describe
from marths.errors import ConfigError, InterlockError
from marths.plant.drivers.visa_daq import SIMULATED_RESOURCE, VISA_DAQ_KEYS, load_calibration

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "hardware" / "visa_daq.toml"
CAL = ROOT / "examples" / "hardware" / "visa_daq_calibration.toml"
SHORT = {"record": {"duration": 2.0}}


def readings(*pairs) -> str:
    """The instrument's answer to READ? with the channel numbers on: value,channel,value,channel,..."""
    return "SIM:READ " + ",".join(f"{v:+.8E},{ch}" for v, ch in pairs)


def dac(plant, ch: int) -> float:
    """What the simulated instrument holds on a D/A channel (its own readback)."""
    return float(plant.instrument.query(f"SOUR:VOLT? (@{ch})"))


@pytest.fixture(autouse=True)
def at_home():
    """Every test starts with the simulated instrument at home: its D/A outputs at 0 V, its inputs at 0 V. (The
    simulated instrument keeps its state between sessions of one process, as the real one keeps its outputs.)"""
    import pyvisa

    from marths.plant.drivers.visa_daq import SIMULATED_DEVICE

    rm = pyvisa.ResourceManager(f"{SIMULATED_DEVICE}@sim")
    inst = rm.open_resource(SIMULATED_RESOURCE, read_termination="\n", write_termination="\n")
    for ch in (104, 105, 204, 205, 304, 305):
        inst.write(f"SOUR:VOLT 0.000000,(@{ch})")
    inst.write(readings((0.0, 101), (0.0, 102), (0.0, 103), (0.0, 104)))
    for _ in range(64):                        # drain the error queue a previous test may have left
        if inst.query("SYST:ERR?").startswith("+0"):
            break
    yield
    rm.close()


@pytest.fixture()
def plant():
    p = marths.build(EXAMPLE, SHORT).plant
    yield p
    p.close()


def test_the_plant_is_a_registered_kind_with_documented_keys(plant):
    assert isinstance(plant, marths.Plant) and plant.kind == "visa-daq"
    text = describe()
    assert "[plant.visa-daq]" in text and "visa-daq" in text.split("plant (plant.model):")[1]
    for key in VISA_DAQ_KEYS:
        assert f"\n{key} = " in text or f"\n# {key} = " in text, key
    guide = (ROOT / "docs" / "hardware.md").read_text()
    assert [k for k in VISA_DAQ_KEYS if f"`{k}`" not in guide] == []
    assert "docs/hardware.md" in (ROOT / "README.md").read_text()


def test_calibration_round_trip_is_the_identity():
    """EU -> volts -> EU is the identity (any gain sign, any offset), and volts are the closed form (x - b) / a."""
    setup = marths.build(EXAMPLE, SHORT).setup
    cal = load_calibration(CAL, setup)
    x = np.linspace(-40.0, 40.0, 161)
    for c in cal.command + cal.lvdt + cal.sensor:
        assert np.allclose(c.to_eu(c.to_volts(x)), x, rtol=0, atol=1e-12)
    c = cal.command[0]
    assert (c.channel, c.gain, c.offset) == (204, 5.0, 0.0) and float(c.to_volts(12.5)) == 2.5
    lc = cal.load_cell[1]
    assert (lc.channel, lc.unit, float(lc.to_eu(-4.0))) == (104, "kN", -10.0)
    assert [s.channel for s in cal.sensor] == [101, 102]          # no [[sensor]]: the LVDTs
    odd = {"command": [{"name": "A1", "channel": 204, "gain": -4.0, "offset": 0.3, "unit": "mm"},
                       {"name": "A2", "channel": 305, "gain": 2.0, "offset": -1.7, "unit": "mm", "volts": [-12, 12]}],
           "lvdt": [{"name": "A1", "channel": 101, "gain": 5.0, "unit": "mm"},
                    {"name": "A2", "channel": 102, "gain": 5.0, "unit": "mm"}],
           "load_cell": [{"name": "A1", "channel": 103, "gain": 2.5, "unit": "kN"},
                         {"name": "A2", "channel": 104, "gain": 2.5, "unit": "kN"}]}
    from marths.plant.drivers.visa_daq import calibration_from_tables

    cal2 = calibration_from_tables(odd, setup)
    for c in cal2.command:
        assert np.allclose(c.to_eu(c.to_volts(x)), x, rtol=0, atol=1e-12)
    assert float(cal2.command[0].to_volts(0.3 - 4.0 * 2.0)) == 2.0


def test_commands_written_are_what_the_instrument_holds(plant):
    """After each step, the simulator's readback of D/A channels 204 and 205 is the command through the calibration,
    to the 1 uV the driver writes; the volts recorded (monitor) are the unrounded closed form."""
    plant.reset()
    assert plant.idn.startswith("Keysight Technologies,DAQ970A") and plant.scan == (101, 102, 103, 104)
    assert dac(plant, 204) == 0.0 and dac(plant, 205) == 0.0                      # home is 0 V here
    rng = np.random.default_rng(3)
    worst = 0.0
    for q in rng.uniform(-40.0, 40.0, size=(25, 2)):
        plant.step(q)
        held = np.array([dac(plant, 204), dac(plant, 205)])
        assert np.array_equal(plant.command_volts, q / 5.0)
        worst = max(worst, float(np.max(np.abs(held * 5.0 - q))))
        assert np.allclose(held, np.round(q / 5.0, 6), rtol=0, atol=1e-12)
    assert worst <= 5.0 * 0.5e-6 + 1e-12                 # half a microvolt times 5 mm/V (measured: 2.5e-6 mm)
    assert plant.instrument.query("SYST:ERR?").startswith("+0")        # the instrument refused nothing


def test_offsets_and_negative_gains_reach_the_instrument():
    """A map with a negative gain and offsets (inline tables): the instrument holds (q - b) / a; reset brings a
    command that is not at home (0 V is 0.3 mm here) exactly home along its ramp."""
    over = {**SHORT, "plant": {"visa-daq": {
        "simulated": True, "home_rate": 20.0,
        "command": [{"name": "A1", "channel": 204, "gain": -4.5, "offset": 0.3, "unit": "mm"},
                    {"name": "A2", "channel": 305, "gain": 5.0, "offset": -0.2, "unit": "mm"}],
        "lvdt": [{"name": "A1", "channel": 101, "gain": 5.0, "unit": "mm"},
                 {"name": "A2", "channel": 102, "gain": 5.0, "unit": "mm"}],
        "load_cell": [{"name": "A1", "channel": 103, "gain": 2.5, "offset": -0.05, "unit": "kN"},
                      {"name": "A2", "channel": 104, "gain": 2.5, "unit": "kN"}]}}}
    p = marths.build(EXAMPLE, over).plant                 # the table replaces the file's: no calibration file
    try:
        p.reset()
        assert math.isclose(dac(p, 204), 0.3 / 4.5, abs_tol=0.5e-6) and math.isclose(dac(p, 305), 0.2 / 5.0,
                                                                                       abs_tol=1e-12)
        p.step(np.array([10.0, -7.5]))
        assert math.isclose(dac(p, 204), (10.0 - 0.3) / -4.5, abs_tol=0.5e-6)
        assert math.isclose(dac(p, 305), (-7.5 + 0.2) / 5.0, abs_tol=1e-12)
        assert p.load_cells[0] == -0.05 and p.load_cells[1] == 0.0               # 0 V: the offsets
    finally:
        p.close()


def test_readings_are_converted_through_the_calibration(plant):
    plant.reset()
    plant.instrument.write(readings((1.25, 101), (-3.5, 102), (0.8, 103), (-9.99, 104)))
    plant.step(np.zeros(2))
    assert plant.lvdt.tolist() == [5.0 * 1.25, 5.0 * -3.5]
    assert plant.sensors.tolist() == plant.lvdt.tolist()                         # the setup measures from them
    assert plant.load_cells.tolist() == [2.5 * 0.8, 2.5 * -9.99]
    assert plant.input_volts.tolist() == [1.25, -3.5, 0.8, -9.99]
    assert plant.reading_error == "" and plant.health() is None


@pytest.mark.parametrize("answer,words", [
    (((0.0, 101), (0.0, 102), (9.9e37, 103), (0.0, 104)),
     ["load cell A1", "DAQ channel 103", "+9.9e+37 V", "overload", "[-10, 10] V"]),
    (((0.0, 101), (10.5, 102), (0.0, 103), (0.0, 104)), ["lvdt A2", "DAQ channel 102", "+10.5 V", "[-10, 10] V"]),
    (((9.91e37, 101), (0.0, 102), (0.0, 103), (0.0, 104)), ["lvdt A1", "DAQ channel 101", "not-a-number"]),
    (((0.0, 101), (0.0, 103), (0.0, 102), (0.0, 104)), ["channel '103'", "(@101,102,103,104)"]),
    (((0.0, 101), (0.0, 102), (0.0, 103)), ["6 fields", "4 channels"]),
])
def test_a_bad_reading_is_nan_and_one_line(plant, answer, words):
    plant.reset()
    plant.instrument.write(readings(*answer))
    plant.step(np.zeros(2))
    line = plant.reading_error
    assert line and "\n" not in line and all(w in line for w in words), line
    assert plant.health() == ("bad-reading", line)
    if "fields" not in line and "'103'" not in line:       # a value out of range spoils its own channel only
        n_bad = sum(int(np.isnan(a).sum()) for a in (plant.lvdt, plant.sensors, plant.load_cells))
        assert n_bad == (2 if "lvdt" in line else 1)
    plant.instrument.write(readings((0.0, 101), (0.0, 102), (0.0, 103), (0.0, 104)))
    plant.step(np.zeros(2))
    assert plant.health() is None and plant.bad_samples == 1


def test_reset_refuses_an_actuator_away_from_home_and_a_command_outside_the_dac(plant):
    plant.instrument.write(readings((0.0, 101), (0.3, 102), (0.0, 103), (0.0, 104)))      # A2's LVDT at 1.5 mm
    with pytest.raises(InterlockError) as exc:
        plant.reset()
    msg = str(exc.value)
    assert "actuator A2's LVDT is at 1.5 mm" in msg and "home_tolerance = 0.5 mm" in msg and "\n" not in msg
    assert dac(plant, 205) == 0.0                                     # nothing was written
    plant.instrument.write(readings((0.0, 101), (0.0, 102), (0.0, 103), (0.0, 104)))
    plant.reset()
    plant.step(np.array([10.0, 5.0]))
    with pytest.raises(InterlockError, match=r"actuator A1's command 55 mm is 11 V on D/A channel 204, outside its "
                                             r"range \[-10, 10\] V: nothing was written"):
        plant.step(np.array([55.0, 0.0]))
    assert (dac(plant, 204), dac(plant, 205)) == (2.0, 1.0)


def _run(overrides, inject=None):
    blocks = marths.build(EXAMPLE, {**SHORT, **overrides})
    if inject is not None:
        blocks.plant.instrument = inject(blocks.plant.instrument)
    res = marths.run(blocks=blocks, write=False)
    return blocks, res


def test_a_run_through_the_loop_completes_and_the_instrument_holds_its_last_command():
    blocks, res = _run({"interlocks": {"stuck_samples": 0}})
    assert not res.aborted, res.abort_reason
    assert res.summary["steps"] >= 200 and res.summary["executive"]["trail"][-1]["to"] == "finished"
    q = res.data["actuator_command"]
    assert np.all(np.isfinite(q)) and np.ptp(q[:, 0]) > 0.1           # the commands moved
    held = np.array([dac(blocks.plant, 204), dac(blocks.plant, 205)]) * 5.0
    assert np.allclose(held, q[-1], rtol=0, atol=5.0 * 0.5e-6 + 1e-12)
    # row k of the monitor is the D/A output while sample k was taken: the command of row k - 1
    assert np.array_equal(res.data["daq_command_volts"][1:], q[:-1] / 5.0)
    blocks.plant.close()


def test_nothing_wired_trips_the_stuck_sensor_interlock_and_ramps_to_rest():
    """The dry run of the example: the inputs stay at 0 V while the commands move."""
    blocks, res = _run({})
    assert res.aborted and res.summary["executive"]["interlock"] == "stuck-sensor"
    assert res.abort_reason.startswith("sensor A1 stuck at 0 for 100 samples while the commands move")
    q = res.data["actuator_command"]
    assert np.array_equal(q[-1], q[-2])                                  # at rest
    held = np.array([dac(blocks.plant, 204), dac(blocks.plant, 205)]) * 5.0
    assert np.allclose(held, q[-1], rtol=0, atol=5.0 * 0.5e-6 + 1e-12)
    blocks.plant.close()


class _Overload:
    """The instrument, except that from the 150th scan on channel 103 reads the overload value."""

    def __init__(self, inst):
        self.inst, self.scans = inst, 0

    def write(self, text):
        return self.inst.write(text)

    def query(self, text):
        if text == "READ?":
            self.scans += 1
            if self.scans == 150:
                self.inst.write(readings((0.0, 101), (0.0, 102), (9.9e37, 103), (0.0, 104)))
        return self.inst.query(text)

    def close(self):
        self.inst.close()


def test_an_overload_during_the_run_stops_it_with_one_line():
    blocks, res = _run({"interlocks": {"stuck_samples": 0}}, inject=_Overload)
    assert res.aborted and res.summary["executive"]["interlock"] == "bad-reading"
    line = res.abort_reason
    assert "\n" not in line and line.startswith("load cell A1: DAQ channel 103 read +9.9e+37 V (the instrument's "
                                                "overload value), outside its calibrated range [-10, 10] V at t = ")
    lc = res.data["load_cell"][:, 0]
    first = int(np.flatnonzero(np.isnan(lc))[0])
    assert np.all(np.isfinite(lc[:first]))
    q = res.data["actuator_command"]
    assert np.array_equal(q[-1], q[-2]) and res.summary["executive"]["trail"][-1]["to"] == "aborted"
    report = blocks.plant.report()
    assert report["first_bad_reading"] in line and report["bad_samples"] >= 1
    blocks.plant.close()


def test_bad_input_is_one_line_and_exit_1(tmp_path, capsys):
    """Each refusal at build: one line naming the key or channel and the range, exit status 1, no traceback."""
    from marths.cli import main

    text = EXAMPLE.read_text()
    cal = CAL.read_text()
    (tmp_path / "visa_daq_calibration.toml").write_text(cal)
    (tmp_path / "unit_cal.toml").write_text(cal.replace('unit = "mm"', 'unit = "in"', 1))
    (tmp_path / "dac_cal.toml").write_text(cal.replace("channel = 205", "channel = 206"))
    (tmp_path / "group_cal.toml").write_text(cal.replace('[[command]]\nname = "A2"', '[[commandx]]\nname = "A2"'))
    (tmp_path / "gap_cal.toml").write_text(cal.replace('[[load_cell]]\nname = "A2"', '[[load_cell]]\nname = "A1"'))
    with_cal = 'calibration = "{}"'.format
    cases = {
        "pace": (text.replace("pace = false", "pace = true"), ["loop.pace = false", "not real-time"]),
        "stroke": (text.replace("[[-40.0, 40.0], [-40.0, 40.0]]", "[[-40.0, 40.0], [-60.0, 60.0]]"),
                   ["actuator A2's stroke limits [-60, 60] mm need [-12, 12] V", "5 mm/V"]),
        "unit": (text.replace(with_cal("visa_daq_calibration.toml"), with_cal("unit_cal.toml")),
                 ["unit_cal.toml", "unit 'in'", "'mm'"]),
        "group": (text.replace(with_cal("visa_daq_calibration.toml"), with_cal("group_cal.toml")),
                  ["unknown calibration group 'commandx'"]),
        "twice": (text.replace(with_cal("visa_daq_calibration.toml"), with_cal("gap_cal.toml")),
                  ["[[load_cell]] names load cell channel 'A1' twice"]),
        "dac": (text.replace(with_cal("visa_daq_calibration.toml"), with_cal("dac_cal.toml")),
                ["channel = 206 is not a D/A output", "104, 105, 204, 205, 304, 305"]),
        "daq": (text + "\n[daq]\nsensor_noise_std = 0.01\n", ["the DAQ model [daq] is for virtual plants"]),
        "key": (text.replace("nplc = 1 ", "nplc = 3 "), ["plant.visa-daq.nplc = 3 is not allowed"]),
    }
    for name, (body, words) in cases.items():
        (tmp_path / f"{name}.toml").write_text(body)
        rc = main(["run", str(tmp_path / f"{name}.toml"), "-q", "--no-figures", "--output", str(tmp_path / "out")])
        err = capsys.readouterr().err.strip()
        assert rc == 1 and "Traceback" not in err and len(err.splitlines()) == 1, (name, err)
        assert err.startswith("marths: error:") and all(w in err for w in words), (name, err)
    assert not (tmp_path / "out").exists()                      # nothing was written
    rc = main(["run", str(EXAMPLE), "--json", "-q", "--no-figures", "--duration", "2", "--output",
               str(tmp_path / "out")])
    out = capsys.readouterr()
    assert rc == 2 and "Traceback" not in out.err, out.err                   # 2: a run stopped by an interlock
    d = json.loads(out.out)
    assert d["aborted"].startswith("sensor A1 stuck at 0") and d["setup"]["dofs"] == ["x1", "x2"]
    assert d["plant_report"]["idn"].startswith("Keysight Technologies,DAQ970A")


def test_the_same_test_on_the_virtual_lab():
    """The dry run of the checklist (docs/hardware.md, section 6): the example with --plant lti runs the whole record;
    its peaks are inside the limits; with a 50 mm/s velocity limit it trips at t = 2.09 s."""
    res = marths.run(EXAMPLE, {"plant": {"model": "lti"}}, write=False)
    assert not res.aborted, res.abort_reason
    q = res.data["actuator_command"]
    rate = np.abs(np.diff(q, axis=0)).max() / 0.01
    assert res.summary["steps"] == 5375 and 100.0 < rate < 200.0          # measured 118.0 mm/s
    assert np.abs(q).max() < 40.0 and np.abs(res.data["load_cell"]).max() < 20.0   # measured 15.6 mm, 7.8 kN
    acts = {"names": ["A1", "A2"], "dofs": ["x1", "x2"], "stroke_mm": [[-40.0, 40.0], [-40.0, 40.0]],
            "force_capacity_kN": 20.0, "velocity_mm_s": 50.0}
    slow = marths.run(EXAMPLE, {"plant": {"model": "lti"}, "setup": {"actuators": acts},
                                  "record": {"duration": 3.0}}, write=False)
    assert slow.aborted and "above its limit 50 mm/s at t = 2.090 s" in slow.abort_reason


def test_the_guide_runs():
    """Every python block of docs/hardware.md, in order, in one namespace (the skeleton and its run)."""
    import re

    text = (ROOT / "docs" / "hardware.md").read_text()
    blocks = re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)
    assert len(blocks) == 2
    ns: dict = {}
    for code in blocks:
        exec(compile(code, "docs/hardware.md", "exec"), ns)
    assert not ns["res"].aborted and ns["res"].summary["steps"] == 301          # 3 s at 10 ms, both ends


def test_the_simulated_resource_and_its_error_queue():
    """The device description itself: an unknown command and a D/A value beyond +-12 V are queued as errors and the
    output keeps its value (what the driver's configure() checks after setting up the scan)."""
    import pyvisa

    from marths.plant.drivers.visa_daq import SIMULATED_DEVICE

    rm = pyvisa.ResourceManager(f"{SIMULATED_DEVICE}@sim")
    try:
        inst = rm.open_resource(SIMULATED_RESOURCE, read_termination="\n", write_termination="\n")
        inst.write("SOUR:VOLT 2.500000,(@104)")
        inst.write("SOUR:VOLT 12.500000,(@104)")
        inst.write("NOT:A:COMMAND")
        assert float(inst.query("SOUR:VOLT? (@104)")) == 2.5
        errs = [inst.query("SYST:ERR?") for _ in range(3)]
        assert errs[:2] == ['-100,"Command error"'] * 2 and errs[2].startswith("+0")
    finally:
        rm.close()
    empty = r"plant.visa-daq: the instrument TCPIP0::nowhere::inst0::INSTR gave an empty answer to \*IDN\?"
    with pytest.warns(UserWarning, match="termination"), pytest.raises(ConfigError, match=empty):
        marths.build(EXAMPLE, {**SHORT, "plant": {"visa-daq": {"simulated": True, "calibration": str(CAL),
                                                                "resource": "TCPIP0::nowhere::inst0::INSTR"}}})
