"""The packet path tracer (kernels/packet.cl), used for scenes of up to
pyrt.flatten.PACKET_MAX_SHAPES analytic shapes: its vectorized intersection of 8 rays at a time
equals brute force like the BVH traversal does (tests/test_bvh.py), and its renders equal the
scalar path tracer's. Both tracers draw the same random numbers for a pixel sample, so images
agree pixel by pixel, up to the rare path whose hit differs in the last bit and then diverges."""

from __future__ import annotations

from functools import partial
from pathlib import Path

import harness
import numpy as np
import pytest
from test_bvh import MATERIALS, check_traversal, primitive_centres, random_rays, random_surfaces

import pyrt
from pyrt import flatten as flatten_module

SCENES = Path(__file__).resolve().parent.parent / "scenes"
packet_trace = partial(harness.trace, kernel="trace_rays_packet", rays_per_item=8)


def shape_harness(surfaces: list[dict]) -> harness.Harness:
    scene = {"camera": {"resolution": [4, 4]}, "materials": MATERIALS, "surfaces": surfaces}
    h = harness.harness(harness.scene_from_dict(scene))
    assert "PACKET_PATHS" in h.flat.flags
    return h


def random_shapes(rng: np.random.Generator, n: int, extent: float = 10.0) -> list[dict]:
    shapes = [s for s in random_surfaces(rng, 3 * n, extent) if s["type"] != "triangle"]
    return shapes[:n]


@pytest.mark.parametrize(("seed", "count"), [(1, 1), (2, 3), (3, 9), (4, 32)])
def test_packet_intersection_equals_brute_force(seed, count):
    rng = np.random.default_rng(seed)
    h = shape_harness(random_shapes(rng, count))
    # 2001 rays: the last item has one live lane and seven masked ones
    origins, dirs = random_rays(rng, 2001, 10.0, targets=primitive_centres(h))
    check_traversal(h, origins, dirs, trace=packet_trace)


def test_packet_axis_parallel_rays_and_closed_edges():
    """Rays along the axes (zero direction components) onto axis-aligned quads, some exactly
    through their edges, which belong to the quad."""
    surfaces = [
        {"type": "quad", "size": 2.0, "material": "grey", "transform": {"translate": [0, 0, z]}}
        for z in (-2.0, 0.0, 2.0)
    ]
    surfaces.append({"type": "sphere", "radius": 1.5, "material": "grey"})
    h = shape_harness(surfaces)
    grid = np.linspace(-3.0, 3.0, 25)  # includes the quads' edges at +-1
    gx, gy = np.meshgrid(grid, grid)
    origins = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 20.0)], axis=1)
    dirs = np.tile([0.0, 0.0, -1.0], (len(origins), 1))
    t, prim, _ = packet_trace(h, origins.astype(np.float32), dirs.astype(np.float32))
    on_quad = (np.abs(origins[:, 0]) <= 1.0) & (np.abs(origins[:, 1]) <= 1.0)
    np.testing.assert_allclose(t[on_quad], 18.0, rtol=1e-6)  # the top quad, edges included
    in_sphere = np.hypot(origins[:, 0], origins[:, 1]) < 1.5 - 1e-3
    expected = 20.0 - np.sqrt(np.maximum(1.5**2 - origins[:, 0] ** 2 - origins[:, 1] ** 2, 0))
    outside = in_sphere & ~on_quad
    np.testing.assert_allclose(t[outside], expected[outside], rtol=1e-5)
    clear_miss = ~on_quad & (np.hypot(origins[:, 0], origins[:, 1]) > 1.5 + 1e-3)
    assert np.all(prim[clear_miss] == -1) and np.all(np.isinf(t[clear_miss]))
    assert on_quad.sum() > 50 and outside.sum() > 20 and clear_miss.sum() > 200


def render_both(scene_file: str, monkeypatch, spp: int = 4, **kwargs):
    scene = pyrt.load_scene(SCENES / scene_file)
    scene.camera.width, scene.camera.height = 13, 7  # 91 pixels: a partly masked last item
    packet = pyrt.Renderer(scene, aovs=("albedo", "normal"), **kwargs)
    assert "PACKET_PATHS" in packet.flat.flags
    a = packet.render(spp=spp, seed=5)
    monkeypatch.setattr(flatten_module, "PACKET_MAX_SHAPES", 0)
    scalar = pyrt.Renderer(scene, aovs=("albedo", "normal"), **kwargs)
    assert "PACKET_PATHS" not in scalar.flat.flags
    b = scalar.render(spp=spp, seed=5)
    return a, b


@pytest.mark.parametrize(
    "scene_file",
    [
        "cornell_box.json",  # quads, spheres, glass, phong, an area light
        "lights_point_radius.json",
        "lights_spot.json",
        "lights_sun_angle.json",
        "metals_spheres.json",  # rough conductors
        "gold_roughness_series.json",
    ],
)
def test_packet_render_equals_the_scalar_tracer(scene_file, monkeypatch):
    a, b = render_both(scene_file, monkeypatch)
    scale = np.maximum(np.abs(a.image), np.abs(b.image)) + 1e-6
    differs = np.any(np.abs(a.image - b.image) > 1e-4 * scale, axis=2)
    # a lane mix-up, a wrong shadow test or a lost contribution changes most pixels
    assert differs.mean() <= 0.05, f"{differs.mean():.1%} of the pixels differ"
    assert abs(a.image.mean() - b.image.mean()) <= 0.01 * b.image.mean() + 1e-6
    for name in ("albedo", "normal"):
        np.testing.assert_allclose(a.aovs[name], b.aovs[name], atol=1e-5)
    np.testing.assert_array_equal(a.sample_count, b.sample_count)


LENS = {"aperture diameter": 0.1, "focus distance": 4.0}


@pytest.mark.parametrize("family", ["packets", "bundles"])
@pytest.mark.parametrize(
    "lens", [{}, LENS, {**LENS, "aperture blades": 6}], ids=["pinhole", "lens", "blades"]
)
def test_lane_camera_rays_and_draws_equal_the_scalar_ones(family: str, lens: dict) -> None:
    """The camera rays and vertex draws that packets and bundles compute in vector code
    (kernels/camera.cl lane_camera_rays, kernels/rng.cl lane_uniforms and vertex_draws), lane
    by lane against camera_ray and rng_next4, bit for bit: so a packet's paths are the scalar
    tracer's. 37x23 pixels (a partial last row), each lane its own pixel and sample."""
    camera = {"resolution": [37, 23], "transform": {"from": [0.3, 1, 5], "at": [0, 0, 0]}}
    camera.update(lens)
    data = {"camera": camera, "materials": MATERIALS}
    data["surfaces"] = [{"type": "sphere", "radius": 1, "material": MATERIALS[0]["name"]}]
    scene = harness.scene_from_dict(data)
    flat = flatten_module.flatten(scene)
    if family == "bundles":  # what a scene of triangles gets, on a scene of one sphere
        flat.flags = (set(flat.flags) - {"PACKET_PATHS"}) | {"RAY_BUNDLES"}
        flat.defines = {k: v for k, v in flat.defines.items() if k != "PACKET_LANES"}
    h = harness.harness(flat)
    lanes = flat.defines.get("PACKET_LANES", h.bundle_rays)
    items = -(-37 * 23 // lanes)
    vector_out, vector_buf = h.output(items * lanes * 14)
    scalar_out, scalar_buf = h.output(items * lanes * 14)
    for sample, dimension in ((0, 1), (5, 3), (1000, 9)):
        h.run(
            "lane_camera_draws",
            items,
            h.buffer(flat.camera),
            np.uint32(sample),
            np.uint32(11),
            np.uint32(dimension),
            vector_buf,
            scalar_buf,
        )
        vector, scalar = h.read(vector_out, vector_buf), h.read(scalar_out, scalar_buf)
        assert np.isfinite(scalar).all() and np.unique(scalar[6::14]).size > 100
        assert np.array_equal(vector.view(np.uint32), scalar.view(np.uint32))
