"""``--metric learned --metric-weights FILE`` in the commands: with LPIPS's own channel weights in the
file, ``distances``, ``manifold build`` and ``study accuracy`` give LPIPS's figures (SqueezeNet from
the shared data); a missing or misplaced option is one line."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from scipy.ndimage import gaussian_filter

from translucency.cli import main
from translucency.metrics import get
from translucency.metrics.io import write_channel_weights
from translucency.metrics.learned import ChannelWeights, file_sha256
from translucency.stimuli.io import write_stimulus_set
from translucency.stimuli.materials import Material
from translucency.studies.io import write_votes


def _stimulus_set(root, n=6, size=32):
    """One lighting, n materials, each a smooth random texture (varied enough for a 2-D hull)."""
    rng = np.random.default_rng(2)
    rows, images = [], {}
    for i in range(n):
        sid = f"m{i:03d}_front"
        images[sid] = (gaussian_filter(rng.random((size, size, 3)), (2, 2, 0)) * (0.3 + 0.2 * i)).astype(np.float32)
        rows.append(
            dict(stimulus_id=sid, material_id=f"m{i:03d}", geometry="sphere", lighting="front", width=size,
                 height=size, spp=4, seed=0, image=f"{sid}.exr", preview=f"{sid}.png", render_seconds=0.01)
        )  # fmt: skip
    materials = [Material(0.1 + 0.02 * i, 1.0 + i, 0.5, 0.0) for i in range(n)]
    return write_stimulus_set(root, materials, rows, images)


pytest.importorskip("torch")
pytest.importorskip("lpips")


@pytest.fixture(scope="module")
def setup(shared_data, tmp_path_factory):
    import torch

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("learned-commands")
    squeeze = shared_data / "lpips" / "squeezenet1_1_features.pth"
    lpips_metric = get("lpips", net="squeeze", weights=squeeze)
    shipped = np.concatenate([lin.model[-1].weight.detach().numpy().ravel() for lin in lpips_metric.model.lins])
    weights = write_channel_weights(
        root / "weights.json",
        ChannelWeights(
            net="squeeze",
            layer_channels=(64, 128, 256, 384, 384, 512, 512),
            weights=shipped.astype(np.float64),
            backbone_sha256=file_sha256(squeeze),
            provenance={"backbone_weights": str(squeeze)},
        ),
    )
    stimuli = _stimulus_set(root / "set")
    ids = [f"m{i:03d}_front" for i in range(4)]
    votes = pd.DataFrame(
        [(ids[0], ids[1], ids[3], 3, 1), (ids[2], ids[3], ids[0], 2, 2), (ids[3], ids[0], ids[2], 1, 3)],
        columns=["reference", "candidate_a", "candidate_b", "votes_a", "votes_b"],
    )
    write_votes(root / "votes.csv", votes)
    return {"root": root, "squeeze": squeeze, "weights": weights, "stimuli": stimuli}


def _run(capsys, *argv):
    code = main([*map(str, argv), "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return json.loads(captured.out)


def test_distances_and_manifold_build_take_the_learned_metric(setup, capsys):
    root, stimuli = setup["root"], setup["stimuli"]
    lpips_args = ("--metric", "lpips", "--lpips-net", "squeeze", "--lpips-weights", setup["squeeze"])
    _run(capsys, "distances", "--stimuli", stimuli, *lpips_args, "--out", root / "lpips.csv")
    learned_args = ("--metric", "learned", "--metric-weights", setup["weights"])
    out = _run(capsys, "distances", "--stimuli", stimuli, *learned_args, "--out", root / "learned.csv")
    assert out["metric"] == "learned"
    lpips_d = pd.read_csv(root / "lpips.csv", index_col=0)
    learned_d = pd.read_csv(root / "learned.csv", index_col=0)
    assert lpips_d.to_numpy().max() > 0
    np.testing.assert_allclose(learned_d.to_numpy(), lpips_d.to_numpy(), rtol=1e-5, atol=1e-8)
    _run(capsys, "manifold", "build", "--stimuli", stimuli, *learned_args, "--neighbors", 3, "--out", root / "manifold")
    built = pd.read_csv(root / "manifold" / "distances.csv", index_col=0)
    np.testing.assert_allclose(built.to_numpy(), learned_d.to_numpy(), rtol=1e-9)
    provenance = json.loads((root / "manifold" / "provenance.json").read_text())
    assert provenance["config"]["metric_weights"] == str(setup["weights"])


def test_study_accuracy_takes_the_learned_metric(setup, capsys):
    root, stimuli = setup["root"], setup["stimuli"]
    common = ("study", "accuracy", "--votes", root / "votes.csv", "--images", stimuli, "--bootstrap", 0)
    learned = _run(capsys, *common, "--metric", "learned", "--metric-weights", setup["weights"])
    lpips = _run(capsys, *common, "--metric", "lpips", "--lpips-net", "squeeze", "--lpips-weights", setup["squeeze"])
    assert learned["metric"] == "learned" and learned["triplets"] == 3 and learned["ties"] == 1
    assert learned["majority"] == lpips["majority"] and learned["raw"] == pytest.approx(lpips["raw"])


def test_study_table_takes_the_learned_metric(setup, capsys):
    root, stimuli = setup["root"], setup["stimuli"]
    common = ("study", "table", "--votes", root / "votes.csv", "--images", stimuli, "--bootstrap", 0)
    table = _run(
        capsys, *common, "--metrics", "learned,cubic_root", "--metric-weights", setup["weights"], "--out", root / "t1"
    )
    rows = pd.read_csv(table["csv"]).set_index("metric")
    assert set(rows.index) == {"learned", "cubic_root"} and not table["skipped"]
    lpips = _run(capsys, "study", "accuracy", "--votes", root / "votes.csv", "--images", stimuli, "--bootstrap", 0,
                 "--metric", "lpips", "--lpips-net", "squeeze", "--lpips-weights", setup["squeeze"])  # fmt: skip
    assert rows.loc["learned", "majority_all"] == pytest.approx(lpips["majority"])
    # without the file learned is skipped with its reason; with it but not listed, one line
    without = _run(capsys, *common, "--metrics", "learned,cubic_root", "--out", root / "t2")
    assert "learned" in without["skipped"]
    code = main([*map(str, common), "--metrics", "cubic_root", "--metric-weights", str(setup["weights"]), "--out",
                 str(root / "t3")])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and "add learned to --metrics" in err[0]


@pytest.mark.parametrize(
    "argv, message",
    [
        (("--metric", "learned"), "metric 'learned' needs --metric-weights FILE"),
        (("--metric", "cubic_root", "--metric-weights", "W"), "--metric-weights applies to --metric learned only"),
    ],
)
def test_a_missing_or_misplaced_weights_option_is_one_line(setup, capsys, argv, message):
    argv = [setup["weights"] if a == "W" else a for a in argv]
    root = setup["root"]
    for command in (
        ("study", "accuracy", "--votes", root / "votes.csv", "--images", setup["stimuli"]),
        ("distances", "--stimuli", setup["stimuli"], "--out", root / "never.csv"),
    ):
        code = main([*map(str, command), *map(str, argv)])
        err = capsys.readouterr().err.strip().splitlines()
        assert code != 0 and len(err) == 1 and message in err[0], err
    assert not (root / "never.csv").exists()


def test_the_matching_cache_is_keyed_by_the_weights_not_their_path(tmp_path):
    from translucency.studies.matching.evaluate import _cache_file

    weights = tmp_path / "weights.json"
    weights.write_text('{"a": 1}')
    first = _cache_file(tmp_path, "learned", {"weights": weights}, 1)
    assert _cache_file(tmp_path, "learned", {"weights": weights}, 1) == first
    weights.write_text('{"a": 2}')  # learn-metric run again into the same folder
    assert _cache_file(tmp_path, "learned", {"weights": weights}, 1) != first
