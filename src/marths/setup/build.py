"""TOML builders of the setups: the option keys of each kind and the registry factories.

``[setup] kind = "coupler2"`` selects a kind, ``[setup.coupler2]`` holds its options (keys below; every one has a
default). A factory has the registry signature ``factory(options, ctx) -> Setup`` with ``options`` the validated
table (defaults filled in) and ``ctx`` the :class:`marths.registry.BuildContext`.

Infinite actuator lengths (``lengths_mm``): write ``"inf"`` (or TOML's ``inf``, or a number >= 1e12 mm); the
validated table holds the string "inf" (JSON-safe for the record). A finite length is the actuator's length at home
(pin to pin), mm.

The kind "platform" takes no option table of its own: its options are the existing ``[platform]`` section
(preset, geometry, calibration, velocity_limit, jacobian), read from ``ctx.config``.
"""

from __future__ import annotations

import copy
import math

from ..keys import Key, numbers, pairs
from ..errors import ConfigError
from .actuators import ActuatorSetup
from .common import DEFAULT_STROKE_MM
from .planar import ACTUATOR_COUNT, DEFAULTS, PlanarSetup
from .platform import PlatformSetup

_STROKE = [list(DEFAULT_STROKE_MM)]
_STROKE_DOC = ("stroke range [min, max] of every actuator, or one row per actuator, mm (min <= 0 <= max; default "
               "+-50 mm, assumed)")


def _lengths(value, full):
    """lengths_mm: a number > 0, "inf", or a list of them -> the same with every infinite entry as "inf"."""
    items = value if isinstance(value, (list, tuple)) else [value]
    out = []
    for i, v in enumerate(items):
        where = full if not isinstance(value, (list, tuple)) else f"{full}[{i}]"
        if isinstance(v, str):
            if v.strip().lower() not in ("inf", "+inf", "infinite", "infinity"):
                raise ConfigError(f"{where} = {v!r} must be a length in mm (> 0) or \"inf\"")
            out.append("inf")
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{where} = {v!r} must be a length in mm (> 0) or \"inf\"")
        v = float(v)
        if math.isnan(v) or v == -math.inf:
            raise ConfigError(f"{where} = {v} must be a length in mm (> 0) or \"inf\"")
        if not v > 0:
            raise ConfigError(f"{where} = {v:g}: a zero-length actuator (allowed (0, inf] mm, or \"inf\")")
        out.append("inf" if v >= 1e12 else v)
    return out if isinstance(value, (list, tuple)) else out[0]


def _stroke_rows(value, full):
    """[min, max] for every actuator, or one [min, max] row per actuator (min < max, finite): the rows, a list."""
    rows = pairs(value, full, labels=("min", "max"), item="actuator")
    return rows if isinstance(rows[0], list) else [rows]


def _numbers_or_number(value, full):
    """A number for every actuator, or one per actuator (+-inf allowed, not NaN): a list of floats (the range is
    checked with the actuator count, by :func:`marths.setup.common.capacities`)."""
    vals = numbers(value, full, finite=False, item="actuator")
    return vals if isinstance(vals, list) else [vals]


def _common_keys() -> dict:
    return {
        "names": Key("strlist", None, "actuator names (default A1 .. An)", optional=True),
        "sensor_names": Key("strlist", None, "the actuators' displacement transducers, one per actuator (default: "
                            "the actuator names)", optional=True),
        "load_cell_names": Key("strlist", None, "load cells, one per actuator (default: the actuator names)",
                               optional=True),
        "stroke_mm": Key("any", copy.deepcopy(_STROKE), _STROKE_DOC, validate=_stroke_rows),
        "force_capacity_kN": Key("any", None, "force capacity |tau|, kN: one for every actuator or one per actuator "
                                 "(default unknown: no limit); for the interlocks", 0.0, math.inf, lo_open=True,
                                 optional=True, validate=_numbers_or_number),
        "velocity_mm_s": Key("any", None, "velocity capacity |dq/dt|, mm/s: one for every actuator or one per "
                             "actuator (default unknown: no limit); for the interlocks", 0.0, math.inf, lo_open=True,
                             optional=True, validate=_numbers_or_number),
    }


ACTUATORS_KEYS: dict[str, Key] = {
    "n": Key("int", None, "number of actuators (default: the length of names, gains, matrix or dofs, else 1)", 1,
             10000, optional=True),
    "dofs": Key("strlist", None, "DOF names (default x for one actuator, else x1 .. xn)", optional=True),
    "forces": Key("strlist", None, "restoring-force names (default f + the DOF name: fx, fx1, ...)", optional=True),
    "length_unit": Key("str", "mm", "unit of the strokes and of the DOFs (the stroke_mm and velocity_mm_s values are "
                       "in it)"),
    "force_unit": Key("str", "kN", "unit of the load cells and of the forces (force_capacity_kN is in it)"),
    "dof_units": Key("strlist", None, "unit of each DOF where not the length unit (e.g. rad for a gain in mm/rad)",
                     optional=True),
    "force_units": Key("strlist", None, "unit of each force where not the force unit (e.g. kN mm)", optional=True),
    "gains": Key("list", None, "q_i = gains[i] u_i, one non-zero gain per actuator (default 1); exclusive with "
                 "matrix", optional=True),
    "matrix": Key("matrix", None, "q = matrix u, n x n invertible (rows actuators, columns DOFs); exclusive with "
                  "gains", optional=True),
    **_common_keys(),
}


def _planar_keys(kind: str) -> dict[str, Key]:
    d = DEFAULTS[kind]
    n = ACTUATOR_COUNT[kind]
    infinite = d["lengths_mm"] == "inf"
    return {
        "attachments_mm": Key("matrix", copy.deepcopy(d["attachments_mm"]),
                              f"{n} rows [x, y]: where each actuator attaches, node frame about the node, mm"),
        "directions": Key("matrix", copy.deepcopy(d["directions"]),
                          f"{n} rows [e_x, e_y]: each actuator's line of action from its base towards the node "
                          "(normalized; a positive stroke pushes along it)"),
        "lengths_mm": Key("any", copy.deepcopy(d["lengths_mm"]),
                          "home length of every actuator or of each, mm; \"inf\" for an actuator that stays parallel "
                          f"to its direction (default {'inf' if infinite else d['lengths_mm']})",
                          validate=_lengths),
        **_common_keys(),
    }


COUPLER2_KEYS: dict[str, Key] = _planar_keys("coupler2")
PLANAR3_KEYS: dict[str, Key] = _planar_keys("planar3")
#: the platform's options are the [platform] section (see the module docstring)
PLATFORM_KEYS: dict[str, Key] = {}

#: the [platform] section: the six-DOF platform's geometry, calibration and transformations (setup.kind = "platform")
PLATFORM_SECTION: dict[str, Key] = {
    "preset": Key("str", "small-lbcb", "platform geometry preset (old spellings small_lbcb, full_scale_lbcb are "
                  "accepted)", choices=("small-lbcb", "full-scale-lbcb", "hexapod")),
    "geometry": Key("str", None, "TOML file with a lab's own platform geometry (replaces the preset)",
                    optional=True, path=True),
    "calibration": Key("str", None, "calibration file written by 'marths calibrate' (command and sensor "
                       "corrections, Section 4.4)", optional=True, path=True),
    "velocity_limit": Key("bool", False, "rate-limit stroke commands to the actuators' velocity capacity (4.12)"),
    "jacobian": Key("str", "incremental", "LFKT Jacobian: at the last measured pose or constant at home (4.9)",
                    choices=("incremental", "constant")),
}


def actuators_setup(options: dict, ctx) -> ActuatorSetup:
    """[setup.actuators] -> :class:`ActuatorSetup`."""
    return ActuatorSetup(**options, where="setup.actuators")


def _planar(kind: str, options: dict) -> PlanarSetup:
    where = f"setup.{kind}"
    need = ACTUATOR_COUNT[kind]
    rows = options.get("attachments_mm")
    if rows is not None and len(rows) != need:
        raise ConfigError(f"{where}.attachments_mm has {len(rows)} actuators; {kind} has exactly {need}")
    return PlanarSetup(kind, **options, where=where)


def coupler2_setup(options: dict, ctx) -> PlanarSetup:
    """[setup.coupler2] -> :class:`PlanarSetup` controlling (x, theta) with two actuators."""
    return _planar("coupler2", options)


def planar3_setup(options: dict, ctx) -> PlanarSetup:
    """[setup.planar3] -> :class:`PlanarSetup` controlling (x, y, theta) with three actuators."""
    return _planar("planar3", options)


def platform_setup(options: dict, ctx) -> PlatformSetup:
    """The six-DOF platform of the [platform] section (preset or geometry file, calibration, Jacobian mode,
    velocity limit) -> :class:`PlatformSetup`, as marths.procedures.hybrid_test builds its transforms."""
    from ..platform.geometry import load_geometry, load_preset

    pc = {k: key.default for k, key in PLATFORM_SECTION.items()}
    pc.update((getattr(ctx, "config", None) or {}).get("platform", {}) or {})
    platform = load_geometry(pc["geometry"]) if pc["geometry"] else load_preset(pc["preset"])
    cmd = meas = meta = None
    if pc["calibration"]:
        from ..store.calibration import load_calibration

        cmd, meas, meta = load_calibration(pc["calibration"])
    setup = PlatformSetup(platform, pc["jacobian"], cmd, meas, pc["velocity_limit"], getattr(ctx, "dt", 1e-3))
    setup.command_map = cmd          # the design works on the plant behind the command map (G A)
    setup.calibration_meta = meta    # the virtual rig of a calibrated run is the calibrated rig
    return setup


#: name -> (factory, option keys, one-line description), for marths.builtins to register
SETUP_KINDS = {
    "platform": (platform_setup, PLATFORM_KEYS, "six-DOF parallel platform of [platform] (LBCB presets, hexapod, a "
                 "geometry file): IKT, LFKT, f = J^T tau"),
    "actuators": (actuators_setup, ACTUATORS_KEYS, "1..n independent actuators (uniaxial for n = 1), q = G u with "
                  "diagonal gains or a full matrix"),
    "coupler2": (coupler2_setup, COUPLER2_KEYS, "two actuators on a stiff coupler controlling (x, theta) of a node "
                 "(multi-axial RTHS benchmark geometry)"),
    "planar3": (planar3_setup, PLANAR3_KEYS, "three actuators moving a node in its plane (x, y, theta)"),
}


def register(registry) -> None:
    """Register every setup kind with ``registry.register_setup`` (for marths.builtins)."""
    for name, (factory, keys, doc) in SETUP_KINDS.items():
        registry.register_setup(name, factory, keys=keys, doc=doc)
