"""The render-based error of the editing study's matching trials (the ``error`` column)."""
from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ...images import read_image
from ...metrics import get as get_metric
from ...stimuli import render as render_module  # looked up per call: a test substitutes render_image
from ...stimuli.geometry import load_geometry
from ...stimuli.lighting import get_lighting
from ...stimuli.materials import PARAMETERS, Material
from ...stimuli.scene import build_scene
from .export import ErrorFunction

__all__ = ["rendered_error"]


def rendered_error(*, variant: str | None = None, cache_dir: str | os.PathLike | None = None,
                   render_lock: threading.Lock | None = None) -> ErrorFunction:
    """An :data:`ErrorFunction`: render the final parameters like the target and take the cubic
    root distance (``translucency.metrics.get("cubic_root")``).

    The final material is rendered on the study's geometry under the trial's lighting at the
    study's resolution, spp and seed 0, the settings of the target renders, and compared with the
    target's stored image (``target_images`` in the log); a target without a stored image of that
    size is rendered with the same settings.
    """
    metric = get_metric("cubic_root")
    lock = render_lock or threading.Lock()
    geometries: dict[str, Any] = {}
    # Every trial of a (target, lighting) compares with the same reference: read or render it once.
    references: dict[tuple[Any, ...], np.ndarray] = {}

    def render(material: Material, geometry: str, lighting: str, config: Mapping[str, Any]) -> np.ndarray:
        if geometry not in geometries:
            geometries[geometry] = load_geometry(geometry, cache_dir=cache_dir)
        w, h, spp = int(config["width"]), int(config["height"]), int(config["spp"])
        scene = build_scene(material, geometries[geometry], get_lighting(lighting), width=w, height=h, spp=spp)
        with lock:
            return render_module.render_image(scene, spp=spp, seed=0, variant=variant)

    def error(row: Mapping[str, Any], config: Mapping[str, Any]) -> float | None:
        target = next((t for t in config.get("targets", []) if t["id"] == row["target_id"]), None)
        if target is None or not target.get("material"):
            return None
        lighting = str(row["lighting"])
        geometry = target.get("geometry") or config["geometry"]
        final = render(Material(*(float(row[k]) for k in PARAMETERS)), geometry, lighting, config)
        key = (target["id"], geometry, lighting, config["width"], config["height"], config["spp"])
        reference = references.get(key)
        if reference is None:
            stored = (config.get("target_images") or {}).get(target["id"], {}).get(lighting)
            if stored and Path(stored).is_file():
                reference = read_image(stored)
                if reference.shape != final.shape:
                    reference = None
            if reference is None:
                reference = render(Material(**target["material"]), geometry, lighting, config)
            references[key] = reference
        return float(metric.distance(final, reference))

    return error
