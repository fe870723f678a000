"""A figure like the paper's Fig. 7 for one board run: scene snapshots, force vs reference, force error, path."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from controller.experiments.board import BoardExperiment


def plot_board(experiment: BoardExperiment, out_png: Path) -> Path:
    a = experiment.trace.arrays()
    metrics = experiment.result()
    t = a["time_s"]
    slide = t >= 0
    window = t >= experiment.config.metrics_skip_s
    snapshots = experiment.snapshots
    fig = plt.figure(figsize=(13, 8.5), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, height_ratios=[1.25, 1, 1])
    for column, (label, image) in enumerate(list(snapshots.items())[:2]):
        ax = fig.add_subplot(grid[0, column])
        ax.imshow(image)
        ax.set_title(f"{label} (green: start point, red: reference path)")
        ax.axis("off")

    ax = fig.add_subplot(grid[1, 0])
    stride = max(1, int(0.1 / experiment.dt_s))
    ax.plot(t[slide][::stride], a["force_ref_n"][slide][::stride], "r*", ms=4, label="reference $f^d$")
    ax.plot(t[slide], a["force_ft_n"][slide], "b-", lw=1.2, label="F/T sensor")
    ax.plot(t[slide], a["force_contact_n"][slide], "c--", lw=0.8, label="contact points (witness)")
    ax.set(
        xlabel="time [s]", ylabel="normal force [N]", title=f"force tracking — reference '{experiment.reference.name}'"
    )
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    ax = fig.add_subplot(grid[1, 1])
    ax.plot(t[window], 1e3 * (a["force_contact_n"] - a["force_ref_n"])[window], "c-", lw=0.8, label="contact witness")
    ax.plot(t[window], 1e3 * (a["force_ft_n"] - a["force_ref_n"])[window], "b-", lw=0.8, label="F/T sensor")
    ax.axhspan(-10, 10, color="g", alpha=0.08, label="±0.01 N (paper)")
    ax.set(
        xlabel="time [s]",
        ylabel="force error [mN]",
        title=(
            f"max |error| {1e3 * float(metrics['force_error_contact_max_n']):.2f} mN (witness), "
            f"{1e3 * float(metrics['force_error_ft_max_n']):.2f} mN (F/T) after {experiment.config.metrics_skip_s:g} s"
        ),
    )
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    ax = fig.add_subplot(grid[2, 0])
    ax.plot(t[slide], a["p_ref_m"][slide][:, 2], "r-", lw=2, label="reference z")
    ax.plot(t[slide], a["p_world_m"][slide][:, 2], "b--", lw=1.2, label="tip z")
    ax.set(xlabel="time [s]", ylabel="height z [m]", title="sliding along +z at 0.05 m/s")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)

    ax = fig.add_subplot(grid[2, 1])
    error_mm = 1e3 * (a["p_world_m"] - a["p_ref_m"])[slide]
    ax.plot(t[slide], error_mm[:, 1], lw=0.8, label="y (lateral)")
    ax.plot(t[slide], error_mm[:, 2], lw=0.8, label="z (sliding)")
    ax.plot(t[slide], a["orientation_error_deg"][slide] * 1e3, lw=0.8, label="orientation [mdeg]")
    ax.set(
        xlabel="time [s]",
        ylabel="error [mm]",
        title=(
            f"position RMS {float(metrics['position_rms_mm']):.4f} mm, "
            f"orientation max {float(metrics['orientation_error_max_deg']):.4f}°"
        ),
    )
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.suptitle(
        f"Board experiment (Section IV-A), μ = {experiment.config.friction_mu:g}, 1 kHz, solver {metrics['solver']}"
    )
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
    return out_png
