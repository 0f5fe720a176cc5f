"""Rendering scene dicts with Mitsuba 3: images, split renders with a noise estimate, object masks.

Scene dicts come from :func:`translucency.stimuli.scene.build_scene`: pure data, with 4 x 4 numpy
matrices for transforms and numpy arrays for bitmaps. :func:`load_scene` turns them into Mitsuba
objects; :func:`render_image` renders one image. Mitsuba is imported through
:mod:`translucency.stimuli._mitsuba` only, when a function here is first called.
"""

from __future__ import annotations

import hashlib
import json
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..errors import RenderError, TranslucencyError
from ._mitsuba import mitsuba_module

__all__ = [
    "load_scene",
    "mitsuba_dict",
    "render_image",
    "render_halves",
    "SplitRender",
    "object_mask",
    "half_seeds",
    "part_seed",
    "cubic_root_noise",
    "clear_loaded_scenes",
]


def _to_mitsuba(value: Any, mi: Any, key: str = "") -> Any:
    """Copy of a scene dict with numpy matrices/bitmaps turned into Mitsuba objects, and an
    ``envmap`` read from a file given to Mitsuba as a bitmap (:func:`_envmap_bitmap`)."""
    if isinstance(value, Mapping):
        if value.get("type") == "envmap" and "filename" in value:
            rest = {k: _to_mitsuba(v, mi, k) for k, v in value.items() if k != "filename"}
            return {**rest, "bitmap": _envmap_bitmap(value["filename"], mi)}
        return {k: _to_mitsuba(v, mi, k) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        if key == "to_world" and value.shape == (4, 4):
            return mi.ScalarTransform4f(np.asarray(value, dtype=np.float64).tolist())
        if key == "bitmap":
            return mi.Bitmap(np.array(value, dtype=np.float32))
        return value.tolist()
    return value


def _envmap_bitmap(filename: str, mi: Any) -> Any:
    """The ``mi.Bitmap`` of an environment-map file, its values checked.

    Mitsuba must not read an EXR itself: its OpenEXR reader hands the decoding to Dr.Jit's thread
    pool and waits, and with ``dr.set_thread_count(1)`` (every load here, see :class:`_OneThread`;
    every worker process) that pool has no worker thread since nanothread's "the calling thread
    counts" (03cacd0, Dr.Jit 1.5), while Mitsuba 3.9's ``EXRThreadPool`` only runs a task at once
    when the pool size is 0: ``mi.Bitmap("x.exr")`` waited forever (issue 31). So an EXR is read
    with OpenEXR (:func:`translucency.images.read_image`); Mitsuba's HDR and PFM readers use no pool.
    """
    from .lighting import check_envmap_values

    path = str(filename)
    if path.lower().endswith(".exr"):
        from ..images import read_image

        try:
            pixels = read_image(path)
        except TranslucencyError as exc:
            raise RenderError(f"environment map {path} cannot be read: {exc}") from None
    else:
        try:
            pixels = np.array(mi.Bitmap(path), dtype=np.float32)
        except Exception as exc:  # Mitsuba raises RuntimeError with a multi-line message
            first = next((line for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
            raise RenderError(f"environment map {path} cannot be read: {first.strip()}") from None
    check_envmap_values(pixels, path)
    return mi.Bitmap(np.ascontiguousarray(pixels, dtype=np.float32))


def mitsuba_dict(scene: Mapping[str, Any], *, variant: str | None = None) -> dict[str, Any]:
    """The dict ``mi.load_dict`` takes for one of our scene dicts (numpy matrices and bitmaps as
    Mitsuba objects). :func:`load_scene` loads it on one thread; this is for callers that load it
    themselves (benchmarks/render_reproducibility.py compares loads on several threads)."""
    return _to_mitsuba(scene, mitsuba_module(variant))


_MATERIAL_PATHS = {
    ("bsdf", "alpha"): "obj.bsdf.alpha.value",
    ("interior", "sigma_t"): "obj.interior_medium.sigma_t.value.value",
    ("interior", "albedo"): "obj.interior_medium.albedo.value.value",
}
_LOADED_MAX = 6
_loaded: "OrderedDict[str, Any]" = OrderedDict()
_loaded_lock = threading.RLock()


def _canonical(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, np.ndarray):
        return {
            "ndarray": hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest(),
            "shape": list(value.shape),
            "dtype": str(value.dtype),
        }
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(type(value).__name__)


def _split_material(scene: Mapping[str, Any]) -> tuple[str, dict[str, float]] | None:
    """(structure key, traversal values) of one of our scene dicts; None for another kind of dict."""
    try:
        obj = scene["obj"]
        values: dict[str, Any] = {}
        for (a, b), key in _MATERIAL_PATHS.items():
            entry = obj[a][b]
            # A chromatic albedo ({"type": "rgb", "value": [r, g, b]}) stays an RGB kind in the
            # structure, so a grey scene (float albedo) and a chromatic one are never shared.
            values[key] = tuple(float(v) for v in entry["value"]) if isinstance(entry, Mapping) else float(entry)
        values["obj.interior_medium.phase_function.g"] = float(obj["interior"]["phase"]["g"])
        structure = json.loads(json.dumps(_canonical(scene)))
        for a, b in _MATERIAL_PATHS:
            if isinstance(structure["obj"][a][b], dict):
                structure["obj"][a][b].pop("value")
            else:
                structure["obj"][a].pop(b)
        structure["obj"]["interior"]["phase"].pop("g")
        structure["sensor"]["sampler"].pop("sample_count", None)
    except (KeyError, TypeError, ValueError):
        return None
    return hashlib.sha256(json.dumps(structure, sort_keys=True).encode()).hexdigest(), values


def _loaded_for(scene: Mapping[str, Any], variant: str | None) -> Any:
    """A loaded scene for dict ``scene``, reusing a loaded one with the same structure."""
    mi = mitsuba_module(variant)
    split = _split_material(scene)
    if split is None or mi.variant().startswith("scalar"):
        return load_scene(scene, variant=variant)
    structure, values = split
    key = f"{mi.variant()}:{structure}"
    with _loaded_lock:
        entry = _loaded.get(key)
        if entry is None:
            entry = (load_scene(scene, variant=variant), None)
            _loaded[key] = entry
            while len(_loaded) > _LOADED_MAX:
                _loaded.popitem(last=False)
        _loaded.move_to_end(key)
        loaded, params = entry
        if params is None:
            params = mi.traverse(loaded)
            _loaded[key] = (loaded, params)
        import drjit as dr

        for k, v in values.items():
            new = type(params[k])(*v) if isinstance(v, tuple) else type(params[k])(v)
            dr.make_opaque(new)
            params[k] = new
        params.update()
        return loaded


def clear_loaded_scenes() -> None:
    """Forget the loaded scenes kept by :func:`render_image` (frees their memory)."""
    with _loaded_lock:
        _loaded.clear()


def load_scene(scene: Mapping[str, Any] | Any, *, variant: str | None = None) -> Any:
    """A loaded ``mi.Scene`` from a scene dict (a loaded scene is returned as is).

    Raises
    ------
    RenderError
        Mitsuba rejects the dict (e.g. an unreadable mesh file); the message is its first line.
    """
    mi = mitsuba_module(variant)
    if not isinstance(scene, Mapping):
        return scene
    try:
        with _OneThread(True):  # the acceleration structure built on one thread is the same every time
            return mi.load_dict(_to_mitsuba(scene, mi))
    except TranslucencyError:  # an environment map refused by _envmap_bitmap: its own line
        raise
    except Exception as exc:  # Mitsuba raises RuntimeError with a multi-line message
        first = next((line for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
        raise RenderError(f"Mitsuba cannot load the scene: {first.strip()}") from None


def _check_spp_seed(spp: int, seed: int) -> None:
    if not isinstance(spp, (int, np.integer)) or int(spp) < 1:
        raise RenderError(f"spp={spp!r} must be a positive integer")
    if not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**31:
        raise RenderError(f"seed={seed!r} must be an integer in [0, 2**31)")


class _OneThread:
    """Run Dr.Jit's kernels on one thread inside the block (every variant), then restore the pool.

    Two things make a render on Dr.Jit's thread pool differ from run to run. Loading a scene on
    several threads builds its acceleration structure (Embree's BVH in the LLVM variants)
    differently each time, so rays near triangle edges hit or miss another triangle: single pixels
    moved by 0.127 and 0.361 (statue, 48 x 48, 16 spp, two material orders; docs/stimuli/threads.json:
    the "up to 0.54 with another material order" of earlier measurements). Rendering a scene loaded
    on one thread on several threads differs only by the order of the film's atomic float adds
    (<= 9.5e-7 there). So scenes are always *loaded* on one thread, and
    ``render_image(deterministic=True)`` also *renders* on one, scalar variants included (their image
    blocks are rendered on the same pool); parallelism comes from worker processes
    (:mod:`~translucency.stimuli.workers`). docs/stimuli.md, "Reproducibility".
    """

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.previous = None

    def __enter__(self) -> None:
        if self.enabled:
            import drjit as dr

            self.previous = dr.thread_count()
            if self.previous != 1:
                dr.set_thread_count(1)

    def __exit__(self, *exc: Any) -> None:
        if self.enabled and self.previous not in (None, 1):
            import drjit as dr

            dr.set_thread_count(self.previous)


def render_image(
    scene: Mapping[str, Any] | Any, *, spp: int, seed: int, variant: str | None = None, deterministic: bool = True
) -> np.ndarray:
    """Render ``scene`` (a dict or a loaded scene) with ``spp`` samples per pixel and ``seed``.

    Parameters
    ----------
    deterministic : bool, default=True
        Render on one Dr.Jit thread so that the same scene, spp, seed and variant give the same
        bits (see :class:`_OneThread`); False renders on every thread of Dr.Jit's pool (the scene
        is still loaded on one): the image then varies by ~1e-6 from run to run. For parallel
        renders that keep the bits, use :mod:`~translucency.stimuli.workers`.

    Returns
    -------
    ndarray
        H x W x 3 float32, linear radiance. The same scene, spp, seed and variant give the same image.

    Raises
    ------
    RenderError
        Bad spp/seed, or Mitsuba cannot load the scene.
    """
    _check_spp_seed(spp, seed)
    mi = mitsuba_module(variant)
    with _loaded_lock:  # the kept scene is shared, and the thread count is global: render under the lock
        if isinstance(scene, Mapping):
            scene = _loaded_for(scene, variant)  # loaded on one thread (load_scene)
        with _OneThread(deterministic):
            image = mi.render(scene, spp=int(spp), seed=int(seed))
            out = np.array(image, dtype=np.float32)  # evaluates the kernel: still on one thread
    if out.ndim == 2:
        out = out[..., None]
    return np.ascontiguousarray(out[..., :3])


def part_seed(seed: int, part: int) -> int:
    """Mitsuba seed of partial render ``part`` of a stimulus with seed ``seed`` (31-bit hash).

    Hashing (rather than ``2 * seed + part``) keeps the parts of every stimulus and every later
    adaptive batch distinct, so all partial renders are independent.
    """
    digest = hashlib.sha256(f"translucency-part/{int(seed)}/{int(part)}".encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def half_seeds(seed: int, count: int = 2) -> list[int]:
    """Seeds of the ``count`` independent partial renders of stimulus seed ``seed``."""
    return [part_seed(seed, j) for j in range(count)]


@dataclass(frozen=True)
class SplitRender:
    """A stimulus rendered as independent parts and the noise estimate they give.

    Attributes
    ----------
    image : ndarray
        Mean of the parts, H x W x 3 float32 (the stimulus).
    parts : tuple of ndarray
        The partial renders, each with ``spp_per_part`` samples.
    spp_per_part : int
    noise_cubic_root : float
        Estimated variance of ``image`` in cube-root space summed over pixels and channels: its
        expected contribution to a squared cubic root distance. For two parts a, b:
        ``sum((cbrt(a) - cbrt(b))**2) / 4``.
    seconds : float
        Time spent inside Mitsuba's render calls.
    """

    image: np.ndarray
    parts: tuple
    spp_per_part: int
    noise_cubic_root: float
    seconds: float

    @property
    def spp(self) -> int:
        return self.spp_per_part * len(self.parts)


def cubic_root_noise(parts) -> float:
    """Variance of the mean of ``parts`` in cube-root space, summed (jackknife; halves: ||.||^2/4)."""
    from ..metrics.debias import noise_variance_from_halves

    return float(noise_variance_from_halves([np.asarray(p) for p in parts]))


def render_halves(
    scene: Mapping[str, Any] | Any, *, spp: int, seed: int, variant: str | None = None, parts: int = 2
) -> SplitRender:
    """Render ``scene`` as ``parts`` independent renders of ``spp // parts`` samples each.

    The seeds are :func:`half_seeds` ``(seed, parts)``. ``spp`` must be a multiple of ``parts``.

    Raises
    ------
    RenderError
        ``spp`` is not a positive multiple of ``parts``, or as :func:`render_image`.
    """
    _check_spp_seed(spp, seed)
    if parts < 2 or spp % parts:
        raise RenderError(f"spp={spp} must be a multiple of {parts} to render {parts} independent parts")
    images = []
    t0 = time.perf_counter()
    for s in half_seeds(seed, parts):
        images.append(render_image(scene, spp=spp // parts, seed=s, variant=variant))
    seconds = time.perf_counter() - t0
    mean = np.mean(images, axis=0).astype(np.float32)
    return SplitRender(mean, tuple(images), spp // parts, cubic_root_noise(images), seconds)


def object_mask(
    scene: Mapping[str, Any] | Any, *, shape_id: str = "obj", subsamples: int = 2, variant: str | None = None
) -> np.ndarray:
    """Which pixels see the object directly: H x W bool.

    Casts ``subsamples**2`` primary rays per pixel on a regular grid and marks a pixel when at
    least half of them hit the shape ``shape_id`` first. No shading is computed: at 48 x 48 this is
    a few milliseconds against a render's seconds.
    """
    mi = mitsuba_module(variant)
    with _loaded_lock:
        loaded = _loaded_for(scene, variant) if isinstance(scene, Mapping) else scene
        return _object_mask(mi, loaded, shape_id, subsamples)


def _object_mask(mi: Any, loaded: Any, shape_id: str, subsamples: int) -> np.ndarray:
    sensor = loaded.sensors()[0]
    width, height = (int(v) for v in sensor.film().crop_size())
    target = next((s for s in loaded.shapes() if s.id() == shape_id), None)
    if target is None:
        raise RenderError(f"scene has no shape with id {shape_id!r}")
    n = int(subsamples)
    offsets = (np.arange(n) + 0.5) / n
    ys, xs, oy, ox = np.meshgrid(np.arange(height), np.arange(width), offsets, offsets, indexing="ij")
    u = ((xs + ox) / width).ravel()
    v = ((ys + oy) / height).ravel()
    if mi.variant().startswith("scalar"):
        hits = np.zeros(u.size, dtype=bool)
        for i in range(u.size):
            ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(u[i], v[i]), mi.Point2f(0.5, 0.5))
            si = loaded.ray_intersect(ray)
            hits[i] = bool(si.is_valid()) and si.shape is not None and si.shape.id() == shape_id
    else:
        ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(mi.Float(u), mi.Float(v)), mi.Point2f(0.5, 0.5))
        si = loaded.ray_intersect(ray)
        hit = si.is_valid() & (si.shape == mi.ShapePtr(target))
        hits = np.array(hit, dtype=bool)
    coverage = hits.reshape(height, width, n * n).mean(axis=2)
    return coverage >= 0.5
