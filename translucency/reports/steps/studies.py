"""Pipeline step: the 2AFC metric study with SIMULATED observers, Table 1, and real-data accuracy.

From the stimulus set of the stimuli step it designs a study on ``config.study_materials``
materials, exports it for MTurk, lets ``config.simulated_participants`` simulated observers answer
(cubic root psychometric function, 20% random clickers), imports and filters their answers and
tabulates every registered metric's accuracy (Table 1's shape; each metric built with the metrics
step's options, so ``learned`` is in it with ``config.metric_weights``), labelled SIMULATED. With
``config.data_dir`` holding ``lagunas2019``, it adds cubic-root accuracy on that real data set's
test split. It returns the study's files (:class:`~translucency.reports.artifacts.StudyArtifacts`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from translucency.analysis.accuracy import triplet_distances, votes_accuracy
from translucency.analysis.agreement import fleiss_kappa_votes
from translucency.metrics import get as get_metric, names as metric_names
from translucency.metrics.matrix import available_metrics
from translucency.reports.artifacts import StudyArtifacts
from translucency.reports.pipeline import PipelineContext
from translucency.studies.triplets.design import DesignSpec, create_study
from translucency.studies.triplets.evaluate import study_agreement, study_table
from translucency.studies.triplets.filtering import filter_responses_file
from translucency.studies.triplets.importer import import_answers
from translucency.studies.io import load_images
from translucency.studies.triplets.lagunas_votes import lagunas2019_votes
from translucency.studies.triplets.mturk import export_mturk
from translucency.studies.triplets.simulate import simulate_study

__all__ = ["run"]

_ORDER = 30


def lagunas_cubic_root(ctx: PipelineContext, folder: Path, scored: Any = None) -> tuple[Any, pd.DataFrame]:
    """Cubic root's accuracy on the Lagunas et al. 2019 test split in ``folder`` (500 bootstrap
    resamples, the run's seed) and the split's votes. ``scored`` is that accuracy as the studies
    step already scored it (:attr:`StudyArtifacts.lagunas_cubic_root`; the human step's ceiling
    table shows it beside the human space), None to score it here."""
    votes, images_dir = lagunas2019_votes(folder, "test")
    if scored is None:
        images = load_images(
            images_dir, pd.unique(votes[["reference", "candidate_a", "candidate_b"]].to_numpy().ravel())
        )
        scored = votes_accuracy(
            triplet_distances(votes, images, get_metric("cubic_root")),
            metric="cubic_root",
            n_boot=500,
            seed=ctx.config.seed,
        )
    return scored, votes


def _lagunas_section(ctx: PipelineContext, data_dir: Path) -> tuple[list[str], Any]:
    """The real-data paragraph and cubic root's accuracy on the Lagunas et al. 2019 test split."""
    r, votes = lagunas_cubic_root(ctx, data_dir / "lagunas2019")
    kappa = fleiss_kappa_votes(votes, raters=2, seed=ctx.config.seed)
    return [
        "**Real data (Lagunas et al. 2019, test split; not simulated).** "
        f"Cubic root on the 100 judged JPEGs (decoded to linear): majority {r.majority:.3f} "
        f"[{r.majority_ci[0]:.3f}, {r.majority_ci[1]:.3f}], raw {r.raw:.3f} [{r.raw_ci[0]:.3f}, {r.raw_ci[1]:.3f}], "
        f"ceiling {r.ceiling:.3f}, over {r.triplets} triplets ({r.ties} tied, left out of majority) and {r.answers} answers "
        "(95% bootstrap over triplets; the set has no participant ids). These are opaque MERL materials, not the "
        "translucent stimuli of the paper: a check of the accuracy code on real crowd answers, not a reproduction of Table 1. "
        f"Agreement (every triplet reduced to 2 answers): Randolph's free-marginal kappa {kappa.randolph:.3f}; Fleiss' kappa "
        f"{kappa.kappa:.3f} is not meaningful here because the data set lists the majority choice first."
    ], r


def _table1_metrics(ctx: PipelineContext) -> dict[str, dict[str, Any]]:
    """Every registered metric, each with the options the metrics step computed it with (that step's,
    or ``available_metrics``'s when it did not run): ``learned`` gets ``config.metric_weights``."""
    usable = ctx.artifacts.metrics.options if ctx.artifacts.metrics is not None else {}
    if not usable:
        usable, _ = available_metrics(ctx.config.data_dir, metric_weights=ctx.config.metric_weights)
    given = {"learned": {"weights": ctx.config.metric_weights}} if ctx.config.metric_weights is not None else {}
    # a metric the metrics step could not compute is tried again (with the run's weights for learned):
    # Table 1 then leaves it out with its own reason
    return {name: dict(usable.get(name) or given.get(name, {})) for name in metric_names()}


def run(ctx: PipelineContext) -> StudyArtifacts:
    """Design, export, simulate, import, filter and tabulate; add the report section."""
    config = ctx.config
    stimuli_dir = ctx.artifacts.stimuli.dir
    work = ctx.work_dir / "study"
    study_dir = work / "design"
    # 4 controls per HIT: with 2, a random clicker passes a 0.75 threshold on one HIT with p = 1/4.
    spec = DesignSpec(answers_per_triplet=5, hit_size=30, controls_per_hit=4, seed=config.seed)
    design = create_study(stimuli_dir, study_dir, materials=config.study_materials, spec=spec)
    export = export_mturk(study_dir, "https://example.org/your-bucket/images/")
    participants = max(int(config.simulated_participants), spec.answers_per_triplet)
    sim = simulate_study(
        study_dir,
        work / "batch_results_SIMULATED.csv",
        metric="cubic_root",
        images_dir=stimuli_dir,
        participants=participants,
        random_fraction=0.2,
        slope=2.0,
        seed=config.seed,
    )
    imported = import_answers(
        study_dir, work / "responses_SIMULATED.csv", batch_results=work / "batch_results_SIMULATED.csv"
    )
    filtered = filter_responses_file(work / "responses_SIMULATED.csv", work / "responses_filtered_SIMULATED.csv")
    table = study_table(
        images=stimuli_dir,
        metrics=_table1_metrics(ctx),
        out_dir=work / "table1",
        responses=work / "responses_filtered_SIMULATED.csv",
        n_boot=200,
        seed=config.seed,
        title="Table 1 (SIMULATED observers)",
    )
    agreement = study_agreement(responses=work / "responses_filtered_SIMULATED.csv")
    skipped = "; ".join(f"{k} ({v})" for k, v in table["skipped"].items())
    paragraphs = [
        "**Everything in this section up to the real-data paragraph comes from SIMULATED observers**, not people: "
        "it shows the study pipeline working end to end (design, MTurk export, answers in MTurk's Batch-results format, "
        "import, control-trial filtering, accuracy), not perceptual results.",
        f"Design: {design['materials']} materials x {len(design['lightings'])} lightings give {design['triplets']} triplets "
        f"(M x C(M-1, 2) per lighting), packed with {design['controls']} control trials into {design['hits']} HITs of "
        f"{design['trials_per_hit']} trials, each HIT answered by {design['answers_per_triplet']} participants. "
        f"The MTurk export has {export['hits']} batch rows with {export['variables']} layout variables.",
        f"Simulated observers: {sim['participants']} workers, {sim['random_clickers']} of them random clickers; attentive ones "
        f"choose candidate a with probability lapse/2 + (1 - lapse) Phi(slope (d_rb - d_ra) / scale) on cubic-root distances "
        f"(slope {sim['slope']}, lapse {sim['lapse']}, scale {sim['scale']:.3g} = the median |d_rb - d_ra|). "
        f"Imported {imported['responses']} answers from {imported['assignments']} assignments; the control filter "
        f"(accuracy >= {filtered['threshold']}) discarded {filtered['discarded']} of {filtered['participants']} participants "
        f"({', '.join(filtered['discarded_ids']) or 'none'}); "
        f"{len(set(filtered['discarded_ids']) & set(sim['random_ids']))} of the {sim['random_clickers']} random clickers "
        f"({', '.join(sim['random_ids']) or 'none'}) were caught.",
        f"Agreement among the kept simulated participants: mean per-triplet agreement {agreement['mean_agreement']:.3f}, "
        f"Fleiss' kappa {agreement['kappa']:.3f}, Randolph's free-marginal kappa {agreement['randolph_kappa']:.3f} "
        f"(on {agreement['kappa_triplets']} triplets reduced to {agreement['kappa_raters']} answers each).",
        "Cubic root wins here by construction: the simulated observers use it. Majority and raw accuracy per lighting; "
        "95% bootstrap intervals in table1.csv (raw: participants resampled; majority: triplets).",
    ]
    if skipped:
        paragraphs.append(f"Metrics left out (could not be computed here): {skipped}.")
    data_dir = Path(config.data_dir) if config.data_dir else None
    lagunas = None
    if data_dir is not None and (data_dir / "lagunas2019").is_dir():
        real, lagunas = _lagunas_section(ctx, data_dir)
        paragraphs.extend(real)
    shown = table["_table"].drop(columns=[c for c in table["_table"].columns if c.endswith(("_low", "_high"))])
    ctx.report.add_section(
        "2AFC metric study (SIMULATED observers): Table 1",
        *paragraphs,
        tables=[
            (
                "table1_simulated",
                shown,
                "Table 1 shape from SIMULATED observers: majority and raw accuracy per lighting",
            )
        ],
        order=_ORDER,
    )
    return StudyArtifacts(
        dir=study_dir,
        responses=work / "responses_filtered_SIMULATED.csv",
        table1=Path(table["csv"]),
        simulated=True,
        lagunas_cubic_root=lagunas,
    )
