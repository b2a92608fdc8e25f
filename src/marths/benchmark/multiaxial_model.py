"""The multi-axial RTHS benchmark's model and parameters (:mod:`marths.benchmark.multiaxial`, whose docstring gives
the sources and the departures): the reference frame and the numerical substructure (README sections 1, 2), the
specimen (section 3), the coupler (section 4), the control plant and its uncertainty (section 5), the displacement
noise (section 6), and the benchmark as a marths configuration (:func:`config`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import files
from pathlib import Path

import numpy as np

from ..errors import ConfigError

FS_HZ = 1024.0
DT = 1.0 / FS_HZ
SCALE = 0.4                       # EQ_intensity of main_vmaRTHS.m
M_TO_MM = 1.0e3

# equations of the reference frame (1-based, README section 1)
EQ_X, EQ_THETA, EQ_THETA_JOINT6 = 27, 21, 29
GROUND_EQS = (13, 26, 27)
FLOOR_EQS = (26, 22, 13, 3)       # floor-2 x, joint-12 rotation, floor-3 x, joint-16 rotation
INTERFACE_DOFS = [EQ_X - 1, EQ_THETA - 1]   # 0-based, as [structure] interface_dofs
N_EQ = 29

#: mass given to the massless equations (kg m^2 = kN mm s^2 per rad), departure 1 of the module docstring
MASSLESS_MASS = 1.0e-9
#: displacement noise of the benchmark (S1_Input_Data.m): Band-Limited White Noise power, mm^2 s, at sample time dt
NOISE_POWER_MM2_S = 1.5e-7
FF_BAND_HZ = [0.1, 30.0]          # the default ff fit band (module docstring: why not marths' 0.1-20 Hz)

RECORDS = {"elcentro": "elcentro_1940_ns_chopra", "kobe": "kobe_1995_benchmark",
           "morganhill": "morganhill_1984_benchmark", "morgan": "morganhill_1984_benchmark"}


def record_name(record: str) -> str:
    """The benchmark's record for ``elcentro``, ``kobe``, ``morganhill`` (else the name or file as given)."""
    return RECORDS.get(record.strip().lower(), record)


# --------------------------------------------------------------------------------------------------------- data
def _data():
    return files("marths") / "data" / "benchmarks" / "marths_bmk"


@lru_cache(maxsize=1)
def parameters() -> dict:
    """``parameters.json`` of the benchmark's data (every scalar parameter with its source)."""
    return json.loads((_data() / "parameters.json").read_text())


@lru_cache(maxsize=None)
def _csv(name: str) -> np.ndarray:
    from io import StringIO

    return np.loadtxt(StringIO((_data() / name).read_text()), delimiter=",", comments="#")


def frame_matrices(which: str = "numerical") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M kg, K, C) of the ``"numerical"`` substructure (README section 2) or the ``"reference"`` frame (section 1),
    29 x 29 in SI (N, m, rad), the benchmark's equation order (0-based index = equation - 1)."""
    if which not in ("numerical", "reference"):
        raise ConfigError(f"frame_matrices: '{which}' is not 'numerical' or 'reference'")
    return tuple(_csv(f"{which}_{x}.csv").copy() for x in "MKC")


def ground_influence() -> np.ndarray:
    """l (29,): 1 on the floor lateral equations 13, 26, 27 (README section 1), the load is -M l a_g."""
    l = np.zeros(N_EQ)
    l[[e - 1 for e in GROUND_EQS]] = 1.0
    return l


def condense(M: np.ndarray, K: np.ndarray, C: np.ndarray | None = None):
    """Static condensation of the massless equations (zero diagonal of the lumped M): u = T u_m with
    T = [I; -K_ss^-1 K_sm] on the massive equations ``keep``. Returns (M_m, K_m, C_m or None, T, keep);
    C_m = T^T C T (exact for Rayleigh damping, see :func:`reference_response`)."""
    M, K = np.asarray(M, float), np.asarray(K, float)
    keep = np.flatnonzero(np.diag(M) > 0)
    drop = np.flatnonzero(~(np.diag(M) > 0))
    n = M.shape[0]
    T = np.zeros((n, keep.size))
    T[keep, np.arange(keep.size)] = 1.0
    if drop.size:
        T[drop] = -np.linalg.solve(K[np.ix_(drop, drop)], K[np.ix_(drop, keep)])
    Mm, Km = T.T @ M @ T, T.T @ K @ T
    Cm = None if C is None else T.T @ np.asarray(C, float) @ T
    return 0.5 * (Mm + Mm.T), 0.5 * (Km + Km.T), None if Cm is None else 0.5 * (Cm + Cm.T), T, keep


def natural_frequencies(which: str = "reference", count: int | None = 6) -> np.ndarray:
    """Natural frequencies (Hz) of the frame after the static condensation of its massless equations
    (README: reference 2.2913, 12.7480, 26.2803, 26.5352, 29.9124, 50.1198 Hz; numerical 2.2257 Hz first)."""
    from scipy import linalg

    M, K, _ = frame_matrices(which)
    Mm, Km, _, _, _ = condense(M, K)
    f = np.sqrt(linalg.eigh(Km, Mm, eigvals_only=True)) / (2.0 * np.pi)
    return f if count is None else f[:count]


# ---------------------------------------------------------------------------------------------------- specimen
@dataclass(frozen=True)
class Specimen:
    """The benchmark's specimen model (README section 3), SI; q = [X, th1, th2, th3, th4], rotations counter-clockwise.

    ``K5``, ``C5``, ``M5`` (5 x 5) and the slave map ``S`` ([th2, th3, th4] = S [X, th1]); the interface matrices
    ``K``, ``C``, ``M`` (2 x 2, rows f1, f2 on (x, th1)) are K5[:2] [I; S] etc.: the force the benchmark feeds back
    at equations 27 (f1) and 21 (-f2), as functions of (x, th1) and their derivatives."""

    K5: np.ndarray
    C5: np.ndarray
    M5: np.ndarray
    S: np.ndarray

    def _rows(self, A5: np.ndarray) -> np.ndarray:
        return A5[:2, :2] + A5[:2, 2:] @ self.S

    @property
    def K(self) -> np.ndarray:
        return self._rows(self.K5)

    @property
    def C(self) -> np.ndarray:
        return self._rows(self.C5)

    @property
    def M(self) -> np.ndarray:
        return self._rows(self.M5)


def specimen() -> Specimen:
    """The specimen of ``parameters.json`` (``specimen_feedback_model.derived``: K5, C5, M5, S from
    ``physicalFrame_feedbackForce.m``)."""
    d = parameters()["specimen_feedback_model"]["derived"]
    return Specimen(np.array(d["K5"], float), np.array(d["C5"], float), np.diag(np.array(d["M5_diag"], float)),
                    np.array(d["slave_map_S"], float))


#: SI -> marths units on (x, theta): lengths m -> mm, forces N -> kN, moments N m -> kN mm
_D = np.diag([1.0e-3, 1.0])


def to_marths(A: np.ndarray, rotation=None) -> np.ndarray:
    """A matrix of (x, theta) or frame equations in SI (N/m, N, N m/rad; kg, kg m^2) in marths units (kN/mm, kN/rad,
    kN mm/rad; kN s^2/mm, kN mm s^2): D A D with D = 1e-3 on translations, 1 on rotations. ``rotation``: a boolean
    mask of the rotational equations (default: a 2 x 2 (x, theta) matrix)."""
    A = np.asarray(A, float)
    if rotation is None:
        d = np.diag(_D)
    else:
        d = np.where(np.asarray(rotation, bool), 1.0, 1.0e-3)
    return A * d[:, None] * d[None, :]


def rotation_equations() -> np.ndarray:
    """Boolean mask (29,) of the rotational equations (``reference_dofs.csv``: Ry; the massless ones)."""
    M, _, _ = frame_matrices("reference")
    return ~(np.diag(M) > 0)


def coupler_setup():
    """marths' ``coupler2`` setup with its default geometry, the benchmark's."""
    from ..setup.planar import PlanarSetup

    return PlanarSetup("coupler2")


def actuator_space(A_u: np.ndarray) -> np.ndarray:
    """A (x, theta) matrix in marths units brought to actuator space through the coupler's Jacobian at home:
    A_q = J^-T A_u J^-1 (tau = A_q q, f = J^T tau)."""
    J = coupler_setup().jacobian(np.zeros(2))
    Ji = np.linalg.inv(J)
    return Ji.T @ np.asarray(A_u, float) @ Ji


# ------------------------------------------------------------------------------------------------------- plant
_HZ = 2.0 * np.pi


@dataclass(frozen=True)
class Plant:
    """The control plant (README section 5), roots in Hz, gains of the factors with roots in rad/s:
    H_ij(s) = k_ij prod(s - 2 pi z) / [(s - 2 pi p_f)(s - 2 pi conj p_f)(s - 2 pi p_j1)(s - 2 pi p_j2)].

    ``z1``: the zeros of H11 and H21; ``p1``: the real poles of column 1; ``frame``: the frame pole (its conjugate is
    implied); ``z12``, ``z22``: the zeros of H12, H22; ``p2``: the real poles of column 2; ``gain`` [[k11, k12],
    [k21, k22]]."""

    z1: tuple = (-120.0, -90.0)
    p1: tuple = (-2.65, -40.0)
    frame: complex = complex(-50.0, 63.0)
    z12: float = -3.0
    z22: float = -5.0
    p2: tuple = (-3.5, -18.5)
    gain: tuple = ((2165.2, 4.5394e6), (349.95, 1.9238e7))

    def roots(self):
        """(zeros[i][j], poles[i][j]) in Hz (complex numbers)."""
        f = complex(self.frame)
        pf = [f, f.conjugate()]
        c1 = pf + [complex(p) for p in self.p1]
        c2 = pf + [complex(p) for p in self.p2]
        z1 = [complex(z) for z in self.z1]
        zeros = [[z1, [complex(self.z12)]], [z1, [complex(self.z22)]]]
        poles = [[c1, c2], [c1, c2]]
        return zeros, poles

    def lti_options(self) -> dict:
        """The plant's model as ``[plant.lti]`` keys (``roots_unit = "Hz"``)."""
        def enc(r: complex):
            return float(r.real) if r.imag == 0 else f"{r.real!r}{r.imag:+.17g}j"

        zeros, poles = self.roots()
        return {"roots_unit": "Hz", "zeros": [[[enc(r) for r in e] for e in row] for row in zeros],
                "poles": [[[enc(r) for r in e] for e in row] for row in poles],
                "gain": [[float(g) for g in row] for row in self.gain]}

    def frequency_response(self, f_hz) -> np.ndarray:
        """H(j 2 pi f) as (n_f, 2, 2)."""
        s = 1j * _HZ * np.atleast_1d(np.asarray(f_hz, float))
        zeros, poles = self.roots()
        H = np.zeros((s.size, 2, 2), complex)
        for i in range(2):
            for j in range(2):
                num = np.prod([s - _HZ * z for z in zeros[i][j]], axis=0)
                den = np.prod([s - _HZ * p for p in poles[i][j]], axis=0)
                H[:, i, j] = self.gain[i][j] * num / den
        return H

    def dc_gains(self) -> np.ndarray:
        """The 2 x 2 DC gain matrix [[H11, H12], [H21, H22]] (mm/mm)."""
        zeros, poles = self.roots()
        G = np.zeros((2, 2))
        for i in range(2):
            for j in range(2):
                num = np.prod([-_HZ * z for z in zeros[i][j]])
                den = np.prod([-_HZ * p for p in poles[i][j]])
                G[i, j] = (self.gain[i][j] * num / den).real
        return G

    def describe(self) -> dict:
        """JSON-ready roots (Hz) and gains."""
        return {"z1_hz": list(map(float, self.z1)), "p1_hz": list(map(float, self.p1)),
                "frame_hz": [float(complex(self.frame).real), float(complex(self.frame).imag)],
                "z12_hz": float(self.z12), "z22_hz": float(self.z22), "p2_hz": list(map(float, self.p2)),
                "gain": [[float(g) for g in row] for row in self.gain]}


#: README section 5 (fcn_build_uncert_plant.m): sigma of each root group
SIGMA = {"z1": 0.055, "p1": 0.06, "frame": 0.05, "z12": 0.03, "p2": 0.03, "z22": 0.03}


def perturbed_plants(n: int, seed: int = 0) -> list[Plant]:
    """``n`` plants of the benchmark's uncertainty (README section 5): each root r -> r (1 + sigma N(0, 1)), one
    normal per root in the order z11a, z11b, p1a, p1b, frame, z12, p2a, p2b, z22 (the frame pair scaled as a whole,
    H11 and H21 sharing their zeros), sigma 0.055 (H11/H21 zeros), 0.06 (their real poles), 0.05 (frame pair), 0.03
    (the column-2 zeros and poles); then each gain rescaled to keep the nominal DC gain. numpy's generator seeded
    with ``seed``."""
    if int(n) < 0:
        raise ConfigError(f"perturbed_plants: n = {n} must be >= 0")
    rng = np.random.default_rng(seed)
    nom = Plant()
    g0 = nom.dc_gains()
    out = []
    for _ in range(int(n)):
        e = rng.standard_normal(9)
        p = Plant(z1=(nom.z1[0] * (1 + SIGMA["z1"] * e[0]), nom.z1[1] * (1 + SIGMA["z1"] * e[1])),
                  p1=(nom.p1[0] * (1 + SIGMA["p1"] * e[2]), nom.p1[1] * (1 + SIGMA["p1"] * e[3])),
                  frame=complex(nom.frame) * (1 + SIGMA["frame"] * e[4]),
                  z12=nom.z12 * (1 + SIGMA["z12"] * e[5]),
                  p2=(nom.p2[0] * (1 + SIGMA["p2"] * e[6]), nom.p2[1] * (1 + SIGMA["p2"] * e[7])),
                  z22=nom.z22 * (1 + SIGMA["z22"] * e[8]), gain=nom.gain)
        g = p.dc_gains()
        k = tuple(tuple(float(nom.gain[i][j] * g0[i, j] / g[i, j]) for j in range(2)) for i in range(2))
        out.append(Plant(p.z1, p.p1, p.frame, p.z12, p.z22, p.p2, k))
    return out


def dc_gains(plant: Plant | None = None) -> np.ndarray:
    """The 2 x 2 DC gain matrix of the control plant (README: H11 0.8638, H12 0.1311, H21 0.1396, H22 0.9258)."""
    return (plant or Plant()).dc_gains()


# -------------------------------------------------------------------------------------------------------- noise
def noise_sigma_mm(dt: float = DT) -> float:
    """sigma of the benchmark's displacement noise, sqrt(power / dt) mm (0.012394 mm at 1024 Hz)."""
    return float(np.sqrt(NOISE_POWER_MM2_S / dt))


def noise_sequences(n: int, seed: int = 0, dt: float = DT) -> tuple[np.ndarray, np.ndarray]:
    """(stroke noise (n,) mm, the same on both channels; load-cell noise (n, 2) kN that the specimen model makes of
    it: tau_n = J^-T (K_u n_u + C_u n_u'), n_u = J^-1 [n, n] the noise in (x, theta), n_u' its backward difference,
    zero at the first sample as a Simulink Derivative block)."""
    rng = np.random.default_rng(seed)
    nz = rng.standard_normal(int(n)) * noise_sigma_mm(dt)
    sp = specimen()
    J = coupler_setup().jacobian(np.zeros(2))
    Ji = np.linalg.inv(J)
    nu = np.column_stack([nz, nz]) @ Ji.T                      # (x mm, theta rad)
    dnu = np.vstack([np.zeros((1, 2)), np.diff(nu, axis=0)]) / dt
    Fu = nu @ to_marths(sp.K).T + dnu @ to_marths(sp.C).T      # kN, kN mm
    tau = Fu @ Ji                                              # J^-T F, row-wise
    return nz, tau


def _noise_files(directory: Path, n: int, seed: int) -> tuple[str, str]:
    directory.mkdir(parents=True, exist_ok=True)
    a = directory / f"marths_bmk_stroke_noise_seed{seed}_n{n}.npy"
    b = directory / f"marths_bmk_force_noise_seed{seed}_n{n}.npy"
    if not (a.is_file() and b.is_file()):
        nz, tau = noise_sequences(n, seed)
        np.save(a, nz)
        np.save(b, tau)
    return str(a.resolve()), str(b.resolve())


def _samples(record: str, duration: float | None) -> int:
    from ..records import load_record

    gm = load_record(record_name(record))
    t_end = (gm.npts - 1) * gm.dt
    if duration is not None:
        t_end = min(t_end, float(duration))
    return int(math.floor(t_end / DT + 1e-9)) + 1


# ------------------------------------------------------------------------------------------------------- config
def numerical_substructure() -> dict:
    """The numerical substructure in marths units, as ``[structure]`` arrays: ``M`` (massless equations given
    MASSLESS_MASS), ``K``, ``C``, equation 21 sign-flipped (theta counter-clockwise), ``iota``, and the specimen's
    interface stiffness ``k_exp`` (kN/mm, kN/rad, kN mm/rad) for the force predictor."""
    M, K, C = frame_matrices("numerical")
    rot = rotation_equations()
    flip = np.ones(N_EQ)
    flip[EQ_THETA - 1] = -1.0
    Mm = to_marths(M, rot)
    Mm[np.diag_indices(N_EQ)] = np.where(np.diag(Mm) > 0, np.diag(Mm), MASSLESS_MASS)
    Km = to_marths(K, rot) * flip[:, None] * flip[None, :]
    Cm = to_marths(C, rot) * flip[:, None] * flip[None, :]
    return {"M": Mm, "K": Km, "C": Cm, "iota": ground_influence(), "k_exp": to_marths(specimen().K)}


def plant_options(plant: Plant | None = None) -> dict:
    """``[plant.lti]`` of the benchmark: the control plant and the specimen in actuator space (kN/mm, kN s/mm)."""
    sp = specimen()
    return {**(plant or Plant()).lti_options(),
            "specimen_stiffness": actuator_space(to_marths(sp.K)).tolist(),
            "specimen_damping": actuator_space(to_marths(sp.C)).tolist()}


def default_compensation() -> dict:
    """The default ``[compensation]``: marths' model-based feedforward (the benchmark's sample controller is not
    public)."""
    return {"mode": "ff", "ff_band_hz": list(FF_BAND_HZ)}


def config(record: str = "elcentro", scale: float = SCALE, compensation: dict | None = None, noise=True,
           seed: int = 0, duration: float | None = None, plant: Plant | None = None,
           output_dir: str = "marths_output", noise_dir: str | None = None) -> dict:
    """The benchmark as a marths configuration (sections of keys, ready for :func:`marths.run`).

    ``noise``: True or ``"identical"`` (the benchmark: one sequence on both stroke channels and, through the specimen
    model, in the force; written as ``.npy`` files, named by seed and length, under ``noise_dir``, default
    ``<output_dir>/benchmark_noise``), ``"independent"`` (an independent sequence per channel, ``sensor_noise_psd``,
    no force noise), False / ``"none"``. ``plant``: a :class:`Plant` (default the nominal one). ``compensation``: a
    ``[compensation]`` section (default :func:`default_compensation`); ``ff`` and ``ff+fb`` without ``ff_band_hz``
    get :data:`FF_BAND_HZ` (0.1-30 Hz) instead of marths' 0.1-20 Hz (module docstring).
    """
    mode = {True: "identical", False: "none", None: "none"}.get(noise, noise)
    if mode not in ("identical", "independent", "none"):
        raise ConfigError(f"noise = {noise!r} is not allowed (true, false, 'identical', 'independent', 'none')")
    rec = record_name(record)
    sub = numerical_substructure()
    Lk = np.zeros((N_EQ, N_EQ))
    Lk[np.ix_(INTERFACE_DOFS, INTERFACE_DOFS)] = sub["k_exp"]
    comp = dict(compensation) if compensation is not None else default_compensation()
    if comp.get("mode") in ("ff", "ff+fb") and "ff_band_hz" not in comp and not comp.get("controller"):
        comp["ff_band_hz"] = list(FF_BAND_HZ)        # the benchmark's band for the model-based designs
    cfg = {
        "loop": {"dt": DT, "seed": int(seed)},
        "record": {"name": rec, "scale": float(scale)},
        "setup": {"kind": "coupler2"},
        "plant": {"model": "lti", "lti": plant_options(plant)},
        "structure": {"model": "matrices", "integrator": "newmark", "mass_matrix": sub["M"].tolist(),
                      "stiffness_matrix": (sub["K"] + Lk).tolist(), "damping_matrix": sub["C"].tolist(),
                      "iota": sub["iota"].tolist(), "interface_dofs": list(INTERFACE_DOFS),
                      "interface": ["x", "theta"], "k_exp_matrix": sub["k_exp"].tolist(),
                      "force_predictor": True},
        "compensation": comp,
        "output": {"dir": str(output_dir)},
    }
    if mode == "identical":
        n = _samples(rec, duration) + 8192
        a, b = _noise_files(Path(noise_dir) if noise_dir else Path(output_dir) / "benchmark_noise", n, int(seed))
        cfg["daq"] = {"enabled": True, "sensor_noise_file": a, "load_cell_noise_file": b}
    elif mode == "independent":
        cfg["daq"] = {"enabled": True, "sensor_noise_psd": NOISE_POWER_MM2_S}
    if duration is not None:
        cfg["record"]["duration"] = float(duration)
    return cfg
