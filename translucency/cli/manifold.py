"""Subcommands ``translucency manifold build | stability | compare | grid | invert``."""

from __future__ import annotations

from pathlib import Path

from translucency.cli import deferred, given, named
from translucency.cli.options import METRIC_WEIGHTS_HELP

# the library's defaults and allowed values, from a module that imports nothing (the parser loads no manifold code)
import translucency.manifold.defaults as manifold_defaults

# The choices are the library's registry, read on first use (the parser imports no renderer); no
# default here: an absent --recipe leaves the library's (manifold.inverse.DEFAULT_RECIPE).
_RECIPES = deferred("translucency.manifold.inverse.recipes", "RECIPES")
RECIPE_HELP = (
    "inverse-rendering recipe, one of %(choices)s: verified (the toolkit's default: coarse-to-fine, its "
    "result returned only where a held-out acceptance test at alpha 0.05 says it renders closer than "
    "Eq. 5), polished (the toolkit's before it: no acceptance test) or paper (Section 4.3)"
)


def _build(args):
    from translucency.manifold.build import build_manifold

    return build_manifold(
        args.stimuli,
        args.out,
        **named(args, "distances", "debias", "metric_weights"),
        **given(args, "metric", "n_neighbors", "blend"),
    )


def _stability(args):
    from translucency.manifold.checks import manifold_stability

    return manifold_stability(args.manifold).to_dict()


def _compare(args):
    from translucency.manifold.checks import compare_manifolds

    return compare_manifolds(args.manifold_a, args.manifold_b, **given(args, "permutations", "seed"))


def _grid(args):
    from translucency.manifold.grid import compute_grid

    return compute_grid(
        args.manifold,
        size=args.size,
        **given(args, "method", "recipe", "seed"),
        **named(args, "scheduler", "geometry", "max_points"),
        keep_start=args.keep_start or None,
        resolution=args.resolution,
    )


def _invert(args):
    from translucency.manifold.grid import invert_manifold_point

    row = invert_manifold_point(
        args.manifold,
        args.x,
        args.y,
        **given(args, "recipe", "seed"),
        geometry=args.geometry,
        keep_start=args.keep_start or None,
        resolution=args.resolution,
    )
    if not args.json:  # one line per field: the per-step losses would swamp the table
        row.pop("loss_history", None)
    return row


def register(top, groups) -> None:
    from translucency.cli import MANIFOLD_FILES, STIMULUS_SET_FILES, add_command

    sub = groups["manifold"]
    p = add_command(
        sub,
        "build",
        _build,
        "build a manifold: distances (mean over lightings) -> Isomap -> hull",
        inputs=[("stimuli", STIMULUS_SET_FILES), ("distances", None), ("metric_weights", None)],
        outputs=[("out", MANIFOLD_FILES)],
    )
    p.add_argument(
        "--stimuli", required=True, type=Path, metavar="DIR", help="stimulus-set folder (translucency render)"
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="manifold folder to write")
    p.add_argument(
        "--metric", metavar="NAME", help=f"metric of the distance matrix (default {manifold_defaults.DISTANCE_METRIC})"
    )
    p.add_argument("--metric-weights", type=Path, metavar="FILE", help=METRIC_WEIGHTS_HELP)
    p.add_argument(
        "--neighbors",
        dest="n_neighbors",
        type=int,
        metavar="K",
        help=f"Isomap neighbours (default {manifold_defaults.N_NEIGHBORS}, as the paper)",
    )
    p.add_argument("--distances", type=Path, metavar="CSV", help="use this distances.csv instead of computing one")
    p.add_argument(
        "--debias",
        action="store_true",
        help="remove render noise from the cubic root distances (needs noise_cubic_root; docs/noise.md)",
    )
    p.add_argument(
        "--blend",
        choices=manifold_defaults.BLENDS,
        help="Eq. 5 parameter blend: log (sigma_t in log space) or linear (the paper's formula) "
        f"(default {manifold_defaults.DEFAULT_BLEND})",
    )

    p = add_command(sub, "stability", _stability, "leave-one-out Procrustes stability of a manifold")
    p.add_argument("--manifold", required=True, type=Path, metavar="DIR", help="manifold folder (manifold build)")

    p = add_command(sub, "compare", _compare, "Mantel test between two manifolds' distance matrices")
    p.add_argument("manifold_a", type=Path, metavar="DIR", help="first manifold folder")
    p.add_argument("manifold_b", type=Path, metavar="DIR", help="second manifold folder (the same materials)")
    _mantel_options(p)

    p = add_command(sub, "grid", _grid, "parameters and image errors on an S x S grid inside the hull (grid.csv)")
    p.add_argument("--manifold", required=True, type=Path, metavar="DIR", help="manifold folder (manifold build)")
    p.add_argument("--size", required=True, type=int, metavar="N", help="N of the N x N grid")
    p.add_argument(
        "--method",
        choices=tuple(manifold_defaults.GRID_METHODS),
        help="parameter interpolation (Eq. 5), inverse rendering (Eq. 4) or both "
        f"(default {manifold_defaults.GRID_METHOD})",
    )
    p.add_argument("--recipe", choices=_RECIPES, metavar="NAME", help=RECIPE_HELP)
    p.add_argument("--scheduler", metavar="ADDRESS", help="dask.distributed scheduler address (default: in-process)")
    p.add_argument(
        "--seed", type=int, metavar="K", help=f"seed of the inverse renders (default {manifold_defaults.INVERSE_SEED})"
    )
    p.add_argument("--geometry", metavar="NAME|PATH", help="geometry spec when the stimulus set's is not loadable here")
    p.add_argument("--max-points", type=int, metavar="N", help="only N grid points, spread evenly over the grid")
    _inverse_resolution_option(p)
    p.add_argument(
        "--keep-start",
        action="store_true",
        help="return Eq. 5 where a selection render beats the optimum; "
        "the optimiser's own error is still recorded (optimizer_error)",
    )

    p = add_command(sub, "invert", _invert, "inverse-render the interpolated image at one manifold point (Eq. 4)")
    p.add_argument("--manifold", required=True, type=Path, metavar="DIR", help="manifold folder (manifold build)")
    p.add_argument(
        "--x", required=True, type=float, metavar="X", help="first manifold coordinate of the point (coords.csv units)"
    )
    p.add_argument("--y", required=True, type=float, metavar="X", help="second manifold coordinate of the point")
    p.add_argument("--recipe", choices=_RECIPES, metavar="NAME", help=RECIPE_HELP)
    p.add_argument(
        "--seed", type=int, metavar="K", help=f"seed of the inverse render (default {manifold_defaults.INVERSE_SEED})"
    )
    p.add_argument("--geometry", metavar="NAME|PATH", help="geometry spec when the stimulus set's is not loadable here")
    _inverse_resolution_option(p)
    p.add_argument("--keep-start", action="store_true", help="return Eq. 5 where a selection render beats the optimum")


def _inverse_resolution_option(p) -> None:
    """--resolution of the inverse renders (manifold grid, invert)."""
    p.add_argument(
        "--resolution",
        type=int,
        metavar="PX",
        help="inverse-render at PX px (longest side; the targets are downsampled to it, never "
        "upsampled; default: the recipe's, 128, or the stimuli's size when smaller)",
    )


def _mantel_options(p) -> None:
    """--permutations and --seed of a Mantel test, of no default of their own (manifold compare, compare-human)."""
    p.add_argument(
        "--permutations",
        type=int,
        metavar="N",
        help=f"Mantel permutations (default {manifold_defaults.MANTEL_PERMUTATIONS})",
    )
    p.add_argument("--seed", type=int, metavar="K", help="seed of the permutations (default: the library's)")
