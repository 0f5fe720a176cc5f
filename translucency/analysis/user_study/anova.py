"""Repeated-measures ANOVA of the editing study (paper, Section 5.2), on per-subject means.

* ANOVA: statsmodels :class:`~statsmodels.stats.anova.AnovaRM` on the **per-subject means** of each
  condition (the subject is the unit; trials are averaged first). Partial eta squared is
  ``SS_effect / (SS_effect + SS_error)``, computed from the F ratio and its degrees of freedom as
  ``F * df1 / (F * df1 + df2)`` (the two are algebraically equal). With more than two conditions
  the Greenhouse-Geisser correction is Box's epsilon of the double-centred covariance of the
  per-subject condition means, ``tr(S_c)^2 / ((k - 1) tr(S_c^2))`` capped at 1, with the F test's
  degrees of freedom times epsilon (each at least 1); with two conditions it is the identity
  (epsilon = 1). It is these few lines rather than pingouin, which duplicated statsmodels for this
  one number; they give pingouin's ``rm_anova(correction=True)`` ``eps`` and ``p_GG_corr``
  (checked against pingouin 0.7.0's values in the tests).
* Bonferroni: ``p_bonferroni = min(1, p * m)`` with ``m`` the number of ANOVA variables tested
  (the rating is tested separately, as in the paper).
"""

from __future__ import annotations

import math
import warnings
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ...errors import AnalysisError
from .._tables import check_columns, numeric_column
from .defaults import CONDITION, SUBJECT
from .subjects import _condition_order, select_complete_subjects, subject_condition_means

__all__ = ["repeated_measures_anova", "greenhouse_geisser_epsilon", "partial_eta_squared"]


def partial_eta_squared(F: float, df1: float, df2: float) -> float:
    """Partial eta squared from an F ratio: ``F * df1 / (F * df1 + df2)``.

    Equal to ``SS_effect / (SS_effect + SS_error)`` because ``F = (SS_effect / df1) / (SS_error / df2)``.

    Examples
    --------
    >>> round(partial_eta_squared(12.28, 1, 15), 3)
    0.45
    """
    return float(F * df1 / (F * df1 + df2))


def greenhouse_geisser_epsilon(wide: pd.DataFrame) -> float:
    """Greenhouse-Geisser epsilon of a subjects x conditions table (Box 1954), capped at 1.

    ``tr(S_c)^2 / ((k - 1) tr(S_c S_c))`` with ``S_c`` the double-centred sample covariance of the
    ``k`` conditions; 1 with two conditions. Subjects with a missing condition are left out.

    Examples
    --------
    >>> import pandas as pd
    >>> greenhouse_geisser_epsilon(pd.DataFrame({"a": [1, 2, 3], "b": [2, 4, 3]}))
    1.0
    """
    values = wide.dropna().to_numpy(np.float64)
    k = values.shape[1]
    if k <= 2:
        return 1.0
    S = np.cov(values, rowvar=False)
    centred = S - S.mean(axis=0) - S.mean(axis=1)[:, None] + S.mean()
    return float(min(np.trace(centred) ** 2 / ((k - 1) * np.trace(centred @ centred)), 1.0))


def _anova_one(means: pd.DataFrame, dv: str, order: tuple[str, ...]) -> dict[str, Any]:
    from statsmodels.stats.anova import AnovaRM

    table = AnovaRM(means, depvar="mean", subject="subject", within=["condition"]).fit().anova_table
    F = float(table["F Value"].iloc[0])
    df1 = float(table["Num DF"].iloc[0])
    df2 = float(table["Den DF"].iloc[0])
    p = float(table["Pr > F"].iloc[0])
    epsilon, p_gg = 1.0, p
    if len(order) > 2:
        epsilon = greenhouse_geisser_epsilon(means.pivot(index="subject", columns="condition", values="mean"))
        from scipy import stats

        p_gg = float(stats.f.sf(F, max(df1 * epsilon, 1.0), max(df2 * epsilon, 1.0)))
    return {
        "dv": dv,
        "F": F,
        "df1": df1,
        "df2": df2,
        "p": p,
        "eta2_partial": partial_eta_squared(F, df1, df2) if np.isfinite(F) else math.nan,
        "epsilon_gg": epsilon,
        "p_gg": p_gg,
        "n_subjects": int(means["subject"].nunique()),
        "n_conditions": len(order),
    }


def repeated_measures_anova(
    trials: pd.DataFrame,
    dvs: Sequence[str],
    *,
    condition: str = CONDITION,
    subject: str = SUBJECT,
    conditions: Sequence[str] | None = None,
    drop_incomplete: bool = False,
) -> pd.DataFrame:
    """One-way repeated-measures ANOVA of each ``dv`` on ``condition``, on per-subject means.

    Parameters
    ----------
    trials : DataFrame
        Trials, one row each.
    dvs : sequence of str
        Dependent variables; they form the Bonferroni family.
    condition, subject : str
        Column names.
    conditions : sequence of str, optional
        The conditions compared (default: all, sorted).
    drop_incomplete : bool, default=False
        Leave out subjects lacking a condition (for that variable) instead of raising.

    Returns
    -------
    DataFrame
        One row per variable: ``dv``, ``F``, ``df1`` (k - 1), ``df2`` ((k - 1)(n - 1)), ``p``,
        ``p_bonferroni`` (min(1, p * len(dvs))), ``eta2_partial`` (F df1 / (F df1 + df2)),
        ``epsilon_gg`` (Greenhouse-Geisser epsilon; 1 with two conditions), ``p_gg``
        (GG-corrected p; = p with two conditions), ``p_gg_bonferroni``, ``n_subjects``,
        ``n_conditions``, ``dropped_subjects`` (tuple of str).

    Raises
    ------
    AnalysisError
        Missing or non-numeric column, fewer than two conditions or subjects, an unbalanced
        design without ``drop_incomplete``.

    Notes
    -----
    Trials with a missing value of ``dv`` are left out (with a warning) before averaging.
    With two conditions F equals the square of the paired t statistic on the subject means.
    """
    if not dvs:
        raise AnalysisError("no dependent variable given; name at least one (e.g. --dv error,time_s)")
    check_columns(trials, [*dvs, condition, subject], "repeated_measures_anova")
    order = _condition_order(trials, condition, conditions)
    rows = []
    for dv in dvs:
        values = numeric_column(trials, dv)
        missing = int(values.isna().sum())
        if missing == len(values):
            raise AnalysisError(
                f"column {dv} is empty in every trial; drop it from --dv or fill it (e.g. --renders for error)"
            )
        if missing:
            warnings.warn(f"{missing} trial(s) without a value of {dv} left out of its ANOVA", stacklevel=2)
        kept, dropped = select_complete_subjects(
            trials[values.notna()],
            condition=condition,
            subject=subject,
            conditions=order,
            drop_incomplete=drop_incomplete,
        )
        means = subject_condition_means(kept, dv, condition=condition, subject=subject)
        row = _anova_one(means, dv, order)
        row["dropped_subjects"] = dropped
        rows.append(row)
    table = pd.DataFrame(rows)
    m = len(dvs)
    table.insert(5, "p_bonferroni", np.minimum(1.0, table["p"] * m))
    table.insert(9, "p_gg_bonferroni", np.minimum(1.0, table["p_gg"] * m))
    return table
