"""Kernel build time of a scene's render program, this tree against a git revision.

    python benchmarks/bench_kernel_build.py [--scenes cornell_box,cornell_diffuse]
        [--against REV] [--repeats 3]

Each measurement is a fresh process that builds a pyrt.Renderer and prints its build_seconds
(the program's build or load from the cache, plus PoCL's compile at the first launch) and the
CPU seconds of the process over the Renderer's construction (the compiler runs in one thread,
so on a busy machine they vary less than the wall seconds), in three states of the caches:

- cold: empty PYRT_CACHE_DIR and POCL_CACHE_DIR;
- warm: both as the cold run left them;
- pyrt cache only: pyrt's stored binary, but an empty POCL_CACHE_DIR (a machine where PoCL's
  cache was cleared, or a pyrt cache copied from elsewhere).

With --against REV the same runs are made in a temporary worktree of REV, interleaved with this
tree's, so both sides see the same load; the ratios are REV's medians over this tree's (wall
seconds, and CPU seconds in brackets). Runs print as WALL/CPU seconds.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import workers  # benchmarks/workers.py (this script's folder is on sys.path)

ROOT = Path(__file__).resolve().parent.parent

# in a fresh interpreter inside one side's tree: the Renderer's build seconds
_BUILD_RUN = """
import sys, time, pyrt
from pyrt.flatten import flatten
scene = pyrt.load_scene(sys.argv[1])
flat = flatten(scene)
cpu = time.process_time()
renderer = pyrt.Renderer(scene, flat=flat)
print(renderer.build_seconds, time.process_time() - cpu, renderer.build.cached)
"""

STATES = ("cold", "warm", "pyrt cache only")


def build_seconds(
    root: Path, scene: Path, pyrt_cache: Path, pocl_cache: Path
) -> tuple[float, float]:
    """The Renderer's build seconds (wall) and the CPU seconds of its construction."""
    env = {
        **os.environ,
        "PYTHONPATH": str(root),
        "PYRT_CACHE_DIR": str(pyrt_cache),
        "POCL_CACHE_DIR": str(pocl_cache),
    }
    run = subprocess.run(
        [sys.executable, "-c", _BUILD_RUN, str(scene)],
        cwd=root,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    wall, cpu = run.stdout.split()[-3:-1]
    return float(wall), float(cpu)


def measure(root: Path, scene: Path, tmp: Path) -> dict[str, tuple[float, float]]:
    """One cold, warm and pyrt-cache-only build of ``scene`` in the tree ``root``: (wall, CPU)
    seconds of each."""
    pyrt_cache, pocl_cache = tmp / "pyrt", tmp / "pocl"
    out = {"cold": build_seconds(root, scene, pyrt_cache, pocl_cache)}
    out["warm"] = build_seconds(root, scene, pyrt_cache, pocl_cache)
    out["pyrt cache only"] = build_seconds(root, scene, pyrt_cache, tmp / "pocl-empty")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="cornell_box,cornell_diffuse")
    parser.add_argument("--against", help="a git revision to compare with")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="pyrt-build-") as tmp_name:
        tmp = Path(tmp_name)
        sides = {"this tree": ROOT}
        with contextlib.ExitStack() as stack:
            if args.against:
                base = workers.revision_worktree(args.against, tmp / "base")
                sides[args.against] = stack.enter_context(base)
            for name in args.scenes.split(","):
                scene = ROOT / "scenes" / f"{name}.json"
                runs: dict[str, dict[str, list[tuple[float, float]]]] = {
                    side: {state: [] for state in STATES} for side in sides
                }
                for repeat in range(args.repeats):
                    for side, root in sides.items():
                        got = measure(root, scene, tmp / f"{name}-{side}-{repeat}")
                        for state, seconds in got.items():
                            runs[side][state].append(seconds)
                medians = {
                    side: {
                        state: [statistics.median(v[i] for v in runs[side][state]) for i in (0, 1)]
                        for state in STATES
                    }
                    for side in sides
                }
                for side in sides:
                    parts = []
                    for state in STATES:
                        wall, cpu = medians[side][state]
                        spread = ", ".join(f"{w:.3f}/{c:.3f}" for w, c in runs[side][state])
                        parts.append(f"{state} {wall:.3f} s, CPU {cpu:.3f} s ({spread})")
                    print(f"{name:16s} {side:12s} " + "; ".join(parts), flush=True)
                if args.against:
                    ratios = []
                    for state in STATES:
                        (wall, cpu), (here, here_cpu) = (
                            medians[args.against][state],
                            medians["this tree"][state],
                        )
                        ratios.append(f"{state} {wall / here:.2f}x (CPU {cpu / here_cpu:.2f}x)")
                    print(f"{name:16s} {args.against} / this tree: " + ", ".join(ratios))


if __name__ == "__main__":
    main()
