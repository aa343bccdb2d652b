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
from typing import ParamSpec, TypeVar

import numpy as np
import pyopencl as cl

from . import layout
from .device import DeviceError, DeviceScene, choose_device, limit_threads
from .flatten import FlatScene, flatten
from .program import build_program
from .scene import Scene

PASS_SECONDS = 0.25
# Without a time budget the first pass takes this many paths' worth of samples per pixel (at
# least one): a small image is not split into passes of one sample (see next_pass_samples).
FIRST_PASS_PATHS = 2**20
# Work-items per work-group of render_pass (one pixel each); None lets the driver choose.
LOCAL_SIZE: int | None = 64
AOVS = ("albedo", "normal", "variance", "samples")
# The kernels index pixels and samples with 32-bit unsigned ints (kernels/accumulate.cl).
MAX_PIXELS = 2**32 - 1
MAX_SAMPLE_END = 2**32 - 1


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
    device_bytes = stats_bytes + aov_bytes * sum(a in aovs for a in ("albedo", "normal"))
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
    # The peak of reading back (measured 101 bytes a pixel on PoCL with no AOVs): the statistics,
    # three float3 images (mean, variance and its temporary), a float count, the AOV images.
    host_bytes = stats_bytes + 3 * aov_bytes + pixels * 4 + aov_bytes * len(aovs)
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
class RenderStats:
    samples_per_pixel: int = 0
    seconds: float = 0.0  # sample passes only
    build_seconds: float = 0.0
    build_cached: bool = False
    flatten_seconds: float = 0.0
    dropped_samples: int = 0
    interrupted: bool = False
    device: str = ""
    passes: int = 0

    @property
    def samples(self) -> int:
        return self._pixels * self.samples_per_pixel

    _pixels: int = 0

    @property
    def msamples_per_second(self) -> float:
        return self.samples / self.seconds / 1e6 if self.seconds > 0 else 0.0


@dataclass
class RenderResult:
    image: np.ndarray  # (H, W, 3) float32 mean radiance
    variance: np.ndarray  # (H, W, 3) sample variance of one sample (M2 / (n - 1))
    sample_count: np.ndarray  # (H, W) float32
    aovs: dict[str, np.ndarray] = field(default_factory=dict)
    stats: RenderStats = field(default_factory=RenderStats)

    @property
    def variance_of_mean(self) -> np.ndarray:
        return self.variance / np.maximum(self.sample_count, 1)[..., None]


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
        flags = set(self.flat.flags)
        if "albedo" in self.aovs:
            flags.add("AOV_ALBEDO")
        if "normal" in self.aovs:
            flags.add("AOV_NORMAL")
        self.flags = flags
        build = build_program(self.context, self.device, flags, self.flat.defines)
        self.build = build
        self.kernel = cl.Kernel(build.program, "render_pass")
        self.scene_buffers = DeviceScene.upload(self.context, self.flat)
        mf = cl.mem_flags
        self.camera_buffer = cl.Buffer(
            self.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=self.flat.camera
        )
        # A packet kernel's work item owns PACKET_LANES pixels (kernels/packet.cl); its work
        # groups cover as many pixels as the scalar kernel's (measured: 6.16 Msamples/s with 64
        # items a group, 6.43 with 8, on cornell_diffuse).
        lanes = self.flat.defines.get("PACKET_LANES", 1)
        items = -(-self.pixel_count // lanes)
        self.local_size = max(1, LOCAL_SIZE // lanes) if LOCAL_SIZE else None
        group = self.local_size or 1
        self.global_size = -(-items // group) * group
        # PoCL compiles a kernel for its work-group size at the first launch; an empty pass
        # does that here, so it counts as build time and not as render time.
        t0 = time.perf_counter()
        scratch = self._buffers()
        self._launch(scratch, 0, 0, 0)
        self.build_seconds = build.seconds + time.perf_counter() - t0

    def _buffers(self) -> dict[str, cl.Buffer]:
        """Zeroed per-pixel statistics, and the AOV sums asked for."""
        n = self.pixel_count
        mf = cl.mem_flags
        stats = np.zeros(n, dtype=layout.PIXEL_STATS)
        bufs = {"stats": cl.Buffer(self.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=stats)}
        for name in ("albedo", "normal"):
            if name in self.aovs:
                zeros = np.zeros(3 * n, np.float32)
                bufs[name] = cl.Buffer(
                    self.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=zeros
                )
        return bufs

    def _launch(self, bufs: dict[str, cl.Buffer], begin: int, end: int, seed: int) -> None:
        """Add samples [begin, end) to every pixel and wait for the device."""
        args = [
            *self.scene_buffers.args,
            self.camera_buffer,
            np.uint32(begin),
            np.uint32(end),
            np.uint32(seed),
            bufs["stats"],
        ]
        args += [bufs[a] for a in ("albedo", "normal") if a in bufs]
        self.kernel.set_args(*args)
        local = (self.local_size,) if self.local_size else None
        cl.enqueue_nd_range_kernel(self.queue, self.kernel, (self.global_size,), local)
        self.queue.finish()

    @property
    def pixel_count(self) -> int:
        return self.width * self.height

    @_memory_errors
    def render(
        self,
        spp: int | None = None,
        seed: int = 0,
        time_budget: float | None = None,
        progress: Callable[[int, int, float], None] | None = None,
        first_sample: int = 0,
        pass_samples: int | None = None,
    ) -> RenderResult:
        """Render samples [first_sample, first_sample + spp) of every pixel.

        With ``time_budget`` (seconds) rendering stops after the pass that reaches it, even
        before ``spp``; with no ``spp`` the budget alone decides. Ctrl-C stops after the
        current pass and returns what was rendered (``stats.interrupted``). ``pass_samples``
        fixes the samples per pass (default: grow until a pass takes about PASS_SECONDS); the
        image does not depend on it.
        """
        target = (
            spp if spp is not None else (self.scene.samples if time_budget is None else 2**31 - 1)
        )
        if first_sample < 0 or first_sample + target > MAX_SAMPLE_END:
            raise ValueError(
                f"samples [{first_sample}, {first_sample + target}) are outside the kernels' "
                f"32-bit sample index range [0, {MAX_SAMPLE_END})"
            )
        n = self.pixel_count
        bufs = self._buffers()
        stats = np.zeros(n, dtype=layout.PIXEL_STATS)
        units = self.device.max_compute_units
        run = RenderStats(
            build_seconds=self.build_seconds,
            build_cached=self.build.cached,
            flatten_seconds=self.flatten_seconds,
            device=f"{self.device.platform.name}: {self.device.name} ({units} CUs)",
        )
        run._pixels = n
        done = 0
        batch = pass_samples or (1 if time_budget is not None else max(1, FIRST_PASS_PATHS // n))
        start = time.perf_counter()
        try:
            while done < target:
                count = min(batch, target - done)
                begin = first_sample + done
                t_pass = time.perf_counter()
                self._launch(bufs, begin, begin + count, seed)
                elapsed_pass = time.perf_counter() - t_pass
                done += count
                run.passes += 1
                elapsed = time.perf_counter() - start
                if progress is not None:
                    progress(done, target, elapsed)
                if time_budget is not None and elapsed >= time_budget:
                    break
                if pass_samples is None:
                    batch = next_pass_samples(count, elapsed_pass, target - done)
                if time_budget is not None and elapsed_pass > 0:
                    per_sample = elapsed_pass / count
                    remaining = max(time_budget - elapsed, 0.0)
                    batch = max(1, min(batch, int(remaining / per_sample) + 1))
        except KeyboardInterrupt:
            self.queue.finish()
            run.interrupted = True
        run.seconds = time.perf_counter() - start
        run.samples_per_pixel = done
        cl.enqueue_copy(self.queue, stats, bufs["stats"])
        if run.interrupted:  # the pass Ctrl-C cut short still ran to its end on the device
            done = int((stats["count"] + stats["dropped"]).max())
            run.samples_per_pixel = done
        h, w = self.height, self.width
        count_px = stats["count"].reshape(h, w)
        mean = stats["mean"].reshape(h, w, 3)
        variance = stats["m2"].reshape(h, w, 3) / np.maximum(count_px - 1, 1)[..., None]
        run.dropped_samples = int(stats["dropped"].sum())
        result = RenderResult(
            mean.astype(np.float32), variance.astype(np.float32), count_px, stats=run
        )
        for name in ("albedo", "normal"):
            if name not in bufs:
                continue
            b = bufs[name]
            host = np.empty(3 * n, np.float32)
            cl.enqueue_copy(self.queue, host, b)
            result.aovs[name] = host.reshape(h, w, 3) / max(done, 1)
        if "variance" in self.aovs:
            result.aovs["variance"] = result.variance_of_mean
        if "samples" in self.aovs:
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
) -> RenderResult:
    """Render a loaded scene and return its image and statistics as numpy arrays."""
    return Renderer(scene, device=device, threads=threads, aovs=aovs).render(
        spp=spp, seed=seed, time_budget=time_budget
    )
