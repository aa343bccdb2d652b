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


def test_threads_limit_pocl_through_its_thread_pool():
    """PoCL ignores device fission, so a thread limit below its pool is an error that says
    how to set it, and POCL_MAX_PTHREAD_COUNT set before OpenCL starts does limit it."""
    import os
    import subprocess
    import sys

    import pytest

    from pyrt.device import DeviceError, choose_device

    cores = choose_device(None).max_compute_units
    if cores > 1:
        with pytest.raises(DeviceError, match="POCL_MAX_PTHREAD_COUNT=1"):
            pyrt.Renderer(small_cornell(), threads=1)
    code = (
        "import sys; sys.path.insert(0, 'tests'); import pyrt;"
        " from test_render_smoke import small_cornell;"
        " r = pyrt.Renderer(small_cornell(), threads=1); print(r.device.max_compute_units)"
    )
    env = {**os.environ, "POCL_MAX_PTHREAD_COUNT": "1"}
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1"


def test_pass_schedule():
    """Pass sizes (pyrt.render.next_pass_samples): about PASS_SECONDS' worth at the last pass's
    rate, at most 8x the last pass, never fewer samples than it, and the rest in one pass when
    less than half a pass would be left over; a small image starts with a pass of many
    samples, a time budget with one sample."""
    from pyrt.render import PASS_SECONDS, next_pass_samples

    assert next_pass_samples(1, PASS_SECONDS / 1000, 10**6) == 8  # capped at 8x
    assert next_pass_samples(4, PASS_SECONDS / 2.5, 10**6) == 10  # fills PASS_SECONDS
    assert next_pass_samples(8, PASS_SECONDS, 10**6) == 8  # never fewer than the last pass
    assert next_pass_samples(8, PASS_SECONDS / 5, 12) == 12  # 12 - 40 < 20: all the rest
    assert next_pass_samples(8, PASS_SECONDS / 5, 100) == 40
    renderer = pyrt.Renderer(small_cornell())  # 48x36 pixels: 1728 paths per sample
    assert renderer.render(spp=16, seed=3).stats.passes == 1
    budget = renderer.render(spp=16, seed=3, time_budget=60.0)
    assert budget.stats.passes > 1 and np.all(budget.sample_count == 16)
