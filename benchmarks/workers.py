"""What the renderer-against-Mitsuba benchmarks share: each measurement runs in a fresh
worker process (so one renderer's threads, JIT and caches never touch the other's), which
times the render alone after a warm-up (kernel build, JIT compile and first buffer touches
left out) and prints one JSON line that the parent reads back.

    run_worker(script, args, env): run ``script --worker args...`` and return its JSON
    time_pyrt(scene): pyrt's render of a loaded scene (POCL_MAX_PTHREAD_COUNT sets threads)
    time_mitsuba(make_dict, spp, seed, resolution, threads): Mitsuba 3 llvm_ad_rgb
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LIBLLVM = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"


def run_worker(script: str | Path, args: list[str], env: dict[str, str]) -> dict:
    cmd = [sys.executable, str(Path(script).resolve()), "--worker", *args]
    proc = subprocess.run(cmd, env={**os.environ, **env}, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"worker {' '.join(args)} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def time_pyrt(scene, spp: int, seed: int) -> dict:
    import pyrt

    renderer = pyrt.Renderer(scene)
    renderer.render(spp=1, seed=seed + 1)  # warm-up: first launch and buffer touch
    result = renderer.render(spp=spp, seed=seed)
    return {
        "samples_per_second": result.stats.samples / result.stats.seconds,
        "seconds": result.stats.seconds,
        "image_mean": [float(c) for c in result.image.mean(axis=(0, 1))],
        "dropped": result.stats.dropped_samples,
        "device": result.stats.device,
    }


def time_mitsuba(
    make_dict: Callable[[object], dict],
    spp: int,
    seed: int,
    resolution: tuple[int, int],
    threads: int,
) -> dict:
    """``make_dict(mi)`` builds the scene's Mitsuba dict once the variant is set."""
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", LIBLLVM)
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    mi.set_variant("llvm_ad_rgb")
    dr.set_thread_count(threads)
    mi_scene = mi.load_dict(make_dict(mi))
    np.array(mi.render(mi_scene, spp=spp, seed=seed + 1))  # JIT compile (or Dr.Jit's cache)
    start = time.perf_counter()
    image = np.array(mi.render(mi_scene, spp=spp, seed=seed))
    wall = time.perf_counter() - start
    w, h = resolution
    return {
        "samples_per_second": w * h * spp / wall,
        "seconds": wall,
        "image_mean": [float(c) for c in image[..., :3].mean(axis=(0, 1))],
        "mitsuba": mi.__version__,
    }
