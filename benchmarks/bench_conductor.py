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

from pathlib import Path

import workers
from workers import time_mitsuba, time_pyrt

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


def main() -> None:
    workers.compare_main(
        __file__, __doc__.split("\n")[0], str(SCENE.relative_to(ROOT)), work_pyrt, work_mitsuba
    )


if __name__ == "__main__":
    main()
