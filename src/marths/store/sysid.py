"""Identification files (``marths identify``): :func:`write_sysid`, :func:`read_sysid`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._version import __version__
from ..lti import StateSpace
from ..sysid import fitting, spectra
from ..sysid.result import IdentificationResult
from .common import FORMAT_VERSION, KIND_SYSID, dataset, jsonable, open_h5


def write_sysid(path, result: IdentificationResult, cfg: dict, store_data: bool = True) -> Path:
    """Write an identification to HDF5.

    Layout: root attributes ``kind`` ("marths-sysid"), ``format_version``, ``marths_version``, ``config`` (JSON),
    ``summary`` and ``report`` (JSON); groups ``data`` (command, measured, actuator_command, actuator_stroke, float32,
    attribute dt; left out when ``store_data`` is false),
    ``cartesian`` and ``actuator`` (f_hz, Sxx, Syx, Syy with attributes delay_s, n_averages, nperseg, noverlap,
    window; H1, H2, Hv, coherence, multiple_coherence, singular_values, condition_number for the Cartesian FRF),
    ``models/siso/<actuator>`` (num, den), ``models/mimo`` (poles, residues, dofs, denominator, numerator,
    initial_poles, initial_residues, mag_error_db, phase_error_deg), ``models/state_space/full`` (continuous A, B, C, D
    in mm and rad), ``models/state_space/reduced`` (A, B, C, D in mm and deg, hsv, order, bounds) and
    ``models/state_space/discrete`` (the 6x6 ZOH model A, B, C, D, dt), and ``truth`` (H at f_hz) when known.
    """
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    r = result
    with h5py.File(path, "w") as h5:
        h5.attrs["kind"] = KIND_SYSID
        h5.attrs["format_version"] = FORMAT_VERSION
        h5.attrs["marths_version"] = __version__
        h5.attrs["config"] = json.dumps(cfg)
        h5.attrs["summary"] = json.dumps(r.summary, default=jsonable)
        h5.attrs["report"] = json.dumps(r.report, default=jsonable)
        if store_data:
            g = h5.create_group("data")
            units = {"command": "mm, rad", "measured": "mm, rad", "actuator_command": "mm", "actuator_stroke": "mm"}
            g.attrs["dt"] = r.report["dt"]
            g.attrs["note"] = "stored as float32; the estimates were computed from the float64 records"
            for k, v in r.data.items():
                if k in units:
                    dataset(g, k, np.asarray(v, np.float32), compress=True, unit=units[k])
        for name, sp in (("cartesian", r.cartesian), ("actuator", r.actuator)):
            g = h5.create_group(name)
            for k in ("f_hz", "Sxx", "Syx", "Syy"):
                dataset(g, k, getattr(sp, k))
            for k in ("delay", "n_averages", "nperseg", "noverlap", "fs", "window"):
                g.attrs[k] = getattr(sp, k)
        g = h5["cartesian"]
        sv = spectra.singular_values(spectra.scale_frf(r.H1))
        for k, v in (("H1", r.H1), ("H2", r.H2), ("Hv", r.Hv), ("coherence", r.coherence),
                     ("multiple_coherence", r.multiple_coherence), ("singular_values", sv),
                     ("condition_number", sv[:, 0] / sv[:, -1])):
            dataset(g, k, v)
        g.attrs["keep"] = np.asarray(r.keep)
        g = h5["actuator"]
        dataset(g, "H1", r.actuator_H1)
        dataset(g, "multiple_coherence", r.actuator_coherence)
        m = h5.create_group("models")
        gs = m.create_group("siso")
        for name, fit in zip(r.report["capacity"]["actuators"], r.siso):
            a = gs.create_group(name)
            dataset(a, "num", fit.num)
            dataset(a, "den", fit.den)
            a.attrs["mag_error_db"] = fit.mag_error_db
            a.attrs["phase_error_deg"] = fit.phase_error_deg
        gm = m.create_group("mimo")
        mf = r.mimo
        for k, v in (("poles", mf.poles), ("residues", mf.residues), ("dofs", np.asarray(mf.dofs)),
                     ("denominator", mf.denominator()), ("numerator", mf.numerator()),
                     ("initial_poles", mf.initial_poles), ("initial_residues", mf.initial_residues)):
            dataset(gm, k, v)
        bidx = r.cartesian.band(*r.report["band_hz"])
        e = fitting.entry_errors(mf.response(r.f_hz[bidx]), spectra.truncate(r.H1, r.keep)[bidx],
                                 r.report["significance"], r.keep)
        dataset(gm, "mag_error_db", e["mag_db"])
        dataset(gm, "phase_error_deg", e["phase_deg"])
        gm.attrs["dt"] = mf.dt
        ss = m.create_group("state_space")
        a = ss.create_group("full")
        for k, v in zip("ABCD", r.full):
            dataset(a, k, v)
        a.attrs["units"] = "continuous, mm and rad"
        a = ss.create_group("reduced")
        for k in "ABCD":
            dataset(a, k, getattr(r.reduced, k))
        dataset(a, "hsv", r.reduced.hsv)
        a.attrs["order"] = r.reduced.order
        a.attrs["lower_bound"] = r.reduced.lower_bound
        a.attrs["upper_bound"] = r.reduced.upper_bound
        a.attrs["units"] = "continuous, mm and deg"
        a = ss.create_group("discrete")
        for k in "ABCD":
            dataset(a, k, getattr(r.model, k))
        a.attrs["dt"] = r.model.dt
        a.attrs["units"] = "discrete (ZOH), mm and rad, 6x6"
        if r.truth is not None:
            g = h5.create_group("truth")
            dataset(g, "H", r.truth.freqresp(r.f_hz))
            for k in "ABCD":
                dataset(g, k, getattr(r.truth, k))
    return path


def read_sysid(path) -> dict:
    """Read an identification file: {"summary", "report", "config", "cartesian": Spectra, "actuator": Spectra,
    "H1", "keep", "dt", "model": StateSpace (6x6 discrete), "full": (A, B, C, D) continuous mm/rad, "dofs",
    "multiple_coherence", "truth": StateSpace or None}."""
    path = Path(path)
    with open_h5(path, KIND_SYSID) as h5:

        def sp(name):
            g = h5[name]
            return spectra.Spectra(g["f_hz"][()], g["Sxx"][()], g["Syx"][()], g["Syy"][()], int(g.attrs["n_averages"]),
                                   int(g.attrs["nperseg"]), int(g.attrs["noverlap"]), float(g.attrs["fs"]),
                                   str(g.attrs["window"]), float(g.attrs["delay"]))

        disc = h5["models/state_space/discrete"]
        dt = float(disc.attrs["dt"])
        model = StateSpace(disc["A"][()], disc["B"][()], disc["C"][()], disc["D"][()], dt)
        full = tuple(h5["models/state_space/full"][k][()] for k in "ABCD")
        truth = None
        if "truth" in h5:
            t = h5["truth"]
            truth = StateSpace(t["A"][()], t["B"][()], t["C"][()], t["D"][()], dt)
        return {"summary": json.loads(h5.attrs["summary"]), "report": json.loads(h5.attrs["report"]),
                "config": json.loads(h5.attrs["config"]), "cartesian": sp("cartesian"), "actuator": sp("actuator"),
                "H1": h5["cartesian/H1"][()], "multiple_coherence": h5["cartesian/multiple_coherence"][()],
                "keep": [int(i) for i in h5["cartesian"].attrs["keep"]], "dt": dt, "model": model, "full": full,
                "dofs": [int(i) for i in h5["models/mimo/dofs"][()]], "truth": truth}
