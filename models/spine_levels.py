"""The names of the vertebral levels, cranial to caudal: shared anatomy, not any patient's (or phantom's) truth."""

from __future__ import annotations

CERVICAL = tuple(f"C{i}" for i in range(1, 8))
THORACIC = tuple(f"T{i}" for i in range(1, 13))
LUMBAR = tuple(f"L{i}" for i in range(1, 6))
LEVEL_NAMES: tuple[str, ...] = THORACIC + LUMBAR
"""The levels a scoliosis scan covers, cranial to caudal (index 0 = T1, 16 = L5)."""
ALL_LEVELS: tuple[str, ...] = CERVICAL + THORACIC + LUMBAR + ("S1",)
