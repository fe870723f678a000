"""The worker link's messages (controller/worker/protocol.py)."""

from __future__ import annotations

import math

import pytest

from controller.worker.protocol import (
    COMMANDS,
    EVENTS,
    ArtifactInfo,
    Done,
    Heartbeat,
    ProtocolError,
    Start,
    Stop,
    Telemetry,
    decode,
    encode,
)


@pytest.mark.parametrize(
    "message",
    [
        Start(scan_id=3, job="hold", params={"ticks": 5}, artifact_dir="/tmp/x", telemetry_hz=100.0),
        Stop(reason="clinician pressed stop"),
        Heartbeat(seq=7),
    ],
)
def test_commands_round_trip(message: object) -> None:
    assert decode(encode(message), COMMANDS) == message  # type: ignore[arg-type]


def test_done_round_trips_with_its_artifacts() -> None:
    done = Done(
        result={"a": 1}, artifacts=[ArtifactInfo("telemetry.csv", "text/csv", 10, "ab" * 32)], loop={"ticks": 3}
    )
    assert decode(encode(done), EVENTS) == done


def test_non_finite_values_travel_as_null() -> None:
    line = encode(Telemetry(seq=1, time_s=0.1, state="sweep", force_n=math.nan, target_force_n=math.inf))
    decoded = decode(line, EVENTS)
    assert isinstance(decoded, Telemetry) and decoded.force_n is None and decoded.target_force_n is None


@pytest.mark.parametrize(
    ("line", "needle"),
    [
        (b"not json", "not JSON"),
        (b"[1, 2]", "an object with a 'type'"),
        (b'{"type": "launch_missiles"}', "unknown message type 'launch_missiles'"),
        (b'{"type": "stop"}', "missing a field"),
        (b'{"type": "stop", "reason": "x", "force": 1}', "unknown field(s) ['force']"),
    ],
)
def test_malformed_lines_are_refused_with_a_reason(line: bytes, needle: str) -> None:
    with pytest.raises(ProtocolError, match=None) as info:
        decode(line, COMMANDS)
    assert needle in str(info.value)


def test_commands_and_events_are_separate_vocabularies() -> None:
    with pytest.raises(ProtocolError):
        decode(encode(Start(scan_id=1, job="hold", params={}, artifact_dir="/x")), EVENTS)
