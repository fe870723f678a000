"""The control worker: a process per active scan that runs a ``ControlJob`` at its control rate.

``protocol`` (messages), ``link`` (transport), ``job`` (the ``ControlJob`` protocol), ``shell`` (the loop around
a job: heartbeats, pacing, telemetry, recording), ``artifacts``/``frames`` (crash-tolerant recording), ``jobs``
(registry). Nothing here imports FastAPI or SQLAlchemy: the backend talks to a worker only through the link.
"""
