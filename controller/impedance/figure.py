"""The paper's Fig. 9 for a gains file: demonstrations, GMM ellipses, GMR mean and band, stiffness profile.

Rows: (1) the aligned demonstrations of ωθ, one line each; (2) the GMM components of (14) as 2σ ellipses in each
(time, ωθ_i) plane, the GMR mean (black) and its ±2σ band from (17) (green); (3) the lateral position the same
way, in millimetres about the GMR mean's start; (4) the mapped stiffness profile: eigenvalues of K_u^P and K_R^P
and the least closed-loop damping ratio. matplotlib is imported only here (the worker never plots).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from controller.impedance.gains import closed_loop_damping_ratio
from controller.impedance.gains_file import GainsDocument
from controller.impedance.gmm import Gmm

_AXES = ("x", "y", "z")


def _ellipse(ax: Any, gmm: Gmm, k: int, i: int, scale: float, offset: float) -> None:
    from matplotlib.patches import Ellipse

    idx = [0, 1 + i]
    cov = gmm.covariances[k][np.ix_(idx, idx)] * np.array([[1.0, scale], [scale, scale**2]])
    values, vectors = np.linalg.eigh(cov)
    angle = float(np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1])))
    width, height = 2 * 2.0 * np.sqrt(values[1]), 2 * 2.0 * np.sqrt(values[0])
    centre = (gmm.means[k, 0], scale * gmm.means[k, 1 + i] - offset)
    ax.add_patch(Ellipse(centre, width, height, angle=angle, facecolor="none", edgecolor="red", linewidth=1.4))


def _model_row(axes: Any, doc: GainsDocument, name: str, scale: float, unit: str, dims: tuple[int, ...]) -> None:
    t = doc.time_s
    gmm = doc.components[name]
    for ax, i in zip(axes, dims, strict=True):
        offset = scale * doc.gmr_mean[name][0, i] if name == "position" else 0.0
        mean = scale * doc.gmr_mean[name][:, i] - offset
        sd = scale * np.sqrt(doc.gmr_covariance[name][:, i, i])
        ax.fill_between(t, mean - 2 * sd, mean + 2 * sd, color="tab:green", alpha=0.35, linewidth=0)
        for k in range(gmm.n_components):
            _ellipse(ax, gmm, k, i, scale, offset)
        ax.plot(t, mean, color="black", linewidth=1.5)
        ax.set_ylabel(f"{name} {_AXES[i]} [{unit}]")
        ax.set_xlim(t[0], t[-1])


def plot_gains(doc: GainsDocument, out: Path) -> Path:
    """Write the Fig. 9-style figure of ``doc`` to ``out`` (PNG or anything matplotlib writes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = doc.time_s
    fig, axes = plt.subplots(4, 3, figsize=(13, 12), sharex=True)
    demos = doc.aligned["orientation"]
    for i, ax in enumerate(axes[0]):
        for m in range(len(demos)):
            ax.plot(t, demos[m, :, i], linewidth=0.9)
        ax.set_ylabel(f"ωθ {_AXES[i]} [rad]")
        ax.set_title(f"demonstrations, ωθ {_AXES[i]}")
    _model_row(axes[1], doc, "orientation", 1.0, "rad", (0, 1, 2))
    for ax in axes[1]:
        ax.set_title("GMM (red), GMR mean (black), ±2σ of (17) (green)", fontsize=9)
    _model_row(axes[2], doc, "position", 1e3, "mm", (0, 1, 2))
    for m in range(len(doc.aligned["position"])):
        for ax, i in zip(axes[2], (0, 1, 2), strict=True):
            ax.plot(t, 1e3 * (doc.aligned["position"][m, :, i] - doc.gmr_mean["position"][0, i]), linewidth=0.5)
    table = doc.schedule.table
    axes[3, 0].plot(t, np.linalg.eigvalsh(table[:, 0]))
    axes[3, 0].set_ylabel("K_u^P eigenvalues [N/m]")
    axes[3, 1].plot(t, np.linalg.eigvalsh(table[:, 2]))
    axes[3, 1].set_ylabel("K_R^P eigenvalues [N·m/rad]")
    ranges = doc.schedule.ranges
    zeta_u = closed_loop_damping_ratio(table[:, 0], table[:, 1], ranges.apparent_mass_kg)
    zeta_r = closed_loop_damping_ratio(table[:, 2], table[:, 3], ranges.apparent_inertia_kg_m2)
    axes[3, 2].plot(t, zeta_u, label="translation")
    axes[3, 2].plot(t, zeta_r, label="rotation")
    axes[3, 2].axhline(ranges.damping_ratio[0], color="grey", linestyle="--", label="ζ_min")
    axes[3, 2].set_ylabel("least damping ratio ζ")
    axes[3, 2].legend(fontsize=8)
    for ax in axes[3]:
        ax.set_xlabel("time [s]")
    fig.suptitle(
        f"{len(doc.sources)} demonstrations, K = {doc.components['orientation'].n_components} components; "
        f"stiffness mapped into {ranges.stiffness_n_per_m} N/m, {ranges.rot_stiffness_nm_per_rad} N·m/rad"
    )
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
