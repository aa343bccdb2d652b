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

from pyrt import bvh, layout, meshgen
from pyrt.flatten import FlatScene, flatten
from pyrt.geometry import Mesh
from pyrt.scene import Scene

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


# ---- bounce rays leaving a large triangle near the world origin ----

# A closed box, x -10..10, y 0..8, z -5..5 (the stand-in for sponza of darts' test scenes), whose
# floor's two triangles span 20 x 10 around the world origin.
BOX_LO, BOX_HI = np.array([-10.0, 0.0, -5.0]), np.array([10.0, 8.0, 5.0])

# A bounce ray a render lost (kernels/accumulate.cl's loose bundle, and trace_path alike): it
# leaves the floor at (0.19, 0, -0.1), from 3.8e-7 above it (offset_origin's 2e-6 of the hit
# point's largest coordinate), upwards; the float triangle test put the floor 5.3e-7 ahead
# instead of 6.7e-7 behind, the path bounced off the floor's underside and escaped.
LOST_BOUNCE_RAY = (
    ["0x1.89bab8p-3", "0x1.9cdaecp-22", "-0x1.ad0508p-4"],
    ["0x1.2f718ep-1", "0x1.256948p-1", "-0x1.21c92ep-1"],
)


def box_mesh(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 8 corners and 12 triangles of a closed box, wound outwards; triangles 0 and 1 are
    its floor (y = lo.y), split along the diagonal from (lo.x, lo.z) to (hi.x, hi.z)."""
    # corner i: x, y, z from hi where bit 0, 1, 2 of i is set
    corners = np.array([[(hi if (i >> a) & 1 else lo)[a] for a in range(3)] for i in range(8)])
    faces = [[0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5], [0, 2, 3, 1], [4, 5, 7, 6]]
    triangles = [t for a, b, c, d in faces for t in ([a, b, c], [a, c, d])]
    return corners, np.array(triangles, dtype=np.int64)


def box_scene(marbles: bool = False) -> Scene:
    """The box, a diffuse mesh; with `marbles`, two spheres of radius 0.01 on the floor at its
    triangles' centroids, which put the floor in a leaf with shapes (tested a primitive at a
    time, kernels/bvh.cl intersect_leaf, rather than as a run of triangles)."""
    centroids = [[10 / 3, 0.01, -5 / 3], [-10 / 3, 0.01, 5 / 3]] if marbles else []
    surfaces = [
        {"type": "sphere", "radius": 0.01, "material": "grey", "transform": {"translate": c}}
        for c in centroids
    ]
    scene = harness.scene_from_dict(
        {"camera": {"resolution": [4, 4]}, "materials": MATERIALS, "surfaces": surfaces}
    )
    scene.meshes.append(Mesh(*box_mesh(BOX_LO, BOX_HI), 0))
    return scene


def lost_bounce_ray() -> tuple[np.ndarray, np.ndarray]:
    origin, direction = (np.array([float.fromhex(x) for x in v]) for v in LOST_BOUNCE_RAY)
    return origin.astype(np.float32), direction.astype(np.float32)


def floor_bounce_rays(
    rng: np.random.Generator, n: int, reach: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """n diffuse bounce rays off the box's floor within `reach` of the world origin, started
    as kernels/path.cl starts them: the point offset along the normal by offset_origin's 2e-6
    of its largest coordinate (kernels/common.h), cosine-distributed directions upwards. The
    first is LOST_BOUNCE_RAY. float32 arrays."""
    p = np.zeros((n, 3), dtype=np.float32)
    p[:, [0, 2]] = rng.uniform(-reach, reach, (n, 2))
    origins = p.copy()
    origins[:, 1] = np.float32(2e-6) * np.maximum(np.abs(p).max(axis=1), np.float32(1e-4))
    u1, u2 = rng.uniform(size=(2, n))
    r, phi = np.sqrt(u1), 2.0 * np.pi * u2
    dirs = np.stack([r * np.cos(phi), np.sqrt(1.0 - u1), r * np.sin(phi)], axis=1)
    origins[0], dirs[0] = lost_bounce_ray()
    return origins, normalized(dirs).astype(np.float32)


def floor_leaves(flat: FlatScene) -> list[tuple[bool, float, float]]:
    """For every leaf slot that holds a triangle of the box's floor: whether it is a run of
    triangles (layout.LEAF_TRIANGLE_RUN), and the y range of its box."""
    leaves = []
    for node in flat.bvh.nodes:
        for slot in np.flatnonzero(node["count"] > 0):
            count, first = int(node["count"][slot]), int(node["child"][slot])
            run = bool(count & layout.LEAF_TRIANGLE_RUN)
            if run:  # `first` is its first triangle
                triangles = np.arange(first, first + (count & ~layout.LEAF_TRIANGLE_RUN))
            else:  # `first` is its first entry of the primitive index
                prims = flat.bvh.primitive_index[first : first + count]
                triangles = prims[prims >= flat.shape_count] - flat.shape_count
            if np.isin(flat.triangle_source[triangles], [0, 1]).any():
                leaves.append((run, float(node["lo"][1][slot]), float(node["hi"][1][slot])))
    return leaves


def floor_primitives(flat: FlatScene) -> np.ndarray:
    """The primitive ids of the box's floor (its triangles 0 and 1, the box being the first
    mesh) in the flattened scene's numbering."""
    return flat.shape_count + np.flatnonzero(np.isin(flat.triangle_source, [0, 1]))


@pytest.mark.parametrize("marbles", [False, True], ids=["runs", "with_shapes"])
def test_bounce_rays_leaving_a_large_floor_near_the_origin_do_not_hit_it(marbles: bool):
    """A ray leaving a 20 x 10 triangle near the world origin starts 2e-6 * |p| above it, ~4e-7
    here, less than the float triangle test's error in t there (a few ulps of the corners'
    distances, ~10). Some such rays found the floor they leave at t ~ 1e-7..1e-6 wherever
    the floor's leaf box is not flat (in 8-wide trees it holds walls; a flat one's slab test
    culls the floor), and the paths went out through it (a closed box rendered light). The
    test settles such hits exactly now (kernels/geometry.cl triangle_ahead): every ray hits a
    wall, in leaves of triangles only and in leaves with shapes."""
    h = harness.harness(box_scene(marbles))
    if marbles:  # else intersect_leaf's test of one triangle at a time is not the one tested
        assert any(not run and hi > lo for run, lo, hi in floor_leaves(h.flat))
    rng = np.random.default_rng(3)
    origins, dirs = floor_bounce_rays(rng, 4000)
    t, prim, _ = harness.trace(h, origins, dirs)
    again = np.isin(prim, floor_primitives(h.flat))
    assert not again.any(), (
        f"{int(again.sum())} of {len(t)} bounce rays hit the floor they leave, e.g. origin "
        f"{origins[again][0].tolist()} dir {dirs[again][0].tolist()} at t {t[again][0]}"
    )
    assert np.all(t > 1.0), "every ray crosses the box to a wall"
    check_traversal(h, origins, dirs, min_hits=0.9)


def test_rays_from_a_concave_corner_hit_the_nearby_wall():
    """Hits within the float test's error of the origin are settled by the side of the origin,
    not refused: rays leaving the floor 1 to 16 ulps from the x = 10 wall, towards it, hit it
    (refusing unsure hits, as a merely conservative test would, lets them through the wall)."""
    # without doubles (kernels/geometry.cl) unsure hits are refused instead: then the rays
    # closest to the wall must miss it, which is the weakness this test documents
    exact = "cl_khr_fp64" in harness.context()[0].extensions
    h = harness.harness(box_scene())
    ulp = np.spacing(np.float32(10.0))
    n = 16
    x = np.float32(10.0) - ulp * np.arange(1, n + 1, dtype=np.float32)
    origins = np.stack([x, np.full(n, 2e-5), np.linspace(-4, 4, n)], axis=1).astype(np.float32)
    dirs = np.tile(normalized(np.array([0.6, 0.8, 0.1])), (n, 1)).astype(np.float32)
    t, prim, _ = harness.trace(h, origins, dirs)
    expected = (10.0 - x.astype(np.float64)) / dirs[:, 0]
    wall = h.flat.shape_count + np.flatnonzero(np.isin(h.flat.triangle_source, [6, 7]))
    if not exact:
        assert not np.isin(prim[0], wall), "a device without doubles refuses the closest hit"
        return
    assert np.all(np.isin(prim, wall)), f"rays missed the wall: primitives {prim}"
    np.testing.assert_allclose(t, expected, rtol=0.05)


# ---- leaves across two corner blocks ----


def test_leaves_across_two_corner_blocks():
    """Leaves whose triangles straddle two blocks of 8 (kernels/bvh.cl's one test of both
    blocks' rows turned into place) give brute force's hits."""
    rng = np.random.default_rng(21)
    g = meshgen.displaced_sphere(2000, seed=5)
    corners = 4.0 * g.positions[g.indices]
    surfaces = [{"type": "triangle", "positions": c.tolist(), "material": "grey"} for c in corners]
    h = scene_harness(surfaces)
    count = h.flat.bvh.nodes["count"]
    leaf = count > 0
    size = count[leaf] & ~layout.LEAF_TRIANGLE_RUN
    first = h.flat.bvh.nodes["child"][leaf]
    runs = (count[leaf] & layout.LEAF_TRIANGLE_RUN) != 0
    assert (runs & (first % 8 + size > 8)).sum() >= 10, "too few leaves across two blocks"
    origins, dirs = random_rays(rng, 3000, 4.0, targets=primitive_centres(h))
    check_traversal(h, origins, dirs)
