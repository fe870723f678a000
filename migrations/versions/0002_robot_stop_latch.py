"""Latched robot stop: after a started scan ends aborted, the robot stays stopped until a person acknowledges it.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 07:20:00.000000
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # Nullable columns: plain ADD COLUMN on both dialects (no table rebuild; existing robots start unlatched).
    op.add_column("robots", sa.Column("stop_latched_at", sa.DateTime(timezone=True), nullable=True))
    op.add_column("robots", sa.Column("stop_reason", sa.Text(), nullable=True))
    op.add_column("robots", sa.Column("stop_scan_id", sa.Integer(), nullable=True))


def downgrade() -> None:
    op.drop_column("robots", "stop_scan_id")
    op.drop_column("robots", "stop_reason")
    op.drop_column("robots", "stop_latched_at")
