"""A Cobb-equivalent angle for each curve, with its 95 % prediction interval and the clinical category.

**Why.** Ultrasound measures the posterior elements, not the endplates a radiograph shows. The spinous-process
angle (SPA) runs smaller than the radiographic Cobb angle, because axial rotation turns the spinous processes
towards the concave side (Morrison et al., *Eur Spine J* 2015;24:306–312: r = 0.93 between SPA and Cobb, and
Cobb = 4.1 + 0.88·SPA + 0.44·AVR on radiographs; Zheng et al., *Scoliosis Spinal Disord* 2016;11:13: the
Scolioscan (SPA-type) angle against radiographic Cobb in 49 AIS patients, with Bland–Altman and ICC). The
symmetry tilts of the vertebrae (the "Cobb estimate") measure the endplates' inclination more directly, but are
noisier where little bone is imaged. A clinician wants one number on the Cobb scale, with its uncertainty.

**Method.** A linear calibration of the true Cobb angle on the measured ones, fitted by ordinary least squares on a
simulated population (``sonospine eval calibrate``; the fit, its data and its provenance are in
``cobb_calibration.json`` beside this file):

    Cobb ≈ b0 + b1·(Cobb estimate) + b2·SPA          when the vertebral tilts were measured
    Cobb ≈ c0 + c1·SPA                               otherwise (spinous-process line only)

The 95 % interval is the regression's *prediction* interval for a new curve,
ŷ ± t(0.975, n − p)·sqrt(s² + xᵀ Σ x) (s²: residual variance, Σ: the coefficients' covariance), i.e. it holds
the measurement's own scatter about the calibration, not only the uncertainty of the fit. The population run
reports how often the true angle falls inside it.

**Category** (Scoliosis Research Society usage): < 10° not scoliosis, 10–25° mild, 25–45° moderate, > 45°
severe — from the point estimate; when the interval reaches into a neighbouring category the report says so.

The angles here are those of the prone patient (the phantom's own Cobb angle). A standing radiograph reads
larger (supine/prone to standing adds 7–10° on average, Keenan et al., *Scoliosis* 2014;9:16); the report does not
pretend to convert between postures.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from models.errors import ModelsError

CALIBRATION_FILE = Path(__file__).resolve().parent / "cobb_calibration.json"
CALIBRATION_SCHEMA = "sonospine.cobb-calibration/1"
CATEGORIES: tuple[tuple[str, float, float], ...] = (
    ("not scoliosis", -math.inf, 10.0),
    ("mild", 10.0, 25.0),
    ("moderate", 25.0, 45.0),
    ("severe", 45.0, math.inf),
)


class CalibrationError(ModelsError):
    """The Cobb-equivalent calibration file is missing a field or holds values that cannot be used."""


@dataclass(frozen=True)
class LinearModel:
    """y = coefficients · (1, x...) with the covariance of the coefficients and the residual variance."""

    inputs: tuple[str, ...]  # names of x, e.g. ("cobb_estimate_deg", "spa_deg")
    coefficients: np.ndarray  # (p,) intercept first
    covariance: np.ndarray  # (p, p)
    residual_variance: float  # s² [deg²]
    dof: int  # n - p

    def predict(self, x: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
        """(point, low, high) of the prediction interval for a new observation with inputs ``x``."""
        row = np.concatenate([[1.0], np.asarray(x, dtype=float)])
        y = float(row @ self.coefficients)
        se = math.sqrt(self.residual_variance + float(row @ self.covariance @ row))
        half = float(stats.t.ppf(0.5 + level / 2.0, self.dof)) * se
        return y, y - half, y + half

    def to_json(self) -> dict[str, Any]:
        return {
            "inputs": list(self.inputs),
            "coefficients": [float(v) for v in self.coefficients],
            "covariance": [[float(v) for v in row] for row in self.covariance],
            "residual_variance": float(self.residual_variance),
            "dof": int(self.dof),
        }

    @classmethod
    def from_json(cls, doc: dict[str, Any], where: str) -> LinearModel:
        try:
            inputs = tuple(str(v) for v in doc["inputs"])
            coefficients = np.asarray(doc["coefficients"], dtype=float)
            covariance = np.asarray(doc["covariance"], dtype=float)
            model = cls(inputs, coefficients, covariance, float(doc["residual_variance"]), int(doc["dof"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f"{where}: {exc!r}; expected inputs, coefficients, covariance, ...") from None
        p = len(inputs) + 1
        if coefficients.shape != (p,) or covariance.shape != (p, p) or model.dof < 1 or model.residual_variance < 0:
            raise CalibrationError(
                f"{where}: {p} coefficients, a {p}×{p} covariance, dof >= 1 and residual_variance >= 0 are needed "
                f"(got {coefficients.shape}, {covariance.shape}, dof={model.dof}, s²={model.residual_variance})"
            )
        return model


@dataclass(frozen=True)
class CobbCalibration:
    with_tilts: LinearModel
    spa_only: LinearModel
    provenance: dict[str, Any]

    def to_json(self) -> dict[str, Any]:
        return {
            "schema": CALIBRATION_SCHEMA,
            "with_tilts": self.with_tilts.to_json(),
            "spa_only": self.spa_only.to_json(),
            "provenance": self.provenance,
        }

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> CobbCalibration:
        if doc.get("schema") != CALIBRATION_SCHEMA:
            raise CalibrationError(f"calibration schema {doc.get('schema')!r}; expected {CALIBRATION_SCHEMA!r}")
        return cls(
            LinearModel.from_json(doc.get("with_tilts") or {}, "with_tilts"),
            LinearModel.from_json(doc.get("spa_only") or {}, "spa_only"),
            dict(doc.get("provenance") or {}),
        )


@cache
def shipped_calibration(path: Path = CALIBRATION_FILE) -> CobbCalibration:
    return CobbCalibration.from_json(json.loads(Path(path).read_text()))


def category(angle_deg: float) -> str:
    for name, low, high in CATEGORIES:
        if low <= angle_deg < high:
            return name
    raise AssertionError("the categories cover every angle")  # pragma: no cover


@dataclass(frozen=True)
class CobbEquivalent:
    deg: float
    ci95_deg: tuple[float, float]
    category: str  # of the point estimate
    categories_in_interval: tuple[str, ...]  # every category the interval reaches
    model: str  # "with_tilts" or "spa_only"

    def to_json(self) -> dict[str, Any]:
        return {
            "deg": round(self.deg, 1),
            "ci95_deg": [round(self.ci95_deg[0], 1), round(self.ci95_deg[1], 1)],
            "category": self.category,
            "categories_in_interval": list(self.categories_in_interval),
            "model": self.model,
        }


def cobb_equivalent(
    spa_deg: float, cobb_estimate_deg: float | None, calibration: CobbCalibration | None = None
) -> CobbEquivalent:
    """The Cobb-equivalent of one curve from its SPA and Cobb estimate (magnitudes [deg])."""
    cal = calibration or shipped_calibration()
    if cobb_estimate_deg is not None and math.isfinite(cobb_estimate_deg):
        name, (y, low, high) = "with_tilts", cal.with_tilts.predict(np.array([abs(cobb_estimate_deg), abs(spa_deg)]))
    else:
        name, (y, low, high) = "spa_only", cal.spa_only.predict(np.array([abs(spa_deg)]))
    y, low, high = max(y, 0.0), max(low, 0.0), max(high, 0.0)  # a magnitude
    reached = tuple(n for n, lo, hi in CATEGORIES if lo < high and hi > low) or (category(y),)
    return CobbEquivalent(y, (low, high), category(y), reached, name)
