"""Everything the real-time control worker runs: robots, dynamics, tasks, QP, impedance, safety, scan.

Nothing in this package imports FastAPI, SQLAlchemy or viser (imports point models <- controller <- backend).
"""
