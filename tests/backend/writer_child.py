"""Child process for the kill-during-write test: writes artifacts and commits the rows naming them, forever.

Each round: an artifact file (atomic write), then one transaction with a scan, its event and its artifact row;
after the commit returns it prints the scan id. The parent kills it with SIGKILL at an arbitrary moment.
"""

from __future__ import annotations

import hashlib
import random
import sys
from pathlib import Path

from backend.artifacts import ArtifactStore
from backend.db.engine import make_engine, make_session_factory
from backend.db.tables import ForceSource, Scan, ScanArtifact, ScanEvent, ScanEventKind, ScanState


def main(url: str, root: str, patient_id: int, robot_id: int, user_id: int, seed: int) -> None:
    rng = random.Random(seed)
    store = ArtifactStore(Path(root))
    sessions = make_session_factory(make_engine(url))
    round_ = 0
    while True:
        round_ += 1
        data = rng.randbytes(rng.randint(10_000, 400_000))
        with sessions() as db:
            scan = Scan(
                patient_id=patient_id,
                robot_id=robot_id,
                target_force_n=10.0,
                force_source=ForceSource.explicit,
                job="hold",
                state=ScanState.done,
                created_by_id=user_id,
            )
            db.add(scan)
            db.flush()
            stored = store.put(f"scans/{scan.id}/blob-{seed}-{round_}.bin", data)  # file complete before the row
            db.add(ScanEvent(scan_id=scan.id, kind=ScanEventKind.state, state="done", message=f"round {round_}"))
            db.add(
                ScanArtifact(
                    scan_id=scan.id,
                    name="blob.bin",
                    relpath=stored.relpath,
                    media_type="application/octet-stream",
                    size_bytes=stored.size_bytes,
                    sha256=hashlib.sha256(data).hexdigest(),
                )
            )
            db.commit()
            print(scan.id, flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], *map(int, sys.argv[3:7]))
