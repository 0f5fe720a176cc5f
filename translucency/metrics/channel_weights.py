"""A learned metric's channel weights (:class:`ChannelWeights`), in a module of its own so that
the weights file's reader (:mod:`.io`) and the metric (:mod:`.learned`) both import it without
importing each other."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import MetricError

__all__ = ["ChannelWeights"]


@dataclass(frozen=True)
class ChannelWeights:
    """Learned channel weights and where they came from.

    Attributes
    ----------
    net : str
        LPIPS backbone name (``squeeze``, ``alex``, ``vgg``), or a test backbone's label.
    layer_channels : tuple of int
        Channels per layer; ``weights`` is their concatenation.
    weights : ndarray
        Non-negative float64, ``sum(layer_channels)`` long.
    backbone_sha256 : str
        SHA-256 of the backbone weights file the features came from ('' for a test backbone).
    exposure : float
        Stops before the display encoding (the features depend on it).
    provenance : dict
        Training data hash, split, seed, loss, penalty, fit figures.
    """

    net: str
    layer_channels: tuple[int, ...]
    weights: np.ndarray
    backbone_sha256: str = ""
    exposure: float = 0.0
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        w = np.asarray(self.weights, dtype=np.float64)
        if w.ndim != 1 or len(w) != sum(self.layer_channels):
            raise MetricError(
                f"learned weights: {w.size} value(s) for layers of {list(self.layer_channels)} channels; the file is damaged"
            )
        if not np.isfinite(w).all() or (w < 0).any():
            raise MetricError("learned weights must be finite and non-negative; the file is damaged")
        object.__setattr__(self, "weights", w)

    def per_layer(self) -> list[np.ndarray]:
        """The weights split by layer."""
        return np.split(self.weights, np.cumsum(self.layer_channels)[:-1])
