"""One task of an editing study analysed as the paper does (Section 5.2): :func:`analyze_user_study`
runs every test on the same subjects and returns a :class:`UserStudyAnalysis`."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ...errors import AnalysisError
from .._tables import check_columns, numeric_column
from .anova import repeated_measures_anova
from .defaults import CONDITION, DVS, LIKERT, PAIR_KEYS, SUBJECT, WILCOXON_METHOD
from .describe import describe_conditions
from .subjects import _condition_order, select_complete_subjects, subject_condition_means
from .wilcoxon import wilcoxon_signed_rank

__all__ = ["UserStudyAnalysis", "analyze_user_study"]


def _clean(value: Any) -> Any:
    if isinstance(value, (float, np.floating)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, tuple):
        return list(value)
    return value


@dataclass(frozen=True)
class UserStudyAnalysis:
    """Everything :func:`analyze_user_study` computes for one task.

    Attributes
    ----------
    task : str or None
        The task analysed (None when the table has no task column).
    conditions : tuple of str
        Conditions in the order used (``a`` = first for the signs of ``z`` and ``rbc``).
    subjects : tuple of str
        Subjects analysed.
    dropped_subjects : tuple of str
        Subjects left out by ``drop_incomplete``.
    dvs, likert : tuple of str, str or None
        Variables in the ANOVA family; the rating tested with Wilcoxon.
    skipped_dvs : tuple of str
        Default variables left out because they are empty in this task (e.g. ``error`` in the
        natural task).
    anova, wilcoxon, descriptives, subject_means : DataFrame
        As :func:`repeated_measures_anova`, :func:`wilcoxon_signed_rank`,
        :func:`describe_conditions` and :func:`subject_condition_means` (stacked over variables)
        return them.
    n_trials : int
        Trials analysed.
    notes : tuple of str
        What was left out and why.
    """

    task: str | None
    conditions: tuple[str, ...]
    subjects: tuple[str, ...]
    dropped_subjects: tuple[str, ...]
    dvs: tuple[str, ...]
    likert: str | None
    skipped_dvs: tuple[str, ...]
    anova: pd.DataFrame
    wilcoxon: pd.DataFrame
    descriptives: pd.DataFrame
    subject_means: pd.DataFrame
    n_trials: int
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if len(self.conditions) < 2:
            raise AnalysisError(f"UserStudyAnalysis needs two or more conditions, got {list(self.conditions)!r}")

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` object: ``anova``, ``wilcoxon``, ``descriptives`` and the context.

        ``anova`` entries have ``dv, F, df1, df2, p, p_bonferroni, eta2_partial`` (plus
        ``epsilon_gg, p_gg, p_gg_bonferroni`` with more than two conditions); ``wilcoxon`` entries
        ``dv, W, z, p, n_pairs, rbc`` (plus ``condition_a, condition_b, p_bonferroni`` with more
        than two conditions); ``descriptives`` entries every column of
        :func:`describe_conditions`. Non-finite numbers become null.
        """
        many = len(self.conditions) > 2
        anova_keys = ["dv", "F", "df1", "df2", "p", "p_bonferroni", "eta2_partial"]
        if many:
            anova_keys += ["epsilon_gg", "p_gg", "p_gg_bonferroni"]
        wilcoxon_keys = ["dv", "W", "z", "p", "n_pairs", "rbc"]
        if many:
            wilcoxon_keys += ["condition_a", "condition_b", "p_bonferroni"]

        def records(frame: pd.DataFrame, keys: Sequence[str]) -> list[dict[str, Any]]:
            return [{k: _clean(row[k]) for k in keys} for _, row in frame.iterrows()]

        return {
            "anova": records(self.anova, anova_keys),
            "wilcoxon": records(self.wilcoxon, wilcoxon_keys),
            "descriptives": records(self.descriptives, list(self.descriptives.columns)),
            "task": self.task,
            "conditions": list(self.conditions),
            "n_subjects": len(self.subjects),
            "n_trials": self.n_trials,
            "dropped_subjects": list(self.dropped_subjects),
            "skipped_dvs": list(self.skipped_dvs),
            "notes": list(self.notes),
        }


def analyze_user_study(
    trials: pd.DataFrame,
    *,
    dvs: Sequence[str] | None = None,
    likert: str | None = LIKERT,
    condition: str = CONDITION,
    subject: str = SUBJECT,
    pair_keys: Sequence[str] = PAIR_KEYS,
    task: str | None = None,
    task_column: str = "task",
    conditions: Sequence[str] | None = None,
    drop_incomplete: bool = False,
    wilcoxon_method: str = WILCOXON_METHOD,
) -> UserStudyAnalysis:
    """The paper's analysis of one task of an editing study (Section 5.2).

    Parameters
    ----------
    trials : DataFrame
        A trials table (DESIGN.md), e.g. from :func:`translucency.studies.trials.read_trials`.
    dvs : sequence of str, optional
        Variables for the repeated-measures ANOVA (one Bonferroni family). Default ``error,
        time_s``, leaving out those that are empty in every trial of the task (noted in
        ``skipped_dvs``); named explicitly, an empty variable is an error.
    likert : str or None, default="satisfaction"
        The 1..7 rating tested with the Wilcoxon signed-rank test; None to skip.
    condition, subject : str
        Column names.
    pair_keys : sequence of str, default=("target_id", "lighting")
        Keys matching trials across conditions within a subject for the Wilcoxon test.
    task : str, optional
        Analyse only this task (value of ``task_column``). Required when the table holds more
        than one task.
    task_column : str, default="task"
        Column of the task; ignored when absent.
    conditions : sequence of str, optional
        Conditions compared, in order (default: sorted).
    drop_incomplete : bool, default=False
        Leave out subjects missing a condition (named in ``dropped_subjects`` and ``notes``).
    wilcoxon_method : {"auto", "exact", "asymptotic"}, default="auto"
        How scipy computes the Wilcoxon p-value.

    Returns
    -------
    UserStudyAnalysis

    Raises
    ------
    AnalysisError
        Unknown task or columns, several tasks without ``task``, fewer than two conditions or
        subjects, a condition with a single subject, an unbalanced design without
        ``drop_incomplete``, non-numeric values, ratings outside 1..7, ambiguous pairs.

    Examples
    --------
    >>> from translucency.studies.trials import simulated_editing_trials
    >>> result = analyze_user_study(simulated_editing_trials(seed=0), task="matching")
    >>> result.conditions, list(result.anova["dv"]), int(result.anova["df2"].iloc[0])
    (('manifold', 'sliders'), ['error', 'time_s'], 15)
    """
    frame, task = _task_trials(trials, task, task_column)
    check_columns(frame, [condition, subject], "analyze_user_study")
    order = _condition_order(frame, condition, conditions)
    dvs, skipped = _chosen_dvs(frame, dvs, likert)
    design = {"condition": condition, "subject": subject, "conditions": order}
    frame, dropped = select_complete_subjects(frame, drop_incomplete=drop_incomplete, **design)
    anova, wilcoxon, caught = _run_tests(
        frame, dvs, likert, pair_keys=pair_keys, method=wilcoxon_method, drop_incomplete=drop_incomplete, design=design
    )
    descriptives, subject_means = _describe(frame, [*dvs, *([likert] if likert is not None else [])], design)
    return UserStudyAnalysis(
        task=task,
        conditions=order,
        subjects=tuple(sorted(frame[subject].astype(str).unique())),
        dropped_subjects=dropped,
        dvs=dvs,
        likert=likert,
        skipped_dvs=skipped,
        anova=anova,
        wilcoxon=wilcoxon,
        descriptives=descriptives,
        subject_means=subject_means,
        n_trials=int(len(frame)),
        notes=_notes(dropped, skipped, caught, anova),
    )


def _task_trials(trials: pd.DataFrame, task: str | None, task_column: str) -> tuple[pd.DataFrame, str | None]:
    """The trials of ``task`` (of the only task when None) and its name; every trial, and None, when
    the table has no ``task_column``."""
    if trials.shape[0] == 0:
        raise AnalysisError("the trials table has no rows; nothing to analyse")
    frame = trials
    if task_column in frame.columns:
        tasks = sorted(frame[task_column].astype(str).unique())
        if task is None:
            if len(tasks) > 1:
                raise AnalysisError(
                    f"the trials table holds tasks {', '.join(tasks)}; analyse one at a time with --task"
                )
            task = tasks[0]
        elif task not in tasks:
            raise AnalysisError(f"no trials of task {task!r} (tasks present: {', '.join(tasks)}); pick one of them")
        frame = frame[frame[task_column].astype(str) == task]
    elif task is not None:
        raise AnalysisError(f"task {task!r} given but the table has no {task_column!r} column; drop --task")
    return frame, task


def _chosen_dvs(
    frame: pd.DataFrame, dvs: Sequence[str] | None, likert: str | None
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The ANOVA's variables and the default ones skipped because they are empty in ``frame``."""
    skipped: list[str] = []
    if dvs is None:
        chosen = []
        for dv in DVS:
            if dv in frame.columns and numeric_column(frame, dv).notna().any():
                chosen.append(dv)
            else:
                skipped.append(dv)
        dvs = tuple(chosen)
    dvs = tuple(dvs)
    if not dvs and likert is None:
        raise AnalysisError("nothing to test: no dependent variable with values and no Likert column")
    return dvs, tuple(skipped)


def _run_tests(
    frame: pd.DataFrame,
    dvs: tuple[str, ...],
    likert: str | None,
    *,
    pair_keys: Sequence[str],
    method: str,
    drop_incomplete: bool,
    design: dict[str, Any],
) -> tuple[pd.DataFrame, pd.DataFrame, list[warnings.WarningMessage]]:
    """The ANOVA of ``dvs`` and the Wilcoxon test of ``likert`` (an empty table for a test not run),
    and the warnings they gave, which are passed on to :func:`analyze_user_study`'s caller."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        anova = (
            repeated_measures_anova(frame, dvs, drop_incomplete=drop_incomplete, **design)
            if dvs
            else pd.DataFrame(columns=["dv", "F", "df1", "df2", "p", "p_bonferroni", "eta2_partial"])
        )
        wilcoxon = (
            wilcoxon_signed_rank(frame, likert, pair_keys=pair_keys, method=method, **design)
            if likert is not None
            else pd.DataFrame(columns=["dv", "W", "z", "p", "n_pairs", "rbc"])
        )
    for w in caught:
        warnings.warn(w.message, stacklevel=3)  # 3: the caller of analyze_user_study
    return anova, wilcoxon, caught


def _describe(frame: pd.DataFrame, described: list[str], design: dict[str, Any]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """:func:`describe_conditions` of the variables and their subject means stacked over variables."""
    descriptives = describe_conditions(frame, described, **design)
    subject_means = pd.concat(
        [
            subject_condition_means(frame, dv, condition=design["condition"], subject=design["subject"])
            for dv in described
        ],
        ignore_index=True,
    )
    return descriptives, subject_means


def _notes(
    dropped: tuple[str, ...],
    skipped: tuple[str, ...],
    caught: Sequence[warnings.WarningMessage],
    anova: pd.DataFrame,
) -> tuple[str, ...]:
    """What was left out and why: subjects, empty default variables, the tests' own warnings."""
    notes = []
    if dropped:
        notes.append(f"left out {len(dropped)} subject(s) missing a condition: {', '.join(dropped)}")
    if skipped:
        notes.append(f"skipped {', '.join(skipped)}: no values in this task")
    for w in caught:
        if w.category is UserWarning:  # ours: what was left out of a test
            notes.append(str(w.message))
    for _, row in anova.iterrows():
        extra = tuple(s for s in row.get("dropped_subjects", ()) if s not in dropped)
        if extra:
            notes.append(f"{row['dv']}: also left out {', '.join(extra)} (no value in a condition)")
    return tuple(notes)
