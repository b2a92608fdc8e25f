"""Results on disk: one HDF5 file per run (channels as datasets, configuration and metrics as attributes)."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..loop.hybrid import CHANNELS
from .common import KIND_RUN, open_h5
from .common import jsonable as _jsonable


def write_run(path: str | Path, data: dict[str, np.ndarray], config: dict, metrics: dict, info: dict) -> Path:
    """Write a run: every channel of ``data`` as a dataset (with unit and description attributes), the complete
    configuration, the metrics and ``info`` (timing, abort state, designs) as JSON attributes of the root."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as h5:
        h5.attrs["marths_version"] = __version__
        h5.attrs["config"] = json.dumps(config)
        h5.attrs["metrics"] = json.dumps(metrics)
        h5.attrs["info"] = json.dumps(info, default=_jsonable)
        for name, arr in data.items():
            ds = h5.create_dataset(name, data=np.asarray(arr), compression="gzip", compression_opts=4, shuffle=True)
            if name in CHANNELS:
                _, unit, desc = CHANNELS[name]
                ds.attrs["unit"] = unit
                ds.attrs["description"] = desc
    return path


def read_run(path: str | Path) -> dict:
    """Read a run written by :func:`write_run`: {"data": {...}, "config", "metrics", "info", "marths_version"}."""
    with open_h5(path, KIND_RUN) as h5:
        out = {"data": {k: h5[k][()] for k in h5.keys()},
               "marths_version": str(h5.attrs["marths_version"])}
        for key in ("config", "metrics", "info"):
            out[key] = json.loads(h5.attrs[key])
    return out

