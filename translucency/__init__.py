"""translucency: perception and editing of translucent materials.

Stimuli rendered with Mitsuba 3, image metrics, 2AFC studies, a perceptual manifold of translucent
appearance, an editor that navigates it, and the statistics of the user studies, after
"Navigating the Manifold of Translucent Appearance" (see ``docs/``).
"""
from .errors import TranslucencyError

__version__ = "0.1.0"
__all__ = ["TranslucencyError", "__version__"]
