"""Descriptive statistics of each variable per condition, with a t interval over subject means."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pandas as pd

from ...errors import AnalysisError
from .._tables import check_columns, numeric_column
from .defaults import CONDITION, SUBJECT
from .subjects import _condition_order, subject_condition_means

__all__ = ["describe_conditions"]


def describe_conditions(
    trials: pd.DataFrame,
    dvs: Sequence[str],
    *,
    condition: str = CONDITION,
    subject: str = SUBJECT,
    conditions: Sequence[str] | None = None,
    confidence: float = 0.95,
) -> pd.DataFrame:
    """Descriptive statistics of each variable per condition.

    Returns
    -------
    DataFrame
        One row per variable and condition: ``dv``, ``condition``, ``n`` (trials with a value),
        ``n_subjects``, ``mean``, ``sd`` (ddof 1), ``median`` (over trials), ``subject_mean``
        (mean of the per-subject means; = mean when every subject has the same number of
        trials), ``ci_low``, ``ci_high`` (t-based ``confidence`` interval of ``subject_mean``:
        ``subject_mean +- t(1 - alpha/2, n_subjects - 1) * sd_subjects / sqrt(n_subjects)``;
        NaN with one subject).
    """
    from scipy import stats

    if not 0 < confidence < 1:
        raise AnalysisError(f"confidence {confidence}; give a level between 0 and 1, e.g. 0.95")
    check_columns(trials, [*dvs, condition, subject], "describe_conditions")
    order = _condition_order(trials, condition, conditions)
    rows = []
    for dv in dvs:
        values = numeric_column(trials, dv)
        means = subject_condition_means(trials.assign(**{dv: values}), dv, condition=condition, subject=subject)
        for name in order:
            v = values[trials[condition].astype(str).to_numpy() == name].dropna().to_numpy()
            sm = means.loc[means["condition"] == name, "mean"].to_numpy()
            k = sm.size
            centre = float(sm.mean()) if k else math.nan
            half = (
                float(stats.t.ppf(0.5 + confidence / 2, k - 1) * sm.std(ddof=1) / math.sqrt(k)) if k > 1 else math.nan
            )
            rows.append(
                {
                    "dv": dv,
                    "condition": name,
                    "n": int(v.size),
                    "n_subjects": int(k),
                    "mean": float(v.mean()) if v.size else math.nan,
                    "sd": float(v.std(ddof=1)) if v.size > 1 else math.nan,
                    "median": float(np.median(v)) if v.size else math.nan,
                    "subject_mean": centre,
                    "ci_low": centre - half,
                    "ci_high": centre + half,
                }
            )
    return pd.DataFrame(rows)
