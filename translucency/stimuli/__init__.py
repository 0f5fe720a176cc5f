"""Stimuli: materials, geometry, lighting rigs, scenes, rendering, the render cache and batches."""
from .materials import BOUNDS, IOR, Material, MaterialSampler, sample_materials
from .io import materials_frame, read_materials_csv, write_materials_csv

__all__ = [
    "BOUNDS", "IOR", "Material", "MaterialSampler", "sample_materials",
    "materials_frame", "read_materials_csv", "write_materials_csv",
]
