"""``translucency reproduce``: the paper at its own count, one command and one folder; ``--page``
writes docs/reproduction.md from such a run's summary."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# the library's defaults and file names, from a module that imports nothing (the parser loads no pipeline)
from translucency.reports.presets import METHODS, REPRODUCE_DEFAULTS as _DEFAULTS, RUNS_NAME, SUMMARY_NAME

from translucency.cli import named
from translucency.manifold.defaults import N_NEIGHBORS

from .reports import _REPORT_FILES

__all__ = ["register"]

#: What a run writes in --out besides a report's files.
RUN_FILES = (SUMMARY_NAME, RUNS_NAME)


def register(top: argparse._SubParsersAction, groups: dict) -> None:
    from translucency.cli import add_command
    from translucency.cli.options import add_render_options

    p = add_command(
        top,
        "reproduce",
        _reproduce,
        "the paper at its count in one folder (renders, manifold, inverse rendering, checks, report, "
        "paper-count.json); --page writes docs/reproduction.md from a run's summary",
        inputs=[("data", ("*",)), ("envmap", None), ("summary", None), ("also", None), ("metric_weights", None)],
        outputs=[("out", (*_REPORT_FILES, *RUN_FILES)), ("page", None), ("readme", None)],
        # a report's or demo's folder is refused as report refuses this one: a reproduction written
        # over it replaced index.md (with "Run failed", when stopped) and left the old index.html (issue 31)
        same_kind=("reproduce",),
    )
    p.add_argument("--out", type=Path, metavar="DIR", help="run folder (a killed run resumes in it)")
    p.add_argument("--data", type=Path, metavar="DIR", help="folder with meshes/lucy.obj, armadillo.obj, bunny.obj")
    p.add_argument(
        "--method",
        choices=METHODS,
        help=f"paper, toolkit or both on the same renders (default {_DEFAULTS['method']})",
    )
    p.add_argument(
        "--count", dest="materials", type=int, metavar="N", help=f"materials (default {_DEFAULTS['materials']})"
    )
    p.add_argument("--resolution", type=int, metavar="PX", help=f"stimulus size (default {_DEFAULTS['resolution']})")
    p.add_argument(
        "--spp", type=int, metavar="N", help=f"first batch of samples per pixel (default {_DEFAULTS['spp']})"
    )
    p.add_argument(
        "--noise-target",
        type=float,
        metavar="X",
        help=f"more samples until every stimulus's noise ratio is at most X (default {_DEFAULTS['noise_target']})",
    )
    p.add_argument("--max-spp", type=int, metavar="N", help=f"most samples per pixel (default {_DEFAULTS['max_spp']})")
    p.add_argument("--grid-size", type=int, metavar="N", help=f"N x N Figure 3 grid (default {_DEFAULTS['grid_size']})")
    p.add_argument(
        "--invert-points",
        type=int,
        metavar="N",
        help="inverse-render N grid points per method, spread over the grid (default: every point)",
    )
    p.add_argument("--known", type=int, metavar="N", help=f"known materials recovered (default {_DEFAULTS['known']})")
    p.add_argument(
        "--known-hires",
        type=int,
        metavar="N",
        help=f"the first N of them recovered again from --hires-resolution targets (default {_DEFAULTS['known_hires']})",
    )
    p.add_argument(
        "--hires-resolution",
        type=int,
        metavar="PX",
        help=f"their targets' and evaluations' size (default {_DEFAULTS['hires_resolution']}, the paper's)",
    )
    p.add_argument(
        "--judge-spp",
        type=int,
        metavar="N",
        help=f"samples of Figure 3's noise-free judgements, two halves (default {_DEFAULTS['judge_spp']})",
    )
    p.add_argument(
        "--judge-seeds", type=int, metavar="K", help=f"fresh seeds per point (default {_DEFAULTS['judge_seeds']})"
    )
    p.add_argument("--geometry", metavar="NAME|PATH", help="reference geometry (default: DATA/meshes/lucy.obj)")
    p.add_argument("--generality", metavar="G,G", help="Table 2 geometries (default: Armadillo, Bunny, sphere, cube)")
    p.add_argument("--neighbors", type=int, metavar="K", help=f"Isomap neighbours (default {N_NEIGHBORS}, the paper's)")
    p.add_argument(
        "--metric-weights",
        type=Path,
        metavar="FILE",
        help="the weights.json of study learn-metric: adds the metrics step, every metric's distances with "
        "'learned' among them (its SHA-256 goes into paper-count.json)",
    )
    add_render_options(
        p, scheduler_help="dask.distributed scheduler for the renders, the grid's inversions and the judgements"
    )
    _add_page_options(p)


def _add_page_options(p: argparse.ArgumentParser) -> None:
    """--page and what it reads: the run's summary, a further run's, the README to update."""
    p.add_argument(
        "--page",
        type=Path,
        metavar="FILE",
        help="write this page (docs/reproduction.md) from --summary instead of running; the summary and the "
        "run's figures are copied to its folder's reproduction/",
    )
    p.add_argument("--summary", type=Path, metavar="FILE", help="the run's paper-count.json (default: --out's)")
    p.add_argument(
        "--readme",
        type=Path,
        metavar="FILE",
        help="with --page: also write the run's headline numbers between the reproduction-headline markers of this "
        "README",
    )
    p.add_argument(
        "--also",
        type=Path,
        metavar="FILE",
        help="with --page: another run's summary on the same renders (e.g. --method paper --invert-points 16), "
        "added to each table under its own name",
    )


def _reproduce(args: argparse.Namespace) -> dict:
    from translucency.errors import TranslucencyError

    if args.page is not None:
        from translucency.reports.reproduction_page import write_reproduction_page

        if args.metric_weights is not None:
            raise TranslucencyError(
                f"--metric-weights {args.metric_weights} applies to a run, not to --page (which only writes the page "
                "from a summary): drop it"
            )

        summary = args.summary or (args.out / "paper-count.json" if args.out is not None else None)
        if summary is None:
            raise TranslucencyError("reproduce --page needs --summary JSON (or --out DIR of a finished run)")
        if args.readme is not None:  # its markers checked before the page is written
            from translucency.reports.readme_headline import check_readme, write_readme_headline

            check_readme(args.readme)
        written = write_reproduction_page(summary, args.page, others=[args.also] if args.also is not None else [])
        if args.readme is not None:
            written["readme"] = write_readme_headline(summary, args.readme)["readme"]
        return written
    if args.readme is not None:
        raise TranslucencyError(
            f"--readme {args.readme} goes with --page (it writes the page's run's headline): add --page"
        )
    if args.out is None:
        raise TranslucencyError("reproduce needs --out DIR (or --page MD --summary JSON to write the page)")
    from translucency.reports.reproduce import reproduce_config, run_reproduce

    generality = tuple(g.strip() for g in args.generality.split(",") if g.strip()) if args.generality else None
    config = reproduce_config(
        data_dir=args.data,
        cache_dir=args.cache,
        generality_geometries=generality,
        **named(
            args,
            "geometry",
            "variant",
            "scheduler",
            "envmap",
            "metric_weights",
            "method",
            "materials",
            "resolution",
            "spp",
            "noise_target",
            "max_spp",
            "grid_size",
            "invert_points",
            "known",
            "known_hires",
            "hires_resolution",
            "judge_spp",
            "judge_seeds",
            "neighbors",
        ),
    )
    return run_reproduce(config, args.out, command=["translucency", *sys.argv[1:]] if sys.argv[0] else None)
