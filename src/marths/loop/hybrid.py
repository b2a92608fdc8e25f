"""The hybrid loop: substructure -> compensator -> setup (inverse) -> plant -> setup (measure), once per step.

Order of one step k (dt apart), as on the real-time target:

1. read the DAQ sample k (plant arrays) and transform it: measured DOFs y_k and restoring forces f_k (setup.measure);
2. the compensator turns the target r_k of the substructure and y_k into the command u_k (setup's DOFs);
3. the setup's inverse turns u_k into actuator commands q_k, checked against the stroke limits (interlock);
4. the plant applies q_k and returns sample k+1; the substructure advances to k+1 with the ground accelerations at
   t_k and t_k+1 and f_k.

The blocks declare their dimensions (:mod:`marths.blocks`); the loop checks that they fit together and sizes every
recorded channel from those declarations: every channel is a 2-D array (samples x columns) with a name and a unit per
column; ``time`` is the axis. A run that stops early (interlock, NaN from a sensor, Ctrl-C, an exception) keeps
every sample up to the step that stopped it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..blocks import Signals, check_assembly, plant_monitors
from ..errors import ConfigError, InterlockError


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
    steps: int
    step_ns: np.ndarray
    aborted: bool = False
    abort_reason: str = ""
    deadline_misses: int = 0
    wall_s: float = 0.0
    channels: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    def timing(self, dt: float) -> dict:
        """Median and p99 of the loop's step time (us) and the real-time factor (simulated time / wall time)."""
        if self.steps == 0:
            return {"step_us_median": float("nan"), "step_us_p99": float("nan"), "realtime_factor": float("nan"),
                    "deadline_misses": int(self.deadline_misses)}
        us = self.step_ns[: self.steps] / 1000.0
        return {"step_us_median": float(np.median(us)), "step_us_p99": float(np.percentile(us, 99)),
                "realtime_factor": float(self.steps * dt / self.wall_s) if self.wall_s > 0 else float("inf"),
                "deadline_misses": int(self.deadline_misses)}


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
    """Wires the blocks of one test and runs them step by step.

    Parameters
    ----------
    substructure : a :class:`marths.blocks.Substructure`
    compensator : a :class:`marths.blocks.Compensator`
    setup : a :class:`marths.blocks.Setup` (e.g. the platform's CartesianTransforms, an actuator-space setup)
    plant : a :class:`marths.blocks.Plant`
    ground_accel : (n,) or (n, components) ground acceleration at the loop step, in the substructure's units
    dt : loop step, s
    stroke_limits : (n_act, 2) allowed actuator commands, default the setup's; a command outside stops the run
    pace : wait for the wall clock between steps (hard real time on a host that can keep it)
    progress : callable(k, n) called every ``progress_every`` steps
    """

    def __init__(self, substructure, compensator, setup, plant, ground_accel, dt, stroke_limits=None,
                 pace=False, progress=None, progress_every=1000):
        check_assembly(substructure, compensator, setup, plant)
        self.sub, self.comp, self.setup, self.plant = substructure, compensator, setup, plant
        self.ag = ground_matrix(ground_accel, len(substructure.ground))
        self.dt = float(dt)
        for role, block in (("plant", plant), ("substructure", substructure), ("compensator", compensator)):
            bdt = getattr(block, "dt", None)
            if isinstance(bdt, (int, float)) and not isinstance(bdt, bool) and bdt > 0 \
                    and abs(bdt - self.dt) > 1e-9 * self.dt:
                raise ConfigError(f"the {role} runs at dt = {bdt:g} s, the loop at dt = {self.dt:g} s")
        self.stroke_limits = None if stroke_limits is None else np.asarray(stroke_limits, float)
        self.pace = bool(pace)
        self.progress = progress
        self.progress_every = int(progress_every)
        self.layout = channel_layout(substructure, setup, plant)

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

    def _allocate(self, n):
        rec = {"time": np.zeros(n)}
        for name, ch in self.layout.items():
            rec[name] = np.zeros((n, len(ch.signals)))
        return rec

    def run(self) -> LoopResult:
        n = len(self.ag)
        rec = self._allocate(n)
        step_ns = np.zeros(n, dtype=np.int64)
        sub, comp, setup, plant = self.sub, self.comp, self.setup, self.plant
        saved_limits = None if self.stroke_limits is None else np.array(setup.stroke_limits, dtype=float)
        try:
            self._warm_up()
            sub.reset()
            comp.reset()
            plant.reset()
            setup.reset()
        except InterlockError as exc:
            return LoopResult({name: arr[:0] for name, arr in rec.items()}, 0, step_ns[:0], True,
                              f"before the first step: {exc}", 0, 0.0, dict(self.layout))
        except Exception as exc:  # a block that fails on its first call: say which error, record nothing
            return LoopResult({name: arr[:0] for name, arr in rec.items()}, 0, step_ns[:0], True,
                              f"{type(exc).__name__} before the first step: {exc}", 0, 0.0, dict(self.layout))
        u = np.zeros(len(setup.dofs))
        q = np.zeros(len(setup.actuators))
        if self.stroke_limits is not None:
            setup.stroke_limits[:] = self.stroke_limits
        lim = setup.stroke_limits
        names = setup.actuators.names
        units = setup.actuators.units
        monitors = [(rec[name], mon.array) for name, mon in plant_monitors(plant).items()]
        r_t, r_ag, r_r, r_u, r_y = rec["time"], rec["ground_accel"], rec["target"], rec["command"], rec["measured"]
        r_q, r_l, r_s, r_lc, r_f = (rec["actuator_command"], rec["actuator_stroke"], rec["sensor_stroke"],
                                    rec["load_cell"], rec["restoring_force"])
        r_x = rec["substructure_state"]
        ag, dt = self.ag, self.dt
        ag_next = np.ascontiguousarray(np.vstack([ag[1:], ag[-1:]]))
        y, f = setup.y, setup.f  # updated in place by setup.measure
        target = sub.target
        clock = time.perf_counter_ns
        aborted, reason, k, misses = False, "", 0, 0
        every = self.progress_every
        t_start = clock()
        deadline = t_start
        period = int(round(dt * 1e9))
        try:
            for k in range(n):
                t0 = clock()
                if not setup.measure(plant.sensors, plant.load_cells):
                    raise InterlockError(f"non-finite reading from {_first_bad(plant)} at t = {k * dt:.3f} s")
                comp.step(target, y, u)
                bad = setup.inverse(u, q)
                if bad >= 0:
                    raise InterlockError(f"actuator {names[bad]} stroke command {q[bad]:.3f} {units[bad]} outside its "
                                         f"limits [{lim[bad, 0]:.1f}, {lim[bad, 1]:.1f}] {units[bad]} at "
                                         f"t = {k * dt:.3f} s")
                r_t[k] = k * dt
                r_ag[k] = ag[k]
                r_r[k] = target
                r_u[k] = u
                r_y[k] = y
                r_q[k] = q
                r_l[k] = plant.lvdt
                r_s[k] = plant.sensors
                r_lc[k] = plant.load_cells
                r_f[k] = f
                r_x[k] = sub.state
                for arr, src in monitors:
                    arr[k] = src
                plant.step(q)
                sub.step(ag[k], ag_next[k], f)
                t1 = clock()
                step_ns[k] = t1 - t0
                if self.pace:
                    deadline += period
                    if t1 > deadline:
                        misses += 1
                    while clock() < deadline:
                        pass
                if every and k % every == 0 and self.progress is not None:
                    self.progress(k, n)
            k = n
        except InterlockError as exc:
            aborted, reason = True, str(exc)
        except KeyboardInterrupt:
            aborted, reason = True, f"interrupted by the user at t = {k * dt:.3f} s"
        except Exception as exc:  # keep the samples of any failure, say what it was
            aborted, reason = True, f"{type(exc).__name__}: {exc} at t = {k * dt:.3f} s"
        wall = (clock() - t_start) / 1e9
        if saved_limits is not None:  # the limits given to this loop are this run's, not the setup's
            setup.stroke_limits[:] = saved_limits
        if self.progress is not None:
            self.progress(k, n)
        data = {name: arr[:k] for name, arr in rec.items()}
        return LoopResult(data, k, step_ns[:k], aborted, reason, misses, wall, dict(self.layout))


def _first_bad(plant) -> str:
    for name, sig in (("sensors", plant.sensor_channels), ("load_cells", plant.load_cell_channels),
                      ("lvdt", plant.actuators)):
        arr = getattr(plant, name)
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            return f"{name} channel {sig.names[int(bad[0])]}"
    return "the sensors (singular Jacobian or non-finite pose)"
