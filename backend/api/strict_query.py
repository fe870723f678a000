"""Query parameters a route does not know are an error, not silently ignored (a misspelt filter would otherwise
return an unfiltered list that looks like an answer)."""

from __future__ import annotations

from collections.abc import Awaitable, Callable

from fastapi import Request

from backend.errors import InvalidInput


def known_query(*names: str) -> Callable[[Request], Awaitable[None]]:
    """A dependency refusing any query parameter outside ``names`` with a 422 that lists the allowed ones."""
    allowed = frozenset(names)

    async def check(request: Request) -> None:
        unknown = sorted(set(request.query_params) - allowed)
        if unknown:
            raise InvalidInput(
                unknown[0],
                request.query_params[unknown[0]],
                f"unknown filter {unknown[0]!r}; the filters here are: {', '.join(sorted(allowed))}",
            )

    return check
