"""Kinesthetic demonstrations and their on-disk format, ``sonospine.demo/1`` (one JSON file per demonstration).

```
{
  "schema": "sonospine.demo/1",
  "id": "demo-000",
  "sample_rate_hz": 20.0,                        # the paper's 0.05 s sampling period
  "frames": {"world": "world", "probe": "probe"},  # names of the frames the samples are expressed in / of
  "provenance": {"source": "sim-expert" | "teach", "robot": "...", "phantom": "...", "operator": "...",
                 "seed": 3, "created_utc": "2025-01-01T00:00:00Z", "notes": ""},
  "samples": {
    "time_s":               [N]          s, from 0, strictly increasing, spaced 1 / sample_rate_hz
    "p_world_probe_m":      [N][3]       m, probe-tip position in world
    "R_world_probe":        [N][3][3]    probe orientation in world (rows of the rotation matrix)
    "v_world_probe_m_s":    [N][3]       m/s, probe-tip linear velocity, world axes
    "w_world_probe_rad_s":  [N][3]       rad/s, probe angular velocity, world axes
    "wrench_world":         [N][6]       N, N·m: wrench of the environment on the probe at the tip, world axes
  }
}
```

Frames follow ``controller.robots.base``: ``world`` is the robot base frame I, ``probe`` the probe-tip frame E.
Reading validates everything (schema version, shapes, finite values, rotations, timing); any violation raises
``DemonstrationError`` naming the file, the field and the sample.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.impedance.errors import DemonstrationError, DemoSchemaError

FloatArray = npt.NDArray[np.float64]

DEMO_SCHEMA = "sonospine.demo/1"
DEMO_SAMPLE_RATE_HZ = 20.0
DEMO_FILE_GLOB = "*.demo.json"
_RATE_TOLERANCE = 0.05  # a sample period may deviate this fraction from 1 / rate (jitter of a real recorder)
_ROTATION_TOLERANCE = 1e-6

_SHAPES: dict[str, tuple[int, ...]] = {
    "p_world_probe_m": (3,),
    "R_world_probe": (3, 3),
    "v_world_probe_m_s": (3,),
    "w_world_probe_rad_s": (3,),
    "wrench_world": (6,),
}


@dataclass(frozen=True)
class FrameNames:
    world: str = "world"
    probe: str = "probe"


@dataclass(frozen=True)
class Provenance:
    """Where a demonstration came from; the backend stores it with the file."""

    source: str  # "teach" (a person moved the arm) or "sim-expert" (the simulated expert)
    robot: str  # e.g. "sim:xarm6" or an xArm serial
    phantom: str = ""  # phantom id / spec digest, or "" for a person
    operator: str = ""
    seed: int | None = None
    created_utc: str = ""
    notes: str = ""


@dataclass(frozen=True)
class Demonstration:
    """One demonstration: N samples at ``sample_rate_hz``; arrays as in the module docstring."""

    demo_id: str
    time_s: FloatArray  # (N,)
    p_world_probe_m: FloatArray  # (N, 3)
    R_world_probe: FloatArray  # (N, 3, 3)
    v_world_probe_m_s: FloatArray  # (N, 3)
    w_world_probe_rad_s: FloatArray  # (N, 3)
    wrench_world: FloatArray  # (N, 6)
    provenance: Provenance
    sample_rate_hz: float = DEMO_SAMPLE_RATE_HZ
    frames: FrameNames = field(default_factory=FrameNames)

    @property
    def n_samples(self) -> int:
        return len(self.time_s)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    def digest(self) -> str:
        """sha256 of the sample arrays: identifies the data whatever the file is called."""
        h = hashlib.sha256()
        for name in ("time_s", *_SHAPES):
            h.update(np.ascontiguousarray(getattr(self, name), dtype="<f8").tobytes())
        return h.hexdigest()

    def validate(self, expected_rate_hz: float = DEMO_SAMPLE_RATE_HZ, where: str = "") -> None:
        """Raise ``DemonstrationError`` unless shapes, values, rotations and timing are all usable."""
        label = where or f"demonstration {self.demo_id!r}"
        n = len(self.time_s)
        if self.time_s.shape != (n,) or n < 2:
            raise DemonstrationError(f"{label}: time_s must be (N,) with N ≥ 2; got shape {self.time_s.shape}")
        for name, shape in _SHAPES.items():
            value = getattr(self, name)
            if value.shape != (n, *shape):
                raise DemonstrationError(f"{label}: {name} must have shape {(n, *shape)}; got {value.shape}")
        for name in ("time_s", *_SHAPES):
            bad = np.flatnonzero(~np.isfinite(getattr(self, name).reshape(n, -1)).all(axis=1))
            if bad.size:
                raise DemonstrationError(
                    f"{label}: {name} has NaN or infinite values at {bad.size} samples (first: sample {bad[0]}); "
                    "every value must be finite"
                )
        if abs(self.sample_rate_hz - expected_rate_hz) > 1e-9 * expected_rate_hz:
            raise DemonstrationError(
                f"{label}: sample_rate_hz={self.sample_rate_hz}; demonstrations must be sampled at "
                f"{expected_rate_hz} Hz (period {1 / expected_rate_hz} s)"
            )
        period = np.diff(self.time_s)
        nominal = 1.0 / self.sample_rate_hz
        off = np.flatnonzero(np.abs(period - nominal) > _RATE_TOLERANCE * nominal)
        if off.size:
            raise DemonstrationError(
                f"{label}: time_s steps by {period[off[0]]:.6g} s after sample {off[0]}; every step must be "
                f"{nominal} s ± {100 * _RATE_TOLERANCE:.0f} % for sample_rate_hz={self.sample_rate_hz}"
            )
        R = self.R_world_probe
        orth = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max(axis=(1, 2))
        bad_r = np.flatnonzero((orth > _ROTATION_TOLERANCE) | (np.linalg.det(R) <= 0.0))
        if bad_r.size:
            raise DemonstrationError(
                f"{label}: R_world_probe at sample {bad_r[0]} is not a rotation (|RᵀR − I| = {orth[bad_r[0]]:.2g}); "
                f"allowed: orthonormal with det +1 within {_ROTATION_TOLERANCE}"
            )


def min_demonstrations(output_dim: int = 3) -> int:
    """Fewest demonstrations whose spread can span all ``output_dim`` axes of ξ.

    At one instant, M demonstrations give M points in ξ-space; their scatter has rank ≤ M − 1, so a full-rank
    covariance (an invertible stiffness) needs M ≥ dim ξ + 1.
    """
    return output_dim + 1


def validate_set(
    demos: list[Demonstration], n_components: int, n_points: int, expected_rate_hz: float = DEMO_SAMPLE_RATE_HZ
) -> None:
    """Check that ``demos`` together can be fitted with ``n_components``; raise ``DemonstrationError`` if not."""
    needed = min_demonstrations()
    if len(demos) < needed:
        raise DemonstrationError(
            f"{len(demos)} demonstrations given; fitting needs at least {needed} so that their spread spans "
            f"all 3 axes of each ξ (position, orientation, velocities)"
        )
    params = 1 + 4 + 4 * 5 // 2  # one (d, ξ) component in 4 dimensions: prior, mean, covariance
    if len(demos) * n_points < n_components * params:
        raise DemonstrationError(
            f"{len(demos)} demonstrations × {n_points} points = {len(demos) * n_points} samples are too few for "
            f"K={n_components} components of {params} parameters each; need ≥ {n_components * params} "
            "(record more demonstrations or lower --components)"
        )
    for demo in demos:
        demo.validate(expected_rate_hz)
    first = demos[0]
    for demo in demos[1:]:
        if demo.frames != first.frames:
            raise DemonstrationError(
                f"demonstration {demo.demo_id!r} is in frames {demo.frames}, but {first.demo_id!r} is in "
                f"{first.frames}; all demonstrations must share the same world and probe frames"
            )
    ids = [d.demo_id for d in demos]
    if len(set(ids)) != len(ids):
        raise DemonstrationError(f"demonstration ids repeat: {sorted(ids)}; each must be unique")


def to_document(demo: Demonstration) -> dict[str, Any]:
    """The ``sonospine.demo/1`` JSON document of ``demo``."""
    return {
        "schema": DEMO_SCHEMA,
        "id": demo.demo_id,
        "sample_rate_hz": demo.sample_rate_hz,
        "frames": {"world": demo.frames.world, "probe": demo.frames.probe},
        "provenance": {
            "source": demo.provenance.source,
            "robot": demo.provenance.robot,
            "phantom": demo.provenance.phantom,
            "operator": demo.provenance.operator,
            "seed": demo.provenance.seed,
            "created_utc": demo.provenance.created_utc,
            "notes": demo.provenance.notes,
        },
        "samples": {name: getattr(demo, name).tolist() for name in ("time_s", *_SHAPES)},
    }


def _require(doc: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if key not in doc:
        raise DemoSchemaError(f"{where}: field {key!r} is missing")
    if not isinstance(doc[key], kind):
        raise DemoSchemaError(f"{where}: field {key!r} has type {type(doc[key]).__name__}; expected {kind}")
    return doc[key]


def from_document(doc: object, where: str = "document") -> Demonstration:
    """Parse and validate shapes of a ``sonospine.demo/1`` document (values are checked by ``validate``)."""
    if not isinstance(doc, dict):
        raise DemoSchemaError(f"{where}: a demonstration must be a JSON object; got {type(doc).__name__}")
    schema = doc.get("schema")
    if schema != DEMO_SCHEMA:
        raise DemoSchemaError(f"{where}: schema is {schema!r}; this version reads {DEMO_SCHEMA!r} only")
    frames = _require(doc, "frames", dict, where)
    prov = _require(doc, "provenance", dict, where)
    samples = _require(doc, "samples", dict, where)
    arrays: dict[str, FloatArray] = {}
    for name in ("time_s", *_SHAPES):
        raw = _require(samples, name, list, f"{where}: samples")
        try:
            arrays[name] = np.array(raw, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DemoSchemaError(f"{where}: samples.{name} is not a rectangular array of numbers") from exc
    seed = prov.get("seed")
    return Demonstration(
        demo_id=str(_require(doc, "id", str, where)),
        provenance=Provenance(
            source=str(prov.get("source", "")),
            robot=str(prov.get("robot", "")),
            phantom=str(prov.get("phantom", "")),
            operator=str(prov.get("operator", "")),
            seed=None if seed is None else int(seed),
            created_utc=str(prov.get("created_utc", "")),
            notes=str(prov.get("notes", "")),
        ),
        sample_rate_hz=float(_require(doc, "sample_rate_hz", (int, float), where)),
        frames=FrameNames(world=str(frames.get("world", "")), probe=str(frames.get("probe", ""))),
        **arrays,
    )


def load_demonstration(path: Path, expected_rate_hz: float = DEMO_SAMPLE_RATE_HZ) -> Demonstration:
    try:
        doc = json.loads(Path(path).read_text())
    except json.JSONDecodeError as exc:
        raise DemoSchemaError(f"{path}: not valid JSON ({exc})") from exc
    demo = from_document(doc, where=str(path))
    demo.validate(expected_rate_hz, where=str(path))
    return demo


def load_demonstrations(folder: Path, expected_rate_hz: float = DEMO_SAMPLE_RATE_HZ) -> list[Demonstration]:
    """Every ``*.demo.json`` in ``folder``, sorted by file name, each validated."""
    paths = sorted(Path(folder).glob(DEMO_FILE_GLOB))
    if not paths:
        raise DemonstrationError(f"{folder}: no demonstration files ({DEMO_FILE_GLOB}) found")
    return [load_demonstration(p, expected_rate_hz) for p in paths]


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def save_demonstrations(
    demos: list[Demonstration],
    folder: Path,
    n_components: int = 4,
    n_points: int = 200,
    expected_rate_hz: float = DEMO_SAMPLE_RATE_HZ,
) -> list[Path]:
    """Validate the whole set first, then write ``<id>.demo.json`` files; on invalid input nothing is written."""
    validate_set(demos, n_components, n_points, expected_rate_hz)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for demo in demos:
        path = folder / f"{demo.demo_id}.demo.json"
        _write_atomic(path, json.dumps(to_document(demo), allow_nan=False))
        paths.append(path)
    return paths
