"""Image distances: cubic_root, anisoshading, ms_ssim, fovvideovdp, lpips; one registry, pairwise matrices.

``get(name, **options)`` returns a :class:`Metric` with ``distance(a, b)`` and ``pairwise(images)``;
``names()`` lists the registry; ``distance_matrix`` and ``compute_distances`` work on a stimulus
set; ``read_distances`` / ``write_distances`` handle ``distances.csv``. The torch-based metrics
(``ms_ssim``, ``fovvideovdp``, ``lpips``) import torch only when one is built, so this package
imports, and the NumPy metrics run, without torch. See ``docs/metrics.md``.
"""
from .base import *  # noqa: F401,F403
from .base import __all__ as _base_all
from .cubic_root import *  # noqa: F401,F403
from .cubic_root import __all__ as _cubic_root_all
from .anisoshading import *  # noqa: F401,F403
from .anisoshading import __all__ as _anisoshading_all
from .ms_ssim import *  # noqa: F401,F403
from .ms_ssim import __all__ as _ms_ssim_all
from .fovvideovdp import *  # noqa: F401,F403
from .fovvideovdp import __all__ as _fovvideovdp_all
from .lpips import *  # noqa: F401,F403
from .lpips import __all__ as _lpips_all
from .matrix import *  # noqa: F401,F403
from .matrix import __all__ as _matrix_all
from .io import *  # noqa: F401,F403
from .io import __all__ as _io_all
from .debias import *  # noqa: F401,F403
from .debias import __all__ as _debias_all

__all__ = [
    *_base_all, *_cubic_root_all, *_anisoshading_all, *_ms_ssim_all, *_fovvideovdp_all, *_lpips_all,
    *_matrix_all, *_io_all, *_debias_all,
]
