"""The population's figures (matplotlib, Agg, PNG): the f_max histogram, f_max against each parameter, the indices."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from finger_tap.population.analysis import EXPERIMENTAL_BAND
from finger_tap.population.space import ParameterSpace

BAND = {"color": "tab:green", "alpha": 0.2, "label": "experimental 6.25-6.6 Hz"}


def figure_histogram(y: np.ndarray, paper: float | None, path: Path) -> None:
    """Histogram of f_max (Hz), the experimental band shaded, the paper's subject marked."""
    y = y[np.isfinite(y)]
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.hist(y, bins="auto" if len(y) > 1 else 1, color="tab:blue", edgecolor="white")
    ax.axvspan(*EXPERIMENTAL_BAND, **BAND)
    if paper is not None:
        ax.axvline(paper, color="black", ls="--", label=f"paper's subject ({paper:.2f} Hz)")
    ax.set(xlabel="f_max: highest frequency before the first muscle saturates (Hz)", ylabel="subjects",
           title=f"Maximum tapping frequency over {len(y)} subjects")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_scatter(space: ParameterSpace, matrix: np.ndarray, y: np.ndarray, paper: float | None, path: Path) -> None:
    """f_max against each parameter, the reference value and the paper's subject marked."""
    n = len(space.parameters)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.8 * rows), squeeze=False, sharey=True)
    for i, p in enumerate(space.parameters):
        ax = axes[i // cols][i % cols]
        ax.scatter(matrix[:, i], y, s=12, alpha=0.7, color="tab:blue")
        ax.axhspan(*EXPERIMENTAL_BAND, color=BAND["color"], alpha=BAND["alpha"])
        if paper is not None:
            ax.plot([p.reference], [paper], marker="*", color="black", ms=11, ls="none")
        ax.set_xlabel(f"{p.name} ({p.unit})" if p.unit else p.name, fontsize=8)
        if i % cols == 0:
            ax.set_ylabel("f_max (Hz)")
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].axis("off")
    fig.suptitle("f_max against each parameter (star: the paper's subject; band: experiments)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_indices(sensitivity: dict[str, Any], spearman: dict[str, dict[str, float | None]], order: list[str],
                   path: Path) -> None:
    """The sensitivity indices as bars (Morris mu* and sigma, or Sobol S1 and ST, with CIs) and Spearman's rho."""
    indices = sensitivity.get("indices")
    panels = 2 if indices else 1
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 0.45 * len(order) + 1.6), squeeze=False)
    y = np.arange(len(order))[::-1]
    if indices:
        ax = axes[0][0]
        if sensitivity["method"] == "morris":
            bars = (("mu_star", "mu_star_conf", "mu* (Hz)"), ("sigma", None, "sigma (Hz)"))
            ax.set_xlabel(f"Morris elementary effects on f_max, Hz per range ({sensitivity['trajectories']} "
                          "trajectories)")
        else:
            bars = (("S1", "S1_conf", "S1"), ("ST", "ST_conf", "ST"))
            ax.set_xlabel("Sobol indices of f_max (95 % CI)")
        for k, (key, conf, label) in enumerate(bars):
            values = [indices[n][key] for n in order]
            errors = [indices[n][conf] for n in order] if conf else None
            ax.barh(y + (0.2 if k == 0 else -0.2), values, height=0.38, xerr=errors, label=label, capsize=2)
        ax.set_yticks(y, order, fontsize=8)
        ax.legend(fontsize=8)
    ax = axes[0][-1]
    rho = [spearman[n]["rho"] or 0.0 for n in order]
    ax.barh(y, rho, color=["tab:red" if r < 0 else "tab:blue" for r in rho])
    ax.axvline(0, color="black", lw=0.8)
    ax.set_yticks(y, order, fontsize=8)
    ax.set(xlim=(-1, 1), xlabel="Spearman rank correlation with f_max")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
