"""In-process A/B comparisons of pyrt's own design choices, for numbers that do not drift with
the machine's load: both variants are built in one process and their runs interleaved (best
of --repeats), so a ratio compares like with like.

    python benchmarks/bench_ab.py packets [--spp 8] [--repeats 4]
        the packet path tracer (kernels/packet.cl) against the scalar one-path-per-work-item
        tracer on the shipped scenes of analytic shapes (pyrt.flatten.PACKET_MAX_SHAPES = 0
        turns packets off)
    python benchmarks/bench_ab.py packet-limit [--shapes 16,32,64,128] [--spp 8] [--repeats 3]
        the same on generated scenes of N shapes (spheres on a floor under a quad light), to
        place pyrt.flatten.PACKET_MAX_SHAPES: the packet tracer tests every shape, the scalar
        one culls with the BVH
    python benchmarks/bench_ab.py bvh-width [--sizes 2000,20000,200000,1000000] [--repeats 7]
        4-wide against 8-wide BVH nodes (pyrt.bvh.NARROW against pyrt.bvh.MESH, the tree meshes
        get), incoherent closest-hit rays inside displaced-sphere meshes (as bench_meshes.py)
    python benchmarks/bench_ab.py families [--scenes cornell_diffuse,...] [--spp 8] [--repeats 5]
        the three traversal families on the scenes that take packets (the shipped ones and
        benchmarks/bench_lights.py's sphere + spot light scene, "bench_lights"): packets
        (kernels/packet.cl), bundles (kernels/bundle.cl) and one ray a work item, each a
        program of its own in one process, runs interleaved, with the largest pixel
        difference to the packets' image
    python benchmarks/bench_ab.py define NAME [--scenes cornell_diffuse] [--spp 8] [--repeats 5]
        a kernel change behind a temporary preprocessor define: the scenes rendered by
        programs built with and without -DNAME, with the largest pixel difference (scenes:
        shipped ones, or "bench_lights")
    python benchmarks/bench_ab.py revision REV [--scenes cornell_box] [--spp 16] [--repeats 5]
        this tree against git revision REV (checked out in a temporary worktree): each run a
        fresh process per side, interleaved, timing the render alone (kernels cached), per wall
        and per CPU second, with the largest pixel difference of the two images, their means
        and the mean of their difference with its standard error (scenes: shipped ones, or
        "bench_lights")
    python benchmarks/bench_ab.py trees [--scenes large_mesh] [--spp 32] [--repeats 8]
        the render through each tree the builders make of a scene, in one process, runs
        interleaved (each round in another order): the device build's greedy collapse (the
        default), its least-SAH collapse (pyrt.bvh_device.SAH_COLLAPSE) and the numpy
        binned-SAH build (pyrt.bvh.DEFAULT_METHOD "numpy"); best and median Msamples per
        wall and per CPU second, medians of each round's ratio to the greedy tree, image means
        and largest pixel difference, and each tree's node count and flatten time (one run);
        with --node-costs 4,3,6 instead the default build at each SAH node cost of bvh.MESH
        (leaf fill), against the first

The scene "large_mesh" (define and revision) is benchmarks/bench_whole_process.py's scene: a
displaced sphere of 1.31M triangles over a floor under a quad light, 320x240, 8 bounces,
written once per run into a temporary folder (generating it takes a few seconds).
"""

from __future__ import annotations

import argparse
import atexit
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyopencl as cl
import workers  # benchmarks/workers.py (this script's folder is on sys.path)

import pyrt
from pyrt import bvh, meshgen
from pyrt import flatten as flatten_module
from pyrt.device import DeviceScene, choose_device
from pyrt.program import build_program
from pyrt.scene import Scene

SCENES = Path(__file__).resolve().parent.parent / "scenes"
PACKET_SCENES = ["cornell_diffuse", "cornell_box", "metals_spheres", "lights_spot"]


def spheres_scene(shapes: int) -> Scene:
    """A floor, a quad light and shapes - 2 random diffuse spheres, 320x240."""
    from pyrt.jsonpath import Node
    from pyrt.scene import parse_scene

    rng = np.random.default_rng(1)
    surfaces = [
        {"type": "quad", "size": 20, "transform": [{"rotate": [-90, 1, 0, 0]}], "material": "grey"},
        {
            "type": "quad",
            "size": 2,
            "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 6, 0]}],
            "material": "lamp",
        },
    ]
    for _ in range(shapes - 2):
        x, z = rng.uniform(-5, 5, 2)
        r = float(rng.uniform(0.2, 0.6))
        surfaces.append(
            {"type": "sphere", "radius": r, "transform": {"translate": [float(x), r, float(z)]}}
        )
        surfaces[-1]["material"] = "grey"
    data = {
        "camera": {
            "transform": {"from": [0, 4, 12], "at": [0, 0.5, 0], "up": [0, 1, 0]},
            "vertical fov": 40,
            "resolution": [320, 240],
        },
        "integrator": {"type": "path tracer mis", "max bounces": 8, "russian roulette": True},
        "materials": [
            {"name": "grey", "type": "diffuse", "color": 0.6},
            {"name": "lamp", "type": "emission", "color": 20},
        ],
        "surfaces": surfaces,
    }
    return parse_scene(Node(data, f"<{shapes} shapes>"), Path("."))


def ab_packets(spp: int, repeats: int, scenes: dict | None = None) -> None:
    print(f"== packet against scalar path tracer, {spp} spp, best of {repeats} ==")
    default_limit = flatten_module.PACKET_MAX_SHAPES
    if scenes is None:
        scenes = {name: pyrt.load_scene(SCENES / f"{name}.json") for name in PACKET_SCENES}
    for name, scene in scenes.items():
        renderers = {}
        # a packet limit above the scene's shape count, so that every scene takes packets
        for variant, limit in (("scalar", 0), ("packet", max(default_limit, 10**6))):
            flatten_module.PACKET_MAX_SHAPES = limit
            renderer = pyrt.Renderer(scene)
            renderer.render(spp=1, seed=9)  # first launch
            renderers[variant] = renderer
        flatten_module.PACKET_MAX_SHAPES = default_limit
        best = dict.fromkeys(renderers, 0.0)
        means = {}
        for _ in range(repeats):
            for variant, renderer in renderers.items():
                result = renderer.render(spp=spp, seed=0)
                rate = result.stats.samples / result.stats.seconds / 1e6
                best[variant] = max(best[variant], rate)
                means[variant] = float(result.image.mean())
        print(
            f"{name:16s} scalar {best['scalar']:6.3f}  packet {best['packet']:6.3f} Msamples/s"
            f"  ratio {best['packet'] / best['scalar']:.2f}  (image means "
            f"{means['scalar']:.5f} / {means['packet']:.5f})",
            flush=True,
        )


_LARGE_MESH: list[Path] = []


def large_mesh_file() -> Path:
    """benchmarks/bench_whole_process.py's 1.31M-triangle scene, written once into a temporary
    folder (removed at exit)."""
    if not _LARGE_MESH:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import bench_whole_process

        folder = Path(tempfile.mkdtemp(prefix="pyrt-large-mesh-"))
        atexit.register(shutil.rmtree, folder, True)
        bench_whole_process.write_scene(folder, 1_310_000, 320, 240, 32, 8)
        _LARGE_MESH.append(folder / "scene.json")
    return _LARGE_MESH[0]


def packet_scene(name: str) -> Scene:
    """A shipped scene, "large_mesh" (large_mesh_file), a scene file (a path ending in .json),
    or "bench_lights": benchmarks/bench_lights.py's sphere + spot light scene at 320x240."""
    if name == "large_mesh":
        name = str(large_mesh_file())
    if name.endswith(".json"):
        return pyrt.load_scene(name)
    if name != "bench_lights":
        return pyrt.load_scene(SCENES / f"{name}.json")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_lights

    return bench_lights.load(bench_lights.base_scene(bench_lights.mitsuba_lights(), (320, 240)))


def family_flat(scene: Scene, family: str) -> flatten_module.FlatScene:
    """The scene flattened for one traversal family: "packets", "bundles" or "one ray"."""
    flat = flatten_module.flatten(scene)
    flat.flags = set(flat.flags) - {"PACKET_PATHS", "RAY_BUNDLES"}
    flat.defines = {k: v for k, v in flat.defines.items() if k != "PACKET_LANES"}
    if family == "packets":
        flat.flags.add("PACKET_PATHS")
        flat.defines["PACKET_LANES"] = flatten_module.PACKET_LANES
    elif family == "bundles":
        flat.flags.add("RAY_BUNDLES")
    return flat


def ab_families(scene_names: list[str], spp: int, repeats: int) -> None:
    print(f"== packets, bundles and one ray a work item, {spp} spp, best of {repeats} ==")
    families = ("packets", "bundles", "one ray")
    for scene_name in scene_names:
        scene = packet_scene(scene_name)
        renderers = {}
        for family in families:
            renderer = pyrt.Renderer(scene, flat=family_flat(scene, family))
            renderer.render(spp=1, seed=9)  # first launch
            renderers[family] = renderer
        best = dict.fromkeys(families, 0.0)
        best_cpu = dict.fromkeys(families, 0.0)
        images = {}
        for repeat in range(repeats):
            order = list(renderers.items())
            for family, renderer in order if repeat % 2 else order[::-1]:
                cpu0 = time.process_time()
                result = renderer.render(spp=spp, seed=0)
                cpu = time.process_time() - cpu0
                best[family] = max(best[family], result.stats.samples / result.stats.seconds)
                best_cpu[family] = max(best_cpu[family], result.stats.samples / cpu)
                images[family] = result.image
        parts = [
            f"{family} {best[family] / 1e6:6.3f} ({best_cpu[family] / 1e6:6.3f} per CPU s, "
            f"{best_cpu[family] / best_cpu['packets']:.3f}x; largest pixel difference "
            f"{float(np.abs(images[family] - images['packets']).max()):.1e})"
            for family in families
        ]
        print(f"{scene_name:16s} Msamples/s: " + ", ".join(parts), flush=True)


def ab_define(name: str, scene_names: list[str], spp: int, repeats: int) -> None:
    print(f"== -D{name} against without, {spp} spp, best of {repeats} ==")
    for scene_name in scene_names:
        scene = packet_scene(scene_name)
        renderers = {}
        for variant in ("without", "with"):
            flat = flatten_module.flatten(scene)
            if variant == "with":
                flat.defines = {**flat.defines, name: 1}
            renderer = pyrt.Renderer(scene, flat=flat)
            renderer.render(spp=1, seed=9)  # first launch
            renderers[variant] = renderer
        # wall time and the process's CPU time (PoCL's threads included), best of each: CPU
        # time hardly moves when another job shares the cores, wall time does
        best = dict.fromkeys(renderers, 0.0)
        best_cpu = dict.fromkeys(renderers, 0.0)
        images = {}
        pair_ratios = []  # with / without of back-to-back runs, which drift alike
        for repeat in range(repeats):
            order = list(renderers.items())
            rate = {}
            for variant, renderer in order if repeat % 2 else order[::-1]:
                cpu0 = time.process_time()
                result = renderer.render(spp=spp, seed=0)
                cpu = time.process_time() - cpu0
                rate[variant] = result.stats.samples / result.stats.seconds
                best[variant] = max(best[variant], rate[variant])
                best_cpu[variant] = max(best_cpu[variant], result.stats.samples / cpu)
                images[variant] = result.image
            pair_ratios.append(rate["with"] / rate["without"])
        diff = float(np.abs(images["with"] - images["without"]).max())
        print(
            f"{scene_name:16s} without {best['without'] / 1e6:6.3f}  with "
            f"{best['with'] / 1e6:6.3f} Msamples/s, ratio {best['with'] / best['without']:.3f}"
            f"; per CPU s {best_cpu['with'] / best_cpu['without']:.3f}; median of pairs "
            f"{float(np.median(pair_ratios)):.3f}  (image means "
            f"{images['without'].mean():.6f} / {images['with'].mean():.6f}, largest pixel "
            f"difference {diff:.2e})",
            flush=True,
        )


# bench_ab.py trees: how flatten builds each tree (bvh.DEFAULT_METHOD, bvh_device.SAH_COLLAPSE)
TREE_VARIANTS = {"greedy": ("auto", False), "least_sah": ("auto", True), "numpy": ("numpy", False)}


def node_cost_variants(costs: list[float]) -> dict[str, tuple[str, bool, float]]:
    """bench_ab.py trees --node-costs: the default build with bvh.MESH's SAH node cost (its
    traversal_cost, which sets how full the leaves get) at each of `costs`, the first the
    reference."""
    return {f"node cost {c:g}": ("auto", False, c) for c in costs}


def ab_trees(
    scene_names: list[str], spp: int, repeats: int, node_costs: list[float] | None = None
) -> None:
    from pyrt import bvh_device

    variants = (
        node_cost_variants(node_costs)
        if node_costs
        else {name: (*how, bvh.MESH.traversal_cost) for name, how in TREE_VARIANTS.items()}
    )
    reference = next(iter(variants))
    mesh_shape = bvh.MESH

    print(f"== the render through each tree, {spp} spp, {repeats} rounds ==")
    method, least_sah = bvh.DEFAULT_METHOD, bvh_device.SAH_COLLAPSE
    for scene_name in scene_names:
        scene = packet_scene(scene_name)
        renderers = {}
        for variant, (build, sah, node_cost) in variants.items():
            bvh.DEFAULT_METHOD, bvh_device.SAH_COLLAPSE = build, sah
            bvh.MESH = dataclasses.replace(mesh_shape, traversal_cost=node_cost)
            try:
                start = time.perf_counter()
                flat = flatten_module.flatten(scene)
                seconds = time.perf_counter() - start
            finally:
                bvh.DEFAULT_METHOD, bvh_device.SAH_COLLAPSE = method, least_sah
                bvh.MESH = mesh_shape
            print(
                f"{scene_name} {variant:12s}: {len(flat.bvh.nodes)} wide nodes, "
                f"{flat.bvh.leaf_count} leaves, stack bound {flat.bvh.stack_bound}, flatten "
                f"{seconds:.3f} s",
                flush=True,
            )
            renderer = pyrt.Renderer(scene, flat=flat)
            renderer.render(spp=1, seed=9)  # first launch
            renderers[variant] = renderer
        rates: dict[str, list[float]] = {v: [] for v in renderers}
        cpu_rates: dict[str, list[float]] = {v: [] for v in renderers}
        images = {}
        names = list(renderers)
        for repeat in range(repeats):
            # each round in another order: the first run of a round is not always the same tree
            order = names[repeat % len(names) :] + names[: repeat % len(names)]
            for variant in order if repeat % 2 == 0 else order[::-1]:
                cpu0 = time.process_time()
                result = renderers[variant].render(spp=spp, seed=0)
                cpu = time.process_time() - cpu0
                rates[variant].append(result.stats.samples / result.stats.seconds / 1e6)
                cpu_rates[variant].append(result.stats.samples / cpu / 1e6)
                images[variant] = result.image.astype(np.float64)
        for variant in names:
            pairs = np.array(rates[variant]) / np.array(rates[reference])
            cpu_pairs = np.array(cpu_rates[variant]) / np.array(cpu_rates[reference])
            difference = images[variant] - images[reference]
            print(
                f"{scene_name} {variant:12s}: Msamples/s best {max(rates[variant]):.3f} median "
                f"{np.median(rates[variant]):.3f}, per CPU s best {max(cpu_rates[variant]):.3f}"
                f" median {np.median(cpu_rates[variant]):.3f}; against {reference} median of rounds"
                f" {np.median(pairs):.3f}, per CPU s {np.median(cpu_pairs):.3f}; image mean "
                f"{images[variant].mean():.6f} (difference {difference.mean():.2e} +- "
                f"{difference.std() / np.sqrt(difference.size):.1e}, largest pixel "
                f"{np.abs(difference).max():.2e})",
                flush=True,
            )
        print(json.dumps({"scene": scene_name, "msamples_per_s": rates, "per_cpu_s": cpu_rates}))


def ab_bvh_width(sizes: list[int], repeats: int, rays: int = 500_000) -> None:
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_meshes import mesh_scene

    print(f"== 4- against 8-wide BVH nodes, {rays} incoherent rays, best of {repeats} ==")
    device = choose_device(None)
    ctx = cl.Context([device])
    queue = cl.CommandQueue(ctx)
    mf = cl.mem_flags
    default_from = bvh.WIDE_FROM
    for triangles in sizes:
        g = meshgen.displaced_sphere(triangles, seed=1)
        rng = np.random.default_rng(7)
        lo, hi = g.positions.min(axis=0), g.positions.max(axis=0)
        origins = rng.uniform(lo, hi, size=(rays, 3)).astype(np.float32)
        dirs = rng.normal(size=(rays, 3))
        dirs = (dirs / np.linalg.norm(dirs, axis=1, keepdims=True)).astype(np.float32)
        ray_bufs = [
            cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=a) for a in (origins, dirs)
        ]
        variants = {}
        for width, wide_from in ((4, 10**12), (8, 0)):
            bvh.WIDE_FROM = wide_from
            flat = flatten_module.flatten(mesh_scene(g))
            program = build_program(
                ctx, device, set(flat.flags) | {"TEST_KERNELS"}, flat.defines
            ).program
            scene = DeviceScene.upload(ctx, flat)
            outs = [cl.Buffer(ctx, mf.WRITE_ONLY, rays * s) for s in (4, 4, 8)]
            kernel = cl.Kernel(program, "trace_rays")
            kernel.set_args(*scene.args, *ray_bufs, np.int32(rays), np.int32(0), *outs)
            # the scene's buffers must outlive the kernel's use of them
            variants[width] = (kernel, scene, outs, flat.bvh.nodes.nbytes / len(g.indices))
        bvh.WIDE_FROM = default_from
        best = dict.fromkeys(variants, np.inf)
        for _ in range(repeats):
            for width, (kernel, *_rest) in variants.items():
                start = time.perf_counter()
                cl.enqueue_nd_range_kernel(queue, kernel, (rays,), None)
                queue.finish()
                best[width] = min(best[width], time.perf_counter() - start)
        hits = {}
        for width, (_k, _s, outs, _b) in variants.items():
            t = np.empty(rays, dtype=np.float32)
            cl.enqueue_copy(queue, t, outs[0])
            hits[width] = t
        same = np.array_equal(hits[4], hits[8])
        print(
            f"{len(g.indices):>8} triangles: 4-wide {rays / best[4] / 1e6:5.2f} Mrays/s "
            f"({variants[4][3]:.1f} B/tri of nodes), 8-wide {rays / best[8] / 1e6:5.2f} "
            f"({variants[8][3]:.1f} B/tri); 8/4 {best[4] / best[8]:.3f}; same hits: {same}",
            flush=True,
        )


# Run in a fresh interpreter inside one side's tree: render a shipped scene (or bench_lights's
# sphere + spot light scene), print the render's Msamples/s per wall and per CPU second (after
# a warm-up render that builds or loads the kernels) and save the image.
_REVISION_RUN = """
import sys, time, numpy as np, pyrt
name, spp = sys.argv[1], int(sys.argv[2])
if name == "bench_lights":
    sys.path.insert(0, "benchmarks")
    import bench_lights
    scene = bench_lights.load(bench_lights.base_scene(bench_lights.mitsuba_lights(), (320, 240)))
elif name.endswith(".json"):
    scene = pyrt.load_scene(name)
else:
    scene = pyrt.load_scene(f"scenes/{name}.json")
renderer = pyrt.Renderer(scene)
renderer.render(spp=1, seed=1)
start, cpu = time.perf_counter(), time.process_time()
result = renderer.render(spp=spp, seed=1)
seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
np.save(sys.argv[3], result.image)
samples = scene.camera.width * scene.camera.height * spp
print(samples / seconds / 1e6, samples / cpu / 1e6)
"""


def ab_revision(revision: str, scene_names: list[str], spp: int, repeats: int) -> None:
    here = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        with workers.revision_worktree(revision, Path(tmp) / "base") as base:
            for name in scene_names:
                scene_arg = str(large_mesh_file()) if name == "large_mesh" else name
                rates: dict[str, list[float]] = {"this tree": [], revision: []}
                cpu_rates: dict[str, list[float]] = {"this tree": [], revision: []}
                images = {}
                for _ in range(repeats):
                    for side, root in (("this tree", here), (revision, base)):
                        out = Path(tmp) / f"{len(images)}.npy"
                        run = subprocess.run(
                            [sys.executable, "-c", _REVISION_RUN, scene_arg, str(spp), str(out)],
                            cwd=root,
                            env={**os.environ, "PYTHONPATH": str(root)},
                            check=True,
                            capture_output=True,
                            text=True,
                        )
                        wall_rate, cpu_rate = run.stdout.split()[-2:]
                        rates[side].append(float(wall_rate))
                        cpu_rates[side].append(float(cpu_rate))
                        images[side] = np.load(out)
                difference = (images["this tree"] - images[revision]).astype(np.float64)
                diff = float(np.abs(difference).max())
                # a different tree moves hits by rounding, so paths and pixels differ: the
                # images' means must still agree within the standard error of their difference
                mean_difference = float(difference.mean())
                mean_difference_se = float(difference.std() / np.sqrt(difference.size))
                best = {side: max(r) for side, r in rates.items()}
                best_cpu = {side: max(r) for side, r in cpu_rates.items()}
                print(
                    json.dumps(
                        {
                            "scene": name,
                            "spp": spp,
                            "msamples_per_s": rates,
                            "best": best,
                            "ratio_best": best["this tree"] / best[revision],
                            "msamples_per_cpu_s": cpu_rates,
                            "ratio_best_per_cpu_s": best_cpu["this tree"] / best_cpu[revision],
                            "max_pixel_difference": diff,
                            "image_means": {
                                side: float(image.astype(np.float64).mean())
                                for side, image in images.items()
                            },
                            "mean_difference": mean_difference,
                            "mean_difference_se": mean_difference_se,
                        }
                    )
                )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "which",
        choices=["packets", "families", "packet-limit", "bvh-width", "define", "revision", "trees"],
    )
    parser.add_argument(
        "name", nargs="?", help="define: the preprocessor name; revision: the git revision"
    )
    parser.add_argument("--scenes", default="cornell_diffuse")
    parser.add_argument("--shapes", default="16,32,64,128")
    parser.add_argument("--spp", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--sizes", default="2000,20000,200000,1000000")
    parser.add_argument("--node-costs", help="trees: bvh.MESH SAH node costs, e.g. 4,3,6")
    args = parser.parse_args()
    if args.which == "packets":
        ab_packets(args.spp, args.repeats or 4)
    elif args.which == "families":
        ab_families(args.scenes.split(","), args.spp, args.repeats or 5)
    elif args.which == "packet-limit":
        counts = [int(n) for n in args.shapes.split(",")]
        ab_packets(args.spp, args.repeats or 3, {f"{n} shapes": spheres_scene(n) for n in counts})
    elif args.which == "revision":
        if not args.name:
            parser.error("revision needs the git REV to compare with")
        ab_revision(args.name, args.scenes.split(","), args.spp, args.repeats or 5)
    elif args.which == "trees":
        scenes = "large_mesh" if args.scenes == "cornell_diffuse" else args.scenes
        costs = [float(c) for c in args.node_costs.split(",")] if args.node_costs else None
        ab_trees(scenes.split(","), args.spp, args.repeats or 8, costs)
    elif args.which == "define":
        if not args.name:
            parser.error("define needs the preprocessor NAME")
        ab_define(args.name, args.scenes.split(","), args.spp, args.repeats or 5)
    else:
        ab_bvh_width([int(s) for s in args.sizes.split(",")], args.repeats or 7)


if __name__ == "__main__":
    main()
