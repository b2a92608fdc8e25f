"""`marths compare --compensators` (issue 12): one table of the assessment indices of thesis 2.6 for any set of
registered compensators, on the Chapter 7 test or a built-in benchmark."""

from __future__ import annotations

import json
from importlib import resources

import jsonschema
import pytest

from helpers import run_marths


def schema():
    return json.loads((resources.files("marths") / "schemas" / "compare.json").read_text())


def test_compare_any_compensators_on_chapter7(tmp_path):
    p = run_marths("compare", "--duration", "6", "--compensators", "none,ff,polynomial", "--json", "-q", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    d = json.loads(p.stdout)
    jsonschema.validate(d, schema())
    t = d["compensators"]
    assert list(t) == ["none", "ff", "polynomial"] and d["dof"] == "ux"
    assert set(d) >= {"none", "ff", "polynomial"}            # each run's summary keeps its place under its name
    assert all(row["stable"] for row in t.values())
    # measured (6 s of El Centro 10 %): delay none 17.9 ms, polynomial (3rd order, 10 ms) 8.0 ms, ff 0.0 ms; the
    # FEI phase lags with the delay (negative) and the NPAE follows the same order
    assert t["none"]["delay_ms"] > 12 and 3 < t["polynomial"]["delay_ms"] < t["none"]["delay_ms"] - 5
    assert abs(t["ff"]["delay_ms"]) < 1.0
    assert t["none"]["fei_phase_deg"] < t["polynomial"]["fei_phase_deg"] < 0 < t["none"]["tracking_indicator"]
    assert t["ff"]["npae_pct"] < t["polynomial"]["npae_pct"] < t["none"]["npae_pct"]
    assert 0.95 < t["ff"]["fei_amplitude"] < 1.05


def test_compare_on_the_vrths_benchmark(tmp_path):
    p = run_marths("compare", "--benchmark", "vrths", "--duration", "8", "--compensators", "lti,ff", "--json", "-q",
                   "--no-figures", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    d = json.loads(p.stdout)
    jsonschema.validate(d, schema())
    assert d["config"]["setup"] == "actuators" and d["config"]["record"] == "elcentro_1940_ns_chopra"
    t = d["compensators"]
    # the sample controller (lti: PI + phase lead) tracks with the paper's 4.6 ms delay; ff with none
    assert t["lti"]["delay_ms"] == pytest.approx(4.6, abs=0.3) and abs(t["ff"]["delay_ms"]) < 0.5


@pytest.mark.parametrize("args,name", [(["--compensators", "none,bogus"], "bogus"),
                                       (["--compensators", "ff,ff"], "distinct"),
                                       (["--benchmark", "vrths", "examples/uniaxial.toml"], "not both")])
def test_compare_bad_input_is_one_line(tmp_path, args, name):
    p = run_marths("compare", *args, cwd=tmp_path)
    assert p.returncode == 1 and p.stderr.count("\n") == 1 and name in p.stderr, p.stderr


def test_every_run_record_holds_the_assessment_indices(tmp_path):
    from marths.store import read_run

    p = run_marths("run", "--compensation", "none", "--duration", "6", "--json", "-q", "--no-figures", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    d = json.loads(p.stdout)
    a = d["assessment"]["ux"]
    assert set(a) == {"nrmse_rms_pct", "nrmse_peak_pct", "nrmse_range_pct", "npae_pct", "tracking_indicator",
                      "amplitude_indicator_deg", "fei_amplitude", "fei_phase_deg", "delay_ms"}
    # uncompensated: the actuators' lag (18.1 ms measured) shows in the delay, the FEI phase (-11.5 deg) and the SSP
    # area (95.6 mm^2) alike
    assert a["delay_ms"] > 12 and a["fei_phase_deg"] < 0 < a["tracking_indicator"]
    # the normalizations of (2.116) grow rms < peak < range, so the indices fall: 22.0 / 7.9 / 4.2 % measured
    assert a["nrmse_rms_pct"] > a["nrmse_peak_pct"] > a["nrmse_range_pct"]
    assert read_run(tmp_path / d["output"])["info"]["assessment"]["ux"] == pytest.approx(a)


def test_every_run_record_holds_the_energy_error_monitor():
    # HSEM (thesis 2.110-2.115) in actuator coordinates; its energy error must equal the same integral taken in the
    # setup's DOFs, f^T d(u_target - u_meas) with f = J^T t (virtual work): -223.37 against -223.16 kN mm measured
    # (0.1 %, the Jacobian taken at home) for 20 s uncompensated; the lag puts energy in (negative), 2.75 times the
    # ground motion's input energy; the feedforward's error is 2.4e4 times smaller (-0.0092 kN mm)
    import numpy as np

    from marths.config import load_config
    from marths.procedures.hybrid_test import rows_of_test, run

    none = run(load_config(None, {"compensation": {"mode": "none"}, "record": {"duration": 20.0}}), write=False)
    ff = run(load_config(None, {"compensation": {"mode": "ff"}, "record": {"duration": 20.0}}), write=False)
    e0, e1 = none.summary["energy"], ff.summary["energy"]
    d = rows_of_test(none.data)
    f, um, ut = d["restoring_force"], d["measured"], d["target"]
    dof_space = float(np.sum(0.5 * (f[1:] + f[:-1]) * ((um[:-1] - um[1:]) - (ut[:-1] - ut[1:]))))
    assert e0["energy_error"] == pytest.approx(dof_space, rel=0.01)
    assert e0["energy_error"] < 0 and e0["hsem"] < -1.0 and e0["input_energy"] > 0
    assert abs(e1["energy_error"]) < 1e-3 * abs(e0["energy_error"])
    # the EEI (2.117-2.123) of the whole model holds the HSEM (its experimental part) plus the loop's numerical
    # energy errors: uncompensated the tracking errors dominate, EEI -2.818 against HSEM -2.746 (2.6 %); with the
    # feedforward only the numerical part is left, -0.0205 (RK4 at 1024 Hz, the force held over each step)
    assert e0["eei"] == pytest.approx(e0["hsem"], rel=0.08)
    assert -0.06 < e1["eei"] < 0 and abs(e1["eei"]) > 100 * abs(e1["hsem"])
    c = e0["eei_components"]
    assert e0["eei_energy_error"] == pytest.approx(c["E_I"] - (c["E_K"] + c["E_D"] + c["E_S"] + c["E_E"]))


def test_the_eei_replays_the_numerical_law_from_its_virgin_state():
    # a bilinear spring loaded monotonically past yield: r = k d up to d_y = f_y / k, then f_y + alpha k (d - d_y)
    import numpy as np

    from marths.procedures.hybrid_test import _numerical_restoring
    from marths.substructure.laws import Bilinear
    from marths.substructure.models import StructuralModel

    k, fy, alpha = 2.0, 3.0, 0.1
    model = StructuralModel(np.eye(1), np.zeros((1, 1)), np.zeros((1, 1)), law=Bilinear(k, fy, alpha, size=1),
                            B=np.eye(1))
    model.law.force(np.array([5.0]))   # the run's own law, left in some state: the replay must not depend on it
    d = np.linspace(0.0, 4.0, 41)
    r = _numerical_restoring(model, d[:, None])[:, 0]
    dy = fy / k
    closed = np.where(d <= dy, k * d, fy + alpha * k * (d - dy))
    assert np.max(np.abs(r - closed)) < 1e-9
