"""The editor's web app (FastAPI): manifold navigation, slider baseline, preview, exports, the study.

``translucency serve --manifold MDIR`` serves the editor (``/``: manifold navigation with fine-tune
sliders; ``/sliders``: the four-slider baseline); ``translucency serve --user-study CONFIG`` runs the
editing study of :mod:`translucency.studies.editing` (``/study`` for participants, ``/admin`` with
the admin token). The page is plain HTML, JavaScript and canvas served from ``static/``: nothing is
fetched from the internet.

This module wires the app: :func:`create_app` builds the :class:`~.settings.EditorSettings` and
mounts the routers of :mod:`.routes_common` (static files, the manifold's field, inset and
parameters, the preview), :mod:`.routes_editor` (pages, exports) or :mod:`.routes_study` (the
study, whose rules live in :class:`~translucency.studies.editing.service.EditingStudyService`).
The images are drawn in :mod:`.views`; the preview renders in
:class:`~translucency.editor.preview.PreviewWorker` (one render thread, progressive); study events
are validated, then committed to SQLite before the reply.
"""

from __future__ import annotations

import contextlib
import threading
from pathlib import Path
from typing import Any, AsyncIterator, Callable, Sequence

import numpy as np
from fastapi import FastAPI

from .._web import BodyLimit, admin_token_problem
from ..errors import EditorError, InputFileError, TranslucencyError
from ..images import read_image
from ..manifold.io import manifold_stimuli_dir
from ..manifold.model import load_manifold
from ..stimuli.lighting import LIGHTINGS
from ..stimuli.material_renderer import scene_options_for_geometry
from ..stimuli.materials import Material
from ..stimuli.scene import DEFAULT_RFILTER
from ..stimuli.workers import check_workers
from ..studies.editing import EditingStudyConfig, SessionLog, load_editing_study
from ..studies.editing.service import EditingStudyService, start_point
from . import routes_common, routes_editor, routes_study
from .arguments import SESSION_COOKIE
from .defaults import PREVIEW_GEOMETRY, PREVIEW_SIZE, PREVIEW_SPP
from .colour import ColourPreviews
from .preview import (
    PREVIEW_RFILTER,
    PreviewWorker,
    RenderFunction,
    encode_png,
    mitsuba_preview_renderer,
    oidn_preview_denoiser,
)
from .settings import EditorSettings
from .views import STATIC_DIR, ManifoldImages, ManifoldView, field_png, sample_thumbnails

__all__ = ["create_app", "STATIC_DIR", "SESSION_COOKIE", "EditorSettings", "field_png", "sample_thumbnails"]


def offered_lightings(model_lightings: Sequence[str]) -> tuple[str, ...]:
    """The lightings the editor offers: the model's lighting rigs
    (:data:`translucency.stimuli.lighting.LIGHTINGS`) in the model's order, else all the model's.

    >>> offered_lightings(["back", "envmap", "front"])
    ('back', 'front')
    >>> offered_lightings(["envmap"])
    ('envmap',)
    """
    return tuple(l for l in model_lightings if l in LIGHTINGS) or tuple(model_lightings)


class _Renderers:
    """``render_for(geometry)``: one renderer per geometry, made on first use, at most ``slots``
    renders at once (the preview threads and the study's target and error renders share them: one
    slot per render process)."""

    def __init__(self, make: Callable[[str], RenderFunction], slots: int = 1) -> None:
        self.make, self.lock, self.made = make, threading.BoundedSemaphore(slots), {}

    def __call__(self, geom: str) -> RenderFunction:
        if geom not in self.made:
            inner = self.make(geom)

            def locked(material: Material, lighting: str, spp: int, seed: int) -> np.ndarray:
                with self.lock:
                    return inner(material, lighting, spp, seed)

            self.made[geom] = locked
        return self.made[geom]

    def dispatch(self, material: Material, scene: str, spp: int, seed: int) -> np.ndarray:
        """The preview worker's renderer: ``scene`` is ``<geometry>|<lighting>``."""
        geom, _, lighting = scene.rpartition("|")
        return self(geom)(material, lighting, spp, seed)


def create_app(
    *,
    manifold_dir: str | Path | None = None,
    user_study_config: str | Path | None = None,
    db_path: str | Path | None = None,
    admin_token: str,
    geometry: str | Path = PREVIEW_GEOMETRY,
    cache_dir: str | Path | None = None,
    preview_size: int = PREVIEW_SIZE,
    preview_spp: int = PREVIEW_SPP,
    first_spp: int = 4,
    renderer: Callable[[str], RenderFunction] | None = None,
    model: ManifoldView | None = None,
    warm_up: bool = True,
    workers: int | None = 1,
) -> "FastAPI":
    """The FastAPI app of ``translucency serve --manifold`` / ``--user-study``.

    Parameters
    ----------
    manifold_dir : path, optional
        Serve the editor on this manifold folder.
    user_study_config : path, optional
        Run the editing study of this TOML file (its ``manifold`` is navigated).
    db_path : path, optional
        Study session log (default: ``<config stem>.sqlite`` next to the config).
    admin_token : str
        Needed by ``/admin`` and its exports (``?token=`` or header ``X-Admin-Token``).
    geometry : str or path, default="statue"
        Editor preview geometry (the study uses its config's).
    cache_dir : path, optional
        Geometry cache and rendered study targets (default: next to the db, or none).
    preview_size, preview_spp, first_spp : int
        Editor preview resolution and progressive spp (the study uses its config's).
    renderer : callable, optional
        ``renderer(geometry) -> RenderFunction`` (default: Mitsuba through the stimuli pipeline);
        tests pass a cheap one.
    model : ManifoldView, optional
        An already loaded manifold (default: ``load_manifold(manifold_dir)``).
    warm_up : bool, default=True
        Render one tiny preview at start so that the first user frame does not pay for Mitsuba's
        start-up.
    workers : int or None, default=1
        Previews (and a study's renders) that render at once, each in its own one-thread render
        process when more than 1; None: the machine's cores (``serve --workers``' default).

    Raises
    ------
    EditorError, StudyError, InputFileError
        Neither or both of manifold_dir and user_study_config, or a bad folder/config.
    """
    first_spp, workers = _checked_options(
        manifold_dir=manifold_dir,
        user_study_config=user_study_config,
        admin_token=admin_token,
        preview_size=preview_size,
        preview_spp=preview_spp,
        first_spp=first_spp,
        workers=workers,
    )
    study = db = None
    preview_height = preview_size
    if user_study_config is not None:
        study = load_editing_study(user_study_config)
        manifold_dir = study.manifold
        db = Path(db_path) if db_path is not None else study.path.with_suffix(".sqlite")
        if cache_dir is None:
            cache_dir = db.parent / f"{db.stem}-cache"
        geometry = study.geometry
        preview_size, preview_height, preview_spp, first_spp = study.width, study.height, study.spp, study.first_spp
    manifold_dir = Path(manifold_dir)
    cache_dir = Path(cache_dir) if cache_dir else None
    if model is None:
        model = _load_model(manifold_dir)
    lightings = offered_lightings(model.lightings)
    stimuli = _stimulus_set_of(manifold_dir)
    # The editor's Mitsuba previews are box-filtered and denoised; a study keeps the film its
    # targets and protocol were made with, and a caller's renderer is shown as it renders.
    denoised = renderer is None and study is None
    rfilter = PREVIEW_RFILTER if denoised else DEFAULT_RFILTER
    renderers = _Renderers(
        renderer or _mitsuba_renderers(preview_size, preview_height, cache_dir, stimuli, workers, rfilter),
        slots=workers,
    )
    service, target_pngs = None, {}
    if study is not None:
        service, target_pngs = _open_study(study, db, model, lightings, renderers, cache_dir, stimuli)
    worker = PreviewWorker(
        renderers.dispatch,
        first_spp=first_spp,
        max_spp=preview_spp,
        threads=workers,
        denoise=oidn_preview_denoiser() if denoised else None,
    )
    s = EditorSettings(
        model=model,
        manifold_dir=manifold_dir,
        admin_token=admin_token,
        geometry=str(geometry),
        lightings=lightings,
        worker=worker,
        preview_size=preview_size,
        images=ManifoldImages(model),
        study_service=service,
        target_pngs=target_pngs,
        colour=ColourPreviews(worker) if service is None else None,
    )
    return _app(s, warm_up)


def _checked_options(
    *,
    manifold_dir: str | Path | None,
    user_study_config: str | Path | None,
    admin_token: str,
    preview_size: int,
    preview_spp: int,
    first_spp: int,
    workers: int | None,
) -> tuple[int, int]:
    """Raise an :class:`EditorError` for bad options; the first spp clipped to 1..preview_spp and the workers."""
    if (manifold_dir is None) == (user_study_config is None):
        raise EditorError("give exactly one of --manifold MDIR or --user-study CONFIG")
    problem = admin_token_problem(admin_token)
    if problem:
        raise EditorError(problem)
    if not (8 <= preview_size <= 2048) or not (1 <= preview_spp <= 1 << 16):
        raise EditorError(f"preview size {preview_size} must be in 8..2048 and preview spp {preview_spp} in 1..65536")
    first_spp = max(1, min(first_spp, preview_spp))
    try:
        workers = check_workers(workers)
    except TranslucencyError as exc:
        raise EditorError(str(exc)) from None
    return first_spp, workers


def _load_model(manifold_dir: Path) -> ManifoldView:
    """The manifold of ``manifold_dir``, or an :class:`InputFileError` when the folder is missing."""
    if not manifold_dir.is_dir():
        raise InputFileError(f"manifold folder {manifold_dir} not found (build it with 'translucency manifold build')")
    return load_manifold(manifold_dir)


def _mitsuba_renderers(
    width: int, height: int, cache_dir: Path | None, stimuli: Path | None, workers: int, rfilter: str
) -> Callable[[str], RenderFunction]:
    """The default ``renderer(geometry)``: Mitsuba previews through the stimuli pipeline."""
    return lambda geom: mitsuba_preview_renderer(
        geom, width=width, height=height, cache_dir=cache_dir, stimuli=stimuli, workers=workers, rfilter=rfilter
    )


def _app(s: EditorSettings, warm_up: bool) -> "FastAPI":
    """The FastAPI app on settings ``s``: body limit, error handlers, and the editor's or the study's routes."""
    app = FastAPI(
        title="translucency editor", docs_url=None, redoc_url=None, openapi_url=None, lifespan=_lifespan(s, warm_up)
    )
    app.add_middleware(BodyLimit, error_key="detail")
    app.state.editor = s
    routes_common.install_error_handlers(app)
    app.include_router(routes_common.router)
    app.include_router(routes_editor.router if s.study_service is None else routes_study.router)
    return app


def _stimulus_set_of(manifold_dir: Path) -> Path | None:
    """The stimulus set the manifold was built from, when its folder records one that exists
    (previews, targets and the export's errors then render its scene); None otherwise."""
    try:
        return manifold_stimuli_dir(manifold_dir)
    except TranslucencyError:
        return None


def _open_study(
    study: EditingStudyConfig,
    db: Path,
    model: ManifoldView,
    lightings: tuple[str, ...],
    renderers: _Renderers,
    cache_dir: Path | None,
    stimuli: Path | None,
) -> tuple[EditingStudyService, dict[tuple[str, str], bytes]]:
    """The running study and the PNG of every target image it shows (rendered when missing)."""
    # Opened once the manifold is loaded: the log accepts only the lightings the editor shows.
    log = SessionLog(db, study, lightings=lightings)
    geometries = dict.fromkeys([study.geometry, study.training.geometry, *(t.geometry for t in study.targets)])
    scene_options = {str(g): scene_options_for_geometry(stimuli, g) for g in geometries if g} if stimuli else {}
    service = EditingStudyService(
        log, model, cache_dir=cache_dir, render_lock=renderers.lock, scene_options=scene_options
    )
    try:
        paths = service.prepare_targets(renderers)
        return service, {key: encode_png(read_image(path)) for key, path in paths.items()}
    except BaseException:
        log.close()
        raise


def _lifespan(s: EditorSettings, warm_up: bool) -> Callable[[Any], contextlib.AbstractAsyncContextManager[None]]:
    @contextlib.asynccontextmanager
    async def lifespan(app: Any) -> AsyncIterator[None]:
        s.worker.start()
        if warm_up:
            # Mitsuba's first render of a scene pays for loading and kernel compilation (seconds on
            # the statue), and OIDN's first call loads its model (about 3 s here): do both now,
            # once per lighting, so that a user's first frame is quick.
            material = s.model.parameters_at(start_point(s.model))
            for lighting in s.lightings:
                s.worker.request(
                    f"__warm_up_{lighting}", material, f"{s.geometry}|{lighting}", max_spp=s.worker.first_spp
                )
        try:
            yield
        finally:
            s.worker.close()
            if s.log is not None:
                s.log.close()

    return lifespan
