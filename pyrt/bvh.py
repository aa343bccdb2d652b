"""Binned-SAH BVH over primitive bounding boxes, built breadth-first with vectorized numpy.

All nodes of one tree level are split at once: one pass of array operations per level (no
Python loop per primitive or per node). Per level and axis, primitives are binned by centroid
into BINS bins per node; prefix/suffix unions of the bin boxes give the surface-area-heuristic
cost of every split plane; each node takes its cheapest split or becomes a leaf. The result is
flattened into the two-wide layout of ``layout.BVH_NODE`` (both children's boxes stored in the
parent), which kernels/bvh.cl traverses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import layout

BINS = 16
MAX_LEAF = 4  # a node with more primitives is always split
MEDIAN_DEPTH = 40  # from this depth on, split in halves: keeps the depth within the kernel's stack
TRAVERSAL_COST = 1.0
INTERSECT_COST = 1.0


@dataclass
class BVH:
    nodes: np.ndarray  # layout.BVH_NODE
    primitive_index: np.ndarray  # int32, leaf order -> primitive id
    sah_cost: float
    depth: int


def _area(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    d = np.maximum(hi - lo, 0.0)
    return 2.0 * (d[..., 0] * d[..., 1] + d[..., 1] * d[..., 2] + d[..., 2] * d[..., 0])


def build_bvh(lo: np.ndarray, hi: np.ndarray) -> BVH:
    """BVH over boxes ``lo[i]..hi[i]`` (float arrays of shape (N, 3), N >= 1)."""
    lo = np.asarray(lo, dtype=np.float32)
    hi = np.asarray(hi, dtype=np.float32)
    n = len(lo)
    if n == 0:
        raise ValueError("a BVH needs at least one primitive")
    centroid = 0.5 * (lo + hi)
    order = np.arange(n, dtype=np.int64)

    # Build nodes (breadth-first). Children of node i are first_child[i] and first_child[i] + 1.
    starts = [np.array([0])]
    counts = [np.array([n])]
    los, his, first_child = [], [], []
    next_id = 1
    level_start, level_starts, level_counts = 0, starts[0], counts[0]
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
        los.append(node_lo)
        his.append(node_hi)
        c_lo = np.minimum.reduceat(c, offsets, axis=0)
        c_hi = np.maximum.reduceat(c, offsets, axis=0)
        extent = c_hi - c_lo

        # Bin centroids: (total, 3) bin indices.
        scale = np.where(extent > 0, BINS / np.where(extent > 0, extent, 1), 0.0)
        bins = np.clip(((c - c_lo[node_of]) * scale[node_of]).astype(np.int64), 0, BINS - 1)
        best_cost = np.full(a, np.inf)
        best_axis = np.zeros(a, dtype=np.int64)
        best_bin = np.zeros(a, dtype=np.int64)
        parent_area = np.maximum(_area(node_lo, node_hi), 1e-30)
        for axis in range(3):
            key = node_of * BINS + bins[:, axis]
            cnt = np.bincount(key, minlength=a * BINS).reshape(a, BINS)
            b_lo = np.full((a * BINS, 3), np.inf, dtype=np.float32)
            b_hi = np.full((a * BINS, 3), -np.inf, dtype=np.float32)
            np.minimum.at(b_lo, key, p_lo)
            np.maximum.at(b_hi, key, p_hi)
            b_lo = b_lo.reshape(a, BINS, 3)
            b_hi = b_hi.reshape(a, BINS, 3)
            left_lo = np.minimum.accumulate(b_lo, axis=1)[:, :-1]
            left_hi = np.maximum.accumulate(b_hi, axis=1)[:, :-1]
            right_lo = np.minimum.accumulate(b_lo[:, ::-1], axis=1)[:, ::-1][:, 1:]
            right_hi = np.maximum.accumulate(b_hi[:, ::-1], axis=1)[:, ::-1][:, 1:]
            left_n = np.cumsum(cnt, axis=1)[:, :-1]
            right_n = level_counts[:, None] - left_n
            with np.errstate(invalid="ignore"):
                cost = TRAVERSAL_COST + INTERSECT_COST * (
                    np.where(left_n > 0, _area(left_lo, left_hi), 0.0) * left_n
                    + np.where(right_n > 0, _area(right_lo, right_hi), 0.0) * right_n
                ) / parent_area[:, None]
            cost = np.where((left_n > 0) & (right_n > 0), cost, np.inf)
            arg = np.argmin(cost, axis=1)
            axis_cost = cost[np.arange(a), arg]
            better = axis_cost < best_cost
            best_cost = np.where(better, axis_cost, best_cost)
            best_axis = np.where(better, axis, best_axis)
            best_bin = np.where(better, arg, best_bin)

        leaf_cost = INTERSECT_COST * level_counts
        want_split = (level_counts > MAX_LEAF) | ((best_cost < leaf_cost) & (level_counts > 1))
        median = want_split & (~np.isfinite(best_cost) | (depth >= MEDIAN_DEPTH))
        split = want_split

        # Partition each split node's range: left side first, order kept (a stable partition).
        goes_left = bins[np.arange(total), best_axis[node_of]] <= best_bin[node_of]
        rank = np.arange(total) - offsets[node_of]
        goes_left = np.where(median[node_of], rank < level_counts[node_of] // 2, goes_left)
        in_split = split[node_of]
        left_counts = np.bincount(node_of, weights=goes_left & in_split, minlength=a).astype(np.int64)
        csum_left = np.cumsum(goes_left) - goes_left
        left_rank = csum_left - csum_left[offsets][node_of]
        right_rank = rank - left_rank
        new_rel = np.where(goes_left, left_rank, left_counts[node_of] + right_rank)
        moved = in_split
        order[level_starts[node_of[moved]] + new_rel[moved]] = prim[moved]

        # Allocate children in pairs, in the order of the split nodes.
        split_ids = np.flatnonzero(split)
        children = next_id + 2 * np.arange(len(split_ids))
        fc = np.full(a, -1, dtype=np.int64)
        fc[split_ids] = children
        first_child.append(fc)
        next_id += 2 * len(split_ids)
        s_start = level_starts[split_ids]
        s_left = left_counts[split_ids]
        s_count = level_counts[split_ids]
        level_starts = np.stack([s_start, s_start + s_left], axis=1).ravel()
        level_counts = np.stack([s_left, s_count - s_left], axis=1).ravel()
        starts.append(level_starts)
        counts.append(level_counts)
        level_start += a
        depth += 1

    node_lo = np.concatenate(los)
    node_hi = np.concatenate(his)
    node_start = np.concatenate(starts)
    node_count = np.concatenate(counts)
    fc = np.concatenate(first_child)
    interior = fc >= 0

    # SAH cost of the whole tree, relative to the root's area.
    root_area = max(float(_area(node_lo[0], node_hi[0])), 1e-30)
    areas = _area(node_lo, node_hi) / root_area
    sah = float(
        TRAVERSAL_COST * areas[interior].sum()
        + INTERSECT_COST * (areas[~interior] * node_count[~interior]).sum()
    )

    # Flatten: one two-wide record per interior build node; leaves live in their parent's slot.
    flat_index = np.cumsum(interior) - 1
    if not interior[0]:
        nodes = np.zeros(1, dtype=layout.BVH_NODE)
        nodes["lo0"], nodes["hi0"] = node_lo[0], node_hi[0]
        nodes["child0"], nodes["count0"] = 0, n
        nodes["lo1"], nodes["hi1"] = np.inf, -np.inf
        nodes["child1"], nodes["count1"] = 0, -1
    else:
        ids = np.flatnonzero(interior)
        nodes = np.zeros(len(ids), dtype=layout.BVH_NODE)
        for side in (0, 1):
            child = fc[ids] + side
            is_leaf = ~interior[child]
            nodes[f"lo{side}"] = node_lo[child]
            nodes[f"hi{side}"] = node_hi[child]
            nodes[f"child{side}"] = np.where(is_leaf, node_start[child], flat_index[child])
            nodes[f"count{side}"] = np.where(is_leaf, node_count[child], 0)
    return BVH(nodes, order.astype(np.int32), sah, depth)
