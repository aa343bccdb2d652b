"""The fast BVH builder: a valid tree (every primitive in one leaf, boxes that contain their
contents, stack within the kernel's), and an SAH cost close to the reference builder's.
No timing here: build times are measured by benchmarks/bench_meshes.py."""

from __future__ import annotations

import numpy as np
import pytest

from pyrt import bvh, meshgen

BVH_STACK_SIZE = 64  # kernels/bvh.cl's default; pyrt/flatten.py raises it for deeper trees


@pytest.fixture(
    params=[bvh.NARROW, bvh.WIDE, bvh.MESH],
    ids=lambda s: f"width{s.width}-cost{s.traversal_cost}",
)
def shape(request) -> bvh.TreeShape:
    return request.param


def triangle_bounds(g: meshgen.GeneratedMesh) -> tuple[np.ndarray, np.ndarray]:
    corners = g.positions[g.indices].astype(np.float32)
    return corners.min(axis=1), corners.max(axis=1)


def check_tree(tree: bvh.BVH, lo: np.ndarray, hi: np.ndarray) -> None:
    """Every primitive in exactly one leaf, every box inside its parent's box and around its
    contents, each node with one parent, and stack_bound the worst case of the kernel's
    stack (recomputed here by walking the tree)."""
    n = len(lo)
    assert np.array_equal(np.sort(tree.primitive_index), np.arange(n))
    nodes = tree.nodes
    child, count = nodes["child"], nodes["count"]  # (nodes, width)
    box_lo, box_hi = nodes["lo"].transpose(0, 2, 1), nodes["hi"].transpose(0, 2, 1)
    empty = count < 0
    assert np.all(box_lo[empty] == np.inf) and np.all(box_hi[empty] == -np.inf)
    assert np.all(count[:, :2] >= 0) or len(nodes) == 1  # a node has two children at least
    seen = np.zeros(n, dtype=np.int64)
    # leaves: their primitives' boxes are inside
    for i, slot in zip(*np.nonzero(count > 0), strict=True):
        prims = tree.primitive_index[child[i, slot] : child[i, slot] + count[i, slot]]
        seen[prims] += 1
        assert np.all(lo[prims] >= box_lo[i, slot]) and np.all(hi[prims] <= box_hi[i, slot])
    assert np.all(seen == 1)  # every primitive in exactly one leaf
    parents = np.zeros(len(nodes), dtype=np.int64)
    rows, slots = np.nonzero(count == 0)
    parents[child[rows, slots]] += 1
    assert parents[0] == 0 and np.all(parents[1:] == 1)  # a tree: one parent per node
    # an interior child's boxes are all inside the box its parent stores for it
    inner = child[rows, slots]
    filled = ~empty[inner]
    inside = np.all(box_lo[inner] >= box_lo[rows, slots][:, None, :], axis=2)
    inside &= np.all(box_hi[inner] <= box_hi[rows, slots][:, None, :], axis=2)
    assert np.all(inside | ~filled)
    # depth-first numbering: a node's first interior child comes right after it
    first = np.where(count == 0, child, len(nodes)).min(axis=1)
    has_inner = first < len(nodes)
    assert np.all(first[has_inner] == np.flatnonzero(has_inner) + 1)
    # the stack: a visit pushes all interior children it enters but the nearest one
    worst, frontier = 0, [(0, 0)]
    while frontier:
        node, depth = frontier.pop()
        kids = child[node][count[node] == 0]
        below = depth + max(len(kids) - 1, 0)
        worst = max(worst, below)
        frontier.extend((int(k), below) for k in kids)
    assert tree.stack_bound == worst


@pytest.mark.parametrize("seed", [0, 1])
def test_tree_is_valid_on_a_mesh_and_a_soup(seed, shape):
    for g in (
        meshgen.displaced_sphere(20000, seed=seed),
        meshgen.triangle_soup(20000, seed=seed, scale=0.05),
    ):
        lo, hi = triangle_bounds(g)
        tree = bvh.build_bvh(lo, hi, shape=shape)
        assert tree.width == shape.width
        check_tree(tree, lo, hi)
        assert tree.stack_bound <= BVH_STACK_SIZE  # meshes share the default kernel binary


def test_sah_cost_within_ten_percent_of_the_reference_builder(shape):
    for g in (meshgen.displaced_sphere(30000, seed=4), meshgen.triangle_soup(30000, seed=4)):
        lo, hi = triangle_bounds(g)
        fast = bvh.build_bvh(lo, hi, shape=shape)
        reference = bvh.build_bvh(lo, hi, reference=True, shape=shape)
        assert fast.sah_cost <= 1.10 * reference.sah_cost, (fast.sah_cost, reference.sah_cost)
        # and it is a real SAH tree: far better than one leaf of everything (cost n)
        assert fast.sah_cost < 0.1 * len(lo)


def test_identical_boxes_split_in_halves_within_the_stack(shape):
    # No plane separates equal centroids: the median split must still bound the depth.
    n = 5000
    lo = np.zeros((n, 3), dtype=np.float32)
    tree = bvh.build_bvh(lo, lo + 1.0, shape=shape)
    check_tree(tree, lo, lo + 1.0)
    assert tree.depth <= int(np.ceil(np.log2(n))) + 1


def test_deep_clusters_stay_within_the_stack(shape):
    # Geometric clusters (each 1e3 times smaller than the last) make the deepest SAH trees.
    rng = np.random.default_rng(2)
    points = np.concatenate([rng.uniform(-1, 1, size=(300, 3)) * 1e-3**k for k in range(12)])
    lo = (points - 1e-40).astype(np.float32)
    hi = (points + 1e-40).astype(np.float32)
    tree = bvh.build_bvh(lo, hi, shape=shape)
    check_tree(tree, lo, hi)
    # the kernel's stack follows the tree (traversal on such a tree: tests/test_bvh.py)
    from pyrt.flatten import stack_size_define

    assert stack_size_define(tree) >= tree.stack_bound


def test_tiny_inputs_and_bad_bounds(shape):
    for n in (1, 2, 3, 5):
        lo = np.arange(3 * n, dtype=np.float32).reshape(n, 3)
        tree = bvh.build_bvh(lo, lo + 0.5, shape=shape)
        check_tree(tree, lo, lo + 0.5)
    with pytest.raises(ValueError):
        bvh.build_bvh(np.zeros((0, 3)), np.zeros((0, 3)))
    bad = np.zeros((4, 3), dtype=np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        bvh.build_bvh(bad, bad + 1, shape=shape)
