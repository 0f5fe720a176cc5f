"""Inverse rendering (the paper's Eq. 4): from a target image per lighting back to the four parameters.

``min_pi  mean_lightings  d(i_target, Render(pi))`` with ``d`` the cubic root distance. The parts:

* :mod:`.recipes`: what a fit runs (:class:`InverseRecipe`, :class:`InverseLevel`) and the shipped
  recipes, ``paper``, ``polished`` and ``verified`` (:data:`DEFAULT_RECIPE`); :mod:`.baselines` holds the
  benchmarks' ``plain`` and ``debiased``;
* :mod:`.seeds`: every render's seed, by use (:class:`SeedPlan`; a fit never renders with an
  evaluation's or a selection's);
* :mod:`.latents`: the sigmoid reparameterisation that bounds the parameters;
* :mod:`.scenes`: the optimiser's ``prbvolpath`` scenes, loaded once per process;
* :mod:`.fit`: :class:`InverseRenderer` (``fit(targets, start, seed=...)``, results in
  trailing-underscore attributes) and the Adam levels on one :class:`~.state.FitState` (:mod:`.state`);
* :mod:`.search`: the line search and the compass polish on a common-seed debiased loss;
* :mod:`.acceptance`: the held-out acceptance test of the result against the start
  (:class:`AcceptanceTest`);
* :mod:`.evaluate`: the reported errors, on fresh forward renders with the stimuli's integrator.
"""

from ..._lazy import lazy_package

# Public names by module, in load order (None: the module's __all__). Lazy (``translucency._lazy``),
# so that the command-line parser can read the recipe registry (:mod:`.recipes` imports nothing
# heavy) without loading the renderer; the first name asked of the package loads them all.
__getattr__, __dir__ = lazy_package(
    __name__,
    {
        "evaluate": None,
        "fit": None,
        "latents": None,
        "recipes": None,
        "scenes": ("require_ad_variant", "inverse_scene", "inverse_scene_dict", "resize_image", "CBRT_OFFSET"),
        "search": ("CommonSeedLoss", "CompassResult", "compass_search"),
        "seeds": None,
    },
)
