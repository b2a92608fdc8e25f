"""The real-time network target (docs/network.md): ``marths target`` serves a plant over UDP, ``marths run --plant
network --target HOST:PORT`` drives it through the NetworkPlant behind the Plant contract.

* The Chapter 7 test over the network, unpaced (lock-step), is the in-process test to the last bit, beside busy
  processes too, and through a target that drops and delays readings.
* Dropped and delayed readings trip the stale-data interlock at the sample the fault injection predicts; the record
  says why and keeps its samples; the client's loss and lateness are the target's drops and delays.
* Malformed datagrams (wrong version, wrong size, NaN) are refused by both sides with one line each, and the link goes
  on; bad input is one line and exit 1.

Only 127.0.0.1; every wait is bounded. No timing is asserted (benchmarks/bench_network.py measures it).
"""

from __future__ import annotations

import json
import math
import os
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import jsonschema
import numpy as np
import pytest

import marths
from marths.errors import ConfigError
from marths.net import udp
from marths.store import read_run

from helpers import run_marths, start_marths


def schema(command: str) -> dict:
    from importlib import resources

    return json.loads((resources.files("marths") / "schemas" / f"{command}.json").read_text())
DURATION = 2.0          # s of El Centro (10 % PGA) in the comparison: keeps the whole file under 30 s


def _readline(stream, deadline: float) -> str:
    """One line of a child's pipe, waiting at most until ``deadline`` (time.monotonic)."""
    buf = b""
    fd = stream.fileno()
    while time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
        if not ready:
            break
        ch = os.read(fd, 1)
        if not ch:
            break
        buf += ch
        if ch == b"\n":
            break
    return buf.decode()


def start_target(*args, cwd, listen_on_stderr=False):
    """``marths target --port 0 ARGS`` and the port it prints once listening (stdout; stderr with --json)."""
    p = start_marths("target", "--port", "0", *args, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    return p, (p.stderr if listen_on_stderr else p.stdout)


def port_of(p, stream) -> int:
    line = _readline(stream, time.monotonic() + 60.0)
    m = re.search(r"marths target: listening on 127\.0\.0\.1:(\d+) \(protocol 1, identified plant, 6 actuators", line)
    assert m, f"no listening line from marths target: {line!r}"
    return int(m.group(1))


def stop(p) -> tuple[int, str, str]:
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=30)
    return p.returncode, out.decode(), err.decode()


@pytest.fixture(scope="module")
def targets(tmp_path_factory):
    """Three targets of the Chapter 7 plant, started together: a plain one, one whose readings are dropped (half)
    or delayed (20 ms) from 1.0 s of each session's plant time, and one that stops after 0.5 s without a datagram."""
    cwd = tmp_path_factory.mktemp("targets")
    plain, s1 = start_target(cwd=cwd)
    faulty, s2 = start_target("--drop", "0.5", "--delay-ms", "20", "--faults-from", "1.0", "--fault-seed", "3",
                              "--json", "-q", cwd=cwd, listen_on_stderr=True)
    idle, s3 = start_target("--max-idle-s", "0.5", "--json", "-q", cwd=cwd, listen_on_stderr=True)
    try:
        ports = {"plain": port_of(plain, s1), "faulty": port_of(faulty, s2), "idle": port_of(idle, s3)}
        yield {"plain": plain, "faulty": faulty, "idle": idle, "ports": ports, "cwd": cwd}
    finally:
        for p in (plain, faulty, idle):
            if p.poll() is None:
                p.kill()
                p.communicate(timeout=30)


# ------------------------------------------------------------------------------------------ the Chapter 7 test
def _network_run(tmp_path, port, name):
    p = run_marths("run", "net.toml", "--target", f"127.0.0.1:{port}", "--duration", str(DURATION), "--json", "-q",
                   "--no-figures", "--name", name, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout)


def test_chapter7_over_the_network_is_the_in_process_test_however_busy_the_machine(targets, tmp_path):
    """Unpaced, the network plant works in lock-step: every reading awaited, nothing stale. The record is the
    in-process test's to the last bit (float64 crosses the wire exactly; the target's plant is reset and stepped
    exactly as the in-process one), and the same again beside two busy processes (issue 25: before, seven runs
    beside busy processes gave NPAE 0.52 to 965 % with 6 to 900 stale samples)."""
    inproc = marths.run(overrides={"record": {"duration": DURATION}}, write=False)
    (tmp_path / "net.toml").write_text("[plant.network]\ntimeout_ms = 20.0\n")
    port = targets["ports"]["plain"]
    d = _network_run(tmp_path, port, "quiet")
    jsonschema.validate(d, schema("run"))
    assert d["config"]["plant"] == "network" and "aborted" not in d
    net = d["plant_report"]
    assert net["target"] == f"127.0.0.1:{port}" and net["plant"] == "identified" and net["malformed"] == 0
    assert net["lockstep"] is True and net["stale"] == 0 and net["fresh"] == net["samples"] == d["samples"]
    rec = read_run(tmp_path / d["output"])
    data, ref = rec["data"], inproc.data
    assert rec["info"]["executive"]["state"] == "finished"
    assert data["measured"].shape == ref["measured"].shape
    for ch in ("measured", "actuator_command", "sensor_stroke", "load_cell", "target"):
        np.testing.assert_array_equal(data[ch], ref[ch], err_msg=ch)
    # row 0 is the reset's reading (no round trip; status ok|reset), every later one ok
    assert data["network"][0, 2] == udp.ST_OK | udp.ST_RESET
    assert np.all(np.isfinite(data["network"][1:, 0])) and np.all(data["network"][1:, 2] == udp.ST_OK)
    assert d["metrics"]["ux"]["npae_pct"] == inproc.summary["metrics"]["ux"]["npae_pct"]

    busy = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(2)]
    try:            # the same test through the Python API, beside two busy processes
        r2 = marths.run(overrides={"record": {"duration": DURATION}, "plant": {"model": "network", "network": {
            "target": f"127.0.0.1:{port}", "timeout_ms": 20.0}}}, write=False)
    finally:
        for b in busy:
            b.kill()
            b.wait(timeout=10)
    net2 = r2.summary["plant_report"]
    assert net2["stale"] == 0 and net2["fresh"] == net2["samples"] == d["samples"]
    for ch in ("measured", "actuator_command", "sensor_stroke", "load_cell", "target", "command"):
        np.testing.assert_array_equal(r2.data[ch], data[ch], err_msg=ch)
    assert r2.summary["metrics"]["ux"] == d["metrics"]["ux"]


def test_lock_step_rides_through_dropped_and_delayed_readings(tmp_path):
    """A target that drops half its readings and delays the others 2 ms from 0.2 s on: unpaced, each lost reading
    is asked for again (the same seq; the target answers a repeated command without stepping its plant), and the
    run is the in-process one to the last bit, with nothing stale."""
    p, stream = start_target("--drop", "0.5", "--delay-ms", "2", "--faults-from", "0.2", "--fault-seed", "5",
                             "--json", "-q", cwd=tmp_path, listen_on_stderr=True)
    try:
        port = port_of(p, stream)
        (tmp_path / "net.toml").write_text("[record]\nduration = 0.5\n[plant.network]\ntimeout_ms = 3.0\n")
        q = run_marths("run", "net.toml", "--target", f"127.0.0.1:{port}", "--json", "-q", "--no-figures", cwd=tmp_path)
        assert q.returncode == 0, q.stderr[-2000:]
        d = json.loads(q.stdout)
    finally:
        rc, out, _ = stop(p)
    srv = json.loads(out)
    net = d["plant_report"]
    assert srv["dropped"] > 50 and srv["delayed"] > 50 and srv["repeated"] >= net["resent"] - srv["dropped"]
    assert net["stale"] == 0 and net["fresh"] == net["samples"] == d["samples"] and net["resent"] >= srv["dropped"] / 2
    ref = marths.run(overrides={"record": {"duration": 0.5}}, write=False)
    rec = read_run(tmp_path / d["output"])
    for ch in ("measured", "actuator_command", "load_cell"):
        np.testing.assert_array_equal(rec["data"][ch], ref.data[ch], err_msg=ch)


# --------------------------------------------------------------------------------- stale data trips the interlock
def test_dropped_and_delayed_readings_hold_the_test_and_the_record_says_why(targets, tmp_path):
    (tmp_path / "fault.toml").write_text("[record]\nduration = 2.0\n[plant.network]\ntimeout_ms = 5.0\n"
                                         "stale_limit = 10\nwait = \"deadline\"\n[executive]\nhold_timeout_s = 0.05\n")
    port = targets["ports"]["faulty"]
    p = run_marths("run", "fault.toml", "--target", f"127.0.0.1:{port}", "--json", "-q", "--no-figures", cwd=tmp_path)
    assert p.returncode == 2, p.stderr[-2000:]          # an aborted run, as marths run gives for any interlock
    d = json.loads(p.stdout)
    rec = read_run(tmp_path / d["output"])
    ex = rec["info"]["executive"]
    assert rec["info"]["aborted"] is True and ex["interlock"] == "stale-data" and ex["state"] == "aborted"
    assert "10 consecutive samples" in ex["reason"] and f"127.0.0.1:{port}" in ex["reason"]
    assert "plant.network.stale_limit = 10" in ex["reason"]
    # the faults start with command seq 1001 (1.0 s / 1 ms + 1), sent at step 1000: samples 1001, 1002, ... are stale
    # and the 10th consecutive one is seen at the top of step 1010, which holds the test (closed form)
    hold = next(t for t in ex["trail"] if t["to"] == "holding")
    assert hold["step"] == 1000 + 10 and hold["reason"].startswith("stale-data: ")
    assert [t["to"] for t in ex["trail"]][-3:] == ["holding", "ramp-out", "aborted"]
    data = rec["data"]
    n = len(data["time"])
    assert n == d["samples"] == rec["info"]["samples"] > 1010                  # every sample kept, the ramp's too
    np.testing.assert_array_equal(data["network"][1001:1011, 1], np.arange(1, 11))
    assert np.all(np.isnan(data["network"][1001:, 0]))                       # no fresh reading after the faults
    assert np.all(np.isfinite(data["measured"])) and np.all(data["executive_state"][1010:, 0] >= 4)
    # the last good reading is kept, not replaced: the sensors read sample 1000's values for the rest of the record
    np.testing.assert_array_equal(data["sensor_stroke"][1001:], np.repeat(data["sensor_stroke"][1000:1001], n - 1001,
                                                                          axis=0))
    rc, out, _ = stop(targets["faulty"])
    srv = json.loads(out)
    jsonschema.validate(srv, schema("target"))
    assert rc == 0 and srv["command"] == "target" and srv["stopped"] == "SIGTERM"
    net = d["plant_report"]
    # every faulted reading (commands 1001 ... n) is a stale sample: a dropped one never came (lost), a delayed one
    # came 20 ms late (late; lost when it was still on its way at the end); the client may have had a few stale
    # samples of its own before the faults (a reading later than 5 ms on a loaded host): counted, never more
    assert srv["dropped"] > 0 and srv["delayed"] > 0 and srv["dropped"] + srv["delayed"] == n - 1000
    assert net["sent"] == n and net["lost"] + net["late"] == net["stale"] == n - net["fresh"]
    assert net["stale"] - (n - 1000) == np.count_nonzero(data["network"][1:1001, 1] > 0) >= 0
    assert net["lost"] >= srv["dropped"]


# ------------------------------------------------------------------------------------------ malformed datagrams
def _reply(sock, timeout=5.0):
    sock.settimeout(timeout)
    return sock.recv(65536)


def test_the_target_refuses_malformed_datagrams_with_one_line_each_and_serves_on(targets):
    port, plain = targets["ports"]["plain"], targets["plain"]
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.connect(("127.0.0.1", port))
    try:
        bad = bytearray(udp.hello(0x1234))
        struct.pack_into("<H", bad, 4, 2)                          # version 2
        s.send(bytes(bad))
        r = _reply(s)
        magic, ver, typ, _f, sess, seq, _t, code, length = struct.unpack_from("<4sHBBIIQHH", r)
        assert (magic, ver, typ, code) == (b"MRTH", 1, 6, 2) and b"version 2" in r[28:28 + length]
        s.send(udp.hello(0x1234, 1000, 100))                       # a good hello: welcome, then the first reading
        w = _reply(s)
        assert struct.unpack_from("<4sHBBIIQ", w)[2] == 2
        dt, na, ns, nl, length, status = struct.unpack_from("<dHHHHI", w, 24)
        assert (dt, na, ns, nl, len(w)) == (1e-3, 6, 6, 6, 44 + length) and status & udp.ST_OK
        assert w[44:].decode().split("\n")[:2] == ["plant\tidentified", "actuator\tX1\tmm"]
        r0 = _reply(s)
        assert len(r0) == 40 + 8 * 18 and struct.unpack_from("<4sHBBIIQ", r0)[5] == 0
        assert struct.unpack_from("<QII", r0, 24)[1] == udp.ST_OK | udp.ST_RESET
        head = struct.pack("<4sHBBIIQ", b"MRTH", 1, 3, 0, 0x1234, 1, 7)
        s.send(head + struct.pack("<5d", *[0.0] * 5))               # 5 commands for 6 actuators
        r = _reply(s)
        assert struct.unpack_from("<HH", r, 24)[0] == udp.E_SIZE and b"take 72" in r
        s.send(head + struct.pack("<6d", 0.0, math.nan, 0.0, 0.0, 0.0, 0.0))
        r = _reply(s)
        assert struct.unpack_from("<HH", r, 24)[0] == udp.E_NONFINITE and b"X2 = nan" in r
        s.send(head + struct.pack("<6d", 0.1, 0.0, 0.0, 0.0, 0.0, 0.0))   # the link goes on: seq 1 is applied
        r = _reply(s)
        assert len(r) == 184 and struct.unpack_from("<4sHBBIIQ", r)[5] == 1
        echo, status, _ = struct.unpack_from("<QII", r, 24)
        assert echo == 7 and status == udp.ST_OK and np.all(np.isfinite(struct.unpack_from("<18d", r, 40)))
    finally:
        s.close()
    deadline = time.monotonic() + 10.0
    refused = []
    while len(refused) < 3 and time.monotonic() < deadline:
        line = _readline(plain.stderr, deadline)
        if not line:
            break
        if "refused" in line:
            refused.append(line.strip())
    assert len(refused) == 3, refused                               # one line per refused datagram
    assert "protocol version 2; this side speaks version 1" in refused[0]
    assert "a command of 64 bytes; this target's 6 actuators take 72" in refused[1]
    assert "non-finite actuator command X2 = nan" in refused[2]
    assert plain.poll() is None                                     # still serving


class FakeTarget(threading.Thread):
    """A target written from docs/network.md's tables alone (struct by hand): one actuator, one sensor, one load
    cell; answers the commands with the scripted readings."""

    def __init__(self, version=1, replies=()):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.port = self.sock.getsockname()[1]
        self.version, self.replies, self.commands = version, list(replies), []

    def run(self):
        try:
            data, addr = self.sock.recvfrom(65536)
            _m, _v, typ, _f, session, _seq, _t = struct.unpack_from("<4sHBBIIQ", data)
            text = "plant\tbench-rig\nactuator\tA\tmm\nsensor\ts1\tmm\nload_cell\tf1\tkN".encode()
            head = struct.pack("<4sHBBIIQ", b"MRTH", self.version, 2, 0, session, 0, 1)
            self.sock.sendto(head + struct.pack("<dHHHHI", 1e-3, 1, 1, 1, len(text), 1) + text, addr)
            self.sock.sendto(struct.pack("<4sHBBIIQQII3d", b"MRTH", 1, 4, 0, session, 0, 2, 0, 1 | 16, 0,
                                         0.0, 0.0, 0.0), addr)
            for make in self.replies:
                data, addr = self.sock.recvfrom(65536)
                _m, _v, typ, _f, session, seq, t_ns, q = struct.unpack("<4sHBBIIQd", data)
                self.commands.append((typ, seq, q))
                self.sock.sendto(make(session, seq, t_ns, q), addr)
        except OSError:
            pass


def reading(session, seq, t_ns, values, status=1):
    return struct.pack(f"<4sHBBIIQQII{len(values)}d", b"MRTH", 1, 4, 0, session, seq, 3, t_ns, status, 0, *values)


def test_the_network_plant_refuses_malformed_readings_with_one_line_each_and_goes_on():
    fake = FakeTarget(replies=[
        lambda s, k, t, q: reading(s, k, t, (q, 2 * q)),                  # one value short: wrong size
        lambda s, k, t, q: reading(s, k, t, (q, math.nan, 3 * q)),        # a NaN from sensor s1
        lambda s, k, t, q: reading(s, k, t, (q, 2 * q, 3 * q), status=1 | 4)])   # good (saturated)
    fake.start()
    lines = []
    plant = udp.NetworkPlant(f"127.0.0.1:{fake.port}", timeout_ms=300.0, stale_limit=2, hello_timeout_s=5.0,
                             log=lines.append)
    try:
        assert plant.dt == 1e-3 and plant.actuators.names == ("A",) and plant.sensor_channels.unit("s1") == "mm"
        assert plant.plant_name == "bench-rig" and plant.health() is None
        for q in (1.5, 2.5):
            plant.step(np.array([q]))
            np.testing.assert_array_equal(plant._readings, [0.0, 0.0, 0.0])    # the last good reading kept
        assert plant.health()[0] == "stale-data" and "2 consecutive samples" in plant.health()[1]
        plant.step(np.array([0.5]))
        np.testing.assert_array_equal(np.r_[plant.lvdt, plant.sensors, plant.load_cells], [0.5, 1.0, 1.5])
        assert plant.health() is None
        rep = plant.report()
        assert (rep["fresh"], rep["stale"], rep["malformed"], rep["saturated"]) == (1, 2, 2, 1)
    finally:
        plant.close()
        fake.join(timeout=10)
    assert [c[:3] for c in fake.commands] == [(3, 1, 1.5), (3, 2, 2.5), (3, 3, 0.5)]   # seq 1, 2, 3 as documented
    assert len(lines) == 2, lines                                   # one line per refused reading
    assert "a reading of 56 bytes; 3 channels take 64" in lines[0]
    assert "refused the reading of seq 2: non-finite s1 = nan" in lines[1]
    # a welcome of another version: the hello is refused in one line naming both versions
    fake = FakeTarget(version=2)
    fake.start()
    with pytest.raises(ConfigError, match=r"refused the target's reply: protocol version 2; this side speaks "
                                          r"version 1"):
        udp.NetworkPlant(f"127.0.0.1:{fake.port}", hello_timeout_s=5.0, log=lines.append)
    fake.join(timeout=10)
    # nothing listening: one line after the hello's time-out
    free = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    free.bind(("127.0.0.1", 0))
    closed = free.getsockname()[1]
    free.close()
    with pytest.raises(ConfigError, match=rf"plant.network.target = '127.0.0.1:{closed}': no welcome within 0.3 s"):
        udp.NetworkPlant(f"127.0.0.1:{closed}", hello_timeout_s=0.3)


def test_the_target_stops_by_itself_when_idle_and_bad_input_is_one_line_and_exit_1(targets, capsys):
    out, err = targets["idle"].communicate(timeout=60)
    d = json.loads(out)
    jsonschema.validate(d, schema("target"))
    assert targets["idle"].returncode == 0 and d["stopped"] == "idle for 0.5 s" and d["sessions"] == 0
    assert d["port"] == targets["ports"]["idle"] and d["host"] == "127.0.0.1"
    from marths.cli import main

    for argv, text in ((["run", "--target", "127.0.0.1:99999", "-q"], "--target = '127.0.0.1:99999': the port 99999 "
                        "is out of range [1, 65535]"),
                       (["run", "--target", "nohost", "-q"], "--target = 'nohost' must be HOST:PORT"),
                       (["run", "--plant", "physical", "--target", "127.0.0.1:5", "-q"], "--target 127.0.0.1:5 drives "
                        "the network plant; --plant physical runs here"),
                       (["target", "--port", "70000", "-q"], "--port 70000 is out of range [0, 65535]"),
                       (["target", "--plant", "network", "-q"], "a target serves a plant of its own")):
        assert main(argv) == 1, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("marths: error: ") and text in err, err
    with pytest.raises(ConfigError, match=r"plant.network.stale_limit = 0 is out of range \[1, 1e\+06\]"):
        marths.build(overrides={"plant": {"model": "network", "network": {"stale_limit": 0}}})


# ---------------------------------------------------------------------------- the plant-health interlock is general
class SickPlant:
    """Any plant with a ``health()`` (here the virtual LBCB behind a link that fails after ``after`` samples)."""

    def __init__(self, inner, after):
        self.inner, self.after, self.k = inner, after, 0
        self.dt, self.actuators = inner.dt, inner.actuators
        self.sensor_channels, self.load_cell_channels = inner.sensor_channels, inner.load_cell_channels
        self.lvdt, self.sensors, self.load_cells = inner.lvdt, inner.sensors, inner.load_cells

    def lti(self):
        return self.inner.lti()

    def reset(self):
        self.inner.reset()
        self.k = 0

    def step(self, q):
        self.inner.step(q)
        self.k += 1

    def health(self):
        return ("my-link", f"the link failed after {self.k} samples") if self.k >= self.after else None


@pytest.mark.parametrize("action", ["abort", "continue"])
def test_any_plant_health_trips_the_interlock_with_its_name_and_the_configured_action(action):
    o = {"record": {"duration": 1.0}, "interlocks": {"plant_health": action}}
    blocks = marths.build(overrides=o)
    res = marths.run(blocks=blocks.replace(plant=SickPlant(blocks.plant, 500)), write=False)
    ex = res.summary["executive"]
    if action == "continue":
        assert not res.aborted and ex["interlock"] == "" and res.summary["steps"] == 1001
        return
    # the plant has taken 500 steps at the top of step 500: the trip is there, straight to the ramp (abort)
    assert res.aborted and ex["interlock"] == "my-link" and ex["state"] == "aborted"
    trip = next(t for t in ex["trail"] if t["to"] == "ramp-out")
    assert trip["step"] == 500 and trip["reason"] == "my-link: the link failed after 500 samples at t = 0.500 s"
    assert res.abort_reason == "the link failed after 500 samples at t = 0.500 s" and res.summary["steps"] == 500
