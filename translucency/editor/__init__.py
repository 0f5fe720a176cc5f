"""The editing interface (web), served by ``translucency serve``: manifold navigation, the slider
baseline, progressive preview, material exports, and the editing study's pages.

Lazy (``translucency._lazy``): ``translucency --help`` and the parsers import none of its modules.
"""

from .._lazy import lazy_package

__getattr__, __dir__ = lazy_package(__name__, ["export", "preview", "server"])  # public modules, in load order
