"""Kill a writer with SIGKILL at arbitrary moments: nothing it committed is lost, no row is half-written, and
no committed row points at a missing or half-written file."""

from __future__ import annotations

import hashlib
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from sqlalchemy import func, select

from backend.api.state import AppState
from backend.db.tables import Role, Scan, ScanArtifact, ScanEvent
from tests.backend.conftest import Actor

ROUNDS = 4


def test_no_committed_loss_and_no_partial_rows(
    state: AppState, seeded: dict[str, int], actors: dict[Role, Actor], tmp_path: Path
) -> None:
    url = state.settings.resolved_database_url
    root = state.store.root
    rng = random.Random(20240611)
    committed: set[int] = set()
    for round_ in range(ROUNDS):
        child = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "tests.backend.writer_child",
                url,
                str(root),
                str(seeded["patient"]),
                str(seeded["robot"]),
                str(actors[Role.admin].user_id),
                str(round_),
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert child.stdout is not None
        for _ in range(rng.randint(3, 12)):
            line = child.stdout.readline()
            assert line, "writer child died on its own"
            committed.add(int(line))
        time.sleep(rng.uniform(0.0, 0.03))  # land somewhere in the next file write or transaction
        child.send_signal(signal.SIGKILL)
        for line in child.stdout:  # lines already printed (committed) before the kill
            committed.add(int(line))
        assert child.wait(10) == -signal.SIGKILL

    with state.sessions() as db:
        scan_ids = set(db.scalars(select(Scan.id)))
        assert committed <= scan_ids, f"committed scans lost: {sorted(committed - scan_ids)}"
        events = dict(db.execute(select(ScanEvent.scan_id, func.count()).group_by(ScanEvent.scan_id)).all())
        artifacts = db.scalars(select(ScanArtifact)).all()
        by_scan = {a.scan_id: a for a in artifacts}
        for scan_id in scan_ids:
            assert events.get(scan_id) == 1 and scan_id in by_scan, f"scan {scan_id} is missing part of its rows"
        for artifact in artifacts:
            path = state.store.path(artifact.relpath)
            assert path.is_file(), f"row {artifact.id} names a missing file"
            data = path.read_bytes()
            assert len(data) == artifact.size_bytes and hashlib.sha256(data).hexdigest() == artifact.sha256
    state.store.sweep_temporaries()
    assert not list(root.rglob(".*.tmp-*"))
    assert len(committed) >= ROUNDS * 3
