"""The editing study's matching trials as a tidy matching study
(``translucency study matching-from-sessions``).

For each matching trial with a target material and the participant's final material, a
one-dimensional family of candidate materials is built and rendered; the target is rendered under
another lighting (``target_lighting``). The folder written is what
``translucency study evaluate-matching --format tidy`` reads (:mod:`translucency.studies.matching.evaluate`).

Families (``axis``):

``path`` (default)
    One cell per trial (participant, condition, block, trial). Candidate ``t`` is the material ``(1 - t) * target + t * final`` in
    roughness, albedo and g, and in log sigma_t; ``t = 0`` is the target and ``t = 1`` the
    participant's final material (exactly, not recomputed). ``t`` runs over ``steps`` values evenly
    spaced in [-1, 2]. Human value: 1 (the participant's t); truth: 0. Candidates outside the
    material bounds are left out.
``roughness | sigma_t | albedo | g``
    One cell per (condition, target, lighting). The candidates are the target with that parameter set to each
    of ``steps`` values evenly spaced over a fixed range (:data:`AXIS_RANGES`; log2 for sigma_t),
    the other three parameters kept at the target's. Human value: the participant's final value of
    that parameter (log2 for sigma_t); truth: the target's. The final material's other parameters
    are ignored.

Why the target gets another lighting: in the editing study the target and the edit share the
lighting. Rendered so, every metric with d(x, x) = 0 has its minimum at the target (t = 0, or the
target's value), so the metric's value would equal the truth by construction. The converter refuses
that case.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import pandas as pd

from ..._io import atomic_write_csv, ensure_writable_dir, hash_files, write_provenance
from ..._progress import progress
from ...errors import StudyError, TranslucencyError
from ...images import write_exr
from ...stimuli.cache import RenderCache, default_cache_dir, description_key
from ...stimuli.lighting import get_lighting
from ...stimuli.material_renderer import MaterialRenderer, recorded_stimulus_set, scene_options_for_geometry
from ...stimuli.materials import PARAMETERS, Material
from ..trials import read_targets, read_trials
from .defaults import AXIS, GEOMETRY, RESOLUTION, SPP, STEPS

__all__ = ["AXES", "AXIS_RANGES", "PATH_RANGE", "candidate_family", "matching_from_sessions"]

#: ``--axis`` values.
AXES = ("path", *PARAMETERS)
#: The fixed range of each named axis (sigma_t in log2); inside the material bounds.
AXIS_RANGES = {
    "roughness": (0.01, 0.6),
    "sigma_t": (math.log2(0.01), math.log2(10000.0)),
    "albedo": (0.0, 1.0),
    "g": (-0.9, 0.9),
}
#: The t range of the ``path`` family.
PATH_RANGE = (-1.0, 2.0)


def _blend(a: Mapping[str, float], b: Mapping[str, float], t: float) -> dict[str, float]:
    out = {}
    for name in PARAMETERS:
        if name == "sigma_t":  # density spans four decades: interpolate its logarithm
            out[name] = float(2.0 ** ((1.0 - t) * math.log2(a[name]) + t * math.log2(b[name])))
        else:
            out[name] = float((1.0 - t) * a[name] + t * b[name])
    return out


def _check_family(axis: str, steps: int) -> None:
    if axis not in AXES:
        raise StudyError(f"--axis {axis!r} is not one of {', '.join(AXES)}")
    if steps < 3:
        raise StudyError(f"--steps {steps} must be at least 3 (a minimum needs two neighbours)")


def candidate_family(
    target: Mapping[str, float], final: Mapping[str, float], axis: str, steps: int
) -> list[tuple[float, Material]]:
    """The (level, material) candidates of one trial; candidates outside the bounds are left out.

    ``path``: levels t in :data:`PATH_RANGE`, t = 0 exactly ``target`` and t = 1 exactly ``final``.
    A named axis: levels over :data:`AXIS_RANGES` (log2 for sigma_t), the rest of ``target`` kept.
    """
    _check_family(axis, steps)
    lo, hi = PATH_RANGE if axis == "path" else AXIS_RANGES[axis]
    levels = np.linspace(lo, hi, steps)
    if axis == "path":
        levels = np.unique(np.concatenate([levels, [0.0, 1.0]]))  # the target and the choice are always there
    out = []
    for level in levels:
        level = float(level)
        if axis == "path":
            values = dict(target) if level == 0.0 else dict(final) if level == 1.0 else _blend(target, final, level)
        else:
            values = dict(target)
            values[axis] = float(2.0**level) if axis == "sigma_t" else level
        try:
            out.append((level, Material.from_mapping(values)))
        except TranslucencyError:
            continue  # beyond the bounds on the far side of the path: no such material
    return out


def _targets_from_provenance(trials_path: Path) -> pd.DataFrame | None:
    """The study's target materials from the ``provenance.json`` that export-sessions wrote beside."""
    prov = trials_path.parent / "provenance.json"
    if not prov.is_file():
        return None
    try:
        config = json.loads(prov.read_text(encoding="utf-8"))
        targets = ((config.get("config") or {}).get("study") or {}).get("targets") or []
        rows = [
            {"target_id": str(t["id"]), **{k: float(t["material"][k]) for k in PARAMETERS}}
            for t in targets
            if t.get("material")
        ]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise StudyError(f"{prov}: cannot read the study's targets ({exc}); give --targets FILE") from None
    return pd.DataFrame(rows).set_index("target_id") if rows else None


def _study_stimulus_set(trials_path: Path) -> Path | None:
    """The stimulus set of the study's manifold, from the ``provenance.json`` that export-sessions
    wrote beside the trials (config.study.manifold), when both are still there."""
    try:
        config = json.loads((trials_path.parent / "provenance.json").read_text(encoding="utf-8")).get("config") or {}
        manifold = (config.get("study") or {}).get("manifold")
    except (OSError, ValueError, AttributeError):
        return None
    return recorded_stimulus_set(manifold) if isinstance(manifold, str) and Path(manifold).is_dir() else None


_SAME_LIGHTING = (
    "the target and the candidates would share the lighting, so every metric with d(x, x) = 0 "
    "would pick the target and equal the truth by construction"
)


def _check_target_lighting(trials_path: Path, target_lighting: str | None) -> str:
    """``target_lighting``, refused when missing (the metric would equal the truth) or unknown."""
    if target_lighting is None:
        raise StudyError(
            f"{trials_path}: {_SAME_LIGHTING}; give --target-lighting L, a lighting other than the trials'"
        )
    get_lighting(target_lighting)  # an unknown name fails here, before any render
    return target_lighting


def _target_table(trials_path: Path, targets: str | os.PathLike | None) -> pd.DataFrame:
    """The target materials by target_id: the ``targets`` CSV, else the study's in the provenance beside."""
    table = read_targets(targets) if targets is not None else _targets_from_provenance(trials_path)
    if table is None:
        raise StudyError(
            f"{trials_path}: no target materials (no provenance.json with the study's targets "
            f"beside it); give --targets FILE (target_id, roughness, sigma_t, albedo, g)"
        )
    return table


def _usable_trials(
    trials_path: Path, targets: str | os.PathLike | None, *, axis: str, target_lighting: str
) -> tuple[list[tuple[int, pd.Series, dict[str, float], dict[str, float]]], dict[str, int]]:
    """The trials to convert as (index, row, target, final) and how many were skipped for each reason."""
    frame = read_trials(trials_path)
    table = _target_table(trials_path, targets)
    final = frame[list(PARAMETERS)].apply(pd.to_numeric, errors="coerce")
    usable = final.notna().all(axis=1).to_numpy(copy=True)
    if "task" in frame.columns:
        usable &= (frame["task"].astype(str) == "matching").to_numpy()
    skipped = {"not_matching_or_no_final": int((~usable).sum()), "same_lighting": 0, "degenerate_path": 0}
    rows = []
    for i in np.flatnonzero(usable):
        row = frame.iloc[i]
        target_id = str(row["target_id"])
        if target_id not in table.index:
            raise StudyError(f"{trials_path} row {i + 2}: target_id {target_id!r} has no material; add it to --targets")
        if str(row["lighting"]) == target_lighting:
            skipped["same_lighting"] += 1
            continue
        target = {k: float(table.at[target_id, k]) for k in PARAMETERS}
        chosen = {k: float(final.iloc[i][k]) for k in PARAMETERS}
        if axis == "path" and all(math.isclose(target[k], chosen[k]) for k in PARAMETERS):
            skipped["degenerate_path"] += 1  # final == target: no path, no t
            continue
        rows.append((i, row, target, chosen))
    if not rows:
        if skipped["same_lighting"]:
            raise StudyError(
                f"{trials_path}: every usable matching trial is under --target-lighting "
                f"{target_lighting}: {_SAME_LIGHTING}; choose another --target-lighting"
            )
        raise StudyError(
            f"{trials_path}: no matching trial with a target and a final material to convert (skipped: {skipped})"
        )
    return rows, skipped


def _renderer(
    geometry: str, stimulus_set: Path | None, cache: RenderCache, **settings: Any
) -> tuple[MaterialRenderer, dict[str, Any]]:
    """The renderer of targets and candidates with the scene options of ``stimulus_set`` for
    ``geometry`` (none without a set), its geometry loaded (a bad ``--geometry`` fails here)."""
    scene_options = scene_options_for_geometry(stimulus_set, geometry) if stimulus_set is not None else {}
    try:
        renderer = MaterialRenderer(geometry, cache_dir=cache.root, **settings, **scene_options)
        renderer.loaded_geometry()
    except TranslucencyError as exc:
        raise StudyError(f"--geometry {geometry}: {exc}") from None
    return renderer, scene_options


class _Images:
    """The renders written to ``images/`` (named by their render-cache key), each once, and how many
    were rendered or read from the cache."""

    def __init__(self, renderer: MaterialRenderer, cache: RenderCache, images_dir: Path) -> None:
        self.renderer, self.cache, self.images_dir = renderer, cache, images_dir
        self.written: dict[str, str] = {}
        # A target recurs in every trial on it: equal (material, lighting) have the same description,
        # so it is built once per image, not once per trial.
        self.seen: dict[tuple[Material, str], str] = {}
        self.counts = {"rendered": 0, "cached": 0}

    def path(self, material: Material, lighting: str, where: str) -> str:
        """The ``images/KEY.exr`` path of ``material`` under ``lighting``, rendered (or read) once."""
        if (material, lighting) in self.seen:
            return self.seen[(material, lighting)]
        description = self.renderer.description(material, lighting)
        key = description_key(description)
        if key not in self.written:
            self.counts["cached" if key in self.cache else "rendered"] += 1
            try:
                # The description built for the key is handed on: the render does not build it again.
                pixels = self.renderer.render(material, lighting, description=description)
            except TranslucencyError as exc:
                raise StudyError(f"{where}: cannot render ({exc})") from None
            write_exr(self.images_dir / f"{key[:20]}.exr", pixels)
            self.written[key] = f"images/{key[:20]}.exr"
        self.seen[(material, lighting)] = self.written[key]
        return self.written[key]


def _cell(
    row: pd.Series, axis: str, target: Mapping[str, float], chosen: Mapping[str, float]
) -> tuple[str, float, float]:
    """The trial's cell, the participant's value (estimate) and the truth on the family's axis."""
    if axis == "path":
        return f"{row['participant_id']}/{row['condition']}/{row['block']}/{row['trial']}", 1.0, 0.0
    as_level = (lambda v: math.log2(v)) if axis == "sigma_t" else float
    return f"{row['condition']}/{row['target_id']}@{row['lighting']}", as_level(chosen[axis]), as_level(target[axis])


def _convert_trials(
    rows: list[tuple[int, pd.Series, dict[str, float], dict[str, float]]],
    images: _Images,
    trials_path: Path,
    *,
    axis: str,
    steps: int,
    target_lighting: str,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The rows of trials.csv and candidates.csv (one candidate family per cell), rendering as it goes."""
    trial_rows, candidate_rows = [], []
    families: set[str] = set()
    for i, row, target, chosen in progress(rows, total=len(rows), desc="rendering targets and candidates"):
        where = f"{trials_path} row {i + 2}"
        lighting = str(row["lighting"])
        cell, estimate, truth = _cell(row, axis, target, chosen)
        target_image = images.path(
            Material.from_mapping(target, where=f"{where} (target)"), target_lighting, f"{where} (target)"
        )
        trial_rows.append(
            {
                "participant_id": str(row["participant_id"]),
                "cell": cell,
                "estimate": estimate,
                "truth": truth,
                "condition": str(row["condition"]),
                "target_id": str(row["target_id"]),
                "lighting": lighting,
                "target_lighting": target_lighting,
                "block": row["block"],
                "trial": row["trial"],
                "axis": axis,
                "source_row": i + 2,
            }
        )
        if cell in families:
            continue  # a named axis shares one family per cell
        families.add(cell)
        for level, material in candidate_family(target, chosen, axis, steps):
            candidate_rows.append(
                {
                    "cell": cell,
                    "level": level,
                    "target_image": target_image,
                    "match_image": images.path(material, lighting, f"{where} (level {level:g})"),
                    **{k: getattr(material, k) for k in PARAMETERS},
                }
            )
    return trial_rows, candidate_rows


def _write_tables(
    out_dir: Path,
    trial_rows: list[dict[str, Any]],
    candidate_rows: list[dict[str, Any]],
    *,
    inputs: list[Path],
    config: dict[str, Any],
) -> tuple[Path, Path, int]:
    """Write trials.csv, candidates.csv and provenance.json; the two CSV paths and the number of cells."""
    trials_frame = pd.DataFrame(trial_rows)
    trials_out = atomic_write_csv(out_dir / "trials.csv", trials_frame)
    candidates_out = atomic_write_csv(out_dir / "candidates.csv", pd.DataFrame(candidate_rows))
    write_provenance(out_dir, config=config, inputs_hash=hash_files(inputs))
    return trials_out, candidates_out, int(trials_frame["cell"].nunique())


def matching_from_sessions(
    trials: str | os.PathLike,
    out: str | os.PathLike,
    *,
    target_lighting: str | None,
    targets: str | os.PathLike | None = None,
    axis: str = AXIS,
    steps: int = STEPS,
    geometry: str = GEOMETRY,
    resolution: int = RESOLUTION,
    spp: int = SPP,
    seed: int = 0,
    variant: str | None = None,
    cache_dir: str | os.PathLike | None = None,
    stimuli: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Write ``trials.csv``, ``candidates.csv``, ``images/`` and ``provenance.json`` to ``out``.

    Trials used: ``task == "matching"``, all four final parameters present, a target material known
    (``targets`` CSV of ``target_id, roughness, sigma_t, albedo, g``, else the study's targets in the
    ``provenance.json`` beside ``trials``), and a ``lighting`` other than ``target_lighting``.
    Candidates are rendered under the trial's lighting, the target under ``target_lighting``, by a
    :class:`~translucency.stimuli.material_renderer.MaterialRenderer` on ``geometry`` at ``resolution``
    x ``resolution``, ``spp`` and ``seed``, with the scene options (microfacet distribution, medium
    scale) of the stimulus set ``stimuli`` (default: the set of the study's manifold, found through
    the provenance beside ``trials``; without one, the scene defaults), as
    :func:`~translucency.stimuli.material_renderer.scene_options_for_geometry` gives them for
    ``geometry``; renders are kept in the :class:`~translucency.stimuli.cache.RenderCache` at
    ``cache_dir`` (default: the render cache).

    Raises
    ------
    StudyError
        No ``target_lighting``, or every usable trial is under it (the metric would equal the truth
        by construction); no usable trial; a bad axis or steps; a target without a material.
    """
    trials_path = Path(trials)
    _check_family(axis, steps)
    target_lighting = _check_target_lighting(trials_path, target_lighting)
    rows, skipped = _usable_trials(trials_path, targets, axis=axis, target_lighting=target_lighting)

    out_dir = ensure_writable_dir(out)
    images_dir = ensure_writable_dir(out_dir / "images")
    cache = RenderCache(Path(cache_dir) if cache_dir is not None else default_cache_dir()).check_writable()
    stimulus_set = Path(stimuli) if stimuli is not None else _study_stimulus_set(trials_path)
    settings = {"resolution": resolution, "spp": spp, "seed": seed, "variant": variant}
    renderer, scene_options = _renderer(geometry, stimulus_set, cache, **settings)
    images = _Images(renderer, cache, images_dir)
    trial_rows, candidate_rows = _convert_trials(
        rows, images, trials_path, axis=axis, steps=steps, target_lighting=target_lighting
    )
    trials_out, candidates_out, cells = _write_tables(
        out_dir,
        trial_rows,
        candidate_rows,
        inputs=[trials_path] + ([Path(targets)] if targets is not None else []),
        config={
            "trials": str(trials_path.resolve()),
            "targets": str(targets) if targets else None,
            "axis": axis,
            "steps": steps,
            "target_lighting": target_lighting,
            "geometry": geometry,
            **settings,
            "stimuli": str(stimulus_set) if stimulus_set else None,
            "scene_options": scene_options,
        },
    )
    return {
        "trials": str(trials_out),
        "candidates": str(candidates_out),
        "axis": axis,
        "target_lighting": target_lighting,
        "n_trials": len(trial_rows),
        "cells": cells,
        "n_candidates": len(candidate_rows),
        "images": images.counts,
        "skipped": skipped,
    }
