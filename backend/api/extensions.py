"""Hooks that add to the app without the backend importing them (imports point backend ← frontend).

A package that sits above the backend (the browser console) calls ``register(fn)`` when it is imported;
``create_app`` then calls ``fn(app)`` on every app it builds, e.g. to mount pages and static files.
"""

from __future__ import annotations

from collections.abc import Callable

from fastapi import FastAPI

AppExtension = Callable[[FastAPI], None]
_extensions: list[AppExtension] = []


def register(extension: AppExtension) -> None:
    if extension not in _extensions:
        _extensions.append(extension)


def apply(app: FastAPI) -> None:
    for extension in _extensions:
        extension(app)
