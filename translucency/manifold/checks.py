"""The paper's checks of a manifold: stability (Section 4.4.2) and generality (Section 4.4.3, Table 2)."""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

import pandas as pd

from ..analysis.mantel import mantel_test
from ..analysis.procrustes import procrustes_distance
from ..errors import ManifoldError
from .defaults import MANTEL_PERMUTATIONS, N_NEIGHBORS
from .embedding import IsomapManifold
from .io import manifold_provenance, read_manifold_distances

__all__ = ["StabilityResult", "leave_one_out_stability", "manifold_stability", "compare_manifolds", "generality_table"]


@dataclass(frozen=True)
class StabilityResult:
    """Leave-one-out stability of a manifold.

    Attributes
    ----------
    procrustes_mean, procrustes_max : float
        Mean and largest normalised Procrustes distance (in [0, 1]) between each leave-one-out
        embedding and the full one, over their M - 1 shared materials.
    n : int
        Leave-one-out manifolds compared (M, less any whose neighbourhood graph fell apart).
    per_material : DataFrame
        ``material_id`` (the one left out), ``procrustes`` (its distance; NaN when skipped).
    """

    procrustes_mean: float
    procrustes_max: float
    n: int
    per_material: pd.DataFrame

    def to_dict(self) -> dict[str, float | int]:
        return {"procrustes_mean": self.procrustes_mean, "procrustes_max": self.procrustes_max, "n": self.n}

    def figures(self, threshold: float = 0.05) -> dict[str, float | int]:
        """``mean``, ``median``, ``max``, ``n`` and ``above`` (the share of leave-one-out values
        above ``threshold``, recorded as ``threshold``): a mean alone hides whether a few left-out
        materials move the whole embedding or every one moves it a little."""
        values = self.per_material["procrustes"].dropna()
        return {
            "mean": self.procrustes_mean,
            "median": float(values.median()),
            "max": self.procrustes_max,
            "n": self.n,
            "above": float((values > threshold).mean()),
            "threshold": float(threshold),
        }


def leave_one_out_stability(distances: pd.DataFrame, *, n_neighbors: int = N_NEIGHBORS) -> StabilityResult:
    """M leave-one-out Isomaps, each aligned to the full one by Procrustes (the paper's d_P).

    Parameters
    ----------
    distances : DataFrame
        The manifold's distance matrix (square, labelled by material id).
    n_neighbors : int, default=5

    Returns
    -------
    StabilityResult
        The paper reports a mean of ``translucency.reports.paper_values.PAPER_D_P`` for its 100-material Lucy manifold.

    Raises
    ------
    ManifoldError
        The full manifold cannot be built, or no leave-one-out manifold could.
    """
    full = IsomapManifold(n_neighbors=n_neighbors).fit(distances)
    rows = []
    first_problem = ""
    for mid in full.material_ids_:
        try:
            loo = full.leave_one_out(mid)
        except ManifoldError as exc:
            first_problem = first_problem or f"without {mid}: {exc}"
            warnings.warn(f"leave-one-out without {mid} skipped: {exc}", stacklevel=2)
            rows.append({"material_id": mid, "procrustes": float("nan")})
            continue
        d = procrustes_distance(full.coords_, loo.coords_).distance
        rows.append({"material_id": mid, "procrustes": d})
    per = pd.DataFrame(rows, columns=["material_id", "procrustes"])
    ok = per["procrustes"].dropna()
    if ok.empty:
        # the reason is the skipped manifolds' own (e.g. too many neighbours for M - 1 materials),
        # so the advice agrees with the warnings before it
        raise ManifoldError(
            f"no leave-one-out manifold could be built ({first_problem}); use more materials or change --neighbors"
        )
    return StabilityResult(float(ok.mean()), float(ok.max()), int(len(ok)), per)


def manifold_stability(mdir: str | os.PathLike) -> StabilityResult:
    """:func:`leave_one_out_stability` of a manifold folder (its distances and neighbour count)."""
    prov = manifold_provenance(mdir)
    return leave_one_out_stability(read_manifold_distances(mdir), n_neighbors=int(prov.get("n_neighbors", 5)))


def compare_manifolds(
    mdir_a: str | os.PathLike, mdir_b: str | os.PathLike, *, permutations: int = MANTEL_PERMUTATIONS, seed: int = 0
) -> dict:
    """Mantel test (Pearson) between two manifolds' distance matrices over their shared materials.

    Returns
    -------
    dict
        ``mantel_r``, ``p``, ``n`` (shared materials), ``permutations``.
    """
    res = mantel_test(
        read_manifold_distances(mdir_a), read_manifold_distances(mdir_b), permutations=permutations, seed=seed
    )
    return {"mantel_r": res.r, "p": res.p, "n": res.n, "permutations": res.permutations}


def generality_table(
    distances: dict[str, pd.DataFrame],
    *,
    reference: str | None = None,
    permutations: int = MANTEL_PERMUTATIONS,
    seed: int = 0,
) -> pd.DataFrame:
    """The paper's Table 2: Mantel r between a reference geometry's manifold and each other geometry's.

    Parameters
    ----------
    distances : dict of name -> DataFrame
        Distance matrix of each geometry's manifold (same materials).
    reference : str, optional
        The row geometry (default: the first).

    Returns
    -------
    DataFrame
        Columns ``reference, geometry, mantel_r, p, n``, one row per other geometry.
    """
    names = list(distances)
    if len(names) < 2:
        raise ManifoldError("Table 2 needs manifolds of at least two geometries")
    ref = reference or names[0]
    if ref not in distances:
        raise ManifoldError(f"reference geometry {ref!r} is not among {', '.join(names)}")
    rows = []
    for name in names:
        if name == ref:
            continue
        res = mantel_test(distances[ref], distances[name], permutations=permutations, seed=seed)
        rows.append({"reference": ref, "geometry": name, "mantel_r": res.r, "p": res.p, "n": res.n})
    return pd.DataFrame(rows, columns=["reference", "geometry", "mantel_r", "p", "n"])
