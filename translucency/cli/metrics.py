"""``translucency distances``: a stimulus set's material x material distance matrix."""

from __future__ import annotations

import argparse
from typing import Any

from translucency.cli import named


def register(top, groups) -> None:
    from translucency.cli import STIMULUS_SET_FILES, add_command, deferred
    from translucency.cli.options import add_metric_options

    p = add_command(
        top,
        "distances",
        _distances,
        "material x material distance matrix of a stimulus set",
        inputs=[("stimuli", STIMULUS_SET_FILES), ("lpips_weights", None), ("metric_weights", None)],
        outputs=[("out", None)],
    )
    p.add_argument("--stimuli", required=True, metavar="DIR", help="stimulus-set folder (translucency render --out)")
    p.add_argument(
        "--metric",
        required=True,
        choices=deferred("translucency.metrics.base", "names"),
        metavar="NAME",
        help="image distance: %(choices)s",
    )
    p.add_argument("--lighting", metavar="L", help="only this lighting (default: mean over all lightings)")
    p.add_argument("--out", required=True, metavar="FILE", help="distances.csv to write (+ FILE.provenance.json)")
    p.add_argument("--debias", action="store_true", help="subtract render-noise variances (cubic_root only)")
    add_metric_options(p)


def _distances(args: argparse.Namespace) -> dict[str, Any]:
    from translucency.stimuli.distances import compute_distances

    run = compute_distances(
        args.stimuli,
        args.metric,
        args.out,
        **named(args, "lighting", "debias", "lpips_net", "lpips_weights", "device", "metric_weights"),
    )
    return {
        "metric": run.metric,
        "materials": run.materials,
        "lightings": run.lightings,
        "seconds": round(run.seconds, 3),
        "out": str(run.out),
    }
