"""Tracking error indices, thesis eqs. (7.22)-(7.23), and cross-talk of the DOFs held at zero."""

from __future__ import annotations

import numpy as np


def npae(measured, target) -> float:
    """Normalized peak absolute error max|y - r| / max|r|, in percent, thesis eq. (7.22)."""
    measured, target = np.asarray(measured, float), np.asarray(target, float)
    return float(100.0 * np.max(np.abs(measured - target)) / np.max(np.abs(target)))


def nrmse(measured, target) -> float:
    """Normalized RMS error sqrt(mean((y - r)^2)) / |max(r) - min(r)|, in percent, thesis eq. (7.23)."""
    measured, target = np.asarray(measured, float), np.asarray(target, float)
    return float(100.0 * np.sqrt(np.mean((measured - target) ** 2)) / abs(np.max(target) - np.min(target)))


def rms_error(measured, target) -> np.ndarray:
    """RMS tracking error per column (same units as the signals)."""
    d = np.asarray(measured, float) - np.asarray(target, float)
    return np.sqrt(np.mean(d**2, axis=0))


def crosstalk_peak(measured, target, held=(1, 2, 3, 4, 5)) -> np.ndarray:
    """Peak |y - r| of the Cartesian DOFs held at zero (columns ``held``), in the signals' units."""
    d = np.asarray(measured, float)[:, list(held)] - np.asarray(target, float)[:, list(held)]
    return np.max(np.abs(d), axis=0)


def _out_unit(unit: str) -> str:
    """The unit a key reports in: degrees for rotations, else the signal's unit (file-name safe)."""
    return "deg" if unit == "rad" else "".join(c if c.isalnum() else "_" for c in unit) or "u"


def tracking_indices(measured, target, dofs, active=None) -> dict:
    """Tracking indices for any setup: NPAE and NRMSE of each active DOF (7.22)-(7.23), cross-talk peaks of the DOFs
    held at zero and RMS errors of every DOF, rotations reported in degrees.

    ``dofs`` is the setup's :class:`marths.blocks.Signals`; ``active`` the DOFs the substructure drives (default:
    those whose target moves). Keys: ``<dof>`` -> {"npae_pct", "nrmse_pct"}; ``crosstalk_peak`` and ``rms_error``
    -> {"<dof>_<unit>": value}.
    """
    measured, target = np.asarray(measured, float), np.asarray(target, float)
    n = len(dofs)
    if measured.shape != target.shape or measured.ndim != 2 or measured.shape[1] != n:
        raise ValueError(f"measured and target must be (samples, {n}) arrays")
    if active is None:
        active = [i for i in range(n) if measured.shape[0] > 1 and np.ptp(target[:, i]) > 0]
    else:
        active = [dofs.index(a) if isinstance(a, str) else int(a) for a in active]
    held = [i for i in range(n) if i not in active]
    rms = rms_error(measured, target) if measured.shape[0] else np.full(n, np.nan)
    ct = crosstalk_peak(measured, target, held) if held and measured.shape[0] else np.zeros(len(held))
    rot = dofs.rotational()
    conv = lambda i, v: float(np.degrees(v)) if rot[i] else float(v)  # noqa: E731
    key = lambda i: f"{dofs.names[i]}_{_out_unit(dofs.units[i])}"  # noqa: E731
    out = {dofs.names[i]: {"npae_pct": npae(measured[:, i], target[:, i]),
                           "nrmse_pct": nrmse(measured[:, i], target[:, i])} for i in active}
    out["crosstalk_peak"] = {key(i): conv(i, v) for i, v in zip(held, ct)}
    out["rms_error"] = {key(i): conv(i, rms[i]) for i in range(n)}
    return out


def tracking_summary(measured, target, interface_dof: int = 0) -> dict:
    """NPAE and NRMSE of the interface DOF, cross-talk peaks (mm, deg) and RMS errors (mm, deg) of all DOFs of the
    six-DOF platform (``measured`` and ``target`` are (n, 6) Cartesian arrays in mm and rad)."""
    from ..platform.signals import PLATFORM_DOFS

    return tracking_indices(measured, target, PLATFORM_DOFS, active=[interface_dof])
