"""A Plant for a SCPI data-acquisition/switch unit over VISA: ``[plant] model = "visa-daq"`` (docs/hardware.md).

The instrument is a Keysight 34970A / 34972A / DAQ970A / DAQ973A (one SCPI dialect): its D/A outputs (the two DAC
channels s04, s05 of a 34907A / DAQM907A module in slot s) drive the servo-controller's command inputs, one per
actuator; its multiplexer (34901A / DAQM901A, ...) scans the conditioned LVDT, external-sensor and load-cell signals
as DC volts. The driver speaks to it through pyvisa, so the transport is whatever VISA offers (LAN VXI-11 / HiSLIP,
USB-TMC, GPIB); the same code runs against the simulated DAQ970A of ``daq970a.yaml`` (pyvisa-sim) with
``simulated = true``.

**Not real-time.** One step is a VISA write per actuator and one scan (tens of milliseconds at best, each reading's
integration time times the channels, plus the relays and the network), so the loop runs free (``loop.pace = false``,
refused otherwise): model time advances by ``loop.dt`` per step whatever the wall clock does -- a pseudo-dynamic
(slow) hybrid test. A real-time box is reached instead over the network (docs/network.md).

One step, :meth:`VisaDAQPlant.step` (q in the setup's actuator units):

1. volts v_i = (q_i - offset_i) / gain_i through the ``command`` calibration; a value outside the channel's output
   range (or not finite) raises :class:`~marths.errors.InterlockError` before anything is written (the build has
   checked that the setup's stroke limits map inside it, so the stroke interlock trips first);
2. ``SOUR:VOLT v,(@ch)`` per actuator (the servo-controller follows);
3. optionally wait ``settle_s`` (the actuators reach the command: the "hold" of a ramp-and-hold test);
4. ``READ?``: one scan of every input channel, answered as ``value,channel,value,channel,...`` (channel numbers on:
   the driver checks that the instrument scanned what it was told to);
5. engineering units x = gain * v + offset per channel (``lvdt``, ``sensor``, ``load_cell`` calibrations) into the
   preallocated ``lvdt``, ``sensors``, ``load_cells``. A reading outside its channel's range ``volts`` (the
   instrument's overload value +9.9E+37 included) or not finite is written as NaN and described in one line in
   :attr:`VisaDAQPlant.reading_error`; the loop's non-finite interlock (``[interlocks] non_finite``) then acts and
   quotes that line.

:meth:`VisaDAQPlant.reset` configures the scan (``CONF:VOLT:DC``, ``VOLT:DC:NPLC``, ``ROUT:SCAN``, ``FORM:READ``)
and checks the instrument's error queue, reads the DAC outputs the servo-controller is following now, refuses to
start when they or the LVDTs are more than ``home_tolerance`` from home (q = 0), ramps the commands to home at
``home_rate`` otherwise, and takes the first sample. It never sends ``*RST`` (that would set every DAC output to 0 V
at once).

The calibration map (:class:`CalibrationMap`, a TOML or JSON file or inline tables; :mod:`.visa_calibration`, its
names importable from here too) gives, per channel: the setup's channel ``name``, the instrument ``channel``,
``gain`` (engineering units per volt), ``offset`` (engineering units at 0 V), ``unit`` (must be the setup's) and
``volts`` (the valid range, V).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ...blocks import Monitor, Signals
from ...keys import INF, Key, check_options
from ...errors import ConfigError, InterlockError
# DAC_RANGE_V is re-exported (it was defined here)
from .visa_calibration import (DAC_RANGE_V, DCV_RANGES_V, GROUPS, CalibrationMap, ChannelCal,  # noqa: F401
                               calibration_from_tables, load_calibration)

__all__ = ["ChannelCal", "CalibrationMap", "VisaDAQPlant", "VISA_DAQ_KEYS", "visa_daq_factory", "load_calibration",
           "calibration_from_tables",
           "SIMULATED_DEVICE", "SIMULATED_RESOURCE", "FAMILY", "OVERLOAD_V"]

#: the simulated DAQ970A (pyvisa-sim device description shipped with marths)
SIMULATED_DEVICE = Path(__file__).with_name("daq970a.yaml")
#: its VISA resource name
SIMULATED_RESOURCE = "TCPIP0::daq970a.sim::inst0::INSTR"
#: model names of the SCPI family this driver speaks (what ``*IDN?`` must contain)
FAMILY = ("34970A", "34972A", "DAQ970A", "DAQ973A")
#: what the instrument returns for an overloaded input, and for "not a number"
OVERLOAD_V = 9.9e37
NAN_V = 9.91e37
#: integration times the instrument accepts, power-line cycles
NPLC_CHOICES = (0.02, 0.2, 1.0, 2.0, 10.0, 20.0, 100.0, 200.0)


# --------------------------------------------------------------------------------------------------------- plant
def _channel_list(channels) -> str:
    return "(@" + ",".join(str(c) for c in channels) + ")"


class VisaDAQPlant:
    """The :class:`marths.blocks.Plant` of a 34970A-family instrument (module docstring).

    ``instrument`` is an open pyvisa message-based resource (``write``, ``query``; read and write terminations
    ``"\\n"``), or any object with those two methods; ``calibration`` a :class:`CalibrationMap` for the setup whose
    declarations are given. ``dt`` is the loop's step (model time: the plant does not pace itself).
    """

    kind = "visa-daq"

    def __init__(self, instrument, calibration: CalibrationMap, dt: float, actuators: Signals,
                 sensor_channels: Signals, load_cell_channels: Signals, *, nplc: float = 1.0, settle_s: float = 0.0,
                 home_tolerance: float = 0.5, home_rate: float = 1.0, resource: str = "", resource_manager=None,
                 check_identity: bool = True):
        self.instrument = instrument
        self.calibration = calibration
        self.dt = float(dt)
        self.actuators, self.sensor_channels, self.load_cell_channels = actuators, sensor_channels, load_cell_channels
        self.nplc, self.settle_s = float(nplc), float(settle_s)
        self.home_tolerance, self.home_rate = float(home_tolerance), float(home_rate)
        self.resource = resource
        self._rm = resource_manager
        na = len(actuators)
        self.lvdt = np.zeros(na)
        self.sensors = np.zeros(len(sensor_channels))
        self.load_cells = np.zeros(len(load_cell_channels))
        cmd = calibration.command
        self._dac = tuple(c.channel for c in cmd)
        self._cmd_gain = np.array([c.gain for c in cmd])
        self._cmd_off = np.array([c.offset for c in cmd])
        self._cmd_lo = np.array([c.volts[0] for c in cmd])
        self._cmd_hi = np.array([c.volts[1] for c in cmd])
        self._writes = tuple(f"SOUR:VOLT {{:.6f}},(@{ch})" for ch in self._dac)
        self.scan = calibration.scan
        pos = {ch: i for i, ch in enumerate(self.scan)}
        #: per reading group: (array, entries, scan indices, gains, offsets, volts lo, volts hi)
        self._groups = []
        for arr, entries in ((self.lvdt, calibration.lvdt), (self.sensors, calibration.sensor),
                             (self.load_cells, calibration.load_cell)):
            self._groups.append((arr, entries, np.array([pos[c.channel] for c in entries], dtype=np.intp),
                                 np.array([c.gain for c in entries]), np.array([c.offset for c in entries]),
                                 np.array([c.volts[0] for c in entries]), np.array([c.volts[1] for c in entries])))
        #: volts last written to the D/A channels (one per actuator) and last read on each scanned channel
        self.command_volts = np.zeros(na)
        self.input_volts = np.zeros(len(self.scan))
        #: one line describing the last bad reading ("" when the last sample was good)
        self.reading_error = ""
        self.bad_samples = 0
        self.first_bad_reading = ""
        self._tokens = 2 * len(self.scan)
        self.idn = ""
        self.name = "visa-daq"
        if check_identity:
            self.identify()

    # ---- instrument -------------------------------------------------------------------------------------------
    def _query(self, text: str) -> str:
        try:
            return str(self.instrument.query(text)).strip()
        except Exception as exc:  # pyvisa's VisaIOError (timeout, lost link) and friends: one line
            raise InterlockError(f"visa-daq: the instrument {self.resource or ''} did not answer '{text}' "
                                 f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None

    def _write(self, text: str) -> None:
        try:
            self.instrument.write(text)
        except Exception as exc:
            raise InterlockError(f"visa-daq: writing '{text}' to the instrument {self.resource or ''} failed "
                                 f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None

    def identify(self) -> str:
        """``*IDN?``; refuses an instrument that is not of the SCPI family this driver speaks (:data:`FAMILY`)."""
        idn = self._query("*IDN?")
        fields = [f.strip() for f in idn.split(",")]
        model = fields[1] if len(fields) > 1 else idn
        if not idn:
            raise ConfigError(f"plant.visa-daq: the instrument {self.resource} gave an empty answer to *IDN?: is "
                              "something there, and is it a SCPI instrument?")
        if not any(m in model for m in FAMILY):
            raise ConfigError(f"plant.visa-daq: the instrument {self.resource} identifies as '{idn}', not a Keysight "
                              f"{'/'.join(FAMILY)} (the SCPI this driver speaks)")
        self.idn = idn
        self.name = f"visa-daq {model}" + (f" {fields[2]}" if len(fields) > 2 else "")
        return idn

    def errors(self) -> list[str]:
        """Drain the instrument's error queue (``SYST:ERR?``): the errors it holds, oldest first."""
        out = []
        for _ in range(32):
            e = self._query("SYST:ERR?")
            code = e.split(",", 1)[0].strip()
            try:
                if int(code) == 0:
                    break
            except ValueError:
                pass
            out.append(e)
        return out

    def configure(self) -> None:
        """Set up the scan of every input channel and check that the instrument took it."""
        self._write("*CLS")
        need = max(max(abs(c.volts[0]), abs(c.volts[1])) for c in self.calibration.inputs) \
            if self.calibration.inputs else 10.0
        rng = next(r for r in DCV_RANGES_V if r >= need)
        chans = _channel_list(self.scan)
        self._write(f"CONF:VOLT:DC {rng:g},{chans}")
        self._write(f"VOLT:DC:NPLC {self.nplc:g},{chans}")
        self._write(f"ROUT:SCAN {chans}")
        for cmd in ("FORM:READ:CHAN ON", "FORM:READ:TIME OFF", "FORM:READ:UNIT OFF", "FORM:READ:ALAR OFF",
                    "TRIG:SOUR IMM", "TRIG:COUN 1"):
            self._write(cmd)
        errs = self.errors()
        if errs:
            raise InterlockError(f"visa-daq: the instrument refused the scan configuration of {chans}: "
                                 f"{'; '.join(errs)}")

    def dac_outputs(self) -> np.ndarray:
        """The volts the D/A channels put out now (``SOUR:VOLT? (@ch)``: the instrument's own readback)."""
        out = np.empty(len(self._dac))
        for i, ch in enumerate(self._dac):
            text = self._query(f"SOUR:VOLT? (@{ch})")
            try:
                out[i] = float(text)
            except ValueError:
                raise InterlockError(f"visa-daq: 'SOUR:VOLT? (@{ch})' answered '{text}', not a number") from None
        return out

    def close(self) -> None:
        """Close the VISA session (and the resource manager the factory opened)."""
        for obj in (self.instrument, self._rm):
            fn = getattr(obj, "close", None)
            if callable(fn):
                try:
                    fn()
                except Exception:
                    pass

    # ---- the Plant contract -----------------------------------------------------------------------------------
    def reset(self) -> None:
        """Configure the scan, check that the actuators are at home (within ``home_tolerance``), bring the commands
        exactly home at ``home_rate`` and take the first sample; a bad reading or an actuator away from home is one
        :class:`InterlockError` line (nothing has moved beyond the tolerance)."""
        self.bad_samples, self.first_bad_reading = 0, ""
        self.configure()
        v_now = self.dac_outputs()
        q_now = self._cmd_gain * v_now + self._cmd_off
        self._sample()
        if self.reading_error:
            raise InterlockError(f"visa-daq: bad reading at reset: {self.reading_error}")
        names, units = self.actuators.names, self.actuators.units
        for what, x in (("command (its D/A output)", q_now), ("LVDT", self.lvdt)):
            far = np.flatnonzero(np.abs(x) > self.home_tolerance)
            if far.size:
                i = int(far[0])
                raise InterlockError(
                    f"visa-daq: actuator {names[i]}'s {what} is at {x[i]:.4g} {units[i]}, more than "
                    f"plant.visa-daq.home_tolerance = {self.home_tolerance:g} {units[i]} from home (0): bring it home "
                    "with the servo-controller, or make its present position home in the calibration (offset)")
        dist = float(np.max(np.abs(q_now))) if len(q_now) else 0.0
        n = max(1, int(math.ceil(dist / self.home_rate / 0.02))) if dist > 0.0 else 1
        q = np.empty(len(q_now))
        for j in range(n):  # the commands home along a ramp of at most home_rate, 50 writes per second
            np.multiply(q_now, 1.0 - (j + 1) / n, out=q)
            self._write_commands(q)
            if j + 1 < n:
                time.sleep(0.02)
        if self.settle_s > 0.0:
            time.sleep(self.settle_s)
        self._sample()
        if self.reading_error:
            raise InterlockError(f"visa-daq: bad reading at reset: {self.reading_error}")

    def step(self, q: np.ndarray) -> None:
        """Write the commands q for the coming sample, wait ``settle_s``, scan: the arrays hold the next sample."""
        self._write_commands(q)
        if self.settle_s > 0.0:
            time.sleep(self.settle_s)
        self._sample()

    def monitors(self) -> dict:
        """The raw volts, recorded beside the engineering units (a later recalibration needs nothing else)."""
        return {"daq_command_volts": Monitor(self.command_volts, Signals(self.actuators.names, "V"),
                                             "volts written to the D/A channel of each actuator"),
                "daq_input_volts": Monitor(self.input_volts, Signals(tuple(f"ch{c}" for c in self.scan), "V"),
                                           "volts read on each scanned input channel")}

    def health(self):
        """None while the last sample was good, else ``("bad-reading", reason)``: the loop's plant-health interlock
        (``[interlocks] plant_health``) acts on it with that one line (the readings are NaN as well, so a loop
        without that interlock stops on the non-finite one)."""
        return ("bad-reading", self.reading_error) if self.reading_error else None

    def report(self) -> dict:
        """What the record keeps about the instrument: identity, resource, scan list, calibration, bad samples."""
        return {"idn": self.idn, "resource": self.resource, "scan": list(self.scan), "dac": list(self._dac),
                "calibration": self.calibration.source, "bad_samples": self.bad_samples,
                "first_bad_reading": self.first_bad_reading}

    # ---- internals --------------------------------------------------------------------------------------------
    def _write_commands(self, q) -> None:
        v = self.command_volts
        np.subtract(q, self._cmd_off, out=v)
        v /= self._cmd_gain
        for i in range(len(v)):
            if not (self._cmd_lo[i] <= v[i] <= self._cmd_hi[i]):   # also NaN
                c = self.calibration.command[i]
                raise InterlockError(f"visa-daq: actuator {c.name}'s command {float(q[i]):.4g} {c.unit} is "
                                     f"{v[i]:.4g} V on D/A channel {c.channel}, outside its range [{c.volts[0]:g}, "
                                     f"{c.volts[1]:g}] V: nothing was written")
        for i, fmt in enumerate(self._writes):
            self._write(fmt.format(v[i]))

    def _sample(self) -> None:
        """One scan: ``READ?`` -> input volts -> engineering units, NaN (and :attr:`reading_error`) where bad."""
        text = self._query("READ?")
        tokens = text.split(",")
        vin = self.input_volts
        err = ""
        if len(tokens) != self._tokens:
            vin[:] = np.nan
            err = (f"READ? answered {len(tokens)} fields, the scan of {len(self.scan)} channels "
                   f"{_channel_list(self.scan)} gives {self._tokens} (value,channel pairs): '{text[:80]}'")
        else:
            for i, ch in enumerate(self.scan):
                try:
                    vin[i] = float(tokens[2 * i])
                    tag = int(float(tokens[2 * i + 1]))
                except ValueError:
                    vin[i], tag = np.nan, -1
                if tag != ch:
                    vin[:] = np.nan
                    err = (f"READ? field {2 * i + 2} is channel '{tokens[2 * i + 1].strip()}', the scan's channel "
                           f"{i + 1} is {ch}: the instrument did not scan {_channel_list(self.scan)}")
                    break
        for arr, entries, idx, gain, off, lo, hi in self._groups:
            v = vin[idx]
            np.multiply(gain, v, out=arr)
            arr += off
            bad = ~((v >= lo) & (v <= hi))          # out of range, overload and NaN
            if bad.any():
                arr[bad] = np.nan
                if not err:
                    c = entries[int(np.flatnonzero(bad)[0])]
                    x = float(v[int(np.flatnonzero(bad)[0])])
                    what = (" (the instrument's not-a-number)" if abs(x) >= NAN_V
                            else " (the instrument's overload value)" if abs(x) >= OVERLOAD_V
                            else "" if math.isfinite(x) else " (not a number)")
                    err = (f"{c.group.replace('_', ' ')} {c.name}: DAQ channel {c.channel} read {x:+.6g} V"
                           f"{what}, outside its calibrated range [{c.volts[0]:g}, {c.volts[1]:g}] V")
        self.reading_error = err
        if err:
            self.bad_samples += 1
            self.first_bad_reading = self.first_bad_reading or err


# ------------------------------------------------------------------------------------------------------ factory
def _groups_check(group: str):
    def check(value, full):
        if isinstance(value, dict):
            value = [value]
        if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
            raise ConfigError(f"{full} must be an array of tables ([[{full}]]), one per channel: name, channel, gain, "
                              "offset, unit, volts")
        return value
    return check


def _nplc(value, full):
    if float(value) not in NPLC_CHOICES:
        raise ConfigError(f"{full} = {value:g} is not allowed (one of {', '.join(f'{c:g}' for c in NPLC_CHOICES)})")
    return float(value)


_CAL_DOC = ("inline calibration of the {w}: an array of tables [[plant.visa-daq.{g}]], one per channel, each name "
            "(the setup's channel), channel (instrument channel), gain (unit/V), offset (unit at 0 V, default 0), unit "
            "(the setup's), volts ([low, high] valid range, default [-10, 10])")

VISA_DAQ_KEYS: dict[str, Key] = {
    "resource": Key("str", None, "VISA resource name of the instrument, e.g. TCPIP0::192.168.1.50::inst0::INSTR "
                    "(default with simulated = true: the simulated DAQ970A's)", optional=True),
    "simulated": Key("bool", False, "talk to the simulated DAQ970A shipped with marths (pyvisa-sim: "
                     "marths/plant/drivers/daq970a.yaml) instead of an instrument: a dry run of the protocol"),
    "visa_library": Key("str", "", "pyvisa backend: empty for the installed VISA library (IVI / NI-VISA), '@py' for "
                        "pyvisa-py; unused when simulated"),
    "calibration": Key("str", None, "calibration map file, TOML or JSON, with the tables [[command]], [[lvdt]], "
                       "[[sensor]] (optional: the LVDTs), [[load_cell]] (keys as the inline tables below) and an "
                       "optional [meta]; replaces the inline tables", optional=True, path=True),
    "command": Key("any", None, _CAL_DOC.format(w="actuator commands (D/A channels 104, 105, 204, 205, 304, 305)",
                                                g="command"), optional=True, validate=_groups_check("command")),
    "lvdt": Key("any", None, _CAL_DOC.format(w="LVDTs, one per actuator", g="lvdt"), optional=True,
                validate=_groups_check("lvdt")),
    "sensor": Key("any", None, _CAL_DOC.format(w="external sensors (default: the LVDTs, when the setup has as many "
                                                 "sensor channels as actuators)", g="sensor"), optional=True,
                  validate=_groups_check("sensor")),
    "load_cell": Key("any", None, _CAL_DOC.format(w="load cells", g="load_cell"), optional=True,
                     validate=_groups_check("load_cell")),
    "nplc": Key("float", 1.0, "integration time of each DC-voltage reading, power-line cycles (1 or more rejects "
                "mains hum; 0.02 is the fastest); one of 0.02, 0.2, 1, 2, 10, 20, 100, 200", 0.02, 200.0,
                validate=_nplc),
    "settle_s": Key("float", 0.0, "wait between writing the commands and the scan, s (the actuators reach the "
                    "command: the hold of a ramp-and-hold pseudo-dynamic test)", 0.0, 60.0),
    "timeout_ms": Key("int", 5000, "VISA timeout of one query, ms", 10, 600000),
    "home_tolerance": Key("float", 0.5, "largest |command| and |LVDT| at reset, actuator units: further from home (0) "
                          "the test does not start", 0.0, INF, lo_open=True),
    "home_rate": Key("float", 1.0, "rate of the ramp that brings the commands exactly home at reset, actuator "
                     "units/s", 0.0, INF, lo_open=True),
}


def _open(opts: dict, where: str):
    """(resource manager, instrument, resource name) of the options; every failure is one ConfigError line."""
    try:
        import pyvisa
    except ImportError:
        raise ConfigError(f"{where}: plant.model = 'visa-daq' needs pyvisa (pip install 'marths[hardware]'; "
                          "pyvisa-sim too for simulated = true)") from None
    resource = opts["resource"]
    if opts["simulated"]:
        try:
            import pyvisa_sim  # noqa: F401
        except ImportError:
            raise ConfigError(f"{where}.simulated = true needs pyvisa-sim (pip install pyvisa-sim)") from None
        library = f"{SIMULATED_DEVICE}@sim"
        resource = resource or SIMULATED_RESOURCE
    else:
        library = opts["visa_library"]
        if not resource:
            raise ConfigError(f"{where}.resource must be set: the VISA resource name of the instrument, e.g. "
                              "TCPIP0::192.168.1.50::inst0::INSTR (or simulated = true for the simulated DAQ970A)")
    try:
        rm = pyvisa.ResourceManager(library) if library else pyvisa.ResourceManager()
    except Exception as exc:
        raise ConfigError(f"{where}.visa_library = '{library}': no VISA library could be loaded "
                          f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}); '@py' uses "
                          "pyvisa-py") from None
    try:
        inst = rm.open_resource(resource, read_termination="\n", write_termination="\n",
                                timeout=opts["timeout_ms"])
    except Exception as exc:
        rm.close()
        raise ConfigError(f"{where}.resource = '{resource}': the instrument could not be opened "
                          f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    return rm, inst, resource


def visa_daq_factory(options: dict, ctx) -> VisaDAQPlant:
    """Registry factory: the [plant.visa-daq] table -> :class:`VisaDAQPlant` for the setup of ``ctx``."""
    from ..daqmodel import daq_enabled

    where = "plant.visa-daq"
    opts = check_options(VISA_DAQ_KEYS, options, where)
    cfg = ctx.config
    if cfg["loop"]["pace"]:
        raise ConfigError("plant.model = 'visa-daq' is not real-time (each step is VISA writes and a scan, tens of "
                          "ms): set loop.pace = false, a pseudo-dynamic test (a real-time box: docs/network.md)")
    if daq_enabled(cfg):
        raise ConfigError("plant.model = 'visa-daq' reads a real instrument: the DAQ model [daq] is for virtual "
                          "plants (remove [daq])")
    if cfg.get("faults"):
        raise ConfigError("plant.model = 'visa-daq' drives hardware: [[faults]] are injected into virtual plants only "
                          "(remove them)")
    setup = ctx.setup
    for decl in ("actuators", "sensor_channels", "load_cell_channels", "stroke_limits"):
        if getattr(setup, decl, None) is None:
            raise ConfigError(f"{where}: the setup declares no {decl}")
    inline = {g: opts[g] for g, _, _ in GROUPS if opts[g] is not None}
    if opts["calibration"]:
        if inline:
            raise ConfigError(f"{where}: give the calibration either as a file (calibration) or as inline tables "
                              f"({', '.join(inline)}), not both")
        cal = load_calibration(opts["calibration"], setup, f"{where}: ")
    elif inline:
        cal = calibration_from_tables(inline, setup, f"{where}: ")
    else:
        raise ConfigError(f"{where}.calibration must be set (a TOML/JSON calibration map), or the inline tables "
                          f"[[{where}.command]], [[{where}.lvdt]], [[{where}.load_cell]]")
    lim = np.asarray(setup.stroke_limits, dtype=float)
    for i, c in enumerate(cal.command):
        lo, hi = lim[i]
        a = setup.actuators.names[i]
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ConfigError(f"{where}: actuator {a} has no finite stroke limits: the stroke interlock must keep its "
                              "command inside the D/A range (set the setup's stroke limits)")
        v = sorted(float(x) for x in c.to_volts([lo, hi]))
        if v[0] < c.volts[0] - 1e-9 or v[1] > c.volts[1] + 1e-9:
            raise ConfigError(f"{where}: actuator {a}'s stroke limits [{lo:g}, {hi:g}] {c.unit} need [{v[0]:.4g}, "
                              f"{v[1]:.4g}] V through its command calibration ({c.describe()}), beyond its output "
                              "range: narrow the stroke limits or fix the calibration")
    rm, inst, resource = _open(opts, where)
    try:
        plant = VisaDAQPlant(inst, cal, ctx.dt, setup.actuators, setup.sensor_channels, setup.load_cell_channels,
                             nplc=opts["nplc"], settle_s=opts["settle_s"], home_tolerance=opts["home_tolerance"],
                             home_rate=opts["home_rate"], resource=resource, resource_manager=rm)
        if opts["simulated"]:  # nothing is wired to the simulated inputs: every one reads 0 V
            inst.write("SIM:READ " + ",".join(f"+0.00000000E+00,{ch}" for ch in plant.scan))
    except InterlockError as exc:
        rm.close()
        raise ConfigError(str(exc)) from None
    except BaseException:
        rm.close()
        raise
    ctx.info["visa_daq"] = {"resource": resource, "idn": plant.idn, "simulated": opts["simulated"],
                            "calibration": cal.source, "scan": list(plant.scan)}
    return plant
