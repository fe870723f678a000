"""Exports for hospital systems: DICOM (pydicom) and FHIR R5 (fhir.resources) from a finished scan's report."""
