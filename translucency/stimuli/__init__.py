"""Stimuli: materials, geometry, lighting rigs, scenes, rendering, the render cache and batches."""
from .materials import BOUNDS, IOR, Material, MaterialSampler, sample_materials
from .io import StimulusSet, materials_frame, read_materials_csv, read_stimulus_set, write_materials_csv
from ._mitsuba import mitsuba_module, set_variant
from .lighting import LIGHTINGS, LightingRig, get_lighting
from .scene import TRAVERSAL_KEYS, build_scene, material_parameters
from .render import SplitRender, load_scene, object_mask, render_halves, render_image
from .cache import RenderCache, default_cache_dir
from .batch import PARTS, render_set, render_stimulus_set

__all__ = [
    "BOUNDS", "IOR", "Material", "MaterialSampler", "sample_materials",
    "StimulusSet", "materials_frame", "read_materials_csv", "read_stimulus_set", "write_materials_csv",
    "mitsuba_module", "set_variant",
    "LIGHTINGS", "LightingRig", "get_lighting",
    "TRAVERSAL_KEYS", "build_scene", "material_parameters",
    "SplitRender", "load_scene", "object_mask", "render_halves", "render_image",
    "RenderCache", "default_cache_dir", "PARTS", "render_set", "render_stimulus_set",
]

from .geometry import (  # noqa: E402
    BUILTIN_GEOMETRIES, Geometry, ThicknessStats, load_geometry, measure_thickness, thickness_matched_size,
)

__all__ += ["BUILTIN_GEOMETRIES", "Geometry", "ThicknessStats", "load_geometry", "measure_thickness", "thickness_matched_size"]

from .denoise import denoise_image, denoise_render, render_features  # noqa: E402  (pyoidn is imported on use)

__all__ += ["denoise_image", "denoise_render", "render_features"]
