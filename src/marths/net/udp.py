"""The real-time network target: a plant served in another process (or on a lab's real-time box) over UDP.

Protocol version 1, specified byte by byte in docs/network.md (every datagram: a 24-byte header, then the message's
body; little-endian throughout; no datagram carries a non-finite number)::

    offset  size  field
    0       4     magic  b"MRTH"
    4       2     version (uint16) = 1
    6       1     type (uint8): 1 hello, 2 welcome, 3 command, 4 reading, 5 bye, 6 error
    7       1     flags (uint8) = 0
    8       4     session (uint32): chosen by the client in its hello, echoed by the target
    12      4     seq (uint32): 0 in a hello/welcome and the reading after the reset; 1, 2, ... per command
    16      8     t_ns (uint64): the sender's monotonic clock, ns

* :class:`TargetServer` serves any :class:`marths.blocks.Plant` (``marths target``): a hello resets the plant and is
  answered with a welcome (dt, channel counts, names and units) and the first reading; each command is applied for
  one sample and answered with the reading after it and a status word. Fault injection (drop, delay) rehearses a bad
  network.
* :class:`NetworkPlant` is the client behind the Plant contract (``[plant] model = "network"``): it builds its
  declarations from the welcome, sends one command per ``step(q)`` and waits for its reading at most ``timeout``; a
  sample without a fresh reading keeps the last good values, is counted (lost or late), and ``stale_limit``
  consecutive ones make :meth:`NetworkPlant.health` report ``stale-data``: the loop's plant-health interlock holds.

Both sides refuse a malformed datagram (wrong magic, version, type, size, session, or a NaN) with one line naming
what is wrong, and go on.
"""

from __future__ import annotations

import collections
import gc
import math
import random
import select
import socket
import struct
import sys
import time

import numpy as np

from ..blocks import Monitor, Signals
from ..keys import Key
from ..errors import ConfigError, MarthsError

VERSION = 1
MAGIC = b"MRTH"
HELLO, WELCOME, COMMAND, READING, BYE, ERROR = 1, 2, 3, 4, 5, 6
TYPE_NAMES = {HELLO: "hello", WELCOME: "welcome", COMMAND: "command", READING: "reading", BYE: "bye",
              ERROR: "error"}

HEADER = struct.Struct("<4sHBBIIQ")          # magic, version, type, flags, session, seq, t_ns      24 bytes
HELLO_BODY = struct.Struct("<IIQ")           # timeout_us, flags, samples_hint                      16 bytes
WELCOME_BODY = struct.Struct("<dHHHHI")      # dt_s, n_act, n_sens, n_lc, text_len, status          20 bytes
READING_BODY = struct.Struct("<QII")         # echo_ns, status, reserved                            16 bytes
ERROR_BODY = struct.Struct("<HH")            # code, text_len                                        4 bytes
HELLO_SIZE = HEADER.size + HELLO_BODY.size
MAX_DATAGRAM = 65507                         # the largest UDP payload over IPv4

# status word of a reading (and of a welcome)
ST_OK = 1 << 0            # the command of this seq was applied; the readings are the sample after it
ST_INTERLOCK = 1 << 1     # the target's own interlock: its readings cannot be trusted (the client holds)
ST_SATURATED = 1 << 2     # a command was outside the target's stroke limits and was clipped to them
ST_REPEATED = 1 << 3      # a repeated seq: not applied again, the readings sent for it the first time
ST_RESET = 1 << 4         # the first reading after the hello's reset (seq 0)
ST_FAULTS = 1 << 5        # the target's fault injection is active (a rehearsal)
STATUS_BITS = {ST_OK: "ok", ST_INTERLOCK: "interlock", ST_SATURATED: "saturated", ST_REPEATED: "repeated",
               ST_RESET: "reset", ST_FAULTS: "faults"}

# error codes (an error message's body)
E_MAGIC, E_VERSION, E_TYPE, E_SIZE, E_NONFINITE, E_SESSION, E_TEXT = 1, 2, 3, 4, 5, 6, 7
ERROR_NAMES = {E_MAGIC: "magic", E_VERSION: "version", E_TYPE: "type", E_SIZE: "size", E_NONFINITE: "non-finite",
               E_SESSION: "session", E_TEXT: "text"}

DEFAULT_PORT = 47300


class ProtocolError(MarthsError):
    """A datagram that does not follow the protocol; ``code`` is its error code (docs/network.md)."""

    def __init__(self, code: int, text: str):
        super().__init__(text)
        self.code = int(code)


def status_text(status: int) -> str:
    """The names of the bits set in a status word: ``"ok|saturated"``."""
    names = [n for b, n in STATUS_BITS.items() if status & b]
    unknown = status & ~sum(STATUS_BITS)
    if unknown:
        names.append(f"0x{unknown:x}")
    return "|".join(names) or "none"


def parse_target(text: str, where: str = "plant.network.target") -> tuple[str, int]:
    """``HOST:PORT`` -> (host, port); one line naming the key when it is not one."""
    if not isinstance(text, str) or text.count(":") != 1:
        raise ConfigError(f"{where} = {text!r} must be HOST:PORT (e.g. 127.0.0.1:{DEFAULT_PORT})")
    host, port = text.rsplit(":", 1)
    try:
        p = int(port)
    except ValueError:
        raise ConfigError(f"{where} = {text!r}: the port must be an integer in [1, 65535]") from None
    if not 1 <= p <= 65535:
        raise ConfigError(f"{where} = {text!r}: the port {p} is out of range [1, 65535]")
    if not host or any(c.isspace() for c in host):
        raise ConfigError(f"{where} = {text!r}: the host is empty or has spaces")
    return host, p


def _target_key(value, full):
    parse_target(value, full)
    return value


def _design_key(value, full):
    if value in ("auto", "none"):
        return value
    from .. import registry

    names = [n for n in registry.names("plant") if n != "network"]
    if value not in names:
        raise ConfigError(f"{full} = '{value}' is not allowed (one of auto, none, {', '.join(names)})")
    return value


#: the option table [plant.network]
NETWORK_KEYS = {
    "target": Key("str", f"127.0.0.1:{DEFAULT_PORT}", "HOST:PORT of the target: 'marths target', or a lab's "
                  "real-time box speaking docs/network.md", validate=_target_key),
    "timeout_ms": Key("float", None, "time-out of each reading, ms (default: one loop step); a reading that comes "
                      "later is late, and its sample stale (the last good readings kept)", 0.0, 10000.0,
                      lo_open=True, optional=True),
    "stale_limit": Key("int", 10, "consecutive stale samples (no fresh reading within the time-out) that trip the "
                       "stale-data interlock (interlocks.plant_health)", 1, 10**6),
    "hello_timeout_s": Key("float", 2.0, "time to wait for the target's welcome, s (the hello is repeated every "
                           "0.1 s)", 0.0, 60.0, lo_open=True),
    "design": Key("str", "auto", "model a model-based compensator is designed on: auto (the registered plant the "
                  "target names, built here from this configuration, never stepped), none, or a registered plant",
                  validate=_design_key),
}


# ------------------------------------------------------------------------------------------------------- messages
def pack_header(buf, typ: int, session: int, seq: int, t_ns: int, offset: int = 0) -> None:
    HEADER.pack_into(buf, offset, MAGIC, VERSION, typ, 0, session & 0xFFFFFFFF, seq & 0xFFFFFFFF,
                     t_ns & 0xFFFFFFFFFFFFFFFF)


def hello(session: int, timeout_us: int = 0, samples_hint: int = 0, t_ns: int = 0) -> bytes:
    buf = bytearray(HELLO_SIZE)
    pack_header(buf, HELLO, session, 0, t_ns)
    HELLO_BODY.pack_into(buf, HEADER.size, min(int(timeout_us), 0xFFFFFFFF), 0, max(0, int(samples_hint)))
    return bytes(buf)


def error(code: int, text: str, session: int = 0, seq: int = 0) -> bytes:
    raw = text.encode("utf-8")[:1024]
    buf = bytearray(HEADER.size + ERROR_BODY.size + len(raw))
    pack_header(buf, ERROR, session, seq, time.monotonic_ns())
    ERROR_BODY.pack_into(buf, HEADER.size, int(code), len(raw))
    buf[HEADER.size + ERROR_BODY.size:] = raw
    return bytes(buf)


def describe_text(name: str, actuators: Signals, sensors: Signals, load_cells: Signals) -> str:
    """The welcome's text: one line per field, tab-separated (docs/network.md)."""
    lines = [f"plant\t{name}"]
    for group, sig in (("actuator", actuators), ("sensor", sensors), ("load_cell", load_cells)):
        lines += [f"{group}\t{n}\t{u}" for n, u in zip(sig.names, sig.units)]
    return "\n".join(lines)


def welcome(session: int, dt: float, name: str, actuators: Signals, sensors: Signals, load_cells: Signals,
            status: int = ST_OK) -> bytes:
    raw = describe_text(name, actuators, sensors, load_cells).encode("utf-8")
    if len(raw) > 0xFFFF:
        raise ConfigError(f"the welcome's text has {len(raw)} bytes, at most 65535 fit")
    buf = bytearray(HEADER.size + WELCOME_BODY.size + len(raw))
    pack_header(buf, WELCOME, session, 0, time.monotonic_ns())
    WELCOME_BODY.pack_into(buf, HEADER.size, float(dt), len(actuators), len(sensors), len(load_cells), len(raw),
                           status)
    buf[HEADER.size + WELCOME_BODY.size:] = raw
    return bytes(buf)


def command_size(n_act: int) -> int:
    return HEADER.size + 8 * n_act


def reading_size(n_values: int) -> int:
    return HEADER.size + READING_BODY.size + 8 * n_values


def check_header(buf, n: int, expect: tuple[int, ...] | None = None) -> tuple[int, int, int, int]:
    """(type, session, seq, t_ns) of a datagram of ``n`` bytes, or :class:`ProtocolError` saying what is wrong."""
    if n < HEADER.size:
        raise ProtocolError(E_SIZE, f"{n} bytes, shorter than the {HEADER.size}-byte header")
    magic, version, typ, _flags, session, seq, t_ns = HEADER.unpack_from(buf, 0)
    if magic != MAGIC:
        raise ProtocolError(E_MAGIC, f"not a marths datagram (magic {bytes(magic)!r}, expected {MAGIC!r})")
    if version != VERSION:
        raise ProtocolError(E_VERSION, f"protocol version {version}; this side speaks version {VERSION}")
    if typ not in TYPE_NAMES:
        raise ProtocolError(E_TYPE, f"message type {typ} is unknown (1-6: hello, welcome, command, reading, bye, "
                                    "error)")
    if expect is not None and typ not in expect:
        raise ProtocolError(E_TYPE, f"a {TYPE_NAMES[typ]} message (type {typ}) where only "
                                    f"{' or '.join(TYPE_NAMES[t] for t in expect)} is taken")
    return typ, session, seq, t_ns


def parse_error(buf, n: int) -> tuple[int, str]:
    """(code, text) of an error message."""
    if n < HEADER.size + ERROR_BODY.size:
        raise ProtocolError(E_SIZE, f"an error message of {n} bytes, shorter than its {HEADER.size + 4}-byte minimum")
    code, length = ERROR_BODY.unpack_from(buf, HEADER.size)
    if n != HEADER.size + ERROR_BODY.size + length:
        raise ProtocolError(E_SIZE, f"an error message of {n} bytes, its text length says "
                                    f"{HEADER.size + ERROR_BODY.size + length}")
    text = bytes(buf[HEADER.size + ERROR_BODY.size:n]).decode("utf-8", "replace")
    return code, text


def parse_welcome(buf, n: int) -> dict:
    """The target's description from a welcome: dt, plant name, channel Signals, status."""
    head = HEADER.size + WELCOME_BODY.size
    if n < head:
        raise ProtocolError(E_SIZE, f"a welcome of {n} bytes, shorter than its {head}-byte minimum")
    dt, na, ns, nl, length, status = WELCOME_BODY.unpack_from(buf, HEADER.size)
    if n != head + length:
        raise ProtocolError(E_SIZE, f"a welcome of {n} bytes, its text length says {head + length}")
    if not (math.isfinite(dt) and dt > 0):
        raise ProtocolError(E_NONFINITE, f"the welcome's dt = {dt!r} s is not a finite number > 0")
    try:
        text = bytes(buf[head:n]).decode("utf-8")
    except UnicodeDecodeError:
        raise ProtocolError(E_TEXT, "the welcome's text is not UTF-8") from None
    groups = {"actuator": [], "sensor": [], "load_cell": []}
    name = ""
    for i, line in enumerate(text.split("\n")):
        fields = line.split("\t")
        if fields[0] == "plant" and len(fields) >= 2:
            name = fields[1]
        elif fields[0] in groups and len(fields) == 3:
            groups[fields[0]].append((fields[1], fields[2]))
        elif line:
            raise ProtocolError(E_TEXT, f"the welcome's text line {i + 1} ({line[:60]!r}) is not 'plant<TAB>name' or "
                                        "'actuator|sensor|load_cell<TAB>name<TAB>unit'")
    for group, count in (("actuator", na), ("sensor", ns), ("load_cell", nl)):
        if len(groups[group]) != count:
            raise ProtocolError(E_TEXT, f"the welcome declares {count} {group} channels and names "
                                        f"{len(groups[group])}")
    if na < 1:
        raise ProtocolError(E_TEXT, "the welcome declares no actuator")
    try:
        sig = {g: Signals(tuple(c[0] for c in v), tuple(c[1] for c in v)) for g, v in groups.items()}
    except ConfigError as exc:
        raise ProtocolError(E_TEXT, f"the welcome's channels: {exc}") from None
    if reading_size(na + ns + nl) > MAX_DATAGRAM:
        raise ProtocolError(E_SIZE, f"{na + ns + nl} reading channels do not fit one datagram")
    return {"dt": float(dt), "plant": name, "actuators": sig["actuator"], "sensors": sig["sensor"],
            "load_cells": sig["load_cell"], "status": int(status)}


def _first_nonfinite(values: np.ndarray, names: list[str]) -> str:
    i = int(np.flatnonzero(~np.isfinite(values))[0])
    return f"{names[i]} = {float(values[i])}"


# --------------------------------------------------------------------------------------------------------- target
class TargetServer:
    """Serves ``plant`` (any :class:`marths.blocks.Plant`) to one client session at a time over UDP.

    Parameters
    ----------
    plant : the plant served
    name : the plant's registered name (the welcome's ``plant`` line; a client may design on that model)
    host, port : where to listen (default 127.0.0.1; port 0: an ephemeral port, :attr:`port` says which)
    stroke_limits : (n_act, 2) commands are clipped to these (status ``saturated``); default none
    drop, delay_ms, faults_from_s, fault_seed : fault injection of the replies (readings) to the commands of the
        session from ``faults_from_s`` of its plant time on: each dropped with probability ``drop``, the others sent
        ``delay_ms`` late
    log : callable(str) for the target's messages (default: stderr); refusals are printed up to 20 times
    """

    MAX_PRINTED = 20

    def __init__(self, plant, name: str = "plant", host: str = "127.0.0.1", port: int = 0, *, stroke_limits=None,
                 drop: float = 0.0, delay_ms: float = 0.0, faults_from_s: float = 0.0, fault_seed: int = 0,
                 log=None):
        self.plant = plant
        self.name = str(name)
        self.dt = float(plant.dt)
        self.na, self.ns, self.nl = len(plant.actuators), len(plant.sensor_channels), len(plant.load_cell_channels)
        nv = self.na + self.ns + self.nl
        if reading_size(nv) > MAX_DATAGRAM:
            raise ConfigError(f"the plant's {nv} reading channels do not fit one datagram ({MAX_DATAGRAM} bytes)")
        if not 0.0 <= drop <= 1.0:
            raise ConfigError(f"--drop {drop:g} is out of range [0, 1]")
        if not (math.isfinite(delay_ms) and 0.0 <= delay_ms <= 10000.0):
            raise ConfigError(f"--delay-ms {delay_ms:g} is out of range [0, 10000]")
        if not (math.isfinite(faults_from_s) and faults_from_s >= 0.0):
            raise ConfigError(f"--faults-from {faults_from_s:g} s is out of range [0, inf)")
        self.drop, self.delay_ns = float(drop), int(delay_ms * 1e6)
        self.faults_from_seq = int(round(faults_from_s / self.dt)) + 1
        self.faulty = drop > 0 or delay_ms > 0
        self._rng = random.Random(int(fault_seed))
        self._log = log or (lambda s: (sys.stderr.write(s.rstrip("\n") + "\n"), sys.stderr.flush()))
        self.actuator_names = list(plant.actuators.names)
        self.all_names = (list(plant.actuators.names) + list(plant.sensor_channels.names)
                          + list(plant.load_cell_channels.names))
        lim = None if stroke_limits is None else np.asarray(stroke_limits, float)
        if lim is not None and lim.shape != (self.na, 2):
            raise ConfigError(f"the target's stroke limits must be ({self.na}, 2), got {lim.shape}")
        self._lo = None if lim is None else np.ascontiguousarray(lim[:, 0])
        self._hi = None if lim is None else np.ascontiguousarray(lim[:, 1])
        self._health = getattr(plant, "health", None)
        if not callable(self._health):
            self._health = None
        try:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind((host, int(port)))
        except OSError as exc:
            raise ConfigError(f"the target cannot listen on {host}:{port} ({exc.strerror or exc})") from None
        self.host, self.port = self.sock.getsockname()[:2]
        self.sock.setblocking(False)
        self._rx = bytearray(MAX_DATAGRAM + 1)
        self._q = np.zeros(self.na)
        self._qc = np.zeros(self.na)
        self._out = bytearray(reading_size(nv))
        self._vals = np.frombuffer(self._out, dtype="<f8", offset=HEADER.size + READING_BODY.size)
        self._good = np.zeros(nv)
        self._pending = collections.deque()   # (due_ns, bytes, addr): delayed replies
        self.session = None                   # (addr, session id)
        self._last_seq = 0
        self._last_reply = b""
        self._welcome = b""
        self._reason = ""
        self.stats = {"sessions": 0, "commands": 0, "replies": 0, "refused": 0, "repeated": 0, "out_of_order": 0,
                      "saturated": 0, "interlocked": 0, "dropped": 0, "delayed": 0}
        self._printed = 0

    # -- messages
    def _say(self, text: str) -> None:
        self._log(f"marths target: {text}")

    def _refuse(self, exc: ProtocolError, addr, session: int = 0, seq: int = 0) -> None:
        self.stats["refused"] += 1
        if self._printed < self.MAX_PRINTED:
            self._printed += 1
            more = " (further refusals are counted, not printed)" if self._printed == self.MAX_PRINTED else ""
            self._say(f"refused a datagram from {addr[0]}:{addr[1]}: {exc}{more}")
        try:
            self.sock.sendto(error(exc.code, str(exc), session, seq), addr)
        except OSError:
            pass

    def _readings(self, status: int) -> int:
        """Copy the plant's readings into the reply; a non-finite one is never sent (interlock, the last good)."""
        p, v = self.plant, self._vals
        na, ns = self.na, self.ns
        v[:na] = p.lvdt
        v[na:na + ns] = p.sensors
        v[na + ns:] = p.load_cells
        if not np.isfinite(v).all():
            self._reason = f"non-finite reading {_first_nonfinite(v, self.all_names)}"
            v[:] = self._good
            status |= ST_INTERLOCK
        else:
            self._good[:] = v
        if self._health is not None:
            h = self._health()
            if h is not None:
                self._reason = f"{h[0]}: {h[1]}"
                status |= ST_INTERLOCK
        if status & ST_INTERLOCK:
            self.stats["interlocked"] += 1
        return status

    def _reply(self, session: int, seq: int, echo_ns: int, status: int) -> bytes:
        pack_header(self._out, READING, session, seq, time.monotonic_ns())
        READING_BODY.pack_into(self._out, HEADER.size, echo_ns & 0xFFFFFFFFFFFFFFFF, status, 0)
        return bytes(self._out)

    # -- handlers
    def _hello(self, n: int, addr, session: int) -> None:
        if n != HELLO_SIZE:
            raise ProtocolError(E_SIZE, f"a hello of {n} bytes; a hello has {HELLO_SIZE}")
        _timeout_us, _flags, hint = HELLO_BODY.unpack_from(self._rx, HEADER.size)
        prev = self.session
        if prev == (addr, session):      # the same hello again (its welcome was slow or lost): no second reset
            if self._last_seq == 0 and self._welcome:
                self.sock.sendto(self._welcome, addr)
                self.sock.sendto(self._last_reply, addr)
            return
        self.session = (addr, session)
        self.stats["sessions"] += 1
        self._last_seq = 0
        self._pending.clear()
        prepare = getattr(self.plant, "prepare", None)
        if hint and callable(prepare):
            prepare(int(hint))
        try:
            self.plant.reset()
            status = self._readings(ST_OK | ST_RESET)
        except Exception as exc:  # a plant that fails to reset: say so, keep serving
            self._reason = f"the plant's reset failed: {type(exc).__name__}: {exc}"
            self._vals[:] = self._good
            status = ST_INTERLOCK | ST_RESET
        replacing = "" if prev is None or prev == self.session else f" (replacing session {prev[1]:#010x} of {prev[0][0]}:{prev[0][1]})"
        self._say(f"session {session:#010x} from {addr[0]}:{addr[1]}: plant reset{replacing}")
        self._welcome = welcome(session, self.dt, self.name, self.plant.actuators, self.plant.sensor_channels,
                                self.plant.load_cell_channels, status)
        self.sock.sendto(self._welcome, addr)
        self._last_reply = self._reply(session, 0, 0, status)
        self.sock.sendto(self._last_reply, addr)

    def _command(self, n: int, addr, session: int, seq: int, t_ns: int) -> None:
        if self.session is None or self.session != (addr, session):
            raise ProtocolError(E_SESSION, f"a command of session {session:#010x} from {addr[0]}:{addr[1]}, which "
                                           "has not said hello (or was replaced by a newer session)")
        size = command_size(self.na)
        if n != size:
            raise ProtocolError(E_SIZE, f"a command of {n} bytes; this target's {self.na} actuators take {size}")
        q = self._q
        q[:] = np.frombuffer(self._rx, dtype="<f8", count=self.na, offset=HEADER.size)
        if not np.isfinite(q).all():
            raise ProtocolError(E_NONFINITE, f"command seq {seq}: non-finite actuator command "
                                             f"{_first_nonfinite(q, self.actuator_names)}")
        if seq == self._last_seq and seq > 0:
            self.stats["repeated"] += 1
            out = bytearray(self._last_reply)
            st = READING_BODY.unpack_from(out, HEADER.size)[1] | ST_REPEATED
            READING_BODY.pack_into(out, HEADER.size, t_ns, st, 0)
            self.sock.sendto(bytes(out), addr)
            return
        if seq < self._last_seq or seq == 0:
            self.stats["out_of_order"] += 1     # older than one applied: never applied after a newer one
            return
        self._last_seq = seq
        status = ST_OK
        if self._lo is not None:
            np.clip(q, self._lo, self._hi, out=self._qc)
            if not np.array_equal(self._qc, q):
                status |= ST_SATURATED
                self.stats["saturated"] += 1
                q[:] = self._qc
        try:
            self.plant.step(q)
            status = self._readings(status)
        except Exception as exc:  # the plant failed: say so once per session, keep the last good readings
            self._reason = f"the plant's step failed: {type(exc).__name__}: {exc}"
            self._vals[:] = self._good
            status = (status & ~ST_OK) | ST_INTERLOCK
        self.stats["commands"] += 1
        faulty = self.faulty and seq >= self.faults_from_seq
        if faulty:
            status |= ST_FAULTS
        self._last_reply = self._reply(session, seq, t_ns, status)
        if faulty:
            if self.drop > 0 and self._rng.random() < self.drop:
                self.stats["dropped"] += 1
                return
            if self.delay_ns > 0:
                self.stats["delayed"] += 1
                self._pending.append((time.monotonic_ns() + self.delay_ns, self._last_reply, addr))
                return
        self.sock.sendto(self._last_reply, addr)
        self.stats["replies"] += 1

    def handle(self, n: int, addr) -> None:
        """One datagram of ``n`` bytes (in the receive buffer) from ``addr``."""
        session = seq = 0
        try:
            typ, session, seq, t_ns = check_header(self._rx, n, (HELLO, COMMAND, BYE))
            if typ == COMMAND:
                self._command(n, addr, session, seq, t_ns)
            elif typ == HELLO:
                self._hello(n, addr, session)
            else:
                if self.session == (addr, session):
                    self._say(f"session {session:#010x} from {addr[0]}:{addr[1]} ended (bye) after "
                              f"{self._last_seq} commands")
                    self.session = None
        except ProtocolError as exc:
            self._refuse(exc, addr, session, seq)

    def _flush(self, now: int) -> None:
        p = self._pending
        while p and p[0][0] <= now:
            _, data, addr = p.popleft()
            try:
                self.sock.sendto(data, addr)
                self.stats["replies"] += 1
            except OSError:
                pass

    def serve(self, stop=lambda: False, max_idle_s: float | None = None) -> str:
        """Serve until ``stop()`` is true or no datagram came for ``max_idle_s``; returns why it stopped."""
        last = time.monotonic()
        sock, rx = self.sock, self._rx
        gc.collect()
        gc.freeze()          # what exists now (the plant, numba, numpy) is never scanned again: no long collections
        while True:
            if stop():
                return "stopped"
            now = time.monotonic()
            if max_idle_s is not None and now - last > max_idle_s:
                return f"idle for {max_idle_s:g} s"
            wait = 0.2
            if self._pending:
                wait = max(0.0, min(wait, (self._pending[0][0] - time.monotonic_ns()) / 1e9))
            if max_idle_s is not None:
                wait = max(0.0, min(wait, last + max_idle_s - now + 1e-3))
            try:
                ready, _, _ = select.select([sock], [], [], wait)
            except InterruptedError:  # pragma: no cover - PEP 475 retries; a handler may raise instead
                ready = []
            if self._pending:
                self._flush(time.monotonic_ns())
            if not ready:
                continue
            while True:
                try:
                    n, addr = sock.recvfrom_into(rx)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # e.g. an ICMP error of an earlier send (a client that went away)
                    break
                last = time.monotonic()
                if n > MAX_DATAGRAM:
                    self._refuse(ProtocolError(E_SIZE, f"a datagram of more than {MAX_DATAGRAM} bytes"), addr)
                    continue
                self.handle(n, addr)
                if self._pending:
                    self._flush(time.monotonic_ns())

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


# --------------------------------------------------------------------------------------------------------- client
class NetworkPlant:
    """The Plant contract over the network: a target (``marths target`` or a lab's real-time box) runs the plant.

    The declarations (``dt``, ``actuators``, ``sensor_channels``, ``load_cell_channels``) come from the target's
    welcome. ``reset()`` says hello (the target resets its plant) and takes its first reading; ``step(q)`` sends the
    commands of the next sample and waits for their reading at most ``timeout_ms`` (default one sample). A sample
    without a fresh reading is **stale**: the arrays keep the last good readings, the sample is counted (the reading
    was lost, or came late and was discarded) and after ``stale_limit`` consecutive stale samples :meth:`health`
    reports ``("stale-data", reason)``, which the loop's plant-health interlock acts on (hold by default). A reading
    whose status says the target's own interlock tripped makes :meth:`health` report ``target-interlock``.

    ``monitors()`` offers the channel ``network`` (per sample: round-trip time in us, NaN when stale; consecutive
    stale samples; the target's status word); :meth:`report` the run's loss, lateness and round-trip figures.
    """

    remote = True          # its DAQ model and injected faults are applied where it runs, on the target

    def __init__(self, target: str = f"127.0.0.1:{DEFAULT_PORT}", timeout_ms: float | None = None,
                 stale_limit: int = 10, hello_timeout_s: float = 2.0, design_source=None, log=None):
        self.host, self.port = parse_target(target)
        self.target = f"{self.host}:{self.port}"
        self._timeout_ms = timeout_ms
        if timeout_ms is not None and not (math.isfinite(timeout_ms) and 0 < timeout_ms <= 10000):
            raise ConfigError(f"plant.network.timeout_ms = {timeout_ms:g} is out of range (0, 10000]")
        if int(stale_limit) < 1:
            raise ConfigError(f"plant.network.stale_limit = {stale_limit} is out of range [1, 1e+06]")
        self.stale_limit = int(stale_limit)
        self.hello_timeout_s = float(hello_timeout_s)
        self._design_source = design_source
        self._design = None
        self._log = log or (lambda s: (sys.stderr.write(s.rstrip("\n") + "\n"), sys.stderr.flush()))
        self._hint = 0
        self.sock = None
        self._rx = bytearray(MAX_DATAGRAM + 1)
        self.description = None
        self._hello()

    # -- the link
    def _open(self) -> None:
        if self.sock is not None:
            return
        try:
            addr = socket.getaddrinfo(self.host, self.port, socket.AF_INET, socket.SOCK_DGRAM)[0][4]
        except (socket.gaierror, IndexError, UnicodeError) as exc:
            raise ConfigError(f"plant.network.target = '{self.target}': the host cannot be resolved ({exc})") from None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(addr)   # only the target's datagrams reach this socket
        self.sock.setblocking(True)

    def _say(self, text: str) -> None:
        self._log(f"marths: network plant {self.target}: {text}")

    def _declare(self, d: dict) -> None:
        self.dt = d["dt"]
        self.actuators, self.sensor_channels, self.load_cell_channels = d["actuators"], d["sensors"], d["load_cells"]
        self.na, self.ns, self.nl = len(self.actuators), len(self.sensor_channels), len(self.load_cell_channels)
        nv = self.na + self.ns + self.nl
        self.plant_name = d["plant"]
        self._readings = np.zeros(nv)            # lvdt, sensors, load_cells are views of it
        self.lvdt = self._readings[:self.na]
        self.sensors = self._readings[self.na:self.na + self.ns]
        self.load_cells = self._readings[self.na + self.ns:]
        self._reading_size = reading_size(nv)
        self._rvals = np.frombuffer(self._rx, dtype="<f8", count=nv, offset=HEADER.size + READING_BODY.size)
        self._cmd = bytearray(command_size(self.na))
        self._cvals = np.frombuffer(self._cmd, dtype="<f8", count=self.na, offset=HEADER.size)
        self._names = (list(self.actuators.names) + list(self.sensor_channels.names)
                       + list(self.load_cell_channels.names))
        self._monitor = np.full(3, np.nan)
        self._monitor[1:] = 0.0

    def _hello(self) -> None:
        """Say hello (a new session; the target resets its plant), take the welcome and the first reading."""
        self._open()
        session = random.SystemRandom().getrandbits(32) | 1
        timeout_us = int(1e3 * (self._timeout_ms if self._timeout_ms is not None else 1e3 * getattr(self, "dt", 0)))
        msg = hello(session, timeout_us, self._hint, time.perf_counter_ns())
        deadline = time.monotonic() + self.hello_timeout_s
        desc = None
        first = False
        refused = ""
        sock, rx = self.sock, self._rx
        next_send = 0.0
        while True:
            now = time.monotonic()
            if now >= deadline:
                what = "no welcome" if desc is None else "no first reading after the welcome"
                why = f" (the target said: {refused})" if refused else (
                    " (is 'marths target' running there, or the lab's target on?)")
                raise ConfigError(f"plant.network.target = '{self.target}': {what} within "
                                  f"{self.hello_timeout_s:g} s{why}")
            if now >= next_send:
                try:
                    sock.send(msg)
                except OSError as exc:
                    refused = refused or f"{exc.strerror or exc}"
                next_send = now + 0.1
            sock.settimeout(max(1e-3, min(next_send, deadline) - time.monotonic()))
            try:
                n = sock.recv_into(rx)
            except socket.timeout:
                continue
            except ConnectionRefusedError:
                refused = "nothing listens on that port (connection refused)"
                time.sleep(0.02)
                continue
            except OSError as exc:
                refused = f"{exc.strerror or exc}"
                continue
            try:
                typ, sess, seq, _ = check_header(rx, n)
                if typ == ERROR and sess in (session, 0):
                    code, text = parse_error(rx, n)
                    raise ConfigError(f"plant.network.target = '{self.target}': the target refused the hello "
                                      f"({ERROR_NAMES.get(code, code)}): {text}")
                if sess != session:
                    continue          # a datagram of an earlier session
                if typ == WELCOME:
                    d = parse_welcome(rx, n)
                    if self.description is None:
                        self._declare(d)
                        self.description = d
                    elif any(d[k] != self.description[k] for k in ("dt", "actuators", "sensors", "load_cells")):
                        raise ConfigError(f"plant.network.target = '{self.target}': the target's channels or dt "
                                          "changed since the first hello")
                    desc = d
                elif typ == READING and desc is not None and seq == 0:
                    if n != self._reading_size:
                        raise ProtocolError(E_SIZE, f"a reading of {n} bytes; {self.na + self.ns + self.nl} "
                                                    f"channels take {self._reading_size}")
                    _, status, _ = READING_BODY.unpack_from(rx, HEADER.size)
                    vals = self._rvals
                    if not np.isfinite(vals).all():
                        raise ProtocolError(E_NONFINITE, f"the first reading has {_first_nonfinite(vals, self._names)}")
                    self._readings[:] = vals
                    self._status = int(status)
                    first = True
            except ProtocolError as exc:
                raise ConfigError(f"plant.network.target = '{self.target}': refused the target's reply: {exc}") \
                    from None
            if first:
                break
        self.session = session
        self._seq = 0
        self._stats_reset()

    def _stats_reset(self) -> None:
        self._timeout_ns = int(1e6 * self._timeout_ms) if self._timeout_ms is not None else int(round(self.dt * 1e9))
        self.sent = self.fresh = self.late = self.malformed = self.refused = self.not_sent = 0
        self.stale = 0
        self.stale_run = self.max_stale_run = 0
        self.saturated = 0
        self._target_reason = ""
        self._messages = []
        cap = max(1024, self._hint + 16)
        self._rtt = np.zeros(cap)
        self._late_rtt = np.zeros(256)
        self._n_rtt = self._n_late = 0
        self._monitor[0] = np.nan
        self._monitor[1] = 0.0
        self._monitor[2] = self._status

    def _note(self, text: str) -> None:
        """A refused datagram: counted; the first five said on stderr, then counted only."""
        if len(self._messages) < 10:
            self._messages.append(text)
        if len(self._messages) <= 5:
            more = " (further refusals are counted, not printed)" if len(self._messages) == 5 else ""
            self._say(f"{text}{more}")

    # -- the Plant contract
    def prepare(self, n_steps: int) -> None:
        """The next run takes at most ``n_steps`` samples (told to the target at the next hello)."""
        self._hint = int(n_steps)

    def reset(self) -> None:
        """A new session: the target resets its plant and sends its first reading."""
        self._hello()

    def step(self, q: np.ndarray) -> None:
        """Send the commands of the next sample; wait for their reading at most the time-out (else: stale)."""
        self._seq += 1
        seq = self._seq
        cv = self._cvals
        cv[:] = q
        mon = self._monitor
        clock = time.perf_counter_ns
        sock, rx = self.sock, self._rx
        if not np.isfinite(cv).all():         # never on the wire; the setup's inverse refuses it before
            self.not_sent += 1
            self._note(f"command seq {seq} not sent: non-finite {_first_nonfinite(cv, list(self.actuators.names))}")
            self._stale(mon)
            return
        t0 = clock()
        pack_header(self._cmd, COMMAND, self.session, seq, t0)
        try:
            sock.send(self._cmd)
            self.sent += 1
        except OSError as exc:
            self._note(f"command seq {seq} not sent ({exc.strerror or exc})")
            self.not_sent += 1
            self._stale(mon)
            return
        deadline = t0 + self._timeout_ns
        size = self._reading_size
        while True:
            left = deadline - clock()
            if left <= 0:
                break
            sock.settimeout(left / 1e9)
            try:
                n = sock.recv_into(rx)
            except socket.timeout:
                break
            except ConnectionRefusedError:   # nothing listens there (any more): the reading is lost
                continue
            except OSError:
                break
            now = clock()
            if n == size:
                magic, version, typ, _f, sess, rseq, _t = HEADER.unpack_from(rx, 0)
                if magic == MAGIC and version == VERSION and typ == READING and sess == self.session:
                    echo, status, _ = READING_BODY.unpack_from(rx, HEADER.size)
                    if rseq == seq:
                        vals = self._rvals
                        if not np.isfinite(vals).all():
                            self.malformed += 1
                            self._note(f"refused the reading of seq {seq}: non-finite "
                                       f"{_first_nonfinite(vals, self._names)}")
                            break
                        self._readings[:] = vals
                        self._fresh(now - t0, status, mon)
                        return
                    if rseq < seq:
                        self._late(now - echo if 0 < now - echo < 10**11 else 0)
                        continue
            if self._other(n, seq):
                break
        self._stale(mon)

    def _fresh(self, rtt_ns: int, status: int, mon) -> None:
        self.fresh += 1
        self.stale_run = 0
        self._status = status
        if status & ST_SATURATED:
            self.saturated += 1
        if status & ST_INTERLOCK and not self._target_reason:
            self._target_reason = f"status {status_text(status)}"
        us = rtt_ns / 1e3
        if self._n_rtt >= len(self._rtt):
            self._rtt = np.concatenate([self._rtt, np.zeros(len(self._rtt))])
        self._rtt[self._n_rtt] = us
        self._n_rtt += 1
        mon[0] = us
        mon[1] = 0.0
        mon[2] = status

    def _stale(self, mon) -> None:
        self.stale += 1
        self.stale_run += 1
        if self.stale_run > self.max_stale_run:
            self.max_stale_run = self.stale_run
        mon[0] = np.nan
        mon[1] = self.stale_run

    def _late(self, rtt_ns: int) -> None:
        self.late += 1
        if self._n_late >= len(self._late_rtt):
            self._late_rtt = np.concatenate([self._late_rtt, np.zeros(len(self._late_rtt))])
        self._late_rtt[self._n_late] = rtt_ns / 1e3
        self._n_late += 1

    def _other(self, n: int, seq: int) -> bool:
        """A datagram that is not the expected reading: an error (True: stop waiting for this seq), a reading of
        an earlier session (ignored), or malformed (refused with one line)."""
        rx = self._rx
        try:
            typ, sess, rseq, _ = check_header(rx, n, (READING, ERROR, WELCOME))
            if typ == ERROR:
                code, text = parse_error(rx, n)
                self.refused += 1
                self._note(f"the target refused command seq {rseq} ({ERROR_NAMES.get(code, code)}): {text}")
                return rseq == seq
            if sess != self.session:
                return False
            if typ == WELCOME:
                return False
            if n != self._reading_size:
                raise ProtocolError(E_SIZE, f"a reading of {n} bytes; {self.na + self.ns + self.nl} channels take "
                                            f"{self._reading_size}")
            raise ProtocolError(E_TEXT, f"a reading for seq {rseq}, which was not sent yet (last sent {seq})")
        except ProtocolError as exc:
            self.malformed += 1
            self._note(f"refused a datagram from the target: {exc}")
            return False

    def health(self):
        """None while the readings can be trusted; else (interlock name, reason): ``stale-data`` after
        ``stale_limit`` consecutive stale samples, ``target-interlock`` when the target's status says so."""
        if self.stale_run >= self.stale_limit:
            return ("stale-data", f"no fresh reading from the network target {self.target} for {self.stale_run} "
                    f"consecutive samples (plant.network.stale_limit = {self.stale_limit}, time-out "
                    f"{self._timeout_ns / 1e6:g} ms; {self.lost_so_far()} unanswered, {self.late} late so far)")
        if self._status & ST_INTERLOCK:
            return ("target-interlock", f"the network target {self.target} reports its own interlock "
                    f"({self._target_reason or status_text(self._status)})")
        return None

    def lost_so_far(self) -> int:
        return max(0, self.sent - self.fresh - self.late - self.refused)

    def monitors(self) -> dict:
        return {"network": Monitor(self._monitor, Signals(("rtt", "stale", "status"), ("us", "", "")),
                                   "network plant per sample: round-trip time of its reading (NaN: stale), "
                                   "consecutive stale samples, the target's status word (docs/network.md)")}

    def report(self) -> dict:
        """Loss, lateness and round-trip figures of the run so far (replies still queued are taken in first)."""
        self._drain()
        rtt = self._rtt[:self._n_rtt]
        late = self._late_rtt[:self._n_late]
        t_ms = self._timeout_ns / 1e6

        def pct(a, p):
            return float(np.percentile(a, p)) if len(a) else None

        samples = self.fresh + self.stale
        return {"target": self.target, "protocol": VERSION, "plant": self.plant_name, "timeout_ms": t_ms,
                "stale_limit": self.stale_limit, "samples": samples, "sent": self.sent, "fresh": self.fresh,
                "stale": self.stale, "lost": self.lost_so_far(), "late": self.late, "malformed": self.malformed,
                "refused_by_target": self.refused, "not_sent": self.not_sent, "saturated": self.saturated,
                "max_consecutive_stale": self.max_stale_run,
                "loss_pct": 100.0 * self.lost_so_far() / self.sent if self.sent else 0.0,
                "late_pct": 100.0 * self.late / self.sent if self.sent else 0.0,
                "rtt_us_median": pct(rtt, 50), "rtt_us_p99": pct(rtt, 99),
                "rtt_us_max": float(rtt.max()) if len(rtt) else None,
                "late_by_us_median": pct(late - 1e3 * t_ms, 50) if len(late) else None,
                "late_by_us_p99": pct(late - 1e3 * t_ms, 99) if len(late) else None,
                "messages": list(self._messages)}

    def _drain(self) -> None:
        """Take in the replies that are still queued (late ones), without waiting."""
        if self.sock is None:
            return
        sock, rx = self.sock, self._rx
        sock.setblocking(False)
        try:
            for _ in range(100000):
                try:
                    n = sock.recv_into(rx)
                except (BlockingIOError, InterruptedError, OSError):
                    break
                if n == self._reading_size:
                    magic, version, typ, _f, sess, rseq, _t = HEADER.unpack_from(rx, 0)
                    if magic == MAGIC and typ == READING and sess == self.session and rseq <= self._seq:
                        echo = READING_BODY.unpack_from(rx, HEADER.size)[0]
                        d = time.perf_counter_ns() - echo
                        self._late(d if 0 < d < 10**11 else 0)
        finally:
            sock.setblocking(True)

    # -- design time
    def design_model(self):
        """The model a model-based compensator designs on: that of the registered plant the target names (built
        here from this configuration, never stepped), or the one ``[plant.network] design`` names."""
        if self._design is None:
            if self._design_source is None:
                raise ConfigError(f"the network plant ({self.target}, serving '{self.plant_name}') offers no model to "
                                  "design on: set [plant.network] design = '<registered plant>', or use "
                                  "compensation.mode = 'none', 'lti' or a controller file")
            self._design = self._design_source(self.plant_name)
        from ..plant.design_model import design_model

        return design_model(self._design)

    def lti(self):
        return self.design_model()

    def close(self) -> None:
        """Say bye (the target ends the session) and close the socket; a later reset() opens it again."""
        if self.sock is None:
            return
        try:
            buf = bytearray(HEADER.size)
            pack_header(buf, BYE, getattr(self, "session", 0), getattr(self, "_seq", 0), time.perf_counter_ns())
            self.sock.send(buf)
        except OSError:
            pass
        try:
            self.sock.close()
        finally:
            self.sock = None

    def __del__(self):  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass


def with_target(cfg: dict, target: str) -> dict:
    """The configuration with ``[plant.network] target`` set (``--target``), its other network keys kept."""
    from ..keys import check_options

    parse_target(target, "--target")
    table = dict(cfg["plant"].get("network") or {})
    table["target"] = target
    cfg["plant"]["network"] = check_options(NETWORK_KEYS, table, "plant.network")
    return cfg


__all__ = ["NetworkPlant", "TargetServer", "ProtocolError", "NETWORK_KEYS", "VERSION", "MAGIC", "HEADER",
           "parse_target", "with_target", "status_text", "DEFAULT_PORT"]
