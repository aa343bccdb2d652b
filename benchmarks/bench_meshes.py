"""Meshes at scale: BVH build, incoherent ray throughput against Embree, and a full render of a
1M-triangle mesh against Mitsuba 3.

    python benchmarks/bench_meshes.py [--sizes 100000,1000000,4000000] [--rays 1000000]
                                      [--render-triangles 1000000] [--resolution 128x128]
                                      [--spp 16] [--repeats 5] [--no-reference]

All meshes come from pyrt.meshgen.displaced_sphere (closed, bumpy, with vertex normals).

1. Build: from triangle index + vertex arrays to a flattened tree uploaded to the device
   (triangle bounds, pyrt.bvh.build_bvh, upload); its SAH cost against the reference builder
   (``build_bvh(..., reference=True)``, the full 3-axis binned SAH kept for this comparison;
   run for sizes up to 1M only, it takes ~10x longer), depth and bytes per triangle.
2. Throughput: closest-hit for random origins inside the mesh's bounds and uniformly random
   directions, pyrt's trace_rays kernel on PoCL against Embree (``pip install embreex``, the
   ``bench`` extra) on the same triangles and rays, in the same run; best of 3 for both. The
   hit distances of both are compared as a check.
3. Render: the mesh on a floor under a point light, path tracer with NEE, 4 bounces, against
   Mitsuba 3 ``llvm_ad_rgb`` (2 threads) on the same scene exported by pyrt.compare; build and
   JIT time excluded (each renders once before the timed renders); medians of --repeats
   interleaved runs of both, each timed run 50 ms after the one before (Dr.Jit's idle workers
   spin for a while after a render).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1")

import numpy as np  # noqa: E402
import pyopencl as cl  # noqa: E402

from pyrt import bvh, meshgen  # noqa: E402
from pyrt.device import DeviceScene, choose_device  # noqa: E402
from pyrt.flatten import flatten  # noqa: E402
from pyrt.geometry import Mesh  # noqa: E402
from pyrt.jsonpath import Node  # noqa: E402
from pyrt.program import build_program  # noqa: E402
from pyrt.scene import parse_scene  # noqa: E402


def mesh_scene(g: meshgen.GeneratedMesh, resolution=(8, 8), floor: bool = False):
    from pathlib import Path

    surfaces = []
    if floor:
        surfaces = [
            {
                "type": "quad",
                "size": 8,
                "transform": {"translate": [0, 0, -1.2]},
                "material": {"type": "diffuse", "color": 0.4},
            },
            {"type": "point light", "power": 200.0, "transform": {"translate": [2.0, -2.0, 3.0]}},
        ]
    data = {
        "camera": {
            "transform": {"from": [0, -3.5, 1.2], "at": [0, 0, 0], "up": [0, 0, 1]},
            "vertical fov": 40,
            "resolution": list(resolution),
        },
        "integrator": {"type": "path tracer nee", "max bounces": 4},
        "background": 0.05,
        "materials": [{"type": "diffuse", "name": "statue", "color": 0.6}],
        "surfaces": surfaces,
    }
    scene = parse_scene(Node(data, "<bench_meshes>"), Path("."))
    scene.meshes.append(Mesh(g.positions, g.indices, 0, g.normals))
    return scene


def bench_build(sizes: list[int], reference: bool, ctx: cl.Context) -> None:
    print("== BVH build (displaced sphere; bounds + build + flatten + upload) ==")
    print(
        f"{'triangles':>10} {'seconds':>8} {'SAH':>9} {'ref SAH':>9} {'ratio':>6} {'ref s':>7} "
        f"{'depth':>5} {'BVH B/tri':>9}"
    )
    for size in sizes:
        g = meshgen.displaced_sphere(size, seed=1)
        positions = g.positions.astype(np.float32)
        indices = g.indices.astype(np.int32)
        start = time.perf_counter()
        corners = positions[indices]
        tree = bvh.build_bvh(corners.min(axis=1), corners.max(axis=1), triangles=len(indices))
        mf = cl.mem_flags
        for array in (tree.nodes, tree.primitive_index):
            cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=array)
        seconds = time.perf_counter() - start
        ref_cost, ref_seconds, ratio = float("nan"), float("nan"), float("nan")
        if reference and size <= 1_000_000:
            start = time.perf_counter()
            ref = bvh.build_bvh(
                corners.min(axis=1), corners.max(axis=1), reference=True, triangles=len(indices)
            )
            ref_seconds = time.perf_counter() - start
            ref_cost, ratio = ref.sah_cost, tree.sah_cost / ref.sah_cost
        n = len(indices)
        print(
            f"{n:>10} {seconds:>8.2f} {tree.sah_cost:>9.2f} {ref_cost:>9.2f} {ratio:>6.3f} "
            f"{ref_seconds:>7.1f} {tree.depth:>5} {tree.nbytes / n:>9.1f}",
            flush=True,
        )


def bytes_per_triangle(flat) -> dict[str, float]:
    n = len(flat.triangles)
    parts = {
        "triangle blocks (corners, info, normals)": flat.corners.nbytes,
        "uvs": flat.triangle_uvs.nbytes,
        "bvh nodes": flat.bvh.nodes.nbytes,
        "leaf index": flat.leaf_index.nbytes,
    }
    return {k: v / n for k, v in parts.items()}


def bench_throughput(triangles: int, rays: int) -> None:
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    print(f"== incoherent closest-hit rays, {triangles} triangles, {rays} rays ==")
    g = meshgen.displaced_sphere(triangles, seed=1)
    flat = flatten(mesh_scene(g))
    per_tri = bytes_per_triangle(flat)
    total = sum(per_tri.values())
    print(
        "bytes per triangle: "
        + ", ".join(f"{k} {v:.1f}" for k, v in per_tri.items())
        + f"; total {total:.1f}"
    )
    device = choose_device(None)
    ctx = cl.Context([device])
    queue = cl.CommandQueue(ctx)
    program = build_program(ctx, device, set(flat.flags) | {"TEST_KERNELS"}, flat.defines).program
    args = DeviceScene.upload(ctx, flat).args
    rng = np.random.default_rng(7)
    lo, hi = g.positions.min(axis=0), g.positions.max(axis=0)
    origins = rng.uniform(lo, hi, size=(rays, 3)).astype(np.float32)
    dirs = rng.normal(size=(rays, 3))
    dirs = (dirs / np.linalg.norm(dirs, axis=1, keepdims=True)).astype(np.float32)
    mf = cl.mem_flags
    o_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=origins)
    d_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=dirs)
    t_buf = cl.Buffer(ctx, mf.WRITE_ONLY, rays * 4)
    p_buf = cl.Buffer(ctx, mf.WRITE_ONLY, rays * 4)
    uv_buf = cl.Buffer(ctx, mf.WRITE_ONLY, rays * 8)
    kernel = cl.Kernel(program, "trace_rays")
    kernel.set_args(*args, o_buf, d_buf, np.int32(rays), np.int32(0), t_buf, p_buf, uv_buf)

    embree_scene = rtcore_scene.EmbreeScene()
    TriangleMesh(embree_scene, g.positions[g.indices].astype(np.float32))
    embree_scene.run(origins[:1000], dirs[:1000], output=1)  # builds Embree's BVH

    pyrt_best, embree_best = np.inf, np.inf
    for _ in range(3):  # interleaved, best of 3: the machine is shared
        start = time.perf_counter()
        cl.enqueue_nd_range_kernel(queue, kernel, (rays,), None)
        queue.finish()
        pyrt_best = min(pyrt_best, time.perf_counter() - start)
        start = time.perf_counter()
        result = embree_scene.run(origins, dirs, output=1)
        embree_best = min(embree_best, time.perf_counter() - start)
    t_pyrt = np.empty(rays, dtype=np.float32)
    cl.enqueue_copy(queue, t_pyrt, t_buf)
    t_embree = np.where(result["geomID"] >= 0, result["tfar"], np.inf)
    same = np.isclose(t_pyrt, t_embree, rtol=1e-4) | (np.isinf(t_pyrt) & np.isinf(t_embree))
    pyrt_rate, embree_rate = rays / pyrt_best / 1e6, rays / embree_best / 1e6
    print(
        f"pyrt   {pyrt_rate:.2f} Mrays/s ({device.name.strip()}, {device.max_compute_units} units)"
    )
    print(f"Embree {embree_rate:.2f} Mrays/s (embreex, rtcIntersect1 loop, 1 thread)")
    print(
        f"ratio pyrt / Embree {pyrt_rate / embree_rate:.2f}; hit distances agree on "
        f"{100 * same.mean():.3f}% of rays",
        flush=True,
    )


IDLE_SECONDS = 0.05  # before each timed render of bench_render (see there)


def bench_render(triangles: int, resolution: tuple[int, int], spp: int, repeats: int) -> None:
    import drjit as dr
    import mitsuba as mi

    import pyrt

    print(
        f"== render: {triangles}-triangle mesh, {resolution[0]}x{resolution[1]}, {spp} spp, "
        f"median of {repeats} interleaved runs =="
    )
    g = meshgen.displaced_sphere(triangles, seed=1)
    scene = mesh_scene(g, resolution, floor=True)
    renderer = pyrt.Renderer(scene)
    renderer.render(spp=1, seed=99)  # warm-up

    mi.set_variant("llvm_ad_rgb")
    dr.set_thread_count(2)
    from pyrt.compare import mitsuba_scene_dict

    mi_scene = mi.load_dict(mitsuba_scene_dict(scene, spp, 0))
    np.array(mi.render(mi_scene, spp=spp, seed=1))  # JIT compile
    samples = resolution[0] * resolution[1] * spp
    pyrt_rates, mitsuba_rates = [], []
    for _ in range(repeats):
        # Each timed render starts once the other renderer's threads are idle: Dr.Jit's
        # workers spin after a render (20 ms of CPU in the 25 ms after one on 2 threads, none
        # after 50 ms; pyrt's 0.1 ms), which took up to 10 ms from pyrt's next render.
        time.sleep(IDLE_SECONDS)
        result = renderer.render(spp=spp, seed=0)
        pyrt_rates.append(result.stats.samples / result.stats.seconds / 1e6)
        time.sleep(IDLE_SECONDS)
        start = time.perf_counter()
        image = np.array(mi.render(mi_scene, spp=spp, seed=0))[..., :3]
        mitsuba_rates.append(samples / (time.perf_counter() - start) / 1e6)
    pyrt_rate, mitsuba_rate = float(np.median(pyrt_rates)), float(np.median(mitsuba_rates))
    print(
        f"pyrt    {pyrt_rate:.3f} Msamples/s ({min(pyrt_rates):.3f}-{max(pyrt_rates):.3f}; "
        f"flatten + BVH {renderer.flatten_seconds:.2f} s), image mean {result.image.mean():.4f}"
    )
    print(
        f"Mitsuba {mitsuba_rate:.3f} Msamples/s ({min(mitsuba_rates):.3f}-"
        f"{max(mitsuba_rates):.3f}; llvm_ad_rgb, 2 threads), image mean {image.mean():.4f}"
    )
    print(f"ratio pyrt / Mitsuba {pyrt_rate / mitsuba_rate:.2f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100000,1000000,4000000")
    parser.add_argument("--rays", type=int, default=1_000_000)
    parser.add_argument("--render-triangles", type=int, default=1_000_000)
    parser.add_argument("--resolution", default="128x128")
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=5, help="render runs of each renderer")
    parser.add_argument(
        "--no-reference", action="store_true", help="skip the slow reference builds"
    )
    parser.add_argument("--only", choices=["build", "rays", "render"], default=None)
    args = parser.parse_args()
    ctx = cl.Context([choose_device(None)])
    if args.only in (None, "build"):
        bench_build([int(s) for s in args.sizes.split(",")], not args.no_reference, ctx)
    if args.only in (None, "rays"):
        bench_throughput(args.render_triangles, args.rays)
    if args.only in (None, "render"):
        w, h = (int(v) for v in args.resolution.split("x"))
        bench_render(args.render_triangles, (w, h), args.spp, args.repeats)


if __name__ == "__main__":
    main()
