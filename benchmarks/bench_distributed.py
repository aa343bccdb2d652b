"""Distributed rendering (pyrt/distributed.py) against the plain single-process render.

    python benchmarks/bench_distributed.py [--resolution 320x240] [--spp 64] [--repeats 3]

scenes/cornell_box.json. In one run, interleaved --repeats times, each after a warm-up render
(workers build and keep their Renderer; the single process has its own):
- single: one process, Renderer.render on all cores (PoCL threads = cores);
- 1 worker: a LocalCluster of one worker process with all cores;
- 2 workers: two worker processes, one core each (--tile-rows rows per tile).
Then the cost per task: renders of 1 spp in 1-row tiles on 1 worker, against the same image
in one 1-spp single-process render, (t_tiles - t_single) / tiles; and what stitching costs on
the client. Prints the medians, the ratios, and the model of the README's scaling section.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "cornell_box.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", default="320x240")
    parser.add_argument("--spp", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tile-rows", type=int, default=16)
    args = parser.parse_args()
    width, height = (int(v) for v in args.resolution.split("x"))
    cores = os.cpu_count() or 1

    import pyrt
    from pyrt import distributed

    scene = pyrt.load_scene(SCENE)
    scene.camera.width, scene.camera.height = width, height
    single = pyrt.Renderer(scene)
    single.render(spp=1)
    clusters = {
        "1 worker": distributed.connect(workers=1, threads=cores),
        "2 workers": distributed.connect(workers=2, threads=max(1, cores // 2)),
    }
    options = {"spp": args.spp, "resolution": (width, height), "rows": args.tile_rows}
    for client in clusters.values():
        distributed.render_distributed(client, SCENE, **dict(options, spp=1))  # warm up
    times: dict[str, list[float]] = {"single": [], **{name: [] for name in clusters}}
    reference = single.render(spp=args.spp).image
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        single.render(spp=args.spp)
        times["single"].append(time.perf_counter() - t0)
        for name, client in clusters.items():
            t0 = time.perf_counter()
            result = distributed.render_distributed(client, SCENE, **options)
            times[name].append(time.perf_counter() - t0)
            assert (result.image == reference).all(), f"{name}: not bit-identical"
    base = statistics.median(times["single"])
    print(f"{width}x{height}, {args.spp} spp, {args.tile_rows}-row tiles, {cores} cores")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"{name:10s} {median:7.3f} s   time ratio to single {median / base:.3f}")

    # the cost per task: 1-spp 1-row tiles on one worker against one 1-spp render
    client = clusters["1 worker"]
    tiles = height
    per_task = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        single.render(spp=1)
        plain = time.perf_counter() - t0
        t0 = time.perf_counter()
        distributed.render_distributed(client, SCENE, spp=1, resolution=(width, height), rows=1)
        per_task.append((time.perf_counter() - t0 - plain) / tiles)
    cost = 1e3 * statistics.median(per_task)
    print(f"cost per task (scheduling, transfer, stitching): {cost:.2f} ms over {tiles} tasks")
    samples = width * height * args.spp
    per_core = samples / base / cores  # samples per second per core, single process
    model(per_core, statistics.median(per_task))
    for client in clusters.values():
        cluster = client.cluster
        client.close()
        cluster.close()


LINK_BYTES_PER_SECOND = 125e6  # an assumed 1 Gb/s link into the client (not measured)
BYTES_PER_PIXEL = 28  # a tile's image, variance (float32 RGB each) and sample count


def model(per_core: float, per_task: float, spp: int = 64) -> None:
    """Predicted wall time of a 3840x2160 frame on N one-core workers: the tiles go in
    rounds of N (a round takes one tile's work plus its task cost), and the results cross
    the client's link one after another, so T = max(rounds * (tile work + per_task),
    frame bytes / link) with tile work = tile samples / per_core."""
    width, height = 3840, 2160
    print(f"model, 4K at {spp} spp: {per_core / 1e6:.3f} Msamples/s per core, "
          f"{1e3 * per_task:.1f} ms per task, a 1 Gb/s client link (assumed)")  # fmt: skip
    transfer = width * height * BYTES_PER_PIXEL / LINK_BYTES_PER_SECOND
    for workers in (16, 64, 256):
        for rows in (16, 4):
            tiles = -(-height // rows)
            work = width * rows * spp / per_core
            rounds = -(-tiles // workers)
            total = max(rounds * (work + per_task), transfer)
            ideal = width * height * spp / per_core / workers
            print(f"  {workers:3d} workers, {rows:2d}-row tiles ({tiles} tasks): {total:7.1f} s "
                  f"(perfect split {ideal:6.1f} s, efficiency {ideal / total:.2f})")  # fmt: skip


if __name__ == "__main__":
    main()
