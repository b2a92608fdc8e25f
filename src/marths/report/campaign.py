"""The summary figures of a campaign (marths campaign): box and strip plots of each index per compensator, the peak
response against the scale, and the fraction of stable runs per compensator."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import _pyplot, save_figure

#: the indices that get a box plot (others stay in the table); a benchmark's J criteria all do
BOX_INDICES = ("npae_pct", "nrmse_pct", "nrmse_peak_pct", "delay_ms", "peak_measured")


def campaign_figures(table, folder: Path, name: str, indices: list[str]) -> list[Path]:
    """Write the figures into ``folder`` (replacing the campaign's own earlier figures) and return their paths."""
    plt = _pyplot()
    ok = table[table["status"] == "completed"]
    comps = sorted(str(c) for c in table["compensator"].unique())
    out: list[Path] = []
    rng = np.random.default_rng(0)   # the strip plot's jitter only
    chosen = [k for k in indices if k in BOX_INDICES or k.startswith("J")]
    for k in chosen:
        data = [np.asarray(ok[ok["compensator"] == c][k], float) for c in comps]
        data = [v[np.isfinite(v)] for v in data]
        if not any(v.size for v in data):
            continue
        fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(comps), 4.0))
        pos = np.arange(1, len(comps) + 1)
        ax.boxplot([v if v.size else [np.nan] for v in data], positions=pos, widths=0.5, showfliers=False)
        for p, v in zip(pos, data):
            ax.plot(p + rng.uniform(-0.12, 0.12, v.size), v, "o", ms=3, alpha=0.6)
        ax.set_xticks(pos, comps)
        ax.set_ylabel(k)
        ax.set_title(f"{name}:\n{k} per compensator ({len(ok)} completed runs)", fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
        out.append(save_figure(fig, folder / f"{name}_box_{k}.png"))
    if "peak_measured" in ok.columns and "scale" in ok.columns:
        fig, ax = plt.subplots(figsize=(5.5, 4.0))
        for c in comps:
            g = ok[ok["compensator"] == c]
            ax.plot(100 * np.asarray(g["scale"], float), np.asarray(g["peak_measured"], float), "o", ms=4,
                    alpha=0.7, label=c)
        ax.set_xlabel("scale, % of PGA")
        ax.set_ylabel("peak measured response (DOF units)")
        ax.set_title(f"{name}: peak response against scale", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        out.append(save_figure(fig, folder / f"{name}_peak_vs_scale.png"))
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(comps), 3.6))
    frac = [float(np.mean(np.asarray(table[table["compensator"] == c]["stable"], bool))) for c in comps]
    ax.bar(range(len(comps)), frac, color="tab:green")
    for i, (c, f) in enumerate(zip(comps, frac)):
        n = int((table["compensator"] == c).sum())
        ax.text(i, f + 0.02, f"{100 * f:.0f} % of {n}", ha="center", fontsize=8)
    ax.set_xticks(range(len(comps)), comps)
    ax.set_ylim(0, 1.15)
    ax.set_ylabel("fraction of stable runs")
    ax.set_title(f"{name}: stable runs per compensator", fontsize=9)
    out.append(save_figure(fig, folder / f"{name}_stable_fraction.png"))
    return out
