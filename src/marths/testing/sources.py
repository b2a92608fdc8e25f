"""The checks of a record source and of a DAQ model (kinds ``record`` and ``daq`` of :mod:`marths.registry`).

A **record source** is checked on what it gave the test (``blocks.ground_accel``, samples x components): its
**contract** (a float array, 1 to 3 components, the substructure's ground components), its **loop step** (no more
samples than ``record.duration`` holds at the loop's dt), that it is **finite**, for the built-in source ``auto``
a **second path** (:func:`marths.records.prepare_components` gives the same array to the bit and the same name),
then the run. A **DAQ model** is a :class:`~marths.blocks.Plant` around the configuration's plant: the plant's
checks (:mod:`marths.testing.checks`) plus **wraps** (it names the plant it is around in ``inner`` and declares
that plant's channels).

Every check is a function ``check(block, blocks)`` returning a one-line note or raising
:class:`~marths.testing.results.CheckFailure`, as the role checks are.
"""

from __future__ import annotations

import math

import numpy as np

from .. import blocks as B
from .checks import capabilities_check, contract, declarations, lti_check, ROLE_CHECKS
from .results import CheckFailure

#: the record source whose ground motion is compared with marths.records.prepare_components
BUILTIN_SOURCE = "auto"


def _fail(text: str):
    raise CheckFailure(text)


# ---------------------------------------------------------------------------------------------------- record
def record_contract(ag, blocks) -> str:
    """The ground acceleration is a float numpy array (samples, components) with 1 to 3 components (x, y, z), at
    least one sample, one component per ground signal of the substructure."""
    if not isinstance(ag, np.ndarray):
        _fail(f"the ground acceleration is a {type(ag).__name__}, not a numpy array")
    if ag.ndim != 2 or not 1 <= ag.shape[1] <= 3 or len(ag) == 0:
        _fail(f"the ground acceleration has shape {ag.shape}, not (samples, 1 to 3 components)")
    if not np.issubdtype(ag.dtype, np.floating):
        _fail(f"the ground acceleration is an array of {ag.dtype}: it must be a float array")
    ground = blocks.substructure.ground
    if len(ground) != ag.shape[1]:
        _fail(f"{ag.shape[1]} component(s), the substructure's ground declares {len(ground)}")
    return f"{len(ag)} samples x {ag.shape[1]} component(s) [{', '.join(ground.names)}] in {ground.units[0]}"


def record_step(ag, blocks) -> str:
    """At the loop step: no more samples than ``record.duration`` (when set) holds at the loop's dt, both ends."""
    rec, dt = blocks.config["record"], blocks.config["loop"]["dt"]
    if rec["duration"] is None:
        return f"{len(ag)} samples at dt = {dt:g} s ({(len(ag) - 1) * dt:g} s)"
    most = int(math.floor(rec["duration"] / dt + 1e-9)) + 1
    if len(ag) > most:
        _fail(f"{len(ag)} samples: record.duration = {rec['duration']:g} s at dt = {dt:g} s holds {most} (the source "
              "must give the record at the loop step, cut to record.duration)")
    return f"{len(ag)} samples at dt = {dt:g} s ({(len(ag) - 1) * dt:g} s of {rec['duration']:g} s)"


def record_finite(ag, blocks) -> str:
    """Every sample is finite."""
    if not np.all(np.isfinite(ag)):
        row = int(np.flatnonzero(~np.all(np.isfinite(ag), axis=1))[0])
        _fail(f"the ground acceleration is not finite from sample {row} on")
    return f"peak {np.abs(ag).max():g} {blocks.substructure.ground.units[0]}"


def record_second_path(ag, blocks) -> str:
    """The built-in source gives what :func:`marths.records.prepare_components` gives from ``[record]`` name,
    scale, duration and units at the loop step: the same array to the bit, the same record name."""
    from ..records import prepare_components

    rec = blocks.config["record"]
    ref, gms = prepare_components(rec["name"], rec["scale"], blocks.config["loop"]["dt"], rec["duration"],
                                  rec["units"])
    if ref.shape != ag.shape or not np.array_equal(ref, ag):
        _fail(f"differs from prepare_components ({ref.shape} samples x components)")
    name = "+".join(g.name for g in gms)
    if blocks.record_name != name:
        _fail(f"record name '{blocks.record_name}', prepare_components names it '{name}'")
    return f"the same as prepare_components, to the bit ('{name}')"


def record_checks(name: str | None = None) -> list:
    """[(check name, check(ground_accel, blocks))] of a record source; ``name``: the registered source checked."""
    out = [("contract", record_contract), ("loop step", record_step), ("finite", record_finite)]
    if name == BUILTIN_SOURCE:
        out.append(("second path", record_second_path))
    return out


# ------------------------------------------------------------------------------------------------------- daq
def daq_wraps(block, blocks) -> str:
    """A DAQ model is a :class:`~marths.blocks.Wrapping` Plant: ``inner`` is the plant it is around, whose
    actuators, sensor and load-cell channels it declares, at the same ``dt``."""
    if not isinstance(block, B.Wrapping) or block.inner is None:
        _fail("no inner: a DAQ model names the plant it is around (marths.blocks.Wrapping)")
    inner = block.inner
    if not isinstance(inner, B.Plant):
        _fail(f"inner is a {type(inner).__name__}, not a marths.blocks.Plant")
    theirs = B.declarations(inner)
    for decl, mine in B.declarations(block).items():
        if list(mine.names) != list(theirs[decl].names) or list(mine.units) != list(theirs[decl].units):
            _fail(f"{decl} {list(mine.names)} are not those of the plant it is around {list(theirs[decl].names)}")
    if not math.isclose(float(block.dt), float(inner.dt), rel_tol=1e-12):
        _fail(f"dt = {block.dt} s, the plant it is around steps at {inner.dt} s")
    return f"around a {type(inner).__name__}"


def daq_checks(nan: bool = True) -> list:
    """[(check name, check(block, blocks))] of a DAQ model: the plant's checks, with ``wraps`` after the
    declarations."""
    own = [(n, c) for n, c in ROLE_CHECKS["plant"] if nan or n != "non-finite input"]
    return [("contract", contract("plant")), ("declarations", declarations("plant")), ("wraps", daq_wraps), *own,
            ("capabilities", capabilities_check("plant")), ("lti", lti_check("plant"))]
