"""Shared fixtures.

``shared_data`` resolves ``../shared/data`` from the repository root (or ``$TRANSLUCENCY_SHARED_DATA``).
When it is absent a test that needs it is skipped with the reason, except under CI (``CI=true``),
where its absence fails the test: a real-data test must never pass CI unnoticed.
``artifacts_dir`` is where tests leave screenshots and failing renders for a person to look at.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
# editor_helpers (a synthetic manifold, a fake renderer, study configs) serve the editor tests and
# the editing-study tests in tests/studies alike.
sys.path.insert(0, str(REPO_ROOT / "tests" / "editor"))


def _shared_data_root() -> Path:
    env = os.environ.get("TRANSLUCENCY_SHARED_DATA")
    return Path(env) if env else REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    root = _shared_data_root()
    if not root.is_dir():
        message = f"shared test data not found at {root} (set TRANSLUCENCY_SHARED_DATA)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message + ": it must be present under CI")
        pytest.skip(message)
    return root


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    path = REPO_ROOT / "test-artifacts"
    path.mkdir(exist_ok=True)
    return path


@pytest.fixture(scope="session")
def synthetic_manifold(tmp_path_factory) -> Path:
    """A small manifold folder with fake stimuli (editor_helpers), built once per test session."""
    from editor_helpers import write_synthetic_manifold

    return write_synthetic_manifold(tmp_path_factory.mktemp("editor-manifold"))


@pytest.fixture
def fake_renderer():
    """A renderer factory for the editor's app that returns a cheap synthetic image."""
    from editor_helpers import fake_render

    return lambda geometry: fake_render


@pytest.fixture
def uniform_learned_weights(tmp_path, shared_data) -> Path:
    """A weights file as ``study learn-metric`` writes it: uniform weights over the shared SqueezeNet
    backbone (what the report and command tests of the learned metric read)."""
    import numpy as np

    from translucency.metrics.io import write_channel_weights
    from translucency.metrics.learned import ChannelWeights, file_sha256

    backbone = shared_data / "lpips" / "squeezenet1_1_features.pth"
    learned = ChannelWeights(
        net="squeeze",
        layer_channels=(64, 128, 256, 384, 384, 512, 512),
        weights=np.full(2240, 0.01),
        backbone_sha256=file_sha256(backbone),
        provenance={"backbone_weights": str(backbone)},
    )
    return write_channel_weights(tmp_path / "weights.json", learned)
