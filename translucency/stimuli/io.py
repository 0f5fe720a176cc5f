"""Reading and writing the stimulus-set tables (``materials.csv``; see DESIGN.md)."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import pandas as pd

from .._io import atomic_write_csv
from ..errors import InputFileError, StimulusError
from .materials import PARAMETERS, Material

__all__ = ["MATERIAL_COLUMNS", "materials_frame", "write_materials_csv", "read_materials_csv"]

MATERIAL_COLUMNS = ("material_id", "roughness", "sigma_t", "albedo", "g", "sigma_t_reduced", "albedo_reduced")


def materials_frame(materials: Sequence[Material], ids: Sequence[str] | None = None) -> pd.DataFrame:
    """The ``materials.csv`` table of DESIGN.md for ``materials`` (ids ``m000``, ``m001``, ... by default)."""
    if ids is None:
        ids = [f"m{i:03d}" for i in range(len(materials))]
    rows = [
        {"material_id": mid, **m.to_dict(), "sigma_t_reduced": m.sigma_t_reduced, "albedo_reduced": m.albedo_reduced}
        for mid, m in zip(ids, materials)
    ]
    return pd.DataFrame(rows, columns=list(MATERIAL_COLUMNS))


def write_materials_csv(path: str | os.PathLike, materials: Sequence[Material], ids: Sequence[str] | None = None) -> Path:
    """Write ``materials.csv`` atomically."""
    return atomic_write_csv(path, materials_frame(materials, ids))


def read_materials_csv(path: str | os.PathLike) -> tuple[list[str], list[Material]]:
    """Read a materials CSV: needs ``roughness, sigma_t, albedo, g``; ``material_id`` is optional.

    Raises
    ------
    InputFileError
        Missing file or column.
    StimulusError
        A value out of range; the message names the file, the row (1-based, after the header) and
        the value.
    """
    p = Path(path)
    try:
        frame = pd.read_csv(p)
    except FileNotFoundError:
        raise InputFileError(f"materials file {p} not found") from None
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise InputFileError(f"materials file {p} cannot be read as CSV: {exc}") from None
    missing = [c for c in PARAMETERS if c not in frame.columns]
    if missing:
        raise InputFileError(f"materials file {p} lacks column(s) {', '.join(missing)}")
    if frame.empty:
        raise InputFileError(f"materials file {p} has no rows")
    if "material_id" in frame.columns:
        ids = [str(x) for x in frame["material_id"]]
        if len(set(ids)) != len(ids):
            dup = pd.Series(ids)[pd.Series(ids).duplicated()].iloc[0]
            raise InputFileError(f"materials file {p} repeats material_id {dup!r}")
    else:
        ids = [f"m{i:03d}" for i in range(len(frame))]
    materials = []
    for i, row in enumerate(frame[list(PARAMETERS)].itertuples(index=False), start=1):
        try:
            materials.append(Material(*row))
        except StimulusError as exc:
            raise StimulusError(f"{p} row {i}: {exc}") from None
    return ids, materials
