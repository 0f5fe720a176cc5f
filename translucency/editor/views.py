"""What the editor shows: manifold images (navigation field, inset), HTML pages and files.

No routes here: :mod:`.routes_common`, :mod:`.routes_editor` and :mod:`.routes_study` call these.

* the navigation field (:func:`field_png`): a mosaic of Eq. 3 thumbnails
  (:meth:`ManifoldModel.image_at`) at the cell centres of the current view, covering the hull to
  its edges (pixels outside it transparent);
* the inset: one Eq. 3 image at the selected point;
* :class:`ManifoldImages` caches both (and the samples' thumbnails the field blends);
* :func:`page` serves a page of ``static/`` with its context, :func:`static_file` a file of it.
"""

from __future__ import annotations

import io
import json
import threading
import time
from collections import OrderedDict
from html import escape
from pathlib import Path
from typing import Any, Protocol, Sequence, runtime_checkable
from urllib.parse import quote

import numpy as np
import pandas as pd
from fastapi.responses import HTMLResponse, JSONResponse, Response

from ..images import preview_8bit
from ..studies.editing.service import StudyManifold
from .preview import encode_png

__all__ = [
    "ManifoldView",
    "ManifoldImages",
    "STATIC_DIR",
    "field_png",
    "sample_thumbnails",
    "page",
    "static_file",
    "admin_page",
    "attachment",
]

STATIC_DIR = Path(__file__).resolve().parent / "static"
_MEDIA = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".png": "image/png",
    ".svg": "image/svg+xml",
    ".ico": "image/x-icon",
    ".json": "application/json",
}


@runtime_checkable
class ManifoldView(StudyManifold, Protocol):
    """What the editor needs of a manifold (:class:`translucency.manifold.ManifoldModel` has it):
    the study's needs (``coords``, ``contains``, ``clamp``, ``parameters_at``) and the images."""

    hull_vertices: np.ndarray
    lightings: Sequence[str]

    def contains_many(self, xy: np.ndarray) -> np.ndarray: ...

    def weights(self, xy: Sequence[float]) -> tuple[np.ndarray, np.ndarray]: ...

    def images(self, lighting: str) -> np.ndarray: ...

    def image_at(self, xy: Sequence[float], lighting: str) -> np.ndarray: ...


# ------------------------------------------------------------------------------------------------
# Manifold images
# ------------------------------------------------------------------------------------------------
def _resize(image: np.ndarray, px: int) -> np.ndarray:
    """Box-filtered down/up-scale of a linear image to px x px (PIL on float32 per channel)."""
    from PIL import Image

    h, w = image.shape[:2]
    if h == px and w == px:
        return image
    chans = [
        np.asarray(Image.fromarray(np.ascontiguousarray(image[..., c])).resize((px, px), Image.BOX)) for c in range(3)
    ]
    return np.stack(chans, axis=-1)


def _png_rgba(rgba: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgba, mode="RGBA").save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


def sample_thumbnails(model: ManifoldView, lighting: str, px: int) -> np.ndarray:
    """The M sample images under ``lighting`` box-filtered to px x px (M x px x px x 3, linear)."""
    stack = model.images(lighting)
    return np.stack([_resize(image, px) for image in stack])


def field_png(
    model: ManifoldView,
    lighting: str,
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    cols: int,
    rows: int,
    px: int,
    thumbnails: np.ndarray | None = None,
) -> bytes:
    """The navigation field: ``rows x cols`` Eq. 3 thumbnails of ``px`` pixels over the view
    ``[x0, x1] x [y0, y1]`` (row 0 at the top, i.e. at ``y1``), masked to the hull pixel by pixel.

    Every cell that overlaps the hull is drawn, so the cells cover the hull up to its edges: a
    cell whose centre is inside shows the thumbnail at its centre, one cut by the hull edge the
    thumbnail at the hull point nearest its centre (``model.clamp``). Pixels outside the hull are
    transparent.

    Eq. 3 is linear in the images and a box filter is linear too, so the thumbnail of the blend is
    the blend of the samples' thumbnails with the model's weights (``model.weights``): blending
    ``thumbnails`` (from :func:`sample_thumbnails`) costs (px / H)^2 of blending full images.
    """
    if thumbnails is None:
        thumbnails = sample_thumbnails(model, lighting, px)
    xs = x0 + (np.arange(cols) + 0.5) * (x1 - x0) / cols
    ys = y1 - (np.arange(rows) + 0.5) * (y1 - y0) / rows
    centres = np.array([(x, y) for y in ys for x in xs])
    # pixel centres of the whole image, tested against the hull at once
    pxs = x0 + (np.arange(cols * px) + 0.5) * (x1 - x0) / (cols * px)
    pys = y1 - (np.arange(rows * px) + 0.5) * (y1 - y0) / (rows * px)
    grid = np.stack(np.meshgrid(pxs, pys), axis=-1).reshape(-1, 2)
    inside_px = model.contains_many(grid).reshape(rows * px, cols * px)
    covered = inside_px.reshape(rows, px, cols, px).any(axis=(1, 3)).ravel()
    linear = np.zeros((rows * px, cols * px, 3), dtype=np.float32)
    for k in np.flatnonzero(covered):
        idx, w = model.weights(model.clamp(centres[k]))
        keep = w > 0
        r, q = divmod(int(k), cols)
        linear[r * px : (r + 1) * px, q * px : (q + 1) * px] = np.tensordot(
            w[keep].astype(np.float32), thumbnails[idx[keep]], axes=1
        )
    alpha = np.where(inside_px, 255, 0).astype(np.uint8)
    out = np.dstack([preview_8bit(linear), alpha])
    return _png_rgba(np.ascontiguousarray(out))


class _LRU:
    """A thread-safe least-recently-used cache of ``size`` entries."""

    def __init__(self, size: int) -> None:
        self.size, self.data, self.lock = size, OrderedDict(), threading.Lock()

    def get(self, key: Any) -> Any:
        with self.lock:
            if key in self.data:
                self.data.move_to_end(key)
                return self.data[key]
        return None

    def put(self, key: Any, value: Any) -> None:
        with self.lock:
            self.data[key] = value
            self.data.move_to_end(key)
            while len(self.data) > self.size:
                self.data.popitem(last=False)


class ManifoldImages:
    """The navigation field and inset PNGs of one manifold, each cached (LRU) by its arguments;
    the field blends the samples' thumbnails, made once per (lighting, cell size)."""

    def __init__(self, model: ManifoldView) -> None:
        self.model = model
        self._fields, self._thumbnails, self._insets = _LRU(256), _LRU(12), _LRU(256)

    def field(self, lighting: str, x0: float, y0: float, x1: float, y1: float, cols: int, rows: int, px: int) -> bytes:
        """:func:`field_png` of the view."""
        key = (lighting, x0, y0, x1, y1, cols, rows, px)
        data = self._fields.get(key)
        if data is None:
            thumbs = self._thumbnails.get((lighting, px))
            if thumbs is None:
                thumbs = sample_thumbnails(self.model, lighting, px)
                self._thumbnails.put((lighting, px), thumbs)
            data = field_png(self.model, lighting, x0, y0, x1, y1, cols, rows, px, thumbs)
            self._fields.put(key, data)
        return data

    def inset(self, xy: np.ndarray, lighting: str, size: int) -> bytes:
        """The Eq. 3 image at ``xy``, ``size`` pixels a side."""
        key = (lighting, float(xy[0]), float(xy[1]), size)
        data = self._insets.get(key)
        if data is None:
            data = encode_png(_resize(self.model.image_at(xy, lighting), size))
            self._insets.put(key, data)
        return data


# ------------------------------------------------------------------------------------------------
# Pages and files
# ------------------------------------------------------------------------------------------------
def page(name: str, **context: Any) -> HTMLResponse:
    """The page ``static/<name>`` with ``context`` in place of its ``__CONTEXT__`` (JSON)."""
    html = (STATIC_DIR / name).read_text()
    html = html.replace("__CONTEXT__", json.dumps(context).replace("<", "\\u003c"))
    return HTMLResponse(html, headers={"Cache-Control": "no-store"})


def static_file(name: str, *, folder: Path = STATIC_DIR) -> Response:
    """``<folder>/<name>`` (default: the editor's ``static/``), or a 404 for a name outside the
    folder (``..``, a symlink escape) or one the file system cannot take (a NUL byte, too long)."""
    missing = JSONResponse({"detail": f"no static file {name[:80]!r}"}, status_code=404)
    try:
        root = Path(folder).resolve()  # a symlink escape is a resolved path outside the resolved folder
        path = (root / name).resolve()
        if not path.is_relative_to(root) or not path.is_file():
            return missing
    except (ValueError, OSError):
        return missing
    return Response(
        path.read_bytes(),
        media_type=_MEDIA.get(path.suffix, "application/octet-stream"),
        headers={"Cache-Control": "no-cache"},
    )


def attachment(name: str) -> dict[str, str]:
    """The headers of a download named ``name``."""
    return {"Content-Disposition": f'attachment; filename="{name}"'}


def admin_page(study_name: str, task: str, progress: pd.DataFrame, token: str) -> HTMLResponse:
    """The study's admin page: the participants' progress (rows of
    :meth:`~translucency.studies.editing.service.EditingStudyService.progress`) and the export links."""
    rows = [
        f"<tr><td>{p['participant_id']}</td><td>{p['rated']} / {p['trials']}</td>"
        f"<td>{time.strftime('%Y-%m-%d %H:%M', time.localtime(p['created']))}</td></tr>"
        for p in progress.to_dict("records")
    ]
    tq = quote(token)
    html = (
        "<!doctype html><meta charset=utf-8><title>study admin</title>"
        "<link rel=stylesheet href=/static/style.css><body class=admin>"
        f"<h1>{escape(str(study_name))} ({task})</h1><p>{len(rows)} participant(s). "
        f"<a href='/admin/trials.csv?token={tq}'>trials.csv</a> · "
        f"<a href='/admin/trials.csv?token={tq}&error=1'>trials.csv with errors (renders)</a> · "
        f"<a href='/admin/events.csv?token={tq}'>events.csv</a></p>"
        "<table><tr><th>participant</th><th>trials rated</th><th>joined</th></tr>" + "".join(rows) + "</table>"
    )
    return HTMLResponse(html, headers={"Cache-Control": "no-store"})
