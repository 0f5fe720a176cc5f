"""Stimuli: materials, geometry, lighting rigs, scenes, rendering, the render cache and batches."""
from .materials import BOUNDS, IOR, Material, MaterialSampler, sample_materials
from .io import StimulusSet, materials_frame, read_materials_csv, read_stimulus_set, write_materials_csv

__all__ = [
    "BOUNDS", "IOR", "Material", "MaterialSampler", "sample_materials",
    "StimulusSet", "materials_frame", "read_materials_csv", "read_stimulus_set", "write_materials_csv",
]
