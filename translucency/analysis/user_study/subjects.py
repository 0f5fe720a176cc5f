"""Who is analysed: the subjects who did every condition and their per-condition means, with the
checks of the condition list and of a Likert rating that every test of the package shares."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from ...errors import AnalysisError
from .._tables import check_columns, numeric_column, row_label
from .defaults import CONDITION, SUBJECT

__all__ = ["select_complete_subjects", "subject_condition_means"]


def _check_likert(values: pd.Series, column: str, low: int = 1, high: int = 7) -> None:
    finite = values.dropna()
    bad = (finite != np.round(finite)) | (finite < low) | (finite > high)
    if bad.any():
        position = int(np.flatnonzero(bad.to_numpy())[0])
        raise AnalysisError(
            f"column {column}, {row_label(finite.index[position])}: rating {float(finite.iloc[position]):g} "
            f"is not an integer {low}..{high}; "
            "fix the rating or name the right Likert column"
        )


def _condition_order(trials: pd.DataFrame, condition: str, conditions: Sequence[str] | None) -> tuple[str, ...]:
    present = sorted(trials[condition].astype(str).unique())
    if conditions is None:
        order = tuple(present)
    else:
        order = tuple(str(c) for c in conditions)
        unknown = [c for c in order if c not in present]
        if unknown:
            raise AnalysisError(
                f"condition {', '.join(map(repr, unknown))} not in column {condition} "
                f"(present: {', '.join(present)}); name conditions that occur in the table"
            )
        if len(set(order)) != len(order):
            raise AnalysisError(f"conditions {list(order)!r} repeat a name; list each condition once")
    if len(order) < 2:
        raise AnalysisError(
            f"column {condition} has {len(order)} condition ({', '.join(order)}); a within-subject "
            "comparison needs at least two"
        )
    return order


def select_complete_subjects(
    trials: pd.DataFrame,
    *,
    condition: str = CONDITION,
    subject: str = SUBJECT,
    conditions: Sequence[str] | None = None,
    drop_incomplete: bool = False,
) -> tuple[pd.DataFrame, tuple[str, ...]]:
    """Keep the subjects who did every condition.

    Parameters
    ----------
    trials : DataFrame
        Trials, one row each.
    condition, subject : str
        Column names.
    conditions : sequence of str, optional
        The conditions compared, in order (default: the sorted distinct values). Rows of other
        conditions are left out.
    drop_incomplete : bool, default=False
        Leave out subjects who miss a condition instead of raising.

    Returns
    -------
    trials : DataFrame
        The rows of the kept subjects and compared conditions.
    dropped : tuple of str
        The subjects left out (empty unless ``drop_incomplete``).

    Raises
    ------
    AnalysisError
        Fewer than two conditions; a condition with a single subject; a subject missing a
        condition (names them) without ``drop_incomplete``; fewer than two complete subjects.
    """
    check_columns(trials, [condition, subject], "select_complete_subjects")
    order = _condition_order(trials, condition, conditions)
    frame = trials[trials[condition].astype(str).isin(order)]
    per_condition = frame.groupby(frame[condition].astype(str))[subject].agg(lambda s: sorted(set(map(str, s))))
    for name in order:
        people = per_condition.get(name, [])
        if len(people) < 2:
            raise AnalysisError(
                f"condition {name!r} has a single subject ({', '.join(people)}); a within-subject test "
                "needs at least two subjects in every condition"
            )
    done = frame.groupby(frame[subject].astype(str))[condition].agg(lambda s: set(map(str, s)))
    incomplete = sorted(s for s, have in done.items() if set(order) - have)
    dropped: tuple[str, ...] = ()
    if incomplete:
        detail = "; ".join(f"{s} lacks {', '.join(c for c in order if c not in done[s])}" for s in incomplete[:10]) + (
            "; ..." if len(incomplete) > 10 else ""
        )
        if not drop_incomplete:
            raise AnalysisError(
                f"unbalanced design: {len(incomplete)} subject(s) miss a condition ({detail}); "
                "complete their sessions or pass --drop-incomplete to leave them out"
            )
        dropped = tuple(incomplete)
        frame = frame[~frame[subject].astype(str).isin(dropped)]
    kept = frame[subject].astype(str).nunique()
    if kept < 2:
        raise AnalysisError(
            f"only {kept} subject(s) did every condition ({', '.join(order)}); a within-subject test needs at least two"
        )
    return frame, dropped


def subject_condition_means(
    trials: pd.DataFrame,
    dv: str,
    *,
    condition: str = CONDITION,
    subject: str = SUBJECT,
) -> pd.DataFrame:
    """Per-subject mean of ``dv`` in each condition (rows with a missing ``dv`` left out).

    Returns
    -------
    DataFrame
        Columns ``subject`` (str), ``condition`` (str), ``dv`` (the variable name), ``mean``
        (float), ``n`` (trials averaged, int); sorted by subject and condition.
    """
    check_columns(trials, [dv, condition, subject], "subject_condition_means")
    frame = pd.DataFrame(
        {
            "subject": trials[subject].astype(str).to_numpy(),
            "condition": trials[condition].astype(str).to_numpy(),
            "value": numeric_column(trials, dv).to_numpy(),
        }
    ).dropna(subset=["value"])
    means = frame.groupby(["subject", "condition"], sort=True)["value"].agg(["mean", "size"]).reset_index()
    means = means.rename(columns={"size": "n"})
    means.insert(2, "dv", dv)
    return means
