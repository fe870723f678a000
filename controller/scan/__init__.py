"""The autonomous scan: plan, scene, procedure (state machine), imaging, the worker job and its report."""

from controller.scan.plan import ScanPlan, force_for_bmi

__all__ = ["ScanPlan", "force_for_bmi"]
