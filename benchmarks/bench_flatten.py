"""pyrt.flatten on the 1.31M-triangle scene of bench_whole_process.py, with the BVH's collapse
into wide nodes in a thread beside the triangles' renumbering and packing (pyrt.bvh.start_bvh,
as flatten runs it) and with the collapse done first, interleaved in one process (issue 16).

    python benchmarks/bench_flatten.py [--triangles 1310000] [--repeats 5]

Both give the same FlatScene (checked on the last round: every array byte for byte).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_whole_process import write_scene  # noqa: E402

import pyrt.bvh as bvh  # noqa: E402
import pyrt.flatten as flatten_module  # noqa: E402
from pyrt.scene import load_scene  # noqa: E402


class _CollapsedFirst:
    """start_bvh's result with the collapse done before it returns."""

    def __init__(self, order: np.ndarray, collapse) -> None:
        self.primitive_index = order
        self._bvh = collapse()

    def result(self) -> bvh.BVH:
        return self._bvh


def collapsed_first(lo: np.ndarray, hi: np.ndarray, triangles: int = 0) -> _CollapsedFirst:
    return _CollapsedFirst(*bvh._start(lo, hi, False, None, triangles, None))


def arrays(flat: flatten_module.FlatScene) -> dict[str, object]:
    out: dict[str, object] = {}
    for f in dataclasses.fields(flat):
        value = getattr(flat, f.name)
        if isinstance(value, bvh.BVH):
            out.update({f"bvh.{g.name}": getattr(value, g.name) for g in dataclasses.fields(value)})
        else:
            out[f.name] = value
    return out


def same(a: dict[str, object], b: dict[str, object]) -> bool:
    for name, value in a.items():
        other = b[name]
        if isinstance(value, np.ndarray):
            if not isinstance(other, np.ndarray) or value.dtype != other.dtype:
                return False
            if value.shape != other.shape or value.tobytes() != other.tobytes():
                return False
        elif value != other:
            return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--triangles", type=int, default=1_310_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        write_scene(Path(tmp), args.triangles, 320, 240, 32, 8)
        scene = load_scene(Path(tmp) / "scene.json")
    flatten_module.flatten(scene)  # the device program, first-touch memory
    variants = {"collapse in a thread": bvh.start_bvh, "collapse first": collapsed_first}
    times: dict[str, list[float]] = {name: [] for name in variants}
    last: dict[str, dict[str, object]] = {}
    for _ in range(args.repeats):
        for name, start in variants.items():
            flatten_module.start_bvh = start
            begin = time.perf_counter()
            flat = flatten_module.flatten(scene)
            times[name].append(time.perf_counter() - begin)
            last[name] = arrays(flat)
    flatten_module.start_bvh = bvh.start_bvh
    threaded, first = (statistics.median(times[name]) for name in variants)
    print(f"{args.triangles} triangles, flatten, medians of {args.repeats}:")
    for name in variants:
        runs = " ".join(f"{t:.3f}" for t in times[name])
        print(f"  {name:22s} {statistics.median(times[name]):.3f} s  ({runs})")
    print(f"  first / threaded {first / threaded:.3f}; same arrays: {same(*last.values())}")


if __name__ == "__main__":
    main()
