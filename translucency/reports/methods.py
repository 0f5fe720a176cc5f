"""The two methods a pipeline run can follow: the paper's wherever it is explicit, and the toolkit's.

A :class:`Method` is the set of choices that decide the manifold, Eq. 5, Eq. 4 and Table 2;
:data:`PAPER_METHOD` and :data:`TOOLKIT_METHOD` are the two, and every field where they differ is
a departure explained in :data:`translucency.reports.prose.DEPARTURES`.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import TranslucencyError
from ..manifold.interpolation import check_blend
from ..manifold.inverse import DEFAULT_RECIPE, get_recipe
from ..stimuli.scene import DEFAULT_DISTRIBUTION, DISTRIBUTIONS
from .presets import METHODS

__all__ = ["Method", "METHODS", "PAPER_METHOD", "TOOLKIT_METHOD", "methods_of"]


@dataclass(frozen=True)
class Method:
    """The choices that make a method: what the manifold, Eq. 5, Eq. 4 and Table 2 use.

    Parameters
    ----------
    name : str
    debias : bool
        Build the manifold from debiased cubic root distances (render noise removed, docs/noise.md).
    blend : {"linear", "log"}
        Eq. 5 parameter blend (:func:`translucency.manifold.interpolation.blend_parameter_rows`).
    recipe : {"paper", "polished", "verified", "debiased", "plain"}
        Inverse-rendering recipe (:data:`translucency.manifold.inverse.RECIPES`).
    distribution : {"beckmann", "ggx"}
        Microfacet distribution of the rough dielectric.
    match_thickness : bool
        Table 2's geometries scaled to the reference's p95 thickness (``render --match-thickness``).
    n_neighbors : int, default=5
        Isomap neighbours (Eq. 3's N stays 5: :func:`translucency.manifold.model.load_manifold`).
    table2_first_batch : bool, default=False
        Table 2's other geometries rendered at the first batch's spp, with no noise target (False:
        the stimuli's own samples, noise target included).
    """

    name: str
    debias: bool
    blend: str
    recipe: str
    distribution: str
    match_thickness: bool
    n_neighbors: int = 5
    table2_first_batch: bool = False

    def __post_init__(self) -> None:
        check_blend(self.blend)
        get_recipe(self.recipe)
        if self.distribution not in DISTRIBUTIONS:
            raise TranslucencyError(
                f"unknown distribution {self.distribution!r}: choose from {', '.join(DISTRIBUTIONS)}"
            )


#: The paper wherever it is explicit (Sections 3.2, 4.1-4.3, 4.4.3; Mitsuba 0.6's rough dielectric default).
PAPER_METHOD = Method(
    "paper", debias=False, blend="linear", recipe="paper", distribution="beckmann", match_thickness=True
)
#: The toolkit's own method: each field that differs from PAPER_METHOD is a departure in DEPARTURES.
TOOLKIT_METHOD = Method(
    "toolkit",
    debias=True,
    blend="log",
    recipe=DEFAULT_RECIPE,
    distribution=DEFAULT_DISTRIBUTION,
    match_thickness=True,
    table2_first_batch=True,
)


def methods_of(name: str) -> tuple[Method, ...]:
    """The methods a ``--method`` value runs (``both``: paper, then toolkit)."""
    if name not in METHODS:
        raise TranslucencyError(f"unknown method {name!r}: use paper, toolkit or both")
    return {"paper": (PAPER_METHOD,), "toolkit": (TOOLKIT_METHOD,), "both": (PAPER_METHOD, TOOLKIT_METHOD)}[name]
