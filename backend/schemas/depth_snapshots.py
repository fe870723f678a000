"""A depth image of the patient on a robot's table, and the two clicks a person makes on it to mark the scan region."""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from pydantic import BaseModel, Field

from backend.schemas.common import Schema

SNAPSHOT_ID_PATTERN = r"^[0-9a-f]{32}$"
SnapshotId = Annotated[str, Field(pattern=SNAPSHOT_ID_PATTERN, description="as returned by POST depth-snapshots")]
# A click: [column, row] in the depth image's pixels (fractions allowed: the console's canvas may be scaled).
Pixel = tuple[Annotated[float, Field(ge=0, le=8192)], Annotated[float, Field(ge=0, le=8192)]]
Level = Annotated[str, Field(min_length=2, max_length=3, description="vertebral level, e.g. L5, T1")]


class DepthSnapshotPublic(BaseModel):
    id: str
    robot_id: int
    width: int
    height: int
    camera: str
    taken_at: dt.datetime


class RegionMarks(Schema):
    """The scan region as a person clicked it on a depth snapshot: the start (lower vertebra) and the end (upper)."""

    snapshot_id: SnapshotId
    start_px: Pixel
    end_px: Pixel
    start_level: Level = "L5"
    end_level: Level = "T1"
