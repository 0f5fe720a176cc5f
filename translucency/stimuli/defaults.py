"""Defaults and allowed values of a stimulus: its count, object, rigs, size, samples, sampler,
microfacet distribution, film filter and Mitsuba variant. Imports nothing: ``translucency render
--help`` quotes them without loading NumPy or Mitsuba; the scene, the rigs, the batch and the
geometry take them from here.
"""

__all__ = [
    "COUNT",
    "GEOMETRY",
    "BUILTIN_GEOMETRIES",
    "LIGHTING_NAMES",
    "SEED",
    "RESOLUTION",
    "SPP",
    "MAX_SPP",
    "SAMPLERS",
    "SAMPLER",
    "DISTRIBUTIONS",
    "DISTRIBUTION",
    "RFILTERS",
    "RFILTER",
    "VARIANT",
    "FALLBACK_VARIANT",
]

#: Materials ``translucency render`` samples when neither a count nor a materials file is given.
COUNT = 16
#: The built-in objects; ``statue`` (the default) stands in for the paper's Lucy without a mesh.
BUILTIN_GEOMETRIES = ("statue", "sphere", "cube")
GEOMETRY = "statue"
#: The lighting rigs, in order (front, side and back lighting of the paper); a set renders all of them.
LIGHTING_NAMES = ("front", "side", "back")
#: Seed of the material sampling and of the renders' noise (each stimulus's own seed is hashed from it).
SEED = 0
#: Image width and height in pixels.
RESOLUTION = 128
#: Samples per pixel (all parts together); see docs/stimuli.md for the measurement.
SPP = 256
#: The most samples per pixel a noise target may add up to.
MAX_SPP = 4096
#: Mitsuba samplers a stimulus may use; the stimuli's.
SAMPLERS = ("independent", "stratified", "multijitter", "ldsampler", "orthogonal")
SAMPLER = "independent"
#: Microfacet distributions of the rough dielectric (Mitsuba 3 names); the toolkit's (the paper's
#: is Beckmann; see :mod:`.scene`).
DISTRIBUTIONS = ("beckmann", "ggx")
DISTRIBUTION = "beckmann"
#: Reconstruction filters of the film (Mitsuba 3 names). ``gaussian`` spreads each sample over
#: neighbouring pixels, so its noise is correlated across pixels; ``box`` keeps each sample in its
#: pixel (per-pixel noise, what OIDN is trained on: the editor's denoised preview uses it). The
#: stimuli's filter is Mitsuba's default, unchanged so that existing cache keys stay as they were.
RFILTERS = ("gaussian", "box")
RFILTER = "gaussian"
#: The Mitsuba variant the renders use, and the one taken where its LLVM back end is missing.
VARIANT = "llvm_ad_rgb"
FALLBACK_VARIANT = "scalar_rgb"
