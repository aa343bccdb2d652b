"""Ray bundles (kernels/bundle.cl): rays traced through the BVH 8 or 16 at a time (the
device's vector lanes, pyrt.program.bundle_rays) give every ray the
hit the one-ray traversal gives it, bit for bit (distance, primitive, barycentrics), and
whether it is occluded; ties between equally near primitives go to the lowest in both. So a
render with bundles equals one without, and does not depend on which samples share a bundle
(any split into passes)."""

from __future__ import annotations

import numpy as np
import pytest
from harness import harness, scene_from_dict, trace
from test_bvh import BOX_HI, BOX_LO, box_mesh, floor_bounce_rays, floor_leaves, floor_primitives
from test_meshes import grid_mesh

import pyrt
from pyrt import meshgen
from pyrt.geometry import Mesh


def normalized(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def statue_scene(resolution=(16, 12), spp: int = 13) -> pyrt.Scene:
    """A displaced-sphere statue on a floor quad under a point light and a quad light (leaves
    of triangles only, and leaves mixing triangles with the analytic shapes)."""
    scene = scene_from_dict(
        {
            "camera": {
                "transform": {"from": [0, -3.5, 1.2], "at": [0, 0, 0], "up": [0, 0, 1]},
                "vertical fov": 40,
                "resolution": list(resolution),
            },
            "integrator": {"type": "path tracer nee", "max bounces": 3},
            "sampler": {"samples": spp},
            "background": 0.05,
            "materials": [
                {"type": "diffuse", "name": "stone", "color": 0.6},
                {"type": "diffuse", "name": "grey", "color": 0.4},
                {"type": "emission", "name": "lamp", "color": 4.0},
            ],
            "surfaces": [
                {
                    "type": "quad",
                    "size": 8,
                    "transform": {"translate": [0, 0, -1.2]},
                    "material": "grey",
                },
                {
                    "type": "quad",
                    "size": 0.5,
                    "transform": [{"rotate": [180, 1, 0, 0]}, {"translate": [-1.0, 0.5, 2.0]}],
                    "material": "lamp",
                },
                {"type": "point light", "power": 60.0, "transform": {"translate": [2, -2, 3]}},
            ],
        }
    )
    g = meshgen.displaced_sphere(20_000, seed=3)
    scene.meshes.append(Mesh(g.positions, g.indices, 0, g.normals))
    return scene


def bundled(h, origins, dirs, any_hit=False):
    return trace(h, origins, dirs, any_hit, kernel="trace_rays_bundle", rays_per_item=h.bundle_rays)


def assert_same_hits(h, origins, dirs, min_hits=0.3):
    """Closest hits bit for bit, and occlusion, of the bundled and the one-ray traversal."""
    t, prim, uv = trace(h, origins, dirs)
    t_b, prim_b, uv_b = bundled(h, origins, dirs)
    assert np.isfinite(t).mean() > min_hits, "too few hits: the test's rays are badly chosen"
    np.testing.assert_array_equal(prim_b, prim)
    np.testing.assert_array_equal(t_b, t)
    np.testing.assert_array_equal(uv_b, uv)
    blocked = np.isfinite(trace(h, origins, dirs, any_hit=True)[0])
    np.testing.assert_array_equal(np.isfinite(bundled(h, origins, dirs, any_hit=True)[0]), blocked)
    return prim


def statue_harness(lanes: int | None):
    """The statue scene's test kernels with bundles of `lanes` rays (None: the device's)."""
    flat = pyrt.flatten.flatten(statue_scene())
    assert "RAY_BUNDLES" in flat.flags
    if lanes is not None:
        flat.defines["BUNDLE_RAYS"] = lanes
    h = harness(flat)
    assert lanes is None or h.bundle_rays == lanes
    return h


@pytest.mark.parametrize("lanes", [8, 16])
def test_camera_like_bundles_equal_one_ray_traversal(lanes):
    """Bundles of jittered rays from one point, as a pixel's samples, and of rays from nearby
    points towards one light, as their shadow rays; a last partial bundle. Both widths, as
    devices with and without 16-lane vectors build them."""
    h = statue_harness(lanes)
    rng = np.random.default_rng(5)
    pixels = 301
    eye = np.array([0.0, -3.5, 1.2])
    centre = normalized(rng.uniform([-0.4, 1.0, -0.5], [0.4, 1.0, 0.1], size=(pixels, 3)))
    jitter = 0.004 * rng.normal(size=(lanes * pixels, 3))
    dirs = normalized(np.repeat(centre, lanes, axis=0) + jitter)
    origins = np.broadcast_to(eye, dirs.shape).copy()
    assert_same_hits(h, origins[:-3], dirs[:-3])
    t, _, _ = trace(h, origins, dirs)
    hit = np.isfinite(t)
    points = origins[hit] + t[hit, None] * dirs[hit]
    to_light = normalized(np.array([2.0, -2.0, 3.0]) - points)
    assert_same_hits(h, points + 1e-3 * to_light, to_light, min_hits=0.05)  # mostly unblocked
    # towards random points of an area light above them: the lanes' x and y signs disagree
    # (each lane then takes its own near planes), their dominant axis z does not
    corners = rng.uniform([-1.0, -1.0, 6.0], [1.0, 1.0, 6.0], size=points.shape)
    to_quad = normalized(corners - points)
    bundles = to_quad[: len(to_quad) // lanes * lanes].reshape(-1, lanes, 3)
    negative = bundles < 0
    mixed = (negative.any(axis=1) & ~negative.all(axis=1)).any(axis=1)
    z_up = (np.abs(bundles[..., 2]) > np.abs(bundles[..., :2]).max(axis=-1)).all(axis=1)
    z_up &= (bundles[..., 2] > 0).all(axis=1)
    assert (mixed & z_up).mean() > 0.5, "the bundles should mix signs and share their axes"
    assert_same_hits(h, points + 1e-3 * to_quad, to_quad, min_hits=0.05)


def test_incoherent_bundles_equal_one_ray_traversal():
    """Random rays inside the statue's bounds: most bundles disagree on direction signs (each
    lane takes its own near planes) or on the dominant axis (ray by ray), the rest are traced
    together with few lanes left in each leaf."""
    h = harness(statue_scene())
    rng = np.random.default_rng(6)
    origins = rng.uniform(-1.3, 1.3, size=(4001, 3))
    dirs = normalized(rng.normal(size=(4001, 3)))
    assert_same_hits(h, origins, dirs)
    # the same directions for every bundle: all are traced together
    dirs = np.repeat(dirs[:: h.bundle_rays], h.bundle_rays, axis=0)[: len(origins)]
    assert_same_hits(h, origins, dirs)


def test_bundles_in_a_scene_mostly_of_shapes_equal_one_ray_traversal():
    """400 random spheres, quads, disks and triangles: the tree for shapes (bvh.WIDE), whose
    leaves mix shapes, which bundles test lane by lane, with triangles."""
    from test_bvh import primitive_centres, random_rays, random_surfaces

    rng = np.random.default_rng(8)
    scene = scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": [{"type": "diffuse", "name": "grey"}],
            "surfaces": random_surfaces(rng, 400),
        }
    )
    flat = pyrt.flatten.flatten(scene)
    assert "RAY_BUNDLES" in flat.flags and flat.shape_count > 200
    assert pyrt.bvh.tree_shape(400, flat.triangle_count) == pyrt.bvh.WIDE
    h = harness(flat)
    origins, dirs = random_rays(rng, 4000, 10.0, targets=primitive_centres(h))
    assert_same_hits(h, origins, dirs)
    # bundles of rays from one point towards nearby targets, traced together
    lanes = h.bundle_rays
    eye = np.repeat(rng.uniform(-30, 30, size=(500, 3)), lanes, axis=0)
    targets = np.repeat(primitive_centres(h)[rng.integers(0, 400, 500)], lanes, axis=0)
    targets += 0.05 * rng.normal(size=targets.shape)
    assert_same_hits(h, eye, normalized(targets - eye))


@pytest.mark.parametrize("lanes", [8, 16])
def test_loose_bundles_equal_one_ray_traversal(lanes):
    """Loose bundles (intersect_loose): rays from nearby points of the statue's surface in
    random directions, as the bounce rays of a pixel's first hits, get the one-ray hits bit
    for bit; so do bundles of rays from one point and of rays from far apart."""
    h = statue_harness(lanes)
    rng = np.random.default_rng(12)
    eye = np.array([0.0, -3.5, 1.2])
    aim = np.repeat(rng.uniform([-0.2, 1, -0.5], [0.2, 1, -0.2], (400, 3)), lanes, axis=0)
    aim = normalized(aim)
    aim = normalized(aim + 0.003 * rng.normal(size=aim.shape))
    t, _, _ = trace(h, np.broadcast_to(eye, aim.shape).copy(), aim)
    hit = np.isfinite(t)
    assert hit.mean() > 0.8
    points = eye + t[:, None] * aim
    out = normalized(rng.normal(size=points.shape))
    origins = np.where(hit[:, None], points + 1e-3 * out, eye)
    cases = [
        (origins, out),
        (np.repeat(origins[::lanes], lanes, axis=0), out),
        (rng.uniform(-2, 2, size=origins.shape), out),
    ]
    for o, d in cases:
        t1, p1, uv1 = trace(h, o[:-5], d[:-5])
        t2, p2, uv2 = trace(
            h, o[:-5], d[:-5], 2, kernel="trace_rays_bundle", rays_per_item=h.bundle_rays
        )
        assert np.isfinite(t1).mean() > 0.1
        np.testing.assert_array_equal(p2, p1)
        np.testing.assert_array_equal(t2, t1)
        np.testing.assert_array_equal(uv2, uv1)


@pytest.mark.parametrize("offset", [[0.0, 0.0, 1.0], [0.5, 0.25, 1.0], [0.3, -0.7, -1.0]])
def test_ties_at_shared_edges_and_vertices_go_to_the_lowest_primitive(offset):
    """Rays aimed at a grid's vertices and edges hit several coplanar triangles at the same
    distance: both traversals report the lowest of them, whatever order they visit them in."""
    n = 8
    scene = scene_from_dict(
        {"camera": {"resolution": [4, 4]}, "materials": [{"type": "diffuse", "name": "m"}]}
    )
    grid = grid_mesh(n)
    scene.meshes.append(Mesh(grid.positions, grid.indices, 0))
    h = harness(scene)
    ticks = np.arange(1, 2 * n) / 2.0
    tx, ty = (a.ravel() for a in np.meshgrid(ticks, ticks, indexing="ij"))
    targets = np.stack([tx, ty, np.zeros_like(tx)], 1)
    origins = targets + np.array(offset)
    dirs = targets - origins
    prim = assert_same_hits(h, origins, dirs)
    t = trace(h, origins, dirs)[0]
    # the reported triangle is the lowest of those that the test hits at that distance: each
    # stored triangle alone in a scene gives its own distance, by the same arithmetic
    corners = h.flat.positions.reshape(-1, 3)[h.flat.triangle_vertices]
    alone = []
    for triangle in corners:
        single = scene_from_dict(
            {"camera": {"resolution": [4, 4]}, "materials": [{"type": "diffuse", "name": "m"}]}
        )
        single.meshes.append(Mesh(triangle, np.array([[0, 1, 2]]), 0))
        alone.append(trace(harness(single), origins, dirs)[0])
    ties = np.stack(alone, axis=1) == t[:, None]
    assert np.all(np.isfinite(t))
    assert np.any(ties.sum(axis=1) > 1), "no ties: the test's rays are badly chosen"
    np.testing.assert_array_equal(prim - h.flat.shape_count, np.argmax(ties, axis=1))


def spheres_scene(count: int = 40) -> pyrt.Scene:
    """More spheres on a floor than the packet tracer takes (pyrt.flatten.PACKET_MAX_SHAPES)."""
    rng = np.random.default_rng(9)
    surfaces = [{"type": "quad", "size": 20, "transform": {"translate": [0, 0, -1]}}]
    for _ in range(count - 1):
        x, y = rng.uniform(-4, 4, 2)
        surfaces.append(
            {"type": "sphere", "radius": 0.4, "transform": {"translate": [float(x), float(y), 0]}}
        )
    scene = scene_from_dict(
        {
            "camera": {
                "transform": {"from": [0, -9, 5], "at": [0, 0, 0], "up": [0, 0, 1]},
                "resolution": [16, 12],
            },
            "integrator": {"type": "path tracer nee", "max bounces": 3},
            "background": 0.05,
            "materials": [{"type": "diffuse", "name": "grey", "color": 0.5}],
            "surfaces": [s | {"material": "grey"} for s in surfaces]
            + [{"type": "point light", "power": 300.0, "transform": {"translate": [2, -2, 6]}}],
        }
    )
    assert count > pyrt.flatten.PACKET_MAX_SHAPES
    return scene


def statue_through_a_lens() -> pyrt.Scene:
    """The statue seen through a thin lens: the camera rays of a bundle leave the lens from
    different points (kernels/camera.cl camera_rays takes them one by one)."""
    scene = statue_scene()
    scene.camera.aperture_radius = 0.05
    scene.camera.focus_distance = 3.5
    return scene


def flat_statue_under_a_mesh_light() -> pyrt.Scene:
    """The statue without vertex normals, and an emissive mesh in view: bundles' first hits on
    triangles with and without shading normals, and on a light (kernels/scene.cl
    triangle_surfaces)."""
    scene = statue_scene()
    statue = scene.meshes.pop()
    scene.meshes.append(Mesh(statue.positions, statue.indices, 0))
    lamp = next(i for i, m in enumerate(scene.materials) if m.is_emissive)
    corners = np.array([[-1.4, 0.2, 0.9], [-0.6, 0.2, 0.9], [-1.0, 0.2, 1.5]])
    scene.meshes.append(Mesh(corners, np.array([[0, 1, 2]]), lamp))
    return scene


@pytest.mark.parametrize(
    "make_scene, lanes",
    [
        (statue_scene, None),
        (statue_scene, 8),
        (spheres_scene, None),
        (statue_through_a_lens, None),
        (flat_statue_under_a_mesh_light, None),
    ],
)
def test_render_with_bundles_equals_render_without_in_any_split(make_scene, lanes):
    """The statue, a scene of spheres and the statue through a lens, rendered with bundles (of
    the device's width, and of 8 rays), equal the one-ray render bit for bit, and so do renders
    whose passes split the bundles differently (13 samples in passes of 13, 5 and 3)."""
    scene = make_scene()
    flat = pyrt.flatten.flatten(scene)
    assert "RAY_BUNDLES" in flat.flags
    if lanes is not None:
        flat.defines["BUNDLE_RAYS"] = lanes
    with_bundles = pyrt.Renderer(scene, flat=flat, aovs=("albedo", "normal"))
    plain = pyrt.flatten.flatten(scene)
    plain.flags = plain.flags - {"RAY_BUNDLES"}
    without = pyrt.Renderer(scene, flat=plain, aovs=("albedo", "normal"))
    reference = without.render(spp=13, seed=2, pass_samples=13)
    assert reference.image.mean() > 0.01
    for pass_samples in (13, 5, 3):
        result = with_bundles.render(spp=13, seed=2, pass_samples=pass_samples)
        np.testing.assert_array_equal(result.image, reference.image)
        np.testing.assert_array_equal(result.variance, reference.variance)
        if pass_samples == 13:  # AOV sums are added up pass by pass: compare like with like
            for name in ("albedo", "normal"):
                np.testing.assert_array_equal(result.aovs[name], reference.aovs[name])


def closed_box_with_a_mesh_outside() -> pyrt.Scene:
    """The camera inside a closed, diffuse 12-triangle box (tests/test_bvh.py box_mesh) lit by
    nothing but the background outside it, and a mesh of 1000 triangles above the box: enough
    primitives for an 8-wide tree, in which the floor's leaf holds walls too. Every pixel must
    be exactly black."""
    scene = scene_from_dict(
        {
            "camera": {
                "transform": {"from": [-2, 0.5, -0.1], "at": [0, 0.5, 0]},
                "resolution": [96, 96],
            },
            "integrator": {"type": "path tracer mats", "max bounces": 2, "russian roulette": False},
            "background": 2.0,
            "materials": [
                {"type": "diffuse", "name": "white", "color": 0.73},
                {"type": "diffuse", "name": "green", "color": [0.12, 0.45, 0.15]},
            ],
        }
    )
    scene.meshes.append(Mesh(*box_mesh(BOX_LO, BOX_HI), 0))
    outside = meshgen.displaced_sphere(1000, seed=1)
    scene.meshes.append(Mesh(0.4 * outside.positions + [-2.0, 20.0, 0.0], outside.indices, 1))
    return scene


def test_closed_box_renders_black_with_an_8_wide_tree():
    """Bounce rays leaving the floor near the world origin found the floor again ~1e-7 ahead
    (kernels/geometry.cl TRIANGLE_T_ERROR) where its leaf's box is not flat, bounced off its
    underside and escaped: 34 of 96 x 96 pixels were lit at 64 samples, by 0.73^2 x the
    background. With and without bundles the image is exactly black now."""
    scene = closed_box_with_a_mesh_outside()
    flat = pyrt.flatten.flatten(scene)
    assert flat.defines["BVH_WIDTH"] == 8
    # else the slab test culls the floor for rays leaving it, and the test tests nothing
    assert any(hi > lo for _, lo, hi in floor_leaves(flat)), "the floor has a flat leaf"
    assert "RAY_BUNDLES" in flat.flags
    plain = pyrt.flatten.flatten(scene)
    plain.flags = plain.flags - {"RAY_BUNDLES"}
    for f in (flat, plain):
        image = pyrt.Renderer(scene, flat=f).render(spp=64, seed=0).image
        lit = (image > 0).any(axis=-1)
        assert not lit.any(), f"{int(lit.sum())} pixels lit, e.g. {np.argwhere(lit)[:4].tolist()}"


@pytest.mark.parametrize("lanes", [8, 16])
def test_bounce_rays_leaving_a_large_floor_in_bundles(lanes: int):
    """The floor's bounce rays of tests/test_bvh.py in the 8-wide tree, in bundles of nearly
    parallel rays (intersect_rays: triangle_bundle) and as loose bundles of random directions
    (intersect_loose, which traces a pixel's bounce rays), hit what the one-ray traversal hits,
    bit for bit, and none hits the floor it leaves."""
    flat = pyrt.flatten.flatten(closed_box_with_a_mesh_outside())
    flat.defines["BUNDLE_RAYS"] = lanes
    h = harness(flat)
    floor = floor_primitives(flat)
    rng = np.random.default_rng(8)
    origins, dirs = floor_bounce_rays(rng, 300 * lanes)
    # the lost ray and its neighbours first: parallel directions agree on signs and axes
    parallel = np.repeat(dirs[::lanes], lanes, axis=0)
    parallel = normalized(parallel + 1e-4 * rng.normal(size=parallel.shape)).astype(np.float32)
    parallel[0] = dirs[0]
    t1, p1, uv1 = trace(h, origins, parallel)
    assert not np.isin(p1, floor).any()
    assert np.all(t1 > 1.0)
    t2, p2, uv2 = bundled(h, origins, parallel)
    np.testing.assert_array_equal(p2, p1)
    np.testing.assert_array_equal(t2, t1)
    np.testing.assert_array_equal(uv2, uv1)
    t1, p1, uv1 = trace(h, origins, dirs)
    assert not np.isin(p1, floor).any()
    t2, p2, uv2 = trace(h, origins, dirs, 2, kernel="trace_rays_bundle", rays_per_item=lanes)
    np.testing.assert_array_equal(p2, p1)
    np.testing.assert_array_equal(t2, t1)
    np.testing.assert_array_equal(uv2, uv1)
