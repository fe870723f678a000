"""The worker link: typed commands (backend → worker) and events (worker → backend) as JSON lines.

One message per line, ``{"type": "<name>", ...fields}``, UTF-8, over a stream socket. JSON keeps the link
readable in logs and language-neutral; at the telemetry rate (≤ 1 kHz, a few hundred bytes each) its cost is
negligible next to the control tick, and it is never encoded on the control thread.

Version ``PROTOCOL_VERSION`` is sent in ``Hello``; a backend refuses a worker that speaks another one.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from controller.errors import ControllerError

PROTOCOL_VERSION = 1
MAX_LINE_BYTES = 64 * 1024 * 1024  # a Done event carries the job's report; frames are recorded on disk, and
# only a throttled JPEG preview of the newest one travels on the link (``LiveFrame``, for the live view)


class ProtocolError(ControllerError):
    """A line on the worker link is not a valid message of this protocol version."""


@dataclass(frozen=True)
class Message:
    TYPE: ClassVar[str] = ""


# Commands, backend → worker -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Start(Message):
    """Run ``job`` with ``params``; record into ``artifact_dir``; the worker owns the robot until it exits."""

    TYPE: ClassVar[str] = "start"
    scan_id: int
    job: str
    params: dict[str, Any]
    artifact_dir: str
    telemetry_hz: float = 100.0
    backend_silence_s: float = 0.2
    realtime: bool = True
    robot_lease: str | None = None  # the robot's lease file (controller.worker.lease); None: no lease (tests)
    lease_wait_s: float = 15.0  # how long to wait for a worker left from before to end its stop and retract
    rt_priority: int = 0  # a paced loop runs in SCHED_FIFO at this priority where permitted (0: normal class)


@dataclass(frozen=True)
class Stop(Message):
    """Controlled stop: the job ends its motion, lifts off and retracts, then reports ``Done``."""

    TYPE: ClassVar[str] = "stop"
    reason: str


@dataclass(frozen=True)
class Abort(Message):
    """Like ``Stop`` (a job is never cut off mid-contact), but the outcome is recorded as aborted."""

    TYPE: ClassVar[str] = "abort"
    reason: str


@dataclass(frozen=True)
class Heartbeat(Message):
    TYPE: ClassVar[str] = "heartbeat"
    seq: int


# Events, worker → backend ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hello(Message):
    TYPE: ClassVar[str] = "hello"
    pid: int
    protocol: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class StateChanged(Message):
    """The job's own state (e.g. approach, contact, sweep, retract) changed at job time ``time_s``."""

    TYPE: ClassVar[str] = "state"
    state: str
    time_s: float


@dataclass(frozen=True)
class Telemetry(Message):
    """One decimated control sample. Positions [m], quaternion (w, x, y, z), forces [N]."""

    TYPE: ClassVar[str] = "telemetry"
    seq: int
    time_s: float
    state: str
    force_n: float | None
    target_force_n: float | None
    p_world_probe_m: list[float] | None = None
    q_world_probe_wxyz: list[float] | None = None
    values: dict[str, float | None] = field(default_factory=dict)
    dropped: int = 0  # telemetry samples dropped so far because the link was slower than the loop


@dataclass(frozen=True)
class LiveFrame(Message):
    """A preview of the newest ultrasound frame for the live view (at most ~10 Hz; the frames file has them all).

    ``data_b64`` is the image as ``media_type`` (JPEG), ``scale`` its pixels per stored-image pixel (detection
    coordinates ``x_px``/``y_px`` refer to the stored image), ``T_world_probe`` (4, 4) where it was taken.
    """

    TYPE: ClassVar[str] = "frame"
    time_s: float
    media_type: str
    data_b64: str
    width: int
    height: int
    scale: float
    T_world_probe: list[list[float]]
    detection: dict[str, float | None] | None = None


@dataclass(frozen=True)
class SafetyNotice(Message):
    """A safety event: from the job's safety layer, or the worker's own (``backend_silent``)."""

    TYPE: ClassVar[str] = "safety"
    kind: str
    message: str
    time_s: float
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class WorkerHeartbeat(Message):
    TYPE: ClassVar[str] = "heartbeat"
    seq: int
    tick: int
    time_s: float


@dataclass(frozen=True)
class Error(Message):
    TYPE: ClassVar[str] = "error"
    kind: str
    message: str


@dataclass(frozen=True)
class ArtifactInfo:
    """A file the worker finished in the scan's artifact directory (``name`` is relative to it)."""

    name: str
    media_type: str
    size_bytes: int
    sha256: str
    complete: bool = True


@dataclass(frozen=True)
class Done(Message):
    """The job ended (finished, or stopped with ``stop_reason``); ``result`` is its report, as the job gave it.

    ``aborted``: the end was an abort (a robot stop, the backend falling silent) or the job's own stop (a safety
    rule, a QP that kept failing), so the scan did not do what it was asked; a person's controlled stop is not.
    """

    TYPE: ClassVar[str] = "done"
    result: dict[str, Any]
    artifacts: list[ArtifactInfo]
    stop_reason: str | None = None
    aborted: bool = False
    loop: dict[str, float] = field(default_factory=dict)  # ticks, deadline misses, overruns, lateness, step [µs]


COMMANDS: dict[str, type[Message]] = {m.TYPE: m for m in (Start, Stop, Abort, Heartbeat)}
EVENTS: dict[str, type[Message]] = {
    m.TYPE: m for m in (Hello, StateChanged, Telemetry, LiveFrame, SafetyNotice, WorkerHeartbeat, Error, Done)
}


def finite_or_none(value: Any) -> Any:
    """JSON-ready copy: numpy values become Python ones; NaN/inf (JSON has none) become null."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_none(v) for v in value]
    return value


def encode(message: Message) -> bytes:
    body = {"type": message.TYPE, **dataclasses.asdict(message)}
    return json.dumps(finite_or_none(body), allow_nan=False, separators=(",", ":")).encode() + b"\n"


def decode(line: bytes, registry: dict[str, type[Message]]) -> Message:
    """Parse one line into a message of ``registry`` (``COMMANDS`` or ``EVENTS``); ``ProtocolError`` if it isn't."""
    try:
        body = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ProtocolError(f"worker link: a line is not JSON ({e}); got {line[:80]!r}") from e
    if not isinstance(body, dict) or not isinstance(body.get("type"), str):
        raise ProtocolError(f"worker link: a message must be an object with a 'type'; got {line[:80]!r}")
    kind = body.pop("type")
    cls = registry.get(kind)
    if cls is None:
        raise ProtocolError(f"worker link: unknown message type {kind!r}; allowed: {', '.join(sorted(registry))}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(body) - names
    if unknown:
        raise ProtocolError(f"worker link: {kind!r} has unknown field(s) {sorted(unknown)}; allowed: {sorted(names)}")
    if cls is Done and isinstance(body.get("artifacts"), list):
        body["artifacts"] = [ArtifactInfo(**a) for a in body["artifacts"] if isinstance(a, dict)]
    try:
        return cls(**body)
    except TypeError as e:
        raise ProtocolError(f"worker link: {kind!r} is missing a field ({e})") from e
