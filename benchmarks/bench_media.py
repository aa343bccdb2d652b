"""Participating media: pyrt's volpath against Mitsuba 3's, and what media support costs scenes
without media.

    python benchmarks/bench_media.py cost [--repeats 7]
        scenes without media, rendered in one process by today's program and by the program
        of today's kernel files without media.cl and volpath.cl (the media code outside them
        is behind INTEGRATOR_VOLPATH and HAS_MEDIA), interleaved, median of --repeats:
        scenes/cornell_diffuse.json (16 spp, the packet tracer) and the 1M-triangle render of
        bench_meshes.py (128x128, 16 spp, bundles); with the largest pixel difference. (Until
        the kernel files outgrew it, this compared against the kernels of commit 689306d,
        from before media: 0.985 and 0.971 under load, at 54cde88 of this script.)
    python benchmarks/bench_media.py mitsuba [--spp 64] [--repeats 5]
        the smoke box and the glass sphere full of a scattering medium, pyrt against
        Mitsuba 3 llvm_ad_rgb volpath (2 threads each) at equal samples, interleaved
    python benchmarks/bench_media.py equal-time [--seconds 4]
        the chromatic smoke scene: relMSE against a converged pyrt reference (--reference-spp)
        of pyrt (spectral MIS), Mitsuba volpath (one channel per path, no MIS) and Mitsuba
        volpathmis (spectral MIS), each rendering for about the same wall time (Mitsuba's spp
        from a timed probe render; build and JIT left out)
    python benchmarks/bench_media.py equiangular [--seconds 4] [--reference-spp 1024]
        the camera in fog with a spot light (media_fog_spotlight): relMSE at equal time of
        pyrt with equiangular sampling (kernels/media.cl) and without it (NO_EQUIANGULAR:
        free flights alone, as Mitsuba's volpath samples distances; Mitsuba has no spot blur,
        so it is not run), against a pyrt render of --reference-spp
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1")

import numpy as np  # noqa: E402

import pyrt  # noqa: E402
import pyrt.layout  # noqa: E402
import pyrt.program  # noqa: E402
from pyrt import meshgen  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

WITHOUT_MEDIA = [f for f in pyrt.program.KERNEL_FILES if f not in ("media.cl", "volpath.cl")]


def source_without_media() -> str:
    """The assembled program source without the media kernel files."""
    directory = pyrt.program.kernel_dir()
    parts = ["/* generated from pyrt/layout.py */\n" + pyrt.layout.c_declarations()]
    parts += [
        f"/* ---- {name} ---- */\n" + (directory / name).read_text() for name in WITHOUT_MEDIA
    ]
    return "\n".join(parts)


def renderer_without_media(scene) -> pyrt.Renderer:
    source = pyrt.program.program_source
    pyrt.program.program_source = source_without_media
    try:
        return pyrt.Renderer(scene)
    finally:
        pyrt.program.program_source = source


def timed(renderer: pyrt.Renderer, spp: int) -> tuple[float, np.ndarray]:
    time.sleep(0.05)
    start = time.perf_counter()
    result = renderer.render(spp=spp, seed=3)
    return time.perf_counter() - start, result.image


def bench_cost(repeats: int) -> None:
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
    print("== scenes without media: today's program against it without media.cl, volpath.cl ==")
    for label, (scene, spp) in scenes.items():
        after = pyrt.Renderer(scene)
        old = renderer_without_media(scene)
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


MITSUBA_SCENES = {
    "smoke box (media_principled_density_1)": "media_principled_density_1.json",
    "glass sphere with a scattering medium (media_glass_scattering)": "media_glass_scattering.json",
}


def mitsuba_renderer(scene, spp: int, integrator: str = "volpath"):
    """A loaded Mitsuba llvm_ad_rgb scene (2 threads) and a function rendering it at a seed."""
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    dr.set_thread_count(2)
    from pyrt import compare

    loaded = mi.load_dict(compare.mitsuba_scene_dict(scene, spp, 0, integrator))

    def render(seed: int) -> np.ndarray:
        image = mi.render(loaded, spp=spp, seed=seed)
        dr.eval(image)
        return np.array(image, dtype=np.float32)[..., :3]

    return render


def bench_mitsuba(spp: int, repeats: int) -> None:
    print(f"== volpath against Mitsuba 3 llvm_ad_rgb volpath, {spp} spp, median of {repeats} ==")
    for label, name in MITSUBA_SCENES.items():
        scene = pyrt.load_scene(ROOT / "scenes" / name)
        renderer = pyrt.Renderer(scene)
        renderer.render(spp=1, seed=99)  # warm-up
        mitsuba = mitsuba_renderer(scene, spp)
        mitsuba(99)  # JIT compilation
        times: dict[str, list[float]] = {"pyrt": [], "mitsuba": []}
        means = {}
        for k in range(repeats):
            seconds, image = timed(renderer, spp)
            times["pyrt"].append(seconds)
            means["pyrt"] = image.mean(axis=(0, 1))
            time.sleep(0.05)
            start = time.perf_counter()
            image = mitsuba(k)
            times["mitsuba"].append(time.perf_counter() - start)
            means["mitsuba"] = image.mean(axis=(0, 1))
        samples = renderer.pixel_count * spp
        rate = {k: samples / statistics.median(v) / 1e6 for k, v in times.items()}
        print(
            f"{label}: pyrt {rate['pyrt']:.3f} Msamples/s, Mitsuba {rate['mitsuba']:.3f}; "
            f"pyrt / Mitsuba {rate['pyrt'] / rate['mitsuba']:.2f}; image means "
            f"{np.round(means['pyrt'], 4).tolist()} vs {np.round(means['mitsuba'], 4).tolist()}",
            flush=True,
        )


def rel_mse(image: np.ndarray, reference: np.ndarray) -> float:
    """Mean over pixels and channels of (image - reference)^2 / (reference^2 + 1e-2)."""
    return float(np.mean((image - reference) ** 2 / (reference**2 + 1e-2)))


def print_equal_time(results: dict, reference: np.ndarray) -> None:
    """One line per contender of results[label] = (spp, seconds, image)."""
    for label, (spp, took, image) in results.items():
        print(
            f"{label}: {spp} spp in {took:.2f} s, relMSE "
            f"{rel_mse(image, reference):.5f}, image mean {np.round(image.mean(axis=(0, 1)), 4)}",
            flush=True,
        )
    print(f"reference mean {np.round(reference.mean(axis=(0, 1)), 4)}")


def bench_equal_time(seconds: float, reference_spp: int) -> None:
    scene = pyrt.load_scene(ROOT / "scenes" / "media_chromatic_smoke.json")
    renderer = pyrt.Renderer(scene)
    print(
        f"== equal time ({seconds:g} s), media_chromatic_smoke: relMSE against a pyrt render of "
        f"{reference_spp} spp =="
    )
    reference = renderer.render(spp=reference_spp, seed=1000).image
    results = {}
    pyrt_result = renderer.render(seed=1, time_budget=seconds)
    results["pyrt (spectral MIS)"] = (
        pyrt_result.stats.samples_per_pixel,
        pyrt_result.stats.seconds,
        pyrt_result.image,
    )
    for integrator in ("volpath", "volpathmis"):
        probe = mitsuba_renderer(scene, 4, integrator)
        probe(99)
        start = time.perf_counter()
        probe(98)
        per_sample = (time.perf_counter() - start) / 4
        spp = max(1, int(seconds / per_sample))
        render = mitsuba_renderer(scene, spp, integrator)
        render(2)  # JIT compilation, left out as for pyrt's kernel build
        start = time.perf_counter()
        image = render(1)
        results[f"Mitsuba {integrator}"] = (spp, time.perf_counter() - start, image)
    print_equal_time(results, reference)


def bench_equiangular(seconds: float, reference_spp: int) -> None:
    from pyrt.flatten import flatten

    scene = pyrt.load_scene(ROOT / "scenes" / "media_fog_spotlight.json")
    renderers = {}
    for label, off in (("pyrt, equiangular + free flight", False), ("pyrt, free flight", True)):
        flat = flatten(scene)
        if off:
            flat.flags.add("NO_EQUIANGULAR")
        renderers[label] = pyrt.Renderer(scene, flat=flat)
    print(
        f"== equal time ({seconds:g} s), media_fog_spotlight: relMSE against a pyrt render of "
        f"{reference_spp} spp (equiangular) =="
    )
    first = next(iter(renderers.values()))
    reference = first.render(spp=reference_spp, seed=1000).image
    results = {}
    for label, renderer in renderers.items():
        result = renderer.render(seed=1, time_budget=seconds)
        results[label] = (result.stats.samples_per_pixel, result.stats.seconds, result.image)
    print_equal_time(results, reference)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("which", choices=["cost", "mitsuba", "equal-time", "equiangular"])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--spp", type=int, default=64)
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--reference-spp", type=int, default=4096)
    args = parser.parse_args()
    if args.which == "cost":
        bench_cost(args.repeats)
    elif args.which == "mitsuba":
        bench_mitsuba(args.spp, args.repeats)
    elif args.which == "equiangular":
        bench_equiangular(args.seconds, args.reference_spp)
    else:
        bench_equal_time(args.seconds, args.reference_spp)


if __name__ == "__main__":
    main()
