"""The whole pipeline, step by step, writing one report folder.

Each step (:data:`~translucency.reports.plan.STEPS`: what it needs, uses and produces) is an area
module whose ``run(ctx: PipelineContext)`` does that area's work in ``ctx.work_dir``, adds its
sections to ``ctx.report`` and returns the record it produces
(:mod:`translucency.reports.artifacts`), which the pipeline hands on in ``ctx.artifacts``.
``translucency demo`` runs it on the small built-in configuration; ``translucency report`` on a
configuration of the user's choice.
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from .._io import RUN_MARKER, mark_run_started, write_provenance
from ..errors import TranslucencyError
from ..manifold.defaults import N_NEIGHBORS
from ..stimuli import defaults as stimulus_defaults

# The methods and the Method section's prose live in their own modules; their names stay importable from here.
from .artifacts import (
    ManifoldArtifacts,
    ManifoldStepArtifacts,
    MatchingArtifacts,
    MetricsArtifacts,
    PipelineArtifacts,
    StimuliArtifacts,
    StudyArtifacts,
)
from .methods import METHODS, PAPER_METHOD, TOOLKIT_METHOD, Method, methods_of
from .ops import PIPELINE_OPS, PipelineOps
from .plan import METRIC_STEPS, STEP_NAMES, STEPS, Step, order_steps, select_steps
from .presets import PAPER_SCALE, REPORT_DEFAULTS, SCALES, TOOLKIT_PAPER_RESOLUTION
from .prose import DEPARTURES, PAPER_SILENT, method_section
from .report import Report

__all__ = [
    "PipelineConfig",
    "PipelineContext",
    "PipelineArtifacts",
    "PipelineOps",
    "ManifoldArtifacts",
    "ManifoldStepArtifacts",
    "MetricsArtifacts",
    "StimuliArtifacts",
    "StudyArtifacts",
    "MatchingArtifacts",
    "Step",
    "STEPS",
    "STEP_NAMES",
    "select_steps",
    "DEMO_CONFIG",
    "PAPER_CONFIG",
    "configure",
    "check_config",
    "metric_weights_record",
    "run_pipeline",
    "Method",
    "METHODS",
    "PAPER_METHOD",
    "TOOLKIT_METHOD",
    "DEPARTURES",
    "PAPER_SILENT",
    "methods_of",
    "method_section",
]


@dataclass(frozen=True)
class PipelineConfig:
    """Scale and inputs of a pipeline run.

    ``materials`` materials are rendered on ``geometry`` under ``lightings`` at ``resolution`` and
    ``spp``; ``study_materials`` of them form the 2AFC study. ``data_dir``, when given, points at
    the real data sets (``lagunas2019``, ``lanza2021_dynamic``, ``meshes``) whose analyses are added.
    ``method`` picks the choices of :data:`PAPER_METHOD`, :data:`TOOLKIT_METHOD` or both (then
    one set of renders feeds both and an ablation table is written); ``neighbors`` is the Isomap
    neighbours of both (the paper's 5 by default). ``scheduler`` is a dask.distributed address for
    the renders, the grid's inversions and the noise-free judgements (the workers must see
    ``cache_dir`` and the work folder; the known materials are recovered in this process).
    ``known`` is the number of known materials (another Halton seed than the set's) that each
    method's inverse rendering recovers, for the paper's parameter MAE and image error (0: none;
    :func:`translucency.manifold.recovery.recover_known`); ``known_hires`` of the same materials are also
    recovered from targets at ``hires_resolution`` px (the paper's 512 beside its 128; 0: none).
    ``invert_points`` caps the grid points that are inverse-rendered per method (spread evenly
    over the grid, :func:`translucency.manifold.grid.spread_indices`; None: all); Eq. 5 is
    evaluated at every point. ``envmap`` is a lat-long HDR map lighting the stimuli, Table 2's
    renders and the manifold step's (evaluations, inversions, the judge) instead of the procedural
    sky. ``noise_target`` (with ``max_spp``) adds samples to every
    stimulus above that noise ratio (:mod:`translucency.stimuli.noise_target`; ``spp`` is then the
    first batch). ``judge_spp`` > 0 judges Figure 3 again without render noise (the reproduction
    step: the debiased estimator at that spp, ``judge_seeds`` fresh seeds per point). ``sessions``
    is a ``study export-sessions`` folder whose logs the analysis step reads (fine-tuning share).
    ``metric_weights`` is the ``learned`` metric's weights file (``study learn-metric``'s
    weights.json): with it the metrics, studies and matching steps compute ``learned`` beside the
    other metrics; without it they name it as not computed.
    """

    materials: int = REPORT_DEFAULTS["materials"]
    study_materials: int = 6
    geometry: str = stimulus_defaults.GEOMETRY
    lightings: tuple[str, ...] = stimulus_defaults.LIGHTING_NAMES  # every rig
    resolution: int = REPORT_DEFAULTS["resolution"]
    spp: int = REPORT_DEFAULTS["spp"]
    seed: int = 1
    variant: str | None = None
    cache_dir: Path | None = None
    data_dir: Path | None = None
    generality_geometries: tuple[str, ...] = ("sphere", "cube")
    grid_size: int = 4
    invert: bool = False
    simulated_participants: int = 12
    neighbors: int = N_NEIGHBORS
    label: str = "demo"
    method: str = "toolkit"
    scheduler: str | None = None
    invert_points: int | None = None
    known: int = REPORT_DEFAULTS["known"]
    known_hires: int = 0
    hires_resolution: int = 512
    envmap: Path | None = None
    noise_target: float | None = None
    max_spp: int | None = None
    judge_spp: int = 0
    judge_seeds: int = 2
    sessions: Path | None = None
    metric_weights: Path | None = None

    def __post_init__(self) -> None:
        methods_of(self.method)
        for name in ("materials", "resolution", "spp", "grid_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise TranslucencyError(f"{name}={value!r} must be a positive integer")
        if self.invert_points is not None and (
            isinstance(self.invert_points, bool) or not isinstance(self.invert_points, int) or self.invert_points < 1
        ):
            raise TranslucencyError(f"invert_points={self.invert_points!r} must be a positive integer or None")
        if isinstance(self.known, bool) or not isinstance(self.known, int) or self.known < 0:
            raise TranslucencyError(f"known={self.known!r} must be a non-negative integer")
        if self.known and not self.invert:
            raise TranslucencyError(f"known={self.known} recovers materials by inverse rendering: turn invert on")
        if (
            isinstance(self.hires_resolution, bool)
            or not isinstance(self.hires_resolution, int)
            or self.hires_resolution < 8
        ):
            raise TranslucencyError(f"hires_resolution={self.hires_resolution!r} must be an integer of at least 8")
        for name in ("judge_spp", "judge_seeds", "known_hires"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise TranslucencyError(f"{name}={value!r} must be a non-negative integer")
        if self.known_hires > self.known:
            raise TranslucencyError(
                f"known_hires={self.known_hires} recovers the first of the known={self.known} materials again at "
                f"{self.hires_resolution} px: it cannot exceed known"
            )
        if self.judge_spp and (self.judge_spp < 2 or self.judge_seeds < 2):
            raise TranslucencyError(
                f"judge_spp={self.judge_spp}, judge_seeds={self.judge_seeds}: a judgement renders two "
                "halves (judge_spp >= 2) with at least two seeds (a standard error needs two)"
            )

    @property
    def methods(self) -> tuple[Method, ...]:
        """The :class:`Method` objects this run uses."""
        return methods_of(self.method)

    @property
    def distribution(self) -> str:
        """The distribution of the renders (the methods share them, so they must agree)."""
        found = {m.distribution for m in self.methods}
        if len(found) > 1:
            raise TranslucencyError(
                f"methods {self.method} disagree on the distribution ({', '.join(sorted(found))}): "
                "they cannot share renders"
            )
        return found.pop()


DEMO_CONFIG = PipelineConfig()

#: The paper's sizes (:data:`~.presets.PAPER_SCALE`) and a 12 x 12 grid.
PAPER_CONFIG = PipelineConfig(
    **PAPER_SCALE,
    study_materials=16,
    generality_geometries=("sphere", "cube"),
    grid_size=12,
    invert=True,
    simulated_participants=60,
    label="paper",
    method="paper",
)


#: The paper's geometries (Table 2), found under ``data_dir/meshes`` when the data sets are given.
PAPER_MESHES = {"reference": "lucy.obj", "others": ("armadillo.obj", "bunny.obj")}


def configure(scale: str = "demo", *, data_dir: str | os.PathLike | None = None, **overrides: Any) -> PipelineConfig:
    """The configuration of a pipeline run: ``scale`` ``demo`` or ``paper``, then ``overrides``
    (``None`` values are ignored).

    At paper scale or under the paper's method, with ``data_dir`` holding ``meshes/lucy.obj``, the
    reference geometry is Lucy and Table 2 compares it with the Armadillo, the Bunny, the sphere
    and the cube, as in the paper; explicit ``geometry`` / ``generality_geometries`` overrides win.
    The paper scale runs the paper's method unless ``method`` says otherwise; with
    ``method="toolkit"`` its stimuli are :data:`TOOLKIT_PAPER_RESOLUTION` px instead of 512.
    """
    if scale not in SCALES:
        raise TranslucencyError(f"unknown scale {scale!r}: use demo or paper")
    config = PAPER_CONFIG if scale == "paper" else DEMO_CONFIG
    changes = {k: v for k, v in overrides.items() if v is not None}
    if data_dir is not None:
        if not Path(data_dir).is_dir():  # else the steps that need it would be skipped without a word
            raise TranslucencyError(
                f"--data {data_dir} not found: give the folder with the real data sets "
                "(lagunas2019, lanza2021_dynamic, meshes), or leave --data out"
            )
        changes["data_dir"] = Path(data_dir)
        meshes = Path(data_dir) / "meshes"
        method = changes.get("method", config.method)
        # The paper's geometries at paper scale, and whenever the paper's method runs.
        if (scale == "paper" or method in ("paper", "both")) and (meshes / PAPER_MESHES["reference"]).is_file():
            changes.setdefault("geometry", str(meshes / PAPER_MESHES["reference"]))
            others = tuple(str(meshes / m) for m in PAPER_MESHES["others"] if (meshes / m).is_file())
            changes.setdefault("generality_geometries", others + ("sphere", "cube"))
    if scale == "paper" and changes.get("method") == "toolkit":
        # The toolkit's paper-scale stimuli: 128 px (docs/reproduction-history.md: above 128 px the manifold
        # moves less than leaving one material out); the paper's method keeps its 512.
        changes.setdefault("resolution", TOOLKIT_PAPER_RESOLUTION)
    return replace(config, **changes)


class PhaseClock:
    """Wall seconds of the named parts of the steps (``clock("Table 2 renders")`` as a context
    manager), exclusive: a part entered inside another is counted once, in the inner part, so the
    totals add up to at most the steps' wall time. Parts that only read what an earlier invocation
    computed cost next to nothing, so a resumed run's totals are what it computed."""

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self.totals: dict[str, float] = {}
        self._clock = clock
        self._inner: list[float] = []

    @contextmanager
    def __call__(self, phase: str) -> Iterator[None]:
        t0 = self._clock()
        self._inner.append(0.0)
        try:
            yield
        finally:
            elapsed = self._clock() - t0
            inner = self._inner.pop()
            self.totals[phase] = round(self.totals.get(phase, 0.0) + elapsed - inner, 3)
            if self._inner:
                self._inner[-1] += elapsed


@dataclass
class PipelineContext:
    """What the steps share: the config, the work folder, the report and the artifacts so far."""

    config: PipelineConfig
    work_dir: Path
    report: Report
    artifacts: PipelineArtifacts = field(default_factory=PipelineArtifacts)
    timings: dict[str, float] = field(default_factory=dict)
    #: Seconds of the parts of the steps that time theirs (the manifold and reproduction steps).
    phases: PhaseClock = field(default_factory=PhaseClock)
    #: Progress bars of the long work (renders, distances, grid points): None = when stderr is a terminal.
    show_progress: bool | None = None
    #: What the steps render, fit and recover with (the real functions; a test passes fakes).
    ops: PipelineOps = PIPELINE_OPS


def check_config(config: PipelineConfig, steps: Sequence[Step] = STEPS) -> None:
    """Refuse, before anything is rendered or written, a configuration the steps cannot finish.

    Raises
    ------
    TranslucencyError
        Fewer materials than the manifold and its leave-one-out stability check need (neighbours + 2,
        and at least 4 for a hull), more study materials than materials, a bad count, an
        ``envmap`` that is not a file, or ``metric_weights`` that is not a readable weights file or that
        no step would use.
    """
    if config.metric_weights is not None:
        from ..metrics.io import read_channel_weights

        names = [step.name for step in steps]
        if not set(names) & set(METRIC_STEPS):
            raise TranslucencyError(
                f"--metric-weights {config.metric_weights}: none of the steps {','.join(names)} computes image metrics; "
                f"add {' or '.join(METRIC_STEPS)} to --steps, or drop --metric-weights"
            )
        read_channel_weights(config.metric_weights)  # one line naming the file when it is missing or damaged
    if config.envmap is not None and not Path(config.envmap).is_file():
        raise TranslucencyError(f"--envmap {config.envmap}: no such file")
    k, m = int(config.neighbors), int(config.materials)
    if k < 1:
        raise TranslucencyError(f"--neighbors {k} must be at least 1")
    need = max(4, k + 2)  # leave-one-out stability fits Isomap to M - 1 materials with k < M - 1
    if m < need:
        raise TranslucencyError(
            f"--count {m} is too few for --neighbors {k}: the manifold's leave-one-out stability check needs "
            f"at least {need} materials; use --count {need} or more"
            + (f", or --neighbors {m - 2} or fewer" if m - 2 >= 1 else "")
        )
    if int(config.study_materials) > m:
        raise TranslucencyError(
            f"the 2AFC study uses {config.study_materials} materials but only {m} are rendered: "
            f"use --count {config.study_materials} or more"
        )


def metric_weights_record(config: PipelineConfig) -> dict[str, Any]:
    """``{"metric_weights": path, "metric_weights_sha256": hex}`` of the run's learned weights ({} without):
    the path can be rewritten in place (``study learn-metric`` does), the hash says which weights were used."""
    if config.metric_weights is None:
        return {}
    from ..metrics.learned import file_sha256

    return {"metric_weights": str(config.metric_weights), "metric_weights_sha256": file_sha256(config.metric_weights)}


def _handed_on(artifacts: PipelineArtifacts, step: Step, record: Any) -> PipelineArtifacts:
    """``artifacts`` with ``step``'s ``record`` in the field it declares it produces.

    Raises
    ------
    TranslucencyError
        A step that declares no product returned one (its declaration is wrong).
    """
    if step.produces is None:
        if record is not None:
            raise TranslucencyError(f"the {step.name} step returned a {type(record).__name__} but declares no product")
        return artifacts
    return replace(artifacts, **{step.produces: record})


def run_pipeline(
    config: PipelineConfig,
    out_dir: str | os.PathLike,
    *,
    steps: Sequence[Step] = STEPS,
    show_progress: bool | None = None,
    log: Any = None,
    phases: PhaseClock | None = None,
    timings: dict[str, float] | None = None,
    ops: PipelineOps = PIPELINE_OPS,
) -> dict[str, Any]:
    """Run ``steps`` and write the report into ``out_dir`` (work files under ``out_dir/work``).

    ``phases`` and ``timings`` are the caller's records of the timed parts and of the finished steps'
    seconds (default: new ones), which it can still read when a step fails or the run is stopped.
    ``ops`` is what the steps render, fit and recover with (:class:`~translucency.reports.ops.PipelineOps`).

    The configuration and the steps are checked first (:func:`check_config`, and
    :func:`~translucency.reports.plan.order_steps`, which also puts a step after those that
    produce what it needs or uses), so a run that cannot finish fails before anything is created. Each step prints a line when it starts and ends on ``log``
    (default stderr), and the long work inside shows progress bars with a time-left estimate when
    stderr is a terminal (``show_progress``). A step that fails leaves an ``index.html`` and
    ``index.md`` with the sections done so far and the error, then the error is raised.
    """
    steps = order_steps(steps)
    check_config(config, steps)
    log = sys.stderr if log is None else log
    out = Path(out_dir)
    report = Report(out, title=f"translucency report ({config.label}, method {config.method})")
    ctx = PipelineContext(
        config=config,
        work_dir=out / "work",
        report=report,
        show_progress=show_progress,
        phases=PhaseClock() if phases is None else phases,
        timings={} if timings is None else timings,
        ops=ops,
    )
    ctx.work_dir.mkdir(parents=True, exist_ok=True)
    mark_run_started(out, default="report")
    title, paragraphs, tables = method_section(config)
    report.add_section(title, *paragraphs, tables=tables, order=5)
    started = time.perf_counter()
    for n, step in enumerate(steps, start=1):
        name = step.name
        print(f"translucency: step {n}/{len(steps)} {name}: {step.label} ...", file=log, flush=True)
        t0 = time.perf_counter()
        try:
            record = step.runner()(ctx)
            ctx.artifacts = _handed_on(ctx.artifacts, step, record)
        except BaseException as exc:
            report.add_section(
                "Run failed",
                f"Step {n} of {len(steps)} (`{name}`) failed after {time.perf_counter() - t0:.1f} s: {exc}",
                "Steps done before it: "
                + (", ".join(f"{k} ({v:.1f} s)" for k, v in ctx.timings.items()) or "none")
                + ".",
                order=-1,
            )
            report.write()
            raise
        ctx.timings[name] = round(time.perf_counter() - t0, 2)
        print(
            f"translucency: step {n}/{len(steps)} {name} done in {ctx.timings[name]:.1f} s "
            f"({time.perf_counter() - started:.0f} s so far)",
            file=log,
            flush=True,
        )
    report.add_section(
        "Run",
        "Seconds per step: " + ", ".join(f"{k} {v:.1f}" for k, v in ctx.timings.items()) + ".",
        order=1000,
    )
    index = report.write()
    config_record = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(config).items()}
    write_provenance(
        out,
        config=config_record,
        seeds={"seed": config.seed},
        variant=ctx.artifacts.stimuli.variant if ctx.artifacts.stimuli is not None else None,
        extra=metric_weights_record(config),
    )
    (out / RUN_MARKER).unlink(missing_ok=True)
    result = {
        "out": str(out),
        "report": str(index),
        "seconds": ctx.timings,
        "phase_seconds": dict(ctx.phases.totals),
        "sections": len(report.sections),
        "method": config.method,
    }
    if ctx.artifacts.manifold is not None and ctx.artifacts.manifold.ablation is not None:
        result["ablation"] = ctx.artifacts.manifold.ablation.to_dict(orient="records")
    return result
