"""A metric's manifold against the human space (``translucency manifold compare-human``).

The human space is the ordinal embedding of ``translucency study embed`` (``coords.csv``:
``material_id,x1..xK``). On the materials both hold:

- **Procrustes distance** (:func:`translucency.analysis.procrustes.procrustes_distance`) between
  the manifold's 2-D coordinates and the human coordinates, after the similarity transform that
  brings them closest; a K-D human space (K > 2) is compared with the manifold padded with zero
  columns (the plane inside K-D space), so the distance also counts what the plane cannot hold;
- **Mantel r** (:func:`translucency.analysis.mantel.mantel_test`, Pearson, seeded permutations)
  between the manifold's ``distances.csv`` (the metric's distances, as ``manifold compare`` uses)
  and the human space's Euclidean distances;
- a figure of both configurations, aligned, with a segment per material from its manifold position
  to its human one: the longest segments are where the metric disagrees with people most.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._output import save_figure
from ..analysis.mantel import mantel_test
from ..analysis.procrustes import ProcrustesResult, procrustes_alignment
from ..errors import InputFileError, ManifoldError
from .defaults import MANTEL_PERMUTATIONS
from .io import read_coords, read_manifold_distances

__all__ = ["aligned_pair", "compare_with_human", "human_comparison_figure", "human_distances", "read_human_coords"]


def read_human_coords(path: str | os.PathLike) -> pd.DataFrame:
    """A human-space ``coords.csv`` (``material_id,x1..xK``) indexed by material id.

    Raises
    ------
    InputFileError
        Missing or unreadable file, no ``material_id`` or ``x1`` column, a repeated id or a
        non-finite coordinate (row named).
    """
    p = Path(path)
    if not p.is_file():
        raise InputFileError(f"{p} not found: give the coords.csv that 'translucency study embed' wrote")
    try:
        frame = pd.read_csv(p, dtype={"material_id": str})
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise InputFileError(f"{p} cannot be read as CSV: {exc}") from None
    axes = [c for c in frame.columns if str(c).startswith("x") and str(c)[1:].isdigit()]
    if "material_id" not in frame.columns or "x1" not in axes:
        raise InputFileError(f"{p} needs columns material_id,x1..xK (the coords.csv of 'translucency study embed')")
    values = frame[axes].apply(pd.to_numeric, errors="coerce").to_numpy(np.float64)
    bad = ~np.isfinite(values).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputFileError(f"{p} row {i + 1}: material {frame['material_id'].iloc[i]!r} has a non-finite coordinate")
    repeated = frame["material_id"].duplicated()
    if repeated.any():
        i = int(np.flatnonzero(repeated.to_numpy())[0])
        raise InputFileError(f"{p} row {i + 1}: material {frame['material_id'].iloc[i]!r} appears twice")
    return pd.DataFrame(values, index=pd.Index(frame["material_id"].astype(str), name="material_id"), columns=axes)


def human_distances(coords: pd.DataFrame) -> pd.DataFrame:
    """Euclidean distances between the human space's materials, as a labelled square matrix."""
    from scipy.spatial.distance import pdist, squareform

    return pd.DataFrame(squareform(pdist(coords.to_numpy(np.float64))), index=coords.index, columns=coords.index)


def _padded(frame: pd.DataFrame, dims: int) -> pd.DataFrame:
    extra = {f"_pad{d}": 0.0 for d in range(frame.shape[1], dims)}
    return frame.assign(**extra) if extra else frame


def aligned_pair(manifold: pd.DataFrame, human: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame, ProcrustesResult]:
    """Both configurations on their shared materials, standardised and the human one rotated, scaled
    and shifted onto the manifold (:func:`~translucency.analysis.procrustes.procrustes_alignment`),
    with as many columns as the larger (the smaller padded with zeros), and the Procrustes distance."""
    shared = [m for m in manifold.index if m in set(human.index)]
    dims = max(manifold.shape[1], human.shape[1])
    return procrustes_alignment(
        _padded(manifold.loc[shared], dims).set_axis(range(dims), axis=1),
        _padded(human.loc[shared], dims).set_axis(range(dims), axis=1),
    )


def human_comparison_figure(
    manifold_aligned: pd.DataFrame, human_aligned: pd.DataFrame, path: str | os.PathLike, *, title: str
) -> Path:
    """Both aligned configurations (first two axes) and each material's displacement."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = manifold_aligned.to_numpy()[:, :2]
    h = human_aligned.to_numpy()[:, :2]
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    for (x0, y0), (x1, y1) in zip(m, h):
        ax.plot([x0, x1], [y0, y1], color="0.6", lw=0.8, zorder=1)
    ax.scatter(m[:, 0], m[:, 1], s=22, color="tab:blue", label="metric manifold", zorder=2)
    ax.scatter(h[:, 0], h[:, 1], s=22, color="tab:orange", marker="s", label="human space (aligned)", zorder=3)
    if len(m) <= 30:
        for name, (x, y) in zip(manifold_aligned.index, m):
            ax.annotate(str(name), (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("aligned axis 1 (both standardised: unit Frobenius norm)")
    ax.set_ylabel("aligned axis 2")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def compare_with_human(
    manifold_dir: str | os.PathLike,
    human: str | os.PathLike,
    *,
    permutations: int = MANTEL_PERMUTATIONS,
    seed: int = 0,
    figure: str | os.PathLike | None = None,
    top: int = 5,
) -> dict[str, Any]:
    """Procrustes distance and Mantel r between a manifold folder and a human-space ``coords.csv``.

    Parameters
    ----------
    manifold_dir : path
        A manifold folder (``coords.csv``, ``distances.csv``).
    human : path
        The human space's ``coords.csv`` (``translucency study embed``).
    permutations, seed
        Of the Mantel test.
    figure : path, optional
        PNG to write (default: ``compare_human_<manifold folder name>.png`` beside ``human``).
    top : int, default=5
        How many of the largest displacements to list.

    Returns
    -------
    dict
        ``procrustes`` (normalised distance, in [0, 1]), ``mantel_r``, ``mantel_p``, ``permutations``,
        ``n`` (shared materials), ``human_dims``, ``manifold_only`` / ``human_only`` (counts),
        ``largest_displacements`` ([{material_id, displacement}], in aligned units) and ``figure``.

    Raises
    ------
    ManifoldError
        Fewer than 3 shared materials.
    """
    coords = read_coords(manifold_dir)
    people = read_human_coords(human)
    shared = [m for m in coords.index if m in set(people.index)]
    if len(shared) < 3:
        raise ManifoldError(
            f"{manifold_dir} and {human} share {len(shared)} material id(s); a comparison needs at "
            "least 3 (is the human space of the same materials?)"
        )
    manifold_aligned, human_aligned, distance = aligned_pair(coords.loc[shared], people.loc[shared])
    mantel = mantel_test(
        read_manifold_distances(manifold_dir), human_distances(people.loc[shared]), permutations=permutations, seed=seed
    )
    displacement = pd.Series(
        np.linalg.norm(manifold_aligned.to_numpy() - human_aligned.to_numpy(), axis=1), index=shared
    ).sort_values(ascending=False)
    target = (
        Path(figure)
        if figure is not None
        else Path(human).parent / f"compare_human_{Path(manifold_dir).resolve().name}.png"
    )
    human_comparison_figure(
        manifold_aligned,
        human_aligned,
        target,
        title=f"manifold vs human space: Procrustes {distance.distance:.3f}, Mantel r {mantel.r:.3f} "
        f"({len(shared)} materials)",
    )
    return {
        "procrustes": distance.distance,
        "mantel_r": mantel.r,
        "mantel_p": mantel.p,
        "permutations": mantel.permutations,
        "n": len(shared),
        "human_dims": int(people.shape[1]),
        "manifold_only": int(len(coords) - len(shared)),
        "human_only": int(len(people) - len(shared)),
        "largest_displacements": [
            {"material_id": str(k), "displacement": float(v)} for k, v in displacement.head(top).items()
        ],
        "figure": str(target),
    }
