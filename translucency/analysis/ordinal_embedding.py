"""Ordinal embedding: a space of the items fitted to triplet answers ("r is closer to a than to b").

Every answer is one ordinal constraint ``||x_r - x_a|| < ||x_r - x_b||`` (anchor r, near a, far b),
weighted by how many answers said so. Three losses of the literature are fitted:

- **soe**, soft ordinal embedding (Terada & von Luxburg 2014): the squared hinge
  ``max(0, margin + D_ra - D_rb)^2`` with ``margin`` = 0.1 (it also sets the scale);
- **tste**, t-distributed stochastic triplet embedding (van der Maaten & Weinberger 2012): the
  negative log of ``q_ra / (q_ra + q_rb)``, ``q = (1 + D^2 / alpha)^(-(alpha + 1) / 2)`` with
  ``alpha = max(dims - 1, 1)``;
- **ckl**, crowd kernel learning (Tamuz et al. 2011) in its embedding form: the negative log of
  ``(mu + D_rb^2) / (2 mu + D_ra^2 + D_rb^2)`` with ``mu`` = 0.1.

The two probabilistic losses would grow the embedding without bound (a larger scale sharpens every
satisfied constraint), so both carry an L2 penalty ``1e-3 * mean ||x_i||^2`` (t-STE's own
regulariser; it stands in for CKL's trace constraint). Each fit is L-BFGS (scipy.optimize) with the
analytic gradient from ``n_init`` seeded random starts, the lowest loss kept; the result is centred
and rotated to its principal axes, so a seed gives the same coordinates every time.

Written here on scipy rather than taken from cblearn (the scikit-learn-compatible library with all
three): cblearn 0.4.0 requires ``numpy~=1.26`` (this environment has numpy 2) plus numba and
sparse, and its torch extra pins ``torch~=2.1``; installing it would downgrade numpy.

References
----------
Y. Terada, U. von Luxburg (2014), "Local ordinal embedding", ICML; L. van der Maaten, K. Weinberger
(2012), "Stochastic triplet embedding", MLSP; O. Tamuz, C. Liu, S. Belongie, O. Shamir, A. Kalai
(2011), "Adaptively learning the crowd kernel", ICML.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from ..errors import AnalysisError
from ._tables import check_columns
from .accuracy import AccuracyResult, votes_accuracy

__all__ = [
    "EMBEDDING_METHODS",
    "OrdinalEmbedding",
    "embedding_accuracy",
    "embedding_distances",
    "fit_ordinal_embedding",
    "split_triplets",
    "triplet_key",
]

EMBEDDING_METHODS = ("soe", "tste", "ckl")
_SOE_MARGIN = 0.1
_CKL_MU = 0.1
_L2 = 1e-3
_EPS = 1e-12  # keeps sqrt differentiable where two points coincide


@dataclass(frozen=True)
class OrdinalEmbedding:
    """A fitted ordinal embedding.

    Attributes
    ----------
    coords : DataFrame
        One row per item (index: item id), columns ``x1..xK``.
    method : str
        ``soe``, ``tste`` or ``ckl``.
    loss : float
        Final loss (vote-weighted mean over the constraints, plus the penalty).
    iterations : int
        L-BFGS iterations of the kept start.
    converged : bool
        Whether that start met L-BFGS's tolerance before ``max_iter``.
    seed : int
    n_init : int
    n_triplets : int
        Triplets fitted (rows of the votes table with at least one answer).
    n_votes : int
        Answers fitted (each one constraint).
    seconds : float
        Wall time of the fit (every start).
    """

    coords: pd.DataFrame
    method: str
    loss: float
    iterations: int
    converged: bool
    seed: int
    n_init: int
    n_triplets: int
    n_votes: int
    seconds: float

    @property
    def dims(self) -> int:
        return int(self.coords.shape[1])

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "dims": self.dims,
            "loss": self.loss,
            "iterations": self.iterations,
            "converged": self.converged,
            "seed": self.seed,
            "n_init": self.n_init,
            "fit_triplets": self.n_triplets,
            "fit_votes": self.n_votes,
            "seconds": self.seconds,
        }


def triplet_key(votes: pd.DataFrame) -> pd.Series:
    """A triplet's identity: reference and the unordered candidate pair (``lighting`` ignored, so a
    triplet judged under several lightings is one triplet of the embedded items)."""
    check_columns(votes, ("reference", "candidate_a", "candidate_b"), "votes", allow_empty=False)
    a = votes["candidate_a"].astype(str)
    b = votes["candidate_b"].astype(str)
    return votes["reference"].astype(str) + "\x1f" + np.minimum(a, b) + "\x1f" + np.maximum(a, b)


def split_triplets(
    votes: pd.DataFrame, *, test_fraction: float = 0.2, seed: int = 0
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Split a votes table into train and test by triplet (:func:`triplet_key`), seeded.

    Every row of one triplet (e.g. its lightings) lands on the same side, so no held-out triplet was
    seen in training under another lighting. ``round(test_fraction * triplets)`` triplets are held out.

    Raises
    ------
    AnalysisError
        ``test_fraction`` outside (0, 1), or a split that leaves a side empty.
    """
    if not 0 < test_fraction < 1:
        raise AnalysisError(f"test fraction {test_fraction} must be between 0 and 1 (exclusive)")
    keys = triplet_key(votes)
    unique = pd.unique(keys)
    n_test = int(round(test_fraction * len(unique)))
    if n_test == 0 or n_test == len(unique):
        raise AnalysisError(
            f"{len(unique)} triplets cannot be split {1 - test_fraction:.2f}/{test_fraction:.2f}: a side would be empty"
        )
    rng = np.random.default_rng(seed)
    held_out = set(unique[rng.permutation(len(unique))[:n_test]])
    is_test = keys.isin(held_out).to_numpy()
    return votes[~is_test].reset_index(drop=True), votes[is_test].reset_index(drop=True)


def _constraints(votes: pd.DataFrame, index: dict[str, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(anchor, near, far, weight): each triplet gives (r, a, b) with its votes for a and (r, b, a)."""
    r = votes["reference"].astype(str).map(index).to_numpy(dtype=np.int64)
    a = votes["candidate_a"].astype(str).map(index).to_numpy(dtype=np.int64)
    b = votes["candidate_b"].astype(str).map(index).to_numpy(dtype=np.int64)
    va = votes["votes_a"].to_numpy(dtype=float)
    vb = votes["votes_b"].to_numpy(dtype=float)
    anchor, near, far = np.concatenate([r, r]), np.concatenate([a, b]), np.concatenate([b, a])
    weight = np.concatenate([va, vb])
    keep = weight > 0
    return anchor[keep], near[keep], far[keep], weight[keep]


def _scatter(n: int, dims: int, rows: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Sum ``values`` (m x dims) into an n x dims array at ``rows``."""
    return np.stack([np.bincount(rows, values[:, d], minlength=n) for d in range(dims)], axis=1)


def _loss_function(
    method: str, n: int, dims: int, anchor: np.ndarray, near: np.ndarray, far: np.ndarray, weight: np.ndarray
) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
    w = weight / weight.sum()
    alpha = float(max(dims - 1, 1))

    def value_and_gradient(flat: np.ndarray) -> tuple[float, np.ndarray]:
        x = flat.reshape(n, dims)
        u = x[anchor] - x[near]  # r - a
        v = x[anchor] - x[far]  # r - b
        s_near = (u * u).sum(axis=1)
        s_far = (v * v).sum(axis=1)
        # c_near, c_far: d loss / d squared distance, per constraint
        if method == "soe":
            d_near, d_far = np.sqrt(s_near + _EPS), np.sqrt(s_far + _EPS)
            hinge = np.maximum(0.0, _SOE_MARGIN + d_near - d_far)
            loss = float((w * hinge**2).sum())
            c_near = w * hinge / d_near  # 2 h * dD/dS = 2 h / (2 D)
            c_far = -w * hinge / d_far
            penalty = 0.0
        elif method == "tste":
            # log q = -(alpha + 1) / 2 * log(1 + S / alpha); p = q_near / (q_near + q_far)
            log_q_near = -(alpha + 1) / 2 * np.log1p(s_near / alpha)
            log_q_far = -(alpha + 1) / 2 * np.log1p(s_far / alpha)
            log_p = log_q_near - np.logaddexp(log_q_near, log_q_far)
            one_minus_p = -np.expm1(log_p)
            loss = float(-(w * log_p).sum())
            c_near = w * one_minus_p * (alpha + 1) / (2 * (alpha + s_near))
            c_far = -w * one_minus_p * (alpha + 1) / (2 * (alpha + s_far))
            penalty = _L2
        elif method == "ckl":
            total = 2 * _CKL_MU + s_near + s_far
            loss = float(-(w * (np.log(_CKL_MU + s_far) - np.log(total))).sum())
            c_near = w / total
            c_far = -w * (1.0 / (_CKL_MU + s_far) - 1.0 / total)
            penalty = _L2
        else:  # pragma: no cover - checked by the caller
            raise AnalysisError(f"unknown embedding method {method!r}")
        # d S_near / d x_r = 2u, d S_near / d x_a = -2u (and likewise for the far side)
        gu, gv = 2 * c_near[:, None] * u, 2 * c_far[:, None] * v
        grad = _scatter(n, dims, anchor, gu + gv) - _scatter(n, dims, near, gu) - _scatter(n, dims, far, gv)
        if penalty:
            loss += penalty * float((x * x).sum()) / n
            grad = grad + 2 * penalty * x / n
        return loss, grad.ravel()

    return value_and_gradient


def _principal_axes(x: np.ndarray) -> np.ndarray:
    """Centre and rotate to the principal axes, each axis's sign fixed by its largest coordinate."""
    centred = x - x.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    rotated = centred @ vt.T
    signs = np.sign(rotated[np.abs(rotated).argmax(axis=0), np.arange(rotated.shape[1])])
    return rotated * np.where(signs == 0, 1.0, signs)


def fit_ordinal_embedding(
    votes: pd.DataFrame,
    *,
    dims: int,
    method: str = "soe",
    seed: int = 0,
    n_init: int = 4,
    max_iter: int = 2000,
    items: Sequence[str] | None = None,
) -> OrdinalEmbedding:
    """Fit an ordinal embedding to a votes table (every answer one constraint).

    Parameters
    ----------
    votes : DataFrame
        ``reference, candidate_a, candidate_b, votes_a, votes_b`` (extra columns ignored).
    dims : int
        Dimensions K of the embedding (at least 1).
    method : {"soe", "tste", "ckl"}
        Loss (module docstring).
    seed : int
        Seed of the random starts.
    n_init : int, default=4
        Random starts; the lowest final loss is kept.
    max_iter : int, default=2000
        L-BFGS iterations per start.
    items : sequence of str, optional
        Items to embed (default: every id the votes name); an item in no constraint stays where the
        penalty or its start puts it, so pass only items the votes name.

    Returns
    -------
    OrdinalEmbedding

    Raises
    ------
    AnalysisError
        Unknown method, bad ``dims``/``n_init``, negative counts, fewer than 3 items, ``dims`` of
        more than the items minus one, or no answer.
    """
    from scipy.optimize import minimize

    if method not in EMBEDDING_METHODS:
        raise AnalysisError(f"unknown embedding method {method!r}: choose from {', '.join(EMBEDDING_METHODS)}")
    if isinstance(dims, bool) or int(dims) != dims or dims < 1:
        raise AnalysisError(f"dims={dims!r}: an embedding needs a positive whole number of dimensions")
    if n_init < 1:
        raise AnalysisError(f"{n_init} random starts (n_init, --starts): at least one is needed")
    check_columns(votes, ("reference", "candidate_a", "candidate_b", "votes_a", "votes_b"), "votes", allow_empty=False)
    if (votes["votes_a"] < 0).any() or (votes["votes_b"] < 0).any():
        raise AnalysisError("votes_a/votes_b hold negative counts")
    named = pd.unique(votes[["reference", "candidate_a", "candidate_b"]].astype(str).to_numpy().ravel())
    ids = [str(i) for i in items] if items is not None else sorted(named)
    index = {item: k for k, item in enumerate(ids)}
    unknown = [i for i in named if i not in index]
    if unknown:
        raise AnalysisError(f"{len(unknown)} id(s) in the votes are not among the items: {', '.join(unknown[:5])}")
    if len(ids) < 3:
        raise AnalysisError(f"only {len(ids)} items: an ordinal embedding needs at least 3")
    if int(dims) > len(ids) - 1:
        # n points span at most n - 1 dimensions: more would be axes of nothing (a pandas
        # ValueError on the principal axes before)
        raise AnalysisError(
            f"dims={dims}: {len(ids)} items span at most {len(ids) - 1} dimensions; choose at most {len(ids) - 1}"
        )
    anchor, near, far, weight = _constraints(votes, index)
    if weight.size == 0:
        raise AnalysisError("the votes hold no answer to fit")
    n, k = len(ids), int(dims)
    objective = _loss_function(method, n, k, anchor, near, far, weight)
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    best = None
    for _ in range(int(n_init)):
        start = rng.normal(0.0, 1.0, size=(n, k))
        # scipy's default tolerances: tighter ones (gtol 1e-10) took 2-5x the iterations on the Lagunas
        # train split and changed no test accuracy in the 4th decimal, for any method
        result = minimize(objective, start.ravel(), jac=True, method="L-BFGS-B", options={"maxiter": int(max_iter)})
        if best is None or result.fun < best.fun:
            best = result
    seconds = time.perf_counter() - started
    coords = pd.DataFrame(
        _principal_axes(best.x.reshape(n, k)),
        index=pd.Index(ids, name="material_id"),
        columns=[f"x{d + 1}" for d in range(k)],
    )
    return OrdinalEmbedding(
        coords=coords,
        method=method,
        loss=float(best.fun),
        iterations=int(best.nit),
        converged=bool(best.success),
        seed=int(seed),
        n_init=int(n_init),
        n_triplets=int(((votes["votes_a"] + votes["votes_b"]) > 0).sum()),
        n_votes=int(weight.sum()),
        seconds=float(seconds),
    )


def embedding_distances(coords: pd.DataFrame, triplets: pd.DataFrame) -> pd.DataFrame:
    """``triplets`` with ``d_a``/``d_b``: Euclidean distances in the embedding from the reference
    to each candidate (the embedding scored like a metric by
    :func:`translucency.analysis.accuracy.votes_accuracy`).

    Raises
    ------
    AnalysisError
        An id the triplets name has no coordinates.
    """
    check_columns(triplets, ("reference", "candidate_a", "candidate_b"), "triplets", allow_empty=False)
    table = coords.copy()
    table.index = table.index.astype(str)
    named = pd.unique(triplets[["reference", "candidate_a", "candidate_b"]].astype(str).to_numpy().ravel())
    missing = [i for i in named if i not in table.index]
    if missing:
        raise AnalysisError(f"{len(missing)} id(s) have no coordinates in the embedding: {', '.join(missing[:5])}")
    r = table.loc[triplets["reference"].astype(str)].to_numpy(float)
    a = table.loc[triplets["candidate_a"].astype(str)].to_numpy(float)
    b = table.loc[triplets["candidate_b"].astype(str)].to_numpy(float)
    return triplets.assign(d_a=np.linalg.norm(r - a, axis=1), d_b=np.linalg.norm(r - b, axis=1))


def embedding_accuracy(
    coords: pd.DataFrame, votes: pd.DataFrame, *, name: str = "human space", n_boot: int = 0, seed: int = 0
) -> AccuracyResult:
    """Accuracy of the embedding's distances on a votes table, exactly as ``study accuracy`` scores
    a metric (majority: triplets with a strict majority, ties left out)."""
    return votes_accuracy(embedding_distances(coords, votes), metric=name, n_boot=n_boot, seed=seed)
