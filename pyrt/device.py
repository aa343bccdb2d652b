"""OpenCL device choice and the scene's buffers on it.

The default device is PoCL's CPU device. ``device`` picks another by index ("0:1" =
platform 0, device 1) or by a case-insensitive substring of the platform or device name
("cuda", "nvidia", "pocl"). ``threads`` limits a CPU device to that many compute units.
PoCL fixes its thread pool when a process first touches OpenCL (from POCL_MAX_PTHREAD_COUNT)
and ignores device fission, so for PoCL the limit must be set before then: the CLI's
``--threads`` does that; in Python, set the variable before the first render. Other devices
are limited with device fission (a sub-device).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from .flatten import FlatScene


class DeviceError(Exception):
    pass


def list_devices() -> list[tuple[str, cl.Device]]:
    out = []
    for pi, platform in enumerate(cl.get_platforms()):
        for di, dev in enumerate(platform.get_devices()):
            out.append((f"{pi}:{di}", dev))
    return out


def choose_device(spec: str | None = None) -> cl.Device:
    try:
        devices = list_devices()
    except cl.Error as exc:
        raise DeviceError(f"no OpenCL platform found ({exc}); install pyopencl[pocl]") from None
    if not devices:
        raise DeviceError("no OpenCL device found; install pyopencl[pocl]")
    if spec is None:
        for _, dev in devices:
            if is_pocl(dev) and dev.type & cl.device_type.CPU:
                return dev
        return devices[0][1]
    for ident, dev in devices:
        if ident == spec:
            return dev
    needle = spec.lower()
    for _, dev in devices:
        if needle in dev.name.lower() or needle in dev.platform.name.lower():
            return dev
    names = ", ".join(f"{i} ({d.platform.name}: {d.name})" for i, d in devices)
    raise DeviceError(f"no OpenCL device matches '{spec}' (available: {names})")


def is_pocl(device: cl.Device) -> bool:
    return "portable computing language" in device.platform.name.lower()


def limit_threads(device: cl.Device, threads: int | None) -> cl.Device:
    if threads is not None and threads < 1:
        raise DeviceError("threads must be >= 1")
    if not threads or threads >= device.max_compute_units:
        return device
    if is_pocl(device):
        raise DeviceError(
            f"PoCL already runs {device.max_compute_units} threads in this process; its thread "
            "count is fixed when a process first uses OpenCL: set "
            f"POCL_MAX_PTHREAD_COUNT={threads} before that (pyrt render --threads does)"
        )
    try:
        return device.create_sub_devices([cl.device_partition_property.EQUALLY, threads])[0]
    except cl.Error as exc:
        raise DeviceError(
            f"device '{device.name}' cannot be limited to {threads} threads: {exc}"
        ) from None


@dataclass
class DeviceScene:
    """The flattened scene uploaded once; ``args`` follow SCENE_ARGS in kernels/scene.cl."""

    args: list

    @classmethod
    def upload(cls, context: cl.Context, flat: FlatScene) -> DeviceScene:
        """The scene's buffers: on a CPU device the flat scene's arrays themselves (host memory
        is its memory, and pyopencl keeps them alive with the buffers; they must not change
        while the buffers are used), elsewhere copies. Measured on the 1.31M-triangle scene
        of benchmarks/bench_whole_process.py: its 90 MB took 0.075 s to copy from a cached
        entry's mapped arrays, about 0.01 s in place."""
        mf = cl.mem_flags
        host = all(d.type & cl.device_type.CPU for d in context.devices)
        where = mf.USE_HOST_PTR if host else mf.COPY_HOST_PTR

        def buf(a: np.ndarray) -> cl.Buffer:
            return cl.Buffer(context, mf.READ_ONLY | where, hostbuf=np.ascontiguousarray(a))

        background = np.array([*flat.background, flat.scene_radius], dtype=np.float32)
        args = [
            buf(flat.shapes),
            buf(flat.corners),
            buf(flat.triangle_uvs),
            buf(flat.bvh.nodes),
            buf(flat.leaf_index),
            buf(flat.materials),
            buf(flat.lights),
            buf(flat.alias_probability),
            buf(flat.alias_index),
            buf(flat.media),
            np.int32(flat.shape_count),
            np.int32(flat.light_count),
            background,
            buf(flat.texture_nodes),
            buf(flat.texture_images),
            buf(flat.texels),
            buf(flat.texture_spaces),
            buf(flat.primitive_space),
            np.int32(flat.background_texture),
        ]
        return cls(args)
