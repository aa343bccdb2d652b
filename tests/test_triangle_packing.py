"""The per-triangle packing of pyrt/flatten.py by OpenCL kernels (pyrt/triangle_packing.py,
kernels/triangle_packing.cl): bit for bit the arrays of flatten's numpy functions, which are
checked here against plain definitions (the boxes of the corners, the vertices numbered by a
stable argsort of their first uses); and a flattened big mesh the same either way."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from harness import scene_from_dict

from pyrt import bvh, layout, meshgen
from pyrt import flatten as flatten_module
from pyrt.geometry import Mesh
from pyrt.triangle_packing import packer


def random_mesh(rng: np.random.Generator, triangles: int, vertices: int):
    """Float32 positions with many exact zeros of both signs (numpy's minimum and maximum
    return the second of two equal values, which the kernels must match), vertex indices in
    random order (some vertices unused), info words with and without TRI_HAS_NORMALS, packed
    normals."""
    positions = rng.normal(size=(vertices, 3)).astype(np.float32)
    zero = rng.random(positions.shape) < 0.3
    positions[zero] = np.where(rng.random(int(zero.sum())) < 0.5, -0.0, 0.0)
    corners = rng.integers(0, max(1, vertices - 3), size=(triangles, 3)).astype(np.int32)
    info = rng.integers(0, 50, size=triangles).astype(np.int32)
    info |= np.where(rng.random(triangles) < 0.7, layout.TRI_HAS_NORMALS, 0).astype(np.int32)
    normals = flatten_module.octahedral_encode(rng.normal(size=(vertices, 3)))
    return positions, corners, info, normals


def same_bits(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    return a == b


SIZES = [1, 7, 8, 9, 300, 5000]


@pytest.mark.parametrize("triangles", SIZES)
def test_triangle_bounds_equal_numpy_and_the_corners_boxes(triangles):
    positions, corners, _, _ = random_mesh(np.random.default_rng(triangles), triangles, 700)
    lo, hi = flatten_module.triangle_bounds(positions, corners)
    box = positions[corners]  # (T, 3 corners, 3)
    assert np.array_equal(lo, box.min(axis=1)) and np.array_equal(hi, box.max(axis=1))
    device = packer().triangle_bounds(positions, corners)
    assert same_bits(device[0], lo) and same_bits(device[1], hi)
    # the signed zeros are where numpy puts them: the kernels' ties as numpy's
    assert np.array_equal(np.signbit(device[0]), np.signbit(lo))
    # written in place into the rows after other primitives' (as flatten does), both ways
    for bounds in (flatten_module.triangle_bounds, packer().triangle_bounds):
        rows_lo, rows_hi = (
            np.full((triangles + 2, 3), 7.0, np.float32),
            np.zeros((triangles + 2, 3), np.float32),
        )
        bounds(positions, corners, rows_lo[2:], rows_hi[2:])
        assert same_bits(rows_lo[2:], lo) and same_bits(rows_hi[2:], hi)
        assert (rows_lo[:2] == 7.0).all() and (rows_hi[:2] == 0.0).all()


@pytest.mark.parametrize("triangles", SIZES)
def test_leaf_vertex_order_equals_numpy_and_a_stable_argsort_of_first_uses(triangles):
    rng = np.random.default_rng(100 + triangles)
    vertex_count = 2 * triangles + 5  # some never used
    _, corners, _, _ = random_mesh(rng, triangles, vertex_count)
    order = rng.permutation(triangles).astype(np.int32)
    result = flatten_module.leaf_vertex_order(corners, order, vertex_count)
    leaf, vertex_order, new_vertices, used_count = result
    assert same_bits(leaf, corners[order])
    used = leaf.ravel()
    first_use = np.full(vertex_count, len(used))
    np.minimum.at(first_use, used, np.arange(len(used)))
    expected = np.argsort(first_use, kind="stable")
    assert np.array_equal(vertex_order, expected)
    assert used_count == len(np.unique(used)) < vertex_count
    assert np.array_equal(vertex_order[new_vertices], leaf)  # the same corners, renumbered
    assert new_vertices.dtype == np.int32
    device = packer().leaf_vertex_order(corners, order, vertex_count)
    assert all(same_bits(d, r) for d, r in zip(device, result, strict=True))


@pytest.mark.parametrize("with_normals", [True, False])
@pytest.mark.parametrize("triangles", SIZES)
def test_packed_triangles_equal_numpy(triangles, with_normals):
    rng = np.random.default_rng(200 + triangles)
    positions, corners, info, normals = random_mesh(rng, triangles, 700)
    normals = normals if with_normals else None
    records, blocks = flatten_module.packed_triangles(positions, corners, info, normals)
    # what the render reads: corner coordinates and records in blocks, zero padding
    block, rows = flatten_module.CORNER_BLOCK, flatten_module.BLOCK_ROWS
    columns = blocks.reshape(-1, rows, block).transpose(0, 2, 1).reshape(-1, rows)
    assert np.array_equal(columns[:triangles, :9].reshape(-1, 3, 3), positions[corners])
    words = columns[:triangles, 9:].view(np.uint32)
    assert np.array_equal(words, records.view(np.uint32).reshape(-1, 4))
    assert not columns[triangles:].any()
    has = (info & layout.TRI_HAS_NORMALS) != 0
    expected = normals[corners] * has[:, None] if with_normals else np.zeros((triangles, 3))
    assert np.array_equal(records["normal"], expected) and np.array_equal(records["info"], info)
    device = packer().packed_triangles(positions, corners, info, normals)
    assert same_bits(device[0], records) and same_bits(device[1], blocks)


def test_flattened_big_mesh_is_the_same_with_the_packing_kernels_or_numpy(monkeypatch):
    """From PACK_ON_DEVICE_FROM triangles flatten packs on the device: every FlatScene array the
    same bit for bit as with numpy, for two meshes, one of them emissive and without normals,
    a shuffled soup with an unused vertex, and a sphere."""
    rng = np.random.default_rng(3)
    soup = meshgen.triangle_soup(flatten_module.PACK_ON_DEVICE_FROM // 2, seed=4)
    indices = soup.indices[rng.permutation(len(soup.indices))]
    positions = np.vstack([soup.positions, [[9.0, 9.0, 9.0]]])
    sphere = meshgen.displaced_sphere(flatten_module.PACK_ON_DEVICE_FROM // 2 + 1000, seed=5)
    scene = scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": [
                {"type": "diffuse", "name": "a", "color": 0.5},
                {"type": "emission", "name": "lamp", "color": 2.0},
            ],
            "surfaces": [{"type": "sphere", "radius": 0.3, "material": "a"}],
        }
    )
    uvs = rng.uniform(size=(len(sphere.positions), 2))
    scene.meshes.append(Mesh(positions, indices, 1, None, None))
    scene.meshes.append(Mesh(sphere.positions * 0.3 + 2.0, sphere.indices, 0, sphere.normals, uvs))
    assert len(indices) + len(sphere.indices) >= flatten_module.PACK_ON_DEVICE_FROM
    calls = []
    real = flatten_module._device_packer

    def counted(triangles):
        calls.append(triangles)
        return real(triangles)

    monkeypatch.setattr(flatten_module, "_device_packer", counted)
    on_device = flatten_module.flatten(scene)
    assert calls and real(calls[0]) is not None  # the kernels' path was taken
    monkeypatch.setattr(flatten_module, "_device_packer", lambda triangles: None)
    in_numpy = flatten_module.flatten(scene)
    assert in_numpy.light_count > 1000  # the emissive soup's triangles are lights
    for f in dataclasses.fields(on_device):
        a, b = getattr(on_device, f.name), getattr(in_numpy, f.name)
        if isinstance(a, bvh.BVH):
            for g in dataclasses.fields(a):
                assert same_bits(getattr(a, g.name), getattr(b, g.name)), f"bvh.{g.name}"
        else:
            assert same_bits(a, b), f.name
