"""Where the time of one ``pyrt render`` process goes: timestamps (seconds since the process
started, from /proc) around its phases, printed to stderr when it exits (issue 16).

    python benchmarks/profile_whole_process.py render SCENE.json -o OUT.exr [pyrt options]

It runs pyrt's CLI in this process with the phases wrapped: the imports of pyrt.cli (numpy,
pyopencl and pyrt's modules), the argument parser, the scene cache's key and entry read (or
the scene's load and flatten), the device choice, the upload, the kernel build, the render,
the read-back of the result and the image write; the last line is the exit's start. One run,
so noisy: run it a few times, and time the whole process from outside too (``time``).
"""

from __future__ import annotations

import atexit
import functools
import os
import sys
import time
from collections.abc import Callable


def _seconds_since_start() -> float:
    with open("/proc/self/stat") as f:
        start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
    with open("/proc/uptime") as f:
        uptime = float(f.read().split()[0])
    return uptime - start_ticks / os.sysconf("SC_CLK_TCK")


ORIGIN = time.perf_counter() - _seconds_since_start()
MARKS: list[tuple[str, float]] = []


def mark(name: str) -> None:
    MARKS.append((name, time.perf_counter() - ORIGIN))


def wrap(owner: object, name: str, label: str) -> None:
    """Replace owner.name by the same callable between two marks."""
    inner: Callable = getattr(owner, name)

    @functools.wraps(inner)
    def timed(*args, **kwargs):
        mark(f"{label} start")
        try:
            return inner(*args, **kwargs)
        finally:
            mark(f"{label} end")

    setattr(owner, name, timed)


def report() -> None:
    mark("exit")
    previous = 0.0
    for name, at in MARKS:
        print(f"{at:7.3f}  (+{at - previous:6.3f})  {name}", file=sys.stderr)
        previous = at


def main() -> int:
    mark("interpreter started")
    import pyrt.cli as cli

    mark("pyrt.cli imported")
    import pyrt.device
    import pyrt.image_io
    import pyrt.scene
    import pyrt.scene_cache as scene_cache

    render = sys.modules["pyrt.render"]  # pyrt.render is also the name of a function
    wrap(cli, "build_parser", "argument parser")
    wrap(scene_cache, "scene_key", "scene cache key")
    wrap(scene_cache, "_read", "scene cache read")
    wrap(pyrt.scene, "load_scene", "scene load")
    wrap(scene_cache, "flatten", "flatten")
    wrap(render, "choose_device", "device choice")
    wrap(render.cl, "Context", "context")
    wrap(pyrt.device.DeviceScene, "upload", "upload")
    wrap(render, "build_program", "kernel build")
    wrap(render.Renderer, "render", "render")
    wrap(render.Renderer, "_result", "result read-back")
    wrap(pyrt.image_io, "write_image", "image write")
    atexit.register(report)
    return cli.main(sys.argv[1:])


if __name__ == "__main__":
    sys.exit(main())
