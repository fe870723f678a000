"""The artifact store's paths and atomic writes; the telemetry hub's slow-client rule."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from backend.artifacts import ArtifactStore
from backend.errors import NotFound
from backend.services.telemetry import TelemetryHub


def test_paths_cannot_leave_the_store(tmp_path: Path) -> None:
    store = ArtifactStore(tmp_path / "store")
    for escape in ("../outside", "scans/../../x", "/etc/passwd"):
        with pytest.raises(NotFound):
            store.path(escape)
    stored = store.put("scans/1/a.bin", b"abc")
    assert store.read(stored.relpath) == b"abc" and stored.size_bytes == 3


def test_temporaries_of_a_crash_are_swept_and_finished_files_kept(tmp_path: Path) -> None:
    store = ArtifactStore(tmp_path)
    store.put("scans/2/coronal.png", b"png")
    leftover = tmp_path / "scans" / "2" / ".report.json.tmp-4242"
    leftover.write_bytes(b"half")
    assert store.sweep_temporaries() == 1
    assert not leftover.exists() and (tmp_path / "scans" / "2" / "coronal.png").read_bytes() == b"png"


def test_a_slow_subscriber_loses_its_oldest_messages_only() -> None:
    async def scenario() -> tuple[list[int], int]:
        hub = TelemetryHub()
        hub.bind(asyncio.get_running_loop())
        sub = hub.subscribe(7)
        for seq in range(1000):
            hub.publish(7, {"type": "telemetry", "seq": seq})
        await asyncio.sleep(0.05)  # let the loop deliver
        seqs = []
        while not sub.queue.empty():
            seqs.append(sub.queue.get_nowait()["seq"])
        return seqs, sub.dropped

    seqs, dropped = asyncio.run(scenario())
    assert seqs == list(range(1000 - len(seqs), 1000))  # the newest, in order
    assert dropped == 1000 - len(seqs) > 0
