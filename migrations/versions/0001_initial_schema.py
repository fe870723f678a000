"""Initial schema: users, patients, presets, robots, demonstrations, gain models, scans, audit.

Revision ID: 0001
Revises:
Create Date: 2026-12-13 03:03:54.416893
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = '0001'
down_revision: str | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# JSONB on PostgreSQL, JSON text on SQLite (as backend.db.base.JsonDoc at the time of this revision).
JSON_DOC = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")


def upgrade() -> None:
    op.create_table('force_presets',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=64), nullable=False),
    sa.Column('bmi_min', sa.Double(), nullable=False),
    sa.Column('bmi_max', sa.Double(), nullable=False),
    sa.Column('target_force_n', sa.Double(), nullable=False),
    sa.Column('description', sa.String(length=500), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('updated_at', sa.DateTime(timezone=True), nullable=False),
    sa.CheckConstraint('bmi_min < bmi_max', name=op.f('ck_force_presets_bmi_range_ordered')),
    sa.CheckConstraint('target_force_n > 0', name=op.f('ck_force_presets_force_positive')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_force_presets')),
    sa.UniqueConstraint('name', name=op.f('uq_force_presets_name'))
    )
    op.create_table('patients',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('mrn', sa.String(length=64), nullable=False),
    sa.Column('family_name', sa.String(length=128), nullable=False),
    sa.Column('given_name', sa.String(length=128), nullable=False),
    sa.Column('birth_date', sa.Date(), nullable=False),
    sa.Column('sex', sa.Enum('female', 'male', 'other', 'unknown', name='sex', native_enum=False, create_constraint=True, length=16), nullable=False),
    sa.Column('height_cm', sa.Double(), nullable=False),
    sa.Column('weight_kg', sa.Double(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('updated_at', sa.DateTime(timezone=True), nullable=False),
    sa.CheckConstraint('height_cm > 0', name=op.f('ck_patients_height_positive')),
    sa.CheckConstraint('weight_kg > 0', name=op.f('ck_patients_weight_positive')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_patients')),
    sa.UniqueConstraint('mrn', name=op.f('uq_patients_mrn'))
    )
    op.create_table('robots',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=64), nullable=False),
    sa.Column('kind', sa.Enum('sim', 'xarm', name='robot_kind', native_enum=False, create_constraint=True, length=16), nullable=False),
    sa.Column('address', sa.String(length=255), nullable=True),
    sa.Column('calibration', JSON_DOC, nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_robots')),
    sa.UniqueConstraint('name', name=op.f('uq_robots_name'))
    )
    op.create_table('users',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('username', sa.String(length=64), nullable=False),
    sa.Column('full_name', sa.String(length=128), nullable=False),
    sa.Column('role', sa.Enum('admin', 'clinician', 'technician', 'integration', name='role', native_enum=False, create_constraint=True, length=16), nullable=False),
    sa.Column('password_hash', sa.String(length=255), nullable=False),
    sa.Column('is_active', sa.Boolean(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_users')),
    sa.UniqueConstraint('username', name=op.f('uq_users_username'))
    )
    op.create_table('audit_events',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('user_id', sa.Integer(), nullable=True),
    sa.Column('username', sa.String(length=64), nullable=False),
    sa.Column('action', sa.String(length=32), nullable=False),
    sa.Column('resource', sa.String(length=32), nullable=False),
    sa.Column('resource_id', sa.String(length=64), nullable=True),
    sa.Column('detail', JSON_DOC, nullable=False),
    sa.ForeignKeyConstraint(['user_id'], ['users.id'], name=op.f('fk_audit_events_user_id_users'), ondelete='SET NULL'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_audit_events'))
    )
    with op.batch_alter_table('audit_events', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_audit_events_at'), ['at'], unique=False)
        batch_op.create_index('ix_audit_events_resource', ['resource', 'resource_id'], unique=False)

    op.create_table('demonstration_sessions',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('robot_id', sa.Integer(), nullable=False),
    sa.Column('technician_id', sa.Integer(), nullable=False),
    sa.Column('subject_kind', sa.Enum('phantom', 'patient', name='subject_kind', native_enum=False, create_constraint=True, length=16), nullable=False),
    sa.Column('phantom_name', sa.String(length=128), nullable=True),
    sa.Column('patient_id', sa.Integer(), nullable=True),
    sa.Column('state', sa.Enum('recording', 'stopped', name='session_state', native_enum=False, create_constraint=True, length=16), nullable=False),
    sa.Column('notes', sa.String(length=1000), nullable=False),
    sa.Column('started_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('stopped_at', sa.DateTime(timezone=True), nullable=True),
    sa.ForeignKeyConstraint(['patient_id'], ['patients.id'], name=op.f('fk_demonstration_sessions_patient_id_patients'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['robot_id'], ['robots.id'], name=op.f('fk_demonstration_sessions_robot_id_robots'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['technician_id'], ['users.id'], name=op.f('fk_demonstration_sessions_technician_id_users'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_demonstration_sessions'))
    )
    with op.batch_alter_table('demonstration_sessions', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_demonstration_sessions_robot_id'), ['robot_id'], unique=False)
        batch_op.create_index('uq_demonstration_sessions_recording_robot', ['robot_id'], unique=True, sqlite_where=sa.text("state = 'recording'"), postgresql_where=sa.text("state = 'recording'"))

    op.create_table('demonstrations',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('session_id', sa.Integer(), nullable=False),
    sa.Column('seq', sa.Integer(), nullable=False),
    sa.Column('format', sa.String(length=64), nullable=False),
    sa.Column('artifact_path', sa.String(length=500), nullable=False),
    sa.Column('sha256', sa.String(length=64), nullable=False),
    sa.Column('size_bytes', sa.Integer(), nullable=False),
    sa.Column('samples', sa.Integer(), nullable=False),
    sa.Column('duration_s', sa.Double(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['session_id'], ['demonstration_sessions.id'], name=op.f('fk_demonstrations_session_id_demonstration_sessions'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_demonstrations')),
    sa.UniqueConstraint('session_id', 'seq', name='uq_demonstrations_session_seq')
    )
    with op.batch_alter_table('demonstrations', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_demonstrations_session_id'), ['session_id'], unique=False)

    op.create_table('gain_models',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=128), nullable=False),
    sa.Column('session_id', sa.Integer(), nullable=True),
    sa.Column('demonstration_ids', JSON_DOC, nullable=False),
    sa.Column('components', sa.Integer(), nullable=False),
    sa.Column('state', sa.Enum('fitting', 'ready', 'failed', name='gain_model_state', native_enum=False, create_constraint=True, length=16), nullable=False),
    sa.Column('progress', sa.Double(), nullable=False),
    sa.Column('error', sa.Text(), nullable=True),
    sa.Column('gains_path', sa.String(length=500), nullable=True),
    sa.Column('gains_sha256', sa.String(length=64), nullable=True),
    sa.Column('statistics', JSON_DOC, nullable=False),
    sa.Column('created_by_id', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('approved_by_id', sa.Integer(), nullable=True),
    sa.Column('approved_at', sa.DateTime(timezone=True), nullable=True),
    sa.ForeignKeyConstraint(['approved_by_id'], ['users.id'], name=op.f('fk_gain_models_approved_by_id_users'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['created_by_id'], ['users.id'], name=op.f('fk_gain_models_created_by_id_users'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['session_id'], ['demonstration_sessions.id'], name=op.f('fk_gain_models_session_id_demonstration_sessions'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_gain_models'))
    )
    op.create_table('scans',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('patient_id', sa.Integer(), nullable=False),
    sa.Column('preset_id', sa.Integer(), nullable=True),
    sa.Column('target_force_n', sa.Double(), nullable=False),
    sa.Column('force_source', sa.Enum('preset', 'explicit', name='force_source', native_enum=False, create_constraint=True, length=16), nullable=False),
    sa.Column('gain_model_id', sa.Integer(), nullable=True),
    sa.Column('robot_id', sa.Integer(), nullable=False),
    sa.Column('job', sa.String(length=32), nullable=False),
    sa.Column('state', sa.Enum('queued', 'running', 'stopping', 'done', 'aborted', name='scan_state', native_enum=False, create_constraint=True, length=16), nullable=False),
    sa.Column('abort_reason', sa.Text(), nullable=True),
    sa.Column('report', JSON_DOC, nullable=True),
    sa.Column('max_cobb_estimate_deg', sa.Double(), nullable=True),
    sa.Column('created_by_id', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('started_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('ended_at', sa.DateTime(timezone=True), nullable=True),
    sa.CheckConstraint('target_force_n > 0', name=op.f('ck_scans_force_positive')),
    sa.ForeignKeyConstraint(['created_by_id'], ['users.id'], name=op.f('fk_scans_created_by_id_users'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['gain_model_id'], ['gain_models.id'], name=op.f('fk_scans_gain_model_id_gain_models'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['patient_id'], ['patients.id'], name=op.f('fk_scans_patient_id_patients'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['preset_id'], ['force_presets.id'], name=op.f('fk_scans_preset_id_force_presets'), ondelete='RESTRICT'),
    sa.ForeignKeyConstraint(['robot_id'], ['robots.id'], name=op.f('fk_scans_robot_id_robots'), ondelete='RESTRICT'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_scans'))
    )
    with op.batch_alter_table('scans', schema=None) as batch_op:
        batch_op.create_index('ix_scans_patient_created', ['patient_id', 'created_at'], unique=False)
        batch_op.create_index(batch_op.f('ix_scans_robot_id'), ['robot_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_scans_state'), ['state'], unique=False)
        batch_op.create_index('uq_scans_active_robot', ['robot_id'], unique=True, sqlite_where=sa.text("state IN ('running', 'stopping')"), postgresql_where=sa.text("state IN ('running', 'stopping')"))

    op.create_table('scan_artifacts',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('scan_id', sa.Integer(), nullable=False),
    sa.Column('name', sa.String(length=128), nullable=False),
    sa.Column('relpath', sa.String(length=500), nullable=False),
    sa.Column('media_type', sa.String(length=64), nullable=False),
    sa.Column('size_bytes', sa.Integer(), nullable=False),
    sa.Column('sha256', sa.String(length=64), nullable=False),
    sa.Column('complete', sa.Boolean(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['scan_id'], ['scans.id'], name=op.f('fk_scan_artifacts_scan_id_scans'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_scan_artifacts')),
    sa.UniqueConstraint('scan_id', 'name', name='uq_scan_artifacts_scan_name')
    )
    with op.batch_alter_table('scan_artifacts', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_scan_artifacts_scan_id'), ['scan_id'], unique=False)

    op.create_table('scan_events',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('scan_id', sa.Integer(), nullable=False),
    sa.Column('at', sa.DateTime(timezone=True), nullable=False),
    sa.Column('kind', sa.Enum('state', 'safety', 'command', 'error', name='scan_event_kind', native_enum=False, create_constraint=True, length=16), nullable=False),
    sa.Column('state', sa.String(length=32), nullable=True),
    sa.Column('time_s', sa.Double(), nullable=True),
    sa.Column('message', sa.Text(), nullable=False),
    sa.Column('data', JSON_DOC, nullable=False),
    sa.ForeignKeyConstraint(['scan_id'], ['scans.id'], name=op.f('fk_scan_events_scan_id_scans'), ondelete='CASCADE'),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_scan_events'))
    )
    with op.batch_alter_table('scan_events', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_scan_events_scan_id'), ['scan_id'], unique=False)



def downgrade() -> None:
    with op.batch_alter_table('scan_events', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_scan_events_scan_id'))

    op.drop_table('scan_events')
    with op.batch_alter_table('scan_artifacts', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_scan_artifacts_scan_id'))

    op.drop_table('scan_artifacts')
    with op.batch_alter_table('scans', schema=None) as batch_op:
        batch_op.drop_index('uq_scans_active_robot', sqlite_where=sa.text("state IN ('running', 'stopping')"), postgresql_where=sa.text("state IN ('running', 'stopping')"))
        batch_op.drop_index(batch_op.f('ix_scans_state'))
        batch_op.drop_index(batch_op.f('ix_scans_robot_id'))
        batch_op.drop_index('ix_scans_patient_created')

    op.drop_table('scans')
    op.drop_table('gain_models')
    with op.batch_alter_table('demonstrations', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_demonstrations_session_id'))

    op.drop_table('demonstrations')
    with op.batch_alter_table('demonstration_sessions', schema=None) as batch_op:
        batch_op.drop_index('uq_demonstration_sessions_recording_robot', sqlite_where=sa.text("state = 'recording'"), postgresql_where=sa.text("state = 'recording'"))
        batch_op.drop_index(batch_op.f('ix_demonstration_sessions_robot_id'))

    op.drop_table('demonstration_sessions')
    with op.batch_alter_table('audit_events', schema=None) as batch_op:
        batch_op.drop_index('ix_audit_events_resource')
        batch_op.drop_index(batch_op.f('ix_audit_events_at'))

    op.drop_table('audit_events')
    op.drop_table('users')
    op.drop_table('robots')
    op.drop_table('patients')
    op.drop_table('force_presets')
