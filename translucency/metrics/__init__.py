"""Image distances: cubic_root, anisoshading, ms_ssim, fovvideovdp, lpips, learned; one registry, pairwise matrices.

``get(name, **options)`` returns a :class:`Metric` with ``distance(a, b)`` and ``pairwise(images)``;
``names()`` lists the registry; ``distance_matrix`` is the matrix of N images with their ids
(``translucency.stimuli.distances`` applies it to a stimulus set); ``read_distances`` / ``write_distances`` handle ``distances.csv``. The torch-based metrics
(``ms_ssim``, ``fovvideovdp``, ``lpips``) import torch only when one is built, so this package
imports, and the NumPy metrics run, without torch. See ``docs/metrics.md``.

The modules load on first use (``translucency._lazy``), so that ``translucency --help`` and
the command-line parsers import none of them.
"""

from .._lazy import lazy_package

# Public modules, in load order (None: the module's __all__).
__getattr__, __dir__ = lazy_package(
    __name__,
    {
        "base": None,
        "cubic_root": None,
        "anisoshading": None,
        "ms_ssim": None,
        "fovvideovdp": None,
        "lpips": None,
        "learned": None,
        "matrix": None,
        "io": None,
        "debias": None,
    },
)
