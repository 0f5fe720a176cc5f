"""Image distances: cubic_root, anisoshading, ms_ssim, fovvideovdp, lpips, learned; one registry, pairwise matrices.

``get(name, **options)`` returns a :class:`Metric` with ``distance(a, b)`` and ``pairwise(images)``;
``names()`` lists the registry; ``distance_matrix`` is the matrix of N images with their ids
(``translucency.stimuli.distances`` applies it to a stimulus set); ``read_distances`` / ``write_distances`` handle ``distances.csv``. The torch-based metrics
(``ms_ssim``, ``fovvideovdp``, ``lpips``) import torch only when one is built, so this package
imports, and the NumPy metrics run, without torch. See ``docs/metrics.md``.

Lazy (``translucency._lazy``): ``translucency --help`` and the parsers import none of its modules.
"""

from .._lazy import lazy_package

# Public modules, in load order.
__getattr__, __dir__ = lazy_package(
    __name__,
    ["base", "cubic_root", "anisoshading", "ms_ssim", "fovvideovdp", "lpips", "learned", "matrix", "io", "debias"],
)
