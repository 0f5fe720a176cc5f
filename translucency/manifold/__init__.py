"""The perceptual manifold: distances -> Isomap -> hull -> interpolation -> inverse rendering -> continuous map.

Mitsuba is imported only when something renders (inverse rendering, the grid).

Lazy (``translucency._lazy``): ``translucency --help`` and the parsers import none of its modules.
"""

from .._lazy import lazy_package

# Public modules, in load order.
__getattr__, __dir__ = lazy_package(
    __name__, ["build", "checks", "embedding", "grid", "human", "interpolation", "inverse", "io", "model", "recovery"]
)
