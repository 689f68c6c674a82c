"""Figures of the command line's outputs (matplotlib, headless Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

__all__ = ["MODE_COLOURS", "plot_course"]

MODE_COLOURS = {"none": "#7f7f7f", "slip_aware": "#1f77b4", "oracle": "#2ca02c"}


def plot_course(summary: dict[str, Any], path: str | Path) -> None:
    """Crossing rate against the patch mu per mode, and mu_crit per mode as bars."""
    modes = summary["modes"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4), gridspec_kw={"width_ratios": [2, 1]})
    for mode, data in modes.items():
        cells = [c for c in data["grid"] if c["mu"] is not None and c["runs"]]
        if not cells:
            continue
        mus = [c["mu"] for c in cells]
        rate = [c["crossed"] / c["runs"] for c in cells]
        ax1.plot(mus, rate, "o-", color=MODE_COLOURS.get(mode), label=mode)
    ax1.set_xlabel("patch friction coefficient mu_p (1)")
    ax1.set_ylabel("share of seeds crossing without a fall (1)")
    ax1.set_ylim(-0.05, 1.05)
    ax1.grid(True, alpha=0.3)
    ax1.legend(title="reactions.mode")
    names = list(modes)
    crit = [modes[m]["mu_crit"] for m in names]
    bars = [c if c is not None else 0.0 for c in crit]
    ax2.bar(names, bars, color=[MODE_COLOURS.get(m, "#333") for m in names])
    for i, c in enumerate(crit):
        ax2.text(i, bars[i], "above grid" if c is None else f"{c:g}", ha="center", va="bottom")
    ax2.set_ylabel("mu_crit (1): lowest mu crossed in every seed")
    ax2.set_title("lower is better")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
