"""Helpers shared by the tests: scenes from dicts, and running the test kernels on PoCL."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyopencl as cl

from pyrt.device import DeviceScene, choose_device
from pyrt.errors import SceneError
from pyrt.flatten import FlatScene, flatten
from pyrt.jsonpath import Node
from pyrt.materials import Material
from pyrt.program import build_program, bundle_rays
from pyrt.scene import Scene, parse_scene

_CONTEXT: tuple[cl.Device, cl.Context, cl.CommandQueue] | None = None


def context() -> tuple[cl.Device, cl.Context, cl.CommandQueue]:
    """One PoCL context for the whole test session."""
    global _CONTEXT
    if _CONTEXT is None:
        device = choose_device(None)
        ctx = cl.Context([device])
        _CONTEXT = (device, ctx, cl.CommandQueue(ctx))
    return _CONTEXT


def scene_from_dict(data: dict, directory: Path | str = ".") -> Scene:
    return parse_scene(Node(data, "<test scene>"), Path(directory))


LAMP_QUAD = {
    "type": "quad",
    "size": 4,
    "material": "lamp",
    "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 3, 0]}],
}


def lit_scene(
    width: int,
    height: int,
    surfaces: list[dict] | None = None,
    materials: list[dict] | None = None,
) -> dict:
    """A small scene dict: the camera 4 units from the origin, a grey diffuse sphere of radius
    1 (or ``surfaces``) under a quad lamp of radiance 3, background 0.1, 8 spp, the MIS path
    tracer with 4 bounces. ``materials`` come after "grey" and "lamp"."""
    return {
        "background": 0.1,
        "camera": {
            "transform": {"from": [0, 0, 4], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 40,
            "resolution": [width, height],
        },
        "sampler": {"type": "independent", "samples": 8},
        "integrator": {"type": "path tracer mis", "max bounces": 4},
        "materials": [
            {"name": "grey", "type": "diffuse", "color": 0.5},
            {"name": "lamp", "type": "emission", "color": 3},
            *(materials or []),
        ],
        "surfaces": [
            *(surfaces or [{"type": "sphere", "radius": 1, "material": "grey"}]),
            dict(LAMP_QUAD),
        ],
    }


def material_of(material: dict) -> Material:
    """The parsed form of one material, on a sphere of a minimal scene."""
    scene = scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": [{"name": "m", **material}],
            "surfaces": [{"type": "sphere", "material": "m"}],
        }
    )
    return scene.materials[0]


def parse_error(scene: dict, directory: Path | str = ".") -> str:
    """The one-line message of the SceneError that loading ``scene`` must raise."""
    import pytest

    with pytest.raises(SceneError) as info:
        scene_from_dict(scene, directory)
    message = str(info.value)
    assert "\n" not in message
    return message


@dataclass
class Harness:
    flat: FlatScene
    program: cl.Program
    ctx: cl.Context
    queue: cl.CommandQueue
    scene_args: list
    bundle_rays: int  # rays per bundle of trace_rays_bundle (kernels/bundle.cl)

    def buffer(self, array: np.ndarray) -> cl.Buffer:
        mf = cl.mem_flags
        return cl.Buffer(
            self.ctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(array)
        )

    def output(self, shape, dtype=np.float32) -> tuple[np.ndarray, cl.Buffer]:
        host = np.zeros(shape, dtype=dtype)
        return host, cl.Buffer(self.ctx, cl.mem_flags.READ_WRITE, max(host.nbytes, 4))

    def run(self, name: str, global_size: int, *args) -> None:
        kernel = cl.Kernel(self.program, name)
        kernel.set_args(*args)
        cl.enqueue_nd_range_kernel(self.queue, kernel, (max(global_size, 1),), None)
        self.queue.finish()

    def read(self, host: np.ndarray, buf: cl.Buffer) -> np.ndarray:
        cl.enqueue_copy(self.queue, host, buf)
        return host


def harness(scene: Scene | FlatScene, extra_flags: set[str] | None = None) -> Harness:
    flat = scene if isinstance(scene, FlatScene) else flatten(scene)
    device, ctx, queue = context()
    flags = set(flat.flags) | {"TEST_KERNELS"} | (extra_flags or set())
    build = build_program(ctx, device, flags, flat.defines)
    lanes = flat.defines.get("BUNDLE_RAYS", bundle_rays(device))
    return Harness(flat, build.program, ctx, queue, DeviceScene.upload(ctx, flat).args, lanes)


def trace(
    h: Harness,
    origins: np.ndarray,
    dirs: np.ndarray,
    any_hit: bool = False,
    kernel: str = "trace_rays",
    rays_per_item: int = 1,
):
    """Closest (or any) hit per ray: (t, primitive, uv); t = inf and primitive = -1 on a miss.
    kernel="trace_rays_packet", rays_per_item=8 traces with the packet tracer's intersection
    (kernels/packet.cl) instead of the BVH traversal."""
    n = len(origins)
    t, tb = h.output(n)
    p, pb = h.output(n, np.int32)
    uv, ub = h.output((n, 2))
    h.run(
        kernel,
        -(-n // rays_per_item),
        *h.scene_args,
        h.buffer(origins.astype(np.float32)),
        h.buffer(dirs.astype(np.float32)),
        np.int32(n),
        np.int32(int(any_hit)),
        tb,
        pb,
        ub,
    )
    return h.read(t, tb), h.read(p, pb), h.read(uv, ub)
