"""Navigation inside the hull: the triangle-kernel weights of Eq. 3 and the parameter blend of Eq. 5.

The paper (Section 4.2) interpolates the N = 5 nearest samples ``y_j`` of a point ``y`` with a
triangle kernel ``K(r) = max(0, 1 - r / h)``, normalised to sum to one, without giving the width
``h``. Our width is

    h(y) = min(r_(N+1)(y), r_(1)(y) + r_(2)(y))

where ``r_(k)(y)`` is the distance from ``y`` to its k-th nearest sample. Why:

* ``h <= r_(N+1)``: every sample beyond the N nearest has weight 0, so only N samples ever
  contribute, and when the N-th and (N+1)-th nearest swap the outgoing one's weight is already 0.
* ``h <= r_(1) + r_(2)``: at a sample's own position (``r_(1) = 0``) the width shrinks to the
  distance of its nearest other sample, so every other weight is 0 and the sample is reproduced
  exactly (an interpolation, not a smoothing). Away from samples this bound is at least the local
  sample spacing, so several samples blend.
* order statistics of continuous distances are continuous, and so is a minimum of them: ``h`` and
  every weight change continuously with ``y``. Weights are positive for the nearest sample (as
  ``r_(1) < h``) and never negative.

The weights are undefined only where the N + 1 nearest samples are all equally far (``r_(1) =
r_(N+1)``) or two samples share a position; there the tied nearest samples share the weight equally.

Parameters (Eq. 5) are blended with the same weights. The paper's Eq. 5 is a plain weighted
linear mean of all four (``blend="linear"``, what ``--method paper`` uses). The toolkit's default
(``blend="log"``) blends roughness, albedo and g linearly and sigma_t in log space: sigma_t spans
six decades (0.01 .. 10000) and the appearance changes with its order of magnitude (optical
thickness), so the linear mean is dominated by the densest neighbour (equal weights on 0.05 and
5000 give 2500, the log mean 15.8); the log mean (the weighted geometric mean) stays inside the
bounds like the linear one does. docs/reproduction-history.md measures the difference (Figure 3's errors).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..errors import ManifoldError
from ..stimuli.materials import BOUNDS, PARAMETERS, Material
from .defaults import BLENDS, DEFAULT_BLEND

__all__ = [
    "TriangleKernelInterpolator",
    "interpolate_parameters",
    "blend_parameter_rows",
    "LOG_PARAMETERS",
    "BLENDS",
    "DEFAULT_BLEND",
]

#: Parameters interpolated in log space under ``blend="log"``.
LOG_PARAMETERS = ("sigma_t",)


def check_blend(blend: str) -> str:
    """``blend`` if it is one of :data:`BLENDS`, else a :class:`ManifoldError` naming them."""
    if blend not in BLENDS:
        raise ManifoldError(f"unknown Eq. 5 blend {blend!r}: choose from {', '.join(BLENDS)}")
    return blend


class TriangleKernelInterpolator:
    """Triangle-kernel weights over the N nearest samples of a 2-D point (the paper's Eq. 3).

    Parameters
    ----------
    n_neighbors : int, default=5
        N, the samples that contribute (the paper uses 5).

    Attributes
    ----------
    points_ : ndarray of shape (M, 2)
        Sample positions.
    n_samples_ : int
        M.

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, 2.0], [2.0, 0.5], [2.0, 2.0]])
    >>> it = TriangleKernelInterpolator().fit(pts)
    >>> idx, w = it.weights([1.0, 0.0])
    >>> int(idx[0]), float(w[0]), float(w.sum())
    (1, 1.0, 1.0)
    """

    def __init__(self, *, n_neighbors: int = 5) -> None:
        self.n_neighbors = n_neighbors

    def fit(self, points: np.ndarray, y: None = None) -> "TriangleKernelInterpolator":
        """Store the sample positions (M x 2, M > n_neighbors)."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ManifoldError(f"sample positions must be an M x 2 array, got shape {pts.shape}")
        if not np.isfinite(pts).all():
            raise ManifoldError("sample positions contain NaN or infinity")
        k = self.n_neighbors
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 1:
            raise ManifoldError(f"n_neighbors={k!r} must be a positive integer")
        if len(pts) < 2:
            raise ManifoldError(f"interpolation needs at least 2 samples, got {len(pts)}")
        self.points_ = pts
        self.n_samples_ = len(pts)
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "points_"):
            raise ManifoldError("this TriangleKernelInterpolator is not fitted yet: call fit(points) first")

    def weights_many(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indices and weights for many points at once.

        Parameters
        ----------
        xy : array of shape (P, 2)

        Returns
        -------
        indices : ndarray of int, shape (P, N')
            The N' = min(N, M) nearest samples of each point, nearest first.
        weights : ndarray of float64, shape (P, N')
            Their normalised triangle-kernel weights (each row sums to one; beyond the kernel: 0).
        """
        self._check_fitted()
        q = np.asarray(xy, dtype=np.float64)
        if q.ndim == 1:
            q = q[None, :]
        if q.ndim != 2 or q.shape[1] != 2 or not np.isfinite(q).all():
            raise ManifoldError(f"query points must be finite (x, y) pairs, got shape {np.asarray(xy).shape}")
        m = self.n_samples_
        n = min(int(self.n_neighbors), m)
        # Brute force: M is a few hundred at most, P a grid; (P x M) distances are cheap.
        dist = np.sqrt(((q[:, None, :] - self.points_[None, :, :]) ** 2).sum(-1))
        take = min(n + 1, m)
        part = np.argpartition(dist, take - 1, axis=1)[:, :take] if take < m else np.tile(np.arange(m), (len(q), 1))
        part_d = np.take_along_axis(dist, part, axis=1)
        order = np.argsort(part_d, axis=1, kind="stable")
        idx = np.take_along_axis(part, order, axis=1)
        r = np.take_along_axis(part_d, order, axis=1)
        r_far = r[:, n] if take > n else r[:, n - 1] * 2.0 + 1e-300  # fewer than N+1 samples: all inside
        h = np.minimum(r_far, r[:, 0] + (r[:, 1] if r.shape[1] > 1 else r_far))
        idx, r = idx[:, :n], r[:, :n]
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.clip(1.0 - r / h[:, None], 0.0, None)
        total = w.sum(axis=1)
        degenerate = ~(total > 1e-12)
        if degenerate.any():
            # All N+1 nearest equally far (or duplicate positions): share among the tied nearest.
            ties = np.isclose(r[degenerate], r[degenerate, :1], rtol=1e-9, atol=1e-12)
            w[degenerate] = ties.astype(np.float64)
            total = w.sum(axis=1)
        return idx, w / total[:, None]

    def weights(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indices (nearest first) and normalised weights of the N nearest samples of one point."""
        idx, w = self.weights_many(np.asarray(xy, dtype=np.float64).reshape(1, 2))
        return idx[0], w[0]


def blend_parameter_rows(values: np.ndarray, weights: np.ndarray, *, blend: str = DEFAULT_BLEND) -> np.ndarray:
    """Blend rows of ``[roughness, sigma_t, albedo, g]`` with ``weights`` (Eq. 5).

    Parameters
    ----------
    values : array of shape (K, 4)
        Parameters of the contributing samples, columns in :data:`PARAMETERS` order.
    weights : array of shape (K,)
        Non-negative weights summing to one.
    blend : {"log", "linear"}, default="log"
        ``linear``: the paper's weighted mean of every parameter; ``log``: sigma_t in log space.

    Returns
    -------
    ndarray of shape (4,)

    Examples
    --------
    >>> rows = np.array([[0.1, 0.05, 0.5, 0.0], [0.3, 5000.0, 0.9, 0.5]])
    >>> [round(float(v), 1) for v in blend_parameter_rows(rows, np.array([0.5, 0.5]), blend="linear")]
    [0.2, 2500.0, 0.7, 0.2]
    >>> round(float(blend_parameter_rows(rows, np.array([0.5, 0.5]), blend="log")[1]), 1)
    15.8
    """
    check_blend(blend)
    v = np.asarray(values, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    out = np.empty(len(PARAMETERS))
    for j, name in enumerate(PARAMETERS):
        if blend == "log" and name in LOG_PARAMETERS:
            out[j] = float(np.exp(np.dot(w, np.log(v[:, j]))))
        else:
            out[j] = float(np.dot(w, v[:, j]))
    return out


def interpolate_parameters(
    parameters: pd.DataFrame | np.ndarray,
    indices: np.ndarray,
    weights: np.ndarray,
    *,
    blend: str = DEFAULT_BLEND,
) -> Material:
    """The paper's Eq. 5: the material at a point from its samples' parameters and Eq. 3 weights.

    Parameters
    ----------
    parameters : DataFrame with columns roughness, sigma_t, albedo, g, or array of shape (M, 4)
        Parameters of the M samples, rows in the interpolator's order.
    indices, weights : arrays
        From :meth:`TriangleKernelInterpolator.weights`.
    blend : {"log", "linear"}, default="log"
        See :func:`blend_parameter_rows`.

    Returns
    -------
    Material
        Roughness, albedo and g blended linearly; sigma_t linearly too (``linear``, the paper's
        formula) or geometrically (``log``).
    """
    if isinstance(parameters, pd.DataFrame):
        missing = [c for c in PARAMETERS if c not in parameters.columns]
        if missing:
            raise ManifoldError(f"parameters lack column(s) {', '.join(missing)}")
        values = parameters[list(PARAMETERS)].to_numpy(np.float64)
    else:
        values = np.asarray(parameters, dtype=np.float64)
    idx = np.asarray(indices, dtype=np.int64)
    blended = blend_parameter_rows(values[idx], weights, blend=blend)
    # Convex combinations stay inside the bounds; clip only the last-bit overshoot of exp/log.
    lo, hi = BOUNDS["sigma_t"]
    blended[1] = min(max(blended[1], lo), hi)
    return Material(*map(float, blended))
