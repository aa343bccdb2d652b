"""End-to-end: the shipped Cornell box renders to finite pixels, and the image is bit-identical
for a seed however the samples are split into passes."""

from pathlib import Path

import numpy as np

import pyrt

SCENES = Path(__file__).resolve().parent.parent / "scenes"


def small_cornell():
    scene = pyrt.load_scene(SCENES / "cornell_box.json")
    scene.camera.width, scene.camera.height = 48, 36
    return scene


def test_cornell_renders_finite_and_lit():
    result = pyrt.render(small_cornell(), spp=8, seed=1)
    assert result.image.shape == (36, 48, 3)
    assert np.all(np.isfinite(result.image))
    assert result.image.mean() > 0.05
    assert np.all(result.sample_count == 8)
    assert result.stats.dropped_samples == 0


def test_pass_split_is_bit_identical():
    renderer = pyrt.Renderer(small_cornell())
    whole = renderer.render(spp=6, seed=3, pass_samples=6)
    split = renderer.render(spp=6, seed=3, pass_samples=1)
    uneven = renderer.render(spp=6, seed=3, pass_samples=4)
    assert (whole.stats.passes, split.stats.passes, uneven.stats.passes) == (1, 6, 2)
    assert np.array_equal(whole.image, split.image)
    assert np.array_equal(whole.variance, split.variance)
    assert np.array_equal(whole.image, uneven.image)
    # the seed matters: another seed gives another image
    other = renderer.render(spp=6, seed=4, pass_samples=6)
    assert not np.array_equal(whole.image, other.image)
