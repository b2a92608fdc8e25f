"""Run records on disk: one HDF5 file per run.

Layout: every channel is a 2-D dataset (samples x columns) with the attributes ``columns`` and ``units`` (JSON lists,
one entry per column, from the blocks' declarations), ``unit`` (the units joined, for a quick look) and
``description``; ``time`` (s) is the 1-D axis, attached to axis 0 of every channel as an HDF5 dimension scale. The root
holds ``kind = "run"``, the complete configuration, the metrics and the run's info (timing, abort state, designs, the
blocks and their dimensions) as JSON attributes.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from .common import KIND_RUN, jsonable, open_h5



def write_run(path: str | Path, data: dict[str, np.ndarray], config: dict, metrics: dict, info: dict,
              channels: dict | None = None, groups: dict | None = None) -> Path:
    """Write a run: every channel of ``data`` as a dataset with its column names, units and description (from
    ``channels``: name -> :class:`marths.loop.hybrid.Channel`), the configuration, the metrics and ``info``;
    ``groups`` ({name: {"arrays": {...}, "attrs": {...}}}) are embedded as HDF5 groups (the compensator's LTI
    description, the controller file a run used)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    channels = channels or {}
    with h5py.File(path, "w") as h5:
        h5.attrs["marths_version"] = __version__
        h5.attrs["kind"] = KIND_RUN
        h5.attrs["config"] = json.dumps(config, default=jsonable)
        h5.attrs["metrics"] = json.dumps(metrics, default=jsonable)
        h5.attrs["info"] = json.dumps(info, default=jsonable)
        t = None
        if "time" in data:
            t = h5.create_dataset("time", data=np.asarray(data["time"], float), compression="gzip",
                                  compression_opts=4, shuffle=True)
            t.attrs["unit"] = "s"
            t.attrs["units"] = json.dumps(["s"])
            t.attrs["columns"] = json.dumps(["time"])
            t.attrs["description"] = "time of the sample (the axis of every channel)"
            t.make_scale("time")
        for name, arr in data.items():
            if name == "time":
                continue
            arr = np.asarray(arr)
            if arr.ndim == 1:
                arr = arr[:, None]
            ds = h5.create_dataset(name, data=arr, compression="gzip", compression_opts=4, shuffle=True)
            ch = channels.get(name)
            if ch is not None:
                ds.attrs["columns"] = json.dumps(list(ch.columns))
                ds.attrs["units"] = json.dumps(list(ch.units))
                ds.attrs["unit"] = ", ".join(dict.fromkeys(ch.units))
                ds.attrs["description"] = ch.description
            if t is not None and arr.shape[0] == t.shape[0]:
                ds.dims[0].attach_scale(t)
        for gname, g in (groups or {}).items():
            grp = h5.create_group(gname)
            for k, v in g.get("arrays", {}).items():
                grp.create_dataset(k, data=np.asarray(v))
            for k, v in g.get("attrs", {}).items():
                grp.attrs[k] = v if isinstance(v, (str, int, float)) else json.dumps(v, default=jsonable)
    return path


def read_channels(h5) -> dict:
    """{name: {"columns": [...], "units": [...], "description": str}} of an open run file."""
    out = {}
    for name, ds in h5.items():
        if not isinstance(ds, h5py.Dataset):
            continue
        a = ds.attrs
        out[name] = {"columns": json.loads(a["columns"]) if "columns" in a else None,
                     "units": json.loads(a["units"]) if "units" in a else None,
                     "description": str(a.get("description", ""))}
    return out


def read_run(path: str | Path) -> dict:
    """Read a run written by :func:`write_run`: {"data": {...}, "channels": {name: {"columns", "units",
    "description"}}, "config", "metrics", "info", "marths_version"}."""
    with open_h5(path, KIND_RUN) as h5:
        out = {"data": {k: h5[k][()] for k, v in h5.items() if isinstance(v, h5py.Dataset)},
               "channels": read_channels(h5), "marths_version": str(h5.attrs["marths_version"]),
               "embedded": {k: {"arrays": {n: d[()] for n, d in v.items()}, "attrs": dict(v.attrs)}
                            for k, v in h5.items() if isinstance(v, h5py.Group)}}
        for key in ("config", "metrics", "info"):
            out[key] = json.loads(h5.attrs[key])
    return out
