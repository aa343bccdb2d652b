"""The BVH built by OpenCL kernels (kernels/bvh_build.cl), the same kind of tree as pyrt/bvh.py's.

Steps (the kernel file explains each one's math):

1. Morton keys of the primitives' centroids on the device; the keys (code << 32 | index) are
   sorted on the host with ``np.sort`` (numpy's vectorized sort of 64-bit integers, ~30 ms for
   1M keys here, the index half making every key distinct).
2. PLOC clustering on the device, pass after pass until one cluster is left: nearest
   neighbours within ``RADIUS`` positions (ploc_nearest), mutual pairs found and the list's
   prefix sums on the host (numpy, over the nearest-neighbour array), merges and compaction on
   the device (ploc_merge). The result is a binary tree of single-primitive leaves.
3. The cheapest SAH cut of that tree into leaves of up to ``shape.max_leaf`` primitives, bottom
   up (sah_up), and the leaf order top down (order_down, scatter_order), both a launch per PLOC
   pass (a pass's nodes depend only on older ones).
4. The kept nodes (every ancestor interior) renumbered with siblings side by side, and handed to
   pyrt/bvh.py's collapse into the wide nodes the traversal reads: the kernels and FlatScene see
   the same layout as from the numpy builders.

The tree differs from the numpy builders' (PLOC groups bottom-up); its SAH cost against the
reference builder is measured by tests/test_bvh_device.py and benchmarks/bench_bvh_build.py.
"""

from __future__ import annotations

import time

import numpy as np
import pyopencl as cl

from . import bvh as _bvh
from .program import BuildResult, build_cached, for_device, kernel_dir

RADIUS = 2  # PLOC search radius, measured: benchmarks/README.md (BVH build on the device)
# One work-group size for every launch (global sizes rounded up to it; the kernels skip the
# extra items): PoCL compiles a kernel again for each new local size it is launched with, and
# with its own choice (which follows the global size) the first build took a minute.
LOCAL = 256


def build_source() -> str:
    return (kernel_dir() / "bvh_build.cl").read_text()


class DeviceBuilder:
    """The BVH build program of one device, built once (from the kernel cache when it can)."""

    def __init__(self, device: cl.Device | None = None) -> None:
        from .device import choose_device

        start = time.perf_counter()
        self.device = device if isinstance(device, cl.Device) else choose_device(device)
        self.context = cl.Context([self.device])
        self.queue = cl.CommandQueue(self.context)
        source = for_device(build_source(), self.device)
        self.build: BuildResult = build_cached(self.context, self.device, source, [], start)
        names = ("morton_keys", "init_leaves", "ploc_nearest", "ploc_merge", "sah_up")
        names += ("order_down", "scatter_order")
        self.k = {name: cl.Kernel(self.build.program, name) for name in names}
        self.radius = RADIUS
        self.timings: dict[str, float] = {}
        self.passes = 0

    def _buffer(self, nbytes: int) -> cl.Buffer:
        return cl.Buffer(self.context, cl.mem_flags.READ_WRITE, max(int(nbytes), 16))

    def _upload(self, array: np.ndarray) -> cl.Buffer:
        mf = cl.mem_flags
        return cl.Buffer(
            self.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(array)
        )

    def _run(self, name: str, size: int, *args) -> None:
        kernel = self.k[name]
        kernel.set_args(*args)
        size = -(-max(int(size), 1) // LOCAL) * LOCAL
        cl.enqueue_nd_range_kernel(self.queue, kernel, (size,), (LOCAL,))

    def _read(self, buf: cl.Buffer, dtype, count: int) -> np.ndarray:
        host = np.empty(count, dtype=dtype)
        if count:
            cl.enqueue_copy(self.queue, host, buf)
        return host

    def tree(self, lo: np.ndarray, hi: np.ndarray, shape: _bvh.TreeShape) -> dict:
        """The binary tree of steps 1-3 for boxes lo..hi (float32 (n, 3), n >= 2): per node
        (leaves 0..n-1 in sorted order, then the PLOC nodes), arrays lo, hi, children, count,
        leaf, start, depth, kept, and the leaf order ``order``."""
        t = {"start": time.perf_counter()}
        n = len(lo)
        total = 2 * n - 1
        lo = np.ascontiguousarray(lo, dtype=np.float32)
        hi = np.ascontiguousarray(hi, dtype=np.float32)
        lo_b, hi_b = self._upload(lo), self._upload(hi)
        centre = 0.5 * (lo + hi)
        c_min, c_max = centre.min(axis=0), centre.max(axis=0)
        extent = c_max - c_min
        index_bits = max(1, int(n - 1).bit_length())
        bits = min(21, (64 - index_bits) // 3)
        index_mask = np.uint64((1 << index_bits) - 1)
        scale = np.where(extent > 0, 2.0**bits / np.where(extent > 0, extent, 1.0), 0.0)
        keys_b = self._buffer(8 * n)
        self._run(
            "morton_keys",
            n,
            lo_b,
            hi_b,
            np.array([*c_min, 0], dtype=np.float32),
            np.array([*scale, 0], dtype=np.float32),
            np.int32(n),
            np.int32(bits),
            np.int32(index_bits),
            keys_b,
        )
        keys = np.sort(self._read(keys_b, np.uint64, n))
        t["morton+sort"] = time.perf_counter()
        cl.enqueue_copy(self.queue, keys_b, keys)

        f4 = 16
        node_lo, node_hi = self._buffer(f4 * total), self._buffer(f4 * total)
        children = self._buffer(8 * total)
        count_b, cost_b = self._buffer(4 * total), self._buffer(4 * total)
        leaf_b = self._buffer(total)
        c_lo = [self._buffer(f4 * n), self._buffer(f4 * n)]
        c_hi = [self._buffer(f4 * n), self._buffer(f4 * n)]
        c_id = [self._buffer(4 * n), self._buffer(4 * n)]
        nearest_b, slot_b = self._buffer(4 * n), self._buffer(8 * n)
        ci = np.float32(_bvh.INTERSECT_COST)
        self._run(
            "init_leaves",
            n,
            lo_b,
            hi_b,
            keys_b,
            index_mask,
            np.int32(n),
            ci,
            node_lo,
            node_hi,
            c_lo[0],
            c_hi[0],
            c_id[0],
            count_b,
            cost_b,
            leaf_b,
        )

        # PLOC passes; passes[i] = (first node id, nodes) of the nodes pass i made
        passes: list[tuple[int, int]] = []
        count, next_id, cur = n, n, 0
        index = np.arange(n, dtype=np.int64)
        while count > 1:
            self._run(
                "ploc_nearest",
                count,
                c_lo[cur],
                c_hi[cur],
                np.int32(count),
                np.int32(self.radius),
                nearest_b,
            )
            nn = self._read(nearest_b, np.int32, count)
            idx = index[:count]
            mutual = nn[nn] == idx
            merge = mutual & (idx < nn)
            keep = ~mutual | merge
            slot = np.empty((count, 2), dtype=np.int32)
            dest = np.cumsum(keep) - 1
            slot[:, 0] = np.where(keep, dest, -1)
            merges = int(merge.sum())
            slot[:, 1] = np.where(merge, next_id + np.cumsum(merge) - 1, -1)
            cl.enqueue_copy(self.queue, slot_b, slot)
            nxt = 1 - cur
            self._run(
                "ploc_merge",
                count,
                c_lo[cur],
                c_hi[cur],
                c_id[cur],
                nearest_b,
                slot_b,
                np.int32(count),
                c_lo[nxt],
                c_hi[nxt],
                c_id[nxt],
                node_lo,
                node_hi,
                children,
            )
            passes.append((next_id, merges))
            next_id += merges
            count -= merges
            cur = nxt
        assert next_id == total
        t["ploc"] = time.perf_counter()

        tc = np.float32(shape.traversal_cost)
        for first, size in passes:
            self._run(
                "sah_up",
                size,
                node_lo,
                node_hi,
                children,
                np.int32(first),
                np.int32(size),
                tc,
                ci,
                np.int32(shape.max_leaf),
                count_b,
                cost_b,
                leaf_b,
            )
        start_b, depth_b, kept_b = self._buffer(4 * total), self._buffer(4 * total), None
        kept_b = self._buffer(total)
        root = total - 1
        cl.enqueue_copy(self.queue, start_b, np.zeros(1, np.int32), dst_offset=4 * root)
        cl.enqueue_copy(self.queue, depth_b, np.zeros(1, np.int32), dst_offset=4 * root)
        cl.enqueue_copy(self.queue, kept_b, np.ones(1, np.uint8), dst_offset=root)
        for first, size in reversed(passes):
            self._run(
                "order_down",
                size,
                children,
                np.int32(first),
                np.int32(size),
                count_b,
                leaf_b,
                start_b,
                depth_b,
                kept_b,
            )
        order_b = self._buffer(4 * n)
        self._run("scatter_order", n, keys_b, index_mask, start_b, np.int32(n), order_b)
        out = {
            "lo": self._read(node_lo, np.float32, 4 * total).reshape(total, 4)[:, :3],
            "hi": self._read(node_hi, np.float32, 4 * total).reshape(total, 4)[:, :3],
            "children": self._read(children, np.int32, 2 * total).reshape(total, 2),
            "count": self._read(count_b, np.int32, total),
            "leaf": self._read(leaf_b, np.uint8, total).astype(bool),
            "start": self._read(start_b, np.int32, total),
            "depth": self._read(depth_b, np.int32, total),
            "kept": self._read(kept_b, np.uint8, total).astype(bool),
            "order": self._read(order_b, np.int32, n),
            "passes": passes,
        }
        self.queue.finish()
        self.passes = len(passes)
        t["sah+order"] = time.perf_counter()
        names = list(t)
        self.timings = {b: t[b] - t[a] for a, b in zip(names, names[1:], strict=False)}
        return out


_BUILDERS: dict[object, DeviceBuilder] = {}


def builder(device: cl.Device | str | None = None) -> DeviceBuilder:
    """The DeviceBuilder of ``device`` (default: pyrt.device.choose_device's), kept for the
    process."""
    key = device.int_ptr if isinstance(device, cl.Device) else device
    if key not in _BUILDERS:
        _BUILDERS[key] = DeviceBuilder(device)
    return _BUILDERS[key]


def binary_tree(lo: np.ndarray, hi: np.ndarray, shape: _bvh.TreeShape, device=None):
    """The device build's binary tree in pyrt/bvh.py's collapse form: (node_lo, node_hi,
    node_start, node_count, first_child, order, depth), the root at 0 and every interior node's
    children at first_child and first_child + 1."""
    n = len(lo)
    if n == 1:
        return (
            np.asarray(lo, np.float32),
            np.asarray(hi, np.float32),
            np.zeros(1, np.int64),
            np.ones(1, np.int64),
            np.full(1, -1, np.int64),
            np.zeros(1, np.int32),
            1,
        )
    b = builder(device)
    t = b.tree(lo, hi, shape)
    kept, leaf, children = t["kept"], t["leaf"], t["children"]
    # interior nodes of the final tree, the root (the last node) first: the one of rank q has
    # its children at 2q + 1 and 2q + 2; the root is node 0
    interior = np.flatnonzero(kept & ~leaf)[::-1]
    total = 2 * len(interior) + 1
    new_id = np.full(len(kept), -1, dtype=np.int64)
    new_id[len(kept) - 1] = 0
    rank = np.arange(len(interior), dtype=np.int64)
    new_id[children[interior, 0]] = 2 * rank + 1
    new_id[children[interior, 1]] = 2 * rank + 2
    old = np.empty(total, dtype=np.int64)
    old[new_id[kept]] = np.flatnonzero(kept)
    fc = np.full(total, -1, dtype=np.int64)
    fc[new_id[interior]] = 2 * rank + 1
    depth = int(t["depth"][kept].max()) + 1
    return (
        t["lo"][old],
        t["hi"][old],
        t["start"][old].astype(np.int64),
        t["count"][old].astype(np.int64),
        fc,
        t["order"],
        depth,
    )
