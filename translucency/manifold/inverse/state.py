"""What one fit runs on: :class:`FitState`, the state every step of a fit reads and extends.

Its own module so that the steps (:mod:`.fit`, :mod:`.search`, :mod:`.acceptance`) can all name
its type without importing one another.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from ...stimuli.materials import Material
from .recipes import InverseRecipe
from .scenes import cbrt_targets, inverse_scene
from .seeds import SeedPlan

__all__ = ["FitState"]


@dataclass
class FitState:
    """One fit's inputs and what its steps append: every step of
    :meth:`~.fit.InverseRenderer.fit` reads and extends this one object (its seeds by use:
    :attr:`seed_plan`; :attr:`used` lists those rendered with). ``load_scene`` loads a lighting's
    scene (:func:`~.scenes.inverse_scene`; a test passes a fake)."""

    mi: Any
    recipe: InverseRecipe
    geometry: Any
    scene_options: dict[str, Any]
    targets: Mapping[str, np.ndarray]
    size: tuple[int, int]
    seed_plan: SeedPlan
    free: tuple[str, ...]
    start: Material
    used: list[int] = field(default_factory=list)
    level_histories: list[list[float]] = field(default_factory=list)
    path: list[dict[str, float]] = field(default_factory=list)
    load_scene: Callable[..., tuple[Any, Any]] = inverse_scene

    @property
    def names(self) -> list[str]:
        return list(self.targets)

    def size_at(self, resolution: int = 0) -> tuple[int, int]:
        """``(height, width)`` of renders at ``resolution`` px (longest side; 0: :attr:`size`, the
        recipe's), never above the targets' own size."""
        if not resolution:
            return self.size
        th, tw = np.asarray(next(iter(self.targets.values()))).shape[:2]
        factor = min(1.0, resolution / max(th, tw))
        return (max(4, round(th * factor)), max(4, round(tw * factor)))

    def scene(self, light: str, size: tuple[int, int] | None = None, copies: int = 1) -> tuple[Any, Any]:
        """A lighting's ``(scene, traversal map)`` at ``size`` (None: :attr:`size`); ``copies`` > 1:
        the batched scene whose one render holds that many (:func:`~.scenes.batched_scene_dict`)."""
        h, w = size or self.size
        return self.load_scene(
            self.mi, self.geometry, light, w, h, self.recipe.max_depth, self.start, copies=copies, **self.scene_options
        )

    def cbrt_targets(self, height: int, width: int) -> dict[str, np.ndarray]:
        return cbrt_targets(dict(self.targets), height, width)
