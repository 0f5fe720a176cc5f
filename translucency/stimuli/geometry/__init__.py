"""Geometry of the translucent object: the procedural ``statue``, ``sphere``, ``cube`` or a mesh file.

:func:`load_geometry` returns a :class:`Geometry` whose :meth:`Geometry.shape_dict` is a Mitsuba
``ply`` shape (without BSDF or medium: the scene builder adds them) pointing at a normalised,
cached binary PLY. Every geometry, built-in or loaded, goes through the same normalisation:

* **Placement** (Y up): the largest bounding-box extent is ``size`` scene units (default 1), the
  box is centred at x = z = 0 and its bottom rests on the ground plane y = 0. A file's own axes
  are kept (its +Y is taken as up, which holds for the Stanford meshes).
* **Orientation**: vertices are merged, degenerate and duplicate faces dropped, the winding made
  consistent and flipped when the signed volume is negative, so normals point outwards (Mitsuba's
  dielectric puts the interior medium behind them).
* **Normals**: vertex normals of the file are dropped (the XYZ RGB dragon's are not unit length);
  Mitsuba computes smooth vertex normals when it loads the PLY. The cube asks for face normals.

The normalised mesh is written once to the cache (``cache_dir``, default
``platformdirs.user_cache_dir("translucency")/geometry``) as ``<name>-<key>.ply`` with a JSON
sidecar of its measured properties, both atomically; the sidecar is written last, so a PLY without
one is never trusted. ``Geometry.key`` hashes what the mesh is made from (generator version and
parameters for built-ins; file bytes for meshes; plus the normalisation settings) and enters
render cache keys.

The parts: this module loads (the built-ins, mesh files, the cache lookup); ``records`` holds
:class:`Geometry` and :class:`ThicknessStats`; ``thickness`` measures and matches thickness;
``meshes`` reads mesh files and normalises, measures and caches a mesh. Import the names from here.

This package never imports mitsuba (STYLE.md rule 3): the shape dict holds only plain values.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import numbers
import os
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..._io import ensure_writable_dir
from ...errors import InputFileError, StimulusError
from .._sdf import STATUE_VERSION, StatueParams, mesh_sdf, statue_sdf
from ..defaults import BUILTIN_GEOMETRIES, GEOMETRY
from .meshes import _normalise_and_store, _parse_mesh, _read_cached
from .records import Geometry, ThicknessStats
from .thickness import check_thickness_measured, measure_thickness, thickness_matched_size


__all__ = [
    "BUILTIN_GEOMETRIES",
    "DEFAULT_GEOMETRY",
    "MESH_SUFFIXES",
    "NORMALISE_VERSION",
    "Geometry",
    "ThicknessStats",
    "check_thickness_measured",
    "default_geometry_cache",
    "load_geometry",
    "measure_thickness",
    "thickness_matched_size",
]

DEFAULT_GEOMETRY = GEOMETRY
MESH_SUFFIXES = (".ply", ".obj")
#: Bump when normalisation, the thickness measure or the cache record changes (enters every key).
NORMALISE_VERSION = 1

#: Design-unit box that contains the statue (its wing tips reach y = 1.07, x = +-0.345).
_STATUE_BOUNDS = ((-0.36, 0.0, -0.29), (0.36, 1.09, 0.16))
_SPHERE_SUBDIVISIONS = 5  # icosphere: 20,480 triangles
_CUBE_SUBDIVISIONS = 4  # 12 x 4^4 = 3,072 triangles, so the thickness measure has points on faces


def default_geometry_cache() -> Path:
    """``platformdirs.user_cache_dir("translucency")/geometry``."""
    import platformdirs

    return Path(platformdirs.user_cache_dir("translucency")) / "geometry"


def load_geometry(spec: str | os.PathLike | None, *, cache_dir: Path | None = None, size: float = 1.0) -> Geometry:
    """A built-in geometry by name or a PLY/OBJ mesh by path, normalised and cached.

    Parameters
    ----------
    spec : str or path-like or None
        ``statue`` (the default geometry of the toolkit; None means it too, for options left
        unset), ``sphere``, ``cube``, or a path to a ``.ply`` / ``.obj`` file.
    cache_dir : Path, optional
        Folder of normalised meshes; default :func:`default_geometry_cache`.
    size : float, default=1.0
        Largest bounding-box extent in scene units (the scene's camera frames size 1).

    Returns
    -------
    Geometry
        Placed with its largest extent ``size``, centred at x = z = 0, resting on y = 0, Y up.

    Raises
    ------
    StimulusError
        An unknown built-in name, a spec that is neither a name nor a path, or a non-positive ``size``.
    InputFileError
        A missing or unreadable mesh file, one that is not a triangle mesh, an unsupported
        suffix, or an unwritable cache folder.

    Warns
    -----
    UserWarning
        The mesh is not watertight (light may enter through the holes; thickness is unreliable).

    References
    ----------
    The paper fixes the stimuli's geometry to Lucy, "since it has both thick and thin parts and
    shows a balance of medium and high-frequency details" (Sec. 3.2); ``statue`` stands in for it.

    Examples
    --------
    >>> import tempfile
    >>> g = load_geometry("sphere", cache_dir=Path(tempfile.mkdtemp()))
    >>> g.name, g.watertight, round(g.size, 6), round(g.bbox_min[1], 6)
    ('sphere', True, 1.0, 0.0)
    """
    if isinstance(size, bool) or not (isinstance(size, numbers.Real) and math.isfinite(size) and size > 0):
        raise StimulusError(f"geometry size={size!r} must be a positive number of scene units")
    size = float(size)
    # Only a cache miss needs a writable folder: a read-only, pre-filled cache still serves hits.
    cache = (default_geometry_cache() if cache_dir is None else Path(cache_dir)).expanduser()
    if spec is None:
        spec = DEFAULT_GEOMETRY
    if not isinstance(spec, (str, os.PathLike)):
        raise StimulusError(f"geometry {spec!r} must be a name ({', '.join(BUILTIN_GEOMETRIES)}) or a mesh path")
    text = os.fspath(spec)
    if isinstance(spec, str) and text.strip().lower() in BUILTIN_GEOMETRIES:
        geometry = _load_builtin(text.strip().lower(), cache, size)
    else:
        path = Path(text).expanduser()
        if isinstance(spec, str) and not path.suffix and os.sep not in text and "/" not in text:
            raise StimulusError(
                f"unknown geometry {text!r}: use one of {', '.join(BUILTIN_GEOMETRIES)} "
                f"or a path to a {' or '.join(MESH_SUFFIXES)} file"
            )
        geometry = _load_file(path, cache, size)
    if not geometry.watertight:
        warnings.warn(
            f"mesh {geometry.source} is not watertight (some edges have one face): light can leak "
            "through the holes and its thickness statistics are unreliable; close it (e.g. MeshLab "
            "'Close Holes') for a clean render",
            stacklevel=2,
        )
    return geometry


# --- internals ----------------------------------------------------------------------------------


def _hash(payload: dict[str, Any], data: bytes = b"") -> str:
    digest = hashlib.sha256(json.dumps(payload, sort_keys=True).encode("utf-8"))
    digest.update(data)
    return digest.hexdigest()


def _builtin_payload(name: str, size: float) -> dict[str, Any]:
    payload: dict[str, Any] = {"geometry": name, "normalise_version": NORMALISE_VERSION, "size": size}
    if name == "statue":
        payload.update(generator_version=STATUE_VERSION, params=StatueParams().as_dict(), bounds=_STATUE_BOUNDS)
    elif name == "sphere":
        payload.update(generator="trimesh.creation.icosphere", subdivisions=_SPHERE_SUBDIVISIONS)
    else:
        payload.update(generator="trimesh.creation.box", subdivisions=_CUBE_SUBDIVISIONS)
    return payload


def _generate_builtin(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Raw vertices and faces of a built-in (before normalisation)."""
    import trimesh

    if name == "statue":
        params = StatueParams()
        lower, upper = _STATUE_BOUNDS
        return mesh_sdf(lambda coords: statue_sdf(coords, params), lower, upper, params.pitch)
    if name == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=_SPHERE_SUBDIVISIONS, radius=0.5)
    else:
        mesh = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
        for _ in range(_CUBE_SUBDIVISIONS):
            mesh = mesh.subdivide()
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def _load_builtin(name: str, cache: Path, size: float) -> Geometry:
    key = _hash(_builtin_payload(name, size))
    cached = _read_cached(cache, name, key)
    if cached is not None:
        return cached
    ensure_writable_dir(cache)
    started = time.perf_counter()
    vertices, faces = _generate_builtin(name)
    return _normalise_and_store(
        vertices,
        faces,
        name=name,
        key=key,
        source=f"builtin:{name}",
        cache=cache,
        size=size,
        face_normals=(name == "cube"),
        started=started,
    )


def _load_file(path: Path, cache: Path, size: float) -> Geometry:
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InputFileError(
            f"unsupported mesh file {path} (suffix {path.suffix or 'none'!r}): give a "
            f"{' or '.join(MESH_SUFFIXES)} file or one of {', '.join(BUILTIN_GEOMETRIES)}"
        )
    if not path.exists():
        raise InputFileError(f"mesh file not found: {path}: check the path")
    if path.is_dir():
        raise InputFileError(f"mesh path {path} is a folder: give a {' or '.join(MESH_SUFFIXES)} file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputFileError(f"cannot read mesh file {path}: {exc.strerror or exc}") from None
    name = path.stem or "mesh"
    key = _hash({"geometry": "file", "suffix": suffix, "normalise_version": NORMALISE_VERSION, "size": size}, data)
    cached = _read_cached(cache, name, key)
    if cached is not None:  # the same bytes may sit elsewhere under the same name: report this path
        return dataclasses.replace(cached, source=str(path.resolve()))
    ensure_writable_dir(cache)
    started = time.perf_counter()
    vertices, faces = _parse_mesh(path, data, suffix)
    return _normalise_and_store(
        vertices,
        faces,
        name=name,
        key=key,
        source=str(path.resolve()),
        cache=cache,
        size=size,
        face_normals=False,
        started=started,
    )
