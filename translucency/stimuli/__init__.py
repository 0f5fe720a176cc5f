"""Stimuli: materials, geometry, lighting rigs, scenes, rendering, the render cache and batches.

Lazy (``translucency._lazy``): ``translucency --help`` and the parsers import none of its modules.
"""

from .._lazy import lazy_package

# Public names by module, in load order.
__getattr__, __dir__ = lazy_package(
    __name__,
    {
        "materials": (
            "BOUNDS",
            "IOR",
            "Material",
            "MaterialSampler",
            "sample_materials",
            "sample_chromatic_materials",
            "hue_variants",
        ),
        "colour": ("albedo_from_hue_chroma", "linear_srgb_to_oklab", "oklab_to_linear_srgb", "oklch_of"),
        "io": ("StimulusSet", "materials_frame", "read_materials_csv", "read_stimulus_set", "write_materials_csv"),
        "_mitsuba": ("mitsuba_module", "set_variant"),
        "lighting": ("LIGHTINGS", "LightingRig", "get_lighting"),
        "scene": ("TRAVERSAL_KEYS", "build_scene", "material_parameters"),
        "render": ("SplitRender", "load_scene", "object_mask", "render_halves", "render_image"),
        "cache": ("RenderCache", "default_cache_dir"),
        "parts": ("PARTS", "StimulusParts"),
        "noise_target": ("noise_ratios", "refine_to_noise_target"),
        "batch": ("StimulusSetRequest", "render_set", "render_stimulus_set"),
        "material_renderer": ("MaterialRenderer", "error_to_target"),
        "geometry": (
            "BUILTIN_GEOMETRIES",
            "Geometry",
            "ThicknessStats",
            "load_geometry",
            "measure_thickness",
            "thickness_matched_size",
        ),
        "denoise": ("denoise_image", "denoise_render", "render_features"),
        "distances": ("compute_distances", "stimulus_set_distances"),
    },
)
