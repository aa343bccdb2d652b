"""The scene load and pyrt.flatten of the 1.31M-triangle scene of bench_whole_process.py, as a
first run pays them, in fresh processes; with ``--baseline TREE`` the same in another pyrt
source tree (e.g. a ``git archive`` of main), interleaved round by round (issue 16).

    python benchmarks/bench_flatten.py [--triangles 1310000] [--repeats 5] [--baseline TREE]

Each process (``python -c``, this tree or TREE on PYTHONPATH) imports pyrt.flatten, loads the
scene (``load``: JSON and PLY), flattens it once (``first flatten``: what a render pays,
the BVH builder's OpenCL context and programs from the kernel cache included) and then
``--again`` more times (``flatten``: the median of those, the steady state). Printed: medians
over the rounds, the range, and baseline / this. Every process also hashes every array of
its FlatScene; the script says whether the two trees' arrays are the same bit for bit.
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

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_whole_process import write_scene  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

# What each process runs: argv[1] the scene, argv[2] how many more flattens.
CHILD = """
import dataclasses, hashlib, json, statistics, sys, time
import numpy as np
from pyrt.flatten import flatten
from pyrt.scene import load_scene

def digest(flat):
    h = hashlib.sha256()
    for f in dataclasses.fields(flat):
        value = getattr(flat, f.name)
        if dataclasses.is_dataclass(value):
            for g in dataclasses.fields(value):
                h.update(repr((f.name, g.name)).encode())
                h.update(np.ascontiguousarray(getattr(value, g.name)).tobytes())
        elif isinstance(value, np.ndarray):
            h.update(repr((f.name, value.dtype.str, value.shape)).encode())
            h.update(np.ascontiguousarray(value).tobytes())
        else:  # a set's order changes from process to process
            value = sorted(value) if isinstance(value, set) else value
            h.update(repr((f.name, value)).encode())
    return h.hexdigest()

begin = time.perf_counter()
scene = load_scene(sys.argv[1])
loaded = time.perf_counter()
flat = flatten(scene)
first = time.perf_counter()
again = []
for _ in range(int(sys.argv[2])):
    start = time.perf_counter()
    flatten(scene)
    again.append(time.perf_counter() - start)
print(json.dumps({"load": loaded - begin, "first flatten": first - loaded,
                  "flatten": statistics.median(again) if again else float("nan"),
                  "digest": digest(flat)}))
"""


def run(tree: Path, scene: Path, again: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(scene), str(again)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=tempfile.gettempdir(),
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--triangles", type=int, default=1_310_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--again", type=int, default=3, help="flattens after the first")
    parser.add_argument("--baseline", help="another pyrt source tree, timed the same way")
    args = parser.parse_args()
    trees = {"this": ROOT}
    if args.baseline:
        trees["baseline"] = Path(args.baseline).resolve()
    runs: dict[str, list[dict]] = {name: [] for name in trees}
    with tempfile.TemporaryDirectory() as tmp:
        write_scene(Path(tmp), args.triangles, 320, 240, 32, 8)
        scene = Path(tmp) / "scene.json"
        for tree in trees.values():  # untimed: page cache, kernel cache
            run(tree, scene, 0)
        for _ in range(args.repeats):
            for name, tree in trees.items():
                runs[name].append(run(tree, scene, args.again))
    load = os.getloadavg()
    print(
        f"{args.triangles} triangles, medians of {args.repeats} processes each, load {load[0]:.2f}"
    )
    for part in ("load", "first flatten", "flatten"):
        line = f"  {part:14s}"
        medians = {}
        for name in trees:
            values = [r[part] for r in runs[name]]
            medians[name] = statistics.median(values)
            line += f"  {name} {medians[name]:.3f} s [{min(values):.3f}-{max(values):.3f}]"
        if args.baseline:
            line += f"  baseline/this {medians['baseline'] / medians['this']:.2f}"
        print(line)
    if args.baseline:
        same = {r["digest"] for name in trees for r in runs[name]}
        print(f"  the same arrays bit for bit in both trees: {len(same) == 1}")


if __name__ == "__main__":
    main()
