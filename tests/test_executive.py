"""The real-time executive (issue 11): its state machine, every fault tripping its interlock with the commands
ramped (never a step), operator calls, signals, the wall clock's re-based deadlines, streamed crash-safe records."""

import os
import signal
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import marths
from marths.loop import executive as exe
from marths.store import read_run
from marths.store.inspect import inspect

from helpers import start_marths

RATE, ACCEL = 20.0, 400.0          # the ramps of these tests: mm/s and mm/s^2
DT = 1e-3


def base(tmp_path, **sections):
    cfg = {"record": {"duration": 3.0}, "compensation": {"mode": "ff"},
           "executive": {"ramp_rate": RATE, "ramp_accel": ACCEL, "hold_timeout_s": 0.2, "settle_s": 0.02},
           "output": {"dir": str(tmp_path), "figures": False}}
    for sec, keys in sections.items():
        cfg.setdefault(sec, {}).update(keys) if isinstance(keys, dict) else cfg.__setitem__(sec, keys)
    return cfg


def check_ramped(data, k_trip):
    """From the trip on, every command step is within the ramp's rate, and its change of rate within the ramp's
    acceleration (the first sample after the trip may start from the command's rate before it, capped at RATE)."""
    q = data["actuator_command"]
    dq = np.diff(q[k_trip - 1:], axis=0)
    assert np.all(np.abs(dq) <= RATE * DT * (1 + 1e-9) + 1e-12), np.abs(dq).max() / DT
    ddq = np.diff(dq[1:], axis=0)
    assert np.all(np.abs(ddq) <= ACCEL * DT * DT * (1 + 1e-9) + 1e-12), np.abs(ddq).max() / DT**2


def trip_index(data):
    st = data["executive_state"][:, 0]
    return int(np.flatnonzero(st > exe.RUNNING)[0])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The same test without faults (same seed): what every sample before a trip must equal."""
    return marths.run(overrides=base(tmp_path_factory.mktemp("ref")), write=False)


def test_a_run_goes_idle_armed_running_ramp_out_finished(reference):
    r = reference
    states = [(t["from"], t["to"]) for t in r.blocks_trail] if hasattr(r, "blocks_trail") else None
    trail = r.summary["executive"]["trail"]
    assert [t["to"] for t in trail] == ["armed", "running", "ramp-out", "finished"]
    assert r.summary["executive"]["state"] == "finished" and not r.aborted
    assert r.summary["steps"] == 3001 and r.data["executive_state"].shape[0] >= 3001


FAULTS = [
    ({"kind": "sensor-dropout", "channel": "Z1", "start_s": 1.0}, "non-finite", {}),
    ({"kind": "sensor-freeze", "channel": "X1", "start_s": 1.0}, "stuck-sensor", {"stuck_samples": 50}),
    ({"kind": "sensor-spike", "channel": "X1", "start_s": 1.0, "magnitude": 2.0}, "tracking-error",
     {"tracking_limit": 0.5}),
    ({"kind": "sensor-drift", "channel": "X2", "start_s": 1.0, "magnitude": 2.0}, "tracking-error",
     {"tracking_limit": 0.5}),
    ({"kind": "valve-stuck", "channel": "X1", "start_s": 1.0}, "tracking-error", {"tracking_limit": 0.5}),
    ({"kind": "valve-saturated", "channel": "X2", "start_s": 1.0}, "tracking-error", {"tracking_limit": 0.5}),
    ({"kind": "load-cell-failure", "channel": "Z2", "start_s": 1.0, "mode": "nan"}, "non-finite", {}),
]


@pytest.mark.parametrize("fault,interlock,limits", FAULTS, ids=[f[0]["kind"] for f in FAULTS])
def test_every_fault_trips_its_interlock_and_the_commands_ramp(tmp_path, reference, fault, interlock, limits):
    r = marths.run(overrides=base(tmp_path, interlocks=limits, faults=[fault]))
    assert r.aborted and r.summary["executive"]["interlock"] == interlock, r.abort_reason
    rec = read_run(r.output)
    assert rec["info"]["executive"]["state"] == "aborted" and rec["info"]["executive"]["interlock"] == interlock
    d = r.data
    k = trip_index(d)
    assert 1000 <= k < 3000
    check_ramped(d, k)
    # no sample before the trip is lost: the rows before the fault are the fault-free run's, bit for bit
    n0 = 1000
    for name in ("measured", "actuator_command", "target", "load_cell"):
        assert np.array_equal(d[name][:n0], reference.data[name][:n0]), name
    assert np.array_equal(rec["data"]["actuator_command"], d["actuator_command"])


def test_supply_loss_on_the_physical_plant_trips_the_tracking_interlock(tmp_path):
    r = marths.run(overrides=base(tmp_path, plant={"model": "physical"}, interlocks={"tracking_limit": 0.5},
                                  record={"scale": 0.3},
                                  faults=[{"kind": "supply-loss", "start_s": 1.0, "magnitude": 0.05}]))
    assert r.aborted and r.summary["executive"]["interlock"] == "tracking-error", r.abort_reason
    check_ramped(r.data, trip_index(r.data))


def test_a_deadline_storm_trips_the_watchdog(tmp_path):
    r = marths.run(overrides=base(tmp_path, loop={"pace": True}, record={"duration": 1.5},
                                  faults=[{"kind": "deadline-storm", "start_s": 0.5, "duration_s": 0.1,
                                           "magnitude": 0.003}]))
    assert r.aborted and r.summary["executive"]["interlock"] == "deadline", r.abort_reason
    assert r.summary["timing"]["longest_miss_run"] >= 10
    check_ramped(r.data, trip_index(r.data))


def test_the_operator_holds_and_resumes_from_another_thread(tmp_path):
    blocks = marths.build(overrides=base(tmp_path, executive={"hold_timeout_s": 5.0}, loop={"pace": True},
                                         record={"duration": 2.0}, interlocks={"deadline": "continue"}))
    ex = exe.Executive()

    def operator():
        time.sleep(0.6)
        ex.hold("operator hold from the test")
        time.sleep(0.4)
        ex.resume()

    th = threading.Thread(target=operator)
    th.start()
    r = marths.run(blocks=blocks, executive=ex, write=False)
    th.join()
    to = [t["to"] for t in r.summary["executive"]["trail"]]
    assert to[:3] == ["armed", "running", "holding"] and "ramp-in" in to and to[-1] == "finished", to
    assert not r.aborted and r.summary["steps"] == 2001
    q = r.data["actuator_command"]
    assert np.abs(np.diff(q, axis=0)).max() < 0.2  # no step anywhere (the test's commands move < 0.1 mm/sample)


def test_sigterm_ramps_to_rest_and_records_the_reason(tmp_path):
    (tmp_path / "term.toml").write_text('[interlocks]\ndeadline = "continue"\n')   # a busy host: SIGTERM only
    p = start_marths("run", str(tmp_path / "term.toml"), "--pace", "-q", "--no-figures", "--output", str(tmp_path),
                     "--name", "term", "--json", stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for _ in range(1200):      # the record appears as the loop starts (after the design, slower on a busy host)
        if (tmp_path / "term.h5").exists() or p.poll() is not None:
            break
        time.sleep(0.05)
    time.sleep(1.0)            # the loop is running, its signal handlers installed
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2, err
    import json

    d = json.loads(out)
    assert "terminated (SIGTERM)" in d["aborted"]
    rec = read_run(d["output"])
    assert rec["info"]["executive"]["interlock"] == "operator"
    data = rec["data"]
    k = int(np.flatnonzero(data["executive_state"][:, 0] > exe.RUNNING)[0])
    q = data["actuator_command"]
    assert np.all(np.abs(np.diff(q[k - 1:], axis=0)) <= 50.0 * DT + 1e-9)  # the default ramp rate, 50 mm/s


def test_sigkill_leaves_an_incomplete_record_with_every_flushed_sample(tmp_path):
    """A paced run killed with SIGKILL 2 s after its record appeared: the file opens, its status is incomplete, and
    it holds the samples up to the last flush (flushed every 0.2 s here), equal to a free-running run of the same
    seed."""
    cfg = tmp_path / "run.toml"
    cfg.write_text('[loop]\npace = true\nflush_s = 0.2\n[output]\nfigures = false\nname = "killed"\n'
                   f'dir = "{tmp_path.as_posix()}"\n')
    p = start_marths("run", str(cfg), "-q", stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    path = tmp_path / "killed.h5"
    for _ in range(600):                     # the record appears when the loop starts (after the design)
        if path.exists():
            break
        time.sleep(0.05)
    time.sleep(2.0)
    p.kill()
    p.wait(timeout=30)
    d = inspect(path)
    assert d["status"] == "incomplete"
    rec = read_run(path)
    n = rec["data"]["time"].shape[0]
    assert n >= 1000  # 2 s of a 1 kHz paced loop minus the last flush period (measured 1800-2000)
    ref = marths.run(overrides={"record": {"duration": n * DT}}, write=False)
    for name in ("target", "measured", "actuator_command", "load_cell"):
        assert np.array_equal(rec["data"][name], ref.data[name][:n]), name


# -------------------------------------------------------------------------------------------- the clock, unit level
class FakeTime:
    """A clock the test drives: sleeping and spinning advance it; a step's work advances it by what the test says."""

    def __init__(self):
        self.t = 0

    def clock(self):
        self.t += 1_000          # every reading of the clock costs 1 us
        return self.t

    def sleep(self, s):
        self.t += int(s * 1e9)


def starts_of(clock, fake, work_ns):
    """Start times of the steps of a loop whose step k takes work_ns[k], paced by ``clock``."""
    clock.start(fake.t)
    starts = []
    for w in work_ns:
        starts.append(fake.t)
        fake.t += w
        clock.wait(fake.t)
    return np.array(starts)


def test_wall_clock_rebases_after_a_miss_instead_of_bursting():
    """One step overruns by 3.5 periods: the next step starts late, at once, and the deadlines are re-based on it,
    so every later step starts a whole period after the one before (no catch-up). A clock that kept its original
    deadlines would start the next three steps back to back, 0.1 ms apart."""
    P = 1_000_000
    work = [100_000] * 5 + [4_500_000] + [100_000] * 20
    fake = FakeTime()
    gaps = np.diff(starts_of(exe.WallClock(1e-3, spin_us=50, clock=fake.clock, sleep=fake.sleep), fake, work))
    assert gaps[5] >= 4_500_000 and np.all(gaps[6:] >= P) and np.all(np.abs(gaps[6:] - P) <= 5_000)

    class NoRebase(exe.WallClock):
        def wait(self, now_ns):
            d = self.deadline
            self.deadline = d + self.period_ns
            if now_ns > d:
                return now_ns - d, True
            self._sleep((d - now_ns) / 1e9)
            return 0, False

    fake = FakeTime()
    bad = np.diff(starts_of(NoRebase(1e-3, clock=fake.clock, sleep=fake.sleep), fake, work))
    assert bad[6:9].max() < 0.2 * P     # the bursts the re-basing prevents


def test_check_readings_kernel_against_hand_cases():
    q, qp = np.array([1.0, 0.0]), np.array([0.0, 0.0])
    z = np.zeros(2)
    stuck = np.zeros(2, np.int64)
    # velocity: 1 mm in 1 ms = 1000 mm/s > 500 mm/s on actuator 0
    assert exe.check_readings(q, qp, np.array([0.5, 0.5]), z, np.ones(2), z, z, np.ones(2), True, z, z.copy(),
                              stuck, 0, 1e-3) == exe.VELOCITY * 10000 + 0
    # force: load cell 1 at 3 kN > 2 kN
    assert exe.check_readings(qp, qp, np.ones(2), np.array([0.0, 3.0]), np.array([5.0, 2.0]), z, z, np.ones(2),
                              True, z, z.copy(), stuck, 0, 1e-3) == exe.FORCE * 10000 + 1
    # tracking: |y - r| = 0.6 > 0.5 on DOF 1; off when tracking is False
    y, r = np.array([0.0, 0.6]), np.zeros(2)
    assert exe.check_readings(qp, qp, np.ones(2), z, np.ones(2), y, r, np.full(2, 0.5), True, z, z.copy(), stuck, 0,
                              1e-3) == exe.TRACKING * 10000 + 1
    assert exe.check_readings(qp, qp, np.ones(2), z, np.ones(2), y, r, np.full(2, 0.5), False, z, z.copy(), stuck,
                              0, 1e-3) == -1
    # stuck: an unchanged reading for 3 steps while a command moves
    s, sp, stuck = np.array([1.0, 2.0]), np.array([1.0, 0.0]), np.zeros(2, np.int64)
    codes = [exe.check_readings(np.array([0.01 * i, 0]), np.array([0.01 * (i - 1), 0]), np.ones(2), z, np.ones(2), z,
                                z, np.ones(2), False, s, sp, stuck, 3, 1e-3) for i in range(1, 4)]
    assert codes[:2] == [-1, -1] and codes[2] == exe.STUCK * 10000 + 0


def test_the_ramp_brings_a_moving_command_to_rest_then_home_within_its_limits():
    q, v = np.array([10.0, -5.0]), np.array([30.0, -60.0])
    rate, acc = np.full(2, 20.0), np.full(2, 400.0)
    lo, hi = np.full(2, -50.0), np.full(2, 50.0)
    hist = [q.copy()]
    for _ in range(5000):
        done = exe.ramp_step(q, v, np.zeros(2), True, rate, acc, DT, lo, hi)
        hist.append(q.copy())
        if done:
            break
    h = np.array(hist)
    assert done and np.allclose(h[-1], 0.0, atol=1e-9)
    dq = np.diff(h, axis=0)
    assert np.all(np.abs(dq) <= 20.0 * DT * (1 + 1e-12))
    assert np.all(np.abs(np.diff(dq[1:], axis=0)) <= 400.0 * DT**2 * (1 + 1e-9) + 1e-15)


def test_realtime_requests_refused_by_the_system_are_one_line(monkeypatch):
    def refuse(*a, **k):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with pytest.raises(marths.ConfigError, match=r"loop.priority = 80: SCHED_FIFO refused"):
        exe.apply_realtime(priority=80)
    assert exe.apply_realtime(priority=80, strict=False)[0].startswith("loop.priority = 80: SCHED_FIFO refused")


class Probe:
    """A compensator that calls ``look()`` at every step, then steps ``inner``: what the loop does inside a run."""

    def __init__(self, inner, look):
        self.inner, self.look, self.dofs = inner, look, inner.dofs

    def reset(self):
        self.inner.reset()

    def step(self, r, y, u):
        self.look()
        self.inner.step(r, y, u)


def test_a_realtime_run_holds_its_cpu_latency_request_for_the_run_only(tmp_path, monkeypatch):
    # the PM QoS interface: a process writes a 32-bit latency to /dev/cpu_dma_latency and the request lasts while the
    # file stays open (the kernel's Documentation/power/pm_qos_interface.rst); here a file stands in for the device
    dev = tmp_path / "cpu_dma_latency"
    dev.write_bytes(b"")
    monkeypatch.setattr(exe, "CPU_LATENCY_DEVICE", str(dev))

    def holders():
        return [fd for fd in os.listdir("/proc/self/fd") if os.path.realpath(f"/proc/self/fd/{fd}") == str(dev)]

    seen = []
    blocks = marths.build(overrides=base(tmp_path, record={"duration": 0.2}, loop={"realtime": True},
                                         interlocks={"deadline": "continue"}))

    def look():
        if len(seen) < 50:
            seen.append((dev.read_bytes(), len(holders())))

    res = marths.run(blocks=blocks.replace(compensator=Probe(blocks.compensator, look)), write=False)
    assert seen[0] == (b"", 0)                          # the warm-up calls, before the run: nothing asked yet
    assert seen[-1] == (struct.pack("i", 0), 1)         # 0 us asked, one descriptor open while the test runs
    assert holders() == []                             # dropped when it ends
    assert not res.aborted


def test_a_refused_cpu_latency_request_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setattr(exe, "CPU_LATENCY_DEVICE", str(tmp_path / "absent" / "cpu_dma_latency"))
    with pytest.raises(marths.ConfigError, match=r"^loop.cpu_latency_us = 0: the CPU latency request was refused "
                       r"\(.*No such file.*\): it needs write access to .*cpu_dma_latency \(root\)$"):
        exe.apply_realtime(cpu_latency_us=0, snap={})
    snap = {}
    notes = exe.apply_realtime(cpu_latency_us=5, snap=snap, strict=False)
    assert len(notes) == 1 and notes[0].startswith("loop.cpu_latency_us = 5: the CPU latency request was refused")
    assert "cpu_latency_fd" not in snap
    exe.restore_realtime(snap)                        # nothing held: nothing to drop


def test_the_garbage_collector_is_paused_inside_the_loop(tmp_path):
    seen = []
    blocks = marths.build(overrides=base(tmp_path, record={"duration": 0.2}))
    marths.run(blocks=blocks.replace(compensator=Probe(blocks.compensator,
                                                       lambda: seen.append(__import__("gc").isenabled()))),
               write=False)
    assert seen and not any(seen[2:])       # the warm-up calls come before the pause
    assert __import__("gc").isenabled()


def test_a_prepared_plant_draws_no_noise_inside_the_run(tmp_path, monkeypatch):
    from marths.plant.virtual import VirtualLBCB

    calls = []
    real = VirtualLBCB._refill_noise
    monkeypatch.setattr(VirtualLBCB, "_refill_noise", lambda self: (calls.append(1), real(self))[1])
    marths.run(overrides=base(tmp_path, record={"duration": 10.0}), write=False)   # 10001 samples > 4096
    assert len(calls) <= 3   # construction, warm-up reset, run reset: none inside the steps


def test_a_multi_rate_model_through_the_loop(tmp_path):
    """[structure] rate_divisor = 4: a 250 Hz shear building under the 1 kHz loop. The model in a thread gives the
    same run as the same schedule computed inline (bit for bit), the response agrees with the single-rate run within
    1 % of its peak (measured 0.13 %), and the record holds the model-rate signals at their rate."""
    runs = {}
    for worker in ("inline", "thread", None):
        st = {"model": "shear-building", "stories": 3, "integrator": "kr-alpha"}
        if worker:
            st.update(rate_divisor=4, model_worker=worker)
        r = marths.run(overrides=base(tmp_path / str(worker), structure=st, compensation={"mode": "none"},
                                      record={"duration": 8.0}))
        assert not r.aborted, r.abort_reason
        runs[worker] = r
    u = {w: r.test_data["target"][:, 0] for w, r in runs.items()}
    assert np.array_equal(u["inline"], u["thread"])
    assert np.abs(u["thread"] - u[None]).max() < 0.01 * np.abs(u[None]).max()
    rec = read_run(runs["thread"].output)
    mr = rec["embedded"]["model_rate"]
    assert mr["attrs"]["rate_divisor"] == 4
    t = mr["arrays"]["time"]
    assert np.allclose(np.diff(t), 0.004) and len(t) == 8001 // 4 + 1


def test_realtime_settings_the_system_refuses_are_printed_as_notes(tmp_path, monkeypatch, capsys):
    import json

    from marths.cli import main

    monkeypatch.setattr(exe, "CPU_LATENCY_DEVICE", str(tmp_path / "absent" / "cpu_dma_latency"))
    cfg = tmp_path / "t.toml"
    cfg.write_text('[interlocks]\ndeadline = "continue"\n')
    rc = main(["run", str(cfg), "--realtime", "--duration", "0.2", "--no-figures", "--output", str(tmp_path / "o"),
               "--json"])
    out = capsys.readouterr()
    assert rc == 0
    assert "marths: note: loop.cpu_latency_us = 0: the CPU latency request was refused" in out.err
    notes = json.loads(out.out)["timing"]["notes"]
    assert [n for n in notes if n.startswith("loop.cpu_latency_us = 0: ")]


def _cpus():
    """This process's CPUs and the one --realtime pins the loop to (the last)."""
    cpus = set(os.sched_getaffinity(0))
    assert len(cpus) >= 2, "this test needs two CPUs (CI has two)"
    return cpus, max(cpus)


def _sleeper():
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    os.sched_setaffinity(p.pid, os.sched_getaffinity(0))
    return p


def test_a_shielded_run_keeps_the_other_processes_off_its_cpu_and_puts_them_back(tmp_path):
    cpus, loop_cpu = _cpus()
    other = _sleeper()
    try:
        seen = []
        blocks = marths.build(overrides=base(tmp_path, record={"duration": 0.2},
                                             loop={"realtime": True, "shield": True},
                                             interlocks={"deadline": "continue"}))

        def look():
            if len(seen) < 50:
                seen.append(set(os.sched_getaffinity(other.pid)))

        res = marths.run(blocks=blocks.replace(compensator=Probe(blocks.compensator, look)), write=False)
        assert not res.aborted
        assert seen[0] == cpus                   # the warm-up, before the run
        assert seen[-1] == cpus - {loop_cpu}     # during the run: everywhere but the loop's CPU
        assert set(os.sched_getaffinity(other.pid)) == cpus     # put back after it
    finally:
        other.kill()
        other.wait()


def test_a_thread_that_changes_its_cpus_during_a_shielded_run_keeps_its_choice():
    cpus, loop_cpu = _cpus()
    mine, keep = _sleeper(), _sleeper()
    shield = {}
    try:
        shield, refused = exe.shield_cpus({loop_cpu})
        assert mine.pid in shield["moved"] and keep.pid in shield["moved"] and refused == 0   # root here and in CI
        assert set(os.sched_getaffinity(keep.pid)) == cpus - {loop_cpu}
        os.sched_setaffinity(keep.pid, {loop_cpu})     # its own choice meanwhile
        exe.unshield_cpus(shield)
        assert set(os.sched_getaffinity(mine.pid)) == cpus
        assert set(os.sched_getaffinity(keep.pid)) == {loop_cpu}
    finally:
        exe.unshield_cpus(shield)                     # whatever failed, the machine gets its CPUs back
        for p in (mine, keep):
            p.kill()
            p.wait()


def test_what_a_shielded_process_starts_during_the_run_gets_its_cpus_back_too():
    cpus, loop_cpu = _cpus()
    # a shell that starts a child after a signal: the child inherits the shell's CPUs of that moment
    parent = subprocess.Popen(["sh", "-c", "trap 'sleep 60 & echo $!; wait' USR1; while :; do sleep 0.05; done"],
                              stdout=subprocess.PIPE, text=True)
    os.sched_setaffinity(parent.pid, cpus)
    shield = {}
    try:
        time.sleep(0.2)
        shield, _ = exe.shield_cpus({loop_cpu})
        assert set(os.sched_getaffinity(parent.pid)) == cpus - {loop_cpu}
        parent.send_signal(signal.SIGUSR1)
        child = int(parent.stdout.readline())
        assert set(os.sched_getaffinity(child)) == cpus - {loop_cpu}     # inherited
        exe.unshield_cpus(shield)
        assert set(os.sched_getaffinity(parent.pid)) == cpus
        assert set(os.sched_getaffinity(child)) == cpus
        os.kill(child, signal.SIGKILL)
    finally:
        exe.unshield_cpus(shield)
        parent.kill()
        parent.wait()


def test_a_shield_without_a_cpu_of_its_own_is_one_line(tmp_path):
    with pytest.raises(marths.ConfigError, match=r"^loop.shield = true needs a CPU of the loop's own to shield: set "
                       r"loop.cpu or loop.realtime = true$"):
        marths.run(overrides=base(tmp_path, record={"duration": 0.2}, loop={"shield": True, "pace": True}),
                   write=False)


def test_marths_run_shield_without_realtime_is_one_line_and_exit_1(tmp_path, capsys):
    from marths.cli import main

    rc = main(["run", "--shield", "--duration", "0.2", "--no-figures", "--output", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.strip().splitlines()[-1] == ("marths: error: loop.shield = true needs a CPU of the loop's own to shield: "
                                            "set loop.cpu or loop.realtime = true")
    assert "Traceback" not in err
