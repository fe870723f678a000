"""Progress bars of the command line. They draw on stderr, so that a command's JSON on stdout stays parseable
(``sonospine bench … | jq``)."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, TimeElapsedColumn

STDERR = Console(stderr=True)


def progress_bar(*columns: ProgressColumn | str, **options: Any) -> Progress:
    """A bar on stderr; by default: description, bar, done/total, elapsed time."""
    shown = columns or (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    return Progress(*shown, console=STDERR, **options)
