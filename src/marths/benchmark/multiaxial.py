"""The multi-axial RTHS benchmark (maRTHS; Condori Uribe et al. 2023), built from marths' own blocks.

J. Condori Uribe, M. Salmeron, E. Patiño, C. Silva, H. Montoya, M. Najarian, S. J. Dyke, A. Maghareh, A. Montoya,
"Experimental benchmark control problem for multi-axial real-time hybrid simulation", Frontiers in Built Environment
(2023); companion code read from FermandoisLab/maRTHS-bmk-RoDeAC @ eb0f21b (``main_vmaRTHS.m``, ``S1``-``S5``, the
Simulink diagram read as XML). Every parameter and its source: ``marths/data/benchmarks/marths_bmk/README.md`` (cited
below as "README §n") and ``parameters.json`` beside it. The benchmark publishes no J values.

Two actuators joined by a stiff coupler impose a translation x and a rotation theta on joint 7 of a 3-story, 3-bay
steel frame; the first-story first bay is the physical specimen, the rest a 29-equation numerical model. The test is
an ordinary marths configuration (:func:`config`, run by :func:`marths.procedures.hybrid_test.run`):

* setup ``coupler2`` with its default geometry, the benchmark's (README §4): attachments (266.7, -+127) mm,
  horizontal actuators, exact kinematics both ways; its default stroke range +-50 mm (the benchmark limits nothing;
  its +-3.8 V command range is about +-30 mm) only stops a run that diverges;
* plant ``lti``: the identified 2x2 control plant, actuator commands -> measured strokes in mm (README §5: zeros and
  poles in Hz, the gains of the factors in rad/s, 8 states) with the specimen inside it, as identified on the rig;
* the specimen force (README §3, "Feedback Force Computation"): the 5-DOF one-bay frame with its slave rotations
  condensed, f = K q + C q' at the interface (x, theta1), in actuator space through the coupler's Jacobian at home,
  K_q = J^-T K_u J^-1, as the plant's ``specimen_stiffness`` and ``specimen_damping``: the plant's load cells read it
  from its state and the setup turns them into (f_x, m_z) = J(y)^T tau;
* ``[daq]``: the displacement noise of README §6, power 1.5e-7 mm^2 s at 1/1024 s (sigma 0.012394 mm), **one sequence
  on both channels** as the benchmark's two noise blocks share their seed, as a noise file (``sensor_noise_file``);
  the benchmark computes its force from the noisy strokes, so the same noise reaches the load cells through the
  specimen model (``load_cell_noise_file``: tau_n = J^-T (K_u n_u + C_u n_u'), n_u the noise in (x, theta), n_u' its
  backward difference). No quantization (the benchmark defines 2^-18 but does not use it). ``noise="independent"``
  draws one sequence per channel instead, ``noise=False`` none;
* ``[structure]``: model ``matrices``, the benchmark's numerical substructure (README §2: the reference minus the
  ideal bay, ``numerical_{M,K,C}.csv``, all 29 equations) in marths units (mm, kN, s, rad), ``iota`` = 1 on equations
  13, 26, 27 (README §1), ``interface_dofs = [26, 20]`` (equations 27 and 21, 0-based) driving ``["x", "theta"]``,
  integrator ``newmark`` (beta = 1/4, gamma = 1/2: the benchmark's constant average acceleration);
* records: the benchmark's El Centro, Kobe, Morgan Hill (built in as ``elcentro_1940_ns_chopra``,
  ``kobe_1995_benchmark``, ``morganhill_1984_benchmark``) x 0.4 by default, ``[loop] dt = 1/1024``: the benchmark's
  sample count (El Centro: 42169 samples, t = 0 ... 41.168 s).

Compensator: the benchmark's sample controller (model based with a Kalman filter, README §8) is not public, and the
repository's RoDeAC is not a marths block. The default is marths' ``ff``, the model-based inverse feedforward designed
from the LTI plant through the coupler's Jacobian (``docs/lti.md``), fitted over 0.1-30 Hz (:data:`FF_BAND_HZ`; also
given to ``ff`` and ``ff+fb`` sections without ``ff_band_hz``). With marths' default 0.1-20 Hz the loop is unstable for
3 of 10 perturbed plants (a high-frequency oscillation through the fast rotation path of the massless equation 21,
the fitted cubic inverse growing above its band), with 0.1-22 Hz for 2 of 40 and with 0.1-10 Hz on the nominal plant
itself; 0.1-30 Hz kept 40 perturbed plants (seed 0) and 30 (seed 7) stable. Any ``[compensation]`` section replaces it
(``{"mode": "none"}``: u = the target strokes, the benchmark's "no compensation"; ``"ff+fb"``; ``"lti"``; a plug-in).

Departures from the benchmark's Simulink model, each the closest marths block. Sizes: El Centro x 0.4, compensation
none, no noise, against an independent numpy emulation of the benchmark's loop as README §7 describes it
(``tests/test_benchmark_marths.py``): the signals agree to 5-7e-4 of their std and every J to within 0.07 points.

1. **Massless equations.** 14 of the 29 equations (the rotations) carry no mass; marths' structural model needs a
   positive definite M, so they get :data:`MASSLESS_MASS` = 1e-9 kg m^2 (kN mm s^2/rad), 4e-9 of the smallest
   beta dt^2 K of those equations: the numerical substructure's Newmark response is the benchmark's (singular M) to
   2e-11.
2. **Sign of theta.** The benchmark's interface rotation is theta = -U(21) (SAP2000's Ry is clockwise positive); marths
   maps an interface DOF to a setup DOF with a plus sign, so equation 21 is flipped in the numerical model (its row and
   column of K and C; an exact change of variable). The state's equation 21 is then rNum; the floors' rotations
   (equations 22, 3) keep SAP2000's sign, as the benchmark logs them.
3. **Order of the loop.** The benchmark's Newmark step to t_k uses the force computed from the strokes measured at
   t_k; marths steps the substructure after the plant, with the force measured at the start of the step.
   ``force_predictor = true`` with the specimen's stiffness (``k_exp_matrix``) predicts it, f_k + K_u (u_k+1 - u_k),
   the benchmark's stiffness force to O(dt^2) with ideal tracking (without it the signals differ by 6e-3, with it by
   7e-4); the damping part and the noise come one sample later. (The stiffness matrix given is the numerical one plus
   the specimen's at the interface, which the partition takes off again.)
4. **The specimen's mass and joint 6.** The benchmark's force also has M5 q'' (8.454 kg, 0.890 kg m^2 at the interface)
   from two backward differences of the measured strokes, and a moment at equation 29 (joint 6, F(29) = -f3: no
   stiffness part after the condensation, only damping and inertia). An LTI plant's force can have a mass term only
   where the plant's relative degree is >= 3 (H11 and H21 have 2), and the force enters the model at the interface
   DOFs only: both are left out (in the emulation they move the signals by 2.4e-4 and 1.8e-5; 8.45 kg against the
   6778 kg of the numerical floor-1 equation). The specimen's velocity is the plant's exact one, not a backward
   difference of the measured stroke; the noise's force has no inertia term either.
5. **Kinematics.** marths' forward kinematics is exact (Gauss-Newton); the benchmark's formula uses s where asin(s)
   would be exact (README §4: ~2e-4 % NRMS on x).
6. **Reference structure.** :func:`reference_response` integrates the reference frame with ``scipy.signal.lsim``
   after the static condensation of its massless equations (exact for its Rayleigh damping); the benchmark runs it
   with its Newmark step, ``method="newmark"`` (equal to a singular-M Newmark of all 29 equations to 1e-11). The two
   differ by 2-3e-4 of the signals' std, which moves J8 by +0.02 and J7, J9, J10 by <= 0.02 points.
7. **Noise sequence.** numpy's generator seeded with ``seed``, not Simulink's: the peaks (J3, J6, J9, J10) move with
   the draw, as they do between the benchmark's own runs.
8. **Perturbed plants** (:func:`perturbed_plants`) are drawn with numpy's generator; the benchmark uses
   rng('shuffle'), not reproducible. Each entry's gain is rescaled to keep the nominal DC gain (README §5).

Criteria J1-J10 (README §9, ``S5_Evaluation.m``): :func:`criteria`, one value per channel in the benchmark's order
(:data:`CHANNELS`: actuators 1, 2; x, theta; x2, theta2, x3, theta3). J4 is computed with J1's expression, as the
benchmark's code does (its estimated strokes are the measured ones). J1 is MATLAB's ``finddelay`` (:func:`finddelay`).

Measured, El Centro x 0.4, nominal plant, seed 0, the full record (42169 steps, 2-4 s a run on the shared 2-core
machine, ~30 us a step), J per channel:

=========  ===========  ===========  ===========  ===========  ===========  ===========  =======================
comp.      J1 ms        J2 %         J3 %         J5 %         J7 %         J9 %         J8 % (x2, th2, x3, th3)
=========  ===========  ===========  ===========  ===========  ===========  ===========  =======================
none       40.04/23.44  53.02/32.51  52.88/32.82  39.43/11.79  36.00/10.70  37.10/13.14  6.31/6.67/6.32/6.52
ff         0.98/1.95    4.31/5.24    4.42/5.55    4.84/6.79    10.46/8.14   10.52/7.82   4.93/4.71/4.68/4.63
ff+fb      0.98/1.95    4.22/5.11    4.32/5.41    4.73/6.60    10.37/8.08   10.42/7.71   4.98/4.73/4.72/4.66
=========  ===========  ===========  ===========  ===========  ===========  ===========  =======================

(J6, J10 of ``none``: 39.47/14.00 and 5.02/5.36/5.03/5.19; of ``ff``: 5.21/6.91 and 3.92/3.79/3.50/3.72.) The noise
alone is 100 sigma / std(xa_t) = 2.56 / 1.30 % of the target strokes; without noise ``ff`` gives J2 = 3.48 / 5.08 %.
J7-J10 stay well above zero however good the tracking: the ideal bay the benchmark takes off the reference has 100
times steel's density (902.5 kg off the floor-1 equation; README §10.4), so the hybrid system is not the reference.
"""

from __future__ import annotations

import numpy as np

from .multiaxial_criteria import (  # noqa: F401 -- the benchmark's criteria, importable from here
    CHANNELS, CRITERIA, DESCRIPTIONS, REFERENCE_COLUMNS, REFERENCE_UNITS, UNITS, VOLT_CG, VOLT_GAIN_MM_PER_V,
    VOLT_LIMIT, VOLT_OFFSET_MM, command_voltages, criteria, finddelay, realizable, reference_response, signals,
    store_criteria)
from .multiaxial_model import (  # noqa: F401 -- the benchmark's model and parameters, importable from here
    DT, EQ_THETA, EQ_THETA_JOINT6, EQ_X, FF_BAND_HZ, FLOOR_EQS, FS_HZ, GROUND_EQS, INTERFACE_DOFS, M_TO_MM,
    MASSLESS_MASS, N_EQ, NOISE_POWER_MM2_S, RECORDS, SCALE, SIGMA, Plant, Specimen, actuator_space, condense, config,
    coupler_setup, dc_gains, default_compensation, frame_matrices, ground_influence, natural_frequencies,
    noise_sequences, noise_sigma_mm, numerical_substructure, parameters, perturbed_plants, plant_options,
    record_name, rotation_equations, specimen, to_marths)


# ------------------------------------------------------------------------------------------------ the procedure
def _stats(values) -> dict:
    v = np.asarray(values, float)
    out = {"mean": [], "max": []}
    for col in v.reshape(len(v), -1).T if v.size else []:
        c = col[np.isfinite(col)]
        out["mean"].append(float(c.mean()) if c.size else float("nan"))
        out["max"].append(float(c.max()) if c.size else float("nan"))
    return out



def run_one(record: str = "elcentro", scale: float = SCALE, compensation: dict | None = None, noise=True,
            seed: int = 0, duration: float | None = None, plant: Plant | None = None,
            output_dir: str = "marths_output", name: str | None = None, write: bool = False, figures: bool = True,
            overwrite: bool = False, progress=None, compensator=None, reference: str = "lsim") -> dict:
    """One benchmark run: the configuration's hybrid test, then the reference structure and J1-J10.

    ``compensator``: a compensator object to run instead of the one ``compensation`` designs (a design for the
    nominal plant, run on a perturbed one). ``reference``: the method of :func:`reference_response`. ``stable``: the
    run reached the end of the record (no interlock: the setup's stroke range +-50 mm stops a run that diverges)
    with finite signals. ``realizable``: the benchmark's voltage rule (README section 6). Returns ``{"criteria",
    "stable", "aborted", "abort_reason", "realizable", "peak_voltage", "output", "figures", "signals", "reference",
    "result"}``; ``signals`` are those of :func:`signals`, ``reference`` the reference structure's response
    (:data:`REFERENCE_COLUMNS`), ``result`` the :class:`marths.procedures.hybrid_test.RunResult`.
    """
    import tempfile

    from ..procedures.hybrid_test import run

    with tempfile.TemporaryDirectory(prefix="marths_bmk_noise_") as tmp:
        # a run that writes keeps its noise files beside its record (its configuration names them)
        cfg = config(record, scale, compensation, noise, seed, duration, plant, output_dir,
                     None if write else tmp)
        cfg["output"].update({"figures": bool(figures), "overwrite": bool(overwrite)})
        if name:
            cfg["output"]["name"] = name
        res = run(cfg, progress=progress, write=write, compensator=compensator)
    sig = signals(res.test_data, res.blocks.setup if res.blocks is not None else None)
    t = sig["t"]
    ref = reference_response(t, sig["ag"], reference)
    if len(t) > 1:
        crit = criteria(sig["xa_t"], sig["xa_m"], sig["est"], sig["num"], ref[:, :2], sig["floors_num"],
                        ref[:, 2:])
    else:
        crit = {j: [float("nan")] * len(CHANNELS[j]) for j in CRITERIA}
    finite = bool(np.all(np.isfinite(sig["xa_m"])) and np.all(np.isfinite(res.test_data["substructure_state"])))
    stable = (not res.aborted) and finite
    volts = np.max(np.abs(command_voltages(sig["u"])), axis=0).tolist() if len(t) else [0.0, 0.0]
    ok = realizable(sig["u"])
    figs = list(res.figures)
    if write and res.output is not None:
        store_criteria(res.output, crit, stable, ref, {"realizable": ok, "peak_voltage": np.asarray(volts)})
        if figures and len(t) > 1:
            from ..report.benchmark import plot_floors

            fl = np.column_stack([sig["num"][:, 0], sig["floors_num"][:, 0], sig["floors_num"][:, 2]])
            fr = np.column_stack([ref[:, 0], ref[:, 2], ref[:, 4]])
            figs.append(plot_floors(t, sig["num"][:, 0], sig["est"][:, 0], fl, fr,
                                    res.output.with_name(res.output.stem + "_floors.png"),
                                    f"maRTHS benchmark: {record_name(record)} x {scale:g}"))
    return {"criteria": crit, "stable": bool(stable), "aborted": bool(res.aborted), "abort_reason": res.abort_reason,
            "realizable": ok, "peak_voltage": volts, "output": res.output, "figures": figs, "signals": sig,
            "reference": ref, "result": res}


def run_benchmark(record: str = "elcentro", scale: float = SCALE, compensation: dict | None = None,
                  compensator: str | None = None, noise=True, seed: int = 0, perturbed: int = 0,
                  duration: float | None = None, output_dir: str = "marths_output", name: str | None = None,
                  write: bool = True, figures: bool = True, overwrite: bool = False, progress=None,
                  plant_progress=None, reference: str = "lsim") -> dict:
    """``marths benchmark marths``: the nominal plant, then ``perturbed`` plants drawn with ``seed``.

    Returns the JSON-ready object of the command: ``benchmark`` ("marths"), ``compensator`` (the label given, default
    the compensation's mode),
    ``record``, ``scale``, ``criteria`` (J1-J10, a list per criterion in the order of ``channels``), ``channels``,
    ``units``, ``stable``, ``aborted``, ``abort_reason``, ``realizable`` and ``peak_voltage`` (README section 6),
    ``output``, ``figures``; with ``perturbed`` > 0 also ``perturbed`` = per criterion ``{"mean": [...], "max":
    [...]}`` over the perturbed plants only (the benchmark prints that mean), taken over the stable runs (an aborted
    run's criteria describe a part of the record; NaN when none is stable), with ``stable_fraction``,
    ``realizable_fraction``, ``count`` and ``plants`` (each plant's roots, gains, verdicts and criteria). The
    perturbed runs use the compensator designed for the nominal plant, noise seeds ``seed + 1`` ... 
    ``progress(k, n)`` follows the nominal run's samples, ``plant_progress(i, n)`` the perturbed plants.
    """
    nominal = run_one(record, scale, compensation, noise, seed, duration, None, output_dir, name, write, figures,
                      overwrite, progress, reference=reference)
    label = compensator or (compensation or default_compensation()).get("mode", "ff")
    out = {"benchmark": "marths", "compensator": label, "record": record_name(record), "scale": scale,
           "criteria": nominal["criteria"], "channels": {j: list(CHANNELS[j]) for j in CRITERIA},
           "units": dict(UNITS), "stable": nominal["stable"], "aborted": nominal["aborted"],
           "abort_reason": nominal["abort_reason"] or None, "realizable": nominal["realizable"],
           "peak_voltage": nominal["peak_voltage"], "output": nominal["output"], "figures": nominal["figures"]}
    if perturbed > 0:
        import copy

        plants = perturbed_plants(perturbed, seed)
        designed = nominal["result"].blocks.compensator
        runs = []
        for i, p in enumerate(plants):
            r = run_one(record, scale, compensation, noise, seed + 1 + i, duration, p, output_dir, write=False,
                        compensator=copy.deepcopy(designed), reference=reference)
            runs.append(r)
            if plant_progress is not None:
                plant_progress(i + 1, perturbed)
        ok = [r for r in runs if r["stable"]]
        stats = {j: _stats([r["criteria"][j] for r in ok]) if ok else
                 {"mean": [float("nan")] * len(CHANNELS[j]), "max": [float("nan")] * len(CHANNELS[j])}
                 for j in CRITERIA}
        out["perturbed"] = {**stats, "stable_fraction": len(ok) / len(runs),
                            "realizable_fraction": sum(r["realizable"] for r in runs) / len(runs),
                            "count": len(runs),
                            "plants": [{**p.describe(), "stable": r["stable"], "realizable": r["realizable"],
                                        **{j: r["criteria"][j] for j in CRITERIA}} for p, r in zip(plants, runs)]}
    return out
