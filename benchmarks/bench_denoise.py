"""Denoiser benchmark: pyrt's NL-means kernels (pyrt/denoise.py) against scikit-image and OpenCV.

    python benchmarks/bench_denoise.py [--spp 4] [--repeats 9] [--sweep] [--profile]
        [--reference-spp N]

Renders scenes/cornell_box.json at 640x480 with pyrt at low spp, with the albedo, normal,
variance and half-buffer AOVs (where the renderer has no half buffers, two renders with
different seeds stand in for them), and times on that image, in the same process and
interleaved (each repeat runs every contender once, so a busy machine slows all of them alike):

- pyrt ``nl_means``, ``joint_nl_means`` (albedo and normal) and ``variance_aware`` (both
  halves, variance, features): 7x7 patches, 21x21 window; the call from numpy arrays to a numpy
  array, upload and download included, the Denoiser's build (and PoCL's first compile) not;
- scikit-image ``denoise_nl_means`` (fast_mode=True, channel_axis=-1, patch_size=7,
  patch_distance=10) on the same float32 image;
- OpenCV ``cv2.fastNlMeansDenoisingColored`` (templateWindowSize=7, searchWindowSize=21) on the
  image as 8-bit sRGB (the conversion is not timed).

The table shows the median and minimum wall time over the repeats, the process CPU seconds
(median; about 2x wall where both cores were ours) and how many times faster than scikit-image
and OpenCV pyrt's filter is (their median over its median). The machine is shared: the load
average before and after is printed with the table.

``--profile`` prints each filter's device seconds per kernel (OpenCL profiling events) beside
its wall time. ``--sweep`` times tile shapes (pixels per work-item), offsets per launch and the
work-group size of the kernels (each tile shape is a separate build). ``--reference-spp N``
also renders a reference at N spp and prints each filter's relative MSE against it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import pyrt  # noqa: E402
from pyrt.denoise import DenoiseBuffers, Denoiser  # noqa: E402

SCENE = ROOT / "scenes" / "cornell_box.json"
AOVS = ("albedo", "normal", "variance", "half_a", "half_b", "albedo_variance", "normal_variance")


def render_buffers(width: int, height: int, spp: int, seed: int = 0) -> DenoiseBuffers:
    scene = pyrt.load_scene(SCENE)
    scene.camera.width, scene.camera.height = width, height
    try:
        result = pyrt.Renderer(scene, aovs=AOVS).render(spp=spp, seed=seed)
        layers = result.aovs_for_denoising()
        return DenoiseBuffers(color=result.image, **layers)
    except Exception as exc:  # a renderer without half buffers: two renders stand in
        print(f"(no half buffers from the renderer: {exc}; two renders instead)")
    renderer = pyrt.Renderer(scene, aovs=("albedo", "normal", "variance"))
    a = renderer.render(spp=max(spp // 2, 1), seed=seed)
    b = renderer.render(spp=max(spp // 2, 1), seed=seed + 1)
    color = (a.image + b.image) / 2
    variance = (a.variance_of_mean + b.variance_of_mean) / 4
    return DenoiseBuffers(
        color=color,
        variance=variance,
        half_a=a.image,
        half_b=b.image,
        albedo=(a.aovs["albedo"] + b.aovs["albedo"]) / 2,
        normal=(a.aovs["normal"] + b.aovs["normal"]) / 2,
    )


def srgb8(image: np.ndarray) -> np.ndarray:
    c = np.clip(image, 0.0, 1.0)
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)
    return np.ascontiguousarray((s * 255 + 0.5).astype(np.uint8))


def contenders(d: Denoiser, b: DenoiseBuffers) -> dict[str, Callable[[], object]]:
    """The timed calls, each filter with its default strength (scikit-image with pyrt nlm's,
    h = 0.1, and OpenCV with h = 10 of 255: the time of none depends on h)."""
    import cv2
    from skimage.restoration import denoise_nl_means

    u8 = srgb8(b.color)
    return {
        "pyrt nl_means": lambda: d.nl_means(b.color),
        "pyrt joint_nl_means": lambda: d.joint_nl_means(b.color, b.albedo, b.normal),
        "pyrt variance_aware": lambda: d.variance_aware(b),
        "skimage denoise_nl_means": lambda: denoise_nl_means(
            b.color, patch_size=7, patch_distance=10, h=0.1, fast_mode=True, channel_axis=-1
        ),
        "OpenCV fastNlMeansDenoisingColored": lambda: cv2.fastNlMeansDenoisingColored(
            u8, None, 10, 10, 7, 21
        ),
    }


def time_interleaved(calls: dict[str, Callable[[], object]], repeats: int) -> dict[str, dict]:
    for call in calls.values():
        call()  # warm: first-use costs are not what is timed
    walls: dict[str, list[float]] = {name: [] for name in calls}
    cpus: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(repeats):
        for name, call in calls.items():
            t, c = time.perf_counter(), time.process_time()
            call()
            walls[name].append(time.perf_counter() - t)
            cpus[name].append(time.process_time() - c)
    return {
        name: {
            "median": statistics.median(walls[name]),
            "min": min(walls[name]),
            "cpu": statistics.median(cpus[name]),
        }
        for name in calls
    }


def print_table(results: dict[str, dict]) -> None:
    sk = results["skimage denoise_nl_means"]["median"]
    cv = results["OpenCV fastNlMeansDenoisingColored"]["median"]
    head = f"{'median s':>9s} {'min s':>7s} {'CPU s':>7s} {'vs skimage':>11s} {'vs OpenCV':>10s}"
    print(f"{'':36s} {head}")
    for name, r in results.items():
        ratios = ""
        if name.startswith("pyrt"):
            ratios = f"{sk / r['median']:10.2f}x {cv / r['median']:9.2f}x"
        print(f"{name:36s} {r['median']:9.3f} {r['min']:7.3f} {r['cpu']:7.3f} {ratios}")


def sweep(b: DenoiseBuffers, repeats: int) -> None:
    """Tile shapes, offsets per launch and work-group sizes, each timed interleaved with the
    defaults."""

    def calls_for(d: Denoiser, tag: str, vnlm: bool = True) -> dict[str, Callable[[], object]]:
        out = {
            f"nlm  {tag}": lambda: d.nl_means(b.color),
            f"jnlm {tag}": lambda: d.joint_nl_means(b.color, b.albedo, b.normal),
        }
        if vnlm:
            out[f"vnlm {tag}"] = lambda: d.variance_aware(b)
        return out

    print("\n-- tiles (nlm/jnlm tile; vnlm tile) --")
    shapes = [
        ((32, 32), (32, 32)),
        ((64, 32), (64, 16)),
        ((128, 32), (64, 32)),
        ((128, 16), (32, 16)),
        ((128, 48), (128, 16)),
        ((64, 64), (128, 8)),
    ]
    for tile, vtile in shapes:
        d = Denoiser(tile=tile, vnlm_tile=vtile)
        res = time_interleaved(calls_for(d, f"tile {tile} vnlm {vtile}"), repeats)
        for name, r in res.items():
            print(f"{name:44s} median {r['median']:.3f} min {r['min']:.3f} cpu {r['cpu']:.3f}")
    print("\n-- offsets per launch (default tiles) --")
    for n in (8, 32, 110, None):
        d = Denoiser(offsets_per_launch=n)
        res = time_interleaved(calls_for(d, f"offsets/launch {n or 'all'}", vnlm=False), repeats)
        for name, r in res.items():
            print(f"{name:44s} median {r['median']:.3f} min {r['min']:.3f} cpu {r['cpu']:.3f}")
    print("\n-- work-group size (default tiles) --")
    for local in ((1, 1), None, (5, 1), (1, 3)):
        d = Denoiser(local_size=local)
        res = time_interleaved(calls_for(d, f"local size {local}", vnlm=False), repeats)
        for name, r in res.items():
            print(f"{name:44s} median {r['median']:.3f} min {r['min']:.3f} cpu {r['cpu']:.3f}")


def profile(b: DenoiseBuffers, repeats: int) -> None:
    """Device seconds per kernel of each filter (OpenCL profiling events, median over the
    repeats), against the call's wall time: the rest is upload, download and the host."""
    d = Denoiser(profile=True)
    calls = {
        "nl_means": lambda: d.nl_means(b.color),
        "joint_nl_means": lambda: d.joint_nl_means(b.color, b.albedo, b.normal),
        "variance_aware": lambda: d.variance_aware(b),
    }
    print("\n-- profile: device seconds per kernel, median of the repeats --")
    for name, call in calls.items():
        call()
        d.kernel_seconds()
        walls: list[float] = []
        kernels: dict[str, list[float]] = {}
        for _ in range(repeats):
            t = time.perf_counter()
            call()
            walls.append(time.perf_counter() - t)
            for kernel, seconds in d.kernel_seconds().items():
                kernels.setdefault(kernel, []).append(seconds)
        wall = statistics.median(walls)
        parts = ", ".join(f"{k} {statistics.median(v):.4f}" for k, v in kernels.items())
        print(f"{name:16s} wall {wall:.3f} s: {parts}")


def quality(d: Denoiser, b: DenoiseBuffers, reference: np.ndarray) -> None:
    def relmse(image: np.ndarray) -> float:
        return float(np.mean((image - reference) ** 2 / (reference**2 + 0.01)))

    print(f"\nrelMSE against the reference: input {relmse(b.color):.4f}")
    for name, call in contenders(d, b).items():
        if not name.startswith("OpenCV"):
            print(f"  {name:28s} {relmse(np.asarray(call(), np.float64)):.4f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spp", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--sweep", action="store_true")
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--reference-spp", type=int, default=0)
    args = parser.parse_args()

    b = render_buffers(args.width, args.height, args.spp)
    start = time.perf_counter()
    d = Denoiser()
    build = time.perf_counter() - start
    print(
        f"{args.width}x{args.height} Cornell box at {args.spp} spp; device {d.device.name} "
        f"({d.device.max_compute_units} compute units); 7x7 patches, 21x21 window"
    )
    print(
        f"Denoiser build {build:.2f} s (program "
        f"{'from the cache' if d.build.cached else 'compiled'} in {d.build.seconds:.2f} s, then "
        f"the warm-up run); tiles {d.tile}, vnlm {d.vnlm_tile}"
    )
    load = os.getloadavg()[0]
    results = time_interleaved(contenders(d, b), args.repeats)
    print(f"load average {load:.2f} before, {os.getloadavg()[0]:.2f} after; {args.repeats} repeats")
    print_table(results)

    # the same filter as scikit-image's fast mode: compare away from the borders (skimage
    # reflects the image at its border, pyrt clamps it to the edge)
    from skimage.restoration import denoise_nl_means

    ours = d.nl_means(b.color, strength=0.1, distance="absolute")  # skimage's distance
    theirs = denoise_nl_means(
        b.color, patch_size=7, patch_distance=10, h=0.1, fast_mode=True, channel_axis=-1
    )
    inner = (slice(16, -16), slice(16, -16))
    diff = np.abs(ours[inner] - theirs[inner])
    print(
        f"pyrt nl_means against skimage (interior): mean |diff| {diff.mean():.2e}, "
        f"99th percentile {np.percentile(diff, 99):.2e}, image mean {b.color.mean():.3f}"
    )
    if args.reference_spp:
        ref = render_buffers(args.width, args.height, args.reference_spp, seed=1000).color
        quality(d, b, ref)
    if args.profile:
        profile(b, max(3, args.repeats // 2))
    if args.sweep:
        sweep(b, max(3, args.repeats // 2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
