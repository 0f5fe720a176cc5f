"""What the manifold step's methods and ablation variants share, computed once: the distances,
the manifold folders (:class:`BuiltManifold`), leave-one-out stability, the renders on the Table 2
geometries and their matrices, and the grids (:class:`GridResult`), each memoised under a named key
of what the variants differ in (:class:`SharedWork`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import pandas as pd

from translucency.manifold.build import build_manifold
from translucency.manifold.checks import generality_table, leave_one_out_stability
from translucency.manifold.io import read_grid, read_manifold_distances
from translucency.reports.artifacts import MetricsArtifacts
from translucency.reports.pipeline import PipelineContext
from translucency.reports.steps.stimuli import render_noise_options, table2_noise_options
from translucency.stimuli.batch import render_stimulus_set
from translucency.stimuli.distances import NOISE_COLUMN
from translucency.stimuli.io import read_stimulus_set

__all__ = ["BuiltManifold", "GridResult", "SharedWork", "reuse_distances", "geometry_label"]


def reuse_distances(metrics: MetricsArtifacts | None, debias: bool) -> tuple[Path | None, str]:
    """The metrics step's cubic root CSV for ``debias`` and how it was made ("debiased" or "raw");
    (None, "raw") when that step left none (or did not run: ``metrics`` None)."""
    if metrics is None:
        return None, "raw"
    sources = ((metrics.debiased, "debiased"), (metrics.distances, "raw")) if debias else ((metrics.distances, "raw"),)
    for paths, label in sources:
        found = paths.get("cubic_root")
        if found is not None and found.is_file():
            return found, label
    return None, "raw"


def geometry_label(spec: str) -> str:
    return Path(spec).stem if ("/" in spec or spec.endswith((".ply", ".obj"))) else spec


@dataclass(frozen=True)
class BuiltManifold:
    """A manifold folder the step built: where, ``build_manifold``'s summary, and from which distances."""

    dir: Path
    built: dict[str, Any]
    #: "debiased" or "raw": the cubic root distances it was built from.
    kind: str


class GridResult(NamedTuple):
    """A method's grid: ``compute_grid``'s summary (with the mean errors of every row) and its frame."""

    summary: dict[str, Any]
    frame: pd.DataFrame


# What the variants of an ablation share, keyed by what they differ in.
class _FolderKey(NamedTuple):
    debias: bool
    blend: str
    n_neighbors: int


class _StabilityKey(NamedTuple):
    kind: str  # the blend does not move the samples
    n_neighbors: int


class _GridKey(NamedTuple):
    folder: str
    recipe: str


class _RenderSetKey(NamedTuple):
    match_thickness: bool
    first_batch: bool


class _Table2Key(NamedTuple):
    kind: str
    match_thickness: bool
    n_neighbors: int
    first_batch: bool


class SharedWork:
    """Work shared between variants: distances, manifold folders, stability, Table 2 matrices, grids."""

    def __init__(self, ctx: PipelineContext, stim_dir: Path, primary: Any) -> None:
        self.ctx, self.stim_dir, self.primary = ctx, stim_dir, primary
        self.work = Path(ctx.work_dir)
        self.folders: dict[_FolderKey, BuiltManifold] = {}
        self.stability: dict[_StabilityKey, Any] = {}
        self.table2: dict[_Table2Key, pd.DataFrame | None] = {}
        self.generality_sets: dict[_RenderSetKey, dict[str, Path]] = {}
        self.grids: dict[_GridKey, GridResult] = {}
        #: Per Table 2 geometry, how its renders were thickness-matched (None: they were not).
        self.thickness_match: dict[str, dict[str, Any] | None] = {}
        self._stim: Any = None

    @property
    def stim(self) -> Any:
        """The stimulus set, read once for every variant."""
        if self._stim is None:
            self._stim = read_stimulus_set(self.stim_dir)
        return self._stim

    def manifold(self, method: Any) -> BuiltManifold:
        key = _FolderKey(method.debias, method.blend, method.n_neighbors)
        if key in self.folders:
            return self.folders[key]
        distances, kind = reuse_distances(self.ctx.artifacts.metrics, method.debias)
        has_noise = NOISE_COLUMN in self.stim.stimuli.columns
        # Without the metrics step's matrices, compute them here (debiased only with noise estimates).
        debias = distances is None and method.debias and has_noise
        if debias:
            kind = "debiased"
        primary_key = _FolderKey(self.primary.debias, self.primary.blend, self.primary.n_neighbors)
        name = "manifold" if key == primary_key else f"manifold_{'debiased' if method.debias else 'raw'}_{method.blend}"
        mdir = self.work / name
        with self.ctx.phases("manifolds"):
            built = build_manifold(
                self.stim_dir,
                mdir,
                metric="cubic_root",
                n_neighbors=method.n_neighbors,
                distances=distances,
                debias=debias,
                blend=method.blend,
            )
        self.folders[key] = BuiltManifold(dir=mdir, built=built, kind=kind)
        return self.folders[key]

    def stability_of(self, method: Any) -> Any:
        folder = self.manifold(method)
        key = _StabilityKey(folder.kind, method.n_neighbors)
        if key not in self.stability:
            with self.ctx.phases("stability"):
                self.stability[key] = leave_one_out_stability(
                    read_manifold_distances(folder.dir), n_neighbors=method.n_neighbors
                )
        return self.stability[key]

    def stability_both_ways(self, method: Any) -> dict[str, dict[str, float]]:
        """:meth:`stability_of` the method's manifold built from raw and from debiased distances
        (the other one built on the same renders for the comparison), by the kind actually used."""
        out = {}
        for debias in (False, True):
            variant = replace(method, debias=debias)
            out[self.manifold(variant).kind] = self.stability_of(variant).figures()
        return out

    def grid(self, method: Any) -> GridResult:
        config = self.ctx.config
        folder = self.manifold(method)
        key = _GridKey(str(folder.dir), method.recipe)
        if key not in self.grids:
            options = dict(
                size=int(config.grid_size),
                recipe=method.recipe,
                seed=int(config.seed),
                scheduler=config.scheduler,
                show_progress=self.ctx.show_progress,
                ops=self.ctx.ops.grid,
            )
            with self.ctx.phases("grid Eq. 5"):
                summary = self.ctx.ops.compute_grid(folder.dir, method="interp", **options)
            frame = read_grid(folder.dir)
            if config.invert:
                # Inversions at invert_points points spread over the grid (all by default); Eq. 5 at every point.
                with self.ctx.phases("grid inversions"):
                    self.ctx.ops.compute_grid(folder.dir, method="both", max_points=config.invert_points, **options)
                inv_frame = read_grid(folder.dir)
                frame = pd.concat([frame, inv_frame[inv_frame["method"].astype(str) == "invert"]], ignore_index=True)
                summary = {**summary, "mean_error": frame.groupby("method")["image_error"].mean().to_dict()}
            self.grids[key] = GridResult(summary, frame)
        return self.grids[key]

    def generality(self, method: Any) -> pd.DataFrame | None:
        """Table 2 (long form) for ``method``, or None when no other geometry is configured."""
        config = self.ctx.config
        folder = self.manifold(method)
        # the first batch alone where the method says so and the stimuli got more (else the same renders)
        noise_options = table2_noise_options(config, method)
        first_batch = noise_options != render_noise_options(config)
        key = _Table2Key(folder.kind, method.match_thickness, method.n_neighbors, first_batch)
        if key in self.table2:
            return self.table2[key]
        reference = geometry_label(config.geometry)
        others = [g for g in config.generality_geometries if geometry_label(str(g)) != reference]
        if not others:
            self.table2[key] = None
            return None
        stim = self.stim
        sets = self.generality_sets.setdefault(_RenderSetKey(method.match_thickness, first_batch), {})
        matrices = {reference: read_manifold_distances(folder.dir)}
        for spec in others:
            label = geometry_label(str(spec))
            if label not in sets:
                name = (f"{label}_matched" if method.match_thickness else label) + (
                    "_first_batch" if first_batch else ""
                )
                out = self.work / "generality" / name
                with self.ctx.phases("Table 2 renders"):
                    summary = render_stimulus_set(
                        [stim.material(m) for m in stim.material_ids],
                        material_ids=stim.material_ids,
                        out=out,
                        geometry=str(spec),
                        lightings=list(config.lightings),
                        resolution=int(config.resolution),
                        spp=int(config.spp),
                        seed=int(config.seed),
                        cache_dir=config.cache_dir,
                        variant=config.variant,
                        show_progress=self.ctx.show_progress,
                        distribution=method.distribution,
                        match_thickness=config.geometry if method.match_thickness else None,
                        scheduler=config.scheduler,
                        envmap=config.envmap,
                        **noise_options,
                    )
                self.thickness_match[label] = summary.get("thickness_match")
                sets[label] = out
            gm = sets[label].parent / f"{sets[label].name}_manifold_{folder.kind}"
            with self.ctx.phases("Table 2 manifolds and Mantel tests"):
                build_manifold(
                    sets[label],
                    gm,
                    metric="cubic_root",
                    n_neighbors=method.n_neighbors,
                    debias=folder.kind == "debiased",
                )
            matrices[label] = read_manifold_distances(gm)
        with self.ctx.phases("Table 2 manifolds and Mantel tests"):
            self.table2[key] = generality_table(matrices, reference=reference, permutations=999, seed=int(config.seed))
        return self.table2[key]
