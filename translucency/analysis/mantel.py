"""Mantel test between two distance matrices over their shared items (paper, Section 4.4.3, Table 2).

The permutation test itself is scikit-bio's :func:`skbio.stats.distance.mantel` (Pearson by
default, two-sided, seeded). This module only matches the two matrices on their labels, checks
them and makes them exactly symmetric and hollow, which scikit-bio requires: distance matrices
averaged over lightings or read back from CSV can differ from their transpose in the last bit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..errors import AnalysisError

__all__ = ["MantelResult", "mantel_test"]


@dataclass(frozen=True)
class MantelResult:
    """Result of :func:`mantel_test`.

    Attributes
    ----------
    r : float
        Correlation between the upper triangles of the two matrices (Pearson or Spearman).
    p : float
        Permutation p-value (NaN when ``permutations=0``).
    n : int
        Number of shared items.
    permutations : int
        Number of permutations used.
    """

    r: float
    p: float
    n: int
    permutations: int

    def __post_init__(self) -> None:
        if self.n < 3:
            raise AnalysisError(f"Mantel test over {self.n} items: it needs at least 3")


def _check_matrix(frame: pd.DataFrame, name: str) -> pd.DataFrame:
    if not isinstance(frame, pd.DataFrame):
        raise AnalysisError(f"{name} must be a square DataFrame labelled by item on both axes")
    if frame.shape[0] != frame.shape[1] or list(map(str, frame.index)) != list(map(str, frame.columns)):
        raise AnalysisError(f"{name} is not a square matrix with the same labels on rows and columns (shape {frame.shape})")
    values = frame.to_numpy(np.float64)
    if not np.isfinite(values).all():
        raise AnalysisError(f"{name} contains NaN or infinity")
    frame = pd.DataFrame(values, index=[str(i) for i in frame.index], columns=[str(c) for c in frame.columns])
    return frame


def mantel_test(
    a: pd.DataFrame,
    b: pd.DataFrame,
    *,
    permutations: int = 999,
    seed: int | None = 0,
    method: str = "pearson",
    alternative: str = "two-sided",
) -> MantelResult:
    """Mantel test between distance matrices ``a`` and ``b`` over the items they share.

    Parameters
    ----------
    a, b : DataFrame
        Square distance matrices labelled by item (e.g. material id) on both axes, as read by
        ``translucency.metrics.io.read_distances``. Items present in only one are dropped.
    permutations : int, default=999
        Permutations of the test (0 skips it and gives ``p = NaN``).
    seed : int or None, default=0
        Seed of the permutations; the same seed gives the same p-value.
    method : {"pearson", "spearman"}, default="pearson"
        Correlation coefficient (the paper's Table 2 reports Pearson).
    alternative : {"two-sided", "greater", "less"}, default="two-sided"

    Returns
    -------
    MantelResult
        ``r``, ``p``, ``n`` (shared items) and ``permutations``.

    Raises
    ------
    AnalysisError
        Not square, differently labelled axes, NaN, fewer than 3 shared items, an asymmetric
        matrix (beyond rounding) or a bad option.

    References
    ----------
    Mantel 1967; the paper, Table 2 (r = 0.82 .. 0.96 between geometries).

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> pts = np.random.default_rng(0).normal(size=(6, 2))
    >>> d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    >>> ids = list("abcdef")
    >>> m = pd.DataFrame(d, index=ids, columns=ids)
    >>> round(mantel_test(m, 2 * m, permutations=99).r, 6)
    1.0
    """
    from skbio import DistanceMatrix
    from skbio.stats.distance import mantel

    if method not in ("pearson", "spearman"):
        raise AnalysisError(f"Mantel method {method!r} is unknown: use 'pearson' or 'spearman'")
    if alternative not in ("two-sided", "greater", "less"):
        raise AnalysisError(f"Mantel alternative {alternative!r} is unknown: use 'two-sided', 'greater' or 'less'")
    if int(permutations) < 0:
        raise AnalysisError(f"permutations={permutations} must be >= 0")
    a = _check_matrix(a, "first distance matrix")
    b = _check_matrix(b, "second distance matrix")
    in_b = set(b.index)
    shared = [i for i in a.index if i in in_b]
    if len(shared) < 3:
        raise AnalysisError(f"the matrices share {len(shared)} items ({', '.join(shared) or 'none'}): the Mantel test needs at least 3")
    matrices = []
    for name, frame in (("first", a), ("second", b)):
        m = frame.loc[shared, shared].to_numpy()
        scale = max(float(np.abs(m).max()), 1e-300)
        if np.abs(m - m.T).max() > 1e-6 * scale:
            raise AnalysisError(f"the {name} distance matrix is not symmetric: average it with its transpose first")
        m = 0.5 * (m + m.T)
        np.fill_diagonal(m, 0.0)
        matrices.append(DistanceMatrix(m, ids=shared))
    r, p, n = mantel(
        matrices[0], matrices[1], method=method, permutations=int(permutations),
        alternative=alternative, seed=seed,
    )
    return MantelResult(r=float(r), p=float(p), n=int(n), permutations=int(permutations))
