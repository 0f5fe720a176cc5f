"""The perceptual manifold: distances -> Isomap -> hull -> interpolation -> inverse rendering -> continuous map."""

__all__: list[str] = []
