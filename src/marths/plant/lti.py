"""A plant that is any linear time-invariant model, with control-structure interaction through a specimen.

The model goes from the actuator commands q (one per actuator) to the measured displacements x, and may be given as
transfer functions (num/den or zeros/poles/gain per entry), as a state space (A, B, C, D), continuous or discrete,
or as a python-control / scipy.signal system (:class:`LTIModel` normalises them all). A continuous model is
discretized at the loop step dt:

* ``"zoh"`` (default): exact for a command held over the step, which is what the loop does;
* ``"foh"``: exact for a command that ramps linearly over the step from the previous command to the new one, reaching
  it at the end of the step (a servo controller that interpolates its set point). This is the only causal
  first-order hold: it lags the zoh by half a sample on average.

A discrete model must be sampled at the loop's dt (else it is refused, naming ``dt``); ``discretization`` does not
apply to it.

Readings. ``step(q)`` applies q over [t_k, t_k+1] and returns the readings at t_k+1, taken while q is still applied
(a feedthrough D acts with q). ``lvdt`` and ``sensors`` are both the displacements x (separate arrays holding the
same values: the setup measures from the actuators' transducers), ``load_cells`` the specimen force per actuator.
:meth:`LTIPlant.monitors` offers the true displacement and force (what a DAQ wrapper, :mod:`marths.plant.daqmodel`,
adds noise to and quantizes). :meth:`LTIPlant.lti` is the discrete python-control StateSpace from q to [x; f]
whose output at sample k is the reading the loop sees at step k (after ``step(q_k-1)``); :meth:`LTIPlant.design_model`
is its q -> x part (what a compensator design takes).

Specimen (control-structure interaction), f = K x + C_s x' + M x'' or, with a restoring law from
:mod:`marths.substructure.laws`, f = r(x) + C_s x' + M x'' (K, C_s, M: n_act x n_act matrices or per-actuator
scalars). Two forms:

(a) ``force_input=False``: the model is command -> displacement with the specimen already inside (as identified on a
    rig with the specimen, e.g. the vRTHS benchmark's G_P). The force is computed from the model's state exactly:
    x = C z, x' = C A z, x'' = C A^2 z. Damping needs D = 0 and C B = 0; mass needs in addition C A B = 0 (so that
    the velocity and acceleration exist and do not jump with a held command). A model with 2 n_act outputs and no
    specimen gives [x; f] itself.
(b) ``force_input=True``: the model has inputs [q; f] (an actuator that feels the specimen's reaction):
    z' = A z + B_q q + B_f f, x = C z + D_q q + D_f f. With a linear specimen the exact continuous closed loop is
    formed: f = F_x z + F_q q + F_f f with F_x = K C + C_s C A + M C A^2, F_q = K D_q + C_s C B_q + M C A B_q,
    F_f = K D_f + C_s C B_f + M C A B_f, so f = G (F_x z + F_q q), G = (I - F_f)^-1, and
    z' = (A + B_f G F_x) z + (B_q + B_f G F_q) q, x = (C + D_f G F_x) z + (D_q + D_f G F_q) q; it is discretized
    exactly as above. Damping needs D = 0 and C B_q = 0; mass needs in addition C A B_q = 0 and C B_f = 0 (else f'
    would appear); I - F_f must be invertible. With a restoring law the linear part (damping, mass) is closed
    exactly in the same way and the law's force r(x) is an input held over each of ``substeps`` internal sub-steps,
    re-evaluated at the end of each: the force lags the displacement by one sub-step (dt / substeps), a first-order
    error in the sub-step. A law with force input needs D = 0 and a continuous model.

A SISO model (one command, or [q; f] with force input) used with n actuators applies to each independently (block
diagonal). The run-time ``step`` is one numba kernel call and allocates nothing (about 1 us for one actuator and six
states).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from scipy import linalg, signal

from ..blocks import Monitor, Signals
from ..keys import Key, check_options
from ..errors import ConfigError
from ..lti import scaled_realization
from ..substructure import laws as _laws

__all__ = ["LTIModel", "LTIPlant", "Specimen", "LTI_PLANT_KEYS", "lti_plant_factory", "as_model", "discretize"]

_REL_TOL = 1e-9      # relative size below which C B, C A B (relative-degree conditions) count as zero


# --------------------------------------------------------------------------------------------------------------------
# models


@dataclass
class LTIModel:
    """A state-space model z' = A z + B u (or z+ = A z + B u), y = C z + D u, with ``dt`` None when continuous.

    ``where`` prefixes messages (e.g. ``"plant.lti."``); ``in_key``/``in_what`` and ``out_key``/``out_what`` name what
    sets the numbers of inputs and outputs (``"B"``, ``"columns"``; ``"num"``, ``"columns (inputs)"``), so that a size
    that does not fit is refused naming the key.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None = None
    where: str = ""
    in_key: str = "B"
    in_what: str = "columns"
    out_key: str = "C"
    out_what: str = "rows"
    source: str = "state space"

    def __post_init__(self):
        self.A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = self.A.shape[0]
        B = np.asarray(self.B, dtype=float)
        C = np.asarray(self.C, dtype=float)
        self.B = B if B.ndim == 2 else B.reshape(n, -1)
        self.C = C if C.ndim == 2 else C.reshape(-1, n)
        self.D = np.asarray(self.D, dtype=float).reshape(self.C.shape[0], self.B.shape[1])
        if self.B.shape[0] != n or self.C.shape[1] != n:
            raise ConfigError(f"{self.where}B {self.B.shape} and C {self.C.shape} do not fit A {self.A.shape}")
        if self.A.shape != (n, n):
            raise ConfigError(f"{self.where}A must be square, got shape {self.A.shape}")
        for name, arr in (("A", self.A), ("B", self.B), ("C", self.C), ("D", self.D)):
            if not np.all(np.isfinite(arr)):
                raise ConfigError(f"{self.where}{name} has non-finite entries")
        if self.dt is not None:
            self.dt = float(self.dt)
            if not (self.dt > 0 and np.isfinite(self.dt)):
                raise ConfigError(f"{self.where}dt = {self.dt} must be > 0 (or unset for a continuous model)")

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    @property
    def continuous(self) -> bool:
        return self.dt is None

    # ---- constructors --------------------------------------------------------------------------------------------

    @classmethod
    def from_ss(cls, A, B, C, D=None, dt=None, where: str = "") -> "LTIModel":
        """From state-space matrices (D = 0 when omitted); shapes are checked, naming the matrix."""
        A = _matrix(A, "A", where)
        n = A.shape[0]
        if A.shape[1] != n:
            raise ConfigError(f"{where}A must be square, got {A.shape[0]} rows of {A.shape[1]}")
        B = _matrix(B, "B", where, rows=n)
        C = _matrix(C, "C", where, cols=n)
        if B.shape[0] != n:
            raise ConfigError(f"{where}B has {B.shape[0]} rows, A has {n} (B is n_states x n_inputs)")
        if C.shape[1] != n:
            raise ConfigError(f"{where}C has {C.shape[1]} columns, A has {n} (C is n_outputs x n_states)")
        if D is None:
            D = np.zeros((C.shape[0], B.shape[1]))
        else:
            D = _matrix(D, "D", where)
            if D.size == 1 and (C.shape[0], B.shape[1]) == (1, 1):
                D = D.reshape(1, 1)
            if D.shape != (C.shape[0], B.shape[1]):
                raise ConfigError(f"{where}D has shape {D.shape}, C and B need ({C.shape[0]}, {B.shape[1]})")
        return cls(A, B, C, D, dt, where, source="state space")

    @classmethod
    def from_tf(cls, num, den, dt=None, where: str = "") -> "LTIModel":
        """From transfer functions: SISO ``num``/``den`` coefficient lists (highest power first), or MIMO
        ``num[i][j]`` (output i, input j) with ``den[i][j]`` per entry or one common ``den``."""
        nums, dens = _tf_entries(num, den, where)
        A, B, C, D = _realize_entries(nums, dens, where, "num")
        return cls(A, B, C, D, dt, where, "num", "columns (inputs)", "num", "rows (outputs)",
                   source="transfer function")

    @classmethod
    def from_zpk(cls, zeros, poles, gain, dt=None, where: str = "", roots_scale: float = 1.0) -> "LTIModel":
        """From zeros/poles/gain: SISO root lists and a scalar gain, or MIMO ``zeros[i][j]``, ``poles[i][j]`` (or one
        common pole list) and a gain matrix. Complex roots are numbers, strings such as ``"-50+63j"`` or
        ``{re, im}`` tables, and come in conjugate pairs; ``roots_scale`` multiplies every root (2 pi: roots in Hz)."""
        nums, dens = _zpk_entries(zeros, poles, gain, where, roots_scale)
        A, B, C, D = _realize_entries(nums, dens, where, "zeros")
        return cls(A, B, C, D, dt, where, "gain", "columns (inputs)", "gain", "rows (outputs)",
                   source="zeros/poles/gain")

    @classmethod
    def from_control(cls, sys, where: str = "") -> "LTIModel":
        """From a python-control StateSpace / TransferFunction or a scipy.signal lti / dlti system."""
        return as_model(sys, where)


def _matrix(value, name: str, where: str, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}{name} must be a matrix of real numbers") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:  # a vector: a column of B (n rows), a row of C (n columns), else a row
        arr = arr.reshape(-1, 1) if (rows is not None and arr.size == rows and rows != 1) else arr.reshape(1, -1)
    if arr.ndim != 2:
        raise ConfigError(f"{where}{name} must be a matrix (2-D), got {arr.ndim} dimensions")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where}{name} has non-finite entries")
    return arr


# ---- transfer-function and zpk entries ------------------------------------------------------------------------------


def _scalar(v, what: str, allow_complex: bool):
    """A number from a number, a numpy scalar, a complex-number string or a {re, im} table; None if not a scalar."""
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v.item()
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float, np.integer, np.floating)):
        return float(v)
    if isinstance(v, (complex, np.complexfloating)):
        if not allow_complex:
            raise ConfigError(f"{what} must be real")
        return complex(v)
    if isinstance(v, str):
        try:
            c = complex(v.replace(" ", "").replace("i", "j"))
        except ValueError:
            raise ConfigError(f"{what}: '{v}' is not a number") from None
        if not allow_complex and c.imag != 0:
            raise ConfigError(f"{what} must be real, got '{v}'")
        return c if allow_complex else c.real
    if isinstance(v, dict) and set(v) <= {"re", "im"} and "re" in v:
        re = _scalar(v["re"], what, False)
        im = _scalar(v.get("im", 0.0), what, False)
        if re is None or im is None:
            raise ConfigError(f"{what}: {v!r} is not a number")
        if not allow_complex and im != 0:
            raise ConfigError(f"{what} must be real, got {v!r}")
        return complex(re, im) if allow_complex else re
    return None


def _seq(v):
    if isinstance(v, np.ndarray):
        return list(v) if v.ndim > 0 else None
    return list(v) if isinstance(v, (list, tuple)) else None


def _vector(v, what: str, allow_complex: bool, drop_nan: bool = True):
    """A list of scalars (a polynomial or a root list), or None when ``v`` is not one. A bare scalar is a 1-vector."""
    s = _scalar(v, what, allow_complex)
    if s is not None:
        return [s]
    items = _seq(v)
    if items is None:
        return None
    out = []
    for it in items:
        s = _scalar(it, what, allow_complex)
        if s is None:
            return None
        out.append(s)
    if drop_nan:  # NaN pads ragged numeric arrays (NPZ, MAT)
        out = [x for x in out if not (isinstance(x, float) and np.isnan(x)) and not (isinstance(x, complex)
                                                                                    and np.isnan(x.real))]
    for x in out:
        if not np.isfinite(x):
            raise ConfigError(f"{what} has non-finite entries")
    return out


def _entry_grid(v, what: str, allow_complex: bool):
    """Rows of entries, each entry a vector: ``v[i][j]`` -> list of lists of lists, or None."""
    rows = _seq(v)
    if rows is None or not rows:
        return None
    grid = []
    for r in rows:
        cells = _seq(r)
        if cells is None or not cells:
            return None
        row = []
        for c in cells:
            vec = _vector(c, what, allow_complex)
            if vec is None or (_scalar(c, what, allow_complex) is not None):
                return None  # an entry must be a list (a row of scalars is a matrix, not a grid of entries)
            row.append(vec)
        grid.append(row)
    if len({len(r) for r in grid}) != 1:
        raise ConfigError(f"{what} must be rectangular (rows of {sorted({len(r) for r in grid})} entries)")
    return grid


def _poly_or_grid(v, key: str, where: str, allow_complex: bool, kind: str):
    vec = _vector(v, f"{where}{key}", allow_complex)
    if vec is not None:
        return vec, None
    grid = _entry_grid(v, f"{where}{key}", allow_complex)
    if grid is not None:
        return None, grid
    raise ConfigError(f"{where}{key} must be a list of {kind} (SISO) or rows of lists of {kind} (MIMO: "
                      f"{key}[i][j] for output i, input j)")


def _tf_entries(num, den, where: str):
    n_vec, n_grid = _poly_or_grid(num, "num", where, False, "coefficients")
    d_vec, d_grid = _poly_or_grid(den, "den", where, False, "coefficients")
    if n_grid is None:
        if d_grid is not None:
            raise ConfigError(f"{where}den is a matrix of entries but num is one polynomial")
        return [[n_vec]], [[d_vec]]
    p, m = len(n_grid), len(n_grid[0])
    if d_grid is None:
        d_grid = [[d_vec] * m for _ in range(p)]
    elif (len(d_grid), len(d_grid[0])) != (p, m):
        raise ConfigError(f"{where}den has {len(d_grid)}x{len(d_grid[0])} entries, num has {p}x{m}")
    return n_grid, d_grid


def _poly_from_roots(roots, what: str) -> np.ndarray:
    c = np.poly(np.asarray(roots, dtype=complex)) if len(roots) else np.array([1.0 + 0j])
    if np.max(np.abs(c.imag)) > 1e-9 * max(1.0, np.max(np.abs(c))):
        raise ConfigError(f"{what}: complex roots must come in conjugate pairs")
    return c.real.copy()


def _zpk_entries(zeros, poles, gain, where: str, scale: float):
    z_vec, z_grid = _poly_or_grid(zeros, "zeros", where, True, "roots")
    p_vec, p_grid = _poly_or_grid(poles, "poles", where, True, "roots")
    g = _scalar(gain, f"{where}gain", False)
    if z_grid is None:
        if p_grid is not None:
            raise ConfigError(f"{where}poles is a matrix of entries but zeros is one list")
        if g is None:
            raise ConfigError(f"{where}gain must be a number for a SISO zeros/poles/gain model")
        z_grid, p_grid, g_mat = [[z_vec]], [[p_vec]], np.array([[g]])
    else:
        pp, mm = len(z_grid), len(z_grid[0])
        if p_grid is None:
            p_grid = [[p_vec] * mm for _ in range(pp)]
        elif (len(p_grid), len(p_grid[0])) != (pp, mm):
            raise ConfigError(f"{where}poles has {len(p_grid)}x{len(p_grid[0])} entries, zeros has {pp}x{mm}")
        try:
            g_mat = np.asarray(gain, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{where}gain must be a matrix of real numbers") from None
        if g_mat.ndim == 0:
            g_mat = np.full((pp, mm), float(g_mat))
        if g_mat.shape != (pp, mm):
            raise ConfigError(f"{where}gain has shape {g_mat.shape}, zeros has {pp}x{mm} entries")
    nums, dens = [], []
    for i, (zr, pr) in enumerate(zip(z_grid, p_grid)):
        nrow, drow = [], []
        for j, (z, p) in enumerate(zip(zr, pr)):
            tag = "" if len(z_grid) == 1 and len(zr) == 1 else f"[{i}][{j}]"
            z = [complex(x) * scale for x in z]
            p = [complex(x) * scale for x in p]
            nrow.append(list(g_mat[i, j] * _poly_from_roots(z, f"{where}zeros{tag}")))
            drow.append(list(_poly_from_roots(p, f"{where}poles{tag}")))
        nums.append(nrow)
        dens.append(drow)
    return nums, dens


def _normalize(num, den, what: str):
    num = np.trim_zeros(np.asarray(num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(den, dtype=float), "f")
    if den.size == 0:
        raise ConfigError(f"{what}: the denominator is zero")
    if num.size > den.size:
        raise ConfigError(f"{what} is improper (numerator degree {num.size - 1} > denominator degree "
                          f"{den.size - 1})")
    if num.size == 0:
        num = np.zeros(1)
    return num / den[0], den / den[0]


def _balance(A, B, C):
    if A.shape[0] == 0:
        return A, B, C
    _, (scale, _) = linalg.matrix_balance(A, permute=False, separate=True)
    return A * scale[None, :] / scale[:, None], B / scale[:, None], C * scale[None, :]


def _realize_column(nums, den):
    """Single-input, multi-output realization of the entries ``nums`` (each a polynomial) over one denominator."""
    n = len(den) - 1
    p = len(nums)
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((p, 0)), np.array([[nm[-1] / den[0]] for nm in nums])
    if p == 1:
        if not np.any(nums[0]):
            return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))
        A, B, C, D = scaled_realization(nums[0], den)
        return A, B, C, np.atleast_2d(D)
    # controllable canonical form: den monic, x1 = the highest derivative; D = b0, C = b[1:] - b0 a[1:]
    padded = np.array([np.concatenate([np.zeros(n + 1 - len(nm)), nm]) for nm in nums])
    A = np.zeros((n, n))
    A[0] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    D = padded[:, :1].copy()
    C = padded[:, 1:] - D * den[None, 1:]
    A, B, C = _balance(A, B, C)
    return A, B, C, D


def _realize_entries(nums, dens, where: str, key: str):
    """A realization of the transfer matrix nums[i][j] / dens[i][j]: one per input column where the column's
    entries share their denominator (minimal for the usual identified plants), else one per entry (block diagonal)."""
    p, m = len(nums), len(nums[0])
    blocks = []  # (A, B column, C (p x n), D column (p))
    for j in range(m):
        col = []
        for i in range(p):
            tag = "" if (p, m) == (1, 1) else f"[{i}][{j}]"
            col.append(_normalize(nums[i][j], dens[i][j], f"{where}{key}{tag}"))
        d0 = col[0][1]
        shared = all(c[1].shape == d0.shape and np.allclose(c[1], d0, rtol=1e-12, atol=0.0) for c in col)
        if shared:
            A, B, C, D = _realize_column([c[0] for c in col], d0)
            blocks.append((A, B, C, D.ravel(), j))
        else:
            for i, (nm, dn) in enumerate(col):
                A, B, Ci, Di = _realize_column([nm], dn)
                C = np.zeros((p, A.shape[0]))
                C[i] = Ci[0]
                D = np.zeros(p)
                D[i] = Di[0, 0]
                blocks.append((A, B, C, D, j))
    nz = sum(b[0].shape[0] for b in blocks)
    A = np.zeros((nz, nz))
    B = np.zeros((nz, m))
    C = np.zeros((p, nz))
    D = np.zeros((p, m))
    k = 0
    for Ab, Bb, Cb, Db, j in blocks:
        nb = Ab.shape[0]
        A[k:k + nb, k:k + nb] = Ab
        B[k:k + nb, j] = Bb.ravel()
        C[:, k:k + nb] = Cb
        D[:, j] += Db
        k += nb
    return A, B, C, D


def as_model(model, where: str = "") -> LTIModel:
    """Normalise ``model`` to an :class:`LTIModel`: an LTIModel, a python-control StateSpace/TransferFunction, a
    scipy.signal lti/dlti, or a tuple as scipy reads it (num, den), (zeros, poles, gain) or (A, B, C, D)."""
    if isinstance(model, LTIModel):
        return model
    try:
        import control
    except ImportError:  # pragma: no cover - python-control is a dependency
        control = None
    if control is not None and isinstance(model, control.LTI):
        dt = model.dt
        if dt is True or dt is None:
            raise ConfigError(f"{where}dt: the python-control system has an unspecified sample time (dt={dt})")
        dt = None if dt == 0 else float(dt)
        if isinstance(model, control.TransferFunction):
            num = [[list(np.asarray(e, float)) for e in row] for row in model.num]
            den = [[list(np.asarray(e, float)) for e in row] for row in model.den]
            return LTIModel.from_tf(num, den, dt, where)
        ss = control.ss(model)
        return LTIModel(ss.A, ss.B, ss.C, ss.D, dt, where, source="python-control state space")
    if isinstance(model, (signal.lti, signal.dlti)):
        dt = getattr(model, "dt", None)
        if isinstance(model, (signal.TransferFunction,)):
            return LTIModel.from_tf(list(model.num), list(model.den), dt, where)
        if isinstance(model, (signal.ZerosPolesGain,)):
            return LTIModel.from_zpk(list(model.zeros), list(model.poles), model.gain, dt, where)
        ss = model.to_ss()
        return LTIModel(ss.A, ss.B, ss.C, ss.D, dt, where, source="scipy state space")
    if isinstance(model, tuple):
        if len(model) == 2:
            return LTIModel.from_tf(*model, where=where)
        if len(model) == 3:
            return LTIModel.from_zpk(*model, where=where)
        if len(model) == 4:
            return LTIModel.from_ss(*model, where=where)
    if isinstance(model, dict):
        from .model_files import model_from_mapping

        return model_from_mapping(model, where.rstrip(".") or "model")
    raise ConfigError(f"{where}model: {type(model).__name__} is not an LTI model (give an LTIModel, a python-control "
                      "or scipy.signal system, or (num, den), (zeros, poles, gain), (A, B, C, D))")


# --------------------------------------------------------------------------------------------------------------------
# discretization


def discretize(A, Bq, Br, h: float, method: str = "zoh"):
    """Exact discretization over a step h of z' = A z + Bq q + Br r, with r held (zero-order hold) and q held
    (``"zoh"``) or ramping linearly from q_a at the start to q_b at the end of the step (``"foh"``):
    z(h) = Phi z(0) + G1 q_a + G2 (q_b - q_a) + Gr r. Returns (Phi, G1, G2, Gr); G2 = 0 for ``"zoh"``.

    G1 = int_0^h e^(A s) ds Bq, G2 = (1/h) int_0^h e^(A s) (h - s) ds Bq, from one matrix exponential.
    """
    n, mq, mr = A.shape[0], Bq.shape[1], Br.shape[1]
    size = n + 2 * mq + mr
    F = np.zeros((size, size))
    F[:n, :n] = A * h
    F[:n, n:n + mq] = Bq * h
    F[:n, n + 2 * mq:] = Br * h
    F[n:n + mq, n + mq:n + 2 * mq] = np.eye(mq)   # q(t) = q_a + (q_b - q_a) t / h
    E = linalg.expm(F)
    Phi = E[:n, :n]
    G1 = E[:n, n:n + mq]
    G2 = E[:n, n + mq:n + 2 * mq] if method == "foh" else np.zeros((n, mq))
    Gr = E[:n, n + 2 * mq:]
    return Phi, G1, G2, Gr


# --------------------------------------------------------------------------------------------------------------------
# run-time kernels


@njit(cache=True)
def _lin_step(Ad, Bd, Cout, Dout, z, tmp, q, out):
    nz = z.shape[0]
    m = q.shape[0]
    for i in range(nz):
        acc = 0.0
        for j in range(nz):
            acc += Ad[i, j] * z[j]
        for j in range(m):
            acc += Bd[i, j] * q[j]
        tmp[i] = acc
    for i in range(nz):
        z[i] = tmp[i]
    for r in range(out.shape[0]):
        acc = 0.0
        for j in range(nz):
            acc += Cout[r, j] * z[j]
        for j in range(m):
            acc += Dout[r, j] * q[j]
        out[r] = acc


@njit(cache=True)
def _law_eval(code, d, P, S, max_iter, tol, r, kt):
    """Trial force of the restoring law ``code`` (1 bilinear, 2 Bouc-Wen) at ``d`` and commit it."""
    if code == 1:
        _laws._bilinear_kernel(d, P[0], P[1], P[2], S[0], S[1], S[2], S[3], r, kt)
        for i in range(d.shape[0]):
            S[0, i] = S[2, i]
            S[1, i] = S[3, i]
    else:
        _laws._boucwen_kernel(d, P[0], P[1], P[2], P[3], P[4], P[5], P[6], S[0], S[1], S[2], r, kt, max_iter, tol)
        for i in range(d.shape[0]):
            S[0, i] = d[i]
            S[1, i] = S[2, i]


@njit(cache=True)
def _law_step(Phi, G1, G2, Gr, Cx, Dx, Cf, Df, Fr, z, tmp, q, qprev, qa, qb, nsub, ramp, code, P, S, max_iter, tol,
              x, r, kt, out):
    """One loop step of the plant with a restoring law: ``nsub`` sub-steps, the law's force r held over each one
    and re-evaluated at its end (one-sub-step lag); the linear part exact (zoh, or foh when ``ramp``)."""
    nz = z.shape[0]
    m = q.shape[0]
    n = x.shape[0]
    for j in range(nsub):
        for i in range(m):
            if ramp:
                qa[i] = qprev[i] + (q[i] - qprev[i]) * (j / nsub)
                qb[i] = qprev[i] + (q[i] - qprev[i]) * ((j + 1) / nsub)
            else:
                qa[i] = q[i]
                qb[i] = q[i]
        for i in range(nz):
            acc = 0.0
            for c in range(nz):
                acc += Phi[i, c] * z[c]
            for c in range(m):
                acc += G1[i, c] * qa[c] + G2[i, c] * (qb[c] - qa[c])
            for c in range(n):
                acc += Gr[i, c] * r[c]
            tmp[i] = acc
        for i in range(nz):
            z[i] = tmp[i]
        for i in range(n):
            acc = 0.0
            for c in range(nz):
                acc += Cx[i, c] * z[c]
            for c in range(m):
                acc += Dx[i, c] * qb[c]
            x[i] = acc
        _law_eval(code, x, P, S, max_iter, tol, r, kt)
    if ramp:
        for i in range(m):
            qprev[i] = q[i]
    # outputs [x_true, f_true, lvdt, sensors, load_cells]
    for i in range(n):
        acc = 0.0
        for c in range(nz):
            acc += Cf[i, c] * z[c]
        for c in range(m):
            acc += Df[i, c] * q[c]
        for c in range(n):
            acc += Fr[i, c] * r[c]
        out[i] = x[i]
        out[n + i] = acc
        out[2 * n + i] = x[i]
        out[3 * n + i] = x[i]
        out[4 * n + i] = acc


# --------------------------------------------------------------------------------------------------------------------
# the plant


@dataclass
class Specimen:
    """The specimen the actuators push: f = K x + C x' + M x'' or f = law(x) + C x' + M x''.

    ``stiffness``, ``damping``, ``mass``: a scalar (every actuator), one value per actuator (diagonal) or an
    n_act x n_act matrix; None is zero. ``law``: a :class:`marths.substructure.laws.RestoringLaw` (Linear, Bilinear,
    BoucWen) of size n_act or 1 (broadcast), replacing ``stiffness``; its own state is not used (the plant keeps its
    copy; a Linear law is the linear stiffness).
    """

    stiffness: Any = None
    damping: Any = None
    mass: Any = None
    law: Any = None

    @property
    def empty(self) -> bool:
        return self.stiffness is None and self.damping is None and self.mass is None and self.law is None


def _spec_matrix(value, n: int, key: str, where: str) -> np.ndarray | None:
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}{key} must be a number, a list or a matrix of numbers") from None
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{where}{key} has non-finite entries")
    if arr.ndim == 0:
        return float(arr) * np.eye(n)
    if arr.ndim == 1:
        if arr.size == 1:
            return float(arr[0]) * np.eye(n)
        if arr.size != n:
            raise ConfigError(f"{where}{key} has {arr.size} entries, the setup has {n} actuators")
        return np.diag(arr)
    if arr.shape != (n, n):
        raise ConfigError(f"{where}{key} has shape {arr.shape}, the setup has {n} actuators (need {n}x{n})")
    return arr


def _is_zero(value, scale: float) -> bool:
    return float(np.max(np.abs(value), initial=0.0)) <= _REL_TOL * scale


def _law_arrays(law, n: int, where: str):
    """(code, P, S, k0) of a Bilinear / BoucWen law broadcast to n elements."""
    def full(a):
        a = np.asarray(a, dtype=float).ravel()
        if a.size == n:
            return a.copy()
        if a.size == 1:
            return np.full(n, a[0])
        raise ConfigError(f"{where}specimen_law has {a.size} elements, the setup has {n} actuators")

    if isinstance(law, _laws.Bilinear):
        P = np.vstack([full(law.k), full(law.fy), full(law.H)])
        return 1, np.ascontiguousarray(P), np.zeros((4, n)), full(law.k0), 30, 1e-14
    if isinstance(law, _laws.BoucWen):
        P = np.vstack([full(law.k), full(law.uy), full(law.alpha), full(law.A), full(law.beta), full(law.gamma),
                       full(law.n)])
        return 2, np.ascontiguousarray(P), np.zeros((4, n)), full(law.k0), law.max_iter, law.tol
    raise ConfigError(f"{where}specimen_law: {type(law).__name__} is not supported (Linear, Bilinear, BoucWen)")


class LTIPlant:
    """Any LTI model from the actuator commands to the measured displacements (and the specimen's force).

    Parameters
    ----------
    model : LTIModel, python-control or scipy.signal system, or a tuple (num, den), (zeros, poles, gain),
        (A, B, C, D)
        Inputs q (n_act) or [q; f] (2 n_act, ``force_input``); outputs x (n_act) or [x; f] (2 n_act, no specimen,
        no force input). A model for one actuator is applied to each of n_act actuators independently.
    dt : float
        Loop step, s.
    actuators, sensor_channels, load_cell_channels : Signals, optional
        Declarations (default: ``act1..``, the actuators' names for the sensors, ``lc1..``); each has n_act channels.
    force_input : bool
        The model's inputs are [q; f] and the specimen's force is fed back (form b), else the specimen is inside the
        model (form a).
    discretization : "zoh" or "foh"
        For a continuous model (see the module docstring).
    specimen : Specimen, optional
        The specimen; None: no specimen (forces zero, unless the model outputs them).
    substeps : int
        Internal sub-steps per loop step of a restoring law with force input (default 10).
    where : str
        Prefix of the keys named in messages (``"plant.lti."`` from the option table).
    """

    kind = "lti"

    def __init__(self, model, dt: float, *, actuators: Signals | None = None, sensor_channels: Signals | None = None,
                 load_cell_channels: Signals | None = None, force_input: bool = False, discretization: str = "zoh",
                 specimen: Specimen | None = None, substeps: int = 10, where: str = ""):
        self.dt = float(dt)
        if not (self.dt > 0 and np.isfinite(self.dt)):
            raise ConfigError(f"{where}the loop step dt = {dt} must be > 0")
        if discretization not in ("zoh", "foh"):
            raise ConfigError(f"{where}discretization = '{discretization}' is not allowed (one of zoh, foh)")
        if int(substeps) < 1:
            raise ConfigError(f"{where}substeps = {substeps} must be >= 1")
        self.where = where
        self.force_input = bool(force_input)
        self.discretization = discretization
        self.substeps = int(substeps)
        m = as_model(model, where)
        self.model = m
        parts_in = 2 if self.force_input else 1
        n = len(actuators) if actuators is not None else None
        if n is None:
            if m.n_inputs % parts_in:
                raise ConfigError(f"{m.where or where}{m.in_key} has {m.n_inputs} {m.in_what}: with force_input the "
                                  "inputs are [q; f], two per actuator")
            n = m.n_inputs // parts_in
        self.n_act = n
        m = self._fit(m, n, parts_in)
        self.actuators = actuators if actuators is not None else Signals.numbered("act", n)
        self.sensor_channels = sensor_channels if sensor_channels is not None else self.actuators
        self.load_cell_channels = load_cell_channels if load_cell_channels is not None else Signals.numbered("lc", n)
        for what, sig in (("sensor channels", self.sensor_channels), ("load-cell channels", self.load_cell_channels)):
            if len(sig) != n:
                raise ConfigError(f"{where.rstrip('.') or 'the LTI plant'}: one displacement and one force per "
                                  f"actuator; {len(sig)} {what} for {n} actuators")
        # the model's blocks
        self._Am, self._Bq, self._Cx, self._Dq = m.A, m.B[:, :n], m.C[:n], m.D[:n, :n]
        nz = m.n_states
        self._Bf = m.B[:, n:] if self.force_input else np.zeros((nz, n))
        self._Df = m.D[:n, n:] if self.force_input else np.zeros((n, n))
        model_force = m.n_outputs == 2 * n
        spec = specimen if specimen is not None else Specimen()
        if model_force and not spec.empty:
            raise ConfigError(f"{where}{m.out_key}: the model already outputs the force ({2 * n} outputs); give no "
                              "specimen, or a model of the displacements only")
        if model_force and self.force_input:
            raise ConfigError(f"{where}{m.out_key} has {m.n_outputs} {m.out_what}: a model with force input outputs "
                              f"the {n} displacements only")
        self._Cfm = m.C[n:] if model_force else None
        self._Dfm = m.D[n:, :n] if model_force else None
        self.specimen = spec
        self._setup_specimen(spec, n)
        self._build()
        # run-time arrays: out = [x_true, f_true, lvdt, sensors, load_cells]
        self._out = np.zeros(5 * n)
        self.displacement = self._out[:n]       # true displacement (what a DAQ reads)
        self.force = self._out[n:2 * n]         # true specimen force
        self.lvdt = self._out[2 * n:3 * n]
        self.sensors = self._out[3 * n:4 * n]
        self.load_cells = self._out[4 * n:]
        self.step(np.zeros(n))  # compile (or load) the kernel now, not at the first step of a paced run
        self.reset()

    # ---- construction --------------------------------------------------------------------------------------------

    def _fit(self, m: LTIModel, n: int, parts_in: int) -> LTIModel:
        """Check the model's sizes against n actuators; replicate a one-actuator model (block diagonal)."""
        mw = m.where or self.where
        need_in = parts_in * n
        ok_out = (n, 2 * n) if not self.force_input else (n,)
        if m.n_inputs == need_in and m.n_outputs in ok_out:
            return m
        if n > 1 and m.n_inputs == parts_in and m.n_outputs in tuple(o // n for o in ok_out):
            return self._replicate(m, n, parts_in, m.n_outputs)
        if m.n_inputs != need_in and not (n > 1 and m.n_inputs == parts_in):
            extra = " (with force_input: [q; f], two per actuator)" if self.force_input else ""
            raise ConfigError(f"{mw}{m.in_key} has {m.n_inputs} {m.in_what}, the setup has {n} actuators{extra}")
        outs = " or ".join(str(o) for o in ok_out)
        raise ConfigError(f"{mw}{m.out_key} has {m.n_outputs} {m.out_what}, the setup has {n} actuators (need "
                          f"{outs}{'' if self.force_input else ': x, or [x; f]'})")

    @staticmethod
    def _replicate(m: LTIModel, n: int, pin: int, pout: int) -> LTIModel:
        A = np.kron(np.eye(n), m.A)
        B = np.kron(np.eye(n), m.B)
        C = np.kron(np.eye(n), m.C)
        D = np.kron(np.eye(n), m.D)
        # kron orders channels copy-major (copy j, part p at j*parts + p): reorder to part-major (p*n + j)
        pi = [j * pin + p for p in range(pin) for j in range(n)]
        po = [j * pout + p for p in range(pout) for j in range(n)]
        return LTIModel(A, B[:, pi], C[po], D[np.ix_(po, pi)], m.dt, m.where, m.in_key, m.in_what, m.out_key,
                        m.out_what, m.source + f" (one per actuator, x{n})")

    def _setup_specimen(self, spec: Specimen, n: int) -> None:
        w = self.where
        self._K = _spec_matrix(spec.stiffness, n, "specimen_stiffness", w)
        self._Cs = _spec_matrix(spec.damping, n, "specimen_damping", w)
        self._Ms = _spec_matrix(spec.mass, n, "specimen_mass", w)
        self._law = None
        law = spec.law
        if law is not None:
            if self._K is not None:
                raise ConfigError(f"{w}specimen_stiffness: the restoring law gives the stiffness; set one of them")
            if isinstance(law, _laws.Linear):
                self._K = _spec_matrix(np.asarray(law.k, float) if law.k.size > 1 else float(law.k[0]), n,
                                       "specimen_law", w)
            else:
                self._law = _law_arrays(law, n, w)

    def _check_relative_degree(self) -> None:
        """The conditions under which the force is a function of the state (module docstring)."""
        w = self.where
        A, Bq, Bf, C = self._Am, self._Bq, self._Bf, self._Cx
        if self._Cs is None and self._Ms is None:
            return
        if not self.model.continuous:
            key = "specimen_damping" if self._Cs is not None else "specimen_mass"
            raise ConfigError(f"{w}{key}: the velocity and acceleration of the specimen need a continuous model "
                              f"(the model is discrete, dt = {self.model.dt:g})")
        key = "specimen_damping" if self._Cs is not None else "specimen_mass"
        nA = max(np.linalg.norm(A), 1e-300)
        nC, nBq, nBf = np.linalg.norm(C), np.linalg.norm(Bq), np.linalg.norm(Bf)
        if not _is_zero(self._Dq, 1.0) or not _is_zero(self._Df, 1.0):
            raise ConfigError(f"{w}{key} needs a model without feedthrough (D = 0): x would jump with the command")
        CB = C @ Bq
        if not _is_zero(CB, nC * nBq):
            raise ConfigError(f"{w}{key} needs a model whose velocity does not jump with a held command: C·B = "
                              f"{np.max(np.abs(CB)):.3g} != 0 (relative degree 1 from q to x)")
        if self._Ms is not None:
            CAB = C @ A @ Bq
            if not _is_zero(CAB, nC * nA * nBq):
                raise ConfigError(f"{w}specimen_mass needs a model whose acceleration does not jump with a held "
                                  f"command: C·A·B = {np.max(np.abs(CAB)):.3g} != 0 (relative degree 2 from q to x)")
            if self.force_input:
                CBf = C @ Bf
                if not _is_zero(CBf, nC * nBf):
                    raise ConfigError(f"{w}specimen_mass needs a model whose velocity does not depend directly on the "
                                      f"force: C·B_f = {np.max(np.abs(CBf)):.3g} != 0 (the force's derivative would "
                                      "enter)")

    def _closed_loop(self, K):
        """Continuous (or discrete) closed loop with inputs [q; r]: (A, Bq, Br, Cx, Dx, Cf, Dfq, Fr)."""
        w = self.where
        A, Bq, Bf, C, Dq, Df = self._Am, self._Bq, self._Bf, self._Cx, self._Dq, self._Df
        n, nz = self.n_act, A.shape[0]
        Fx = np.zeros((n, nz))
        Fq = np.zeros((n, n))
        Ff = np.zeros((n, n))
        if K is not None:
            Fx += K @ C
            Fq += K @ Dq
            Ff += K @ Df
        if self._Cs is not None:
            Fx += self._Cs @ C @ A
            Fq += self._Cs @ C @ Bq
            Ff += self._Cs @ C @ Bf
        if self._Ms is not None:
            Fx += self._Ms @ C @ A @ A
            Fq += self._Ms @ C @ A @ Bq
            Ff += self._Ms @ C @ A @ Bf
        I_F = np.eye(n) - Ff
        if np.linalg.cond(I_F) > 1e12:
            raise ConfigError(f"{w}force_input: the closed loop through the specimen is singular (I - F_f is not "
                              "invertible: the specimen's force would cancel the actuator's own reaction)")
        G = np.linalg.inv(I_F)
        Acl = A + Bf @ G @ Fx
        Bqcl = Bq + Bf @ G @ Fq
        Brcl = Bf @ G
        Cx = C + Df @ G @ Fx
        Dx = Dq + Df @ G @ Fq
        return Acl, Bqcl, Brcl, Cx, Dx, G @ Fx, G @ Fq, G

    def _build(self) -> None:
        w = self.where
        m = self.model
        n = self.n_act
        if not m.continuous and abs(m.dt - self.dt) > 1e-9 * self.dt:
            raise ConfigError(f"{m.where or w}dt = {m.dt:g} s: a discrete model must be sampled at the loop's dt = "
                              f"{self.dt:g} s")
        if not m.continuous and self.force_input and not self.specimen.empty:
            raise ConfigError(f"{w}force_input: the closed loop through the specimen needs a continuous model (the "
                              f"model is discrete, dt = {m.dt:g})")
        self._check_relative_degree()
        if self._law is not None and self.force_input and not (_is_zero(self._Dq, 1.0) and _is_zero(self._Df, 1.0)):
            raise ConfigError(f"{w}specimen_law with force_input needs a model without feedthrough (D = 0)")
        K = self._K
        Acl, Bq, Br, Cx, Dx, Cf, Dfq, Fr = self._closed_loop(K)
        if self._Cfm is not None:  # the model's own force outputs
            Cf, Dfq = self._Cfm, self._Dfm
        if self._law is None and K is None and self._Cs is None and self._Ms is None and self._Cfm is None:
            Cf, Dfq = np.zeros_like(Cf), np.zeros_like(Dfq)
        self._cl = (Acl, Bq, Br, Cx, Dx, Cf, Dfq, Fr)
        nz = Acl.shape[0]
        ramp = m.continuous and self.discretization == "foh"
        self._ramp = ramp
        if self._law is None:
            if m.continuous:
                Phi, G1, G2, _ = discretize(Acl, Bq, np.zeros((nz, 0)), self.dt, self.discretization)
            else:
                Phi, G1, G2 = Acl, Bq, np.zeros_like(Bq)
            Cy = np.vstack([Cx, Cf])
            Dy = np.vstack([Dx, Dfq])
            if ramp:  # state [z; q_prev]: z+ = Phi z + (G1 - G2) q_prev + G2 q, q_prev+ = q; reading with q = q_prev+
                Ad = np.block([[Phi, G1 - G2], [np.zeros((n, nz)), np.zeros((n, n))]])
                Bd = np.vstack([G2, np.eye(n)])
                Cy = np.hstack([Cy, Dy])
                Dy = np.zeros_like(Dy)
            else:
                Ad, Bd = Phi, G1
            self._Ad, self._Bd = np.ascontiguousarray(Ad), np.ascontiguousarray(Bd)
            self._Cy, self._Dy = Cy, Dy
            sel = [*range(n), *range(n, 2 * n), *range(n), *range(n), *range(n, 2 * n)]
            self._Cout = np.ascontiguousarray(Cy[sel])
            self._Dout = np.ascontiguousarray(Dy[sel])
            self._z = np.zeros(Ad.shape[0])
            self._tmp = np.zeros(Ad.shape[0])
        else:
            code, P, S, k0, max_iter, tol = self._law
            self._code, self._P, self._S, self._k0 = code, P, S, k0
            self._max_iter, self._tol = int(max_iter), float(tol)
            if self.force_input:
                nsub, h = self.substeps, self.dt / self.substeps
            else:  # no feedback of the force: the law is evaluated at the samples, exactly
                nsub, h = 1, self.dt
                Br = np.zeros_like(Br)
            if m.continuous:
                Phi, G1, G2, Gr = discretize(Acl, Bq, Br, h, self.discretization)
            else:
                Phi, G1, G2, Gr = Acl, Bq, np.zeros_like(Bq), np.zeros_like(Br)
            self._nsub = nsub
            self._mats = tuple(np.ascontiguousarray(a) for a in (Phi, G1, G2, Gr, Cx, Dx, Cf, Dfq, Fr))
            self._z = np.zeros(nz)
            self._tmp = np.zeros(nz)
            self._qprev = np.zeros(n)
            self._qa = np.zeros(n)
            self._qb = np.zeros(n)
            self._x = np.zeros(n)
            self._r = np.zeros(n)
            self._kt = np.zeros(n)

    # ---- the contract --------------------------------------------------------------------------------------------

    def reset(self) -> None:
        """At rest at home (zero state, virgin law), first reading taken (all zero)."""
        self._z[:] = 0.0
        self._out[:] = 0.0
        if self._law is not None:
            self._S[:] = 0.0
            self._qprev[:] = 0.0
            self._x[:] = 0.0
            self._r[:] = 0.0

    def step(self, q: np.ndarray) -> None:
        """Apply the commands q over one step; the readings of the next sample are in lvdt, sensors, load_cells."""
        if self._law is None:
            _lin_step(self._Ad, self._Bd, self._Cout, self._Dout, self._z, self._tmp, q, self._out)
        else:
            Phi, G1, G2, Gr, Cx, Dx, Cf, Df, Fr = self._mats
            _law_step(Phi, G1, G2, Gr, Cx, Dx, Cf, Df, Fr, self._z, self._tmp, q, self._qprev, self._qa, self._qb,
                      self._nsub, self._ramp, self._code, self._P, self._S, self._max_iter, self._tol, self._x,
                      self._r, self._kt, self._out)

    def monitors(self) -> dict[str, Monitor]:
        """The true displacement and specimen force (before any DAQ)."""
        return {
            "true_displacement": Monitor(self.displacement, self.actuators, "true actuator displacement (LTI plant, "
                                         "before the DAQ)"),
            "true_force": Monitor(self.force, self.load_cell_channels, "true specimen force per actuator (LTI plant, "
                                  "before the DAQ)"),
        }

    # ---- design time ---------------------------------------------------------------------------------------------

    def lti(self, strokes_only: bool = False):
        """python-control discrete StateSpace from q to [x; f] (``strokes_only``: to x), sampled at dt: its output
        at sample k is the reading the loop sees at step k (after ``step(q_k-1)``). With a restoring law: the
        linearization about the virgin state (initial stiffness k0), closed exactly (no sub-step lag)."""
        import control

        n = self.n_act
        if self._law is None:
            Ad, Bd, Cy, Dy = self._Ad, self._Bd, self._Cy, self._Dy
        else:
            Acl, Bq, _, Cx, Dx, Cf, Dfq, _ = self._closed_loop(np.diag(self._k0))
            if self.model.continuous:
                Phi, G1, G2, _ = discretize(Acl, Bq, np.zeros((Acl.shape[0], 0)), self.dt, self.discretization)
            else:
                Phi, G1, G2 = Acl, Bq, np.zeros_like(Bq)
            nz = Acl.shape[0]
            Cy, Dy = np.vstack([Cx, Cf]), np.vstack([Dx, Dfq])
            if self._ramp:
                Ad = np.block([[Phi, G1 - G2], [np.zeros((n, nz + n))]])
                Bd = np.vstack([G2, np.eye(n)])
                Cy, Dy = np.hstack([Cy, Dy]), np.zeros_like(Dy)
            else:
                Ad, Bd = Phi, G1
        if np.any(Dy != 0.0):  # reading at step k = Cy z_k + Dy q_k-1: keep the last command as a state
            nz = Ad.shape[0]
            Ad = np.block([[Ad, np.zeros((nz, n))], [np.zeros((n, nz + n))]])
            Bd = np.vstack([Bd, np.eye(n)])
            Cy = np.hstack([Cy, Dy])
            Dy = np.zeros_like(Dy)
        names_in = [f"q_{a}" for a in self.actuators.names]
        names_out = [f"s_{a}" for a in self.actuators.names] + [f"f_{c}" for c in self.load_cell_channels.names]
        if strokes_only:
            Cy, Dy, names_out = Cy[:n], Dy[:n], names_out[:n]
        return control.ss(Ad, Bd, Cy, Dy, self.dt, inputs=names_in, outputs=names_out)

    def design_model(self):
        """The model a compensator design uses: :meth:`lti` restricted to q -> strokes x (n_act outputs)."""
        return self.lti(strokes_only=True)


# --------------------------------------------------------------------------------------------------------------------
# option table and factory


def _any_numbers(what: str, lo: float | None = None, matrix: bool = True):
    """Validator: a number, a list of numbers or (``matrix``) rows of numbers; returned unchanged."""
    def check(value, full):
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{full} must be {what}") from None
        if isinstance(value, bool) or arr.ndim > (2 if matrix else 1) or (arr.ndim and arr.size == 0):
            raise ConfigError(f"{full} must be {what}")
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"{full} has non-finite entries")
        if lo is not None and np.any(arr < lo):
            raise ConfigError(f"{full} must be >= {lo:g}")
        return value
    return check


def _structure(key: str, kind: str, allow_complex: bool):
    def check(value, full):
        where = full[: -len(key)]
        _poly_or_grid(value, key, where, allow_complex, kind)
        return value
    return check


def _gain_check(value, full):
    if _scalar(value, full, False) is not None:
        return value
    _any_numbers("a number (SISO) or a matrix of gains (MIMO)")(value, full)
    return value


_SPEC = "a number (every actuator), one per actuator, or an n_act x n_act matrix"

#: a file key is resolved against the configuration file's folder where marths.config.Key supports it
_PATH = {"path": True} if "path" in getattr(Key, "__dataclass_fields__", {}) else {}

LTI_PLANT_KEYS: dict[str, Key] = {
    "file": Key("str", None, "model file: JSON or NPZ (keys A, B, C, D or num, den or zeros, poles, gain; optional "
                "dt) or MATLAB .mat (A, B, C, D or num, den or zeros, poles, gain); replaces the inline model",
                optional=True, **_PATH),
    "A": Key("matrix", None, "state matrix of the model (n x n)", optional=True),
    "B": Key("matrix", None, "input matrix (n x n_inputs: n_act, or 2 n_act [q; f] with force_input)",
             optional=True),
    "C": Key("matrix", None, "output matrix (n_outputs x n: n_act displacements, or 2 n_act [x; f])", optional=True),
    "D": Key("matrix", None, "feedthrough matrix (default zero)", optional=True),
    "num": Key("any", None, "transfer-function numerator(s), highest power first: one list (SISO) or num[i][j] "
               "(output i, input j)", optional=True, validate=_structure("num", "coefficients", False)),
    "den": Key("any", None, "denominator(s): one list (SISO, or common to every entry) or den[i][j]",
               optional=True, validate=_structure("den", "coefficients", False)),
    "zeros": Key("any", None, "zeros: one list (SISO) or zeros[i][j]; complex roots as \"-50+63j\" or {re, im}",
                 optional=True, validate=_structure("zeros", "roots", True)),
    "poles": Key("any", None, "poles: one list (SISO, or common) or poles[i][j]", optional=True,
                 validate=_structure("poles", "roots", True)),
    "gain": Key("any", None, "gain: a number (SISO) or a matrix gain[i][j]", optional=True, validate=_gain_check),
    "roots_unit": Key("str", "rad/s", "unit of zeros and poles of a continuous model (Hz: multiplied by 2 pi)",
                      choices=("rad/s", "Hz")),
    "dt": Key("float", None, "sample time of a discrete model, s (must be the loop's dt); unset: continuous",
              0.0, 1.0, lo_open=True, optional=True),
    "discretization": Key("str", "zoh", "discretization of a continuous model at the loop dt: zoh (exact for the "
                          "held command) or foh (exact for a command ramping over the step)", choices=("zoh", "foh")),
    "force_input": Key("bool", False, "the model's inputs are [q; f] and the specimen's force is fed back "
                       "(control-structure interaction); false: the specimen is inside the model"),
    "specimen_stiffness": Key("any", None, f"specimen stiffness K: {_SPEC} (the law's k with a nonlinear law)",
                              optional=True, validate=_any_numbers(_SPEC)),
    "specimen_damping": Key("any", None, f"specimen damping C: {_SPEC}", optional=True,
                            validate=_any_numbers(_SPEC)),
    "specimen_mass": Key("any", None, f"specimen mass M: {_SPEC}", optional=True, validate=_any_numbers(_SPEC)),
    "specimen_law": Key("str", "linear", "specimen restoring force: linear (specimen_stiffness) or a hysteretic law "
                        "of marths.substructure.laws, one element per actuator",
                        choices=("linear", "bilinear", "bouc-wen")),
    "specimen_yield_force": Key("any", None, "yield force fy of the bilinear / Bouc-Wen law (one, or one per "
                                "actuator)", optional=True, validate=_any_numbers("a number > 0 or a list",
                                                                                  0.0, False)),
    "specimen_post_yield_ratio": Key("float", 0.05, "post-yield stiffness ratio alpha of the bilinear / Bouc-Wen law",
                                     0.0, 1.0, hi_open=True),
    "specimen_bw_beta": Key("float", 0.5, "Bouc-Wen beta", -10.0, 10.0),
    "specimen_bw_gamma": Key("float", 0.5, "Bouc-Wen gamma", -10.0, 10.0),
    "specimen_bw_n": Key("float", 1.0, "Bouc-Wen exponent n", 1.0, 20.0),
    "substeps": Key("int", 10, "internal sub-steps per loop step for a hysteretic law with force input (the law's "
                    "force lags by one sub-step)", 1, 1000),
}

_MODEL_KEYS = (("A", "B", "C", "D"), ("num", "den"), ("zeros", "poles", "gain"))


def _model_from_options(opts: dict, where: str) -> LTIModel:
    given = [k for group in _MODEL_KEYS for k in group if opts.get(k) is not None]
    if opts.get("file") is not None:
        if given:
            raise ConfigError(f"{where}file: give the model in a file or inline, not both (also set: "
                              f"{', '.join(given)})")
        from .model_files import load_model

        hz = opts.get("roots_unit", "rad/s") == "Hz"
        m = load_model(opts["file"], 2.0 * np.pi if hz else 1.0)
        if opts.get("dt") is not None:
            if m.dt is not None and abs(m.dt - opts["dt"]) > 1e-12 * opts["dt"]:
                raise ConfigError(f"{where}dt = {opts['dt']:g} differs from the file's dt = {m.dt:g}")
            m.dt = float(opts["dt"])
        return m
    groups = [g for g in _MODEL_KEYS if any(opts.get(k) is not None for k in g)]
    if not groups:
        raise ConfigError(f"{where.rstrip('.')}: no model (give A, B, C (D) or num, den or zeros, poles, gain or "
                          "file)")
    if len(groups) > 1:
        raise ConfigError(f"{where.rstrip('.')}: give one model, not several (set: {', '.join(given)})")
    g = groups[0]
    for k in g:
        if opts.get(k) is None and k != "D":
            given_keys = ", ".join(where + x for x in g if opts.get(x) is not None)
            raise ConfigError(f"{where}{k} must be set with {given_keys}")
    dt = opts.get("dt")
    if g[0] == "A":
        return LTIModel.from_ss(opts["A"], opts["B"], opts["C"], opts.get("D"), dt, where)
    if g[0] == "num":
        return LTIModel.from_tf(opts["num"], opts["den"], dt, where)
    scale = 1.0
    if opts.get("roots_unit", "rad/s") == "Hz":
        if dt is not None:
            raise ConfigError(f"{where}roots_unit = 'Hz' applies to a continuous model (dt is set)")
        scale = 2.0 * np.pi
    return LTIModel.from_zpk(opts["zeros"], opts["poles"], opts["gain"], dt, where, scale)


def specimen_from_options(opts: dict, n: int, where: str) -> Specimen:
    """The :class:`Specimen` of an option table (LTI_PLANT_KEYS) for n actuators."""
    law_name = opts.get("specimen_law", "linear")
    law = None
    stiffness = opts.get("specimen_stiffness")
    if law_name != "linear":
        if stiffness is None:
            raise ConfigError(f"{where}specimen_stiffness must be set for specimen_law = '{law_name}' (the law's k)")
        if np.ndim(stiffness) > 1:
            raise ConfigError(f"{where}specimen_stiffness must be one value or one per actuator for specimen_law = "
                              f"'{law_name}' (the law acts on each actuator)")
        fy = opts.get("specimen_yield_force")
        if fy is None:
            raise ConfigError(f"{where}specimen_yield_force must be set for specimen_law = '{law_name}'")
        for key, val in (("specimen_stiffness", stiffness), ("specimen_yield_force", fy)):
            size = np.size(val)
            if size not in (1, n):
                raise ConfigError(f"{where}{key} has {size} entries, the setup has {n} actuators")
        alpha = opts.get("specimen_post_yield_ratio", 0.05)
        if law_name == "bilinear":
            law = _laws.Bilinear(stiffness, fy, alpha, size=n)
        else:
            law = _laws.BoucWen(stiffness, fy, alpha, opts.get("specimen_bw_beta", 0.5),
                                opts.get("specimen_bw_gamma", 0.5), opts.get("specimen_bw_n", 1.0), size=n)
        stiffness = None
    return Specimen(stiffness=stiffness, damping=opts.get("specimen_damping"), mass=opts.get("specimen_mass"),
                    law=law)


def lti_plant_factory(options: dict, ctx) -> LTIPlant:
    """Registry factory: the [plant.lti] table -> :class:`LTIPlant` with the setup's declarations and ctx.dt."""
    where = "plant.lti."
    opts = check_options(LTI_PLANT_KEYS, options, where.rstrip("."))
    model = _model_from_options(opts, where)
    setup = ctx.setup
    actuators = getattr(setup, "actuators", None)
    if actuators is None:
        raise ConfigError(f"{where.rstrip('.')}: the setup declares no actuators")
    n = len(actuators)
    sensors = getattr(setup, "sensor_channels", None)
    load_cells = getattr(setup, "load_cell_channels", None)
    for what, sig in (("sensor channels", sensors), ("load-cell channels", load_cells)):
        if sig is not None and len(sig) != n:
            raise ConfigError(f"{where.rstrip('.')}: the LTI plant measures one displacement and one force per "
                              f"actuator; the setup has {len(sig)} {what} for {n} actuators")
    specimen = specimen_from_options(opts, n, where)
    return LTIPlant(model, ctx.dt, actuators=actuators, sensor_channels=sensors, load_cell_channels=load_cells,
                    force_input=opts["force_input"], discretization=opts["discretization"], specimen=specimen,
                    substeps=opts["substeps"], where=where)
