"""Cold build of the device BVH builder's and the triangle packer's programs (pyrt/bvh_device.py,
pyrt/triangle_packing.py), as a mesh scene's first run on a fresh machine pays it (issue 16).

    python benchmarks/bench_builder_build.py [--repeats 5] [--baseline TREE]

Each round is a fresh process per tree (this one, and TREE, e.g. a ``git archive`` of main,
interleaved) with an empty PYRT_CACHE_DIR and POCL_CACHE_DIR of its own: it opens the device
and builds the programs a large mesh's flatten uses (``bvh_device.builder()`` and
``triangle_packing.packer()``), timed in wall and CPU seconds of the process (all threads).
Printed: medians over the rounds, the ranges, and baseline / this.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = """
import json, time
start, cpu = time.perf_counter(), time.process_time()
import pyrt
from pyrt import bvh_device, triangle_packing
bvh_device.builder()
triangle_packing.packer()
print(json.dumps({"wall": time.perf_counter() - start, "cpu": time.process_time() - cpu,
                  "pyrt": pyrt.__file__}))
"""


def cold_build(tree: Path) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as pyrt_cache, tempfile.TemporaryDirectory() as pocl:
        env = dict(os.environ, PYTHONPATH=str(tree), PYRT_CACHE_DIR=pyrt_cache)
        env["POCL_CACHE_DIR"] = pocl
        # run in an empty folder: ``python -c`` imports from its working directory first
        done = subprocess.run(
            [sys.executable, "-c", CHILD],
            env=env,
            capture_output=True,
            text=True,
            check=True,
            cwd=pocl,
        )
    result = json.loads(done.stdout.strip().splitlines()[-1])
    imported = Path(result.pop("pyrt")).resolve()
    if not imported.is_relative_to(tree):
        raise SystemExit(f"{tree}: the process imported pyrt from {imported}")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--baseline", help="another pyrt source tree, timed the same way")
    args = parser.parse_args()
    trees = {"this": Path(__file__).resolve().parent.parent}
    if args.baseline:
        trees["baseline"] = Path(args.baseline).resolve()
    runs: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
    for _ in range(args.repeats):
        for name, tree in trees.items():
            runs[name].append(cold_build(tree))
    load = os.getloadavg()[0]
    print(f"cold builder + packer programs, medians of {args.repeats} processes, load {load:.2f}")
    for measure in ("wall", "cpu"):
        medians = {}
        line = f"  {measure:5}"
        for name in trees:
            values = [run[measure] for run in runs[name]]
            medians[name] = statistics.median(values)
            line += f"  {name} {medians[name]:.3f} s [{min(values):.3f}-{max(values):.3f}]"
        if "baseline" in medians:
            line += f"  baseline/this {medians['baseline'] / medians['this']:.2f}"
        print(line)


if __name__ == "__main__":
    main()
