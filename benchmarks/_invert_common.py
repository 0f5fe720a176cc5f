"""Shared helper of the inverse-rendering benchmarks (invert.py, invert_evaluate.py, invert_probe.py;
not part of the package)."""
from __future__ import annotations

from pathlib import Path
from typing import Any


def load_benchmark_manifold(work: Path) -> tuple[Any, Any, dict[str, Any], dict[str, Any]]:
    """``(model, geometry, scene options, render settings)`` of the manifold in ``work/manifold``:
    the stimulus set's geometry, microfacet distribution and medium scale, which every render that
    is compared with its targets must use."""
    from translucency.manifold.grid import render_settings, stimulus_geometry
    from translucency.manifold.model import load_manifold

    model = load_manifold(Path(work) / "manifold")
    settings = render_settings(model)
    geometry = stimulus_geometry(settings["stimuli"])
    scene = {"distribution": settings["distribution"], "medium_scale": settings["medium_scale"]}
    return model, geometry, scene, settings
