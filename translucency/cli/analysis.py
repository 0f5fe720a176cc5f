"""Subcommands: ``analyze user-study`` and ``study import-sessions``.

Parsing only: every default lives in the library function called (an option left out is not
passed on).
"""

from __future__ import annotations

import argparse
from typing import Any, Mapping

from translucency.cli import deferred, given

# the library's defaults and choices, from a module that imports nothing (the parser loads no pandas)
import translucency.analysis.user_study.defaults as user_study_defaults

__all__ = ["register"]


def _names(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def _format_analysis(result: Mapping[str, Any]) -> str:
    def num(v: Any, spec: str = ".4g") -> str:
        return "nan" if v is None else format(v, spec)

    lines = [
        f"task: {result['task']}  conditions: {' vs '.join(result['conditions'])}  "
        f"subjects: {result['n_subjects']}  trials: {result['n_trials']}"
    ]
    for row in result["anova"]:
        lines.append(
            f"ANOVA {row['dv']}: F({num(row['df1'], 'g')}, {num(row['df2'], 'g')}) = {num(row['F'], '.2f')}, "
            f"p = {num(row['p'])}, p_bonferroni = {num(row['p_bonferroni'])}, eta2_partial = {num(row['eta2_partial'], '.3f')}"
            + (f", GG eps = {num(row['epsilon_gg'], '.3f')}, p_GG = {num(row['p_gg'])}" if "p_gg" in row else "")
        )
    for row in result["wilcoxon"]:
        pair = f" ({row['condition_a']} vs {row['condition_b']})" if "condition_a" in row else ""
        lines.append(
            f"Wilcoxon {row['dv']}{pair}: W = {num(row['W'], '.1f')}, z = {num(row['z'], '.3f')}, p = {num(row['p'])}, "
            f"n_pairs = {row['n_pairs']}, rbc = {num(row['rbc'], '.3f')}"
        )
    lines.append("descriptives (mean, sd, median over trials; 95% t-CI of the per-subject means):")
    for row in result["descriptives"]:
        lines.append(
            f"  {row['dv']:>14} {row['condition']:>12}: n = {row['n']}, mean = {num(row['mean'])}, sd = {num(row['sd'])}, "
            f"median = {num(row['median'])}, CI [{num(row['ci_low'])}, {num(row['ci_high'])}]"
        )
    for note in result["notes"]:
        lines.append(f"note: {note}")
    if result.get("figure"):
        lines.append(f"figure: {result['figure']}")
    for r in result.get("fine_tuning", ()):  # with --events
        lines.append(
            f"fine-tuning ({result['fine_tuning_condition']}, {r['task']}): {r['without_fine_tuning']} of {r['trials']} "
            f"trials finished without slider fine-tuning ({100 * r['share_without_fine_tuning']:.0f} %; paper "
            f"{100 * result['paper_share_without_fine_tuning']:.0f} %); navigation {r['navigation_s_mean']:.1f} s, "
            f"fine-tuning {r['fine_tuning_s_mean']:.1f} s on average"
        )
    return "\n".join(lines)


def _analyze_user_study(args: argparse.Namespace) -> dict[str, Any]:
    from translucency.reports.user_study_analysis import analyze_trials_file

    options = given(
        args,
        "condition",
        "subject",
        "task",
        "wilcoxon_method",
        "targets",
        "stimuli",
        "geometry",
        "resolution",
        "spp",
        "seed",
        "variant",
        "figure",
    )
    if args.cache is not None:
        options["cache_dir"] = args.cache
    if args.dv is not None:
        options["dvs"] = _names(args.dv)
    if args.no_likert:
        options["likert"] = None
    elif args.likert is not None:
        options["likert"] = args.likert
    if args.pair_keys is not None:
        options["pair_keys"] = _names(args.pair_keys)
    if args.conditions is not None:
        options["conditions"] = _names(args.conditions)
    result = analyze_trials_file(args.trials, drop_incomplete=args.drop_incomplete, renders=args.renders, **options)
    if args.events is not None:
        from translucency.reports.user_study_analysis import fine_tuning_from_files

        logs = fine_tuning_from_files(
            args.trials, args.events, **({} if args.log_condition is None else {"condition": args.log_condition})
        )
        result["fine_tuning"] = logs["fine_tuning"]
        result["fine_tuning_condition"] = logs["condition"]
        result["paper_share_without_fine_tuning"] = logs["paper_share_without_fine_tuning"]
    return result


def _import_sessions(args: argparse.Namespace) -> dict[str, Any]:
    from translucency.studies.lanza_sessions import import_sessions

    return import_sessions(args.dir, args.out, **given(args, "format"))


def register(top: argparse._SubParsersAction, groups: dict[str, argparse._SubParsersAction]) -> None:
    """Add ``analyze user-study`` and ``study import-sessions``."""
    from translucency.cli import add_command

    p = add_command(
        groups["analyze"],
        "user-study",
        _analyze_user_study,
        "repeated-measures ANOVA, Wilcoxon signed-rank and descriptives of an editing study's trials table",
        inputs=[("trials", None), ("targets", None), ("stimuli", ("*",)), ("events", None)],
        outputs=[("figure", None)],
        text=_format_analysis,
    )
    p.add_argument("--trials", required=True, metavar="CSV", help="trials CSV (DESIGN.md user-study trials table)")
    p.add_argument(
        "--dv",
        metavar="A,B",
        help=f"variables for the repeated-measures ANOVA (default: {','.join(user_study_defaults.DVS)}, leaving out "
        "those empty in the task)",
    )
    p.add_argument(
        "--likert", metavar="COLUMN", help=f"1..7 rating for the Wilcoxon test (default: {user_study_defaults.LIKERT})"
    )
    p.add_argument("--no-likert", action="store_true", help="skip the Wilcoxon test")
    p.add_argument("--condition", metavar="COLUMN", help=f"condition column (default: {user_study_defaults.CONDITION})")
    p.add_argument(
        "--conditions",
        metavar="A,B",
        help="conditions to compare, in order (default: all, sorted); signs of z and rbc are for A minus B",
    )
    p.add_argument("--subject", metavar="COLUMN", help=f"subject column (default: {user_study_defaults.SUBJECT})")
    p.add_argument(
        "--pair-keys",
        metavar="A,B",
        help=f"columns matching trials across conditions within a subject (default: {','.join(user_study_defaults.PAIR_KEYS)})",
    )
    p.add_argument(
        "--task", metavar="TASK", help="analyse only this task (matching|natural); needed when the file has both"
    )
    p.add_argument(
        "--drop-incomplete", action="store_true", help="leave out subjects missing a condition (named in the output)"
    )
    p.add_argument(
        "--wilcoxon-method",
        choices=user_study_defaults.WILCOXON_METHODS,
        metavar="NAME",
        help=f"how the Wilcoxon p is computed: %(choices)s (default: {user_study_defaults.WILCOXON_METHOD})",
    )
    p.add_argument("--figure", metavar="PNG", help="also draw the per-condition figure (Figure 7/11 style) to this PNG")
    p.add_argument(
        "--events",
        metavar="CSV",
        help="study export-sessions' events.csv: add the share of trials finished "
        "without slider fine-tuning and the navigation / fine-tuning time",
    )
    p.add_argument(
        "--log-condition",
        metavar="NAME",
        help=f"interface of those log analyses (default: {user_study_defaults.LOG_CONDITION})",
    )
    r = p.add_argument_group("error from renders (--renders)")
    r.add_argument(
        "--renders",
        action="store_true",
        help="fill a missing error by rendering each result and its target and taking their cubic root distance",
    )
    r.add_argument("--targets", metavar="CSV", help="CSV of target_id, roughness, sigma_t, albedo, g")
    r.add_argument(
        "--stimuli",
        metavar="DIR",
        help="stimulus set the targets come from: render with its geometry, "
        "size, spp, microfacet distribution and medium scale",
    )
    render = user_study_defaults.RENDER
    r.add_argument(
        "--geometry", metavar="NAME|PATH", help=f"object rendered (default: the set's, else {render['geometry']})"
    )
    r.add_argument(
        "--resolution", type=int, metavar="PX", help=f"image size (default: the set's, else {render['resolution']})"
    )
    r.add_argument("--spp", type=int, metavar="N", help=f"samples per pixel (default: the set's, else {render['spp']})")
    r.add_argument("--seed", type=int, metavar="K", help=f"render seed (default: {user_study_defaults.RENDER_SEED})")
    r.add_argument("--variant", metavar="NAME", help="Mitsuba variant (default: the toolkit's)")
    r.add_argument("--cache", metavar="DIR", help="render cache folder (default: none)")

    p = add_command(
        groups["study"],
        "import-sessions",
        _import_sessions,
        "convert logged sessions of another study into the trials table (DESIGN.md)",
        inputs=[("dir", ("*",))],
        outputs=[("out", None)],
    )
    p.add_argument("dir", metavar="DIR", help="folder of the logged sessions (e.g. lanza2021_dynamic)")
    p.add_argument(
        "--format",
        choices=deferred("translucency.studies.lanza_sessions", "SESSION_FORMATS"),
        metavar="NAME",
        help="layout of the logs (default: lanza2021, the only one)",
    )
    p.add_argument("--out", required=True, metavar="CSV", help="trials CSV to write (atomically)")
