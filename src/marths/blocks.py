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

    Optional: ``driven`` (names of the setup DOFs it drives; the others are held at zero and reported as cross-talk)
    and ``dt`` (checked against the loop's). A substructure that lives elsewhere (a remote client, e.g. OpenSees
    through ``marths site``) may also have ``start()`` (called once after the last reset, before the first step of
    the test: the warm-up calls come before it), ``finished`` (true when it ends the test: the loop ramps out as at
    the end of a record, ``finish_reason`` saying why), ``fault`` (a non-empty reason aborts the test through the
    interlocks, e.g. a client that vanished) and ``close()`` (called when the loop ends, whatever the outcome).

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
    ``name`` (what the record calls it), ``lti()`` (python-control system from [r; y] to u).
    """

    dofs: Signals

    def reset(self) -> None: ...

    def step(self, r: np.ndarray, y: np.ndarray, u: np.ndarray) -> None: ...


@runtime_checkable
class Setup(Protocol):
    """The kinematic transformation between the setup's DOFs and its actuators (OpenFresco's ExperimentalSetup).

    * ``inverse(u, q)``: DOF commands u -> actuator commands q; returns the index of the first actuator whose command
      is outside ``stroke_limits`` (or not finite), else -1.
    * ``measure(sensors, load_cells)``: one DAQ reading -> ``y`` (measured DOFs) and ``f`` (restoring forces at the
      DOFs, f = J^T tau by virtual work); returns False when the reading gives a non-finite or untrustworthy result.
    * ``reset(tare=None)``: back to home; ``tare`` is a sensor reading at home subtracted from later readings.

    Design time: ``strokes(u)`` (exact inverse, allocating), ``forward(q)`` (exact forward kinematics of the
    actuator strokes), ``jacobian(u)`` (n_act x n_dof, dq/du at u).
    """

    kind: str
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

    def strokes(self, u) -> np.ndarray: ...

    def forward(self, q) -> np.ndarray: ...

    def jacobian(self, u) -> np.ndarray: ...


@runtime_checkable
class Plant(Protocol):
    """The experimental side behind one boundary (OpenFresco's ExperimentalControl): a virtual plant or hardware.

    ``step(q)`` writes the actuator commands for the coming sample and returns when the next sample is taken;
    afterwards ``lvdt`` (one per actuator), ``sensors`` (the displacement channels the setup measures from) and
    ``load_cells`` hold it. ``reset()`` goes home and takes the first sample. Arrays are preallocated and
    overwritten in place. Optional: ``monitors()`` (extra channels to record), ``lti()`` (python-control system from
    q to the strokes, possibly followed by the forces) and ``design_model()`` (q -> strokes, what a model-based
    design uses; default the first outputs of ``lti()``).

    Optional health (a plant whose readings can go bad by themselves: a network target, a hardware link):
    ``health()`` returns None while the readings can be trusted, else ``(name, reason)``: the loop checks it every
    running step and trips the plant-health interlock (``[interlocks] plant_health``, hold by default) with that name
    and reason (the network plant: ``stale-data``). ``report()`` returns a dict of what the plant says of the run
    (stored in the record's ``info.plant.report``). ``remote = True``: the plant runs elsewhere, so the DAQ model and
    the faults of the configuration are applied there, not wrapped around it here.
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


def plant_monitors(plant) -> dict[str, Monitor]:
    """The extra channels a plant offers (``plant.monitors()``), or none."""
    fn = getattr(plant, "monitors", None)
    return dict(fn()) if callable(fn) else {}


def describe(block) -> dict:
    """What the record stores about a block: its class, its kind and every declared dimension."""
    out = {"class": f"{type(block).__module__}.{type(block).__qualname__}"}
    for attr in ("kind", "name"):
        v = getattr(block, attr, None)
        if isinstance(v, str):
            out[attr] = v
    for attr in ("dofs", "forces", "ground", "states", "actuators", "sensor_channels", "load_cell_channels"):
        v = getattr(block, attr, None)
        if isinstance(v, Signals):
            out[attr] = v.as_dict()
    return out


def _need(block, role: str, attrs: tuple[str, ...]) -> None:
    missing = [a for a in attrs if not hasattr(block, a)]
    if missing:
        raise ConfigError(f"the {role} ({type(block).__name__}) does not declare {', '.join(missing)} "
                          f"(see marths.blocks.{role.capitalize()})")
    for a in attrs:
        v = getattr(block, a)
        if a in ("dofs", "forces", "ground", "states", "actuators", "sensor_channels", "load_cell_channels") \
                and not isinstance(v, Signals):
            raise ConfigError(f"the {role} ({type(block).__name__}).{a} must be a marths.blocks.Signals")


def check_assembly(substructure, compensator, setup, plant) -> None:
    """Refuse blocks that do not fit together, naming the block and the dimension."""
    _need(substructure, "substructure", ("dofs", "forces", "ground", "states", "target", "state", "reset", "step"))
    _need(compensator, "compensator", ("dofs", "reset", "step"))
    _need(setup, "setup", ("dofs", "forces", "actuators", "sensor_channels", "load_cell_channels", "stroke_limits",
                           "y", "f", "reset", "inverse", "measure"))
    _need(plant, "plant", ("dt", "actuators", "sensor_channels", "load_cell_channels", "lvdt", "sensors",
                           "load_cells", "reset", "step"))
    dofs = setup.dofs.names
    for role, block in (("substructure", substructure), ("compensator", compensator)):
        if block.dofs.names != dofs:
            raise ConfigError(f"the {role}'s DOFs {list(block.dofs.names)} are not the setup's "
                              f"{list(dofs)} (setup kind '{getattr(setup, 'kind', '?')}')")
    n = len(dofs)
    for role, block, attr, size in (("substructure", substructure, "target", n), ("setup", setup, "y", n),
                                    ("setup", setup, "f", n),
                                    ("substructure", substructure, "state", len(substructure.states))):
        arr = getattr(block, attr)
        if not isinstance(arr, np.ndarray) or arr.shape != (size,):
            raise ConfigError(f"the {role}'s {attr} must be an array of shape ({size},), got "
                              f"{getattr(arr, 'shape', type(arr).__name__)}")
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
