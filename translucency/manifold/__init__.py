"""The perceptual manifold: distances -> Isomap -> hull -> interpolation -> inverse rendering -> continuous map.

Mitsuba is imported only when something renders (inverse rendering, the grid).
"""

from .build import *  # noqa: F401,F403
from .build import __all__ as _build_all
from .checks import *  # noqa: F401,F403
from .checks import __all__ as _checks_all
from .embedding import *  # noqa: F401,F403
from .embedding import __all__ as _embedding_all
from .grid import *  # noqa: F401,F403
from .grid import __all__ as _grid_all
from .interpolation import *  # noqa: F401,F403
from .interpolation import __all__ as _interpolation_all
from .inverse import *  # noqa: F401,F403
from .inverse import __all__ as _inverse_all
from .io import *  # noqa: F401,F403
from .io import __all__ as _io_all
from .model import *  # noqa: F401,F403
from .model import __all__ as _model_all

__all__: list[str] = [
    *_build_all, *_checks_all, *_embedding_all, *_grid_all, *_interpolation_all, *_inverse_all, *_io_all, *_model_all,
]
