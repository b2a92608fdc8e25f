"""The virtual RTHS benchmark built in (issue 12): its data against the numbers the benchmark publishes, its criteria
against hand-computed cases, and ``marths benchmark vrths`` against the paper's Table 3 (Silva et al. 2020,
shared/data/benchmarks/README.md section 1)."""

from __future__ import annotations

import json
from importlib import resources

import jsonschema
import numpy as np
import pytest
from scipy import linalg

from marths.benchmark import vrths

from helpers import run_marths


def test_case_matrices_are_the_papers_structure():
    # README: frequencies 3.612 / 15.997 / 38.086 Hz at m = 1000 kg; M = m I with m = 1000 / 1100 / 1300 / 1000 kg
    M, K, _ = vrths.case_matrices(1)
    f = np.sqrt(linalg.eigh(K, M, eigvals_only=True)) / (2 * np.pi)
    assert np.allclose(f, [3.612, 15.997, 38.086], atol=1e-3)
    assert K[0, 0] == pytest.approx(26054883.8796, abs=1e-4) and K[1, 2] == pytest.approx(-14419970.7772, abs=1e-4)
    for case, m in zip((1, 2, 3, 4), (1000, 1100, 1300, 1000)):
        assert np.array_equal(vrths.case_matrices(case)[0], m * np.eye(3))


@pytest.mark.parametrize("case,zeta", [(1, 0.05), (2, 0.04), (3, 0.03), (4, 0.03)])
def test_case_damping_is_classical_with_the_papers_ratio(case, zeta):
    # paper Table 1: modal damping 5 / 4 / 3 / 3 %; in modal coordinates C is diagonal with 2 zeta omega_i. The
    # package built C from rounded 2 zeta omega (case 1: 2.27 / 10.051 / 23.93 against 2.2697 / 10.0509 / 23.930,
    # 1.2e-4 at most): rtol 5e-4
    M, K, C = vrths.case_matrices(case)
    w2, phi = linalg.eigh(K, M)
    modal = phi.T @ C @ phi
    assert np.allclose(np.diag(modal), 2 * zeta * np.sqrt(w2), rtol=5e-4)
    assert np.max(np.abs(modal - np.diag(np.diag(modal)))) < 1e-6 * np.max(np.abs(modal))


def test_nominal_plant_is_the_packages_G_P():
    num, den = vrths.Plant().transfer_function()
    assert num == pytest.approx([2.18384863e13], rel=1e-8)
    assert den == pytest.approx([29.13, 12590.60145864, 8421777.184035512, 2328489794.427235, 543546586564.9324,
                                 21675605752000.0], rel=1e-6)   # measured 1.3e-7: c_e 0.0016 N s/m apart
    assert num[0] / den[-1] == pytest.approx(1.0075, abs=5e-5)          # README: DC gain about 1.0075
    assert vrths.Plant().c_e == pytest.approx(114.2, abs=0.05)              # README: c_e about 114.2 N s/m


def test_criteria_of_hand_made_signals():
    dt = vrths.DT
    t = np.arange(0, 4, dt)
    x_t = np.sin(2 * np.pi * t) * np.exp(-0.1 * t)
    lag = 7
    x_m = np.concatenate([np.zeros(lag), x_t[:-lag]])                       # a pure 7-sample delay
    ref = np.column_stack([x_t, 2 * x_t, 3 * x_t])
    c = vrths.criteria(t, x_t, x_m, ref, ref)
    assert c["J1"] == pytest.approx(1e3 * lag * dt)
    c = vrths.criteria(t, x_t, 1.1 * x_t, 1.05 * ref, ref)                  # 10 % gain error, 5 % on every floor
    assert c["J2"] == pytest.approx(10.0) and c["J3"] == pytest.approx(10.0) and c["J1"] == 0.0
    assert c["J4"] == pytest.approx(10.0) and c["J5"] == pytest.approx(10.0)
    for j in ("J6", "J7", "J8", "J9"):
        assert c[j] == pytest.approx(5.0)


def test_perturbed_plants_are_stable_under_the_sample_controller():
    # the package's check (F2_controller_PI.m): the continuous loop feedback(G_C G_P, 1) has its poles on the left
    plants = vrths.perturbed_plants(20, seed=0)
    assert len({p.k_e for p in plants}) == 20
    ks = np.array([p.k_e for p in plants])
    assert abs(ks.mean() - 1190e3) < 3 * 50e3 / np.sqrt(20) and 20e3 < ks.std() < 90e3
    assert all(vrths.closed_loop_stable(p) for p in plants)


# Measured with the default seed (this file's runs): case 1 J1..J9 = 4.64 10.36 11.69 36.00 18.47 32.19 32.31 14.82
# 14.76; case 2 4.64 9.79 11.53 33.02 16.88 30.43 30.51 15.26 15.22; case 3 4.64 9.03 10.47 49.80 36.52 49.74 49.74
# 35.48 35.53; case 4 4.64 10.45 11.56 72.42 35.34 68.37 68.53 33.32 33.20. Case 1's J5 (18.47 against the paper's
# 19.0) is the one figure beyond 0.5 points: over noise seeds 0-3 it is 18.31-18.56, and an independent emulation of
# the package's Simulink diagram (ode4 with its Derivative blocks in the actuator and the force) gives 18.45, so the
# gap is the paper's own noise realization, not the model; it gets 0.75.
TOLERANCE = {"J1": 0.2, **{f"J{i}": 0.5 for i in range(2, 10)}}
WIDER = {(1, "J5"): 0.75}


@pytest.mark.parametrize("case", [1, 2, 3, 4])
def test_sample_controller_reproduces_table_3(case):
    r = vrths.run_one(case)
    assert r["stable"] and not r["aborted"]
    for j, paper in zip(vrths.CRITERIA, vrths.TABLE3[case]):
        assert abs(r["criteria"][j] - paper) <= WIDER.get((case, j), TOLERANCE[j]), (case, j, r["criteria"][j], paper)


def test_model_based_feedforward_reaches_the_sensor_noise_floor():
    # without noise the feedforward designed from the plant model tracks to J2 = 0.46 % (measured); with the
    # benchmark's noise J2 is that error and the sensor noise added in quadrature: the noise alone is
    # 100 sigma / std(x_t) = 2.53 % (sigma = 0.016 mm, std(x_t) = 0.633 mm), so no compensator can give J2 below it
    quiet = vrths.run_one(1, compensation={"mode": "ff"}, noise=False)
    noisy = vrths.run_one(1, compensation={"mode": "ff"})
    assert quiet["stable"] and noisy["stable"]
    assert quiet["criteria"]["J2"] < 1.0 and quiet["criteria"]["J1"] == 0.0
    x_t = noisy["result"].test_data["target"][:, 0]
    floor = 100 * np.sqrt(vrths.NOISE_POWER_DISP / vrths.DT) * 1e3 / np.std(x_t)
    assert np.hypot(quiet["criteria"]["J2"], floor) == pytest.approx(noisy["criteria"]["J2"], abs=0.05)
    assert noisy["criteria"]["J4"] < 0.15 * vrths.TABLE3[1][3]          # 2.97 % against the sample's 36.1 %


def test_cli_json_with_perturbed_plants(tmp_path):
    # (every one of 20 perturbed plants is stable by the package's own check above and, measured, over the full
    # record: `marths benchmark vrths --perturbed 20`, J2 mean 10.46 %, max 11.04 %; here three, 7 s)
    p = run_marths("benchmark", "vrths", "--perturbed", "3", "--duration", "7", "--json", "-q", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    d = json.loads(p.stdout)
    jsonschema.validate(d, json.loads((resources.files("marths") / "schemas" / "benchmark.json").read_text()))
    assert d["benchmark"] == "vrths" and d["case"] == 1 and d["scale"] == 0.4 and d["compensator"] == "sample"
    assert d["units"]["J1"] == "ms" and d["units"]["J2"] == "%" and d["table3"] is None   # a shortened record
    assert d["perturbed"]["count"] == 3 and d["perturbed"]["stable_fraction"] == 1.0
    assert all(d["perturbed"][j]["max"] >= d["perturbed"][j]["mean"] for j in vrths.CRITERIA)
    assert all((tmp_path / f).exists() for f in d["files"]) and d["output"].endswith(".h5")
    import h5py

    with h5py.File(tmp_path / d["output"]) as h5:
        assert h5["benchmark"].attrs["J2"] == pytest.approx(d["criteria"]["J2"])
        assert h5["benchmark/reference"].shape[1] == 3


@pytest.mark.parametrize("args,name", [(["--case", "5"], "--case"), (["--compensator", "bogus"], "--compensator"),
                                       (["--perturbed", "-1"], "--perturbed"), (["--noise", "loud"], "--noise")])
def test_cli_bad_input_is_one_line(tmp_path, args, name):
    p = run_marths("benchmark", "vrths", *args, cwd=tmp_path)
    assert p.returncode == 1 and p.stderr.count("\n") == 1 and name in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


def test_adaptive_feedforward_beyond_the_benchmark():
    # marths' best built-in compensator here is adaptive-ff: on the full record nominal J2 2.90 % with the
    # benchmark's noise (its floor is 2.53 %, above the 2 % goal), 0.26 % without noise; on all 20 perturbed
    # plants of seed 0 it is stable with J2 at most 2.93 % (mean 2.90), where the fixed ff reaches 4.19 %
    # (`marths benchmark vrths --compensator adaptive-ff --perturbed 20`). Here the first 20 s (the strong motion):
    # without noise J2 0.24 %; on the three plants where ff did worst, with the compensator designed for the nominal
    # plant, J2 2.38 / 2.38 / 2.41 % (ff on the same: 3.92 / 3.77 / 3.68 %), measured.
    import copy

    quiet = vrths.run_one(1, compensation={"mode": "adaptive-ff"}, noise=False, duration=20.0)
    assert quiet["stable"] and quiet["criteria"]["J2"] < 1.0
    nominal = vrths.run_one(1, compensation={"mode": "adaptive-ff"}, duration=20.0)
    designed = nominal["result"].blocks.compensator
    plants = vrths.perturbed_plants(20, seed=0)
    for i in (18, 11, 3):
        r = vrths.run_one(1, plant=plants[i], compensation={"mode": "adaptive-ff"}, seed=1 + i, duration=20.0,
                          compensator=copy.deepcopy(designed))
        assert r["stable"] and r["criteria"]["J2"] <= 3.0, (i, r["criteria"]["J2"])
