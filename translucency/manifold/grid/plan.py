"""Plan, run and assemble a grid: one job per point and method, each written to its own point file."""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..._dask import results_to_files
from ..._io import atomic_write_json, ensure_writable_dir, read_provenance
from ..._progress import progress
from ...errors import ManifoldError
from ...stimuli.workers import default_workers
from ..defaults import GRID_METHOD, GRID_METHODS, INVERSE_SEED
from ..inverse import DEFAULT_RECIPE, InverseRecipe, get_recipe
from ..io import manifold_stimuli_dir, read_hull, write_grid
from .context import render_settings, stimulus_scene_options
from .invert import recipe_at_resolution
from .keys import _point_key
from .points import GRID_OPS, GridOps, _cached_model, _clear_caches, compute_point

__all__ = [
    "GRID_METHODS",
    "grid_points",
    "compute_grid",
    "GridPlan",
    "GridJob",
    "plan_grid",
    "run_grid",
    "assemble_grid",
    "inverse_summary",
]

#: ``--method`` choices and the grid.csv ``method`` values they produce.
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


@dataclass(frozen=True)
class GridJob:
    """One point by one method: its index in the full grid (its seed is ``seed + index``), its
    coordinates, the method and the point file it is written to."""

    index: int
    xy: tuple[float, float]
    method: str
    path: Path


@dataclass(frozen=True)
class GridPlan:
    """What :func:`compute_grid` computes: the manifold folder, the recipe, the base seed and the jobs."""

    mdir: str
    recipe: InverseRecipe
    seed: int
    methods: tuple[str, ...]
    points: int
    jobs: tuple[GridJob, ...]

    def todo(self) -> list[GridJob]:
        """The jobs whose point file is not written yet."""
        return [job for job in self.jobs if not job.path.is_file()]


def plan_grid(
    mdir: str | os.PathLike,
    *,
    size: int,
    method: str = GRID_METHOD,
    recipe: str | InverseRecipe = DEFAULT_RECIPE,
    seed: int = INVERSE_SEED,
    max_points: int | None = None,
    resolution: int | None = None,
) -> GridPlan:
    """The jobs of a grid (:func:`compute_grid`'s parameters) and their point files' names."""
    if method not in GRID_METHODS:
        raise ManifoldError(f"unknown grid method {method!r}: choose from {', '.join(GRID_METHODS)}")
    recipe = get_recipe(recipe)
    mdir = Path(mdir)
    mdir_s = str(mdir.resolve())
    _clear_caches()  # a rebuilt manifold folder is read afresh; the in-process points reuse this model
    model = _cached_model(mdir_s)
    if resolution is not None:
        settings = render_settings(model)
        recipe = recipe_at_resolution(recipe, resolution, max(settings["width"], settings["height"]))
    pts = grid_points(model, size)
    if len(pts) == 0:
        raise ManifoldError(f"no point of a {size} x {size} grid lies inside the hull: use a larger --size")
    index = spread_indices(len(pts), max_points)
    points_dir = ensure_writable_dir(mdir / POINTS_DIR)
    prov = read_provenance(mdir)
    # The Eq. 5 blend changes the interp rows and the inversions' start: part of every point's key.
    stamp = (
        str(prov.get("inputs_hash")) + json.dumps(read_hull(mdir)["vertices"].tolist()) + str(prov.get("blend", "log"))
    )
    scene = stimulus_scene_options(manifold_stimuli_dir(model.root))
    jobs = tuple(
        GridJob(
            i,
            (float(pts[i][0]), float(pts[i][1])),
            m,
            points_dir / f"{m}-{_point_key(pts[i], m, recipe, seed + i, stamp, **scene)}.json",
        )
        for i in index
        for m in GRID_METHODS[method]
    )
    return GridPlan(mdir_s, recipe, int(seed), GRID_METHODS[method], len(index), jobs)


def run_grid(
    plan: GridPlan,
    *,
    scheduler: str | None = None,
    geometry: str | None = None,
    show_progress: bool | None = None,
    ops: GridOps = GRID_OPS,
) -> int:
    """Compute the plan's missing point files (in-process, or on a dask scheduler's workers);
    the number computed. ``ops``: what the points render and fit with (:class:`~.points.GridOps`)."""
    todo = plan.todo()
    if any(job.method == "invert" for job in todo):
        ops.require_ad_variant()
    # Eq. 5 errors already on disk: an inversion reuses its point's instead of rendering it again.
    interp_errors = {
        job.index: json.loads(job.path.read_text())["image_error"]
        for job in plan.jobs
        if job.method == "interp" and job.path.is_file()
    }
    if scheduler:
        _run_on_dask(plan, todo, interp_errors, scheduler, geometry, show_progress, ops)
        return len(todo)
    for job in progress(todo, total=len(todo), desc="grid", enabled=show_progress):
        row = compute_point(
            plan.mdir,
            job.xy,
            job.method,
            plan.recipe,
            plan.seed + job.index,
            geometry,
            interp_error=interp_errors.get(job.index),
            # one point at a time here: its evaluations' renders may use every core (the same bits)
            workers=default_workers(),
            ops=ops,
        )
        if job.method == "interp":
            interp_errors[job.index] = row["image_error"]
        atomic_write_json(job.path, row)
    return len(todo)


def _run_on_dask(
    plan: GridPlan,
    todo: list[GridJob],
    interp_errors: dict[int, float],
    scheduler: str,
    geometry: str | None,
    show_progress: bool | None,
    ops: GridOps,
) -> None:
    point = partial(compute_point, ops=ops)  # the workers get the same functions as this process
    calls = [
        (
            job.path,
            point,
            (plan.mdir, job.xy, job.method, plan.recipe, plan.seed + job.index, geometry, interp_errors.get(job.index)),
        )
        for job in todo
    ]
    results_to_files(
        scheduler,
        calls,
        ManifoldError,
        what="grid point",
        progress=lambda items, total: progress(items, total=total, desc="grid", enabled=show_progress),
    )


def assemble_grid(plan: GridPlan) -> dict[str, Any]:
    """Write ``grid.csv`` from the plan's point files; the summary (:func:`compute_grid`'s, bar
    ``computed`` and ``seconds``)."""
    rows = []
    for job in plan.jobs:
        row = json.loads(job.path.read_text())
        row.pop("loss_history", None)  # kept in the point file; too long for a CSV cell
        row.pop("unchecked", None)  # the final check's input: kept in the point file
        row.pop("phase_seconds", None)  # where the fit's time went: kept in the point file
        for name, value in (row.pop("optimizer", None) or {}).items():
            row[f"opt_{name}"] = value
        accept = row.pop("acceptance", None)  # the differences stay in the point file
        if accept:
            row.update(
                accepted=accept["accepted"], accept_p_value=accept["p_value"], accept_statistic=accept["statistic"]
            )
            row["accept_replicates"] = accept["replicates"]
        row["point"] = job.index
        rows.append(row)
    frame = pd.DataFrame(rows)
    out = write_grid(Path(plan.mdir), frame)
    means = frame.groupby("method")["image_error"].mean().to_dict()
    result = {
        "out": str(out),
        "points": plan.points,
        "methods": list(plan.methods),
        "mean_error": {k: float(v) for k, v in means.items()},
    }
    inv = frame[frame["method"] == "invert"]
    if not inv.empty:
        result.update(inverse_summary(inv))
    return result


def compute_grid(
    mdir: str | os.PathLike,
    *,
    size: int,
    method: str = GRID_METHOD,
    recipe: str | InverseRecipe = DEFAULT_RECIPE,
    scheduler: str | None = None,
    seed: int = INVERSE_SEED,
    geometry: str | None = None,
    max_points: int | None = None,
    show_progress: bool | None = None,
    keep_start: bool | None = None,
    resolution: int | None = None,
    ops: GridOps = GRID_OPS,
) -> dict[str, Any]:
    """Compute (or resume) the grid of a manifold folder and write ``grid.csv``: :func:`plan_grid`,
    :func:`run_grid`, :func:`assemble_grid`.

    Parameters
    ----------
    mdir : path
        A manifold folder.
    size : int
        S of the S x S grid (points outside the hull are skipped).
    method : {"both", "interp", "invert"}
    recipe : str or InverseRecipe
        Inverse-rendering recipe (:data:`~translucency.manifold.inverse.RECIPES`).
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
    resolution : int, optional
        Override the recipe's ``resolution`` (:func:`recipe_at_resolution`); a point's key says it.
    ops : GridOps, default=GRID_OPS
        What the points render and fit with (:class:`~.points.GridOps`: the real functions; a test
        passes fakes).

    Returns
    -------
    dict
        ``out`` (grid.csv), ``points``, ``computed``, ``cached``, ``methods``, ``mean_error`` per
        method (of the returned parameters), ``seconds``, and for inverse rendering
        ``optimizer_mean_error``, ``eq5_mean_error`` (the same points), ``beat_eq5`` (points where
        the optimiser's own fresh-seed error is below Eq. 5's), ``inverted`` and ``returned``
        (how many points returned ``optimizer`` or ``eq5`` parameters).

    Notes
    -----
    grid.csv's ``invert`` rows carry, beyond :data:`~translucency.manifold.io.GRID_COLUMNS`:
    ``eq5_error``, ``optimizer_error``, ``returned``, ``opt_roughness, opt_sigma_t, opt_albedo,
    opt_g`` (the optimiser's parameters, whatever was returned), ``start``, ``recipe``,
    ``iterations``, ``seconds``, ``eval_seed``, ``loss_first``, ``loss_last``.
    """
    t0 = time.perf_counter()
    recipe = get_recipe(recipe, **({} if keep_start is None else {"keep_start": bool(keep_start)}))
    plan = plan_grid(
        mdir, size=size, method=method, recipe=recipe, seed=seed, max_points=max_points, resolution=resolution
    )
    computed = run_grid(plan, scheduler=scheduler, geometry=geometry, show_progress=show_progress, ops=ops)
    result = assemble_grid(plan)
    result.update(computed=computed, cached=len(plan.jobs) - computed, seconds=round(time.perf_counter() - t0, 3))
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
        "inverted": int(len(rows)),
        "beat_eq5": int((opt < eq5).sum()),
        "optimizer_mean_error": float(opt.mean()),
        "eq5_mean_error": float(eq5.mean()),
        "returned": {str(k): int(v) for k, v in rows["returned"].value_counts().items()},
    }
