"""A metric learned from triplet answers: non-negative per-channel weights over LPIPS's frozen backbone.

The LPIPS construction (Zhang et al. 2018): each image goes through a fixed ImageNet backbone, each
layer's features are unit-normalised along the channels, and the distance is
``sum_l mean_hw sum_c w_lc (f_ic - f_jc)^2`` with non-negative channel weights ``w``. LPIPS ships
weights fitted to its own 2AFC data; here they are fitted to a study's triplets. The distance is
linear in ``w``, so once :func:`channel_distances` has each needed pair's per-channel term
(features computed once per image), :func:`fit_channel_weights` is a logistic regression with
``w >= 0``: ``P(a chosen over b as closer to r) = sigmoid(d_rb - d_ra)``, every answer weighted by
its votes, an L2 penalty, fitted by L-BFGS-B (scipy) with the bounds. The columns are scaled by
their RMS first (the bounds are unchanged by a positive scale), so that one penalty suits every
layer.

:class:`LearnedMetric` (registry name ``learned``, option ``weights``: the file that
``translucency study learn-metric`` writes) loads the backbone as :class:`LpipsMetric` does (never
downloaded) and replaces its linear layers' weights with the learned ones, so ``distance`` is the
``lpips`` library's forward pass and ``pairwise`` its one-Gram-matrix-per-layer path.

References
----------
Zhang, Isola, Efros, Shechtman and Wang (2018), "The unreasonable effectiveness of deep features
as a perceptual metric", CVPR; Lagunas et al. (2019), "A similarity measure for material
appearance", ACM TOG 38(4) (a metric learned from the same kind of triplets).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .._io import file_sha256  # here too: a public name of this module
from ..errors import MetricError
from .base import ImageLike, Images, Masks, Metric, as_image_batch
from .channel_weights import ChannelWeights
from .lpips import LpipsMetric, backbone_weights_path

__all__ = [
    "Backbone",
    "ChannelWeights",
    "ChannelFit",
    "LearnedMetric",
    "lpips_backbone",
    "channel_distances",
    "fit_channel_weights",
    "file_sha256",
]

#: A backbone: N x H x W x C linear images -> per layer an N x C_l x h_l x w_l array of features
#: unit-normalised along the channels (what :func:`lpips_backbone` returns for the real network).
Backbone = Callable[[np.ndarray], Sequence[Any]]

#: Bytes of float64 Gram blocks held at once by :func:`channel_distances`.
_BLOCK_BYTES = 256 << 20


def lpips_backbone(metric: LpipsMetric, *, show_progress: bool | None = False) -> Backbone:
    """The frozen backbone of an :class:`LpipsMetric`: its display encoding, scaling layer and
    network, each layer unit-normalised (``lpips.normalize_tensor``), as float32 arrays."""

    def features(batch: np.ndarray) -> list[np.ndarray]:
        return [f.numpy() for f in metric.features(batch, show_progress)]

    return features


def channel_distances(layers: Sequence[Any], pairs: np.ndarray) -> np.ndarray:
    """Per pair and channel, ``mean_hw (f_i - f_j)^2``: the terms the learned distance weights.

    Parameters
    ----------
    layers : sequence of arrays
        Per layer N x C x h x w features of the N images (from a :data:`Backbone`).
    pairs : ndarray
        P x 2 image indices.

    Returns
    -------
    ndarray
        P x sum(C) float64, non-negative. Computed from one Gram matrix per channel (blocks of
        channels, float64, features centred over the images first: a common shift leaves every
        difference unchanged and the cancellation smaller).
    """
    import torch

    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    i = torch.from_numpy(pairs[:, 0])
    j = torch.from_numpy(pairs[:, 1])
    columns = []
    for layer in layers:
        f = torch.as_tensor(np.asarray(layer))
        n, c = f.shape[:2]
        f = f.reshape(n, c, -1)
        hw = f.shape[-1]
        step = max(1, int(_BLOCK_BYTES // max(1, 8 * n * max(n, hw))))
        for c0 in range(0, c, step):
            block = f[:, c0 : c0 + step].double()
            block = block - block.mean(dim=0, keepdim=True)
            block = block.permute(1, 0, 2)  # C x N x hw
            gram = torch.bmm(block, block.transpose(1, 2)) / hw  # C x N x N
            diag = torch.diagonal(gram, dim1=1, dim2=2)  # C x N
            d = diag[:, i] + diag[:, j] - 2.0 * gram[:, i, j]  # C x P
            columns.append(torch.clamp(d, min=0.0).T.numpy())
    return np.ascontiguousarray(np.concatenate(columns, axis=1))


@dataclass(frozen=True)
class ChannelFit:
    """The result of :func:`fit_channel_weights`.

    Attributes
    ----------
    weights : ndarray
        Non-negative channel weights (in the units of :func:`channel_distances`).
    loss : float
        Final penalised loss (vote-weighted mean log loss plus the penalty).
    iterations : int
    converged : bool
    seconds : float
    l2 : float
    seed : int
    """

    weights: np.ndarray
    loss: float
    iterations: int
    converged: bool
    seconds: float
    l2: float
    seed: int


def _checked_triplets(
    near: Any, far: Any, votes_near: Any, votes_far: Any, l2: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The fit's inputs as float arrays: T x C terms of the nearer and the farther candidate and T
    votes for each, with answers to fit and a positive penalty; else one MetricError line."""
    near = np.asarray(near, dtype=np.float64)
    far = np.asarray(far, dtype=np.float64)
    va = np.asarray(votes_near, dtype=np.float64)
    vb = np.asarray(votes_far, dtype=np.float64)
    if near.shape != far.shape or near.ndim != 2 or va.shape != (len(near),) or vb.shape != (len(near),):
        raise MetricError(
            f"triplet terms of shapes {near.shape} and {far.shape} with {va.shape} and {vb.shape} votes; give T x C and T"
        )
    if not l2 > 0:
        raise MetricError(f"penalty l2 = {l2} must be positive")
    if float(va.sum() + vb.sum()) <= 0:
        raise MetricError("no answers to fit")
    return near, far, va, vb


def fit_channel_weights(
    near: np.ndarray,
    far: np.ndarray,
    votes_near: np.ndarray,
    votes_far: np.ndarray,
    *,
    l2: float = 1e-3,
    seed: int = 0,
    max_iter: int = 2000,
) -> ChannelFit:
    """Non-negative channel weights from triplet answers (logistic loss, L-BFGS-B).

    Row t is one triplet (reference r, candidates a and b): ``near[t]`` the per-channel terms of
    (r, a), ``far[t]`` those of (r, b), with ``votes_near[t]`` answers for a and ``votes_far[t]``
    for b. The loss is ``sum_t [v_a softplus(-z_t) + v_b softplus(z_t)] / sum v + l2 * |u|^2``
    with ``z_t = (far_t - near_t) . w`` and ``u`` the weights in RMS-scaled columns.

    Parameters
    ----------
    near, far : ndarray
        T x C, from :func:`channel_distances`.
    votes_near, votes_far : ndarray
        T answers each (non-negative).
    l2 : float, default=1e-3
        Penalty on the scaled weights (without one, a larger scale sharpens every satisfied answer
        and the weights grow without bound).
    seed : int, default=0
        Seeds the start (the loss is strictly convex, so the optimum does not depend on it beyond
        the solver's tolerance).
    max_iter : int, default=2000

    Raises
    ------
    MetricError
        Mismatched shapes, no answers, or a non-positive penalty.

    Examples
    --------
    Observers whose distance is channel 0 minus half of channel 1: the negative weight is out of
    bounds, so channel 1 gets none:

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> near, far = rng.uniform(0, 1, (200, 2)), rng.uniform(0, 1, (200, 2))
    >>> diff = far - near
    >>> votes_near = 4.0 * (diff[:, 0] - 0.5 * diff[:, 1] > 0)
    >>> fit = fit_channel_weights(near, far, votes_near, 4 - votes_near)
    >>> bool(fit.weights[0] > 0), float(fit.weights[1])
    (True, 0.0)
    """
    from scipy.optimize import minimize
    from scipy.special import expit

    near, far, va, vb = _checked_triplets(near, far, votes_near, votes_far, l2)
    total = float(va.sum() + vb.sum())
    x = far - near
    scale = np.sqrt((x * x).mean(axis=0))
    scale[scale == 0] = 1.0  # a channel that never differs gets no gradient from the data, only the penalty
    xs = x / scale
    wa, wb = va / total, vb / total

    def value_and_gradient(u: np.ndarray) -> tuple[float, np.ndarray]:
        z = xs @ u
        loss = float(wa @ np.logaddexp(0.0, -z) + wb @ np.logaddexp(0.0, z)) + l2 * float(u @ u)
        # d/dz: -wa * sigmoid(-z) + wb * sigmoid(z)
        dz = -wa * expit(-z) + wb * expit(z)
        return loss, xs.T @ dz + 2.0 * l2 * u

    rng = np.random.default_rng(seed)
    start = rng.uniform(0.5, 1.5, size=x.shape[1])
    t0 = time.perf_counter()
    result = minimize(
        value_and_gradient,
        start,
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.0, None)] * x.shape[1],
        options={"maxiter": max_iter},
    )
    seconds = time.perf_counter() - t0
    weights = np.clip(result.x, 0.0, None) / scale
    return ChannelFit(
        weights=weights,
        loss=float(result.fun),
        iterations=int(result.nit),
        converged=bool(result.success),
        seconds=seconds,
        l2=float(l2),
        seed=int(seed),
    )


class LearnedMetric(Metric):
    """Registry wrapper of a learned channel weighting over the LPIPS backbone.

    Parameters
    ----------
    weights : path
        The weights file of ``translucency study learn-metric`` (``--metric-weights FILE``).
    backbone_weights : path, optional
        The backbone weights file (``--lpips-weights``); else the one the weights file names, else
        ``$TRANSLUCENCY_LPIPS_WEIGHTS`` or torch's cache. Its SHA-256 must be the recorded one.
    device : str, optional
        Torch device (default ``cpu``).

    Raises
    ------
    MetricError
        No or an unreadable weights file, a test backbone's weights, or a backbone file other than
        the one the weights were fitted on.
    """

    name = "learned"

    def __init__(
        self,
        *,
        weights: str | os.PathLike | None = None,
        backbone_weights: str | os.PathLike | None = None,
        device: str | None = None,
    ) -> None:
        from .io import read_channel_weights

        if weights is None:
            raise MetricError(
                "metric 'learned' needs --metric-weights FILE (the weights.json of translucency study learn-metric)"
            )
        self.weights_file = Path(weights)
        self.learned = read_channel_weights(self.weights_file)
        recorded = self.learned.provenance.get("backbone_weights")
        if backbone_weights is None and recorded and Path(recorded).is_file():
            backbone_weights = recorded
        path = backbone_weights_path(self.learned.net, backbone_weights)
        if self.learned.backbone_sha256 and file_sha256(path) != self.learned.backbone_sha256:
            raise MetricError(
                f"backbone weights {path} are not the ones {self.weights_file} was fitted on (SHA-256 differs);"
                " pass the right file with --lpips-weights"
            )
        self.lpips = LpipsMetric(net=self.learned.net, weights=path, exposure=self.learned.exposure, device=device)
        channels = tuple(int(lin.model[-1].weight.shape[1]) for lin in self.lpips.model.lins)
        if channels != self.learned.layer_channels:
            raise MetricError(
                f"{self.weights_file}: layers of {list(self.learned.layer_channels)} channels, but the {self.learned.net}"
                f" backbone has {list(channels)}; the file is damaged"
            )
        import torch

        with torch.no_grad():
            for lin, w in zip(self.lpips.model.lins, self.learned.per_layer()):
                conv = lin.model[-1]
                conv.weight.copy_(torch.from_numpy(w).reshape(conv.weight.shape).to(conv.weight))

    def options(self) -> dict[str, Any]:
        return {"weights": str(self.weights_file), **self.lpips.options()}

    def distance(self, image_a: ImageLike, image_b: ImageLike, *, mask_a: Any = None, mask_b: Any = None) -> float:
        return self.lpips.distance(image_a, image_b)

    def pairwise(self, images: Images, masks: Masks = None, *, show_progress: bool | None = False) -> np.ndarray:
        return self.lpips.pairwise(as_image_batch(images), show_progress=show_progress)
