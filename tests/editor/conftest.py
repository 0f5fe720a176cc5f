"""Fixtures of the editor tests (helpers in editor_helpers.py)."""
from __future__ import annotations

from pathlib import Path

import pytest

from editor_helpers import fake_render, write_synthetic_manifold


@pytest.fixture(scope="session")
def synthetic_manifold(tmp_path_factory) -> Path:
    return write_synthetic_manifold(tmp_path_factory.mktemp("editor-manifold"))


@pytest.fixture
def fake_renderer():
    return lambda geometry: fake_render
