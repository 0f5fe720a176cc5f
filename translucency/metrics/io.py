"""``distances.csv``: a square material x material matrix whose first column and header are material ids.

The first header cell is ``material_id``; the remaining header cells and the first column list the
same ids in the same order (DESIGN.md, "Distances").
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

from .._io import atomic_write_json, atomic_write_text
from ..errors import InputFileError, MetricError
from .channel_weights import ChannelWeights


__all__ = [
    "write_distances",
    "read_distances",
    "check_distance_frame",
    "LEARNED_WEIGHTS_FORMAT",
    "write_channel_weights",
    "read_channel_weights",
]

#: The ``format`` field of a learned metric's weights file.
LEARNED_WEIGHTS_FORMAT = "translucency-learned-metric/1"

#: Relative tolerance of the symmetry check on read (distances written as CSV round-trip exactly;
#: this only forgives hand-edited or third-party files with rounded entries).
_SYMMETRY_RTOL = 1e-6


def check_distance_frame(frame: pd.DataFrame, *, source: str = "distance matrix") -> pd.DataFrame:
    """Check that ``frame`` is a square, numeric, finite, non-negative, symmetric matrix with matching ids.

    Returns
    -------
    DataFrame
        The same matrix with string ids as index and columns, float64 values.

    Raises
    ------
    InputFileError
        Naming ``source`` and the first offending row/column.
    """
    rows = [str(x) for x in frame.index]
    cols = [str(x) for x in frame.columns]
    if len(rows) != len(cols):
        raise InputFileError(f"{source}: {len(rows)} rows but {len(cols)} columns; a distance matrix is square")
    if rows != cols:
        i = next(k for k, (r, c) in enumerate(zip(rows, cols)) if r != c)
        raise InputFileError(
            f"{source}: row {i + 1} is {rows[i]!r} but column {i + 1} is {cols[i]!r}; rows and columns must list the same ids in the same order"
        )
    if len(set(rows)) != len(rows):
        dup = pd.Series(rows)[pd.Series(rows).duplicated()].iloc[0]
        raise InputFileError(f"{source}: material id {dup!r} appears twice")
    values = frame.apply(pd.to_numeric, errors="coerce")
    bad = values.isna().to_numpy() & ~frame.isna().to_numpy()
    if bad.any() or values.isna().to_numpy().any():
        r, c = np.argwhere(values.isna().to_numpy())[0]
        raise InputFileError(f"{source}: entry ({rows[r]}, {cols[c]}) = {frame.iat[r, c]!r} is not a number")
    m = values.to_numpy(dtype=np.float64)
    if not np.isfinite(m).all() or (m < 0).any():
        r, c = np.argwhere(~np.isfinite(m) | (m < 0))[0]
        raise InputFileError(
            f"{source}: entry ({rows[r]}, {cols[c]}) = {float(m[r, c])!r} is not a finite non-negative distance"
        )
    asym = np.abs(m - m.T) > _SYMMETRY_RTOL * np.maximum(np.abs(m), np.abs(m.T)) + 1e-12
    if asym.any():
        r, c = np.argwhere(asym)[0]
        raise InputFileError(
            f"{source}: not symmetric: ({rows[r]}, {cols[c]}) = {float(m[r, c])!r} but ({cols[c]}, {rows[r]}) = {float(m[c, r])!r}"
        )
    return pd.DataFrame(m, index=pd.Index(rows, name="material_id"), columns=rows)


def write_distances(path: str | os.PathLike, frame: pd.DataFrame) -> Path:
    """Write a material x material distance matrix as ``distances.csv`` atomically.

    Parameters
    ----------
    path : path
        The CSV file (its folder is created).
    frame : DataFrame
        Square, index and columns the same material ids (see :func:`check_distance_frame`).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InputFileError
        The matrix is not square, symmetric, finite and non-negative with matching ids.
    """
    checked = check_distance_frame(frame)
    # entries within the symmetry tolerance are averaged, so the file is exactly symmetric
    values = checked.to_numpy()
    checked = pd.DataFrame(0.5 * (values + values.T), index=checked.index, columns=checked.columns)
    # repr-exact floats, so a matrix read back is bit-identical.
    text = checked.to_csv(index=True, index_label="material_id", float_format=None)
    return atomic_write_text(path, text)


def read_distances(path: str | os.PathLike) -> pd.DataFrame:
    """Read ``distances.csv`` into a DataFrame indexed (and with columns) by material id.

    Returns
    -------
    DataFrame
        N x N float64; index named ``material_id``; columns the same ids.

    Raises
    ------
    InputFileError
        A missing or unreadable file, a non-square matrix, mismatched row/column ids,
        non-numeric, negative or asymmetric entries.
    """
    p = Path(path)
    try:
        frame = pd.read_csv(p, index_col=0, dtype=str, keep_default_na=False)
    except FileNotFoundError:
        raise InputFileError(f"distance matrix {p} not found (write it with 'translucency distances')") from None
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise InputFileError(f"{p} cannot be read as CSV: {exc}") from None
    frame = frame.replace("", np.nan)
    return check_distance_frame(frame, source=str(p))


def write_channel_weights(path: str | os.PathLike, learned: ChannelWeights) -> Path:
    """Write a learned metric's weights and provenance as one JSON file, atomically.

    The file holds ``format``, ``net``, ``layer_channels``, ``weights`` (one list per layer),
    ``backbone_sha256``, ``exposure`` and ``provenance`` (training data hash, split, seed, fit).
    """
    record = {
        "format": LEARNED_WEIGHTS_FORMAT,
        "net": learned.net,
        "layer_channels": list(learned.layer_channels),
        "backbone_sha256": learned.backbone_sha256,
        "exposure": learned.exposure,
        "provenance": learned.provenance,
        "weights": [w.tolist() for w in learned.per_layer()],
    }
    return atomic_write_json(path, record)


def read_channel_weights(path: str | os.PathLike) -> ChannelWeights:
    """Read a file of :func:`write_channel_weights`.

    Raises
    ------
    MetricError
        A missing or unreadable file, another format, or weights that do not fit their layers.
    """
    p = Path(path)
    try:
        record = json.loads(p.read_text())
    except FileNotFoundError:
        raise MetricError(
            f"learned metric weights {p} not found (write them with translucency study learn-metric)"
        ) from None
    except (OSError, ValueError) as exc:
        raise MetricError(f"learned metric weights {p} cannot be read as JSON ({exc})") from None
    if not isinstance(record, dict) or record.get("format") != LEARNED_WEIGHTS_FORMAT:
        raise MetricError(f"{p} is not a learned metric's weights file (format {LEARNED_WEIGHTS_FORMAT!r})")
    try:
        weights = np.concatenate([np.asarray(w, dtype=np.float64) for w in record["weights"]])
        return ChannelWeights(
            net=str(record["net"]),
            layer_channels=tuple(int(c) for c in record["layer_channels"]),
            weights=weights,
            backbone_sha256=str(record.get("backbone_sha256", "")),
            exposure=float(record.get("exposure", 0.0)),
            provenance=dict(record.get("provenance", {})),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise MetricError(f"{p}: a field of the learned weights is missing or malformed ({exc})") from None
