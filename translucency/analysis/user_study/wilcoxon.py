"""Wilcoxon signed-rank test of the editing study's rating (paper, Section 5.2), on trial-level pairs.

* Wilcoxon: :func:`scipy.stats.wilcoxon` (two-sided, ``zero_method='wilcox'``: zero differences are
  dropped) on **trial-level pairs** matched within subject by the pairing keys (default
  ``target_id, lighting``). ``d = rating(condition a) - rating(condition b)`` with ``a, b`` the
  first and second condition of the order. ``W = min(R+, R-)``; ``z = (R+ - n(n+1)/4) / sigma``
  with the tie-corrected sigma and no continuity correction: scipy's ``method='asymptotic'``
  statistic (called ``'approx'`` in older scipy), signed here so that ``z > 0`` when ``a`` is rated
  higher (scipy reports ``-|z|`` for two-sided tests). ``p`` comes from scipy's ``method``
  (default ``'auto'``: exact for n <= 50 pairs without ties or zeros, else the normal
  approximation). The matched-pairs rank-biserial correlation is ``(R+ - R-) / (R+ + R-)``
  (Kerby 2014), positive when ``a`` is rated higher; it equals pingouin's ``RBC``.
* The paper's "Z = 204.00" (matching task) and "Z = 107.5" (natural task) are rank sums, i.e.
  Wilcoxon's W, not standard normal deviates; compare them with ``W`` here, not ``z``. W = 204
  also shows the paper paired trials: with 16 subject means min(R+, R-) <= 16 * 17 / 4 = 68,
  while W = 204 needs at least 29 non-zero pairs (n(n+1)/2 >= 2W).
"""

from __future__ import annotations

import itertools
import warnings
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ...errors import AnalysisError
from .._tables import check_columns, numeric_column
from .defaults import CONDITION, LIKERT, PAIR_KEYS, SUBJECT, WILCOXON_METHOD, WILCOXON_METHODS
from .subjects import _check_likert, _condition_order

__all__ = ["WILCOXON_METHODS", "paired_trials", "wilcoxon_signed_rank"]


def paired_trials(
    trials: pd.DataFrame,
    dv: str,
    *,
    condition_a: str,
    condition_b: str,
    condition: str = CONDITION,
    subject: str = SUBJECT,
    pair_keys: Sequence[str] = PAIR_KEYS,
) -> pd.DataFrame:
    """Trial-level pairs: the trial of ``condition_a`` and of ``condition_b`` with the same subject and keys.

    Returns
    -------
    DataFrame
        Columns ``subject``, one per pairing key, ``a`` and ``b`` (the two values of ``dv``) and
        ``difference`` (``a - b``); sorted by subject and keys. Trials without a partner, or with a
        missing ``dv``, are left out with a warning.

    Raises
    ------
    AnalysisError
        A pairing key column is missing, or two trials share a subject, condition and keys (the
        pairing would be ambiguous: add a key).
    """
    keys = list(pair_keys)
    check_columns(trials, [dv, condition, subject, *keys], "paired_trials")
    frame = pd.DataFrame({"subject": trials[subject].astype(str).to_numpy()})
    for key in keys:
        frame[key] = trials[key].astype(str).to_numpy()
    frame["condition"] = trials[condition].astype(str).to_numpy()
    frame["value"] = numeric_column(trials, dv).to_numpy()
    index_cols = ["subject", *keys]
    sides = []
    for name in (condition_a, condition_b):
        part = frame[frame["condition"] == name]
        dup = part.duplicated(index_cols, keep=False)
        if dup.any():
            first = part[dup].iloc[0]
            key_text = ", ".join(f"{k}={first[k]}" for k in keys)
            raise AnalysisError(
                f"subject {first['subject']} has {int(dup.sum())} trials with {key_text} in condition {name}; "
                "pairing keys must pick one trial per subject and condition: add a key with --pair-keys"
            )
        sides.append(part.set_index(index_cols)["value"])
    pairs = pd.concat(sides, axis=1, keys=["a", "b"], join="outer")
    unmatched = int(pairs.isna().any(axis=1).sum())
    if unmatched:
        warnings.warn(
            f"{unmatched} trial(s) of {dv} have no partner in the other condition (or no value) and are left out",
            stacklevel=2,
        )
    pairs = pairs.dropna().sort_index().reset_index()
    pairs["difference"] = pairs["a"] - pairs["b"]
    return pairs


def _wilcoxon_one(pairs: pd.DataFrame, dv: str, a: str, b: str, method: str) -> dict[str, Any]:
    from scipy import stats

    d = pairs["difference"].to_numpy(dtype=float)
    nonzero = d[d != 0]
    if nonzero.size == 0:
        raise AnalysisError(
            f"{dv}: all {d.size} pairs of {a} and {b} are equal; the signed-rank test has no differences to rank"
        )
    # R+ and R- themselves (scipy returns only min(R+, R-)): needed for the rank-biserial correlation.
    ranks = stats.rankdata(np.abs(nonzero))
    r_plus = float(ranks[nonzero > 0].sum())
    r_minus = float(ranks[nonzero < 0].sum())
    a_values = pairs["a"].to_numpy(dtype=float)
    b_values = pairs["b"].to_numpy(dtype=float)
    test = stats.wilcoxon(
        a_values, b_values, zero_method="wilcox", correction=False, alternative="two-sided", method=method
    )
    approx = (
        test
        if method == "asymptotic"
        else stats.wilcoxon(
            a_values, b_values, zero_method="wilcox", correction=False, alternative="two-sided", method="asymptotic"
        )
    )
    z = abs(float(approx.zstatistic)) * (1.0 if r_plus >= r_minus else -1.0)
    n = nonzero.size
    ties = len(np.unique(np.abs(nonzero))) < n
    if method == "auto":
        p_method = (
            "exact"
            if (d.size <= 50 and not ties and n == d.size)
            else ("permutation" if d.size <= 13 else "asymptotic")
        )
    else:
        p_method = method
    return {
        "dv": dv,
        "condition_a": a,
        "condition_b": b,
        "W": float(test.statistic),
        "r_plus": r_plus,
        "r_minus": r_minus,
        "z": z,
        "p": float(test.pvalue),
        "p_method": p_method,
        "n_pairs": int(d.size),
        "n_nonzero": int(n),
        "rbc": (r_plus - r_minus) / (r_plus + r_minus),
        "median_difference": float(np.median(d)),
    }


def wilcoxon_signed_rank(
    trials: pd.DataFrame,
    dv: str = LIKERT,
    *,
    condition: str = CONDITION,
    subject: str = SUBJECT,
    pair_keys: Sequence[str] = PAIR_KEYS,
    conditions: Sequence[str] | None = None,
    method: str = WILCOXON_METHOD,
    likert_range: tuple[int, int] | None = (1, 7),
) -> pd.DataFrame:
    """Wilcoxon signed-rank test of ``dv`` between conditions on trial-level pairs.

    Parameters
    ----------
    trials : DataFrame
        Trials, one row each.
    dv : str, default="satisfaction"
        The rating (or any paired variable).
    condition, subject : str
        Column names.
    pair_keys : sequence of str, default=("target_id", "lighting")
        Columns that, within a subject, match a trial of one condition with one of the other.
    conditions : sequence of str, optional
        Conditions in order (default: sorted). With more than two, every pair is tested.
    method : {"auto", "exact", "asymptotic"}, default="auto"
        How scipy computes ``p``; ``z`` is always the normal approximation.
    likert_range : (int, int) or None, default=(1, 7)
        Check that every value is an integer in this range; None to skip.

    Returns
    -------
    DataFrame
        One row per pair of conditions: ``dv``, ``condition_a``, ``condition_b``, ``W``
        (min(R+, R-)), ``r_plus``, ``r_minus`` (rank sums of positive / negative ``a - b``), ``z``
        (normal approximation, tie-corrected, no continuity correction, > 0 when ``a`` is
        higher), ``p`` (two-sided), ``p_method``, ``n_pairs`` (pairs matched, zeros included),
        ``n_nonzero`` (pairs ranked), ``rbc`` ((R+ - R-) / (R+ + R-)), ``median_difference``,
        ``p_bonferroni`` (over the pairs of conditions tested; = p with two conditions).

    Raises
    ------
    AnalysisError
        Missing or non-numeric column, a rating outside the range, ambiguous pairs, no pairs, or
        every pair equal.

    Notes
    -----
    The paper's "Z = 204.00, p < 0.0001" (matching) and "Z = 107.5, p = 0.01" (natural) report
    the rank sum W under the name Z.

    References
    ----------
    D. S. Kerby, "The simple difference formula: an approach to teaching nonparametric
    correlation", Comprehensive Psychology 3, 2014 (matched-pairs rank-biserial correlation).
    """
    if method not in WILCOXON_METHODS:
        raise AnalysisError(f"Wilcoxon method {method!r}; choose auto, exact or asymptotic")
    check_columns(trials, [dv, condition, subject, *pair_keys], "wilcoxon_signed_rank")
    values = numeric_column(trials, dv)
    if likert_range is not None:
        _check_likert(values, dv, *likert_range)
    order = _condition_order(trials, condition, conditions)
    numeric = trials.assign(**{dv: values})
    columns = {"condition": condition, "subject": subject, "pair_keys": pair_keys}
    rows = [_test_pair(numeric, dv, a, b, method=method, **columns) for a, b in itertools.combinations(order, 2)]
    table = pd.DataFrame(rows)
    table["p_bonferroni"] = np.minimum(1.0, table["p"] * len(table))
    return table


def _test_pair(
    trials: pd.DataFrame,
    dv: str,
    a: str,
    b: str,
    *,
    condition: str,
    subject: str,
    pair_keys: Sequence[str],
    method: str,
) -> dict[str, Any]:
    """The signed-rank row of conditions ``a`` and ``b``, on their trial-level pairs."""
    pairs = paired_trials(
        trials, dv, condition_a=a, condition_b=b, condition=condition, subject=subject, pair_keys=pair_keys
    )
    if pairs.empty:
        raise AnalysisError(
            f"{dv}: no trial of {a} matches one of {b} on {', '.join(pair_keys)} within a subject; "
            "choose pairing keys both conditions share (--pair-keys)"
        )
    return _wilcoxon_one(pairs, dv, a, b, method)
