"""Robot descriptions shipped with SonoSpine, found by path inside the package (nothing is fetched at run time)."""

from __future__ import annotations

from pathlib import Path

ASSETS_DIR = Path(__file__).resolve().parent
XARM6_PROBE_URDF = ASSETS_DIR / "xarm6" / "xarm6_probe.urdf"
