"""The measurements of a scan as a DICOM SR following TID 1500 "Measurement Report" (``highdicom``).

One measurement group (TID 1501) per curve, top to bottom, each tracked by a UID and named after its levels:

- **Cobb angle**, SNOMED CT 285285000, in degrees (UCUM ``deg``): the Cobb-equivalent of the curve
  (:mod:`models.curvature.cobb_equivalent`), its 95 % prediction interval as the upper and lower measurement
  uncertainty (TID 310); where the report has no Cobb-equivalent, the Cobb estimate without an interval;
- the spinous-process angle and the Cobb estimate from the vertebral tilts, under local codes (no standard code
  names them; ``99SONOSPINE``, PS3.16 §8.2);
- finding sites: the end vertebrae (SNOMED CT "T5 vertebra", ...) when the levels were identified;
- severity (SNOMED CT 246112005) mild / moderate / severe from the Cobb-equivalent's category.

The SR references the coronal image it was measured on (evidence) and, when it replaces an earlier SR of the same
scan, that one (Predecessor Documents Sequence).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence
from dataclasses import dataclass

import highdicom as hd
from pydicom.dataset import Dataset
from pydicom.sr.codedict import codes
from pydicom.valuerep import DA, TM

from backend.exports.dicom import COMPREHENSIVE_SR, MANUFACTURER, InstanceIdentity, StudyContext, da, tm
from backend.exports.dicom_uids import derived_uid
from backend.exports.report import CurveRecord, completeness_statement

LOCAL_SCHEME = "99SONOSPINE"
COBB_ANGLE = hd.sr.CodedConcept("285285000", "SCT", "Cobb angle")
SCOLIOSIS = hd.sr.CodedConcept("298382003", "SCT", "Scoliosis deformity of spine")
SPA = hd.sr.CodedConcept("SPA", LOCAL_SCHEME, "Spinous process angle")
COBB_TILTS = hd.sr.CodedConcept("COBB-TILT", LOCAL_SCHEME, "Cobb angle estimate from vertebral tilts")
COBB_EQUIVALENT_METHOD = hd.sr.CodedConcept(
    "COBB-EQUIVALENT", LOCAL_SCHEME, "Cobb-equivalent from ultrasound SPA and vertebral tilts"
)
PROCEDURE = hd.sr.CodedConcept("US-SCOLIOSIS", LOCAL_SCHEME, "Robotic ultrasound scoliosis assessment")
DEGREE = codes.UCUM.Degree
_SEVERITY = {"mild": codes.SCT.Mild, "moderate": codes.SCT.Moderate, "severe": codes.SCT.Severe}


@dataclass(frozen=True)
class Verification:
    """Who signed the report (``None``: the SR is UNVERIFIED)."""

    observer_name: str  # Person Name, e.g. "Doe^Ann"
    organization: str
    at: dt.datetime


def vertebra(level: str) -> hd.sr.CodedConcept | None:
    code = getattr(codes.SCT, f"{level}Vertebra", None)
    return None if code is None else hd.sr.CodedConcept(code.value, code.scheme_designator, code.meaning)


def _angle(name: hd.sr.CodedConcept, value_deg: float | None) -> hd.sr.Measurement | None:
    return None if value_deg is None else hd.sr.Measurement(name=name, value=round(value_deg, 1), unit=DEGREE)


def _group(index: int, curve: CurveRecord, ctx: StudyContext) -> hd.sr.MeasurementsAndQualitativeEvaluations:
    eq = curve.cobb_equivalent
    if eq is not None:
        low, high = eq.ci95_deg
        cobb = hd.sr.Measurement(
            name=COBB_ANGLE,
            value=round(eq.deg, 1),
            unit=DEGREE,
            method=COBB_EQUIVALENT_METHOD,
            properties=hd.sr.MeasurementProperties(
                upper_measurement_uncertainty=round(max(high - eq.deg, 0.0), 1),
                lower_measurement_uncertainty=round(max(eq.deg - low, 0.0), 1),
            ),
        )
    elif curve.cobb_estimate_deg is not None:
        cobb = hd.sr.Measurement(name=COBB_ANGLE, value=round(curve.cobb_estimate_deg, 1), unit=DEGREE)
    else:
        cobb = None
    # An angle the imaging could not measure (null in the report) is left out, never written as a number.
    measurements = [m for m in (cobb, _angle(SPA, curve.spa_deg), _angle(COBB_TILTS, curve.cobb_estimate_deg)) if m]
    sites = [hd.sr.FindingSite(code) for code in (vertebra(lv) for lv in curve.levels or []) if code is not None]
    severity = _SEVERITY.get(eq.category) if eq is not None else None
    evaluations = (
        [hd.sr.QualitativeEvaluation(name=codes.SCT.Severity, value=severity)] if severity is not None else None
    )
    return hd.sr.MeasurementsAndQualitativeEvaluations(
        tracking_identifier=hd.sr.TrackingIdentifier(
            uid=derived_uid(ctx.settings.uid_root, f"{ctx.study_instance_uid}/curve/{index}"),
            identifier=f"curve {index}: {curve.level_text}, convex {curve.convex}"[:64],
        ),
        finding_type=SCOLIOSIS,
        finding_sites=sites or None,
        measurements=measurements,
        qualitative_evaluations=evaluations,
    )


def build_measurement_report(
    ctx: StudyContext,
    ident: InstanceIdentity,
    image: Dataset,
    previous: Sequence[Dataset] = (),
    verification: Verification | None = None,
) -> Dataset:
    """The TID 1500 SR of the report's curves, measured on ``image`` (the coronal Secondary Capture)."""
    device = hd.sr.ObserverContext(
        observer_type=codes.DCM.Device,
        observer_identifying_attributes=hd.sr.DeviceObserverIdentifyingAttributes(
            uid=derived_uid(ctx.settings.uid_root, f"device/{MANUFACTURER}/{ctx.settings.station_name}"),
            name=ctx.settings.station_name,
            manufacturer_name=MANUFACTURER,
        ),
    )
    report = hd.sr.MeasurementReport(
        observation_context=hd.sr.ObservationContext(observer_device_context=device),
        procedure_reported=PROCEDURE,
        imaging_measurements=[
            _group(i, c, ctx)
            for i, c in enumerate(ctx.report.curves, start=1)
            if c.spa_deg is not None or c.cobb_estimate_deg is not None
        ]
        or None,
        title=codes.DCM.ImagingMeasurementReport,
    )
    sr = hd.sr.ComprehensiveSR(
        evidence=[image],
        content=report,
        series_instance_uid=ident.series_instance_uid,
        series_number=ident.series_number,
        sop_instance_uid=ident.sop_instance_uid,
        instance_number=1,
        manufacturer=MANUFACTURER,
        is_complete=not ctx.report.is_partial,  # a sweep stopped early: PARTIAL (Completion Flag)
        is_final=verification is not None,
        is_verified=verification is not None,
        institution_name=ctx.settings.institution_name or None,
        institutional_department_name=ctx.settings.institution_department or None,
        verifying_observer_name=None if verification is None else verification.observer_name,
        verifying_organization=None if verification is None else verification.organization,
        previous_versions=list(previous) or None,
    )
    # the object's times are the scan's, so that the same content gives the same object (the instance's own
    # creation time is stamped on when its identity is known)
    sr.ContentDate, sr.ContentTime = DA(da(ctx.content_time)), TM(tm(ctx.content_time))
    sr.InstanceCreationDate, sr.InstanceCreationTime = sr.ContentDate, sr.ContentTime
    for contribution in sr.get("ContributingEquipmentSequence", []):
        contribution.ContributionDateTime = f"{sr.ContentDate}{sr.ContentTime}"
    sr.SeriesDate, sr.SeriesTime = image.StudyDate, image.StudyTime
    sr.TimezoneOffsetFromUTC = "+0000"
    sr.AccessionNumber = image.AccessionNumber
    sr.StationName = ctx.settings.station_name
    sr.SOPClassUID = COMPREHENSIVE_SR
    if ctx.report.is_partial and ctx.report.completeness is not None:
        sr.CompletionFlagDescription = completeness_statement(ctx.report.completeness)[:64]  # LO: at most 64 characters
    return sr
