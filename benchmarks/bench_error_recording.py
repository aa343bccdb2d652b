"""What recording the error after every pass costs (issue 14: at most 2% of the render time at
640x480 with a pass every 0.5 s).

    python benchmarks/bench_error_recording.py [--resolution 640x480] [--passes 8]
            [--pass-seconds 0.5] [--repeats 3]

scenes/cornell_box.json: a render of --passes passes of a fixed sample count (chosen so a pass
takes about --pass-seconds), without error records, with records against a reference (relMSE,
MSE, SMAPE on the device; FLIP per pass within its budget), and with the estimated error only
(no reference), interleaved in one process, --repeats times. Reported: the median wall time
of ``Renderer.render`` for each and the ratio to the plain render, the recorder's own account
of its time (pyrt/error_tracking.py's overhead_seconds), and the final image's FLIP time,
which is taken after the last pass and reported on its own.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import pyrt
from pyrt.render import Renderer

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", default="640x480")
    parser.add_argument("--passes", type=int, default=8)
    parser.add_argument("--pass-seconds", type=float, default=0.5)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    width, height = (int(v) for v in args.resolution.split("x"))
    scene = pyrt.load_scene(ROOT / "scenes" / "cornell_box.json")
    scene.camera.width, scene.camera.height = width, height
    renderer = Renderer(scene)
    renderer.render(spp=1, seed=1)
    t0 = time.perf_counter()
    renderer.render(spp=4, seed=1, pass_samples=4)
    per_sample = (time.perf_counter() - t0) / 4
    pass_spp = max(1, round(args.pass_seconds / per_sample))
    spp = pass_spp * args.passes
    reference = renderer.render(spp=4 * spp, seed=99).image
    print(f"{width}x{height}, {args.passes} passes of {pass_spp} spp (~{args.pass_seconds} s)")
    print(f"{renderer.device.name}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")

    configs = {
        "plain": {},
        "reference, no FLIP": {"reference": reference, "flip": False},
        "reference + FLIP": {"reference": reference, "flip": True},
        "estimate only": {"record_error": True},
    }
    walls: dict[str, list[float]] = {name: [] for name in configs}
    own: dict[str, list[float]] = {name: [] for name in configs}
    final_flip: list[float] = []
    for _ in range(args.repeats):
        for name, options in configs.items():
            t0 = time.perf_counter()
            result = renderer.render(spp=spp, seed=0, pass_samples=pass_spp, **options)
            wall = time.perf_counter() - t0
            log = result.stats.errors
            flip_after = 0.0
            if log is not None:
                per_pass_flip = sum(1 for r in log.records[:-1] if r.flip is not None)
                # the final image's FLIP runs after the passes: report it apart
                if log.records and log.records[-1].flip is not None and name.endswith("FLIP"):
                    flip_after = log.flip_seconds / (per_pass_flip + 1)
                    final_flip.append(flip_after)
                own[name].append(log.overhead_seconds - flip_after)
            walls[name].append(wall - flip_after)
    plain = statistics.median(walls["plain"])
    for name in configs:
        wall = statistics.median(walls[name])
        text = f"{name:20s} {wall:7.3f} s  ratio {wall / plain:.4f}"
        if own[name]:
            spent = statistics.median(own[name])
            text += f"  recorder's own time {spent:.4f} s ({100 * spent / plain:.2f}%)"
        print(text)
    if final_flip:
        print(f"final image's FLIP (after the render): {statistics.median(final_flip):.3f} s")


if __name__ == "__main__":
    main()
