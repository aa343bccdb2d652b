"""What the renderer-against-Mitsuba benchmarks share: each measurement runs in a fresh
worker process (so one renderer's threads, JIT and caches never touch the other's), which
times the render alone after a warm-up (kernel build, JIT compile and first buffer touches
left out) and prints one JSON line that the parent reads back.

    run_worker(script, args, env): run ``script --worker args...`` and return its JSON
    time_pyrt(scene): pyrt's render of a loaded scene (POCL_MAX_PTHREAD_COUNT sets threads)
    time_mitsuba(make_dict, spp, seed, resolution, threads): Mitsuba 3 llvm_ad_rgb
    summary(name, runs): print a renderer's best and median rates; returns (best, median)
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LIBLLVM = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"


@contextmanager
def revision_worktree(revision: str, folder: Path) -> Iterator[Path]:
    """A detached git worktree of this repository at ``revision``, made at ``folder`` (which
    must not exist) for the with-block and removed after it: the other side of an A/B run."""
    git = ["git", "-C", str(ROOT), "worktree"]
    subprocess.run(
        [*git, "add", "--detach", str(folder), revision], check=True, capture_output=True
    )
    try:
        yield folder
    finally:
        subprocess.run([*git, "remove", "--force", str(folder)], check=False, capture_output=True)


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


def compare_main(
    script: str | Path,
    description: str,
    scene_label: str,
    work_pyrt: Callable[[int, int, tuple[int, int]], dict],
    work_mitsuba: Callable[[int, int, tuple[int, int], int], dict],
    resolution: str = "640x320",
) -> None:
    """The command line of a one-scene pyrt-against-Mitsuba benchmark: ``--spp``,
    ``--repeats``, ``--resolution``, ``--seed``; interleaved worker processes on 2 threads
    each, medians and their ratio printed. ``--worker`` is the child side."""
    import argparse
    import statistics

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--spp", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--resolution", default=resolution)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    opts = parser.parse_args()
    w, h = (int(v) for v in opts.resolution.lower().split("x"))

    if opts.worker:
        kind, spp, seed = opts.worker[0], int(opts.worker[1]), int(opts.worker[2])
        if kind == "pyrt":
            print(json.dumps(work_pyrt(spp, seed, (w, h))))
        else:
            print(json.dumps(work_mitsuba(spp, seed, (w, h), 2)))
        return

    common = [str(opts.spp), str(opts.seed), "--resolution", f"{w}x{h}"]
    pyrt_runs, mitsuba_runs = [], []
    for _ in range(opts.repeats):  # interleaved, so load changes on the machine hit both
        pyrt_runs.append(run_worker(script, ["pyrt", *common], {"POCL_MAX_PTHREAD_COUNT": "2"}))
        mitsuba_runs.append(
            run_worker(script, ["mitsuba", *common], {"DRJIT_LIBLLVM_PATH": LIBLLVM})
        )
    pyrt_rate = statistics.median(r["samples_per_second"] for r in pyrt_runs)
    mitsuba_rate = statistics.median(r["samples_per_second"] for r in mitsuba_runs)
    print(f"scene: {scene_label} at {w}x{h}, {opts.spp} spp, {opts.repeats} repeats")
    print(f"device: {pyrt_runs[0]['device']}; Mitsuba {mitsuba_runs[0]['mitsuba']} llvm_ad_rgb")
    for name, runs, rate in (
        ("pyrt", pyrt_runs, pyrt_rate),
        ("mitsuba", mitsuba_runs, mitsuba_rate),
    ):
        spread = ", ".join(f"{r['samples_per_second'] / 1e6:.2f}" for r in runs)
        mean = [round(c, 4) for c in runs[0]["image_mean"]]
        print(
            f"{name:8s} 2 threads: {rate / 1e6:.2f} Msamples/s (runs: {spread}); image mean {mean}"
        )
    print(f"ratio pyrt / Mitsuba: {pyrt_rate / mitsuba_rate:.2f}")


def summary(name: str, runs: list[dict]) -> tuple[float, float]:
    rates = [r["samples_per_second"] for r in runs]
    best, median = max(rates), statistics.median(rates)
    spread = ", ".join(f"{r / 1e6:.3f}" for r in rates)
    print(f"  {name:8s} best {best / 1e6:.3f}, median {median / 1e6:.3f} Msamples/s ({spread})")
    return best, median
