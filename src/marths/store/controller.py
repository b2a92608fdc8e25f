"""Controller files (``marths design``): :func:`write_controller`, :func:`load_controller`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._version import __version__
from .common import FORMAT_VERSION, KIND_CONTROLLER, dataset, jsonable, open_h5


# ``result`` is a :class:`marths.control.from_data.DesignResult`, named by a string: the store sits below control.
def write_controller(path, result: "DesignResult") -> Path:  # noqa: F821
    """Controller file: datasets ``ff_coef`` (6, 6, 4), ``lqg_A``, ``lqg_B``, ``lqg_C``, ``keep``; group
    ``sensitivity`` (f_hz and the curves); root attributes ``kind`` ("marths-controller"), ``format_version``,
    ``dt``, ``marths_version``, ``summary`` and ``meta`` (JSON, the design report)."""
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    c = result.lqg.controller
    with h5py.File(path, "w") as h5:
        h5.attrs["kind"] = KIND_CONTROLLER
        h5.attrs["format_version"] = FORMAT_VERSION
        h5.attrs["marths_version"] = __version__
        h5.attrs["dt"] = c.dt
        h5.attrs["summary"] = json.dumps(result.summary, default=jsonable)
        h5.attrs["meta"] = json.dumps(result.report, default=jsonable)
        dataset(h5, "ff_coef", result.coef, order="(a, b, c, d) of k_ij(s) = a + b s + c s^2 + d s^3, mm, rad, s")
        dataset(h5, "lqg_A", c.A)
        dataset(h5, "lqg_B", c.B, input="e = y - r (6), mm and rad")
        dataset(h5, "lqg_C", c.C, output="u_fb (6), mm and rad")
        dataset(h5, "keep", np.asarray(result.keep))
        g = h5.create_group("sensitivity")
        for k, v in result.sensitivity.items():
            dataset(g, k, v)
    return path


def load_controller(path):
    """Read a controller file: ``(coef, (A, B, C), meta)``.

    ``coef`` (6, 6, 4) feedforward coefficients for :class:`~marths.control.compensators.Feedforward`; (A, B, C) the
    discrete LQG regulator for :class:`~marths.control.compensators.FeedforwardFeedback`; ``meta`` the design report
    with ``dt``, ``keep`` and ``summary`` added.
    """
    path = Path(path)
    with open_h5(path, KIND_CONTROLLER) as h5:
        coef = h5["ff_coef"][()]
        ABC = (h5["lqg_A"][()], h5["lqg_B"][()], h5["lqg_C"][()])
        meta = json.loads(h5.attrs["meta"])
        meta["dt"] = float(h5.attrs["dt"])
        meta["keep"] = [int(i) for i in h5["keep"][()]]
        meta["summary"] = json.loads(h5.attrs["summary"])
    return coef, ABC, meta
