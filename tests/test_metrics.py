"""Unit tests of lama_lab.metrics: known inputs, known answers (no bpy)."""

import numpy as np
import pytest

from lama_lab import metrics

pytestmark = pytest.mark.unit


def image(value, h=16, w=16):
    return np.broadcast_to(np.asarray(value, dtype=np.float32), (h, w, 3)).copy()


def test_01_rmse_of_constant_offset_is_the_offset():
    assert metrics.rmse(image(0.5), image(0.3)) == pytest.approx(0.2)


def test_02_rmse_respects_mask():
    a, b = image(0.5), image(0.5)
    b[:8] = 0.0  # differ only outside the mask
    mask = np.zeros((16, 16), bool)
    mask[8:] = True
    assert metrics.rmse(a, b, mask) == 0.0
    assert metrics.rmse(a, b) == pytest.approx(np.sqrt(0.5 * 0.25))


def test_03_mean_relative_error_uses_eps():
    ref = image(0.99)
    assert metrics.mean_relative_error(image(1.1), ref) == pytest.approx(0.11 / (0.99 + metrics.REL_EPS))
    # A black reference channel divides by eps, not by zero.
    assert metrics.mean_relative_error(image(0.01), image(0.0)) == pytest.approx(1.0)


def test_04_region_mean_rel_error_is_luminance_bias():
    ref = image((0.2, 0.4, 0.1))
    lum = 0.2126 * 0.2 + 0.7152 * 0.4 + 0.0722 * 0.1
    assert metrics.region_mean_rel_error(ref * 1.1, ref) == pytest.approx(0.1, rel=1e-6)
    assert float(metrics.luminance(ref)[0, 0]) == pytest.approx(lum)


def test_05_downsample_keeps_only_blocks_inside_mask():
    img = np.zeros((8, 8, 3))
    img[:4, :4] = 1.0
    mask = np.ones((8, 8), bool)
    mask[7, 7] = False
    small, keep = metrics.downsample(img, 4, mask)
    assert small.shape == (2, 2, 3)
    assert small[0, 0, 0] == 1.0 and small[1, 1, 0] == 0.0
    assert keep.tolist() == [[True, True], [True, False]]


def test_06_downsampled_rmse_divides_white_noise():
    rng = np.random.default_rng(1)
    ref = image(0.5, 256, 256)
    test = ref + rng.normal(0.0, 0.1, ref.shape)
    full = metrics.rmse(test, ref)
    down = metrics.downsampled_rmse(test, ref, 4)
    assert full == pytest.approx(0.1, rel=0.02)
    assert down == pytest.approx(0.1 / 4, rel=0.05)


def test_07_flip_zero_for_identical_and_grows_with_difference():
    rng = np.random.default_rng(2)
    ref = rng.uniform(0.1, 0.9, (32, 32, 3))
    assert metrics.flip(ref, ref) == 0.0
    small = metrics.flip(ref * 1.05, ref)
    large = metrics.flip(ref * 1.5, ref)
    assert 0.0 < small < large <= 1.0
    assert 0.0 < metrics.flip(ref * 1.5, ref, dynamic_range="HDR") <= 1.0


def test_08_flip_black_hdr_reference_does_not_crash():
    assert metrics.flip(image(0.0), image(0.0), dynamic_range="HDR") == 0.0


def test_09_nan_is_reported_not_averaged():
    bad = image(0.5)
    bad[3, 4, 1] = np.nan
    with pytest.raises(metrics.MetricsError, match="NaN"):
        metrics.rmse(bad, image(0.5))


def test_10_shape_mismatch_and_empty_mask_are_errors():
    with pytest.raises(metrics.MetricsError, match="16x16"):
        metrics.rmse(image(0.5), image(0.5, 8, 8))
    with pytest.raises(metrics.MetricsError, match="no pixel"):
        metrics.rmse(image(0.5), image(0.5), np.zeros((16, 16), bool))


def test_11_noise_floor_matches_noise_of_two_seed_average():
    """noise_floor(A, B) predicts the error of a noiseless image against (A+B)/2."""
    rng = np.random.default_rng(3)
    truth = image(0.4, 128, 128)
    s = 0.05
    a = truth + rng.normal(0.0, s, truth.shape)
    b = truth + rng.normal(0.0, s, truth.shape)
    floor = metrics.noise_floor(a, b)
    expected = s / np.sqrt(2.0)
    assert floor["noise_floor_rmse"] == pytest.approx(expected, rel=0.03)
    assert floor["truth_seed_rmse"] == pytest.approx(2 * floor["noise_floor_rmse"], rel=1e-9)
    # The noiseless image scores the same RMSE against the average.
    assert metrics.rmse(truth, metrics.average(a, b)) == pytest.approx(expected, rel=0.03)
    assert floor["noise_floor_rmse_down4"] == pytest.approx(expected / 4, rel=0.1)
    assert 0.0 < floor["noise_floor_flip"] < 1.0


def test_12_compare_has_every_metric_name():
    got = metrics.compare(image(0.5) * 1.1, image(0.5))
    assert set(got) == {"rmse", "mean_rel_error", "rmse_down4", "region_mean_rel_error", "region_mean_rgb",
                        "flip", "flip_hdr"}
    assert all(np.isfinite(v) for k, v in got.items() if k != "region_mean_rgb")


def test_13_linear_to_srgb_known_values():
    assert metrics.linear_to_srgb(0.0) == 0.0
    assert float(metrics.linear_to_srgb(1.0)) == pytest.approx(1.0)
    assert float(metrics.linear_to_srgb(0.18)) == pytest.approx(0.4614, abs=1e-3)
    assert float(metrics.linear_to_srgb(2.0)) == pytest.approx(1.0)  # clipped like the display
