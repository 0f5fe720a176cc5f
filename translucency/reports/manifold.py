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
from ..images import preview_8bit
from ..manifold.grid import grid_points
from ..stimuli.materials import Material
from .paper_values import PAPER_D_P
from .report import save_figure

__all__ = [
    "figure_manifold_images",
    "figure_grid_error",
    "grid_error_figure",
    "figure_reduced_parameters",
    "reduced_parameters_figure",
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


def figure_manifold_images(
    model: Any, path: str | os.PathLike, *, grid_size: int = 8, lightings: list[str] | None = None
) -> Path:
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

    lightings = lightings or list(model.lightings)
    pts = grid_points(model, grid_size)
    x0, y0, x1, y1 = model.bounds
    cw, ch = (x1 - x0) / grid_size, (y1 - y0) / grid_size
    fig, axes = plt.subplots(1, len(lightings), figsize=(4.2 * len(lightings), 4.2), squeeze=False)
    for ax, light in zip(axes[0], lightings):
        exposure = _exposure(model.images(light))
        for p in pts:
            img = preview_8bit(model.image_at(p, light), exposure=exposure)
            ax.imshow(
                img, extent=(p[0] - cw / 2, p[0] + cw / 2, p[1] - ch / 2, p[1] + ch / 2), interpolation="bilinear"
            )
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


def _inverse_errors(rows: pd.DataFrame) -> tuple[pd.Series, str]:
    """The optimiser's own fresh-seed errors of ``invert`` rows, and a note when only an older
    grid.csv's ``image_error`` (of whatever was returned) is there."""
    if "optimizer_error" in rows.columns and rows["optimizer_error"].notna().all():
        return rows["optimizer_error"].astype(float), ""
    return rows["image_error"].astype(float), " (older grid.csv: returned parameters' error)"


def figure_grid_error(model: Any, grid: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Figure 3: cubic root error between the Eq. 3 image and the render of the point's parameters,
    parameter interpolation (left) beside inverse rendering (right), on one colour scale.

    The right panel is the optimiser's own result (``optimizer_error``: a fresh render with a seed
    the fit never used), not whatever ``keep_start`` returned, and its title says at how many
    points it is below the Eq. 5 error of the same point (``eq5_error``, same evaluation seed).
    The figure is :func:`grid_error_figure`'s, saved to the PNG ``path``.
    """
    return save_figure(grid_error_figure(model, grid), path, dpi=110, tight=True)


def grid_error_figure(model: Any, grid: pd.DataFrame) -> Any:
    """The matplotlib figure :func:`figure_grid_error` saves, drawn and left open (the caller
    saves or closes it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = [m for m in ("interp", "invert") if not _grid_rows(grid, m).empty]
    if not methods:
        raise ManifoldError("grid.csv has no rows to draw: run translucency manifold grid first")
    values = {}
    notes = {"interp": ""}
    for m in methods:
        rows = _grid_rows(grid, m)
        if m == "invert":
            values[m], notes[m] = _inverse_errors(rows)
        else:
            values[m] = rows["image_error"].astype(float)
    vmax = max(float(v.max()) for v in values.values())
    vmin = min(float(v.min()) for v in values.values())
    fig, axes = plt.subplots(1, len(methods), figsize=(4.8 * len(methods), 4.3), squeeze=False)
    sc = None
    for ax, m in zip(axes[0], methods):
        rows = _grid_rows(grid, m)
        sc = ax.scatter(rows["x"], rows["y"], c=values[m], cmap="viridis", vmin=vmin, vmax=vmax, s=90, marker="s")
        _hull_outline(ax, model)
        if m == "interp":
            title = f"parameter interpolation (Eq. 5)\nmean error {values[m].mean():.3g}"
        else:
            title = f"inverse rendering (Eq. 4), optimiser's own result{notes[m]}\nmean error {values[m].mean():.3g}"
            if "eq5_error" in rows.columns and rows["eq5_error"].notna().all() and not notes[m]:
                beat = int((values[m] < rows["eq5_error"].astype(float)).sum())
                title += f"; below Eq. 5 at {beat} of {len(rows)} points"
        ax.set_title(title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(sc, ax=list(axes[0]), label="cubic root error (mean over lightings)")
    return fig


def figure_reduced_parameters(
    model: Any, grid: pd.DataFrame, path: str | os.PathLike, *, method: str | None = None
) -> Path:
    """Figure 4: reduced extinction sigma_t* (log scale) and reduced albedo alpha* over the manifold.

    ``method`` picks the grid rows (default: ``invert`` when present, else ``interp``). On the
    ``invert`` rows, points whose parameters did not come from the optimiser (``returned`` is
    ``eq5`` or ``sample``, with ``keep_start``) are crossed out and counted in the title. The
    figure is :func:`reduced_parameters_figure`'s, saved to the PNG ``path``.
    """
    return save_figure(reduced_parameters_figure(model, grid, method=method), path, dpi=110, tight=True)


def reduced_parameters_figure(model: Any, grid: pd.DataFrame, *, method: str | None = None) -> Any:
    """The matplotlib figure :func:`figure_reduced_parameters` saves, drawn and left open (the
    caller saves or closes it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    if method is None:
        method = "invert" if not _grid_rows(grid, "invert").empty else "interp"
    rows = _grid_rows(grid, method)
    if rows.empty:
        raise ManifoldError(f"grid.csv has no {method} rows")
    mats = [Material.from_mapping(r, where=f"grid.csv row {i}") for i, r in enumerate(rows.to_dict("records"), start=1)]
    st = np.array([m.sigma_t_reduced for m in mats])
    ab = np.array([m.albedo_reduced for m in mats])
    fig, axes = plt.subplots(1, 2, figsize=(9.4, 4.2))
    lo = max(float(st[st > 0].min()) if (st > 0).any() else 1e-3, 1e-4)
    a = axes[0].scatter(
        rows["x"],
        rows["y"],
        c=np.maximum(st, lo),
        norm=LogNorm(vmin=lo, vmax=max(float(st.max()), lo * 10)),
        cmap="magma",
        s=90,
        marker="s",
    )
    fig.colorbar(a, ax=axes[0], label="reduced extinction sigma_t* (log)")
    b = axes[1].scatter(rows["x"], rows["y"], c=ab, vmin=0.0, vmax=1.0, cmap="cividis", s=90, marker="s")
    fig.colorbar(b, ax=axes[1], label="reduced albedo alpha*")
    source = {"invert": "inverse rendering", "interp": "parameter interpolation"}[method]
    not_optimizer = np.zeros(len(rows), dtype=bool)
    if method == "invert":
        if "returned" in rows.columns:
            not_optimizer = rows["returned"].astype(str).to_numpy() != "optimizer"
            source += f"; {int(not_optimizer.sum())} of {len(rows)} not from the optimiser (x)"
        else:
            source += "; older grid.csv: source of each point unknown"
    for ax, title in zip(axes, ("sigma_t*", "alpha*")):
        _hull_outline(ax, model)
        if not_optimizer.any():
            ax.scatter(
                rows["x"][not_optimizer],
                rows["y"][not_optimizer],
                marker="x",
                c="#d62728",
                s=60,
                linewidths=1.5,
                label="Eq. 5 / sample kept",
            )
            ax.legend(fontsize=7, loc="lower right")
        ax.set_title(f"{title} ({source})", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    return fig


def figure_stability(model: Any, per_material: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Stability: the manifold's samples coloured by the Procrustes distance of the leave-one-out
    manifold without them (left), and the distribution of those distances (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = per_material.set_index("material_id")["procrustes"].reindex(model.material_ids)
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 3.8), gridspec_kw={"wspace": 0.45})
    sc = axes[0].scatter(
        model.coords[:, 0], model.coords[:, 1], c=d.to_numpy(), cmap="plasma", s=40, edgecolors="k", linewidths=0.3
    )
    _hull_outline(axes[0], model)
    fig.colorbar(sc, ax=axes[0], label="Procrustes distance (left out)")
    axes[0].set_xticks([])
    axes[0].set_yticks([])
    vals = d.dropna().to_numpy()
    axes[1].hist(vals, bins=min(20, max(5, len(vals) // 3)), color="#4c72b0")
    axes[1].axvline(vals.mean(), color="k", ls="--", label=f"mean {vals.mean():.3g}")
    axes[1].axvline(PAPER_D_P, color="#8b0000", ls=":", label=f"paper (Lucy, M=100): {PAPER_D_P}")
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
