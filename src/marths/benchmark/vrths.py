"""The virtual RTHS benchmark (Silva, Gomez, Maghareh, Dyke, Spencer 2020), built from marths' own blocks.

C. E. Silva, D. Gomez, A. Maghareh, S. J. Dyke, B. F. Spencer Jr., "Benchmark control problem for real-time hybrid
simulation", Mechanical Systems and Signal Processing 135 (2020) 106381; companion package MECHS-RCN/BENCHMARKS
("RTHS code RT V23"), read here from its redistribution lihongweiseu/RTHS_benchmark_SMC (``F1_input_file.m``,
``F2_controller_PI.m``, ``F3_simulation_PI.m``, ``F4_evaluation_PI.m``, the Simulink diagrams read as XML, the
``Building cases/Case_N.mat`` matrices in ``marths/data/benchmarks/vrths/cases.json``). The parameters are listed,
with their sources, in ``marths/data/benchmarks/README.md`` section 1.

The test is an ordinary marths configuration (:func:`config`): one actuator in actuator space (setup ``actuators``),
the control plant G_P as an LTI plant with the specimen inside (``plant.lti``; the measured force is the actuator's,
m_e x'' + c_e x' + k_e x, exact from the plant's state), the package's DAQ (quantization 2^-18 m, sensor and load-cell
noise of its powers at 1/4096 s, the one-sample force delay) as the DAQ model, the reference 3-story frame minus the
specimen (k_e, c_e, m_e at floor 1) as the numerical substructure (``structure.model = "matrices"``, RK4 at 4096 Hz
as the package's ode4), and the sample controller as an LTI compensator (PI K_p = 2, K_i = 95 on the error between
the phase-lead-compensated target and the measurement, both by Tustin). Any compensator of marths or of a plug-in
replaces the sample one through ``[compensation]``. Units inside the loop are marths' mm, kN, s; the criteria are
ratios (J2-J9 in %) and a delay (J1, ms).

Criteria (package ``F4_evaluation``): J1 the delay (ms) at the largest Pearson correlation of the measured and the
target displacement over lags of 0-49 samples; J2 = std(x_m - x_t) / std(x_t); J3 = max|x_m - x_t| / max|x_t|;
J4, J5 the normalized RMS and peak error of floor 1 (measured against the reference structure's response,
``scipy.signal.lsim`` of the whole frame, as the package's ``lsim``); J6, J7 the normalized RMS error of floors 2, 3
and J8, J9 their peak error (the numerical substructure against the reference); all in %.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib.resources import files

import numpy as np

from ..errors import ConfigError

FS_HZ = 4096.0
DT = 1.0 / FS_HZ
SCALE = 0.4                      # eq_intensity of main_PI.m: Table 3 is El Centro at 0.4
FORCE_LIMIT_N = 8900.0           # the actuator's capacity: the package aborts (and saturates) at |F| >= 8900 N
M_TO_MM = 1.0e3
SI_TO_KN_MM = 1.0e-6             # N/m -> kN/mm, kg -> kN s^2/mm, N s/m -> kN s/mm

# The control plant (F1_input_file.m): input gain, servo-valve a1 b0 / (s^2 + b1 s + b2), actuator 1 / (s + a3)
# with velocity feedback a2 s, specimen 1 / (m_e s^2 + c_e s + k_e), c_e = 2 zeta_e sqrt(m_e k_e).
NOMINAL = {"gain": 1.0261, "a1_b0": 2.1283e13, "a2": 4.2297e6, "b1": 425.0, "b2": 9.9976e4, "a3": 3.3,
           "m_e": 29.13, "k_e": 1190e3, "zeta_e": 0.0097}
SIGMA = {"b1": 3.3, "b2": 3.3e3, "a3": 1.3, "k_e": 50e3}   # the uncertain parameters: Gaussian about the nominal

# The DAQ (F1_input_file.m, the Simulink CONTROLLER model): 18-bit converters saturating at +-3.8 on signals in m;
# band-limited white noise of power 6.25e-14 m^2 s and 1.16e-3 N^2 s at the sample time 1/4096 s.
QUANTUM_M = 2.0 ** -18
NOISE_POWER_DISP = 6.25e-14
NOISE_POWER_FORCE = 1.16e-3

# The sample controller (Controllers/Controller_2018_6_11_15_20_29.mat, paper Section 4): PI and phase lead G_T.
SAMPLE_PI = {"num": [2.0, 95.0], "den": [1.0, 0.0]}
SAMPLE_LEAD = {"num": [50.8316, 8570.397], "den": [1.0, 8570.397]}

CRITERIA = ("J1", "J2", "J3", "J4", "J5", "J6", "J7", "J8", "J9")
UNITS = {"J1": "ms", **{j: "%" for j in CRITERIA[1:]}}
DESCRIPTIONS = {
    "J1": "tracking delay at the largest cross-correlation of measured and target displacement",
    "J2": "normalized RMS tracking error, std(x_m - x_t) / std(x_t)",
    "J3": "peak tracking error, max|x_m - x_t| / max|x_t|",
    "J4": "normalized RMS displacement error of floor 1 (measured vs reference structure)",
    "J5": "peak displacement error of floor 1 (measured vs reference structure)",
    "J6": "normalized RMS displacement error of floor 2 (numerical substructure vs reference)",
    "J7": "normalized RMS displacement error of floor 3 (numerical substructure vs reference)",
    "J8": "peak displacement error of floor 2 (numerical substructure vs reference)",
    "J9": "peak displacement error of floor 3 (numerical substructure vs reference)",
}

# Paper Table 3: nominal plant, sample controller, El Centro at 0.4 (shared/data/benchmarks/README.md section 1).
TABLE3 = {
    1: (4.6, 10.4, 11.5, 36.1, 19.0, 32.3, 32.4, 14.8, 14.8),
    2: (4.6, 9.8, 11.1, 33.1, 17.1, 30.5, 30.5, 15.3, 15.2),
    3: (4.6, 9.1, 10.2, 49.9, 36.7, 49.8, 49.8, 35.5, 35.6),
    4: (4.6, 10.5, 11.3, 72.6, 35.2, 68.5, 68.7, 33.4, 33.3),
}

RECORDS = {"elcentro": "elcentro_1940_ns_chopra", "kobe": "kobe_1995_benchmark",
           "morganhill": "morganhill_1984_benchmark"}


def case_matrices(case: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M kg, K N/m, C N s/m) of partitioning case 1-4 (the package's ``Building cases/Case_N.mat``)."""
    if case not in (1, 2, 3, 4):
        raise ConfigError(f"--case {case!r} is out of range: the vRTHS benchmark has cases 1, 2, 3, 4")
    data = json.loads((files("marths") / "data" / "benchmarks" / "vrths" / "cases.json").read_text())
    c = data["cases"][str(case)]
    return np.array(c["M_kg"], float), np.array(c["K_N_per_m"], float), np.array(c["C_N_s_per_m"], float)


@dataclass(frozen=True)
class Plant:
    """One control plant of the benchmark: the uncertain parameters (nominal or drawn) and what follows from them."""

    b1: float = NOMINAL["b1"]
    b2: float = NOMINAL["b2"]
    a3: float = NOMINAL["a3"]
    k_e: float = NOMINAL["k_e"]

    @property
    def m_e(self) -> float:
        return NOMINAL["m_e"]

    @property
    def c_e(self) -> float:
        """c_e = 2 zeta_e sqrt(m_e k_e), recomputed from each k_e as the package does (N s/m)."""
        return 2.0 * NOMINAL["zeta_e"] * float(np.sqrt(self.m_e * self.k_e))

    def transfer_function(self) -> tuple[list[float], list[float]]:
        """G_P = gain feedback(G_s feedback(G_a G_est, a2 s), 1) as (num, den), highest power first (m/m)."""
        a1b0, a2, gain = NOMINAL["a1_b0"], NOMINAL["a2"], NOMINAL["gain"]
        inner = np.polyadd(np.polymul([1.0, self.a3], [self.m_e, self.c_e, self.k_e]), [a2, 0.0])
        den = np.polyadd(np.polymul([1.0, self.b1, self.b2], inner), [a1b0])
        return [gain * a1b0], [float(v) for v in den]


def perturbed_plants(n: int, seed: int = 0) -> list[Plant]:
    """``n`` plants with b1, b2, a3 and k_e drawn from their Gaussians (numpy's generator seeded with ``seed``)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        d = {k: NOMINAL[k] + SIGMA[k] * rng.standard_normal() for k in ("k_e", "b1", "b2", "a3")}
        out.append(Plant(**d))
    return out


def sample_compensation() -> dict:
    """The ``[compensation]`` section of the sample controller (PI on the error, phase lead on the target)."""
    return {"mode": "lti", "lti": {"method": "tustin", "error": "pi", "prefilter": "lead",
                                   "systems": {"pi": dict(SAMPLE_PI), "lead": dict(SAMPLE_LEAD)}}}


def record_name(record: str) -> str:
    """The benchmark's record for ``elcentro``, ``kobe``, ``morganhill`` (else the name or file as given)."""
    return RECORDS.get(record.strip().lower(), record)


#: the benchmark's noise sources: the package's own sequence (Simulink's Random Number block, seed 0 for both noise
#: blocks), numpy draws of the same powers (``seed``), none; "default" is "simulink"
NOISE_SOURCES = ("simulink", "numpy", "none")


def noise_source(noise) -> str:
    """``noise`` as a source name: True and "default" are "simulink", False is "none"."""
    if noise is True or noise == "default":
        return "simulink"
    if noise is False:
        return "none"
    if noise not in NOISE_SOURCES:
        raise ConfigError(f"noise = {noise!r} is not allowed (one of {', '.join(NOISE_SOURCES)}, default)")
    return str(noise)


def config(case: int = 1, *, plant: Plant | None = None, record: str = "elcentro", scale: float = SCALE,
           compensation: dict | None = None, noise="simulink", seed: int = 0, duration: float | None = None,
           output_dir: str = "marths_output") -> dict:
    """The benchmark as a marths configuration (sections of keys, ready for :func:`marths.run`). ``noise``: the
    source of the sensors' and load cell's band-limited white noise (:data:`NOISE_SOURCES`; "simulink": the
    package's own sequence, sample k at step k, both blocks with ``seed``)."""
    plant = plant or Plant()
    source = noise_source(noise)
    noise = source != "none"
    M, K, C = case_matrices(case)
    num, den = plant.transfer_function()
    u = SI_TO_KN_MM
    q_mm = QUANTUM_M * M_TO_MM
    sd_x = float(np.sqrt(NOISE_POWER_DISP / DT)) * M_TO_MM if noise else 0.0      # 0.016 mm
    sd_f = float(np.sqrt(NOISE_POWER_FORCE / DT)) * 1e-3 if noise else 0.0       # 0.00218 kN
    comp = compensation if compensation is not None else sample_compensation()
    cfg = {
        "loop": {"dt": DT, "seed": int(seed)},
        "record": {"name": record_name(record), "scale": float(scale)},
        "setup": {"kind": "actuators", "actuators": {"names": ["A1"], "dofs": ["x"],
                                                     "stroke_mm": [[-3800.0, 3800.0]]}},   # the +-3.8 m converters
        "plant": {"model": "lti", "lti": {"num": num, "den": den, "specimen_stiffness": [plant.k_e * u],
                                          "specimen_damping": [plant.c_e * u], "specimen_mass": [plant.m_e * u]}},
        "daq": {"command_lsb": q_mm, "sensor_lsb": q_mm, "sensor_noise_std": sd_x, "load_cell_noise_std": sd_f,
                "load_cell_delay": 1, "noise_source": "simulink" if source == "simulink" else "numpy"},
        "structure": {"model": "matrices", "integrator": "rk4", "mass_matrix": (M * u).tolist(),
                      "stiffness_matrix": (K * u).tolist(), "damping_matrix": (C * u).tolist(),
                      "interface_dofs": [0], "k_exp_matrix": [[plant.k_e * u]],
                      "c_exp_matrix": [[plant.c_e * u]], "m_exp_matrix": [[plant.m_e * u]]},
        "interlocks": {"force_limit": FORCE_LIMIT_N * 1e-3},
        "compensation": comp,
        "output": {"dir": output_dir},
    }
    if duration is not None:
        cfg["record"]["duration"] = float(duration)
    return cfg


def reference_response(case: int, t: np.ndarray, ag: np.ndarray) -> np.ndarray:
    """Floor displacements of the whole reference frame (columns 1-3, the units of ``ag`` times s^2), by
    ``scipy.signal.lsim`` as the package's ``lsim(sys_r, EQ_input, t)``."""
    from scipy import signal

    M, K, C = case_matrices(case)
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    B = np.vstack([np.zeros((n, 1)), -np.ones((n, 1))])
    Cd = np.hstack([np.eye(n), np.zeros((n, n))])
    _, y, _ = signal.lsim((A, B, Cd, np.zeros((n, 1))), np.asarray(ag, float), np.asarray(t, float) - t[0])
    return np.asarray(y).reshape(len(t), n)


def _nrms(e, r) -> float:
    """100 std(e) / std(r); NaN where the reference does not move (a record cut before the motion starts)."""
    d = float(np.std(r))
    return 100.0 * float(np.std(e)) / d if d > 0 else float("nan")


def _peak(e, r) -> float:
    d = float(np.max(np.abs(r)))
    return 100.0 * float(np.max(np.abs(e))) / d if d > 0 else float("nan")


def delay_by_correlation(measured: np.ndarray, target: np.ndarray, dt: float, max_lag: int = 49) -> float:
    """The lag (s) in 0..max_lag samples at which the Pearson correlation of measured(k + lag) and target(k) is
    largest (the package's J1)."""
    n = len(target)
    if n < 3 or np.std(target) == 0 or np.std(measured) == 0:
        return float("nan")
    r = [np.corrcoef(measured[j:], target[:n - j])[0, 1] for j in range(min(max_lag, n - 3) + 1)]
    return float(np.nanargmax(r)) * dt


def criteria(t, x_t, x_m, floors, ref, dt: float = DT) -> dict:
    """J1-J9 of the package: target x_t and measured x_m of floor 1, the numerical substructure's floor
    displacements ``floors`` (samples x 3) and the reference's ``ref`` (samples x 3), all in one length unit."""
    x_t, x_m = np.asarray(x_t, float), np.asarray(x_m, float)
    floors, ref = np.asarray(floors, float), np.asarray(ref, float)
    return {
        "J1": 1e3 * delay_by_correlation(x_m, x_t, dt),
        "J2": _nrms(x_m - x_t, x_t), "J3": _peak(x_m - x_t, x_t),
        "J4": _nrms(x_m - ref[:, 0], ref[:, 0]), "J5": _peak(x_m - ref[:, 0], ref[:, 0]),
        "J6": _nrms(floors[:, 1] - ref[:, 1], ref[:, 1]), "J7": _nrms(floors[:, 2] - ref[:, 2], ref[:, 2]),
        "J8": _peak(floors[:, 1] - ref[:, 1], ref[:, 1]), "J9": _peak(floors[:, 2] - ref[:, 2], ref[:, 2]),
    }


def closed_loop_stable(plant: Plant, compensation: dict | None = None) -> bool | None:
    """The package's check (F2_controller): the continuous loop feedback(G_C G_P, 1) of the sample PI has all its
    poles in the left half plane. None for another compensator (its stability shows in the run)."""
    if compensation is not None and compensation != sample_compensation():
        return None
    import control

    num, den = plant.transfer_function()
    loop = control.feedback(control.tf(SAMPLE_PI["num"], SAMPLE_PI["den"]) * control.tf(num, den), 1)
    return bool(np.all(np.real(control.poles(loop)) < 0))


def _stats(values: list[float]) -> dict:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    return {"mean": float(v.mean()) if v.size else float("nan"), "max": float(v.max()) if v.size else float("nan")}


def run_one(case: int = 1, *, plant: Plant | None = None, record: str = "elcentro", scale: float = SCALE,
            compensation: dict | None = None, noise="simulink", seed: int = 0, duration: float | None = None,
            output_dir: str = "marths_output", name: str | None = None, write: bool = False, figures: bool = True,
            overwrite: bool = False, progress=None, compensator=None) -> dict:
    """One benchmark run: the configuration's hybrid test, then the reference and J1-J9.

    ``compensator``: a compensator object to run instead of the one ``compensation`` designs (a design for the
    nominal plant, run on a perturbed one). Returns ``{"criteria", "stable", "aborted", "abort_reason", "output",
    "figures", "result"}``; ``result`` is the :class:`marths.procedures.hybrid_test.RunResult` of the run.
    """
    from ..procedures.hybrid_test import run

    plant = plant or Plant()
    cfg = config(case, plant=plant, record=record, scale=scale, compensation=compensation, noise=noise, seed=seed,
                 duration=duration, output_dir=output_dir)
    cfg["output"].update({"figures": bool(figures), "overwrite": bool(overwrite)})
    if name:
        cfg["output"]["name"] = name
    res = run(cfg, progress=progress, write=write, compensator=compensator)
    data = res.test_data
    t = data["time"]
    ref = reference_response(case, t, data["ground_accel"][:, 0])
    crit = criteria(t, data["target"][:, 0], data["measured"][:, 0], data["substructure_state"][:, :3], ref)
    finite = bool(np.all(np.isfinite(data["measured"])) and np.all(np.isfinite(data["substructure_state"])))
    check = closed_loop_stable(plant, compensation)
    stable = (not res.aborted) and finite and check is not False
    figs = list(res.figures)
    if write and res.output is not None:
        store_criteria(res.output, "vrths", case, crit, bool(stable), ref)
    if write and figures and res.output is not None and len(t) > 1:
        from ..report.benchmark import plot_floors

        figs.append(plot_floors(t, data["target"][:, 0], data["measured"][:, 0], data["substructure_state"][:, :3],
                                ref, res.output.with_name(res.output.stem + "_floors.png"),
                                f"vRTHS benchmark, case {case}: {record_name(record)} x {scale:g}"))
    return {"criteria": crit, "stable": bool(stable), "aborted": bool(res.aborted), "abort_reason": res.abort_reason,
            "closed_loop_check": check, "output": res.output, "figures": figs, "result": res}


def run_benchmark(case: int = 1, *, record: str = "elcentro", scale: float = SCALE, compensation: dict | None = None,
                  compensator: str = "sample", noise="simulink", seed: int = 0, perturbed: int = 0,
                  duration: float | None = None, output_dir: str = "marths_output", name: str | None = None,
                  write: bool = True, figures: bool = True, overwrite: bool = False, progress=None,
                  plant_progress=None) -> dict:
    """``marths benchmark vrths``: the nominal plant, then ``perturbed`` plants drawn with ``seed``.

    Returns the JSON object of the command (docs/benchmarks.md): ``benchmark``, ``case``, ``compensator``,
    ``record``, ``scale``, ``criteria`` (J1-J9), ``units``, ``stable``, ``aborted``, ``table3`` (the paper's
    figures for the default scenario, else null), and with ``perturbed`` > 0 ``perturbed`` = per criterion
    ``{"mean", "max"}`` over the perturbed plants plus ``stable_fraction``, ``count`` and ``plants``. The
    compensator of the perturbed runs is the one designed for the nominal plant (a model-based design does not see
    the perturbed plant).
    ``progress(k, n)`` follows the nominal run's samples, ``plant_progress(i, n)`` the perturbed plants.
    """
    nominal = run_one(case, record=record, scale=scale, compensation=compensation, noise=noise, seed=seed,
                      duration=duration, output_dir=output_dir, name=name, write=write, figures=figures,
                      overwrite=overwrite, progress=progress)
    default_scenario = (record_name(record) == RECORDS["elcentro"] and abs(scale - SCALE) < 1e-12
                        and duration is None and compensator == "sample")
    out = {"benchmark": "vrths", "case": case, "compensator": compensator, "record": record_name(record),
           "scale": scale, "criteria": nominal["criteria"], "units": dict(UNITS), "stable": nominal["stable"],
           "aborted": nominal["aborted"], "abort_reason": nominal["abort_reason"] or None,
           "table3": dict(zip(CRITERIA, TABLE3[case])) if default_scenario else None,
           "output": nominal["output"], "figures": nominal["figures"]}
    if perturbed > 0:
        import copy

        plants = perturbed_plants(perturbed, seed)
        designed = nominal["result"].blocks.compensator     # designed for the nominal plant, as a lab would
        runs = []
        for i, p in enumerate(plants):
            # the package runs every plant on the same noise (its blocks' seed); numpy draws one per plant
            noise_seed = seed if noise_source(noise) == "simulink" else seed + 1 + i
            r = run_one(case, plant=p, record=record, scale=scale, compensation=compensation, noise=noise,
                        seed=noise_seed, duration=duration, write=False, compensator=copy.deepcopy(designed))
            runs.append(r)
            if plant_progress is not None:
                plant_progress(i + 1, perturbed)
        stats = {j: _stats([r["criteria"][j] for r in runs]) for j in CRITERIA}
        out["perturbed"] = {**stats, "stable_fraction": sum(r["stable"] for r in runs) / len(runs),
                            "count": len(runs),
                            "plants": [{"b1": p.b1, "b2": p.b2, "a3": p.a3, "k_e": p.k_e, "stable": r["stable"],
                                        **{j: r["criteria"][j] for j in CRITERIA}} for p, r in zip(plants, runs)]}
    return out


def store_criteria(path, benchmark: str, case: int, crit: dict, stable: bool, ref=None) -> None:
    """Add the benchmark's criteria (and the reference response) to a run record: group ``benchmark``, attributes
    ``name``, ``case``, ``stable``, ``J1``... with ``units`` (JSON), dataset ``reference`` (samples x floors)."""
    import h5py

    with h5py.File(path, "a") as h5:
        if "benchmark" in h5:
            del h5["benchmark"]
        g = h5.create_group("benchmark")
        g.attrs["name"] = benchmark
        g.attrs["case"] = int(case)
        g.attrs["stable"] = bool(stable)
        g.attrs["units"] = json.dumps(UNITS)
        for k, v in crit.items():
            g.attrs[k] = float(v)
        if ref is not None:
            g.create_dataset("reference", data=np.asarray(ref, float))
