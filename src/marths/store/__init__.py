"""Files of marths, one module per kind: :mod:`.run` (run records, HDF5), :mod:`.sysid` (identifications, HDF5),
:mod:`.controller` (controllers designed from data, HDF5), :mod:`.calibration` (calibration maps, JSON); what they
share (the JSON helper, the check of a file's kind) is :mod:`.common`."""

from .run import read_run, write_run

__all__ = ["read_run", "write_run"]
