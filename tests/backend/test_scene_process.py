"""The backend's side of the 3D scene process: demonstrations recorded in the 3D view come back as JSON lines."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path
from typing import Any

import pytest

from backend.api import frontend
from backend.api.frontend import SceneProcess


def test_a_long_demonstration_line_is_read_back_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A 60 s recording is ~0.7 MB on one line (asyncio's default cap of 64 KiB was a 6 s one, and it silently
    ended the reader); a line over the limit is dropped with an error and the next one still arrives."""
    stored: list[dict[str, Any]] = []
    monkeypatch.setattr(frontend, "_store_demonstration", lambda state, message: stored.append(message))
    monkeypatch.setattr(SceneProcess, "LINE_LIMIT_BYTES", 2 << 20)
    samples = [[0.05 * k, *([0.123456789] * 24)] for k in range(1200)]  # 60 s at 20 Hz
    lines = [
        {"type": "demonstration", "session_id": 1, "document": {"samples": samples}},
        {"type": "demonstration", "session_id": 2, "document": {"pad": "x" * (3 << 20)}},  # over the limit
        {"type": "demonstration", "session_id": 3, "document": {}},
    ]
    source = tmp_path / "lines.jsonl"
    source.write_text("".join(json.dumps(line) + "\n" for line in lines))
    assert len(json.dumps(lines[0])) > 64 << 10

    async def read_back() -> None:
        scene = SceneProcess(state=None)  # type: ignore[arg-type]
        with (tmp_path / "scene.log").open("ab") as log_file:
            code = f"import sys; sys.stdout.write(open({str(source)!r}).read())"
            scene._proc = await scene._spawn([sys.executable, "-c", code], log_file)
        await asyncio.wait_for(scene._read_back(tmp_path / "scene.log"), 30)
        await scene._proc.wait()

    asyncio.run(read_back())
    assert [m["session_id"] for m in stored] == [1, 3]
    assert stored[0]["document"]["samples"] == samples
