"""docs/reproduction.md's Figure 3 sections: the judged verdicts of each method's grid points
against Eq. 5, their Wilcoxon test, the plain errors, and this run's verdicts counted again at a
further run's points (:func:`figure3_at_points`, the one result computed on the page).
"""

from __future__ import annotations

from typing import Any, Sequence

import pandas as pd

from ..analysis.figure3 import grid_wilcoxon, verdict_counts
from ..manifold.grid.plan import spread_indices
from ..errors import InputFileError
from .reproduction_text import fmt, md_table, per_method, require_fields, run_label, tested_judge

__all__ = ["figure3_at_points", "figure3_judged_section", "figure3_plain_section"]


def _verdict_rule(s: dict[str, Any]) -> str:
    """How the run's judge called a point: a paired t-test at the level its summary records, or (a
    summary from before issue 29, which records none) the mean difference against its standard error."""
    levels = sorted({c.get("alpha") for c in (s.get("figure3") or {}).values()} - {None})
    if not levels:
        return "a point is below or above Eq. 5 when the mean paired difference exceeds its standard error, else tied"
    alpha = ", ".join(str(a) for a in levels)
    return f"a point is below or above Eq. 5 where a two-sided paired t-test rejects at alpha = {alpha}, else tied"


#: The fields of a method's ``figure3`` entry that a run whose judge leaves the returned-start
#: points unrendered (``judge.returned_start``) records, and the page prints.
_FIGURE3_TEST_FIELDS = ("points", "below", "tie", "above", "rendered", "returned_start", "kept_result", "alpha")


_WILCOXON_FIELDS = ("p_value", "p_value_less", "median_difference", "median_low", "median_high", "nonzero")


def figure3_at_points(entry: dict[str, Any], points: Sequence[int], where: str) -> dict[str, Any]:
    """A summary's ``figure3`` entry (one method's, with its ``by_point`` list) restricted to
    ``points``: the verdict counts, the returned-Eq. 5 and kept counts, the means over the rendered
    points and the Wilcoxon test (:func:`~translucency.analysis.figure3.grid_wilcoxon`) of those
    points alone, e.g. the toolkit's verdicts at the 16 points of a ``--method paper`` run.

    Raises
    ------
    InputFileError
        No ``by_point`` list, or a point that it does not hold (``where`` names the entry).
    """
    if "by_point" not in entry:
        raise InputFileError(f"summary {where} lacks by_point: rerun translucency reproduce (it renders nothing new)")
    rows = pd.DataFrame(entry["by_point"])
    if not len(rows):
        raise InputFileError(f"summary {where}.by_point is empty: nothing to compare at other points")
    rows = rows.set_index("point", drop=False)
    missing = sorted(set(int(p) for p in points) - set(rows.index))
    if missing:
        raise InputFileError(
            f"summary {where}.by_point has no point {missing[0]}: that run did not judge every point compared here"
        )
    subset = rows.loc[[int(p) for p in points]]
    returned = subset["returned"].astype(str)
    return {
        **verdict_counts(subset),
        "alpha": entry["alpha"],
        "returned_start": int((returned == "eq5").sum()),
        "kept_result": int((returned == "optimizer").sum()),
        "wilcoxon": grid_wilcoxon(subset.reset_index(drop=True)).to_dict(),
    }


def _at_others_points(
    s: dict[str, Any], others: Sequence[tuple[str, dict[str, Any]]]
) -> list[tuple[str, dict[str, Any]]]:
    """(label, entry) of this run's methods at as many points as each further run judged, where
    that run judged fewer (an ablation at ``--invert-points K``): the K of this run's grid points
    that ``--invert-points K`` picks (:func:`~translucency.manifold.grid.spread_indices`), as the
    further run picked its own. A point's index counts the points inside its manifold's hull, so
    on one manifold these are the further run's points; on another (a method that builds it
    otherwise) the same spread over this run's grid."""
    out = []
    for n, o in others:
        for om, oc in (o.get("figure3") or {}).items():
            count = len(oc.get("by_point") or [])
            for m, c in s["figure3"].items():
                if count and count < c["points"]:
                    plain = (s.get("figure3_plain") or {}).get(m)
                    require_fields(plain, f"figure3_plain.{m}", ("grid_points",))
                    grid_points = int(plain["grid_points"])
                    label = f"{m} at {count} points spread as {om}'s ({run_label(n, o)})"
                    out.append((label, figure3_at_points(c, spread_indices(grid_points, count), f"figure3.{m}")))
    return out


def _judges_sentence(s: dict[str, Any], others: Sequence[tuple[str, dict[str, Any]]]) -> str:
    """Which further runs were judged otherwise than this one (samples, seeds or estimator); '' when none."""
    keys = ("spp", "seeds", "estimator")
    judges = [(n, o, o.get("judge") or {}) for n, o in others]
    other = [
        f"{run_label(n, o)} at {j.get('spp', '?')} spp under {j.get('seeds', '?')} seeds"
        for n, o, j in judges
        if any(j.get(k) != s["judge"].get(k) for k in keys)
    ]
    if other:
        return f" Judged otherwise: {'; '.join(other)}."
    return " Every run on this page was judged the same way." if others else ""


def _figure3_test_section(s: dict[str, Any], run: str, others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """Figure 3 as a test (a run whose judge renders only the points where the method returned
    other parameters than Eq. 5's): per method the verdicts at the judge's level, the points that
    returned Eq. 5 and kept the optimiser's result, the means over the rendered points, and the
    grid's Wilcoxon test. A missing field is an error naming it, not a default."""
    judge = s["judge"]
    rows, tests = [], []
    at_points = _at_others_points(s, others)
    for m, c in [*per_method(s, others, lambda r: r["figure3"]), *at_points]:
        missing = [f for f in _FIGURE3_TEST_FIELDS if f not in c] + (["wilcoxon"] if not c.get("wilcoxon") else [])
        missing += [f"wilcoxon.{f}" for f in _WILCOXON_FIELDS if c.get("wilcoxon") and f not in c["wilcoxon"]]
        if missing:
            raise InputFileError(f"summary figure3.{m} lacks {', '.join(missing)}: rerun translucency reproduce")
        w = c["wilcoxon"]
        rows.append(
            [
                m,
                c["points"],
                c["returned_start"],
                c["kept_result"],
                c["below"],
                c["tie"],
                c["above"],
                fmt(c["mean_eq5"], 4),
                fmt(c["mean_inverse"], 4),
            ]
        )
        tests.append(
            f"- {m}: two-sided p = {fmt(w['p_value'])} (one-sided, inverse below Eq. 5: {fmt(w['p_value_less'])}) "
            f"over {c['points']} points, {w['nonzero']} of them with a difference other than 0; median difference "
            f"{fmt(w['median_difference'], 4)} (95 % bootstrap interval {fmt(w['median_low'], 4)} to "
            f"{fmt(w['median_high'], 4)})."
        )
    levels = ", ".join(sorted({str(c["alpha"]) for _, c in per_method(s, others, lambda r: r["figure3"])}))
    return [
        "",
        "## Figure 3 judged without render noise: a test",
        "",
        f"Every inverse-rendered grid point where the method returned other parameters than Eq. 5's rendered "
        f"again, both parameter sets, with the debiased estimator ({judge['estimator']}) at {judge['spp']} spp "
        f"under {judge['seeds']} fresh seeds shared by the two; a point is below or above Eq. 5 where a two-sided "
        f"paired t-test of its {judge['seeds']} differences rejects at alpha = {levels}, else tied. Where the method "
        "returned Eq. 5 (its acceptance test refused the optimiser's result, or the optimiser found nothing) the "
        "difference is 0 by construction: those points are ties, counted apart ('returned Eq. 5'), and nothing is "
        "rendered for them, so the mean errors are over the other points ('kept result'). Errors are cubic root "
        f"distances (L2 over the {s['resolution']} x {s['resolution']} x 3 values, mean over the lightings); {run}."
        + _judges_sentence(s, others)
        + (
            " A row 'M at N points spread as ...' is this run's verdicts counted and tested again at the N of its "
            "grid points that `--invert-points N` picks (evenly spread over the grid's row-major order, as the "
            "further run picked its own): the same points where the two runs share a manifold; where a method builds "
            "its manifold otherwise (the paper's from raw distances) its hull holds other grid cells, so these are "
            "the same spread over this run's grid, not the same materials."
            if at_points
            else ""
        ),
        "",
        *md_table(
            [
                "method",
                "points",
                "returned Eq. 5",
                "kept result",
                "below",
                "tie",
                "above",
                "mean Eq. 5 (kept)",
                "mean inverse (kept)",
            ],
            rows,
        ),
        "",
        "Across the grid, a Wilcoxon signed-rank test of inverse minus Eq. 5 over the points (Pratt's treatment "
        "of zeros: the returned-Eq. 5 points are ranked, then dropped):",
        "",
        *tests,
    ]


def figure3_judged_section(s: dict[str, Any], run: str, others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """Figure 3 judged with the debiased estimator under fresh seeds: below, tied, above Eq. 5."""
    judge = s.get("judge") or {}
    if tested_judge(s):
        return _figure3_test_section(s, run, others)
    rows = [
        [m, c["points"], c["below"], c["tie"], c["above"], fmt(c["mean_eq5"], 4), fmt(c["mean_inverse"], 4)]
        for m, c in per_method(s, others, lambda r: r["figure3"])
    ]
    return [
        "",
        "## Figure 3 judged without render noise",
        "",
        f"Every inverse-rendered grid point's Eq. 5 and inverse-rendered parameters rendered again with the debiased "
        f"estimator ({judge.get('estimator', 'evaluate_error_debiased')}) at {judge.get('spp', '?')} spp under "
        f"{judge.get('seeds', '?')} fresh seeds; {_verdict_rule(s)}. Errors are cubic root distances (L2 over the "
        f"{s['resolution']} x {s['resolution']} x 3 values, mean over the lightings); {run}.",
        "",
        *md_table(
            ["method", "points", "below", "tie", "above", "mean Eq. 5", "mean inverse"],
            rows or [["(not judged)", "", "", "", "", "", ""]],
        ),
    ]


def figure3_plain_section(s: dict[str, Any], run: str, others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """Figure 3 as the grid judged it (one plain render per point); nothing when the run has none."""
    if not (s.get("figure3_plain") or {}):
        return []
    rows = [
        [
            m,
            c.get("grid_points"),
            c["points"],
            c["below"],
            c["not_below"],
            fmt(c["mean_eq5"], 4),
            fmt(c["mean_inverse"], 4),
        ]
        for m, c in per_method(s, others, lambda r: r.get("figure3_plain") or {})
    ]
    return [
        "",
        f"The same points as the grid judged them (one plain render each at the stimuli's spp), {run}:",
        "",
        *md_table(
            ["method", "grid points", "inverted", "below Eq. 5", "not below", "mean Eq. 5", "mean inverse"], rows
        ),
    ]
