"""The hospital's archive: DICOMweb (STOW-RS, QIDO-RS, WADO-RS) for a scan's objects, DIMSE C-FIND for the
modality worklist, and the export jobs that send a scan and retry until the archive has it."""
