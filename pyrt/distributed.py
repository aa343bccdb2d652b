"""Rendering over a Dask cluster: tiles of the image are the tasks.

A tile is a band of whole rows (``TILE_ROWS`` by default). Its task renders every sample of its
pixels, in order, with ``Renderer.render(rows=...)``: random numbers and camera rays are keyed
by the image's pixel index, so a uniform render's stitched image, variance and sample counts
equal the single-process render's bit for bit, whatever the tiles, the workers or their
order. An adaptive render runs each tile's loop inside its task: its decisions (at the fixed
checkpoints of pyrt/adaptive.py) look at the tile alone, its mean score and neighbourhoods
that end at the tile's edges, so it equals the single-process render *in the same tiles*
(``render_tiled``, ``pyrt render --tile-rows R``) bit for bit, and differs from the
single-process whole-image adaptive render, whose mean score is the image's.

The scene file and every file it names (pyrt.reference.scene_assets) travel to the workers as
bytes, in a task of their own that every tile depends on (no shared file system). They are not
scattered: Dask's active memory manager drops the extra replicas of scattered data, and a
worker that died with the last one made the whole render fail ("lost scattered data, which
can't be recovered"), while a lost task result is recomputed from its spec. A worker writes
them to a temporary folder, loads the scene and keeps the built ``Renderer`` resident between tasks,
keyed by a hash of the files and the settings, so a task costs its samples and not a rebuild.
Dask reruns the tasks of a worker that dies; tiles already finished are kept. Ctrl-C cancels
the futures and returns the tiles finished so far (the rest have no samples).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .adaptive import AdaptiveSettings
from .render import RenderResult, RenderStats

TILE_ROWS = 32
CONNECT_TIMEOUT = 10.0  # seconds to reach a scheduler before giving up


class ClusterError(RuntimeError):
    """The cluster cannot be reached or a task failed: one line."""


@dataclass(frozen=True)
class SceneBundle:
    """A scene file and its assets as bytes, by their paths relative to a common folder."""

    scene: str  # the scene file's relative path
    files: tuple[tuple[str, bytes], ...]
    key: str  # hash of the paths and bytes


def _scene_bundle(bundle: SceneBundle) -> SceneBundle:
    """The task whose result is the scene's bundle on a worker (see the module docstring)."""
    return bundle


def bundle_scene(scene_path: str | Path) -> SceneBundle:
    """The scene file and every file it names, read now (SceneError-free: a missing asset is
    left out and the worker's load reports it, as a local load would)."""
    from .reference import scene_assets

    scene_path = Path(scene_path).resolve()
    paths = [scene_path, *scene_assets(scene_path)]
    root = Path(os.path.commonpath([str(p.parent) for p in paths]))
    digest = hashlib.sha256()
    files = []
    for path in paths:
        relative = path.relative_to(root).as_posix()
        data = path.read_bytes()
        digest.update(relative.encode() + b"\0" + hashlib.sha256(data).digest())
        files.append((relative, data))
    return SceneBundle(files[0][0], tuple(files), digest.hexdigest()[:32])


@dataclass(frozen=True)
class TileOptions:
    """What every tile of one render shares."""

    spp: int | None
    seed: int
    adaptive: AdaptiveSettings | None
    resolution: tuple[int, int] | None
    aovs: tuple[str, ...] = ()
    device: str | None = None
    threads: int | None = None

    def renderer_key(self, bundle: SceneBundle) -> str:
        parts = (bundle.key, self.resolution, self.aovs, self.device, self.threads)
        return hashlib.sha256(repr(parts).encode()).hexdigest()[:32]


@dataclass
class Tile:
    """One task's result."""

    rows: tuple[int, int]
    image: np.ndarray
    variance: np.ndarray
    sample_count: np.ndarray
    aovs: dict[str, np.ndarray]
    samples: int
    dropped: int
    passes: int
    seconds: float
    worker_pid: int


# A worker process's resident renderers (pyrt.distributed is imported once per worker)
_RESIDENT: dict[str, object] = {}


def _resident_renderer(bundle: SceneBundle, options: TileOptions):
    from .render import Renderer
    from .scene import load_scene

    key = options.renderer_key(bundle)
    if key not in _RESIDENT:
        folder = Path(tempfile.mkdtemp(prefix=f"pyrt-{bundle.key[:12]}-"))
        for relative, data in bundle.files:
            target = folder / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        scene = load_scene(folder / bundle.scene)
        if options.resolution is not None:
            scene.camera.width, scene.camera.height = options.resolution
        _RESIDENT[key] = Renderer(
            scene, device=options.device, threads=options.threads, aovs=options.aovs
        )
    return _RESIDENT[key]


def render_tile(bundle: SceneBundle, options: TileOptions, rows: tuple[int, int]) -> Tile:
    """A task: the rows' render (on a worker, or in this process for render_tiled)."""
    renderer = _resident_renderer(bundle, options)
    return _tile(renderer, options, rows)


def _tile(renderer, options: TileOptions, rows: tuple[int, int]) -> Tile:
    adaptive = options.adaptive
    spp = None if adaptive is not None else options.spp
    result = renderer.render(
        spp=spp, seed=options.seed, adaptive=adaptive, aovs=options.aovs, rows=rows
    )
    stats = result.stats
    return Tile(
        rows,
        result.image,
        result.variance,
        result.sample_count,
        dict(result.aovs),
        stats.samples,
        stats.dropped_samples,
        stats.passes,
        stats.seconds,
        os.getpid(),
    )


def tile_rows(height: int, rows: int = TILE_ROWS) -> list[tuple[int, int]]:
    """The bands of ``rows`` rows (the last may be shorter) that cover the image."""
    if rows < 1:
        raise ValueError(f"tile rows must be >= 1, got {rows}")
    return [(y, min(y + rows, height)) for y in range(0, height, rows)]


@dataclass
class Stitched:
    """The whole image, filled tile by tile."""

    width: int
    height: int
    aovs: tuple[str, ...]
    image: np.ndarray = field(init=False)
    variance: np.ndarray = field(init=False)
    sample_count: np.ndarray = field(init=False)
    layers: dict[str, np.ndarray] = field(default_factory=dict)
    tiles: list[Tile] = field(default_factory=list)

    def __post_init__(self) -> None:
        h, w = self.height, self.width
        self.image = np.zeros((h, w, 3), np.float32)
        self.variance = np.zeros((h, w, 3), np.float32)
        self.sample_count = np.zeros((h, w), np.float32)

    def add(self, tile: Tile) -> None:
        a, b = tile.rows
        self.image[a:b] = tile.image
        self.variance[a:b] = tile.variance
        self.sample_count[a:b] = tile.sample_count
        for name, layer in tile.aovs.items():
            if name not in self.layers:
                self.layers[name] = np.zeros((self.height, *layer.shape[1:]), layer.dtype)
            self.layers[name][a:b] = layer
        self.tiles.append(tile)

    def result(self, seconds: float, interrupted: bool, adaptive, device: str) -> RenderResult:
        taken = self.sample_count.astype(np.float64)
        samples = sum(t.samples for t in self.tiles)
        stats = RenderStats(
            samples_per_pixel=int(taken.max()) if taken.size else 0,
            seconds=seconds,
            dropped_samples=sum(t.dropped for t in self.tiles),
            interrupted=interrupted,
            device=device,
            passes=sum(t.passes for t in self.tiles),
            samples=samples,
            pixels=self.width * self.height,
            adaptive=adaptive,
            min_samples=int(taken.min()) if taken.size else 0,
            max_samples=int(taken.max()) if taken.size else 0,
        )
        if adaptive is not None:
            stats.converged_fraction = float(np.mean(taken < adaptive.max_samples))
        return RenderResult(self.image, self.variance, self.sample_count, self.layers, stats)


def render_tiled(
    renderer,
    spp: int | None = None,
    seed: int = 0,
    adaptive: AdaptiveSettings | None = None,
    rows: int = TILE_ROWS,
    aovs: tuple[str, ...] = (),
) -> RenderResult:
    """The single-process render in tiles, one after another: what a distributed render of the
    same tiles gives, bit for bit (adaptive renders included)."""
    options = TileOptions(spp or renderer.scene.samples, seed, adaptive, None, tuple(aovs))
    stitched = Stitched(renderer.width, renderer.height, options.aovs)
    start = time.perf_counter()
    interrupted = False
    try:
        for band in tile_rows(renderer.height, rows):
            stitched.add(_tile(renderer, options, band))
    except KeyboardInterrupt:
        interrupted = True
    return stitched.result(time.perf_counter() - start, interrupted, adaptive, "tiled")


def connect(address: str | None = None, workers: int | None = None, threads: int | None = None):
    """A dask.distributed Client: of the scheduler at ``address``, or of a LocalCluster of
    ``workers`` processes with one Dask thread each and the machine's cores split between
    their PoCL thread pools. ClusterError (one line) when the scheduler cannot be reached in
    CONNECT_TIMEOUT seconds, or Dask is not installed."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ClusterError(
            'distributed rendering needs Dask: pip install "pyrt[cluster]"'
        ) from None
    if address is not None:
        try:
            return Client(address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ClusterError(
                f"cannot reach the Dask scheduler at {address} within {CONNECT_TIMEOUT:g} s: "
                f"{detail}"
            ) from None
    count = workers or 1
    pool = threads or max(1, (os.cpu_count() or 1) // count)
    cluster = LocalCluster(
        n_workers=count,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",  # any free port: never the one a user's own cluster has
        env={"POCL_MAX_PTHREAD_COUNT": str(pool)},
    )
    return Client(cluster)


@dataclass
class PendingRender:
    """A render whose tiles are submitted: its futures and the image they fill."""

    scene_path: str
    futures: list
    stitched: Stitched
    adaptive: AdaptiveSettings | None
    tiles: int
    start: float
    scene: object = None  # the future of the scene's bundle (the tiles' dependency)


def submit_render(
    client,
    scene_path: str | Path,
    spp: int | None = None,
    seed: int = 0,
    adaptive: AdaptiveSettings | None = None,
    rows: int = TILE_ROWS,
    resolution: tuple[int, int] | None = None,
    aovs: tuple[str, ...] = (),
    device: str | None = None,
) -> PendingRender:
    """Load the scene here (bad input fails on the client, in one line: SceneError), send it
    and its assets to every worker once, and submit one task per tile."""
    from .scene import load_scene

    scene = load_scene(scene_path)
    if resolution is not None:
        scene.camera.width, scene.camera.height = resolution
    width, height = scene.camera.width, scene.camera.height
    bundle = bundle_scene(scene_path)
    options = TileOptions(spp or scene.samples, seed, adaptive, resolution, tuple(aovs), device)
    bands = tile_rows(height, rows)
    start = time.perf_counter()
    stamp = time.time_ns()
    with warnings.catch_warnings():
        # the graph carries the scene on purpose (module docstring): Dask's advice to scatter
        # large graph inputs ahead of time is what made a worker's death fatal
        warnings.filterwarnings("ignore", message="Sending large graph", category=UserWarning)
        shared = client.submit(
            _scene_bundle, bundle, key=f"pyrt-scene-{bundle.key}-{stamp}", pure=False
        )
    futures = [
        client.submit(
            render_tile,
            shared,
            options,
            band,
            key=f"pyrt-tile-{bundle.key}-{seed}-{band[0]}-{stamp}",
            pure=False,
        )
        for band in bands
    ]
    stitched = Stitched(width, height, options.aovs)
    return PendingRender(str(scene_path), futures, stitched, adaptive, len(bands), start, shared)


def collect(
    client,
    renders: list[PendingRender],
    progress: Callable[[int, int, int], None] | None = None,
) -> list[RenderResult]:
    """Wait for the tiles of every render (as they finish, whichever render they belong to)
    and stitch them. ``progress(tiles_done, tiles, samples_done)`` after each tile. A failed
    task cancels everything and raises ClusterError; Ctrl-C cancels the rest and returns
    what finished (``stats.interrupted``; the other tiles have no samples)."""
    from distributed import as_completed

    owner = {f.key: r for r in renders for f in r.futures}
    total = sum(r.tiles for r in renders)
    done, samples = 0, 0
    interrupted = False
    every = [f for r in renders for f in r.futures]
    finished: dict[int, float] = {}
    try:
        for future in as_completed(every):
            render = owner[future.key]
            try:
                tile = future.result()
            except Exception as exc:  # the task's own error, raised on the worker
                for other in every:
                    other.cancel()
                detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise ClusterError(
                    f"{render.scene_path}: a tile's task failed on a worker: {detail}"
                ) from None
            render.stitched.add(tile)
            if len(render.stitched.tiles) == render.tiles:
                finished[id(render)] = time.perf_counter()
            done += 1
            samples += tile.samples
            if progress is not None:
                progress(done, total, samples)
    except KeyboardInterrupt:
        interrupted = True
        for future in every:
            future.cancel()
    workers = len(client.scheduler_info().get("workers", {}))
    now = time.perf_counter()
    return [
        r.stitched.result(
            finished.get(id(r), now) - r.start,
            interrupted and len(r.stitched.tiles) < r.tiles,
            r.adaptive,
            f"dask: {workers} workers",
        )
        for r in renders
    ]


def render_distributed(client, scene_path: str | Path, **options) -> RenderResult:
    """Render one scene file on the cluster of ``client`` (submit_render's options), tile by
    tile (see the module doc)."""
    progress = options.pop("progress", None)
    return collect(client, [submit_render(client, scene_path, **options)], progress)[0]
