"""The editing interface (web), served by 'translucency serve'."""

__all__: list[str] = []
