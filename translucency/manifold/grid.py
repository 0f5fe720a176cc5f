"""The continuous map (paper, Sections 4.3 and 4.4.1, Figure 3): parameters on a grid inside the hull.

For each point of an S x S grid over the samples' bounding box that lies inside the hull, the target
is the Eq. 3 image triplet; its parameters come from Eq. 5 (``interp``) and from inverse rendering,
Eq. 4 (``invert``); each is rendered with the stimuli's integrator, sample count and size, and its
``image_error`` is the cubic root distance to the target, averaged over the lightings.

Every point's result is its own small JSON file under ``MDIR/grid_points/`` (written atomically,
named by a hash of everything that determines it), so an interrupted run resumes where it stopped
and a second run computes nothing; ``grid.csv`` is rebuilt from them at the end. With a dask
scheduler address the points run on its workers (which must see the manifold and stimulus folders).
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict
from dataclasses import fields as dataclass_fields
from functools import lru_cache
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from .._io import atomic_write_json, ensure_writable_dir, read_provenance
from .._progress import progress
from ..errors import ManifoldError, StimulusError, TranslucencyError
from ..metrics import get as get_metric
from ..stimuli.geometry import load_geometry
from ..stimuli.io import read_stimulus_set
from ..stimuli.material_renderer import stimulus_set_geometry_spec, stimulus_set_scene_options
from ..stimuli.materials import Material
from ..stimuli.scene import DEFAULT_DISTRIBUTION
from .inverse import DEFAULT_RECIPE, InverseRecipe, InverseRenderer, evaluate_error, evaluation_seed, get_recipe, selection_seed
from .io import manifold_stimuli_dir, read_hull, write_grid
from .model import load_manifold

__all__ = [
    "GRID_METHODS",
    "grid_points",
    "stimulus_geometry",
    "stimulus_scene_options",
    "render_settings",
    "render_context",
    "point_targets",
    "invert_at",
    "compute_point",
    "compute_grid",
    "inverse_summary",
    "invert_manifold_point",
]

#: ``--method`` choices and the grid.csv ``method`` values they produce.
GRID_METHODS = {"both": ("interp", "invert"), "interp": ("interp",), "invert": ("invert",)}
POINTS_DIR = "grid_points"


def grid_points(model: Any, size: int) -> np.ndarray:
    """The points of an ``size`` x ``size`` grid over the samples' bounding box inside the hull (P x 2).

    The grid spans the bounding box with a half-cell margin (cell centres), row-major from the
    lowest y; points outside the hull are dropped.
    """
    if not isinstance(size, (int, np.integer)) or size < 1:
        raise ManifoldError(f"grid size {size!r} must be a positive integer")
    x0, y0, x1, y1 = model.bounds
    xs = x0 + (np.arange(size) + 0.5) / size * (x1 - x0)
    ys = y0 + (np.arange(size) + 0.5) / size * (y1 - y0)
    pts = np.array([[x, y] for y in ys for x in xs], dtype=np.float64)
    inside = model.contains_many(pts)
    return pts[inside]


def stimulus_geometry(stimulus_root: str | os.PathLike, override: str | os.PathLike | None = None) -> Any:
    """The geometry a stimulus set was rendered with (its provenance's spec, else stimuli.csv's name:
    :func:`~translucency.stimuli.material_renderer.stimulus_set_geometry_spec`)."""
    return load_geometry(override if override is not None else stimulus_set_geometry_spec(stimulus_root))


def stimulus_scene_options(stimulus_root: str | os.PathLike) -> dict[str, Any]:
    """``distribution`` and ``medium_scale`` a stimulus set was rendered with (its provenance's
    ``distribution`` and ``geometry.thickness_match.scale``), which every render of an inversion
    and of its evaluation must use too
    (:func:`~translucency.stimuli.material_renderer.stimulus_set_scene_options`).

    A set without them (hand-made, no provenance) was rendered as :func:`build_scene` defaults:
    the default distribution at scale 1.

    Raises
    ------
    ManifoldError
        A recorded distribution that is not one of :data:`~translucency.stimuli.scene.DISTRIBUTIONS`,
        or a recorded scale that is not a positive number (the message names provenance.json).
    """
    try:
        return stimulus_set_scene_options(stimulus_root)
    except StimulusError as exc:
        raise ManifoldError(str(exc)) from None


def render_context(model: Any) -> tuple[dict[str, Any], Any, dict[str, Any]]:
    """``(render_settings(model), geometry, scene options)``: what every render compared with the
    model's targets must use (the set's size, spp, geometry, ``distribution`` and ``medium_scale``)."""
    settings = render_settings(model)
    scene = {"distribution": settings["distribution"], "medium_scale": settings["medium_scale"]}
    return settings, stimulus_geometry(settings["stimuli"]), scene


def render_settings(model: Any) -> dict[str, Any]:
    """Size and sample count of the stimuli (the target images and the evaluation renders), and the
    set's ``distribution`` and ``medium_scale`` (:func:`stimulus_scene_options`)."""
    root = manifold_stimuli_dir(model.root)
    stim = read_stimulus_set(root).stimuli
    return {"stimuli": root, "width": int(stim["width"].iloc[0]), "height": int(stim["height"].iloc[0]),
            "spp": int(stim["spp"].max()), **stimulus_scene_options(root)}


def _scene_kwargs(renderer: InverseRenderer) -> dict[str, Any]:
    return {"distribution": renderer.distribution, "medium_scale": renderer.medium_scale}


def point_targets(model: Any, xy: Sequence[float]) -> dict[str, np.ndarray]:
    """The Eq. 3 image of every lighting at ``xy``."""
    return {light: model.image_at(xy, light) for light in model.lightings}


def _sample_candidates(model: Any, xy: Sequence[float], targets: dict[str, np.ndarray]) -> list[tuple[str, Material, float]]:
    """The nearest samples as starts, with their (free) cubic root errors against the target."""
    metric = get_metric("cubic_root")
    idx, _ = model.weights(xy)
    out = []
    for j in idx:
        mid = model.material_ids[int(j)]
        err = float(np.mean([metric.distance(t, model.sample_image(mid, light)) for light, t in targets.items()]))
        out.append((f"sample:{mid}", model.sample_material(mid), err))
    return out


def invert_at(
    model: Any,
    xy: Sequence[float],
    *,
    recipe: str | InverseRecipe = DEFAULT_RECIPE,
    geometry: Any = None,
    renderer: InverseRenderer | None = None,
    seed: int = 0,
    eval_spp: int | None = None,
    interp_error: float | None = None,
    keep_start: bool | None = None,
    distribution: str | None = None,
    medium_scale: float | None = None,
) -> dict[str, Any]:
    """Inverse-render the Eq. 3 target at ``xy`` (Eq. 4) and evaluate the result honestly.

    The Eq. 5 parameters and the optimiser's result are rendered with the same evaluation seeds
    (:func:`~translucency.manifold.inverse.evaluation_seed`), which no render of the fit used, so
    ``optimizer_error`` and ``eq5_error`` are fresh, paired measurements. With ``keep_start``
    (the recipe's, or this argument) the returned parameters are whichever of the optimum, the
    start and Eq. 5 renders closest with a separate selection seed, and ``image_error`` is the
    evaluation-seed error of what is returned (never the selection render's, which would be biased
    towards the lucky winner).

    Parameters
    ----------
    interp_error : float, optional
        The Eq. 5 parameters' error under this point's evaluation seed, when already known (the
        grid's ``interp`` row); rendered otherwise.
    keep_start : bool, optional
        Override the recipe's ``keep_start``.
    distribution, medium_scale : optional
        The scene of the targets, when no ``renderer`` (which has its own; a different value here
        is an error) is given; default: the
        model's stimulus set's (:func:`render_settings`), or build_scene's defaults for a model
        without a folder.

    Returns
    -------
    dict
        ``x, y, roughness, sigma_t, albedo, g`` (the returned parameters), ``image_error`` (theirs),
        ``eq5_error``, ``optimizer_error``, ``returned`` (``optimizer``, ``eq5`` or ``sample``),
        ``optimizer`` (the optimiser's parameters), ``seconds``, ``iterations``, ``start``,
        ``recipe``, ``eval_seed``, ``loss_first``, ``loss_last``, ``loss_history``.
    """
    rec = get_recipe(recipe)
    if keep_start is not None:
        rec = get_recipe(rec, keep_start=bool(keep_start))
    settings: dict[str, Any] = {}
    if renderer is not None:
        # The renderer renders its own scene: a different one asked for here would be ignored.
        for name, asked in (("distribution", distribution), ("medium_scale", medium_scale)):
            if asked is not None and asked != getattr(renderer, name):
                raise ManifoldError(f"invert_at: {name}={asked!r} differs from the renderer's "
                                    f"{getattr(renderer, name)!r}; pass one or the other")
    if renderer is None:
        # The set's distribution and medium scale: the optimiser must render the targets' scene.
        settings = render_settings(model) if geometry is None or getattr(model, "root", None) is not None else {}
        if geometry is None:
            geometry = stimulus_geometry(settings["stimuli"])
        if distribution is None:
            distribution = settings.get("distribution", DEFAULT_DISTRIBUTION)
        if medium_scale is None:
            medium_scale = settings.get("medium_scale", 1.0)
        renderer = InverseRenderer(geometry, recipe=rec, seed=seed, distribution=distribution, medium_scale=medium_scale)
    renderer.recipe = rec
    renderer.seed = seed
    spp = eval_spp or (settings or render_settings(model))["spp"]  # the set's folder read once
    scene = _scene_kwargs(renderer)
    targets = point_targets(model, xy)
    init = model.parameters_at(xy, method="samples")
    eval_seed = evaluation_seed(seed)
    if interp_error is None:
        interp_error = evaluate_error(targets, init, renderer.geometry, spp=spp, seed=eval_seed, **scene)
    candidates = _sample_candidates(model, xy, targets) if rec.start == "best" else []
    renderer.fit(targets, init=init, candidates=candidates)
    optimum = renderer.material_
    optimizer_error = evaluate_error(targets, optimum, renderer.geometry, spp=spp, seed=eval_seed, **scene)
    material, error, returned = optimum, optimizer_error, "optimizer"
    if rec.keep_start:
        choices = [("optimizer", optimum), ("eq5", init)]
        if renderer.start_material_ != init:
            choices.append(("sample", renderer.start_material_))
        select = selection_seed(seed)
        scored = [(evaluate_error(targets, m, renderer.geometry, spp=spp, seed=select, **scene), label, m)
                  for label, m in choices]
        _, returned, material = min(scored, key=lambda c: c[0])
        if returned == "eq5":
            error = interp_error
        elif returned == "sample":
            error = evaluate_error(targets, material, renderer.geometry, spp=spp, seed=eval_seed, **scene)
    history = renderer.loss_history_
    search = getattr(renderer, "search_", None)
    return {
        "x": float(xy[0]), "y": float(xy[1]), **material.to_dict(), "image_error": float(error),
        "eq5_error": float(interp_error), "optimizer_error": float(optimizer_error), "returned": returned,
        "optimizer": optimum.to_dict(),
        "seconds": round(renderer.seconds_, 3), "iterations": renderer.iterations_, "start": renderer.start_,
        "recipe": rec.name, "eval_seed": int(eval_seed),
        "loss_first": float(history[0]) if history else float("nan"),
        "loss_last": float(history[-1]) if history else float("nan"),
        "loss_history": [round(float(v), 5) for v in history],
        # the recipe's line search (if any): the step it chose, 0 being the start
        "search_step": float(renderer.search_["chosen"]) if search else float("nan"),
        # and its polish (if any): the compass moves it made and whether they were kept (a held-out
        # check may return the search's point instead)
        "polish_moves": len(search["polish_moves"]) if search else 0,
        "polish_kept": bool(search["polish_kept"]) if search else False,
    }


@lru_cache(maxsize=2)
def _cached_model(mdir: str) -> Any:
    return load_manifold(mdir)


@lru_cache(maxsize=2)
def _cached_settings(mdir: str) -> dict[str, Any]:
    # Read stimuli.csv once per manifold and process, not once per grid point.
    return render_settings(_cached_model(mdir))


def _clear_caches() -> None:
    _cached_model.cache_clear()
    _cached_settings.cache_clear()


_RENDERERS: dict[tuple[str, str, str, float], InverseRenderer] = {}


def compute_point(mdir: str, xy: tuple[float, float], method: str, recipe: str | InverseRecipe, seed: int,
                  geometry_spec: str | None = None, interp_error: float | None = None) -> dict[str, Any]:
    """One grid point by one method (runs in-process or on a dask worker); returns its grid row.

    Both methods evaluate with the point's :func:`~translucency.manifold.inverse.evaluation_seed`,
    so an ``interp`` row's ``image_error`` is the ``eq5_error`` of the point's ``invert`` row.
    """
    model = _cached_model(str(mdir))
    settings = _cached_settings(str(mdir))
    key = (str(settings["stimuli"]), str(geometry_spec), settings["distribution"], settings["medium_scale"])
    if key not in _RENDERERS:
        _RENDERERS[key] = InverseRenderer(stimulus_geometry(settings["stimuli"], geometry_spec), recipe=recipe, seed=seed,
                                          distribution=settings["distribution"], medium_scale=settings["medium_scale"])
    renderer = _RENDERERS[key]
    renderer.seed = seed
    t0 = time.perf_counter()
    if method == "interp":
        material = model.parameters_at(xy, method="samples")
        error = evaluate_error(point_targets(model, xy), material, renderer.geometry, spp=settings["spp"],
                               seed=evaluation_seed(seed), **_scene_kwargs(renderer))
        return {"x": float(xy[0]), "y": float(xy[1]), **material.to_dict(), "image_error": error, "method": "interp",
                "seconds": round(time.perf_counter() - t0, 3), "iterations": 0, "start": "eq5", "recipe": "",
                "eq5_error": error, "returned": "eq5", "eval_seed": evaluation_seed(seed)}
    row = invert_at(model, xy, recipe=recipe, renderer=renderer, seed=seed, eval_spp=settings["spp"], interp_error=interp_error)
    row["method"] = "invert"
    return row


#: Bumped when what a point file holds changes (2: evaluation seeds, eq5/optimizer errors, returned).
_POINT_SCHEME = 2


#: Recipe fields added after point files were first written: at their defaults (what every recipe
#: had before them) they stay out of the key, so that existing point files stay valid.
_LATER_RECIPE_FIELDS = {f.name: f.default for f in dataclass_fields(InverseRecipe)
                        if f.name in ("polish", "polish_evaluations", "polish_check")}


def _recipe_key(recipe: str | InverseRecipe) -> dict[str, Any]:
    fields = asdict(get_recipe(recipe))
    return {name: value for name, value in fields.items()
            if not (name in _LATER_RECIPE_FIELDS and value == _LATER_RECIPE_FIELDS[name])}


def _point_key(xy: np.ndarray, method: str, recipe: str | InverseRecipe, seed: int, stamp: str,
               distribution: str = "beckmann", medium_scale: float = 1.0) -> str:
    fields = {"x": repr(float(xy[0])), "y": repr(float(xy[1])), "method": method, "scheme": _POINT_SCHEME,
              "recipe": _recipe_key(recipe) if method == "invert" else None, "seed": seed, "stamp": stamp}
    # The distribution and medium scale change every render of a point (both methods' evaluations).
    # Beckmann at scale 1, what every point was rendered with before they were read from the set,
    # keeps the old key (those point files are right); any other scene gets its own.
    if (distribution, float(medium_scale)) != ("beckmann", 1.0):
        fields.update(distribution=distribution, medium_scale=repr(float(medium_scale)))
    payload = json.dumps(fields, sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


def compute_grid(
    mdir: str | os.PathLike,
    *,
    size: int,
    method: str = "both",
    recipe: str | InverseRecipe = DEFAULT_RECIPE,
    scheduler: str | None = None,
    seed: int = 0,
    geometry: str | None = None,
    max_points: int | None = None,
    show_progress: bool | None = None,
    keep_start: bool | None = None,
) -> dict[str, Any]:
    """Compute (or resume) the grid of a manifold folder and write ``grid.csv``.

    Parameters
    ----------
    mdir : path
        A manifold folder.
    size : int
        S of the S x S grid (points outside the hull are skipped).
    method : {"both", "interp", "invert"}
    recipe : {"polished", "debiased", "plain", "paper"}
        Inverse-rendering recipe.
    scheduler : str, optional
        Address of a dask.distributed scheduler; default in-process.
    seed : int, default=0
        Seed of the evaluation and inversion renders (the same for both methods at a point).
    geometry : str, optional
        Geometry spec, when the stimulus set's is not loadable where this runs.
    max_points : int, optional
        Only this many points, spread evenly over the grid's row-major order (the first, the last
        and every k-th between), e.g. for a quick look. A point keeps its index, and so its seed,
        in the full grid, so its Eq. 5 row and its inversion stay paired with a full run's.
    keep_start : bool, optional
        Override the recipe's ``keep_start`` (see :func:`invert_at`).

    Returns
    -------
    dict
        ``out`` (grid.csv), ``points``, ``computed``, ``cached``, ``methods``, ``mean_error`` per
        method (of the returned parameters), ``seconds``, and for inverse rendering
        ``optimizer_mean_error``, ``eq5_mean_error`` (the same points), ``beat_eq5`` (points where
        the optimiser's own fresh-seed error is below Eq. 5's), ``inverted`` and ``returned``
        (how many points returned ``optimizer``, ``eq5`` or ``sample`` parameters).

    Notes
    -----
    grid.csv's ``invert`` rows carry, beyond :data:`~translucency.manifold.io.GRID_COLUMNS`:
    ``eq5_error``, ``optimizer_error``, ``returned``, ``opt_roughness, opt_sigma_t, opt_albedo,
    opt_g`` (the optimiser's parameters, whatever was returned), ``start``, ``recipe``,
    ``iterations``, ``seconds``, ``eval_seed``, ``loss_first``, ``loss_last``.
    """
    t0 = time.perf_counter()
    if method not in GRID_METHODS:
        raise ManifoldError(f"unknown grid method {method!r}: choose from {', '.join(GRID_METHODS)}")
    recipe = get_recipe(recipe, **({} if keep_start is None else {"keep_start": bool(keep_start)}))
    mdir = Path(mdir)
    mdir_s = str(mdir.resolve())
    _clear_caches()  # a rebuilt manifold folder is read afresh; the in-process points reuse this model
    model = _cached_model(mdir_s)
    pts = grid_points(model, size)
    if len(pts) == 0:
        raise ManifoldError(f"no point of a {size} x {size} grid lies inside the hull: use a larger --size")
    index = spread_indices(len(pts), max_points)
    points_dir = ensure_writable_dir(mdir / POINTS_DIR)
    prov = read_provenance(mdir)
    # The Eq. 5 blend changes the interp rows and the inversions' start: part of every point's key.
    stamp = str(prov.get("inputs_hash")) + json.dumps(read_hull(mdir)["vertices"].tolist()) + str(prov.get("blend", "log"))
    scene = _cached_settings(mdir_s)
    scene = {"distribution": scene["distribution"], "medium_scale": scene["medium_scale"]}
    jobs = []
    for i in index:
        xy = pts[i]
        for m in GRID_METHODS[method]:
            path = points_dir / f"{m}-{_point_key(xy, m, recipe, seed + i, stamp, **scene)}.json"
            jobs.append((i, xy, m, path))
    todo = [j for j in jobs if not j[3].is_file()]
    if todo and any(m == "invert" for _, _, m, _ in todo):
        from .inverse import require_ad_variant  # looked up at call time: tests stand in for it

        require_ad_variant()
    # Eq. 5 errors already on disk: an inversion reuses its point's instead of rendering it again.
    interp_errors = {i: json.loads(p.read_text())["image_error"] for i, _, m, p in jobs if m == "interp" and p.is_file()}
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise ManifoldError("--scheduler needs dask.distributed, the optional 'distributed' extra: pip install 'translucency[distributed]'") from None
        try:
            client = Client(str(scheduler), timeout=10)
        except Exception as exc:  # dask raises OSError/TimeoutError subclasses
            raise ManifoldError(f"cannot reach dask scheduler {scheduler}: {exc}") from None
        try:
            futures = {client.submit(compute_point, mdir_s, tuple(map(float, xy)), m, recipe, seed + i, geometry,
                                     interp_errors.get(i), pure=False): path
                       for i, xy, m, path in todo}
            from distributed import as_completed

            for fut in progress(as_completed(futures), total=len(futures), desc="grid", enabled=show_progress):
                try:
                    row = fut.result()
                except TranslucencyError:
                    raise
                except Exception as exc:  # a worker's own failure: one line, as in stimuli.batch
                    raise ManifoldError(f"grid point {futures[fut].stem} failed on a dask worker: {exc}") from None
                atomic_write_json(futures[fut], row)
        finally:
            client.close()
    else:
        for i, xy, m, path in progress(todo, total=len(todo), desc="grid", enabled=show_progress):
            row = compute_point(mdir_s, (float(xy[0]), float(xy[1])), m, recipe, seed + i, geometry,
                                interp_error=interp_errors.get(i))
            if m == "interp":
                interp_errors[i] = row["image_error"]
            atomic_write_json(path, row)
    rows = []
    for i, xy, m, path in jobs:
        row = json.loads(path.read_text())
        row.pop("loss_history", None)  # kept in the point file; too long for a CSV cell
        for name, value in (row.pop("optimizer", None) or {}).items():
            row[f"opt_{name}"] = value
        row["point"] = i
        rows.append(row)
    frame = pd.DataFrame(rows)
    out = write_grid(mdir, frame)
    means = frame.groupby("method")["image_error"].mean().to_dict()
    result = {
        "out": str(out), "points": int(len(index)), "computed": len(todo), "cached": len(jobs) - len(todo),
        "methods": list(GRID_METHODS[method]), "mean_error": {k: float(v) for k, v in means.items()},
        "seconds": round(time.perf_counter() - t0, 3),
    }
    inv = frame[frame["method"] == "invert"]
    if not inv.empty:
        result.update(inverse_summary(inv))
    return result


def spread_indices(n: int, count: int | None) -> list[int]:
    """``count`` indices of ``range(n)`` spread evenly from the first to the last (all when
    ``count`` is None or at least ``n``): a capped grid still covers the whole manifold, where
    its first rows would cover one edge of it."""
    if count is None or count >= n:
        return list(range(n))
    if count < 1:
        raise ManifoldError(f"max_points={count} must be at least 1")
    return sorted({int(round(k)) for k in np.linspace(0, n - 1, count)})


def inverse_summary(rows: pd.DataFrame) -> dict[str, Any]:
    """How the optimiser did at the ``invert`` rows of a grid frame.

    Returns
    -------
    dict
        ``inverted`` (points), ``beat_eq5`` (points whose ``optimizer_error`` < ``eq5_error``),
        ``optimizer_mean_error``, ``eq5_mean_error``, ``returned`` (counts per value).
    """
    opt = rows["optimizer_error"].astype(float)
    eq5 = rows["eq5_error"].astype(float)
    return {
        "inverted": int(len(rows)), "beat_eq5": int((opt < eq5).sum()),
        "optimizer_mean_error": float(opt.mean()), "eq5_mean_error": float(eq5.mean()),
        "returned": {str(k): int(v) for k, v in rows["returned"].value_counts().items()},
    }


def invert_manifold_point(
    mdir: str | os.PathLike, x: float, y: float, *, recipe: str | InverseRecipe = DEFAULT_RECIPE, seed: int = 0,
    geometry: str | None = None, keep_start: bool | None = None,
) -> dict[str, Any]:
    """``translucency manifold invert``: Eq. 4 at one point of a manifold folder.

    Returns
    -------
    dict
        :func:`invert_at`'s fields (``image_error`` of the returned parameters, ``eq5_error``,
        ``optimizer_error``, ``returned``, ``optimizer``, ...) and ``interp`` (the Eq. 5 parameters).

    Raises
    ------
    ManifoldError
        The point is outside the hull, or no differentiable Mitsuba variant is available.
    """
    from .inverse import require_ad_variant  # looked up at call time: tests stand in for it

    get_recipe(recipe)
    model = load_manifold(mdir)
    xy = np.array([float(x), float(y)])
    if not np.isfinite(xy).all() or not model.contains(xy):
        x0, y0, x1, y1 = model.bounds
        raise ManifoldError(
            f"point ({x}, {y}) is outside the manifold's hull (samples span x {x0:.3g}..{x1:.3g}, y {y0:.3g}..{y1:.3g})"
        )
    require_ad_variant()
    settings = render_settings(model)
    geom = stimulus_geometry(settings["stimuli"], geometry)
    renderer = InverseRenderer(geom, recipe=get_recipe(recipe), seed=seed, distribution=settings["distribution"],
                               medium_scale=settings["medium_scale"])
    row = invert_at(model, xy, recipe=recipe, renderer=renderer, seed=seed, eval_spp=settings["spp"], keep_start=keep_start)
    row["interp"] = model.parameters_at(xy, method="samples").to_dict()
    return row
