"""Whole-process time of ``pyrt render`` on a large mesh against Mitsuba 3, with and without the
scene cache (issue 16).

    python benchmarks/bench_whole_process.py [--triangles 1310000] [--resolution 320x240]
            [--spp 32] [--bounces 8] [--repeats 3] [--baseline TREE] [--no-bytecode]
    python benchmarks/bench_whole_process.py --scenes cornell_box,metals_spheres,bench_lights
    python benchmarks/bench_whole_process.py --cold [--scenes ...] [--baseline TREE] [--png]

The scene: a displaced sphere of --triangles triangles (pyrt.meshgen, written as binary PLY by
trimesh) over a diffuse floor under a quad light, path tracer with MIS. Each run is a fresh
process, timed from start to exit, both renderers on 2 threads, interleaved --repeats times:
- pyrt --no-cache: loads the PLY and builds the BVH every time;
- pyrt, warm scene cache: the entry written by a first (untimed) run is read;
- Mitsuba 3 llvm_ad_rgb: a script that loads the same PLY (Mitsuba's own loader), renders and
  writes an EXR.
pyrt's parts (scene load + build or cache read, kernel build, render) come from its summary
line. The kernel cache is warm for every pyrt run (its cold build is measured elsewhere).

--scenes A,B,...: instead, shipped scenes (``cornell_box``, ``metals_spheres``, ...) and
"bench_lights" (benchmarks/bench_lights.py's sphere + spot light scene, written as JSON), each
at --spp (their own resolution and bounces): ``pyrt render`` (warm kernel and scene caches, and
--no-cache) against a Mitsuba process that builds the same scene with pyrt.compare, renders
and writes an EXR. Mitsuba's time is the process's wall time less what its pyrt part took
(importing pyrt, loading the JSON, building the dictionary: printed by the process), so
Mitsuba is not charged for pyrt's loader; it does not parse a file of its own, which favours
it a little.

--cold: cold kernel builds instead, every pyrt run --no-cache with a PYRT_CACHE_DIR and
POCL_CACHE_DIR of its own: "fresh caches" empty ones (a fresh machine: the render program and
the BVH builder's program build cold), "new flags" copies of the caches a run with --aov albedo
left (the BVH builder's program cached, the render program of the scene's own flags cold: a
new kind of scene on a used machine). Mitsuba as above (its Dr.Jit kernel cache warm, which
favours it).

--png: pyrt writes a PNG (as the README's quick start does), not an EXR.

--baseline TREE: another pyrt source tree (e.g. ``git archive`` of an older commit) timed the
same two ways in the same rounds, as the reference of a change; the times of this tree are
then also given as ratios against it.

Python's bytecode: an installed package has its modules compiled (pip does it, and so does the
first import of a writable tree), so every process here writes and reads its bytecode in a
folder of the run (PYTHONPYCACHEPREFIX, PYTHONDONTWRITEBYTECODE unset; the untimed first runs
fill it). --no-bytecode keeps the caller's environment instead: where PYTHONDONTWRITEBYTECODE
is set, every run then compiles pyrt's modules again (about 0.2 s).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LIBLLVM = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"

MITSUBA_SCRIPT = """
import sys, mitsuba as mi
mi.set_variant("llvm_ad_rgb")
folder, width, height, spp, bounces = sys.argv[1], *map(int, sys.argv[2:6])
scene = mi.load_dict({
    "type": "scene",
    "integrator": {"type": "path", "max_depth": bounces + 1},
    "sensor": {"type": "perspective", "fov": 40, "fov_axis": "y",
               "to_world": mi.ScalarTransform4f().look_at(origin=[0, -3.6, 1.2], target=[0, 0, 0],
                                                          up=[0, 0, 1]),
               "film": {"type": "hdrfilm", "width": width, "height": height},
               "sampler": {"type": "independent", "sample_count": spp}},
    "mesh": {"type": "ply", "filename": folder + "/sphere.ply",
             "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.6}}},
    "floor": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, 0, -1.2])
              @ mi.ScalarTransform4f().scale(6),
              "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}}},
    "light": {"type": "rectangle", "to_world": mi.ScalarTransform4f().translate([0, 0, 3])
              @ mi.ScalarTransform4f().rotate([1, 0, 0], 180) @ mi.ScalarTransform4f().scale(1),
              "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 8}}},
})
image = mi.render(scene)
mi.util.write_bitmap(folder + "/mitsuba.exr", image)
"""

# Mitsuba renders a pyrt scene through pyrt.compare; the time its pyrt part takes (import,
# JSON loading, the dictionary) is printed, to be taken off the process's wall time.
MITSUBA_FROM_PYRT = """
import sys, time
import mitsuba as mi
mi.set_variant("llvm_ad_rgb")
start = time.perf_counter()
from pyrt.compare import mitsuba_scene_dict
from pyrt.scene import load_scene
description = mitsuba_scene_dict(load_scene(sys.argv[1]), int(sys.argv[2]), 0)
print(f"pyrt part {time.perf_counter() - start:.4f} s", file=sys.stderr)
image = mi.render(mi.load_dict(description))
mi.util.write_bitmap(sys.argv[3], image)
"""
PYRT_PART = re.compile(r"pyrt part ([\d.]+) s")


def write_scene(folder: Path, triangles: int, width: int, height: int, spp: int, bounces: int):
    import trimesh

    from pyrt import meshgen

    mesh = meshgen.displaced_sphere(triangles)
    shape = trimesh.Trimesh(
        mesh.positions, mesh.indices, vertex_normals=mesh.normals, process=False
    )
    shape.export(folder / "sphere.ply", encoding="binary")
    scene = {
        "camera": {
            "transform": {"from": [0, -3.6, 1.2], "at": [0, 0, 0], "up": [0, 0, 1]},
            "vertical fov": 40,
            "resolution": [width, height],
        },
        "sampler": {"type": "independent", "samples": spp},
        "integrator": {"type": "path tracer mis", "max bounces": bounces},
        "background": 0,
        "materials": [
            {"name": "grey", "type": "diffuse", "color": 0.6},
            {"name": "floor", "type": "diffuse", "color": 0.5},
            {"name": "lamp", "type": "emission", "color": 8},
        ],
        "surfaces": [
            {"type": "mesh", "filename": "sphere.ply", "material": "grey"},
            {"type": "quad", "size": 12, "material": "floor",
             "transform": [{"translate": [0, 0, -1.2]}]},
            {"type": "quad", "size": 2, "material": "lamp",
             "transform": [{"rotate": [180, 1, 0, 0]}, {"translate": [0, 0, 3]}]},
        ],
    }  # fmt: skip
    (folder / "scene.json").write_text(json.dumps(scene))
    (folder / "mitsuba_run.py").write_text(MITSUBA_SCRIPT)


FRESH_CACHES = "PYRT_BENCH_FRESH_CACHES"  # in a case's environment: --cold's empty caches
SEED_CACHES = "PYRT_BENCH_SEED_CACHES"  # ... or copies of the caches in this folder


def timed(command: list[str], env: dict, folder: Path) -> tuple[float, str]:
    """Run in the scene's folder: ``python -m`` puts the working folder first on sys.path, and
    there it holds no pyrt, so PYTHONPATH (or the installed package) decides which one runs."""
    with tempfile.TemporaryDirectory(dir=folder) as caches:
        if env.get(FRESH_CACHES):
            if env.get(SEED_CACHES):
                shutil.copytree(env[SEED_CACHES], caches, dirs_exist_ok=True)
            env = dict(env, PYRT_CACHE_DIR=f"{caches}/pyrt", POCL_CACHE_DIR=f"{caches}/pocl")
        start = time.perf_counter()
        done = subprocess.run(command, env=env, capture_output=True, text=True, cwd=folder)
        seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{command[0]} failed: {done.stderr.strip()[-400:]}")
    return seconds, done.stderr


PARTS = re.compile(r"in ([\d.]+) s: .* scene ([\d.]+) s( \(cached\))?; kernel build ([\d.]+) s")


def environment(folder: Path, keep_bytecode_settings: bool) -> dict:
    """Both renderers on 2 threads; pyrt's caches where the user's are; bytecode in the run's
    folder (see the module's docstring)."""
    env = dict(os.environ, POCL_MAX_PTHREAD_COUNT="2", DRJIT_NUM_THREADS="2", CI="1")
    env.setdefault("DRJIT_LIBLLVM_PATH", LIBLLVM)
    env["PYRT_CACHE_DIR"] = os.environ.get("PYRT_CACHE_DIR", str(Path.home() / ".cache/pyrt"))
    if not keep_bytecode_settings:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(folder / "bytecode")
    return env


def pyrt_cases(
    command: list[str], trees: dict[str, dict], folder: Path, cold: bool = False
) -> list[tuple]:
    """--no-cache and warm scene cache runs of each tree, after an untimed run that fills the
    kernel and scene caches (and the bytecode); with ``cold``, --no-cache runs on empty caches
    and on caches without the scene's render program (the module's docstring)."""
    cases = []
    for tree, tree_env in trees.items():
        timed(command, tree_env, folder)
        if cold:
            fresh = dict(tree_env, **{FRESH_CACHES: "1"})
            seed = folder / f"seed caches {tree}"
            seeded = dict(fresh, **{SEED_CACHES: str(seed)})
            seed_env = dict(tree_env, PYRT_CACHE_DIR=f"{seed}/pyrt", POCL_CACHE_DIR=f"{seed}/pocl")
            seed_run = ["--no-cache", "--aov", "albedo", "-o", str(folder / "seed.exr")]
            timed(command + seed_run, seed_env, folder)
            for name, env in (("fresh caches", fresh), ("new flags", seeded)):
                cases.append((f"{tree} {name}", command + ["--no-cache"], env))
            continue
        cases.append((f"{tree} --no-cache", command + ["--no-cache"], tree_env))
        cases.append((f"{tree} (warm scene cache)", command, tree_env))
    return cases


def against_mitsuba(
    pyrt: list[str], mitsuba: list[str], trees: dict, repeats: int, folder: Path, cold=False
):
    """pyrt's cases for every tree and Mitsuba's, each warmed once (Dr.Jit's kernel cache too),
    then timed interleaved."""
    cases = pyrt_cases(pyrt, trees, folder, cold)
    timed(mitsuba, trees["pyrt"], folder)
    cases.append(("mitsuba", mitsuba, trees["pyrt"]))
    return run_interleaved(cases, repeats, folder)


def run_interleaved(cases: list[tuple], repeats: int, folder: Path):
    """Every case once per round, --repeats rounds: wall times, pyrt's parts (scene, kernel
    build, render) from its summary line, and Mitsuba's pyrt part where it prints one."""
    runs: dict[str, list[float]] = {name: [] for name, _, _ in cases}
    parts: dict[str, list] = {name: [] for name, _, _ in cases if name != "mitsuba"}
    for _ in range(repeats):
        for name, command, case_env in cases:
            seconds, err = timed(command, case_env, folder)
            pyrt_part = PYRT_PART.search(err) if name == "mitsuba" else None
            runs[name].append(seconds - (float(pyrt_part.group(1)) if pyrt_part else 0.0))
            match = PARTS.search(err)
            if name in parts and match:
                render, scene_s, _, build = (match.group(i) for i in range(1, 5))
                parts[name].append((float(scene_s), float(build), float(render)))
    return runs, parts


def report(runs: dict, parts: dict, baseline: bool) -> None:
    mitsuba_time = statistics.median(runs["mitsuba"])
    for name, values in runs.items():
        median = statistics.median(values)
        text = f"{name:28s} {median:6.2f} s  Mitsuba/this {mitsuba_time / median:.2f}"
        if parts.get(name):
            scene_s, build, render = (
                statistics.median(p[i] for p in parts[name]) for i in range(3)
            )
            text += f"  (scene {scene_s:.2f} s, kernel build {build:.2f} s, render {render:.2f} s)"
        if baseline and name.startswith("pyrt"):
            reference = statistics.median(runs[name.replace("pyrt", "baseline", 1)])
            text += f"  baseline/this {reference / median:.2f}"
        print(text)


def scene_file(name: str, folder: Path) -> Path:
    """A shipped scene's file, or bench_lights's scene written into the run's folder."""
    if name != "bench_lights":
        return ROOT / "scenes" / f"{name}.json"
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import bench_lights

    path = folder / "bench_lights.json"
    data = bench_lights.base_scene(bench_lights.mitsuba_lights(), (320, 240))
    path.write_text(json.dumps(data))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--triangles", type=int, default=1_310_000)
    parser.add_argument("--resolution", default="320x240")
    parser.add_argument("--spp", type=int, default=32)
    parser.add_argument("--bounces", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenes", help="shipped scenes or bench_lights, instead of the mesh")
    parser.add_argument("--baseline", help="another pyrt source tree, timed the same way")
    parser.add_argument("--cold", action="store_true", help="empty kernel caches every run")
    parser.add_argument("--png", action="store_true", help="pyrt writes PNG, not EXR")
    parser.add_argument(
        "--no-bytecode", action="store_true", help="keep the environment's bytecode settings"
    )
    args = parser.parse_args()
    width, height = (int(v) for v in args.resolution.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        env = environment(folder, args.no_bytecode)
        trees = {"pyrt": env}
        if args.baseline:
            trees["baseline"] = dict(env, PYTHONPATH=str(Path(args.baseline).resolve()))
        output = ["-o", str(folder / ("p.png" if args.png else "p.exr")), "--no-progress"]
        if args.scenes:
            (folder / "mitsuba_run.py").write_text(MITSUBA_FROM_PYRT)
            for name in args.scenes.split(","):
                scene = str(scene_file(name, folder))
                pyrt = [sys.executable, "-m", "pyrt.cli", "render", scene, "--spp"]
                pyrt += [str(args.spp), *output]
                mitsuba = [sys.executable, str(folder / "mitsuba_run.py"), scene]
                mitsuba += [str(args.spp), str(folder / "mitsuba.exr")]
                runs, parts = against_mitsuba(pyrt, mitsuba, trees, args.repeats, folder, args.cold)
                print(f"{name}, {args.spp} spp (Mitsuba: less its pyrt part)")
                report(runs, parts, bool(args.baseline))
            return
        write_scene(folder, args.triangles, width, height, args.spp, args.bounces)
        scene = str(folder / "scene.json")
        pyrt = [sys.executable, "-m", "pyrt.cli", "render", scene, *output]
        mitsuba = [sys.executable, str(folder / "mitsuba_run.py"), str(folder)]
        mitsuba += [str(v) for v in (width, height, args.spp, args.bounces)]
        runs, parts = against_mitsuba(pyrt, mitsuba, trees, args.repeats, folder, args.cold)
    print(f"{args.triangles} triangles, {width}x{height}, {args.spp} spp, {args.bounces} bounces")
    report(runs, parts, bool(args.baseline))


if __name__ == "__main__":
    main()
