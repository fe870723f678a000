"""``sonospine bench soak``: its counters come from reality.

The checking functions find what they claim to find (a file gone from under its row, a file no row names, an
orphan whose parent died before it was seen), and a real run (one scan, no load) counts the worker and pulse it
watched and reports a clean outcome with the numbers the worker gave."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from typer.testing import CliRunner

from cli.app import app
from cli.processes import descendants, read_process, still_alive
from cli.soak_checks import ArtifactRow, find_lost_artifacts


def _scan_folder(root: Path) -> Path:
    folder = root / "scans" / "7"
    (folder / "frames").mkdir(parents=True)
    for name in ("telemetry.csv", "result.json", "worker.log", "frames/frames.json", "frames/chunk-0000.npz"):
        (folder / name).write_text("x")
    (folder / ".result.json.tmp-123").write_text("x")  # a temporary: not a recording
    return folder


def _rows(*names: str) -> list[ArtifactRow]:
    return [ArtifactRow(7, name.split("/")[0], f"scans/7/{name}") for name in names]


def test_a_fully_registered_folder_has_nothing_lost(tmp_path: Path) -> None:
    folder = _scan_folder(tmp_path)
    rows = _rows("telemetry.csv", "result.json", "worker.log", "frames/frames.json")
    assert find_lost_artifacts(tmp_path, folder, rows).count == 0  # the chunks are read beside their header


def test_a_row_whose_file_is_gone_and_a_file_no_row_names_are_both_lost(tmp_path: Path) -> None:
    folder = _scan_folder(tmp_path)
    (folder / "result.json").unlink()
    lost = find_lost_artifacts(tmp_path, folder, _rows("telemetry.csv", "result.json", "worker.log"))
    assert lost.missing_files == ("scans/7/result.json",)
    assert lost.unregistered_files == ("scans/7/frames/chunk-0000.npz", "scans/7/frames/frames.json")
    assert lost.count == 3


def test_an_orphan_is_found_by_its_session_after_its_parent_died() -> None:
    """A child in a session of its own starts a grandchild and is killed: the grandchild, never seen as a
    descendant, is still found alive (and the dead child is not)."""
    code = (
        "import subprocess, sys, time; p = subprocess.Popen(['sleep', '60']); print(p.pid, flush=True); time.sleep(60)"
    )
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert child.stdout is not None
    grandchild_pid = int(child.stdout.readline())
    try:
        seen = [p for p in descendants(os.getpid()) if p.pid == child.pid]
        assert len(seen) == 1 and read_process(grandchild_pid) is not None
        child.kill()
        child.wait(10)
        alive = still_alive(seen, sessions={seen[0].sid})
        assert [p.pid for p in alive] == [grandchild_pid]
        os.kill(grandchild_pid, signal.SIGKILL)
        deadline = time.monotonic() + 5
        while still_alive(seen, sessions={seen[0].sid}):
            assert time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        child.kill()
        if read_process(grandchild_pid) is not None:
            os.kill(grandchild_pid, signal.SIGKILL)


def test_one_scan_without_load_is_counted_from_what_ran(tmp_path: Path) -> None:
    out = tmp_path / "soak.json"
    options = ["--scans", "1", "--cpu", "0", "--duration-s", "1", "--json", "--out", str(out)]
    result = CliRunner().invoke(app, ["bench", "soak", *options, "--workdir", str(tmp_path / "run")])
    assert result.exit_code == 0, result.output
    report = json.loads(out.read_text())
    summary = report["summary"]
    assert summary["scans"] == 1 and summary["done"] == 1, summary
    assert summary["spurious_stops"] == [] and summary["lost_artifacts"] == 0 and summary["leaked_processes"] == 0
    (scan,) = report["scans"]
    assert {"controller.worker", "controller.worker.pulse"} <= set(scan["processes_seen"]), scan["processes_seen"]
    assert scan["ticks"] > 1000 and scan["deadline_misses"] is not None and scan["deadline_misses"] <= scan["ticks"]
    files = {
        p.name for p in (Path(report["workdir"]) / "data" / "artifacts" / "scans" / str(scan["scan_id"])).iterdir()
    }
    assert {"telemetry.csv", "result.json", "worker.log"} <= files  # the folder the lost-artifact check read
    assert report["config"]["cpu_hogs"] == 0 and summary["meets_target"] is True
