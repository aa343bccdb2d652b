"""The fast BVH builder: a valid tree (every primitive in one leaf, boxes that contain their
contents, depth within the kernel's stack), and an SAH cost close to the reference builder's.
No timing here: build times are measured by benchmarks/bench_meshes.py."""

from __future__ import annotations

import numpy as np
import pytest

from pyrt import bvh, meshgen

BVH_STACK_SIZE = 64  # kernels/bvh.cl


def triangle_bounds(g: meshgen.GeneratedMesh) -> tuple[np.ndarray, np.ndarray]:
    corners = g.positions[g.indices].astype(np.float32)
    return corners.min(axis=1), corners.max(axis=1)


def check_tree(tree: bvh.BVH, lo: np.ndarray, hi: np.ndarray) -> None:
    n = len(lo)
    assert np.array_equal(np.sort(tree.primitive_index), np.arange(n))
    assert tree.depth < BVH_STACK_SIZE
    nodes = tree.nodes
    seen = np.zeros(n, dtype=np.int64)
    parents = np.zeros(len(nodes), dtype=np.int64)
    for side in (0, 1):
        child, count = nodes[f"child{side}"], nodes[f"count{side}"]
        box_lo, box_hi = nodes[f"lo{side}"], nodes[f"hi{side}"]
        for i in np.flatnonzero(count > 0):  # leaves: their primitives' boxes are inside
            prims = tree.primitive_index[child[i] : child[i] + count[i]]
            seen[prims] += 1
            assert np.all(lo[prims] >= box_lo[i]) and np.all(hi[prims] <= box_hi[i])
        interior = np.flatnonzero(count == 0)
        parents[child[interior]] += 1
        # an interior child's record holds two boxes inside the one its parent stores
        for other in (0, 1):
            inner = nodes[child[interior]]
            ok = inner[f"count{other}"] < 0
            ok |= np.all(inner[f"lo{other}"] >= box_lo[interior], axis=1) & np.all(
                inner[f"hi{other}"] <= box_hi[interior], axis=1
            )
            assert np.all(ok)
    assert np.all(seen == 1)  # every primitive in exactly one leaf
    assert parents[0] == 0 and np.all(parents[1:] == 1)  # a tree: one parent per node


@pytest.mark.parametrize("seed", [0, 1])
def test_tree_is_valid_on_a_mesh_and_a_soup(seed):
    for g in (
        meshgen.displaced_sphere(20000, seed=seed),
        meshgen.triangle_soup(20000, seed=seed, scale=0.05),
    ):
        lo, hi = triangle_bounds(g)
        check_tree(bvh.build_bvh(lo, hi), lo, hi)


def test_sah_cost_within_ten_percent_of_the_reference_builder():
    for g in (meshgen.displaced_sphere(30000, seed=4), meshgen.triangle_soup(30000, seed=4)):
        lo, hi = triangle_bounds(g)
        fast = bvh.build_bvh(lo, hi)
        reference = bvh.build_bvh(lo, hi, reference=True)
        assert fast.sah_cost <= 1.10 * reference.sah_cost, (fast.sah_cost, reference.sah_cost)
        # and it is a real SAH tree: far better than one leaf of everything (cost n)
        assert fast.sah_cost < 0.1 * len(lo)


def test_identical_boxes_split_in_halves_within_the_stack():
    # No plane separates equal centroids: the median split must still bound the depth.
    n = 5000
    lo = np.zeros((n, 3), dtype=np.float32)
    tree = bvh.build_bvh(lo, lo + 1.0)
    check_tree(tree, lo, lo + 1.0)
    assert tree.depth <= int(np.ceil(np.log2(n))) + 1


def test_deep_clusters_stay_within_the_stack():
    # Geometric clusters (each 1e3 times smaller than the last) make the deepest SAH trees.
    rng = np.random.default_rng(2)
    points = np.concatenate([rng.uniform(-1, 1, size=(300, 3)) * 1e-3**k for k in range(12)])
    lo = (points - 1e-40).astype(np.float32)
    hi = (points + 1e-40).astype(np.float32)
    tree = bvh.build_bvh(lo, hi)
    check_tree(tree, lo, hi)


def test_tiny_inputs_and_bad_bounds():
    for n in (1, 2, 3, 5):
        lo = np.arange(3 * n, dtype=np.float32).reshape(n, 3)
        tree = bvh.build_bvh(lo, lo + 0.5)
        check_tree(tree, lo, lo + 0.5)
    with pytest.raises(ValueError):
        bvh.build_bvh(np.zeros((0, 3)), np.zeros((0, 3)))
    bad = np.zeros((4, 3), dtype=np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        bvh.build_bvh(bad, bad + 1)
