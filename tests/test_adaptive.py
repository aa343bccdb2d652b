"""Adaptive sampling (pyrt/adaptive.py, kernels/adaptive.cl) on PoCL: the accumulators against
float64, the estimators against a numpy reference of their documented formulas, decisions at
fixed sample counts (bit-identical across pass splits and thread counts), passes whose work
follows the active pixels, equal-time error against uniform sampling, and bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyopencl as cl
import pytest
from harness import harness, scene_from_dict
from PIL import Image

import pyrt
from pyrt.adaptive import ActivePixels, AdaptiveSettings, checkpoints, next_checkpoint
from pyrt.errors import SceneError
from pyrt.layout import PIXEL_STATS
from pyrt.render import half_means, pixel_moments

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"


def small_cornell(width: int = 40, height: int = 30):
    scene = pyrt.load_scene(SCENES / "cornell_box.json")
    scene.camera.width, scene.camera.height = width, height
    return scene


def empty_scene(background: float, width: int = 24, height: int = 16):
    return scene_from_dict(
        {
            "camera": {"resolution": [width, height]},
            "background": background,
            "surfaces": [],
        }
    )


# ---- the accumulators: Welford with a compensated mean, and the two half buffers ----


def accumulate(samples: np.ndarray, first_index: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """samples (N, 3) through kernels/accumulate.cl's accum_add for one pixel."""
    h = harness(empty_scene(0.0), {"HALF_BUFFERS"})
    stats = np.zeros(1, PIXEL_STATS)
    halves = np.zeros(8, np.float32)
    sb, eb = h.buffer(stats), h.buffer(halves)
    h.run(
        "accumulate_samples",
        1,
        h.buffer(np.ascontiguousarray(samples, np.float32)),
        np.uint32(len(samples)),
        np.uint32(first_index),
        sb,
        eb,
    )
    return h.read(stats, sb), h.read(halves, eb).reshape(1, 8)


ADVERSARIAL = {
    # mean 1e4, variance 1e-6: plain float32 Welford loses 2e-4 of the variance here
    "large mean, tiny variance": lambda rng: 1e4 + rng.normal(0.0, 1e-3, (4097, 3)),
    # one sample 1e6 among 1e-3s
    "one firefly": lambda rng: (
        np.where(np.arange(4096)[:, None] == 1234, 1e6, 1e-3) * np.ones((1, 3))
    ),
    "firefly first": lambda rng: (
        np.where(np.arange(999)[:, None] == 0, 1e6, 1e-3) * np.ones((1, 3))
    ),
    "black with one light sample": lambda rng: (
        np.where(np.arange(512)[:, None] == 511, 3.0, 0.0) * np.ones((1, 3))
    ),
}


@pytest.mark.parametrize("case", sorted(ADVERSARIAL))
@pytest.mark.parametrize("first_index", [0, 7])
def test_welford_and_half_buffers_match_float64(case: str, first_index: int) -> None:
    samples = ADVERSARIAL[case](np.random.default_rng(5)).astype(np.float32)
    stats, halves = accumulate(samples, first_index)
    mean, variance = pixel_moments(stats)
    half_a, half_b = half_means(halves)
    exact = samples.astype(np.float64)  # the float32 samples, summed in float64
    is_even = (first_index + np.arange(len(samples))) % 2 == 0
    assert stats["count"][0] == len(samples) and stats["dropped"][0] == 0
    assert halves[0, 3] == is_even.sum() and halves[0, 7] == (~is_even).sum()
    # float32 rounding of n updates whose errors add at random: 4 sqrt(n) 2^-24 relative
    tol = float(4 * np.sqrt(len(samples)) * 2.0**-24)
    np.testing.assert_allclose(mean[0], exact.mean(0), rtol=tol, atol=1e-30)
    np.testing.assert_allclose(variance[0], exact.var(0, ddof=1), rtol=tol)
    np.testing.assert_allclose(half_a[0], exact[is_even].mean(0), rtol=tol)
    np.testing.assert_allclose(half_b[0], exact[~is_even].mean(0), rtol=tol)


def test_plain_welford_would_fail_the_large_mean_case() -> None:
    """The test above can fail: float32 Welford with a plain float mean, in numpy, misses its
    bound on the large-mean case (so the compensated mean is what passes it)."""
    samples = ADVERSARIAL["large mean, tiny variance"](np.random.default_rng(5))
    x = samples[:, 0].astype(np.float32)
    n, mean, m2 = np.float32(0), np.float32(0), np.float32(0)
    for value in x:
        n = np.float32(n + 1)
        delta = np.float32(value - mean)
        mean = np.float32(mean + np.float32(delta / n))
        m2 = np.float32(m2 + np.float32(delta * np.float32(value - mean)))
    exact = x.astype(np.float64).var(ddof=1)
    assert abs(m2 / (n - 1) - exact) / exact > 4 * np.sqrt(len(x)) * 2.0**-24


def test_dropped_samples_leave_the_statistics_alone() -> None:
    samples = np.random.default_rng(2).random((64, 3)).astype(np.float32)
    poisoned = samples.copy()
    poisoned[[0, 9, 10]] = [np.nan, np.inf, -np.inf]
    stats, _ = accumulate(poisoned)
    assert stats["count"][0] == 61 and stats["dropped"][0] == 3
    kept = np.delete(samples, [0, 9, 10], axis=0).astype(np.float64)
    mean, variance = pixel_moments(stats)
    np.testing.assert_allclose(mean[0], kept.mean(0), rtol=1e-5)
    np.testing.assert_allclose(variance[0], kept.var(0, ddof=1), rtol=1e-4)


# ---- the estimators against numpy references of their documented formulas ----


def synthetic_stats(rng: np.random.Generator, width: int, height: int) -> np.ndarray:
    """Per-pixel statistics as after n samples: means, variances and even-sample means."""
    n = width * height
    stats = np.zeros(n, PIXEL_STATS)
    stats["count"] = 32
    stats["mean"] = rng.random((n, 3)) * 0.5
    stats["mean_lo"] = rng.normal(0.0, 1e-8, (n, 3))
    stats["m2"] = rng.random((n, 3)) ** 3 * 31
    return stats


def relative_variance(stats: np.ndarray) -> np.ndarray:
    mean, variance = pixel_moments(stats)
    r = (variance / (mean**2 + 0.01)).mean(axis=1)
    return np.where(stats["count"] < 2, np.inf, r)


def pyrt_scores(stats: np.ndarray, width: int, height: int) -> np.ndarray:
    r = relative_variance(stats).reshape(height, width)
    out = np.empty_like(r)
    for y in range(height):
        for x in range(width):
            window = np.sort(r[max(y - 1, 0) : y + 2, max(x - 1, 0) : x + 2].ravel())
            out[y, x] = np.sqrt(max(r[y, x], window[(len(window) - 1) // 2]))
    return out.ravel()


def device_decision(stats: np.ndarray, even: np.ndarray, width, height, settings, active=None):
    """One checkpoint's decision by kernels/adaptive.cl on the given statistics."""
    renderer = pyrt.Renderer(empty_scene(0.0, width, height))
    pixels = ActivePixels(renderer.queue, renderer.statistics_program, width, height, settings)
    if active is not None:
        pixels.set_active(active)
    mf = cl.mem_flags
    sb = cl.Buffer(renderer.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=stats)
    eb = cl.Buffer(renderer.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=even)
    pixels.decide(sb, eb)
    score = np.empty(width * height, np.float32)
    cl.enqueue_copy(pixels.queue, score, pixels.score)
    return pixels, score


def test_pyrt_estimator_matches_its_formula() -> None:
    width, height = 23, 17
    rng = np.random.default_rng(11)
    stats = synthetic_stats(rng, width, height)
    stats["count"][5] = 1  # unknown variance: inf, stays active
    stats["m2"][40] = 0  # agreeing samples: takes its neighbours' median
    even = np.zeros((width * height, 8), np.float32)
    expected = pyrt_scores(stats, width, height)
    finite = np.isfinite(expected)
    mean_score = expected[finite].mean()
    # a threshold that the case decides both ways: the median error
    threshold = float(np.sqrt(np.median(expected[finite] * mean_score / 32)))
    settings = AdaptiveSettings(16, 64, threshold)
    pixels, score = device_decision(stats, even, width, height, settings)
    np.testing.assert_allclose(score, expected, rtol=2e-6)
    assert pixels.mean_score == pytest.approx(mean_score, rel=1e-6)
    error2 = expected * mean_score / stats["count"]
    keep = ~(error2 < settings.threshold**2)
    clear = np.abs(error2 - settings.threshold**2) > 1e-4 * settings.threshold**2
    active = pixels.active_mask().ravel()
    assert 0 < keep.sum() < len(keep)  # the case decides both ways
    np.testing.assert_array_equal(active[clear], keep[clear])
    assert active[5]


def test_pyrt_estimator_robust_cases() -> None:
    """A zero-variance pixel among noisy ones stays on; a firefly pixel stays on while its
    quiet neighbours stop; a black region stops."""
    width, height = 12, 8
    stats = np.zeros(width * height, PIXEL_STATS)
    stats["count"] = 16
    stats["mean"] = 0.5
    grid = stats.reshape(height, width)
    grid["m2"][:, :6] = 15 * 0.25  # left: noisy (relative std ~1)
    grid["m2"][3, 3] = 0.0  # ... but this one's 16 samples happened to agree
    grid["m2"][:, 6:] = 15 * 1e-8  # right: quiet
    grid["m2"][4, 9] = 15 * 1e6  # ... but a firefly here
    grid["mean"][:, 10:] = 0.0  # and a black strip
    grid["m2"][:, 10:] = 0.0
    even = np.zeros((width * height, 8), np.float32)
    pixels, _ = device_decision(stats, even, width, height, AdaptiveSettings(16, 64, 0.05), None)
    active = pixels.active_mask()
    assert active[3, 3]
    assert active[:, :6].all()
    assert active[4, 9]
    assert not active[4, 8] and not active[3, 9] and not active[5, 9]
    assert not active[:, 10:].any()


def cycles_reference(stats, even, width, height, threshold, active):
    mean, _ = pixel_moments(stats)
    a, _ = half_means(even)
    share = 2 * even[:, 3] / stats["count"]
    diff = np.abs(mean - share[:, None] * a).sum(axis=1)
    score = diff / (1e-4 + np.sqrt(np.maximum(mean.sum(axis=1), 0)))
    raw = (~(score < threshold) & active.ravel()).reshape(height, width)
    padded = np.pad(raw, 1)
    near = np.zeros_like(raw)
    for dy in range(3):
        for dx in range(3):
            near |= padded[dy : dy + height, dx : dx + width]
    return score, (near & active).ravel()


def test_cycles_estimator_matches_its_formula() -> None:
    width, height = 19, 13
    rng = np.random.default_rng(3)
    stats = synthetic_stats(rng, width, height)
    even = np.zeros((width * height, 8), np.float32)
    even[:, :3] = stats["mean"] + rng.normal(0, 0.02, (width * height, 3))
    even[:, 3] = 16
    active = rng.random((height, width)) < 0.8
    # a threshold that leaves 1 pixel in 12 unconverged before the dilation
    scores, _ = cycles_reference(stats, even, width, height, 1.0, active)
    settings = AdaptiveSettings(16, 64, float(np.quantile(scores, 11 / 12)), "cycles")
    pixels, score = device_decision(stats, even, width, height, settings, active)
    expected, keep = cycles_reference(stats, even, width, height, settings.threshold, active)
    np.testing.assert_allclose(score, expected, rtol=1e-5, atol=1e-7)
    got = pixels.active_mask().ravel()
    assert 0 < keep.sum() < active.sum()
    np.testing.assert_array_equal(got, keep)  # dilation, and no pixel switched back on


# ---- whole renders ----


@pytest.mark.parametrize("estimator", ["pyrt", "cycles"])
@pytest.mark.parametrize("background", [0.0, 0.5])
def test_constant_pixels_converge_at_min_samples(estimator: str, background: float) -> None:
    settings = AdaptiveSettings(8, 256, 0.01, estimator)
    result = pyrt.render(empty_scene(background), adaptive=settings)
    assert np.all(result.sample_count == 8)
    assert result.stats.checkpoints == [(8, 0)]
    assert result.stats.converged_fraction == 1.0
    np.testing.assert_array_equal(result.image, np.float32(background))


@pytest.mark.parametrize("estimator", ["pyrt", "cycles"])
def test_lower_threshold_takes_more_samples(estimator: str) -> None:
    renderer = pyrt.Renderer(small_cornell(32, 24))
    totals = [
        renderer.render(adaptive=AdaptiveSettings(8, 512, t, estimator), seed=2).stats.samples
        for t in (0.3, 0.1, 0.05, 0.02)
    ]
    assert totals == sorted(totals) and len(set(totals)) == len(totals), totals


def test_adaptive_render_is_bit_identical_across_pass_splits() -> None:
    renderer = pyrt.Renderer(small_cornell(), aovs=("albedo",))
    settings = AdaptiveSettings(16, 200, 0.05)
    runs = [renderer.render(adaptive=settings, seed=4, pass_samples=p) for p in (None, 1, 5, 7)]
    assert len({r.stats.passes for r in runs}) == 4
    for other in runs[1:]:
        np.testing.assert_array_equal(runs[0].image, other.image)
        np.testing.assert_array_equal(runs[0].sample_count, other.sample_count)
        np.testing.assert_array_equal(runs[0].aovs["albedo"], other.aovs["albedo"])
    counts = runs[0].sample_count
    assert counts.min() == 16 and counts.max() > 16  # it did adapt
    # each pixel's count is a checkpoint
    assert set(np.unique(counts)) <= set(checkpoints(settings))


def test_adaptive_render_is_bit_identical_across_thread_counts(tmp_path: Path) -> None:
    code = (
        "import sys; sys.path.insert(0, 'tests'); import numpy as np, pyrt;"
        " from test_adaptive import small_cornell; from pyrt.adaptive import AdaptiveSettings;"
        " r = pyrt.render(small_cornell(), adaptive=AdaptiveSettings(16, 200, 0.05), seed=4);"
        f" np.save({str(tmp_path / 'one.npy')!r}, np.dstack([r.image, r.sample_count]))"
    )
    env = {**os.environ, "POCL_MAX_PTHREAD_COUNT": "1"}
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True)
    assert out.returncode == 0, out.stderr.decode()
    one = np.load(tmp_path / "one.npy")
    here = pyrt.render(small_cornell(), adaptive=AdaptiveSettings(16, 200, 0.05), seed=4)
    np.testing.assert_array_equal(one, np.dstack([here.image, here.sample_count]))


def test_passes_launch_work_for_the_active_pixels_only() -> None:
    renderer = pyrt.Renderer(small_cornell(64, 48))
    settings = AdaptiveSettings(16, 256, 0.07)
    result = renderer.render(adaptive=settings, seed=1)
    records = result.stats.pass_records
    active_after = dict(result.stats.checkpoints)
    assert records[0].pixels == renderer.pixel_count
    for before, record in zip(records, records[1:], strict=False):
        # the pixels a pass renders are those its last decision kept
        if before.end in active_after:
            assert record.pixels == active_after[before.end]
        assert record.work_items == renderer.work_items(record.pixels)
        lanes, group = renderer.lanes, renderer.local_size or 1
        assert record.work_items * lanes < record.pixels + lanes * group
    assert min(r.pixels for r in records) < renderer.pixel_count // 4
    # and the samples each pixel got add up to the samples launched
    launched = sum(r.pixels * (r.end - r.begin) for r in records)
    assert launched == result.stats.samples


def test_pass_over_five_percent_launches_five_percent(tmp_path: Path) -> None:
    renderer = pyrt.Renderer(small_cornell(80, 60))
    pixels = ActivePixels(renderer.queue, renderer.statistics_program, 80, 60, AdaptiveSettings())
    mask = np.random.default_rng(0).random((60, 80)) < 0.05
    count = pixels.set_active(mask)
    bufs = renderer._buffers()
    items = renderer._launch(bufs, 0, 4, 0, pixels)
    full = renderer.work_items(renderer.pixel_count)
    assert items == renderer.work_items(count) and items <= 0.05 * full + renderer.local_size
    stats = np.zeros(renderer.pixel_count, PIXEL_STATS)
    cl.enqueue_copy(renderer.queue, stats, bufs["stats"])
    np.testing.assert_array_equal(stats["count"].reshape(60, 80) > 0, mask)


def relmse_per_pixel(image: np.ndarray, reference: np.ndarray) -> np.ndarray:
    return ((image - reference) ** 2 / (reference**2 + 0.01)).mean(axis=2).ravel()


def equal_time_renders(renderer, settings: AdaptiveSettings, seed: int = 1):
    """An adaptive render, and a uniform one of the same wall time. The machines are shared, so
    each time is the least of three runs (load only ever adds time): the adaptive render's
    seconds, and uniform sampling's best rate over three 64-spp renders, give the uniform spp
    that fits in that time; both images are deterministic for their seeds."""
    runs = [renderer.render(adaptive=settings, seed=seed) for _ in range(3)]
    assert all(np.array_equal(runs[0].image, r.image) for r in runs)
    seconds = min(r.stats.seconds for r in runs)
    rate = max(
        r.stats.samples / r.stats.seconds
        for r in (renderer.render(spp=64, seed=seed + 1) for _ in range(3))
    )
    spp = max(1, round(seconds * rate / renderer.pixel_count))
    return runs[0], renderer.render(spp=spp, seed=seed)


def test_adaptive_beats_uniform_at_equal_time() -> None:
    """Cornell box with the glass sphere (uneven noise: caustics, glass, walls, a black
    border), 96x72: adaptive sampling until its threshold against uniform sampling for the same
    wall time, both against a 4096-spp reference. The margin comes from the run: the mean of
    the per-pixel differences of relative squared error (uniform - adaptive) must exceed 4 of
    its standard errors (a paired z-test over the 6912 pixels, whose seeds are independent).
    The caustic pixels' squared errors are heavy-tailed, so the test needs the pixels: at 64x48
    the z was 3.9-5.2 over runs on a loaded machine, at 96x72 5.7-6.9."""
    renderer = pyrt.Renderer(small_cornell(96, 72))
    reference = renderer.render(spp=4096, seed=1000).image
    adaptive, uniform = equal_time_renders(renderer, AdaptiveSettings(16, 2048, 0.04))
    difference = relmse_per_pixel(uniform.image, reference) - relmse_per_pixel(
        adaptive.image, reference
    )
    standard_error = difference.std(ddof=1) / np.sqrt(len(difference))
    assert difference.mean() > 4 * standard_error, (
        difference.mean(),
        standard_error,
        uniform.stats.samples_per_pixel,
        adaptive.stats.mean_samples,
    )


# ---- schedule, time budget, outputs ----


def test_checkpoint_schedule() -> None:
    settings = AdaptiveSettings(16, 400)
    marks = checkpoints(settings)
    assert marks[:9] == [16, 32, 48, 64, 80, 96, 112, 128, 144]
    assert marks[-1] == 400 and all(b > a for a, b in zip(marks, marks[1:], strict=False))
    steps = np.diff(marks)
    assert np.all(steps % 16 == 0) or marks[-1] == 400
    assert next_checkpoint(0, AdaptiveSettings(3, 5)) == 3
    assert checkpoints(AdaptiveSettings(3, 5)) == [3, 5]
    assert checkpoints(AdaptiveSettings(7, 7)) == [7]


def test_time_budget_stops_an_adaptive_render() -> None:
    renderer = pyrt.Renderer(small_cornell(64, 48))
    result = renderer.render(adaptive=AdaptiveSettings(16, 10**6, 1e-6), seed=0, time_budget=0.5)
    assert 0.5 <= result.stats.seconds < 3.0
    assert result.sample_count.min() >= 16 and result.stats.max_samples < 10**6


def write_scene(directory: Path, sampler: dict) -> Path:
    data = json.loads((SCENES / "cornell_box.json").read_text())
    data["sampler"] = sampler
    data["camera"]["resolution"] = [40, 30]
    path = directory / "scene.json"
    path.write_text(json.dumps(data))
    return path


def cli(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pyrt.cli", *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


def test_cli_adaptive_writes_heat_map_and_statistics(tmp_path: Path) -> None:
    scene = write_scene(
        tmp_path, {"type": "adaptive", "min samples": 8, "max samples": 128, "threshold": 0.05}
    )
    proc = cli("render", scene, "-o", "out.exr", "--no-progress", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "adaptive:" in proc.stderr and "spp on average (min 8, max" in proc.stderr
    from pyrt.image_io import read_exr

    layers = read_exr(tmp_path / "out.exr")
    counts = layers["samples"]
    stats = json.loads((tmp_path / "out.stats.json").read_text())
    assert stats["mean_samples_per_pixel"] == pytest.approx(counts.mean())
    assert stats["min_samples_per_pixel"] == counts.min() == 8
    assert stats["max_samples_per_pixel"] == counts.max() > 8
    assert stats["adaptive"]["threshold"] == 0.05
    assert stats["adaptive"]["checkpoints"][0]["samples"] == 8
    assert len(stats["passes"]) >= len(stats["adaptive"]["checkpoints"])
    heat = np.asarray(Image.open(tmp_path / "out.samples.png").convert("RGB"))
    assert heat.shape[0] >= 30 and heat.shape[1] > 40
    assert len(np.unique(heat.reshape(-1, 3), axis=0)) > 20  # colors and a color bar


def test_cli_flags_make_a_scene_adaptive(tmp_path: Path) -> None:
    scene = write_scene(tmp_path, {"type": "independent", "samples": 64})
    proc = cli(
        "render", scene, "-o", "a.exr", "--adaptive", "--min-spp", "4", "--threshold", "0.2",
        "--no-progress", cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    stats = json.loads((tmp_path / "a.stats.json").read_text())
    assert stats["adaptive"]["max_samples"] == 64  # the scene's samples are the max
    assert stats["min_samples_per_pixel"] == 4


@pytest.mark.parametrize(
    ("sampler", "message"),
    [
        (
            {"type": "adaptive", "min samples": 64, "max samples": 16},
            r"sampler\.min samples: .*<= 16",
        ),
        ({"type": "adaptive", "threshold": 0}, r"sampler\.threshold: threshold must be > 0"),
        ({"type": "adaptive", "threshold": -1}, r"sampler\.threshold: threshold must be > 0"),
        ({"type": "adaptive", "estimator": "magic"}, r"sampler\.estimator: unknown estimator"),
        (
            {"type": "adaptive", "samples": 64, "max samples": 32},
            r"sampler\.max samples: 'samples' and 'max samples' differ",
        ),
        ({"type": "independent", "threshold": 0.1}, r"sampler\.threshold: unknown key 'threshold'"),
        ({"type": "stratified"}, r"sampler\.type: unknown sampler type 'stratified'"),
    ],
)
def test_bad_sampler_is_a_one_line_error(tmp_path: Path, sampler: dict, message: str) -> None:
    scene = write_scene(tmp_path, sampler)
    with pytest.raises(SceneError, match=message):
        pyrt.load_scene(scene)
    proc = cli("render", scene, "-o", "x.exr", "--no-progress", cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pyrt: error: ") and "scene.json" in lines[0]
    assert not (tmp_path / "x.exr").exists()


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--adaptive", "--min-spp", "64", "--max-spp", "16"], "must not exceed max samples"),
        (["--adaptive", "--threshold", "0"], "--threshold: must be > 0"),
        (["--adaptive", "--threshold", "-0.5"], "--threshold: must be > 0"),
    ],
)
def test_bad_adaptive_flags(tmp_path: Path, flags: list[str], message: str) -> None:
    scene = write_scene(tmp_path, {"type": "independent", "samples": 8})
    proc = cli("render", scene, "-o", "x.exr", "--no-progress", *flags, cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert message in lines[-1] and not (tmp_path / "x.exr").exists()


def test_settings_refuse_bad_values() -> None:
    with pytest.raises(ValueError, match="must not exceed"):
        AdaptiveSettings(10, 5)
    with pytest.raises(ValueError, match="threshold"):
        AdaptiveSettings(1, 5, float("nan"))
    with pytest.raises(ValueError, match="estimator"):
        AdaptiveSettings(1, 5, 0.1, "magic")
    with pytest.raises(ValueError, match="max_samples, not spp"):
        pyrt.Renderer(empty_scene(0.0)).render(spp=4, adaptive=AdaptiveSettings())


def test_ctrl_c_saves_an_adaptive_render_with_its_own_counts(tmp_path: Path) -> None:
    """SIGINT in the middle of an adaptive render: exit code 130; the EXR's samples layer, the
    heat map and the statistics hold each pixel's own count (the black frame stopped at the min
    samples, the rest went on), and the statistics say it was interrupted."""
    from test_cli import StderrReader, interrupt_when

    from pyrt.image_io import read_exr

    scene = write_scene(tmp_path, {"type": "adaptive", "min samples": 16, "threshold": 1e-9,
                                   "max samples": 10**8})  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "CI"}  # CI turns the progress bar off
    env["PYTHONPATH"] = str(ROOT)
    proc = subprocess.Popen(
        [sys.executable, "-m", "pyrt.cli", "render", str(scene), "-o", "cut.exr"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, cwd=tmp_path, env=env,
    )  # fmt: skip
    reader = StderrReader(proc.stderr)
    # past the second decision (32 samples): tqdm shows "N/100000000 [" with N >= 48
    rc = interrupt_when(proc, reader, rb"\b(4[89]|[5-9]\d|\d{3,})/%d \[" % 10**8)
    err = reader.join()
    assert rc == 130, err
    assert "Traceback" not in err and "interrupted: partial image saved" in err
    counts = read_exr(tmp_path / "cut.exr")["samples"]
    assert counts.min() == 16 and counts.max() >= 48
    stats = json.loads((tmp_path / "cut.stats.json").read_text())
    assert stats["interrupted"] is True
    assert stats["max_samples_per_pixel"] == counts.max()
    assert stats["mean_samples_per_pixel"] == pytest.approx(counts.mean())
    assert (tmp_path / "cut.samples.png").is_file()
