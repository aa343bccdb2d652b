"""BVH traversal (kernels/bvh.cl, through trace_rays) equals brute-force float64 intersection of
every primitive, on random scenes of mixed spheres, quads, disks and triangles, for closest hit
and any hit, including degenerate trees (many coincident boxes, nested spheres, everything in
one plane) and axis-parallel rays.

The brute force reads the flattened world-space records (the same float32 parameters the kernel
reads); tests/test_intersections.py checks those records and each intersection routine against
independent geometry."""

from __future__ import annotations

import harness
import numpy as np
import pytest
from test_intersections import f32, normalized, ref_planar, ref_sphere, ref_triangle

from pyrt import bvh, layout
from pyrt.flatten import flatten

MATERIALS = [{"type": "diffuse", "name": "grey", "color": 0.5}]


@pytest.fixture(autouse=True, params=["NARROW", "WIDE", "MESH"], ids=lambda name: name.lower())
def tree_width(request, monkeypatch):
    """Every test runs on every tree shape pyrt/bvh.py makes (it picks one by scene size)."""
    shape = getattr(bvh, request.param)
    monkeypatch.setattr(bvh, "tree_shape", lambda primitives, triangles=0: shape)
    return shape.width


def scene_harness(surfaces: list[dict]) -> harness.Harness:
    scene = {"camera": {"resolution": [4, 4]}, "materials": MATERIALS, "surfaces": surfaces}
    return harness.harness(harness.scene_from_dict(scene))


def brute_force(h: harness.Harness, origins: np.ndarray, dirs: np.ndarray):
    """t and boundary margin of every ray against every primitive: arrays (rays, primitives)."""
    flat = h.flat
    columns_t, columns_margin = [], []
    for s in flat.shapes[: flat.shape_count]:
        center = s["center"].astype(np.float64)
        if s["type"] == layout.SHAPE_SPHERE:
            t, margin = ref_sphere(origins, dirs, center, float(s["radius"]))
        else:
            kind = "quad" if s["type"] == layout.SHAPE_QUAD else "disk"
            axis_u, axis_v = s["axis_u"].astype(np.float64), s["axis_v"].astype(np.float64)
            t, _, _, margin = ref_planar(origins, dirs, center, axis_u, axis_v, kind)
        columns_t.append(t)
        columns_margin.append(margin)
    positions = flat.positions.reshape(-1, 3).astype(np.float64)
    for vertices in flat.triangle_vertices:
        t, _, _, margin = ref_triangle(origins, dirs, *positions[vertices])
        columns_t.append(t)
        columns_margin.append(margin)
    return np.stack(columns_t, axis=1), np.stack(columns_margin, axis=1)


def check_traversal(
    h: harness.Harness, origins: np.ndarray, dirs: np.ndarray, min_hits=0.1, trace=harness.trace
):
    """Closest hit and any hit agree with brute force on every ray that no primitive's edge
    makes ambiguous (within 1e-4 of a boundary in its own coordinates)."""
    t_all, margin = brute_force(h, origins, dirs)
    clear = np.all(np.abs(margin) > 1e-4, axis=1)
    assert clear.mean() > 0.9, "too many ambiguous rays: the test's rays are badly chosen"
    t_ref = t_all.min(axis=1)
    ref_hit = np.isfinite(t_ref)
    assert ref_hit[clear].mean() > min_hits, "too few hits: the test's rays are badly chosen"
    scale = np.abs(origins).max(axis=1) + np.where(ref_hit, t_ref, 0.0) + 1.0
    tol = 1e-5 * scale

    t, prim, _ = trace(h, origins, dirs)
    hit = np.isfinite(t)
    wrong = clear & (hit != ref_hit)
    assert not wrong.any(), (
        f"closest hit: {int(wrong.sum())} rays disagree with brute force on hit/miss, e.g. "
        f"origin {origins[wrong][0]} dir {dirs[wrong][0]} t {t[wrong][0]} ref {t_ref[wrong][0]}"
    )
    both = clear & hit & ref_hit
    np.testing.assert_array_less(np.abs(t[both] - t_ref[both]), tol[both])
    # the reported primitive is hit at the closest distance (coincident primitives may tie)
    rows = np.flatnonzero(both)
    np.testing.assert_array_less(np.abs(t_all[rows, prim[rows]] - t_ref[rows]), tol[rows])
    assert np.all(prim[~hit] == -1)

    t_any, prim_any, _ = trace(h, origins, dirs, any_hit=True)
    hit_any = np.isfinite(t_any)
    wrong = clear & (hit_any != ref_hit)
    assert not wrong.any(), f"any hit: {int(wrong.sum())} rays disagree with brute force"
    # an any-hit answer is a real hit of the primitive it names
    rows = np.flatnonzero(clear & hit_any)
    t_named = t_all[rows, prim_any[rows]]
    np.testing.assert_array_less(np.abs(t_named - t_any[rows]), tol[rows])
    return t, prim


# ---- random scenes ----


def random_surfaces(rng: np.random.Generator, n: int, extent: float = 10.0) -> list[dict]:
    surfaces = []
    kinds = rng.integers(0, 4, size=n)
    for kind in kinds:
        position = rng.uniform(-extent, extent, size=3).tolist()
        rotate = [float(rng.uniform(0, 360)), *rng.normal(size=3).tolist()]
        size = float(rng.uniform(0.2, 2.0))
        if kind == 0:
            surfaces.append(
                {"type": "sphere", "radius": size, "transform": {"translate": position}}
            )
        elif kind in (1, 2):
            transform = [{"rotate": rotate}, {"translate": position}]
            shape = {"type": "quad" if kind == 1 else "disk", "transform": transform}
            if kind == 1:
                shape["size"] = rng.uniform(0.3, 3.0, size=2).tolist()
            else:
                shape["radius"] = size
            surfaces.append(shape)
        else:
            corners = np.array(position) + rng.normal(scale=size, size=(3, 3))
            surfaces.append({"type": "triangle", "positions": corners.tolist()})
    for s in surfaces:
        s["material"] = "grey"
    return surfaces


def primitive_centres(h: harness.Harness) -> np.ndarray:
    flat = h.flat
    centres = [flat.shapes["center"][: flat.shape_count].astype(np.float64)]
    positions = flat.positions.reshape(-1, 3).astype(np.float64)
    centres.append(positions[flat.triangle_vertices].mean(axis=1))
    return np.concatenate(centres)


def random_rays(rng: np.random.Generator, n: int, extent: float, inside: float = 0.3, targets=None):
    """Rays from outside the scene towards it, and a fraction starting inside it; aimed at
    random points of the scene's cube, or near random ``targets`` (primitive centres)."""
    origins = 3.0 * extent * normalized(rng.normal(size=(n, 3)))
    k = int(inside * n)
    origins[:k] = rng.uniform(-extent, extent, size=(k, 3))
    if targets is None:
        aims = rng.uniform(-extent, extent, size=(n, 3))
    else:
        aims = targets[rng.integers(0, len(targets), size=n)] + rng.normal(scale=0.5, size=(n, 3))
    dirs = normalized(aims - origins)
    return f32(origins), f32(dirs)


@pytest.mark.parametrize(("seed", "count"), [(1, 1), (2, 2), (3, 12), (4, 60), (5, 400)])
def test_random_mixed_scene(seed, count):
    rng = np.random.default_rng(seed)
    h = scene_harness(random_surfaces(rng, count))
    origins, dirs = random_rays(rng, 3000, 10.0, targets=primitive_centres(h))
    check_traversal(h, origins, dirs)


def test_axis_parallel_rays():
    """Rays along the axes (inverse direction +-inf in the slab test), from a grid of origins
    that includes the planes of axis-aligned boxes."""
    rng = np.random.default_rng(6)
    surfaces = random_surfaces(rng, 60, extent=5.0)
    # axis-aligned quads whose boxes are flat, and which the grid rays meet on their edges
    for z in (-2.0, 0.0, 2.0):
        surfaces.append(
            {"type": "quad", "size": 2.0, "material": "grey", "transform": {"translate": [0, 0, z]}}
        )
    h = scene_harness(surfaces)
    grid = np.linspace(-6.0, 6.0, 25)  # includes +-1, the quads' edges, and 0
    gx, gy = np.meshgrid(grid, grid)
    plane = np.stack([gx.ravel(), gy.ravel()], axis=1)
    origins, dirs = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            o = np.zeros((len(plane), 3))
            others = [a for a in range(3) if a != axis]
            o[:, others] = plane
            o[:, axis] = -sign * 20.0
            d = np.zeros((len(plane), 3))
            d[:, axis] = sign
            origins.append(o)
            dirs.append(d)
    origins, dirs = np.concatenate(origins), np.concatenate(dirs)
    t, _, _ = harness.trace(h, origins, dirs)
    t_all, margin = brute_force(h, origins, dirs)
    # rays on a quad's edge (margin exactly 0) must hit: the quad is closed, -size/2..size/2
    t_ref = t_all.min(axis=1)
    clear = np.all((np.abs(margin) > 1e-4) | (margin == 0.0), axis=1)
    np.testing.assert_array_equal(np.isfinite(t[clear]), np.isfinite(t_ref[clear]))
    both = clear & np.isfinite(t_ref)
    np.testing.assert_allclose(t[both], t_ref[both], rtol=1e-5)
    assert np.isfinite(t_ref[clear]).sum() > 100
    check_traversal(h, *random_rays(rng, 2000, 5.0))


# ---- degenerate trees ----


def test_many_coincident_primitives():
    """Identical boxes cannot be split: 64 copies each of a sphere, a quad and a triangle at the
    same place, plus a few others. Any copy may win the tie; the distance must be right."""
    surfaces = []
    for _ in range(64):
        surfaces.append({"type": "sphere", "radius": 1.0, "transform": {"translate": [0, 0, 0]}})
        surfaces.append({"type": "quad", "size": 3.0, "transform": {"translate": [0, 0, 2]}})
        surfaces.append({"type": "triangle", "positions": [[-2, -2, -2], [2, -2, -2], [0, 2, -2]]})
    surfaces += random_surfaces(np.random.default_rng(7), 8, extent=4.0)
    for s in surfaces:
        s["material"] = "grey"
    h = scene_harness(surfaces)
    rng = np.random.default_rng(8)
    origins, dirs = random_rays(rng, 2000, 3.0)
    t, prim = check_traversal(h, origins, dirs)
    # rays straight down the axis hit the top quad copies first
    down = harness.trace(h, np.array([[0.1, 0.2, 10.0]]), np.array([[0.0, 0.0, -1.0]]))
    assert abs(down[0][0] - 8.0) < 1e-5


def test_nested_spheres_with_one_centroid():
    """All centroids equal, boxes nested: from outside the largest sphere is hit, from the
    centre the smallest."""
    radii = np.geomspace(0.01, 10.0, 40)
    surfaces = [
        {
            "type": "sphere",
            "radius": float(r),
            "material": "grey",
            "transform": {"translate": [1, 2, 3]},
        }
        for r in radii
    ]
    for s in surfaces:
        s["material"] = "grey"
    h = scene_harness(surfaces)
    rng = np.random.default_rng(9)
    origins, dirs = random_rays(rng, 2000, 8.0)
    origins = f32(origins + [1, 2, 3])
    check_traversal(h, origins, dirs)
    centre = np.tile([1.0, 2.0, 3.0], (100, 1))
    t, _, _ = harness.trace(h, centre, f32(normalized(rng.normal(size=(100, 3)))))
    np.testing.assert_allclose(t, radii[0], rtol=1e-5)


def test_everything_in_one_plane():
    """Quads, disks and triangles all in the plane z = 1: every box is flat in z."""
    rng = np.random.default_rng(10)
    surfaces = []
    for i in range(150):
        x, y = rng.uniform(-10, 10, size=2)
        angle = float(rng.uniform(0, 360))
        transform = [{"rotate": [angle, 0, 0, 1]}, {"translate": [float(x), float(y), 1.0]}]
        if i % 3 == 0:
            surfaces.append(
                {"type": "quad", "size": rng.uniform(0.2, 2, 2).tolist(), "transform": transform}
            )
        elif i % 3 == 1:
            surfaces.append(
                {"type": "disk", "radius": float(rng.uniform(0.1, 1)), "transform": transform}
            )
        else:
            corners = np.column_stack([rng.uniform(-1, 1, (3, 2)) + [x, y], np.ones(3)])
            surfaces.append({"type": "triangle", "positions": corners.tolist()})
    for s in surfaces:
        s["material"] = "grey"
    h = scene_harness(surfaces)
    origins, dirs = random_rays(rng, 3000, 10.0, inside=0.0, targets=primitive_centres(h))
    check_traversal(h, origins, dirs)


def test_a_stack_of_exactly_the_trees_bound_suffices(tree_width):
    """pyrt/bvh.py's stack_bound sizes the kernel's traversal stack (pyrt/flatten.py): built
    with exactly that many entries, traversal still equals brute force for both hit kinds."""
    rng = np.random.default_rng(12)
    flat = flatten(
        harness.scene_from_dict(
            {
                "camera": {"resolution": [4, 4]},
                "materials": MATERIALS,
                "surfaces": random_surfaces(rng, 500),
            }
        )
    )
    assert flat.bvh.stack_bound >= 2, "the scene is too simple to exercise the stack"
    assert flat.defines["BVH_WIDTH"] == flat.bvh.width == tree_width
    flat.defines["BVH_STACK_SIZE"] = flat.bvh.stack_bound
    h = harness.harness(flat)
    origins, dirs = random_rays(rng, 3000, 10.0, targets=primitive_centres(h))
    check_traversal(h, origins, dirs)
