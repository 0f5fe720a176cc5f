"""docs/reproduction.md, generated from a reproduction's summary (``paper-count.json``).

:func:`reproduction_page` turns the summary written by ``translucency reproduce`` into the page's
Markdown; every number on it is a field of that summary, of
:mod:`translucency.reports.paper_values` or of the code's constants (the Method section's prose,
:mod:`translucency.reports.prose`), and every table's caption names the run and its scale.
:func:`write_reproduction_page` writes the page, copies the summary and the run's figures beside it
(``<page folder>/reproduction/``). Nothing here renders, and the one result computed here is a
comparison that needs two summaries: this run's Figure 3 verdicts counted and tested again at a
further run's points (:func:`figure3_at_points`, from the summaries' ``by_point`` lists).
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from typing import Any, Callable, Sequence

import pandas as pd

from .._io import atomic_write_text, ensure_writable_dir
from ..analysis.figure3 import grid_wilcoxon, verdict_counts
from ..manifold.grid.plan import spread_indices
from ..errors import InputFileError
from .methods import PAPER_METHOD, TOOLKIT_METHOD
from .paper_values import PAPER_D_P, PAPER_KNOWN, PAPER_MATERIALS, PAPER_TABLE2, PAPER_VALUES
from .prose import DEPARTURES, PAPER_SILENT, lighting_fill

__all__ = [
    "REQUIRED_FIELDS",
    "FIGURES",
    "read_summary",
    "reproduction_page",
    "write_reproduction_page",
    "fmt",
    "command_line",
    "figure3_at_points",
]

#: The fields a summary must have (the issue's list; ``translucency reproduce`` writes more).
REQUIRED_FIELDS = ("materials", "resolution", "spp", "wall_s", "method", "table2", "d_p", "figure3", "known")
#: The report figures the page shows, with their captions' subjects.
FIGURES = (
    ("manifold_fig2.png", "Figure 2: the manifold, Eq. 3 images inside the hull, one panel per lighting"),
    (
        "manifold_fig3.png",
        "Figure 3: Eq. 5 error (left) and the inverse-rendered error (right) at the grid points, "
        "one plain render each at the stimuli's spp",
    ),
    (
        "manifold_fig4.png",
        "Figure 4: reduced extinction and reduced albedo over the manifold, from the inverse-rendered "
        "parameters; crossed points are not the optimiser's",
    ),
    ("manifold_stability.png", "Leave-one-out stability"),
)
_PAGE_FIGURES = "reproduction"


def fmt(value: Any, digits: int = 3) -> str:
    """A number as the page writes it: ``digits`` significant digits, "n/a" for None or NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, bool) or isinstance(value, int):
        return str(value)
    return f"{float(value):.{digits}g}"


def read_summary(path: str | os.PathLike) -> dict[str, Any]:
    """A reproduction summary, checked for :data:`REQUIRED_FIELDS`.

    Raises
    ------
    InputFileError
        The file is missing, not JSON, or lacks a field (named).
    """
    p = Path(path)
    if not p.is_file():
        raise InputFileError(f"{p}: no such summary (translucency reproduce --out DIR writes DIR/paper-count.json)")
    try:
        summary = json.loads(p.read_text())
    except ValueError as exc:
        raise InputFileError(f"{p} is not JSON: {exc}") from None
    missing = [f for f in REQUIRED_FIELDS if f not in summary]
    if missing:
        raise InputFileError(f"{p} lacks field(s) {', '.join(missing)}: it is not a translucency reproduce summary")
    return summary


def _scale(s: dict[str, Any]) -> str:
    detail = s.get("spp_detail") or {}
    spp = f"median {s['spp']} spp"
    if detail.get("noise_target") is not None:
        spp += (
            f" (first batch {detail.get('first_batch')}, then up to {detail.get('max_spp')} until the noise ratio is "
            f"at most {fmt(detail['noise_target'])}; range {detail.get('min')}-{detail.get('max')}"
            + (f", {detail['above_target']} stimuli still above it" if detail.get("above_target") else "")
            + ")"
        )
    return f"{s['materials']} materials, {s['resolution']} px, {spp}, grid {s.get('grid_size', '?')} x {s.get('grid_size', '?')}"


def _short_scale(s: dict[str, Any]) -> str:
    return f"{s['materials']} materials, {s['resolution']} px, median {s['spp']} spp"


#: Options whose values are folders or files of the machine that ran: the page writes placeholders.
_PLACEHOLDERS = {
    "--out": "OUT",
    "--cache": "CACHE",
    "--data": "DATA",
    "--envmap": "EXR",
    "--metric-weights": "WEIGHTS",
    "--summary": "JSON",
    "--page": "MD",
}


def command_line(command: list[str] | None) -> str:
    """The run's command with its folders as placeholders (OUT, CACHE, DATA, EXR, WEIGHTS)."""
    words = list(command or ["translucency", "reproduce", "..."])
    for i, word in enumerate(words[:-1]):
        if word in _PLACEHOLDERS:
            words[i + 1] = _PLACEHOLDERS[word]
    return " ".join(w for w in words if w != "--json")


def _fill(s: dict[str, Any]) -> str:
    return lighting_fill("EXR" if s.get("envmap") else None)


def _table(header: list[str], rows: list[list[Any]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


def _run_label(name: str, other: dict[str, Any]) -> str:
    """How a table names a further run (``others``): its file, method and scale."""
    return f"run `{name}` ({other['method']}, {_short_scale(other)})"


def _against_paper(
    paper: list[Any],
    this_run: list[Any],
    others: Sequence[tuple[str, dict[str, Any]]],
    cells: Callable[[dict[str, Any]], list[Any]],
) -> list[list[Any]]:
    """The rows of a table that compares the paper's value with this run's and each further run's."""
    return [paper, this_run, *[[_run_label(n, o), *cells(o)] for n, o in others]]


def _per_method(
    s: dict[str, Any],
    others: Sequence[tuple[str, dict[str, Any]]],
    pick: Callable[[dict[str, Any]], dict[str, Any]],
) -> list[tuple[str, Any]]:
    """(method, entry) for this run's methods, then each further run's, named after that run."""
    return [*pick(s).items(), *[(f"{m} ({_run_label(n, o)})", c) for n, o in others for m, c in pick(o).items()]]


def _header_section(s: dict[str, Any], summary_name: str) -> list[str]:
    """The title, the generated-file note, the smaller-run warning and the run's command."""
    smaller = (
        [
            f"**This run is smaller than the paper's** ({s['materials']} of its {PAPER_MATERIALS} materials, "
            f"{s['resolution']} px): its numbers show what the command computes, not the paper at its count; "
            "the paper-count run replaces them (`paper-count.json`).",
            "",
        ]
        if int(s["materials"]) < PAPER_MATERIALS
        else []
    )
    return [
        "# Reproducing the paper: one command, one folder",
        "",
        "<!-- Generated by `translucency reproduce --page docs/reproduction.md --summary "
        "docs/reproduction/paper-count.json`; edit translucency/reports/reproduction_page.py, not this file. -->",
        "",
        *smaller,
        f"Every number on this page comes from the run `{summary_name}` ({_scale(s)}), of the paper's values "
        "(`translucency/reports/paper_values.py`) or of the code's own constants. The run (OUT, CACHE, DATA: "
        "the folders it was given):",
        "",
        "```",
        command_line(s.get("command")),
        "```",
        "",
    ]


def _run_facts_section(s: dict[str, Any]) -> list[str]:
    """The run's method, geometries, fill light, scale, spp choice, wall time and host."""
    hours = float(s["wall_s"]) / 3600.0
    killed = (
        f", {s['unrecorded_invocations']} of them killed before recording their time"
        if s.get("unrecorded_invocations")
        else ""
    )
    return [
        f"- method `{s['method']}`; reference geometry "
        f"{s.get('geometry', '?')}, Table 2 against {', '.join(s.get('generality_geometries') or [])} "
        "(thickness-matched); fill light: " + _fill(s) + ";",
        f"- {_scale(s)};",
        f"- samples per pixel: the paper gives none; {s.get('noise_target_reason', 'see the summary')}"
        + _above_target(s.get("spp_detail") or {})
        + ";",
        f"- wall time {fmt(s['wall_s'], 6)} s ({hours:.2f} h) over {s.get('invocations', 1)} invocation(s)"
        + killed
        + f"; host: {(s.get('host') or {}).get('cpus', '?')} CPUs; finished {s.get('finished', '?')}.",
        "",
    ]


def _other_runs_section(others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """Each further run's name, wall time and command."""
    return [
        line
        for n, o in others
        for line in (
            f"Also on this page, on the same renders: {_run_label(n, o)}, wall time {fmt(o['wall_s'], 6)} s:",
            "",
            "```",
            command_line(o.get("command")),
            "```",
            "",
        )
    ]


def _regenerate_section() -> list[str]:
    """How to regenerate the page."""
    return [
        "To regenerate: run the command above (it resumes a killed run from its render cache and point files), then "
        "`translucency reproduce --page docs/reproduction.md --summary OUT/paper-count.json` (OUT: the command's "
        "`--out` folder; `--also OUT2/paper-count.json` for a further run on the same renders), which writes this page and copies the summary and the figures to `docs/reproduction/` "
        "(`--readme README.md` also writes the run's headline into the README). `make reproduce` does all of it.",
        "",
    ]


def _table2_section(s: dict[str, Any], run: str, others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """Table 2 (generality): the Mantel r per geometry, the paper's against the runs'."""
    geometries = list(s["table2"])
    return [
        "## Table 2: generality",
        "",
        f"Mantel r (Pearson, 999 seeded permutations) between the reference's cubic root distances and each geometry's; "
        f"{run}, the `{s['methods'][0] if s.get('methods') else s['method']}` method; the paper's from {PAPER_MATERIALS} materials."
        + _table2_samples_sentence(s),
        "",
        *_table(
            ["", *geometries],
            _against_paper(
                ["paper (Table 2)", *[fmt(PAPER_TABLE2.get(g.lower())) for g in geometries]],
                ["this run", *[fmt(s["table2"][g]) for g in geometries]],
                others,
                lambda o: [fmt(o["table2"].get(g)) for g in geometries],
            ),
        ),
    ]


def _tested_judge(s: dict[str, Any]) -> bool:
    """Whether the summary is of a run whose judge leaves the returned-start points unrendered (issue
    29's): such a summary must have the fields that came with it; an older one records none of them."""
    return "returned_start" in (s.get("judge") or {})


def _require(entry: dict[str, Any] | None, name: str, fields: Sequence[str]) -> None:
    """One line naming what the summary's ``name`` (or the entry itself) lacks, not a default."""
    missing = [name] if entry is None else [f"{name}.{f}" for f in fields if f not in entry]
    if missing:
        raise InputFileError(f"summary lacks {', '.join(missing)}: rerun translucency reproduce")


def _table2_samples_sentence(s: dict[str, Any]) -> str:
    """What Table 2's other geometries were rendered with (``table2_samples``), for a summary whose judge
    records ``returned_start`` (older summaries record neither); a missing field is an error naming it."""
    if not _tested_judge(s):
        return ""
    samples = s.get("table2_samples")
    _require(samples, "table2_samples", ("spp", "noise_target", "max_spp"))
    if samples["noise_target"] is None:
        return (
            f" The other geometries are rendered at {samples['spp']} spp (the stimuli's first batch, no noise target)."
        )
    return (
        f" The other geometries are rendered as the stimuli are: {samples['spp']} spp, then more up to "
        f"{fmt(samples['max_spp'])} until each noise ratio is at most {fmt(samples['noise_target'])}."
    )


def _stability_section(s: dict[str, Any], run: str, others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """The leave-one-out stability (d_P), the paper's against the runs'."""
    return [
        "",
        "## Stability",
        "",
        f"Mean normalised Procrustes distance of the leave-one-out manifolds, {run}:",
        "",
        *_table(
            ["", "d_P (mean)", "max"],
            _against_paper(
                ["paper (Sec. 4.4.2)", fmt(PAPER_D_P), ""],
                ["this run", fmt(s["d_p"]), fmt(s.get("d_p_max"))],
                others,
                lambda o: [fmt(o["d_p"]), fmt(o.get("d_p_max"))],
            ),
        ),
        *_stability_both_ways(s),
    ]


def _stability_both_ways(s: dict[str, Any]) -> list[str]:
    """d_P of the manifold from raw and from debiased distances on the run's renders, with the median
    and the share of leave-one-out values above the threshold (a summary from before they were
    recorded says so instead of showing a table)."""
    both = s.get("d_p_both")
    if not both:
        return ["", "This run's summary does not record d_P from raw and debiased distances (recorded since issue 30)."]
    labels = {"raw": "raw distances (the paper's method)", "debiased": "debiased distances (the toolkit's)"}
    threshold = next(iter(both.values()))["threshold"]
    rows = [
        [labels.get(kind, kind), fmt(f["mean"]), fmt(f["median"]), fmt(f["max"]), fmt(f["above"]), f["n"]]
        for kind, f in both.items()
    ]
    return [
        "",
        f"The same renders' manifold from raw and from debiased cubic root distances (paper {fmt(PAPER_D_P)}, a mean):",
        "",
        *_table(["distances", "mean", "median", "max", f"share above {fmt(threshold)}", "leave-one-outs"], rows),
    ]


def _above_target(detail: dict[str, Any]) -> str:
    """How many stimuli stayed above the noise target at the most samples (the run's count, not a word)."""
    if detail.get("above_target") is None:
        return ""
    of = f" of {detail['stimuli']}" if detail.get("stimuli") else ""
    return (
        f"; this run: {detail['above_target']}{of} stimuli stayed above the target {fmt(detail.get('noise_target'))} "
        f"at {detail.get('max_spp')} spp"
    )


def _time_section(s: dict[str, Any]) -> list[str]:
    """Where the run's time went: seconds per step and per timed part, summed over the invocations
    that finished (an older summary, which records only the last invocation's steps, says so)."""
    phases = s.get("phase_seconds")
    if not phases:
        return [
            "",
            "This run's summary does not record where its time went beyond the last invocation's steps "
            f"({', '.join(f'{k} {fmt(v, 6)} s' for k, v in (s.get('seconds_last_invocation') or {}).items())}; "
            "parts recorded since issue 30).",
        ]
    steps = s.get("step_seconds") or {}
    rows = [[f"step {name}", fmt(seconds, 6)] for name, seconds in steps.items()]
    rows += [[name, fmt(seconds, 6)] for name, seconds in sorted(phases.items(), key=lambda kv: -kv[1])]
    return [
        "",
        "## Where the time went",
        "",
        f"Wall seconds, summed over the {s.get('timed_invocations', '?')} of {s.get('invocations', '?')} "
        "invocation(s) that recorded them (the others count in the wall time only); the parts are exclusive and "
        "lie inside their steps:",
        "",
        *_table(["", "seconds"], rows),
    ]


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
                    _require(plain, f"figure3_plain.{m}", ("grid_points",))
                    grid_points = int(plain["grid_points"])
                    label = f"{m} at {count} points spread as {om}'s ({_run_label(n, o)})"
                    out.append((label, figure3_at_points(c, spread_indices(grid_points, count), f"figure3.{m}")))
    return out


def _judges_sentence(s: dict[str, Any], others: Sequence[tuple[str, dict[str, Any]]]) -> str:
    """Which further runs were judged otherwise than this one (samples, seeds or estimator); '' when none."""
    keys = ("spp", "seeds", "estimator")
    judges = [(n, o, o.get("judge") or {}) for n, o in others]
    other = [
        f"{_run_label(n, o)} at {j.get('spp', '?')} spp under {j.get('seeds', '?')} seeds"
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
    for m, c in [*_per_method(s, others, lambda r: r["figure3"]), *at_points]:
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
    levels = ", ".join(sorted({str(c["alpha"]) for _, c in _per_method(s, others, lambda r: r["figure3"])}))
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
        *_table(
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


def _figure3_judged_section(s: dict[str, Any], run: str, others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """Figure 3 judged with the debiased estimator under fresh seeds: below, tied, above Eq. 5."""
    judge = s.get("judge") or {}
    if _tested_judge(s):
        return _figure3_test_section(s, run, others)
    rows = [
        [m, c["points"], c["below"], c["tie"], c["above"], fmt(c["mean_eq5"], 4), fmt(c["mean_inverse"], 4)]
        for m, c in _per_method(s, others, lambda r: r["figure3"])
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
        *_table(
            ["method", "points", "below", "tie", "above", "mean Eq. 5", "mean inverse"],
            rows or [["(not judged)", "", "", "", "", "", ""]],
        ),
    ]


def _figure3_plain_section(s: dict[str, Any], run: str, others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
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
        for m, c in _per_method(s, others, lambda r: r.get("figure3_plain") or {})
    ]
    return [
        "",
        f"The same points as the grid judged them (one plain render each at the stimuli's spp), {run}:",
        "",
        *_table(["method", "grid points", "inverted", "below Eq. 5", "not below", "mean Eq. 5", "mean inverse"], rows),
    ]


def _known_materials_section(s: dict[str, Any], run: str, others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """The note on the paper's Figure 3, then the known materials' parameter MAE and image error (and,
    for a summary that records them, the same materials at the paper's second size)."""
    known = s["known"]
    rows = _against_paper(
        [
            "paper (Sec. 4.3, 128 px)",
            "not given",
            fmt(PAPER_KNOWN["mae_128"]),
            fmt(PAPER_KNOWN["image_error_128"]),
            "not given",
        ],
        ["this run", known.get("materials", "?"), *_known_cells(known)],
        others,
        lambda o: [o["known"].get("materials", "?"), *_known_cells(o["known"])],
    )
    hires = _known_hires(s)
    if hires is not None:
        size = hires["resolution"]
        paper = (
            [
                f"paper (Sec. 4.3, {size} px)",
                "not given",
                fmt(PAPER_KNOWN["mae_512"]),
                fmt(PAPER_KNOWN["image_error_512"]),
            ]
            if size == 512
            else [f"paper ({size} px)", "not given", "not given", "not given"]
        )
        rows += [
            [*paper, "not given"],
            [f"this run, {size} px", hires["materials"], *_known_cells(hires)],
            *[
                [f"{_run_label(n, o)}, {size} px", o["known_hires"]["materials"], *_known_cells(o["known_hires"])]
                for n, o in others
                if o.get("known_hires")
            ],
        ]
    return [
        "",
        'The paper shows Figure 3 as a map and says "the error using inverse rendering is lower"; it gives no '
        "count of points.",
        "",
        "## Known materials",
        "",
        f"Known materials (another Halton seed than the set's) rendered like the stimuli and inverted from Eq. 5 at "
        f"the closest grid point; parameter MAE in normalised units (docs/inverse-rendering.md, section 4), image "
        f"error per RGB value over the whole image and over the object's pixels only (the set's mask); {run}:",
        "",
        *_table(["", "materials", "parameter MAE", "image error per value", "per object value"], rows),
        "",
        *(
            []
            if hires is None
            else [
                f"At {hires['resolution']} px the first {hires['materials']} of the same known materials: their targets "
                f"and both evaluations render at {hires['resolution']} px, the start is found from the targets "
                f"box-downsampled to {s['resolution']} px and the fit runs at its recipe's sizes, as the paper inverse "
                "renders at 128 px.",
                "",
            ]
        ),
        "The paper gives its image error as a cubic root metric value without its normalisation; the whole-image "
        "value per RGB value is the one compared with it (the paper's metric is defined over the image). Over the "
        "whole image the background, which renders alike for every material, dilutes the error: the object-only "
        "value is the error of the material itself"
        + ("" if "image_error_object" in known else " (this run's summary predates it: n/a)")
        + ".",
    ]


def _known_hires(s: dict[str, Any]) -> dict[str, Any] | None:
    """The summary's ``known_hires`` (None where it recovered none); a summary whose judge records
    ``returned_start`` must have the field (older ones predate it)."""
    if not _tested_judge(s):
        return s.get("known_hires") or None
    hires = s.get("known_hires")
    _require(hires, "known_hires", ("resolution", "materials", "mae", "image_error"))
    return hires if hires["materials"] else None


def _known_cells(known: dict[str, Any]) -> list[str]:
    """Parameter MAE, image error per value, and per object value (n/a in a summary from before it)."""
    return [fmt(known["mae"]), fmt(known["image_error"]), fmt(known.get("image_error_object"))]


def _figure4_section(s: dict[str, Any], run: str, others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """Figure 4's reduced parameters: Spearman rho with the manifold's axes; nothing when the run has none."""
    if not (s.get("figure4") or {}):
        return []
    rows = [
        [
            m,
            f"{f['source']}, {f['points']} points ({f['from_optimizer']} from the optimiser)",
            q,
            *[fmt(rho.get(a)) for a in ("x", "y", "x+y", "x-y")],
        ]
        for m, f in _per_method(s, others, lambda r: r.get("figure4") or {})
        for q, rho in (f.get("spearman") or {}).items()
    ]
    return [
        "",
        "## Figure 4: the reduced parameters across the manifold",
        "",
        "The paper (Sec. 4.4.4) sees lower sigma_t* and albedo* towards the glass-like end of a diagonal and "
        "brightness along the horizontal axis mostly following the albedo. Spearman rank correlation of log10 "
        "sigma_t* and of albedo* with the manifold's axes and diagonals over Figure 4's points (Isomap's axes "
        f"have no fixed sign: compare magnitudes); {run}:",
        "",
        *_table(["method", "points", "quantity", "x", "y", "x+y", "x-y"], rows),
        *_figure4_claims(s, others),
    ]


def _claim_numbers(key: str, c: dict[str, Any]) -> str:
    """The correlations and p-values that decide one claim, as the page writes them."""
    if key == "glass_diagonal":
        return (
            f"along {c['diagonal']}: rho(sigma_t*) {fmt(c['rho_sigma_t_reduced'])} (p {fmt(c['p_sigma_t_reduced'])}), "
            f"rho(albedo*) {fmt(c['rho_albedo_reduced'])} (p {fmt(c['p_albedo_reduced'])})"
        )
    if key == "brightness_horizontal":
        return f"rho(x) {fmt(c['rho_x'])} (p {fmt(c['p_x'])}), rho(y) {fmt(c['rho_y'])}"
    return (
        f"rho(albedo*) {fmt(c['rho_albedo_reduced'])} (p {fmt(c['p_albedo_reduced'])}); rho(sigma_t*) "
        f"{fmt(c['rho_sigma_t_reduced'])}, rho(roughness) {fmt(c['rho_roughness'])}, rho(g) {fmt(c['rho_g'])}"
    )


def _claims_of(claims: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """(key, test) of each claim a method's ``figure4_claims`` records, in its order (``brightness``
    says how brightness was measured and is not a claim)."""
    return [(k, c) for k, c in claims.items() if isinstance(c, dict)]


def _figure4_claims(s: dict[str, Any], others: Sequence[tuple[str, dict[str, Any]]]) -> list[str]:
    """Each Section 4.4.4 sentence with the test of it and whether the run supports it (a summary from
    before they were recorded says so)."""
    per = _per_method(s, others, lambda r: r.get("figure4_claims") or {})
    if not per:
        return ["", "This run's summary does not test Section 4.4.4's sentences (recorded since issue 30)."]
    lines = ["", "Section 4.4.4's sentences, each as a test (Spearman rank correlations over Figure 4's points):", ""]
    rows = []
    for method, claims in per:
        for key, c in _claims_of(claims):
            rows.append([method, c["claim"], c["test"], _claim_numbers(key, c), "yes" if c["supported"] else "no"])
    lines += _table(["method", "the paper says", "test", "measured", "supported"], rows)
    for method, claims in per:
        if "untested" in claims:
            lines += ["", f"{method}: not tested ({claims['untested']})."]
            continue
        held = [k for k, c in _claims_of(claims) if c["supported"]]
        lines += [
            "",
            f"{method}: brightness is {claims['brightness']}; the run supports "
            + (", ".join(held) if held else "none of the three")
            + "; it does not support "
            + (", ".join(k for k, _ in _claims_of(claims) if k not in held) or "none")
            + ".",
        ]
    return lines


def _figures_section(run: str) -> list[str]:
    """The report's figures, copied beside the page, with their captions."""
    lines = ["", "## Figures", "", f"From the {run}, as the report draws them:", ""]
    for name, caption in FIGURES:
        lines += [f"![{caption}]({_PAGE_FIGURES}/{name})", "", f"*{caption}.*", ""]
    return lines


def _paper_values_section() -> list[str]:
    """The paper's reported values, as paper_values.py writes them."""
    return [
        "## The paper's reported values",
        "",
        "Written once in `translucency/reports/paper_values.py`:",
        "",
        *_table(["value", "paper", "where", "scale"], [[v.key, fmt(v.value), v.where, v.scale] for v in PAPER_VALUES]),
    ]


def _departures_section(s: dict[str, Any] | None = None) -> list[str]:
    """One line per field where the toolkit's method differs from the paper's, and the recipe the
    run itself used where it is not today's."""
    lines = [
        "",
        "## The toolkit's departures",
        "",
        "One line per choice where `--method toolkit` differs from `--method paper` "
        "(`translucency/reports/prose.py: DEPARTURES`, printed into every report's Method section):",
        "",
    ]
    for field in DEPARTURES:
        a, b = getattr(PAPER_METHOD, field, None), getattr(TOOLKIT_METHOD, field, None)
        if a is not None and a != b:
            lines.append(f"- **{field}** ({a} -> {b}): {DEPARTURES[field]}.")
    run_recipe = ((s or {}).get("by_method") or {}).get("toolkit", {}).get("recipe")
    if s is not None and "toolkit" in (s.get("methods") or []) and run_recipe != TOOLKIT_METHOD.recipe:
        lines.append(
            f"- This run's toolkit recipe was `{run_recipe}`, not today's `{TOOLKIT_METHOD.recipe}`."
            if run_recipe
            else f"- This run's summary does not record its recipe: it predates issue 29, when the default was "
            f"`polished`, not today's `{TOOLKIT_METHOD.recipe}` (docs/inverse-rendering.md, sections 6 and 9)."
        )
    if s is not None and "toolkit" in (s.get("methods") or []) and "table2_samples" not in s:
        lines.append(
            "- This run's summary does not record Table 2's samples: it predates `table2_first_batch`, and its other "
            "geometries were rendered as its stimuli were, under the noise target."
        )
    return lines


def _paper_silent_section(s: dict[str, Any]) -> list[str]:
    """What the run chose where the paper says nothing (the fill light first), and why."""
    fill = (
        "fill light (environment)",
        _fill(s),
        "the paper lit its scenes with the Ennis environment map, which is not shipped; pass it with --envmap",
    )
    return [
        "",
        "## Where the paper is silent",
        "",
        "What this run chose where the paper says nothing, and why (`translucency/reports/prose.py`; the report's "
        "Method section prints the same table):",
        "",
        *_table(["left open by the paper", "chosen here", "why"], [list(fill), *[list(r) for r in PAPER_SILENT]]),
    ]


def _history_section() -> list[str]:
    """The pointer to the earlier runs and measurements (reproduction-history.md)."""
    return [
        "",
        "## Earlier runs and the measurements behind the toolkit's choices",
        "",
        "The hand-assembled runs of 24 materials that came before this command, the Beckmann/GGX and stimulus "
        "resolution measurements, and the paper-scale projection are in "
        "[reproduction-history.md](reproduction-history.md), each with its own command and scale.",
        "",
    ]


def reproduction_page(
    summary: dict[str, Any],
    *,
    summary_name: str = "reproduction/paper-count.json",
    others: Sequence[tuple[str, dict[str, Any]]] = (),
) -> str:
    """The Markdown of docs/reproduction.md from a reproduction summary; ``others`` are further runs
    (name, summary), e.g. the paper's method at fewer points on the same renders, whose rows are
    added to each table under their own names."""
    s = summary
    run = f"run `{summary_name}` ({_short_scale(s)})"
    lines = [
        *_header_section(s, summary_name),
        *_run_facts_section(s),
        *_time_section(s),
        *_other_runs_section(others),
        *_regenerate_section(),
        *_table2_section(s, run, others),
        *_stability_section(s, run, others),
        *_figure3_judged_section(s, run, others),
        *_figure3_plain_section(s, run, others),
        *_known_materials_section(s, run, others),
        *_figure4_section(s, run, others),
        *_figures_section(run),
        *_paper_values_section(),
        *_departures_section(s),
        *_paper_silent_section(s),
        *_history_section(),
    ]
    return "\n".join(lines)


def write_reproduction_page(
    summary_path: str | os.PathLike, page_path: str | os.PathLike, others: Sequence[str | os.PathLike] = ()
) -> dict[str, Any]:
    """Write the page from ``summary_path``; copy the summary (under its own name) and the run's
    figures (``<summary folder>/figures/``) into ``<page folder>/reproduction/``.

    Returns
    -------
    dict
        ``page``, ``summary`` (the copy), ``figures`` (copied), ``missing_figures``.
    """
    src = Path(summary_path)
    summary = read_summary(src)
    page = Path(page_path)
    folder = ensure_writable_dir(page.parent / _PAGE_FIGURES)
    kept = folder / src.name  # paper-count.json for the paper-count run
    if src.resolve() != kept.resolve():
        atomic_write_text(kept, json.dumps(summary, indent=1, sort_keys=False, allow_nan=True) + "\n")
    copied, missing = [], []
    for name, _ in FIGURES:
        figure = src.parent / "figures" / name
        if figure.is_file():
            if figure.resolve() != (folder / name).resolve():
                tmp = folder / f".{name}.tmp"
                shutil.copyfile(figure, tmp)
                os.replace(tmp, folder / name)
            copied.append(name)
        elif not (folder / name).is_file():
            missing.append(name)
    extra = []
    for other in others:
        o = Path(other)
        name = f"{o.parent.name}-{o.name}" if o.name == src.name else o.name  # two paper-count.json side by side
        data = read_summary(o)
        atomic_write_text(folder / name, json.dumps(data, indent=1) + "\n")
        extra.append((f"{_PAGE_FIGURES}/{name}", data))
    atomic_write_text(page, reproduction_page(summary, summary_name=f"{_PAGE_FIGURES}/{src.name}", others=extra))
    return {"page": str(page), "summary": str(kept), "figures": copied, "missing_figures": missing}
