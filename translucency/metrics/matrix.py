"""Material x material distance matrices of images, and the command line's metric options.

:func:`distance_matrix` computes one metric's pairwise distances of N images with their ids
(optionally debiased for render noise); :func:`mean_distance_matrix` averages that over views (the
lightings of a stimulus set). Reading a stimulus set and writing ``distances.csv`` is one layer up,
in :mod:`translucency.stimuli.distances`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd

from .._progress import progress
from ..errors import MetricError
from .base import Images, Masks, Metric, debiasable_names, entry, get, names, symmetrize
from .debias import debias_distance_matrix

__all__ = ["View", "check_debiasable", "distance_matrix", "mean_distance_matrix", "metric_options", "available_metrics"]

#: One view of N images: the images (N x H x W x C or a sequence), their object masks (one H x W
#: mask or None per image, or None) and their render-noise variances (N, or None: not debiased).
View = tuple[Images, Masks, np.ndarray | None]


def check_debiasable(metric_name: str) -> None:
    """Refuse ``--debias`` for a metric whose registry entry is not ``debiasable`` (one MetricError line)."""
    registered = entry(metric_name)
    if registered is None or not registered.debiasable:
        raise MetricError(
            f"--debias holds only for metrics whose squared distances add the noise variances of both images"
            f" ({', '.join(debiasable_names())}), not for {metric_name!r}; drop --debias"
        )


def _view_matrix(metric: Metric, view: View, show_progress: bool | None) -> np.ndarray:
    images, masks, noise = view
    matrix = metric.pairwise(images, masks if metric.uses_masks else None, show_progress=show_progress)
    if noise is None:
        return matrix
    check_debiasable(metric.name)
    noise = np.asarray(noise, dtype=np.float64)
    if getattr(metric, "rms", False):  # per-value distances: the variances per value too
        noise = noise / np.asarray(images[0]).size
    return debias_distance_matrix(matrix, noise)


def mean_distance_matrix(
    views: Iterable[View],
    ids: Sequence[str],
    metric: str | Metric,
    *,
    count: int | None = None,
    desc: str | None = None,
    show_progress: bool | None = False,
    **options: Any,
) -> pd.DataFrame:
    """The mean over ``views`` of the material x material matrix of ``metric``.

    Parameters
    ----------
    views : iterable of (images, masks, noise)
        One :data:`View` per lighting, each of the N images of ``ids`` in that order; an iterator
        may load each view's images only when it is asked for the next.
    ids : sequence of str
        The N ids (index and columns of the result).
    metric : str or Metric
        A registry name (built with ``options``) or a built metric.
    count, desc : optional
        The number of views and the label of the progress bar.
    show_progress : bool or None, default=False
        Progress bars on stderr (None: when stderr is a terminal).

    Returns
    -------
    DataFrame
        N x N float64, index (named ``material_id``) and columns ``ids``; symmetric with a zero
        diagonal. Views with noise variances are debiased before averaging
        (:func:`translucency.metrics.debias.debias_distance_matrix`; only for metrics whose registry
        entry is ``debiasable``).

    Raises
    ------
    MetricError
        Unknown metric or option, no views, images that are not N of one shape, noise for a metric
        that cannot be debiased.
    """
    if isinstance(metric, str):
        metric = get(metric, **options)
    ids = [str(x) for x in ids]
    total, n_views = None, 0
    for view in progress(views, total=count, desc=desc or f"{metric.name} per view", enabled=show_progress):
        matrix = _view_matrix(metric, view, show_progress)
        if matrix.shape != (len(ids), len(ids)):
            raise MetricError(f"{matrix.shape[0]} images given for {len(ids)} ids; give one image per id")
        total = matrix if total is None else total + matrix
        n_views += 1
    if total is None:
        raise MetricError("no images given")
    # exactly symmetric: debiasing subtracts v_i and v_j in different orders for (i, j) and (j, i)
    mean = symmetrize(total / n_views)
    return pd.DataFrame(mean, index=pd.Index(ids, name="material_id"), columns=ids)


def distance_matrix(
    images: Images,
    ids: Sequence[str],
    metric: str | Metric,
    *,
    masks: Masks = None,
    noise: np.ndarray | None = None,
    show_progress: bool | None = False,
    **options: Any,
) -> pd.DataFrame:
    """The ids x ids matrix of ``metric`` on ``images`` (debiased when ``noise`` is given).

    One view of :func:`mean_distance_matrix`: ``masks`` matter only for metrics that use them
    (anisoshading); ``noise`` holds each image's render-noise variance in cube-root space.

    Examples
    --------
    >>> import numpy as np
    >>> frame = distance_matrix(np.stack([np.zeros((2, 2)), np.ones((2, 2))]), ["a", "b"], "cubic_root")
    >>> float(frame.loc["a", "b"])
    2.0
    """
    return mean_distance_matrix([(images, masks, noise)], ids, metric, count=1, show_progress=show_progress, **options)


def metric_options(
    metric_name: str,
    *,
    lpips_net: str | None = None,
    lpips_weights: str | os.PathLike | None = None,
    device: str | None = None,
    metric_weights: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """The metric options of the command line's ``--lpips-net``, ``--lpips-weights``, ``--device``
    and ``--metric-weights``.

    ``--device`` is dropped for the NumPy metrics (registry entries with ``cpu_only``: ``cubic_root``,
    ``anisoshading``). ``--metric-weights`` is the ``learned`` metric's weights file; with it,
    ``--lpips-weights`` names the backbone file (its ``backbone_weights``) and the backbone itself
    comes from the weights file. Options that do not apply are an error rather than silently ignored.

    Raises
    ------
    MetricError
        ``--lpips-net`` or ``--lpips-weights`` with a metric other than ``lpips`` (or ``learned`` for
        ``--lpips-weights``), ``--metric-weights`` with a metric other than ``learned``.
    """
    options: dict[str, Any] = {}
    if metric_weights is not None and metric_name != "learned":
        raise MetricError(f"--metric-weights applies to --metric learned only, not {metric_name!r}; drop it")
    if metric_name == "learned":
        if lpips_net is not None:
            raise MetricError("--lpips-net does not apply to --metric learned: its weights file names the backbone")
        if metric_weights is not None:
            options["weights"] = metric_weights
        if lpips_weights is not None:
            options["backbone_weights"] = lpips_weights
    elif lpips_net is not None or lpips_weights is not None:
        if metric_name != "lpips":
            flag = "--lpips-net" if lpips_net is not None else "--lpips-weights"
            raise MetricError(f"{flag} applies to --metric lpips only, not {metric_name!r}; drop it")
        if lpips_net is not None:
            options["net"] = lpips_net
        if lpips_weights is not None:
            options["weights"] = lpips_weights
    registered = entry(metric_name)
    if device is not None and not (registered is not None and registered.cpu_only):
        options["device"] = device
    return options


def available_metrics(
    data_dir: str | os.PathLike | None = None, *, metric_weights: str | os.PathLike | None = None
) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    """Which registered metrics can run here, with the options they need, and why the others cannot.

    Every metric is built once to find out (nothing is downloaded). LPIPS uses, in order, the
    SqueezeNet 1.1 features in ``data_dir/lpips/squeezenet1_1_features.pth`` (``net='squeeze'``)
    when ``data_dir`` has them, else its default AlexNet backbone from ``$TRANSLUCENCY_LPIPS_WEIGHTS``
    or torch's cache. ``learned`` runs only with ``metric_weights`` (``--metric-weights``, the
    weights.json of ``study learn-metric``); its backbone is the file the weights record, else, for
    SqueezeNet weights, ``data_dir``'s (the SHA-256 the weights record is checked either way).

    Returns
    -------
    (dict, dict)
        ``{name: options}`` for the metrics that can be built (pass the options to :func:`get`),
        and ``{name: reason}`` (the one-line MetricError) for the others.
    """
    usable: dict[str, dict[str, Any]] = {}
    reasons: dict[str, str] = {}
    squeeze = Path(data_dir) / "lpips" / "squeezenet1_1_features.pth" if data_dir is not None else None
    for name in names():
        options: dict[str, Any] = {}
        if name == "learned":
            if metric_weights is None:
                reasons[name] = (
                    "needs its weights: pass --metric-weights FILE (the weights.json of translucency study learn-metric)"
                )
                continue
            options = {"weights": Path(metric_weights), **_learned_backbone(Path(metric_weights), squeeze)}
        elif name == "lpips" and squeeze is not None and squeeze.is_file():
            options = {"net": "squeeze", "weights": squeeze}
        try:
            get(name, **options)
        except MetricError as exc:
            reasons[name] = str(exc)
            continue
        usable[name] = options
    return usable, reasons


def _learned_backbone(weights: Path, squeeze: Path | None) -> dict[str, Any]:
    """``{"backbone_weights": squeeze}`` when SqueezeNet weights record no backbone file that is
    still there and ``squeeze`` is one (the weights' SHA-256 check then says whether it is theirs)."""
    from .io import read_channel_weights

    try:
        learned = read_channel_weights(weights)
    except MetricError:
        return {}  # building the metric names the problem
    recorded = learned.provenance.get("backbone_weights")
    if learned.net != "squeeze" or (recorded and Path(recorded).is_file()) or squeeze is None or not squeeze.is_file():
        return {}
    return {"backbone_weights": squeeze}
