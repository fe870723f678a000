"""The console's server: FastAPI service, database, worker supervision, exports, and the ``sonospine`` CLI."""
