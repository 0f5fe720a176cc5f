"""Discard unreliable participants by their control-trial accuracy.

A control trial shows the reference itself as one candidate, so anyone attending picks it. The
default threshold, 0.75, keeps a participant who misses one control in four (a slip of the key)
and drops one who is guessing: with two controls per HIT a random clicker passes (both right)
with probability 1/4, with four controls (two HITs, or a 4-control design) with probability 5/16
(at least three of four), and the paper discarded "slightly under 25%" of its MTurk participants
(Section 3.2.2). Participants with no control answers cannot be checked; they are kept or dropped
by ``keep_unchecked`` (default: dropped), and counted either way.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import pandas as pd

from ...errors import StudyError
from .defaults import DEFAULT_CONTROL_THRESHOLD
from .evaluate import is_simulated
from ..io import read_responses, write_responses

__all__ = [
    "DEFAULT_CONTROL_THRESHOLD",
    "control_accuracy",
    "FilterResult",
    "filter_participants",
    "filter_responses_file",
]


def control_accuracy(responses: pd.DataFrame) -> pd.DataFrame:
    """Per-participant control accuracy.

    Parameters
    ----------
    responses : DataFrame
        The responses table (``participant_id, is_control, choice, expected``).

    Returns
    -------
    DataFrame
        One row per participant (all participants, in first-appearance order): ``participant_id``,
        ``controls`` (control answers), ``controls_correct``, ``control_accuracy`` (NaN without
        controls), ``answers`` (all answers).
    """
    frame = responses.assign(
        _correct=responses["is_control"].astype(bool) & (responses["choice"] == responses["expected"])
    )
    grouped = frame.groupby("participant_id", sort=False)
    table = pd.DataFrame(
        {
            "controls": grouped["is_control"].sum().astype(int),
            "controls_correct": grouped["_correct"].sum().astype(int),
            "answers": grouped.size().astype(int),
        }
    )
    table["control_accuracy"] = (table["controls_correct"] / table["controls"].where(table["controls"] > 0)).astype(
        float
    )
    return table.reset_index()[["participant_id", "controls", "controls_correct", "control_accuracy", "answers"]]


@dataclass(frozen=True)
class FilterResult:
    """Outcome of :func:`filter_participants`.

    Attributes
    ----------
    responses : DataFrame
        The kept participants' answers (controls included).
    participants : DataFrame
        :func:`control_accuracy` plus ``kept`` (bool).
    threshold : float
    """

    responses: pd.DataFrame
    participants: pd.DataFrame
    threshold: float

    @property
    def discarded(self) -> list[str]:
        return [str(p) for p in self.participants.loc[~self.participants["kept"], "participant_id"]]


def filter_participants(
    responses: pd.DataFrame, *, threshold: float = DEFAULT_CONTROL_THRESHOLD, keep_unchecked: bool = False
) -> FilterResult:
    """Keep the participants whose control accuracy is at least ``threshold``.

    Raises
    ------
    StudyError
        ``threshold`` outside [0, 1].
    """
    if not 0.0 <= float(threshold) <= 1.0:
        raise StudyError(f"control threshold {threshold} must be between 0 and 1")
    table = control_accuracy(responses)
    kept = table["control_accuracy"] >= threshold
    kept = kept | (table["control_accuracy"].isna() & keep_unchecked)
    table["kept"] = kept.astype(bool)
    keep_ids = set(table.loc[table["kept"], "participant_id"])
    return FilterResult(
        responses[responses["participant_id"].isin(keep_ids)].reset_index(drop=True), table, float(threshold)
    )


def filter_responses_file(
    path: str | os.PathLike,
    out: str | os.PathLike,
    *,
    threshold: float = DEFAULT_CONTROL_THRESHOLD,
    keep_unchecked: bool = False,
) -> dict[str, Any]:
    """Filter a responses CSV into ``out``.

    Returns
    -------
    dict
        ``out, threshold, participants, kept, discarded`` (count), ``discarded_ids``,
        ``unchecked`` (participants without controls), ``discarded_share``, ``simulated``.
    """
    responses = read_responses(path)
    result = filter_participants(responses, threshold=threshold, keep_unchecked=keep_unchecked)
    if result.responses.empty:
        raise StudyError(f"no participant of {path} reaches control accuracy {threshold}; nothing to write")
    write_responses(out, result.responses)
    n = len(result.participants)
    return {
        "out": str(out),
        "threshold": result.threshold,
        "participants": n,
        "kept": n - len(result.discarded),
        "discarded": len(result.discarded),
        "discarded_share": len(result.discarded) / n,
        "discarded_ids": result.discarded,
        "unchecked": int(result.participants["control_accuracy"].isna().sum()),
        "simulated": is_simulated(responses),
    }
