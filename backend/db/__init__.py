"""Database: SQLAlchemy 2 tables, engine set-up and migrations (alembic, in ``migrations/``)."""
