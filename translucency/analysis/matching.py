"""Metrics against people in an asymmetric matching study: predicted matches versus human matches.

In a matching study a participant adjusts one parameter (a *level*, e.g. a log2 density) of a
match stimulus until it looks like a target shown under other conditions. A metric "answers" the
same trial by picking, among the available match images, the one closest to the target. This
module compares the two per *cell* (the factors that fix target and match conditions):

- the human value of a cell is the mean ``estimate`` over that cell's trials;
- the metric's value of a cell is the level of the smallest distance between the cell's target
  image and its match images; when that minimum is not at either end of the levels it is refined
  to the vertex of the parabola through the minimum and its two neighbours
  (:func:`refine_minimum`), so that the metric is not confined to the sampled levels;
- Pearson r and mean absolute error of the metric's values against the human cell means
  (``r_human``, ``mae_human``) and against the true target levels (``r_truth``, ``mae_truth``),
  and of the human means against the truth (``human_r_truth``, ``human_mae_truth``);
- percentile bootstrap intervals that resample *participants* with replacement (each replicate
  recomputes every cell mean from the drawn participants' trials, counting a participant drawn
  twice twice). ``r_truth`` and ``mae_truth`` do not depend on the participants, so they get no
  interval.

Everything here is a pure function of DataFrames; reading a particular study's files and computing
the distances happen in :mod:`translucency.studies.matching.evaluate`.

References
----------
D. Lanza, B. Masia, A. Jarabo, "On the Influence of Dynamic Illumination in the Perception of
Translucency", ACM Symposium on Applied Perception (SAP) 2022 (the matching study this was built for).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import pandas as pd

from ..errors import AnalysisError
from ._tables import check_columns
from .accuracy import _check_boot, _interval

__all__ = [
    "refine_minimum",
    "matching_cells",
    "MatchingResult",
    "evaluate_matching",
    "paired_difference",
    "MATCHING_STATISTICS",
]

#: The statistics of :class:`MatchingResult`, in the order they are printed.
MATCHING_STATISTICS = ("r_human", "mae_human", "r_truth", "mae_truth", "human_r_truth", "human_mae_truth")
#: Statistics that resampling participants changes (the others get no interval).
_RESAMPLED = ("r_human", "mae_human", "human_r_truth", "human_mae_truth")


def refine_minimum(levels: Sequence[float], distances: Sequence[float]) -> float:
    """The level of the smallest distance, refined to a parabola's vertex when it is interior.

    Parameters
    ----------
    levels : sequence of float
        Strictly increasing levels (e.g. match densities); need not be evenly spaced.
    distances : sequence of float
        One finite distance per level.

    Returns
    -------
    float
        ``levels[i]`` for ``i = argmin(distances)`` (the first one on a tie) when ``i`` is the first
        or last level, or when the three points around it are collinear; otherwise the abscissa of
        the vertex of the parabola through ``(levels[i-1..i+1], distances[i-1..i+1])``, which lies
        between ``levels[i-1]`` and ``levels[i+1]`` because ``distances[i]`` is the smallest.

    Raises
    ------
    AnalysisError
        Fewer than one level, lengths that differ, non-finite values, or levels not increasing.

    Examples
    --------
    >>> refine_minimum([1, 2, 3], [1.0, 0.0, 1.0])
    2.0
    >>> refine_minimum([1, 2, 3], [2.0, 0.0, 1.0])   # pulled towards the smaller neighbour
    2.1666666666666665
    >>> refine_minimum([1, 2, 3], [0.0, 1.0, 2.0])   # an end minimum is not refined
    1.0
    """
    x = np.asarray(levels, dtype=np.float64)
    d = np.asarray(distances, dtype=np.float64)
    if x.ndim != 1 or x.shape != d.shape or x.size == 0:
        raise AnalysisError(f"refine_minimum needs one distance per level, got {x.size} levels and {d.size} distances")
    if not (np.isfinite(x).all() and np.isfinite(d).all()):
        raise AnalysisError("refine_minimum got a non-finite level or distance; recompute the distances")
    if x.size > 1 and not (np.diff(x) > 0).all():
        raise AnalysisError(f"levels must be strictly increasing, got {x.tolist()}")
    i = int(np.argmin(d))
    if i == 0 or i == x.size - 1:
        return float(x[i])
    (x0, x1, x2), (y0, y1, y2) = x[i - 1 : i + 2], d[i - 1 : i + 2]
    # Vertex of the Lagrange parabola through three points (any spacing): x1 - num / (2 den).
    num = (x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)
    den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
    if den == 0:  # collinear (only possible with equal distances): no curvature to refine with
        return float(x1)
    return float(x1 - 0.5 * num / den)


def _numeric(frame: pd.DataFrame, column: str, what: str) -> np.ndarray:
    values = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise AnalysisError(
            f"{what}: column {column!r} row {int(bad[0])} is {frame[column].iloc[int(bad[0])]!r}, not a finite number"
        )
    return values


def _level_label(level: float) -> str:
    return f"{level:g}"


def matching_cells(
    trials: pd.DataFrame,
    distances: pd.DataFrame,
    *,
    keys: Sequence[str],
    estimate: str = "estimate",
    truth: str = "truth",
    level: str = "level",
    distance: str = "distance",
) -> pd.DataFrame:
    """The per-cell table: human mean, the metric's refined match and the truth, with every distance.

    Parameters
    ----------
    trials : DataFrame
        One row per trial: the ``keys`` columns, ``estimate`` (the participant's matched level) and
        ``truth`` (the target's true level, constant within a cell).
    distances : DataFrame
        One row per (cell, match level): the ``keys`` columns, ``level`` and ``distance`` (metric
        distance between the cell's target image and the match image at that level).
    keys : sequence of str
        The columns that identify a cell.

    Returns
    -------
    DataFrame
        One row per cell that has trials, sorted by ``keys``: the ``keys``; ``trials`` (count);
        ``human_mean``; ``metric_value`` (:func:`refine_minimum` over the cell's levels);
        ``metric_argmin`` (the level of the smallest distance, unrefined); ``truth``; and one
        column ``d_<level>`` per level (``NaN`` where a cell lacks that level).

    Raises
    ------
    AnalysisError
        Missing columns, non-numeric values, a cell whose truth varies, a cell with trials but no
        distances, or a level given twice for a cell.
    """
    keys = list(keys)
    if not keys:
        raise AnalysisError("matching_cells needs at least one cell key column")
    check_columns(trials, [*keys, estimate, truth], "the trials table")
    check_columns(distances, [*keys, level, distance], "the distances table")
    if trials.empty:
        raise AnalysisError("the trials table is empty; nothing to evaluate")
    t = trials[[*keys]].copy()
    t["_estimate"] = _numeric(trials, estimate, "the trials table")
    t["_truth"] = _numeric(trials, truth, "the trials table")
    d = distances[[*keys]].copy()
    d["_level"] = _numeric(distances, level, "the distances table")
    d["_distance"] = _numeric(distances, distance, "the distances table")
    dup = d.duplicated([*keys, "_level"])
    if dup.any():
        row = d[dup].iloc[0]
        raise AnalysisError(
            f"the distances table gives level {row['_level']:g} twice for cell "
            f"{', '.join(f'{k}={row[k]}' for k in keys)}; give one distance per cell and level"
        )
    grouped = t.groupby(keys, sort=True, dropna=False)
    spread = grouped["_truth"].agg(lambda s: s.max() - s.min())
    if (spread > 0).any():
        cell = spread[spread > 0].index[0]
        raise AnalysisError(f"cell {cell!r}: the truth differs between trials; a cell has one target")
    cells = grouped.agg(trials=("_estimate", "size"), human_mean=("_estimate", "mean"), truth=("_truth", "first"))
    cells = cells.reset_index()
    levels = sorted(d["_level"].unique())
    wide = d.pivot_table(index=keys, columns="_level", values="_distance", aggfunc="first")
    rows: list[dict[str, Any]] = []
    for cell in cells.itertuples(index=False):
        key = tuple(getattr(cell, k) for k in keys) if len(keys) > 1 else getattr(cell, keys[0])
        if key not in wide.index:
            raise AnalysisError(f"cell {key!r} has trials but no distances; compute them for its match images")
        series = wide.loc[key].dropna().sort_index()
        values = {
            f"d_{_level_label(lv)}": float(wide.loc[key, lv]) if lv in series.index else math.nan for lv in levels
        }
        rows.append(
            {
                "metric_value": refine_minimum(series.index.to_numpy(), series.to_numpy()),
                "metric_argmin": float(series.idxmin()),
                **values,
            }
        )
    out = pd.concat([cells.reset_index(drop=True), pd.DataFrame(rows)], axis=1)
    order = [
        *keys,
        "trials",
        "human_mean",
        "metric_value",
        "metric_argmin",
        "truth",
        *[f"d_{_level_label(lv)}" for lv in levels],
    ]
    return out[order]


def _pearson(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Pearson r of a (R x C) against b (R x C or C); NaN where a row has no spread."""
    a = np.atleast_2d(a)
    b = np.broadcast_to(b, a.shape)
    ok = np.isfinite(a) & np.isfinite(b)
    n = ok.sum(axis=1)
    a0 = np.where(ok, a, 0.0)
    b0 = np.where(ok, b, 0.0)
    ma = a0.sum(axis=1) / np.maximum(n, 1)
    mb = b0.sum(axis=1) / np.maximum(n, 1)
    da = np.where(ok, a - ma[:, None], 0.0)
    db = np.where(ok, b - mb[:, None], 0.0)
    den = np.sqrt((da**2).sum(axis=1) * (db**2).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((den > 0) & (n > 1), (da * db).sum(axis=1) / np.where(den > 0, den, 1.0), np.nan)


def _mae(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = np.atleast_2d(a)
    diff = np.abs(a - np.broadcast_to(b, a.shape))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a replicate that lost every cell: NaN
        return np.nanmean(diff, axis=1)


@dataclass(frozen=True)
class MatchingResult:
    """A metric's agreement with people in a matching study (:func:`evaluate_matching`).

    Attributes
    ----------
    cells : int
        Cells compared.
    participants : int
    trials : int
    r_human, mae_human : float
        Pearson r and mean absolute error of the metric's values against the human cell means.
    r_truth, mae_truth : float
        The same against the true target levels.
    human_r_truth, human_mae_truth : float
        The human cell means against the truth.
    intervals : dict
        ``{statistic: (low, high)}`` percentile intervals over participant resamples, for the four
        statistics that depend on the participants (empty when ``n_boot`` is 0).
    n_boot : int
    confidence : float
    seed : int
    table : DataFrame
        The per-cell table of :func:`matching_cells`.
    replicates : dict
        ``{statistic: array of n_boot values}`` for the resampled statistics (for
        :func:`paired_difference`).
    """

    cells: int
    participants: int
    trials: int
    r_human: float
    mae_human: float
    r_truth: float
    mae_truth: float
    human_r_truth: float
    human_mae_truth: float
    intervals: dict[str, tuple[float, float]]
    n_boot: int
    confidence: float
    seed: int
    table: pd.DataFrame = field(repr=False)
    replicates: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The figures as a JSON-able dict (without the table); ``<stat>_ci`` for each interval."""
        out: dict[str, Any] = {"cells": self.cells, "participants": self.participants, "trials": self.trials}
        for name in MATCHING_STATISTICS:
            out[name] = _finite_or_none(getattr(self, name))
        for name, (lo, hi) in self.intervals.items():
            out[f"{name}_ci"] = [_finite_or_none(lo), _finite_or_none(hi)]
        out.update(n_boot=self.n_boot, confidence=self.confidence, seed=self.seed, resampled="participants")
        return out


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _participant_cell_sums(
    trials: pd.DataFrame,
    table: pd.DataFrame,
    keys: Sequence[str],
    estimate: str,
    people: pd.Series,
    pids: list[str],
) -> tuple[np.ndarray, np.ndarray]:
    """Sums and counts of the estimates per participant (rows, in ``pids`` order) and cell (columns, ``table``'s)."""
    cell_index = pd.MultiIndex.from_frame(table[list(keys)]) if len(keys) > 1 else pd.Index(table[keys[0]])
    key_values = trials[list(keys)]
    row_cells = pd.MultiIndex.from_frame(key_values) if len(keys) > 1 else pd.Index(key_values[keys[0]])
    col = cell_index.get_indexer(row_cells)
    row = pd.Index(pids).get_indexer(people)
    values = pd.to_numeric(trials[estimate], errors="coerce").to_numpy(dtype=np.float64)
    sums = np.zeros((len(pids), len(table)))
    counts = np.zeros((len(pids), len(table)))
    np.add.at(sums, (row, col), values)
    np.add.at(counts, (row, col), 1.0)
    return sums, counts


def _bootstrap_cell_means(sums: np.ndarray, counts: np.ndarray, n_boot: int, seed: int) -> np.ndarray:
    """Per-cell human means of ``n_boot`` participant resamples (replicates x cells)."""
    n_people = sums.shape[0]
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, n_people, size=(int(n_boot), n_people))
    weights = np.zeros((int(n_boot), n_people))
    np.add.at(weights, (np.repeat(np.arange(int(n_boot)), n_people), draws.ravel()), 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (weights @ sums) / (weights @ counts)  # NaN where no drawn participant saw the cell


def evaluate_matching(
    trials: pd.DataFrame,
    distances: pd.DataFrame,
    *,
    keys: Sequence[str],
    participant: str = "participant_id",
    estimate: str = "estimate",
    truth: str = "truth",
    level: str = "level",
    distance: str = "distance",
    n_boot: int = 1000,
    confidence: float = 0.95,
    seed: int = 0,
) -> MatchingResult:
    """How well a metric's matches agree with people's (and with the truth), with participant bootstraps.

    Parameters
    ----------
    trials, distances, keys, estimate, truth, level, distance
        As in :func:`matching_cells`; ``trials`` also needs the ``participant`` column.
    n_boot : int, default=1000
        Participant resamples (0: no intervals).
    confidence : float, default=0.95
    seed : int, default=0

    Returns
    -------
    MatchingResult

    Raises
    ------
    AnalysisError
        Bad tables (see :func:`matching_cells`), ``n_boot < 0`` or ``confidence`` outside (0, 1).

    Notes
    -----
    Pearson r is NaN when either side has no spread (e.g. a metric that picks the same level in
    every cell); it is reported as such rather than as 0. Missing cells in a replicate (possible in
    unbalanced designs, where no drawn participant saw a cell) are left out of that replicate.

    Examples
    --------
    >>> import pandas as pd
    >>> trials = pd.DataFrame({"participant_id": ["p", "q", "p", "q"], "cell": ["a", "a", "b", "b"],
    ...                        "estimate": [1.0, 2.0, 3.0, 3.0], "truth": [1.0, 1.0, 3.0, 3.0]})
    >>> distances = pd.DataFrame({"cell": ["a"] * 3 + ["b"] * 3, "level": [1, 2, 3] * 2,
    ...                           "distance": [0.0, 1.0, 2.0, 2.0, 1.0, 0.0]})
    >>> r = evaluate_matching(trials, distances, keys=["cell"], n_boot=0)
    >>> r.mae_human, r.mae_truth, r.human_mae_truth
    (0.25, 0.0, 0.25)
    """
    _check_boot(n_boot, confidence)
    check_columns(trials, [participant], "the trials table")
    table = matching_cells(trials, distances, keys=keys, estimate=estimate, truth=truth, level=level, distance=distance)
    metric = table["metric_value"].to_numpy(dtype=np.float64)
    truth_v = table["truth"].to_numpy(dtype=np.float64)
    human = table["human_mean"].to_numpy(dtype=np.float64)
    r_human, mae_human = float(_pearson(metric, human)[0]), float(_mae(metric, human)[0])
    r_truth, mae_truth = float(_pearson(metric, truth_v)[0]), float(_mae(metric, truth_v)[0])
    h_r, h_mae = float(_pearson(human, truth_v)[0]), float(_mae(human, truth_v)[0])

    people = trials[participant].astype(str)
    pids = sorted(people.unique())
    intervals: dict[str, tuple[float, float]] = {}
    if n_boot:
        # Participant x cell sums and counts; a replicate weights each participant by how often it was drawn.
        sums, counts = _participant_cell_sums(trials, table, keys, estimate, people, pids)
        means = _bootstrap_cell_means(sums, counts, n_boot, seed)
        boot = {
            "r_human": _pearson(means, metric),
            "mae_human": _mae(means, metric),
            "human_r_truth": _pearson(means, truth_v),
            "human_mae_truth": _mae(means, truth_v),
        }
        intervals = {name: _interval(boot[name], confidence) for name in _RESAMPLED}
    return MatchingResult(
        cells=int(len(table)),
        participants=len(pids),
        trials=int(len(trials)),
        r_human=r_human,
        mae_human=mae_human,
        r_truth=r_truth,
        mae_truth=mae_truth,
        human_r_truth=h_r,
        human_mae_truth=h_mae,
        intervals=intervals,
        n_boot=int(n_boot),
        confidence=float(confidence),
        seed=int(seed),
        table=table,
        replicates=boot if n_boot else {},
    )


def paired_difference(
    a: MatchingResult, b: MatchingResult, statistic: str = "r_human"
) -> tuple[float, tuple[float, float]]:
    """``statistic`` of ``a`` minus that of ``b``, with a paired participant-bootstrap interval.

    Two evaluations of one study with the same ``seed`` and ``n_boot`` draw the same participant
    resamples, so the per-replicate differences give an interval for the difference itself, which
    is narrower than comparing the two marginal intervals when the metrics err alike.

    Returns
    -------
    (float, (float, float))
        The difference and its percentile interval at ``a.confidence``.

    Raises
    ------
    AnalysisError
        Not resampled, a statistic without replicates, or evaluations that did not draw the same
        resamples (different seed, ``n_boot``, participants or cells).
    """
    if statistic not in _RESAMPLED:
        raise AnalysisError(f"{statistic!r} has no participant replicates; use one of {', '.join(_RESAMPLED)}")
    if not a.replicates or not b.replicates:
        raise AnalysisError("paired_difference needs evaluations with n_boot > 0")
    same = (a.seed, a.n_boot, a.participants, a.cells, a.trials) == (
        b.seed,
        b.n_boot,
        b.participants,
        b.cells,
        b.trials,
    )
    if not same or not a.table[["human_mean"]].equals(b.table[["human_mean"]]):
        raise AnalysisError("paired_difference needs two evaluations of one study with the same seed and n_boot")
    interval = _interval(a.replicates[statistic] - b.replicates[statistic], a.confidence)
    return float(getattr(a, statistic) - getattr(b, statistic)), interval
