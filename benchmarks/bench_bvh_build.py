"""BVH build on the device (pyrt/bvh_device.py, kernels/bvh_build.cl) against the numpy build.

    python benchmarks/bench_bvh_build.py [--sizes 1000000,1310000] [--repeats 5] [--no-reference]

For each size, a displaced sphere (pyrt.meshgen.displaced_sphere) and its triangles' bounds;
then --repeats interleaved rounds of ``build_bvh(..., method="device")`` and
``build_bvh(..., method="numpy")`` (the whole call: from the primitives' boxes to the wide
nodes that FlatScene stores), medians. The SAH cost of both trees against the reference build
(``build_bvh(..., reference=True)``, the full 3-axis binned SAH; one run, slow) as ratios. The
device program's build (from pyrt's kernel cache after the first run) is done before the timed
rounds and reported on its own, and so are the device build's steps (medians).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from pyrt import bvh, bvh_device, meshgen


def bounds(g: meshgen.GeneratedMesh) -> tuple[np.ndarray, np.ndarray]:
    corners = g.positions[g.indices].astype(np.float32)
    return corners.min(axis=1), corners.max(axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="1000000,1310000")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-reference", action="store_true")
    args = parser.parse_args()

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
