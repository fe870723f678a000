"""DICOM archive: the worklist's order on a scan, the DICOM instances a scan was exported as, export jobs.

Revision ID: 0003_dicom_archive
Revises: 0003_auth_sessions
Create Date: 2026-12-14 08:30:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op


revision: str = "0003_dicom_archive"
down_revision: str | None = "0003_auth_sessions"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.add_column("scans", sa.Column("accession_number", sa.String(16), nullable=True))
    op.add_column("scans", sa.Column("requested_procedure_id", sa.String(16), nullable=True))
    op.add_column("scans", sa.Column("study_instance_uid", sa.String(64), nullable=True))
    op.create_table(
        "dicom_instances",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("scan_id", sa.Integer(), sa.ForeignKey("scans.id", ondelete="CASCADE"), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("sop_class_uid", sa.String(64), nullable=False),
        sa.Column("series_instance_uid", sa.String(64), nullable=False),
        sa.Column("sop_instance_uid", sa.String(64), nullable=False),
        sa.Column("content_sha256", sa.String(64), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column(
            "superseded_by_id", sa.Integer(), sa.ForeignKey("dicom_instances.id", ondelete="SET NULL"), nullable=True
        ),
        sa.Column("superseded_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("rejects_id", sa.Integer(), sa.ForeignKey("dicom_instances.id", ondelete="SET NULL"), nullable=True),
        sa.UniqueConstraint("sop_instance_uid", name="uq_dicom_instances_sop_instance_uid"),
    )
    op.create_index("ix_dicom_instances_scan_kind", "dicom_instances", ["scan_id", "kind"])
    op.create_table(
        "export_jobs",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("scan_id", sa.Integer(), sa.ForeignKey("scans.id", ondelete="CASCADE"), nullable=False),
        sa.Column("target", sa.String(500), nullable=False),
        sa.Column("state", sa.String(16), nullable=False),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("next_attempt_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("last_error", sa.Text(), nullable=True),
        sa.Column("created_by_id", sa.Integer(), sa.ForeignKey("users.id", ondelete="SET NULL"), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("sent_at", sa.DateTime(timezone=True), nullable=True),
    )
    op.create_index("ix_export_jobs_scan_id", "export_jobs", ["scan_id"])
    op.create_index("ix_export_jobs_state", "export_jobs", ["state"])
    op.create_table(
        "export_items",
        sa.Column("id", sa.Integer(), primary_key=True),
        sa.Column("job_id", sa.Integer(), sa.ForeignKey("export_jobs.id", ondelete="CASCADE"), nullable=False),
        sa.Column("instance_id", sa.Integer(), sa.ForeignKey("dicom_instances.id", ondelete="CASCADE"), nullable=False),
        sa.Column("target", sa.String(500), nullable=False),
        sa.Column("stored_at", sa.DateTime(timezone=True), nullable=False),
        sa.UniqueConstraint("target", "instance_id", name="uq_export_items_target_instance"),
    )
    op.create_index("ix_export_items_job_id", "export_items", ["job_id"])


def downgrade() -> None:
    op.drop_table("export_items")
    op.drop_table("export_jobs")
    op.drop_table("dicom_instances")
    op.drop_column("scans", "study_instance_uid")
    op.drop_column("scans", "requested_procedure_id")
    op.drop_column("scans", "accession_number")
