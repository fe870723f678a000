"""Report review: sign-off and amendments as numbered report versions; the audit trail records each outcome.

Revision ID: 0003_report_review
Revises: 0002
Create Date: 2026-12-14 09:00:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003_report_review"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "report_versions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("scan_id", sa.Integer(), nullable=False),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.Column(
            "status",
            sa.Enum(
                "none", "preliminary", "final", "amended",
                name="review_status", native_enum=False, create_constraint=True, length=16,
            ),
            nullable=False,
        ),
        sa.Column("conclusion", sa.Text(), nullable=False),
        sa.Column("amendment_reason", sa.Text(), nullable=True),
        sa.Column("report_sha256", sa.String(length=64), nullable=False),
        sa.Column("signed_by_id", sa.Integer(), nullable=False),
        sa.Column("signed_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint("version >= 1", name=op.f("ck_report_versions_version_positive")),
        sa.CheckConstraint(
            "(version = 1 AND status = 'final' AND amendment_reason IS NULL) "
            "OR (version > 1 AND status = 'amended' AND amendment_reason IS NOT NULL)",
            name=op.f("ck_report_versions_amendment_has_reason"),
        ),
        sa.ForeignKeyConstraint(
            ["scan_id"], ["scans.id"], name=op.f("fk_report_versions_scan_id_scans"), ondelete="RESTRICT"
        ),
        sa.ForeignKeyConstraint(
            ["signed_by_id"], ["users.id"], name=op.f("fk_report_versions_signed_by_id_users"), ondelete="RESTRICT"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_report_versions")),
        sa.UniqueConstraint("scan_id", "version", name="uq_report_versions_scan_version"),
    )
    op.create_index(op.f("ix_report_versions_scan_id"), "report_versions", ["scan_id"], unique=False)
    # Existing entries were all accepted requests (failed sign-ins included: they are told apart by their action).
    op.add_column("audit_events", sa.Column("outcome", sa.String(length=16), server_default="ok", nullable=False))
    op.create_index(op.f("ix_audit_events_outcome"), "audit_events", ["outcome"], unique=False)
    op.execute("UPDATE audit_events SET outcome = 'refused' WHERE action = 'login_failed'")


def downgrade() -> None:
    op.drop_index(op.f("ix_audit_events_outcome"), table_name="audit_events")
    op.drop_column("audit_events", "outcome")
    op.drop_index(op.f("ix_report_versions_scan_id"), table_name="report_versions")
    op.drop_table("report_versions")
