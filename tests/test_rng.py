"""The counter-based RNG (kernels/rng.cl, through rng_fill): bit-exact against a numpy pcg4d,
uniform per output component (chi-square), independent across components, pixels, samples,
dimensions and seeds (chi-square of 2D histograms of pairs, and correlations), and a pure
function of its key (pixel, sample, dimension, seed), whatever the launch size."""

from __future__ import annotations

import harness
import numpy as np
import pytest
from chi2 import assert_points_follow_pdf, assert_values_follow_pdf

PIXELS = 1 << 16


@pytest.fixture(scope="module")
def h() -> harness.Harness:
    scene = {
        "camera": {"resolution": [4, 4]},
        "materials": [{"type": "diffuse", "name": "grey"}],
        "surfaces": [{"type": "sphere", "material": "grey"}],
    }
    return harness.harness(harness.scene_from_dict(scene))


def fill(h, sample: int, dimension: int, seed: int, pixels: int = PIXELS) -> np.ndarray:
    """(pixels, 4) uniforms of pixels 0..pixels-1 for one (sample, dimension, seed)."""
    out, buf = h.output((pixels, 4))
    h.run(
        "rng_fill",
        pixels,
        np.uint32(pixels),
        np.uint32(sample),
        np.uint32(dimension),
        np.uint32(seed),
        buf,
    )
    return h.read(out, buf)


def pcg4d(v: np.ndarray) -> np.ndarray:
    """pcg4d (Jarzynski and Olano 2020) on uint32 rows (x, y, z, w), in numpy."""
    v = v.astype(np.uint32) * np.uint32(1664525) + np.uint32(1013904223)
    x, y, z, w = (v[:, i].copy() for i in range(4))
    for round_ in range(2):
        x += y * w
        y += z * x
        z += x * y
        w += y * z
        if round_ == 0:
            x ^= x >> np.uint32(16)
            y ^= y >> np.uint32(16)
            z ^= z >> np.uint32(16)
            w ^= w >> np.uint32(16)
    return np.stack([x, y, z, w], axis=1)


KEYS = [(0, 0, 0), (7, 3, 1), (1000, 41, 12345), (2**31 + 5, 2**20, 2**32 - 1)]


@pytest.mark.parametrize("key", KEYS, ids=[f"s{s}-d{d}-seed{e}" for s, d, e in KEYS])
def test_matches_numpy_pcg4d(h, key):
    sample, dimension, seed = key
    got = fill(h, sample, dimension, seed, pixels=4096)
    pixel = np.arange(4096, dtype=np.uint32)
    keys = np.stack([pixel, *(np.full(4096, k, dtype=np.uint32) for k in key)], axis=1)
    with np.errstate(over="ignore"):
        expected = (pcg4d(keys) >> np.uint32(8)).astype(np.float32) / np.float32(16777216.0)
    np.testing.assert_array_equal(got, expected)


def test_values_in_unit_interval_on_a_24_bit_grid(h):
    u = fill(h, 3, 5, 9)
    assert u.min() >= 0.0 and u.max() < 1.0
    scaled = u.astype(np.float64) * 2**24
    assert np.array_equal(scaled, np.round(scaled))


UNIFORMITY_KEYS = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (123, 17, 99)]


@pytest.mark.parametrize("key", UNIFORMITY_KEYS)
@pytest.mark.parametrize("component", range(4))
def test_each_component_is_uniform(h, key, component):
    u = fill(h, *key)[:, component]
    assert_values_follow_pdf(
        u,
        lambda x: np.ones_like(x),
        0.0,
        1.0,
        n_tests=4 * len(UNIFORMITY_KEYS),
        bins=100,
        what=f"component {component} of key {key}",
    )


def pairs(h) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Pairs of uniforms that must be independent: components of one call, and the same
    component across neighbouring pixels, samples, dimensions and seeds."""
    base = fill(h, 5, 2, 7)
    return {
        "x, y": (base[:, 0], base[:, 1]),
        "z, w": (base[:, 2], base[:, 3]),
        "x, w": (base[:, 0], base[:, 3]),
        "pixel, pixel + 1": (base[:-1, 0], base[1:, 0]),
        "pixel, pixel + 256 (next row)": (base[:-256, 1], base[256:, 1]),
        "sample, sample + 1": (base[:, 0], fill(h, 6, 2, 7)[:, 0]),
        "dimension, dimension + 1": (base[:, 0], fill(h, 5, 3, 7)[:, 0]),
        "seed, seed + 1": (base[:, 0], fill(h, 5, 2, 8)[:, 0]),
        "sample + 1, dimension + 1": (fill(h, 6, 2, 7)[:, 2], fill(h, 5, 3, 7)[:, 2]),
    }


PAIR_NAMES = [
    "x, y",
    "z, w",
    "x, w",
    "pixel, pixel + 1",
    "pixel, pixel + 256 (next row)",
    "sample, sample + 1",
    "dimension, dimension + 1",
    "seed, seed + 1",
    "sample + 1, dimension + 1",
]


@pytest.fixture(scope="module")
def all_pairs(h):
    return pairs(h)


@pytest.mark.parametrize("name", PAIR_NAMES)
def test_pairs_are_independent(all_pairs, name):
    """The 2D histogram of a pair is uniform on the unit square (chi-square), and the pair's
    correlation is within 5 standard errors (1 / sqrt(N)) of 0."""
    a, b = all_pairs[name]
    points = np.stack([a, b], axis=1).astype(np.float64)
    assert_points_follow_pdf(
        points,
        lambda p: np.ones(len(p)),
        "square",
        n_tests=len(PAIR_NAMES),
        bins=(16, 16),
        what=f"pair ({name})",
    )
    correlation = np.corrcoef(a, b)[0, 1]
    assert abs(correlation) < 5.0 / np.sqrt(len(a)), correlation


def test_same_key_same_value_whatever_the_launch(h):
    """A value depends only on its key: repeating a launch, or launching fewer pixels, gives
    the same bits for the same pixel."""
    first = fill(h, 11, 4, 2)
    again = fill(h, 11, 4, 2)
    fewer = fill(h, 11, 4, 2, pixels=1000)
    assert np.array_equal(first, again)
    assert np.array_equal(first[:1000], fewer)


@pytest.mark.parametrize("changed", ["sample", "dimension", "seed"])
def test_another_key_gives_other_values(h, changed):
    base = {"sample": 11, "dimension": 4, "seed": 2}
    other = dict(base)
    other[changed] += 1
    a = fill(h, **base)
    b = fill(h, **other)
    # equal 24-bit values by chance: expected PIXELS * 4 / 2^24 = 0.016, so a few at most
    assert np.count_nonzero(a == b) <= 3
