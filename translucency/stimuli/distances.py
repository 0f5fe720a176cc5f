"""A stimulus set's material x material distance matrix, and the ``translucency distances`` run.

:func:`stimulus_set_distances` reads each lighting's images (and masks and noise estimates) of a
stimulus set and hands them to :func:`translucency.metrics.matrix.mean_distance_matrix`, which
averages one metric's matrices over the lightings (optionally debiased for render noise);
:func:`compute_distances` does that, writes ``distances.csv`` and its provenance, and returns the
figures the command prints.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pandas as pd

from .._io import ensure_writable_dir, hash_files, write_provenance
from ..errors import InputFileError, MetricError
from ..images import read_mask
from ..metrics.base import Metric, get
from ..metrics.io import write_distances
from ..metrics.matrix import View, check_debiasable, mean_distance_matrix, metric_options
from .io import StimulusSet, read_stimulus_set

__all__ = [
    "NOISE_COLUMN",
    "MASK_COLUMN",
    "DistancesRun",
    "stimulus_set_distances",
    "compute_distances",
    "provenance_path",
]

#: ``stimuli.csv`` column with each stimulus's noise variance in cube-root space (summed over pixels
#: and channels), written by ``translucency render`` (see :mod:`translucency.metrics.debias`).
NOISE_COLUMN = "noise_cubic_root"
#: ``stimuli.csv`` column with the relative path of each stimulus's object-mask PNG.
MASK_COLUMN = "mask"


def _as_stimulus_set(stimulus_set: StimulusSet | str | os.PathLike) -> StimulusSet:
    if isinstance(stimulus_set, StimulusSet):
        return stimulus_set
    return read_stimulus_set(stimulus_set)


def _read_mask(path: Path) -> np.ndarray:
    if not Path(path).is_file():
        raise InputFileError(f"object mask {path} not found (named in stimuli.csv column '{MASK_COLUMN}')")
    return read_mask(path)


def _lighting_rows(sset: StimulusSet, lighting: str) -> pd.DataFrame:
    rows = sset.rows(lighting)
    ids = rows["material_id"].astype(str)
    dup = ids[ids.duplicated()]
    if not dup.empty:
        raise MetricError(
            f"{sset.root / 'stimuli.csv'}: {int((ids == dup.iloc[0]).sum())} stimuli for material {dup.iloc[0]!r} under"
            f" lighting {lighting!r}; a distance matrix needs exactly one per material and lighting"
        )
    missing = [m for m in sset.material_ids if m not in set(ids)]
    if missing:
        raise MetricError(
            f"{sset.root / 'stimuli.csv'}: no stimulus for material(s) {', '.join(missing[:5])} under lighting"
            f" {lighting!r}; render them or name another --lighting"
        )
    return rows


def _views(
    sset: StimulusSet, rows_by_lighting: dict[str, pd.DataFrame], metric: Metric, debias: bool
) -> Iterator[View]:
    """Each lighting's images, masks and noise variances, read only when the matrix asks for them."""
    mask_cache: dict[str, np.ndarray] = {}  # a renderer writes one mask file for all stimuli: decode each file once
    for name, rows in rows_by_lighting.items():
        _, images = sset.load_images(name)
        masks = None
        if metric.uses_masks and MASK_COLUMN in rows.columns:
            masks = []
            for p in rows[MASK_COLUMN]:
                if pd.isna(p) or str(p) == "":
                    masks.append(None)
                    continue
                if str(p) not in mask_cache:
                    mask_cache[str(p)] = _read_mask(sset.root / str(p))
                masks.append(mask_cache[str(p)])
        noise = None
        if debias:
            noise = pd.to_numeric(rows[NOISE_COLUMN], errors="coerce").to_numpy(dtype=np.float64)
            if np.isnan(noise).any():
                bad = rows["stimulus_id"].iloc[int(np.flatnonzero(np.isnan(noise))[0])]
                raise MetricError(
                    f"{sset.root / 'stimuli.csv'}: stimulus {bad!r} has no '{NOISE_COLUMN}' value; re-render it or drop --debias"
                )
        yield images, masks, noise


def stimulus_set_distances(
    stimulus_set: StimulusSet | str | os.PathLike,
    metric_name: str,
    lighting: str | None = None,
    debias: bool = False,
    *,
    show_progress: bool | None = False,
    **options: Any,
) -> pd.DataFrame:
    """The material x material matrix of ``metric_name`` on a stimulus set, the mean over lightings.

    Parameters
    ----------
    stimulus_set : StimulusSet or path
        A stimulus set (:func:`translucency.stimuli.io.read_stimulus_set`) or its folder.
    metric_name : str
        A registry name (:func:`translucency.metrics.names`).
    lighting : str, optional
        Only this lighting; by default every lighting of the set, and the matrices are averaged.
    debias : bool, default=False
        Subtract each stimulus's render-noise variance (``stimuli.csv`` column ``noise_cubic_root``)
        from the squared distances, per lighting before averaging
        (:func:`translucency.metrics.debias.debias_distance_matrix`). Only for the metrics whose
        registry entry is ``debiasable`` (``cubic_root``).
    show_progress : bool or None, default=False
        A progress bar on stderr (None: when stderr is a terminal).
    **options
        Options of the metric (:func:`translucency.metrics.get`).

    Returns
    -------
    DataFrame
        N x N float64, index (named ``material_id``) and columns the material ids in ``materials.csv``
        order; symmetric with a zero diagonal.

    Raises
    ------
    MetricError
        Unknown metric, a lighting with missing or repeated stimuli, ``debias`` for a metric that
        cannot be debiased, or a set without noise estimates.
    InputFileError
        The folder, a table, an image or a mask is missing or unreadable.
    """
    sset = _as_stimulus_set(stimulus_set)
    if debias:
        check_debiasable(metric_name)
    if debias and NOISE_COLUMN not in sset.stimuli.columns:
        raise MetricError(
            f"{sset.root / 'stimuli.csv'} has no '{NOISE_COLUMN}' column, so it cannot be debiased; re-render the set"
            " with 'translucency render' (which records a noise estimate per stimulus) or drop --debias"
        )
    metric = get(metric_name, **options)
    lightings = [lighting] if lighting is not None else sset.lightings
    if not lightings:
        raise MetricError(f"{sset.root / 'stimuli.csv'} has no stimuli")
    rows_by_lighting = {
        name: _lighting_rows(sset, name) for name in lightings
    }  # fail on a bad lighting before any work
    return mean_distance_matrix(
        _views(sset, rows_by_lighting, metric, debias),
        sset.material_ids,
        metric,
        count=len(lightings),
        desc=f"{metric_name} per lighting",
        show_progress=show_progress,
    )


def provenance_path(out: str | os.PathLike) -> Path:
    """Where the provenance of a distance matrix file goes: ``<out>.provenance.json`` next to it.

    A folder may hold the matrices of several metrics (``distances/cubic_root.csv``,
    ``distances/lpips.csv``, ...), so each file gets its own record instead of one shared
    ``provenance.json`` that the next one would overwrite.
    """
    p = Path(out)
    return p.with_name(p.name + ".provenance.json")


@dataclass(frozen=True)
class DistancesRun:
    """What :func:`compute_distances` did.

    Attributes
    ----------
    metric : str
    materials : int
        Rows (and columns) of the matrix.
    lightings : list of str
        The lightings averaged.
    seconds : float
        Wall time of the distance computation (image loading included).
    out : Path
        The CSV written.
    provenance : Path
        Its provenance record.
    frame : DataFrame
        The matrix.
    """

    metric: str
    materials: int
    lightings: list[str]
    seconds: float
    out: Path
    provenance: Path
    frame: pd.DataFrame = field(repr=False)


def compute_distances(
    stimuli: str | os.PathLike,
    metric_name: str,
    out: str | os.PathLike,
    *,
    lighting: str | None = None,
    debias: bool = False,
    lpips_net: str | None = None,
    lpips_weights: str | os.PathLike | None = None,
    device: str | None = None,
    metric_weights: str | os.PathLike | None = None,
    show_progress: bool | None = None,
    **options: Any,
) -> DistancesRun:
    """Compute a stimulus set's distance matrix, write ``out`` (``distances.csv``) and ``<out>.provenance.json``.

    Nothing is written unless the whole matrix was computed; both files are written atomically.
    ``lpips_net``, ``lpips_weights``, ``device`` and ``metric_weights`` are the command line's options (see
    :func:`translucency.metrics.matrix.metric_options`); ``options`` go to the metric as they are.

    Returns
    -------
    DistancesRun

    Raises
    ------
    MetricError, InputFileError
        As :func:`stimulus_set_distances`; an unwritable output path.
    """
    options = {
        **metric_options(
            metric_name, lpips_net=lpips_net, lpips_weights=lpips_weights, device=device, metric_weights=metric_weights
        ),
        **options,
    }
    out_path = Path(out)
    if out_path.is_dir():
        raise InputFileError(f"--out {out_path} is a folder; give a file name such as {out_path / 'distances.csv'}")
    ensure_writable_dir(out_path.parent)
    sset = read_stimulus_set(stimuli)
    t0 = time.perf_counter()
    frame = stimulus_set_distances(sset, metric_name, lighting, debias, show_progress=show_progress, **options)
    seconds = time.perf_counter() - t0
    lightings = [lighting] if lighting is not None else sset.lightings
    write_distances(out_path, frame)
    rows = sset.stimuli[sset.stimuli["lighting"].astype(str).isin(lightings)]
    inputs = [sset.root / "materials.csv", sset.root / "stimuli.csv", *(sset.root / str(p) for p in rows["image"])]
    if metric_name == "learned" and options.get("weights") is not None:
        inputs.append(Path(options["weights"]))  # the learned weights are an input of the matrix
    prov_file = provenance_path(out_path)
    prov = write_provenance(
        prov_file.parent,
        filename=prov_file.name,
        config={
            "stimuli": str(sset.root),
            "metric": metric_name,
            "lighting": lighting,
            "lightings": lightings,
            "debias": debias,
            "options": {k: (str(v) if isinstance(v, Path) else v) for k, v in options.items()},
        },
        inputs_hash=hash_files(inputs),
        extra={"output": out_path.name, "seconds": round(seconds, 3)},
    )
    return DistancesRun(metric_name, len(frame), lightings, seconds, out_path, prov, frame)
