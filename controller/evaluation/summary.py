"""A population run's results → the agreement statistics, level accuracy, the table and the plots."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.evaluation.statistics import (
    CurveRecord,
    PopulationSummary,
    markdown_table,
    summarise_population,
)

SUMMARY_SCHEMA = "sonospine.population-summary/1"


@dataclass(frozen=True)
class PopulationReport:
    summary: PopulationSummary
    phantoms: int
    completed: int  # scans that ended 'done'
    level_accuracy: float | None  # share of true levels named right over all phantoms
    levels_identified: int  # phantoms whose levels were named at all
    coverage_gaps: int  # phantoms whose report lists a gap in the coverage
    force_rms_error_n_max: float | None
    lateral_rms_mm_max: float | None

    def to_json(self) -> dict[str, Any]:
        return {
            "schema": SUMMARY_SCHEMA,
            "phantoms": self.phantoms,
            "completed": self.completed,
            "level_accuracy": self.level_accuracy,
            "levels_identified": self.levels_identified,
            "coverage_gaps": self.coverage_gaps,
            "force_rms_error_n_max": self.force_rms_error_n_max,
            "lateral_rms_mm_max": self.lateral_rms_mm_max,
            **self.summary.to_json(),
        }


def curve_records(results: Sequence[dict[str, Any]]) -> list[CurveRecord]:
    records = []
    for r in results:
        for c in r["curves"]:
            ci = c.get("cobb_equivalent_ci95_deg")
            records.append(
                CurveRecord(
                    phantom=r["phantom"],
                    curve_type=r["pattern"],
                    true_cobb_deg=float(c["true_cobb_deg"]),
                    true_spa_deg=float(c["true_spa_deg"]),
                    measured_cobb_deg=c.get("measured_cobb_deg"),
                    measured_spa_deg=c.get("measured_spa_deg"),
                    cobb_equivalent_deg=c.get("cobb_equivalent_deg"),
                    cobb_equivalent_ci95_deg=(float(ci[0]), float(ci[1])) if ci else None,
                    listed=bool(c.get("listed", True)),  # results scored before the reference standard: all listed
                )
            )
    return records


def _max(values: list[float | None]) -> float | None:
    finite = [v for v in values if v is not None]
    return max(finite) if finite else None


def summarise_results(results: Sequence[dict[str, Any]]) -> PopulationReport:
    summary = summarise_population(
        curve_records(results),
        {r["phantom"]: len(r["extra_curves"]) for r in results},
        [r["phantom"] for r in results if r["state"] != "done"],
    )
    levels = [r["levels"] for r in results]
    total = sum(level["levels"] for level in levels)
    return PopulationReport(
        summary=summary,
        phantoms=len(results),
        completed=sum(1 for r in results if r["state"] == "done"),
        level_accuracy=sum(level["named_right"] for level in levels) / total if total else None,
        levels_identified=sum(1 for level in levels if level["identified"]),
        coverage_gaps=sum(1 for r in results if (r.get("coverage") or {}).get("gaps")),
        force_rms_error_n_max=_max([(r.get("force") or {}).get("rms_error_n") for r in results]),
        lateral_rms_mm_max=_max([(r.get("tracking") or {}).get("lateral_rms_mm") for r in results]),
    )


def _values(values: list[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def write_report(out: Path, report: PopulationReport, results: Sequence[dict[str, Any]]) -> None:
    """``summary.json``, ``table.md``, ``bland_altman.png`` and ``measured_vs_true.png`` in ``out``."""
    from controller.evaluation.plots import bland_altman_figure, measured_vs_true_figure

    (out / "summary.json").write_text(json.dumps(report.to_json(), indent=2) + "\n")
    lines = [
        markdown_table(report.summary),
        f"\nScans done: {report.completed} of {report.phantoms}. Levels named right: "
        + ("—" if report.level_accuracy is None else f"{100 * report.level_accuracy:.1f} %")
        + f" ({report.levels_identified} of {report.phantoms} scans named their levels). "
        f"Scans with a coverage gap: {report.coverage_gaps}.\n",
    ]
    (out / "table.md").write_text("".join(lines))
    records = curve_records(results)
    found = [r for r in records if r.found]
    if found:
        pairs = {
            "SPA": (_values([r.measured_spa_deg for r in found]), np.array([r.true_spa_deg for r in found])),
            "Cobb estimate": (
                _values([r.measured_cobb_deg for r in found]),
                np.array([r.true_cobb_deg for r in found]),
            ),
        }
        bland_altman_figure(pairs, report.summary, out / "bland_altman.png")
        measured_vs_true_figure(pairs, out / "measured_vs_true.png")
