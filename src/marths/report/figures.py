"""Figures of a hybrid test: synchronization subspace plot and time history of any DOF (thesis Figures 7.5-7.9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


pyplot = _pyplot


def save_figure(fig, path, dpi: int = 110) -> Path:
    """Lay out, write (creating the folder) and close a figure; returns the path."""
    plt = _pyplot()
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def dof_axis(dofs, dof) -> tuple[int, str, float]:
    """(column, axis label, scale) of a DOF given by index or name; rotations are shown in degrees.

    ``dofs`` is the setup's :class:`marths.blocks.Signals` (None: the six Cartesian DOFs of the platform).
    """
    if dofs is None:
        from ..platform.signals import PLATFORM_DOFS as dofs
    j = dofs.index(dof) if isinstance(dof, str) else int(dof)
    name, unit = dofs.names[j], dofs.units[j]
    if unit == "rad":
        return j, f"{name.upper()} (deg)", 180.0 / np.pi
    return j, f"{name.upper()} ({unit})" if unit else name.upper(), 1.0


def plot_ssp(data: dict, path: str | Path, title: str = "", dof=0, dofs=None) -> Path:
    """Synchronization subspace plot: measured vs target of one DOF with the perfect-tracking diagonal (Fig. 7.6)."""
    plt = _pyplot()
    dof, label, sc = dof_axis(dofs, dof)
    r, y = sc * data["target"][:, dof], sc * data["measured"][:, dof]
    lim = 1.05 * max(np.max(np.abs(r)), np.max(np.abs(y)), 1e-9)
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot([-lim, lim], [-lim, lim], "k--", lw=1, label="Perfect tracking")
    ax.plot(r, y, lw=0.8, label="Test")
    ax.set(xlim=(-lim, lim), ylim=(-lim, lim), xlabel=f"Target {label}", ylabel=f"Measured {label}", aspect="equal",
           title=title or "Synchronization subspace plot")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def plot_ssp_comparison(results: dict, path: str | Path, title: str = "", dof=0, dofs=None) -> Path:
    """Side-by-side synchronization subspace plots of several runs ({label: data}), as thesis Figure 7.6."""
    plt = _pyplot()
    dof, axis, sc = dof_axis(dofs, dof)
    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 4.9), squeeze=False)
    lim = 1.05 * sc * max(max(np.max(np.abs(d["target"][:, dof])), np.max(np.abs(d["measured"][:, dof])))
                          for d in results.values())
    for ax, (label, d) in zip(axes[0], results.items()):
        ax.plot([-lim, lim], [-lim, lim], "k--", lw=1, label="Perfect tracking")
        ax.plot(sc * d["target"][:, dof], sc * d["measured"][:, dof], lw=0.7, label="Test")
        ax.set(xlim=(-lim, lim), ylim=(-lim, lim), xlabel=f"Target {axis}", ylabel=f"Meas {axis}", aspect="equal",
               title=label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_time_history(data: dict, path: str | Path, title: str = "", dof=0, dofs=None) -> Path:
    """Time history of one DOF: target, command and measured, with a close-up of the largest peak (Figure 7.9)."""
    plt = _pyplot()
    dof, label, sc = dof_axis(dofs, dof)
    t = data["time"]
    r, u, y = sc * data["target"][:, dof], sc * data["command"][:, dof], sc * data["measured"][:, dof]
    fig, (ax, az) = plt.subplots(2, 1, figsize=(9, 6))
    for a in (ax, az):
        a.plot(t, r, "k", lw=1.0, label="Target")
        a.plot(t, u, "C1", lw=0.8, label="Command")
        a.plot(t, y, "C0--", lw=0.8, label="Measured")
        a.set(xlabel="Time (s)", ylabel=label)
        a.grid(True, alpha=0.3)
    if len(t):
        k = int(np.argmax(np.abs(r)))
        win = (t >= t[k] - 0.4) & (t <= t[k] + 0.4)
        lo = min(r[win].min(), u[win].min(), y[win].min())
        hi = max(r[win].max(), u[win].max(), y[win].max())
        pad = 0.05 * (hi - lo + 1e-12)
        az.set_xlim(t[k] - 0.4, t[k] + 0.4)
        az.set_ylim(lo - pad, hi + pad)
        az.set_title("close-up of the largest peak", fontsize=9)
    ax.set_title(title or label.split(" ")[0])
    ax.legend(loc="upper right", ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
