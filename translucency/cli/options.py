"""Options that several commands share, each written once (flag, type, metavar, help).

Light: argparse and pathlib only, so that building the parser loads none of the areas.
"""

from __future__ import annotations

import argparse
from pathlib import Path

# the library's defaults, from modules that import nothing
from translucency.metrics.defaults import DEVICE, LPIPS_NET, WEIGHTS_ENV
from translucency.stimuli.defaults import FALLBACK_VARIANT, VARIANT

__all__ = ["METRIC_WEIGHTS_HELP", "add_metric_options", "add_render_options", "add_bootstrap_options"]

METRIC_WEIGHTS_HELP = "with --metric learned: the weights.json of study learn-metric"
_ENVMAP_HELP = "HDR/EXR lat-long fill environment instead of the procedural sky"


def add_metric_options(
    p: argparse.ArgumentParser, *, device: bool = True, metric_weights_help: str = METRIC_WEIGHTS_HELP
) -> None:
    """``--lpips-net``, ``--lpips-weights``, ``--metric-weights`` (the options that
    :func:`translucency.metrics.matrix.metric_options` turns into a metric's) and, with ``device``,
    ``--device``."""
    p.add_argument("--lpips-net", metavar="NAME", help=f"LPIPS backbone: alex, vgg or squeeze (default {LPIPS_NET})")
    p.add_argument(
        "--lpips-weights",
        type=Path,
        metavar="PATH",
        help=f"backbone weights file of lpips or learned (default: ${WEIGHTS_ENV}, then torch's cache; "
        "never downloaded)",
    )
    p.add_argument("--metric-weights", type=Path, metavar="FILE", help=metric_weights_help)
    if device:
        p.add_argument(
            "--device", metavar="DEV", help=f"torch device for ms_ssim, fovvideovdp, lpips (default {DEVICE})"
        )


def add_render_options(
    p: argparse.ArgumentParser,
    *,
    scheduler_help: str = "dask.distributed scheduler address, e.g. tcp://host:8786",
    envmap_help: str | None = _ENVMAP_HELP,
) -> None:
    """``--cache``, ``--variant``, ``--scheduler`` and (unless ``envmap_help`` is None) ``--envmap``:
    where the renders are kept, which Mitsuba variant and which machines render them, and the fill light."""
    p.add_argument("--cache", type=Path, metavar="DIR", help="render cache folder (default: the user cache dir)")
    p.add_argument("--variant", metavar="NAME", help=f"Mitsuba variant (default: {VARIANT}, else {FALLBACK_VARIANT})")
    p.add_argument("--scheduler", metavar="ADDRESS", help=scheduler_help)
    if envmap_help is not None:
        p.add_argument("--envmap", type=Path, metavar="FILE", help=envmap_help)


def add_bootstrap_options(
    p: argparse.ArgumentParser,
    *,
    n_boot: int,
    confidence: float | None,
    resamples: str = "bootstrap replicates",
    dest: str | None = None,
) -> None:
    """``--bootstrap`` (into ``dest``, default ``bootstrap``), ``--confidence`` (unless ``confidence``
    is None: the command takes none) and ``--seed``, none with a default of its own: ``n_boot`` and
    ``confidence`` are the library's, quoted in the help."""
    p.add_argument(
        "--bootstrap", dest=dest, type=int, metavar="N", help=f"{resamples} (0: no intervals; default {n_boot})"
    )
    if confidence is not None:
        p.add_argument(
            "--confidence", type=float, metavar="X", help=f"level of the bootstrap intervals (default {confidence})"
        )
    p.add_argument("--seed", type=int, metavar="K", help="bootstrap seed (default: the library's)")
