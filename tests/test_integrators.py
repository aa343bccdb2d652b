"""Integrator-level correctness on PoCL, with bounds from the renderer's own variance estimates:

- the path tracers (mats, nee, mis with the power heuristic of exponent 2, 1 (balance) and 3,
  and darts' one-sample mixture) converge to the same
  image (diffuse, phong, blinn-phong and glass lit by quad, sphere, disk and triangle
  emitters): region means agree within a Sidak-corrected normal bound (about 5 sigma);
- white furnace: albedo-1 surfaces (diffuse, and phong/blinn-phong where their lobes stay
  above the surface, glass) under a uniform background of radiance 1 give exactly 1, with
  Russian roulette on (unbiased, noisy) and off;
- analytic direct lighting: a diffuse plane under a one-sided emitting disk, one bounce, equals
  albedo / pi times the disk's closed-form irradiance.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from harness import scene_from_dict
from scipy.stats import norm

import pyrt

ALPHA = 1e-3  # chance that a whole test fails although the estimator is right


def sidak_z(tests: int, alpha: float = ALPHA) -> float:
    """Two-sided normal quantile such that ``tests`` independent tests all pass with 1 - alpha."""
    per_test = -math.expm1(math.log1p(-alpha) / tests)
    return float(norm.isf(per_test / 2.0))


def block_stats(result: pyrt.RenderResult, block: int) -> tuple[np.ndarray, np.ndarray]:
    """Means of block x block pixel regions and the variance of each mean (per channel)."""
    h, w, _ = result.image.shape
    shape = (h // block, block, w // block, block, 3)
    mean = result.image.astype(np.float64).reshape(shape).mean(axis=(1, 3))
    var = result.variance_of_mean.astype(np.float64).reshape(shape).sum(axis=(1, 3)) / block**4
    return mean, var


def render(scene_dict: dict, spp: int, seed: int) -> pyrt.RenderResult:
    result = pyrt.render(scene_from_dict(scene_dict), spp=spp, seed=seed)
    assert result.stats.dropped_samples == 0
    assert np.all(result.sample_count == spp)
    return result


# --- (a) the three integrators agree ---------------------------------------------------------

MIXED = {
    "camera": {
        "transform": {"from": [0, 1.0, 3.2], "at": [0, 0.7, 0], "up": [0, 1, 0]},
        "vertical fov": 45,
        "resolution": [32, 32],
    },
    "background": 0.05,
    "integrator": {"type": "path tracer mis", "max bounces": 5, "russian roulette": True},
    "materials": [
        {"name": "floor", "type": "diffuse", "color": 0.6},
        {"name": "wall", "type": "diffuse", "color": [0.7, 0.5, 0.3]},
        {"name": "phong", "type": "phong", "color": 0.8, "exponent": 20},
        {"name": "blinn", "type": "blinn-phong", "color": [0.3, 0.8, 0.5], "exponent": 30},
        {"name": "glass", "type": "dielectric", "ior": 1.5},
        {"name": "panel", "type": "emission", "color": 4},
        {"name": "bulb", "type": "emission", "color": [8, 6, 3]},
        {"name": "ring", "type": "emission", "color": [2, 3, 5]},
    ],
    "surfaces": [
        {"type": "quad", "size": 4, "material": "floor", "transform": {"rotate": [-90, 1, 0, 0]}},
        {"type": "quad", "size": 4, "material": "wall", "transform": {"translate": [0, 1, -1]}},
        {"type": "sphere", "radius": 0.35, "material": "phong",
         "transform": {"translate": [-0.7, 0.35, 0]}},
        {"type": "sphere", "radius": 0.35, "material": "blinn",
         "transform": {"translate": [0.7, 0.35, 0]}},
        {"type": "sphere", "radius": 0.3, "material": "glass",
         "transform": {"translate": [0, 0.3, 0.5]}},
        {"type": "quad", "size": 1, "material": "panel",
         "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 2, 0]}]},
        {"type": "sphere", "radius": 0.15, "material": "bulb",
         "transform": {"translate": [0.8, 1.3, 0.3]}},
        {"type": "disk", "radius": 0.25, "material": "ring",
         "transform": [{"rotate": [60, 0, 1, 0]}, {"translate": [-1.2, 1.0, 0.2]}]},
        {"type": "triangle", "positions": [[1.0, 0.2, -0.8], [1.6, 0.2, -0.6], [1.3, 1.0, -0.7]],
         "material": "ring"},
    ],
}  # fmt: skip

VARIANTS = {
    "mats": {"type": "path tracer mats"},
    "nee": {"type": "path tracer nee"},
    "mis": {"type": "path tracer mis"},
    "mis balance": {"type": "path tracer mis", "mis heuristic": "balance"},
    # darts' keys: power 1 is the balance heuristic; recursive changes nothing
    "darts power 1": {"type": "path tracer mis", "power": 1, "recursive": False},
    "power 3": {"type": "path tracer mis", "power": 3},
    "mixture": {"type": "path tracer mixture"},
}


def variant(scene: dict, integrator: dict) -> dict:
    out = copy.deepcopy(scene)
    out["integrator"] = {**out["integrator"], **integrator}
    return out


def test_integrators_agree():
    spp, block = 256, 4
    results = {
        name: block_stats(render(variant(MIXED, integ), spp, seed=11 + i), block)
        for i, (name, integ) in enumerate(VARIANTS.items())
    }
    pairs = [("mats", "mis"), ("nee", "mis"), ("mats", "nee"), ("mis balance", "mis")]
    pairs += [("darts power 1", "mis"), ("power 3", "mis"), ("mixture", "mis")]
    reference_mean, reference_var = results["mis"]
    z = sidak_z(len(pairs) * reference_mean.size)
    for a, b in pairs:
        (mean_a, var_a), (mean_b, var_b) = results[a], results[b]
        sigma = np.sqrt(var_a + var_b)
        excess = np.abs(mean_a - mean_b) / np.maximum(sigma, 1e-12)
        worst = np.unravel_index(np.argmax(excess), excess.shape)
        assert excess.max() <= z, (
            f"{a} vs {b}: block {worst[:2]} channel {worst[2]}: {mean_a[worst]:.5f} vs "
            f"{mean_b[worst]:.5f}, {excess.max():.2f} sigma > {z:.2f}"
        )
    # The test has power: regions are lit and their means are known to a few percent.
    relative = np.sqrt(reference_var) / np.maximum(reference_mean, 1e-9)
    assert reference_mean.min() > 0.01
    assert np.median(relative) < 0.03


# --- (b) white furnace -------------------------------------------------------------------------


def furnace(materials: list[dict], surfaces: list[dict], integrator: dict) -> dict:
    return {
        "camera": {
            "transform": {"from": [0, 1.2, 3.5], "at": [0, 0.4, 0], "up": [0, 1, 0]},
            "vertical fov": 40,
            "resolution": [24, 24],
        },
        "background": 1,
        "integrator": {"max bounces": 200, **integrator},
        "materials": materials,
        "surfaces": surfaces,
    }


# A concave cluster: light bounces between the spheres and the (two-sided) floor before it
# escapes, so multiple scattering and Russian roulette are exercised.
CLUSTER_MATERIALS = [
    {"name": "white", "type": "diffuse", "color": 1},
    {"name": "glass", "type": "dielectric", "ior": 1.5},
]
# (No tangent contacts: paths wedged into a cusp can need more than max bounces to escape.)
CLUSTER = [
    {"type": "quad", "size": 1.6, "material": "white", "transform": {"rotate": [-90, 1, 0, 0]}},
    {"type": "sphere", "radius": 0.4, "material": "white",
     "transform": {"translate": [-0.42, 0.42, 0]}},
    {"type": "sphere", "radius": 0.4, "material": "white",
     "transform": {"translate": [0.42, 0.42, 0]}},
    {"type": "sphere", "radius": 0.3, "material": "glass",
     "transform": {"translate": [0, 0.3, 0.6]}},
    {"type": "sphere", "radius": 0.3, "material": "white",
     "transform": {"translate": [0, 1.05, 0]}},
]  # fmt: skip


@pytest.mark.parametrize("rr", [True, False], ids=["rr", "no rr"])
def test_white_furnace_cluster(rr: bool):
    """(The furnace has no lights, so the integrator type only changes dead code; one kernel
    build per case is the cost that matters here.)"""
    scene = furnace(CLUSTER_MATERIALS, CLUSTER, {"type": "path tracer mis", "russian roulette": rr})
    result = render(scene, spp=64, seed=5)
    mean, var = block_stats(result, 1)  # every pixel
    z = sidak_z(mean.size)
    # float32 accumulation: a few ulps of slack on top of the statistical bound
    bound = z * np.sqrt(var) + 1e-5
    excess = np.abs(mean - 1.0) - bound
    worst = np.unravel_index(np.argmax(excess), excess.shape)
    assert excess.max() <= 0, f"pixel {worst[:2]}: {mean[worst]:.6f}, bound {bound[worst]:.2e}"
    if not rr:
        # every path leaves the cluster with throughput exactly 1: no noise at all
        assert result.variance.max() < 1e-8
    else:
        assert result.variance.max() > 1e-4  # roulette adds noise, but no bias


def head_on_scene(surfaces: list[dict]) -> dict:
    """Camera rays within 4.3 degrees of the normal of the plane z = 0."""
    return {
        "camera": {
            "transform": {"from": [0, 0, 10], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 6,
            "resolution": [16, 16],
        },
        "background": 1,
        "integrator": {"type": "path tracer mis", "max bounces": 64, "russian roulette": False},
        "surfaces": surfaces,
    }


def test_white_furnace_opaque_tiles_head_on():
    """Diffuse albedo 1, phong and blinn-phong of color 1 (tiles of the view), seen head-on:
    with exponent 100 the phong lobe around the mirror direction and the blinn-phong
    half-vector lobe put less than cos(43 deg)^101 < 1e-13 of their samples below the
    horizon, so all three reflect everything into the uniform background."""
    materials = [
        {"type": "diffuse", "color": 1},
        {"type": "phong", "color": 1, "exponent": 100},
        {"type": "blinn-phong", "color": 1, "exponent": 100},
    ]
    centres = [[-0.3, 0.3, 0], [0.3, 0.3, 0], [0, -0.3, 0]]
    sizes = [0.6, 0.6, [1.4, 0.6]]
    surfaces = [
        {"type": "quad", "size": size, "material": m, "transform": {"translate": c}}
        for m, c, size in zip(materials, centres, sizes, strict=True)
    ]
    result = render(head_on_scene(surfaces), spp=32, seed=2)
    assert np.all(np.abs(result.image - 1.0) < 2e-5), result.image.min()


def test_white_furnace_glass_slab_head_on():
    """A smooth glass slab wider than the view: reflection and refraction with tints 1, and the
    (1/eta)^2 radiance scale on the way in undone by eta^2 on the way out: exactly 1."""
    glass = {"type": "dielectric", "ior": 1.5}
    surfaces = [
        {"type": "quad", "size": 4, "material": glass},
        # the second interface faces down (-z), so light that entered leaves through it
        {"type": "quad", "size": 4, "material": glass,
         "transform": [{"rotate": [180, 1, 0, 0]}, {"translate": [0, 0, -0.3]}]},
    ]  # fmt: skip
    result = render(head_on_scene(surfaces), spp=32, seed=2)
    assert np.all(np.abs(result.image - 1.0) < 2e-5), result.image.min()


# --- (c) analytic direct lighting ------------------------------------------------------------

DISK_RADIUS, DISK_HEIGHT, RADIANCE, ALBEDO = 0.6, 1.0, 2.5, 0.6
CAMERA_FROM, CAMERA_AT, FOV, RES = np.array([0.0, 0.9, 2.0]), np.array([0.0, 0.0, 0.0]), 30.0, 32


def disk_irradiance(lateral: np.ndarray) -> np.ndarray:
    """Irradiance on a plane parallel to a uniformly emitting disk (radiance L, radius R, at
    height z), at lateral distance d from the disk's axis:
    E = (pi L / 2) (1 - (z^2 + d^2 - R^2) / sqrt((z^2 + d^2 + R^2)^2 - 4 R^2 d^2))."""
    z2, r2, d2 = DISK_HEIGHT**2, DISK_RADIUS**2, lateral**2
    root = np.sqrt((z2 + d2 + r2) ** 2 - 4.0 * r2 * d2)
    return 0.5 * math.pi * RADIANCE * (1.0 - (z2 + d2 - r2) / root)


def expected_plane_image(sub: int = 8) -> np.ndarray:
    """Each pixel's mean of albedo / pi * E over its footprint (sub x sub pinhole rays, the
    camera model of kernels/camera.cl), ray-cast onto the plane y = 0."""
    forward = (CAMERA_AT - CAMERA_FROM) / np.linalg.norm(CAMERA_AT - CAMERA_FROM)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_half = math.tan(math.radians(FOV) / 2.0)
    offsets = (np.arange(sub) + 0.5) / sub
    px = (np.arange(RES)[:, None] + offsets[None, :]).ravel()  # RES * sub positions
    sx = (2.0 * px / RES - 1.0) * tan_half
    sy = (1.0 - 2.0 * px / RES) * tan_half
    dirs = (
        sx[None, :, None] * right + sy[:, None, None] * up + forward[None, None, :]
    )  # (rows, cols, 3)
    t = -CAMERA_FROM[1] / dirs[..., 1]
    assert np.all(t > 0), "every camera ray must reach the plane"
    hit = CAMERA_FROM + t[..., None] * dirs
    lateral = np.hypot(hit[..., 0], hit[..., 2])
    radiance = ALBEDO / math.pi * disk_irradiance(lateral)
    return radiance.reshape(RES, sub, RES, sub).mean(axis=(1, 3))


def disk_scene(kind: str) -> dict:
    return {
        "background": 0,
        "camera": {
            "transform": {"from": CAMERA_FROM.tolist(), "at": CAMERA_AT.tolist(), "up": [0, 1, 0]},
            "vertical fov": FOV,
            "resolution": [RES, RES],
        },
        "integrator": {"type": f"path tracer {kind}", "max bounces": 1},
        "materials": [
            {"name": "plane", "type": "diffuse", "color": ALBEDO},
            {"name": "lamp", "type": "emission", "color": RADIANCE},
        ],
        "surfaces": [
            # big enough to fill the view; its extent does not matter with one bounce
            {"type": "quad", "size": 16, "material": "plane",
             "transform": {"rotate": [-90, 1, 0, 0]}},
            # emitting downwards (+z turned to -y); the camera (y = 0.9) looks down, never at it
            {"type": "disk", "radius": DISK_RADIUS, "material": "lamp",
             "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, DISK_HEIGHT, 0]}]},
        ],
    }  # fmt: skip


def test_disk_irradiance_formula():
    """The closed form itself, against a direct quadrature of L cos(theta) over the disk."""
    r = np.sqrt((np.arange(400) + 0.5) / 400) * DISK_RADIUS  # equal-area rings
    phi = (np.arange(400) + 0.5) / 400 * 2 * math.pi
    x = (r[:, None] * np.cos(phi)[None, :]).ravel()
    y = (r[:, None] * np.sin(phi)[None, :]).ravel()
    area_per_point = math.pi * DISK_RADIUS**2 / x.size
    for d in (0.0, 0.3, 0.6, 1.5):
        dist2 = (x - d) ** 2 + y**2 + DISK_HEIGHT**2
        # cos at the receiver and at the disk are both height / dist
        e = np.sum(RADIANCE * DISK_HEIGHT**2 / dist2**2) * area_per_point
        assert disk_irradiance(np.array(d)) == pytest.approx(e, rel=1e-4)


@pytest.mark.parametrize("kind", ["mats", "nee", "mis"])
def test_analytic_disk_light(kind: str):
    spp = {"mats": 512, "nee": 64, "mis": 64}[kind]
    result = render(disk_scene(kind), spp=spp, seed=3)
    expected = expected_plane_image()
    h = RES
    mean = result.image[..., 0].astype(np.float64)
    var = result.variance_of_mean[..., 0].astype(np.float64)
    assert np.allclose(result.image[..., 0], result.image[..., 1])  # grey
    block = 4
    shape = (h // block, block, h // block, block)
    mean_b = mean.reshape(shape).mean(axis=(1, 3))
    sigma_b = np.sqrt(var.reshape(shape).sum(axis=(1, 3))) / block**2
    expected_b = expected.reshape(shape).mean(axis=(1, 3))
    z = sidak_z(mean_b.size)
    excess = np.abs(mean_b - expected_b) / sigma_b
    worst = np.unravel_index(np.argmax(excess), excess.shape)
    assert excess.max() <= z, (
        f"block {worst}: {mean_b[worst]:.5f} vs analytic {expected_b[worst]:.5f} "
        f"({excess.max():.2f} sigma > {z:.2f})"
    )
    assert np.median(sigma_b / expected_b) < 0.05  # a bound tight enough to mean something
