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

from .._version import __version__
from ..errors import ConfigError
from .common import KIND_RUN, _h5_kind, jsonable, open_h5



def root_attrs(h5, config: dict, metrics: dict, info: dict) -> None:
    """The root attributes of a run record: ``marths_version``, ``kind``, ``config``, ``metrics``, ``info`` (JSON)."""
    h5.attrs["marths_version"] = __version__
    h5.attrs["kind"] = KIND_RUN
    h5.attrs["config"] = json.dumps(config, default=jsonable)
    h5.attrs["metrics"] = json.dumps(metrics, default=jsonable)
    h5.attrs["info"] = json.dumps(info, default=jsonable)


def time_attrs(ds) -> None:
    """The attributes of the ``time`` axis (unit, units, columns, description) and its dimension scale."""
    ds.attrs["unit"] = "s"
    ds.attrs["units"] = json.dumps(["s"])
    ds.attrs["columns"] = json.dumps(["time"])
    ds.attrs["description"] = "time of the sample (the axis of every channel)"
    ds.make_scale("time")


def channel_attrs(ds, ch) -> None:
    """The attributes of a channel dataset from its :class:`marths.loop.hybrid.Channel` ``ch`` (None: none)."""
    if ch is None:
        return
    ds.attrs["columns"] = json.dumps(list(ch.columns))
    ds.attrs["units"] = json.dumps(list(ch.units))
    ds.attrs["unit"] = ", ".join(dict.fromkeys(ch.units))
    ds.attrs["description"] = ch.description


def write_groups(h5, groups: dict | None) -> None:
    """Embed ``groups`` ({name: {"arrays": {...}, "attrs": {...}}}) as HDF5 groups."""
    for gname, g in (groups or {}).items():
        grp = h5.create_group(gname)
        for k, v in g.get("arrays", {}).items():
            grp.create_dataset(k, data=np.asarray(v))
        for k, v in g.get("attrs", {}).items():
            grp.attrs[k] = v if isinstance(v, (str, int, float)) else json.dumps(v, default=jsonable)


def write_run(path: str | Path, data: dict[str, np.ndarray], config: dict, metrics: dict, info: dict,
              channels: dict | None = None, groups: dict | None = None) -> Path:
    """Write a run: every channel of ``data`` as a dataset with its column names, units and description (from
    ``channels``: name -> :class:`marths.loop.hybrid.Channel`), the configuration, the metrics and ``info``;
    ``groups`` ({name: {"arrays": {...}, "attrs": {...}}}) are embedded as HDF5 groups (the compensator's LTI
    description, the controller file a run used). A run streamed while it runs is :class:`marths.store.stream.RunStream`
    (the same layout)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    channels = channels or {}
    with h5py.File(path, "w") as h5:
        root_attrs(h5, config, metrics, info)
        t = None
        if "time" in data:
            t = h5.create_dataset("time", data=np.asarray(data["time"], float), compression="gzip",
                                  compression_opts=4, shuffle=True)
            time_attrs(t)
        for name, arr in data.items():
            if name == "time":
                continue
            arr = np.asarray(arr)
            if arr.ndim == 1:
                arr = arr[:, None]
            ds = h5.create_dataset(name, data=arr, compression="gzip", compression_opts=4, shuffle=True)
            channel_attrs(ds, channels.get(name))
            if t is not None and arr.shape[0] == t.shape[0]:
                ds.dims[0].attach_scale(t)
        write_groups(h5, groups)
    return path


def open_readable(path: str | Path):
    """``h5py.File(path, "r")``, or the same file in SWMR-read mode when a plain open fails: a run record streamed by
    :class:`marths.store.stream.RunStream` is, while it runs and after its writer was killed (SIGKILL), marked in its
    superblock as open for SWMR writing, and HDF5 opens it only for SWMR reading then ("file is already open for
    write (may use <h5clear file> ...)"). Raises the plain open's OSError when both fail."""
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        err = exc
    try:
        return h5py.File(path, "r", swmr=True)
    except Exception:   # a damaged file: OSError or RuntimeError ("Can't decode file superblock prefix")
        raise err from None


def readable_rows(h5) -> int | None:
    """The rows every channel of a streamed record cut short (root ``status`` "running") holds: the least row count
    of its datasets, less trailing rows whose ``time`` was never written (NaN, the streamed datasets' fill value);
    None for any other file (nothing to trim)."""
    st = h5.attrs.get("status")
    if isinstance(st, bytes):
        st = st.decode(errors="replace")
    if st is None or str(st).strip().lower() != "running":
        return None
    lens = [int(d.shape[0]) for d in h5.values() if isinstance(d, h5py.Dataset) and d.ndim >= 1]
    n = min(lens) if lens else 0
    if n and "time" in h5:
        tail = np.asarray(h5["time"][max(0, n - 65536):n], float).reshape(-1)
        good = np.flatnonzero(np.isfinite(tail))
        n = (n - len(tail) + int(good[-1]) + 1) if len(good) else n - len(tail)
    return n


def _open_run(path):
    """:func:`open_h5` for a run record, also one a SWMR writer has open or left (see :func:`open_readable`)."""
    try:
        return open_h5(path, KIND_RUN)
    except ConfigError as exc:
        err = exc
    try:
        h5 = h5py.File(path, "r", swmr=True)
    except Exception:
        raise err from None
    if _h5_kind(h5) == KIND_RUN:
        return h5
    h5.close()
    raise err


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
    """Read a run written by :func:`write_run` or streamed by :class:`marths.store.stream.RunStream` (completed,
    aborted, or cut short: a record whose ``status`` is still "running" is read up to the rows every channel holds,
    see :func:`readable_rows`): {"data": {...}, "channels": {name: {"columns", "units", "description"}}, "config",
    "metrics", "info", "marths_version"}."""
    with _open_run(path) as h5:
        n = readable_rows(h5)
        sel = () if n is None else slice(0, n)
        out = {"data": {k: h5[k][sel] for k, v in h5.items() if isinstance(v, h5py.Dataset)},
               "channels": read_channels(h5), "marths_version": str(h5.attrs["marths_version"]),
               "embedded": {k: {"arrays": {n: d[()] for n, d in v.items()}, "attrs": dict(v.attrs)}
                            for k, v in h5.items() if isinstance(v, h5py.Group)}}
        for key in ("config", "metrics", "info"):
            out[key] = json.loads(h5.attrs[key])
    return out
