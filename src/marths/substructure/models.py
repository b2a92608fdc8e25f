"""Structural models of the numerical substructure (thesis Section 2.1, eqs. 2.1-2.12, 7.5-7.17).

A :class:`StructuralModel` is the discretized reference or numerical structure

    M u'' + C u' + r(u) = p - L f_if,        p = -M_g iota ug''                                (2.1), (2.10)
    r(u) = K u + B^T s(B u)                  (linear part K, restoring law s on the deformations d = B u)

with the interface forces f_if measured on the experimental substructure entering at the interface DOFs
(L = the n x n_if scatter matrix of ``interface_dofs``, eq. 2.10 with g_b^N = -g_b^E, eq. 2.9).

Ground motion: ``iota`` is (n,) for one ground component or (n, n_g) for n_g <= 3 components (ug'' then has n_g
entries); ``ground_mass`` M_g is M itself by default. A numerical substructure cut from a reference structure
(:func:`partition`) carries the REFERENCE mass as M_g: the specimen on the fixed base of the laboratory does not
develop the ground inertia -M^E iota ug'' of its own mass, so the numerical part has to apply it (p^N of 2.10 is the
reference's p, while M^N = M - L M^E L^T).

Interface and the platform's Cartesian DOFs (compatibility 2.6, equilibrium 2.9)
-------------------------------------------------------------------------------
``cartesian_map`` is T, an (n_if, 6) matrix; Cartesian order (ux, uy, uz, rx, ry, rz) at the motion center:

    target_cart = T^T u_if         (the displacement commanded to the platform, 2.6)
    f_if        = T f_cart         (the measured Cartesian force, brought to the interface DOFs, 2.9)

T is the same matrix both ways, so the work f_cart . target_cart = f_if . u_if is preserved. A selection -- each
interface DOF drives one Cartesian DOF -- is given as a list of Cartesian indices (``[0]``: the interface DOF is
u_x, the Chapter 7 test) and becomes the 0/1 matrix T[i, c_i] = 1; any other (n_if, 6) matrix is a transformation
(for instance a rotated interface direction). One, several or all six Cartesian DOFs can be interface DOFs;
the Cartesian DOFs no interface DOF drives are commanded to zero.

Restoring laws and topology
---------------------------
``law`` (from :mod:`.laws`) acts on element deformations d = B u: ``B = None`` one element per DOF (d = u);
``B = "chain"`` a shear building, d_0 = u_0, d_i = u_i - u_{i-1} (story drifts), with story forces assembled as
r_i = s_i - s_{i+1}; or any (n_el, n) matrix. The chain is evaluated by numba kernels in O(n) and its tangent
B^T diag(k_t) B is tridiagonal, which the integrators exploit (see :mod:`.integrators`).

Modules: :mod:`.matrices` (the chain kernels, the Cartesian map, the checks of the matrices, natural frequencies,
damping), :mod:`.structural_model` (:class:`StructuralModel`), :mod:`.partition` (:class:`Partition`,
:func:`partition`), :mod:`.chapter7` (:func:`sdof_chapter7`); this module has the constructors
(:func:`shear_building`, :func:`from_matrices`) and re-exports the others' names.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .chapter7 import sdof_chapter7
from .laws import RestoringLaw
from .matrices import (_iota, _positive_definite, _square, _symmetric, cartesian_matrix, chain_assemble,  # noqa: F401
                       chain_assemble_add, chain_deformation, chain_matrix, chain_stiffness, modal_damping,
                       natural_frequencies, rayleigh_damping)
from .partition import Partition, partition
from .structural_model import StructuralModel

__all__ = ["StructuralModel", "Partition", "shear_building", "from_matrices", "rayleigh_damping",
           "modal_damping", "partition", "sdof_chapter7", "cartesian_matrix", "natural_frequencies"]


# ------------------------------------------------------------------------------------------------ constructors
def shear_building(n_stories: int, m=1.0, k=1.0, zeta=0.05, *, law: RestoringLaw | None = None,
                   damping: str = "rayleigh", modes=(1, 2), interface_dofs=(0,), cartesian_map=None,
                   iota=None, name: str | None = None) -> StructuralModel:
    """An n-story shear building: floor masses ``m`` (scalar or per floor, kN s^2/mm), story stiffness ``k``.

    Floor i (0 = first floor) is DOF i. Linear by default: K tridiagonal, K_ii = k_i + k_{i+1}, K_i,i+1 = -k_{i+1}.
    With ``law`` (one element per story, acting on the story drifts; ``k`` is then ignored and the law's initial
    stiffness is used) the model is nonlinear with the chain topology.
    ``damping``: ``"rayleigh"`` (ratio ``zeta`` at the modes ``modes``, 1-based; the first mode only for one story),
    ``"modal"`` (``zeta`` in every mode; C becomes a full matrix) or ``"none"``. Rayleigh damping uses the initial
    stiffness. The interface defaults to the first floor driving the Cartesian u_x.
    """
    n = int(n_stories)
    if n < 1:
        raise ConfigError(f"n_stories = {n_stories!r} must be >= 1")
    mm = np.broadcast_to(np.asarray(m, float), (n,)).copy()
    if np.any(mm <= 0):
        raise ConfigError("floor masses must be > 0")
    M = np.diag(mm)
    if law is None:
        kk = np.broadcast_to(np.asarray(k, float), (n,)).copy()
        if np.any(kk <= 0):
            raise ConfigError("story stiffnesses must be > 0")
        K = chain_stiffness(kk)
        K0, Kl = K, K
    else:
        if law.size != n:
            raise ConfigError(f"law has {law.size} stories, expected {n}")
        K0 = chain_stiffness(law.k0)
        Kl = np.zeros((n, n))
    if damping == "rayleigh":
        md = [int(i) for i in modes]
        w = natural_frequencies(M, K0, max(md), vectors=False)[0]
        sel = [w[min(i, n) - 1] for i in md]
        C = rayleigh_damping(M, K0, zeta, np.array(sel) / (2 * np.pi))
    elif damping == "modal":
        C = modal_damping(M, K0, zeta)
    elif damping in ("none", None):
        C = np.zeros((n, n))
    else:
        raise ConfigError(f"damping = {damping!r}: expected 'rayleigh', 'modal' or 'none'")
    return StructuralModel(M, Kl, C, law=law, B="chain" if law is not None else None, iota=iota,
                           interface_dofs=interface_dofs, cartesian_map=cartesian_map,
                           name=name or f"{n}-story shear building")


def _load_csv(path: Path) -> np.ndarray:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"matrix file '{path}' is not a UTF-8 text file") from None
    except OSError as exc:
        raise ConfigError(f"matrix file '{path}' cannot be read: {exc.strerror or exc}") from None
    rows = []
    for lineno, line in enumerate(text.splitlines(), 1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        tokens = [t for t in s.replace(";", ",").replace("\t", ",").split(",")] if "," in s or ";" in s or \
            "\t" in s else s.split()
        try:
            rows.append([float(t) for t in tokens if t.strip() != ""])
        except ValueError:
            bad = next(t for t in tokens if not _is_float(t))
            raise ConfigError(f"matrix file '{path}' line {lineno}: {bad.strip()!r} is not a number") from None
        if len(rows[-1]) != len(rows[0]):
            raise ConfigError(f"matrix file '{path}' line {lineno}: {len(rows[-1])} columns, expected "
                              f"{len(rows[0])}")
    if not rows:
        raise ConfigError(f"matrix file '{path}' is empty")
    return np.array(rows, dtype=float)


def _is_float(t: str) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def from_matrices(path: str | os.PathLike, *, zeta: float | None = None, freqs_hz=None, iota=None,
                  interface_dofs=(0,), cartesian_map=None, name: str | None = None) -> StructuralModel:
    """A linear model from M, K (and optionally C, iota) in an ``.npz`` file or a folder of CSV files.

    NPZ: arrays ``M``, ``K``, optional ``C``, optional ``iota``. Folder: ``M.csv``, ``K.csv``, optional ``C.csv``,
    optional ``iota.csv`` (comma, semicolon, tab or space separated; ``#`` starts a comment). M may be a row of lumped
    masses; iota is n values (one ground component) or an n x n_g matrix (n_g <= 3 components, one per column).
    Without C, ``zeta`` gives Rayleigh damping at ``freqs_hz`` (default the first two modes); neither: C = 0.
    Every problem is a one-line :class:`~marths.errors.ConfigError` naming the file.
    """
    p = Path(path)
    disp = os.fspath(path)
    if not p.exists():
        raise ConfigError(f"structure file '{disp}' not found (an .npz file or a folder with M.csv and K.csv)")
    arrays: dict[str, np.ndarray] = {}
    where: dict[str, str] = {}
    if p.is_dir():
        for key in ("M", "K", "C", "iota"):
            f = p / f"{key}.csv"
            if f.is_file():
                arrays[key] = _load_csv(f)
                where[key] = f" in '{f}'"
            elif key in ("M", "K"):
                raise ConfigError(f"structure folder '{disp}' has no {key}.csv")
    else:
        try:
            with np.load(p, allow_pickle=False) as z:
                for key in ("M", "K", "C", "iota"):
                    if key in z.files:
                        arrays[key] = np.asarray(z[key], dtype=float)
                        where[key] = f" in '{disp}'"
        except (ValueError, OSError, EOFError) as exc:
            raise ConfigError(f"structure file '{disp}' is not a readable .npz file ({exc})") from None
        except TypeError as exc:
            raise ConfigError(f"structure file '{disp}': an array is not numeric ({exc})") from None
        for key in ("M", "K"):
            if key not in arrays:
                raise ConfigError(f"structure file '{disp}' has no array '{key}' (keys M, K and optional C, iota)")
    M = arrays["M"]
    if M.ndim == 2 and 1 in M.shape and M.shape != (1, 1):
        M = M.ravel()
    M = _square("M", M, where=where["M"])
    n = M.shape[0]
    K = _square("K", arrays["K"], n, where["K"])
    _symmetric("M", M, where["M"])
    _symmetric("K", K, where["K"])
    _positive_definite("M", M, where["M"])
    _positive_definite("K", K, where["K"], semi=True)
    if "C" in arrays:
        C = _square("C", arrays["C"], n, where["C"])
        _symmetric("C", C, where["C"])
        _positive_definite("C", C, where["C"], semi=True)
    elif zeta is not None:
        C = rayleigh_damping(M, K, zeta, freqs_hz)
    else:
        C = np.zeros((n, n))
    if iota is None and "iota" in arrays:
        iota = _iota(arrays["iota"], n, where["iota"])  # (n,) or (n, n_g): one column per ground component
    return StructuralModel(M, K, C, iota=iota, interface_dofs=interface_dofs, cartesian_map=cartesian_map,
                           name=name or p.stem)
