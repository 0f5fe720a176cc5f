"""The render-based error of the editing study's matching trials (the ``error`` column)."""

from __future__ import annotations

import os
import threading
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ...images import read_image
from ...stimuli.material_renderer import MaterialRenderer, RenderImage, error_to_target
from ...stimuli.materials import PARAMETERS, Material
from ...stimuli.render import render_image
from .export import ErrorFunction

__all__ = ["rendered_error"]


def rendered_error(
    *,
    variant: str | None = None,
    cache_dir: str | os.PathLike | None = None,
    render_lock: threading.Lock | None = None,
    render_image: RenderImage = render_image,
) -> ErrorFunction:
    """An :data:`ErrorFunction`: render the final parameters like the target and take the cubic
    root distance (:func:`~translucency.stimuli.material_renderer.error_to_target`).

    The final material is rendered on the study's geometry under the trial's lighting at the
    study's resolution, spp and seed 0, the settings of the target renders, and the scene options
    of the study's stimulus set for that geometry when the log records them (``scene_options``:
    geometry spec -> microfacet distribution and medium scale; build_scene's defaults otherwise), and compared with the
    target's stored image (``target_images`` in the log); a target without a stored image of that
    size is rendered with the same settings. ``cache_dir`` is the folder of normalised meshes.
    ``render_image`` renders the scene dicts (the renderers' field: a test passes a stand-in).
    """
    lock = render_lock or threading.Lock()
    renderers: dict[tuple[Any, ...], MaterialRenderer] = {}
    # Every trial of a (target, lighting) compares with the same reference: read or render it once.
    references: dict[tuple[Any, ...], np.ndarray] = {}

    def renderer_for(geometry: str, config: Mapping[str, Any]) -> MaterialRenderer:
        key = (geometry, int(config["width"]), int(config["height"]), int(config["spp"]))
        if key not in renderers:
            renderers[key] = MaterialRenderer(
                geometry,
                resolution=key[1:3],
                spp=key[3],
                seed=0,
                variant=variant,
                geometry_cache_dir=cache_dir,
                render_image=render_image,
                **dict((config.get("scene_options") or {}).get(str(geometry)) or {}),
            )
        return renderers[key]

    def error(row: Mapping[str, Any], config: Mapping[str, Any]) -> float | None:
        target = next((t for t in config.get("targets", []) if t["id"] == row["target_id"]), None)
        if target is None or not target.get("material"):
            return None
        lighting = str(row["lighting"])
        geometry = target.get("geometry") or config["geometry"]
        renderer = renderer_for(geometry, config)
        key = (target["id"], geometry, lighting, config["width"], config["height"], config["spp"])
        reference = references.get(key)
        if reference is None:
            stored = (config.get("target_images") or {}).get(target["id"], {}).get(lighting)
            if stored and Path(stored).is_file():
                reference = read_image(stored)
                if reference.shape[:2] != (renderer.height, renderer.width):
                    reference = None
            if reference is None:
                with lock:
                    reference = renderer.render(Material(**target["material"]), lighting)
            references[key] = reference
        with lock:
            return error_to_target(renderer, Material(*(float(row[k]) for k in PARAMETERS)), reference, lighting)

    return error
