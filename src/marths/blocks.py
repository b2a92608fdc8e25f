"""The contracts of the four blocks on the loop: Substructure, Compensator, Setup and Plant.

One step k of a hybrid test (``marths.loop.HybridLoop``), with n_dof the setup's DOFs and n_act its actuators::

    setup.measure(plant.sensors, plant.load_cells)   -> setup.y (n_dof) measured DOFs, setup.f (n_dof) forces
    compensator.step(substructure.target, setup.y, u) -> u (n_dof) commands in the setup's DOFs
    setup.inverse(u, q)                              -> q (n_act) actuator commands (returns a bad actuator or -1)
    plant.step(q)                                    -> plant.lvdt, plant.sensors, plant.load_cells of sample k+1
    substructure.step(ag_k, ag_k+1, setup.f)         -> substructure.target (n_dof) for sample k+1

Every block declares its dimensions as :class:`Signals` (names and units of its channels); the loop, the recorder, the
metrics, the figures and the HDF5 record are sized and labelled from those declarations, and
:func:`check_assembly` refuses blocks that do not fit together, naming the block and the dimension. Every ``step``
works on preallocated arrays and allocates nothing.

Design-time companions (optional): a linear block returns its LTI description as a python-control system from
``lti()``; a setup gives its exact ``strokes(u)`` and ``forward(q)`` and its ``jacobian(u)`` (dq/du) for design and
tests; a plant lists extra channels to record in ``monitors()``.

Optional capabilities are small named protocols (``typing.Protocol``, ``runtime_checkable``), each documented with
its meaning and when it is used: the loop checks each block against them once, when it is built
(``isinstance(block, Preparable)``), keeps the result (a bound method, or None) and never probes a block for an
attribute while it runs. Those of the loop's other collaborators (the live view, the fault schedule) are here too.

Worked examples of each block are in docs/blocks.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from .errors import ConfigError

#: units that are rotations (reported in degrees at the input/output, kept in radians inside)
ROTATION_UNITS = ("rad",)


@dataclass(frozen=True)
class Signals:
    """Names and units of a block's channels, in order: ``Signals(("x", "theta"), ("mm", "rad"))``.

    ``units`` may be one string for all channels. Names are unique, non-empty and contain no spaces.
    """

    names: tuple
    units: tuple | str = ""

    def __post_init__(self):
        names = (self.names,) if isinstance(self.names, str) else tuple(self.names)
        names = tuple(str(n) for n in names)
        units = self.units
        units = (units,) * len(names) if isinstance(units, str) else tuple(str(u) for u in units)
        if len(units) != len(names):
            raise ConfigError(f"channels {list(names)}: {len(units)} units for {len(names)} names")
        for n in names:
            if not n or any(c.isspace() for c in n):
                raise ConfigError(f"channel name {n!r} must be non-empty and without spaces")
        if len(set(names)) != len(names):
            raise ConfigError(f"channel names {list(names)} are not unique")
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "units", units)

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise ConfigError(f"no channel named '{name}' (channels: {', '.join(self.names)})") from None

    def unit(self, name: str) -> str:
        return self.units[self.index(name)]

    def rotational(self) -> np.ndarray:
        """Boolean mask: which channels are rotations (unit rad)."""
        return np.array([u in ROTATION_UNITS for u in self.units], dtype=bool)

    def as_dict(self) -> dict:
        return {"names": list(self.names), "units": list(self.units)}

    @classmethod
    def numbered(cls, prefix: str, n: int, unit: str = "") -> "Signals":
        """``prefix1 ... prefixN`` with one unit."""
        return cls(tuple(f"{prefix}{i + 1}" for i in range(int(n))), unit)


class Monitor(NamedTuple):
    """An extra channel a plant offers to the recorder: an array it updates in place each step."""

    array: np.ndarray
    signals: Signals
    description: str


@runtime_checkable
class Substructure(Protocol):
    """The numerical substructure: integrates the model and sends the targets at the interface.

    ``dofs`` are the setup's DOFs (same names, same order): ``target`` holds a value for each, zero for a DOF the
    model does not drive. ``forces`` are the restoring forces it takes, one per DOF (units of force or moment).
    ``ground`` are the ground-acceleration components it takes (e.g. ``Signals(("x",), "mm/s^2")``).
    ``step(ag, ag_next, f)`` advances from t_k to t_k+1 with the ground accelerations at both ends of the step (a
    scheme that needs the input within the step interpolates) and the restoring forces f measured at t_k; ``ag`` and
    ``ag_next`` are rows of the ground motion, one entry per component (``ag[0]`` with one component).

    Optional (each a named protocol below, checked once when the loop is built): :class:`Named`, :class:`Driven`
    (the setup DOFs it drives; the others are held at zero and reported as cross-talk), :class:`Stepped` (``dt``,
    checked against the loop's), :class:`MultiRate` and :class:`GroundAware` (a model at its own, slower step). A
    substructure that lives elsewhere (a remote client, e.g. OpenSees through ``marths site``) may also be
    :class:`Starting` (``start()``), :class:`Ending` (``finished``, ``finish_reason``, ``fault``) and
    :class:`Closing` (``close()``).

    The loop reads ``target``, ``state`` (and the setup's ``y``, ``f``) as the same array objects for the whole run:
    write into them (``target[:] = ...``), never rebind them.
    """

    dofs: Signals
    forces: Signals
    ground: Signals
    states: Signals
    target: np.ndarray
    state: np.ndarray

    def reset(self) -> None: ...

    def step(self, ag: np.ndarray, ag_next: np.ndarray, f: np.ndarray) -> None: ...


@runtime_checkable
class Compensator(Protocol):
    """The outer-loop compensator: target r and measurement y in, command u out, all in the setup's DOFs.

    ``step(r, y, u)`` writes u in place (``u[:] = ...``; rebinding the name ``u`` writes nothing). Optional:
    :class:`Named` (what the record calls it), :class:`Linear` (``lti()``: python-control system from [r; y] to u),
    :class:`Stepped` (``dt``, checked against the loop's).
    """

    dofs: Signals

    def reset(self) -> None: ...

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None: ...


@runtime_checkable
class SetupRuntime(Protocol):
    """What the loop calls on a setup at run time (what :func:`check_assembly` requires): the kinematic
    transformation between the setup's DOFs and its actuators (OpenFresco's ExperimentalSetup).

    * ``inverse(u, q)``: DOF commands u -> actuator commands q; returns the index of the first actuator whose command
      is outside ``stroke_limits`` (or not finite), else -1.
    * ``measure(sensors, load_cells)``: one DAQ reading -> ``y`` (measured DOFs) and ``f`` (restoring forces at the
      DOFs, f = J^T tau by virtual work); returns False when the reading gives a non-finite or untrustworthy result.
    * ``reset(tare=None)``: back to home; ``tare`` is a sensor reading at home subtracted from later readings.
    """

    dofs: Signals
    forces: Signals
    actuators: Signals
    sensor_channels: Signals
    load_cell_channels: Signals
    stroke_limits: np.ndarray
    y: np.ndarray
    f: np.ndarray

    def reset(self, tare: np.ndarray | None = None) -> None: ...

    def inverse(self, u: np.ndarray, q: np.ndarray) -> int: ...

    def measure(self, sensors: np.ndarray, load_cells: np.ndarray) -> bool: ...


@runtime_checkable
class Setup(SetupRuntime, Protocol):
    """The kinematic transformation between the setup's DOFs and its actuators (OpenFresco's ExperimentalSetup):
    the run-time members of :class:`SetupRuntime` (``inverse``, ``measure``, ``reset``), its ``kind`` and the
    design-time companions.

    Design time: ``strokes(u)`` (exact inverse, allocating), ``forward(q)`` (exact forward kinematics of the
    actuator strokes), ``jacobian(u)`` (n_act x n_dof, dq/du at u). Optional: :class:`Rated` (the capacities the
    interlocks default to).
    """

    kind: str

    def strokes(self, u) -> np.ndarray: ...

    def forward(self, q) -> np.ndarray: ...

    def jacobian(self, u) -> np.ndarray: ...


@runtime_checkable
class Plant(Protocol):
    """The experimental side behind one boundary (OpenFresco's ExperimentalControl): a virtual plant or hardware.

    ``step(q)`` writes the actuator commands for the coming sample and returns when the next sample is taken;
    afterwards ``lvdt`` (one per actuator), ``sensors`` (the displacement channels the setup measures from) and
    ``load_cells`` hold it. ``reset()`` goes home and takes the first sample. Arrays are preallocated and
    overwritten in place.

    Optional (each a named protocol below): :class:`Monitored` (``monitors()``, extra channels to record),
    :class:`Linear` (``lti()``: python-control system from q to the strokes, possibly followed by the forces),
    :class:`DesignModeled` (``design_model()``: q -> strokes, what a model-based design uses; default the first
    outputs of ``lti()``), :class:`Preparable` (``prepare(n_steps)``), :class:`HealthReporting` (``health()``: a
    plant whose readings can go bad by themselves, a network target, a hardware link), :class:`Reporting`
    (``report()``), :class:`Remote` (``remote = True``), :class:`Wrapping` (``inner``: a plant around another) and
    :class:`CountsFkFailures` (``fk_failures``).
    """

    dt: float
    actuators: Signals
    sensor_channels: Signals
    load_cell_channels: Signals
    lvdt: np.ndarray
    sensors: np.ndarray
    load_cells: np.ndarray

    def reset(self) -> None: ...

    def step(self, q: np.ndarray) -> None: ...



# ------------------------------------------------------------------------------------------- optional capabilities
# Each is checked once, when the loop (or the procedure) is built, with isinstance; the result is kept.


@runtime_checkable
class Named(Protocol):
    """``name``: what the record calls the block (a compensator's mode, a substructure's integrator, a hardware
    plant's instrument). Read when the record describes the blocks (:func:`describe`). Built-ins: every compensator,
    :class:`~marths.substructure.hybrid.NumericalSubstructure`, the multi-rate substructure, the VISA DAQ plant."""

    name: str


@runtime_checkable
class Kinded(Protocol):
    """``kind``: the block's kind as its section names it (a setup's ``[setup] kind``; ``"lti"`` for the LTI plant).
    Read when the record describes the blocks and in :func:`check_assembly`'s refusals. Built-ins: every setup,
    :class:`~marths.plant.lti.LTIPlant`."""

    kind: str


@runtime_checkable
class Stepped(Protocol):
    """``dt`` (s): the step the block was built for. The loop refuses a block whose ``dt`` (a number > 0) is not its
    own, unless it is :class:`MultiRate`. Every plant declares it (:class:`Plant`); built-in substructures and most
    compensators have it."""

    dt: float


@runtime_checkable
class MultiRate(Protocol):
    """``multirate``: true for a block that runs its model at its own, slower step (a substructure wrapper): the loop
    does not check its ``dt`` against the loop's, and the paced clock lets a model thread have the GIL while it
    waits. Read once, when the loop is built. Built-in: :class:`~marths.substructure.multirate.MultiRateSubstructure`."""

    multirate: bool


@runtime_checkable
class GroundAware(Protocol):
    """``set_ground(ground_motion)``: the whole ground motion, (samples, components) at the loop's step, handed to the
    substructure once before the warm-up (a multi-rate model reads it at its own step ends). Built-in:
    :class:`~marths.substructure.multirate.MultiRateSubstructure`."""

    def set_ground(self, ground_motion: np.ndarray) -> None: ...


@runtime_checkable
class Starting(Protocol):
    """``start()``: called once after the blocks' last reset, before the first step of the test (the warm-up calls
    come before it): a substructure that connects to something starts here. Built-in:
    :class:`~marths.procedures.site.RemoteSubstructure` (an OpenFresco client)."""

    def start(self) -> None: ...


@runtime_checkable
class Ending(Protocol):
    """A substructure that can end the test itself (a remote client): ``finished`` (true when it ends the test: read
    after each of its steps, the loop ramps out as at the end of a record, ``finish_reason`` saying why) and ``fault``
    (read every step; a non-empty reason aborts the test through the interlocks, e.g. a client that vanished).
    Built-in: :class:`~marths.procedures.site.RemoteSubstructure`."""

    finished: bool
    finish_reason: str
    fault: str


@runtime_checkable
class Closing(Protocol):
    """``close()``: called on the substructure when the loop's run ends, whatever the outcome (a worker or a
    connection it holds is released). Built-ins: :class:`~marths.substructure.multirate.MultiRateSubstructure`,
    :class:`~marths.procedures.site.RemoteSubstructure`."""

    def close(self) -> None: ...


@runtime_checkable
class Preparable(Protocol):
    """``prepare(n_steps)``: called on the plant once before the warm-up with the number of samples the run may take
    (its steps, the ramps after them, and two), so that it allocates what it needs then (noise drawn in advance,
    buffers), not inside the steps. Built-ins: :class:`~marths.plant.virtual.VirtualLBCB`,
    :class:`~marths.plant.physical.PhysicalLBCB`, :class:`~marths.plant.virtual.SensorGainPlant`,
    :class:`~marths.plant.daqmodel.DAQPlant`, :class:`~marths.net.udp.NetworkPlant`."""

    def prepare(self, n_steps: int) -> None: ...


@runtime_checkable
class HealthReporting(Protocol):
    """``health()``: a plant whose readings can go bad by themselves (a network target, a hardware link). Called every
    running step (unless ``[interlocks] plant_health = "continue"``): None while the readings can be trusted, else
    ``(name, reason)``, which trips the plant-health interlock (hold by default) with that name and reason (the
    network plant: ``stale-data``). Built-ins: :class:`~marths.net.udp.NetworkPlant`,
    :class:`~marths.plant.drivers.visa_daq.VisaDAQPlant`."""

    def health(self) -> tuple[str, str] | None: ...


@runtime_checkable
class Monitored(Protocol):
    """``monitors()``: the extra channels a plant offers to the recorder, ``{name: Monitor}`` (arrays it updates in
    place each step). Called when the loop is built (the record's layout) and once per run (the arrays recorded each
    row). Built-ins: the LBCB plants (:class:`~marths.plant.base.PlatformPlant`), :class:`~marths.plant.lti.LTIPlant`,
    the plant wrappers (DAQ model, faults: the inner plant's), :class:`~marths.plant.virtual.SensorGainPlant`,
    :class:`~marths.net.udp.NetworkPlant`, :class:`~marths.plant.drivers.visa_daq.VisaDAQPlant`."""

    def monitors(self) -> dict[str, Monitor]: ...


@runtime_checkable
class Linear(Protocol):
    """``lti()``: a linear block's description as a python-control system (a compensator: [r; y] -> u; a plant: q ->
    the strokes, possibly followed by the forces). Design time and the record (never called by the loop). Built-ins:
    the run-time compensators, the LTI compensator, the virtual and LTI plants, the plant wrappers."""

    def lti(self): ...


@runtime_checkable
class DesignModeled(Protocol):
    """``design_model()``: a plant's q -> strokes model, what a model-based design uses (default: the first outputs of
    its ``lti()``). Design time only. Built-ins: :class:`~marths.plant.physical.PhysicalLBCB`,
    :class:`~marths.plant.lti.LTIPlant`, the plant wrappers, :class:`~marths.net.udp.NetworkPlant`."""

    def design_model(self): ...


@runtime_checkable
class Reporting(Protocol):
    """``report()``: a dict of what the plant says of the run, asked once after it (stored in the record's
    ``info.plant.report``). Built-ins: :class:`~marths.net.udp.NetworkPlant`,
    :class:`~marths.plant.drivers.visa_daq.VisaDAQPlant`."""

    def report(self) -> dict: ...


@runtime_checkable
class Remote(Protocol):
    """``remote``: true for a plant that runs elsewhere, so the DAQ model and the faults of the configuration are
    applied there, not wrapped around it here (read at assembly). Built-in: :class:`~marths.net.udp.NetworkPlant`."""

    remote: bool


@runtime_checkable
class Wrapping(Protocol):
    """``inner``: the block a wrapper is around (a plant around a plant: the DAQ model, the faults; a substructure
    around a substructure: force compensation, multi-rate). Read at design time and assembly (the innermost plant's
    model, hooks). Built-ins: :class:`~marths.plant.wrapper.PlantWrapper`, the substructure wrappers."""

    inner: object


@runtime_checkable
class CountsFkFailures(Protocol):
    """``fk_failures``: how many times the plant's own forward kinematics failed during the run (the virtual LBCB's
    true pose), read once after it for the record. Built-ins: :class:`~marths.plant.virtual.VirtualLBCB`,
    :class:`~marths.plant.physical.PhysicalLBCB`, the plant wrappers (the inner plant's)."""

    fk_failures: int


@runtime_checkable
class Driven(Protocol):
    """``driven``: names of the setup DOFs a substructure drives (the others are held at zero and reported as
    cross-talk); read after the run by the metrics (default: the DOFs whose target moves). Built-ins: the
    substructures built from a configuration."""

    driven: tuple


@runtime_checkable
class Rated(Protocol):
    """A setup's capacities: ``velocity_limit`` (per actuator, stroke units/s) and ``force_capacity`` (per load cell,
    force units), the default limits of the velocity and force interlocks when ``[interlocks]`` gives none (read once,
    when the executive's policy is made). Built-ins: the platform, actuators and planar setups."""

    velocity_limit: np.ndarray
    force_capacity: np.ndarray


# ---------------------------------------------------------------------------------- the loop's other collaborators
@runtime_checkable
class DeadlineFaults(Protocol):
    """``deadline_delay_s(k)``: fault injection, a deadline storm: the loop busy-waits this long (s) after step k's
    work. Checked once on the loop's ``faults`` object. Built-in: :class:`~marths.plant.faults.FaultPlant`."""

    def deadline_delay_s(self, k: int) -> float: ...


@runtime_checkable
class LiveView(Protocol):
    """A live view of the run (the loop's ``live``): ``open(loop, n_max)`` once before the warm-up, ``publish(rec, k,
    executive, misses)`` every ``every`` samples in the slack where the record is streamed (and while a gated
    executive waits for the operator's arm and start). Built-in: :class:`~marths.console.live.LiveConsole`."""

    every: int

    def open(self, loop, n_max: int) -> None: ...

    def publish(self, rec: dict, k: int, executive, misses: int) -> None: ...


@runtime_checkable
class KeepsOffCpus(Protocol):
    """``keep_off(cpus)``: with real-time settings, a live view is told the CPUs the loop was pinned to, once before
    the first step, so that its own processes leave them to the loop. Built-in:
    :class:`~marths.console.live.LiveConsole`."""

    def keep_off(self, cpus) -> list: ...


@runtime_checkable
class LiveFinishing(Protocol):
    """``finished(output, status, reason, summary)``: a live view is told once, after the record is written, how the
    run ended ("completed" or "aborted", the reason) and where its record is. Built-in: the live console."""

    def finished(self, output, status: str, reason: str, summary: dict) -> None: ...


@runtime_checkable
class Differentiable(Protocol):
    """``jacobian(u)``: a setup's dq/du (n_act x n_dof) at u, read after the run for the energy indices in actuator
    coordinates (thesis 2.110-2.115). Built-ins: every setup (part of :class:`Setup`)."""

    def jacobian(self, u) -> np.ndarray: ...


@runtime_checkable
class Modeled(Protocol):
    """``model``: the structural model a substructure integrates (its ``M``, ``C``, ``K``, ``ground_mass``,
    ``iota_matrix``, ``law``), read after the run for the energy error index (thesis 2.117-2.123)."""

    model: object


@runtime_checkable
class ModelLogging(Protocol):
    """``model_log()``: a substructure's signals at its own rate, {name: array}, embedded in the record after the run
    (``model_rate``). Built-in: the multi-rate substructure."""

    def model_log(self) -> dict: ...


@runtime_checkable
class SpecimenStiffness(Protocol):
    """``K``: a virtual plant's specimen stiffness at the setup's DOFs (n_dof x n_dof), the initial stiffness an
    OpenFresco client asks a ``marths site`` for by default. Built-ins: the virtual and physical LBCBs."""

    K: np.ndarray


@runtime_checkable
class PhysicalFigures(Protocol):
    """What a physics-based plant knows of the run, read after it (``info.plant``): ``column_peak_z`` (largest |z| of
    the column's hinges), ``specimen_work``, ``min_supply_pressure`` (MPa), ``valve_saturation`` (sub-steps each drive
    spent at its limit). Built-in: :class:`~marths.plant.physical.PhysicalLBCB`."""

    column_peak_z: float
    specimen_work: float
    min_supply_pressure: float
    valve_saturation: np.ndarray


def plant_monitors(plant) -> dict[str, Monitor]:
    """The extra channels a plant offers (:class:`Monitored`), or none."""
    return dict(plant.monitors()) if isinstance(plant, Monitored) else {}


#: the declarations every record lists, in this order
DECLARATIONS = ("dofs", "forces", "ground", "states", "actuators", "sensor_channels", "load_cell_channels")


def declarations(block) -> dict:
    """The dimensions a block declares in each role it plays (substructure, compensator, setup, plant): {name:
    value}, the values as the block holds them (:func:`check_assembly` checks that they are :class:`Signals`)."""
    out: dict[str, object] = {}
    if isinstance(block, Substructure):
        out.update(dofs=block.dofs, forces=block.forces, ground=block.ground, states=block.states)
    if isinstance(block, Compensator):
        out.update(dofs=block.dofs)
    if isinstance(block, SetupRuntime):
        out.update(dofs=block.dofs, forces=block.forces, actuators=block.actuators,
                   sensor_channels=block.sensor_channels, load_cell_channels=block.load_cell_channels)
    if isinstance(block, Plant):
        out.update(actuators=block.actuators, sensor_channels=block.sensor_channels,
                   load_cell_channels=block.load_cell_channels)
    return out


def describe(block) -> dict:
    """What the record stores about a block: its class, its kind, its name and every declared dimension."""
    out: dict[str, object] = {"class": f"{type(block).__module__}.{type(block).__qualname__}"}
    if isinstance(block, Kinded) and isinstance(block.kind, str):
        out["kind"] = block.kind
    if isinstance(block, Named) and isinstance(block.name, str):
        out["name"] = block.name
    decl = declarations(block)
    for attr in DECLARATIONS:
        v = decl.get(attr)
        if isinstance(v, Signals):
            out[attr] = v.as_dict()
    return out


def _require(block, role: str, contract, members: tuple[str, ...]) -> None:
    """Refuse a block that does not have the run-time members of its contract, naming those it lacks."""
    if isinstance(block, contract):
        return
    have = set(dir(block))
    missing = [a for a in members if a not in have] or list(members)
    raise ConfigError(f"the {role} ({type(block).__name__}) does not declare {', '.join(missing)} "
                      f"(see marths.blocks.{role.capitalize()})")


def _signals(block, role: str, **decl) -> None:
    for a, v in decl.items():
        if not isinstance(v, Signals):
            raise ConfigError(f"the {role} ({type(block).__name__}).{a} must be a marths.blocks.Signals")


def _check_members(substructure, compensator, setup, plant) -> None:
    """Each block has the run-time members of its contract, its declarations are :class:`Signals`."""
    _require(substructure, "substructure", Substructure,
             ("dofs", "forces", "ground", "states", "target", "state", "reset", "step"))
    _signals(substructure, "substructure", dofs=substructure.dofs, forces=substructure.forces,
             ground=substructure.ground, states=substructure.states)
    _require(compensator, "compensator", Compensator, ("dofs", "reset", "step"))
    _signals(compensator, "compensator", dofs=compensator.dofs)
    _require(setup, "setup", SetupRuntime, ("dofs", "forces", "actuators", "sensor_channels", "load_cell_channels",
                                            "stroke_limits", "y", "f", "reset", "inverse", "measure"))
    _signals(setup, "setup", dofs=setup.dofs, forces=setup.forces, actuators=setup.actuators,
             sensor_channels=setup.sensor_channels, load_cell_channels=setup.load_cell_channels)
    _require(plant, "plant", Plant, ("dt", "actuators", "sensor_channels", "load_cell_channels", "lvdt", "sensors",
                                     "load_cells", "reset", "step"))
    _signals(plant, "plant", actuators=plant.actuators, sensor_channels=plant.sensor_channels,
             load_cell_channels=plant.load_cell_channels)


def check_assembly(substructure, compensator, setup, plant) -> None:
    """Refuse blocks that do not fit together, naming the block and the dimension."""
    _check_members(substructure, compensator, setup, plant)
    dofs = setup.dofs.names
    for role, block in (("substructure", substructure), ("compensator", compensator)):
        if block.dofs.names != dofs:
            kind = setup.kind if isinstance(setup, Kinded) else "?"
            raise ConfigError(f"the {role}'s DOFs {list(block.dofs.names)} are not the setup's "
                              f"{list(dofs)} (setup kind '{kind}')")
    n = len(dofs)
    for role, attr, arr, size in (("substructure", "target", substructure.target, n), ("setup", "y", setup.y, n),
                                  ("setup", "f", setup.f, n),
                                  ("substructure", "state", substructure.state, len(substructure.states))):
        if not isinstance(arr, np.ndarray) or arr.shape != (size,):
            shape = arr.shape if isinstance(arr, np.ndarray) else type(arr).__name__
            raise ConfigError(f"the {role}'s {attr} must be an array of shape ({size},), got {shape}")
    for what, s_sig, p_sig, arr in (("actuators", setup.actuators, plant.actuators, plant.lvdt),
                                     ("sensor channels", setup.sensor_channels, plant.sensor_channels, plant.sensors),
                                     ("load-cell channels", setup.load_cell_channels, plant.load_cell_channels,
                                      plant.load_cells)):
        if len(s_sig) != len(p_sig):
            raise ConfigError(f"the setup has {len(s_sig)} {what} ({', '.join(s_sig.names)}) but the plant has "
                              f"{len(p_sig)} ({', '.join(p_sig.names)})")
        if np.shape(arr) != (len(p_sig),):
            raise ConfigError(f"the plant's {what} array has shape {np.shape(arr)}, it declares {len(p_sig)}")
    lim = np.asarray(setup.stroke_limits)
    if lim.shape != (len(setup.actuators), 2):
        raise ConfigError(f"the setup's stroke_limits must be ({len(setup.actuators)}, 2), got {lim.shape}")
    if len(substructure.forces) != n:
        raise ConfigError(f"the substructure takes {len(substructure.forces)} forces for {n} DOFs")
