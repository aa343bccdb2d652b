"""Triangle meshes: traversal against brute force, watertightness, mesh files, robustness.

The real-world corpus is Debian's ``assimp-testmodels`` (valid and broken OBJ/PLY/STL/glTF
files); the corpus test installs it with apt-get when it is missing.
"""

from __future__ import annotations

import json
import os
import select
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from harness import harness, scene_from_dict, trace

import pyrt
from pyrt import layout, meshgen
from pyrt.errors import SceneError, SceneWarning
from pyrt.geometry import Mesh

ROOT = Path(__file__).resolve().parent.parent
CORPUS = Path("/usr/share/assimp/models")
CORPUS_SUFFIXES = {".obj", ".ply", ".stl", ".gltf", ".glb"}
DIFFUSE = {"type": "diffuse", "color": 0.6}


# ---- brute force ---------------------------------------------------------------------------


def brute_force(corners: np.ndarray, origins: np.ndarray, dirs: np.ndarray):
    """Möller-Trumbore in float64 for every (ray, triangle): t (inf on a miss) and the margin of
    the hit point inside the triangle (its smallest barycentric), shape (rays, triangles)."""
    p0, e1, e2 = corners[:, 0], corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    d = dirs[:, None, :]
    pvec = np.cross(d, e2[None])
    det = np.sum(e1[None] * pvec, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tvec = origins[:, None, :] - p0[None]
        u = np.sum(tvec * pvec, axis=-1) * inv
        qvec = np.cross(tvec, e1[None])
        v = np.sum(d * qvec, axis=-1) * inv
        t = np.sum(e2[None] * qvec, axis=-1) * inv
    margin = np.minimum(np.minimum(u, v), 1.0 - u - v)
    ok = (margin >= 0) & (t > 0) & np.isfinite(t) & (np.abs(det) > 0)
    return np.where(ok, t, np.inf), np.where(np.isfinite(margin), margin, -np.inf)


def mesh_scene(meshes: list[meshgen.GeneratedMesh], surfaces: list | None = None):
    scene = scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": [DIFFUSE | {"name": "m"}],
            "surfaces": [s | {"material": "m"} for s in surfaces or []],
        }
    )
    for g in meshes:
        scene.meshes.append(Mesh(g.positions, g.indices, 0, g.normals, g.uvs))
    return scene


def random_rays(rng: np.random.Generator, count: int, lo, hi):
    origins = rng.uniform(lo, hi, size=(count, 3))
    dirs = rng.normal(size=(count, 3))
    return origins, dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


# ---- traversal -----------------------------------------------------------------------------


def test_flatten_renumbers_triangles_in_leaf_order_keeping_every_attribute():
    """pyrt/flatten.py stores triangles in BVH leaf order and vertices in order of first use;
    the same triangles, with the same vertex positions, normals, uvs and materials, must come
    out, whatever the order of the input mesh (here a shuffled soup, with an unused vertex)."""
    rng = np.random.default_rng(21)
    g = meshgen.triangle_soup(3000, seed=5)
    order = rng.permutation(len(g.indices))
    indices = g.indices[order]
    positions = np.vstack([g.positions, [[9.0, 9.0, 9.0]]])  # the last vertex is unused
    normals = rng.normal(size=positions.shape)
    uvs = rng.uniform(size=(len(positions), 2))
    scene = scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": [
                {"type": "diffuse", "name": "a", "color": 0.5},
                {"type": "diffuse", "name": "b", "color": 0.2},
            ],
            "surfaces": [{"type": "sphere", "radius": 0.3, "material": "a"}],
        }
    )
    half = len(indices) // 2
    scene.meshes.append(Mesh(positions, indices[:half], 0, normals, uvs))
    scene.meshes.append(Mesh(positions, indices[half:], 1, normals, uvs))
    flat = pyrt.flatten.flatten(scene)

    def records(pos, nrm, uv, tri, material):
        cols = [pos[tri].reshape(len(tri), -1), nrm[tri].reshape(len(tri), -1)]
        cols += [uv[tri].reshape(len(tri), -1), material[:, None]]
        rows = np.round(np.hstack(cols).astype(np.float64), 5)
        return rows[np.lexsort(rows.T[::-1])]

    n = flat.triangle_count
    offset = np.r_[np.zeros(half, int), np.full(len(indices) - half, len(positions))]
    tri_in = indices + offset[:, None]
    two = np.vstack([positions, positions]), np.vstack([normals, normals]), np.vstack([uvs, uvs])
    expected = records(*two, tri_in, np.r_[np.zeros(half), np.ones(len(indices) - half)])
    got = records(
        flat.positions.reshape(-1, 3),
        flat.normals.reshape(-1, 3),
        flat.uvs.reshape(-1, 2),
        flat.triangle_vertices,
        flat.triangle_material.astype(np.float64),
    )
    np.testing.assert_allclose(got, expected, atol=2e-5)
    # what the device reads: every triangle's corners, in the same order, in blocks of
    # CORNER_BLOCK triangles whose row 3 k + axis holds that coordinate of corner k, and whose
    # rows 9 to 12 hold the triangles' records (info, packed normals) bit for bit
    corners = flat.positions.reshape(-1, 3)[flat.triangle_vertices]
    block = pyrt.flatten.CORNER_BLOCK
    blocks = flat.corners.reshape(-1, pyrt.flatten.BLOCK_ROWS, block).transpose(0, 2, 1)
    blocks = blocks.reshape(-1, pyrt.flatten.BLOCK_ROWS)
    assert np.array_equal(blocks[:n, :9].reshape(-1, 3, 3), corners)
    words = blocks[:n, 9:].view(np.uint32)
    assert np.array_equal(words[:, 0].view(np.int32), flat.triangles["info"][:n])
    assert np.array_equal(words[:, 1:], flat.triangles["normal"][:n])
    assert (words[:, 1:] != 0).mean() > 0.99  # the records hold the normals
    assert not blocks[n:].any()  # the last block's padding
    # triangle_source maps each stored triangle back to the input's numbering
    stored = flat.positions.reshape(-1, 3)[flat.triangle_vertices]
    np.testing.assert_allclose(stored, two[0][tri_in[flat.triangle_source]], atol=1e-6)
    # leaf order: the triangles' entries in the BVH's primitive index count up from the shapes
    index = flat.bvh.primitive_index
    tri_entries = index[index >= flat.shape_count]
    assert np.array_equal(tri_entries, flat.shape_count + np.arange(n))
    # vertices numbered by first use: the first-use positions increase
    _, first = np.unique(flat.triangle_vertices.ravel(), return_index=True)
    assert np.all(np.diff(first) > 0)


def test_triangle_info_names_material_or_light_and_flags():
    """A triangle's packed info word: the material index, or for an emissive triangle its
    light, whose record names the triangle and the material; plus the attribute flags."""
    lamp = meshgen.displaced_sphere(100, seed=6)
    statue = meshgen.displaced_sphere(300, seed=7)
    scene = scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": [
                DIFFUSE | {"name": "stone"},
                {"type": "emission", "name": "lamp", "color": 3.0},
            ],
        }
    )
    scene.meshes.append(Mesh(statue.positions, statue.indices, 0, statue.normals))
    scene.meshes.append(Mesh(lamp.positions + 3.0, lamp.indices, 1, None, lamp.uvs))
    flat = pyrt.flatten.flatten(scene)
    n = flat.triangle_count
    info = flat.triangles["info"][:n]
    source_mesh = (flat.triangle_source >= len(statue.indices)).astype(int)  # 0 statue, 1 lamp
    assert np.array_equal(flat.triangle_material, source_mesh)
    emissive = (info & layout.TRI_EMISSIVE) != 0
    assert np.array_equal(emissive, source_mesh == 1)
    lights = flat.lights[info[emissive] & layout.TRI_INDEX_MASK]
    assert np.all(lights["type"] == layout.LIGHT_TRIANGLE)
    assert np.array_equal(lights["primitive"], np.flatnonzero(emissive))
    assert np.all(lights["material"] == 1)
    assert np.array_equal((info & layout.TRI_HAS_NORMALS) != 0, source_mesh == 0)
    assert np.array_equal((info & layout.TRI_HAS_UVS) != 0, source_mesh == 1)


def test_shading_normals_are_interpolated_from_the_packed_corner_normals():
    """The device keeps a triangle's corner normals octahedrally packed in its record
    (pyrt.flatten.octahedral_encode, kernels/common.h octahedral_decode). A quad whose four
    vertices share one normal, tilted from the face, shows that normal in every pixel's normal
    AOV (facing the camera), for normals in all eight octants (both halves of the map)."""
    rng = np.random.default_rng(11)
    for octant in range(8):
        signs = np.array([1.0 if octant & (1 << k) else -1.0 for k in range(3)])
        face = signs * rng.uniform(0.3, 1.0, 3)
        face /= np.linalg.norm(face)
        shading = face + 0.3 * rng.normal(size=3)
        shading /= np.linalg.norm(shading)
        u = np.cross(face, [0.0, 0.0, 1.0] if abs(face[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(face, u)
        positions = np.array([-u - v, u - v, u + v, -u + v])
        eye = 4.0 * face
        scene = scene_from_dict(
            {
                "camera": {
                    "transform": {"from": eye.tolist(), "at": [0, 0, 0], "up": u.tolist()},
                    "vertical fov": 20,
                    "resolution": [6, 6],
                },
                "materials": [DIFFUSE | {"name": "m"}],
            }
        )
        normals = np.tile(shading, (4, 1))
        scene.meshes.append(Mesh(positions, np.array([[0, 1, 2], [0, 2, 3]]), 0, normals))
        result = pyrt.Renderer(scene, aovs=("normal",)).render(spp=1)
        got = result.aovs["normal"].reshape(-1, 3)
        # the map's snorm16 steps are 3e-5; interpolation and normalization add float32 rounding
        np.testing.assert_allclose(got, np.tile(shading, (len(got), 1)), atol=2e-4)


def leaf_slots(flat):
    """(first, count, is_triangle_run) of every leaf slot of the flattened BVH."""
    count, child = flat.bvh.nodes["count"], flat.bvh.nodes["child"]
    leaf = count > 0
    run = (count[leaf] & layout.LEAF_TRIANGLE_RUN) != 0
    return child[leaf], count[leaf] & ~layout.LEAF_TRIANGLE_RUN, run


@pytest.mark.parametrize("spheres", [0, 40])
def test_leaves_of_triangles_point_straight_at_them(spheres):
    """Leaves of triangles only name their first triangle (no primitive index lookup); mixed
    leaves keep the index. Together they still cover every primitive exactly once."""
    soup = meshgen.triangle_soup(600, seed=4, size=1.0, scale=0.1)
    rng = np.random.default_rng(2)
    surfaces = [
        {"type": "sphere", "radius": 0.05, "transform": {"translate": list(rng.uniform(-1, 1, 3))}}
        for _ in range(spheres)
    ]
    flat = pyrt.flatten.flatten(mesh_scene([soup], surfaces=surfaces))
    first, count, run = leaf_slots(flat)
    covered = []
    for f, c, r in zip(first, count, run, strict=True):
        if r:
            covered.extend(flat.shape_count + f + np.arange(c))
        else:
            covered.extend(flat.bvh.primitive_index[f : f + c])
    assert np.array_equal(np.sort(covered), np.arange(flat.shape_count + flat.triangle_count))
    if spheres:
        assert run.any() and not run.all()  # both kinds of leaf occur
        mixed = [
            flat.bvh.primitive_index[f : f + c]
            for f, c in zip(first[~run], count[~run], strict=True)
        ]
        assert all((leaf < flat.shape_count).any() for leaf in mixed)
        assert np.array_equal(flat.leaf_index, flat.bvh.primitive_index)
    else:
        assert run.all()
        assert len(flat.leaf_index) == 1  # the kernel reads no primitive index


def test_soup_closest_and_any_hit_equal_brute_force():
    soup = meshgen.triangle_soup(400, seed=3, size=1.0, scale=0.2)
    h = harness(mesh_scene([soup]))
    rng = np.random.default_rng(5)
    origins, dirs = random_rays(rng, 4000, -1.2, 1.2)
    t_ref, margin = brute_force(soup.positions[soup.indices], origins, dirs)
    # Rays that graze an edge within float32 error, or whose two nearest hits nearly tie, may
    # go either way; every other ray has one right answer.
    hit_ref = np.isfinite(t_ref) & (margin > 1e-4)
    near_edge = np.any(np.abs(margin) <= 1e-4, axis=1)
    sorted_t = np.sort(t_ref, axis=1)
    with np.errstate(invalid="ignore"):  # inf - inf where a ray misses everything
        tie = np.isfinite(sorted_t[:, 1]) & (
            sorted_t[:, 1] - sorted_t[:, 0] <= 1e-4 * sorted_t[:, 1]
        )
    clear = ~near_edge & ~tie
    assert clear.mean() > 0.9
    nearest = np.argmin(t_ref, axis=1)
    any_ref = hit_ref.any(axis=1)
    assert 0.2 < any_ref[clear].mean() < 0.95  # the rays test both hits and misses

    t, prim, _ = trace(h, origins, dirs)
    source = h.flat.triangle_source  # the kernel numbers triangles in leaf order
    assert np.array_equal(np.isfinite(t)[clear], any_ref[clear])
    hits = clear & any_ref
    assert np.array_equal(source[prim[hits]], nearest[hits])
    np.testing.assert_allclose(t[hits], t_ref[hits, nearest[hits]], rtol=1e-4, atol=1e-6)

    t_any, prim_any, _ = trace(h, origins, dirs, any_hit=True)
    prim_any = np.where(prim_any >= 0, source[prim_any], -1)
    assert np.array_equal(np.isfinite(t_any)[clear], any_ref[clear])
    found = np.flatnonzero(np.isfinite(t_any) & clear)
    # any-hit may report any of the hits, but it must be a real one at its true distance
    assert np.all(np.isfinite(t_ref[found, prim_any[found]]))
    np.testing.assert_allclose(t_any[found], t_ref[found, prim_any[found]], rtol=1e-4, atol=1e-6)


def grid_mesh(n: int) -> meshgen.GeneratedMesh:
    """An n x n grid of unit squares in z = 0 with integer vertices, two triangles per square
    (alternating diagonals, so vertices are shared by 4 to 8 triangles)."""
    ij = np.stack(np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij"), -1).reshape(-1, 2)
    positions = np.concatenate([ij, np.zeros((len(ij), 1))], axis=1).astype(np.float64)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    a, b, c, d = (
        i * (n + 1) + j,
        (i + 1) * (n + 1) + j,
        (i + 1) * (n + 1) + j + 1,
        i * (n + 1) + j + 1,
    )
    flip = (i + j) % 2 == 1
    t1 = np.where(flip[:, None], np.stack([a, b, d], 1), np.stack([a, b, c], 1))
    t2 = np.where(flip[:, None], np.stack([b, c, d], 1), np.stack([a, c, d], 1))
    return meshgen.GeneratedMesh(positions, np.concatenate([t1, t2]).astype(np.int64))


@pytest.mark.parametrize("any_hit", [False, True])
def test_rays_through_shared_edges_and_vertices_of_a_grid_all_hit(any_hit):
    n = 8
    h = harness(mesh_scene([grid_mesh(n)]))
    # Targets on vertices, edge midpoints and diagonals: exact in float32.
    ticks = np.arange(1, 2 * n) / 2.0
    tx, ty = (a.ravel() for a in np.meshgrid(ticks, ticks, indexing="ij"))
    targets = np.stack([tx, ty, np.zeros_like(tx)], 1)
    rng = np.random.default_rng(11)
    origins, dirs = [], []
    for offset in ([0.0, 0.0, 1.0], [0.5, 0.25, 1.0], [-0.75, 0.5, 2.0], [0.3, -0.7, -1.0]):
        o = targets + np.array(offset)
        origins.append(o)
        dirs.append(targets - o)
    o = targets + rng.uniform(-1, 1, size=targets.shape) * [1, 1, 0] + [0, 0, 1.5]
    origins.append(o)
    dirs.append(targets - o)
    origins, dirs = np.concatenate(origins), np.concatenate(dirs)
    t, prim, _ = trace(h, origins, dirs, any_hit=any_hit)
    assert np.all(prim >= 0), f"{np.sum(prim < 0)} of {len(prim)} rays leaked through the grid"
    np.testing.assert_allclose(t, 1.0, rtol=1e-5)  # the targets sit at t = 1


@pytest.mark.parametrize("any_hit", [False, True])
def test_closed_mesh_stops_every_ray_from_inside(any_hit):
    sphere = meshgen.displaced_sphere(3000, displacement=0.2, seed=2)
    h = harness(mesh_scene([sphere]))
    rng = np.random.default_rng(4)
    corners = sphere.positions[sphere.indices]
    # Aim at every vertex, at edge midpoints and at random directions from inner points.
    targets = np.concatenate([sphere.positions, 0.5 * (corners[:, 0] + corners[:, 1])])
    origins = rng.uniform(-0.3, 0.3, size=(len(targets), 3))
    dirs = targets - origins
    o2, d2 = random_rays(rng, 5000, -0.3, 0.3)
    origins, dirs = np.concatenate([origins, o2]), np.concatenate([dirs, d2])
    t, prim, _ = trace(h, origins, dirs, any_hit=any_hit)
    assert np.all(prim >= 0), f"{np.sum(prim < 0)} of {len(prim)} rays escaped the closed mesh"
    hit_points = origins + t[:, None] * dirs
    radius = np.linalg.norm(hit_points, axis=1)
    vertex_radius = np.linalg.norm(sphere.positions, axis=1)
    # on the surface: inside the ball through the farthest vertex, outside most of the core
    assert radius.max() < vertex_radius.max() * (1 + 1e-5)
    assert radius.min() > 0.9 * vertex_radius.min()


# ---- mesh files ----------------------------------------------------------------------------


def load_file_scene(path: Path, **mesh_keys):
    entry = {"type": "mesh", "filename": str(path), "material": DIFFUSE} | mesh_keys
    return scene_from_dict({"camera": {}, "surfaces": [entry]})


@pytest.mark.parametrize(
    "name, ascii, normals, uvs",
    [
        ("m.obj", False, True, True),
        ("m.ply", False, True, True),
        ("m.ply", True, True, True),
        ("m.stl", False, False, False),
        ("m.stl", True, False, False),
        ("m.glb", False, True, True),
    ],
)
def test_mesh_formats_load_with_normals_and_uvs(tmp_path, name, ascii, normals, uvs):
    g = meshgen.displaced_sphere(500, seed=1)
    path = g.write(tmp_path / name, ascii=ascii)
    if name.endswith(".obj"):  # trimesh writes "usemtl material_0", which the scene lacks
        with pytest.warns(SceneWarning, match="name no material of the scene"):
            scene = load_file_scene(path)
    else:
        scene = load_file_scene(path)
    (mesh,) = scene.meshes
    assert len(mesh.indices) == g.triangle_count
    corners = mesh.positions[mesh.indices]
    np.testing.assert_allclose(
        np.sort(corners.ravel()), np.sort(g.positions[g.indices].ravel()), atol=1e-6
    )
    assert (mesh.normals is not None) == normals
    assert (mesh.uvs is not None) == uvs
    if normals:  # the file's normals, not recomputed ones
        order = np.lexsort(mesh.positions.T)
        ref = np.lexsort(g.positions.T)
        np.testing.assert_allclose(mesh.normals[order], g.normals[ref], atol=1e-5)


def test_several_objects_per_file_keep_their_transforms(tmp_path):
    import trimesh

    a = meshgen.displaced_sphere(200, seed=1)
    b = meshgen.displaced_sphere(300, seed=2)
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.Trimesh(a.positions, a.indices, process=False), node_name="a")
    shift = np.eye(4)
    shift[:3, 3] = [5.0, 0.0, 0.0]
    scene.add_geometry(
        trimesh.Trimesh(b.positions, b.indices, process=False), node_name="b", transform=shift
    )
    path = tmp_path / "two.glb"
    path.write_bytes(scene.export(file_type="glb"))
    loaded = load_file_scene(path, transform={"translate": [0, 1, 0]})
    (mesh,) = loaded.meshes
    assert len(mesh.indices) == a.triangle_count + b.triangle_count
    centres = mesh.positions[mesh.indices].mean(axis=1)
    assert np.sum(centres[:, 0] > 2.5) == b.triangle_count  # the second object moved by +5 x
    np.testing.assert_allclose(mesh.positions[:, 1].mean(), 1.0, atol=0.2)


def test_non_finite_vertices_and_zero_area_meshes_are_clear_errors(tmp_path):
    for value in ("nan", "inf", "-inf"):
        path = tmp_path / f"bad_{value}.obj"
        path.write_text(f"v 0 0 0\nv 1 0 0\nv 0 {value} 0\nf 1 2 3\n")
        with pytest.raises(SceneError) as err:
            load_file_scene(path)
        message = str(err.value)
        assert "\n" not in message and "non-finite" in message and path.name in message
        assert "line 3" in message
    flat = tmp_path / "flat.obj"
    flat.write_text("v 0 0 0\nv 1 1 1\nv 2 2 2\nv 0 0 0\nf 1 2 3\nf 1 4 2\n")
    with pytest.raises(SceneError) as err:
        load_file_scene(flat)
    assert "zero area" in str(err.value) and "\n" not in str(err.value)


# ---- images --------------------------------------------------------------------------------


def statue_scene(
    mesh_file: Path, scale: float, offset: float, normals_flipped: bool = False
) -> dict:
    """A bumpy sphere on a floor, lit by a point light; lengths times scale, moved by offset."""

    def place(p):
        return [offset + scale * c for c in p]

    return {
        "camera": {
            "transform": {"from": place([0, -3.5, 1.2]), "at": place([0, 0, 0]), "up": [0, 0, 1]},
            "vertical fov": 40,
            "resolution": [24, 24],
        },
        "integrator": {"type": "path tracer nee", "max bounces": 3},
        "background": 0.05,
        "surfaces": [
            {
                "type": "mesh",
                "filename": str(mesh_file),
                "transform": [{"scale": scale}, {"translate": [offset] * 3}],
                "material": DIFFUSE,
            },
            {
                "type": "quad",
                "size": 8,
                "transform": [
                    {"translate": [0, 0, -1.2]},
                    {"scale": scale},
                    {"translate": [offset] * 3},
                ],
                "material": {"type": "diffuse", "color": 0.4},
            },
            {
                "type": "point light",
                "power": 200.0 * scale**2,
                "transform": {"translate": place([2.0, -2.0, 3.0])},
            },
        ],
    }


def assert_images_match(a, b, blocks: int = 4, sigmas: float = 5.0):
    """Block means agree within sigmas standard errors (from both images' variances)."""
    h, w, _ = a.image.shape
    size = h // blocks

    def block(x):
        return (
            x[: blocks * size, : blocks * size]
            .reshape(blocks, size, blocks, size, 3)
            .mean(axis=(1, 3))
        )

    va = block(a.variance_of_mean) / size**2
    vb = block(b.variance_of_mean) / size**2
    diff = block(a.image) - block(b.image)
    z = np.abs(diff) / np.sqrt(va + vb + 1e-12)
    assert z.max() < sigmas, f"block means differ by {z.max():.1f} sigma"


def render(data: dict, spp: int = 48):
    return pyrt.render(scene_from_dict(data), spp=spp, seed=7)


@pytest.fixture(scope="module")
def statue_file(tmp_path_factory):
    return meshgen.displaced_sphere(2000, displacement=0.15, seed=3).write(
        tmp_path_factory.mktemp("m") / "statue.ply"
    )


# Far: 1e5 from the origin, where float32 steps are 0.008; the mesh is scaled to 100 so that its
# shape survives float32 (a unit mesh there is a different, faceted mesh), while spawned rays
# still need offsets of the size of those steps.
@pytest.mark.parametrize("scale, offset", [(1e-3, 0.0), (100.0, 1e5)])
def test_far_and_tiny_meshes_render_like_unit_scale_without_acne(statue_file, scale, offset):
    reference = render(statue_scene(statue_file, 1.0, 0.0))
    moved = render(statue_scene(statue_file, scale, offset))
    assert moved.stats.dropped_samples == 0
    assert reference.image.mean() > 0.05  # lit: acne would darken it
    assert_images_match(reference, moved)


def test_shading_normals_never_face_away_and_degenerate_triangles_are_harmless(tmp_path):
    g = meshgen.displaced_sphere(2000, displacement=0.15, seed=3)
    good = g.write(tmp_path / "good.ply")
    # Inverted normals, plus degenerate triangles (a point and a line) mixed in.
    flipped = meshgen.GeneratedMesh(
        np.concatenate([g.positions, [[0.2, 0.2, 0.2], [0.0, 0.0, 0.0]]]),
        np.concatenate(
            [g.indices[:, ::-1], [[len(g.positions)] * 3, [0, 1, len(g.positions) + 1]]]
        ),
        np.concatenate([-g.normals, [[0, 0, 1.0], [0, 0, 1.0]]]),
    )
    bad = flipped.write(tmp_path / "flipped.ply")
    a = render(statue_scene(good, 1.0, 0.0))
    b = render(statue_scene(bad, 1.0, 0.0))
    assert b.stats.dropped_samples == 0
    assert_images_match(a, b)


# ---- the assimp corpus ---------------------------------------------------------------------

CORPUS_WORKER = r"""
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from harness import scene_from_dict
import pyrt
from pyrt.errors import SceneError, SceneWarning

for line in sys.stdin:
    path, do_render = json.loads(line)
    try:
        entry = {"type": "mesh", "filename": path, "material": {"type": "diffuse", "color": 0.6}}
        scene = scene_from_dict({"camera": {}, "surfaces": [entry]})
        result = {"ok": True, "triangles": int(sum(len(m.indices) for m in scene.meshes))}
        if do_render:
            points = np.concatenate([m.positions for m in scene.meshes])
            lo, hi = points.min(axis=0), points.max(axis=0)
            centre, size = 0.5 * (lo + hi), max(float(np.max(hi - lo)), 1e-6)
            eye = centre + size * np.array([1.2, -1.6, 0.9])
            camera = {"transform": {"from": eye.tolist(), "at": centre.tolist(), "up": [0, 0, 1]},
                      "resolution": [8, 8], "vertical fov": 60}
            scene = scene_from_dict({"camera": camera, "background": 1.0, "surfaces": [entry]})
            image = pyrt.render(scene, spp=2, seed=0).image
            result["finite"] = bool(np.isfinite(image).all())
            result["mean"] = float(image.mean())
    except SceneError as exc:
        result = {"ok": False, "error": str(exc)}
    print(json.dumps(result), flush=True)
"""


def ensure_corpus() -> None:
    if CORPUS.is_dir():
        return
    apt = ["apt-get", "install", "-y", "-q", "assimp-testmodels"]
    if os.geteuid() != 0:
        assert shutil.which("sudo"), "assimp-testmodels is missing and apt-get needs root"
        apt = ["sudo", "-n", *apt]
    done = subprocess.run(apt, capture_output=True, text=True, timeout=600)
    if done.returncode != 0:  # a stale package list: update once and retry
        subprocess.run([*apt[:-3], "update", "-q"], capture_output=True, timeout=600)
        done = subprocess.run(apt, capture_output=True, text=True, timeout=600)
    assert CORPUS.is_dir(), f"could not install assimp-testmodels: {done.stderr[-500:]}"


class CorpusWorker:
    """A subprocess that loads (and renders) one file per request; hung ones are killed."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", CORPUS_WORKER, str(Path(__file__).parent)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
            cwd=ROOT,
        )

    def ask(self, path: Path, do_render: bool, timeout: float) -> dict | None:
        self.proc.stdin.write(json.dumps([str(path), do_render]) + "\n")
        self.proc.stdin.flush()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.proc.stdout], [], [], deadline - time.monotonic())
            if ready:
                line = self.proc.stdout.readline()
                return json.loads(line) if line else None  # EOF: the worker crashed
        return None

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()


def test_every_corpus_file_loads_and_renders_or_gives_a_one_line_error():
    ensure_corpus()
    files = sorted(
        p for p in CORPUS.rglob("*") if p.suffix.lower() in CORPUS_SUFFIXES and p.is_file()
    )
    assert len(files) >= 50
    worker = CorpusWorker()
    failures, loaded, rendered, errors = [], 0, 0, 0
    try:
        for index, path in enumerate(files):
            # Render every 6th file that loads (one kernel build serves them all).
            do_render = index % 6 == 0
            result = worker.ask(path, do_render, timeout=120.0 if do_render else 30.0)
            if result is None:
                failures.append(f"{path}: crashed or hung")
                worker.close()
                worker = CorpusWorker()
                continue
            if result["ok"]:
                loaded += 1
                assert result["triangles"] > 0
                if "finite" in result:
                    rendered += 1
                    if not result["finite"]:
                        failures.append(f"{path}: non-finite pixels")
            else:
                errors += 1
                message = result["error"]
                if "\n" in message or str(path.name) not in message:
                    failures.append(f"{path}: error is not one line naming the file: {message!r}")
    finally:
        worker.close()
    assert not failures, "\n".join(failures)
    assert loaded >= 40 and rendered >= 5 and errors >= 10, (loaded, rendered, errors)


def test_too_many_materials_or_emissive_triangles_for_the_packed_info_is_a_scene_error():
    material = np.array([0, layout.TRI_INDEX_MASK + 1], dtype=np.int32)
    flags = np.zeros(2, dtype=np.int32)
    with pytest.raises(SceneError, match=r"^big\.json: more than \d+ materials"):
        pyrt.flatten.triangle_info(material, flags, "big.json")
    info = pyrt.flatten.triangle_info(material[:1], flags[:1], "big.json")
    with pytest.raises(SceneError, match=r"^big\.json: more than \d+ materials or emissive"):
        pyrt.flatten.emissive_info(info, np.array([layout.TRI_INDEX_MASK + 1]), "big.json")
