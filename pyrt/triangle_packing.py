"""pyrt/flatten.py's per-triangle packing (the triangles' boxes, their corner blocks and records)
by OpenCL kernels (kernels/triangle_packing.cl) on PoCL's threads, for big meshes: the same
arrays bit for bit as flatten's numpy functions, which stay the reference (and the path of
small scenes and of a machine without an OpenCL device).

The kernels are in the device BVH builder's program (pyrt/bvh_device.py program_source), which
a mesh this big has built already. On a CPU device the kernels read and write the numpy arrays
in place (buffers on the host pointers, mapped once at the end so that the host sees the
writes)."""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from . import bvh_device, flatten, layout
from .flatten import BLOCK_ROWS, CORNER_BLOCK

# One work-group size for every launch (global sizes rounded up to it), as pyrt/bvh_device.py:
# PoCL compiles a kernel again for each new local size.
LOCAL = 256


class TrianglePacker:
    """The packing program of the BVH builder's device, built once (from the kernel cache when it
    can)."""

    def __init__(self, builder: bvh_device.DeviceBuilder) -> None:
        self.context, device = builder.context, builder.device
        # a queue of its own: the BVH's collapse runs on the builder's queue in a thread beside
        # the packing (pyrt.bvh.start_bvh), and neither waits for the other's commands
        self.queue = cl.CommandQueue(self.context)
        self.host_memory = bool(device.type & cl.device_type.CPU)
        program = builder.build.program  # its kernels are in the builder's program
        names = ("triangle_bounds", "corner_blocks", "leaf_vertices", "first_uses", "renumbered")
        self.kernels = {name: cl.Kernel(program, name) for name in names}

    def _input(self, array: np.ndarray, access: int = cl.mem_flags.READ_ONLY) -> cl.Buffer:
        mf = cl.mem_flags
        where = mf.USE_HOST_PTR if self.host_memory else mf.COPY_HOST_PTR
        return cl.Buffer(self.context, access | where, hostbuf=array)

    def _output(self, array: np.ndarray) -> cl.Buffer:
        """A buffer that kernels write (and may read again) and _collect copies to ``array``."""
        mf = cl.mem_flags
        if self.host_memory:
            return cl.Buffer(self.context, mf.READ_WRITE | mf.USE_HOST_PTR, hostbuf=array)
        return cl.Buffer(self.context, mf.READ_WRITE, max(array.nbytes, 1))

    def _collect(self, pairs: list[tuple[cl.Buffer, np.ndarray]]) -> None:
        """Waits for the kernels and makes their output buffers' contents the arrays'."""
        for buf, array in pairs:
            if self.host_memory:  # the map of a host-pointer buffer is that memory: no copy
                mapped, _ = cl.enqueue_map_buffer(
                    self.queue, buf, cl.map_flags.READ, 0, array.shape, array.dtype
                )
                mapped.base.release()
            else:
                cl.enqueue_copy(self.queue, array, buf)
        self.queue.finish()

    def _launch(self, name: str, items: int, *args) -> None:
        kernel = self.kernels[name]
        kernel.set_args(*args)
        size = -(-max(items, 1) // LOCAL) * LOCAL
        cl.enqueue_nd_range_kernel(self.queue, kernel, (size,), (LOCAL,))

    def triangle_bounds(
        self,
        positions: np.ndarray,
        vertices: np.ndarray,
        lo: np.ndarray | None = None,
        hi: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """flatten.triangle_bounds."""
        positions = np.ascontiguousarray(positions, dtype=np.float32)
        vertices = np.ascontiguousarray(vertices, dtype=np.int32)
        lo, hi = flatten.bounds_arrays(len(vertices), lo, hi)
        outputs = [(self._output(lo), lo), (self._output(hi), hi)]
        inputs = [self._input(positions), self._input(vertices)]
        count = np.int32(len(vertices))
        self._launch("triangle_bounds", count, *inputs, count, outputs[0][0], outputs[1][0])
        self._collect(outputs)
        return lo, hi

    def packed_triangles(
        self,
        positions: np.ndarray,
        vertices: np.ndarray,
        info: np.ndarray,
        normals: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """flatten.packed_triangles (for at least one triangle)."""
        positions = np.ascontiguousarray(positions, dtype=np.float32)
        vertices = np.ascontiguousarray(vertices, dtype=np.int32)
        info = np.ascontiguousarray(info, dtype=np.int32)
        blocks = -(-len(vertices) // CORNER_BLOCK)
        corners = np.empty(blocks * BLOCK_ROWS * CORNER_BLOCK, dtype=np.float32)
        records = np.empty(len(vertices), dtype=layout.TRIANGLE)
        outputs = [(self._output(corners), corners), (self._output(records), records)]
        inputs = [self._input(positions), self._input(vertices), self._input(info)]
        packed_normals = None
        if normals is not None:
            packed_normals = self._input(np.ascontiguousarray(normals, dtype=np.uint32))
        inputs.append(packed_normals)
        self._launch(
            "corner_blocks",
            blocks * CORNER_BLOCK,
            *inputs,
            np.int32(len(vertices)),
            np.int32(blocks),
            outputs[0][0],
            outputs[1][0],
        )
        self._collect(outputs)
        return records, corners

    def leaf_vertex_order(
        self, vertices: np.ndarray, order: np.ndarray, vertex_count: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """flatten.leaf_vertex_order (for fewer than 2**31 / 3 triangles: flatten's
        PACK_ON_DEVICE_UP_TO)."""
        vertices = np.ascontiguousarray(vertices, dtype=np.int32)
        order = np.ascontiguousarray(order, dtype=np.int32)
        count = len(order)
        n = np.int32(3 * count)
        leaf = np.empty((count, 3), dtype=np.int32)
        first_use = np.full(vertex_count, n, dtype=np.int32)
        leaf_b, first_use_b = self._output(leaf), self._input(first_use, cl.mem_flags.READ_WRITE)
        self._launch(
            "leaf_vertices",
            count,
            self._input(vertices),
            self._input(order),
            np.int32(count),
            leaf_b,
            first_use_b,
        )
        first = np.empty(n, dtype=np.uint8)
        first_b = self._output(first)
        self._launch("first_uses", n, leaf_b, first_use_b, n, first_b)
        self._collect([(leaf_b, leaf), (first_use_b, first_use), (first_b, first)])
        used = leaf.ravel()
        first_seen = used[first.view(bool)]
        vertex_order = first_seen
        if len(first_seen) < vertex_count:
            vertex_order = np.concatenate([first_seen, np.flatnonzero(first_use == n)])
        new_number = np.empty(vertex_count, dtype=np.int32)
        new_number[vertex_order] = np.arange(vertex_count, dtype=np.int32)
        new_vertices = np.empty((count, 3), dtype=np.int32)
        new_b = self._output(new_vertices)
        self._launch("renumbered", n, leaf_b, self._input(new_number), n, new_b)
        self._collect([(new_b, new_vertices)])
        return leaf, vertex_order, new_vertices, len(first_seen)


_PACKERS: dict[int, TrianglePacker] = {}


def packer() -> TrianglePacker:
    """The TrianglePacker of the default device BVH builder, kept for the process (raises what
    pyrt.device and pyopencl raise where there is no usable device)."""
    builder = bvh_device.builder()
    if id(builder) not in _PACKERS:
        _PACKERS[id(builder)] = TrianglePacker(builder)
    return _PACKERS[id(builder)]
