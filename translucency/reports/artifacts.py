"""What the pipeline's steps hand on: one frozen record per step, returned by its ``run(ctx)``.

The pipeline (:func:`translucency.reports.pipeline.run_pipeline`) puts each step's record into
``ctx.artifacts`` (a :class:`PipelineArtifacts`: one field per record) before the next step runs,
so a step reads only what an earlier step returned, and which step that is follows from the
declarations in :mod:`translucency.reports.plan`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "StimuliArtifacts",
    "MetricsArtifacts",
    "StudyArtifacts",
    "MatchingArtifacts",
    "ManifoldArtifacts",
    "ManifoldStepArtifacts",
    "PipelineArtifacts",
]


@dataclass(frozen=True)
class StimuliArtifacts:
    """What the stimuli step leaves: the rendered stimulus set."""

    #: The stimulus set's folder (``render``'s output).
    dir: Path
    #: The Mitsuba variant it was rendered with.
    variant: str | None = None


@dataclass(frozen=True)
class MetricsArtifacts:
    """What the metrics step leaves: every computed metric's distance matrix (mean over lightings)."""

    #: Metric name -> its distances CSV.
    distances: dict[str, Path] = field(default_factory=dict)
    #: Metric name -> the options it was computed with (``available_metrics``'s), for Table 1.
    options: dict[str, dict[str, Any]] = field(default_factory=dict)
    #: ``{"cubic_root": CSV}`` debiased by the set's noise estimates (empty without them).
    debiased: dict[str, Path] = field(default_factory=dict)


@dataclass(frozen=True)
class StudyArtifacts:
    """What the studies step leaves: the SIMULATED 2AFC study."""

    #: The study folder (``study design``'s output).
    dir: Path
    #: The simulated responses kept by the control-trial filter (CSV).
    responses: Path
    #: Table 1 of the simulated observers (CSV).
    table1: Path
    #: Always True: no person answered (the report labels the section SIMULATED).
    simulated: bool = True
    #: With the Lagunas et al. 2019 data: cubic root's ``AccuracyResult`` on its test split, scored
    #: once (the human step's ceiling table shows it again); None without the data.
    lagunas_cubic_root: Any = None


@dataclass(frozen=True)
class MatchingArtifacts:
    """What the matching step leaves: the metrics against the Lanza et al. 2022 matching data."""

    #: The step's work folder.
    dir: Path
    #: Box-average factor applied to the 512 px images before the metrics.
    downsample: int
    #: Metric names, best r_human first.
    ranking: list[str]
    #: Per metric: ``evaluate_matching_study``'s summary (``r_human``, intervals, ``distances``
    #: computed/cached ...).
    results: dict[str, dict[str, Any]]


@dataclass(frozen=True)
class ManifoldArtifacts:
    """One method's manifold, grid and checks (a field of :class:`ManifoldStepArtifacts`)."""

    #: The method's name (``paper`` or ``toolkit``).
    method: str
    #: Its manifold folder.
    dir: Path
    #: Its grid frame (``interp`` rows at every point, ``invert`` rows where inverted).
    grid: pd.DataFrame
    #: Mean and max leave-one-out normalised Procrustes distance.
    d_p: float
    d_p_max: float
    #: Table 2: geometry -> Mantel r against the reference (empty without other geometries).
    table2: dict[str, float]
    #: Known-material recovery rows of this method (None without ``known``).
    recovery: pd.DataFrame | None = None
    #: The same at ``hires_resolution`` (None without ``known_hires``).
    recovery_hires: pd.DataFrame | None = None
    #: d_P of the manifold from raw (the paper's) and from debiased distances, on the same renders:
    #: ``{"raw": StabilityResult.figures(), "debiased": ...}`` (no ``debiased`` without noise estimates).
    d_p_both: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class ManifoldStepArtifacts:
    """What the manifold step leaves: each method's manifold and, under two methods, the ablation."""

    #: Per method name, in the run's order (the first is the primary).
    methods: dict[str, ManifoldArtifacts]
    #: Per Table 2 geometry, how it was thickness-matched to the reference
    #: (``render_stimulus_set``'s ``thickness_match``; None when it was not).
    thickness_match: dict[str, dict[str, Any] | None] = field(default_factory=dict)
    #: Under ``method="both"``: the ablation table (one row per method variant); else None.
    ablation: pd.DataFrame | None = None

    @property
    def primary(self) -> ManifoldArtifacts:
        """The first method's record."""
        return next(iter(self.methods.values()))


@dataclass(frozen=True)
class PipelineArtifacts:
    """The records the steps have returned so far, one field each (None until its step has run, or
    where that step had nothing to do: the matching step without the matching data).

    The field names are what the steps' declarations (:data:`translucency.reports.plan.STEPS`)
    say they need, use and produce.
    """

    #: stimuli step.
    stimuli: StimuliArtifacts | None = None
    #: metrics step.
    metrics: MetricsArtifacts | None = None
    #: studies step.
    study: StudyArtifacts | None = None
    #: matching step.
    matching: MatchingArtifacts | None = None
    #: manifold step.
    manifold: ManifoldStepArtifacts | None = None
    #: reproduction step: the run's summary (``paper-count.json``'s fields).
    reproduction: dict[str, Any] | None = None
    #: analysis step: the user-study analyses' results (``simulated_trials``, ``matching``,
    #: ``natural`` and with the data ``lanza2021``), as written to its JSON.
    user_study: dict[str, Any] | None = None
