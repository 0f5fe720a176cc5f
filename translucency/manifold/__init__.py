"""The perceptual manifold: distances -> Isomap -> hull -> interpolation -> inverse rendering -> continuous map."""

from .embedding import *  # noqa: F401,F403
from .embedding import __all__ as _embedding_all
from .interpolation import *  # noqa: F401,F403
from .interpolation import __all__ as _interpolation_all
from .model import *  # noqa: F401,F403
from .model import __all__ as _model_all

__all__: list[str] = [*_embedding_all, *_interpolation_all, *_model_all]
