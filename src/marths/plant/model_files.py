"""Model files for :class:`marths.plant.lti.LTIPlant`: JSON, NPZ and MATLAB .mat.

One model per file, in one of three forms (the keys, or MATLAB variables):

* state space: ``A``, ``B``, ``C`` and optionally ``D`` (zero when absent);
* transfer functions: ``num``, ``den`` -- one coefficient list each (SISO, highest power first) or ``num[i][j]``
  for output i, input j, with ``den[i][j]`` or one common ``den``;
* zeros/poles/gain: ``zeros``, ``poles``, ``gain`` -- root lists and a number (SISO) or ``zeros[i][j]``,
  ``poles[i][j]`` (or one common list) and a gain matrix.

``dt`` (optional; ``Ts`` in a .mat file) is the sample time of a discrete model; absent, null or 0 means continuous.

JSON: complex roots as strings (``"-314.16+395.84j"``) or ``{"re": .., "im": ..}``; keys starting with ``_`` and
``name``, ``description``, ``units``, ``source`` are ignored, other unknown keys are refused.
NPZ (``numpy.savez``, read without pickles): a MIMO ``num``/``den`` is a 3-D array (output, input, coefficient)
padded with leading zeros; MIMO ``zeros``/``poles`` 3-D arrays padded with NaN.
MAT (``scipy.io.loadmat``): the variables of ``[A,B,C,D] = ssdata(sys)``, ``[num,den] = tfdata(sys)`` (cell arrays)
or ``[zeros,poles,gain] = zpkdata(sys)`` (also named ``z``, ``p``, ``k``); other variables are ignored.

Every problem is one :class:`~marths.errors.ConfigError` line naming the file and the key.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .lti_model import _GROUPS, LTIModel, model_from_mapping

__all__ = ["load_model", "model_from_mapping"]

_IGNORED = {"name", "description", "units", "source"}


def _load_json(path: Path, where: str) -> dict:
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{where}: not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: must hold one JSON object with the model's keys")
    known = {k for g in _GROUPS for k in g} | {"dt"}
    for k in data:
        if k not in known and k not in _IGNORED and not str(k).startswith("_"):
            raise ConfigError(f"{where}: unknown key '{k}' (allowed: A, B, C, D, num, den, zeros, poles, gain, dt)")
    return data


def _load_npz(path: Path, where: str) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except ValueError as exc:
        raise ConfigError(f"{where}: cannot be read without pickles ({exc}); store numeric arrays") from None
    except OSError as exc:
        raise ConfigError(f"{where}: not a valid NPZ file ({exc})") from None
    known = {k for g in _GROUPS for k in g} | {"dt"}
    for k in data:
        if k not in known and not k.startswith("_"):
            raise ConfigError(f"{where}: unknown key '{k}' (allowed: A, B, C, D, num, den, zeros, poles, gain, dt)")
    return data


def _load_mat(path: Path, where: str) -> dict:
    from scipy import io

    try:
        raw = io.loadmat(str(path))
    except Exception as exc:  # scipy raises several types for a bad file
        raise ConfigError(f"{where}: not a readable MATLAB file ({type(exc).__name__}: {exc})") from None
    data = {k: v for k, v in raw.items() if not k.startswith("__")}
    for alias, key in (("z", "zeros"), ("p", "poles"), ("k", "gain"), ("Ts", "dt")):
        if alias in data and key not in data:
            data[key] = data.pop(alias)
    known = {k for g in _GROUPS for k in g} | {"dt"}
    data = {k: v for k, v in data.items() if k in known}
    for k in ("num", "den", "zeros", "poles"):  # a plain numeric row/column: one SISO vector
        if k in data and isinstance(data[k], np.ndarray) and data[k].dtype != object:
            data[k] = data[k].ravel()
    if "gain" in data and isinstance(data["gain"], np.ndarray) and data["gain"].size == 1:
        data["gain"] = float(data["gain"].real.ravel()[0])
    if "dt" in data:
        data["dt"] = float(np.asarray(data["dt"]).ravel()[0])
    return data


def load_model(path, roots_scale: float = 1.0) -> LTIModel:
    """The model in ``path`` (.json, .npz or .mat) as an :class:`~marths.plant.lti.LTIModel` (``roots_scale``
    multiplies zeros and poles given as roots: 2 pi for roots in Hz)."""
    path = Path(path)
    where = f"model file '{path}'"
    if not path.is_file():
        raise ConfigError(f"{where} not found")
    ext = path.suffix.lower()
    if ext == ".json":
        data = _load_json(path, where)
    elif ext == ".npz":
        data = _load_npz(path, where)
    elif ext == ".mat":
        data = _load_mat(path, where)
    else:
        raise ConfigError(f"{where}: unknown format '{ext}' (.json, .npz or .mat)")
    model = model_from_mapping(data, where, roots_scale)
    model.source = f"{model.source} from {path.name}"
    return model
