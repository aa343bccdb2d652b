"""Adaptive sampling and denoising: what a pass over few pixels costs, and error against time.

    python benchmarks/bench_adaptive.py pass-cost [--repeats 5]
        scenes/cornell_box.json at 320x240: a pass of 16 spp over all pixels, and over a random
        5% and 25% of them (the active list of kernels/adaptive.cl, set by hand), interleaved,
        median of --repeats; the ratio of each to the full pass
    python benchmarks/bench_adaptive.py equal-time [--scene cornell|mesh|all]
            [--resolution 160x120] [--reference-spp 4096] [--configs ...]
        error against time: relMSE (minus the reference's own variance, so a noisy reference
        does not floor it) of uniform sampling at 4 .. 1024 spp, adaptive sampling (pyrt's and
        Cycles' estimators) at thresholds 0.3 .. 0.015, adaptive + each denoiser (its time
        added), and Mitsuba 3 llvm_ad_rgb (2 threads, render time after its JIT) at 4 .. 1024
        spp; for each point, the time uniform sampling needs for the same error (log-log
        interpolation of its curve) and the ratio. CSV in benchmarks/results/.
Scenes: the Cornell box with the glass sphere (scenes/cornell_box.json) and a 100k-triangle
displaced sphere of rough gold over a diffuse floor under an area light (pyrt.meshgen).
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1")

import numpy as np  # noqa: E402

import pyrt  # noqa: E402
from pyrt import meshgen  # noqa: E402
from pyrt.adaptive import ActivePixels, AdaptiveSettings  # noqa: E402
from pyrt.geometry import Mesh  # noqa: E402
from pyrt.jsonpath import Node  # noqa: E402
from pyrt.scene import parse_scene  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
UNIFORM_SPP = [4, 8, 16, 32, 64, 128, 256, 512, 1024]
THRESHOLDS = [0.15, 0.08, 0.05, 0.03, 0.02]
DENOISERS = ["nlm", "jnlm", "vnlm", "oidn"]
FEATURES = ("albedo", "normal", "half_a", "half_b", "albedo_variance", "normal_variance")


def cornell(width: int, height: int):
    scene = pyrt.load_scene(ROOT / "scenes" / "cornell_box.json")
    scene.camera.width, scene.camera.height = width, height
    return scene


def mesh_scene(width: int, height: int):
    """A displaced sphere of rough gold on a diffuse floor under a quad light."""
    data = {
        "camera": {
            "transform": {"from": [0, -3.5, 1.4], "at": [0, 0, -0.2], "up": [0, 0, 1]},
            "vertical fov": 40,
            "resolution": [width, height],
        },
        "integrator": {"type": "path tracer mis", "max bounces": 8},
        "background": 0.02,
        "materials": [
            {"type": "rough conductor", "name": "statue", "material": "Au", "roughness": 0.3}
        ],
        "surfaces": [
            {
                "type": "quad",
                "size": 8,
                "transform": {"translate": [0, 0, -1.2]},
                "material": {"type": "diffuse", "color": 0.5},
            },
            {
                "type": "quad",
                "size": 1.0,
                "transform": [{"rotate": [180, 1, 0, 0]}, {"translate": [1.0, -1.0, 2.5]}],
                "material": {"type": "emission", "color": 20},
            },
        ],
    }
    scene = parse_scene(Node(data, "<bench_adaptive mesh>"), Path("."))
    g = meshgen.displaced_sphere(100_000)
    scene.meshes.append(Mesh(g.positions, g.indices, 0, g.normals))
    return scene


SCENES = {"cornell": cornell, "mesh": mesh_scene}


def bench_pass_cost(repeats: int) -> None:
    scene = cornell(320, 240)
    renderer = pyrt.Renderer(scene)
    rng = np.random.default_rng(0)
    masks = {
        "100%": np.ones((240, 320), bool),
        "25%": rng.random((240, 320)) < 0.25,
        "5%": rng.random((240, 320)) < 0.05,
    }
    pixels = ActivePixels(renderer.queue, renderer.statistics_program, 320, 240, AdaptiveSettings())
    times: dict[str, list[float]] = {k: [] for k in masks}
    items: dict[str, int] = {}
    for _ in range(repeats):
        for name, mask in masks.items():
            count = pixels.set_active(mask)
            bufs = renderer._buffers()
            start = time.perf_counter()
            items[name] = renderer._launch(bufs, 0, 16, 1, pixels)
            times[name].append(time.perf_counter() - start)
            del count
    full = statistics.median(times["100%"])
    print(f"== a pass of 16 spp on scenes/cornell_box.json at 320x240, median of {repeats} ==")
    for name, mask in masks.items():
        t = statistics.median(times[name])
        print(
            f"{name:>5} of the pixels ({int(mask.sum())}): {t * 1e3:7.1f} ms, "
            f"{items[name]} work items; {t / full:.3f} of the full pass "
            f"(pixel share {mask.mean():.3f})"
        )


class Reference:
    def __init__(self, renderer, spp: int) -> None:
        result = renderer.render(spp=spp, seed=987654)
        self.image = result.image.astype(np.float64)
        self.denominator = self.image**2 + 0.01
        self.noise = result.variance_of_mean.astype(np.float64) / self.denominator

    def relmse(self, image: np.ndarray) -> float:
        """relMSE minus the reference's own variance of the mean (unbiased for a noisy
        reference: E[(x - y_hat)^2] = E[(x - y)^2] + Var(y_hat))."""
        error = (image.astype(np.float64) - self.image) ** 2 / self.denominator
        return float(np.mean(error - self.noise))


def mitsuba_curve(
    scene, spps: list[int], seeds: tuple[int, ...] = (1,)
) -> list[tuple[float, int, np.ndarray]]:
    """(render seconds after the JIT, spp, image) of Mitsuba 3 llvm_ad_rgb (2 threads) at each
    spp, for each of ``seeds``."""
    import drjit as dr
    import mitsuba as mi

    from pyrt import compare

    mi.set_variant("llvm_ad_rgb")
    dr.set_thread_count(2)
    out = []
    for spp in spps:
        loaded = mi.load_dict(compare.mitsuba_scene_dict(scene, spp, 0))
        dr.eval(mi.render(loaded, spp=spp, seed=99))  # JIT for this spp
        dr.sync_thread()  # dr.eval only launches: wait, or the timed render waits for this one
        for seed in seeds:
            start = time.perf_counter()
            image = mi.render(loaded, spp=spp, seed=seed)
            dr.eval(image)
            dr.sync_thread()
            seconds = time.perf_counter() - start
            out.append((seconds, spp, np.array(image, dtype=np.float32)[..., :3]))
    return out


def time_for_error(curve: list[tuple[float, float]], error: float) -> float | None:
    """Seconds that the (seconds, relMSE) curve needs for ``error``, by log-log interpolation
    between its points; None outside its range."""
    points = sorted(curve)
    for (t0, e0), (t1, e1) in zip(points, points[1:], strict=False):
        if e0 >= error >= e1 > 0:
            if e0 == e1:
                return t0
            f = (np.log(error) - np.log(e0)) / (np.log(e1) - np.log(e0))
            return float(np.exp(np.log(t0) + f * (np.log(t1) - np.log(t0))))
    return None


def error_at_time(curve: list[tuple[float, float]], seconds: float) -> float | None:
    """The relMSE of the (seconds, relMSE) curve at ``seconds`` (log-log interpolation)."""
    points = sorted(curve)
    for (t0, e0), (t1, e1) in zip(points, points[1:], strict=False):
        if t0 <= seconds <= t1 and e0 > 0 and e1 > 0 and t0 > 0:
            f = (np.log(seconds) - np.log(t0)) / (np.log(t1) - np.log(t0)) if t1 > t0 else 0.0
            return float(np.exp(np.log(e0) + f * (np.log(e1) - np.log(e0))))
    return None


def bench_equal_time(
    names: list[str],
    resolution,
    reference_spp: int,
    configs: list[str],
    uniform_spp: list[int] = UNIFORM_SPP,
    thresholds: list[float] = THRESHOLDS,
):
    from pyrt.denoise import DenoiseBuffers
    from pyrt.denoise import denoise as run_denoiser
    from pyrt.oidn import denoise_oidn

    width, height = resolution
    for name in names:
        scene = SCENES[name](width, height)
        plain = pyrt.Renderer(scene)
        featured = pyrt.Renderer(scene, aovs=FEATURES)
        print(f"== {name}, {width}x{height}: reference {reference_spp} spp ==", flush=True)
        reference = Reference(plain, reference_spp)
        rows: list[dict] = []

        def add(config, parameter, seconds, spp, image, rows=rows, reference=reference) -> None:
            row = {
                "config": config,
                "parameter": parameter,
                "seconds": seconds,
                "mean_spp": spp,
                "relmse": reference.relmse(image),
            }
            rows.append(row)
            print(f"  {config} {parameter}: {seconds:.3f} s, {spp:.1f} spp, relMSE "
                  f"{row['relmse']:.5f}", flush=True)  # fmt: skip

        # PoCL compiles each kernel at its first launch: the adaptive ones here, untimed
        plain.render(adaptive=AdaptiveSettings(16, 32, 0.1), seed=0)
        featured.render(adaptive=AdaptiveSettings(16, 32, 0.1), seed=0)
        for spp in uniform_spp:
            result = plain.render(spp=spp, seed=1)
            add("uniform", spp, result.stats.seconds, spp, result.image)
        if any(c in DENOISERS for c in configs):  # build the filters before timing them
            warm = featured.render(spp=1, seed=0)
            warm_buffers = DenoiseBuffers(color=warm.image, **warm.aovs_for_denoising())
            for method in (c for c in configs if c in DENOISERS):
                if method == "oidn":
                    denoise_oidn(warm.image, warm.aovs["albedo"], warm.aovs["normal"])
                else:
                    run_denoiser(method, warm_buffers)
        for estimator in ("pyrt", "cycles"):
            label = "adaptive" if estimator == "pyrt" else "adaptive-cycles"
            if label not in configs:
                continue
            for threshold in thresholds:
                settings = AdaptiveSettings(16, 4096, threshold, estimator)
                result = plain.render(adaptive=settings, seed=1)
                add(label, threshold, result.stats.seconds, result.stats.mean_samples, result.image)
                if estimator != "pyrt":
                    continue
                wanted = [c for c in configs if c in DENOISERS]
                if not wanted:
                    continue
                full = featured.render(adaptive=settings, seed=1)
                buffers = DenoiseBuffers(color=full.image, **full.aovs_for_denoising())
                for method in wanted:
                    start = time.perf_counter()
                    if method == "oidn":
                        image = denoise_oidn(full.image, full.aovs["albedo"], full.aovs["normal"])
                    else:
                        image = run_denoiser(method, buffers)
                    spent = time.perf_counter() - start
                    add(f"adaptive+{method}", threshold, full.stats.seconds + spent,
                        full.stats.mean_samples, image)  # fmt: skip
        if "mitsuba" in configs:
            try:
                for seconds, spp, image in mitsuba_curve(scene, uniform_spp):
                    add("mitsuba", spp, seconds, spp, image)
            except ValueError as exc:  # a material Mitsuba does not have
                print(f"no Mitsuba curve: {exc}")
        uniform = [(r["seconds"], r["relmse"]) for r in rows if r["config"] == "uniform"]
        print(f"{'config':>18} {'param':>7} {'seconds':>8} {'spp':>7} {'relMSE':>10} "
              f"{'uniform s':>9} {'ratio':>6}")  # fmt: skip
        for row in rows:
            needed = time_for_error(uniform, row["relmse"])
            row["uniform_seconds"] = needed
            row["time_ratio"] = row["seconds"] / needed if needed else None
            ratio = f"{row['time_ratio']:.3f}" if needed else "-"
            shown = f"{needed:.3f}" if needed else "-"
            print(
                f"{row['config']:>18} {row['parameter']:>7} {row['seconds']:8.3f} "
                f"{row['mean_spp']:7.1f} {row['relmse']:10.5f} {shown:>9} {ratio:>6}",
                flush=True,
            )
        for config in dict.fromkeys(r["config"] for r in rows):
            ratios = [r["time_ratio"] for r in rows if r["config"] == config and r["time_ratio"]]
            if ratios and config != "uniform":
                print(
                    f"{config}: time to uniform's error, median ratio "
                    f"{statistics.median(ratios):.3f} "
                    f"(best {min(ratios):.3f}, worst {max(ratios):.3f}, {len(ratios)} points)"
                )
        cycles = [(r["seconds"], r["relmse"]) for r in rows if r["config"] == "adaptive-cycles"]
        ours = [(r["seconds"], r["relmse"]) for r in rows if r["config"] == "adaptive"]
        if cycles and ours:
            ratios = []
            for seconds, error in ours:
                other = error_at_time(cycles, seconds)
                if other:
                    ratios.append(error / other)
            if ratios:
                print(
                    "pyrt's estimator against Cycles' at equal time: relMSE ratio "
                    + ", ".join(f"{r:.2f}" for r in ratios)
                    + f" (median {statistics.median(ratios):.2f})"
                )
        RESULTS.mkdir(exist_ok=True)
        path = RESULTS / f"adaptive_equal_time_{name}_{width}x{height}.csv"
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
        print(f"wrote {path.relative_to(ROOT)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("which", choices=["pass-cost", "equal-time"])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--scene", choices=[*SCENES, "all"], default="all")
    parser.add_argument("--resolution", default="160x120")
    parser.add_argument("--reference-spp", type=int, default=4096)
    parser.add_argument("--configs", default="adaptive,adaptive-cycles,nlm,jnlm,vnlm,oidn,mitsuba")
    parser.add_argument("--uniform-spp", default=",".join(map(str, UNIFORM_SPP)))
    parser.add_argument("--thresholds", default=",".join(map(str, THRESHOLDS)))
    args = parser.parse_args()
    if args.which == "pass-cost":
        bench_pass_cost(args.repeats)
    else:
        resolution = tuple(int(v) for v in args.resolution.split("x"))
        names = list(SCENES) if args.scene == "all" else [args.scene]
        bench_equal_time(
            names,
            resolution,
            args.reference_spp,
            args.configs.split(","),
            [int(v) for v in args.uniform_spp.split(",")],
            [float(v) for v in args.thresholds.split(",")],
        )
    sys.stdout.flush()


if __name__ == "__main__":
    main()
