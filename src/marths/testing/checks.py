"""The checks of one block in its role: its contract, its declarations, steps on preallocated arrays, ``reset``, a
non-finite input, its optional capabilities and ``lti()`` (what each must do is taken from the docstrings of
:mod:`marths.blocks`).

Every check is a function ``check(block, blocks)`` of the block and the assembled test it sits in (a
:class:`marths.Blocks`, whose other blocks give it its inputs) that returns a one-line note or raises
:class:`~marths.testing.results.CheckFailure` naming what is wrong. The arrays a check hands a block are its own,
sized from the declarations; it calls ``reset()`` before it steps and after it, so that a run that follows starts
from home.
"""

from __future__ import annotations

import math

import numpy as np

from .. import blocks as B
from ..errors import ConfigError, MarthsError
from .results import CheckFailure

#: the run-time members of each role's contract (what :func:`marths.blocks.check_assembly` requires)
MEMBERS = {
    "substructure": (B.Substructure, ("dofs", "forces", "ground", "states", "target", "state", "reset", "step")),
    "compensator": (B.Compensator, ("dofs", "reset", "step")),
    "setup": (B.SetupRuntime, ("dofs", "forces", "actuators", "sensor_channels", "load_cell_channels",
                               "stroke_limits", "y", "f", "reset", "inverse", "measure")),
    "plant": (B.Plant, ("dt", "actuators", "sensor_channels", "load_cell_channels", "lvdt", "sensors", "load_cells",
                        "reset", "step")),
}

#: the optional capabilities (named protocols of marths.blocks) a block may have, in the order they are listed
CAPABILITIES = {p.__name__: p for p in (B.Named, B.Kinded, B.Stepped, B.MultiRate, B.GroundAware, B.Starting,
                                        B.Ending, B.Closing, B.Preparable, B.HealthReporting, B.Monitored, B.Linear,
                                        B.DesignModeled, B.Reporting, B.Remote, B.Wrapping, B.CountsFkFailures,
                                        B.Driven, B.Rated, B.Differentiable, B.Modeled, B.ModelLogging,
                                        B.SpecimenStiffness, B.PhysicalFigures, B.DeadlineFaults)}

#: the ground acceleration the checks step a substructure with, in its ground units (mm/s^2: 0.01 g)
GROUND_ACCEL = 100.0
#: samples a plant is prepared for (Preparable) before the checks step it
PREPARE_STEPS = 64


def capabilities(block) -> tuple[str, ...]:
    """The optional capabilities of :mod:`marths.blocks` that ``block`` has (isinstance, once)."""
    return tuple(name for name, proto in CAPABILITIES.items() if isinstance(block, proto))


def _fail(text: str):
    raise CheckFailure(text)


def _array(arr, shape: tuple, what: str) -> None:
    if not isinstance(arr, np.ndarray):
        _fail(f"{what} is a {type(arr).__name__}, not a numpy array")
    if arr.shape != shape:
        _fail(f"{what} has shape {arr.shape}, it declares {shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        _fail(f"{what} is an array of {arr.dtype}: it must be a float array (an integer array stores 0.012 as 0)")


def _finite(arr, what: str) -> None:
    if not np.all(np.isfinite(arr)):
        i = int(np.flatnonzero(~np.isfinite(np.ravel(arr)))[0])
        _fail(f"{what} is not finite (entry {i} = {np.ravel(arr)[i]})")


def _same(now: dict, held: dict, when: str) -> None:
    """The block's arrays ``now`` ({name: array}) are those taken before (``held``): written in place."""
    for name, arr in held.items():
        if now[name] is not arr:
            _fail(f"{name} is a new array after {when}: the loop holds the array it took once, write into it "
                  f"({name}[:] = ...), never rebind it")


def _unchanged(inputs: dict, copies: dict, when: str) -> None:
    for name, arr in inputs.items():
        if not np.array_equal(arr, copies[name], equal_nan=True):
            _fail(f"{when} wrote into its input {name}: the inputs belong to the loop")


def _raised(fn, *args):
    """The exception ``fn(*args)`` raised, or None."""
    try:
        fn(*args)
    except Exception as exc:  # any exception: the check says which
        return exc
    return None


def _refusal(exc, what: str) -> str:
    """A note on how a non-finite input was taken; a failure for an exception that is not a MarthsError."""
    if exc is None:
        return "no exception"
    if isinstance(exc, MarthsError):
        return f"refused ({type(exc).__name__})"
    _fail(f"{what} raised {type(exc).__name__}: {exc} (reset() recovers; allowed: no exception, or a MarthsError "
          "naming the input)")


# ------------------------------------------------------------------------------------------------ the contract
def contract(role: str):
    """The block has the run-time members of its role's contract (``Substructure``, ``Compensator``,
    ``SetupRuntime``, ``Plant``)."""
    proto, members = MEMBERS[role]

    def check(block, blocks) -> str:
        if isinstance(block, proto):
            extra = ""
            if role == "setup" and not isinstance(block, B.Setup):
                extra = "; not a full Setup: it lacks kind, strokes, forward or jacobian (design time)"
            return f"a marths.blocks.{proto.__name__}{extra}"
        have = set(dir(block))
        missing = [m for m in members if m not in have]
        _fail(f"not a marths.blocks.{proto.__name__}: it lacks {', '.join(missing) or 'members'}")

    return check


# ------------------------------------------------------------------------------------------------ declarations
def _signals(block, role: str) -> dict:
    decl = B.declarations(block)
    for name, sig in decl.items():
        if not isinstance(sig, B.Signals):
            _fail(f"{name} is a {type(sig).__name__}, not a marths.blocks.Signals")
        for ch, unit in zip(sig.names, sig.units):
            if not unit:
                _fail(f"{name} declares no unit for channel '{ch}'")
    return decl


def _as_setup(decl: dict, setup, names: tuple, role: str) -> None:
    """Each declaration in ``names`` has the setup's channel names and units."""
    for name in names:
        mine, theirs = decl[name], B.declarations(setup)[name]
        if mine.names != theirs.names:
            _fail(f"the {role}'s {name} {list(mine.names)} are not the setup's {list(theirs.names)}")
        if mine.units != theirs.units:
            _fail(f"the {role}'s {name} units {list(mine.units)} are not the setup's {list(theirs.units)}")


def declarations(role: str):
    """Every declaration is a :class:`~marths.blocks.Signals` with a unit per channel, the channels the setup
    declares in the same role (names and units: the loop compares the DOF names and the counts only), and the
    assembled test passes :func:`marths.blocks.check_assembly`."""
    shared = {"substructure": ("dofs", "forces"), "compensator": ("dofs",), "setup": (),
              "plant": ("actuators", "sensor_channels", "load_cell_channels")}[role]

    def check(block, blocks) -> str:
        decl = _signals(block, role)
        _as_setup(decl, blocks.setup, shared, role)
        try:
            B.check_assembly(blocks.substructure, blocks.compensator, blocks.setup, blocks.plant)
        except ConfigError as exc:
            _fail(f"check_assembly refuses the test: {exc}")
        return "; ".join(f"{k} {len(v)} [{', '.join(v.names)}]" for k, v in decl.items())

    return check


# -------------------------------------------------------------------------------------------------- substructure
def _sub_inputs(block):
    n, ng = len(block.forces), len(block.ground)
    return np.full(ng, GROUND_ACCEL), np.full(ng, GROUND_ACCEL), np.zeros(n)


def _sub_steps(block, n_steps: int, f=None) -> list:
    ag, ag_next, f0 = _sub_inputs(block)
    f = f0 if f is None else f
    out = []
    for _ in range(n_steps):
        block.step(ag, ag_next, f)
        out.append((block.target.copy(), block.state.copy()))
    return out


def substructure_in_place(block, blocks) -> str:
    """``reset()`` then ``step(ag, ag_next, f)`` under a constant ground acceleration write ``target`` (one value a
    DOF) and ``state`` (one a declared state) in place, finite, and leave the inputs alone."""
    block.reset()
    _array(block.target, (len(block.dofs),), "target")
    _array(block.state, (len(block.states),), "state")
    held = {"target": block.target, "state": block.state}
    ag, ag_next, f = _sub_inputs(block)
    copies = {"ag": ag.copy(), "ag_next": ag_next.copy(), "f": f.copy()}
    for k in range(5):
        block.step(ag, ag_next, f)
        _same({"target": block.target, "state": block.state}, held, f"step {k}")
        _finite(block.target, f"target after step {k}")
        _finite(block.state, f"state after step {k}")
    _unchanged({"ag": ag, "ag_next": ag_next, "f": f}, copies, "step")
    block.reset()
    _same({"target": block.target, "state": block.state}, held, "reset()")
    return f"5 steps at {GROUND_ACCEL:g} {block.ground.units[0] if len(block.ground) else ''}".rstrip()


def substructure_reset(block, blocks) -> str:
    """``reset()`` undoes everything a step changed: the same steps after a second reset give the same targets
    and states, to the bit."""
    block.reset()
    home = (block.target.copy(), block.state.copy())
    first = _sub_steps(block, 5)
    block.reset()
    if not (np.array_equal(block.target, home[0]) and np.array_equal(block.state, home[1])):
        _fail("target or state after reset() differ from those after the first reset()")
    again = _sub_steps(block, 5)
    block.reset()
    for k, ((t1, s1), (t2, s2)) in enumerate(zip(first, again)):
        if not (np.array_equal(t1, t2) and np.array_equal(s1, s2)):
            _fail(f"step {k} after a second reset() differs from step {k} after the first: reset() leaves some "
                  "state a step changed")
    return "5 steps repeated to the bit"


def substructure_nan(block, blocks) -> str:
    """A non-finite force does not raise, or raises a :class:`~marths.errors.MarthsError` (the loop stops on the
    setup's measurement before the substructure sees one), and ``reset()`` brings it back: finite target and state,
    finite steps."""
    block.reset()
    f = np.zeros(len(block.forces))
    f[0] = math.nan
    exc = _raised(_sub_steps, block, 2, f)
    block.reset()
    _finite(block.target, "target after reset() from a NaN force")
    _finite(block.state, "state after reset() from a NaN force")
    t, s = _sub_steps(block, 2)[-1]
    _finite(t, "target stepped after the reset")
    _finite(s, "state stepped after the reset")
    block.reset()
    return f"a NaN force: {_refusal(exc, 'step() with a NaN force')}; reset() recovers"


# --------------------------------------------------------------------------------------------------- compensator
def _comp_inputs(block):
    n = len(block.dofs)
    rot = block.dofs.rotational()
    r = np.where(rot, 1e-3, 1.0) * np.linspace(0.5, 1.0, n)     # 0.5 .. 1 mm, 0.5 .. 1 mrad
    return r, 0.9 * r


def _comp_steps(block, n_steps: int, r, y) -> list:
    out = []
    for _ in range(n_steps):
        u = np.full(len(block.dofs), math.nan)
        block.step(r, y, u)
        out.append(u)
    return out


def compensator_in_place(block, blocks) -> str:
    """``step(r, y, u)`` writes every entry of the loop's ``u`` (a NaN-filled array comes back finite: a rebound
    ``u`` writes nothing) and leaves r and y alone."""
    block.reset()
    r, y = _comp_inputs(block)
    copies = {"r": r.copy(), "y": y.copy()}
    for k, u in enumerate(_comp_steps(block, 5, r, y)):
        if np.isnan(u).all():
            _fail(f"step {k} wrote nothing into u: write u[:] = ... (rebinding the name u writes nothing)")
        _finite(u, f"u after step {k}")
    _unchanged({"r": r, "y": y}, copies, "step")
    block.reset()
    return "5 steps wrote u in place"


def compensator_reset(block, blocks) -> str:
    """``reset()`` undoes everything a step changed: the same steps after a second reset give the same commands."""
    r, y = _comp_inputs(block)
    block.reset()
    first = _comp_steps(block, 5, r, y)
    block.reset()
    again = _comp_steps(block, 5, r, y)
    block.reset()
    for k, (u1, u2) in enumerate(zip(first, again)):
        if not np.array_equal(u1, u2, equal_nan=True):      # a u left unwritten is the in-place check's
            _fail(f"step {k} after a second reset() differs from step {k} after the first ({u1} != {u2})")
    return "5 steps repeated to the bit"


def compensator_nan(block, blocks) -> str:
    """A non-finite target or measurement does not raise, or raises a :class:`~marths.errors.MarthsError` (the
    loop stops before one reaches a compensator), and ``reset()`` clears it: finite commands from finite inputs
    after it."""
    r, y = _comp_inputs(block)
    notes = []
    for which in ("r", "y"):
        block.reset()
        bad = {"r": r.copy(), "y": y.copy()}
        bad[which][0] = math.nan
        exc = _raised(_comp_steps, block, 2, bad["r"], bad["y"])
        block.reset()
        for k, u in enumerate(_comp_steps(block, 3, r, y)):
            _finite(u, f"u at step {k} after reset() from a NaN {which}")
        notes.append(f"a NaN {which}: {_refusal(exc, f'step() with a NaN {which}')}")
    block.reset()
    return "; ".join(notes) + "; reset() recovers"


# --------------------------------------------------------------------------------------------------------- setup
def _reading(blocks):
    plant = blocks.plant
    if isinstance(plant, B.Preparable):
        plant.prepare(PREPARE_STEPS)
    plant.reset()
    return plant.sensors.copy(), plant.load_cells.copy()


def setup_in_place(block, blocks) -> str:
    """``reset()``, then ``measure`` of the plant's reading at home returns True and writes ``y`` and ``f`` in place
    (finite), ``inverse`` of u = 0 writes every actuator command (finite) and returns -1; ``stroke_limits`` is
    (n_act, 2)."""
    n, na = len(block.dofs), len(block.actuators)
    _array(np.asarray(block.stroke_limits, float), (na, 2), "stroke_limits")
    block.reset()
    _array(block.y, (n,), "y")
    _array(block.f, (len(block.forces),), "f")
    held = {"y": block.y, "f": block.f}
    sensors, cells = _reading(blocks)
    copies = {"sensors": sensors.copy(), "load_cells": cells.copy()}
    if not block.measure(sensors, cells):
        _fail("measure() of the plant's reading at home did not return True")
    _same({"y": block.y, "f": block.f}, held, "measure()")
    _finite(block.y, "y")
    _finite(block.f, "f")
    _unchanged({"sensors": sensors, "load_cells": cells}, copies, "measure")
    q = np.full(na, math.nan)
    bad = block.inverse(np.zeros(n), q)
    if bad != -1:
        _fail(f"inverse() of u = 0 (home) returned {bad!r}, not -1")
    _finite(q, "q from inverse(u = 0): inverse() must write every actuator command")
    block.reset()
    _same({"y": block.y, "f": block.f}, held, "reset()")
    return "measure() and inverse() at home"


def setup_design_time(block, blocks) -> str:
    """A full :class:`~marths.blocks.Setup`: ``jacobian(u)`` is (n_act, n_dof), ``strokes(u)`` (n_act,) with
    ``forward(strokes(u))`` = u (1e-6 of the excursion) at a small excursion from home."""
    if not isinstance(block, B.Setup):
        return "run time only (no strokes, forward, jacobian)"
    n, na = len(block.dofs), len(block.actuators)
    u = 0.1 * _comp_inputs(block)[0]
    J = np.asarray(block.jacobian(u), float)
    if J.shape != (na, n):
        _fail(f"jacobian(u) has shape {J.shape}, not (n_act, n_dof) = {(na, n)}")
    q = np.asarray(block.strokes(u), float)
    if q.shape != (na,):
        _fail(f"strokes(u) has shape {q.shape}, not ({na},)")
    back = np.asarray(block.forward(q), float)
    err = np.abs(back - u).max() / np.abs(u).max()
    if not err < 1e-6:
        _fail(f"forward(strokes(u)) differs from u by {err:.3g} of u")
    return f"forward(strokes(u)) = u to {err:.1e}"


def setup_nan(block, blocks) -> str:
    """``measure`` of a reading with a NaN sensor or load cell returns False, ``inverse`` of a NaN command
    returns an actuator (not -1), and after ``reset()`` the good reading measures True again."""
    sensors, cells = _reading(blocks)
    block.reset()
    for what, s, c in (("sensor", sensors.copy(), cells), ("load cell", sensors, cells.copy())):
        arr = s if what == "sensor" else c
        if arr.size == 0:
            continue
        arr[0] = math.nan
        if block.measure(s, c):
            _fail(f"measure() of a reading with a NaN {what} did not return False")
    u = np.zeros(len(block.dofs))
    u[0] = math.nan
    bad = block.inverse(u, np.zeros(len(block.actuators)))
    if not (isinstance(bad, (int, np.integer)) and 0 <= bad < len(block.actuators)):
        _fail(f"inverse() of a NaN command returned {bad!r}, not the index of an actuator")
    block.reset()
    if not block.measure(sensors, cells):
        _fail("measure() of the good reading after reset() did not return True")
    block.reset()
    return "measure() False, inverse() an actuator"


# --------------------------------------------------------------------------------------------------------- plant
def _readings_of(block) -> dict:
    return {"lvdt": block.lvdt, "sensors": block.sensors, "load_cells": block.load_cells}


def plant_in_place(block, blocks) -> str:
    """``dt`` is a number > 0; ``reset()`` then ``step(q)`` at home write ``lvdt`` (one per actuator),
    ``sensors`` and ``load_cells`` (one per declared channel) in place, finite, and leave q alone."""
    if not (isinstance(block.dt, (int, float)) and math.isfinite(block.dt) and block.dt > 0):
        _fail(f"dt = {block.dt!r} is not a number > 0 (s)")
    if isinstance(block, B.Preparable):
        block.prepare(PREPARE_STEPS)
    block.reset()
    held = _readings_of(block)
    for (name, arr), sig in zip(held.items(), (block.actuators, block.sensor_channels, block.load_cell_channels)):
        _array(arr, (len(sig),), name)
        _finite(arr, f"{name} after reset()")
    q = np.zeros(len(block.actuators))
    for k in range(3):
        block.step(q)
        _same(_readings_of(block), held, f"step {k}")
        for name, arr in held.items():
            _finite(arr, f"{name} after step {k}")
    _unchanged({"q": q}, {"q": np.zeros_like(q)}, "step")
    block.reset()
    return "3 steps at home"


def plant_nan(block, blocks) -> str:
    """A NaN command (the loop never sends one: the setup's ``inverse`` stops it first) is refused with a
    :class:`~marths.errors.MarthsError`, or leaves readings that are finite or that the setup's ``measure`` refuses
    (returns False): a non-finite command never comes back as a trusted reading. ``reset()`` then brings finite
    readings back."""
    setup = blocks.setup
    if isinstance(block, B.Preparable):
        block.prepare(PREPARE_STEPS)
    block.reset()
    q = np.zeros(len(block.actuators))
    q[0] = math.nan
    exc = _raised(block.step, q)
    if exc is None:
        if all(np.all(np.isfinite(a)) for a in _readings_of(block).values()):
            note = "readings stay finite"
        elif not setup.measure(block.sensors, block.load_cells):
            note = "non-finite readings, refused by the setup's measure()"
        else:
            _fail("a NaN command gave non-finite readings that the setup's measure() accepts")
    block.reset()
    for name, arr in _readings_of(block).items():
        _finite(arr, f"{name} after reset() from a NaN command")
    setup.reset()
    if exc is not None:
        note = _refusal(exc, "step() with a NaN command")
    return f"a NaN command: {note}; reset() recovers"


# ---------------------------------------------------------------------------------------------- the capabilities
def _capability_notes(block, blocks, role: str) -> list:
    notes = []
    if isinstance(block, B.Named) and not (isinstance(block.name, str) and block.name):
        _fail(f"name = {block.name!r} is not a non-empty string")
    if isinstance(block, B.Kinded) and not (isinstance(block.kind, str) and block.kind):
        _fail(f"kind = {block.kind!r} is not a non-empty string")
    if isinstance(block, B.Stepped) and isinstance(block.dt, (int, float)) and block.dt > 0 \
            and not (isinstance(block, B.MultiRate) and block.multirate):
        dt = blocks.config["loop"]["dt"]
        if not math.isclose(block.dt, dt, rel_tol=1e-9):
            _fail(f"dt = {block.dt} s is not the loop's {dt} s")
    if isinstance(block, B.Driven):
        extra = [d for d in block.driven if d not in blocks.setup.dofs.names]
        if extra:
            _fail(f"driven names {extra}, which are not DOFs of the setup {list(blocks.setup.dofs.names)}")
    if isinstance(block, B.Monitored):
        mons = block.monitors()
        for name, m in dict(mons).items():
            if not isinstance(m, B.Monitor):
                _fail(f"monitors()['{name}'] is a {type(m).__name__}, not a marths.blocks.Monitor")
            _array(m.array, (len(m.signals),), f"monitor '{name}'")
        notes.append(f"{len(mons)} monitor(s)")
    if isinstance(block, B.Rated):
        _array(np.asarray(block.velocity_limit, float), (len(block.actuators),), "velocity_limit")
        _array(np.asarray(block.force_capacity, float), (len(block.load_cell_channels),), "force_capacity")
    if isinstance(block, B.CountsFkFailures) and not (isinstance(block.fk_failures, (int, np.integer))
                                                      and block.fk_failures >= 0):
        _fail(f"fk_failures = {block.fk_failures!r} is not a count")
    if isinstance(block, B.Wrapping) and block.inner is None:
        _fail("inner is None: a wrapper names the block it is around")
    return notes


def capabilities_check(role: str):
    """Each optional capability the block has holds what its protocol says: ``name``/``kind`` non-empty strings,
    ``dt`` the loop's (unless multi-rate), ``driven`` among the setup's DOFs, ``monitors()`` Monitors whose arrays
    fit their Signals, ``velocity_limit``/``force_capacity`` one per actuator/load cell, ``fk_failures`` a count,
    ``inner`` a block."""

    def check(block, blocks) -> str:
        notes = _capability_notes(block, blocks, role)
        return ", ".join(capabilities(block) + tuple(notes)) or "none"

    return check


def _system(sys, what: str):
    import control

    if not isinstance(sys, control.LTI):
        _fail(f"{what} returned a {type(sys).__name__}, not a python-control system (StateSpace, TransferFunction)")
    return sys


def _sizes(sys, what: str, inputs: int, outputs: tuple) -> str:
    if sys.ninputs != inputs or sys.noutputs not in outputs:
        want = " or ".join(str(o) for o in outputs)
        _fail(f"{what} has {sys.ninputs} inputs and {sys.noutputs} outputs, not {inputs} and {want}")
    return f"{what}: {sys.ninputs} in, {sys.noutputs} out"


def lti_check(role: str):
    """A :class:`~marths.blocks.Linear` block's ``lti()`` is a python-control system with the right counts: a
    compensator [r; y] (2 n_dof) -> u (n_dof); a plant q (n_act) -> the strokes (n_act), possibly followed by the
    forces (n_act + n_load_cells). A :class:`~marths.blocks.DesignModeled` plant's ``design_model()`` is q (n_act)
    -> the strokes (n_act)."""

    def check(block, blocks) -> str:
        notes = []
        if isinstance(block, B.Linear):
            sys = _system(block.lti(), "lti()")
            if role == "compensator":
                n = len(block.dofs)
                notes.append(_sizes(sys, "lti()", 2 * n, (n,)))
            elif role == "plant":
                na, nl = len(block.actuators), len(block.load_cell_channels)
                notes.append(_sizes(sys, "lti()", na, (na, na + nl)))
            else:
                notes.append(f"lti(): {sys.ninputs} in, {sys.noutputs} out")
        if role == "plant" and isinstance(block, B.DesignModeled):
            na = len(block.actuators)
            notes.append(_sizes(_system(block.design_model(), "design_model()"), "design_model()", na, (na,)))
        return "; ".join(notes) or "not Linear"

    return check


#: the checks of each role, in the order they run: (name, check factory or function)
ROLE_CHECKS = {
    "substructure": (("in place", substructure_in_place), ("reset", substructure_reset),
                     ("non-finite input", substructure_nan)),
    "compensator": (("in place", compensator_in_place), ("reset", compensator_reset),
                    ("non-finite input", compensator_nan)),
    "setup": (("in place", setup_in_place), ("design time", setup_design_time), ("non-finite input", setup_nan)),
    "plant": (("in place", plant_in_place), ("non-finite input", plant_nan)),
}


def role_checks(role: str, nan: bool = True) -> list:
    """[(name, check(block, blocks))] of a role: contract, declarations, its own checks, capabilities, lti."""
    own = [(n, c) for n, c in ROLE_CHECKS[role] if nan or n != "non-finite input"]
    return [("contract", contract(role)), ("declarations", declarations(role)), *own,
            ("capabilities", capabilities_check(role)), ("lti", lti_check(role))]
