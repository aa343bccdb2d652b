"""Loading many point lights: the fast paths against the general ones, in the same process.

- parse: top-level plain point lights (pyrt.scene.plain_point_light) against the same lights
  inside a group without a transform, which takes the general path (parse_light with its
  Node and numpy work) and gives the same lights;
- records: pyrt.lights.point_light_records against light_record light by light (what flatten
  did before), the same records;
- both also under tracemalloc, as `pyrt stress` measures each case.

    python benchmarks/bench_light_loading.py --lights 100000 --repeats 3
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import tracemalloc
from pathlib import Path

import numpy as np

from pyrt import stress
from pyrt.lights import light_record, point_light_records


def _time(fn, traced: bool) -> float:
    if traced:
        tracemalloc.start()
    t0 = time.perf_counter()
    fn()
    seconds = time.perf_counter() - t0
    if traced:
        tracemalloc.stop()
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lights", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    lights = stress._many_lights(args.lights)[0]
    plain = stress.floor_scene(lights)
    grouped = stress.floor_scene([{"type": "group", "children": lights}])
    scene = stress.load(plain, Path("."))
    general = stress.load(grouped, Path("."))
    assert all(
        a.position.tobytes() == b.position.tobytes() and a.power.tobytes() == b.power.tobytes()
        for a, b in zip(scene.lights, general.lights, strict=True)
    )
    prims = np.full(len(scene.lights), -1, np.int32)
    fast_records, _ = point_light_records(scene.lights, prims)
    loop_records = np.concatenate(
        [np.atleast_1d(light_record(li, -1, 1.0)[0]) for li in scene.lights]
    )
    assert fast_records.tobytes() == loop_records.tobytes()

    def loop():
        np.concatenate([np.atleast_1d(light_record(li, -1, 1.0)[0]) for li in scene.lights])

    jobs = {
        "parse": (lambda: stress.load(plain, Path(".")), lambda: stress.load(grouped, Path("."))),
        "records": (lambda: point_light_records(scene.lights, prims), loop),
    }
    print(f"{args.lights} point lights, load average {os.getloadavg()[0]:.1f}")
    for traced in (False, True):
        for name, (fast, slow) in jobs.items():
            times = {"fast": [], "general": []}
            for _ in range(args.repeats):  # interleaved
                times["fast"].append(_time(fast, traced))
                times["general"].append(_time(slow, traced))
            f, g = (statistics.median(times[k]) for k in ("fast", "general"))
            label = "traced" if traced else "plain"
            print(f"{name:8} {label:7} fast {f:7.3f} s  general {g:7.3f} s  speed-up {g / f:5.1f}x")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
