"""stimulus_set_distances and ``translucency distances`` (the metrics command) on a tiny synthetic stimulus set (no rendering)."""

import json

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from translucency.cli import main
from translucency.errors import MetricError, StimulusError
from translucency.metrics import cubic_root_distance, get, read_distances
from translucency.metrics.debias import debias_distance_matrix
from translucency.stimuli import Material
from translucency.stimuli.distances import stimulus_set_distances
from translucency.stimuli.io import write_stimulus_set

LIGHTINGS = ("front", "back")


def _image(material, lighting, size=24):
    y, x = (np.mgrid[0:size, 0:size] + 0.5) / size * 2 - 1
    inside = x * x + y * y < 0.7
    gain = {"front": 1.0, "back": 0.6}[lighting]
    shade = 0.2 + 0.15 * material + 1.2 * np.exp(-((x - 0.2 * (material + 1)) ** 2 + (y + 0.3) ** 2) / 0.02)
    img = np.where(inside, shade * gain * (1 + 0.2 * np.sin(5 * x * (material + 1))), 0.01)
    return (img[..., None] * np.array([1.0, 0.9, 0.7])).astype(np.float32), inside


def make_stimulus_set(root, n=4, *, noise=True, masks=True):
    ids = [f"m{i:03d}" for i in range(n)]
    materials = [Material(0.2, float(sigma_t), 0.9, 0.0) for sigma_t in np.linspace(1, 10, n)]
    rows, images, mask_images = [], {}, {}
    for lighting in LIGHTINGS:
        for i, mid in enumerate(ids):
            stem = f"{mid}_{lighting}"
            images[stem], mask = _image(i, lighting)
            row = {
                "stimulus_id": stem,
                "material_id": mid,
                "geometry": "sphere",
                "lighting": lighting,
                "width": 24,
                "height": 24,
                "spp": 16,
                "seed": 1,
                "image": f"images/{stem}.exr",
                "preview": f"previews/{stem}.png",
                "render_seconds": 0.1,
            }
            if masks:
                mask_images[f"images/{stem}_mask.png"] = mask
                row["mask"] = f"images/{stem}_mask.png"
            if noise:
                row["noise_cubic_root"] = 0.01 * (i + 1)
            rows.append(row)
    write_stimulus_set(root, materials, rows, images, material_ids=ids, masks=mask_images)
    return root, ids


def test_set_distances_are_the_mean_over_lightings(tmp_path):
    root, ids = make_stimulus_set(tmp_path / "set")
    frame = stimulus_set_distances(root, "cubic_root")
    assert list(frame.index) == list(frame.columns) == ids
    per = [
        np.array([[cubic_root_distance(_image(i, L)[0], _image(j, L)[0]) for j in range(4)] for i in range(4)])
        for L in LIGHTINGS
    ]
    np.testing.assert_allclose(frame.to_numpy(), (per[0] + per[1]) / 2, rtol=1e-6)
    back = stimulus_set_distances(root, "cubic_root", lighting="back")
    np.testing.assert_allclose(back.to_numpy(), per[1], rtol=1e-6)
    with pytest.raises(StimulusError, match="no stimuli under lighting 'side'"):
        stimulus_set_distances(root, "cubic_root", lighting="side")


def test_debias_per_lighting_before_averaging(tmp_path):
    root, _ = make_stimulus_set(tmp_path / "set")
    v = 0.01 * np.arange(1, 5)
    expected = np.mean(
        [
            debias_distance_matrix(stimulus_set_distances(root, "cubic_root", lighting=L).to_numpy(), v)
            for L in LIGHTINGS
        ],
        axis=0,
    )
    debiased = stimulus_set_distances(root, "cubic_root", debias=True).to_numpy()
    np.testing.assert_allclose(debiased, expected, rtol=1e-12)
    assert np.array_equal(debiased, debiased.T)
    # per-value (rms) distances are debiased with per-value variances: the same matrix up to the scale
    rms = stimulus_set_distances(root, "cubic_root", debias=True, rms=True).to_numpy()
    np.testing.assert_allclose(rms, expected / np.sqrt(24 * 24 * 3), rtol=1e-9)
    with pytest.raises(MetricError, match="holds only for metrics whose squared distances.*not for 'anisoshading'"):
        stimulus_set_distances(root, "anisoshading", debias=True)
    bare, _ = make_stimulus_set(tmp_path / "bare", noise=False)
    with pytest.raises(MetricError, match="no 'noise_cubic_root' column.*re-render"):
        stimulus_set_distances(bare, "cubic_root", debias=True)


def test_anisoshading_uses_the_mask_column(tmp_path):
    with_masks, _ = make_stimulus_set(tmp_path / "a")
    frame = stimulus_set_distances(with_masks, "anisoshading", lighting="front")
    images = [_image(i, "front") for i in range(4)]
    expected = get("anisoshading").pairwise(np.stack([im for im, _ in images]), [m for _, m in images])
    np.testing.assert_allclose(frame.to_numpy(), expected, rtol=1e-6)


def test_command_writes_matrix_and_provenance(tmp_path, capsys):
    root, ids = make_stimulus_set(tmp_path / "set")
    out = tmp_path / "out" / "distances.csv"
    rc = main(["distances", "--stimuli", str(root), "--metric", "cubic_root", "--out", str(out), "--json"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out)
    assert result["metric"] == "cubic_root" and result["materials"] == 4
    assert result["lightings"] == ["front", "back"] and result["out"] == str(out) and result["seconds"] >= 0
    frame = read_distances(out)
    np.testing.assert_allclose(frame.to_numpy(), stimulus_set_distances(root, "cubic_root").to_numpy())
    prov = json.loads((tmp_path / "out" / "distances.csv.provenance.json").read_text())
    assert prov["config"]["metric"] == "cubic_root" and len(prov["inputs_hash"]) == 64
    rc = main(
        [
            "distances",
            "--stimuli",
            str(root),
            "--metric",
            "cubic_root",
            "--lighting",
            "back",
            "--debias",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert rc == 0 and json.loads(capsys.readouterr().out)["lightings"] == ["back"]


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--metric", "anisoshading", "--debias"], "--debias holds only"),
        (["--metric", "cubic_root", "--lpips-net", "squeeze"], "--lpips-net applies to --metric lpips only"),
        (["--metric", "cubic_root", "--lighting", "side"], "no stimuli under lighting 'side'"),
    ],
)
def test_command_errors_are_one_line_and_write_nothing(tmp_path, capsys, extra, match):
    root, _ = make_stimulus_set(tmp_path / "set", n=2)
    out = tmp_path / "distances.csv"
    assert main(["distances", "--stimuli", str(root), "--out", str(out), *extra]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("translucency: ") and len(err.splitlines()) == 1
    assert pytest.importorskip("re").search(match, err)
    assert not out.exists()


def test_command_rejects_unknown_metric_from_registry(tmp_path, capsys):
    assert main(["distances", "--stimuli", str(tmp_path), "--metric", "psnr", "--out", str(tmp_path / "d.csv")]) == 1
    err = capsys.readouterr().err
    assert "cubic_root" in err and "'psnr'" in err and len(err.splitlines()) == 1


def test_out_folder_is_clear(tmp_path, capsys):
    root, _ = make_stimulus_set(tmp_path / "set", n=2)
    assert main(["distances", "--stimuli", str(root), "--metric", "cubic_root", "--out", str(tmp_path)]) == 1
    assert "is a folder; give a file name" in capsys.readouterr().err


def test_missing_stimulus_set_is_clear(tmp_path, capsys):
    assert (
        main(
            [
                "distances",
                "--stimuli",
                str(tmp_path / "nope"),
                "--metric",
                "cubic_root",
                "--out",
                str(tmp_path / "d.csv"),
            ]
        )
        == 1
    )
    assert "not found" in capsys.readouterr().err


def test_anisoshading_reads_each_mask_file_once_and_uses_it(tmp_path):
    # as the renderer does: one mask file named by every stimulus of every lighting
    root, _ = make_stimulus_set(tmp_path / "set", masks=False)
    y, x = (np.mgrid[0:24, 0:24] + 0.5) / 24 * 2 - 1
    upper = (x * x + y * y < 0.7) & (y < 0.2)  # not what the luminance threshold would find
    (root / "masks").mkdir()
    Image.fromarray((upper * 255).astype(np.uint8)).save(root / "masks" / "mask.png")
    table = pd.read_csv(root / "stimuli.csv")
    table["mask"] = "masks/mask.png"
    table.to_csv(root / "stimuli.csv", index=False)
    from translucency.stimuli.distances import _lighting_rows, _views
    from translucency.stimuli.io import read_stimulus_set

    frame = stimulus_set_distances(root, "anisoshading")
    metric = get("anisoshading")
    # decoded once: every stimulus of every lighting gets the same array
    sset = read_stimulus_set(root)
    views = _views(sset, {L: _lighting_rows(sset, L) for L in LIGHTINGS}, metric, False)
    masks = [m for _, view_masks, _ in views for m in view_masks]
    assert len(masks) == 4 * len(LIGHTINGS) and all(m is masks[0] for m in masks)
    np.testing.assert_array_equal(masks[0], upper)
    per = [metric.pairwise(np.stack([_image(i, L)[0] for i in range(4)]), [upper] * 4) for L in LIGHTINGS]
    np.testing.assert_allclose(frame.to_numpy(), (per[0] + per[1]) / 2, rtol=1e-6)
    unmasked = [metric.pairwise(np.stack([_image(i, L)[0] for i in range(4)])) for L in LIGHTINGS]
    assert not np.allclose(frame.to_numpy(), (unmasked[0] + unmasked[1]) / 2, rtol=1e-3)
