"""Reading and writing stimulus sets: ``materials.csv``, ``stimuli.csv`` and the images (see DESIGN.md)."""

from __future__ import annotations

import hashlib
import os
import time
from pathlib import Path
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from .._io import atomic_write_csv, atomic_write_json, check_inside, check_safe_id, read_csv_table, write_provenance
from ..errors import InputFileError, StimulusError
from ..images import read_image, write_exr, write_png
from .materials import PARAMETERS, RGB_COLUMNS, Material

__all__ = [
    "MATERIAL_COLUMNS",
    "STIMULUS_COLUMNS",
    "StimulusSet",
    "materials_frame",
    "write_materials_csv",
    "read_materials_csv",
    "read_stimulus_set",
    "write_stimulus_set",
    "STIMULUS_SET_FILES",
    "RENDERING_MARKER",
    "PREVIEW_EXPOSURE",
]

#: Written by ``translucency render`` before it replaces any file of a set and removed when the set
#: is whole again; :func:`read_stimulus_set` refuses a set that has it.
RENDERING_MARKER = ".rendering.json"

#: The files a stimulus set is read through (fnmatch patterns): no output may replace them.
STIMULUS_SET_FILES = ("materials.csv", "stimuli.csv", "provenance.json", "*.exr", "*.png", "masks", RENDERING_MARKER)

#: Preview exposure in stops: 0 maps linear radiance 1.0 to white before the sRGB curve.
PREVIEW_EXPOSURE = 0.0

MATERIAL_COLUMNS = ("material_id", "roughness", "sigma_t", "albedo", "g", "sigma_t_reduced", "albedo_reduced")


def materials_frame(materials: Sequence[Material], ids: Sequence[str] | None = None) -> pd.DataFrame:
    """The ``materials.csv`` table of DESIGN.md for ``materials`` (ids ``m000``, ``m001``, ... by default).

    When any material is chromatic the table ends with ``albedo_r, albedo_g, albedo_b``
    (:data:`~.materials.RGB_COLUMNS`; a grey material's row repeats its albedo there); an
    all-grey set's table is as it was before colour.
    """
    if ids is None:
        ids = [f"m{i:03d}" for i in range(len(materials))]
    chromatic = any(m.is_chromatic for m in materials)
    rows = [
        {
            "material_id": mid,
            **{name: getattr(m, name) for name in PARAMETERS},
            "sigma_t_reduced": m.sigma_t_reduced,
            "albedo_reduced": m.albedo_reduced,
            **(dict(zip(RGB_COLUMNS, m.rgb)) if chromatic else {}),
        }
        for mid, m in zip(ids, materials)
    ]
    return pd.DataFrame(rows, columns=list(MATERIAL_COLUMNS) + (list(RGB_COLUMNS) if chromatic else []))


def write_materials_csv(
    path: str | os.PathLike, materials: Sequence[Material], ids: Sequence[str] | None = None
) -> Path:
    """Write ``materials.csv`` atomically."""
    return atomic_write_csv(path, materials_frame(materials, ids))


def read_materials_csv(path: str | os.PathLike) -> tuple[list[str], list[Material]]:
    """Read a materials CSV: needs ``roughness, sigma_t, albedo, g``; ``material_id`` is optional.

    Optional ``albedo_r, albedo_g, albedo_b`` give a chromatic albedo (``albedo`` must then be their
    luminance, :class:`~.materials.Material`); without them, or where a row leaves them empty, the
    albedo is grey.

    Raises
    ------
    InputFileError
        Missing file or column.
    StimulusError
        A value out of range; the message names the file, the row (1-based, after the header) and
        the value.
    """
    p = Path(path)
    frame = read_csv_table(p, PARAMETERS, what="materials")
    if "material_id" in frame.columns:
        ids = [
            check_safe_id(x, what=f"materials file {p} row {i} column material_id")
            for i, x in enumerate(frame["material_id"], start=1)
        ]
        if len(set(ids)) != len(ids):
            dup = pd.Series(ids)[pd.Series(ids).duplicated()].iloc[0]
            raise InputFileError(f"materials file {p} repeats material_id {dup!r}")
    else:
        ids = [f"m{i:03d}" for i in range(len(frame))]
    rows = frame[list(PARAMETERS) + [c for c in RGB_COLUMNS if c in frame.columns]].to_dict("records")
    return ids, [Material.from_mapping(row, where=f"{p} row {i}") for i, row in enumerate(rows, start=1)]


STIMULUS_COLUMNS = (
    "stimulus_id",
    "material_id",
    "geometry",
    "lighting",
    "width",
    "height",
    "spp",
    "seed",
    "image",
    "preview",
    "render_seconds",
)


@dataclass(frozen=True)
class StimulusSet:
    """A stimulus-set folder read back: ``materials.csv``, ``stimuli.csv`` and the image paths.

    Attributes
    ----------
    root : Path
        The folder.
    materials : DataFrame
        ``materials.csv`` (columns of :data:`MATERIAL_COLUMNS`).
    stimuli : DataFrame
        ``stimuli.csv`` (at least :data:`STIMULUS_COLUMNS`; optional extras such as ``mask`` or
        noise estimates are kept).
    """

    root: Path
    materials: pd.DataFrame
    stimuli: pd.DataFrame

    @property
    def material_ids(self) -> list[str]:
        return [str(x) for x in self.materials["material_id"]]

    @property
    def lightings(self) -> list[str]:
        return list(dict.fromkeys(str(x) for x in self.stimuli["lighting"]))

    def material(self, material_id: str) -> Material:
        row = self.materials.loc[self.materials["material_id"].astype(str) == str(material_id)]
        if row.empty:
            raise StimulusError(f"{self.root}: unknown material_id {material_id!r}")
        return Material.from_mapping(row.iloc[0], where=f"{self.root / 'materials.csv'} material {material_id!r}")

    def rows(self, lighting: str | None = None) -> pd.DataFrame:
        """Stimuli rows for ``lighting`` (all when None), in ``materials.csv`` order."""
        frame = self.stimuli
        if lighting is not None:
            if lighting not in self.lightings:
                raise StimulusError(
                    f"{self.root}: no stimuli under lighting {lighting!r}; it has {', '.join(self.lightings)}"
                )
            frame = frame[frame["lighting"].astype(str) == lighting]
        order = {m: i for i, m in enumerate(self.material_ids)}
        return (
            frame.assign(_o=frame["material_id"].astype(str).map(order))
            .sort_values(["_o", "lighting"])
            .drop(columns="_o")
        )

    def object_mask(self) -> np.ndarray | None:
        """The set's object mask (H x W bool, every stimulus shares the first row's), or None for a
        set without one (hand-made, or its ``mask`` file missing)."""
        from ..images import read_mask

        if "mask" not in self.stimuli.columns or self.stimuli.empty:
            return None
        rel = self.stimuli["mask"].iloc[0]
        if not isinstance(rel, str) or not (self.root / rel).is_file():
            return None
        return read_mask(self.root / rel)

    def image_path(self, row: pd.Series | dict, column: str = "image") -> Path:
        return self.root / str(row[column])

    def load_images(self, lighting: str) -> tuple[list[str], np.ndarray]:
        """Material ids and the stacked linear images (N x H x W x C) under ``lighting``."""
        rows = self.rows(lighting)
        images, first = [], None
        for _, r in rows.iterrows():
            path = self.image_path(r)
            image = read_image(path)
            if first is None:
                first = (path, image.shape)
            elif image.shape != first[1]:
                raise StimulusError(
                    f"{path} is {image.shape[1]} x {image.shape[0]} x {image.shape[2]} but {first[0].name} is "
                    f"{first[1][1]} x {first[1][0]} x {first[1][2]}: every image of a set needs one size; re-render it"
                )
            if not np.isfinite(image).all():
                bad = int(image.size - np.count_nonzero(np.isfinite(image)))
                raise StimulusError(f"{path} has {bad} non-finite value(s) (NaN or inf); re-render it")
            images.append(image)
        return [str(m) for m in rows["material_id"]], np.stack(images)


def write_stimulus_set(
    root: str | os.PathLike,
    materials: Sequence[Material],
    rows: Sequence[Mapping[str, Any]],
    images: Mapping[str, np.ndarray],
    *,
    material_ids: Sequence[str] | None = None,
    masks: Mapping[str, np.ndarray] | None = None,
    columns: Sequence[str] | None = None,
    hash_images: bool = False,
    provenance: Mapping[str, Any] | None = None,
) -> Path:
    """Write a stimulus-set folder that :func:`read_stimulus_set` reads: images, previews, masks, tables.

    The set is never half old, half new without the readers noticing: :data:`RENDERING_MARKER` is
    written first and removed last, after the masks, each stimulus's EXR and preview,
    ``materials.csv``, ``stimuli.csv`` and ``provenance.json``; every file is written atomically.

    Parameters
    ----------
    root : path
        The folder (created).
    materials : sequence of Material
        ``materials.csv``, with ``material_ids`` (default ``m000``, ``m001``, ...).
    rows : sequence of mapping
        One ``stimuli.csv`` row per stimulus (at least :data:`STIMULUS_COLUMNS`). Its ``image`` (a
        path relative to ``root``) is where its EXR goes, its ``preview`` (empty: none) its sRGB
        PNG at :data:`PREVIEW_EXPOSURE`.
    images : mapping of str to ndarray
        Each stimulus's linear image, by ``stimulus_id``.
    masks : mapping of str to ndarray, optional
        Object masks by relative path (what the rows' ``mask`` column names), written as 8-bit PNGs
        (white: the object).
    columns : sequence of str, optional
        The columns of ``stimuli.csv`` in order (default :data:`STIMULUS_COLUMNS`, then the rows'
        other keys as they first appear).
    hash_images : bool, default=False
        Fill column ``image_sha256`` with the SHA-256 of each EXR written, which the reader checks.
    provenance : mapping, optional
        Keyword arguments of :func:`translucency._io.write_provenance` for ``provenance.json``.

    Returns
    -------
    Path
        ``root``.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    marker = root / RENDERING_MARKER
    atomic_write_json(
        marker,
        {
            "pid": os.getpid(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "note": "translucency render is writing this set; readers refuse it until it is gone",
        },
    )
    for rel, mask in (masks or {}).items():
        write_png(root / rel, (np.asarray(mask).astype(np.uint8) * 255), linear=False)
    table = []
    for row in rows:
        image = images[row["stimulus_id"]]
        exr = write_exr(root / str(row["image"]), image)
        if row.get("preview"):
            write_png(root / str(row["preview"]), image, exposure=PREVIEW_EXPOSURE)
        table.append(
            {**row, "image_sha256": hashlib.sha256(exr.read_bytes()).hexdigest()} if hash_images else dict(row)
        )
    if columns is None:
        columns = list(dict.fromkeys([*STIMULUS_COLUMNS, *(k for row in table for k in row)]))
    write_materials_csv(root / "materials.csv", materials, material_ids)
    atomic_write_csv(root / "stimuli.csv", pd.DataFrame(table, columns=list(columns)))
    if provenance is not None:
        write_provenance(root, **provenance)
    _remove_orphans(
        root,
        {str(r["image"]) for r in table}
        | {str(r["preview"]) for r in table if r.get("preview")}
        | {str(m) for m in (masks or {})},
    )
    marker.unlink()  # last: the set is whole
    return root


def _remove_orphans(root: Path, kept: set[str]) -> list[str]:
    """Delete the set's images and previews (``*.exr``, ``*.png`` in the set's folder, ``masks/`` and
    the folders its images lie in) that ``stimuli.csv`` no longer lists: those of an earlier or killed
    render with another ``--count`` (or materials), which would lie beside the set looking like part of it."""
    removed = []
    folders = {root, root / "masks", *(root / Path(rel).parent for rel in kept)}
    for path in [p for folder in sorted(folders) for pattern in ("*.exr", "*.png") for p in folder.glob(pattern)]:
        rel = path.relative_to(root).as_posix()
        if rel not in kept and path.is_file():
            path.unlink()
            removed.append(rel)
    return removed


def _check_image_hashes(root: Path, stimuli: pd.DataFrame) -> None:
    """Every EXR has the bytes ``stimuli.csv`` recorded (a set mixed from two renders fails)."""
    for i, (image, digest) in enumerate(zip(stimuli["image"], stimuli["image_sha256"]), start=1):
        if not isinstance(digest, str) or not digest:
            continue
        path = root / str(image)
        try:
            actual = hashlib.sha256(path.read_bytes()).hexdigest()
        except FileNotFoundError:
            raise InputFileError(f"{root / 'stimuli.csv'} row {i}: image {path} not found; re-render the set") from None
        except OSError as exc:
            raise InputFileError(f"{root / 'stimuli.csv'} row {i}: cannot read image {path} ({exc})") from None
        if actual != digest:
            raise StimulusError(
                f"{path} does not match {root / 'stimuli.csv'} row {i} (column image_sha256): the set mixes two renders; "
                "rerun the 'translucency render' command that wrote it"
            )


def read_stimulus_set(folder: str | os.PathLike) -> StimulusSet:
    """Read a stimulus-set folder written by ``translucency render``.

    Raises
    ------
    InputFileError
        The folder, ``materials.csv`` or ``stimuli.csv`` is missing, or a column is missing; an id
        that is not ``[A-Za-z0-9_.-]`` (or has ``..``), an image path outside the folder.
    StimulusError
        The set is mixed: a render into it is running or was killed (:data:`RENDERING_MARKER`), or
        an EXR does not have the bytes its ``image_sha256`` in ``stimuli.csv`` names.
    """
    root = Path(folder)
    if not root.is_dir():
        raise InputFileError(f"stimulus set {root} not found (run 'translucency render --out {root}' first)")
    if (root / RENDERING_MARKER).exists():
        raise StimulusError(
            f"stimulus set {root} is being written or its render was interrupted ({root / RENDERING_MARKER} exists): "
            "rerun the same 'translucency render' command to complete it (the cache makes that quick)"
        )
    tables = {}
    for name, columns in (("materials.csv", MATERIAL_COLUMNS[:5]), ("stimuli.csv", STIMULUS_COLUMNS)):
        tables[name] = read_csv_table(root / name, columns, what=f"stimulus set {name}")
    for name, column in (
        ("materials.csv", "material_id"),
        ("stimuli.csv", "material_id"),
        ("stimuli.csv", "stimulus_id"),
    ):
        for i, value in enumerate(tables[name][column], start=1):
            check_safe_id(value, what=f"{root / name} row {i} column {column}")
    for column in ("image", "preview", "mask"):
        if column in tables["stimuli.csv"].columns:
            for i, value in enumerate(tables["stimuli.csv"][column], start=1):
                if column == "mask" and (not isinstance(value, str) or not value):
                    continue
                check_inside(root, value, what=f"{root / 'stimuli.csv'} row {i} column {column}")
    unknown = set(tables["stimuli.csv"]["material_id"].astype(str)) - set(
        tables["materials.csv"]["material_id"].astype(str)
    )
    if unknown:
        raise InputFileError(
            f"{root / 'stimuli.csv'} names material(s) not in materials.csv: {', '.join(sorted(unknown)[:5])}"
        )
    if "image_sha256" in tables["stimuli.csv"].columns:
        _check_image_hashes(root, tables["stimuli.csv"])
    return StimulusSet(root, tables["materials.csv"], tables["stimuli.csv"])
