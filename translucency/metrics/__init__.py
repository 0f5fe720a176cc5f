"""Image distances: cubic_root, anisoshading, ms_ssim, fovvideovdp, lpips; one registry, pairwise matrices.

``get(name, **options)`` returns a :class:`Metric` with ``distance(a, b)`` and ``pairwise(images)``;
``names()`` lists the registry. The torch-based metrics (``ms_ssim``, ``fovvideovdp``, ``lpips``) are
imported only when asked for, so this package imports without torch.
"""
from .base import *  # noqa: F401,F403
from .base import __all__ as _base_all
from .cubic_root import *  # noqa: F401,F403
from .cubic_root import __all__ as _cubic_root_all
from .anisoshading import *  # noqa: F401,F403
from .anisoshading import __all__ as _anisoshading_all
from .matrix import *  # noqa: F401,F403
from .matrix import __all__ as _matrix_all
from .io import *  # noqa: F401,F403
from .io import __all__ as _io_all

__all__ = [*_base_all, *_cubic_root_all, *_anisoshading_all, *_matrix_all, *_io_all]
