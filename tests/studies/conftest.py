"""Fixtures of the studies tests; the editing-study tests share the editor tests' helpers."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "editor"))  # editor_helpers

from _editing_helpers import TOKEN  # noqa: E402
from editor_helpers import fake_render, write_study_config, write_synthetic_manifold  # noqa: E402


@pytest.fixture(scope="session")
def synthetic_manifold(tmp_path_factory) -> Path:
    return write_synthetic_manifold(tmp_path_factory.mktemp("editor-manifold"))


@pytest.fixture
def fake_renderer():
    return lambda geometry: fake_render


@pytest.fixture
def config_path(tmp_path, synthetic_manifold):
    return write_study_config(tmp_path / "study", synthetic_manifold)


@pytest.fixture
def app_factory(config_path, fake_renderer, tmp_path):
    from translucency.editor.server import create_app  # FastAPI: only for the tests that serve

    def make(path=config_path, **kw):
        return create_app(user_study_config=path, db_path=tmp_path / "log.sqlite", admin_token=TOKEN,
                          renderer=fake_renderer, **kw)
    return make
