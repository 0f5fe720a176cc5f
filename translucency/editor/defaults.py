"""The editor's preview defaults, in a module that imports nothing: ``create_app`` takes them from
here, and ``translucency serve``'s parser reads them for its help without loading FastAPI or the renderer."""

__all__ = ["PREVIEW_GEOMETRY", "PREVIEW_SIZE", "PREVIEW_SPP"]

#: The object the preview renders (a built-in name or a mesh path).
PREVIEW_GEOMETRY = "statue"
#: The preview's resolution in pixels.
PREVIEW_SIZE = 128
#: Samples per pixel at which the preview's refinement stops.
PREVIEW_SPP = 64
