"""BVH build on the device (pyrt/bvh_device.py, kernels/bvh_build.cl) against the numpy build.

    python benchmarks/bench_bvh_build.py [--sizes 1000000,1310000] [--repeats 5] [--no-reference]
            [--least-sah]
    python benchmarks/bench_bvh_build.py --against REV [--repeats 5]

For each size, a displaced sphere (pyrt.meshgen.displaced_sphere) and its triangles' bounds;
then --repeats interleaved rounds of ``build_bvh(..., method="device")`` and
``build_bvh(..., method="numpy")`` (the whole call: from the primitives' boxes to the wide
nodes that FlatScene stores), medians. The SAH cost of both trees against the reference build
(``build_bvh(..., reference=True)``, the full 3-axis binned SAH; one run, slow) as ratios. The
device program's build (from pyrt's kernel cache after the first run) is done before the timed
rounds and reported on its own, and so are the device build's steps (medians).

With --against REV: this tree against git revision REV (a temporary worktree), fresh processes
alternately, on benchmarks/bench_whole_process.py's 1.31M-triangle scene: per process the
device's binary tree (pyrt.bvh._binary_tree, method "device"), the whole build_bvh and the
whole pyrt.flatten.flatten (the scene loaded once before), each the best of 3 calls after one
warm-up call, with the CPU seconds (the process's, all threads) of the build_bvh and flatten
calls; medians over the --repeats processes. "tree" is the binary tree read back to the host
(pyrt.bvh._binary_tree), as the numpy collapse takes it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import workers  # benchmarks/workers.py (this script's folder is on sys.path)

from pyrt import bvh, bvh_device, meshgen


def bounds(g: meshgen.GeneratedMesh) -> tuple[np.ndarray, np.ndarray]:
    corners = g.positions[g.indices].astype(np.float32)
    return corners.min(axis=1), corners.max(axis=1)


_AGAINST_RUN = """
import json, sys, time
from pyrt import bvh
from pyrt.flatten import flatten
from pyrt.scene import load_scene
import numpy as np
scene = load_scene(sys.argv[1])
flatten(scene)
lo, hi = np.load(sys.argv[2]), np.load(sys.argv[3])
n = len(lo)
out = {"tree": [], "build_bvh": [], "build_bvh_cpu": [], "flatten": [], "flatten_cpu": []}
bvh.build_bvh(lo, hi, triangles=n, method="device")
for _ in range(3):
    t = time.perf_counter()
    bvh._binary_tree(lo, hi, False, None, n, "device")
    out["tree"].append(time.perf_counter() - t)
    t, c = time.perf_counter(), time.process_time()
    bvh.build_bvh(lo, hi, triangles=n, method="device")
    out["build_bvh"].append(time.perf_counter() - t)
    out["build_bvh_cpu"].append(time.process_time() - c)
    t, c = time.perf_counter(), time.process_time()
    flatten(scene)
    out["flatten"].append(time.perf_counter() - t)
    out["flatten_cpu"].append(time.process_time() - c)
print(json.dumps({k: min(v) for k, v in out.items()}))
"""


def against(revision: str, repeats: int) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_whole_process import write_scene

    here = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "scene"
        folder.mkdir()
        write_scene(folder, 1310000, 320, 240, 32, 8)
        scene_file = folder / "scene.json"
        g = meshgen.displaced_sphere(1310000)
        lo, hi = bounds(g)
        np.save(Path(tmp) / "lo.npy", lo)
        np.save(Path(tmp) / "hi.npy", hi)
        with workers.revision_worktree(revision, Path(tmp) / "base") as base:
            runs: dict[str, list[dict]] = {"this tree": [], revision: []}
            for _ in range(repeats):
                for side, root in (("this tree", here), (revision, base)):
                    run = subprocess.run(
                        [sys.executable, "-c", _AGAINST_RUN, str(scene_file)]
                        + [str(Path(tmp) / "lo.npy"), str(Path(tmp) / "hi.npy")],
                        cwd=root,
                        env={**os.environ, "PYTHONPATH": str(root)},
                        check=True,
                        capture_output=True,
                        text=True,
                    )
                    runs[side].append(json.loads(run.stdout.splitlines()[-1]))
                    print(side, runs[side][-1], f"load {os.getloadavg()[0]:.1f}", flush=True)
            for key in runs["this tree"][0]:
                this = float(np.median([r[key] for r in runs["this tree"]]))
                other = float(np.median([r[key] for r in runs[revision]]))
                print(
                    f"{key:>14}: this tree {this:.3f} s, {revision} {other:.3f} s, "
                    f"{other / this:.2f}x"
                )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="1000000,1310000")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-reference", action="store_true")
    parser.add_argument("--against", metavar="REV", help="this tree against revision REV")
    parser.add_argument(
        "--least-sah", action="store_true", help="the device's least-SAH collapse (SAH_COLLAPSE)"
    )
    args = parser.parse_args()
    bvh_device.SAH_COLLAPSE = args.least_sah
    if args.against:
        against(args.against, args.repeats)
        return

    start = time.perf_counter()
    builder = bvh_device.builder()
    print(
        f"device: {builder.device.name} ({builder.device.max_compute_units} compute units); "
        f"program {'from the cache' if builder.build.cached else 'compiled'} in "
        f"{builder.build.seconds:.3f} s (builder {time.perf_counter() - start:.3f} s); "
        f"load average {os.getloadavg()[0]:.1f}"
    )
    print(
        f"{'triangles':>10} {'device s':>9} {'numpy s':>8} {'speed-up':>8} "
        f"{'dev/ref SAH':>11} {'np/ref SAH':>10} {'ref s':>7}  device steps (s)"
    )
    for size in [int(s) for s in args.sizes.split(",")]:
        lo, hi = bounds(meshgen.displaced_sphere(size))
        n = len(lo)
        bvh.build_bvh(lo, hi, triangles=n, method="device")  # buffers' first use
        times: dict[str, list[float]] = {"device": [], "numpy": []}
        steps: list[dict[str, float]] = []
        trees = {}
        for _ in range(args.repeats):
            for method in ("device", "numpy"):
                t = time.perf_counter()
                trees[method] = bvh.build_bvh(lo, hi, triangles=n, method=method)
                times[method].append(time.perf_counter() - t)
                if method == "device":  # and the collapse into wide nodes, pyrt/bvh.py
                    rest = times[method][-1] - sum(builder.timings.values())
                    steps.append({**builder.timings, "collapse": rest})
        dev, fast = (float(np.median(times[m])) for m in ("device", "numpy"))
        if args.no_reference:
            ref_s, r_dev, r_np = float("nan"), float("nan"), float("nan")
        else:
            t = time.perf_counter()
            ref = bvh.build_bvh(lo, hi, triangles=n, reference=True)
            ref_s = time.perf_counter() - t
            r_dev = trees["device"].sah_cost / ref.sah_cost
            r_np = trees["numpy"].sah_cost / ref.sah_cost
        step_text = ", ".join(f"{k} {np.median([s[k] for s in steps]):.3f}" for k in steps[0])
        print(
            f"{n:>10} {dev:>9.3f} {fast:>8.3f} {fast / dev:>7.2f}x {r_dev:>11.4f} {r_np:>10.4f} "
            f"{ref_s:>7.1f}  {step_text}; load {os.getloadavg()[0]:.1f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
