"""Textures benchmark: pyrt against Mitsuba 3 ``llvm_ad_rgb`` on a textured box (issue 17).

    python benchmarks/bench_textures.py [--spp 32] [--repeats 3] [--resolution 400x400]
    python benchmarks/bench_textures.py --write-scene DIR   # DIR/textured.json and its images,
        # for benchmarks/bench_ab.py (define, revision: --scenes DIR/textured.json)

SCENE below: an open-front box whose back wall, side walls and ceiling carry 512x512 image
textures (PNGs written by this script into a temporary directory: smooth value noise in three
tints and a checker image; sRGB-decoded, linear filtering, repeat), a floor with a procedural
checker (Cycles' 3D checker on generated coordinates, scale 6, which pyrt.compare exports as
Mitsuba's ``checkerboard`` with the to_uv that makes it equal), and a sphere whose material is
a mix of a diffuse and a mirror with its factor from a gray raw 512x512 noise image (Mitsuba:
``blendbsdf`` with that bitmap as its weight); a quad light under the ceiling, MIS path tracing
with 6 bounces (Mitsuba max_depth 7, the same Russian roulette). The ``plain`` variant is the
same scene with every texture replaced by a constant: the images' mean colors and the mix
factor's mean, so the cost of textures in each renderer shows.

Both renderers render each variant in the same run, each measurement in its own process, on
2 threads (POCL_MAX_PTHREAD_COUNT for PoCL, ``dr.set_thread_count`` for Dr.Jit), interleaved
(pyrt textured, Mitsuba textured, pyrt plain, Mitsuba plain, repeated), render time alone
(pyrt renders a warm-up sample first; Mitsuba renders once before the timed render, which
compiles its kernels or loads them from Dr.Jit's cache). Printed: samples per second of each
(best-of and median), the ratios pyrt / Mitsuba, and the image means of both with their
relative difference (the same scene: they agree within noise).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import statistics
import tempfile
from pathlib import Path

import numpy as np
import workers
from workers import LIBLLVM, time_mitsuba, time_pyrt

ROOT = Path(__file__).resolve().parent.parent
IMAGE_SIZE = 512
WALL_IMAGES = {"back": "back.png", "left": "left.png", "right": "right.png", "top": "top.png"}
FACTOR_IMAGE = "factor.png"


def wall(material: str, transform) -> dict:
    return {"type": "quad", "size": 2, "material": material, "transform": transform}


def image(filename: str) -> dict:
    return {"type": "image", "filename": filename}


SCENE = {
    "camera": {
        "transform": {"from": [0, 1, 3.6], "at": [0, 1, 0], "up": [0, 1, 0]},
        "vertical fov": 38,
        "resolution": [400, 400],
    },
    "background": 0,
    "integrator": {"type": "path tracer mis", "max bounces": 6},
    "materials": [
        {"name": "back", "type": "diffuse", "color": image("back.png")},
        {"name": "left", "type": "diffuse", "color": image("left.png")},
        {"name": "right", "type": "diffuse", "color": image("right.png")},
        {"name": "top", "type": "diffuse", "color": image("top.png")},
        {
            "name": "floor",
            "type": "diffuse",
            "color": {
                "type": "checker",
                "color1": [0.75, 0.72, 0.65],
                "color2": [0.12, 0.12, 0.14],
                "scale": 6,
            },
        },
        {"name": "matte", "type": "diffuse", "color": [0.2, 0.45, 0.8]},
        {"name": "mirror", "type": "metal", "color": [0.9, 0.85, 0.7], "roughness": 0},
        {
            "name": "sphere",
            "type": "mix",
            "a": "matte",
            "b": "mirror",
            "factor": {"type": "image", "filename": FACTOR_IMAGE, "raw": True},
        },
        {"name": "lamp", "type": "emission", "color": 14},
    ],
    "surfaces": [
        wall("floor", {"rotate": [-90, 1, 0, 0]}),
        wall("top", [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 2, 0]}]),
        wall("back", {"translate": [0, 1, -1]}),
        wall("left", [{"rotate": [90, 0, 1, 0]}, {"translate": [-1, 1, 0]}]),
        wall("right", [{"rotate": [-90, 0, 1, 0]}, {"translate": [1, 1, 0]}]),
        {
            "type": "sphere",
            "radius": 0.45,
            "material": "sphere",
            "transform": [{"rotate": [25, 1, 0, 0]}, {"translate": [0.25, 0.45, 0.1]}],
        },
        {
            "type": "quad",
            "size": 0.6,
            "material": "lamp",
            "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 1.98, 0]}],
        },
    ],
}


def value_noise(rng: np.random.Generator, cells: int) -> np.ndarray:
    """Smooth noise in [0, 1]: a cells x cells random grid, bilinearly upsampled to the image
    size (repeating, so the texture tiles)."""
    grid = rng.random((cells, cells))
    t = (np.arange(IMAGE_SIZE) + 0.5) * cells / IMAGE_SIZE - 0.5
    i0 = np.floor(t).astype(int)
    f = t - i0
    a, b = i0 % cells, (i0 + 1) % cells
    rows = grid[a] * (1 - f)[:, None] + grid[b] * f[:, None]
    return rows[:, a] * (1 - f)[None, :] + rows[:, b] * f[None, :]


def write_images(directory: Path) -> None:
    from PIL import Image

    rng = np.random.default_rng(17)
    tints = {"back": (0.8, 0.8, 0.8), "left": (0.85, 0.15, 0.1), "right": (0.15, 0.6, 0.2)}
    for name, tint in tints.items():
        n = 0.35 + 0.65 * (0.6 * value_noise(rng, 16) + 0.4 * value_noise(rng, 64))
        rgb = n[..., None] * np.array(tint)[None, None, :]
        Image.fromarray(np.round(255 * rgb).astype(np.uint8)).save(directory / WALL_IMAGES[name])
    ij = np.arange(IMAGE_SIZE) // 32
    checker = ((ij[:, None] + ij[None, :]) % 2).astype(np.float64)
    rgb = (0.25 + 0.5 * checker)[..., None] * np.array([0.9, 0.85, 0.7])[None, None, :]
    Image.fromarray(np.round(255 * rgb).astype(np.uint8)).save(directory / WALL_IMAGES["top"])
    factor = value_noise(rng, 8) > 0.5  # mirror patches on the sphere
    gray = np.where(factor, 0.85, 0.1) * 255
    Image.fromarray(np.round(gray).astype(np.uint8)).save(directory / FACTOR_IMAGE)


def plain_scene(directory: Path) -> dict:
    """SCENE with each texture replaced by its mean (images: the mean of the decoded texels;
    the checker: the mean of its colors; the factor image: its mean)."""
    from pyrt.jsonpath import Node
    from pyrt.textures import load_image

    data = copy.deepcopy(SCENE)
    for material in data["materials"]:
        for key in ("color", "factor"):
            texture = material.get(key)
            if not isinstance(texture, dict):
                continue
            if texture["type"] == "image":
                where = Node(texture["filename"], "<bench_textures>")
                texels = load_image(
                    directory / texture["filename"], texture.get("raw", False), where
                )
                mean = texels[..., :3].mean(axis=(0, 1))
                material[key] = float(mean[0]) if key == "factor" else [float(c) for c in mean]
            else:  # the checker
                mean = (np.array(texture["color1"]) + np.array(texture["color2"])) / 2
                material[key] = [float(c) for c in mean]
    return data


def load(variant: str, directory: Path, resolution: tuple[int, int]):
    from pyrt.jsonpath import Node
    from pyrt.scene import parse_scene

    data = SCENE if variant == "textured" else plain_scene(directory)
    scene = parse_scene(Node(json.loads(json.dumps(data)), "<bench_textures>"), directory)
    scene.camera.width, scene.camera.height = resolution
    return scene


def work_pyrt(variant: str, directory: Path, spp: int, seed: int, res: tuple[int, int]) -> dict:
    return time_pyrt(load(variant, directory, res), spp, seed)


def work_mitsuba(
    variant: str, directory: Path, spp: int, seed: int, res: tuple[int, int], threads: int
) -> dict:
    from pyrt.compare import mitsuba_scene_dict

    scene = load(variant, directory, res)
    return time_mitsuba(lambda mi: mitsuba_scene_dict(scene, spp, seed), spp, seed, res, threads)


BREAKDOWN = {
    "plain": (),
    "checker floor": ("floor",),
    "wall images": ("back", "left", "right", "top"),
    "mix factor": ("sphere",),
    "all (textured)": ("floor", "back", "left", "right", "top", "sphere"),
}


TEXEL_STORAGES = {"compact": True, "float": False}  # pyrt/texels.py formats; float32 RGBA


def breakdown(spp: int, repeats: int, res: tuple[int, int]) -> None:
    """pyrt alone, in this process: the plain scene with only some of its textures put back
    (BREAKDOWN), each with its images in pyrt/texels.py's compact formats and all as float32
    RGBA (TEXEL_STORAGES), each renderer built once, renders interleaved ``repeats`` times."""
    import pyrt
    from pyrt.flatten import flatten
    from pyrt.jsonpath import Node
    from pyrt.scene import parse_scene

    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory(prefix="bench_textures_") as tmp:
        directory = Path(tmp)
        write_images(directory)
        plain = plain_scene(directory)
        renderers, memory = {}, {}
        for name, keep in BREAKDOWN.items():
            data = copy.deepcopy(plain)
            for textured, material in zip(SCENE["materials"], data["materials"], strict=True):
                for key in ("color", "factor"):
                    if isinstance(textured.get(key), dict) and textured["name"] in keep:
                        material[key] = textured[key]
            scene = parse_scene(Node(data, "<bench_textures>"), directory)
            scene.camera.width, scene.camera.height = res
            for storage, compact in TEXEL_STORAGES.items():
                if not scene.textures.images and not compact:
                    continue  # no images: the same program either way
                flat = flatten(scene, compact_texels=compact)
                memory[name, storage] = flat.texture_memory["texels"]
                renderer = renderers[name, storage] = pyrt.Renderer(scene, flat=flat)
                renderer.render(spp=1, seed=repeats + 1)  # warm-up
        rates: dict[tuple[str, str], list[float]] = {key: [] for key in renderers}
        for k in range(repeats):
            for key, renderer in renderers.items():
                stats = renderer.render(spp=spp, seed=k).stats
                rates[key].append(stats.samples / stats.seconds / 1e6)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"pyrt alone, one process, {res[0]}x{res[1]}, {spp} spp, {repeats} interleaved repeats")
    base = statistics.median(rates["plain", "compact"])
    for (name, storage), values in rates.items():
        runs = ", ".join(f"{v:.3f}" for v in values)
        median = statistics.median(values)
        texels = memory[name, storage] / 2**20
        print(
            f"  {name:15s} {storage:8s} best {max(values):.3f}, median {median:.3f} Msamples/s "
            f"({runs}); {median / base:.2f}x plain; texels {texels:.2f} MiB"
        )
    for name in BREAKDOWN:
        if (name, "float") in rates:
            pairs = [
                c / f for c, f in zip(rates[name, "compact"], rates[name, "float"], strict=True)
            ]
            print(
                f"  {name:15s} compact / float: median of pairs {statistics.median(pairs):.3f}, "
                f"best-of {max(rates[name, 'compact']) / max(rates[name, 'float']):.3f}"
            )


def run_worker(args: list[str], env: dict[str, str]) -> dict:
    return workers.run_worker(__file__, args, env)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--spp", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--resolution", default="400x400")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--breakdown",
        action="store_true",
        help="pyrt alone: the cost of each group of textures (set POCL_MAX_PTHREAD_COUNT=2)",
    )
    parser.add_argument(
        "--write-scene",
        type=Path,
        metavar="DIR",
        help="write the textured scene (DIR/textured.json, 400x400) and its images, and stop",
    )
    parser.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    opts = parser.parse_args()
    w, h = (int(v) for v in opts.resolution.lower().split("x"))
    if opts.write_scene:
        opts.write_scene.mkdir(parents=True, exist_ok=True)
        write_images(opts.write_scene)
        (opts.write_scene / "textured.json").write_text(json.dumps(SCENE, indent=1))
        print(opts.write_scene / "textured.json")
        return
    if opts.breakdown:
        breakdown(opts.spp, opts.repeats, (w, h))
        return

    if opts.worker:
        kind, variant, directory = opts.worker[0], opts.worker[1], Path(opts.worker[2])
        spp, seed = int(opts.worker[3]), int(opts.worker[4])
        if kind == "pyrt":
            print(json.dumps(work_pyrt(variant, directory, spp, seed, (w, h))))
        else:
            print(json.dumps(work_mitsuba(variant, directory, spp, seed, (w, h), 2)))
        return

    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory(prefix="bench_textures_") as tmp:
        write_images(Path(tmp))
        runs: dict[tuple[str, str], list[dict]] = {}
        for _ in range(opts.repeats):  # interleaved, so load changes on the machine hit all
            for variant in ("textured", "plain"):
                args = [variant, tmp, str(opts.spp), str(opts.seed), "--resolution", f"{w}x{h}"]
                pyrt_env = {"POCL_MAX_PTHREAD_COUNT": "2"}
                runs.setdefault(("pyrt", variant), []).append(run_worker(["pyrt", *args], pyrt_env))
                mitsuba_env = {"DRJIT_LIBLLVM_PATH": LIBLLVM}
                runs.setdefault(("mitsuba", variant), []).append(
                    run_worker(["mitsuba", *args], mitsuba_env)
                )
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    first = runs[("pyrt", "textured")][0]
    print(f"scene: textured box at {w}x{h}, {opts.spp} spp, 6 bounces, {opts.repeats} repeats")
    print(f"device: {first['device']}; Mitsuba {runs[('mitsuba', 'textured')][0]['mitsuba']}")
    rates = {}
    for variant in ("textured", "plain"):
        print(f"{variant}:")
        for renderer in ("pyrt", "mitsuba"):
            rates[(renderer, variant)] = workers.summary(renderer, runs[(renderer, variant)])
        p = np.mean([r["image_mean"] for r in runs[("pyrt", variant)]], axis=0)
        m = np.mean([r["image_mean"] for r in runs[("mitsuba", variant)]], axis=0)
        diff = (p - m) / m
        print(
            f"  image means pyrt {np.round(p, 4).tolist()} Mitsuba {np.round(m, 4).tolist()} "
            f"(relative difference {', '.join(f'{d:+.2%}' for d in diff)})"
        )
        best = rates[("pyrt", variant)][0] / rates[("mitsuba", variant)][0]
        median = rates[("pyrt", variant)][1] / rates[("mitsuba", variant)][1]
        print(f"  ratio pyrt / Mitsuba: best-of {best:.2f}, median {median:.2f}")
    for renderer in ("pyrt", "mitsuba"):
        cost = rates[(renderer, "plain")][1] / rates[(renderer, "textured")][1]
        print(f"{renderer}: textured renders at {1 / cost:.2f}x the plain scene's rate (medians)")


if __name__ == "__main__":
    main()
