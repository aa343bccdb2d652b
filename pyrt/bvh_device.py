"""The BVH built by OpenCL kernels (kernels/bvh_build.cl), the same kind of tree as pyrt/bvh.py's.

Steps (the kernel file explains each one's math):

1. Morton keys of the primitives' centroids on the device; the keys (code << 32 | index) are
   sorted on the host with ``np.sort`` (numpy's vectorized sort of 64-bit integers, ~30 ms for
   1M keys here, the index half making every key distinct).
2. PLOC clustering on the device, pass after pass: nearest neighbours within ``RADIUS``
   positions (ploc_nearest); mutual pairs counted per block of ``BLOCK`` clusters, the blocks'
   prefix sums and the next pass's cluster count on the device, merges and compaction
   (ploc_blocks, modes 0, 1, 2: one kernel, as node_pass and cluster_rows are two kernels'
   each, because every kernel of the program costs its cold build). The host enqueues the passes
   without waiting for each one: it reads each pass's count back without blocking and waits
   only for the one before the pass the device is running. From ``HOST_TAIL`` clusters on, the
   passes (which then merge a few pairs each) run on the host in numpy, with the same pair
   order. The result is a binary tree over single-primitive leaves.
3. The cheapest SAH cut of that tree into leaves of up to ``shape.max_leaf`` primitives, bottom
   up (sah_up), and the leaf order top down (order_down, scatter_order), both a launch per PLOC
   pass (a pass's nodes depend only on older ones; the host passes' nodes on the host; only the
   rows of the clusters the host takes over travel).
4. The collapse into the wide nodes the traversal reads (DeviceTree.wide: kernels collapse_*,
   one wave of wide nodes a launch, the records written on the device and read once), the same
   records as pyrt/bvh.py's numpy collapse makes of the tree read back (DeviceTree.binary: the
   kept nodes renumbered with siblings side by side, gather_kept), which the tests compare them
   with: the kernels and FlatScene see the same layout as from the numpy builders.

The tree differs from the numpy builders' (PLOC groups bottom-up); its SAH cost against the
reference builder is measured by tests/test_bvh_device.py and benchmarks/bench_bvh_build.py.
"""

from __future__ import annotations

import time

import numpy as np
import pyopencl as cl

from . import bvh as _bvh
from . import layout
from .program import BuildResult, build_cached, for_device, kernel_dir

# PLOC's search radius. The SAH cost against the reference build, measured on displaced spheres
# of 30k / 200k / 1M / 1.31M triangles (MESH trees): radius 1: 1.11-1.12, 2: 1.07-1.09,
# 3: 1.08-1.09, 4: 1.08-1.10, 8: 1.09-1.11, 16: 1.11; on a 30k triangle soup larger radii do
# better (1.06 at 2, 1.03 at 8). The greedy merges of a wide search hurt on meshes.
RADIUS = 2
HOST_TAIL = 1024  # clusters: from this many on, the passes run on the host (numpy)
TAIL_RADIUS = 2  # the host passes' search radius

# DeviceTree.wide's collapse: False the greedy one (pyrt/bvh.py _collapse's records), True
# the least-SAH one (benchmarks/README.md, "BVH collapse on the device").
SAH_COLLAPSE = False
# Its costs of passes smaller than this: one work-item a run of them (a launch costs more)
SERIAL_BELOW = 256

BLOCK = 256  # clusters per work-item in the compaction after each pass

# One work-group size for every launch (global sizes rounded up to it; the kernels skip the
# extra items): PoCL compiles a kernel again for each new local size it is launched with, and
# with its own choice (which follows the global size) the first build took a minute.
LOCAL = 256


def build_source() -> str:
    return (kernel_dir() / "bvh_build.cl").read_text()


def program_source() -> str:
    """The builder's program: the triangle packer's kernels (pyrt/triangle_packing.py, which a
    mesh big enough for this builder uses too) first, then the builder's. One program costs its
    cold build less than two (the /tmp probe in benchmarks/README.md, "cold build of the BVH
    builder's program")."""
    packing = (kernel_dir() / "triangle_packing.cl").read_text()
    return packing + "\n" + build_source()


def program_options() -> list[str]:
    """The constants kernels/triangle_packing.cl is built with."""
    from .flatten import BLOCK_ROWS, CORNER_BLOCK

    return [
        f"-DCORNER_BLOCK={CORNER_BLOCK}",
        f"-DBLOCK_ROWS={BLOCK_ROWS}",
        f"-DTRI_HAS_NORMALS={layout.TRI_HAS_NORMALS}u",
    ]


# The kernels only some builds use (kernels/bvh_build.cl, BVH_EXTRAS): the binary tree read back
# (DeviceTree.binary, for the tests) and the least-SAH collapse (SAH_COLLAPSE). They are in a
# second program built at their first use: in the builder's, PoCL compiled them on every cold
# build.
EXTRA_KERNELS = ("gather_kept", "collapse_cost", "collapse_cost_serial", "collapse_open_sah")


class DeviceBuilder:
    """The BVH build program of one device, built once (from the kernel cache when it can)."""

    def __init__(self, device: cl.Device | None = None) -> None:
        from .device import choose_device

        start = time.perf_counter()
        self.device = device if isinstance(device, cl.Device) else choose_device(device)
        self.context = cl.Context([self.device])
        self.queue = cl.CommandQueue(self.context)
        source = for_device(program_source(), self.device)
        self.build: BuildResult = build_cached(
            self.context, self.device, source, program_options(), start
        )
        names = ("morton_keys", "init_leaves", "ploc_nearest", "ploc_blocks", "node_pass")
        names += ("cluster_rows", "scatter_order", "collapse_open")
        names += ("collapse_scan", "collapse_next", "collapse_sizes", "collapse_positions")
        names += ("collapse_write",)
        self.k = {name: cl.Kernel(self.build.program, name) for name in names}
        self.extras: BuildResult | None = None
        self.radius = RADIUS
        self.host_tail = HOST_TAIL
        self.tail_radius = TAIL_RADIUS
        self.timings: dict[str, float] = {}
        self.passes = 0

    def _buffer(self, nbytes: int) -> cl.Buffer:
        return cl.Buffer(self.context, cl.mem_flags.READ_WRITE, max(int(nbytes), 16))

    def _upload(self, array: np.ndarray) -> cl.Buffer:
        mf = cl.mem_flags
        return cl.Buffer(
            self.context, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(array)
        )

    def _kernel(self, name: str) -> cl.Kernel:
        if name not in self.k and name in EXTRA_KERNELS:
            if self.extras is None:
                source = for_device(build_source(), self.device)
                self.extras = build_cached(self.context, self.device, source, ["-DBVH_EXTRAS"])
            for extra in EXTRA_KERNELS:
                self.k[extra] = cl.Kernel(self.extras.program, extra)
        return self.k[name]

    def _run(self, name: str, size: int, *args) -> None:
        kernel = self._kernel(name)
        kernel.set_args(*args)
        size = -(-max(int(size), 1) // LOCAL) * LOCAL
        cl.enqueue_nd_range_kernel(self.queue, kernel, (size,), (LOCAL,))

    def _read(self, buf: cl.Buffer, dtype, count: int) -> np.ndarray:
        host = np.empty(count, dtype=dtype)
        if count:
            cl.enqueue_copy(self.queue, host, buf)
        return host

    def _ploc_passes(self, n, c_lo, c_hi, c_id, node_lo, node_hi, children):
        """The device's PLOC passes from n clusters (in c_lo[0], c_hi[0], c_id[0]) down to at
        most host_tail: the passes as (first node id, nodes), the clusters left, the next node
        id and which of the buffers (_cluster_slot) holds the clusters. The passes' counts stay
        on the device (ploc_scan_blocks); the host reads each one back without waiting, and
        waits only for the count entering the pass before the last one it enqueued, as the
        bound of the next launch sizes: the device always has a pass queued."""
        ring = 4  # state slots: an in-order queue reads each before a later pass writes it
        tail = np.int32(max(1, self.host_tail))
        state_b = self._upload(np.array([[n, n, 0, 0]] * ring, dtype=np.int32))
        nearest_b = self._buffer(4 * n)
        sums_b, offsets_b = self._buffer(8 * (n // BLOCK + 1)), self._buffer(8 * (n // BLOCK + 1))
        states = [np.array([n, n, 0, 0], dtype=np.int32)]  # state entering each pass
        reads: list[cl.Event] = []
        bound, p = n, 0  # bound: at least the clusters entering pass p
        while bound > tail:
            slot, next_slot = np.int32(p % ring), np.int32((p + 1) % ring)
            cur, nxt = _cluster_slot(p), _cluster_slot(p + 1)
            self._run(
                "ploc_nearest",
                bound,
                c_lo[cur],
                c_hi[cur],
                state_b,
                slot,
                tail,
                np.int32(self.radius),
                nearest_b,
            )
            blocks = -(-bound // BLOCK)
            block_args = (
                c_lo[cur],
                c_hi[cur],
                c_id[cur],
                nearest_b,
                sums_b,
                offsets_b,
                state_b,
                slot,
                next_slot,
                tail,
                np.int32(BLOCK),
                c_lo[nxt],
                c_hi[nxt],
                c_id[nxt],
                node_lo,
                node_hi,
                children,
            )
            # counts per block, their prefix sums (one work-item), merges and compaction
            for mode, size in ((0, blocks), (1, 1), (2, blocks)):
                self._run("ploc_blocks", size, np.int32(mode), *block_args)
            states.append(np.empty(4, dtype=np.int32))
            reads.append(
                cl.enqueue_copy(
                    self.queue,
                    states[-1],
                    state_b,
                    src_offset=16 * int(next_slot),
                    is_blocking=False,
                )
            )
            if p >= 1:  # the count entering pass p, read after pass p - 1
                reads[p - 1].wait()
                bound = int(states[p][0])
            p += 1
        cl.wait_for_events(reads) if reads else None
        passes = []
        for before, after in zip(states, states[1:], strict=False):
            if before[0] > tail:  # a pass that ran
                passes.append((int(before[1]), int(after[1] - before[1])))
        return passes, int(states[-1][0]), int(states[-1][1]), _cluster_slot(len(passes))

    def tree(self, lo: np.ndarray, hi: np.ndarray, shape: _bvh.TreeShape) -> dict:
        """Steps 1-3 for boxes lo..hi (float32 (n, 3), n >= 2): the DeviceTree holding the leaf
        order on the host and the binary tree on the device (leaves 0..n-1 in sorted order,
        then the PLOC nodes, the root last)."""
        t = {"start": time.perf_counter()}
        n = len(lo)
        total = 2 * n - 1
        lo = np.ascontiguousarray(lo, dtype=np.float32)
        hi = np.ascontiguousarray(hi, dtype=np.float32)
        lo_b, hi_b = self._upload(lo), self._upload(hi)
        # per axis: numpy reduces a column ~10x faster than an (n, 3) array along axis 0
        centre = [0.5 * (lo[:, a] + hi[:, a]) for a in range(3)]
        c_min = np.array([c.min() for c in centre])
        c_max = np.array([c.max() for c in centre])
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
        cl.enqueue_copy(self.queue, keys_b, keys, is_blocking=False)

        f4 = 16
        node_lo, node_hi = self._buffer(f4 * total), self._buffer(f4 * total)
        children = self._buffer(8 * total)
        count_b, cost_b = self._buffer(4 * total), self._buffer(4 * total)
        leaf_b = self._buffer(total)
        # the clusters entering pass 0 are the leaves, read where init_leaves wrote them (rows
        # 0..n-1 of the nodes), not from a copy (two float4 arrays fewer to write, 42 MB at
        # 1.31M triangles, most of it the first writes to new pages)
        c_lo = [node_lo, self._buffer(f4 * n), self._buffer(f4 * n)]
        c_hi = [node_hi, self._buffer(f4 * n), self._buffer(f4 * n)]
        c_id = [self._buffer(4 * n), self._buffer(4 * n)]
        c_id.append(c_id[0])
        start_b, depth_b, kept_b = self._buffer(4 * total), self._buffer(4 * total), None
        kept_b = self._buffer(total)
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
            c_id[0],
            count_b,
            cost_b,
            leaf_b,
        )

        passes, count, next_id, cur = self._ploc_passes(
            n, c_lo, c_hi, c_id, node_lo, node_hi, children
        )
        t["ploc"] = time.perf_counter()

        tc, max_leaf = np.float32(shape.traversal_cost), np.int32(shape.max_leaf)
        node_bufs = (count_b, cost_b, leaf_b, start_b, depth_b, kept_b)

        def node_pass(mode: int, first: int, size: int) -> None:  # 0: sah_up, 1: order_down
            self._run("node_pass", size, np.int32(mode), node_lo, node_hi, children,
                      np.int32(first), np.int32(size), tc, ci, max_leaf, *node_bufs)  # fmt: skip

        for first, size in passes:
            node_pass(0, first, size)
        # The last clusters (at most host_tail) are clustered on the host: the passes there
        # merge a few pairs each, not worth a launch. Their nodes take the last ids. Only the
        # clusters' rows travel (the whole arrays were ~20 MB each way at 1.31M triangles).
        cluster_count_b, cluster_cost_b = self._buffer(4 * count), self._buffer(4 * count)
        cluster_bufs = (count_b, cost_b, start_b, depth_b, kept_b)
        # mode 0 (gather_clusters) reads no rows_kept: any buffer
        self._run("cluster_rows", count, np.int32(0), c_id[cur], np.int32(count), *cluster_bufs,
                  cluster_count_b, cluster_cost_b, cluster_count_b)  # fmt: skip
        ids = self._read(c_id[cur], np.int32, count)
        cluster_count = self._read(cluster_count_b, np.int32, count)
        cluster_cost = self._read(cluster_cost_b, np.float32, count)
        tail = _host_tail(
            self._read(c_lo[cur], np.float32, 4 * count).reshape(count, 4)[:, :3],
            self._read(c_hi[cur], np.float32, 4 * count).reshape(count, 4)[:, :3],
            ids,
            cluster_count,
            cluster_cost,
            next_id,
            shape,
            self.tail_radius,
        )
        assert next_id + len(tail["children"]) == total
        t["sah+tail"] = time.perf_counter()
        # start, depth, kept of the host's nodes and of the clusters under them, in rows
        # [0, count) for the clusters and [count, count + k) for nodes next_id.. (local ids)
        k = total - next_id
        local = count + k
        start = np.zeros(local, dtype=np.int32)
        depth = np.zeros(local, dtype=np.int32)
        kept = np.zeros(local, dtype=np.uint8)
        kept[local - 1] = 1
        leaf = np.zeros(local, dtype=np.uint8)
        leaf[count:] = tail["leaf"]
        local_count = np.concatenate([cluster_count, tail["count"]])
        local_children = tail["children"].astype(np.int64)
        # a child's local row: its cluster position, or count + (id - next_id) for host nodes
        by_id = np.argsort(ids)
        position = np.minimum(np.searchsorted(ids[by_id], local_children), count - 1)
        local_children = np.where(
            local_children >= next_id, count + local_children - next_id, by_id[position]
        )
        for first, size in reversed(tail["passes"]):
            m = count + np.arange(first - next_id, first - next_id + size)
            c = local_children[m - count]
            kids_kept = kept[m] & (leaf[m] == 0)
            for side in (0, 1):
                start[c[:, side]] = start[m] + (local_count[c[:, 0]] if side else 0)
                depth[c[:, side]] = depth[m] + 1
                kept[c[:, side]] = kids_kept
        f4 = 16
        rows = [self._upload(a[:count]) for a in (start, depth, kept)]
        self._run("cluster_rows", count, np.int32(1), c_id[cur], np.int32(count), *cluster_bufs,
                  *rows)  # fmt: skip
        if k:
            for buf, host, size in (
                (node_lo, tail["lo"], f4),
                (node_hi, tail["hi"], f4),
                (children, tail["children"], 8),
                (count_b, tail["count"], 4),
                (leaf_b, tail["leaf"], 1),
                (start_b, start[count:], 4),
                (depth_b, depth[count:], 4),
                (kept_b, kept[count:], 1),
            ):
                cl.enqueue_copy(self.queue, buf, host, dst_offset=size * next_id, is_blocking=False)
        for first, size in reversed(passes):
            node_pass(1, first, size)
        t["order"] = time.perf_counter()
        order_b = self._buffer(4 * n)
        self._run("scatter_order", n, keys_b, index_mask, start_b, np.int32(n), order_b)
        order = self._read(order_b, np.int32, n)
        self.passes = len(passes) + len(tail["passes"])
        t["order"] = time.perf_counter()
        names = list(t)
        self.timings = {b: t[b] - t[a] for a, b in zip(names, names[1:], strict=False)}
        root_lo = tail["lo"][-1, :3] if k else None
        root_hi = tail["hi"][-1, :3] if k else None
        return DeviceTree(
            self,
            shape,
            n,
            order,
            {
                "lo": node_lo,
                "hi": node_hi,
                "children": children,
                "count": count_b,
                "leaf": leaf_b,
                "start": start_b,
                "depth": depth_b,
                "kept": kept_b,
            },
            root_lo,
            root_hi,
            bool(tail["leaf"][-1]) if k else False,
            tail["root_cost"],
            passes + tail["passes"],
        )


class DeviceTree:
    """tree()'s result: the leaf order ``order`` on the host, the binary tree on the device (its
    root the last node), read back for pyrt/bvh.py's collapse (``binary()``) or collapsed into
    wide nodes on the device (``wide()``)."""

    def __init__(
        self, builder, shape, n, order, bufs, root_lo, root_hi, root_leaf, root_cost, passes
    ):
        self.builder, self.shape, self.n, self.order = builder, shape, n, order
        self.bufs = bufs
        self.root_lo, self.root_hi, self.root_leaf = root_lo, root_hi, root_leaf
        self.root_cost = root_cost
        self.passes = passes  # (first node id, nodes) of every pass, the host's last

    def release(self) -> None:
        """Frees the tree's device buffers (binary() and wide() need them)."""
        for buf in self.bufs.values():
            buf.release()
        self.bufs = {}

    def binary(self) -> dict:
        """The kept nodes (every ancestor interior) read back and renumbered: interior node of
        rank q (the root, the last node, first) gets its children at 2q + 1 and 2q + 2, the root
        is 0: arrays lo, hi, start, count, fc (first child, -1 for a leaf), depth, order."""
        b, q, n = self.builder, self.bufs, self.n
        total = 2 * n - 1
        kept_h = b._read(q["kept"], np.uint8, total).view(bool)
        leaf_h = b._read(q["leaf"], np.uint8, total).view(bool)
        kids = b._read(q["children"], np.int32, 2 * total).reshape(total, 2)
        interior = np.flatnonzero(kept_h & ~leaf_h)[::-1]
        final = 2 * len(interior) + 1
        old = np.empty(final, dtype=np.int32)
        old[0] = total - 1
        old[1::2] = kids[interior, 0]
        old[2::2] = kids[interior, 1]
        new_id = np.empty(total, dtype=np.int32)
        new_id[old] = np.arange(final, dtype=np.int32)
        fc = np.full(final, -1, dtype=np.int64)
        fc[new_id[interior]] = 2 * np.arange(len(interior), dtype=np.int64) + 1
        old_b = b._upload(old)
        out_lo, out_hi, info_b = b._buffer(16 * final), b._buffer(16 * final), b._buffer(16 * final)
        b._run(
            "gather_kept",
            final,
            old_b,
            np.int32(final),
            q["lo"],
            q["hi"],
            q["start"],
            q["count"],
            q["depth"],
            out_lo,
            out_hi,
            info_b,
        )
        info = b._read(info_b, np.int32, 4 * final).reshape(final, 4)
        return {
            "lo": b._read(out_lo, np.float32, 4 * final).reshape(final, 4)[:, :3],
            "hi": b._read(out_hi, np.float32, 4 * final).reshape(final, 4)[:, :3],
            "start": info[:, 0].astype(np.int64),
            "count": info[:, 1].astype(np.int64),
            "fc": fc,
            "depth": int(info[:, 2].max()) + 1,
            "order": self.order,
        }

    def wide(self, sah: bool | None = None) -> _bvh.BVH:
        """The tree collapsed into shape.width-wide nodes by kernels/bvh_build.cl's collapse_*
        kernels: the records pyrt/bvh.py _collapse makes of binary() (tests/test_bvh_device.py
        compares them), and the SAH cost of the cut tree (sah_up's, relative to the root's
        area). A tree that is one leaf takes pyrt/bvh.py's collapse. With `sah` (default
        SAH_COLLAPSE), the least-SAH collapse instead (collapse_cost, collapse_open_sah)."""
        sah = SAH_COLLAPSE if sah is None else sah
        if self.root_lo is None or self.root_leaf:
            t = self.binary()
            return _bvh._finish(
                t["lo"], t["hi"], t["start"], t["count"], t["fc"], t["order"], t["depth"],
                self.shape,
            )  # fmt: skip
        b, q, width = self.builder, self.bufs, self.shape.width
        capacity = self.n  # wide nodes: at most the binary tree's interior nodes
        root = np.int32(2 * self.n - 2)
        wide_node = b._buffer(4 * capacity)
        cl.enqueue_copy(b.queue, wide_node, np.array([root], dtype=np.int32), is_blocking=False)
        slot_node = b._buffer(4 * width * capacity)
        slot_wide = b._buffer(4 * width * capacity)
        inner_count, offsets = b._buffer(4 * capacity), b._buffer(4 * capacity)
        wave_size = b._buffer(4)
        lo32, hi32 = self.root_lo.astype(np.float32), self.root_hi.astype(np.float32)
        root_area = np.float64(max(float(_bvh._area(lo32, hi32)), 1e-30))
        w4 = np.int32(width)
        ci = np.float32(_bvh.INTERSECT_COST)
        base = np.int32(self.n)
        if sah:
            cost_b = b._buffer(4 * width * (self.n - 1))
            tc = np.float32(self.shape.traversal_cost)
            for kernel, f, c in _cost_launches(self.passes):
                b._run(kernel, c if kernel == "collapse_cost" else 1, q["children"],
                       np.int32(f), np.int32(c), w4, q["leaf"], q["kept"], q["count"], q["lo"],
                       q["hi"], tc, ci, base, cost_b)  # fmt: skip
        waves: list[tuple[int, int]] = []
        first, count = 0, 1
        size_h = np.empty(1, dtype=np.int32)
        while count:
            waves.append((first, count))
            f, c = np.int32(first), np.int32(count)
            if sah:
                b._run("collapse_open_sah", count, wide_node, f, c, w4, q["children"],
                       q["leaf"], q["count"], q["lo"], q["hi"], cost_b, ci, base, slot_node,
                       inner_count)  # fmt: skip
            else:
                b._run("collapse_open", count, wide_node, f, c, w4, q["children"], q["leaf"],
                       q["lo"], q["hi"], root_area, slot_node, inner_count)  # fmt: skip
            b._run("collapse_scan", 1, inner_count, f, c, offsets, wave_size)
            b._run("collapse_next", count, f, c, w4, offsets, slot_node, q["leaf"], wide_node,
                   slot_wide)  # fmt: skip
            cl.enqueue_copy(b.queue, size_h, wave_size)
            first, count = first + count, int(size_h[0])
        total = first
        size_b, pushes_b = b._buffer(4 * total), b._buffer(4 * total)
        position_b, stack_b = b._buffer(4 * total), b._buffer(4 * total)
        for f, c in reversed(waves):
            b._run("collapse_sizes", c, np.int32(f), np.int32(c), w4, slot_wide, size_b,
                   pushes_b)  # fmt: skip
        zero = np.zeros(1, dtype=np.int32)
        cl.enqueue_copy(b.queue, position_b, zero, is_blocking=False)
        cl.enqueue_copy(b.queue, stack_b, zero, is_blocking=False)
        for f, c in waves:
            b._run("collapse_positions", c, np.int32(f), np.int32(c), w4, slot_wide, size_b,
                   pushes_b, position_b, stack_b)  # fmt: skip
        records = b._buffer(32 * width * total)
        stats_b = b._upload(np.zeros(4, dtype=np.int32))
        b._run("collapse_write", total, np.int32(total), w4, slot_node, slot_wide, position_b,
               stack_b, pushes_b, q["lo"], q["hi"], q["start"], q["count"], q["depth"], records,
               stats_b)  # fmt: skip
        nodes = np.empty(total, dtype=layout.bvh_node(width))
        cl.enqueue_copy(b.queue, nodes, records)
        stats = b._read(stats_b, np.int32, 4)
        half_area = max(float(_bvh._area(lo32, hi32)) / 2.0, 0.5e-30)
        sah = self.root_cost / half_area
        return _bvh.BVH(nodes, self.order, sah, int(stats[0]) + 1, int(stats[2]), int(stats[1]))


def _cluster_slot(p: int) -> int:
    """Which of the cluster buffers (tree()'s c_lo, c_hi, c_id) holds the clusters entering
    pass p: 0 (the leaves) for the first pass, then 1 and 2 by turns."""
    return 0 if p == 0 else 1 + (p - 1) % 2


def _cost_launches(passes: list[tuple[int, int]]) -> list[tuple[str, int, int]]:
    """collapse_cost's launches over the passes (first node id, nodes), children first: one a
    pass of SERIAL_BELOW nodes or more, and one collapse_cost_serial item for each run of
    smaller passes whose ids follow on (on the 1.31M-triangle sphere 154 passes, the last 130 of
    1-239 nodes: 25 launches)."""
    launches: list[tuple[str, int, int]] = []
    for f, c in passes:
        if c >= SERIAL_BELOW:
            launches.append(("collapse_cost", f, c))
        elif launches and launches[-1][0] == "collapse_cost_serial" and sum(launches[-1][1:]) == f:
            launches[-1] = ("collapse_cost_serial", launches[-1][1], launches[-1][2] + c)
        else:
            launches.append(("collapse_cost_serial", f, c))
    return launches


def _mutual(nn: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which clusters merge with their nearest neighbour (the left one of a mutual pair) and
    which stay in the list (all but the right one of a mutual pair)."""
    mutual = nn[nn] == idx
    return mutual & (idx < nn), ~mutual | (idx < nn)


def _half_area(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    d = np.maximum(hi - lo, 0.0)
    return d[..., 0] * d[..., 1] + d[..., 1] * d[..., 2] + d[..., 2] * d[..., 0]


def _host_nearest(lo: np.ndarray, hi: np.ndarray, radius: int) -> np.ndarray:
    """kernels/bvh_build.cl ploc_nearest in numpy: the same pair order (distance, gap, even
    left position first, left position), so mutual pairs are found the same way."""
    count = len(lo)
    i = np.arange(count)
    best = np.full(count, np.inf)
    best_j = np.where(i == 0, 1, i - 1)
    for gap in range(1, radius + 1):
        for sign in (-1, 1):
            j = i + sign * gap
            ok = (j >= 0) & (j < count)
            jj = np.clip(j, 0, count - 1)
            d = _half_area(np.minimum(lo, lo[jj]), np.maximum(hi, hi[jj]))
            d = np.where(ok, d, np.inf)
            # candidates come by increasing gap, so at equal distance a new one wins only
            # over an old one of the same gap: the left of the pair at an even position first
            bg = np.abs(best_j - i)
            left_new, left_old = np.minimum(i, j), np.minimum(i, best_j)
            tie = (bg == gap) & (
                ((left_new & 1) < (left_old & 1))
                | (((left_new & 1) == (left_old & 1)) & (left_new < left_old))
            )
            better = ok & ((d < best) | ((d == best) & tie))
            best = np.where(better, d, best)
            best_j = np.where(better, j, best_j)
    return best_j


def _host_tail(lo, hi, ids, cluster_count, cluster_cost, next_id, shape, radius) -> dict:
    """PLOC passes on the host over the last clusters (boxes lo, hi, node ids ``ids``, their
    primitive counts and SAH costs), down to one, with sah_up's leaf choice: the new nodes'
    (ids next_id on) lo, hi (float4 rows), children, count, leaf and cost, and the passes as
    (first id, nodes)."""
    lo, hi = lo.astype(np.float64), hi.astype(np.float64)
    ids = ids.astype(np.int64)
    out_lo, out_hi, out_children, out_count, out_leaf = [], [], [], [], []
    passes = []
    nid = next_id
    cnt = cluster_count.astype(np.int64)
    cost = cluster_cost.astype(np.float64)
    while len(ids) > 1:
        nn = _host_nearest(lo, hi, radius)
        merge, keep = _mutual(nn, np.arange(len(ids)))
        a = np.flatnonzero(merge)
        b = nn[a]
        m_lo, m_hi = np.minimum(lo[a], lo[b]), np.maximum(hi[a], hi[b])
        prims = cnt[a] + cnt[b]
        area = _half_area(m_lo.astype(np.float32), m_hi.astype(np.float32)).astype(np.float64)
        interior = shape.traversal_cost * area + cost[a] + cost[b]
        as_leaf_cost = _bvh.INTERSECT_COST * prims * area
        as_leaf = (prims <= shape.max_leaf) & (as_leaf_cost <= interior)
        new_ids = nid + np.arange(len(a))
        passes.append((nid, len(a)))
        out_lo.append(m_lo)
        out_hi.append(m_hi)
        out_children.append(np.stack([ids[a], ids[b]], axis=1))
        out_count.append(prims)
        out_leaf.append(as_leaf)
        nid += len(a)
        lo[a], hi[a], ids[a] = m_lo, m_hi, new_ids
        cnt[a] = prims
        cost[a] = np.where(as_leaf, as_leaf_cost, interior)
        lo, hi, ids, cnt, cost = lo[keep], hi[keep], ids[keep], cnt[keep], cost[keep]
    root_cost = float(cost[0])
    k = nid - next_id
    four = np.zeros((k, 4), dtype=np.float32)
    box_lo, box_hi = four.copy(), four.copy()
    if k:
        box_lo[:, :3] = np.concatenate(out_lo)
        box_hi[:, :3] = np.concatenate(out_hi)

    def cat(parts, dtype, empty_shape):
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(empty_shape, dtype)

    return {
        "lo": box_lo,
        "hi": box_hi,
        "children": cat(out_children, np.int32, (0, 2)),
        "count": cat(out_count, np.int32, 0),
        "leaf": cat(out_leaf, np.uint8, 0),
        "passes": passes,
        "root_cost": root_cost,
    }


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
    t = builder(device).tree(lo, hi, shape).binary()
    return t["lo"], t["hi"], t["start"], t["count"], t["fc"], t["order"], t["depth"]


def device_tree(lo: np.ndarray, hi: np.ndarray, shape: _bvh.TreeShape, device=None) -> DeviceTree:
    """The device build's tree of boxes lo..hi (n >= 2) with its leaf order, left on the device
    for DeviceTree.wide()."""
    return builder(device).tree(lo, hi, shape)
