"""The host side of rendering: build the program, upload the scene, run sample passes.

Each pass is one short kernel launch that adds samples [begin, end) to every pixel's Welford
statistics (kernels/accumulate.cl). Random numbers are keyed by (pixel, sample, dimension,
seed), so the image is bit-identical for a seed whatever the split into passes or the thread
count. Pass sizes grow until a pass takes about PASS_SECONDS, which keeps progress updates,
the time budget and Ctrl-C responsive.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ParamSpec, TypeVar

import numpy as np
import pyopencl as cl

from . import layout
from .adaptive import ActivePixels, AdaptiveSettings, next_checkpoint
from .device import DeviceError, DeviceScene, choose_device, limit_threads
from .flatten import FlatScene, flatten
from .program import build_program, build_statistics
from .scene import Scene

if TYPE_CHECKING:  # imported where a render records its error
    from .error_tracking import ErrorLog

PASS_SECONDS = 0.25
# Without a time budget the first pass takes this many paths' worth of samples per pixel (at
# least one): a small image is not split into passes of one sample (see next_pass_samples).
FIRST_PASS_PATHS = 2**20
# Work-items per work-group of render_pass (one pixel each); None lets the driver choose.
LOCAL_SIZE: int | None = 64
# Layers a render can return (and write to EXR) besides the image. Each costs nothing unless
# asked for: half_a/half_b (the means of the even- and odd-indexed samples) compile
# HALF_BUFFERS, the feature variances AOV_VARIANCE (kernels/accumulate.cl).
AOVS = (
    "albedo",
    "normal",
    "variance",
    "samples",
    "half_a",
    "half_b",
    "albedo_variance",
    "normal_variance",
)
# The kernels index pixels and samples with 32-bit unsigned ints (kernels/accumulate.cl).
MAX_PIXELS = 2**32 - 1
MAX_SAMPLE_END = 2**32 - 1


def kernel_flags(flat: FlatScene, aovs: tuple[str, ...] = ()) -> set[str]:
    """The feature flags of a render's program: the scene's (FlatScene.flags), those of the
    feature buffers of ``aovs``, and PINHOLE_CAMERA for a camera without a lens (which leaves
    the lens code out of kernels/camera.cl; a program built without it takes any camera)."""
    flags = set(flat.flags)
    if any(a in aovs for a in ("albedo", "albedo_variance")):
        flags.add("AOV_ALBEDO")
    if any(a in aovs for a in ("normal", "normal_variance")):
        flags.add("AOV_NORMAL")
    if any(a.endswith("_variance") and a != "variance" for a in aovs):
        flags.add("AOV_VARIANCE")
    if any(a.startswith("half_") for a in aovs):
        flags.add("HALF_BUFFERS")
    if not float(flat.camera["lens_radius"][0]) > 0.0:  # camera_ray's test, NaN included
        flags.add("PINHOLE_CAMERA")
    return flags


class DeviceMemoryError(DeviceError):
    """The buffers of a render do not fit in the device's memory (or the host's)."""


# OpenCL status codes that mean the memory asked for is not there
_ALLOCATION_FAILURES = {
    cl.status_code.MEM_OBJECT_ALLOCATION_FAILURE,
    cl.status_code.OUT_OF_RESOURCES,
    cl.status_code.OUT_OF_HOST_MEMORY,
    cl.status_code.INVALID_BUFFER_SIZE,
}


def _gb(size: int) -> str:
    return f"{size / 1e9:.1f} GB"


def _host_memory_available() -> int | None:
    """MemAvailable from /proc/meminfo in bytes; None where there is no such file."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_image_fits(device: cl.Device, width: int, height: int, aovs: tuple[str, ...]) -> None:
    """Raise DeviceMemoryError (before anything is allocated) when the per-pixel buffers of a
    width x height render cannot fit: one buffer over the device's max_mem_alloc_size, all of
    them over its global_mem_size, or (estimated) more host memory than is available now.
    The scene's own buffers are not counted: they are small beside a too-large image."""
    pixels = width * height
    image = f"a {width}x{height} image"
    where = f"{device.name} ({device.platform.name})"
    stats_bytes = pixels * layout.PIXEL_STATS.itemsize
    aov_bytes = pixels * 3 * 4  # float3 sums of albedo and normal
    features = sum(a in aovs for a in ("albedo", "normal"))
    features *= 2 if any(a.endswith("_variance") for a in aovs) else 1
    half_bytes = pixels * 32 if any(a.startswith("half_") for a in aovs) else 0
    device_bytes = stats_bytes + aov_bytes * features + half_bytes
    if stats_bytes > device.max_mem_alloc_size:
        raise DeviceMemoryError(
            f"cannot allocate {_gb(device_bytes)} of device memory for {image} on {where}: its "
            f"{_gb(stats_bytes)} statistics buffer is over the device's limit of "
            f"{_gb(device.max_mem_alloc_size)} per buffer"
        )
    if device_bytes > device.global_mem_size:
        raise DeviceMemoryError(
            f"cannot allocate {_gb(device_bytes)} of device memory for {image} on {where}: "
            f"the device has {_gb(device.global_mem_size)}"
        )
    # The peak of reading back (Renderer._result): the statistics, their float64 working copies
    # (count, samples taken, mean and its low part, variance: 88 bytes a pixel), the float32 image,
    # variance and count (28), the AOV images and their float64 working copies.
    host_bytes = 2 * stats_bytes + pixels * (88 + 28) + aov_bytes * 3 * len(aovs)
    if device.type & cl.device_type.CPU:  # its "device memory" is host memory too
        host_bytes += device_bytes
    available = _host_memory_available()
    if available is not None and host_bytes > available:
        raise DeviceMemoryError(
            f"cannot allocate {_gb(host_bytes)} of host memory for {image} rendered on "
            f"{where}: {_gb(available)} is available"
        )
    if pixels > MAX_PIXELS:
        raise DeviceError(
            f"{image} has {pixels} pixels; the kernels index at most {MAX_PIXELS} (32 bits)"
        )


_P = ParamSpec("_P")
_R = TypeVar("_R")


def _memory_errors(method: Callable[_P, _R]) -> Callable[_P, _R]:
    """A Renderer method whose failed allocations (OpenCL's or numpy's) raise one
    DeviceMemoryError naming the image and the device, instead of a driver error."""

    @functools.wraps(method)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        try:
            return method(*args, **kwargs)
        except (MemoryError, cl.Error) as exc:
            if isinstance(exc, cl.Error) and exc.code not in _ALLOCATION_FAILURES:
                raise
            renderer = args[0]
            width, height = getattr(renderer, "width", "?"), getattr(renderer, "height", "?")
            image = f"a {width}x{height} image"
            if isinstance(exc, MemoryError):
                problem = f"out of host memory for {image}"
            else:
                device = getattr(renderer, "device", None)
                where = f" on {device.name}" if device is not None else ""
                problem = f"cannot allocate device memory for {image}{where}"
            detail = str(exc).splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise DeviceMemoryError(f"{problem}: {detail}") from None

    return wrapper


def next_pass_samples(last: int, last_seconds: float, remaining: int) -> int:
    """Samples per pixel of the next pass: about PASS_SECONDS' worth at the last pass's rate,
    at most 8 times the last pass (a first pass of one sample can time badly), and all that
    remains when less than half a pass would be left over. Few, long passes keep each work
    item on one pixel's samples, whose rays share the scene's memory: on the 1M-triangle render
    of benchmarks/bench_meshes.py, 16 spp ran 1.2x as fast in one pass as in passes of 1, 2, 4,
    8 and 1 (the doubling this replaced)."""
    want = int(PASS_SECONDS * last / last_seconds) if last_seconds > 0 else 8 * last
    batch = max(last, min(8 * last, want), 1)
    return remaining if remaining - batch < batch // 2 else batch


@dataclass
class PassRecord:
    """One sample pass: its sample range (per active pixel), the pixels it rendered, the work
    items it launched and its wall time."""

    begin: int
    end: int
    pixels: int
    work_items: int
    seconds: float


@dataclass
class RenderStats:
    samples_per_pixel: int = 0  # the most samples any pixel took (all of them, if uniform)
    seconds: float = 0.0  # sample passes (and adaptive decisions) only
    build_seconds: float = 0.0
    build_cached: bool = False
    flatten_seconds: float = 0.0  # loading and flattening (or reading the scene cache)
    scene_cached: bool = False  # the scene came from the scene cache (pyrt/scene_cache.py)
    texture_bytes: int = 0  # the scene's textures on the device (FlatScene.texture_memory)
    dropped_samples: int = 0
    interrupted: bool = False
    device: str = ""
    passes: int = 0
    samples: int = 0  # samples taken over all pixels (dropped ones included)
    pixels: int = 0
    pass_records: list[PassRecord] = field(default_factory=list)
    adaptive: AdaptiveSettings | None = None
    # adaptive renders: (sample count, pixels still active after its decision)
    checkpoints: list[tuple[int, int]] = field(default_factory=list)
    min_samples: int = 0
    max_samples: int = 0
    converged_fraction: float = 0.0  # pixels stopped by the estimator (not by max samples)
    # error against the reference (or estimated) after every pass (pyrt/error_tracking.py)
    errors: ErrorLog | None = None

    @property
    def mean_samples(self) -> float:
        return self.samples / self.pixels if self.pixels else 0.0

    @property
    def msamples_per_second(self) -> float:
        return self.samples / self.seconds / 1e6 if self.seconds > 0 else 0.0

    def as_dict(self) -> dict:
        """The statistics as plain JSON types (written beside adaptive renders' images)."""
        out = {
            "pixels": self.pixels,
            "samples": self.samples,
            "mean_samples_per_pixel": self.mean_samples,
            "min_samples_per_pixel": self.min_samples,
            "max_samples_per_pixel": self.max_samples,
            "seconds": self.seconds,
            "msamples_per_second": self.msamples_per_second,
            "dropped_samples": self.dropped_samples,
            "build_seconds": self.build_seconds,
            "flatten_seconds": self.flatten_seconds,
            "scene_cached": self.scene_cached,
            "interrupted": self.interrupted,
            "device": self.device,
            "passes": [
                {
                    "samples": [r.begin, r.end],
                    "pixels": r.pixels,
                    "work_items": r.work_items,
                    "seconds": r.seconds,
                }
                for r in self.pass_records
            ],
        }
        if self.adaptive is not None:
            a = self.adaptive
            out["adaptive"] = {
                "min_samples": a.min_samples,
                "max_samples": a.max_samples,
                "threshold": a.threshold,
                "estimator": a.estimator,
                "converged_fraction": self.converged_fraction,
                "checkpoints": [{"samples": c, "active": n} for c, n in self.checkpoints],
            }
        return out


@dataclass
class RenderResult:
    image: np.ndarray  # (H, W, 3) float32 mean radiance
    variance: np.ndarray  # (H, W, 3) sample variance of one sample (M2 / (n - 1))
    sample_count: np.ndarray  # (H, W) float32: each pixel's finite samples
    aovs: dict[str, np.ndarray] = field(default_factory=dict)
    stats: RenderStats = field(default_factory=RenderStats)

    @property
    def variance_of_mean(self) -> np.ndarray:
        return self.variance / np.maximum(self.sample_count, 1)[..., None]

    def aovs_for_denoising(self) -> dict[str, np.ndarray]:
        """The feature layers this result has, by pyrt.denoise.DenoiseBuffers' field names."""
        names = ("variance", "half_a", "half_b", "albedo", "normal")
        out = {name: self.aovs[name] for name in names if name in self.aovs}
        for name in ("albedo_variance", "normal_variance"):
            if name in self.aovs:
                out[name] = self.aovs[name]
        if "variance" not in out:
            out["variance"] = self.variance_of_mean
        return out


def pixel_moments(stats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mean, sample variance) per pixel, (N, 3) float64, from PIXEL_STATS records."""
    count = stats["count"].astype(np.float64)
    mean = stats["mean"].astype(np.float64) + stats["mean_lo"]
    variance = stats["m2"].astype(np.float64) / np.maximum(count - 1, 1)[:, None]
    return mean, variance


def half_means(halves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The means of the even- and of the odd-indexed samples, (N, 3) float64, from the
    HALF_BUFFERS records ((N, 8): even mean and count, odd mean and count)."""
    halves = halves.astype(np.float64).reshape(-1, 2, 4)
    return halves[:, 0, :3], halves[:, 1, :3]


class Renderer:
    """A scene on a device, ready to render passes. Reuse it to render again without rebuilding.

    ``threads`` limits the device's cores (see pyrt/device.py): on PoCL it must match the
    thread pool set by POCL_MAX_PTHREAD_COUNT before the process first used OpenCL (PoCL
    ignores device fission), else a DeviceError says so; other devices use fission.
    """

    @_memory_errors
    def __init__(
        self,
        scene: Scene,
        device: str | None = None,
        threads: int | None = None,
        aovs: tuple[str, ...] = (),
        flat: FlatScene | None = None,
    ) -> None:
        t0 = time.perf_counter()
        self.scene = scene
        self.flat = flat if flat is not None else flatten(scene)
        self.flatten_seconds = time.perf_counter() - t0
        self.scene_cached = False
        self.width = int(self.flat.camera["width"][0])
        self.height = int(self.flat.camera["height"][0])
        for a in aovs:
            if a not in AOVS:
                raise ValueError(f"unknown AOV '{a}' (choose from {', '.join(AOVS)})")
        self.aovs = tuple(aovs)
        self.device = limit_threads(choose_device(device), threads)
        check_image_fits(self.device, self.width, self.height, self.aovs)
        self.context = cl.Context([self.device])
        self.queue = cl.CommandQueue(self.context)
        mf = cl.mem_flags
        self._dummy = cl.Buffer(self.context, mf.READ_WRITE, 16)  # for unused pointer arguments
        self.scene_buffers = DeviceScene.upload(self.context, self.flat)
        self.camera_buffer = cl.Buffer(
            self.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=self.flat.camera
        )
        # A packet kernel's work item owns PACKET_LANES pixels (kernels/packet.cl); its work
        # groups cover as many pixels as the scalar kernel's (measured: 6.16 Msamples/s with 64
        # items a group, 6.43 with 8, on cornell_diffuse).
        self.lanes = self.flat.defines.get("PACKET_LANES", 1)
        self.local_size = max(1, LOCAL_SIZE // self.lanes) if LOCAL_SIZE else None
        self.build_seconds = 0.0
        self._statistics: cl.Program | None = None
        # the rows [view_begin, view_begin + view_height) that a render covers (all of them,
        # unless render() is given a band of rows: a tile of a distributed render)
        self.view_begin, self.view_height = 0, self.height
        self._build(self.aovs)

    @property
    def statistics_program(self) -> cl.Program:
        """The program of adaptive sampling's and error tracking's kernels
        (pyrt.program.build_statistics), built at its first use; its build time is added to
        build_seconds."""
        if self._statistics is None:
            build = build_statistics(self.context, self.device)
            self._statistics = build.program
            self.build_seconds += build.seconds
        return self._statistics

    def _build(self, aovs: tuple[str, ...]) -> None:
        """Build the program for the scene's flags and the feature buffers of ``aovs``."""
        flags = kernel_flags(self.flat, aovs)
        self.flags = flags
        self.features = tuple(aovs)
        build = build_program(self.context, self.device, flags, self.flat.defines)
        self.build = build
        self.program = build.program
        self.kernel = cl.Kernel(build.program, "render_pass")
        # PoCL compiles a kernel for its work-group size at the first launch; an empty pass
        # does that here, so it counts as build time and not as render time.
        t0 = time.perf_counter()
        self._launch(self._buffers(), 0, 0, 0, None)
        self.build_seconds += build.seconds + time.perf_counter() - t0

    def _require(self, aovs: tuple[str, ...]) -> None:
        """Rebuild (from the kernel cache, usually) when a render needs feature buffers this
        Renderer was not built with."""
        if set(aovs) - set(self.features):
            check_image_fits(self.device, self.width, self.height, tuple(set(aovs)))
            self._build(tuple(sorted(set(aovs) | set(self.features))))

    def _buffers(self) -> dict[str, cl.Buffer]:
        """Zeroed per-pixel statistics, and the feature sums this program accumulates."""
        n = self.pixel_count
        mf = cl.mem_flags

        def zeroed(array: np.ndarray) -> cl.Buffer:
            return cl.Buffer(self.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=array)

        bufs = {"stats": zeroed(np.zeros(n, dtype=layout.PIXEL_STATS))}
        if "HALF_BUFFERS" in self.flags:
            bufs["half"] = zeroed(np.zeros(8 * n, np.float32))
        for name in ("albedo", "normal"):
            if f"AOV_{name.upper()}" in self.flags:
                bufs[name] = zeroed(np.zeros(3 * n, np.float32))
                if "AOV_VARIANCE" in self.flags:
                    bufs[f"{name}_sq"] = zeroed(np.zeros(3 * n, np.float32))
        return bufs

    def work_items(self, pixels: int) -> int:
        """The global size of a pass over ``pixels`` pixels (whole work groups)."""
        items = -(-pixels // self.lanes)
        group = self.local_size or 1
        return -(-items // group) * group

    def _launch(
        self,
        bufs: dict[str, cl.Buffer],
        begin: int,
        end: int,
        seed: int,
        active: ActivePixels | None,
    ) -> int:
        """Add samples [begin, end) to every pixel, or to the active ones, and wait for the
        device; returns the work items launched."""
        listed = active is not None and active.use_list
        pixels = active.active_count if listed else self.pixel_count
        args = [
            *self.scene_buffers.args,
            self.camera_buffer,
            np.uint32(begin),
            np.uint32(end),
            np.uint32(seed),
            active.list if listed else self._dummy,
            np.uint32(pixels),
            np.uint32(listed),
            np.uint32(self.view_begin * self.width),
            bufs["stats"],
        ]
        if "HALF_BUFFERS" in self.flags:
            args.append(bufs["half"])
        for name in ("albedo", "normal"):
            if f"AOV_{name.upper()}" in self.flags:
                args += [bufs[name], bufs.get(f"{name}_sq", self._dummy)]
        self.kernel.set_args(*args)
        local = (self.local_size,) if self.local_size else None
        items = self.work_items(pixels)
        if items:
            cl.enqueue_nd_range_kernel(self.queue, self.kernel, (items,), local)
        self.queue.finish()
        return items

    @property
    def pixel_count(self) -> int:
        """The pixels a render covers (the image's, or a band's of rows)."""
        return self.width * self.view_height

    @_memory_errors
    def render(
        self,
        spp: int | None = None,
        seed: int = 0,
        time_budget: float | None = None,
        progress: Callable[[int, int, float], None] | None = None,
        first_sample: int = 0,
        pass_samples: int | None = None,
        adaptive: AdaptiveSettings | None = None,
        aovs: tuple[str, ...] | None = None,
        reference: np.ndarray | None = None,
        record_error: bool = False,
        reference_name: str | None = None,
        flip: bool = True,
        rows: tuple[int, int] | None = None,
    ) -> RenderResult:
        """Render samples [first_sample, first_sample + spp) of every pixel, or with
        ``adaptive`` (pyrt/adaptive.py) at least its min samples and at most its max samples
        per pixel, as its estimator decides.

        With ``time_budget`` (seconds) rendering stops after the pass that reaches it, even
        before ``spp``; with no ``spp`` the budget alone decides. Ctrl-C stops after the
        current pass and returns what was rendered (``stats.interrupted``). ``pass_samples``
        fixes the samples per pass (default: grow until a pass takes about PASS_SECONDS); the
        image does not depend on it. ``aovs`` (default: the Renderer's) are the layers
        returned in ``result.aovs``; asking for feature buffers the Renderer was not built
        with rebuilds its program once.

        With a ``reference`` image ((H, W, 3), checked first) or ``record_error``, every pass
        ends with an error record (pyrt/error_tracking.py) in ``result.stats.errors``; their
        cost is left out of ``stats.seconds`` and of the time budget. ``flip=False`` leaves
        FLIP out of them (it is also left out where flip-evaluator is not installed).

        ``rows`` = (begin, end) renders only those rows of the image (a tile of a distributed
        render, pyrt/distributed.py): the result is (end - begin, W), and its pixels are the
        whole render's bit for bit, but for an adaptive render, whose decisions then look at
        the band alone (its mean score; neighbourhoods end at its edges).
        """
        self._set_view(rows)
        if adaptive is None and spp is None:
            adaptive = self.scene.adaptive  # the scene's sampler decides
        aovs = self.aovs if aovs is None else tuple(aovs)
        for a in aovs:
            if a not in AOVS:
                raise ValueError(f"unknown AOV '{a}' (choose from {', '.join(AOVS)})")
        needed = aovs + (
            ("half_a",) if adaptive is not None and adaptive.needs_half_buffers else ()
        )
        self._require(needed)
        if adaptive is not None:
            if spp is not None:
                raise ValueError("an adaptive render takes its samples from max_samples, not spp")
            target = adaptive.max_samples
        elif spp is not None:
            target = spp
        else:
            target = self.scene.samples if time_budget is None else 2**31 - 1
        if first_sample < 0 or first_sample + target > MAX_SAMPLE_END:
            raise ValueError(
                f"samples [{first_sample}, {first_sample + target}) are outside the kernels' "
                f"32-bit sample index range [0, {MAX_SAMPLE_END})"
            )
        n = self.pixel_count
        bufs = self._buffers()
        units = self.device.max_compute_units
        run = RenderStats(
            build_seconds=self.build_seconds,
            build_cached=self.build.cached,
            flatten_seconds=self.flatten_seconds,
            scene_cached=self.scene_cached,
            device=f"{self.device.platform.name}: {self.device.name} ({units} CUs)",
            pixels=n,
            adaptive=adaptive,
        )
        if reference is not None or record_error or adaptive is not None:
            before = self.build_seconds
            statistics = self.statistics_program  # built here, before the time it may take counts
            run.build_seconds += self.build_seconds - before
        tracker = None
        if reference is not None or record_error:
            from .error_tracking import ErrorTracker

            tracker = ErrorTracker(
                self.queue, statistics, self.width, self.view_height, reference,
                reference_name, flip,
            )  # fmt: skip
            run.errors = tracker.log
            run.build_seconds += tracker.setup_seconds
        self.last_error = None
        active = None
        checkpoint = target
        if adaptive is not None:
            active = ActivePixels(self.queue, statistics, self.width, self.view_height, adaptive)
            checkpoint = next_checkpoint(0, adaptive)
        done = 0  # samples of each pixel still rendering
        self.samples_taken = 0  # over all pixels, for progress reports
        self.active_pixels = n
        batch = pass_samples or (1 if time_budget is not None else max(1, FIRST_PASS_PATHS // n))
        start = time.perf_counter()
        try:
            while done < target:
                pixels = active.active_count if active is not None else n
                if pixels == 0:
                    break
                count = min(batch, checkpoint - done)
                begin = first_sample + done
                t_pass = time.perf_counter()
                items = self._launch(bufs, begin, begin + count, seed, active)
                done += count
                self.samples_taken += pixels * count
                if active is not None and done == checkpoint:
                    run.checkpoints.append((done, active.decide(bufs["stats"], self._half(bufs))))
                    checkpoint = next_checkpoint(done, adaptive)
                elapsed_pass = time.perf_counter() - t_pass
                run.pass_records.append(
                    PassRecord(begin, begin + count, pixels, items, elapsed_pass)
                )
                run.passes += 1
                self.active_pixels = active.active_count if active is not None else n
                overhead = tracker.log.overhead_seconds if tracker is not None else 0.0
                elapsed = time.perf_counter() - start - overhead
                if tracker is not None:
                    self.last_error = tracker.record(bufs["stats"], elapsed, self.samples_taken / n)
                if progress is not None:
                    progress(done, target, elapsed)
                if time_budget is not None and elapsed >= time_budget:
                    break
                # the next pass's size at this pass's rate per pixel sample
                now = active.active_count if active is not None else n
                scaled = elapsed_pass * now / pixels
                if pass_samples is None:
                    batch = next_pass_samples(count, scaled, target - done)
                if time_budget is not None and scaled > 0:
                    per_sample = scaled / count
                    remaining = max(time_budget - elapsed, 0.0)
                    batch = max(1, min(batch, int(remaining / per_sample) + 1))
        except KeyboardInterrupt:
            self.queue.finish()
            run.interrupted = True
        run.seconds = time.perf_counter() - start
        if tracker is not None:
            run.seconds -= tracker.log.overhead_seconds
        result = self._result(bufs, run, aovs, active)
        if tracker is not None:
            try:
                tracker.finish(result.image)
            except KeyboardInterrupt:  # the image is kept; its final FLIP is not
                run.interrupted = True
        return result

    def _set_view(self, rows: tuple[int, int] | None) -> None:
        begin, end = (0, self.height) if rows is None else (int(rows[0]), int(rows[1]))
        if not 0 <= begin < end <= self.height:
            raise ValueError(f"rows {rows} are not a band of the image's {self.height} rows")
        if rows is not None:
            check_image_fits(self.device, self.width, end - begin, self.aovs)
        self.view_begin, self.view_height = begin, end - begin

    def _half(self, bufs: dict[str, cl.Buffer]) -> cl.Buffer:
        return bufs.get("half", self._dummy)

    def _result(
        self,
        bufs: dict[str, cl.Buffer],
        run: RenderStats,
        aovs: tuple[str, ...],
        active: ActivePixels | None,
    ) -> RenderResult:
        """Read the per-pixel statistics back: every division by a pixel's own count (an
        adaptive render's, or one that Ctrl-C cut short, differ between pixels)."""
        n = self.pixel_count
        h, w = self.view_height, self.width
        stats = np.zeros(n, dtype=layout.PIXEL_STATS)
        cl.enqueue_copy(self.queue, stats, bufs["stats"])
        count = stats["count"].astype(np.float64)
        taken = count + stats["dropped"]  # the samples whose features were summed
        run.samples = int(taken.sum())
        run.samples_per_pixel = int(taken.max()) if n else 0
        run.min_samples = int(taken.min()) if n else 0
        run.max_samples = run.samples_per_pixel
        run.dropped_samples = int(stats["dropped"].sum())
        if active is not None:
            stopped = ~active.active_mask().reshape(-1)
            run.converged_fraction = float(np.mean(stopped & (taken < active.settings.max_samples)))
        mean, variance = pixel_moments(stats)
        count_px = count.reshape(h, w).astype(np.float32)
        result = RenderResult(
            mean.reshape(h, w, 3).astype(np.float32),
            variance.reshape(h, w, 3).astype(np.float32),
            count_px,
            stats=run,
        )
        per_pixel = np.maximum(taken, 1)[:, None]
        for name in ("albedo", "normal"):
            if name not in bufs:
                continue
            sums = np.empty(3 * n, np.float32)
            cl.enqueue_copy(self.queue, sums, bufs[name])
            feature = sums.reshape(n, 3).astype(np.float64) / per_pixel
            if name in aovs:
                result.aovs[name] = feature.reshape(h, w, 3).astype(np.float32)
            if f"{name}_variance" in aovs:
                squares = np.empty(3 * n, np.float32)
                cl.enqueue_copy(self.queue, squares, bufs[f"{name}_sq"])
                second = squares.reshape(n, 3).astype(np.float64) / per_pixel
                # variance of the feature's mean over the pixel's samples
                spread = np.maximum(second - feature**2, 0.0) * (
                    per_pixel / np.maximum(per_pixel - 1, 1)
                )
                result.aovs[f"{name}_variance"] = (
                    (spread / per_pixel).reshape(h, w, 3).astype(np.float32)
                )
        if any(a.startswith("half_") for a in aovs):
            half = np.empty(8 * n, np.float32)
            cl.enqueue_copy(self.queue, half, bufs["half"])
            even, odd = half_means(half)
            for name, value in (("half_a", even), ("half_b", odd)):
                if name in aovs:
                    result.aovs[name] = value.reshape(h, w, 3).astype(np.float32)
        if "variance" in aovs:
            result.aovs["variance"] = result.variance_of_mean
        if "samples" in aovs:
            result.aovs["samples"] = count_px
        return result


def render(
    scene: Scene,
    spp: int | None = None,
    seed: int = 0,
    device: str | None = None,
    threads: int | None = None,
    aovs: tuple[str, ...] = (),
    time_budget: float | None = None,
    adaptive: AdaptiveSettings | None = None,
) -> RenderResult:
    """Render a loaded scene and return its image and statistics as numpy arrays. With
    ``adaptive`` the samples per pixel follow its estimator (``result.sample_count``)."""
    return Renderer(scene, device=device, threads=threads, aovs=aovs).render(
        spp=spp, seed=seed, time_budget=time_budget, adaptive=adaptive
    )
