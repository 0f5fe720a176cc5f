"""Pipeline step: the editing-study statistics and Figures 7 and 11.

Figures 7 and 11 are drawn from a SIMULATED editing study
(:func:`translucency.studies.trials.simulated_editing_trials`, seeded with the pipeline's seed),
labelled "simulated" everywhere: the paper's own sessions are not public. When
``ctx.config.data_dir`` holds ``lanza2021_dynamic``, the same analysis runs on those real logged
sessions (static vs dynamic targets) and adds a table and a figure.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import pandas as pd

from translucency._io import ensure_writable_dir, hash_files, write_provenance
from translucency.analysis.user_study import analyze_user_study
from translucency.reports.pipeline import PipelineContext
from translucency.reports.user_study import figure_7, figure_11, save_figure, statistics_table
from translucency.reports.user_study_analysis import analysis_figure, fine_tuning_from_files
from translucency.studies.lanza_sessions import find_lanza2021_raw_dir, read_lanza2021
from translucency.studies.trials import simulated_editing_trials, write_trials

__all__ = ["run"]

_ORDER = 70


def _describe(result) -> str:
    parts = []
    for _, r in result.anova.iterrows():
        parts.append(
            f"{r['dv']}: F({r['df1']:g}, {r['df2']:g}) = {r['F']:.2f}, p = {r['p']:.3g} "
            f"(Bonferroni {r['p_bonferroni']:.3g}), partial eta^2 = {r['eta2_partial']:.2f}"
        )
    for _, r in result.wilcoxon.iterrows():
        parts.append(
            f"{r['dv']} ({r['condition_a']} - {r['condition_b']}): W = {r['W']:g}, z = {r['z']:.2f}, "
            f"p = {r['p']:.3g}, {r['n_pairs']} pairs, rank-biserial r = {r['rbc']:.2f}"
        )
    return "; ".join(parts) + "."


def _simulated_section(ctx: PipelineContext, out: Path, seed: int) -> tuple[dict, list[Path]]:
    """Figures 7 and 11 and their section from the simulated study; the record and input files."""
    trials = simulated_editing_trials(participants=16, natural_participants=10, seed=seed)
    trials_path = write_trials(out / "simulated_trials.csv", trials)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        matching = analyze_user_study(trials, task="matching")
        natural = analyze_user_study(trials, task="natural")
    _save_simulated_figures(ctx, matching, natural)
    tests = [("matching", matching), ("natural", natural)]
    table = pd.concat([statistics_table(r.anova, r.wilcoxon).assign(task=task) for task, r in tests], ignore_index=True)
    table = table[["task", *[c for c in table.columns if c != "task"]]]
    descriptives = pd.concat([r.descriptives.assign(task=task) for task, r in tests], ignore_index=True)
    descriptives = descriptives[["task", *[c for c in descriptives.columns if c != "task"]]]
    ctx.report.add_section(
        "Editing study (simulated): Figures 7 and 11",
        "The paper's editing-study sessions are not public, so these figures come from a simulated "
        f"study (seed {seed}) shaped like Section 5.2: 16 participants, manifold vs sliders, 4 targets "
        "x 2 lightings per interface in the matching task; 10 of them, 4 targets, in the natural task. "
        "The simulation builds in a lower error and a higher satisfaction for the manifold interface; "
        "nothing here is a finding.",
        "Error and time: repeated-measures ANOVA (statsmodels AnovaRM) on per-subject means, "
        "Bonferroni over the variables; satisfaction: Wilcoxon signed-rank on trial pairs matched by "
        "target and lighting. Points: 95% t-based confidence intervals of the per-subject means; grey: "
        "each participant.",
        "Matching (simulated): " + _describe(matching),
        "Natural (simulated): " + _describe(natural),
        tables=[
            ("user_study_tests_simulated", table, "Editing-study tests (simulated data)"),
            ("user_study_descriptives_simulated", descriptives, "Per-condition descriptives (simulated data)"),
        ],
        figures=[
            (
                "figure7_matching_simulated.png",
                "Figure 7 (simulated data): matching task, time, error and satisfaction per interface",
            ),
            (
                "figure11_natural_simulated.png",
                "Figure 11 (simulated data): natural task, time and satisfaction per interface",
            ),
        ],
        order=_ORDER,
    )
    record = {"simulated_trials": str(trials_path), "matching": matching.to_dict(), "natural": natural.to_dict()}
    return record, [trials_path]


def _save_simulated_figures(ctx: PipelineContext, matching, natural) -> None:
    """Draw and save Figure 7 (matching task) and Figure 11 (natural task) of the simulated study."""
    note = "SIMULATED data (16 simulated participants, 10 of them in the natural task), not the paper's sessions"
    for draw, result, title, filename in (
        (figure_7, matching, "Figure 7 (simulated): matching task", "figure7_matching_simulated.png"),
        (figure_11, natural, "Figure 11 (simulated): natural task", "figure11_natural_simulated.png"),
    ):
        fig = analysis_figure(result, title=title, draw=draw, note=note)
        save_figure(fig, ctx.report.figure_path(filename))


def _lanza_section(ctx: PipelineContext, lanza_dir: Path, record: dict, inputs: list[Path]) -> None:
    """The same analysis on the real lanza2021 sessions: a figure, a section, record and inputs."""
    # Read in place; the unlicensed data (and tables derived from it row by row) is not copied out.
    lanza = read_lanza2021(lanza_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        real = analyze_user_study(lanza, conditions=("static", "dynamic"))
    fig = analysis_figure(
        real,
        dvs=["time_s", "error", "satisfaction"],
        labels={"error": "|estimate - target| (log2 density)", "satisfaction": "confidence (1-7)"},
        title="Lanza et al. 2022 (real data): static vs dynamic targets",
        note=f"{len(real.subjects)} participants, {real.n_trials} trials",
    )
    save_figure(fig, ctx.report.figure_path("lanza2021_static_dynamic.png"))
    ctx.report.add_section(
        "Real logged sessions: Lanza et al. 2022, static vs dynamic targets",
        f"The same analysis on real data: {real.n_trials} trials of {len(real.subjects)} participants matching "
        "the log2 density of a translucent Lucy shown as a static image or under dynamic light "
        "(D. Lanza, B. Masia, A. Jarabo, SAP 2022; no licence: internal use only). Error is "
        "|estimate - target| in log2 density, the rating is the 7-point confidence, trials pair on "
        "target (phase function and density) and match lighting.",
        "Result: " + _describe(real),
        tables=[
            (
                "user_study_tests_lanza2021",
                statistics_table(real.anova, real.wilcoxon),
                "Tests on the lanza2021 sessions (static - dynamic)",
            ),
            (
                "user_study_descriptives_lanza2021",
                real.descriptives,
                "Per-condition descriptives of the lanza2021 sessions",
            ),
        ],
        figures=[
            (
                "lanza2021_static_dynamic.png",
                "Lanza et al. 2022 (real data): time, error and confidence for static and dynamic targets",
            )
        ],
        order=_ORDER + 1,
    )
    record["lanza2021"] = real.to_dict()
    inputs.extend(sorted(find_lanza2021_raw_dir(lanza_dir).glob("*.json")))


def _fine_tuning_section(ctx: PipelineContext, sessions: Path, record: dict, inputs: list[Path]) -> None:
    """The fine-tuning share and time split from an editing study's own logs: a section, record and inputs."""
    # An editing study's own logs (study export-sessions): Sec. 5.2.1's fine-tuning share and the
    # navigation / fine-tuning time; no simulation enters this section.
    logs = fine_tuning_from_files(Path(sessions) / "trials.csv", Path(sessions) / "events.csv")
    summary = pd.DataFrame(logs["fine_tuning"])
    overall = summary[summary["task"] == "all"].iloc[0]
    ctx.report.add_section(
        "Editing-study logs: navigation and fine-tuning",
        f"From the logged sessions in {Path(sessions).name}/ (trials.csv and events.csv of study export-sessions): "
        f"{int(overall['without_fine_tuning'])} of {int(overall['trials'])} finished trials with the "
        f"{logs['condition']} interface ({100 * float(overall['share_without_fine_tuning']):.0f} %) were submitted "
        "without any slider move (the paper: "
        f"{100 * logs['paper_share_without_fine_tuning']:.0f} % of its trials); on average "
        f"{float(overall['navigation_s_mean']):.1f} s navigating (until the first slider move or switch to fine-tuning) "
        f"and {float(overall['fine_tuning_s_mean']):.1f} s fine-tuning per trial.",
        tables=[
            (
                "user_study_fine_tuning",
                summary,
                "Trials finished without slider fine-tuning and the time split "
                "between navigation and fine-tuning, per task",
            )
        ],
        order=_ORDER + 2,
    )
    record["fine_tuning"] = logs["fine_tuning"]
    inputs.extend([Path(sessions) / "trials.csv", Path(sessions) / "events.csv"])


def run(ctx: PipelineContext) -> dict[str, Any]:
    """Analyse the simulated editing study (and lanza2021 when present); add sections and figures.

    Returns the analyses' results as written to the step's JSON (``ctx.artifacts.user_study``)."""
    out = ensure_writable_dir(Path(ctx.work_dir) / "user_study")
    seed = int(ctx.config.seed)
    record, inputs = _simulated_section(ctx, out, seed)

    data_dir = getattr(ctx.config, "data_dir", None)
    lanza_dir = Path(data_dir) / "lanza2021_dynamic" if data_dir else None
    if lanza_dir is not None and lanza_dir.is_dir():
        _lanza_section(ctx, lanza_dir, record, inputs)
    sessions = ctx.config.sessions
    if sessions is not None:
        _fine_tuning_section(ctx, sessions, record, inputs)
    write_provenance(
        out,
        config={"participants": 16, "natural_participants": 10, "data_dir": str(data_dir) if data_dir else None},
        seeds={"simulated_editing_trials": seed},
        inputs_hash=hash_files(inputs),
    )
    return record
