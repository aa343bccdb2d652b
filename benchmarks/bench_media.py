"""Participating media: pyrt's volpath against Mitsuba 3's, and what media support costs scenes
without media.

    python benchmarks/bench_media.py cost [--before 689306d] [--repeats 7]
        scenes without media, rendered in one process by the program of today's kernels and
        by the program of the kernels at commit --before (git show), interleaved, median of
        --repeats: scenes/cornell_diffuse.json (16 spp, the packet tracer) and the
        1M-triangle render of bench_meshes.py (128x128, 16 spp, bundles); with the largest
        pixel difference between the two images
    python benchmarks/bench_media.py mitsuba [--spp 64] [--repeats 5]
        the smoke box and the glass sphere full of a scattering medium, pyrt against
        Mitsuba 3 llvm_ad_rgb volpath (2 threads each) at equal samples, interleaved
    python benchmarks/bench_media.py equal-time [--seconds 4]
        the chromatic smoke scene: relMSE against a converged pyrt reference of pyrt
        (spectral MIS) and Mitsuba volpath (one channel per path), each rendering for the
        same wall time
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1")

import numpy as np  # noqa: E402

import pyrt  # noqa: E402
import pyrt.program  # noqa: E402
from pyrt import meshgen  # noqa: E402
from pyrt.device import DeviceScene  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

# the kernel files as they were before media (pyrt/program.py at the --before commit)
FILES_BEFORE_MEDIA = [f for f in pyrt.program.KERNEL_FILES if f not in ("media.cl", "volpath.cl")]


def source_at(commit: str) -> str:
    """The assembled program source with the kernels of `commit` (today's generated struct
    header: the structs of that commit are a subset, of the same layout)."""
    parts = ["/* generated from pyrt/layout.py */\n" + pyrt.layout.c_declarations()]
    for name in FILES_BEFORE_MEDIA:
        text = subprocess.run(
            ["git", "show", f"{commit}:kernels/{name}"],
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        parts.append(f"/* ---- {name} ---- */\n" + text)
    return "\n".join(parts)


def renderer_at(scene, commit: str) -> pyrt.Renderer:
    """A Renderer whose kernel is built from the kernels of `commit`, which take the scene's
    buffers without the media buffer (SCENE_ARGS before media)."""
    source, upload = pyrt.program.program_source, DeviceScene.upload

    def upload_without_media(context, flat):
        args = list(upload(context, flat).args)
        del args[9]  # pyrt/device.py DeviceScene.upload: media, the buffer after alias_index
        return DeviceScene(args)

    pyrt.program.program_source = lambda: source_at(commit)
    DeviceScene.upload = upload_without_media
    try:
        return pyrt.Renderer(scene)
    finally:
        pyrt.program.program_source = source
        DeviceScene.upload = upload


def timed(renderer: pyrt.Renderer, spp: int) -> tuple[float, np.ndarray]:
    time.sleep(0.05)
    start = time.perf_counter()
    result = renderer.render(spp=spp, seed=3)
    return time.perf_counter() - start, result.image


def bench_cost(before: str, repeats: int) -> None:
    from bench_meshes import mesh_scene

    scenes = {
        "cornell_diffuse (packets), 16 spp": (
            pyrt.load_scene(ROOT / "scenes" / "cornell_diffuse.json"),
            16,
        ),
        "1M-triangle render (bundles), 128x128, 16 spp": (
            mesh_scene(meshgen.displaced_sphere(1_000_000, seed=1), (128, 128), floor=True),
            16,
        ),
    }
    print(f"== scenes without media: today's kernels against those of {before}, one process ==")
    for label, (scene, spp) in scenes.items():
        after = pyrt.Renderer(scene)
        old = renderer_at(scene, before)
        for r in (after, old):
            r.render(spp=1, seed=99)  # warm-up
        times: dict[str, list[float]] = {"before": [], "after": []}
        images = {}
        for _ in range(repeats):
            for name, r in (("before", old), ("after", after)):
                seconds, images[name] = timed(r, spp)
                times[name].append(seconds)
        samples = after.pixel_count * spp
        rate = {k: samples / statistics.median(v) / 1e6 for k, v in times.items()}
        diff = float(np.abs(images["before"] - images["after"]).max())
        print(
            f"{label}: before {rate['before']:.3f} Msamples/s, after {rate['after']:.3f}; "
            f"after / before {rate['after'] / rate['before']:.3f}; "
            f"largest pixel difference {diff:g}",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("which", choices=["cost"])
    parser.add_argument("--before", default="689306d")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--spp", type=int, default=64)
    parser.add_argument("--seconds", type=float, default=4.0)
    args = parser.parse_args()
    if args.which == "cost":
        bench_cost(args.before, args.repeats)


if __name__ == "__main__":
    main()
