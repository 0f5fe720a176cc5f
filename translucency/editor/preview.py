"""Progressive preview renders: background worker threads, per-client generations, accumulation.

One render thread serves every client by default; with ``threads=N`` (``serve --workers N``) N
clients' batches render at once, each thread waiting on a render process of
:mod:`translucency.stimuli.workers` (one Dr.Jit thread each), so no preview queues behind
another while a core is free; one client's batches stay in order on one thread at a time. A client's request (material, lighting) gets a new *generation* number; the
worker renders it in small batches of samples with increasing seeds and accumulates their mean
(4, 4, 8, 16, 32 spp: 4, 8, 16, 32, 64 in total), so the first frame comes quickly and the image
refines while the selection rests. A batch whose generation is stale when it finishes is thrown
away and the newest request is rendered next: moving the selection cancels the old render at the
next batch boundary (a running Mitsuba render cannot be interrupted, which is why batches start
small).

With a ``denoise`` function (the server's: :func:`oidn_preview_denoiser`, OIDN on the colour) each
frame shown is the denoised accumulation, while the raw accumulation (:attr:`PreviewFrame.raw`)
keeps refining underneath: the next batch adds to the raw mean, never to a denoised frame, so the
frames converge as the unbiased render does. The Mitsuba previews render with a ``box`` film filter
(:data:`PREVIEW_RFILTER`): the stimuli's ``gaussian`` correlates the noise across pixels and OIDN,
trained on per-pixel noise, leaves it alone (docs/editor.md has the measurement).
"""

from __future__ import annotations

import io
import threading
import time
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..errors import EditorError, TranslucencyError
from ..images import preview_8bit
from ..stimuli.denoise import denoise_image, require_pyoidn
from ..stimuli.material_renderer import MaterialRenderer, RenderImage, scene_options_for_geometry
from ..stimuli.materials import Material
from ..stimuli.render import render_image

__all__ = [
    "RenderFunction",
    "Denoiser",
    "PREVIEW_RFILTER",
    "PreviewFrame",
    "PreviewWorker",
    "mitsuba_preview_renderer",
    "preview_material_renderer",
    "oidn_preview_denoiser",
    "encode_png",
]

#: ``render(material, lighting, spp, seed) -> H x W x 3 float32`` (linear).
RenderFunction = Callable[[Material, str, int, int], np.ndarray]
#: ``denoise(image) -> image``: H x W x 3 linear float32 in and out.
Denoiser = Callable[[np.ndarray], np.ndarray]
#: The previews' film filter: per-pixel noise, which OIDN removes.
PREVIEW_RFILTER = "box"


def oidn_preview_denoiser(*, load: Callable[[], object] = require_pyoidn) -> Denoiser | None:
    """OIDN on the colour of a preview frame, or None (with one warning) when ``pyoidn`` is missing.

    ``load`` imports pyoidn (:func:`~translucency.stimuli.denoise.require_pyoidn`) or raises a
    :class:`~translucency.errors.TranslucencyError`; without it the preview shows the raw frames.
    Colour only: the albedo and normal guides did not bring a clean frame sooner for their render
    time (docs/editor.md).
    """
    try:
        load()
    except TranslucencyError as exc:
        warnings.warn(f"preview frames are not denoised: {exc}", stacklevel=2)
        return None
    # One frame at a time: OIDN spreads each call over every core anyway, and pyoidn does not
    # document calls from several threads (the preview's, with --workers N).
    lock = threading.Lock()

    def denoise(image: np.ndarray) -> np.ndarray:
        with lock:
            return denoise_image(image)

    return denoise


def encode_png(image: np.ndarray) -> bytes:
    """sRGB 8-bit PNG bytes of a linear float image (:func:`translucency.images.preview_8bit`)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(preview_8bit(image)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


@dataclass(frozen=True)
class PreviewFrame:
    """The latest accumulated preview of one client.

    Attributes
    ----------
    generation : int
        The request this frame belongs to.
    spp : int
        Samples per pixel accumulated so far (0: nothing rendered yet).
    target_spp : int
        Samples per pixel at which refinement stops.
    image : ndarray or None
        H x W x 3 linear float32: the frame to show, the mean of the batches so far, denoised when
        the worker has a denoiser.
    seconds : float
        Time from the request to this frame (its denoising included).
    error : str or None
        Why rendering failed, if it did.
    raw : ndarray or None
        The mean of the batches so far, never denoised (``image`` itself without a denoiser).
    """

    generation: int
    spp: int
    target_spp: int
    image: np.ndarray | None
    seconds: float
    error: str | None = None
    raw: np.ndarray | None = None

    @property
    def done(self) -> bool:
        return self.spp >= self.target_spp or self.error is not None


@dataclass
class _Job:
    generation: int
    material: Material
    lighting: str
    requested: float
    spp: int = 0
    batches: int = 0
    accum: np.ndarray | None = None
    shown: np.ndarray | None = None  # accum, denoised when the worker denoises
    seconds: float = 0.0
    error: str | None = None
    png: tuple[int, bytes] | None = None  # (spp, bytes) cache of the last encoded frame
    max_spp: int | None = None
    busy: bool = False  # a thread renders this job's next batch (batches of one job never overlap)


@dataclass
class PreviewWorker:
    """Threads that render the clients' preview requests progressively.

    Parameters
    ----------
    render : RenderFunction
        ``render(material, lighting, spp, seed)``.
    first_spp : int, default=4
        Samples of the first batch; later batches double the total.
    max_spp : int, default=64
        Refinement stops here.
    max_clients : int, default=256
        Least recently active clients beyond this are forgotten.
    threads : int, default=1
        Render threads: batches of up to this many clients render at once (give ``render`` as
        many processes, e.g. ``mitsuba_preview_renderer(workers=threads)``).
    denoise : Denoiser, optional
        Applied to the accumulated mean after each batch to make the frame shown
        (:func:`oidn_preview_denoiser`); None shows the raw mean. A denoiser that fails is
        dropped with one warning and the frames are shown raw from then on.

    Examples
    --------
    >>> grey = lambda material, lighting, spp, seed: np.full((2, 2, 3), material.albedo, np.float32)
    >>> worker = PreviewWorker(grey, first_spp=2, max_spp=8).start()
    >>> generation = worker.request("tab-1", Material(0.1, 1.0, 0.5, 0.0), "front")
    >>> frame = worker.wait("tab-1", after_spp=7, timeout=10)
    >>> frame.spp, frame.done, float(frame.image.mean())
    (8, True, 0.5)
    >>> worker.close()
    """

    render: RenderFunction
    first_spp: int = 4
    max_spp: int = 64
    max_clients: int = 256
    threads: int = 1
    denoise: Denoiser | None = None
    _jobs: "OrderedDict[str, _Job]" = field(default_factory=OrderedDict, init=False, repr=False)
    _generation: int = field(default=0, init=False, repr=False)
    _cond: threading.Condition = field(default_factory=threading.Condition, init=False, repr=False)
    _threads: list = field(default_factory=list, init=False, repr=False)
    _stop: bool = field(default=False, init=False, repr=False)
    rendered_batches: int = field(default=0, init=False)
    dropped_batches: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if not (1 <= self.first_spp <= self.max_spp):
            raise EditorError(f"preview spp: need 1 <= first_spp ({self.first_spp}) <= max_spp ({self.max_spp})")
        if isinstance(self.threads, bool) or not isinstance(self.threads, int) or self.threads < 1:
            raise EditorError(f"preview threads {self.threads!r} must be a positive integer")

    # -- life cycle -------------------------------------------------------------------------
    def start(self) -> "PreviewWorker":
        with self._cond:
            self._threads = [t for t in self._threads if t.is_alive()]
            self._stop = False
            while len(self._threads) < self.threads:
                thread = threading.Thread(
                    target=self._run, name=f"translucency-preview-{len(self._threads)}", daemon=True
                )
                thread.start()
                self._threads.append(thread)
        return self

    def close(self, timeout: float = 30.0) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        for thread in self._threads:
            thread.join(timeout)
        self._threads = []

    # -- requests ---------------------------------------------------------------------------
    def request(self, client: str, material: Material, lighting: str, *, max_spp: int | None = None) -> int:
        """Start rendering ``material`` under ``lighting`` for ``client``; returns the generation.

        Asking again for what the client's current job already renders keeps its progress.
        ``max_spp`` (default: the worker's) stops this job earlier, e.g. for a warm-up render.
        """
        with self._cond:
            job = self._jobs.get(client)
            if job is not None and job.material == material and job.lighting == lighting and job.error is None:
                self._jobs.move_to_end(client)
                return job.generation
            self._generation += 1
            self._jobs[client] = _Job(
                self._generation,
                material,
                lighting,
                time.perf_counter(),
                max_spp=min(max_spp or self.max_spp, self.max_spp),
            )
            self._jobs.move_to_end(client)
            while len(self._jobs) > self.max_clients:
                self._jobs.popitem(last=False)
            self._cond.notify_all()
            return self._generation

    def forget(self, client: str) -> None:
        """Drop ``client``'s job: its render stops at the next batch boundary (a batch running
        for it is thrown away)."""
        with self._cond:
            self._jobs.pop(client, None)
            self._cond.notify_all()

    def frame(self, client: str) -> PreviewFrame | None:
        """The client's latest frame, or None for an unknown client."""
        with self._cond:
            return self._frame(client)

    def wait(
        self, client: str, *, generation: int | None = None, after_spp: int = 0, timeout: float = 2.0
    ) -> PreviewFrame | None:
        """Wait (up to ``timeout`` s) until the client's frame has more than ``after_spp`` samples,
        is finished or belongs to a generation other than ``generation``; returns the frame then."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                frame = self._frame(client)
                if frame is None:
                    return None
                if frame.spp > after_spp or frame.done or (generation is not None and frame.generation != generation):
                    return frame
                left = deadline - time.monotonic()
                if left <= 0:
                    return frame
                self._cond.wait(left)

    def frame_png(self, client: str) -> tuple[PreviewFrame, bytes | None] | None:
        """The client's frame and its PNG encoding (cached per generation and spp)."""
        with self._cond:
            job = self._jobs.get(client)
            if job is None:
                return None
            frame = self._frame(client)
            cached = job.png
        if frame.image is None:
            return frame, None
        if cached is not None and cached[0] == frame.spp:
            return frame, cached[1]
        data = encode_png(frame.image)
        with self._cond:
            if self._jobs.get(client) is job:
                job.png = (frame.spp, data)
        return frame, data

    def _frame(self, client: str) -> PreviewFrame | None:
        job = self._jobs.get(client)
        if job is None:
            return None
        return PreviewFrame(
            job.generation, job.spp, job.max_spp or self.max_spp, job.shown, job.seconds, job.error, job.accum
        )

    # -- the worker -------------------------------------------------------------------------
    def _pick(self) -> tuple[str, _Job] | None:
        best = None
        for client, job in reversed(self._jobs.items()):  # most recent first
            if job.busy or job.error is not None or job.spp >= (job.max_spp or self.max_spp):
                continue
            if best is None or job.spp < best[1].spp:
                best = (client, job)
        return best

    def _run(self) -> None:
        while True:
            with self._cond:
                picked = None
                while not self._stop:
                    picked = self._pick()
                    if picked is not None:
                        break
                    self._cond.wait()
                if self._stop:
                    return
                client, job = picked
                cap = job.max_spp or self.max_spp
                spp = min(self.first_spp, cap) if job.spp == 0 else min(job.spp, cap - job.spp)
                seed, generation, material, lighting = job.batches, job.generation, job.material, job.lighting
                job.busy = True
            try:
                image = np.asarray(self.render(material, lighting, spp, seed), dtype=np.float32)
                error = None
            except Exception as exc:  # a failed render is reported to the client, not fatal to the server
                image, error = None, f"{type(exc).__name__}: {exc}"
            shown = accum = None
            if error is None:
                # Only the thread holding job.busy writes job.accum and job.spp, so they can be read
                # here; the new frame is published below, denoised, in one step (no raw flash).
                accum = image if job.accum is None else (job.accum * job.spp + image * spp) / (job.spp + spp)
                shown = self._denoised(accum)
            with self._cond:
                job.busy = False
                self._cond.notify_all()  # the job may be picked again by any thread
                current = self._jobs.get(client)
                if current is None or current.generation != generation:
                    self.dropped_batches += 1
                    continue
                if error is not None:
                    current.error = error
                else:
                    current.accum, current.shown = accum, shown
                    current.spp += spp
                    current.batches += 1
                    self.rendered_batches += 1
                current.seconds = time.perf_counter() - current.requested
                self._cond.notify_all()

    def _denoised(self, accum: np.ndarray) -> np.ndarray:
        denoise = self.denoise
        if denoise is None:
            return accum
        try:
            return np.asarray(denoise(accum), dtype=np.float32)
        except Exception as exc:  # a broken denoiser must not take the preview down: raw frames from now on
            with self._cond:
                dropped, self.denoise = self.denoise is not None, None
            if dropped:
                warnings.warn(
                    f"preview denoising failed, showing raw frames: {type(exc).__name__}: {exc}", stacklevel=2
                )
            return accum


def preview_material_renderer(
    geometry: str | Path,
    *,
    width: int = 128,
    height: int = 128,
    cache_dir: Path | None = None,
    variant: str | None = None,
    stimuli: str | Path | None = None,
    workers: int = 1,
    rfilter: str = PREVIEW_RFILTER,
    render_image: RenderImage = render_image,
) -> MaterialRenderer:
    """The :class:`~translucency.stimuli.material_renderer.MaterialRenderer` of the previews of
    ``geometry``: like the stimuli but for the film filter.

    With ``stimuli`` (the manifold's stimulus set) the previews have that set's microfacet
    distribution, and its medium scale when ``geometry`` is the set's own
    (:func:`~translucency.stimuli.material_renderer.scene_options_for_geometry`), so a preview
    looks like the set's images; without it build_scene's defaults. ``cache_dir`` is the folder of
    normalised meshes. Previews are not written to the render cache: every slider move is a new
    material, rendered in small batches, which would fill the disk with images never asked for
    again (the renderer keeps its last few in memory). ``workers`` > 1 renders in that many
    processes (:class:`~translucency.stimuli.material_renderer.MaterialRenderer`'s ``workers``), so
    that as many preview threads can render at once. ``rfilter`` is the film's filter: ``box``
    (per-pixel noise, for :func:`oidn_preview_denoiser`), not the stimuli's ``gaussian``.
    ``render_image`` renders the scene dicts (the renderer's field: a test passes a stand-in).
    """
    if width < 8 or height < 8 or width > 2048 or height > 2048:
        raise EditorError(f"preview size {width}x{height} must be between 8 and 2048 pixels a side")
    settings = {
        "geometry": geometry,
        "resolution": (width, height),
        "spp": 1,
        "variant": variant,
        "geometry_cache_dir": cache_dir,
        "workers": workers,
        "rfilter": rfilter,
        "render_image": render_image,
    }
    if stimuli is not None:
        settings.update(scene_options_for_geometry(stimuli, geometry))
    return MaterialRenderer(**settings)


def mitsuba_preview_renderer(geometry: str | Path, **options: Any) -> RenderFunction:
    """A :data:`RenderFunction` that renders with :func:`preview_material_renderer` (same arguments,
    passed on: one list of options and defaults)."""
    renderer = preview_material_renderer(geometry, **options)

    def render(material: Material, lighting: str, spp: int, seed: int) -> np.ndarray:
        return renderer.render(material, lighting, spp=spp, seed=seed)

    return render
