"""Scene dictionaries for one stimulus: material x geometry x lighting (pure; no Mitsuba import).

The object (shape id ``obj``) is a rough dielectric boundary around a homogeneous medium:

* BSDF ``roughdielectric``: interior IOR 1.5, exterior 1.0 (air), isotropic microfacet
  distribution ``distribution`` (:data:`DISTRIBUTIONS`) with ``alpha = material.roughness``,
  visible-normal sampling. The paper renders with Mitsuba 0.6's rough dielectric and names no
  distribution, so it used that plugin's default, Beckmann (Mitsuba 3's ``roughdielectric``
  defaults to Beckmann too); we read its rho as the Beckmann alpha. GGX (Trowbridge-Reitz) is the
  alternative: at the same alpha it has longer tails (a wider halo around highlights).
  :data:`DEFAULT_DISTRIBUTION` is the toolkit's choice; docs/reproduction-history.md has the measurement
  behind it.
* Interior medium ``homogeneous``: ``sigma_t`` (per scene unit; the object is 1 unit across),
  ``albedo`` (a float; for a chromatic material, :attr:`Material.albedo_rgb` as
  ``{"type": "rgb", "value": [r, g, b]}``, which an ``_rgb`` variant reads per channel with the same
  ``sigma_t`` in every channel), Henyey-Greenstein phase with asymmetry ``g``, and ``sample_emitters: False`` because
  shadow rays from inside a dielectric are always blocked (wasted work, up to 2x in dense media).
* Integrator ``volpath`` with unbounded depth (``max_depth=-1``, like the paper's "no limit to the
  number of bounces") and Russian roulette from ``rr_depth`` (default 5) on; ``prbvolpath`` for
  gradients (its own default depth of 6 darkens dense media, so ``max_depth`` is always passed).

Traversal keys of a loaded scene (``mi.traverse``), which inverse rendering uses:
``obj.interior_medium.sigma_t.value.value``, ``obj.interior_medium.albedo.value.value``,
``obj.interior_medium.phase_function.g``, ``obj.bsdf.alpha.value``.

Transforms are 4 x 4 numpy matrices and the procedural environment a numpy array;
:func:`translucency.stimuli.render.load_scene` converts them.
"""

from __future__ import annotations

import copy
from typing import Any, Mapping, Protocol

import numpy as np

from ..errors import StimulusError
from .defaults import DISTRIBUTION, DISTRIBUTIONS, RFILTER, RFILTERS, SAMPLER, SAMPLERS
from .lighting import CAMERA_FOV, CAMERA_ORIGIN, CAMERA_TARGET, LightingRig, look_at_matrix
from .materials import IOR, Material

__all__ = [
    "SCENE_VERSION",
    "DISTRIBUTIONS",
    "DEFAULT_DISTRIBUTION",
    "RFILTERS",
    "DEFAULT_RFILTER",
    "INTEGRATORS",
    "SAMPLERS",
    "TRAVERSAL_KEYS",
    "build_scene",
    "scene_description",
    "material_parameters",
]

#: Bump when anything here or in lighting.py changes the rendered image (it enters cache keys).
SCENE_VERSION = 5  # 5: Beckmann instead of GGX by default (docs/reproduction-history.md)

INTEGRATORS = ("volpath", "prbvolpath")
# The distribution's and the film filter's defaults, defined (and explained) in stimuli/defaults.py, where
# the parser reads them without loading this module; the names here are the ones the package has used.
DEFAULT_DISTRIBUTION = DISTRIBUTION
DEFAULT_RFILTER = RFILTER

#: Material field -> traversal key of a loaded scene.
TRAVERSAL_KEYS = {
    "sigma_t": "obj.interior_medium.sigma_t.value.value",
    "albedo": "obj.interior_medium.albedo.value.value",
    "g": "obj.interior_medium.phase_function.g",
    "roughness": "obj.bsdf.alpha.value",
}


class _GeometryLike(Protocol):
    name: str
    key: str

    def shape_dict(self) -> dict: ...


def material_parameters(material: Material) -> dict[str, float]:
    """Traversal key -> value for ``material`` (to update a loaded scene in place)."""
    return {key: float(getattr(material, field)) for field, key in TRAVERSAL_KEYS.items()}


def _albedo_entry(material: Material) -> float | dict[str, Any]:
    """The medium's albedo: a float for a grey material (as before colour), an RGB value if chromatic."""
    if material.albedo_rgb is None:
        return float(material.albedo)
    return {"type": "rgb", "value": [float(v) for v in material.albedo_rgb]}


def _check_render_options(
    *,
    width: int,
    height: int,
    spp: int,
    integrator: str,
    sampler: str,
    distribution: str,
    medium_scale: float,
    max_depth: int,
    rr_depth: int,
    rfilter: str = DEFAULT_RFILTER,
) -> None:
    """Raise a :class:`StimulusError` naming the first bad size, count, plugin name or depth."""
    for name, value in (("width", width), ("height", height)):
        if not isinstance(value, (int, np.integer)) or not 1 <= int(value) <= 8192:
            raise StimulusError(f"image {name}={value!r} must be an integer in 1..8192")
    if not isinstance(spp, (int, np.integer)) or int(spp) < 1:
        raise StimulusError(f"spp={spp!r} must be a positive integer")
    if integrator not in INTEGRATORS:
        raise StimulusError(f"unknown integrator {integrator!r}: choose from {', '.join(INTEGRATORS)}")
    if sampler not in SAMPLERS:
        raise StimulusError(f"unknown sampler {sampler!r}: choose from {', '.join(SAMPLERS)}")
    if distribution not in DISTRIBUTIONS:
        raise StimulusError(f"unknown microfacet distribution {distribution!r}: choose from {', '.join(DISTRIBUTIONS)}")
    if rfilter not in RFILTERS:
        raise StimulusError(f"unknown film filter {rfilter!r}: choose from {', '.join(RFILTERS)}")
    if isinstance(medium_scale, bool) or not (
        isinstance(medium_scale, (int, float, np.floating)) and np.isfinite(medium_scale) and medium_scale > 0
    ):
        raise StimulusError(f"medium_scale={medium_scale!r} must be a positive number")
    if not isinstance(max_depth, (int, np.integer)) or (max_depth < 1 and max_depth != -1):
        raise StimulusError(f"max_depth={max_depth!r} must be -1 (unbounded) or at least 1")
    if not isinstance(rr_depth, (int, np.integer)) or rr_depth < 1:
        raise StimulusError(f"rr_depth={rr_depth!r} must be at least 1")


def _object_shape(
    material: Material, geometry: _GeometryLike, distribution: str, medium_scale: float
) -> dict[str, Any]:
    """The object's shape dict with its rough dielectric boundary and homogeneous interior medium."""
    shape = copy.deepcopy(dict(geometry.shape_dict()))
    shape.pop("bsdf", None)
    shape.pop("interior", None)
    shape["bsdf"] = {
        "type": "roughdielectric",
        "distribution": distribution,
        "alpha": float(material.roughness),
        "int_ior": float(IOR),
        "ext_ior": 1.0,
    }
    shape["interior"] = {
        "type": "homogeneous",
        "sigma_t": float(material.sigma_t),
        "albedo": _albedo_entry(material),
        "phase": {"type": "hg", "g": float(material.g)},
        "sample_emitters": False,
    }
    if medium_scale != 1.0:  # only then: scene dicts (and their tests) stay as they were
        shape["interior"]["scale"] = float(medium_scale)
    return shape


def _sensor(width: int, height: int, spp: int, sampler: str, rfilter: str) -> dict[str, Any]:
    """The perspective camera with its film and sampler."""
    return {
        "type": "perspective",
        "fov": CAMERA_FOV,
        "fov_axis": "smaller",
        "to_world": look_at_matrix(CAMERA_ORIGIN, CAMERA_TARGET, (0.0, 1.0, 0.0)),
        "film": {
            "type": "hdrfilm",
            "width": int(width),
            "height": int(height),
            "pixel_format": "rgb",
            "component_format": "float32",
            "rfilter": {"type": rfilter},
        },
        "sampler": {"type": sampler, "sample_count": int(spp)},
    }


def build_scene(
    material: Material,
    geometry: _GeometryLike,
    lighting: LightingRig,
    *,
    width: int,
    height: int,
    spp: int,
    integrator: str = "volpath",
    max_depth: int = -1,
    sampler: str = SAMPLER,
    rr_depth: int = 5,
    distribution: str = DEFAULT_DISTRIBUTION,
    medium_scale: float = 1.0,
    rfilter: str = DEFAULT_RFILTER,
) -> dict[str, Any]:
    """The Mitsuba scene dict of one stimulus.

    Parameters
    ----------
    material : Material
        Optical parameters of the object.
    geometry : Geometry
        From :func:`translucency.stimuli.geometry.load_geometry`; its ``shape_dict()`` is placed
        (largest extent 1, centred at x = z = 0, on y = 0).
    lighting : LightingRig
        From :func:`translucency.stimuli.lighting.get_lighting`.
    width, height : int
        Image size in pixels (1..8192).
    spp : int
        Samples per pixel of the sampler (``render_image`` may override it).
    integrator : {"volpath", "prbvolpath"}, default="volpath"
    max_depth : int, default=-1
        -1 is unbounded (Russian roulette terminates paths).
    sampler : {"independent", "stratified", "multijitter", "ldsampler", "orthogonal"}
    rr_depth : int, default=5
        Depth at which Russian roulette starts.
    distribution : {"beckmann", "ggx"}, default=DEFAULT_DISTRIBUTION
        Microfacet distribution of the rough dielectric (the paper's: Beckmann).
    medium_scale : float, default=1.0
        Factor on the medium's sigma_t (Mitsuba's ``scale``): the same image as the object scaled by
        it with camera and lights scaled alike (thickness matching, the paper's Sec. 4.4.3).
    rfilter : {"gaussian", "box"}, default=DEFAULT_RFILTER
        The film's reconstruction filter. ``box`` gives per-pixel noise, which OIDN can remove
        (the editor's preview); the stimuli keep Mitsuba's ``gaussian``.

    Returns
    -------
    dict
        A scene dict with entries ``integrator``, ``sensor``, ``obj``, ``key_light``,
        ``environment`` and ``ground``.

    Raises
    ------
    StimulusError
        A bad size, sample count, integrator, sampler, distribution or film filter name.

    Examples
    --------
    >>> from translucency.stimuli.lighting import get_lighting
    >>> class Ball:
    ...     name, key = "ball", "ball"
    ...     def shape_dict(self):
    ...         return {"type": "sphere", "center": [0, 0.5, 0], "radius": 0.5}
    >>> scene = build_scene(Material(0.1, 1.0, 0.9, 0.0), Ball(), get_lighting("side"), width=8, height=8, spp=4)
    >>> scene["obj"]["bsdf"]["distribution"], scene["obj"]["interior"]["sample_emitters"]
    ('beckmann', False)
    """
    _check_render_options(
        width=width,
        height=height,
        spp=spp,
        integrator=integrator,
        sampler=sampler,
        distribution=distribution,
        medium_scale=medium_scale,
        max_depth=max_depth,
        rr_depth=rr_depth,
        rfilter=rfilter,
    )
    shape = _object_shape(material, geometry, distribution, medium_scale)
    scene: dict[str, Any] = {
        "type": "scene",
        "integrator": {"type": integrator, "max_depth": int(max_depth), "rr_depth": int(rr_depth)},
        "sensor": _sensor(width, height, spp, sampler, rfilter),
        "obj": shape,
    }
    scene.update(lighting.scene_entries())
    return scene


def scene_description(scene: Mapping[str, Any]) -> dict[str, Any]:
    """The settings of a :func:`build_scene` dict that render-cache keys name, read from the dict.

    ``width``, ``height``, ``integrator`` (its type) with every setting of the integrator
    (``max_depth``, ``rr_depth``), ``sampler`` and ``distribution``: a changed default of
    :func:`build_scene` changes them, and so the keys. What the dict holds in other forms (the
    material, the mesh, the rig) enters a key through its own key, the rest through
    :data:`SCENE_VERSION`. ``rfilter`` is named only when it is not :data:`DEFAULT_RFILTER`, so the
    description (and the key) of a default scene is what it was before the filter was a choice.
    """
    integrator = dict(scene["integrator"])
    film = scene["sensor"]["film"]
    rfilter = film.get("rfilter", {}).get("type", DEFAULT_RFILTER)
    return {
        "width": film["width"],
        "height": film["height"],
        "integrator": integrator.pop("type"),
        **integrator,
        "sampler": scene["sensor"]["sampler"]["type"],
        "distribution": scene["obj"]["bsdf"]["distribution"],
        **({} if rfilter == DEFAULT_RFILTER else {"rfilter": rfilter}),
    }
