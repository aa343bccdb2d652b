"""The BVH built by OpenCL kernels (pyrt/bvh_device.py, ``build_bvh(..., method="device")``):
a valid tree (every primitive in exactly one leaf, every box around its children and contents,
the stack bound right), an SAH cost within 1.10x of the reference builder's, and traversal
that finds the same hits as with the reference builder's tree and as brute force, on random
scenes of analytic shapes, triangles and mixes, degenerate and coincident triangles, and one
and two primitives. No timing here: benchmarks/bench_bvh_build.py measures the build."""

from __future__ import annotations

import harness
import numpy as np
import pytest
from test_bvh import check_traversal, primitive_centres, random_rays, random_surfaces
from test_bvh_scale import check_tree, triangle_bounds

from pyrt import bvh, bvh_device, meshgen
from pyrt.flatten import flatten

MATERIALS = [{"type": "diffuse", "name": "grey", "color": 0.5}]
SHAPES = {"NARROW": bvh.NARROW, "WIDE": bvh.WIDE, "MESH": bvh.MESH}


@pytest.fixture(params=list(SHAPES), ids=str.lower)
def shape(request) -> bvh.TreeShape:
    return SHAPES[request.param]


# ---- the tree itself ----


def random_boxes(rng: np.random.Generator, n: int, kind: str) -> tuple[np.ndarray, np.ndarray]:
    if kind == "uniform":
        lo = rng.uniform(-10, 10, (n, 3))
        hi = lo + rng.uniform(0, 1, (n, 3))
    elif kind == "coincident":  # a few boxes, each many times over
        base = rng.uniform(-10, 10, (max(1, n // 50), 3))
        lo = base[rng.integers(0, len(base), n)]
        hi = lo + 1.0
    elif kind == "points":  # empty boxes, some at the same point
        lo = np.round(rng.uniform(-3, 3, (n, 3)))
        hi = lo.copy()
    elif kind == "flat":  # every box flat in z
        lo = rng.uniform(-10, 10, (n, 3))
        lo[:, 2] = 1.0
        hi = lo + rng.uniform(0, 1, (n, 3)) * [1, 1, 0]
    else:  # clusters at scales 1 to 1e-9 around one point
        lo = np.concatenate([rng.uniform(-1, 1, (n // 4 + 1, 3)) * 1e-3**k for k in range(4)])
        lo = lo[:n]
        hi = lo + 1e-12
    return lo.astype(np.float32), hi.astype(np.float32)


@pytest.mark.parametrize("kind", ["uniform", "coincident", "points", "flat", "clusters"])
@pytest.mark.parametrize("n", [1, 2, 3, 9, 200, 5000])
def test_tree_is_valid(kind, n, shape):
    lo, hi = random_boxes(np.random.default_rng(n), n, kind)
    tree = bvh.build_bvh(lo, hi, shape=shape, method="device")
    assert tree.width == shape.width
    check_tree(tree, lo, hi)
    # every leaf within the shape's leaf size
    count = tree.nodes["count"]
    assert count.max() <= max(shape.max_leaf, 1)
    assert tree.leaf_count == int((count > 0).sum())


@pytest.mark.parametrize("kind", ["uniform", "coincident", "points", "flat", "clusters"])
@pytest.mark.parametrize("n", [2, 3, 9, 200, 1500, 5000, 40000])
def test_device_collapse_is_the_numpy_collapse(kind, n, shape):
    """The wide nodes collapsed on the device (DeviceTree.wide) are the records pyrt/bvh.py's
    numpy collapse makes of the same binary tree, byte for byte, with the same leaf order,
    depth, leaf count and stack bound; the SAH cost (sah_up's sum against the collapse's) to
    float32 rounding."""
    lo, hi = random_boxes(np.random.default_rng(100 + n), n, kind)
    tree = bvh_device.device_tree(lo, hi, shape)
    t = tree.binary()
    ref = bvh._finish(
        t["lo"], t["hi"], t["start"], t["count"], t["fc"], t["order"], t["depth"], shape
    )
    dev = tree.wide()
    assert dev.nodes.dtype == ref.nodes.dtype
    assert dev.nodes.tobytes() == ref.nodes.tobytes()
    np.testing.assert_array_equal(dev.primitive_index, ref.primitive_index)
    assert (dev.depth, dev.leaf_count, dev.stack_bound) == (
        ref.depth,
        ref.leaf_count,
        ref.stack_bound,
    )
    assert dev.sah_cost == pytest.approx(ref.sah_cost, rel=1e-5)


def test_device_collapse_of_a_mesh_is_the_numpy_collapse():
    g = meshgen.displaced_sphere(200000, seed=7)
    lo, hi = triangle_bounds(g)
    tree = bvh_device.device_tree(lo, hi, bvh.MESH)
    t = tree.binary()
    ref = bvh._finish(
        t["lo"], t["hi"], t["start"], t["count"], t["fc"], t["order"], t["depth"], bvh.MESH
    )
    dev = tree.wide()
    assert dev.nodes.tobytes() == ref.nodes.tobytes()
    assert dev.stack_bound == ref.stack_bound and dev.leaf_count == ref.leaf_count


def wide_cost(tree: bvh.BVH, shape: bvh.TreeShape) -> float:
    """The SAH cost of a wide tree (half areas): traversal_cost per wide node below the root,
    by its box in its parent's slot, and each leaf's primitives by its box."""
    nodes = tree.nodes
    d = np.maximum(nodes["hi"] - nodes["lo"], 0).astype(np.float64)
    area = d[:, 0] * d[:, 1] + d[:, 1] * d[:, 2] + d[:, 2] * d[:, 0]
    count = nodes["count"]
    return float(
        shape.traversal_cost * area[count == 0].sum() + (area * np.maximum(count, 0)).sum()
    )


@pytest.mark.parametrize("kind", ["uniform", "coincident", "points", "flat", "clusters"])
@pytest.mark.parametrize("n", [2, 3, 9, 200, 5000, 40000])
def test_least_sah_collapse_is_valid_and_no_costlier(kind, n, shape):
    """The least-SAH collapse (bvh_device.SAH_COLLAPSE): a valid tree over the same leaves as
    the greedy collapse's, whose wide SAH cost is at most the greedy one's (the greedy tree is
    one of those it minimizes over)."""
    lo, hi = random_boxes(np.random.default_rng(200 + n), n, kind)
    tree = bvh_device.device_tree(lo, hi, shape)
    greedy, least = tree.wide(sah=False), tree.wide(sah=True)
    check_tree(least, lo, hi)
    assert least.leaf_count == greedy.leaf_count
    np.testing.assert_array_equal(least.primitive_index, greedy.primitive_index)
    assert wide_cost(least, shape) <= wide_cost(greedy, shape) * (1 + 1e-6)


def test_least_sah_collapse_of_a_mesh(monkeypatch):
    g = meshgen.displaced_sphere(200000, seed=8)
    lo, hi = triangle_bounds(g)
    tree = bvh_device.device_tree(lo, hi, bvh.MESH)
    greedy, least = tree.wide(sah=False), tree.wide(sah=True)
    check_tree(least, lo, hi)
    assert least.stack_bound <= 64
    assert wide_cost(least, bvh.MESH) < wide_cost(greedy, bvh.MESH)
    # the small passes' costs in one work-item (collapse_cost_serial) give the same tree as a
    # launch a pass
    assert any(k == "collapse_cost_serial" for k, *_ in bvh_device._cost_launches(tree.passes))
    monkeypatch.setattr(bvh_device, "SERIAL_BELOW", 0)
    launch_a_pass = tree.wide(sah=True)
    np.testing.assert_array_equal(launch_a_pass.nodes, least.nodes)


def test_coincident_boxes_make_a_balanced_tree(shape):
    """No ordering separates equal boxes: each PLOC pass must still pair them all (the
    tie-break of kernels/bvh_build.cl ploc_nearest), not one pair a pass into a chain."""
    n = 5000
    lo = np.zeros((n, 3), dtype=np.float32)
    tree = bvh.build_bvh(lo, lo + 1.0, shape=shape, method="device")
    check_tree(tree, lo, lo + 1.0)
    assert tree.depth <= int(np.ceil(np.log2(n))) + 1


@pytest.mark.parametrize("seed", [0, 1])
def test_mesh_and_soup_trees_are_valid_and_within_the_stack(seed, shape):
    for g in (
        meshgen.displaced_sphere(20000, seed=seed),
        meshgen.triangle_soup(20000, seed=seed, scale=0.05),
    ):
        lo, hi = triangle_bounds(g)
        tree = bvh.build_bvh(lo, hi, shape=shape, method="device")
        check_tree(tree, lo, hi)
        assert tree.stack_bound <= 64  # meshes share the default kernel binary


def test_sah_cost_within_1_10_of_the_reference_builder(shape):
    for g in (
        meshgen.displaced_sphere(30000, seed=4),
        meshgen.displaced_sphere(200000, seed=5),
        meshgen.triangle_soup(30000, seed=4),
    ):
        lo, hi = triangle_bounds(g)
        device = bvh.build_bvh(lo, hi, shape=shape, method="device")
        reference = bvh.build_bvh(lo, hi, shape=shape, reference=True)
        assert device.sah_cost <= 1.10 * reference.sah_cost, (
            len(lo),
            device.sah_cost / reference.sah_cost,
        )


def test_method_names():
    lo = np.zeros((3, 3), dtype=np.float32)
    with pytest.raises(ValueError, match="method"):
        bvh.build_bvh(lo, lo + 1, method="gpu")


# ---- traversal: the same hits as the reference tree's, and as brute force ----


@pytest.fixture(params=list(SHAPES), ids=str.lower)
def tree_shape(request, monkeypatch):
    """Scenes flattened with each tree shape (pyrt/bvh.py picks one by scene size)."""
    shape = SHAPES[request.param]
    monkeypatch.setattr(bvh, "tree_shape", lambda primitives, triangles=0: shape)
    return shape


def harness_with(scene, method: str, monkeypatch) -> harness.Harness:
    monkeypatch.setattr(bvh, "DEFAULT_METHOD", method)
    return harness.harness(flatten(scene))


def original_ids(h: harness.Harness, prim: np.ndarray) -> np.ndarray:
    """Primitive ids in the scene's own numbering: flatten stores triangles in leaf order
    (FlatScene.triangle_source maps them back); shapes keep their positions."""
    flat = h.flat
    out = prim.astype(np.int64).copy()
    tri = prim >= flat.shape_count
    out[tri] = flat.shape_count + flat.triangle_source[prim[tri] - flat.shape_count]
    return out


def compare_with_reference(
    scene, rng, monkeypatch, rays=3000, extent=10.0, unique=True, brute=True
):
    """Traces the same rays through the device tree and the reference tree: hit or miss, t
    bit for bit and (where no primitives coincide) the primitive agree, for closest and any
    hit; with `brute`, the device tree's hits also agree with brute force (tests/test_bvh.py,
    whose edge margins make every ray ambiguous next to triangles of zero area)."""
    h_dev = harness_with(scene, "device", monkeypatch)
    h_ref = harness_with(scene, "reference", monkeypatch)
    targets = primitive_centres(h_ref)
    origins, dirs = random_rays(rng, rays, extent, targets=targets)
    t_dev, p_dev, _ = harness.trace(h_dev, origins, dirs)
    t_ref, p_ref, _ = harness.trace(h_ref, origins, dirs)
    np.testing.assert_array_equal(t_dev, t_ref)
    if unique:
        np.testing.assert_array_equal(original_ids(h_dev, p_dev), original_ids(h_ref, p_ref))
    a_dev = np.isfinite(harness.trace(h_dev, origins, dirs, any_hit=True)[0])
    a_ref = np.isfinite(harness.trace(h_ref, origins, dirs, any_hit=True)[0])
    np.testing.assert_array_equal(a_dev, a_ref)
    assert np.isfinite(t_dev).mean() > 0.1, "too few hits: the test's rays are badly chosen"
    if brute:
        check_traversal(h_dev, origins, dirs)


def scene_of(surfaces: list[dict]):
    for s in surfaces:
        s.setdefault("material", "grey")
    return harness.scene_from_dict(
        {"camera": {"resolution": [4, 4]}, "materials": MATERIALS, "surfaces": surfaces}
    )


@pytest.mark.parametrize(("seed", "count"), [(1, 1), (2, 2), (3, 12), (4, 60), (5, 400)])
def test_random_mixed_scenes(seed, count, tree_shape, monkeypatch):
    rng = np.random.default_rng(seed)
    compare_with_reference(scene_of(random_surfaces(rng, count)), rng, monkeypatch)


@pytest.mark.parametrize(("seed", "count"), [(6, 2), (7, 60), (8, 400)])
def test_least_sah_collapse_hits(seed, count, tree_shape, monkeypatch):
    monkeypatch.setattr(bvh_device, "SAH_COLLAPSE", True)
    rng = np.random.default_rng(seed)
    compare_with_reference(scene_of(random_surfaces(rng, count)), rng, monkeypatch)


def triangle_surfaces(corners: np.ndarray) -> list[dict]:
    return [{"type": "triangle", "positions": c.tolist()} for c in corners]


@pytest.mark.parametrize("count", [1, 2, 700])
def test_random_triangles(count, tree_shape, monkeypatch):
    rng = np.random.default_rng(20 + count)
    centres = rng.uniform(-8, 8, (count, 1, 3))
    corners = centres + rng.normal(scale=1.0, size=(count, 3, 3))
    compare_with_reference(scene_of(triangle_surfaces(corners)), rng, monkeypatch)


def test_analytic_shapes_only(tree_shape, monkeypatch):
    rng = np.random.default_rng(30)
    surfaces = [s for s in random_surfaces(rng, 600) if s["type"] != "triangle"]
    compare_with_reference(scene_of(surfaces), rng, monkeypatch)


def test_degenerate_and_coincident_triangles(tree_shape, monkeypatch):
    """Triangles that are lines and points (empty or flat boxes, never hit), 40 copies each of
    two triangles (coincident boxes: the hit primitive may be any copy, t is the same), and a
    few ordinary ones."""
    rng = np.random.default_rng(31)
    corners = []
    for _ in range(40):
        corners.append([[-2, -2, -1], [2, -2, -1], [0, 2, -1]])
        corners.append([[-3, 0, 2], [3, 0, 2], [0, 0, 5]])
    for _ in range(30):
        p = rng.uniform(-5, 5, 3)
        corners.append([p, p, p])  # a point
        q = rng.uniform(-5, 5, 3)
        corners.append([p, 0.5 * (p + q), q])  # a line
    corners += list(rng.uniform(-6, 6, (1, 3)) + rng.normal(size=(50, 3, 3)))
    # a mesh: the scene format refuses triangles of zero area, meshes keep them
    from pyrt.geometry import Mesh

    positions = np.array(corners, dtype=np.float64).reshape(-1, 3)
    scene = scene_of([])
    scene.meshes.append(Mesh(positions, np.arange(len(positions)).reshape(-1, 3), 0))
    compare_with_reference(scene, rng, monkeypatch, extent=6.0, unique=False, brute=False)


@pytest.mark.parametrize("least_sah", [False, True], ids=["greedy", "least_sah"])
def test_a_mesh(least_sah, tree_shape, monkeypatch):
    from pyrt.geometry import Mesh

    monkeypatch.setattr(bvh_device, "SAH_COLLAPSE", least_sah)

    g = meshgen.displaced_sphere(20000, seed=3)
    scene = scene_of([{"type": "sphere", "radius": 0.3, "transform": {"translate": [2, 0, 0]}}])
    scene.meshes.append(Mesh(g.positions, g.indices, 0, g.normals))
    rng = np.random.default_rng(32)
    compare_with_reference(scene, rng, monkeypatch, extent=1.5)
