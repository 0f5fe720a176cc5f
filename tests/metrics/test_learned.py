"""The ``learned`` metric with the shared SqueezeNet 1.1 weights: with LPIPS's own channel weights it
is LPIPS; its pairwise path and the fit's channel terms agree with the library's forward pass; the
pair checks and the option errors are those of the other metrics."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

torch = pytest.importorskip("torch")
pytest.importorskip("lpips")

from translucency.errors import MetricError  # noqa: E402
from translucency.metrics import get  # noqa: E402
from translucency.metrics.io import read_channel_weights, write_channel_weights  # noqa: E402
from translucency.metrics.learned import ChannelWeights, channel_distances, file_sha256, lpips_backbone  # noqa: E402
from translucency.metrics.matrix import metric_options  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/metrics/conftest.py


@pytest.fixture(scope="module")
def squeeze(shared_data):
    path = shared_data / "lpips" / "squeezenet1_1_features.pth"
    return path, get("lpips", net="squeeze", weights=path)


def _images(n, size=40, seed=0):
    rng = np.random.default_rng(seed)
    return (gaussian_filter(rng.random((n, size, size, 3)), (0, 1.5, 1.5, 0)) * 1.2).astype(np.float32)


def _shipped(lpips_metric) -> np.ndarray:
    return np.concatenate([lin.model[-1].weight.detach().numpy().ravel() for lin in lpips_metric.model.lins])


def _write(tmp_path, weights, path, name="weights.json"):
    learned = ChannelWeights(
        net="squeeze",
        layer_channels=(64, 128, 256, 384, 384, 512, 512),
        weights=weights,
        backbone_sha256=file_sha256(path),
        provenance={"backbone_weights": str(path)},
    )
    return write_channel_weights(tmp_path / name, learned)


def test_with_lpips_weights_it_is_lpips(squeeze, tmp_path):
    path, lpips_metric = squeeze
    metric = get("learned", weights=_write(tmp_path, _shipped(lpips_metric).astype(np.float64), path))
    a, b = _images(2)
    assert metric.distance(a, b) == pytest.approx(lpips_metric.distance(a, b), rel=1e-6)


def test_pairwise_and_the_fits_terms_agree_with_the_forward_pass(squeeze, tmp_path):
    path, lpips_metric = squeeze
    w = np.random.default_rng(1).exponential(0.1, 2240) * (np.random.default_rng(2).random(2240) < 0.2)
    metric = get("learned", weights=_write(tmp_path, w, path))
    images = _images(4, seed=3)
    loop = np.array(
        [[metric.distance(x, y) if i != j else 0.0 for j, y in enumerate(images)] for i, x in enumerate(images)]
    )
    np.testing.assert_allclose(metric.pairwise(images), loop, rtol=1e-4, atol=1e-7)
    # what learn-metric scores (its channel terms times the weights) is the metric's own distance
    pairs = np.array([[0, 1], [2, 3], [1, 3]])
    terms = channel_distances(lpips_backbone(lpips_metric)(images), pairs)
    np.testing.assert_allclose(terms @ w, loop[pairs[:, 0], pairs[:, 1]], rtol=1e-4)
    # and another weighting is another metric
    assert abs(metric.distance(images[0], images[1]) - lpips_metric.distance(images[0], images[1])) > 1e-4


def test_the_pair_check_is_the_shared_one(squeeze, tmp_path):
    path, lpips_metric = squeeze
    metric = get("learned", weights=_write(tmp_path, _shipped(lpips_metric).astype(np.float64), path))
    with pytest.raises(MetricError, match="images differ in shape"):
        metric.distance(np.zeros((8, 8, 3)), np.zeros((9, 8, 3)))
    bad = np.zeros((8, 8, 3))
    bad[0, 0, 0] = np.nan
    with pytest.raises(MetricError, match="non-finite"):
        metric.distance(bad, np.zeros((8, 8, 3)))


def test_a_backbone_other_than_the_fitted_one_is_refused(squeeze, tmp_path):
    path, lpips_metric = squeeze
    weights = _write(tmp_path, _shipped(lpips_metric).astype(np.float64), path)
    other = tmp_path / "other.pth"
    other.write_bytes(path.read_bytes() + b"x")
    with pytest.raises(MetricError, match="not the ones .* was fitted on"):
        get("learned", weights=weights, backbone_weights=other)


def test_file_errors_are_one_line(tmp_path, squeeze):
    path, _ = squeeze
    with pytest.raises(MetricError, match="needs --metric-weights FILE"):
        get("learned")
    with pytest.raises(MetricError, match="not found"):
        get("learned", weights=tmp_path / "missing.json")
    (tmp_path / "other.json").write_text('{"format": "something else"}')
    with pytest.raises(MetricError, match="is not a learned metric's weights file"):
        get("learned", weights=tmp_path / "other.json")
    with pytest.raises(MetricError, match="non-negative"):
        ChannelWeights(net="squeeze", layer_channels=(2,), weights=np.array([1.0, -0.5]))
    written = _write(tmp_path, np.ones(2240), path, name="ones.json")
    assert read_channel_weights(written).weights.sum() == 2240.0


def test_options_of_the_command_line():
    assert metric_options("learned", metric_weights="w.json", lpips_weights="b.pth") == {
        "weights": "w.json",
        "backbone_weights": "b.pth",
    }
    with pytest.raises(MetricError, match="--metric-weights applies to --metric learned only, not 'lpips'"):
        metric_options("lpips", metric_weights="w.json")
    with pytest.raises(MetricError, match="--lpips-net does not apply to --metric learned"):
        metric_options("learned", lpips_net="alex", metric_weights="w.json")


def test_the_report_takes_the_learned_metric_only_with_its_weights(squeeze, tmp_path, shared_data):
    from translucency.metrics.matrix import available_metrics

    usable, reasons = available_metrics()
    assert "learned" not in usable and "pass --metric-weights FILE" in reasons["learned"]
    path, lpips_metric = squeeze
    weights = _write(tmp_path, _shipped(lpips_metric).astype(np.float64), path)
    usable, reasons = available_metrics(metric_weights=weights)
    assert usable["learned"] == {"weights": weights} and "learned" not in reasons
    # weights whose recorded backbone file is gone take the data folder's SqueezeNet (the SHA-256 still checked)
    moved = ChannelWeights(
        net="squeeze",
        layer_channels=(64, 128, 256, 384, 384, 512, 512),
        weights=np.ones(2240),
        backbone_sha256=file_sha256(path),
        provenance={"backbone_weights": str(tmp_path / "gone.pth")},
    )
    moved_file = write_channel_weights(tmp_path / "moved.json", moved)
    usable, _ = available_metrics(shared_data, metric_weights=moved_file)
    assert usable["learned"]["backbone_weights"] == path
