"""Calibration files (``marths calibrate``, thesis Section 4.4): :func:`save_calibration`, :func:`load_calibration`.

JSON, format ``marths-calibration-1``: the command map (A, b) and the measurement map (C, d) of
:class:`marths.platform.transforms.CartesianTransforms`, fitted by :mod:`marths.platform.calibration`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .common import KIND_CALIBRATION, jsonable, read_json

FORMAT = KIND_CALIBRATION
UNITS = "mm, rad"


def save_calibration(path, command_map, measurement_map, meta: dict | None = None) -> Path:
    """Write a calibration file (JSON, format ``marths-calibration-1``).

    Layout::

        {"format": "marths-calibration-1", "units": "mm, rad",
         "command": {"A": 6x6, "b": 6}, "measurement": {"C": 6x6, "d": 6}, "meta": {...}}

    Parameters
    ----------
    path : str or Path
        File to write (its folder is created).
    command_map : (A, b)
        Commanding A u + b realizes u.
    measurement_map : (C, d)
        C y + d is the calibrated pose for the LFKT estimate y.
    meta : dict
        JSON-serializable description of where the calibration comes from.

    Returns
    -------
    Path of the file written.
    """
    A, b = _check_pair(command_map, "command map")
    C, d = _check_pair(measurement_map, "measurement map")
    meta_text = json.dumps(meta or {}, indent=1, default=jsonable).replace("\n", "\n ")

    def matrix(M):  # one row per line
        return "[\n" + ",\n".join("   " + json.dumps(row) for row in M.tolist()) + "\n  ]"

    text = ("{\n"
            f' "format": {json.dumps(FORMAT)},\n'
            f' "units": {json.dumps(UNITS)},\n'
            f' "command": {{\n  "A": {matrix(A)},\n  "b": {json.dumps(b.tolist())}\n }},\n'
            f' "measurement": {{\n  "C": {matrix(C)},\n  "d": {json.dumps(d.tolist())}\n }},\n'
            f' "meta": {meta_text}\n'
            "}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text + "\n")
    return path


def load_calibration(path):
    """Read a calibration file written by :func:`save_calibration`.

    Returns
    -------
    command_map : (A (6, 6), b (6,))
    measurement_map : (C (6, 6), d (6,))
    meta : dict

    Raises
    ------
    ConfigError
        One line naming the file and what is wrong with it (missing, not JSON, another marths file, wrong format,
        missing or malformed map).
    """
    path = Path(path)
    where = f"calibration file '{path}'"
    doc = read_json(path, KIND_CALIBRATION)     # missing, unreadable, HDF5, not JSON, not an object, other format
    if "units" in doc and doc["units"] != UNITS:
        raise ConfigError(f"{where}: 'units' is {doc['units']!r}, expected '{UNITS}'")
    maps = []
    for section, (kA, kb) in (("command", ("A", "b")), ("measurement", ("C", "d"))):
        sec = doc.get(section)
        if not isinstance(sec, dict):
            raise ConfigError(f"{where}: missing '{section}' object with keys '{kA}' and '{kb}'")
        for key, shape in ((kA, (6, 6)), (kb, (6,))):
            if key not in sec:
                raise ConfigError(f"{where}: '{section}.{key}' is missing")
            try:
                arr = np.array(sec[key], dtype=float)
            except (TypeError, ValueError):
                raise ConfigError(f"{where}: '{section}.{key}' must be numbers of shape {shape}") from None
            if arr.shape != shape:
                raise ConfigError(f"{where}: '{section}.{key}' has shape {arr.shape}, expected {shape}")
            if not np.isfinite(arr).all():
                raise ConfigError(f"{where}: '{section}.{key}' has non-finite values")
        maps.append((np.array(sec[kA], dtype=float), np.array(sec[kb], dtype=float)))
    if np.linalg.cond(maps[0][0]) > 1e8 or np.linalg.cond(maps[1][0]) > 1e8:
        raise ConfigError(f"{where}: a calibration matrix is singular")
    meta = doc.get("meta", {})
    if not isinstance(meta, dict):
        raise ConfigError(f"{where}: 'meta' must be an object, got {type(meta).__name__}")
    return maps[0], maps[1], meta


def _check_pair(m, what):
    A, b = (np.asarray(x, dtype=float) for x in m)
    if A.shape != (6, 6) or b.shape != (6,) or not (np.isfinite(A).all() and np.isfinite(b).all()):
        raise ValueError(f"the {what} is a finite 6x6 matrix and a 6-vector")
    return A, b
