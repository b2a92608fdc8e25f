"""The hybrid loop: substructure -> compensator -> setup (inverse) -> plant -> setup (measure), once per step,
owned by the executive (:mod:`marths.loop.executive`).

Order of one step k (dt apart), as on the real-time target:

1. read the DAQ sample k (plant arrays) and transform it: measured DOFs y_k and restoring forces f_k (setup.measure);
2. running: the compensator turns the target r_k of the substructure and y_k into the command u_k (setup's DOFs), the
   setup's inverse turns u_k into actuator commands q_k; holding or ramping out: q_k comes from the ramp instead;
3. the interlocks look at the step (the plant's health, stroke, velocity, force, tracking error, non-finite and stuck
   readings, the deadline watchdog, the operator's requests); a trip replaces q_k by the first sample of the ramp to
   rest;
4. the plant applies q_k and returns sample k+1; running, the substructure advances to k+1 with the ground
   accelerations at t_k and t_k+1 and f_k (frozen while holding or ramping);
5. the clock waits for the next deadline (wall clock) or not (free-running); the record is streamed in the slack.

The blocks declare their dimensions (:mod:`marths.blocks`); the loop checks that they fit together and sizes every
recorded channel from those declarations: every channel is a 2-D array (samples x columns) with a name and a unit per
column; ``time`` is the axis. A run that stops early (interlock, NaN from a sensor, Ctrl-C, an exception) keeps
every sample up to the step that stopped it, and the samples of the ramp that followed.
"""

from __future__ import annotations

import gc
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..blocks import Signals, check_assembly, plant_monitors
from ..errors import ConfigError, InterlockError
from . import executive as exe


@dataclass(frozen=True)
class Channel:
    """A recorded channel: its column names and units and what it is."""

    signals: Signals
    description: str

    @property
    def columns(self) -> tuple:
        return self.signals.names

    @property
    def units(self) -> tuple:
        return self.signals.units


#: the channels every run records (their columns come from the blocks' declarations)
DESCRIPTIONS = {
    "ground_accel": "ground acceleration fed to the substructure at this step, per component",
    "target": "target r from the substructure, in the setup's DOFs",
    "command": "command u from the compensator, in the setup's DOFs",
    "measured": "measured DOFs y (the setup's forward transformation of the sensor readings)",
    "actuator_command": "actuator commands q (the setup's inverse of the command)",
    "actuator_stroke": "actuator strokes measured by the actuators' transducers (LVDTs)",
    "sensor_stroke": "displacement channels the setup measures from",
    "load_cell": "load-cell forces",
    "restoring_force": "restoring forces f = J^T tau at the setup's DOFs",
    "substructure_state": "numerical substructure state",
    "executive_state": "state of the executive: 2 ramp-in, 3 running, 4 holding, 5 ramp-out (loop.executive)",
    "step_timing": "compute time of the step and lateness of its start against its deadline",
}


def channel_layout(substructure, setup, plant) -> dict[str, Channel]:
    """The channels a loop with these blocks records, with their columns and units (time excluded)."""
    out = {
        "ground_accel": substructure.ground,
        "target": setup.dofs,
        "command": setup.dofs,
        "measured": setup.dofs,
        "actuator_command": setup.actuators,
        "actuator_stroke": plant.actuators,
        "sensor_stroke": plant.sensor_channels,
        "load_cell": plant.load_cell_channels,
        "restoring_force": setup.forces,
        "substructure_state": substructure.states,
        "executive_state": Signals(("state",), ""),
        "step_timing": Signals(("compute", "lateness"), "us"),
    }
    layout = {name: Channel(sig, DESCRIPTIONS[name]) for name, sig in out.items()}
    for name, mon in plant_monitors(plant).items():
        if name in layout or name == "time":
            raise ConfigError(f"the plant's monitor '{name}' has the name of a loop channel")
        layout[name] = Channel(mon.signals, mon.description)
    return layout


@dataclass
class LoopResult:
    """What a loop run returns: the recorded channels (trimmed to the samples taken) and how it went."""

    data: dict[str, np.ndarray]
    steps: int                        # steps of the test the substructure took (the record's length when complete)
    step_ns: np.ndarray               # compute time of every recorded sample
    aborted: bool = False
    abort_reason: str = ""
    deadline_misses: int = 0
    wall_s: float = 0.0
    channels: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    samples: int = 0                  # rows recorded: the steps plus the ramp that followed a trip or the end
    state: str = "finished"           # the executive's final state
    interlock: str = ""               # the interlock (or operator request) that held or ended the run
    trail: list = field(default_factory=list)
    realtime: dict = field(default_factory=dict)

    @property
    def test_mask(self) -> np.ndarray:
        """The rows of the test itself (ramp-in and running), without the ramps and holds around it."""
        st = self.data.get("executive_state")
        if st is None:
            return np.ones(self.samples or self.steps, dtype=bool)
        return np.isin(st[:, 0], (2, 3))

    @property
    def test_data(self) -> dict:
        """Every channel on the rows of the test itself (:attr:`test_mask`)."""
        m = self.test_mask
        return {k: v[m] for k, v in self.data.items()}

    def timing(self, dt: float) -> dict:
        """Median and p99 of the loop's step time (us), the real-time factor (simulated time / wall time), and the
        deadline figures (misses, longest run of misses, lateness and compute percentiles)."""
        n = self.samples or self.steps
        out = {"deadline_misses": int(self.deadline_misses)}
        if n == 0:
            out.update({"step_us_median": float("nan"), "step_us_p99": float("nan"),
                        "realtime_factor": float("nan")})
            return out
        us = self.step_ns[:n] / 1000.0
        out.update({"step_us_median": float(np.median(us)), "step_us_p99": float(np.percentile(us, 99)),
                    "realtime_factor": float(n * dt / self.wall_s) if self.wall_s > 0 else float("inf")})
        out.update({k: v for k, v in self.realtime.items() if k != "deadline_misses"})
        return out


def ground_matrix(ground_accel, n_components: int) -> np.ndarray:
    """The ground motion as (samples, components), checked against what the substructure takes."""
    ag = np.asarray(ground_accel, dtype=float)
    if ag.ndim == 1:
        ag = ag[:, None]
    if ag.ndim != 2 or ag.shape[1] != n_components:
        raise ConfigError(f"the ground motion has {ag.shape[1] if ag.ndim == 2 else '?'} components, the "
                          f"substructure takes {n_components}")
    if not np.isfinite(ag).all():
        raise InterlockError("ground acceleration has non-finite samples")
    return np.ascontiguousarray(ag)


class HybridLoop:
    """Wires the blocks of one test and runs them step by step under the executive.

    Parameters
    ----------
    substructure : a :class:`marths.blocks.Substructure`
    compensator : a :class:`marths.blocks.Compensator`
    setup : a :class:`marths.blocks.Setup` (e.g. the platform's CartesianTransforms, an actuator-space setup)
    plant : a :class:`marths.blocks.Plant`
    ground_accel : (n,) or (n, components) ground acceleration at the loop step, in the substructure's units
    dt : loop step, s
    stroke_limits : (n_act, 2) allowed actuator commands, default the setup's; a command outside trips the stroke
        interlock
    pace : wall-clock pacing (each step at its deadline; re-based after a miss) instead of free-running
    progress : callable(k, n) called every ``progress_every`` steps
    policy : :class:`marths.loop.executive.ExecutivePolicy` (interlock actions and limits, ramps); default: stroke
        and non-finite readings abort, no velocity/force/tracking limits, ramps at 50 units/s and 1000 units/s^2
    executive : an :class:`~marths.loop.executive.Executive` to take operator calls (hold/resume/abort) from outside
    stream : a :class:`marths.store.stream.RunStream` the samples are streamed to (in the slack of paced steps)
    faults : an object with ``deadline_delay_s(k)`` (fault injection: a deadline storm delays step k)
    realtime : dict(cpu=, priority=, lock_memory=, strict=) applied to the process for the run
    live : a live view of the run (:class:`marths.console.LiveConsole`, or any object with ``open(loop, n_max)``,
        an ``every`` attribute and ``publish(rec, k, executive, misses)``): published every ``every`` samples in the
        slack where the record is streamed, and while a gated executive waits for the operator's arm and start;
        with ``realtime``, its optional ``keep_off(cpus)`` is told the CPUs the loop was pinned to
    """

    def __init__(self, substructure, compensator, setup, plant, ground_accel, dt, stroke_limits=None,
                 pace=False, progress=None, progress_every=1000, *, policy=None, executive=None, stream=None,
                 faults=None, realtime=None, live=None):
        check_assembly(substructure, compensator, setup, plant)
        self.sub, self.comp, self.setup, self.plant = substructure, compensator, setup, plant
        self.ag = ground_matrix(ground_accel, len(substructure.ground))
        self.dt = float(dt)
        for role, block in (("plant", plant), ("substructure", substructure), ("compensator", compensator)):
            bdt = getattr(block, "dt", None)
            if isinstance(bdt, (int, float)) and not isinstance(bdt, bool) and bdt > 0 \
                    and abs(bdt - self.dt) > 1e-9 * self.dt and not getattr(block, "multirate", False):
                raise ConfigError(f"the {role} runs at dt = {bdt:g} s, the loop at dt = {self.dt:g} s")
        self.stroke_limits = None if stroke_limits is None else np.asarray(stroke_limits, float)
        self.pace = bool(pace)
        self.progress = progress
        self.progress_every = int(progress_every)
        self.layout = channel_layout(substructure, setup, plant)
        na = len(setup.actuators)
        self.policy = policy or exe.ExecutivePolicy(velocity_limit=np.full(na, np.inf),
                                                    force_limit=np.full(len(setup.load_cell_channels), np.inf),
                                                    tracking_limit=np.full(len(setup.dofs), np.inf),
                                                    ramp_rate=np.full(na, 50.0), ramp_accel=np.full(na, 1000.0))
        self.executive = executive or exe.Executive(self.policy)
        self.executive.policy = self.policy
        self.stream = stream
        self.faults = faults
        self.realtime = realtime
        self.live = live

    @property
    def tr(self):  # the name of the setup before setups were general
        return self.setup

    def _warm_up(self):
        """Call every block once (numba compiles or loads its kernels here, not inside the timed loop)."""
        sub, comp, setup, plant = self.sub, self.comp, self.setup, self.plant
        sub.reset()
        comp.reset()
        plant.reset()
        setup.reset()
        u = np.zeros(len(setup.dofs))
        q = np.zeros(len(setup.actuators))
        setup.measure(plant.sensors, plant.load_cells)
        comp.step(sub.target, setup.y, u)
        setup.inverse(u, q)
        plant.step(np.zeros_like(q))
        sub.step(self.ag[0], self.ag[0], setup.f)
        z = np.zeros(len(q))
        exe.check_readings(q, z, np.ones(len(q)), plant.load_cells, np.ones(len(plant.load_cells)), setup.y,
                           setup.y, np.ones(len(setup.y)), True, plant.sensors, plant.sensors.copy(),
                           np.zeros(len(plant.sensors), np.int64), 0, 1e-3)
        exe.ramp_step(z.copy(), z.copy(), z, True, np.ones(len(q)), np.ones(len(q)), self.dt, z - 1, z + 1)

    def extra_samples(self) -> int:
        """Rows the record keeps beyond the test for the ramps and holds that may follow (bounded)."""
        p = self.policy
        rate = np.min(np.asarray(p.ramp_rate, float))
        acc = np.min(np.asarray(p.ramp_accel, float))
        lim = self.setup.stroke_limits if self.stroke_limits is None else self.stroke_limits
        span = float(np.max(np.abs(np.asarray(lim, float)))) if np.size(lim) else 0.0
        span = span if np.isfinite(span) else 100.0
        t = p.hold_timeout_s + 4.0 * rate / acc + (span / rate if p.unload else 0.0) + p.settle_s + p.ramp_in_s + 1.0
        return int(np.ceil(t / self.dt)) + 10

    def _allocate(self, n):
        rec = {"time": np.zeros(n)}
        for name, ch in self.layout.items():
            rec[name] = np.zeros((n, len(ch.signals)))
        return rec

    def run(self) -> LoopResult:
        n = len(self.ag)
        N = n + self.extra_samples()
        rec = self._allocate(N)
        step_ns = np.zeros(N, dtype=np.int64)
        lateness_ns = np.zeros(N, dtype=np.int64)
        missed = np.zeros(N, dtype=bool)
        starts_ns = np.zeros(N, dtype=np.int64)
        sub, comp, setup, plant = self.sub, self.comp, self.setup, self.plant
        ex, pol = self.executive, self.policy
        prepare = getattr(plant, "prepare", None)
        if callable(prepare):
            prepare(N + 2)
        set_ground = getattr(sub, "set_ground", None)
        if callable(set_ground):  # a multi-rate substructure reads the ground motion at its own step ends
            set_ground(self.ag)
        saved_limits = None if self.stroke_limits is None else np.array(setup.stroke_limits, dtype=float)
        live = self.live
        if live is not None:
            live.open(self, N)
        try:
            self._warm_up()
            if not self._await_operator("arm", rec):     # a gated executive: idle until the operator arms
                return self._stopped_by_operator(rec, step_ns)
            sub.reset()
            comp.reset()
            plant.reset()
            setup.reset()
            start = getattr(sub, "start", None)
            if callable(start):   # a substructure that connects to something (a remote client) starts here
                start()
        except InterlockError as exc:
            return self._nothing(rec, step_ns, f"before the first step: {exc}")
        except Exception as exc:  # a block that fails on its first call: say which error, record nothing
            return self._nothing(rec, step_ns, f"{type(exc).__name__} before the first step: {exc}")
        na = len(setup.actuators)
        u = np.zeros(len(setup.dofs))
        q = np.zeros(na)
        q_prev = np.zeros(na)
        v = np.zeros(na)
        home = np.zeros(na)
        if self.stroke_limits is not None:
            setup.stroke_limits[:] = self.stroke_limits
        lim = setup.stroke_limits
        lo, hi = np.ascontiguousarray(lim[:, 0], float), np.ascontiguousarray(lim[:, 1], float)
        names, units = setup.actuators.names, setup.actuators.units
        dt = self.dt
        v_dt = np.ascontiguousarray(np.asarray(pol.velocity_limit, float) * dt)
        f_cap = np.ascontiguousarray(pol.force_limit, float)
        e_lim = np.ascontiguousarray(pol.tracking_limit, float)
        rate = np.ascontiguousarray(np.broadcast_to(np.asarray(pol.ramp_rate, float), (na,)))
        accel = np.ascontiguousarray(np.broadcast_to(np.asarray(pol.ramp_accel, float), (na,)))
        ns = len(plant.sensors)
        s_prev = np.zeros(ns)
        stuck = np.zeros(ns, dtype=np.int64)
        stuck_n = int(pol.stuck_samples)
        tracking_on = bool(np.any(np.isfinite(e_lim)))
        monitors = [(rec[name], mon.array) for name, mon in plant_monitors(plant).items()]
        health = getattr(plant, "health", None)       # optional: None while the readings can be trusted
        health = health if callable(health) and pol.plant_health != exe.CONTINUE else None
        r_t, r_ag, r_r, r_u, r_y = rec["time"], rec["ground_accel"], rec["target"], rec["command"], rec["measured"]
        r_q, r_l, r_s, r_lc, r_f = (rec["actuator_command"], rec["actuator_stroke"], rec["sensor_stroke"],
                                    rec["load_cell"], rec["restoring_force"])
        r_x, r_st, r_tm = rec["substructure_state"], rec["executive_state"], rec["step_timing"]
        ends = hasattr(sub, "finished")      # a substructure that ends the test itself (a remote client)
        ag = self.ag
        ag_next = np.ascontiguousarray(np.vstack([ag[1:], ag[-1:]]))
        y, f = setup.y, setup.f  # updated in place by setup.measure
        target = sub.target
        clock = time.perf_counter_ns
        spin = (self.realtime or {}).get("spin_us", 300.0)
        threaded = getattr(sub, "multirate", False)  # a model in a thread needs the GIL while the loop waits
        wall = (exe.WallClock(dt, spin_us=spin, yield_gil=threaded) if self.pace else exe.FreeClock(dt))
        paced = self.pace
        half = int(0.5 * dt * 1e9)
        last_plant = -half
        stream = self.stream
        faults = self.faults
        delay = getattr(faults, "deadline_delay_s", None) if faults is not None else None
        every = self.progress_every
        ramp_in = max(0, int(round(pol.ramp_in_s / dt)))
        hold_steps = int(round(pol.hold_timeout_s / dt))
        settle = max(0, int(round(pol.settle_s / dt)))
        ex.trail = []
        ex.state = exe.IDLE
        ex.tripped, ex.reason = "", ""
        ex.go(exe.ARMED, 0, dt, ("operator arm: " if ex.gated else "") + "blocks reset, first reading taken")
        if not self._await_operator("start", rec):
            self._release(saved_limits)
            return self._stopped_by_operator(rec, step_ns)
        ex.go(exe.RAMP_IN if ramp_in else exe.RUNNING, 0, dt, "operator start" if ex.gated else "start")
        live_every = live.every if live is not None else 0
        j = 0                  # steps of the test (the substructure's)
        k = 0                  # samples recorded
        ramp_k = 0             # samples into a ramp-in / hold / settle
        final = exe.FINISHED
        consecutive = 0
        misses = 0
        rt_notes = []
        rt_snap = None
        if self.realtime:
            rt_snap = exe.realtime_snapshot()
            rt_notes = exe.apply_realtime(**{k: v for k, v in self.realtime.items() if k != "spin_us"}, snap=rt_snap)
            keep_off = getattr(live, "keep_off", None)
            if callable(keep_off) and hasattr(os, "sched_getaffinity"):
                keep_off(os.sched_getaffinity(0))       # the live view's processes leave the loop's CPU to it
        gc_was = gc.isenabled()
        gc.collect()
        gc.freeze()          # what exists now is never collected: no full collection can stall the run
        gc.disable()
        t_start = clock()
        wall.start(t_start)
        try:
            with exe.SignalHandlers(ex):
                while k < N:
                    t0 = clock()
                    starts_ns[k] = t0
                    state = ex.state
                    ok = setup.measure(plant.sensors, plant.load_cells)
                    trip, why, name = exe.CONTINUE, "", ""
                    if state == exe.RUNNING or state == exe.RAMP_IN:
                        comp.step(target, y, u)
                        bad = setup.inverse(u, q)
                        if state == exe.RAMP_IN:
                            s = min(1.0, (ramp_k + 1) / ramp_in) if ramp_in else 1.0
                            s = s * s * (3.0 - 2.0 * s)        # smooth step from the held command
                            q[:] = q_prev + s * (q - q_prev)
                        sick = health() if health is not None else None
                        if sick is not None:
                            trip, name = pol.plant_health, str(sick[0])
                            why = f"{sick[1]} at t = {k * dt:.3f} s"
                        elif not ok:
                            trip, name = pol.non_finite, "non-finite"
                            why = f"non-finite reading from {_first_bad(plant)} at t = {k * dt:.3f} s"
                        elif bad >= 0:
                            trip, name = pol.stroke, "stroke"
                            why = (f"actuator {names[bad]} stroke command {q[bad]:.3f} {units[bad]} outside its "
                                   f"limits [{lim[bad, 0]:.1f}, {lim[bad, 1]:.1f}] {units[bad]} at t = {k * dt:.3f} s")
                        else:
                            code = exe.check_readings(q, q_prev, v_dt, plant.load_cells, f_cap, y, target, e_lim,
                                                      tracking_on and state == exe.RUNNING, plant.sensors, s_prev,
                                                      stuck, stuck_n, pol.move_eps)
                            if code >= 0:
                                trip, name, why = self._describe(code, q, q_prev, plant, y, target, k)
                    else:
                        if not ok and ex.tripped != "non-finite":
                            pass  # readings keep being recorded; the commands come from the ramp
                    req, req_why = ex.take_request()
                    if req > trip:
                        trip, name, why = req, "operator", req_why or "operator request"
                    if ends and sub.fault:   # the cause of whatever else this step trips (a target frozen mid-motion)
                        trip, name, why = exe.ABORT, "substructure", sub.fault
                    if consecutive >= pol.deadline_misses > 0 and pol.deadline > trip:
                        trip, name = pol.deadline, "deadline"
                        why = f"{consecutive} consecutive deadlines missed at t = {k * dt:.3f} s"
                        consecutive = 0
                    if trip != exe.CONTINUE and state in (exe.RUNNING, exe.RAMP_IN, exe.HOLDING):
                        if not ex.tripped or trip == exe.ABORT:
                            ex.tripped, ex.reason = name, why
                        if trip == exe.HOLD and state != exe.HOLDING:
                            ex.go(exe.HOLDING, k, dt, f"{name}: {why}")
                            ramp_k = 0
                        elif trip == exe.ABORT:
                            ex.go(exe.RAMP_OUT, k, dt, f"{name}: {why}")
                            final = exe.ABORTED
                            ramp_k = 0
                        q[:] = q_prev
                        state = ex.state
                    if state == exe.HOLDING and ex.take_resume():
                        ex.go(exe.RAMP_IN, k, dt, "operator resume")
                        ramp_in = max(ramp_in, int(round(0.2 / dt)))
                        ramp_k = 0
                        state = ex.state
                    if state == exe.HOLDING or state == exe.RAMP_OUT:
                        if trip == exe.CONTINUE:
                            q[:] = q_prev
                        rest = exe.ramp_step(q, v, home, state == exe.RAMP_OUT and pol.unload, rate, accel, dt,
                                             lo, hi)
                        if state == exe.HOLDING:
                            ramp_k += 1
                            if ramp_k > hold_steps:
                                ex.go(exe.RAMP_OUT, k, dt, f"held {pol.hold_timeout_s:g} s without a resume")
                                final = exe.ABORTED
                                ramp_k = 0
                        elif rest:
                            ramp_k += 1
                    else:
                        np.subtract(q, q_prev, out=v)
                        v /= dt
                    r_t[k] = k * dt
                    r_ag[k] = ag[j if j < n else n - 1]
                    r_r[k] = target
                    r_u[k] = u
                    r_y[k] = y
                    r_q[k] = q
                    r_l[k] = plant.lvdt
                    r_s[k] = plant.sensors
                    r_lc[k] = plant.load_cells
                    r_f[k] = f
                    r_x[k] = sub.state
                    r_st[k, 0] = ex.state
                    for arr, src in monitors:
                        arr[k] = src
                    guard = 0
                    if paced:  # never two plant steps closer than half a period, whatever delayed this one
                        tp = clock()
                        tg = tp
                        while tp - last_plant < half:
                            tp = clock()
                        guard = tp - tg          # waiting, not computing: left out of the compute time
                        last_plant = tp
                        starts_ns[k] = tp
                    plant.step(q)
                    q_prev[:] = q
                    state = ex.state
                    if state == exe.RUNNING or state == exe.RAMP_IN:
                        sub.step(ag[j], ag_next[j], f)
                        j += 1
                        if state == exe.RAMP_IN:
                            ramp_k += 1
                            if ramp_k >= ramp_in:
                                ex.go(exe.RUNNING, k + 1, dt, "ramped in")
                        if j >= n:
                            ex.go(exe.RAMP_OUT, k + 1, dt, "end of the record")
                            ramp_k = 0
                        elif ends and sub.finished:
                            ex.go(exe.RAMP_OUT, k + 1, dt, getattr(sub, "finish_reason", "") or "the substructure ended the test")
                            ramp_k = 0
                    if delay is not None:
                        d = delay(k)
                        if d > 0.0:
                            t_end = clock() + int(d * 1e9)
                            while clock() < t_end:
                                pass
                    t1 = clock()
                    step_ns[k] = t1 - t0 - guard
                    r_tm[k, 0] = step_ns[k] / 1e3
                    k += 1
                    if ex.state == exe.RAMP_OUT and ramp_k > settle:
                        ex.go(final, k, dt, "at rest" if final == exe.FINISHED else "at rest after the trip")
                        break
                    if stream is not None and (wall.realtime or k % 256 == 0):
                        if not wall.realtime or wall.deadline - clock() > 500_000:
                            stream.write(rec, k)
                            if stream.due():
                                stream.flush()
                    if live is not None and k % live_every == 0:
                        live.publish(rec, k, ex, misses)
                    late, miss = wall.wait(clock())
                    if k < N:
                        lateness_ns[k] = late
                        r_tm[k, 1] = late / 1e3
                    if miss:
                        missed[k - 1] = True
                        misses += 1
                        consecutive += 1
                    else:
                        consecutive = 0
                    if every and k % every == 0 and self.progress is not None:
                        self.progress(min(j, n), n)
                else:
                    ex.go(exe.ABORTED, k, dt, "the record's room for the ramp ran out")
                    final = exe.ABORTED
        except InterlockError as exc:
            ex.tripped, ex.reason = ex.tripped or "interlock", str(exc)
            ex.go(exe.ABORTED, k, dt, str(exc))
        except KeyboardInterrupt:
            ex.tripped, ex.reason = "operator", f"interrupted by the user at t = {k * dt:.3f} s"
            ex.go(exe.ABORTED, k, dt, ex.reason)
        except Exception as exc:  # keep the samples of any failure, say what it was
            ex.tripped, ex.reason = "error", f"{type(exc).__name__}: {exc} at t = {k * dt:.3f} s"
            ex.go(exe.ABORTED, k, dt, ex.reason)
        finally:
            gc.unfreeze()
            if gc_was:
                gc.enable()
            if rt_snap is not None:     # the process as it was before the run (a Python session goes on)
                exe.restore_realtime(rt_snap, bool(self.realtime.get("lock_memory")))
            self._release(saved_limits)
        wall_s = (clock() - t_start) / 1e9
        if self.progress is not None:
            self.progress(min(j, n), n)
        if stream is not None:
            stream.write(rec, k)
        if live is not None:
            live.publish(rec, k, ex, misses)
        data = {name: arr[:k] for name, arr in rec.items()}
        aborted = ex.state == exe.ABORTED
        reason = ex.reason if aborted else ""
        realtime = exe.timing_summary(step_ns[:k], lateness_ns[:k], missed[:k], starts_ns[:k], dt)
        if rt_notes:
            realtime["notes"] = rt_notes
        return LoopResult(data, j, step_ns[:k], aborted, reason, misses, wall_s, dict(self.layout), samples=k,
                          state=ex.state_name(), interlock=ex.tripped, trail=ex.trail_dicts(), realtime=realtime)

    def _release(self, saved_limits) -> None:
        """The run is over (or never started): the setup gets its own stroke limits back (those given to this loop
        are this run's) and a substructure that holds a connection closes it."""
        if saved_limits is not None:
            self.setup.stroke_limits[:] = saved_limits
        close = getattr(self.sub, "close", None)
        if callable(close):
            close()

    def _await_operator(self, what: str, rec) -> bool:
        """A gated executive waits for the operator's ``what`` (arm, start), the live view published meanwhile."""
        ex, live = self.executive, self.live
        tick = None if live is None else (lambda: live.publish(rec, 0, ex, 0))
        return ex.wait_for(what, tick)

    def _stopped_by_operator(self, rec, step_ns) -> LoopResult:
        """The run the operator aborted before its start: no samples, aborted, the operator's reason."""
        ex = self.executive
        ex.go(exe.ABORTED, 0, self.dt, f"operator: {ex.reason}")
        if self.live is not None:
            self.live.publish(rec, 0, ex, 0)
        res = self._nothing(rec, step_ns, ex.reason)
        res.interlock, res.trail = "operator", ex.trail_dicts()
        return res

    def _nothing(self, rec, step_ns, reason: str) -> LoopResult:
        return LoopResult({name: arr[:0] for name, arr in rec.items()}, 0, step_ns[:0], True, reason, 0, 0.0,
                          dict(self.layout), samples=0, state="aborted", interlock="error",
                          trail=[{"step": 0, "t_s": 0.0, "from": "idle", "to": "aborted", "reason": reason}])

    def _describe(self, code: int, q, q_prev, plant, y, r, k: int):
        """(action, interlock name, one-line reason) of a kernel interlock code."""
        pol, dt, setup = self.policy, self.dt, self.setup
        kind, i = divmod(int(code), 10000)
        t = f"at t = {k * dt:.3f} s"
        if kind == exe.VELOCITY:
            a, u = setup.actuators.names[i], setup.actuators.units[i]
            return (pol.velocity, "velocity", f"actuator {a} command rate {abs(q[i] - q_prev[i]) / dt:.1f} {u}/s above "
                    f"its limit {pol.velocity_limit[i]:g} {u}/s {t}")
        if kind == exe.FORCE:
            c, u = plant.load_cell_channels.names[i], plant.load_cell_channels.units[i]
            return (pol.force, "force", f"load cell {c} reads {plant.load_cells[i]:.3f} {u}, above its capacity "
                    f"{pol.force_limit[i]:g} {u} {t}")
        if kind == exe.TRACKING:
            d, u = setup.dofs.names[i], setup.dofs.units[i]
            err, limv = abs(y[i] - r[i]), pol.tracking_limit[i]
            if u == "rad":
                err, limv, u = np.degrees(err), np.degrees(limv), "deg"
            return (pol.tracking, "tracking-error", f"DOF {d} tracking error {err:.4g} {u} above its limit "
                    f"{limv:g} {u} {t}")
        c = plant.sensor_channels.names[i]
        return (pol.stuck, "stuck-sensor", f"sensor {c} stuck at {plant.sensors[i]:.6g} for {pol.stuck_samples} "
                f"samples while the commands move {t}")


def _first_bad(plant) -> str:
    for name, sig in (("sensors", plant.sensor_channels), ("load_cells", plant.load_cell_channels),
                      ("lvdt", plant.actuators)):
        arr = getattr(plant, name)
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            return f"{name} channel {sig.names[int(bad[0])]}"
    return "the sensors (singular Jacobian or non-finite pose)"
