"""``translucency render``: the acceptance command, the cache, bad input, noise targets, dask."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest

from translucency.cli import main
from translucency.stimuli import Material, read_stimulus_set
from translucency.stimuli.batch import PARTS, noise_ratios, render_stimulus_set

pytestmark = pytest.mark.slow

ACCEPT = "render --count 4 --geometry sphere --lightings front,side,back --resolution 32 --spp 8 --seed 1"


def _run(capsys, args: str, *extra: str) -> tuple[int, dict | None, str]:
    code = main(args.split() + list(extra))
    out, err = capsys.readouterr()
    return code, (json.loads(out) if code == 0 and out.strip().startswith("{") else None), err


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("render-cache")


@pytest.fixture(scope="module")
def accepted(tmp_path_factory, cache_dir):
    """The issue's acceptance command, run once for the module."""
    out = tmp_path_factory.mktemp("set") / "D"
    code = main((ACCEPT + f" --out {out} --cache {cache_dir} --json").split())
    assert code == 0
    return out


def test_acceptance_command(accepted, capsys, cache_dir):
    stim = read_stimulus_set(accepted)
    assert len(stim.materials) == 4
    assert len(list(accepted.glob("*.exr"))) == 12 and len(list(accepted.glob("*.png"))) == 12
    assert stim.lightings == ["front", "side", "back"]
    frame = stim.stimuli
    for column in ("mask", "noise_cubic_root", "noise_ratio", "spp", "render_seconds"):
        assert column in frame.columns
    assert (frame["spp"] == 8).all() and (frame["noise_cubic_root"] > 0).all()
    assert (accepted / frame["mask"].iloc[0]).is_file() and (accepted / "provenance.json").is_file()
    ids, images = stim.load_images("side")
    assert images.shape == (4, 32, 32, 3) and images.dtype == np.float32
    # Again: everything comes from the cache.
    code, summary, _ = _run(capsys, ACCEPT, "--out", str(accepted), "--cache", str(cache_dir), "--json")
    assert code == 0
    assert summary["rendered"] == 0 and summary["cached"] == 12 and summary["stimuli"] == 12
    assert set(summary) >= {"stimuli", "rendered", "cached", "seconds", "out"}
    _, again = stim.load_images("side")
    np.testing.assert_array_equal(again, images)
    assert read_stimulus_set(accepted).stimuli.equals(frame)  # the same table after an identical run


def test_the_film_filter_is_recorded_only_when_not_the_default(accepted, tmp_path, capsys, cache_dir):
    from translucency.errors import ManifoldError
    from translucency.manifold.grid import stimulus_scene_options
    from translucency.stimuli.material_renderer import (
        MaterialRenderer,
        stimulus_set_rfilter,
        stimulus_set_scene_options,
    )

    provenance = json.loads((accepted / "provenance.json").read_text())["config"]
    assert "rfilter" not in provenance and "rfilter" not in stimulus_set_scene_options(accepted)
    assert (
        stimulus_set_rfilter(accepted) == "gaussian"
        and MaterialRenderer.for_stimulus_set(accepted).rfilter == "gaussian"
    )
    out = tmp_path / "B"
    code, summary, err = _run(
        capsys, "render --count 2 --geometry sphere --lightings front --resolution 8 --spp 4 --rfilter box",
        "--out", str(out), "--cache", str(cache_dir), "--json",
    )  # fmt: skip
    assert code == 0, err
    assert summary["rendered"] == 2 and summary["rfilter"] == "box"
    assert json.loads((out / "provenance.json").read_text())["config"]["rfilter"] == "box"
    assert MaterialRenderer.for_stimulus_set(out).rfilter == "box"  # its renders take the set's film
    assert stimulus_set_rfilter(out) == "box" and "rfilter" not in stimulus_set_scene_options(out)
    with pytest.raises(ManifoldError, match="rendered with --rfilter box.*re-render the set without --rfilter"):
        stimulus_scene_options(out)  # inverse rendering renders the default film only
    code, _, err = _run(capsys, f"render --count 1 --rfilter tent --out {tmp_path / 'T'}")
    assert code != 0 and "tent" in err


def test_materials_file(tmp_path, capsys, cache_dir):
    csv = tmp_path / "mats.csv"
    pd.DataFrame(
        {
            "material_id": ["wax", "glass"],
            "roughness": [0.3, 0.01],
            "sigma_t": [50.0, 0.01],
            "albedo": [0.9, 0.0],
            "g": [0.0, 0.0],
        }
    ).to_csv(csv, index=False)
    out = tmp_path / "S"
    code, summary, err = _run(
        capsys,
        f"render --materials {csv} --geometry cube --lightings back --resolution 16 "
        f"--spp 4 --out {out} --cache {cache_dir} --json",
    )
    assert code == 0, err
    assert read_stimulus_set(out).material_ids == ["wax", "glass"] and summary["stimuli"] == 2


def _bad_inputs(tmp_path, good_out):
    """(command-line options, text the error line must contain)."""
    not_mesh = tmp_path / "notes.ply"
    not_mesh.write_text("these are not vertices\n")
    no_col = tmp_path / "nocol.csv"
    pd.DataFrame({"roughness": [0.1], "sigma_t": [1.0], "albedo": [0.5]}).to_csv(no_col, index=False)
    out_of_range = tmp_path / "range.csv"
    pd.DataFrame({"roughness": [0.1, 0.1], "sigma_t": [1.0, 20000.0], "albedo": [0.5, 0.5], "g": [0, 0]}).to_csv(
        out_of_range, index=False
    )
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    common = "--lightings front,side,back --resolution 32"
    good = f"--out {good_out}"
    return [
        (f"--count 4 --geometry teapot {common} {good}", "unknown geometry 'teapot'"),
        (f"--count 4 --geometry {tmp_path / 'missing.ply'} {common} {good}", "missing.ply"),
        (f"--count 4 --geometry {not_mesh} {common} {good}", "notes.ply"),
        (f"--materials {no_col} --geometry sphere {common} {good}", "lacks column(s) g"),
        (f"--materials {out_of_range} --geometry sphere {common} {good}", "row 2"),
        (f"--count 4 --geometry sphere --lightings front,top {good}", "unknown lighting 'top'"),
        (f"--count 4 --geometry sphere {common} --spp 6 {good}", "spp=6"),
        (f"--count 4 --geometry sphere {common} --out {blocker / 'sub'}", "cannot write"),
    ]


def test_bad_input_is_one_line_and_keeps_what_was_rendered(accepted, tmp_path, capsys, cache_dir):
    before = {p.name: p.read_bytes() for p in accepted.iterdir() if p.is_file()}
    for args, match in _bad_inputs(tmp_path, accepted):
        code, _, err = _run(capsys, f"render {args} --cache {cache_dir}")
        lines = [line for line in err.splitlines() if line.strip()]
        assert code == 1, (args, err)
        assert len(lines) == 1 and lines[0].startswith("translucency: ") and match in lines[0], (args, err)
    after = {p.name: p.read_bytes() for p in accepted.iterdir() if p.is_file()}
    assert after == before


def test_noise_target_stops_at_target_within_max(tmp_path, cache_dir):
    mats = [Material(0.4, 5.0, 0.9, 0.0), Material(0.5, 0.5, 0.3, 0.5), Material(0.5, 200.0, 0.6, -0.3)]
    summary = render_stimulus_set(
        mats,
        out=tmp_path / "N",
        geometry="sphere",
        lightings=["side"],
        resolution=16,
        spp=8,
        seed=2,
        cache_dir=cache_dir,
        noise_target=0.15,
        max_spp=1024,
    )
    frame = read_stimulus_set(tmp_path / "N").stimuli
    assert summary["unreached"] == [] and summary["noise_target"] == 0.15
    assert (frame["noise_ratio"] <= 0.15).all()
    assert (frame["spp"] <= 1024).all() and (frame["spp"] % PARTS == 0).all() and (frame["spp"] > 8).any()
    assert summary["noise_scale"]["values"]["side"] > 0 and "median" in summary["noise_scale"]["description"]
    # The written images and noise (after the extra batches) are the ones the final ratios came from.
    stim = read_stimulus_set(tmp_path / "N")
    _ids, images = stim.load_images("side")
    rows = stim.rows("side")
    ratios, scale = noise_ratios(images, rows["noise_cubic_root"].to_numpy())
    np.testing.assert_allclose(rows["noise_ratio"].to_numpy(), ratios, rtol=1e-5)
    assert scale == pytest.approx(summary["noise_scale"]["values"]["side"], rel=1e-5)


def test_unreachable_noise_target_is_reported(tmp_path, cache_dir):
    mats = [Material(0.1, 5.0, 0.9, 0.0), Material(0.3, 0.5, 0.3, 0.5)]
    with pytest.warns(UserWarning, match="stay above noise target 0.001 at max spp 16"):
        summary = render_stimulus_set(
            mats,
            out=tmp_path / "U",
            geometry="sphere",
            lightings=["side"],
            resolution=16,
            spp=8,
            seed=2,
            cache_dir=cache_dir,
            noise_target=0.001,
            max_spp=16,
        )
    assert sorted(summary["unreached"]) == ["m000_side", "m001_side"]
    frame = read_stimulus_set(tmp_path / "U").stimuli
    assert (frame["spp"] == 16).all()  # never more than the maximum


def test_dask_local_cluster_renders_the_same_images(tmp_path):
    distributed = pytest.importorskip("distributed")
    mats = [Material(0.2, 2.0, 0.8, 0.0), Material(0.4, 30.0, 0.5, 0.3)]
    options = dict(geometry="sphere", lightings=["back"], resolution=16, spp=4, seed=5)
    local = render_stimulus_set(mats, out=tmp_path / "L", cache_dir=tmp_path / "c1", **options)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster:
            remote = render_stimulus_set(
                mats, out=tmp_path / "R", cache_dir=tmp_path / "c2", scheduler=cluster.scheduler_address, **options
            )
    assert remote["rendered"] == local["rendered"] == 2 and remote["parts_rendered"] == 2 * PARTS
    _, a = read_stimulus_set(tmp_path / "L").load_images("back")
    _, b = read_stimulus_set(tmp_path / "R").load_images("back")
    np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


def test_scalar_variant_from_the_command_line(tmp_path):
    import subprocess
    import sys

    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "translucency",
            "render",
            "--count",
            "2",
            "--geometry",
            "cube",
            "--lightings",
            "side",
            "--resolution",
            "16",
            "--spp",
            "4",
            "--out",
            str(tmp_path / "S"),
            "--cache",
            str(tmp_path / "c"),
            "--variant",
            "scalar_rgb",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["variant"] == "scalar_rgb" and summary["rendered"] == 2
    assert json.loads((tmp_path / "S" / "provenance.json").read_text())["mitsuba_variant"] == "scalar_rgb"


def test_killed_batch_resumes_with_only_the_missing_parts(tmp_path, capsys):
    """SIGKILL a batch mid-way: every cache entry left is whole, and the rerun renders the rest."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from translucency.stimuli.cache import RenderCache

    cache = tmp_path / "c"
    args = [
        "render",
        "--count",
        "4",
        "--geometry",
        "cube",
        "--lightings",
        "side",
        "--resolution",
        "32",
        "--spp",
        "256",
        "--seed",
        "3",
        "--out",
        str(tmp_path / "D"),
        "--cache",
        str(cache),
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "translucency", *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.time() + 240
        while time.time() < deadline and len(list(cache.glob("[0-9a-f][0-9a-f]/*.npz"))) < 3 and proc.poll() is None:
            time.sleep(0.02)
        finished_early = proc.poll() is not None
        os.kill(proc.pid, signal.SIGKILL) if not finished_early else None
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    if finished_early:
        pytest.skip("the batch finished before it could be killed")
    entries = list(cache.glob("[0-9a-f][0-9a-f]/*.npz"))
    store = RenderCache(cache)
    for p in entries:  # whole entries only
        assert store.get(p.stem) is not None
    assert len(entries) < 4 * PARTS
    code, summary, err = _run(capsys, " ".join(args), "--json")
    assert code == 0, err
    assert summary["parts_rendered"] == 4 * PARTS - len(entries)
    assert len(read_stimulus_set(tmp_path / "D").stimuli) == 4
