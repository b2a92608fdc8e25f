"""The real-time executive: the run's state machine, its interlocks, the ramps that bring the commands to rest, the
clock.

States::

    idle -> armed -> ramp-in -> running -> ramp-out -> finished
                                   |  ^
                   trip (hold)     v  |  resume (ramp-in)
                                 holding --(timeout or abort)--> ramp-out -> aborted
                   trip (abort), Ctrl-C, SIGTERM, operator abort --------> ramp-out -> aborted

* An **interlock** is a predicate evaluated every step that returns an action: continue, hold or abort. The built-in
  ones: per-actuator stroke (the setup's inverse), velocity and force (load-cell capacity) limits, a tracking-error
  limit per DOF, non-finite readings, stuck sensors (a reading that does not change while the commands move), the
  plant's own health (an optional ``plant.health()``: e.g. the network plant's stale data) and the deadline
  watchdog (N consecutive misses). Each has its action in ``[interlocks]``.
* **Holding** and **ramp-out** never step the commands: from the last command sent, its rate is limited to
  ``ramp_rate`` and brought to zero with at most ``ramp_accel`` (a trapezoidal velocity profile per actuator), so the
  specimen stays loaded where it is (``unload = true`` then ramps it to home, with the same limits). The substructure
  is frozen while the commands ramp; the record goes on.
* The **operator** calls :meth:`Executive.hold`, :meth:`Executive.resume`, :meth:`Executive.abort` (from a signal
  handler, a console thread); the loop acts on them at the next step.
* The **clock** is free-running (as fast as possible) or the wall clock: each step starts at its deadline; after a
  miss the deadlines are re-based on the late step (no catch-up bursts).
"""

from __future__ import annotations

import errno
import math
import os
import signal
import struct
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from ..errors import ConfigError

# states
IDLE, ARMED, RAMP_IN, RUNNING, HOLDING, RAMP_OUT, FINISHED, ABORTED = range(8)
STATE_NAMES = ("idle", "armed", "ramp-in", "running", "holding", "ramp-out", "finished", "aborted")
# actions
CONTINUE, HOLD, ABORT = 0, 1, 2
ACTIONS = {"continue": CONTINUE, "hold": HOLD, "abort": ABORT}
ACTION_NAMES = {v: k for k, v in ACTIONS.items()}
# interlocks checked by the kernel (codes), in the order they are reported
VELOCITY, FORCE, TRACKING, STUCK = 1, 2, 3, 4
KERNEL_INTERLOCKS = {VELOCITY: "velocity", FORCE: "force", TRACKING: "tracking-error", STUCK: "stuck-sensor"}


@njit(cache=True)
def check_readings(q, q_prev, v_dt, tau, f_cap, y, r, e_lim, tracking, s, s_prev, stuck, stuck_n, move_eps):
    """One step of the kernel interlocks; returns code * 10000 + channel of the first one tripped, or -1.

    velocity: |q - q_prev| > v_max dt; force: |tau| > capacity; tracking (when ``tracking``): |y - r| > e_lim;
    stuck sensor: a reading exactly equal to the previous one for ``stuck_n`` consecutive steps while some command
    moves more than ``move_eps``. ``stuck`` (per sensor) counts, ``s_prev`` is updated here.
    """
    out = -1
    moving = False
    for i in range(q.shape[0]):
        d = abs(q[i] - q_prev[i])
        if d > move_eps:
            moving = True
        if out < 0 and d > v_dt[i]:
            out = VELOCITY * 10000 + i
    for i in range(tau.shape[0]):
        if out < 0 and abs(tau[i]) > f_cap[i]:
            out = FORCE * 10000 + i
    if tracking:
        for i in range(y.shape[0]):
            if out < 0 and abs(y[i] - r[i]) > e_lim[i]:
                out = TRACKING * 10000 + i
    for i in range(s.shape[0]):
        if moving and s[i] == s_prev[i]:
            stuck[i] += 1
        else:
            stuck[i] = 0
        s_prev[i] = s[i]
        if out < 0 and stuck_n > 0 and stuck[i] >= stuck_n:
            out = STUCK * 10000 + i
    return out


@njit(cache=True)
def ramp_step(q, v, target, to_target, rate, accel, dt, lo, hi):
    """One sample of the ramp: rate-limit the command velocity ``v`` to ``rate`` and bring it to zero (hold) or to
    the profile that stops at ``target`` (``to_target``) with at most ``accel``; ``q`` advances by v dt, clipped to
    [lo, hi]. Returns True when every actuator is at rest (and at the target when ``to_target``)."""
    done = True
    for i in range(q.shape[0]):
        vi = v[i]
        if vi > rate[i]:
            vi = rate[i]
        elif vi < -rate[i]:
            vi = -rate[i]
        if to_target:
            e = target[i] - q[i]
            vd = math.sqrt(2.0 * accel[i] * abs(e))
            if vd > rate[i]:
                vd = rate[i]
            if vd > abs(e) / dt:          # the last sample lands on the target
                vd = abs(e) / dt
            if e < 0.0:
                vd = -vd
        else:
            vd = 0.0
        dv = vd - vi
        a = accel[i] * dt
        if dv > a:
            dv = a
        elif dv < -a:
            dv = -a
        vi += dv
        qi = q[i] + vi * dt
        if qi > hi[i]:
            qi = hi[i]
            vi = 0.0
        elif qi < lo[i]:
            qi = lo[i]
            vi = 0.0
        q[i] = qi
        v[i] = vi
        if abs(vi) > 1e-9 or (to_target and abs(target[i] - qi) > 1e-9):
            done = False
    return done


def _per_actuator(value, n, default, what):
    if value is None:
        arr = np.full(n, float(default)) if np.isscalar(default) else np.asarray(default, float)
    else:
        arr = np.asarray(value, float).ravel()
        if arr.size == 1:
            arr = np.full(n, float(arr[0]))
    if arr.shape != (n,) or np.any(~(arr > 0)):
        raise ConfigError(f"{what}: one value > 0, or one per actuator ({n}), is needed")
    return arr


@dataclass
class ExecutivePolicy:
    """What the executive does (``[interlocks]`` and ``[executive]``): an action per interlock and the ramps.

    Units are the setup's: actuator strokes (mm for the built-in setups) per s and per s^2, forces (kN), DOF units.
    """

    stroke: int = ABORT
    velocity: int = ABORT
    force: int = ABORT
    tracking: int = HOLD
    non_finite: int = ABORT
    stuck: int = ABORT
    deadline: int = HOLD
    plant_health: int = HOLD                     # the plant's health() reports a fault (stale network data, ...)
    velocity_limit: np.ndarray | None = None     # per actuator; default the setup's velocity capacities
    force_limit: np.ndarray | None = None        # per load cell; default the setup's force capacities
    tracking_limit: np.ndarray | None = None     # per DOF; default none (inf)
    stuck_samples: int = 0                       # 0: no stuck-sensor check
    move_eps: float = 1e-3                       # a command moves when it changes by more than this per step
    deadline_misses: int = 10                    # consecutive misses that trip the watchdog
    ramp_rate: np.ndarray | float = 50.0         # per actuator, units/s
    ramp_accel: np.ndarray | float = 1000.0      # per actuator, units/s^2
    ramp_in_s: float = 0.0
    hold_timeout_s: float = 2.0
    unload: bool = False
    settle_s: float = 0.05                       # after coming to rest, hold this long before ending


def policy_from_config(cfg: dict, setup) -> ExecutivePolicy:
    """The policy of ``[interlocks]`` and ``[executive]`` for ``setup`` (its capacities as the default limits)."""
    il, ex = cfg["interlocks"], cfg["executive"]
    na, nd = len(setup.actuators), len(setup.dofs)
    vel = il["velocity_limit"] if il["velocity_limit"] is not None else getattr(setup, "velocity_limit", None)
    frc = il["force_limit"] if il["force_limit"] is not None else getattr(setup, "force_capacity", None)

    def vec(value, n, what):
        if value is None:
            return np.full(n, np.inf)
        arr = np.asarray(value, float).ravel()
        arr = np.full(n, float(arr[0])) if arr.size == 1 else arr
        if arr.shape != (n,):
            raise ConfigError(f"{what} has {arr.size} values, {n} are needed (or one for all)")
        return np.where(np.isfinite(arr) & (arr > 0), arr, np.inf)

    trk = il["tracking_limit"]
    rot = setup.dofs.rotational()
    if trk is not None:
        t = vec(trk, nd, "interlocks.tracking_limit")
        t = np.where(rot, np.radians(t), t)  # rotations given in degrees
    else:
        t = np.full(nd, np.inf)
    return ExecutivePolicy(
        stroke=ACTIONS[il["stroke"]], velocity=ACTIONS[il["velocity"]], force=ACTIONS[il["force"]],
        tracking=ACTIONS[il["tracking"]], non_finite=ACTIONS[il["non_finite"]], stuck=ACTIONS[il["stuck_sensor"]],
        deadline=ACTIONS[il["deadline"]], plant_health=ACTIONS[il["plant_health"]],
        velocity_limit=vec(vel, na, "interlocks.velocity_limit"),
        force_limit=vec(frc, len(setup.load_cell_channels), "interlocks.force_limit"),
        tracking_limit=t, stuck_samples=int(il["stuck_samples"]), move_eps=float(il["move_eps"]),
        deadline_misses=int(il["deadline_misses"]),
        ramp_rate=_per_actuator(ex["ramp_rate"], na, 50.0, "executive.ramp_rate"),
        ramp_accel=_per_actuator(ex["ramp_accel"], na, 1000.0, "executive.ramp_accel"),
        ramp_in_s=float(ex["ramp_in_s"]), hold_timeout_s=float(ex["hold_timeout_s"]), unload=bool(ex["unload"]),
        settle_s=float(ex["settle_s"]))


@dataclass
class Transition:
    """One entry of the state trail."""

    k: int
    t: float
    from_state: str
    to_state: str
    reason: str

    def as_dict(self) -> dict:
        return {"step": self.k, "t_s": self.t, "from": self.from_state, "to": self.to_state, "reason": self.reason}


@dataclass
class Executive:
    """The run's state and its trail; operator calls set requests that the loop acts on at its next step."""

    policy: ExecutivePolicy = field(default_factory=ExecutivePolicy)
    state: int = IDLE
    trail: list = field(default_factory=list)
    tripped: str = ""          # the interlock (or operator request) that ended or held the run
    reason: str = ""
    _request: int = CONTINUE
    _request_reason: str = ""
    _resume: bool = False
    gated: bool = False        # the loop waits in idle for the operator's arm and in armed for the start (a console)
    _arm: bool = False
    _start: bool = False

    # -- operator calls (thread- and signal-safe: they only set flags)
    def hold(self, reason: str = "operator hold") -> None:
        if self._request < HOLD:
            self._request, self._request_reason = HOLD, reason

    def resume(self) -> None:
        self._resume = True

    def abort(self, reason: str = "operator abort") -> None:
        self._request, self._request_reason = ABORT, reason

    def arm(self) -> None:
        """Arm a gated run waiting in idle (:attr:`gated`): the loop resets the blocks and takes the first reading."""
        self._arm = True

    def start(self) -> None:
        """Start a gated run waiting armed: the test ramps in or runs."""
        self._start = True

    def wait_for(self, what: str, tick=None, poll_s: float = 0.01) -> bool:
        """A gated run waits here for the operator's ``what`` ("arm" or "start"): True when it came, False on an
        abort (the operator's, Ctrl-C or SIGTERM: :attr:`reason` says which). ``tick()`` is called at every poll (the
        console publishes the state). Not gated: True at once."""
        if not self.gated:
            return True
        flag = "_arm" if what == "arm" else "_start"
        try:
            with SignalHandlers(self):
                while True:
                    if tick is not None:
                        tick()
                    if self._request == ABORT:
                        why = self._request_reason or f"operator abort before the {what}"
                        self.tripped, self.reason = "operator", why
                        self._request, self._request_reason = CONTINUE, ""
                        return False
                    if getattr(self, flag):
                        setattr(self, flag, False)
                        self._request, self._request_reason = CONTINUE, ""   # a hold asked before the start
                        return True
                    time.sleep(poll_s)
        except KeyboardInterrupt:
            self.tripped, self.reason = "operator", f"interrupted by the user (Ctrl-C) before the {what}"
            return False

    # -- used by the loop
    def go(self, to: int, k: int, dt: float, reason: str = "") -> None:
        if to != self.state:
            self.trail.append(Transition(k, k * dt, STATE_NAMES[self.state], STATE_NAMES[to], reason))
            self.state = to

    def take_request(self):
        r, why = self._request, self._request_reason
        self._request, self._request_reason = CONTINUE, ""
        return r, why

    def take_resume(self) -> bool:
        r, self._resume = self._resume, False
        return r

    def state_name(self) -> str:
        return STATE_NAMES[self.state]

    def trail_dicts(self) -> list[dict]:
        return [t.as_dict() for t in self.trail]


class SignalHandlers:
    """Ctrl-C and SIGTERM abort through the executive (the commands ramp to rest); SIGUSR1 holds, SIGUSR2 resumes.
    Installed only in the main thread; the previous handlers come back afterwards."""

    def __init__(self, executive: Executive):
        self.ex = executive
        self._old = {}

    def __enter__(self):
        import threading

        if threading.current_thread() is not threading.main_thread():
            return self
        handlers = {signal.SIGINT: lambda s, f: self.ex.abort("interrupted by the user (Ctrl-C)"),
                    signal.SIGTERM: lambda s, f: self.ex.abort("terminated (SIGTERM)")}
        if hasattr(signal, "SIGUSR1"):
            handlers[signal.SIGUSR1] = lambda s, f: self.ex.hold("operator hold (SIGUSR1)")
            handlers[signal.SIGUSR2] = lambda s, f: self.ex.resume()
        for sig, h in handlers.items():
            try:
                self._old[sig] = signal.signal(sig, h)
            except (ValueError, OSError):  # not allowed here
                pass
        return self

    def __exit__(self, *exc):
        for sig, h in self._old.items():
            try:
                signal.signal(sig, h)
            except (ValueError, OSError):
                pass
        return False


# ----------------------------------------------------------------------------------------------------------- clock
class FreeClock:
    """As fast as possible (rehearsal, campaigns): no waiting, no deadlines."""

    realtime = False

    def __init__(self, period_s: float):
        self.period_ns = int(round(period_s * 1e9))

    def start(self, now_ns: int) -> None:
        self.deadline = now_ns

    def wait(self, now_ns: int) -> tuple[int, bool]:
        """Called after a step's work; returns (lateness of the next step's start in ns, missed)."""
        return 0, False


class WallClock(FreeClock):
    """Each step starts at its deadline (sleeping, then spinning the last ``spin_us``); a step that starts late
    re-bases the deadlines on itself: the next deadline is one period after the late start, never a burst."""

    realtime = True

    def __init__(self, period_s: float, spin_us: float = 300.0, clock=None, sleep=None, yield_gil: bool = False):
        """``spin_us``: the last part of each wait is a busy wait (the sleep before it may overrun by tens of us;
        a spin of the whole period keeps the CPU awake, at the price of the core)."""
        super().__init__(period_s)
        self.spin_ns = int(spin_us * 1e3)
        self._clock = clock or time.perf_counter_ns
        self._sleep = sleep or time.sleep
        self.yield_gil = bool(yield_gil)

    def start(self, now_ns: int) -> None:
        self.deadline = now_ns + self.period_ns

    def wait(self, now_ns: int) -> tuple[int, bool]:
        """Wait for the next deadline; returns (lateness of the next step's start, ns; whether it is late)."""
        clock = self._clock
        d = self.deadline
        if now_ns > d:                       # the next step is already late: start it now, re-base on it
            self.deadline = now_ns + self.period_ns
            return now_ns - d, True
        rest = d - now_ns - self.spin_ns
        if rest > 0:
            self._sleep(rest / 1e9)
        t = clock()
        if self.yield_gil:                   # let a model thread run while waiting (a few us of jitter)
            while t < d:
                time.sleep(0)
                t = clock()
        else:
            while t < d:
                t = clock()
        late = t - d
        if late > self.period_ns // 10:      # woken too late (the sleep overran): a miss, and re-base on it
            self.deadline = t + self.period_ns
            return late, True
        self.deadline = d + self.period_ns
        return late, False


def realtime_snapshot() -> dict:
    """What :func:`apply_realtime` changes in this process (its CPUs, its scheduling policy and priority), to be
    put back by :func:`restore_realtime` when the run is over (a Python session that ran a real-time test is left
    as it was)."""
    snap = {}
    try:
        snap["cpus"] = set(os.sched_getaffinity(0))
    except (OSError, AttributeError):
        pass
    try:
        snap["policy"] = os.sched_getscheduler(0)
        snap["priority"] = os.sched_getparam(0).sched_priority
    except (OSError, AttributeError):
        pass
    return snap


def restore_realtime(snap: dict, locked: bool = False) -> None:
    """Undo :func:`apply_realtime`: the other processes' threads back on the loop's CPU, the CPUs and scheduling of
    ``snap``, the CPU latency request dropped, and the memory unlocked if it was locked."""
    unshield_cpus(snap.pop("shield", {}))
    fd = snap.pop("cpu_latency_fd", None)
    if fd is not None:
        try:
            os.close(fd)                    # the kernel drops the request with its last holder
        except OSError:
            pass
    try:
        if "policy" in snap and os.sched_getscheduler(0) != snap["policy"]:
            os.sched_setscheduler(0, snap["policy"], os.sched_param(snap["priority"]))
    except (OSError, AttributeError):
        pass
    try:
        if "cpus" in snap and set(os.sched_getaffinity(0)) != snap["cpus"]:
            os.sched_setaffinity(0, snap["cpus"])
    except (OSError, AttributeError):
        pass
    if locked:
        try:
            import ctypes
            import ctypes.util

            ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True).munlockall()
        except (OSError, AttributeError):
            pass


CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"
PROC = "/proc"


def _stat(tid: int):
    """(parent pid, start time in clock ticks since boot) of a task, from /proc/TID/stat (fields 4 and 22); a task
    id is reused only by another task, with another start time. None when it is gone."""
    try:
        with open(f"{PROC}/{tid}/stat") as fh:
            st = fh.read()
        f = st[st.rindex(")") + 2:].split()
        return int(f[1]), int(f[19])
    except (OSError, ValueError, IndexError):
        return None


def _tasks():
    """Every (process id, thread id) of the machine that can be read."""
    try:
        pids = [int(d) for d in os.listdir(PROC) if d.isdigit()]
    except OSError:
        return
    for pid in pids:
        try:
            tids = [int(t) for t in os.listdir(f"{PROC}/{pid}/task")]
        except OSError:
            continue
        for tid in tids:
            yield pid, tid


def _now_ticks() -> int:
    return int(time.clock_gettime(time.CLOCK_BOOTTIME) * os.sysconf("SC_CLK_TCK"))


def shield_cpus(cpus) -> tuple[dict, int]:
    """Move every thread of every other process off ``cpus`` (the loop's), as ``tuna --isolate`` does on a machine
    without an isolated core: what the loop's sleep leaves of its CPU then stays idle instead of running another
    program on its caches. A thread allowed on ``cpus`` only (a per-CPU kernel thread, another pinned loop) is left
    alone, and so is this process. Returns (what :func:`unshield_cpus` needs to put them back, threads not
    permitted)."""
    cpus = set(cpus)
    me = os.getpid()
    moved, refused = {}, 0
    since = _now_ticks()
    for pid, tid in _tasks():
        if pid == me:
            continue
        try:
            old = set(os.sched_getaffinity(tid))
        except OSError:
            continue
        rest = old - cpus
        if not (old & cpus) or not rest:
            continue
        st = _stat(tid)
        try:
            os.sched_setaffinity(tid, rest)
        except OSError as exc:
            refused += exc.errno == errno.EPERM     # another user's (not a thread the kernel binds: EINVAL)
            continue
        if st is not None:
            moved[tid] = (st[1], old, rest)
    return {"since": since, "moved": moved}, refused


def unshield_cpus(shield: dict) -> int:
    """Undo :func:`shield_cpus`: each moved thread that still exists (the same start time) and still has the CPUs it
    was given gets its own back (one that changed them meanwhile keeps its choice); so do the threads and children
    that moved ones started meanwhile (they inherited the CPUs they were given). Returns the threads restored."""
    moved = shield.get("moved", {})
    if not moved:
        return 0
    back = {}                                   # tid -> (CPUs given, CPUs to put back)
    n = 0
    for tid, (start, old, rest) in moved.items():
        st = _stat(tid)
        if st is None or st[1] != start:
            continue
        back[tid] = (rest, old)
        try:
            if set(os.sched_getaffinity(tid)) == rest:
                os.sched_setaffinity(tid, old)
                n += 1
        except OSError:
            continue
    since = shield.get("since", 0)
    young = []
    for pid, tid in _tasks():
        if tid in moved:
            continue
        st = _stat(tid)
        if st is not None and st[1] >= since:
            young.append((st[1], pid, tid, st[0]))
    for _, pid, tid, ppid in sorted(young):     # parents before children
        src = back.get(pid) if pid != tid else back.get(ppid)   # a new thread: its process's; a new process: its parent's
        if src is None:
            continue
        back[tid] = src
        try:
            if set(os.sched_getaffinity(tid)) == src[0]:
                os.sched_setaffinity(tid, src[1])
                n += 1
        except OSError:
            continue
    return n


def apply_realtime(cpu=None, priority=None, lock_memory=False, cpu_latency_us=None, shield=False, strict=True,
                   snap: dict | None = None) -> list[str]:
    """CPU affinity, SCHED_FIFO, locked memory and a CPU latency request for the loop's process. With ``strict`` a
    request that the system refuses is a :class:`ConfigError` naming the key; otherwise it is returned as a note.
    Returns notes. :func:`realtime_snapshot` before and :func:`restore_realtime` after undo it.

    ``cpu_latency_us``: the longest wake-up latency the CPUs may take while the run lasts, through the kernel's PM
    QoS interface (the number written to ``/dev/cpu_dma_latency``, held while the file stays open, as cyclictest
    does): 0 keeps every CPU out of its idle states, so the loop's sleep ends on a core that stayed awake, its caches
    warm, instead of one that halted (on a VM: that went back to the hypervisor). The open file is kept in ``snap``
    (``cpu_latency_fd``), which :func:`restore_realtime` closes; without ``snap`` the request is not made.

    ``shield``: the other processes' threads leave the loop's CPU while the run lasts (:func:`shield_cpus`; kept in
    ``snap``, put back by :func:`restore_realtime`); with ``cpu`` unset, the CPUs this process may use."""
    notes = []

    def refuse(key, value, why):
        msg = f"loop.{key} = {value}: {why}"
        if strict:
            raise ConfigError(msg)
        notes.append(msg)

    if cpu is not None:
        try:
            os.sched_setaffinity(0, {int(cpu)})
        except (OSError, AttributeError, ValueError) as exc:
            refuse("cpu", cpu, f"CPU affinity refused ({exc}); allowed CPUs: "
                   f"{sorted(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else '?'}")
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        except (OSError, AttributeError) as exc:
            refuse("priority", priority, f"SCHED_FIFO refused ({exc}): it needs root or CAP_SYS_NICE and a "
                   "real-time budget (see docs/realtime.md)")
    if lock_memory:
        try:
            import ctypes
            import ctypes.util

            libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
            if libc.mlockall(1 | 2) != 0:  # MCL_CURRENT | MCL_FUTURE
                raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
        except (OSError, AttributeError) as exc:
            refuse("lock_memory", "true", f"mlockall refused ({exc}): it needs CAP_IPC_LOCK or a large enough "
                   "RLIMIT_MEMLOCK (ulimit -l)")
    if cpu_latency_us is not None and snap is not None:
        try:
            fd = os.open(CPU_LATENCY_DEVICE, os.O_WRONLY)
            try:
                os.write(fd, struct.pack("i", int(cpu_latency_us)))
            except OSError:
                os.close(fd)
                raise
            snap["cpu_latency_fd"] = fd
        except OSError as exc:
            refuse("cpu_latency_us", f"{cpu_latency_us:g}", f"the CPU latency request was refused ({exc}): it needs "
                   f"write access to {CPU_LATENCY_DEVICE} (root)")
    if shield and snap is not None and hasattr(os, "sched_getaffinity"):
        mine = set(os.sched_getaffinity(0))
        shield_, refused = shield_cpus(mine)
        snap["shield"] = shield_
        moved = shield_["moved"]
        if refused and not moved:
            refuse("shield", "true", f"no other process's thread could be moved off CPU {sorted(mine)} ({refused} "
                   "refused): it needs root or CAP_SYS_NICE")
        elif refused:
            notes.append(f"loop.shield = true: {refused} threads of other processes could not be moved off CPU "
                         f"{sorted(mine)} (not permitted); {len(moved)} were")
    return notes


def timing_summary(compute_ns: np.ndarray, lateness_ns: np.ndarray, missed: np.ndarray, starts_ns: np.ndarray,
                   period_s: float) -> dict:
    """Per-step compute time and lateness percentiles, deadline misses (count and longest run), the closest and
    widest spacing of consecutive plant steps (jitter)."""
    n = len(compute_ns)
    if n == 0:
        return {"deadline_misses": 0, "longest_miss_run": 0, "lateness_us_p99": None, "compute_us_p999": None}
    c = compute_ns / 1e3
    lat = lateness_ns / 1e3
    runs, cur = 0, 0
    for m in missed:
        cur = cur + 1 if m else 0
        runs = max(runs, cur)
    out = {"deadline_misses": int(np.count_nonzero(missed)), "longest_miss_run": int(runs),
           "lateness_us_p50": float(np.percentile(lat, 50)), "lateness_us_p99": float(np.percentile(lat, 99)),
           "lateness_us_max": float(lat.max()), "compute_us_p50": float(np.percentile(c, 50)),
           "compute_us_p99": float(np.percentile(c, 99)), "compute_us_p999": float(np.percentile(c, 99.9)),
           "compute_us_max": float(c.max())}
    if n > 1:
        gaps = np.diff(starts_ns) / 1e3
        out.update({"step_gap_us_min": float(gaps.min()), "step_gap_us_max": float(gaps.max()),
                    "jitter_us_p99": float(np.percentile(np.abs(gaps - period_s * 1e6), 99))})
    return out
