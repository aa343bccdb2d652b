"""pyrt.metrics: each metric against a hand computation on hand-made images (zeros, constant
offsets, HDR values of 1e4, values whose squares overflow float32), FLIP's behaviour, and the
reference loader's one-line errors."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from pyrt import metrics
from pyrt.image_io import write_exr
from pyrt.metrics import MetricsError

NUMPY_METRICS = (metrics.relmse, metrics.mse, metrics.smape)
ALL_METRICS = (*NUMPY_METRICS, metrics.flip, metrics.error_metrics, metrics.relative_error_image)


def constant(value: float, h: int = 4, w: int = 5) -> np.ndarray:
    return np.full((h, w, 3), value, dtype=np.float32)


def by_hand(image: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """The three formulas one value at a time, in Python floats (float64)."""
    terms = {"relmse": [], "mse": [], "smape": []}
    for x, y in zip(image.ravel().tolist(), reference.ravel().tolist(), strict=True):
        terms["relmse"].append((x - y) ** 2 / (y * y + 0.01))
        terms["mse"].append((x - y) ** 2)
        terms["smape"].append(abs(x - y) / (abs(x) + abs(y) + 0.01))
    return {name: math.fsum(values) / len(values) for name, values in terms.items()}


def test_epsilon_is_stated() -> None:
    assert metrics.RELATIVE_EPSILON == 0.01
    assert "0.01" in metrics.__doc__


def test_zeros_give_zero() -> None:
    z = constant(0.0)
    assert metrics.relmse(z, z) == 0.0
    assert metrics.mse(z, z) == 0.0
    assert metrics.smape(z, z) == 0.0
    assert np.array_equal(metrics.relative_error_image(z, z), np.zeros((4, 5)))


def test_zero_reference_divides_by_the_epsilon() -> None:
    one, zero = constant(1.0), constant(0.0)
    assert metrics.relmse(one, zero) == pytest.approx(1.0 / 0.01, rel=1e-12)
    assert metrics.mse(one, zero) == 1.0
    assert metrics.smape(one, zero) == pytest.approx(1.0 / 1.01, rel=1e-12)
    # relMSE divides by the reference only: swapped, the black image is the one off by 100%
    assert metrics.relmse(zero, one) == pytest.approx(1.0 / 1.01, rel=1e-12)


def test_constant_offset() -> None:
    reference, image = constant(0.5), constant(0.75)
    assert metrics.relmse(image, reference) == pytest.approx(0.0625 / 0.26, rel=1e-12)
    assert metrics.mse(image, reference) == pytest.approx(0.0625, rel=1e-12)
    assert metrics.smape(image, reference) == pytest.approx(0.25 / 1.26, rel=1e-12)


def test_hdr_values_of_1e4() -> None:
    reference, image = constant(1e4), constant(1.01e4)  # both exact in float32
    assert metrics.relmse(image, reference) == pytest.approx(100.0**2 / (1e8 + 0.01), rel=1e-12)
    assert metrics.mse(image, reference) == pytest.approx(1e4, rel=1e-12)
    assert metrics.smape(image, reference) == pytest.approx(100.0 / 20100.01, rel=1e-12)


def test_float64_accumulation() -> None:
    # (1e20)^2 overflows float32 (max 3.4e38): the metrics must square in float64
    big, zero = constant(1e20), constant(0.0)
    assert metrics.mse(big, zero) == pytest.approx(1e40, rel=1e-6)
    assert math.isfinite(metrics.relmse(big, zero))
    assert metrics.smape(big, zero) == pytest.approx(1.0, rel=1e-12)


def test_mixed_image_against_a_value_by_value_computation() -> None:
    rng = np.random.default_rng(7)
    reference = rng.exponential(1.0, (6, 7, 3)).astype(np.float32)
    reference[0, 0] = 0.0
    reference[1, 2] = 1e4
    image = (reference * rng.uniform(0.5, 1.5, reference.shape)).astype(np.float32)
    image[2, 3] = 0.0
    image[3, 3] = 5e3
    expected = by_hand(image, reference)
    assert metrics.relmse(image, reference) == pytest.approx(expected["relmse"], rel=1e-12)
    assert metrics.mse(image, reference) == pytest.approx(expected["mse"], rel=1e-12)
    assert metrics.smape(image, reference) == pytest.approx(expected["smape"], rel=1e-12)
    found = metrics.error_metrics(image, reference, flip=False)
    assert set(found) == {"relmse", "mse", "smape"}
    for name in found:
        assert found[name] == pytest.approx(expected[name], rel=1e-12)


def test_relative_error_image_is_the_per_pixel_term() -> None:
    reference = np.zeros((2, 3, 3), dtype=np.float32)
    reference[0, 1] = [1.0, 2.0, 0.0]
    image = reference.copy()
    image[0, 1] = [1.5, 2.0, 0.1]
    errors = metrics.relative_error_image(image, reference)
    assert errors.shape == (2, 3)
    expected = (0.25 / 1.01 + 0.0 + 0.010000000149011612 / 0.01) / 3  # 0.1 in float32, squared
    assert errors[0, 1] == pytest.approx(expected, rel=1e-7)
    assert np.count_nonzero(errors) == 1
    assert errors.mean() == pytest.approx(metrics.relmse(image, reference), rel=1e-12)


def test_smape_lies_in_zero_one() -> None:
    rng = np.random.default_rng(3)
    reference = rng.choice([0.0, 1e-3, 1.0, 1e4], size=(8, 8, 3)).astype(np.float32)
    image = rng.choice([0.0, 1e-3, 1.0, 1e4], size=(8, 8, 3)).astype(np.float32)
    value = metrics.smape(image, reference)
    assert 0.0 < value < 1.0
    assert metrics.smape(constant(1e4), constant(0.0)) < 1.0


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("metric", ALL_METRICS, ids=lambda f: f.__name__)
def test_non_finite_reference_is_an_error(metric, bad: float) -> None:
    reference = constant(0.5)
    reference[1, 2, 0] = bad
    with pytest.raises(MetricsError, match="the reference has 1 (NaN|Inf) value$"):
        metric(constant(0.5), reference)


def test_non_finite_values_are_counted() -> None:
    reference = constant(0.5)
    reference[0, 0] = np.nan  # 3 channels
    reference[1, 1, 1] = np.inf
    with pytest.raises(MetricsError, match="^the reference has 3 NaN and 1 Inf values$"):
        metrics.relmse(constant(0.5), reference)


@pytest.mark.parametrize("metric", ALL_METRICS, ids=lambda f: f.__name__)
def test_shape_mismatch_is_an_error(metric) -> None:
    with pytest.raises(MetricsError, match="^the image is 5x4, the reference is 6x3$"):
        metric(constant(0.5, 4, 5), constant(0.5, 3, 6))


def test_non_finite_image_values_are_not_hidden() -> None:
    image = constant(0.5)
    image[0, 0, 0] = np.nan
    assert math.isnan(metrics.relmse(image, constant(0.5)))
    assert math.isnan(metrics.mse(image, constant(0.5)))
    assert math.isnan(metrics.smape(image, constant(0.5)))
    assert math.isnan(metrics.flip(image, constant(0.5)))


# FLIP --------------------------------------------------------------------------------------


def scene_like(h: int = 48, w: int = 64) -> np.ndarray:
    """A smooth HDR image with a bright spot and an edge, like a small render."""
    y, x = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    base = 0.2 + 0.6 * x + 0.1 * y
    image = np.stack([base, base * 0.8, base * 0.6], axis=-1)
    image[h // 4 : h // 3, w // 2 : w // 2 + 6] = 20.0  # a light
    image[:, : w // 5] *= 0.2  # a dark wall
    return image.astype(np.float32)


def noisy(image: np.ndarray, amount: float) -> np.ndarray:
    noise = np.random.default_rng(11).standard_normal(image.shape)
    return np.maximum(image * (1.0 + amount * noise), 0.0).astype(np.float32)


def test_flip_of_identical_images_is_zero() -> None:
    reference = scene_like()
    assert metrics.flip(reference, reference.copy()) == 0.0


def test_flip_grows_with_the_noise_and_lies_in_zero_one() -> None:
    reference = scene_like()
    low = metrics.flip(noisy(reference, 0.05), reference)
    high = metrics.flip(noisy(reference, 0.4), reference)
    assert 0.0 < low < high <= 1.0


def test_flip_is_in_error_metrics() -> None:
    reference = scene_like()
    image = noisy(reference, 0.1)
    found = metrics.error_metrics(image, reference)
    assert set(found) == {"relmse", "mse", "smape", "flip"}
    assert found["flip"] == metrics.flip(image, reference)
    assert found["relmse"] == metrics.relmse(image, reference)


def test_flip_of_a_black_reference_does_not_end_the_process() -> None:
    # flip-evaluator calls exit() when the reference's largest luminance is 0
    black = constant(0.0, 32, 32)
    assert metrics.flip(black, black) == 0.0
    value = metrics.flip(constant(1.0, 32, 32), black)
    assert 0.5 < value <= 1.0
    faint = metrics.flip(constant(1e-9, 32, 32), constant(1e-12, 32, 32))
    assert 0.0 <= faint <= 1.0


def test_flip_reads_negative_values_as_zero() -> None:
    reference = scene_like()
    image = reference.copy()
    image[0:4, 0:4] = -1.0
    clipped = image.copy()
    clipped[0:4, 0:4] = 0.0
    assert metrics.flip(image, reference) == metrics.flip(clipped, reference)
    assert metrics.flip(clipped, reference) > 0.0


def test_flip_without_flip_evaluator_says_how_to_install(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "flip_evaluator", None)  # import raises ImportError
    with pytest.raises(ImportError, match=r'pip install "pyrt\[metrics\]"'):
        metrics.flip(scene_like(), scene_like())
    with pytest.raises(ImportError, match=r'pip install "pyrt\[metrics\]"'):
        metrics.require_flip()
    assert set(metrics.error_metrics(scene_like(), scene_like(), flip=False)) == {
        "relmse",
        "mse",
        "smape",
    }


# Loading references ------------------------------------------------------------------------


def test_load_reference_reads_exr(tmp_path: Path) -> None:
    image = scene_like(12, 16)
    write_exr(tmp_path / "ref.exr", image)
    loaded = metrics.load_reference(tmp_path / "ref.exr", width=16, height=12)
    assert loaded.dtype == np.float32 and loaded.shape == (12, 16, 3)
    assert np.array_equal(loaded, image)


def test_load_reference_reads_png_as_linear(tmp_path: Path) -> None:
    encoded = np.zeros((2, 3, 3), dtype=np.uint8)
    encoded[0, 0] = 255
    encoded[0, 1] = 128
    Image.fromarray(encoded, "RGB").save(tmp_path / "ref.png")
    loaded = metrics.load_reference(tmp_path / "ref.png")
    assert loaded.shape == (2, 3, 3)
    assert loaded[0, 0] == pytest.approx([1.0, 1.0, 1.0])
    # sRGB decode of 128/255: ((128/255 + 0.055) / 1.055)^2.4
    assert loaded[0, 1] == pytest.approx([((128 / 255 + 0.055) / 1.055) ** 2.4] * 3, rel=1e-5)
    assert np.all(loaded[1] == 0.0)


def test_load_reference_reads_radiance_hdr(tmp_path: Path) -> None:
    import cv2

    image = scene_like(8, 10)
    cv2.imwrite(str(tmp_path / "ref.hdr"), image[..., ::-1])  # OpenCV writes BGR
    loaded = metrics.load_reference(tmp_path / "ref.hdr", 10, 8)
    # RGBE: one shared exponent, 8-bit mantissas: each channel within 2^-7 of the pixel's largest
    bound = image.max(axis=2, keepdims=True) * 2.0**-7
    assert np.all(np.abs(loaded - image) <= bound)
    assert not np.array_equal(loaded, np.zeros_like(loaded))


def test_missing_reference(tmp_path: Path) -> None:
    path = tmp_path / "ref.exr"
    with pytest.raises(MetricsError, match=f"^{path}: no such file$"):
        metrics.load_reference(path)


def test_unreadable_reference_is_one_line_and_quiet(tmp_path: Path, capfd) -> None:
    path = tmp_path / "ref.exr"
    path.write_bytes(b"this is not an EXR file\n" * 10)
    with pytest.raises(MetricsError) as caught:
        metrics.load_reference(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: cannot read as EXR: ")
    assert "\n" not in message
    assert capfd.readouterr().err == ""  # OpenEXR's own report on fd 2 is swallowed


def test_reference_of_another_resolution(tmp_path: Path) -> None:
    write_exr(tmp_path / "ref.exr", scene_like(48, 64))
    with pytest.raises(MetricsError, match=r"ref\.exr is 64x48, the render is 128x96$"):
        metrics.load_reference(tmp_path / "ref.exr", width=128, height=96)
    with pytest.raises(MetricsError, match=r"ref\.exr is 64x48, the render is 64x50$"):
        metrics.load_reference(tmp_path / "ref.exr", height=50)


def test_reference_with_nan_names_the_file_and_counts(tmp_path: Path) -> None:
    image = scene_like(12, 16)
    image[3, 4, 1] = np.nan
    image[5, 6, 0] = np.nan
    write_exr(tmp_path / "ref.exr", image)
    with pytest.raises(MetricsError, match=r"ref\.exr: the reference has 2 NaN values$"):
        metrics.load_reference(tmp_path / "ref.exr")
    # load_image reads it as it is (the images compared with a reference may hold NaN)
    assert np.isnan(metrics.load_image(tmp_path / "ref.exr")).sum() == 2


def test_unsupported_format_and_folder(tmp_path: Path) -> None:
    (tmp_path / "ref.jpg").write_bytes(b"x")
    with pytest.raises(MetricsError, match=r"ref\.jpg: unsupported image format '\.jpg'"):
        metrics.load_reference(tmp_path / "ref.jpg")
    (tmp_path / "dir.exr").mkdir()
    with pytest.raises(MetricsError, match=r"dir\.exr: is a folder$"):
        metrics.load_reference(tmp_path / "dir.exr")
