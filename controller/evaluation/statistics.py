"""Agreement between measured and true angles, the statistics clinical method-comparison studies report.

For paired angles (measured, true) of the same curves [deg]:

- **bias**: mean of the differences d = measured − true; **MAD**: mean |d| (the meta-analyses' "mean absolute
  difference"); **SD** of d;
- **Bland–Altman 95 % limits of agreement**: bias ± 1.96·SD (Bland & Altman, Lancet 1986), with the 95 %
  confidence interval of each limit (SE² = SD²·(1/n + 1.96²/(2(n−1))), Bland & Altman 1999, t quantile);
- **ICC(2,1)**: two-way random effects, absolute agreement, single measurement (Shrout & Fleiss 1979; McGraw &
  Wong 1996 "ICC(A,1)"), with its 95 % confidence interval, from ``pingouin.intraclass_corr`` (its ``ICC(A,1)``
  row; pingouin gives the interval to two decimals);
- **share within 5°**: the fraction of |d| ≤ 5°, as the robotic-vs-manual studies report;
- Pearson's r, for comparison with the pooled correlations of the meta-analyses.

:func:`summarise_population` groups the curves of a population run overall, by curve type, by severity (of the
true Cobb angle) and by role (the curves the phantom's spec lists, and the compensatory curves of the true spine that
the reference standard adds: :mod:`controller.evaluation.reference`), and counts missed curves (true ≥ 10° with no
measured curve) and extra curves (measured ≥ 10° that match no true curve).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy import stats as scipy_stats

from controller.evaluation.errors import EvaluationError

SIGNIFICANT_DEG = 10.0  # a curve of 10° or more is scoliosis (SRS definition); missing one is a failure
WITHIN_DEG = 5.0
SEVERITY_BANDS: tuple[tuple[str, float, float], ...] = (
    ("< 10° (not scoliosis)", 0.0, 10.0),
    ("10–25° (mild)", 10.0, 25.0),
    ("25–45° (moderate)", 25.0, 45.0),
    ("> 45° (severe)", 45.0, math.inf),
)


@dataclass(frozen=True)
class Agreement:
    """Agreement of ``n`` paired angles [deg]; ``None`` where ``n`` is too small for the statistic."""

    n: int
    bias_deg: float | None
    mad_deg: float | None
    sd_deg: float | None
    max_abs_deg: float | None
    loa_low_deg: float | None  # Bland–Altman lower limit, bias - 1.96 SD
    loa_high_deg: float | None
    loa_low_ci95_deg: tuple[float, float] | None
    loa_high_ci95_deg: tuple[float, float] | None
    within_5_deg: float | None  # share of |measured - true| <= 5°
    icc: float | None  # ICC(2,1), absolute agreement
    icc_ci95: tuple[float, float] | None
    pearson_r: float | None

    def to_json(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def _finite_pairs(measured: Sequence[float | None], true: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    if len(measured) != len(true):
        raise EvaluationError(f"{len(measured)} measured angles for {len(true)} true ones; they must be paired")
    pairs = [(m, t) for m, t in zip(measured, true, strict=True) if m is not None and math.isfinite(m)]
    m = np.array([p[0] for p in pairs], dtype=float)
    t = np.array([p[1] for p in pairs], dtype=float)
    if not np.all(np.isfinite(t)):
        raise EvaluationError("a true angle is not finite; truth must be complete")
    return m, t


def icc_2_1(measured: np.ndarray, true: np.ndarray) -> tuple[float, tuple[float, float]] | None:
    """ICC(2,1) of two 'raters' (the measurement and the truth) over the curves, with its 95 % CI (pingouin)."""
    if len(measured) < 3 or np.ptp(true) == 0.0:
        return None
    import pandas as pd
    import pingouin

    n = len(measured)
    long = pd.DataFrame(
        {
            "curve": np.tile(np.arange(n), 2),
            "rater": np.repeat(["measured", "true"], n),
            "angle": np.concatenate([measured, true]),
        }
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pingouin's own deprecation chatter, nothing about the data
        table = pingouin.intraclass_corr(long, targets="curve", raters="rater", ratings="angle")
    row = table.set_index("Type").loc["ICC(A,1)"]
    low, high = (float(v) for v in row["CI95"])
    return float(row["ICC"]), (low, high)


def agreement(measured: Sequence[float | None], true: Sequence[float]) -> Agreement:
    """Agreement of the measured angles with the true ones; pairs whose measurement is missing are left out (they
    are counted as missed curves by :func:`summarise_population`)."""
    m, t = _finite_pairs(measured, true)
    n = len(m)
    if n == 0:
        return Agreement(0, *([None] * 12))
    d = m - t
    bias = float(np.mean(d))
    mad = float(np.mean(np.abs(d)))
    within = float(np.mean(np.abs(d) <= WITHIN_DEG))
    if n < 2:
        return Agreement(n, bias, mad, None, float(np.max(np.abs(d))), None, None, None, None, within, None, None, None)
    sd = float(np.std(d, ddof=1))
    low, high = bias - 1.96 * sd, bias + 1.96 * sd
    se_limit = sd * math.sqrt(1.0 / n + 1.96**2 / (2.0 * (n - 1)))
    q = float(scipy_stats.t.ppf(0.975, n - 1))
    icc = icc_2_1(m, t)
    r = float(scipy_stats.pearsonr(m, t).statistic) if n >= 3 and np.ptp(m) > 0 and np.ptp(t) > 0 else None
    return Agreement(
        n=n,
        bias_deg=bias,
        mad_deg=mad,
        sd_deg=sd,
        max_abs_deg=float(np.max(np.abs(d))),
        loa_low_deg=low,
        loa_high_deg=high,
        loa_low_ci95_deg=(low - q * se_limit, low + q * se_limit),
        loa_high_ci95_deg=(high - q * se_limit, high + q * se_limit),
        within_5_deg=within,
        icc=None if icc is None else icc[0],
        icc_ci95=None if icc is None else icc[1],
        pearson_r=r,
    )


@dataclass(frozen=True)
class CurveRecord:
    """One true curve of a population phantom and what the scan measured for it (None: the curve was missed)."""

    phantom: str
    curve_type: str  # the phantom's pattern: single, double, thoracolumbar
    true_cobb_deg: float  # magnitude
    true_spa_deg: float
    measured_cobb_deg: float | None  # the Cobb estimate (vertebral tilts)
    measured_spa_deg: float | None
    cobb_equivalent_deg: float | None = None
    cobb_equivalent_ci95_deg: tuple[float, float] | None = None
    listed: bool = True  # the phantom's spec lists it (False: a compensatory curve of the true spine)

    @property
    def found(self) -> bool:
        return self.measured_spa_deg is not None or self.measured_cobb_deg is not None


@dataclass(frozen=True)
class GroupSummary:
    """One row of the population table."""

    group: str
    phantoms: int
    curves: int
    spa: Agreement
    cobb_estimate: Agreement
    cobb_equivalent: Agreement
    interval_coverage: float | None  # share of true Cobb angles inside the Cobb-equivalent's 95 % interval
    missed_significant: int  # true >= 10° and not found
    missed_small: int  # true < 10° and not found
    extra_significant: int | None  # measured >= 10° matching no true curve (None: not defined for the group)

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        for key in ("spa", "cobb_estimate", "cobb_equivalent"):
            out[key] = getattr(self, key).to_json()
        return out


def _group(name: str, curves: list[CurveRecord], extras: int | None) -> GroupSummary:
    intervals = [
        c.cobb_equivalent_ci95_deg[0] <= c.true_cobb_deg <= c.cobb_equivalent_ci95_deg[1]
        for c in curves
        if c.cobb_equivalent_ci95_deg is not None
    ]
    return GroupSummary(
        group=name,
        phantoms=len({c.phantom for c in curves}),
        curves=len(curves),
        spa=agreement([c.measured_spa_deg for c in curves], [c.true_spa_deg for c in curves]),
        cobb_estimate=agreement([c.measured_cobb_deg for c in curves], [c.true_cobb_deg for c in curves]),
        cobb_equivalent=agreement([c.cobb_equivalent_deg for c in curves], [c.true_cobb_deg for c in curves]),
        interval_coverage=float(np.mean(intervals)) if intervals else None,
        missed_significant=sum(1 for c in curves if not c.found and c.true_cobb_deg >= SIGNIFICANT_DEG),
        missed_small=sum(1 for c in curves if not c.found and c.true_cobb_deg < SIGNIFICANT_DEG),
        extra_significant=extras,
    )


@dataclass(frozen=True)
class PopulationSummary:
    overall: GroupSummary
    by_type: tuple[GroupSummary, ...]
    by_severity: tuple[GroupSummary, ...]
    phantoms_failed: tuple[str, ...] = field(default=())  # scans that did not end 'done'
    by_role: tuple[GroupSummary, ...] = field(default=())  # the spec's listed curves, the compensatory ones

    def rows(self) -> Iterable[GroupSummary]:
        yield self.overall
        yield from self.by_type
        yield from self.by_severity
        yield from self.by_role

    def to_json(self) -> dict[str, Any]:
        return {
            "overall": self.overall.to_json(),
            "by_type": [g.to_json() for g in self.by_type],
            "by_severity": [g.to_json() for g in self.by_severity],
            "by_role": [g.to_json() for g in self.by_role],
            "phantoms_failed": list(self.phantoms_failed),
        }


def summarise_population(
    curves: Sequence[CurveRecord], extra_by_phantom: dict[str, int], failed: Sequence[str] = ()
) -> PopulationSummary:
    """The population table: overall, per curve type (in order of first appearance) and per severity band of the
    true Cobb angle. ``extra_by_phantom``: measured curves ≥ 10° matching no true curve, per phantom (every
    phantom of the run, including those without any)."""
    curves = list(curves)
    type_of = {c.phantom: c.curve_type for c in curves}
    types = list(dict.fromkeys(c.curve_type for c in curves))
    by_type = tuple(
        _group(
            t,
            [c for c in curves if c.curve_type == t],
            sum(v for p, v in extra_by_phantom.items() if type_of.get(p) == t),
        )
        for t in types
    )
    by_severity = tuple(
        _group(name, [c for c in curves if low <= c.true_cobb_deg < high], None) for name, low, high in SEVERITY_BANDS
    )
    by_role = tuple(
        _group(name, [c for c in curves if c.listed == listed], None)
        for name, listed in (("listed in the spec", True), ("compensatory", False))
    )
    overall = _group("all", curves, sum(extra_by_phantom.values()))
    return PopulationSummary(overall, by_type, by_severity, tuple(failed), by_role)


def markdown_table(summary: PopulationSummary) -> str:
    """The population table as Markdown (the README's table): one row per group."""

    def f(v: float | None, nd: int = 2) -> str:
        return "—" if v is None else f"{v:.{nd}f}"

    def pct(v: float | None) -> str:
        return "—" if v is None else f"{100 * v:.1f} %"

    head = (
        "| group | phantoms / curves | SPA bias / MAD (°) | SPA 95 % limits (°) | Cobb est. bias / MAD (°) "
        "| Cobb est. 95 % limits (°) | Cobb est. ICC(2,1) [95 % CI] | within 5° (SPA / Cobb est.) "
        "| Cobb-equiv. MAD (°), interval coverage | missed ≥ 10° (< 10°) | extra ≥ 10° |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for g in summary.rows():
        s, c, e = g.spa, g.cobb_estimate, g.cobb_equivalent
        icc = "—" if c.icc is None or c.icc_ci95 is None else f"{c.icc:.3f} [{c.icc_ci95[0]:.3f}, {c.icc_ci95[1]:.3f}]"
        lines.append(
            f"| {g.group} | {g.phantoms} / {g.curves} | {f(s.bias_deg)} / {f(s.mad_deg)} "
            f"| {f(s.loa_low_deg, 1)} to {f(s.loa_high_deg, 1)} | {f(c.bias_deg)} / {f(c.mad_deg)} "
            f"| {f(c.loa_low_deg, 1)} to {f(c.loa_high_deg, 1)} | {icc} "
            f"| {pct(s.within_5_deg)} / {pct(c.within_5_deg)} "
            f"| {f(e.mad_deg)}, {pct(g.interval_coverage)} | {g.missed_significant} ({g.missed_small}) "
            f"| {'—' if g.extra_significant is None else g.extra_significant} |"
        )
    return "\n".join(lines) + "\n"
