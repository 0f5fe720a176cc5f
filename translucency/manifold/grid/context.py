"""What every render compared with a manifold's targets must use: the stimulus set's size, sample
count, geometry and scene options (:class:`RenderContext`), and the Eq. 3 targets at a point."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TypeVar

import numpy as np

from ...errors import ManifoldError, StimulusError
from ...stimuli.geometry import load_geometry
from ...stimuli.io import read_stimulus_set
from ...stimuli.material_renderer import (
    stimulus_set_geometry_spec,
    stimulus_set_rfilter,
    stimulus_set_scene_options,
)
from ...stimuli.scene import DEFAULT_RFILTER
from ...stimuli.scene import DEFAULT_DISTRIBUTION
from ..inverse import DEFAULT_RECIPE, InverseRecipe, InverseRenderer
from ..io import manifold_stimuli_dir

Fitted = TypeVar("Fitted")

__all__ = [
    "stimulus_geometry",
    "stimulus_scene_options",
    "render_settings",
    "RenderContext",
    "render_context",
    "point_targets",
]


def stimulus_geometry(stimulus_root: str | os.PathLike, override: str | os.PathLike | None = None) -> Any:
    """The geometry a stimulus set was rendered with (its provenance's spec, else stimuli.csv's name:
    :func:`~translucency.stimuli.material_renderer.stimulus_set_geometry_spec`)."""
    return load_geometry(override if override is not None else stimulus_set_geometry_spec(stimulus_root))


def stimulus_scene_options(stimulus_root: str | os.PathLike) -> dict[str, Any]:
    """``distribution`` and ``medium_scale`` a stimulus set was rendered with (its provenance's
    ``distribution`` and ``geometry.thickness_match.scale``), and its ``envmap`` if it was lit by
    one, which every render of an inversion and of its evaluation must use too
    (:func:`~translucency.stimuli.material_renderer.stimulus_set_scene_options`).

    A set without them (hand-made, no provenance) was rendered as :func:`build_scene` defaults:
    the default distribution at scale 1.

    Raises
    ------
    ManifoldError
        A recorded distribution that is not one of :data:`~translucency.stimuli.scene.DISTRIBUTIONS`,
        or a recorded scale that is not a positive number (the message names provenance.json), or a
        set rendered with a film filter other than the default (``render --rfilter``), which the
        inverse renderer does not render.
    """
    try:
        rfilter = stimulus_set_rfilter(stimulus_root)
        options = stimulus_set_scene_options(stimulus_root)
    except StimulusError as exc:
        raise ManifoldError(str(exc)) from None
    if rfilter != DEFAULT_RFILTER:  # inverse renders would differ from the targets by the film alone
        raise ManifoldError(
            f"stimulus set {stimulus_root} was rendered with --rfilter {rfilter}, but inverse rendering "
            f"renders the {DEFAULT_RFILTER} film: re-render the set without --rfilter"
        )
    return options


@dataclass(frozen=True)
class RenderContext:
    """What every render compared with a model's targets must use: the stimulus set's size and
    sample count (the targets' and the evaluations'), its geometry and its scene options.

    ``stimuli`` is the set's folder (None for a stand-in model without one). ``workers`` > 1 runs
    the evaluations' renders as independent jobs of a render pool of that many processes (the same
    bits, every core: :func:`~translucency.stimuli.material_renderer.render_jobs`), and an
    evaluation that does not depend on a fit renders beside it (:meth:`beside`); 1 renders them
    in this process on one Dr.Jit thread, after the fit. Leave it at 1 where grid points already
    run in parallel."""

    stimuli: Path | None
    width: int
    height: int
    spp: int
    geometry: Any
    distribution: str = DEFAULT_DISTRIBUTION
    medium_scale: float = 1.0
    envmap: str | None = None
    workers: int = 1

    @property
    def scene(self) -> dict[str, Any]:
        """``distribution``, ``medium_scale`` and (for a set lit by a map) ``envmap``, as keyword
        arguments of the renders."""
        options: dict[str, Any] = {"distribution": self.distribution, "medium_scale": self.medium_scale}
        if self.envmap is not None:
            options["envmap"] = self.envmap
        return options

    @property
    def evaluation(self) -> dict[str, Any]:
        """:attr:`scene` and, with ``workers`` > 1, ``workers``: the keyword arguments of the evaluations."""
        return {**self.scene, **({"workers": self.workers} if self.workers > 1 else {})}

    @contextmanager
    def beside(self) -> Iterator[Callable[[Callable[[], float]], Callable[[], float]]]:
        """``submit``: ``submit(evaluation)`` is a function that returns ``evaluation()``, for an
        evaluation that what runs next (a fit) does not depend on. With a render pool (``workers``
        > 1) it starts at once, its renders in the pool's processes while the fit runs here, on the
        core that the fit's Python and tracing leave idle (a thread only waits for them;
        docs/inverse-rendering.md, section 17); otherwise it runs when its value is first asked for,
        after the fit, in this process (a fit forgets the scenes loaded before it, so rendered
        before, the evaluation's scenes would be loaded twice). The same bits either way."""
        if self.workers == 1:
            yield cache  # the evaluation, run once when first asked for
            return
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="translucency-beside") as pool:
            yield lambda evaluation: pool.submit(evaluation).result

    def fit_beside(self, fit: Callable[[], Fitted], evaluation: Callable[[], float]) -> tuple[Fitted, float]:
        """``(fit(), evaluation())`` for an evaluation that does not depend on the fit (Eq. 5's
        start), the evaluation beside the fit (:meth:`beside`)."""
        with self.beside() as submit:
            value = submit(evaluation)
            return fit(), value()

    def inverse_renderer(self, recipe: str | InverseRecipe = DEFAULT_RECIPE) -> InverseRenderer:
        """An :class:`~translucency.manifold.inverse.InverseRenderer` of this context's scene."""
        return InverseRenderer(self.geometry, recipe=recipe, **self.scene)


def render_context(model: Any, geometry: str | os.PathLike | None = None) -> RenderContext:
    """The :class:`RenderContext` of a manifold's stimulus set (``geometry``: a spec to load
    instead of the set's own, when that one is not loadable where this runs)."""
    settings = render_settings(model)
    return RenderContext(
        stimuli=settings["stimuli"],
        width=settings["width"],
        height=settings["height"],
        spp=settings["spp"],
        geometry=stimulus_geometry(settings["stimuli"], geometry),
        distribution=settings["distribution"],
        medium_scale=settings["medium_scale"],
        envmap=settings.get("envmap"),
    )


def render_settings(model: Any) -> dict[str, Any]:
    """Size and sample count of the stimuli (the target images and the evaluation renders), and the
    set's ``distribution``, ``medium_scale`` and any ``envmap`` (:func:`stimulus_scene_options`)."""
    root = manifold_stimuli_dir(model.root)
    stim = read_stimulus_set(root).stimuli
    return {
        "stimuli": root,
        "width": int(stim["width"].iloc[0]),
        "height": int(stim["height"].iloc[0]),
        "spp": int(stim["spp"].max()),
        **stimulus_scene_options(root),
    }


def point_targets(model: Any, xy: Sequence[float]) -> dict[str, np.ndarray]:
    """The Eq. 3 image of every lighting at ``xy``."""
    return {light: model.image_at(xy, light) for light in model.lightings}
