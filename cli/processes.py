"""Processes as the kernel lists them (Linux ``/proc``): who descends from whom, and who is still alive.

A benchmark or test that must tell whether a server left anything running cannot trust the server's own account;
it reads ``/proc``. A process is named by its pid *and* its start time, so a pid the kernel has handed to a new
process is never mistaken for the old one. Workers run in sessions of their own (``start_new_session``): their
children keep the worker's session id after the worker is gone, which is how an orphan is still found.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

PROC = Path("/proc")


@dataclass(frozen=True)
class ProcessInfo:
    pid: int
    ppid: int
    pgid: int
    sid: int
    start_ticks: int  # start time after boot [clock ticks]: with the pid, names the process for good
    state: str  # R, S, D, T, Z, ...
    command: str

    @property
    def key(self) -> tuple[int, int]:
        return (self.pid, self.start_ticks)


def read_process(pid: int) -> ProcessInfo | None:
    """The process ``pid``, or None if there is none (or it is a zombie waiting to be reaped: nothing runs)."""
    try:
        stat = (PROC / str(pid) / "stat").read_text()
        raw = (PROC / str(pid) / "cmdline").read_bytes()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    name, rest = stat[stat.index("(") + 1 : stat.rindex(")")], stat[stat.rindex(")") + 2 :].split()
    # fields after the name: state ppid pgrp session ... starttime is field 22 of stat (index 19 here)
    info = ProcessInfo(
        pid=pid,
        ppid=int(rest[1]),
        pgid=int(rest[2]),
        sid=int(rest[3]),
        start_ticks=int(rest[19]),
        state=rest[0],
        command=raw.replace(b"\0", b" ").decode(errors="replace").strip() or f"[{name}]",
    )
    return None if info.state == "Z" else info


def all_processes() -> list[ProcessInfo]:
    found = []
    for entry in os.scandir(PROC):
        if entry.name.isdigit():
            info = read_process(int(entry.name))
            if info is not None:
                found.append(info)
    return found


def descendants(root_pid: int, processes: Iterable[ProcessInfo] | None = None) -> list[ProcessInfo]:
    """Every process below ``root_pid`` in the parent tree (children, their children, ...), not the root."""
    listed = list(all_processes() if processes is None else processes)
    children: dict[int, list[ProcessInfo]] = {}
    for p in listed:
        children.setdefault(p.ppid, []).append(p)
    found, frontier = [], [root_pid]
    while frontier:
        for child in children.get(frontier.pop(), []):
            found.append(child)
            frontier.append(child.pid)
    return found


def still_alive(known: Iterable[ProcessInfo], sessions: Iterable[int] = ()) -> list[ProcessInfo]:
    """Of the ``known`` processes, those still running (same pid and start time); and any running process in one
    of ``sessions`` (an orphan whose parent died before it was seen)."""
    wanted = {p.key for p in known}
    session_ids = set(sessions)
    return [p for p in all_processes() if p.key in wanted or (session_ids and p.sid in session_ids)]
