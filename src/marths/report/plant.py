"""Figures of the physical plant (thesis Figures 5.11 and 7.20-7.22): the Cartesian response of the bare platform
against the stiff specimen, and the force-displacement relations of the specimen in a hybrid test."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..platform.geometry import CARTESIAN_DOFS
from .figures import _pyplot, save_figure


def plot_cartesian_frf(path, f_hz, H_bare, H_specimen) -> Path:
    """Figure like 5.11: |H| of the Cartesian response, bare platform against the stiff specimen (6x6 panels).

    ``H_bare``, ``H_specimen``: (nf, 6, 6) responses at ``f_hz`` in mm and rad, e.g. from
    :func:`marths.procedures.plant_check.cartesian_frf` with specimen "none" and "linear".
    """
    plt = _pyplot()
    f = np.asarray(f_hz, dtype=float)
    Hb, Hs = np.asarray(H_bare), np.asarray(H_specimen)
    unit = np.ones((6, 6))
    unit[3:, :] *= 180 / np.pi
    unit[:, 3:] *= np.pi / 180
    fig, ax = plt.subplots(6, 6, figsize=(15, 12), sharex=True)
    for i in range(6):
        for j in range(6):
            a = ax[i, j]
            a.loglog(f, np.abs(Hb[:, i, j]) * unit[i, j] + 1e-12, "k-", lw=1, label="bare platform")
            a.loglog(f, np.abs(Hs[:, i, j]) * unit[i, j] + 1e-12, "r-", lw=1, label="steel column (7.4)")
            a.set_ylim(1e-5 if i != j else 1e-2, 3 if i == j else 1)
            a.grid(True, which="both", lw=0.3)
            if i == 0:
                a.set_title(f"{CARTESIAN_DOFS[j]} cmd", fontsize=9)
            if j == 0:
                a.set_ylabel(f"{CARTESIAN_DOFS[i]} meas", fontsize=9)
            a.tick_params(labelsize=7)
    ax[0, 0].legend(fontsize=7)
    for a in ax[-1]:
        a.set_xlabel("f [Hz]", fontsize=8)
    fig.suptitle("Physical LBCB: Cartesian response |H| (translations mm, rotations deg), bare vs specimen")
    return save_figure(fig, path)


def plot_hysteresis(data: dict, path, title: str = "", yield_moment: float | None = None) -> Path:
    """Force-displacement relations of the specimen like Figures 7.20-7.22: f_x, m_y and f_z against u_x (true
    specimen force against the true pose, with the measured restoring force J^T tau in grey)."""
    plt = _pyplot()
    u = data["plant_pose"] if "plant_pose" in data else data["measured"]
    f = data.get("specimen_force", data["restoring_force"])
    fm = data["restoring_force"]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.4))
    panels = ((0, "f_x [kN]"), (4, "m_y [kN mm]"), (2, "f_z [kN]"))
    for a, (j, lab) in zip(ax, panels):
        a.plot(u[:, 0], fm[:, j], "-", color="orange", lw=1.6, alpha=0.6, label="measured (load cells, J^T tau)")
        a.plot(u[:, 0], f[:, j], "b-", lw=0.7, label="specimen (true)")
        a.set_xlabel("u_x [mm]")
        a.set_ylabel(lab)
        a.grid(True, lw=0.3)
    if yield_moment:
        for s in (-1, 1):
            ax[1].axhline(s * yield_moment, color="r", ls="--", lw=0.8)
        ax[1].text(0.02, 0.95, f"M_y = {yield_moment:.0f} kN mm (dashed)", transform=ax[1].transAxes, fontsize=8,
                   va="top")
    ax[0].legend(fontsize=7, loc="upper left")
    fig.suptitle(title or "Steel column: force-displacement relations")
    return save_figure(fig, path)
