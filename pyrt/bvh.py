"""Binned-SAH BVH over primitive bounding boxes, built breadth-first with vectorized numpy.

All nodes of one tree level are split at once: one pass of array operations per level (no
Python loop per primitive or per node). Each node takes the cheapest of up to BINS centroid
bins under the surface-area heuristic, or becomes a leaf. The binary tree is then collapsed
into a 4- or 8-wide tree (``tree_shape``) in the layout ``layout.bvh_node`` (all children's
boxes stored in the parent, component-major, so kernels/bvh.cl tests them with one vector
operation per plane), numbered depth-first.

Three builders make the same kind of tree (``build_bvh``'s ``method``; "auto", the default,
takes the device build from DEVICE_FROM primitives on and the numpy one below):

- ``method="device"``: PLOC clustering over Morton-sorted centroids in OpenCL kernels
  (pyrt/bvh_device.py, kernels/bvh_build.cl), its binary tree cut into leaves for the least SAH
  cost and collapsed into wide nodes there too (the records _collapse makes of it; with
  DEVICE_COLLAPSE False it is read back and collapsed here). SAH cost ~1.08x the reference's;
  benchmarks/README.md has the times.
- ``method="numpy"`` (~1M triangles in 2.8 s here, 5-11 s under load): the active primitives' boxes
  are kept component-major (lo xyz, -hi xyz) and physically in node order, so every pass reads
  memory in sequence; each level partitions them stably (row-wise scatters, no index indirection).
  Bins are filled with 1-D ``np.minimum.at`` (fast in numpy 2) into bin-major tables whose
  prefix/suffix scans are whole-row minimums. Each node bins along its widest centroid axis only,
  and levels whose nodes are small use fewer bins (4..16).
- ``build_bvh(..., reference=True)``: the original full binned SAH (16 bins on all three
  axes, 2-D ``ufunc.at``), about 8x slower; kept to check the fast one's SAH cost (within
  ~3-4% of it on the meshes of tests/test_bvh_scale.py and benchmarks/bench_meshes.py).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import layout

BINS = 16
MEDIAN_DEPTH = 32  # from this depth on, split in halves: a binary depth below 32 + 31
INTERSECT_COST = 1.0


@dataclass(frozen=True)
class TreeShape:
    """How wide the flattened tree is, and the SAH parameters its binary build tree uses."""

    width: int  # children per node: one of layout.BVH_WIDTHS
    traversal_cost: float  # SAH cost of visiting a node, relative to one primitive test
    max_leaf: int  # a node with more primitives is always split


# Measured on PoCL here (`python benchmarks/bench_ab.py bvh-width`, in one process): 8-wide
# nodes with leaves of up to 8 traced displaced-sphere meshes of 288 to 1M triangles 6-17%
# faster than 4-wide ones; scenes of a few shapes went either way (cornell_diffuse 0.85x,
# cornell_box 1.22x; those now take the packet tracer, kernels/packet.cl).
NARROW = TreeShape(width=4, traversal_cost=1.0, max_leaf=4)
WIDE = TreeShape(width=8, traversal_cost=1.5, max_leaf=8)
WIDE_FROM = 256  # primitives
# Scenes mostly of triangles: kernels/bvh.cl tests a leaf's triangles 8 at a time (their
# corners stored in blocks of 8), so a leaf of 8 costs about what one triangle did, and fuller
# leaves pay. SAH node cost 4 against WIDE's 1.5, measured in one process (200k incoherent
# rays on displaced spheres): 2k triangles 1.05x, 20k 1.07x, 200k 1.17-1.20x, 1M 1.15-1.16x;
# node costs 6 and 8 gave the same within 2-4%, 2.5 was 0.9-1.0x of 4. Not for analytic shapes,
# tested one at a time in a leaf: 400 spheres rendered 0.86x as fast with it.
MESH = TreeShape(width=8, traversal_cost=4.0, max_leaf=8)


def tree_shape(primitives: int, triangles: int = 0) -> TreeShape:
    """The tree for `primitives` boxes, `triangles` of which are triangles."""
    if primitives < WIDE_FROM:
        return NARROW
    return MESH if 2 * triangles >= primitives else WIDE


@dataclass
class BVH:
    nodes: np.ndarray  # layout.bvh_node(width)
    primitive_index: np.ndarray  # int32, leaf order -> primitive id
    sah_cost: float
    depth: int  # of the binary build tree
    leaf_count: int = 0
    stack_bound: int = 0  # traversal stack entries the wide tree can need at most

    @property
    def width(self) -> int:
        return int(self.nodes.dtype["child"].shape[0])

    @property
    def nbytes(self) -> int:
        return int(self.nodes.nbytes + self.primitive_index.nbytes)


@dataclass
class _Levels:
    """Build nodes level by level; children of node i are first_child[i] and first_child[i] + 1."""

    lo: list = field(default_factory=list)
    hi: list = field(default_factory=list)
    start: list = field(default_factory=list)  # first entry in the final primitive order
    count: list = field(default_factory=list)
    first_child: list = field(default_factory=list)  # -1 for a leaf


def _area(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    d = np.maximum(hi - lo, 0.0)
    return 2.0 * (d[..., 0] * d[..., 1] + d[..., 1] * d[..., 2] + d[..., 2] * d[..., 0])


def _running_min(table: np.ndarray, reverse: bool = False) -> np.ndarray:
    """Running minimum over axis 1 of (rows, bins, nodes), from the left or from the right; a
    loop of whole-row minimums is much faster than ``minimum.accumulate`` along a middle axis."""
    out = table.copy()
    bins = table.shape[1]
    steps = range(bins - 2, -1, -1) if reverse else range(1, bins)
    for b in steps:
        prev = b + 1 if reverse else b - 1
        np.minimum(out[:, prev], out[:, b], out=out[:, b])
    return out


def _box_area(box: np.ndarray) -> np.ndarray:
    """Half the surface area of boxes stored as (lo xyz, -hi xyz) along axis 0 (empty: 0)."""
    d = box[:3] + box[3:]  # minus the extents
    np.minimum(d, 0.0, out=d)
    return d[0] * d[1] + d[1] * d[2] + d[2] * d[0]


def _split_costs(table: np.ndarray, bin_count: np.ndarray, counts: np.ndarray, shape: TreeShape):
    """SAH cost of the bins - 1 planes of every node, (bins - 1, a), the left counts, and the
    nodes' boxes. table is (6, bins, a): each bin's box as (lo, -hi); bin_count is (bins, a)."""
    left = _running_min(table)
    right = _running_min(table, reverse=True)
    node_box = left[:, -1]
    inv_parent = 1.0 / np.maximum(_box_area(node_box), 1e-30)
    left_n = np.cumsum(bin_count, axis=0)[:-1]
    right_n = counts[None, :] - left_n
    weighted = _box_area(left[:, :-1]) * left_n
    weighted += _box_area(right[:, 1:]) * right_n
    cost = shape.traversal_cost + INTERSECT_COST * weighted * inv_parent
    cost[(left_n == 0) | (right_n == 0)] = np.inf
    return cost, left_n, node_box


# How build_bvh builds: "numpy" (_build_sorted), "device" (PLOC in OpenCL kernels,
# pyrt/bvh_device.py), "reference" (_build_reference), or "auto": the device from DEVICE_FROM
# primitives on, numpy below (where it takes milliseconds and the device program's build, or
# its load from the kernel cache, would cost more). Measured (benchmarks/README.md, "BVH build
# on the device"): 998k triangles in 0.49 s against numpy's 2.81 s on the nearly quiet 2-core
# machine, SAH cost 1.086x the reference's (numpy 1.036x).
DEFAULT_METHOD = "auto"
METHODS = ("auto", "numpy", "device", "reference")
DEVICE_FROM = 50_000


def build_bvh(
    lo: np.ndarray,
    hi: np.ndarray,
    reference: bool = False,
    shape: TreeShape | None = None,
    triangles: int = 0,
    method: str | None = None,
) -> BVH:
    """BVH over boxes ``lo[i]..hi[i]`` (float arrays of shape (N, 3), N >= 1), `triangles` of
    which bound triangles, of the shape ``tree_shape(N, triangles)`` unless one is given, built
    by ``method`` (one of METHODS; ``reference=True`` is method "reference"; default
    DEFAULT_METHOD)."""
    return _start(lo, hi, reference, shape, triangles, method)[1]()


class PendingBVH:
    """build_bvh's tree whose collapse into wide nodes runs in a thread (start_bvh): its leaf
    order ``primitive_index`` is final at once, ``result()`` waits for the BVH (whose
    primitive_index is that same array)."""

    def __init__(self, order: np.ndarray, collapse: Callable[[], BVH]) -> None:
        self.primitive_index: np.ndarray = order
        self._done: dict[str, object] = {}
        self._thread = threading.Thread(target=self._collapse, args=(collapse,), daemon=True)
        self._thread.start()

    def _collapse(self, collapse: Callable[[], BVH]) -> None:
        try:
            self._done["bvh"] = collapse()
        except BaseException as exc:  # given to the caller of result()
            self._done["error"] = exc

    def result(self) -> BVH:
        self._thread.join()
        if "error" in self._done:
            raise self._done["error"]  # type: ignore[misc]
        return self._done["bvh"]  # type: ignore[return-value]


def start_bvh(lo: np.ndarray, hi: np.ndarray, triangles: int = 0) -> PendingBVH:
    """build_bvh(lo, hi, triangles=triangles) with its collapse into wide nodes (numpy, or the
    device's kernels driven from the thread) left to a thread, so that the caller's work on the
    leaf order (pyrt/flatten.py's renumbering and packing of the triangles, numpy that releases
    the GIL) runs beside it."""
    return PendingBVH(*_start(lo, hi, False, None, triangles, None))


# The device build's collapse into wide nodes: on the device (kernels/bvh_build.cl collapse_*),
# or, False, its binary tree read back and collapsed by _collapse (the same records).
DEVICE_COLLAPSE = True


def _start(
    lo: np.ndarray,
    hi: np.ndarray,
    reference: bool,
    shape: TreeShape | None,
    triangles: int,
    method: str | None,
) -> tuple[np.ndarray, Callable[[], BVH]]:
    """The leaf order of the tree build_bvh builds, and the call that collapses it into the
    BVH."""
    parts = _binary_tree(lo, hi, reference, shape, triangles, method, wide=DEVICE_COLLAPSE)
    if not isinstance(parts, tuple):  # a bvh_device.DeviceTree
        tree = parts

        def collapse() -> BVH:
            try:
                return tree.wide()
            finally:
                tree.release()  # ~250 MB at 1.31M triangles, not kept beside flatten's arrays

        return tree.order, collapse
    return parts[5], lambda: _finish(*parts)


def _binary_tree(
    lo: np.ndarray,
    hi: np.ndarray,
    reference: bool,
    shape: TreeShape | None,
    triangles: int,
    method: str | None,
    wide: bool = False,
):
    """The binary build tree as _finish's arguments, or with `wide` where the device builds it,
    its bvh_device.DeviceTree (whose wide() collapses it on the device)."""
    method = "reference" if reference else (method or DEFAULT_METHOD)
    if method not in METHODS:
        raise ValueError(f"unknown BVH build method {method!r} (one of {', '.join(METHODS)})")
    lo = np.asarray(lo, dtype=np.float32)
    hi = np.asarray(hi, dtype=np.float32)
    n = len(lo)
    if n == 0:
        raise ValueError("a BVH needs at least one primitive")
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise ValueError("a BVH needs finite primitive bounds")
    shape = shape or tree_shape(n, triangles)
    if method == "auto":
        method = "device" if n >= DEVICE_FROM else "numpy"
        if method == "device":
            import pyopencl as cl

            from .device import DeviceError

            try:
                return _build_device(lo, hi, shape, wide)
            except (DeviceError, cl.Error):  # no usable OpenCL device: the numpy build
                method = "numpy"
    if method == "device":
        return _build_device(lo, hi, shape, wide)
    if method == "reference":
        levels, order, depth = _build_reference(lo, hi, shape)
    else:
        levels, order, depth = _build_sorted(lo, hi, shape)
    return _flatten(levels, order, depth, shape)


def _build_device(lo: np.ndarray, hi: np.ndarray, shape: TreeShape, wide: bool = False):
    from . import bvh_device

    if wide and len(lo) > 1:
        return bvh_device.device_tree(lo, hi, shape)
    node_lo, node_hi, start, count, fc, order, depth = bvh_device.binary_tree(lo, hi, shape)
    return node_lo, node_hi, start, count, fc, order, depth, shape


def _build_sorted(
    lo: np.ndarray, hi: np.ndarray, shape: TreeShape
) -> tuple[_Levels, np.ndarray, int]:
    n = len(lo)
    # The active primitives' boxes, component-major (lo xyz, -hi xyz), physically in node
    # order: each level partitions them in place of an index, so every pass reads memory in
    # sequence, and 1-D ``ufunc.at`` (fast in numpy 2) fills the bin tables.
    box = np.concatenate([lo.T, -hi.T]).astype(np.float32)
    ids = np.arange(n, dtype=np.int32)
    final = np.empty(n, dtype=np.int32)
    levels = _Levels()
    node_start = np.zeros(1, dtype=np.int64)  # in the final order
    counts = np.array([n], dtype=np.int64)
    depth = 0
    while len(counts):
        a = len(counts)
        total = int(counts.sum())
        offsets = np.zeros(a, dtype=np.int64)
        np.cumsum(counts[:-1], out=offsets[1:])
        node_of = np.repeat(np.arange(a, dtype=np.int64), counts)
        rank = np.arange(total, dtype=np.int64) - offsets[node_of]
        # Fewer bins where nodes are small: a bin per primitive or two is all a split can use.
        bins_here = int(min(BINS, max(4, 2 ** np.ceil(np.log2(max(total / a, 1.0))))))

        centre = box[:3] - box[3:]  # twice the centroids
        c_lo = np.full((3, a), np.inf, dtype=np.float32)
        c_hi = np.full((3, a), -np.inf, dtype=np.float32)
        if total >= 64 * a:  # long node ranges: reduceat is fast there, ufunc.at elsewhere
            c_lo = np.minimum.reduceat(centre, offsets, axis=1)
            c_hi = np.maximum.reduceat(centre, offsets, axis=1)
        else:
            for axis in range(3):
                np.minimum.at(c_lo[axis], node_of, centre[axis])
                np.maximum.at(c_hi[axis], node_of, centre[axis])
        extent = c_hi - c_lo
        # Bin along each node's longest centroid axis only: a third of the work, and the
        # SAH cost stays within a few percent of binning all three (see benchmarks).
        widest = np.argmax(extent, axis=0)
        scale = np.where(extent > 0, bins_here / np.where(extent > 0, extent, 1), 0).astype(
            np.float32
        )

        nodes = np.arange(a)
        axis_of = widest[node_of]
        centre_w = np.where(axis_of == 0, centre[0], np.where(axis_of == 1, centre[1], centre[2]))
        bin_of = np.empty(total, dtype=np.int64)
        np.multiply(
            centre_w - c_lo[widest, nodes][node_of],
            scale[widest, nodes][node_of],
            out=bin_of,
            casting="unsafe",
        )
        np.minimum(bin_of, bins_here - 1, out=bin_of)
        key = bin_of * a + node_of  # bin-major tables: the scans below run over whole rows
        table = np.full((6, bins_here * a), np.inf, dtype=np.float32)
        for row in range(6):
            np.minimum.at(table[row], key, box[row])
        bin_count = np.bincount(key, minlength=bins_here * a).reshape(bins_here, a)
        table = table.reshape(6, bins_here, a)
        cost, left_n, node_box = _split_costs(table, bin_count, counts, shape)
        best_bin = np.argmin(cost, axis=0)
        best_cost = cost[best_bin, nodes]
        best_left = np.where(np.isfinite(best_cost), left_n[best_bin, nodes], counts // 2)
        levels.lo.append(node_box[:3].T)
        levels.hi.append(-node_box[3:].T)
        levels.start.append(node_start)
        levels.count.append(counts)

        leaf_cost = INTERSECT_COST * counts
        split = (counts > shape.max_leaf) | ((best_cost < leaf_cost) & (counts > 1))
        median = split & (~np.isfinite(best_cost) | (depth >= MEDIAN_DEPTH))
        best_left = np.where(median, counts // 2, best_left)

        # Leaves: their primitives leave the active set, into the final order.
        in_leaf = ~split[node_of]
        any_leaf = bool(in_leaf.any())
        if any_leaf:
            final[node_start[node_of[in_leaf]] + rank[in_leaf]] = ids[in_leaf]

        # Stable partition of every split node: primitives in bins <= best_bin go left.
        goes_left = bin_of <= best_bin[node_of]
        is_median = median[node_of]
        if is_median.any():
            goes_left = np.where(is_median, rank < best_left[node_of], goes_left)
        before = np.cumsum(goes_left) - goes_left  # exclusive prefix count of left-goers
        left_rank = before - before[offsets][node_of]
        kept_counts = np.where(split, counts, 0)
        new_offsets = np.zeros(a, dtype=np.int64)
        np.cumsum(kept_counts[:-1], out=new_offsets[1:])
        dest = np.where(goes_left, left_rank, best_left[node_of] + (rank - left_rank))
        dest += new_offsets[node_of]
        kept = int(kept_counts.sum())
        new_box = np.empty((6, kept), dtype=np.float32)
        new_ids = np.empty(kept, dtype=np.int32)
        if any_leaf:
            keep = ~in_leaf
            dest = dest[keep]
            for row in range(6):  # row by row: 3x faster than one 2-D scatter
                new_box[row][dest] = box[row][keep]
            new_ids[dest] = ids[keep]
        else:
            for row in range(6):
                new_box[row][dest] = box[row]
            new_ids[dest] = ids
        box, ids = new_box, new_ids

        split_ids = np.flatnonzero(split)
        next_id = sum(len(c) for c in levels.count)
        fc = np.full(a, -1, dtype=np.int64)
        fc[split_ids] = next_id + 2 * np.arange(len(split_ids))
        levels.first_child.append(fc)
        s_start = node_start[split_ids]
        s_left = best_left[split_ids]
        node_start = np.stack([s_start, s_start + s_left], axis=1).ravel()
        counts = np.stack([s_left, counts[split_ids] - s_left], axis=1).ravel()
        depth += 1
    return levels, final, depth


def _build_reference(
    lo: np.ndarray, hi: np.ndarray, shape: TreeShape
) -> tuple[_Levels, np.ndarray, int]:
    """Bins scattered with ufunc.at: the original, slow builder (for SAH comparisons)."""
    n = len(lo)
    centroid = 0.5 * (lo + hi)
    order = np.arange(n, dtype=np.int64)
    levels = _Levels()
    level_starts, level_counts = np.array([0]), np.array([n])
    next_id = 1
    depth = 0
    while len(level_starts):
        a = len(level_starts)
        offsets = np.concatenate([[0], np.cumsum(level_counts)[:-1]])
        total = int(level_counts.sum())
        node_of = np.repeat(np.arange(a), level_counts)
        pos = level_starts[node_of] + (np.arange(total) - offsets[node_of])
        prim = order[pos]
        p_lo, p_hi, c = lo[prim], hi[prim], centroid[prim]
        node_lo = np.minimum.reduceat(p_lo, offsets, axis=0)
        node_hi = np.maximum.reduceat(p_hi, offsets, axis=0)
        levels.lo.append(node_lo)
        levels.hi.append(node_hi)
        levels.start.append(level_starts)
        levels.count.append(level_counts)
        c_lo = np.minimum.reduceat(c, offsets, axis=0)
        c_hi = np.maximum.reduceat(c, offsets, axis=0)
        extent = c_hi - c_lo
        scale = np.where(extent > 0, BINS / np.where(extent > 0, extent, 1), 0.0)
        bins = np.clip(((c - c_lo[node_of]) * scale[node_of]).astype(np.int64), 0, BINS - 1)
        best_cost = np.full(a, np.inf)
        best_axis = np.zeros(a, dtype=np.int64)
        best_bin = np.zeros(a, dtype=np.int64)
        p_box = np.concatenate([p_lo, -p_hi], axis=1)
        for axis in range(3):
            key = node_of * BINS + bins[:, axis]
            cnt = np.bincount(key, minlength=a * BINS).reshape(a, BINS)
            b_box = np.full((a * BINS, 6), np.inf, dtype=np.float32)
            np.minimum.at(b_box, key, p_box)
            table = np.ascontiguousarray(b_box.reshape(a, BINS, 6).transpose(2, 1, 0))
            cost, _, _ = _split_costs(table, np.ascontiguousarray(cnt.T), level_counts, shape)
            arg = np.argmin(cost, axis=0)
            axis_cost = cost[arg, np.arange(a)]
            better = axis_cost < best_cost
            best_cost = np.where(better, axis_cost, best_cost)
            best_axis = np.where(better, axis, best_axis)
            best_bin = np.where(better, arg, best_bin)

        leaf_cost = INTERSECT_COST * level_counts
        split = (level_counts > shape.max_leaf) | ((best_cost < leaf_cost) & (level_counts > 1))
        median = split & (~np.isfinite(best_cost) | (depth >= MEDIAN_DEPTH))

        # Partition each split node's range: left side first, order kept (a stable partition).
        goes_left = bins[np.arange(total), best_axis[node_of]] <= best_bin[node_of]
        rank = np.arange(total) - offsets[node_of]
        goes_left = np.where(median[node_of], rank < level_counts[node_of] // 2, goes_left)
        in_split = split[node_of]
        left_counts = np.bincount(node_of, weights=goes_left & in_split, minlength=a).astype(
            np.int64
        )
        csum_left = np.cumsum(goes_left) - goes_left
        left_rank = csum_left - csum_left[offsets][node_of]
        right_rank = rank - left_rank
        new_rel = np.where(goes_left, left_rank, left_counts[node_of] + right_rank)
        order[level_starts[node_of[in_split]] + new_rel[in_split]] = prim[in_split]

        split_ids = np.flatnonzero(split)
        fc = np.full(a, -1, dtype=np.int64)
        fc[split_ids] = next_id + 2 * np.arange(len(split_ids))
        levels.first_child.append(fc)
        next_id += 2 * len(split_ids)
        s_start = level_starts[split_ids]
        s_left = left_counts[split_ids]
        s_count = level_counts[split_ids]
        level_starts = np.stack([s_start, s_start + s_left], axis=1).ravel()
        level_counts = np.stack([s_left, s_count - s_left], axis=1).ravel()
        depth += 1
    return levels, order.astype(np.int32), depth


def _flatten(levels: _Levels, order: np.ndarray, depth: int, shape: TreeShape) -> tuple:
    node_lo = np.concatenate(levels.lo)
    node_hi = np.concatenate(levels.hi)
    node_start = np.concatenate(levels.start)
    node_count = np.concatenate(levels.count)
    fc = np.concatenate(levels.first_child)
    return node_lo, node_hi, node_start, node_count, fc, order, depth, shape


def _finish(
    node_lo: np.ndarray,
    node_hi: np.ndarray,
    node_start: np.ndarray,
    node_count: np.ndarray,
    fc: np.ndarray,
    order: np.ndarray,
    depth: int,
    shape: TreeShape,
) -> BVH:
    """The BVH of a binary build tree: node 0 its root, interior node i's children at fc[i]
    and fc[i] + 1 (fc -1 for a leaf, whose primitives are order[start:start + count])."""
    interior = fc >= 0

    # SAH cost of the whole tree, relative to the root's area.
    root_area = max(float(_area(node_lo[0], node_hi[0])), 1e-30)
    areas = _area(node_lo.astype(np.float64), node_hi.astype(np.float64)) / root_area
    sah = float(
        shape.traversal_cost * areas[interior].sum()
        + INTERSECT_COST * (areas[~interior] * node_count[~interior]).sum()
    )
    leaf_count = int((~interior).sum())
    nodes, stack_bound = _collapse(node_lo, node_hi, node_start, node_count, fc, areas, shape)
    return BVH(nodes, order, sah, depth, leaf_count, stack_bound)


def empty_bvh() -> BVH:
    """A tree over nothing: one node whose slots are all empty (every ray misses)."""
    nodes = np.zeros(1, dtype=layout.bvh_node(NARROW.width))
    nodes["lo"], nodes["hi"], nodes["count"] = np.inf, -np.inf, -1
    return BVH(nodes, np.zeros(1, dtype=np.int32), 0.0, 0)


def _collapse(
    node_lo: np.ndarray,
    node_hi: np.ndarray,
    node_start: np.ndarray,
    node_count: np.ndarray,
    fc: np.ndarray,
    areas: np.ndarray,
    shape: TreeShape,
) -> tuple[np.ndarray, int]:
    """The binary build tree as a shape.width-wide tree, and the traversal stack it needs.

    Each wide node starts from a binary node's two children and repeatedly replaces its
    interior child of largest surface area (the one a ray most likely enters) by that child's
    two children, until it has shape.width slots or only leaves. The interior children left in
    its slots become the next wave of wide nodes: one vectorized pass per wave. Records are
    then numbered depth-first (a node's first interior child right after it), so a descending
    traversal mostly reads the next cache lines."""
    width = shape.width
    interior = fc >= 0
    if not interior[0]:  # a single leaf: one node with one slot
        waves = [(np.zeros(1, np.int64), np.full((1, width), -1, np.int64))]
        waves[0][1][0, 0] = 0
    else:
        waves = []
        frontier = np.zeros(1, dtype=np.int64)
        # a slot's score: its node's area if interior (it can be opened), else -1; kept per
        # slot and updated where a step changes it, not recomputed over all slots each step
        node_score = np.where(interior, areas, -1.0)
        while len(frontier):
            rows_all = np.arange(len(frontier))
            slots = np.full((len(frontier), width), -1, dtype=np.int64)
            slots[:, 0], slots[:, 1] = fc[frontier], fc[frontier] + 1
            score = np.full((len(frontier), width), -1.0)
            score[:, 0], score[:, 1] = node_score[slots[:, 0]], node_score[slots[:, 1]]
            for k in range(2, width):
                best = np.argmax(score[:, :k], axis=1)
                rows = np.flatnonzero(score[rows_all, best] >= 0.0)
                at = best[rows]
                opened = slots[rows, at]
                slots[rows, at] = fc[opened]
                slots[rows, k] = fc[opened] + 1
                score[rows, at] = node_score[fc[opened]]
                score[rows, k] = node_score[fc[opened] + 1]
            waves.append((frontier, slots))
            inner = slots[(slots >= 0) & interior[np.maximum(slots, 0)]]
            frontier = inner  # row-major: the next wave in slot order

    # Breadth-first ids of the wide nodes, then their depth-first positions from subtree sizes.
    total = sum(len(f) for f, _ in waves)
    wide_of = np.full(len(fc), -1, dtype=np.int64)
    offset = 0
    for frontier, _ in waves:
        wide_of[frontier] = offset + np.arange(len(frontier))
        offset += len(frontier)
    size = np.ones(total, dtype=np.int64)  # wide nodes in each subtree
    pushes = np.zeros(total, dtype=np.int64)  # stack entries a visit of the node may add
    for frontier, slots in reversed(waves):
        is_inner = (slots >= 0) & interior[np.maximum(slots, 0)]
        child = np.where(is_inner, wide_of[np.maximum(slots, 0)], 0)
        size[wide_of[frontier]] += np.where(is_inner, size[child], 0).sum(axis=1)
        pushes[wide_of[frontier]] = np.maximum(is_inner.sum(axis=1) - 1, 0)
    position = np.zeros(total, dtype=np.int64)
    stack = np.zeros(total, dtype=np.int64)  # stack depth on entering the node
    for frontier, slots in waves:
        is_inner = (slots >= 0) & interior[np.maximum(slots, 0)]
        child = np.where(is_inner, wide_of[np.maximum(slots, 0)], 0)
        before = np.cumsum(np.where(is_inner, size[child], 0), axis=1) - np.where(
            is_inner, size[child], 0
        )
        parent = wide_of[frontier]
        position[child[is_inner]] = (position[parent][:, None] + 1 + before)[is_inner]
        stack[child[is_inner]] = np.broadcast_to(
            (stack[parent] + pushes[parent])[:, None], child.shape
        )[is_inner]

    # the fields as plain arrays first, stored into the records once at the end (fancy
    # indexing of the structured records themselves was 0.4 s of a 1M-triangle build)
    dtype = layout.bvh_node(width)
    box_lo = np.empty((total, 3, width), dtype=np.float32)
    box_hi = np.empty((total, 3, width), dtype=np.float32)
    child_of = np.empty((total, width), dtype=dtype["child"].base)
    count_of = np.empty((total, width), dtype=dtype["count"].base)
    # per component: a 1-D gather is ~5x faster than one of (n, 3) rows (measured at 1M)
    lo_c = [np.ascontiguousarray(node_lo[:, a]) for a in range(3)]
    hi_c = [np.ascontiguousarray(node_hi[:, a]) for a in range(3)]
    for frontier, slots in waves:
        rows = position[wide_of[frontier]]
        safe = np.maximum(slots, 0)
        empty = slots < 0
        inner = ~empty & interior[safe]
        for a in range(3):
            box_lo[rows, a] = np.where(empty, np.inf, lo_c[a][safe])
            box_hi[rows, a] = np.where(empty, -np.inf, hi_c[a][safe])
        child_of[rows] = np.where(
            inner, position[wide_of[safe]], np.where(empty, 0, node_start[safe])
        )
        count_of[rows] = np.where(empty, -1, np.where(inner, 0, node_count[safe]))
    nodes = np.zeros(total, dtype=dtype)
    nodes["lo"], nodes["hi"], nodes["child"], nodes["count"] = box_lo, box_hi, child_of, count_of
    return nodes, int((stack + pushes).max())
