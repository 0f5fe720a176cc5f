"""``translucency analyze user-study``: read a trials file, render missing errors, test, draw.

The statistics are :mod:`translucency.analysis.user_study` (pure functions on DataFrames); this
module is the file-level command around them: it reads the trials table
(:func:`translucency.studies.trials.read_trials`) and the targets
(:func:`translucency.studies.trials.read_targets`), fills missing errors with renders
(:class:`translucency.stimuli.material_renderer.MaterialRenderer`, the one renderer of every
"material against target" comparison) and draws the per-condition figure
(:mod:`translucency.reports.user_study`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from .._progress import progress
from ..analysis._tables import check_columns, numeric_column, row_label
from ..analysis.user_study import UserStudyAnalysis, analyze_user_study
from ..analysis.user_study.defaults import LOG_CONDITION, RENDER, RENDER_SEED
from ..errors import AnalysisError, TranslucencyError
from ..stimuli.material_renderer import MaterialRenderer, RenderImage, error_to_target
from ..stimuli.materials import Material
from ..stimuli.render import render_image
from ..studies.trials import TARGET_PARAMETERS, read_targets, read_trials
from .report import save_figure
from .user_study import condition_comparison_figure, significance_table

__all__ = ["render_errors", "trials_renderer", "analysis_figure", "analyze_trials_file", "fine_tuning_from_files"]

#: Render settings of ``--renders`` without ``--stimuli``.


def trials_renderer(
    *,
    stimuli: str | os.PathLike | None = None,
    geometry: str | os.PathLike | None = None,
    resolution: int | None = None,
    spp: int | None = None,
    seed: int = RENDER_SEED,
    variant: str | None = None,
    cache_dir: str | os.PathLike | None = None,
    render_image: RenderImage = render_image,
) -> MaterialRenderer:
    """The renderer of ``--renders``: a stimulus set's (:meth:`MaterialRenderer.for_stimulus_set`,
    so results render with the set's geometry, size, spp, distribution and medium scale) with the
    given settings replacing its own, or sphere, 64 px, 64 spp at build_scene's scene defaults.
    ``render_image`` renders the scene dicts (the renderer's field: a test passes a stand-in)."""
    given = {k: v for k, v in (("geometry", geometry), ("resolution", resolution), ("spp", spp)) if v is not None}
    common = {"seed": seed, "variant": variant, "cache_dir": cache_dir, "render_image": render_image}
    if stimuli is not None:
        return MaterialRenderer.for_stimulus_set(stimuli, **given, **common)
    return MaterialRenderer(**{**RENDER, **given}, **common)


def render_errors(
    trials: pd.DataFrame,
    targets: pd.DataFrame,
    *,
    renderer: MaterialRenderer | None = None,
    geometry: str = RENDER["geometry"],
    resolution: int = RENDER["resolution"],
    spp: int = RENDER["spp"],
    seed: int = RENDER_SEED,
    variant: str | None = None,
) -> pd.DataFrame:
    """Fill missing ``error`` values by rendering each result and its target.

    For every trial whose ``error`` is missing and whose final ``roughness, sigma_t, albedo, g``
    are all present (matching-task trials only, when there is a ``task`` column: in the natural
    task target and result differ in geometry and lighting), the target material
    (``targets.loc[target_id]``) is rendered under the trial's ``lighting`` rig
    (``front|side|back``) and ``error`` is :func:`~translucency.stimuli.material_renderer.error_to_target`
    of the result material: both rendered by ``renderer`` (default: ``geometry`` at ``resolution``
    x ``resolution`` with ``spp``, ``seed`` and ``variant``, build_scene's scene options), one seed
    for both, and their cube-root distance. Each distinct image is rendered once.

    Returns
    -------
    DataFrame
        A copy of ``trials`` with ``error`` filled where it could be, and a column
        ``error_source`` (``"logged"`` | ``"rendered"`` | ``"missing"``).

    Raises
    ------
    AnalysisError
        A trial's target is not in ``targets``; a parameter or lighting the renderer rejects
        (names the row).
    """
    check_columns(trials, ["target_id", "lighting", *TARGET_PARAMETERS], "render_errors")
    out = trials.copy()
    if "error" not in out.columns:
        out["error"] = np.nan
    error = numeric_column(out, "error")
    parameters = pd.DataFrame({c: numeric_column(out, c) for c in TARGET_PARAMETERS})
    todo = error.isna() & parameters.notna().all(axis=1)
    if "task" in out.columns:
        # the natural task's target has another geometry and lighting: no image error exists there
        todo &= out["task"].astype(str) == "matching"
    source = np.where(error.notna(), "logged", "missing").astype(object)
    filled = error.to_numpy(dtype=float).copy()
    target_images: dict[tuple[str, str], np.ndarray] = {}  # few targets, many results: keep every target
    if todo.any():
        if renderer is None:
            renderer = MaterialRenderer(geometry, resolution=resolution, spp=spp, seed=seed, variant=variant)
        positions = np.flatnonzero(todo.to_numpy())
        for position in progress(positions, total=len(positions), desc="rendering results and targets"):
            where = f"trials {row_label(out.index[position])}"
            target_id = str(out["target_id"].iloc[position])
            if target_id not in targets.index:
                raise AnalysisError(f"{where}: target_id {target_id!r} is not in the targets file; add its parameters")
            lighting = str(out["lighting"].iloc[position])
            if (target_id, lighting) not in target_images:
                try:
                    target = Material.from_mapping(targets.loc[target_id])
                    target_images[target_id, lighting] = renderer.render(target, lighting)
                except TranslucencyError as exc:
                    raise AnalysisError(f"target {target_id}: cannot render ({exc})") from None
            target_image = target_images[target_id, lighting]
            try:
                result = Material.from_mapping(parameters.iloc[position])
                filled[position] = error_to_target(renderer, result, target_image, lighting)
            except TranslucencyError as exc:
                raise AnalysisError(f"{where}: cannot render ({exc})") from None
            source[position] = "rendered"
    out["error"] = filled
    out["error_source"] = source
    return out


def analysis_figure(
    result: UserStudyAnalysis,
    *,
    title: str,
    dvs: list[str] | None = None,
    draw: Callable[..., Any] | None = None,
    **options: Any,
) -> Any:
    """The per-condition figure of ``result``, drawn by ``draw`` (e.g.
    :func:`~translucency.reports.user_study.figure_7`, with its variables unless ``dvs`` names
    them); by default :func:`~translucency.reports.user_study.condition_comparison_figure` in the
    layout of Figures 7 and 11: time, the other ANOVA variables, the rating. ``options`` go to
    ``draw``."""
    if draw is None:
        draw = condition_comparison_figure
        if dvs is None:
            dvs = ["time_s", *[d for d in result.dvs if d != "time_s"], *([result.likert] if result.likert else [])]
    if dvs is not None:
        options["dvs"] = dvs
    return draw(
        result.descriptives,
        result.subject_means,
        significance_table(result.anova, result.wilcoxon),
        conditions=result.conditions,
        title=title,
        **options,
    )


def analyze_trials_file(
    path: str | os.PathLike,
    *,
    renders: bool = False,
    targets: str | os.PathLike | None = None,
    stimuli: str | os.PathLike | None = None,
    geometry: str | os.PathLike | None = None,
    resolution: int | None = None,
    spp: int | None = None,
    seed: int = RENDER_SEED,
    variant: str | None = None,
    cache_dir: str | os.PathLike | None = None,
    figure: str | os.PathLike | None = None,
    render_image: RenderImage = render_image,
    **options: Any,
) -> dict[str, Any]:
    """``translucency analyze user-study``: read, optionally render errors, analyse, optionally draw.

    Parameters
    ----------
    path : path
        Trials CSV, read with :func:`translucency.studies.trials.read_trials`.
    renders : bool, default=False
        Fill missing errors with :func:`render_errors` (needs ``targets``).
    targets : path, optional
        Targets CSV for ``renders`` (:func:`translucency.studies.trials.read_targets`).
    stimuli : path, optional
        The stimulus set the targets were shown from: renders use its geometry, size, spp,
        distribution and medium scale (:func:`trials_renderer`).
    geometry, resolution, spp, seed, variant
        Render settings for ``renders`` (default: the set's, else sphere, 64 px, 64 spp; seed 0).
    cache_dir : path, optional
        Render cache folder for ``renders`` (default: none).
    figure : path, optional
        Also draw the per-condition figure (:func:`analysis_figure`) to this PNG, written atomically.
    render_image : callable, default=:func:`~translucency.stimuli.render.render_image`
        What renders the scene dicts of ``renders`` (:func:`trials_renderer`; a test passes a stand-in).
    **options
        Passed to :func:`translucency.analysis.user_study.analyze_user_study`.

    Returns
    -------
    dict
        :meth:`UserStudyAnalysis.to_dict`, plus ``trials_file``, ``rendered_errors`` (count,
        with ``renders``) and ``figure`` (path, with ``figure``).
    """
    trials = read_trials(path)
    rendered = None
    if renders:
        if targets is None:
            raise AnalysisError("--renders needs --targets FILE (target_id, roughness, sigma_t, albedo, g)")
        renderer = trials_renderer(
            stimuli=stimuli,
            geometry=geometry,
            resolution=resolution,
            spp=spp,
            seed=seed,
            variant=variant,
            cache_dir=cache_dir,
            render_image=render_image,
        )
        trials = render_errors(trials, read_targets(targets), renderer=renderer)
        rendered = int((trials["error_source"] == "rendered").sum())
    elif targets is not None:
        raise AnalysisError("--targets is only used with --renders; add --renders or drop --targets")
    elif stimuli is not None:
        raise AnalysisError("--stimuli is only used with --renders; add --renders or drop --stimuli")
    result = analyze_user_study(trials, **options)
    record = result.to_dict()
    record["trials_file"] = str(path)
    if rendered is not None:
        record["rendered_errors"] = rendered
    if figure is not None:
        title = f"{result.task or 'study'}: {' vs '.join(result.conditions)} ({Path(path).name})"
        record["figure"] = str(save_figure(analysis_figure(result, title=title), figure))
    return record


def fine_tuning_from_files(
    trials_path: str | os.PathLike, events_path: str | os.PathLike, *, condition: str = LOG_CONDITION
) -> dict[str, Any]:
    """The share of ``condition`` trials finished without slider fine-tuning and the time spent
    navigating against fine-tuning, from ``study export-sessions``'s ``trials.csv`` and ``events.csv``
    (:func:`translucency.analysis.editing_logs.trial_phases`).

    Returns
    -------
    dict
        ``fine_tuning`` (one row per task and ``all``: :func:`~translucency.analysis.editing_logs.fine_tuning_summary`),
        ``phases`` (per trial), ``condition`` and ``paper_share_without_fine_tuning``.

    Raises
    ------
    TranslucencyError
        A missing or unreadable file, or a table without the columns the analysis needs.
    """
    from ..analysis.editing_logs import fine_tuning_summary, trial_phases
    from .paper_values import PAPER_NO_FINE_TUNE

    trials = read_trials(trials_path)
    p = Path(events_path)
    if not p.is_file():
        raise TranslucencyError(f"{p}: no such event log; pass the events.csv written by study export-sessions")
    try:
        events = pd.read_csv(p)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise TranslucencyError(f"{p} cannot be read as CSV: {exc}") from None
    try:
        phases = trial_phases(trials, events, condition=condition)
    except AnalysisError as exc:
        raise AnalysisError(f"{p}: {exc}") from None
    if phases.empty:
        raise AnalysisError(f"{trials_path} has no finished trial with condition {condition!r} (pass --log-condition)")
    return {
        "fine_tuning": fine_tuning_summary(phases).to_dict(orient="records"),
        "phases": phases.to_dict(orient="records"),
        "condition": condition,
        "paper_share_without_fine_tuning": PAPER_NO_FINE_TUNE,
    }
