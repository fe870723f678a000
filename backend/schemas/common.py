"""Field types shared by the schemas: bounded ids, finite numbers, printable text."""

from __future__ import annotations

import datetime as dt
import unicodedata
from typing import Annotated, Generic, TypeVar

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, StringConstraints

# Ids are PostgreSQL ``integer``; a bigger number can't name a record (and must not reach the driver).
MAX_ID = 2_147_483_647
Id = Annotated[int, Field(ge=1, le=MAX_ID)]


def _printable(value: str) -> str:
    # NUL and other control characters are refused: PostgreSQL rejects NUL in text, and none belongs in a name.
    bad = [c for c in value if unicodedata.category(c) in ("Cc", "Cs") and c not in "\n\t"]
    if bad:
        raise ValueError(f"contains control character(s) {', '.join(repr(c) for c in sorted(set(bad)))}")
    return value


def _single_line(value: str) -> str:
    if "\n" in value or "\t" in value:
        raise ValueError("must be a single line (no newline or tab)")
    return value


Name64 = Annotated[
    str,
    StringConstraints(strip_whitespace=True, min_length=1, max_length=64),
    AfterValidator(_printable),
    AfterValidator(_single_line),
]
Name128 = Annotated[
    str,
    StringConstraints(strip_whitespace=True, min_length=1, max_length=128),
    AfterValidator(_printable),
    AfterValidator(_single_line),
]
Text500 = Annotated[str, StringConstraints(max_length=500), AfterValidator(_printable)]
Text1000 = Annotated[str, StringConstraints(max_length=1000), AfterValidator(_printable)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


def _to_utc(value: dt.datetime) -> dt.datetime:
    if value.tzinfo is None:
        value = value.replace(tzinfo=dt.UTC)  # a time without zone is taken as UTC
    try:
        return value.astimezone(dt.UTC)
    except OverflowError as e:
        raise ValueError(f"{value.isoformat()} is out of range once converted to UTC") from e


UtcTimestamp = Annotated[dt.datetime, AfterValidator(_to_utc)]


class Schema(BaseModel):
    """Base of every request body: unknown fields are an error, not silently dropped."""

    model_config = ConfigDict(extra="forbid")


class PublicSchema(BaseModel):
    model_config = ConfigDict(from_attributes=True)


T = TypeVar("T")


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    limit: int
    offset: int


class Message(BaseModel):
    detail: str


class FieldError(BaseModel):
    loc: list[str | int]
    msg: str
    type: str


class ErrorBody(BaseModel):
    """Every error response: a sentence a person can act on, a stable machine code, and for 422 the fields."""

    detail: str
    code: str
    errors: list[FieldError] | None = None
