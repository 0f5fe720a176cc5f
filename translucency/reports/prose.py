"""The report's prose about method: why the toolkit departs from the paper, what the paper leaves
open, and the "Method" section built from them.

Every figure written here comes from the code it describes (the recipes of
:data:`translucency.manifold.inverse.RECIPES`, the sampler's bounds, the optimiser's constants) or
from :mod:`translucency.reports.paper_values`; a benchmark's result is never written into this
prose (it belongs on the docs page of the benchmark that measured it).
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any, Protocol

from ..manifold.inverse import get_recipe
from ..stimuli.materials import BOUNDS, MaterialSampler
from .methods import PAPER_METHOD, TOOLKIT_METHOD, Method


class RunScale(Protocol):
    """What the prose reads of a run's configuration (:class:`~.pipeline.PipelineConfig` is one):
    a protocol, so that this module does not import the pipeline that imports it."""

    materials: int
    resolution: int
    spp: int
    grid_size: int
    invert: bool
    invert_points: int | None
    method: str
    envmap: Path | None

    @property
    def methods(self) -> tuple[Method, ...]: ...


__all__ = ["DEPARTURES", "PAPER_SILENT", "lighting_fill", "paper_silent", "method_section"]

# The recipes' numbers in the texts below come from RECIPES, so the prose cannot drift from them.
_PAPER_RECIPE, _TOOLKIT_RECIPE = get_recipe(PAPER_METHOD.recipe), get_recipe(TOOLKIT_METHOD.recipe)
_TOOLKIT_LEVEL = _TOOLKIT_RECIPE.levels[0]
_SAMPLER = MaterialSampler()

#: Why the toolkit departs from the paper, one line per Method field where they differ.
DEPARTURES = {
    "debias": "render noise adds v_i + v_j to every squared distance, so raw distances depend on the spp; removing "
    "the measured noise (docs/noise.md) gives the distances of noise-free renders at a fraction of the samples",
    "blend": "sigma_t spans six decades and appearance follows its order of magnitude: the linear mean is dominated "
    "by the densest neighbour (equal weights on 0.05 and 5000 give 2500), the log mean gives 15.8",
    "recipe": f"{_TOOLKIT_RECIPE.iterations} Adam steps at {_TOOLKIT_LEVEL.resolution or _TOOLKIT_RECIPE.resolution} px "
    "from Eq. 5 on a debiased loss "
    f"(two independent {_TOOLKIT_LEVEL.spp // 2}-spp half renders, the product of their residuals, so that a "
    "material's own render noise does not lower its loss) with "
    f"{_TOOLKIT_LEVEL.spp_grad or _TOOLKIT_LEVEL.spp} adjoint samples per step, a decaying learning rate, the mean of the "
    "last iterates, a debiased line search between the start and that mean and a compass search on a common-seed "
    f"loss ({_TOOLKIT_RECIPE.search_resolution or _TOOLKIT_RECIPE.resolution} px, {_TOOLKIT_RECIPE.search_spp} spp, "
    f"at most {_TOOLKIT_RECIPE.polish_evaluations} losses, kept only where held-out renders agree)"
    + (
        f", then a held-out acceptance test at {_TOOLKIT_RECIPE.resolution} px that returns Eq. 5 unless "
        f"{_TOOLKIT_RECIPE.accept.replicates} common-seed replicates show the result closer to the target (a one-sided "
        f"paired t-test at alpha = {_TOOLKIT_RECIPE.accept.alpha}, corrected for the cube root's Jensen bias)"
        if _TOOLKIT_RECIPE.accept is not None
        else ""
    )
    + "; measured against the paper's recipe in docs/inverse-rendering.md, and judged on "
    "this run's grid in the section 'Figure 3 judged without render noise'",
    "distribution": "the toolkit's default microfacet distribution (docs/reproduction-history.md has the measurement)",
    "match_thickness": "Table 2 geometries framed at size 1 instead of thickness-matched",
    "n_neighbors": "Isomap neighbours",
    "table2_first_batch": "Table 2 compares debiased distances, and render noise adds variance to a debiased distance, "
    "not bias, so its other geometries need only the first batch's samples, not the stimuli's noise target (which "
    "would render each of them about as long as the stimuli)",
}

_G = _SAMPLER.g_range
_XI_LO, _XI_HI = (
    _SAMPLER.sigma_t_range[1] ** (-1.0 / _SAMPLER.sigma_t_exponent),
    _SAMPLER.sigma_t_range[0] ** (-1.0 / _SAMPLER.sigma_t_exponent),
)

#: Where the paper is silent: (what it leaves open, what this pipeline chose, why). The fill
#: light is added per run by :func:`paper_silent` (it depends on ``--envmap``).
PAPER_SILENT = (
    (
        "samples per pixel of the stimuli",
        "the config's spp in 4 independent parts (`reproduce`: chosen by a noise target, see its summary)",
        "the paper gives no spp; the parts give each stimulus a noise estimate, which the toolkit method removes "
        "from the distances (docs/noise.md)",
    ),
    (
        "inverse-rendering samples per pixel",
        f"{_PAPER_RECIPE.levels[0].spp} primal and {_PAPER_RECIPE.levels[0].spp_grad or _PAPER_RECIPE.levels[0].spp} adjoint "
        f"(recipe '{_PAPER_RECIPE.name}')",
        "not given; enough for a gradient whose noise Adam's moments average out",
    ),
    (
        "triangle-kernel width h",
        "min(r_(N+1), r_(1) + r_(2)) (docs/manifold.md)",
        "not given; samples are reproduced exactly and the weights vary continuously",
    ),
    (
        "light sizes and positions",
        "the rigs of translucency.stimuli.lighting",
        "the paper names front, side and back lighting, not where the lights are",
    ),
    (
        "camera",
        "the toolkit's fixed camera (translucency.stimuli.lighting.CAMERA_*)",
        "the paper shows its framing only in figures; one fixed camera keeps every stimulus comparable",
    ),
    ("background plane", "a diffuse ground plane", "'a background horizontal plane', material not given"),
    (
        "thickness of the pedestal",
        "the area-weighted 95th percentile of the shrinking-ball thickness of the whole "
        "reference mesh (the thick parts: Lucy's pedestal and torso); the same statistic "
        "of each other geometry; the scale goes on the medium's density so the object stays framed",
        "the paper re-scales to 'the thickness of the pedestal' without saying how it is measured",
    ),
    (
        "g range",
        f"g uniform on [{_G[0]:+.2f}, {_G[1]:+.2f}]; the optimiser's g latent spans the same range",
        "|g| = 1 is a delta phase function (no scattering out of the beam), which no sampler range should reach",
    ),
    (
        "range of the sigma_t warp's xi",
        f"sigma_t = xi^-{_SAMPLER.sigma_t_exponent:g} with xi uniform on "
        f"[{_XI_LO:.4g}, {_XI_HI:.4g}], the interval that maps onto sigma_t in [{_SAMPLER.sigma_t_range[0]:g}, "
        f"{_SAMPLER.sigma_t_range[1]:g}]",
        "the paper writes 'xi a random number' and gives the sigma_t range only",
    ),
    (
        "unit of sigma_t",
        "per scene unit, with every geometry normalised to a largest extent of 1",
        "sigma_t's effect depends on the object's size, which the paper does not give",
    ),
    (
        "Adam's parameterisation",
        "sigmoid latents: roughness and albedo over their bounds, log sigma_t over "
        f"[{BOUNDS['sigma_t'][0]:g}, {BOUNDS['sigma_t'][1]:g}], g over its range; the loss's cube root of radiance + 1e-4",
        f"lr {_PAPER_RECIPE.levels[0].lr:g} moves whatever the optimiser's variables are; the paper does not say what "
        "they are, so these latents and the cube root's offset decide what its learning rate does",
    ),
    (
        "Table 2's distances",
        "Mantel r between the cubic root distance matrices fed to Isomap (each geometry's), "
        "not between distances on the embeddings",
        "Table 2 compares 'manifolds' without saying on which distances",
    ),
    (
        "Isomap's k and Eq. 3's N",
        f"two settings, both {PAPER_METHOD.n_neighbors}; --neighbors changes Isomap's k only",
        "the paper gives five Isomap neighbours and N = 5 for Eq. 3 without saying whether they are one setting",
    ),
    (
        "renderer",
        "Mitsuba 3 (llvm_ad_rgb) for the stimuli as well as for inverse rendering",
        "the paper renders the stimuli in Mitsuba 0.6 and inverse-renders in Mitsuba 3; one renderer keeps the "
        "targets and the optimiser's renders the same scene",
    ),
    (
        "Mantel test",
        "Pearson r with 999 seeded permutations",
        "the paper reports r and p < 0.05 only; seeded permutations make p repeatable",
    ),
    (
        "Figure 3 points",
        "the config's grid_size x grid_size grid clipped to the hull",
        "the paper says 'uniformly distributed points' without their number or layout; cell centres of a grid are "
        "uniform and the same in every run",
    ),
    (
        "image error of a point",
        "cubic root distance, mean over lightings, between the Eq. 3 image and a fresh "
        "render of the point's parameters at the stimuli's spp; judged again without render "
        "noise by the debiased estimator (reproduce)",
        "the paper shows the error as a map and says neither the spp nor how the noise enters",
    ),
)


def lighting_fill(envmap: Any) -> str:
    """What lit the scene besides the rig's lights: the user's map or the procedural sky."""
    if envmap:
        return f"the lat-long HDR map {envmap} (--envmap)"
    return "the procedural sky (translucency.stimuli.lighting.procedural_envmap; no --envmap given)"


def paper_silent(config: RunScale) -> list[tuple[str, str, str]]:
    """:data:`PAPER_SILENT` with this run's fill light first."""
    fill = (
        "fill light (environment)",
        lighting_fill(config.envmap),
        "the paper lit its scenes with the Ennis environment map, which is not shipped; pass it with --envmap",
    )
    return [fill, *PAPER_SILENT]


def method_section(config: RunScale) -> tuple[str, list[str], list[tuple[str, Any, str]]]:
    """The report's "Method" section: each method's choices, the toolkit's departures with their
    reasons, and what the paper leaves open with what was chosen and why (title, paragraphs, tables)."""
    import pandas as pd

    names = [f.name for f in fields(Method) if f.name != "name"]
    choices = pd.DataFrame(
        [
            {
                "choice": n,
                **{m.name: getattr(m, n) for m in (PAPER_METHOD, TOOLKIT_METHOD)},
                "used": ", ".join(m.name for m in config.methods),
            }
            for n in names
        ]
    )
    departures = [
        f"**{n}** ({getattr(PAPER_METHOD, n)} -> {getattr(TOOLKIT_METHOD, n)}): {DEPARTURES[n]}."
        for n in names
        if getattr(PAPER_METHOD, n) != getattr(TOOLKIT_METHOD, n)
    ]
    silent = pd.DataFrame(paper_silent(config), columns=["left open by the paper", "chosen here", "why"])
    paragraphs = [
        f"This run uses method `{config.method}`. `paper` follows the paper wherever it is explicit: Lucy as the reference "
        "geometry (with the meshes), Halton materials with the paper's warps, front/side/back lighting, Isomap with 5 "
        "neighbours on the cubic root distances averaged over the lightings (raw, no debiasing), Eq. 5 as a linear "
        f"weighted mean, inverse rendering with Adam (lr {_PAPER_RECIPE.levels[0].lr}, {_PAPER_RECIPE.iterations} iterations, "
        f"{_PAPER_RECIPE.resolution} px, from Eq. 5, {'keep-start' if _PAPER_RECIPE.keep_start else 'no keep-start'}), Table "
        "2 geometries thickness-matched to the reference, Beckmann roughness (Mitsuba 0.6's default). This run: "
        f"{config.materials} materials, {config.resolution} px, {config.spp} spp, grid "
        f"{config.grid_size} x {config.grid_size}, inverse rendering "
        + (
            (
                "on"
                + (
                    f" at {config.invert_points} points per method, spread over the grid"
                    if config.invert_points
                    else ""
                )
            )
            if config.invert
            else "off"
        )
        + f"; fill light: {lighting_fill(getattr(config, 'envmap', None))}.",
        "The toolkit departs from the paper in these choices, one line each (docs/reproduction-history.md measures each alone):",
        *(["- " + d for d in departures] or ["- (none)"]),
    ]
    tables = [
        ("method_choices", choices, "Each method's choices (used: the methods this run ran)"),
        ("method_paper_silent", silent, "Where the paper is silent: what this pipeline chose, and why"),
    ]
    return "Method", paragraphs, tables
