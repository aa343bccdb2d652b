"""Rough-conductor benchmark: pyrt against Mitsuba 3 ``llvm_ad_rgb`` on the metal spheres.

    python benchmarks/bench_conductor.py [--spp 64] [--repeats 3] [--resolution 640x320]

Renders scenes/metals_spheres.json (copper, gold and stainless GGX spheres, alpha 0.09, on a
diffuse floor lit by a quad area light; MIS path tracing, 8 bounces = Mitsuba max_depth 9, the
same Russian roulette) with both renderers in the same run, both on 2 threads, and prints the
samples per second of each and their ratio (pyrt / Mitsuba). Mitsuba gets the same materials
through pyrt.compare (``roughconductor``, ggx, visible-normal sampling, the same eta, k and
alpha). Each measurement runs in its own process; PoCL's threads are limited with
POCL_MAX_PTHREAD_COUNT, Dr.Jit's with ``dr.set_thread_count``. Build and JIT time are left out:
pyrt renders one warm-up sample first, Mitsuba renders the scene once before the timed render.
The image means of both are printed as a sanity check (they estimate the same integral).
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import workers
from workers import LIBLLVM, time_mitsuba, time_pyrt

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "metals_spheres.json"


def load(resolution: tuple[int, int]):
    import pyrt

    scene = pyrt.load_scene(SCENE)
    scene.camera.width, scene.camera.height = resolution
    return scene


def work_pyrt(spp: int, seed: int, resolution: tuple[int, int]) -> dict:
    return time_pyrt(load(resolution), spp, seed)


def work_mitsuba(spp: int, seed: int, resolution: tuple[int, int], threads: int) -> dict:
    from pyrt.compare import mitsuba_scene_dict

    scene = load(resolution)
    return time_mitsuba(
        lambda mi: mitsuba_scene_dict(scene, spp, seed), spp, seed, resolution, threads
    )


def run_worker(args: list[str], env: dict[str, str]) -> dict:
    return workers.run_worker(__file__, args, env)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spp", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--resolution", default="640x320")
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
        pyrt_runs.append(run_worker(["pyrt", *common], {"POCL_MAX_PTHREAD_COUNT": "2"}))
        mitsuba_runs.append(run_worker(["mitsuba", *common], {"DRJIT_LIBLLVM_PATH": LIBLLVM}))
    pyrt_rate = statistics.median(r["samples_per_second"] for r in pyrt_runs)
    mitsuba_rate = statistics.median(r["samples_per_second"] for r in mitsuba_runs)
    print(f"scene: {SCENE.relative_to(ROOT)} at {w}x{h}, {opts.spp} spp, {opts.repeats} repeats")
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


if __name__ == "__main__":
    main()
