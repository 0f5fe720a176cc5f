"""Matching studies on disk: read them, compute the metric's distances, and evaluate
(``translucency study evaluate-matching``).

A matching study is read into a :class:`MatchingSet`: a trials table (``participant_id``, the cell
keys, ``estimate``, ``truth``) and a candidates table (the cell keys, ``level``, ``target_image``,
``match_image``: for each cell, the target and every available match image with its level).
:func:`candidate_distances` adds the metric's distance of each candidate, and
:func:`translucency.analysis.matching.evaluate_matching` does the rest.

Formats (``--format``):

``lanza2021``
    The ``lanza2021_dynamic`` data set (Lanza et al., SAP 2022; its SOURCES.md has the schema). Only
    the trials with **static** targets are used (the dynamic targets are videos that the data set
    lacks); cells are (``pf``, ``target_density``, ``match_position``), 3 x 4 x 3 = 36, each with 12
    trials. The images come from ``website_interface/pf_<k>/final.json``: the static target of each
    cell and the match images of its match position that the data set holds (the integer log2
    densities 2..7; the slider's 0.25 steps are not in the snapshot). Estimates and truth are log2
    densities.
``tidy``
    A folder with ``trials.csv`` (``participant_id, cell, estimate, truth``; other columns are
    ignored) and ``candidates.csv`` (``cell, level, target_image, match_image``; image paths relative
    to the folder, any type :func:`translucency.images.read_image` reads). One cell key, ``cell``.
    This is the entry point for a lab's own matching study.

Images are read with :func:`translucency.images.read_image`: 8-bit files are decoded from sRGB to
linear as everywhere in the toolkit. ``downsample=k`` box-averages k x k blocks of the *linear*
images first (a named speed choice; the default 1 uses the images as stored).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import pandas as pd

from ... import __version__
from ..._io import atomic_write_csv, atomic_write_json, check_inside, read_csv_table
from ..._progress import progress
from ...analysis.matching import evaluate_matching
from ...errors import InputFileError, StudyError
from ...images import read_image
from ...metrics import get as get_metric
from ...metrics.matrix import metric_options
from .defaults import CONFIDENCE, DOWNSAMPLE, MATCHING_FORMATS, N_BOOT
from ..lanza_sessions import read_lanza2021

__all__ = [
    "MATCHING_FORMATS",
    "LANZA2021_KEYS",
    "MatchingSet",
    "read_lanza2021_matching",
    "read_tidy_matching",
    "read_matching",
    "candidate_distances",
    "evaluate_matching_study",
]

#: The cell keys of the lanza2021 data set.
LANZA2021_KEYS = ("pf", "target_density", "match_position")
_CACHE_VERSION = 1
#: Match images per batched pairwise call (one study cell of lanza2021 has 6).
_BATCH = 6


@dataclass(frozen=True)
class MatchingSet:
    """A matching study read from disk.

    Attributes
    ----------
    trials : DataFrame
        ``participant_id``, the ``keys``, ``estimate``, ``truth``.
    candidates : DataFrame
        The ``keys``, ``level``, ``target_image``, ``match_image`` (absolute paths).
    keys : tuple of str
        The cell keys.
    source : Path
    format : str
    description : str
        One line on what the data are.
    """

    trials: pd.DataFrame = field(repr=False)
    candidates: pd.DataFrame = field(repr=False)
    keys: tuple[str, ...]
    source: Path
    format: str
    description: str = ""

    def __post_init__(self) -> None:
        missing = [c for c in ("participant_id", *self.keys, "estimate", "truth") if c not in self.trials.columns]
        missing += [c for c in (*self.keys, "level", "target_image", "match_image") if c not in self.candidates.columns]
        if missing:
            raise StudyError(f"{self.source}: matching set lacks column(s) {', '.join(missing)}")


def _lanza_root(path: Path) -> Path:
    for candidate in (path, path.parent, path.parent.parent):
        if (candidate / "website_interface").is_dir():
            return candidate
    raise StudyError(f"{path}: no website_interface/ folder with the stimuli; pass the lanza2021_dynamic folder")


def read_lanza2021_matching(path: str | os.PathLike) -> MatchingSet:
    """The static-target trials and images of the lanza2021 data set as a :class:`MatchingSet`.

    Raises
    ------
    StudyError
        The folder lacks the sessions or ``website_interface/pf_<k>/final.json``, a static target
        image is missing, or a cell with trials has no match image.
    """
    root = _lanza_root(Path(path))
    sessions = read_lanza2021(root)
    static = sessions[sessions["condition"] == "static"]
    if static.empty:
        raise StudyError(f"{root}: no trials with static targets; nothing to evaluate")
    trials = pd.DataFrame(
        {
            "participant_id": static["participant_id"].astype(str).to_numpy(),
            "pf": static["pf"].astype(int).to_numpy(),
            "target_density": static["target_log2_density"].astype(float).to_numpy(),
            "match_position": static["lighting"].astype(str).to_numpy(),
            "estimate": static["estimated_log2_density"].astype(float).to_numpy(),
            "truth": static["target_log2_density"].astype(float).to_numpy(),
        }
    )
    site = root / "website_interface"
    rows: list[dict[str, Any]] = []
    for pf in sorted(trials["pf"].unique()):
        config_path = site / f"pf_{pf}" / "final.json"
        try:
            views = json.loads(config_path.read_text(encoding="utf-8"))["views"]
        except FileNotFoundError:
            raise StudyError(f"{config_path} not found; the stimuli of block pf={pf} are needed") from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise StudyError(
                f"{config_path}: not a lanza2021 stimulus configuration ({exc}); re-copy the file"
            ) from None
        for view in views:
            try:
                target, match = view["target"], view["match"]
                if target["target_type"] != "static":
                    continue
                density = float(str(target["density"]).split("_", 1)[1])
                position = str(match["position"])
                target_path = site / str(target["target_src"])
                images = dict(match["match_imgs"])
            except (KeyError, TypeError, ValueError, IndexError) as exc:
                raise StudyError(f"{config_path}: view {view.get('idx', '?')!r} is malformed ({exc})") from None
            for level, rel in images.items():
                match_path = site / str(rel)
                if match_path.is_file():  # the snapshot holds the integer densities only
                    rows.append(
                        {
                            "pf": int(pf),
                            "target_density": density,
                            "match_position": position,
                            "level": float(level),
                            "target_image": target_path,
                            "match_image": match_path,
                        }
                    )
    candidates = pd.DataFrame(rows, columns=[*LANZA2021_KEYS, "level", "target_image", "match_image"])
    used = trials[list(LANZA2021_KEYS)].drop_duplicates()
    have = candidates[list(LANZA2021_KEYS)].drop_duplicates()
    lacking = used.merge(have, how="left", indicator=True).query("_merge == 'left_only'")
    if not lacking.empty:
        row = lacking.iloc[0]
        raise StudyError(
            f"{site}: no match images for pf={row['pf']}, target_density={row['target_density']:g}, "
            f"match_position={row['match_position']}; re-copy the data set"
        )
    candidates = candidates.merge(used, on=list(LANZA2021_KEYS))  # drop views no trial uses (pf_12's side_right)
    for target in candidates["target_image"].unique():
        if not Path(target).is_file():
            raise StudyError(f"static target image {target} not found; re-copy the data set")
    candidates = candidates.sort_values([*LANZA2021_KEYS, "level"], kind="stable").reset_index(drop=True)
    levels = sorted(candidates["level"].unique())
    description = (
        f"Lanza et al. 2022 asymmetric matching, static targets only: {trials['participant_id'].nunique()} "
        f"participants, {len(trials)} trials, {len(used)} cells; match images at log2 densities "
        f"{', '.join(f'{v:g}' for v in levels)} only"
    )
    return MatchingSet(
        trials=trials,
        candidates=candidates,
        keys=LANZA2021_KEYS,
        source=root,
        format="lanza2021",
        description=description,
    )


def read_tidy_matching(path: str | os.PathLike) -> MatchingSet:
    """A matching study given as ``trials.csv`` and ``candidates.csv`` in one folder (module docstring).

    Raises
    ------
    InputFileError
        A missing file or column, or a missing image (named with its row).
    """
    root = Path(path)
    trials = read_csv_table(
        root / "trials.csv", ("participant_id", "cell", "estimate", "truth"), what="matching trials"
    )
    candidates = read_csv_table(
        root / "candidates.csv", ("cell", "level", "target_image", "match_image"), what="matching candidates"
    )
    trials = trials.assign(participant_id=trials["participant_id"].astype(str), cell=trials["cell"].astype(str))
    candidates = candidates.assign(cell=candidates["cell"].astype(str))
    for column in ("target_image", "match_image"):
        paths = [
            check_inside(root, p, what=f"{root / 'candidates.csv'} row {i + 2} column {column}")
            for i, p in enumerate(candidates[column])
        ]
        for i, p in enumerate(paths):
            if not p.is_file():
                raise InputFileError(f"{root / 'candidates.csv'} row {i + 2}: {column} {p} not found")
        candidates[column] = paths
    return MatchingSet(
        trials=trials[["participant_id", "cell", "estimate", "truth"]],
        candidates=candidates,
        keys=("cell",),
        source=root,
        format="tidy",
        description=f"matching study in {root}: {trials['participant_id'].nunique()} participants, "
        f"{len(trials)} trials, {trials['cell'].nunique()} cells",
    )


def read_matching(source: str | os.PathLike, format: str) -> MatchingSet:
    """:func:`read_lanza2021_matching` or :func:`read_tidy_matching` by ``format``."""
    if format == "lanza2021":
        return read_lanza2021_matching(source)
    if format == "tidy":
        return read_tidy_matching(source)
    raise StudyError(f"unknown matching format {format!r}; choose one of {', '.join(MATCHING_FORMATS)}")


def _downsampled(image: np.ndarray, k: int) -> np.ndarray:
    if k == 1:
        return image
    h, w = (image.shape[0] // k) * k, (image.shape[1] // k) * k
    if h == 0 or w == 0:
        raise StudyError(f"downsample {k} is larger than the image ({image.shape[0]} x {image.shape[1]})")
    cropped = image[:h, :w]
    return cropped.reshape(h // k, k, w // k, k, -1).mean(axis=(1, 3), dtype=np.float64).astype(np.float32)


def _size(image: np.ndarray) -> str:
    return " x ".join(str(n) for n in (image.shape[1], image.shape[0], *image.shape[2:]))


def _file_hash(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _cache_file(cache_dir: Path, metric: str, options: Mapping[str, Any], downsample: int) -> Path:
    described = {k: str(v) for k, v in sorted(options.items())}
    if metric == "learned" and options.get("weights") is not None and Path(options["weights"]).is_file():
        # study learn-metric rewrites weights.json in place: key the cache by the weights, not the path
        described["weights_sha256"] = _file_hash(Path(options["weights"]))
    spec = json.dumps(
        {
            "metric": metric,
            "options": described,
            "downsample": downsample,
            "version": __version__,
            "cache": _CACHE_VERSION,
        },
        sort_keys=True,
    )
    return Path(cache_dir) / "matching-distances" / f"{metric}-{hashlib.sha256(spec.encode()).hexdigest()[:16]}.json"


def candidate_distances(
    candidates: pd.DataFrame,
    metric: str,
    *,
    options: Mapping[str, Any] | None = None,
    downsample: int = DOWNSAMPLE,
    cache_dir: str | os.PathLike | None = None,
    show_progress: bool | None = False,
    read_image: Callable[[str], np.ndarray] = read_image,
    hash_image: Callable[[Path], str] = _file_hash,
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Each candidate's distance between its target image and its match image.

    Parameters
    ----------
    candidates : DataFrame
        With ``target_image`` and ``match_image`` paths.
    metric : str
        A registered metric; built with ``options``.
    downsample : int, default=1
        Box-average k x k blocks of the linear images before the metric sees them.
    cache_dir : path, optional
        Keep the distances in ``cache_dir/matching-distances/<metric>-<hash>.json``, keyed by the
        SHA-256 of both image files; the hash covers the metric, its options, ``downsample`` and the
        toolkit version. A second run with the same images computes nothing.
    read_image, hash_image : callable, optional
        What reads an image file (:func:`translucency.images.read_image`) and what hashes one for
        the cache's keys (SHA-256 of its bytes); a test passes its own to count the calls.

    Returns
    -------
    (DataFrame, dict)
        ``candidates`` with a ``distance`` column; and ``{"computed": n, "cached": n,
        "seconds": wall time of the distances (image reading included)}``.

    Raises
    ------
    MetricError, InputFileError
        Unknown metric or bad options, unreadable images, images of different shapes.
    """
    k = int(downsample)
    if k < 1:
        raise StudyError(f"downsample is {downsample}; use 1 (images as stored) or a larger integer")
    options = dict(options or {})
    t0 = time.perf_counter()
    cache_path = _cache_file(Path(cache_dir), metric, options, k) if cache_dir is not None else None
    cache: dict[str, float] = {}
    if cache_path is not None and cache_path.is_file():
        try:
            cache = {str(a): float(b) for a, b in json.loads(cache_path.read_text()).items()}
        except (OSError, ValueError, AttributeError):
            cache = {}  # a damaged cache is recomputed, never trusted
    # Content hashes key the cache; without one, reading every file only to hash it is wasted work.
    paths = pd.unique(pd.concat([candidates["target_image"], candidates["match_image"]]).astype(str))
    hashes = {p: hash_image(Path(p)) if cache_path is not None else p for p in paths}
    keys = [f"{hashes[str(t)]}:{hashes[str(m)]}" for t, m in zip(candidates["target_image"], candidates["match_image"])]
    todo = [i for i, key in enumerate(keys) if key not in cache]
    if todo:
        built = get_metric(metric, **options)
        images: dict[str, np.ndarray] = {}

        def image(p: str) -> np.ndarray:
            if p not in images:
                images[p] = _downsampled(read_image(p), k)
            return images[p]

        # One batched pairwise matrix per target (the target and its match images), row 0: the
        # metrics' batched paths agree with distance() (their contract) and were 2-7x faster here
        # for ms_ssim, fovvideovdp and lpips than one distance() call per pair (docs/matching.md).
        # A matrix computes all n(n-1)/2 pairs, so a target with many matches is split into batches.
        by_target: dict[str, list[int]] = {}
        for i in todo:
            by_target.setdefault(str(candidates["target_image"].iloc[i]), []).append(i)
        batches = [(t, rows[b : b + _BATCH]) for t, rows in by_target.items() for b in range(0, len(rows), _BATCH)]
        for target, rows in progress(batches, total=len(batches), desc=f"{metric} distances", enabled=show_progress):
            matches = [str(candidates["match_image"].iloc[i]) for i in rows]
            for m in matches:
                if image(m).shape != image(target).shape:
                    raise InputFileError(
                        f"match image {m} is {_size(image(m))} but its target {target} is "
                        f"{_size(image(target))}: a metric compares images of one size"
                    )
            matrix = built.pairwise(np.stack([image(target), *[image(m) for m in matches]]))
            for j, i in enumerate(rows, start=1):
                cache[keys[i]] = float(matrix[0, j])
        if cache_path is not None:
            atomic_write_json(cache_path, cache)
    out = candidates.assign(distance=[cache[key] for key in keys])
    return out, {"computed": len(todo), "cached": len(keys) - len(todo), "seconds": time.perf_counter() - t0}


def evaluate_matching_study(
    source: str | os.PathLike,
    *,
    metric: str,
    format: str = MATCHING_FORMATS[0],
    lpips_net: str | None = None,
    lpips_weights: str | os.PathLike | None = None,
    device: str | None = None,
    metric_weights: str | os.PathLike | None = None,
    downsample: int = DOWNSAMPLE,
    n_boot: int = N_BOOT,
    confidence: float = CONFIDENCE,
    seed: int = 0,
    out: str | os.PathLike | None = None,
    cache_dir: str | os.PathLike | None = None,
    show_progress: bool | None = None,
    matching_set: MatchingSet | None = None,
) -> dict[str, Any]:
    """Read a matching study, compute ``metric``'s distances and evaluate its matches against people.

    ``out``, when given, receives the per-cell table
    (:func:`translucency.analysis.matching.matching_cells`) as CSV, atomically, only once
    everything was computed. ``matching_set`` skips reading (for callers that evaluate several
    metrics on one set).

    Returns
    -------
    dict
        :meth:`MatchingResult.to_dict` plus ``metric``, ``options``, ``format``, ``source``,
        ``downsample``, ``distances`` (computed / cached counts), ``seconds`` (distances' wall time),
        ``out``; and ``_result`` (the :class:`MatchingResult`, not printed).

    Raises
    ------
    StudyError, MetricError, InputFileError, AnalysisError
    """
    options = metric_options(
        metric, lpips_net=lpips_net, lpips_weights=lpips_weights, device=device, metric_weights=metric_weights
    )
    mset = matching_set if matching_set is not None else read_matching(source, format)
    scored, timing = candidate_distances(
        mset.candidates,
        metric,
        options=options,
        downsample=downsample,
        cache_dir=cache_dir,
        show_progress=show_progress,
    )
    result = evaluate_matching(
        mset.trials,
        scored,
        keys=mset.keys,
        participant="participant_id",
        estimate="estimate",
        truth="truth",
        level="level",
        distance="distance",
        n_boot=n_boot,
        confidence=confidence,
        seed=seed,
    )
    written = atomic_write_csv(out, result.table) if out is not None else None
    summary = {
        "metric": metric,
        "options": {k: str(v) for k, v in options.items()},
        "format": mset.format,
        "source": str(mset.source),
        "data": mset.description,
        **result.to_dict(),
        "downsample": int(downsample),
        "distances": {"computed": timing["computed"], "cached": timing["cached"]},
        "seconds": round(timing["seconds"], 3),
        "out": str(written) if written else None,
    }
    summary["_result"] = result
    return summary
