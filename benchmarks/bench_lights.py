"""Lights benchmark: cost per sample against the light count, and pyrt against Mitsuba 3.

    python benchmarks/bench_lights.py [--spp 32] [--repeats 3] [--resolution 320x240]

1. Light count: a diffuse floor and sphere lit by 1, 10 and 1,000 point lights (radius 0, the
   same total power, random positions above the floor), MIS path tracing, 4 bounces. Light
   selection is an alias table, O(1) per sample, so samples per second should not depend on
   the count; printed with the ratio to the 1-light scene. Also the time to build the alias
   table of 1e6 lights.
2. Mitsuba: the same floor and sphere lit by a sphere light (point light with radius 0.25 =
   Mitsuba sphere with an area emitter) and a spot light with blur 0 (Mitsuba ``spot``), exported
   by pyrt.compare, against Mitsuba 3 ``llvm_ad_rgb``; both on 2 threads (PoCL:
   POCL_MAX_PTHREAD_COUNT, Dr.Jit: ``dr.set_thread_count``), each run in its own process,
   interleaved, medians of the repeats, kernel build / JIT time left out (each renderer renders
   once before the timed render). Prints both rates, the ratio pyrt / Mitsuba, and both image
   means (they estimate the same image).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LIBLLVM = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"
LIGHT_COUNTS = (1, 10, 1000)


def base_scene(lights: list[dict], resolution: tuple[int, int]) -> dict:
    w, h = resolution
    return {
        "camera": {
            "transform": {"from": [0, 2.5, 4.0], "at": [0, 0.4, 0], "up": [0, 1, 0]},
            "vertical fov": 40,
            "resolution": [w, h],
        },
        "integrator": {"type": "path tracer mis", "max bounces": 4},
        "materials": [
            {"name": "white", "type": "diffuse", "color": 0.7},
            {"name": "orange", "type": "diffuse", "color": [0.8, 0.45, 0.1]},
        ],
        "surfaces": [
            {
                "type": "quad",
                "size": 8,
                "material": "white",
                "transform": {"rotate": [-90, 1, 0, 0]},
            },
            {
                "type": "sphere",
                "radius": 0.5,
                "material": "orange",
                "transform": {"translate": [0, 0.5, 0]},
            },
            *lights,
        ],
    }


def point_lights(count: int) -> list[dict]:
    import numpy as np

    rng = np.random.default_rng(count)
    xz = rng.uniform(-2.5, 2.5, (count, 2))
    y = rng.uniform(1.2, 3.0, count)
    return [
        {"type": "point light", "power": 100.0 / count, "transform": {"translate": [x, yy, z]}}
        for (x, z), yy in zip(xz, y, strict=True)
    ]


def mitsuba_lights() -> list[dict]:
    return [
        {
            "type": "point light",
            "power": [60, 50, 40],
            "radius": 0.25,
            "transform": {"translate": [1.2, 1.8, 0.8]},
        },
        {
            "type": "spot light",
            "power": 150,
            "cutoff angle": 25,
            "transform": {"from": [-0.8, 2.5, 0.8], "at": [0.0, 0.0, 0.2], "up": [0, 1, 0]},
        },
    ]


def load(data: dict):
    from pyrt.jsonpath import Node
    from pyrt.scene import parse_scene

    return parse_scene(Node(data, "<bench_lights>"), ROOT / "scenes")


def work_pyrt(data: dict, spp: int, seed: int) -> dict:
    import pyrt

    renderer = pyrt.Renderer(load(data))
    renderer.render(spp=1, seed=seed + 1)  # warm-up: first launch and buffer touch
    result = renderer.render(spp=spp, seed=seed)
    return {
        "samples_per_second": result.stats.samples / result.stats.seconds,
        "image_mean": [float(c) for c in result.image.mean(axis=(0, 1))],
        "dropped": result.stats.dropped_samples,
        "device": result.stats.device,
        "flatten_seconds": renderer.flatten_seconds,
    }


def work_mitsuba(data: dict, spp: int, seed: int, threads: int) -> dict:
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", LIBLLVM)
    import drjit as dr
    import mitsuba as mi
    import numpy as np

    mi.set_variant("llvm_ad_rgb")
    dr.set_thread_count(threads)
    from pyrt.compare import mitsuba_scene_dict

    mi_scene = mi.load_dict(mitsuba_scene_dict(load(data), spp, seed))
    np.array(mi.render(mi_scene, spp=spp, seed=seed + 1))  # JIT compile
    start = time.perf_counter()
    image = np.array(mi.render(mi_scene, spp=spp, seed=seed))
    wall = time.perf_counter() - start
    w, h = data["camera"]["resolution"]
    return {
        "samples_per_second": w * h * spp / wall,
        "image_mean": [float(c) for c in image[..., :3].mean(axis=(0, 1))],
        "mitsuba": mi.__version__,
    }


def run_worker(kind: str, data: dict, spp: int, seed: int) -> dict:
    env = {**os.environ, "POCL_MAX_PTHREAD_COUNT": "2", "DRJIT_LIBLLVM_PATH": LIBLLVM}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", kind, str(spp), str(seed)]
    proc = subprocess.run(
        cmd, input=json.dumps(data), env=env, capture_output=True, text=True, cwd=ROOT
    )
    if proc.returncode != 0:
        raise RuntimeError(f"worker {kind} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def alias_table_seconds(n: int) -> float:
    import numpy as np

    from pyrt.lights import alias_table

    weights = np.random.default_rng(0).lognormal(0.0, 3.0, n)
    start = time.perf_counter()
    alias_table(weights)
    return time.perf_counter() - start


def rates(runs: list[dict]) -> str:
    return ", ".join(f"{r['samples_per_second'] / 1e6:.2f}" for r in runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spp", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--resolution", default="320x240")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    opts = parser.parse_args()

    if opts.worker:
        kind, spp, seed = opts.worker[0], int(opts.worker[1]), int(opts.worker[2])
        data = json.loads(sys.stdin.read())
        out = work_pyrt(data, spp, seed) if kind == "pyrt" else work_mitsuba(data, spp, seed, 2)
        print(json.dumps(out))
        return

    resolution = tuple(int(v) for v in opts.resolution.lower().split("x"))
    print(f"{resolution[0]}x{resolution[1]}, {opts.spp} spp, {opts.repeats} repeats, 2 threads")

    # 1. cost per sample against the number of point lights
    scenes = {n: base_scene(point_lights(n), resolution) for n in LIGHT_COUNTS}
    runs: dict[int, list[dict]] = {n: [] for n in LIGHT_COUNTS}
    for _ in range(opts.repeats):  # interleaved, so load changes on the machine hit all
        for n in LIGHT_COUNTS:
            runs[n].append(run_worker("pyrt", scenes[n], opts.spp, opts.seed))
    print(f"device: {runs[1][0]['device']}")
    one = statistics.median(r["samples_per_second"] for r in runs[1])
    for n in LIGHT_COUNTS:
        rate = statistics.median(r["samples_per_second"] for r in runs[n])
        print(
            f"{n:5d} point lights: {rate / 1e6:.2f} Msamples/s (runs: {rates(runs[n])}); "
            f"ratio to 1 light {rate / one:.2f}; flatten {runs[n][0]['flatten_seconds']:.3f} s"
        )
    print(f"alias table of 1e6 lights: {alias_table_seconds(1_000_000):.3f} s")

    # 2. pyrt against Mitsuba on a sphere light and a spot light
    data = base_scene(mitsuba_lights(), resolution)
    pyrt_runs, mitsuba_runs = [], []
    for _ in range(opts.repeats):
        pyrt_runs.append(run_worker("pyrt", data, opts.spp, opts.seed))
        mitsuba_runs.append(run_worker("mitsuba", data, opts.spp, opts.seed))
    pyrt_rate = statistics.median(r["samples_per_second"] for r in pyrt_runs)
    mitsuba_rate = statistics.median(r["samples_per_second"] for r in mitsuba_runs)
    print(f"sphere light + spot light, Mitsuba {mitsuba_runs[0]['mitsuba']} llvm_ad_rgb:")
    for name, r, rate in (("pyrt", pyrt_runs, pyrt_rate), ("mitsuba", mitsuba_runs, mitsuba_rate)):
        mean = [round(c, 4) for c in r[0]["image_mean"]]
        print(f"  {name:8s} {rate / 1e6:.2f} Msamples/s (runs: {rates(r)}); image mean {mean}")
    print(f"  ratio pyrt / Mitsuba: {pyrt_rate / mitsuba_rate:.2f}")


if __name__ == "__main__":
    main()
