"""``gains.json``, schema ``sonospine.gains/1``: what ``sonospine gains fit`` writes and the controller reads.

```
{
  "schema": "sonospine.gains/1",
  "created_utc": "...",
  "input": {"name": "time_s", "unit": "s"},
  "components": {                      # one GMM (14) per quantity, over (d, ξ) in 4 dimensions
    "position" | "velocity" | "orientation" | "angular_velocity": {
      "unit": "m", "priors": [K], "means": [K][4], "covariances": [K][4][4],
      "iterations": 41, "converged": true, "average_log_likelihood": 14.2}},
  "orientation_reference": {"mode": "mean" | "identity", "R_world_ref": [3][3]},
  "schedule": {"time_s": [N], "progress": [N],
               "K_u_P": [N][3][3], "K_u_D": [N][3][3], "K_R_P": [N][3][3], "K_R_D": [N][3][3]},
  "gmr": {"<quantity>": {"mean": [N][3], "covariance": [N][3][3]}},      # (15)–(17) at time_s
  "raw_inverse_covariances": {"<quantity>": {"unit": "1/m^2", "values": [N][3][3]}},  # before mapping
  "ranges": {"K_u_P_n_per_m": [lo, hi], "K_u_D_n_s_per_m": [lo, hi], "K_R_P_nm_per_rad": [lo, hi],
             "K_R_D_nm_s_per_rad": [lo, hi], "damping_ratio": [0.7, 1.5], "interpolation_margin": 0.02,
             "apparent_mass_kg": 2.0, "apparent_inertia_kg_m2": 0.02, "mapping": "...",
             "proxy_spans": {"K_u_P": [s_lo, s_hi], ...}},
  "demonstrations": {"count": M, "sample_rate_hz": 20.0, "reference": "demo-002",
                     "sources": [{"id", "digest", "duration_s", "n_samples", "source", "robot", "phantom", "seed"}],
                     "aligned": {"<quantity>": [M][N][3]}},
  "fit": {"fit_time_s", "n_components", "n_points", "tol", "reg_covar", "max_iter", "seed", "use_dtw",
          "min_damping_ratio"}
}
```

Gains are world-axes 3×3 matrices in the units their names carry. Reading a file of another schema version is
refused with the version this code needs; a file whose gains leave the safe range or under-damp the loop is
refused by ``GainSchedule`` itself.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.errors import ConfigError
from controller.impedance.errors import GainsSchemaError
from controller.impedance.fit import GAIN_OF, QUANTITIES, UNITS, GainsModel
from controller.impedance.gains import GainRanges
from controller.impedance.gmm import Gmm
from controller.impedance.schedule import GainSchedule

FloatArray = npt.NDArray[np.float64]

GAINS_SCHEMA = "sonospine.gains/1"
GAIN_NAMES = ("K_u_P", "K_u_D", "K_R_P", "K_R_D")
_PROXY_UNITS = {"position": "1/m^2", "velocity": "s^2/m^2", "orientation": "1/rad^2", "angular_velocity": "s^2/rad^2"}
MAPPING_NOTE = (
    "log-affine map of the eigenvalues of the inverse covariance from its span over the profile onto the range; "
    "damping on the stiffness axes with damping ratio clipped to [damping_ratio_min*(1+margin), damping_ratio_max]"
)


@dataclass(frozen=True)
class GainsDocument:
    """A ``sonospine.gains/1`` file in memory: the schedule plus what is needed to show how it was learned."""

    schedule: GainSchedule
    time_s: FloatArray  # (N,)
    components: dict[str, Gmm]
    gmr_mean: dict[str, FloatArray]  # (N, 3)
    gmr_covariance: dict[str, FloatArray]  # (N, 3, 3)
    raw_inverse: dict[str, FloatArray]  # (N, 3, 3)
    aligned: dict[str, FloatArray]  # (M, N, 3)
    R_world_ref: FloatArray
    orientation_reference: str
    sources: list[dict[str, Any]]
    fit: dict[str, Any]
    document: dict[str, Any]


def _ranges_document(model: GainsModel) -> dict[str, Any]:
    r = model.config.ranges
    return {
        "K_u_P_n_per_m": list(r.stiffness_n_per_m),
        "K_u_D_n_s_per_m": list(r.damping_range(r.stiffness_n_per_m, r.apparent_mass_kg)),
        "K_R_P_nm_per_rad": list(r.rot_stiffness_nm_per_rad),
        "K_R_D_nm_s_per_rad": list(r.damping_range(r.rot_stiffness_nm_per_rad, r.apparent_inertia_kg_m2)),
        "damping_ratio": list(r.damping_ratio),
        "interpolation_margin": r.interpolation_margin,
        "apparent_mass_kg": r.apparent_mass_kg,
        "apparent_inertia_kg_m2": r.apparent_inertia_kg_m2,
        "mapping": MAPPING_NOTE,
        "proxy_spans": {name: [m.proxy_lo, m.proxy_hi] for name, m in model.maps.items()},
    }


def to_document(model: GainsModel) -> dict[str, Any]:
    """The ``sonospine.gains/1`` document of a fitted model."""
    s, c = model.schedule, model.config
    components = {}
    for name, q in model.quantities.items():
        components[name] = {
            "unit": UNITS[name],
            "priors": q.gmm.priors.tolist(),
            "means": q.gmm.means.tolist(),
            "covariances": q.gmm.covariances.tolist(),
            "iterations": q.fit.iterations,
            "converged": q.fit.converged,
            "average_log_likelihood": float(q.fit.log_likelihood_history[-1]),
        }
    return {
        "schema": GAINS_SCHEMA,
        "created_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "input": {"name": "time_s", "unit": "s"},
        "components": components,
        "orientation_reference": {"mode": c.orientation_reference, "R_world_ref": model.R_world_ref.tolist()},
        "schedule": {
            "time_s": s.time_s.tolist(),
            "progress": None if s.progress is None else s.progress.tolist(),
            **{name: s.table[:, g].tolist() for g, name in enumerate(GAIN_NAMES)},
        },
        "gmr": {
            name: {"mean": q.gmr.mean.tolist(), "covariance": q.gmr.covariance.tolist()}
            for name, q in model.quantities.items()
        },
        "raw_inverse_covariances": {
            name: {"unit": _PROXY_UNITS[name], "gain": GAIN_OF[name], "values": q.raw_inverse.tolist()}
            for name, q in model.quantities.items()
        },
        "ranges": _ranges_document(model),
        "demonstrations": {
            "count": len(model.sources),
            "sample_rate_hz": c.sample_rate_hz,
            "reference": model.sources[model.aligned.reference_index].demo_id,
            "sources": [
                {
                    "id": src.demo_id,
                    "digest": src.digest,
                    "duration_s": src.duration_s,
                    "n_samples": src.n_samples,
                    "source": src.source,
                    "robot": src.robot,
                    "phantom": src.phantom,
                    "seed": src.seed,
                }
                for src in model.sources
            ],
            "aligned": {name: q.samples.tolist() for name, q in model.quantities.items()},
        },
        "fit": {
            "fit_time_s": model.fit_time_s,
            "n_components": c.gmm.n_components,
            "n_points": c.n_points,
            "tol": c.gmm.tol,
            "reg_covar": c.gmm.reg_covar,
            "max_iter": c.gmm.max_iter,
            "seed": c.gmm.seed,
            "use_dtw": c.use_dtw,
            "min_damping_ratio": s.min_damping_ratio,
        },
    }


def write_gains(model: GainsModel, path: Path) -> dict[str, Any]:
    """Write ``gains.json`` atomically (a temporary file renamed into place); returns the document."""
    doc = to_document(model)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, allow_nan=False))
    os.replace(tmp, path)
    return doc


def _get(doc: dict[str, Any], dotted: str) -> Any:
    node: Any = doc
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            raise GainsSchemaError(f"gains file: field {dotted!r} is missing")
        node = node[key]
    return node


def _array(doc: dict[str, Any], dotted: str, shape: tuple[int | None, ...]) -> FloatArray:
    try:
        value = np.array(_get(doc, dotted), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise GainsSchemaError(f"gains file: field {dotted!r} is not a rectangular array of numbers") from exc
    if value.ndim != len(shape) or any(s is not None and s != v for s, v in zip(shape, value.shape, strict=False)):
        raise GainsSchemaError(f"gains file: field {dotted!r} has shape {value.shape}; expected {shape}")
    if not np.all(np.isfinite(value)):
        raise GainsSchemaError(f"gains file: field {dotted!r} contains NaN or infinite values")
    return value


def _ranges_from(doc: dict[str, Any]) -> GainRanges:
    try:
        return GainRanges(
            stiffness_n_per_m=tuple(_get(doc, "ranges.K_u_P_n_per_m")),
            rot_stiffness_nm_per_rad=tuple(_get(doc, "ranges.K_R_P_nm_per_rad")),
            damping_ratio=tuple(_get(doc, "ranges.damping_ratio")),
            interpolation_margin=float(_get(doc, "ranges.interpolation_margin")),
            apparent_mass_kg=float(_get(doc, "ranges.apparent_mass_kg")),
            apparent_inertia_kg_m2=float(_get(doc, "ranges.apparent_inertia_kg_m2")),
        )
    except (TypeError, ValueError) as exc:
        raise GainsSchemaError(f"gains file: ranges are invalid ({exc})") from exc


def parse_document(doc: object) -> GainsDocument:
    """Validate a ``sonospine.gains/1`` document and build its ``GainSchedule``."""
    if not isinstance(doc, dict):
        raise GainsSchemaError(f"a gains file must be a JSON object; got {type(doc).__name__}")
    schema = doc.get("schema")
    if schema != GAINS_SCHEMA:
        raise GainsSchemaError(
            f"gains file has schema {schema!r}; this version reads {GAINS_SCHEMA!r} only "
            "(refit it with `sonospine gains fit`)"
        )
    time_s = _array(doc, "schedule.time_s", (None,))
    N = len(time_s)
    table = np.stack([_array(doc, f"schedule.{name}", (N, 3, 3)) for name in GAIN_NAMES], axis=1)
    progress_raw = _get(doc, "schedule.progress")
    progress = None if progress_raw is None else _array(doc, "schedule.progress", (N,))
    try:
        schedule = GainSchedule(time_s, table, progress=progress, ranges=_ranges_from(doc))
    except ConfigError as exc:
        raise GainsSchemaError(f"gains file: the schedule is not safe to use: {exc}") from exc
    components, mean, cov, raw, aligned = {}, {}, {}, {}, {}
    for name in QUANTITIES:
        priors = _array(doc, f"components.{name}.priors", (None,))
        K = len(priors)
        components[name] = Gmm(
            priors=priors,
            means=_array(doc, f"components.{name}.means", (K, 4)),
            covariances=_array(doc, f"components.{name}.covariances", (K, 4, 4)),
        )
        mean[name] = _array(doc, f"gmr.{name}.mean", (N, 3))
        cov[name] = _array(doc, f"gmr.{name}.covariance", (N, 3, 3))
        raw[name] = _array(doc, f"raw_inverse_covariances.{name}.values", (N, 3, 3))
        aligned[name] = _array(doc, f"demonstrations.aligned.{name}", (None, N, 3))
    return GainsDocument(
        schedule=schedule,
        time_s=time_s,
        components=components,
        gmr_mean=mean,
        gmr_covariance=cov,
        raw_inverse=raw,
        aligned=aligned,
        R_world_ref=_array(doc, "orientation_reference.R_world_ref", (3, 3)),
        orientation_reference=str(_get(doc, "orientation_reference.mode")),
        sources=list(_get(doc, "demonstrations.sources")),
        fit=dict(_get(doc, "fit")),
        document=doc,
    )


def load_gains(path: Path) -> GainsDocument:
    """Read and validate ``gains.json``; raises ``GainsSchemaError`` naming what is wrong."""
    try:
        doc = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise GainsSchemaError(f"{path}: not valid JSON ({exc})") from exc
    try:
        return parse_document(doc)
    except GainsSchemaError as exc:
        raise GainsSchemaError(f"{path}: {exc}") from exc


def load_schedule(path: Path) -> GainSchedule:
    """Just the ``GainSchedule`` of a gains file: what the controller's tasks consume."""
    return load_gains(path).schedule
