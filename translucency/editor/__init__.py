"""The editing interface (web), served by ``translucency serve``: manifold navigation, the slider
baseline, progressive preview, material exports, and the editing study's pages."""

from .export import *  # noqa: F401,F403
from .export import __all__ as _export_all
from .preview import *  # noqa: F401,F403
from .preview import __all__ as _preview_all
from .server import *  # noqa: F401,F403
from .server import __all__ as _server_all

__all__: list[str] = [*_export_all, *_preview_all, *_server_all]
