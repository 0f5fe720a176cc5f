"""Figures of the manifold (paper, Section 4): Figure 2, Figure 3, Figure 4, stability, Table 2.

Each function draws one figure from in-memory objects (a :class:`~translucency.manifold.model.ManifoldModel`,
a ``grid.csv`` frame, a stability result) and saves a PNG atomically; nothing is computed here
beyond what the figure shows.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import ManifoldError
from .report import save_figure

__all__ = [
    "figure_manifold_images",
    "figure_grid_error",
    "figure_reduced_parameters",
    "figure_stability",
    "generality_matrix",
]


def _hull_outline(ax: Any, model: Any, **kwargs: Any) -> None:
    poly = np.vstack([model.hull_vertices, model.hull_vertices[:1]])
    ax.plot(poly[:, 0], poly[:, 1], color=kwargs.pop("color", "#8b0000"), lw=kwargs.pop("lw", 1.5), **kwargs)


def _exposure(stack: np.ndarray) -> float:
    """One exposure for a whole figure: the 99th percentile of the samples maps to white."""
    p = float(np.percentile(stack, 99.0))
    return float(-np.log2(p)) if p > 0 else 0.0


def figure_manifold_images(model: Any, path: str | os.PathLike, *, grid_size: int = 8, lightings: list[str] | None = None) -> Path:
    """Figure 2: Eq. 3 images placed at the points of a grid inside the hull, the hull outline, one panel per lighting.

    Parameters
    ----------
    model : ManifoldModel
    path : path
        The PNG to write.
    grid_size : int, default=8
        Cells per axis; one thumbnail per cell centre inside the hull.
    lightings : list of str, optional
        Default: all of the model's.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..images import preview_8bit
    from ..manifold.grid import grid_points

    lightings = lightings or list(model.lightings)
    pts = grid_points(model, grid_size)
    x0, y0, x1, y1 = model.bounds
    cw, ch = (x1 - x0) / grid_size, (y1 - y0) / grid_size
    fig, axes = plt.subplots(1, len(lightings), figsize=(4.2 * len(lightings), 4.2), squeeze=False)
    for ax, light in zip(axes[0], lightings):
        exposure = _exposure(model.images(light))
        for p in pts:
            img = preview_8bit(model.image_at(p, light), exposure=exposure)
            ax.imshow(img, extent=(p[0] - cw / 2, p[0] + cw / 2, p[1] - ch / 2, p[1] + ch / 2), interpolation="bilinear")
        _hull_outline(ax, model)
        ax.scatter(model.coords[:, 0], model.coords[:, 1], s=6, c="#ffcc00", edgecolors="k", linewidths=0.3, zorder=3)
        ax.set_xlim(x0 - cw, x1 + cw)
        ax.set_ylim(y0 - ch, y1 + ch)
        ax.set_aspect("auto")
        ax.set_title(f"{light} lighting")
        ax.set_xticks([])
        ax.set_yticks([])
    return save_figure(fig, path, dpi=110, tight=True)


def _grid_rows(grid: pd.DataFrame, method: str) -> pd.DataFrame:
    return grid[grid["method"].astype(str) == method]


def figure_grid_error(model: Any, grid: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Figure 3: cubic root error between the Eq. 3 image and the render of the point's parameters,
    parameter interpolation (left) beside inverse rendering (right), on one colour scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = [m for m in ("interp", "invert") if not _grid_rows(grid, m).empty]
    if not methods:
        raise ManifoldError("grid.csv has no rows to draw: run translucency manifold grid first")
    vmax = float(grid["image_error"].max())
    vmin = float(grid["image_error"].min())
    titles = {"interp": "parameter interpolation (Eq. 5)", "invert": "inverse rendering (Eq. 4)"}
    fig, axes = plt.subplots(1, len(methods), figsize=(4.6 * len(methods), 4.0), squeeze=False)
    sc = None
    for ax, m in zip(axes[0], methods):
        rows = _grid_rows(grid, m)
        sc = ax.scatter(rows["x"], rows["y"], c=rows["image_error"], cmap="viridis", vmin=vmin, vmax=vmax, s=90, marker="s")
        _hull_outline(ax, model)
        ax.set_title(f"{titles[m]}\nmean error {rows['image_error'].mean():.3g}")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(sc, ax=list(axes[0]), label="cubic root error (mean over lightings)")
    return save_figure(fig, path, dpi=110, tight=True)


def figure_reduced_parameters(model: Any, grid: pd.DataFrame, path: str | os.PathLike, *, method: str | None = None) -> Path:
    """Figure 4: reduced extinction sigma_t* (log scale) and reduced albedo alpha* over the manifold.

    ``method`` picks the grid rows (default: ``invert`` when present, else ``interp``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    from ..stimuli.materials import Material

    if method is None:
        method = "invert" if not _grid_rows(grid, "invert").empty else "interp"
    rows = _grid_rows(grid, method)
    if rows.empty:
        raise ManifoldError(f"grid.csv has no {method} rows")
    mats = [Material(r.roughness, r.sigma_t, r.albedo, r.g) for r in rows.itertuples()]
    st = np.array([m.sigma_t_reduced for m in mats])
    ab = np.array([m.albedo_reduced for m in mats])
    fig, axes = plt.subplots(1, 2, figsize=(9.4, 4.0))
    lo = max(float(st[st > 0].min()) if (st > 0).any() else 1e-3, 1e-4)
    a = axes[0].scatter(rows["x"], rows["y"], c=np.maximum(st, lo), norm=LogNorm(vmin=lo, vmax=max(float(st.max()), lo * 10)),
                        cmap="magma", s=90, marker="s")
    fig.colorbar(a, ax=axes[0], label="reduced extinction sigma_t* (log)")
    b = axes[1].scatter(rows["x"], rows["y"], c=ab, vmin=0.0, vmax=1.0, cmap="cividis", s=90, marker="s")
    fig.colorbar(b, ax=axes[1], label="reduced albedo alpha*")
    source = {"invert": "inverse rendering", "interp": "parameter interpolation"}[method]
    for ax, title in zip(axes, ("sigma_t*", "alpha*")):
        _hull_outline(ax, model)
        ax.set_title(f"{title} ({source})")
        ax.set_xticks([])
        ax.set_yticks([])
    return save_figure(fig, path, dpi=110, tight=True)


def figure_stability(model: Any, per_material: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Stability: the manifold's samples coloured by the Procrustes distance of the leave-one-out
    manifold without them (left), and the distribution of those distances (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = per_material.set_index("material_id")["procrustes"].reindex(model.material_ids)
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 3.8), gridspec_kw={"wspace": 0.45})
    sc = axes[0].scatter(model.coords[:, 0], model.coords[:, 1], c=d.to_numpy(), cmap="plasma", s=40, edgecolors="k", linewidths=0.3)
    _hull_outline(axes[0], model)
    fig.colorbar(sc, ax=axes[0], label="Procrustes distance (left out)")
    axes[0].set_xticks([])
    axes[0].set_yticks([])
    vals = d.dropna().to_numpy()
    axes[1].hist(vals, bins=min(20, max(5, len(vals) // 3)), color="#4c72b0")
    axes[1].axvline(vals.mean(), color="k", ls="--", label=f"mean {vals.mean():.3g}")
    axes[1].axvline(0.017, color="#8b0000", ls=":", label="paper (Lucy, M=100): 0.017")
    axes[1].set_xlabel("normalised Procrustes distance")
    axes[1].set_ylabel("leave-one-out manifolds")
    axes[1].legend(fontsize=8)
    return save_figure(fig, path, dpi=110, tight=True)


def generality_matrix(table: pd.DataFrame) -> pd.DataFrame:
    """Table 2 laid out as the paper does: one row (the reference), one column per other geometry.

    Parameters
    ----------
    table : DataFrame
        From :func:`translucency.manifold.checks.generality_table` (``reference, geometry, mantel_r, p, n``).

    Returns
    -------
    DataFrame
        Columns ``reference`` then one per geometry, values ``mantel_r``.
    """
    wide = table.pivot(index="reference", columns="geometry", values="mantel_r").reset_index()
    wide.columns.name = None
    return wide
