"""``translucency report`` and ``translucency demo``."""

from __future__ import annotations

import argparse
from pathlib import Path

from translucency.cli import named
from translucency.cli.options import add_render_options

# report's --method values and the steps' names, from modules that import nothing heavy (the parser
# loads no pipeline)
from translucency.reports.plan import STEP_NAMES
from translucency.reports.presets import METHODS, PAPER_SCALE, REPORT_DEFAULTS, SCALES, TOOLKIT_PAPER_RESOLUTION

# the library's defaults, from modules that import nothing
from translucency.manifold.defaults import N_NEIGHBORS
from translucency.stimuli.defaults import GEOMETRY

__all__ = ["register"]

# What a report folder holds (reports/report.py and reports/pipeline.py write there).
_REPORT_FILES = ("provenance.json", "index.md", "index.html", "figures", "tables", "work")


def register(top: argparse._SubParsersAction, groups: dict) -> None:
    from translucency.cli import add_command, add_deprecated_alias

    for name, func, help_text in (
        ("report", _report, "run the pipeline and write the paper's tables and figures to a report folder"),
        ("demo", _demo, "the whole pipeline at a small scale on built-in defaults"),
    ):
        p = add_command(
            top,
            name,
            func,
            help_text,
            inputs=[("data", ("*",)), ("envmap", None), ("sessions", ("*",)), ("metric_weights", None)],
            outputs=[("out", _REPORT_FILES), ("cache", ())],
            # not reproduce's folder: a report would replace its index.md and index.html and leave its
            # paper-count.json describing another run (issue 31)
            same_kind=("report", "demo"),
        )
        _add_input_options(p, name)
        if name == "report":
            _add_method_options(p)
            _add_size_options(p, add_deprecated_alias)


def _add_input_options(p: argparse.ArgumentParser, name: str) -> None:
    """The options report and demo share: output, data, cache, variant, scheduler, sessions, envmap,
    metric weights."""
    p.add_argument(
        "--out",
        type=Path,
        default=Path("demo-out" if name == "demo" else "report"),
        metavar="DIR",
        help=f"report folder (default {'demo-out' if name == 'demo' else 'report'})",
    )
    p.add_argument(
        "--data",
        type=Path,
        metavar="DIR",
        help="folder with the real data sets (lagunas2019, lanza2021_dynamic, meshes)",
    )
    add_render_options(
        p,
        scheduler_help="dask.distributed scheduler for the renders, the grid's inversions and the judgements "
        "(workers must see --cache and --out)",
        envmap_help="lat-long HDR fill map instead of the procedural sky (the report says which was used)",
    )
    p.add_argument(
        "--sessions",
        type=Path,
        metavar="DIR",
        help="a study export-sessions folder (trials.csv, events.csv): the fine-tuning share and "
        "navigation / fine-tuning time join the report",
    )
    p.add_argument(
        "--metric-weights",
        type=Path,
        metavar="FILE",
        help="the weights.json of study learn-metric: the metric 'learned' joins the metrics, Table 1 and the "
        "matching ranking (its SHA-256 goes into provenance.json)",
    )


def _add_method_options(p: argparse.ArgumentParser) -> None:
    """Report's scale, method, grid, inversion, steps and generality options."""
    p.add_argument(
        "--scale",
        choices=SCALES,
        default=SCALES[0],
        help=f"demo: minutes on a laptop; paper: the paper's sizes ({PAPER_SCALE['materials']} materials at "
        f"{PAPER_SCALE['resolution']} px: many hours on 2 cores)",
    )
    p.add_argument(
        "--method",
        choices=METHODS,
        help="paper: the paper wherever it is explicit; toolkit: the project's own method; both: the two "
        "on the same renders plus an ablation table (default: paper at --scale paper, else toolkit)",
    )
    p.add_argument("--grid-size", type=int, metavar="N", help="N of the N x N Figure 3 grid")
    p.add_argument(
        "--invert",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="inverse rendering on the grid (default: on at paper scale)",
    )
    p.add_argument(
        "--invert-points",
        type=int,
        metavar="N",
        help="inverse-render only N grid points per method, spread evenly over the grid",
    )
    p.add_argument(
        "--known",
        type=int,
        metavar="N",
        help="also recover N known materials not in the manifold by inverse rendering, per method "
        f"(the paper's parameter MAE 0.14 and image error 0.048; default {REPORT_DEFAULTS['known']}; needs --invert)",
    )
    p.add_argument(
        "--steps",
        metavar="STEP,STEP",
        help="comma-separated steps to run (default all: " + ", ".join(STEP_NAMES) + ")",
    )
    p.add_argument("--generality", metavar="G,G", help="comma-separated Table 2 geometries (names or mesh paths)")


def _add_size_options(p: argparse.ArgumentParser, add_deprecated_alias) -> None:
    """Report's manifold and render sizes: count (and its --materials alias), resolution, spp, geometry, neighbours."""
    count = p.add_argument(
        "--count",
        dest="materials",
        type=int,
        metavar="N",
        help=f"materials in the manifold (default {REPORT_DEFAULTS['materials']}; {PAPER_SCALE['materials']} at "
        "--scale paper)",
    )
    add_deprecated_alias(p, "--materials", count)
    p.add_argument(
        "--resolution",
        type=int,
        metavar="PX",
        help=f"image size of the renders (default {REPORT_DEFAULTS['resolution']}; {PAPER_SCALE['resolution']} at "
        f"--scale paper, {TOOLKIT_PAPER_RESOLUTION} with --method toolkit)",
    )
    p.add_argument(
        "--spp",
        type=int,
        metavar="N",
        help=f"samples per pixel of the renders (default {REPORT_DEFAULTS['spp']}; {PAPER_SCALE['spp']} at --scale paper)",
    )
    p.add_argument(
        "--geometry",
        metavar="NAME|PATH",
        help=f"object rendered: a built-in name or a mesh (default {GEOMETRY}; Lucy at --scale paper with --data)",
    )
    p.add_argument(
        "--neighbors",
        type=int,
        metavar="K",
        help=f"Isomap neighbours of the manifold (default {N_NEIGHBORS}, the paper's); needs at least K + 2 materials",
    )


def _config(args: argparse.Namespace, scale: str):
    from translucency.reports.pipeline import configure

    generality = getattr(args, "generality", None)
    return configure(
        scale,
        data_dir=args.data,
        cache_dir=args.cache,
        **named(args, "variant", "scheduler", "envmap", "sessions", "metric_weights"),
        generality_geometries=tuple(g.strip() for g in generality.split(",") if g.strip()) if generality else None,
        **{
            k: getattr(args, k, None)
            for k in (
                "materials",
                "resolution",
                "spp",
                "geometry",
                "neighbors",
                "method",
                "grid_size",
                "invert",
                "invert_points",
                "known",
            )
        },
    )


def _report(args: argparse.Namespace) -> dict:
    from translucency.reports.pipeline import STEPS, run_pipeline, select_steps

    steps = select_steps(args.steps.split(",")) if args.steps is not None else STEPS
    return run_pipeline(_config(args, args.scale), args.out, steps=steps)


def _demo(args: argparse.Namespace) -> dict:
    from translucency.reports.pipeline import run_pipeline

    return run_pipeline(_config(args, "demo"), args.out)
