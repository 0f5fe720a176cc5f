"""cubic_root: a hand-computed value, metric axioms, the Gram-trick pairwise against the double loop."""

import numpy as np
import pytest

from translucency.errors import MetricError
from translucency.metrics import cubic_root_distance, cubic_root_pairwise, get, names


def test_hand_computed_value():
    # cube roots: [[1, 2], [3, 0]] vs [[0, 2], [1, 1]] -> differences 1, 0, 2, -1 -> sqrt(6)
    a = np.array([[1.0, 8.0], [27.0, 0.0]])
    b = np.array([[0.0, 8.0], [1.0, 1.0]])
    assert cubic_root_distance(a, b) == pytest.approx(np.sqrt(6.0), rel=1e-12)


def test_sums_over_channels():
    a = np.zeros((1, 1, 3))
    b = np.full((1, 1, 3), 8.0)  # cube root 2 in each of 3 channels -> sqrt(12)
    assert cubic_root_distance(a, b) == pytest.approx(np.sqrt(12.0))


def test_identity_symmetry_triangle():
    rng = np.random.default_rng(3)
    x, y, z = (rng.gamma(2.0, 0.2, (8, 9, 3)) for _ in range(3))
    assert cubic_root_distance(x, x) == 0.0
    assert cubic_root_distance(x, y) == cubic_root_distance(y, x)
    assert cubic_root_distance(x, z) <= cubic_root_distance(x, y) + cubic_root_distance(y, z)
    batch = rng.gamma(2.0, 0.2, (12, 6, 5, 3))
    d = cubic_root_pairwise(batch)
    i, j, k = np.meshgrid(*(np.arange(12),) * 3, indexing="ij")
    assert np.all(d[i, k] <= d[i, j] + d[j, k] + 1e-9)


def test_pairwise_equals_double_loop():
    rng = np.random.default_rng(4)
    batch = rng.gamma(2.0, 0.3, (7, 10, 11, 3)).astype(np.float32)
    batch[3] = batch[2]  # an identical pair: the Gram trick must give exactly 0 after the clamp
    d = get("cubic_root").pairwise(batch)
    loop = np.array([[cubic_root_distance(a, b) for b in batch] for a in batch])
    assert d.shape == (7, 7) and np.array_equal(d, d.T) and np.all(np.diag(d) == 0)
    np.testing.assert_allclose(d, loop, rtol=1e-9, atol=1e-9)
    assert d[2, 3] < 1e-6


def test_monotone_in_noise_and_blur():
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(5)
    base = gaussian_filter(rng.random((32, 32, 3)), (2, 2, 0)) + 0.05
    noise = rng.normal(0, 1, base.shape)
    by_noise = [cubic_root_distance(base, np.clip(base + s * noise, 0, None)) for s in (0.01, 0.02, 0.05, 0.1)]
    by_blur = [cubic_root_distance(base, gaussian_filter(base, (s, s, 0))) for s in (0.5, 1.0, 2.0, 4.0)]
    assert np.all(np.diff(by_noise) > 0) and np.all(np.diff(by_blur) > 0)


def test_grayscale_and_list_input():
    rng = np.random.default_rng(6)
    imgs = [rng.random((5, 4)) for _ in range(3)]
    d = cubic_root_pairwise(imgs)
    assert d[0, 1] == pytest.approx(cubic_root_distance(imgs[0], imgs[1]))


def test_registry_lists_the_five_metrics_then_the_learned_one():
    assert names() == ["cubic_root", "anisoshading", "ms_ssim", "fovvideovdp", "lpips", "learned"]
    with pytest.raises(MetricError, match="unknown metric 'l2'.*cubic_root, anisoshading"):
        get("l2")
    with pytest.raises(MetricError, match="bad option"):
        get("cubic_root", exposure=1.0)


def test_rms_option_divides_by_the_number_of_values():
    rng = np.random.default_rng(7)
    batch = rng.random((3, 4, 5, 3))
    plain = cubic_root_pairwise(batch)
    np.testing.assert_allclose(get("cubic_root", rms=True).pairwise(batch), plain / np.sqrt(60), rtol=1e-10)
    assert cubic_root_distance(batch[0], batch[1], rms=True) == pytest.approx(plain[0, 1] / np.sqrt(60))


def test_shape_mismatch_and_nonfinite_are_clear_errors():
    with pytest.raises(MetricError, match=r"differ in shape: \(4, 4, 3\) and \(4, 5, 3\)"):
        cubic_root_distance(np.zeros((4, 4, 3)), np.zeros((4, 5, 3)))
    bad = np.zeros((4, 4))
    bad[1, 1] = np.nan
    with pytest.raises(MetricError, match="image_b has 1 non-finite"):
        cubic_root_distance(np.zeros((4, 4)), bad)
    with pytest.raises(MetricError, match="image 1 has shape"):
        cubic_root_pairwise([np.zeros((4, 4)), np.zeros((5, 4))])


def test_negative_residue_counts_as_zero_like_the_noise_estimates():
    from translucency.metrics.cubic_root import cube_root_features
    from translucency.metrics.debias import cube_root_transform

    a = np.array([[-1e-4, 8.0], [27.0, -0.5]])  # renderer residue below 0 -> treated as 0
    b = np.array([[0.0, 8.0], [1.0, 1.0]])
    assert cubic_root_distance(a, b) == pytest.approx(np.sqrt(4.0 + 1.0), rel=1e-12)
    np.testing.assert_allclose(cubic_root_pairwise([a, b])[0, 1], np.sqrt(5.0), rtol=1e-12)
    batch = np.stack([a, b])[..., None]
    np.testing.assert_array_equal(cube_root_features(batch), cube_root_transform(batch).reshape(2, -1))
