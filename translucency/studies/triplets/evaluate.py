"""File-level study analyses behind ``translucency study accuracy | table | agreement``.

Reads a votes or responses CSV and the images, computes the metric distances the triplets need
(:func:`translucency.analysis.accuracy.triplet_distances`) and calls the pure analyses of
:mod:`translucency.analysis.accuracy` and :mod:`translucency.analysis.agreement`.

Responses whose participants are all simulated (worker ids ``SIMW...`` from
``translucency study simulate``) are labelled simulated in every output.
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Sequence

import pandas as pd

from ..._io import atomic_write_csv, atomic_write_text, ensure_writable_dir, write_provenance
from ..._output import markdown_table
from ...analysis.accuracy import (
    accuracy_table,
    responses_accuracy,
    triplet_distances,
    votes_accuracy,
    votes_from_responses,
)
from ...analysis.agreement import fleiss_kappa_votes, triplet_agreement
from ...errors import MetricError, StudyError
from ...metrics import get as get_metric, names as registered_metrics
from ...metrics.matrix import metric_options
from ..io import load_images, load_masks, read_responses, read_votes
from .defaults import CONFIDENCE, N_BOOT

__all__ = ["read_answers", "study_accuracy", "study_table", "study_agreement", "is_simulated"]


def is_simulated(frame: pd.DataFrame) -> bool:
    """Whether every participant of a responses table is a simulated observer (``SIMW...``)."""
    if "participant_id" not in frame.columns or frame.empty:
        return False
    return bool(frame["participant_id"].astype(str).str.startswith("SIMW").all())


def read_answers(votes: str | os.PathLike | None, responses: str | os.PathLike | None) -> tuple[str, pd.DataFrame]:
    """``("votes", frame)`` or ``("responses", frame)`` from exactly one of the two paths."""
    if (votes is None) == (responses is None):
        raise StudyError("give exactly one of --votes or --responses")
    if votes is not None:
        return "votes", read_votes(votes)
    frame = read_responses(responses)
    if (~frame["is_control"]).sum() == 0:
        raise StudyError(f"{responses} holds only control trials; nothing to score")
    return "responses", frame


def _with_distances(
    frame: pd.DataFrame, images: dict, metric_name: str, masks: dict | None, options: dict | None = None
) -> pd.DataFrame:
    return triplet_distances(frame, images, get_metric(metric_name, **(options or {})), masks=masks or None)


def _accuracy(
    kind: str,
    frame: pd.DataFrame,
    images: dict,
    metric_name: str,
    *,
    n_boot: int,
    confidence: float,
    seed: int,
    masks: dict | None = None,
    options: dict | None = None,
):
    if kind == "responses":
        frame = frame[~frame["is_control"]]
    scored = _with_distances(frame, images, metric_name, masks, options)
    run = responses_accuracy if kind == "responses" else votes_accuracy
    return run(scored, metric=metric_name, n_boot=n_boot, confidence=confidence, seed=seed)


def _images_for(frame: pd.DataFrame, images_dir: str | os.PathLike, kind: str) -> tuple[dict, dict]:
    """The images the triplets name, and their object masks where the folder has them."""
    if kind == "responses":
        frame = frame[~frame["is_control"]]
    ids = pd.unique(frame[["reference", "candidate_a", "candidate_b"]].to_numpy().ravel())
    return load_images(images_dir, ids), load_masks(images_dir, ids)


def study_accuracy(
    *,
    images: str | os.PathLike,
    metric: str,
    votes: str | os.PathLike | None = None,
    responses: str | os.PathLike | None = None,
    n_boot: int = N_BOOT,
    confidence: float = CONFIDENCE,
    seed: int = 0,
    metric_weights: str | os.PathLike | None = None,
    lpips_net: str | None = None,
    lpips_weights: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Accuracy of ``metric`` on a votes or responses file (see :mod:`translucency.analysis.accuracy`).

    ``metric_weights``, ``lpips_net`` and ``lpips_weights`` are the command line's
    ``--metric-weights`` (the ``learned`` metric's file), ``--lpips-net`` and ``--lpips-weights`` (see
    :func:`translucency.metrics.matrix.metric_options`).

    Returns
    -------
    dict
        :meth:`AccuracyResult.to_dict` plus ``simulated`` and ``input``.
    """
    options = metric_options(metric, lpips_net=lpips_net, lpips_weights=lpips_weights, metric_weights=metric_weights)
    kind, frame = read_answers(votes, responses)
    arrays, masks = _images_for(frame, images, kind)
    result = _accuracy(
        kind, frame, arrays, metric, n_boot=n_boot, confidence=confidence, seed=seed, masks=masks, options=options
    )
    out = result.to_dict()
    out["simulated"] = is_simulated(frame)
    out["input"] = kind
    return out


def _markdown(table: pd.DataFrame, lightings: Sequence[str], title: str) -> str:
    show = pd.DataFrame({"Metric": table["metric"]})
    for kind in ("majority", "raw"):
        for lt in list(lightings) + ["all"]:
            show[f"{kind.capitalize()} {lt}"] = table[f"{kind}_{lt}"]
    show["Ceiling all"] = table["ceiling_all"]
    return f"{title}\n\n{markdown_table(show, float_format='{:.2f}')}\n"


def study_table(
    *,
    images: str | os.PathLike,
    metrics: Sequence[str] | Mapping[str, Mapping[str, Any]] | None,
    out_dir: str | os.PathLike,
    votes: str | os.PathLike | None = None,
    responses: str | os.PathLike | None = None,
    lightings: Sequence[str] | None = None,
    n_boot: int = N_BOOT,
    seed: int = 0,
    title: str | None = None,
) -> dict[str, Any]:
    """Table 1 (metrics x majority/raw per lighting) as ``table1.csv`` and ``table1.md`` in ``out_dir``.

    ``metrics`` are registry names (built with their defaults), or names mapped to the options each
    is built with (the report's ``available_metrics`` options: ``learned``'s weights file, LPIPS's
    backbone). Metrics that cannot be computed (missing optional dependency or weights, unsuited
    images) are left out and listed with the reason under ``skipped``.

    Returns
    -------
    dict
        ``csv, markdown, metrics, skipped`` ({name: reason}), ``simulated``, ``_table`` (DataFrame).
    """
    kind, frame = read_answers(votes, responses)
    image_arrays, masks = _images_for(frame, images, kind)
    metric_names = list(metrics) if metrics else registered_metrics()
    built_with = dict(metrics) if isinstance(metrics, Mapping) else {}
    results, skipped = [], {}
    for name in metric_names:
        try:
            results.append(
                _accuracy(
                    kind,
                    frame,
                    image_arrays,
                    name,
                    n_boot=n_boot,
                    confidence=0.95,
                    seed=seed,
                    masks=masks,
                    options=dict(built_with.get(name) or {}),
                )
            )
        except (MetricError, ImportError, RuntimeError, ValueError) as exc:
            if isinstance(exc, MetricError) and "unknown metric" in str(exc):
                raise
            skipped[name] = f"{type(exc).__name__}: {exc}".splitlines()[0][:400]
    if not results:
        raise StudyError(f"no metric could be computed: {'; '.join(f'{k}: {v}' for k, v in skipped.items())}")
    table = accuracy_table(results, lightings)
    lightings = [
        c[len("majority_") :]
        for c in table.columns
        if c.startswith("majority_") and c != "majority_all" and not c.startswith("majority_all_")
    ]
    simulated = is_simulated(frame)
    heading = title or ("Table 1 (SIMULATED observers)" if simulated else "Table 1")
    out = ensure_writable_dir(out_dir)
    atomic_write_csv(out / "table1.csv", table)
    atomic_write_text(out / "table1.md", _markdown(table, lightings, f"# {heading}"))
    write_provenance(
        out,
        config={
            "input": str(votes or responses),
            "images": str(images),
            "metrics": metric_names,
            "options": {k: {o: str(v) for o, v in (opts or {}).items()} for k, opts in built_with.items() if opts},
            "n_boot": n_boot,
            "simulated": simulated,
        },
        seeds={"bootstrap": seed},
    )
    return {
        "csv": str(out / "table1.csv"),
        "markdown": str(out / "table1.md"),
        "metrics": [r.metric for r in results],
        "skipped": skipped,
        "simulated": simulated,
        "_table": table,
        "_lightings": list(lightings),
    }


def study_agreement(
    *,
    votes: str | os.PathLike | None = None,
    responses: str | os.PathLike | None = None,
    raters: int | None = None,
    seed: int = 0,
    out: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Per-triplet agreement and Fleiss' kappa of a votes or responses file.

    Returns
    -------
    dict
        ``triplets, mean_agreement, mean_pairwise_agreement, kappa`` (Fleiss), ``randolph_kappa``,
        ``kappa_raters, kappa_triplets,
        kappa_subsampled, kappa_dropped, simulated`` (+ ``by_lighting`` means), and ``out`` when the
        per-triplet table was written.
    """
    kind, frame = read_answers(votes, responses)
    vote_table = votes_from_responses(frame) if kind == "responses" else frame
    per_triplet = triplet_agreement(vote_table)
    kappa = fleiss_kappa_votes(vote_table, raters=raters, seed=seed)
    result: dict[str, Any] = {
        "triplets": len(per_triplet),
        "mean_agreement": float(per_triplet["agreement"].mean()),
        "mean_pairwise_agreement": float(per_triplet["pairwise_agreement"].mean()),
        "kappa": kappa.kappa,
        "randolph_kappa": kappa.randolph,
        "kappa_raters": kappa.raters,
        "kappa_triplets": kappa.triplets,
        "kappa_subsampled": kappa.subsampled,
        "kappa_dropped": kappa.dropped,
        "simulated": is_simulated(frame),
    }
    if "lighting" in per_triplet.columns:
        result["by_lighting"] = {
            str(k): {
                "mean_agreement": float(g["agreement"].mean()),
                "mean_pairwise_agreement": float(g["pairwise_agreement"].mean()),
            }
            for k, g in per_triplet.groupby("lighting", sort=False)
        }
    if out is not None:
        atomic_write_csv(out, per_triplet)
        result["out"] = str(out)
    return result
