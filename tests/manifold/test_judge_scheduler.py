"""Figure 3's noise-free judgements on a dask scheduler's workers: the same records as in-process
(real debiased renders of the synthetic sphere set, 8 px), written by the parent, resumed from files."""

from __future__ import annotations

import warnings

import pandas as pd
import pytest

from translucency.errors import ManifoldError
from translucency.manifold import load_manifold
from translucency.manifold.build import build_manifold
from translucency.manifold.grid import grid_points
from translucency.reports.pipeline import ManifoldArtifacts
from translucency.reports.steps.reproduction import JUDGE_DIR, judge_grid

pytestmark = pytest.mark.slow


def _artifacts(synthetic_stimuli, folder):
    build_manifold(synthetic_stimuli, folder)
    model = load_manifold(folder)
    rows = []
    for i, (x, y) in enumerate(grid_points(model, 3)[:3]):
        eq5 = model.parameters_at((x, y), method="samples").to_dict()
        # the returned parameters (what Figure 3 judges) and the optimiser's own, here the same
        returned = eq5 | {"albedo": min(1.0, eq5["albedo"] * 1.2 + 0.05)}
        moved = {f"opt_{k}": v for k, v in returned.items()}
        rows.append({"method": "interp", "point": i, "x": x, "y": y, **eq5})
        rows.append({"method": "invert", "point": i, "x": x, "y": y, **returned, **moved})
    return ManifoldArtifacts(method="toolkit", dir=folder, grid=pd.DataFrame(rows), d_p=0.0, d_p_max=0.0, table2={})


def test_judgements_on_a_scheduler_equal_those_in_process(synthetic_stimuli, tmp_path):
    distributed = pytest.importorskip("distributed")
    art = _artifacts(synthetic_stimuli, tmp_path / "m")
    options = dict(spp=2, seeds=2, seed=0, recipe="polished", show_progress=False)
    local = judge_grid(art, **options)
    assert len(local) == 3 * 2 and (local["eq5"] != local["inverse"]).all()
    files = sorted((art.dir / JUDGE_DIR).glob("*.json"))
    assert len(files) == 3
    for path in files:
        path.unlink()
    with pytest.raises(ManifoldError, match="cannot reach dask scheduler"):
        judge_grid(art, scheduler="tcp://127.0.0.1:9", **options)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster:
            remote = judge_grid(art, scheduler=cluster.scheduler_address, **options)
    pd.testing.assert_frame_equal(local, remote)  # bit for bit: one-thread renders of the same seeds
    assert sorted((art.dir / JUDGE_DIR).glob("*.json")) == files  # the parent wrote the same files
    # nothing left to judge: the scheduler is not even asked
    pd.testing.assert_frame_equal(judge_grid(art, scheduler="tcp://127.0.0.1:9", **options), local)


def test_judgements_resumed_from_files_render_nothing(synthetic_stimuli, tmp_path):
    """Once every point is judged, a rerun reads the files: nothing is rendered (and so no render
    context, the mesh, is built: it is made only for the points left to judge)."""
    from translucency.manifold.inverse import evaluate_error_debiased

    art = _artifacts(synthetic_stimuli, tmp_path / "m")
    options = dict(spp=2, seeds=1, seed=0, recipe="polished", show_progress=False)
    first = judge_grid(art, evaluate=evaluate_error_debiased, **options)

    def no_render(*args, **kwargs):
        raise AssertionError("rendered with nothing left to judge")

    pd.testing.assert_frame_equal(judge_grid(art, evaluate=no_render, **options), first)
    next((art.dir / JUDGE_DIR).glob("*.json")).unlink()
    with pytest.raises(AssertionError, match="nothing left to judge"):
        judge_grid(art, evaluate=no_render, **options)  # one point to judge again: it renders


def test_a_worker_loads_the_manifold_and_its_mesh_once_for_all_its_points(synthetic_stimuli, tmp_path):
    """A worker judges with the model and render context its grid points cached, not one per point."""
    import translucency.manifold.grid.points as points
    from translucency.reports.steps.reproduction import _judged_on_worker
    from translucency.stimuli.materials import Material

    art = _artifacts(synthetic_stimuli, tmp_path / "m")
    points._clear_caches()
    invert = art.grid[art.grid["method"] == "invert"]
    interp = art.grid[art.grid["method"] == "interp"].set_index("point")
    records = [
        _judged_on_worker(
            str(art.dir),
            int(row["point"]),
            (row["x"], row["y"]),
            Material.from_mapping({p: interp.loc[row["point"], p] for p in ("roughness", "sigma_t", "albedo", "g")}),
            Material.from_mapping({p: row[f"opt_{p}"] for p in ("roughness", "sigma_t", "albedo", "g")}),
            2,
            [11],
        )
        for row in invert.to_dict("records")
    ]
    assert [r["point"] for r in records] == [0, 1, 2] and all(r["eq5"][0] != r["inverse"][0] for r in records)
    # the per-process caches the grid's points use: one build of each, read again for the other points
    assert (points._cached_context.cache_info().misses, points._cached_context.cache_info().hits) == (1, 2)
    assert points._cached_model.cache_info().misses == 1
    points._clear_caches()
