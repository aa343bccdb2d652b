"""Environment-lit scene: pyrt against Mitsuba 3 ``llvm_ad_rgb`` ``envmap`` (issue 17).

    python benchmarks/bench_envmap.py rate [--spp 32] [--repeats 5] [--resolution 320x240]
        samples per second of both renderers, each measurement in its own worker process on 2
        threads (POCL_MAX_PTHREAD_COUNT, dr.set_thread_count), interleaved (pyrt, Mitsuba,
        repeated), render time alone after a warm-up (benchmarks/workers.py); best-of and
        median, their ratios, the image means
    python benchmarks/bench_envmap.py equal-time [--reference-spp 2048] [--spps 4,8,16,32,64]
            [--seeds 3]
        error against time, in this process (2 threads each): relMSE against a pyrt render of
        --reference-spp (minus the reference's own variance of the mean, bench_adaptive.py
        Reference) of both renderers at each of --spps, the mean over --seeds renders of each
        (fireflies make one render's relMSE jump; Mitsuba's render time after its JIT,
        bench_adaptive.py mitsuba_curve), seeds of its own at each spp, interleaved by spp, and
        the equal-spp ratio with its standard error from the per-seed values; then each
        renderer's relMSE at the same times (log-log interpolation of its curve,
        bench_adaptive.py error_at_time) and their ratio
    python benchmarks/bench_envmap.py breakdown [--max-bounces 1] [--spp 16] [--seeds 4]
            [--reference-spp 512] [--sun-radius 1.5] [--integrators mis,nee,mats]
        error per sample, strategy by strategy and region by region, in this process: relMSE
        (as equal-time's) of both renderers at the same spp, the mean over --seeds, for pyrt's
        "path tracer mis/nee/mats" against Mitsuba's ``path`` (mis) or, with max bounces 1,
        ``direct`` with emitter_samples 1 and bsdf_samples 0 (nee) or 0 and 1 (mats); the
        reference a pyrt mis render; the error split over the sky, the floor and each sphere
        (Mitsuba's shape_index AOV; the pixels on an edge go in no region) and the part in the
        top 1% of pixels; ratios with standard errors from the per-seed values, and the relMSE
        split into the variance about each renderer's own mean over the seeds and the squared
        bias of that mean against the reference

SCENE: a diffuse floor and three spheres (diffuse, rough gold at roughness 0.3, rough copper at
0.2) lit only by an equirectangular EXR that this script writes (ENV_SIZE, 2048x1024: a sky
gradient, a dim ground below the horizon and a sun of 1.5 degrees radius that gives about as
much irradiance as the sky), MIS path tracing with 6 bounces (Mitsuba max_depth 7, the same
Russian roulette); pyrt.compare exports the map to Mitsuba's ``envmap`` (exact for bilinear
lookups; tests/test_envmap.py cross-checks the two).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1")
os.environ.setdefault("POCL_MAX_PTHREAD_COUNT", "2")  # before PoCL starts, for equal-time

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

import workers  # noqa: E402
from workers import LIBLLVM, time_mitsuba, time_pyrt  # noqa: E402

ENV_SIZE = (2048, 1024)
ENV_FILE = "sky.exr"
SUN_ELEVATION, SUN_AZIMUTH, SUN_RADIUS = 30.0, -60.0, 1.5  # degrees
SPPS = [4, 8, 16, 32, 64]

SCENE = {
    "camera": {
        "transform": {"from": [0.6, -5.0, 1.7], "at": [0, 0, 0.45], "up": [0, 0, 1]},
        "vertical fov": 34,
        "resolution": [320, 240],
    },
    "background": {"type": "envmap", "filename": ENV_FILE},
    "integrator": {"type": "path tracer mis", "max bounces": 6},
    "materials": [
        {"name": "floor", "type": "diffuse", "color": 0.45},
        {"name": "clay", "type": "diffuse", "color": [0.7, 0.25, 0.2]},
        {"name": "gold", "type": "rough conductor", "material": "Au", "roughness": 0.3},
        {"name": "copper", "type": "rough conductor", "material": "Cu", "roughness": 0.2},
    ],
    "surfaces": [
        {"type": "quad", "size": 30, "material": "floor"},
        {"type": "sphere", "radius": 0.5, "material": "clay",
         "transform": {"translate": [-1.15, 0, 0.5]}},
        {"type": "sphere", "radius": 0.5, "material": "gold",
         "transform": {"translate": [0, 0.3, 0.5]}},
        {"type": "sphere", "radius": 0.5, "material": "copper",
         "transform": {"translate": [1.15, 0, 0.5]}},
    ],
}  # fmt: skip


def sky(width: int, height: int) -> np.ndarray:
    """The map, row 0 the top (as files store it), in Blender's equirectangular convention."""
    from pyrt.envmap import uv_to_direction

    u = (np.arange(width) + 0.5) / width
    v = 1.0 - (np.arange(height) + 0.5) / height
    d = uv_to_direction(np.stack(np.meshgrid(u, v), axis=-1))
    up = np.clip(d[..., 2], 0.0, 1.0)[..., None]
    zenith, horizon = np.array([0.12, 0.25, 0.7]), np.array([0.8, 0.85, 0.95])
    rgb = horizon + (zenith - horizon) * np.sqrt(up)
    rgb = np.where(d[..., 2:] < 0.0, np.array([0.09, 0.08, 0.07]), rgb)
    e, a = math.radians(SUN_ELEVATION), math.radians(SUN_AZIMUTH)
    sun = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    radius = math.radians(SUN_RADIUS)
    # radiance that gives the sun about pi x the sky's brightness in irradiance at its elevation
    sun_radiance = math.pi * 0.6 / (math.pi * radius**2 * math.sin(e))
    inside = d @ sun > math.cos(radius)
    rgb[inside] = sun_radiance * np.array([1.0, 0.95, 0.85])
    return rgb


def write_map(directory: Path) -> None:
    from pyrt.image_io import write_exr

    write_exr(directory / ENV_FILE, sky(*ENV_SIZE).astype(np.float32))


def load(directory: Path, resolution: tuple[int, int]):
    from pyrt.jsonpath import Node
    from pyrt.scene import parse_scene

    scene = parse_scene(Node(json.loads(json.dumps(SCENE)), "<bench_envmap>"), directory)
    scene.camera.width, scene.camera.height = resolution
    return scene


def bench_rate(spp: int, repeats: int, res: tuple[int, int], seed: int) -> None:
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
    runs: dict[str, list[dict]] = {"pyrt": [], "mitsuba": []}
    with tempfile.TemporaryDirectory(prefix="bench_envmap_") as tmp:
        write_map(Path(tmp))
        args = [tmp, str(spp), str(seed), "--resolution", f"{res[0]}x{res[1]}"]
        for _ in range(repeats):  # interleaved, so load changes on the machine hit both
            env = {"POCL_MAX_PTHREAD_COUNT": "2"}
            runs["pyrt"].append(workers.run_worker(__file__, ["pyrt", *args], env))
            env = {"DRJIT_LIBLLVM_PATH": LIBLLVM}
            runs["mitsuba"].append(workers.run_worker(__file__, ["mitsuba", *args], env))
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"scene: envmap-lit spheres at {res[0]}x{res[1]}, {spp} spp, {repeats} repeats")
    print(f"device: {runs['pyrt'][0]['device']}; Mitsuba {runs['mitsuba'][0]['mitsuba']}")
    pyrt_best, pyrt_median = workers.summary("pyrt", runs["pyrt"])
    mi_best, mi_median = workers.summary("mitsuba", runs["mitsuba"])
    p = np.mean([r["image_mean"] for r in runs["pyrt"]], axis=0)
    m = np.mean([r["image_mean"] for r in runs["mitsuba"]], axis=0)
    diff = ", ".join(f"{d:+.2%}" for d in (p - m) / m)
    print(
        f"  image means pyrt {np.round(p, 4).tolist()} Mitsuba {np.round(m, 4).tolist()} ({diff})"
    )
    print(
        f"ratio pyrt / Mitsuba: best-of {pyrt_best / mi_best:.2f}, "
        f"median {pyrt_median / mi_median:.2f}"
    )


def bench_equal_time(
    reference_spp: int, spps: list[int], res: tuple[int, int], seed_count: int
) -> None:
    from bench_adaptive import Reference, error_at_time, mitsuba_curve

    import pyrt

    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench_envmap_") as tmp:
        write_map(Path(tmp))
        scene = load(Path(tmp), res)
        renderer = pyrt.Renderer(scene)
        renderer.render(spp=1, seed=5)  # build and first launch
        print(f"{res[0]}x{res[1]}: reference {reference_spp} spp (pyrt)", flush=True)
        reference = Reference(renderer, reference_spp)
        curves: dict[str, list[tuple[float, float]]] = {"pyrt": [], "mitsuba": []}
        for spp in spps:  # interleaved, so load changes on the machine hit both
            # seeds of their own at each spp: pyrt's samples of a seed at 8 spp are its first 4
            # at 4 spp and so on, so shared seeds carried one firefly through the whole curve
            seeds = tuple(1000 * spp + k for k in range(1, seed_count + 1))
            runs = []
            for seed in seeds:
                result = renderer.render(spp=spp, seed=seed)
                runs.append((result.stats.seconds, reference.relmse(result.image)))
            runs_m = [(t, reference.relmse(im)) for t, _, im in mitsuba_curve(scene, [spp], seeds)]
            for name, pairs in (("pyrt", runs), ("mitsuba", runs_m)):
                seconds, error = (float(np.mean(v)) for v in zip(*pairs, strict=True))
                curves[name].append((seconds, error))
                each = ", ".join(f"{e:.4f}" for _, e in pairs)
                print(f"  {name:8s} {spp:5d} spp {seconds:7.3f} s (mean of {len(seeds)} seeds) "
                      f"relMSE {error:.5f} ({each})", flush=True)  # fmt: skip
            p_err, m_err = (np.array([e for _, e in pairs]) for pairs in (runs, runs_m))
            print(f"  at {spp} spp: relMSE pyrt / Mitsuba {p_err.mean() / m_err.mean():.3f} "
                  f"+- {ratio_error(p_err, m_err):.3f}", flush=True)  # fmt: skip
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("equal time (each curve interpolated log-log at the other's render times):")
    ratios = []
    for seconds in sorted(t for curve in curves.values() for t, _ in curve):
        p, m = error_at_time(curves["pyrt"], seconds), error_at_time(curves["mitsuba"], seconds)
        if p and m:
            ratios.append(p / m)
            print(f"  {seconds:7.3f} s: relMSE pyrt {p:.5f}, Mitsuba {m:.5f}, ratio {p / m:.3f}")
    if ratios:
        print(
            f"relMSE pyrt / Mitsuba at equal time: median {statistics.median(ratios):.3f} "
            f"(best {min(ratios):.3f}, worst {max(ratios):.3f}, {len(ratios)} times)"
        )


def ratio_error(a: np.ndarray, b: np.ndarray) -> float:
    """Standard error of mean(a) / mean(b) for independent per-seed values a and b (the delta
    method: relative variances of the two means add); nan with fewer than 2 seeds."""
    if len(a) < 2 or len(b) < 2:
        return float("nan")
    ra, rb = a.mean(), b.mean()
    rel = a.var(ddof=1) / (len(a) * ra**2) + b.var(ddof=1) / (len(b) * rb**2)
    return float(ra / rb * math.sqrt(rel))


def bench_breakdown(opts, res: tuple[int, int]) -> None:
    import drjit as dr
    import mitsuba as mi
    from bench_adaptive import Reference

    import pyrt
    from pyrt.compare import mitsuba_scene_dict
    from pyrt.jsonpath import Node
    from pyrt.scene import parse_scene

    global SUN_RADIUS
    SUN_RADIUS = opts.sun_radius
    mi.set_variant("llvm_ad_rgb")
    dr.set_thread_count(2)
    bounces, spp, seeds = opts.max_bounces, opts.spp, range(1, opts.seeds + 1)

    def scene_of(kind: str):
        s = json.loads(json.dumps(SCENE))
        s["integrator"] = {"type": f"path tracer {kind}", "max bounces": bounces}
        scene = parse_scene(Node(s, "<bench_envmap>"), directory)
        scene.camera.width, scene.camera.height = res
        return scene

    names = ["sky", "floor", "clay", "gold", "copper"]
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)
    with tempfile.TemporaryDirectory(prefix="bench_envmap_") as tmp:
        directory = Path(tmp)
        write_map(directory)
        reference = Reference(pyrt.Renderer(scene_of("mis")), opts.reference_spp)
        aov = mitsuba_scene_dict(scene_of("mis"), 16, 0)
        aov["integrator"] = {"type": "aov", "aovs": "si:shape_index"}
        index = np.array(mi.render(mi.load_dict(aov), spp=16, seed=0))[..., -1]
        region = np.where(np.abs(index - np.round(index)) < 1e-3, np.round(index), -1)

        def split(e):  # per-pixel error (H, W): total, top 1% share, each region's share
            top = np.sort(e.ravel())[::-1][: e.size // 100].sum() / e.size
            parts = [e[region == k].sum() / e.size for k in range(len(names))]
            return np.array([e.mean(), top, *parts])

        def errors(image):
            e = (image.astype(np.float64) - reference.image) ** 2 / reference.denominator
            return split((e - reference.noise).mean(axis=-1))

        def spread(images):  # the variance part alone: about the renderer's own seed mean
            stack = np.array(images, dtype=np.float64)
            var = stack.var(axis=0, ddof=1) / reference.denominator
            return split(var.mean(axis=-1))

        def bias(images):  # squared bias of the seed mean against the reference, its noise off
            stack = np.array(images, dtype=np.float64)
            mean = stack.mean(axis=0)
            e = (mean - reference.image) ** 2 / reference.denominator
            e -= stack.var(axis=0, ddof=1) / len(images) / reference.denominator
            return split((e - reference.noise).mean(axis=-1))

        print(f"{res[0]}x{res[1]}, max bounces {bounces}, {spp} spp, mean of {len(seeds)} "
              f"seeds, sun radius {SUN_RADIUS} degrees, reference {opts.reference_spp} spp "
              f"(pyrt mis)", flush=True)  # fmt: skip
        for kind in opts.integrators.split(","):
            scene = scene_of(kind)
            renderer = pyrt.Renderer(scene)
            p_images = [renderer.render(spp=spp, seed=s).image for s in seeds]
            p_seeds = np.array([errors(im) for im in p_images])
            p = p_seeds.mean(axis=0)
            d = mitsuba_scene_dict(scene, spp, 0)
            if kind != "mis":
                if bounces != 1:
                    print(f"  {kind}: Mitsuba's direct only matches max bounces 1")
                    continue
                light = 1 if kind == "nee" else 0
                d["integrator"] = {"type": "direct", "emitter_samples": light,
                                   "bsdf_samples": 1 - light}  # fmt: skip
            loaded = mi.load_dict(d)
            images = [np.array(mi.render(loaded, spp=spp, seed=s))[..., :3] for s in seeds]
            m_seeds = np.array([errors(im) for im in images])
            m = m_seeds.mean(axis=0)
            print(f"  {kind:4s} relMSE pyrt {p[0]:.5f}, Mitsuba {m[0]:.5f}, ratio "
                  f"{p[0] / m[0]:.3f} +- {ratio_error(p_seeds[:, 0], m_seeds[:, 0]):.3f}; "
                  f"top 1% of pixels {p[1]:.5f} / {m[1]:.5f}")  # fmt: skip
            for name, values in (("pyrt", p_seeds[:, 0]), ("Mitsuba", m_seeds[:, 0])):
                print(f"       {name} per seed: {', '.join(f'{v:.4f}' for v in values)}")
            for k, (name, a, b) in enumerate(zip(names, p[2:], m[2:], strict=True)):
                se = ratio_error(p_seeds[:, 2 + k], m_seeds[:, 2 + k]) if b > 0 else float("nan")
                ratio = a / b if b > 0 else float("nan")
                print(f"       {name:7s} {a:.5f} / {b:.5f} ({ratio:.3f} +- {se:.3f})")
            if len(seeds) > 1:  # relMSE = variance + bias^2, each split the same way
                for what, of in (("variance", spread), ("bias^2 of the mean", bias)):
                    a, b = of(p_images), of(images)
                    each = ", ".join(f"{n} {x:.5f} / {y:.5f}" for n, x, y in
                                     zip(names, a[2:], b[2:], strict=True))  # fmt: skip
                    print(f"       {what}: {a[0]:.5f} / {b[0]:.5f}; {each}")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "which", nargs="?", choices=["rate", "equal-time", "breakdown"], default="rate"
    )
    parser.add_argument("--spp", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--resolution", default="320x240")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reference-spp", type=int, default=2048)
    parser.add_argument("--spps", default=",".join(str(s) for s in SPPS))
    parser.add_argument("--seeds", type=int, default=3, help="equal-time: renders per point")
    parser.add_argument("--max-bounces", type=int, default=1, help="breakdown")
    parser.add_argument("--sun-radius", type=float, default=SUN_RADIUS, help="breakdown: degrees")
    parser.add_argument("--integrators", default="mis,nee,mats", help="breakdown")
    parser.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    opts = parser.parse_args()
    res = tuple(int(v) for v in opts.resolution.lower().split("x"))
    if opts.worker:
        kind, directory = opts.worker[0], Path(opts.worker[1])
        spp, seed = int(opts.worker[2]), int(opts.worker[3])
        scene = load(directory, res)
        if kind == "pyrt":
            print(json.dumps(time_pyrt(scene, spp, seed)))
        else:
            from pyrt.compare import mitsuba_scene_dict

            make = lambda mi: mitsuba_scene_dict(scene, spp, seed)  # noqa: E731
            print(json.dumps(time_mitsuba(make, spp, seed, res, 2)))
        return
    if opts.which == "breakdown":
        bench_breakdown(opts, res)
    elif opts.which == "rate":
        bench_rate(opts.spp, opts.repeats, res, opts.seed)
    else:
        spps = [int(s) for s in opts.spps.split(",")]
        bench_equal_time(opts.reference_spp, spps, res, opts.seeds)


if __name__ == "__main__":
    main()
