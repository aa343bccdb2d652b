"""Ray-sphere/quad/disk/triangle intersection (kernels/geometry.cl, through trace_rays) against
float64 numpy references: random hits and misses, edge and grazing hits, rays parallel to a
plane, rays from inside a sphere, shapes behind the ray, transformed shapes, tiny and huge scales.

The reference functions here (``ref_*``) are also used by tests/test_bvh.py."""

from __future__ import annotations

import math

import harness
import numpy as np
import pytest

FLOAT_EPS = 2.0**-23


# ---- float64 references: t (inf on a miss) and the coordinates the kernel reports ----


def ref_sphere(o: np.ndarray, d: np.ndarray, center: np.ndarray, radius: float):
    """Nearest root t > 0 of |o + t d - c| = r, and the margin (r - distance of the centre from
    the ray line) / r: negative on a miss, near 0 for grazing rays."""
    f = o - center
    a = np.einsum("ij,ij->i", d, d)
    b = np.einsum("ij,ij->i", f, d) / a
    perp = f - b[:, None] * d
    disc = radius**2 - np.einsum("ij,ij->i", perp, perp)
    root = np.sqrt(np.maximum(disc, 0.0) / a)
    t0, t1 = -b - root, -b + root
    t = np.where(t0 > 0, t0, np.where(t1 > 0, t1, np.inf))
    t = np.where(disc >= 0, t, np.inf)
    margin = (radius - np.sqrt(np.maximum(radius**2 - disc, 0.0))) / radius
    return t, margin


def ref_planar(o, d, center, axis_u, axis_v, kind: str):
    """Hit of p = center + u axis_u + v axis_v (quad: |u|, |v| <= 1/2; disk: u^2 + v^2 <= 1).
    Returns t, u, v and the margin (distance to the boundary in (u, v), negative outside)."""
    n = np.cross(axis_u, axis_v)
    denom = d @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((center - o) @ n) / denom
    p = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d - center
    gram = np.array([[axis_u @ axis_u, axis_u @ axis_v], [axis_u @ axis_v, axis_v @ axis_v]])
    uv = np.linalg.solve(gram, np.stack([p @ axis_u, p @ axis_v]))
    u, v = uv
    if kind == "quad":
        margin = 0.5 - np.maximum(np.abs(u), np.abs(v))
    else:
        margin = 1.0 - np.hypot(u, v)
    hit = np.isfinite(t) & (t > 0) & (margin >= 0)
    return np.where(hit, t, np.inf), u, v, margin


def ref_triangle(o, d, p0, p1, p2):
    """Moller-Trumbore in float64: t, barycentrics (b1, b2) of p1, p2, and the margin (the
    smallest barycentric; negative outside)."""
    e1, e2 = p1 - p0, p2 - p0
    pvec = np.cross(d, e2)
    det = pvec @ e1
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o - p0
        b1 = np.einsum("ij,ij->i", s, pvec) * inv
        q = np.cross(s, e1)
        b2 = np.einsum("ij,ij->i", q, d) * inv
        t = (q @ e2) * inv
    margin = np.minimum(np.minimum(b1, b2), 1.0 - b1 - b2)
    hit = np.isfinite(t) & (t > 0) & (margin >= 0) & (det != 0)
    return np.where(hit, t, np.inf), b1, b2, margin


# ---- scenes ----

MATERIALS = [{"type": "diffuse", "name": "grey", "color": 0.5}]


def one_surface_harness(surface: dict) -> harness.Harness:
    scene = {"camera": {"resolution": [4, 4]}, "materials": MATERIALS, "surfaces": [surface]}
    return harness.harness(harness.scene_from_dict(scene))


def f32(a: np.ndarray) -> np.ndarray:
    """The float32 value the kernel sees, back in float64 for the reference."""
    return np.asarray(a, dtype=np.float32).astype(np.float64)


def normalized(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def rays_towards(target: np.ndarray, spread: float, distance: float, n: int, seed: int):
    """Rays from random points at ``distance`` around ``target`` aimed at random points within
    ``spread`` of it (about half of them hit a shape of that size)."""
    rng = np.random.default_rng(seed)
    origins = target + distance * normalized(rng.normal(size=(n, 3)))
    aims = target + spread * rng.uniform(-1.0, 1.0, size=(n, 3))
    return f32(origins), f32(normalized(aims - origins))


def rays_at_plane(center, axis_u, axis_v, extent: float, n: int, seed: int):
    """Rays from all around aimed at center + a axis_u + b axis_v, |a|, |b| <= extent."""
    rng = np.random.default_rng(seed)
    size = float(np.linalg.norm(axis_u) + np.linalg.norm(axis_v))
    origins = center + 3.0 * size * normalized(rng.normal(size=(n, 3)))
    ab = rng.uniform(-extent, extent, size=(n, 2))
    aims = center + ab[:, :1] * axis_u + ab[:, 1:] * axis_v
    return f32(origins), f32(normalized(aims - origins))


def matrix_json(m: np.ndarray) -> dict:
    return {"matrix": [float(x) for x in m.ravel()]}


def rotation_matrix(degrees: float, axis) -> np.ndarray:
    """Right-handed rotation about axis (Rodrigues), as a 4x4 matrix."""
    k = normalized(np.asarray(axis, dtype=np.float64))
    theta = math.radians(degrees)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    r = np.eye(3) + math.sin(theta) * kx + (1 - math.cos(theta)) * kx @ kx
    m = np.eye(4)
    m[:3, :3] = r
    return m


def affine(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ m[:3, :3].T + m[:3, 3]


def t_tolerance(origins: np.ndarray, t: np.ndarray, scale: float) -> np.ndarray:
    """Float32 error of a hit distance: some ulps of the largest magnitude involved."""
    magnitude = np.abs(origins).max(axis=1) + np.where(np.isfinite(t), t, 0.0) + scale
    return 64 * FLOAT_EPS * magnitude


def dual_norm(axis_u: np.ndarray, axis_v: np.ndarray) -> float:
    """How fast planar coordinates (or barycentrics) change per unit length in the plane."""
    return float(np.linalg.norm(np.linalg.pinv(np.stack([axis_u, axis_v], axis=1)), axis=1).max())


def check_against_reference(h, origins, dirs, t_ref, margin, uv_ref=None, scale=1.0, plane=None):
    """Hits and misses agree wherever the reference is not within float error of an edge; t
    (and uv) agree to float32 accuracy on the hits.

    plane = (normal, coordinates per unit length) for planar shapes: there a hit distance
    carries a relative error of about eps / |cos| (the denominator dot(n, d)), and the
    coordinates that error times their rate of change."""
    t, prim, uv = harness.trace(h, origins, dirs)
    tol = t_tolerance(origins, t_ref, scale)
    comparable = np.ones(len(t), dtype=bool)
    uv_tol = np.full(len(t), 1e-5)
    if plane is not None:
        normal, per_length = plane
        cos = np.abs(dirs @ (normal / np.linalg.norm(normal)))
        comparable = cos >= 0.01  # nearly parallel rays: hit or miss only
        tol = tol / np.maximum(cos, 0.01)
        uv_tol += tol * per_length
    clear = np.abs(margin) > np.maximum(1e-4, 2 * uv_tol)
    assert clear.mean() > 0.95, "too many ambiguous rays: the test's rays are badly chosen"
    ref_hit = np.isfinite(t_ref)
    hit = np.isfinite(t)
    mismatch = clear & (hit != ref_hit)
    assert not mismatch.any(), (
        f"{int(mismatch.sum())} of {int(clear.sum())} rays disagree on hit/miss, e.g. origin "
        f"{origins[mismatch][0]}, dir {dirs[mismatch][0]}, kernel t {t[mismatch][0]}, "
        f"reference t {t_ref[mismatch][0]}"
    )
    assert np.all(prim[~hit] == -1) and np.all(prim[hit] >= 0)
    both = hit & ref_hit & comparable
    assert both.sum() > 0.2 * len(t), "too few hits: the test's rays are badly chosen"
    np.testing.assert_array_less(np.abs(t[both] - t_ref[both]), tol[both])
    if uv_ref is not None:
        error = np.abs(uv[both] - uv_ref[both]).max(axis=1)
        np.testing.assert_array_less(error, uv_tol[both])
    return t, prim, uv


# ---- spheres ----


@pytest.mark.parametrize(
    ("center", "radius"),
    [
        ((0.0, 0.0, 0.0), 1.0),
        ((3.0, -2.0, 5.0), 0.25),
        ((1e5, 2e5, -1e5), 1e3),
        ((1e-3, 0, 0), 1e-3),
    ],
    ids=["unit", "offset", "huge", "tiny"],
)
def test_sphere_random_rays(center, radius):
    c = np.array(center)
    surface = {
        "type": "sphere",
        "radius": radius,
        "material": "grey",
        "transform": {"translate": list(center)},
    }
    h = one_surface_harness(surface)
    origins, dirs = rays_towards(c, 1.5 * radius, 4.0 * radius, 4000, seed=1)
    t_ref, margin = ref_sphere(origins, dirs, f32(c), radius)
    t, _, _ = check_against_reference(
        h, origins, dirs, t_ref, margin, scale=np.abs(c).max() + radius
    )
    # hit points lie on the sphere
    hit = np.isfinite(t)
    p = origins[hit] + t[hit, None] * dirs[hit]
    dist = np.linalg.norm(p - c, axis=1)
    np.testing.assert_allclose(dist, radius, atol=64 * FLOAT_EPS * (np.abs(c).max() + 5 * radius))


def test_sphere_from_inside_and_behind():
    h = one_surface_harness({"type": "sphere", "radius": 2.0, "material": "grey"})
    rng = np.random.default_rng(2)
    inside = f32(rng.uniform(-1.0, 1.0, size=(500, 3)))
    dirs = f32(normalized(rng.normal(size=(500, 3))))
    t, prim, _ = harness.trace(h, inside, dirs)
    t_ref, _ = ref_sphere(inside, dirs, np.zeros(3), 2.0)
    assert np.all(prim == 0)
    np.testing.assert_allclose(t, t_ref, rtol=1e-5)
    # from the centre every direction exits at t = r
    centre = np.zeros((500, 3))
    t, _, _ = harness.trace(h, centre, dirs)
    np.testing.assert_allclose(t, 2.0, rtol=1e-6)
    # a sphere entirely behind the ray is missed
    behind = f32(np.array([[0.0, 0.0, 5.0]] * 3))
    away = f32(normalized(np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, -0.3, 1.0]])))
    t, prim, _ = harness.trace(h, behind, away)
    assert np.all(np.isinf(t)) and np.all(prim == -1)


def test_sphere_grazing_rays():
    """Rays that pass the centre at distance r (1 -+ 1e-4): just inside hit, just outside miss."""
    r = 1.5
    h = one_surface_harness({"type": "sphere", "radius": r, "material": "grey"})
    phi = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
    offsets = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    dirs = np.tile([0.0, 0.0, -1.0], (len(phi), 1))
    for factor, expect_hit in [(1 - 1e-4, True), (1 + 1e-4, False)]:
        origins = f32(r * factor * offsets + [0.0, 0.0, 10.0])
        t, _, _ = harness.trace(h, origins, dirs)
        assert np.all(np.isfinite(t) == expect_hit), factor
        if expect_hit:
            t_ref, _ = ref_sphere(origins, dirs, np.zeros(3), r)
            # a grazing root is ill-conditioned: dt ~ r * eps / sqrt(margin)
            np.testing.assert_allclose(t, t_ref, atol=r * 1e-3)


# ---- quads and disks ----

PLANAR_TRANSFORMS = {
    "identity": np.eye(4),
    "rotated scaled": np.array(
        [[0.0, -2.0, 0.0, 1.0], [0.6, 0.0, 0.8, -2.0], [0.8, 0.0, -0.6, 3.0], [0.0, 0.0, 0.0, 1.0]]
    ),
    "sheared": np.array(
        [[1.5, 0.7, 0.0, 0.0], [0.0, 0.5, 0.0, 1.0], [0.3, 0.2, 1.0, -1.0], [0.0, 0.0, 0.0, 1.0]]
    ),
    "huge": np.diag([1e4, 1e4, 1e4, 1.0])
    + np.array([[0, 0, 0, 1e5], [0, 0, 0, 0], [0, 0, 0, 0], [0] * 4]),
    "tiny": np.diag([1e-3, 1e-3, 1e-3, 1.0]),
}


@pytest.mark.parametrize("kind", ["quad", "disk"])
@pytest.mark.parametrize("name", list(PLANAR_TRANSFORMS))
def test_planar_random_rays(kind, name):
    m = PLANAR_TRANSFORMS[name]
    size = np.array([2.0, 1.0])  # quad: 2 x 1; disk: radius 1 (an ellipse after "sheared")
    surface = {"type": kind, "material": "grey", "transform": matrix_json(m)}
    if kind == "quad":
        surface["size"] = size.tolist()
        extent = np.array([size[0], size[1]])
    else:
        surface["radius"] = 1.0
        extent = np.array([1.0, 1.0])
    h = one_surface_harness(surface)
    center = affine(m, np.zeros(3))
    axis_u = m[:3, :3] @ np.array([extent[0], 0.0, 0.0])
    axis_v = m[:3, :3] @ np.array([0.0, extent[1], 0.0])
    scale = float(np.linalg.norm(axis_u) + np.linalg.norm(axis_v))
    aim_extent = 0.8 if kind == "quad" else 1.2
    origins, dirs = rays_at_plane(center, axis_u, axis_v, aim_extent, 4000, seed=3)
    t_ref, u, v, margin = ref_planar(origins, dirs, center, axis_u, axis_v, kind)
    check_against_reference(
        h,
        origins,
        dirs,
        t_ref,
        margin,
        np.stack([u, v], axis=1),
        scale=np.abs(center).max() + scale,
        plane=(np.cross(axis_u, axis_v), dual_norm(axis_u, axis_v)),
    )


def test_quad_edges_and_corners_are_inside():
    """A quad spans -size/2..size/2 inclusive: rays exactly on its edges and corners hit; rays
    a hair outside miss."""
    h = one_surface_harness({"type": "quad", "size": [2.0, 4.0], "material": "grey"})
    on_edge = np.array(
        [[1.0, 0.3], [-1.0, -1.7], [0.25, 2.0], [0.5, -2.0], [1.0, 2.0], [-1.0, -2.0]]
    )
    outside = on_edge * (1.0 + 1e-5) + np.sign(on_edge) * 1e-6
    for xy, expect in [(on_edge, True), (outside, False)]:
        origins = np.concatenate([xy, np.full((len(xy), 1), 3.0)], axis=1)
        dirs = np.tile([0.0, 0.0, -1.0], (len(xy), 1))
        t, prim, uv = harness.trace(h, origins, dirs)
        assert np.all(np.isfinite(t) == expect), (xy, t)
        if expect:
            np.testing.assert_allclose(t, 3.0, rtol=1e-6)
            np.testing.assert_allclose(uv, xy / [2.0, 4.0], atol=1e-6)


def test_disk_rim():
    h = one_surface_harness({"type": "disk", "radius": 2.0, "material": "grey"})
    phi = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
    rim = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    for factor, expect in [(1 - 1e-5, True), (1 + 1e-5, False)]:
        origins = np.concatenate([2.0 * factor * rim, np.full((len(phi), 1), -1.0)], axis=1)
        dirs = np.tile([0.0, 0.0, 1.0], (len(phi), 1))  # from the back side: disks are two-sided
        t, _, uv = harness.trace(h, origins, dirs)
        assert np.all(np.isfinite(t) == expect), factor
        if expect:
            np.testing.assert_allclose(uv, factor * rim, atol=1e-5)


@pytest.mark.parametrize("kind", ["quad", "disk"])
def test_rays_parallel_to_a_plane_miss(kind):
    """Rays in the plane of a shape or parallel to it never hit it (and produce no NaN)."""
    h = one_surface_harness({"type": kind, "material": "grey"})
    phi = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    in_plane = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    for height in [0.0, 1e-3, -0.5]:
        origins = np.concatenate([-3.0 * in_plane[:, :2], np.full((16, 1), height)], axis=1)
        origins = np.concatenate([origins, np.zeros((1, 3)) + [0, 0, height]])  # from the centre
        dirs = np.concatenate([in_plane, [[1.0, 0.0, 0.0]]])
        t, prim, _ = harness.trace(h, origins, dirs)
        assert np.all(np.isinf(t)) and np.all(prim == -1), (height, t)


def test_planar_shape_behind_the_ray_is_missed():
    h = one_surface_harness({"type": "quad", "material": "grey", "size": 10.0})
    origins = np.array([[0.0, 0.0, 1.0], [0.3, 0.2, -1.0]])
    dirs = np.array([[0.0, 0.0, 1.0], [0.0, 0.6, -0.8]])
    t, _, _ = harness.trace(h, origins, dirs)
    assert np.all(np.isinf(t))


def test_composed_transform_list_matches_its_matrix():
    """A quad with a scale, rotate, translate list: the kernel hits where numpy's composition
    (first entry applied first) puts it."""
    ops = [
        {"scale": [3.0, 1.0, 1.0]},
        {"rotate": [30.0, 1.0, 1.0, 0.0]},
        {"translate": [1.0, 2.0, -1.0]},
    ]
    m = np.diag([3.0, 1.0, 1.0, 1.0])
    m = rotation_matrix(30.0, [1.0, 1.0, 0.0]) @ m
    m[:3, 3] += [1.0, 2.0, -1.0]
    h = one_surface_harness({"type": "quad", "material": "grey", "transform": ops})
    center = affine(m, np.zeros(3))
    axis_u, axis_v = m[:3, 0], m[:3, 1]
    origins, dirs = rays_at_plane(center, axis_u, axis_v, 0.8, 3000, seed=4)
    t_ref, u, v, margin = ref_planar(origins, dirs, center, axis_u, axis_v, "quad")
    plane = (np.cross(axis_u, axis_v), dual_norm(axis_u, axis_v))
    uv_ref = np.stack([u, v], axis=1)
    check_against_reference(h, origins, dirs, t_ref, margin, uv_ref, scale=4.0, plane=plane)


# ---- triangles ----

TRIANGLES = {
    "plain": np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    "slanted": np.array([[1.0, -2.0, 0.5], [3.0, 1.0, -1.0], [-0.5, 2.0, 2.0]]),
    "sliver": np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [2.0, 0.05, 0.3]]),
    "huge": np.array([[1e5, 0.0, 0.0], [1e5 + 3e3, 1e3, 0.0], [1e5, 2e3, 1e3]]),
    "tiny": np.array([[1e-3, 0.0, 0.0], [2e-3, 1e-3, 0.0], [1e-3, 2e-3, 1e-3]]),
}


def rays_at_triangle(p: np.ndarray, n: int, seed: int):
    """Rays from all around aimed at p0 + a e1 + b e2, a, b in [-0.3, 1] (30% inside)."""
    rng = np.random.default_rng(seed)
    e1, e2 = p[1] - p[0], p[2] - p[0]
    size = float(np.linalg.norm(e1) + np.linalg.norm(e2))
    origins = p.mean(axis=0) + 2.0 * size * normalized(rng.normal(size=(n, 3)))
    ab = rng.uniform(-0.3, 1.0, size=(n, 2))
    aims = p[0] + ab[:, :1] * e1 + ab[:, 1:] * e2
    return f32(origins), f32(normalized(aims - origins))


def triangle_plane(p: np.ndarray):
    e1, e2 = p[1] - p[0], p[2] - p[0]
    return np.cross(e1, e2), dual_norm(e1, e2)


@pytest.mark.parametrize("name", list(TRIANGLES))
def test_triangle_random_rays(name):
    p = TRIANGLES[name]
    h = one_surface_harness({"type": "triangle", "positions": p.tolist(), "material": "grey"})
    pw = f32(p)
    origins, dirs = rays_at_triangle(pw, 4000, seed=5)
    t_ref, b1, b2, margin = ref_triangle(origins, dirs, *pw)
    check_against_reference(
        h,
        origins,
        dirs,
        t_ref,
        margin,
        np.stack([b1, b2], axis=1),
        scale=np.abs(pw).max(),
        plane=triangle_plane(pw),
    )


def test_triangle_with_transform():
    p = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    m = PLANAR_TRANSFORMS["sheared"]
    surface = {
        "type": "triangle",
        "positions": p.tolist(),
        "material": "grey",
        "transform": matrix_json(m),
    }
    h = one_surface_harness(surface)
    pw = f32(affine(m, p))
    origins, dirs = rays_at_triangle(pw, 3000, seed=6)
    t_ref, b1, b2, margin = ref_triangle(origins, dirs, *pw)
    uv_ref = np.stack([b1, b2], axis=1)
    plane = triangle_plane(pw)
    check_against_reference(h, origins, dirs, t_ref, margin, uv_ref, scale=3.0, plane=plane)


def mesh_harness(positions: np.ndarray, faces: np.ndarray) -> harness.Harness:
    """A triangle soup as separate triangle surfaces (one vertex array after flattening)."""
    surfaces = [
        {"type": "triangle", "positions": positions[f].tolist(), "material": "grey"} for f in faces
    ]
    scene = {"camera": {"resolution": [4, 4]}, "materials": MATERIALS, "surfaces": surfaces}
    return harness.harness(harness.scene_from_dict(scene))


def test_triangle_shared_edges_and_vertices_do_not_leak():
    """Watertightness: rays through the shared edges and the shared centre vertex of a fan of
    triangles (a height field z(x, y) with slopes below 0.5) always hit one of them. The rays
    are steeper than the surface (|d_xy| <= |d_z|), so each crosses it exactly once, at its
    target; a grazing ray over a ridge could miss it legitimately."""
    k = 7
    angles = 2 * np.pi * np.arange(k) / k
    rim = np.stack([np.cos(angles), np.sin(angles), 0.1 * np.sin(3 * angles)], axis=1)
    positions = np.concatenate([[[0.0, 0.0, 0.2]], rim])
    faces = np.array([[0, 1 + i, 1 + (i + 1) % k] for i in range(k)])
    h = mesh_harness(positions, faces)
    pw = f32(positions)
    rng = np.random.default_rng(7)
    n = 4000
    s = rng.uniform(0.0, 0.95, size=(n, 1))
    which = rng.integers(0, k, size=n)
    targets = pw[0] + s * (pw[1 + which] - pw[0])  # on the shared edges centre - rim vertex
    targets[:100] = pw[0]  # the vertex all triangles share
    slope = rng.uniform(-0.7, 0.7, size=(n, 2))
    down = np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]  # from above and from below
    dirs = f32(normalized(np.concatenate([slope, down], axis=1)))
    origins = f32(targets - 3.0 * dirs)
    t, prim, uv = harness.trace(h, origins, dirs)
    assert np.all(np.isfinite(t)), f"{int(np.isinf(t).sum())} rays leaked through shared edges"
    expected_t = np.linalg.norm(targets - origins, axis=1)
    np.testing.assert_allclose(t, expected_t, rtol=1e-5)


def test_triangle_parallel_and_behind_rays_miss():
    p = TRIANGLES["plain"]
    h = one_surface_harness({"type": "triangle", "positions": p.tolist(), "material": "grey"})
    origins = np.array([[-1.0, 0.2, 0.0], [0.2, -1.0, 0.0], [-1.0, 0.2, 0.5], [0.2, 0.2, 1.0]])
    dirs = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t, prim, _ = harness.trace(h, origins, dirs)
    assert np.all(np.isinf(t)) and np.all(prim == -1), t


def test_triangle_both_sides_and_vertices():
    """Triangles are hit from both sides; rays exactly through a lone triangle's vertices hit."""
    p = TRIANGLES["plain"]
    h = one_surface_harness({"type": "triangle", "positions": p.tolist(), "material": "grey"})
    origins = np.array(
        [[0.2, 0.2, 1.0], [0.2, 0.2, -1.0], [0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]]
    )
    dirs = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]] + [[0.0, 0.0, -1.0]] * 3)
    t, _, uv = harness.trace(h, origins, dirs)
    np.testing.assert_allclose(t, [1.0, 1.0, 2.0, 2.0, 2.0], rtol=1e-6)
    np.testing.assert_allclose(uv, [[0.2, 0.2], [0.2, 0.2], [0, 0], [1, 0], [0, 1]], atol=1e-6)
