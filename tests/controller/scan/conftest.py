from __future__ import annotations

from pathlib import Path

import pytest

from cli.scan import DEFAULT_PHANTOM_SPEC


@pytest.fixture(scope="session")
def phantom_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The default right-thoracic 30° phantom, built once."""
    from models.phantom import build_phantom, load_spec

    folder = tmp_path_factory.mktemp("phantom") / "right-thoracic-30"
    build_phantom(load_spec(DEFAULT_PHANTOM_SPEC)).save(folder)
    return folder
