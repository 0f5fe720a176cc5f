"""``translucency manifold build``: stimulus set -> distances (mean over lightings) -> Isomap -> hull -> folder."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import pandas as pd

from .._io import hash_files
from ..errors import ManifoldError
from ..metrics.io import read_distances
from ..metrics.matrix import metric_options
from ..stimuli.distances import stimulus_set_distances
from ..stimuli.io import StimulusSet, read_stimulus_set
from .defaults import DEFAULT_BLEND, DISTANCE_METRIC, N_NEIGHBORS
from .embedding import IsomapManifold
from .interpolation import check_blend
from .io import write_manifold_folder

__all__ = ["build_manifold", "manifold_distances"]


def manifold_distances(
    stimuli_dir: str | os.PathLike, metric: str = DISTANCE_METRIC, *, debias: bool = False
) -> pd.DataFrame:
    """The material x material distance matrix of a stimulus set, averaged over its lightings
    (``debias=True``: render noise removed, cubic root only; see docs/noise.md)."""
    return stimulus_set_distances(read_stimulus_set(stimuli_dir), metric, debias=debias)


def _set_distances(
    stimulus_set: StimulusSet,
    distances: str | os.PathLike | pd.DataFrame | None,
    metric: str,
    debias: bool,
    metric_weights: str | os.PathLike | None,
) -> tuple[pd.DataFrame, str]:
    """The set's material x material matrix, in its materials' order, and where it came from:
    computed with ``metric`` (mean over the lightings), else the matrix or ``distances.csv`` given,
    which must hold every material of the set."""
    if distances is None:
        options = metric_options(metric, metric_weights=metric_weights)
        frame = stimulus_set_distances(stimulus_set, metric, debias=debias, **options)
        source = f"{metric}{' (debiased)' if debias else ''} over {', '.join(stimulus_set.lightings)}"
    elif isinstance(distances, pd.DataFrame):
        frame, source = distances, "given matrix"
    else:
        frame, source = read_distances(distances), str(Path(distances).resolve())
    frame = frame.copy()
    frame.index = [str(i) for i in frame.index]
    frame.columns = [str(c) for c in frame.columns]
    ids = stimulus_set.material_ids
    missing = [m for m in ids if m not in frame.index]
    if missing:
        raise ManifoldError(
            f"the distance matrix ({source}) lacks material(s) {', '.join(missing[:5])} of {stimulus_set.root}: "
            "compute it from the same stimulus set"
        )
    return frame.loc[ids, ids], source


def build_manifold(
    stimuli_dir: str | os.PathLike,
    out_dir: str | os.PathLike,
    *,
    metric: str = DISTANCE_METRIC,
    n_neighbors: int = N_NEIGHBORS,
    distances: str | os.PathLike | pd.DataFrame | None = None,
    debias: bool = False,
    blend: str = DEFAULT_BLEND,
    metric_weights: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Build a manifold folder from a stimulus set (the paper's Section 4.1).

    Parameters
    ----------
    stimuli_dir : path
        A stimulus set (``translucency render``); its images feed the interpolation later.
    out_dir : path
        The manifold folder to write (``coords.csv``, ``distances.csv``, ``hull.json``,
        ``provenance.json``).
    metric : str, default="cubic_root"
        Metric of the distance matrix (mean over the lightings).
    n_neighbors : int, default=5
        Isomap neighbours.
    distances : path or DataFrame, optional
        A precomputed ``distances.csv`` (or matrix) to use instead of computing one; its materials
        must be those of the stimulus set.
    debias : bool, default=False
        Remove render noise from the computed distances (``translucency distances --debias``:
        cubic root only, needs the stimulus set's ``noise_cubic_root`` column). Ignored when
        ``distances`` is given.
    blend : {"log", "linear"}, default="log"
        The Eq. 5 parameter blend navigation uses (stored in ``provenance.json``): ``linear`` is
        the paper's formula, ``log`` the toolkit's (sigma_t in log space).
    metric_weights : path, optional
        With ``metric="learned"``: the weights file of ``study learn-metric`` (``--metric-weights``).

    Returns
    -------
    dict
        ``out``, ``materials``, ``neighbors``, ``metric``, ``hull_vertices``, ``reconstruction_error``,
        ``seconds``.

    Raises
    ------
    ManifoldError
        Materials that do not match, or a neighbourhood graph in pieces.
    """
    check_blend(blend)
    t0 = time.perf_counter()
    stimulus_set = read_stimulus_set(stimuli_dir)
    frame, source = _set_distances(stimulus_set, distances, metric, debias, metric_weights)
    ids = stimulus_set.material_ids
    fitted = IsomapManifold(n_neighbors=n_neighbors).fit(frame)
    inputs = [stimulus_set.root / "materials.csv", stimulus_set.root / "stimuli.csv"]
    if distances is not None and not isinstance(distances, pd.DataFrame):
        inputs.append(Path(distances))
    elif metric_weights is not None:
        inputs.append(Path(metric_weights))  # the learned metric's weights made the distances
    out = write_manifold_folder(
        out_dir,
        coords=fitted.coords_,
        distances=fitted.distances_,
        hull_ids=[fitted.material_ids_[i] for i in fitted.hull_vertices_],
        stimuli_dir=stimulus_set.root,
        metric=metric,
        n_neighbors=n_neighbors,
        lightings=stimulus_set.lightings,
        config={
            "metric": metric,
            "n_neighbors": n_neighbors,
            "n_components": 2,
            "distances": source,
            "blend": blend,
            **({"metric_weights": str(metric_weights)} if metric_weights is not None else {}),
        },
        inputs_hash=hash_files(inputs),
        extra={"reconstruction_error": fitted.reconstruction_error_, "blend": blend},
    )
    return {
        "out": str(out),
        "materials": len(ids),
        "neighbors": int(n_neighbors),
        "metric": metric,
        "blend": blend,
        "lightings": stimulus_set.lightings,
        "hull_vertices": len(fitted.hull_vertices_),
        "reconstruction_error": fitted.reconstruction_error_,
        "seconds": round(time.perf_counter() - t0, 3),
    }
