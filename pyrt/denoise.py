"""NL-means denoisers on the OpenCL device (kernels/denoise.cl).

Three filters of a rendered image, each a weighted mean over a search window of
``(2 search_radius + 1)^2`` pixels, with weights from a distance between pixel p and its
neighbour q = p + o:

``nlm``: NL-means (Buades, Coll and Morel 2005, "A non-local algorithm for image denoising").
    ``D(p, q)`` = mean over the ``(2 patch_radius + 1)^2`` patch pixels n and over RGB of
    ``d(u(p + n), u(q + n))``; ``w = exp(-max(0, D - 2 sigma^2) / strength^2)``. The colour
    distance ``d`` is relative by default, ``d(a, b) = (a - b)^2 / (0.01 + a^2 + b^2)`` (the
    epsilon of relMSE), so the strength is a relative difference and a dark wall's noise is
    measured against its own brightness; ``distance="absolute"`` gives ``(a - b)^2`` in
    radiance units, the classic filter, whose strength a bright region sets: on the HDR
    Cornell box it averaged bright neighbours into dark walls and raised relMSE (numbers in
    benchmarks/README.md, "Denoisers: relative colour distance").

``jnlm``: joint NL-means with normal and albedo features (seed distance).
    ``distance = color_weight * D(p, q) + normal_weight * (1 - cos(n_p, n_q))
    + albedo_weight * |A_p - A_q|^2 / 3``; the colour term over the patch, the feature terms
    per pixel; ``w = exp(-max(0, distance) / strength^2)``. The cosine is that of the
    normalized mean normals; a pixel whose mean normal is (near) zero saw no surface: two such
    pixels have cosine 1, one against a surface cosine 0.

``vnlm``: variance-aware joint NL-means on two half buffers (Rousselle, Knaus and Zwicker 2012,
    "Adaptive rendering with non-local means filtering"; features after Rousselle, Manzi and
    Zwicker 2013, "Robust denoising using feature and color information"). Per pixel and
    channel ``d2 = ((u_p - u_q)^2 - alpha (V_p + min(V_p, V_q))) / (eps + k^2 (V_p + V_q))``,
    averaged over RGB, clamped to 1e4 (which also turns inf - inf into a distance) and averaged
    over the patch. V is the variance of a half buffer's mean, taken as 2 x ``variance`` (the
    variance of the mean of all samples; exact when the halves hold the same number of
    samples) for both halves. Half A is filtered with the weights of half B's distances and
    half B with those of half A (the noise of a half is independent of the weights it is
    filtered with); the output is the mean of the two filtered halves. Per pixel feature
    distances for albedo and normal, ``Phi2 = mean over RGB of ((f_p - f_q)^2 - (Vf_p +
    min(Vf_p, Vf_q))) / (feature_k^2 max(tau, Vf_p, |grad f_p|^2))`` clamped to 1e4, with Vf
    the variance of the feature's mean (0 where not given) and ``|grad f_p|^2`` the sum over x
    and y of the smaller squared one-sided difference (a clean step has none, a ramp its slope
    squared; kernels/denoise.cl dn_feature_scale); ``w = min(exp(-max(0, d2)), exp(-max(0,
    Phi2_albedo, Phi2_normal)))``. Unlike RMZ 2013 the features are used as given (not
    prefiltered), and the normal feature is the mean normal itself.

Parameters (all three take ``search_radius`` and ``patch_radius``):

============== ======= ========================================================================
search_radius  10      window radius r: (2r + 1)^2 neighbours (21 x 21), 0 <= r <= 64
patch_radius   3       patch radius f: (2f + 1)^2 pixels (7 x 7), 0 <= f <= 8
strength       0.18    nlm: h of exp(-distance / h^2), a relative difference (0.1 in radiance
                       units with distance="absolute"), > 0
strength       0.2     jnlm: the same h (0.2 with distance="absolute"); the features keep edges
                       that a larger h would blur
distance       relative nlm, jnlm: the colour distance, "relative" or "absolute" (above)
sigma          0       nlm: noise standard deviation subtracted from D as 2 sigma^2 (>= 0)
color_weight   1       jnlm: weight of the colour patch distance (>= 0)
normal_weight  1       jnlm: weight of 1 - cos between the normals (>= 0)
albedo_weight  1       jnlm: weight of the mean squared albedo difference (>= 0)
k              0.45    vnlm: colour bandwidth k_c, > 0
feature_k      0.6     vnlm: feature bandwidth k_f, > 0
alpha          1       vnlm: variance cancellation (1 cancels the expected noise), >= 0
tau            1e-3    vnlm: floor of the feature normalization, > 0
eps            1e-10   vnlm: keeps a zero-variance pixel's denominator positive, > 0
============== ======= ========================================================================

k = 0.45 is RKZ 2012's colour bandwidth (RMZ 2013 uses 2 in its candidate filters and 0.45
in its colour-only second pass). The feature constants were checked against RMZ 2013's feature
distance as restated in public notes on the paper, and against an independent implementation
of it (ETH's "advanced-denoising-mcrenderings", flt.cpp / implementations/basic.cpp): k_f =
0.6 and tau = 1e-3 in its joint candidate filters (1e-4 in the feature-only one), epsilon =
1e-10, and the gradient term as above (it was a central difference here, now the smaller
one-sided difference: tests/test_denoise.py's reference has it); alpha = 1 cancels the
expected noise. The relative strengths of nlm
(0.18) and jnlm (0.2) are the best of 0.1 .. 0.8 on the Cornell box at 160x120 and 320x240 and
the three metals at 160x120, 8 and 32 spp (benchmarks/README.md); vnlm's distances are
normalized by the variance instead.

Borders are clamp-to-edge: the image is extended by its nearest edge pixel, for the search
window and for the patches around it (p + n and q + n read u at the clamped position). The
centre pixel's weight is exactly 1 in every filter (its distance to itself is at most 0), so a
pixel's weight sum is at least 1 and is never divided by zero; zero variances meet ``eps`` and
``tau``. Weights below exp(-64) are 0 (far below float resolution next to the centre's 1).

Patch distances are computed as the issue asks: for each offset o, the image of per-pixel
distances between p and p + o is summed over the patch by a box filter in x and then in y
(separable), one work-item per tile of pixels, the whole window in one launch on a CPU. nlm's
and jnlm's weights are symmetric in p and q, so their kernel takes the offsets in pairs (o, -o)
and computes each pair's weights once, over the union of the tile and the tile shifted by -o,
two neighbouring offsets of a window row per pass; vnlm's distances are not symmetric (Var_p
and the feature normalization are the centre's), and it takes two consecutive offsets of the
window per pass, sharing the centre's loads, with each accumulator update adding the first
offset's contribution and then the second's (the same image bit for bit as one offset per
pass). Measured speeds and the tuning: benchmarks/README.md, "Denoisers".
"""

from __future__ import annotations

import inspect
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pyopencl as cl
import pyopencl.cltypes as cltypes

from .device import choose_device

if TYPE_CHECKING:
    from .render import RenderResult
from .program import BuildResult, build_cached, denoise_source, for_device

METHODS = ("nlm", "jnlm", "vnlm")

MAX_PATCH_RADIUS = 8  # kernels/denoise.cl DENOISE_MAX_PATCH_RADIUS
MAX_SEARCH_RADIUS = 64  # kernels/denoise.cl DENOISE_MAX_EXTRA = ceil(64 / 8)
_HALO = 8  # kernels/denoise.cl DENOISE_HALO
# accumulator planes start 4 KiB-aligned plus a 64-byte line per plane (_Grid.acc_plane)
ACC_PLANE_ALIGN, ACC_PLANE_SKEW = 1024, 16
_VNLM_PLANES = 27  # the planes of dn_vnlm: half A, B, variance, albedo (3 x 3), normal (3 x 3)

# Pixels per work-item for nlm/jnlm (``tile``) and vnlm (``vnlm_tile``), and offsets per launch,
# measured on PoCL (2-core AMD EPYC, AVX2): benchmarks/README.md, "Denoisers". A GPU gets small
# tiles (many work-items, small private arrays) and launches short enough for a watchdog. The
# tiles are launch arguments: the program, built once per device, takes any tile up to the
# device's widest (its private arrays are sized for that one).
CPU_TILE, CPU_VNLM_TILE, CPU_MAX_TILE_W = (128, 32), (128, 16), 128
GPU_TILE, GPU_VNLM_TILE, GPU_MAX_TILE_W = (16, 8), (16, 8), 16
CPU_OFFSETS_PER_LAUNCH = 1 << 30  # the whole window in one launch
GPU_OFFSETS_PER_LAUNCH = 32

_REQUIRED = {
    "nlm": ("color",),
    "jnlm": ("color", "albedo", "normal"),
    "vnlm": ("half_a", "half_b", "variance", "albedo", "normal"),
}


@dataclass
class DenoiseBuffers:
    """What a render gives a denoiser; every array is (H, W, 3) and float (float32 is used)."""

    color: np.ndarray  # mean radiance
    variance: np.ndarray | None = None  # variance of the MEAN per pixel and channel
    half_a: np.ndarray | None = None  # mean of the even-indexed samples
    half_b: np.ndarray | None = None  # mean of the odd-indexed samples
    albedo: np.ndarray | None = None  # mean albedo feature
    normal: np.ndarray | None = None  # mean normal feature (not unit length after averaging)
    albedo_variance: np.ndarray | None = None  # variance of the mean of the albedo
    normal_variance: np.ndarray | None = None  # variance of the mean of the normal


def required_buffers(method: str) -> tuple[str, ...]:
    """The DenoiseBuffers fields that ``method`` reads (vnlm also reads albedo_variance and
    normal_variance where they are given, and takes 0 where not)."""
    return _REQUIRED[_method(method)]


def _method(method: str) -> str:
    if method not in _REQUIRED:
        raise ValueError(f"unknown denoiser {method!r} (expected one of {', '.join(METHODS)})")
    return method


# ---------------------------------------------------------------------------------------------
# Input checks: every message is one line and names the method and the buffer or parameter.


def _image(
    method: str, name: str, value: object, shape: tuple[int, ...] | None = None
) -> np.ndarray:
    if value is None:
        raise ValueError(f"{method}: missing buffer '{name}'")
    try:
        array = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError):
        raise ValueError(f"{method}: buffer '{name}' is not a numeric array") from None
    if array.ndim != 3 or array.shape[2] != 3 or array.shape[0] < 1 or array.shape[1] < 1:
        raise ValueError(f"{method}: buffer '{name}' must be (H, W, 3), got {array.shape}")
    if shape is not None and array.shape != shape:
        raise ValueError(f"{method}: buffer '{name}' is {array.shape}, the others {shape}")
    finite = np.isfinite(array)
    if not finite.all():
        bad = array.size - int(np.count_nonzero(finite))
        raise ValueError(f"{method}: buffer '{name}' has {bad} non-finite values (NaN or Inf)")
    return np.ascontiguousarray(array)


def _radius(method: str, name: str, value: object, largest: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{method}: {name} must be an integer, got {value!r}")
    if not 0 <= value <= largest:
        raise ValueError(f"{method}: {name} must be between 0 and {largest}, got {value}")
    return int(value)


def _number(method: str, name: str, value: object, positive: bool) -> float:
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{method}: {name} must be a number, got {value!r}") from None
    if not math.isfinite(number) or number < 0 or (positive and number == 0):
        need = "> 0" if positive else ">= 0"
        raise ValueError(f"{method}: {name} must be finite and {need}, got {value!r}")
    return number


def _radii(method: str, search_radius: object, patch_radius: object) -> tuple[int, int]:
    r = _radius(method, "search_radius", search_radius, MAX_SEARCH_RADIUS)
    return r, _radius(method, "patch_radius", patch_radius, MAX_PATCH_RADIUS)


DISTANCES = ("relative", "absolute")
# default strengths of nlm and jnlm by colour distance (benchmarks/README.md, "Denoisers")
NLM_STRENGTH = {"relative": 0.18, "absolute": 0.1}
JNLM_STRENGTH = {"relative": 0.2, "absolute": 0.2}


def _distance(method: str, distance: object) -> bool:
    """Whether the colour distance is relative; a one-line ValueError for another name."""
    if distance not in DISTANCES:
        raise ValueError(
            f"{method}: distance must be one of {', '.join(DISTANCES)}, got {distance!r}"
        )
    return distance == "relative"


def _norm(f: int) -> np.float32:
    """1 / (the number of values a patch distance averages): (2f + 1)^2 pixels x 3 channels."""
    return np.float32(1.0 / (3 * (2 * f + 1) ** 2))


@dataclass
class _Grid:
    """An image's padded planes and its accumulators on the tile grid (kernels/denoise.cl
    DnGeometry)."""

    height: int
    width: int
    tiles: tuple[int, int]  # (x, y)
    pw: int
    ph: int
    pad_x: int
    pad_y: int
    acc_w: int
    acc_h: int

    @property
    def plane(self) -> int:
        return self.pw * self.ph

    @property
    def acc_plane(self) -> int:
        """Floats per accumulator plane: the plane rounded up to 4 KiB, plus one 64-byte line.
        Unpadded, 640 x 480 planes are 300 x 4 KiB apart, so a pixel's 8 accumulators (vnlm's two
        halves) fall in one L1 set and every load 4K-aliases the store to the plane before it
        (measured: vnlm 1.3x slower; benchmarks/README.md, "vnlm's time")."""
        return -(-self.acc_w * self.acc_h // ACC_PLANE_ALIGN) * ACC_PLANE_ALIGN + ACC_PLANE_SKEW

    def geometry(self) -> np.ndarray:
        return cltypes.make_int4(self.pw, self.plane, self.pad_x, self.pad_y)

    def accumulators(self) -> np.ndarray:
        return cltypes.make_int2(self.acc_w, self.acc_plane)

    def args(self, tile: tuple[int, int], r: int = 0) -> tuple[np.ndarray, ...]:
        """geometry, accumulators and tile of a filter kernel (the tile with nlm/jnlm's r + 1
        rows of weight history)."""
        return self.geometry(), self.accumulators(), cltypes.make_int4(*tile, r + 1, 0)


def _tile(value: tuple[int, int], name: str, widest: int) -> tuple[int, int]:
    if len(value) != 2 or not 8 <= value[0] <= widest or value[0] % 8 or value[1] < 1:
        raise ValueError(f"denoiser {name} must be (8 k, n) pixels, 8 k <= {widest}, got {value}")
    return (int(value[0]), int(value[1]))


class Denoiser:
    """The filters' program on one device, built once (and cached on disk like the render
    program); reuse it for many images. ``device`` as in pyrt.device.choose_device. The keywords
    are tuning knobs with measured defaults: pixels per work-item of nlm/jnlm (``tile``, width a
    multiple of 8, at most CPU_MAX_TILE_W or GPU_MAX_TILE_W) and of vnlm (``vnlm_tile``),
    offsets per kernel launch and the work-group size; none of them changes the program. The
    build includes a run of every filter on a tiny image, so that PoCL compiles its work-group
    functions here and not in the first call (``build_seconds``: all of it)."""

    def __init__(
        self,
        device: str | None = None,
        *,
        tile: tuple[int, int] | None = None,
        vnlm_tile: tuple[int, int] | None = None,
        offsets_per_launch: int | None = None,
        local_size: tuple[int, int] | None = (1, 1),
        profile: bool = False,
    ) -> None:
        start = time.perf_counter()
        self.device = choose_device(device)
        self.context = cl.Context([self.device])
        properties = cl.command_queue_properties.PROFILING_ENABLE if profile else 0
        self.queue = cl.CommandQueue(self.context, properties=properties)
        # with ``profile``: (kernel name, event) of every launch, for kernel_seconds()
        self.events: list[tuple[str, cl.Event]] | None = [] if profile else None
        cpu = bool(self.device.type & cl.device_type.CPU)
        widest = CPU_MAX_TILE_W if cpu else GPU_MAX_TILE_W
        self.tile = _tile(tile or (CPU_TILE if cpu else GPU_TILE), "tile", widest)
        vnlm_default = CPU_VNLM_TILE if cpu else GPU_VNLM_TILE
        self.vnlm_tile = _tile(vnlm_tile or vnlm_default, "vnlm_tile", widest)
        default = CPU_OFFSETS_PER_LAUNCH if cpu else GPU_OFFSETS_PER_LAUNCH
        self.offsets_per_launch = max(1, int(offsets_per_launch or default))
        self.local_size = local_size
        options = [f"-DDENOISE_MAX_TILE_W={widest}"]
        source = for_device(denoise_source(), self.device)
        self.build: BuildResult = build_cached(self.context, self.device, source, options, start)
        names = ("dn_pad3", "dn_pad_normal4", "dn_feature_scale", "dn_init", "dn_resolve")
        names += ("dn_nlm", "dn_jnlm", "dn_vnlm")
        self._kernels = {name: cl.Kernel(self.build.program, name) for name in names}
        self._buffers: dict[str, cl.Buffer] = {}
        self._offsets: dict[tuple[int, bool], tuple[cl.Buffer, int]] = {}
        self._warm_up()
        if self.events is not None:
            self.events.clear()
        self.build_seconds = time.perf_counter() - start

    def _warm_up(self) -> None:
        tiny = np.linspace(0.0, 1.0, 8 * 8 * 3, dtype=np.float32).reshape(8, 8, 3)
        self.nl_means(tiny, search_radius=1, patch_radius=1)
        self.joint_nl_means(tiny, tiny, tiny, search_radius=1, patch_radius=1)
        buffers = DenoiseBuffers(tiny, tiny, tiny, tiny, tiny, tiny)
        self.variance_aware(buffers, search_radius=1, patch_radius=1)
        self._buffers.clear()

    # -- filters ------------------------------------------------------------------------------

    def nl_means(
        self,
        color: np.ndarray,
        search_radius: int = 10,
        patch_radius: int = 3,
        strength: float | None = None,
        sigma: float = 0.0,
        distance: str = "relative",
    ) -> np.ndarray:
        """NL-means of an (H, W, 3) image (the module docstring has the formula)."""
        r, f = _radii("nlm", search_radius, patch_radius)
        relative = _distance("nlm", distance)
        if strength is None:
            strength = NLM_STRENGTH[distance]
        h = _number("nlm", "strength", strength, positive=True)
        s = _number("nlm", "sigma", sigma, positive=False)
        color = _image("nlm", "color", color)
        grid = self._grid(color.shape, r, f, self.tile, pairs=True)
        img = self._pad("img", color, grid)
        acc = self._start(img, grid, halves=1)
        tail = [np.int32(f), _norm(f), np.float32(1.0 / (h * h)), np.float32(2.0 * s * s)]
        tail.append(np.int32(relative))
        history = self._history(grid, r)
        self._run("dn_nlm", [img, acc, history, *grid.args(self.tile, r)], tail, grid, r, True)
        return self._resolve(acc, grid, halves=1)

    def joint_nl_means(
        self,
        color: np.ndarray,
        albedo: np.ndarray,
        normal: np.ndarray,
        search_radius: int = 10,
        patch_radius: int = 3,
        strength: float | None = None,
        color_weight: float = 1.0,
        normal_weight: float = 1.0,
        albedo_weight: float = 1.0,
        distance: str = "relative",
    ) -> np.ndarray:
        """Joint NL-means with albedo and normal features (the module docstring has it)."""
        m = "jnlm"
        r, f = _radii(m, search_radius, patch_radius)
        relative = _distance(m, distance)
        if strength is None:
            strength = JNLM_STRENGTH[distance]
        h = _number(m, "strength", strength, positive=True)
        weights = (
            _number(m, "color_weight", color_weight, positive=False),
            _number(m, "normal_weight", normal_weight, positive=False),
            _number(m, "albedo_weight", albedo_weight, positive=False),
        )
        color = _image(m, "color", color)
        albedo = _image(m, "albedo", albedo, color.shape)
        normal = _image(m, "normal", normal, color.shape)
        grid = self._grid(color.shape, r, f, self.tile, pairs=True)
        img = self._pad("img", color, grid)
        alb = self._pad("albedo", albedo, grid)
        nrm = self._pad_normals(normal, grid)
        acc = self._start(img, grid, halves=1)
        tail = [np.int32(f), _norm(f), np.float32(1.0 / (h * h)), cltypes.make_float4(*weights, 0)]
        tail.append(np.int32(relative))
        args = [img, alb, nrm, acc, self._history(grid, r), *grid.args(self.tile, r)]
        self._run("dn_jnlm", args, tail, grid, r, half=True)
        return self._resolve(acc, grid, halves=1)

    def variance_aware(
        self,
        buffers: DenoiseBuffers,
        search_radius: int = 10,
        patch_radius: int = 3,
        k: float = 0.45,
        feature_k: float = 0.6,
        alpha: float = 1.0,
        tau: float = 1e-3,
        eps: float = 1e-10,
    ) -> np.ndarray:
        """Variance-aware joint NL-means of the two half buffers (the module docstring has it)."""
        m = "vnlm"
        r, f = _radii(m, search_radius, patch_radius)
        k = _number(m, "k", k, positive=True)
        kf = _number(m, "feature_k", feature_k, positive=True)
        alpha = _number(m, "alpha", alpha, positive=False)
        tau = _number(m, "tau", tau, positive=True)
        eps = _number(m, "eps", eps, positive=True)
        half_a = _image(m, "half_a", buffers.half_a)
        images: dict[str, np.ndarray] = {"half_a": half_a}
        for name in ("half_b", "variance", "albedo", "normal"):
            images[name] = _image(m, name, getattr(buffers, name), half_a.shape)
        for name in ("albedo_variance", "normal_variance"):
            value = getattr(buffers, name)
            given = value is not None
            images[name] = _image(m, name, value, half_a.shape) if given else _zeros(half_a.shape)
        grid = self._grid(half_a.shape, r, f, self.vnlm_tile, pairs=False)
        planes = self._buffer("vnlm", _VNLM_PLANES * grid.plane)
        self._pad_into(planes, 0, images["half_a"], grid)
        self._pad_into(planes, 3, images["half_b"], grid)
        self._pad_into(planes, 6, images["variance"], grid, 2.0, nonneg=True)  # a half's mean
        for base, name in ((9, "albedo"), (18, "normal")):
            variance = images[f"{name}_variance"]
            self._pad_into(planes, base, images[name], grid)
            self._pad_into(planes, base + 3, variance, grid, nonneg=True)
            self._feature_scale(planes, base + 6, images[name], variance, grid, kf, tau)
        acc = self._start(planes, grid, halves=2)
        params = cltypes.make_float4(k * k, alpha, eps, 0.0)
        tail = [np.int32(f), _norm(f), params]
        self._run("dn_vnlm", [planes, acc, *grid.args(self.vnlm_tile)], tail, grid, r, half=False)
        return self._resolve(acc, grid, halves=2)

    # -- device plumbing ----------------------------------------------------------------------

    def _grid(
        self, shape: tuple[int, ...], r: int, f: int, tile: tuple[int, int], pairs: bool
    ) -> _Grid:
        height, width = shape[0], shape[1]
        tw, th = tile
        tiles = (-(-width // tw), -(-height // th))
        # dn_pairs_tile widens a row by up to ceil(r / 8) vectors to the left
        pad_x, pad_y = r + _HALO + (8 * -(-r // 8) if pairs else 0), r + f
        grid = _Grid(
            height=height,
            width=width,
            tiles=tiles,
            pw=tiles[0] * tw + 2 * pad_x,
            ph=tiles[1] * th + 2 * pad_y,
            pad_x=pad_x,
            pad_y=pad_y,
            acc_w=tiles[0] * tw,
            acc_h=tiles[1] * th,
        )
        if _VNLM_PLANES * grid.plane >= 2**31 or 8 * grid.acc_plane >= 2**31:
            raise ValueError(f"denoise: an image of {width} x {height} pixels is too large")
        return grid

    def _buffer(self, name: str, floats: int) -> cl.Buffer:
        """A device buffer of ``floats`` float32, kept for the next image of the same size."""
        buffer = self._buffers.get(name)
        if buffer is None or buffer.size != 4 * floats:
            buffer = cl.Buffer(self.context, cl.mem_flags.READ_WRITE, 4 * floats)
            self._buffers[name] = buffer
        return buffer

    def _upload(self, image: np.ndarray, slot: int = 0) -> cl.Buffer:
        """``image`` in staging buffer ``slot``: a kernel's inputs need slots of their own, and
        the in-order queue has run the kernel that read a slot before the next copy into it."""
        staging = self._buffer(f"upload{slot}", image.size)
        cl.enqueue_copy(self.queue, staging, image)
        return staging

    def _launch(self, kernel: str, size: tuple[int, int], *args: object) -> None:
        k = self._kernels[kernel]
        k.set_args(*args)
        self._record(kernel, cl.enqueue_nd_range_kernel(self.queue, k, size, None))

    def _record(self, kernel: str, event: cl.Event) -> None:
        if self.events is not None:
            self.events.append((kernel, event))

    def kernel_seconds(self) -> dict[str, float]:
        """With ``profile``: device seconds per kernel of the launches since the last call
        (from the queue's profiling events), and the list emptied."""
        if self.events is None:
            raise ValueError("kernel_seconds needs Denoiser(profile=True)")
        self.queue.finish()
        seconds: dict[str, float] = {}
        for kernel, event in self.events:
            span = (event.profile.end - event.profile.start) * 1e-9
            seconds[kernel] = seconds.get(kernel, 0.0) + span
        self.events.clear()
        return seconds

    def _pad_into(
        self,
        planes: cl.Buffer,
        index: int,
        image: np.ndarray,
        grid: _Grid,
        scale: float = 1.0,
        nonneg: bool = False,
    ) -> None:
        """3 planes of ``image`` from plane ``index`` of ``planes`` on, clamp-to-edge padded."""
        source = self._upload(image)
        size = (np.int32(grid.width), np.int32(grid.height))
        at = (np.int32(index), grid.geometry())
        extra = (np.float32(scale), np.int32(nonneg))
        self._launch("dn_pad3", (grid.pw, grid.ph), source, planes, *at, *size, *extra)

    def _pad(self, name: str, image: np.ndarray, grid: _Grid) -> cl.Buffer:
        planes = self._buffer(name, 3 * grid.plane)
        self._pad_into(planes, 0, image, grid)
        return planes

    def _pad_normals(self, normal: np.ndarray, grid: _Grid) -> cl.Buffer:
        planes = self._buffer("normal", 4 * grid.plane)
        source = self._upload(normal)
        size = (np.int32(grid.width), np.int32(grid.height))
        self._launch("dn_pad_normal4", (grid.pw, grid.ph), source, planes, grid.geometry(), *size)
        return planes

    def _feature_scale(
        self,
        planes: cl.Buffer,
        index: int,
        feature: np.ndarray,
        variance: np.ndarray,
        grid: _Grid,
        kf: float,
        tau: float,
    ) -> None:
        source, var = self._upload(feature, 0), self._upload(variance, 1)
        size = (np.int32(grid.width), np.int32(grid.height))
        at = (np.int32(index), grid.geometry())
        extra = (np.float32(kf * kf), np.float32(tau))
        self._launch(
            "dn_feature_scale", (grid.pw, grid.ph), source, var, planes, *at, *size, *extra
        )

    def _history(self, grid: _Grid, r: int) -> cl.Buffer:
        """nlm/jnlm's scratch: per work-item 2 x (r + 1) rows of tile-width weights."""
        return self._buffer("history", grid.tiles[0] * grid.tiles[1] * 2 * (r + 1) * self.tile[0])

    def _start(self, img: cl.Buffer, grid: _Grid, halves: int) -> cl.Buffer:
        """Accumulators holding the centre's contribution (weight 1) of each half."""
        acc = self._buffer("acc", 4 * halves * grid.acc_plane)
        stride = np.int32(3)  # half B's planes follow half A's in dn_vnlm's planes
        args = (img, acc, grid.geometry(), grid.accumulators(), np.int32(halves), stride)
        self._launch("dn_init", (grid.acc_w, grid.acc_h), *args)
        return acc

    def _offsets_buffer(self, r: int, half: bool) -> tuple[cl.Buffer, int]:
        """The window's offsets but the centre, row by row. Not ``half`` (vnlm): (ox, oy) each.
        ``half`` (nlm, jnlm): one of each pair (o, -o), those with oy > 0 or with oy = 0 and
        ox > 0, as entries (ox, oy, 2, 0) for (ox, oy) with (ox + 1, oy) and (ox, oy, 1, 0) for
        (ox, oy) alone (kernels/denoise.cl dn_pairs_run)."""
        if (r, half) not in self._offsets:
            entries: list[tuple[int, ...]] = []
            for oy in range(0 if half else -r, r + 1):
                row = [ox for ox in range(-r, r + 1) if (ox, oy) != (0, 0)]
                if not half:
                    entries += [(ox, oy) for ox in row]
                    continue
                row = [ox for ox in row if oy > 0 or ox > 0]
                entries += [(ox, oy, 2, 0) for ox in row[0 : len(row) - 1 : 2]]
                if len(row) % 2:
                    entries.append((row[-1], oy, 1, 0))
            count = len(entries)
            table = np.array(entries or [(0, 0, 0, 0) if half else (0, 0)], np.int32)
            mf = cl.mem_flags
            buffer = cl.Buffer(self.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=table)
            self._offsets[(r, half)] = (buffer, count)
        return self._offsets[(r, half)]

    def _run(self, kernel: str, args: list, tail: list, grid: _Grid, r: int, half: bool) -> None:
        """The tile kernel over the window's offsets, offsets_per_launch at a time."""
        offsets, count = self._offsets_buffer(r, half)
        k = self._kernels[kernel]
        local = self.local_size
        if local is not None and (grid.tiles[0] % local[0] or grid.tiles[1] % local[1]):
            local = None  # the tile grid is not a multiple of the work-group
        step = self.offsets_per_launch
        for first in range(0, count, step):
            n = min(step, count - first)
            k.set_args(*args, offsets, np.int32(first), np.int32(n), *tail)
            self._record(kernel, cl.enqueue_nd_range_kernel(self.queue, k, grid.tiles, local))

    def _resolve(self, acc: cl.Buffer, grid: _Grid, halves: int) -> np.ndarray:
        out = self._buffer("out", grid.height * grid.width * 3)
        size = (np.int32(grid.width), np.int32(grid.height))
        args = (acc, out, np.int32(grid.acc_w), np.int32(grid.acc_plane), *size, np.int32(halves))
        self._launch("dn_resolve", (grid.width, grid.height), *args)
        result = np.empty((grid.height, grid.width, 3), np.float32)
        cl.enqueue_copy(self.queue, result, out)
        return result


def _zeros(shape: tuple[int, ...]) -> np.ndarray:
    return np.zeros(shape, np.float32)


# ---------------------------------------------------------------------------------------------
# One call for the CLI and the renderer.

_DENOISERS: dict[str | None, Denoiser] = {}


def denoiser(device: str | None = None) -> Denoiser:
    """The Denoiser of ``device``, built on first use and kept for the process."""
    if device not in _DENOISERS:
        _DENOISERS[device] = Denoiser(device)
    return _DENOISERS[device]


def denoise(
    method: str, buffers: DenoiseBuffers, device: str | None = None, **params: object
) -> np.ndarray:
    """Filter ``buffers`` with ``method`` (one of METHODS) and the parameters of the module
    docstring; missing buffers and unknown parameters raise one-line ValueErrors."""
    needed = _REQUIRED[_method(method)]
    missing = [name for name in needed if getattr(buffers, name, None) is None]
    if missing:
        raise ValueError(f"{method}: missing buffer '{missing[0]}' (it needs {', '.join(needed)})")
    call = {
        "nlm": Denoiser.nl_means,
        "jnlm": Denoiser.joint_nl_means,
        "vnlm": Denoiser.variance_aware,
    }[method]
    takes = list(inspect.signature(call).parameters)[1:]  # without self
    given = {"buffers": buffers} if method == "vnlm" else {n: getattr(buffers, n) for n in needed}
    allowed = [name for name in takes if name not in given]
    for name in params:
        if name not in allowed:
            raise ValueError(
                f"{method}: unknown parameter '{name}' (expected {', '.join(allowed)})"
            )
    return call(denoiser(device), **given, **params)


def render_layers(method: str | None) -> tuple[str, ...]:
    """The AOV layers a render needs for ``method`` (checked before any time is spent
    rendering: OIDN's absence raises pyrt.oidn.OidnUnavailableError here)."""
    if method is None:
        return ()
    if method == "oidn":
        from .oidn import require_oidn

        require_oidn()
        return ("albedo", "normal")
    return tuple(b for b in required_buffers(method) if b != "color")


def denoise_render(method: str, result: RenderResult, device: str | None = None) -> np.ndarray:
    """The denoised image of a render (pyrt.render.RenderResult) from the AOV layers it
    returned (render with ``aovs=render_layers(method)``)."""
    if method == "oidn":
        from .oidn import denoise_oidn

        return denoise_oidn(result.image, result.aovs["albedo"], result.aovs["normal"])
    buffers = DenoiseBuffers(color=result.image, **result.aovs_for_denoising())
    return denoise(method, buffers, device=device)
