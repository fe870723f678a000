"""Figures of a population run: Bland–Altman (difference against mean, with the bias and the 95 % limits) and
measured against true, one panel per angle."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controller.evaluation.statistics import PopulationSummary

AngleSeries = dict[str, tuple[np.ndarray, np.ndarray]]  # name -> (measured, true) [deg]; NaN: not measured


def _figure(n_panels: int, size: tuple[float, float]):  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, n_panels, figsize=size, squeeze=False)
    return plt, fig, axes[0]


def bland_altman_figure(series: AngleSeries, summary: PopulationSummary, path: Path) -> Path:
    plt, fig, axes = _figure(len(series), (6.0 * len(series), 4.6))
    stats = {"SPA": summary.overall.spa, "Cobb estimate": summary.overall.cobb_estimate}
    for ax, (name, (measured, true)) in zip(axes, series.items(), strict=True):
        ok = np.isfinite(measured)
        mean, diff = 0.5 * (measured[ok] + true[ok]), measured[ok] - true[ok]
        ax.scatter(mean, diff, s=12, alpha=0.7, color="#1f77b4")
        a = stats.get(name)
        if a is not None and a.bias_deg is not None:
            ax.axhline(a.bias_deg, color="k", lw=1.2, label=f"bias {a.bias_deg:+.2f}°")
            if a.loa_low_deg is not None and a.loa_high_deg is not None:
                for v in (a.loa_low_deg, a.loa_high_deg):
                    ax.axhline(v, color="#d62728", ls="--", lw=1.0)
                ax.plot(
                    [],
                    [],
                    color="#d62728",
                    ls="--",
                    label=f"95 % limits {a.loa_low_deg:+.1f}° / {a.loa_high_deg:+.1f}°",
                )
        for v in (-5.0, 5.0):
            ax.axhline(v, color="0.6", ls=":", lw=0.8)
        ax.set_xlabel(f"mean of measured and true {name} [°]")
        ax.set_ylabel(f"measured − true {name} [°]")
        ax.set_title(f"{name}: Bland–Altman (n = {int(ok.sum())})")
        ax.legend(loc="upper left", fontsize=8)
        ax.grid(alpha=0.3)
    return _save(plt, fig, path)


def measured_vs_true_figure(series: AngleSeries, path: Path) -> Path:
    plt, fig, axes = _figure(len(series), (5.0 * len(series), 4.8))
    for ax, (name, (measured, true)) in zip(axes, series.items(), strict=True):
        ok = np.isfinite(measured)
        top = float(max(np.max(true, initial=10.0), np.max(measured[ok], initial=10.0))) * 1.05
        ax.plot([0, top], [0, top], color="k", lw=1.0, label="identity")
        ax.fill_between([0, top], [-5, top - 5], [5, top + 5], color="0.85", label="±5°")
        ax.scatter(true[ok], measured[ok], s=12, alpha=0.75, color="#1f77b4", label="curves")
        ax.set_xlim(0, top)
        ax.set_ylim(0, top)
        ax.set_aspect("equal")
        ax.set_xlabel(f"true {name} [°]")
        ax.set_ylabel(f"measured {name} [°]")
        ax.set_title(f"{name}: measured vs true")
        ax.legend(loc="upper left", fontsize=8)
        ax.grid(alpha=0.3)
    return _save(plt, fig, path)


def _save(plt: Any, fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
