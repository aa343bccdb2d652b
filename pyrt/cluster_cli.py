"""``pyrt render SCENE... --cluster ADDRESS | --workers N``: renders on Dask (pyrt/distributed.py),
with the outputs, logs and summary of a single-process render (pyrt/cli.py)."""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

from .cli import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    NOTHING_RENDERED,
    _adaptive_settings,
    _error,
    _output_layers,
    _sibling,
    _tiles_unsupported,
    _write_result,
)

EXIT_CLUSTER_FAILED = 1  # the cluster, not the input, is at fault


def _cluster_error(message: str) -> int:
    print(f"pyrt: error: {message}", file=sys.stderr)
    return EXIT_CLUSTER_FAILED


def cluster_render_command(args: argparse.Namespace) -> int:
    from .distributed import TILE_ROWS, ClusterError, collect, connect, submit_render
    from .errors import SceneError, SceneWarning
    from .scene import load_scene

    if not (args.cluster or args.workers):
        return _error("several scenes or --seeds are rendered together on a cluster: add "
                      "--workers N or --cluster ADDRESS")  # fmt: skip
    if args.cluster and args.workers:
        return _error("give --cluster (an existing scheduler) or --workers (a local one), not both")
    problem = _tiles_unsupported(args)
    if problem:
        return _error(problem)
    if args.print_kernel_flags:
        return _error("--print-kernel-flags renders nothing: leave out --cluster and --workers")
    scenes = [args.scene, *args.more_scenes]
    if args.output and len(args.output) != len(scenes):
        return _error(f"-o: give one output per scene ({len(scenes)}), or none for SCENE.exr")
    outputs = [Path(p) for p in (args.output or [Path(s).with_suffix(".exr").name for s in scenes])]
    if len(set(outputs)) != len(outputs):
        return _error("two scenes would write the same output: name them with -o")
    layers = _output_layers(args, outputs)
    if isinstance(layers, str):
        return _error(layers)
    aovs, denoise_layers = layers

    seeds = [args.seed]
    if args.seeds:
        try:
            seeds = [int(v) for v in args.seeds.split(",") if v.strip()]
        except ValueError:
            return _error(f"--seeds: expected a comma list of whole numbers, got '{args.seeds}'")
        if not seeds or any(not 0 <= v < 2**32 for v in seeds) or len(set(seeds)) != len(seeds):
            return _error("--seeds: give distinct seeds in 0 .. 2^32-1")
    plans = []
    for path in scenes:
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", SceneWarning)
                scene = load_scene(path)
        except SceneError as exc:
            return _error(str(exc))
        for w in caught:
            print(f"pyrt: warning: {w.message}", file=sys.stderr)
        if args.resolution:
            scene.camera.width, scene.camera.height = args.resolution
        try:
            adaptive = _adaptive_settings(args, scene)
        except ValueError as exc:
            return _error(f"{path}: {exc}")
        layers = tuple(dict.fromkeys(aovs + denoise_layers + (("samples",) if adaptive else ())))
        spp = None if adaptive is not None else (args.spp or scene.samples)
        plans.append((path, scene, adaptive, layers, spp))
    # every (scene, seed): OUT, or OUT.seedS.exr for each of several seeds
    jobs = [
        (plan, seed, out if len(seeds) == 1 else _sibling(out, f"seed{seed}"))
        for plan, out in zip(plans, outputs, strict=True)
        for seed in seeds
    ]

    try:
        client = connect(args.cluster, args.workers, args.threads)
    except ClusterError as exc:
        return _cluster_error(str(exc))
    try:
        pending = [
            submit_render(
                client,
                path,
                spp=spp,
                seed=seed,
                adaptive=adaptive,
                rows=args.tile_rows or TILE_ROWS,
                resolution=args.resolution,
                aovs=layers,
                device=args.device,
            )
            for (path, _, adaptive, layers, spp), seed, _ in jobs
        ]
        results = collect(client, pending, _progress_bar(args, sum(p.tiles for p in pending)))
    except ClusterError as exc:
        return _cluster_error(str(exc))
    except SceneError as exc:  # read between the checks above and the bundle
        return _error(str(exc))
    finally:
        _close(client, own=args.workers is not None)

    code = 0
    for ((_, scene, adaptive, layers, _), _, out), result in zip(jobs, results, strict=True):
        if result.stats.samples == 0:
            print(NOTHING_RENDERED, file=sys.stderr)
            code = code or EXIT_INTERRUPTED
            continue
        written = _write_result(args, scene, result, [out], adaptive, layers, None)
        if written == EXIT_BAD_INPUT:
            return written
        code = code or written
    return code


def _close(client, own: bool) -> None:
    cluster = getattr(client, "cluster", None)
    client.close()
    if own and cluster is not None:
        cluster.close()


def _progress_bar(args: argparse.Namespace, tiles: int):
    """A progress callback over the cluster's tiles, or None."""
    if args.no_progress or (not sys.stderr.isatty() and os.environ.get("CI")):
        return None
    import time

    from tqdm import tqdm

    bar = tqdm(total=tiles, unit="tile", desc="rendering", file=sys.stderr, leave=False)
    start = time.perf_counter()

    def progress(done: int, total: int, samples: int) -> None:
        bar.update(done - bar.n)
        elapsed = time.perf_counter() - start
        if elapsed > 0:
            bar.set_postfix_str(f"{samples / elapsed / 1e6:.2f} Msamples/s over the workers")
        if done == total:
            bar.close()

    return progress
