"""darts' materials and integrators beyond the path tracers, on PoCL, against closed forms:

- ``mix`` with factor 0 and 1 renders bit for bit as its ``a`` and ``b``; a mix and an add of
  two diffuse materials equal the diffuse material of the mixed and summed albedos (block means
  within a Sidak-corrected normal bound); a Fresnel-weighted mix of a mirror and a black
  surface under a uniform sky gives the Fresnel reflectance of the view angle;
- ``two sided`` renders bit for bit as the material it wraps; a ``transparent`` wall is
  invisible, and a mix of transparent and black passes (1 - factor) of a sun's light exactly;
- the diffuse ``roughness`` (Oren-Nayar): the kernel's f cos against the model's formula, its
  sampling weight against f cos / pdf, and its albedo below 1; roughness 0 is Lambert exactly;
- ``ao`` against 1 - (r/d)^2 cos(theta) beside a sphere and 1 on a lone convex sphere;
  ``normals`` against the sphere's and the plane's normals.
The path tracers (``path tracer mixture``, ``power``) are compared with ``path tracer mis`` in
tests/test_integrators.py.
"""

from __future__ import annotations

import copy
import math

import harness
import numpy as np
import pytest
from harness import scene_from_dict
from test_conductor import evaluate, random_hemisphere, sample, uniforms
from test_integrators import block_stats, sidak_z

import pyrt

WORLD = {
    "camera": {
        "transform": {"from": [0, 1.2, 3.5], "at": [0, 0.5, 0], "up": [0, 1, 0]},
        "vertical fov": 40,
        "resolution": [24, 18],
    },
    "background": 0.1,
    "integrator": {"type": "path tracer mis", "max bounces": 4},
    "materials": [
        {"name": "red", "type": "diffuse", "color": [0.7, 0.2, 0.1]},
        {"name": "blue", "type": "diffuse", "color": [0.1, 0.3, 0.8]},
        {"name": "gold", "type": "rough conductor", "material": "Au", "roughness": 0.3},
    ],
    "surfaces": [
        {"type": "quad", "size": 8, "transform": {"rotate": [-90, 1, 0, 0]}, "material": "M"},
        {"type": "sphere", "radius": 0.5, "transform": {"translate": [0, 0.5, 0]},
         "material": "M"},
        {"type": "quad", "size": 1.5,
         "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 2.5, 0]}],
         "material": {"type": "emission", "color": 6}},
    ],
}  # fmt: skip


def world_with(material: dict) -> pyrt.Scene:
    scene = copy.deepcopy(WORLD)
    scene["materials"].append({**material, "name": "M"})
    return scene_from_dict(scene)


def render(scene: pyrt.Scene, spp: int, seed: int = 5) -> pyrt.RenderResult:
    result = pyrt.render(scene, spp=spp, seed=seed)
    assert result.stats.dropped_samples == 0
    return result


def assert_agree(a: pyrt.RenderResult, b: pyrt.RenderResult, block: int = 3) -> None:
    (mean_a, var_a), (mean_b, var_b) = block_stats(a, block), block_stats(b, block)
    excess = np.abs(mean_a - mean_b) / np.maximum(np.sqrt(var_a + var_b), 1e-12)
    z = sidak_z(mean_a.size)
    assert excess.max() <= z, f"{excess.max():.2f} sigma > {z:.2f}"
    assert mean_a.min() > 0.005  # every block is lit: the comparison has power


# --- mix, add, two sided ------------------------------------------------------------------------


@pytest.mark.parametrize("factor, same_as", [(0, "red"), (1, "gold")])
def test_mix_with_factor_0_or_1_is_its_material_bit_for_bit(factor, same_as):
    mixed = render(world_with({"type": "mix", "factor": factor, "a": "red", "b": "gold"}), 8)
    alone = next(m for m in WORLD["materials"] if m["name"] == same_as)
    single = render(world_with({k: v for k, v in alone.items() if k != "name"}), 8)
    assert np.array_equal(mixed.image, single.image)


def test_mix_and_add_of_diffuse_equal_the_mixed_and_summed_albedo():
    red, blue = np.array([0.7, 0.2, 0.1]), np.array([0.1, 0.3, 0.8])
    spp = 192
    mix = render(world_with({"type": "mix", "factor": 0.3, "a": "red", "b": "blue"}), spp, 1)
    mixed_color = render(world_with({"type": "diffuse", "color": list(0.7 * red + 0.3 * blue)}),
                         spp, 2)  # fmt: skip
    assert_agree(mix, mixed_color)
    add = render(world_with({"type": "add", "a": "red", "b": "blue"}), spp, 3)
    summed = render(world_with({"type": "diffuse", "color": list(red + blue)}), spp, 4)
    assert_agree(add, summed)


def test_nested_inline_mix_equals_its_flattened_weights():
    # mix(red, mix(blue, red, 0.5), 0.5) = 0.75 red + 0.25 blue
    nested = {
        "type": "mix",
        "factor": 0.5,
        "a": "red",
        "b": {"type": "mix", "factor": 0.5, "a": "blue", "b": {"type": "diffuse",
                                                                 "color": [0.7, 0.2, 0.1]}},
    }  # fmt: skip
    red, blue = np.array([0.7, 0.2, 0.1]), np.array([0.1, 0.3, 0.8])
    a = render(world_with(nested), 192, 6)
    b = render(world_with({"type": "diffuse", "color": list(0.75 * red + 0.25 * blue)}), 192, 7)
    assert_agree(a, b)


def test_two_sided_is_the_material_it_wraps_bit_for_bit():
    wrapped = {"type": "two sided", "both sides": {"type": "diffuse", "color": 0.6}}
    by_name = {"type": "two sided", "both sides": "red"}
    a = render(world_with(wrapped), 8)
    b = render(world_with({"type": "diffuse", "color": 0.6}), 8)
    assert np.array_equal(a.image, b.image)
    c = render(world_with(by_name), 8)
    d = render(world_with({"type": "diffuse", "color": [0.7, 0.2, 0.1]}), 8)
    assert np.array_equal(c.image, d.image)


def glowing_world(material: dict) -> dict:
    scene = copy.deepcopy(WORLD)
    scene["materials"].append({"type": "diffuse", "color": 0.5, "name": "M"})
    scene["surfaces"][2]["material"] = material
    return scene


def test_emission_in_a_mix_emits_its_weight_and_lights_the_scene():
    # mix(emission 6, black diffuse, 0.4): the lamp emits 0.6 x 6 and reflects nothing; add
    # of emission and black: 6. Each equals an emission of that radiance, seen and as a light.
    black = {"type": "diffuse", "color": 0}
    lamp = {"type": "emission", "color": 6}
    mixed = glowing_world({"type": "mix", "factor": 0.4, "a": lamp, "b": black})
    plain = glowing_world({"type": "emission", "color": 3.6})
    assert_agree(render(scene_from_dict(mixed), 128, 10), render(scene_from_dict(plain), 128, 11))
    added = glowing_world({"type": "add", "a": black, "b": lamp})
    alone = glowing_world(lamp)
    assert_agree(render(scene_from_dict(added), 128, 12), render(scene_from_dict(alone), 128, 13))


def test_blender_rotation_turns_the_anisotropy_tangent():
    # a quarter turn of the tangent swaps the roles of alpha u and alpha v
    turned = {"type": "rough conductor", "alpha u": 0.05, "alpha v": 0.4, "rotation": 0.25}
    swapped = {"type": "rough conductor", "alpha u": 0.4, "alpha v": 0.05}
    assert_agree(render(world_with(turned), 192, 14), render(world_with(swapped), 192, 15))
    # and the exporter's rotation 0 changes nothing
    unturned = {"type": "rough conductor", "roughness": 0.3, "anisotropy": 0.5, "rotation": 0}
    plain = {"type": "rough conductor", "roughness": 0.3, "anisotropy": 0.5}
    assert np.array_equal(render(world_with(unturned), 4).image, render(world_with(plain), 4).image)


def aimed_camera(target, offset, resolution=4) -> dict:
    """A camera of a tiny field of view at target + offset looking at target: every sample's
    ray meets the scene within 1e-4 of target, so the image mean is the value there."""
    eye = np.asarray(target, float) + np.asarray(offset, float)
    up = [0, 0, 1] if abs(offset[0]) + abs(offset[2]) < 1e-9 else [0, 1, 0]
    return {
        "transform": {"from": eye.tolist(), "at": list(target), "up": up},
        "vertical fov": 0.001,
        "resolution": [resolution, resolution],
    }


def fresnel_dielectric(cos_i: float, ior: float) -> float:
    sin_t = math.sqrt(max(0.0, 1 - cos_i**2)) / ior
    cos_t = math.sqrt(1 - sin_t**2)
    rs = (cos_i - ior * cos_t) / (cos_i + ior * cos_t)
    rp = (ior * cos_i - cos_t) / (ior * cos_i + cos_t)
    return 0.5 * (rs**2 + rp**2)


@pytest.mark.parametrize("theta", [0.0, 45.0, 70.0, 85.0])
def test_fresnel_mix_of_mirror_and_black_is_the_fresnel_reflectance(theta):
    t = math.radians(theta)
    ior, spp = 1.5, 2048
    scene = {
        "camera": aimed_camera([0, 0, 0], [3 * math.sin(t), 3 * math.cos(t), 0]),
        "background": 1,
        "integrator": {"type": "path tracer mis", "max bounces": 2},
        "surfaces": [
            {"type": "quad", "size": 100, "transform": {"rotate": [-90, 1, 0, 0]},
             "material": {"type": "mix", "factor": {"type": "fresnel", "ior": ior},
                          "a": {"type": "diffuse", "color": 0}, "b": {"type": "conductor"}}},
        ],
    }  # fmt: skip
    result = render(scene_from_dict(scene), spp)
    expected = fresnel_dielectric(math.cos(t), ior)
    n = result.image[..., 0].size * spp
    sigma = math.sqrt(expected * (1 - expected) / n)  # each sample is 1 (mirror) or 0 (black)
    measured = float(result.image[..., 0].mean())
    assert abs(measured - expected) <= 5 * sigma + 1e-6, (measured, expected, sigma)


# --- transparent ---------------------------------------------------------------------------------


def test_a_transparent_wall_is_invisible():
    scene = copy.deepcopy(WORLD)
    scene["materials"].append({"type": "diffuse", "color": 0.5, "name": "M"})
    scene["integrator"] = {"type": "volpath", "max bounces": 4}
    without = render(scene_from_dict(scene), 128, 8)
    wall = {"type": "quad", "size": 3, "transform": {"translate": [0, 0.5, 1.5]},
            "material": {"type": "transparent", "color": 1}}  # fmt: skip
    scene["surfaces"].append(wall)
    with_wall = render(scene_from_dict(scene), 128, 9)
    assert_agree(with_wall, without)


def test_mix_of_transparent_and_black_passes_one_minus_factor_of_a_sun():
    factor, albedo, irradiance = 0.25, 0.6, 2.0
    scene = {
        "camera": aimed_camera([0, 0, 0], [0, 1, 0], resolution=8),
        "background": 0,
        "surfaces": [
            {"type": "quad", "size": 1000, "transform": {"rotate": [-90, 1, 0, 0]},
             "material": {"type": "diffuse", "color": albedo}},
            {"type": "quad", "size": 1000,
             "transform": [{"rotate": [-90, 1, 0, 0]}, {"translate": [0, 2, 0]}],
             "material": {"type": "mix", "factor": factor,
                          "a": {"type": "transparent"}, "b": {"type": "diffuse", "color": 0}}},
            {"type": "sun light", "irradiance": irradiance,
             "transform": {"from": [0, 10, 0], "at": [0, 0, 0], "up": [0, 0, 1]}},
        ],
    }  # fmt: skip
    result = render(scene_from_dict(scene), 16)
    expected = (1 - factor) * albedo * irradiance / math.pi
    # the shadow ray passes the sheet by its expected transparency: no noise at all
    np.testing.assert_allclose(result.image, expected, rtol=2e-5)


# --- diffuse roughness (Oren-Nayar) ---------------------------------------------------------------

ROUGHNESS = [0.0, 0.3, 1.0]


@pytest.fixture(scope="module")
def diffuse_program() -> harness.Harness:
    materials = [
        {"name": f"r{i}", "type": "diffuse", "color": 1, "roughness": r}
        for i, r in enumerate(ROUGHNESS)
    ]
    scene = scene_from_dict(
        {
            "camera": {"resolution": [4, 4]},
            "materials": materials,
            "surfaces": [{"type": "sphere", "material": "r0"}],
        }
    )
    return harness.harness(harness.flatten(scene))


def oren_nayar_f(sigma: float, wo: np.ndarray, wi: np.ndarray) -> np.ndarray:
    """Fujii's improved Oren-Nayar, f for albedo 1."""
    a = 1.0 / (math.pi + (math.pi / 2 - 2 / 3) * sigma)
    s = wi @ wo - wi[:, 2] * wo[2]
    t = np.where(s > 0, np.maximum(wi[:, 2], wo[2]), 1.0)
    return a * (1 + sigma * s / t)


@pytest.mark.parametrize("index", range(len(ROUGHNESS)))
@pytest.mark.parametrize("theta", [0.0, 40.0, 75.0, 88.0])
def test_oren_nayar_eval_sample_and_albedo(diffuse_program, index, theta):
    sigma = ROUGHNESS[index]
    t = math.radians(theta)
    wo = np.array([math.sin(t) * 0.6, math.sin(t) * 0.8, math.cos(t)])
    wi = random_hemisphere(4096, seed=int(theta) + index)
    pdf, f_cos = evaluate(diffuse_program, index, wo, wi)
    expected = oren_nayar_f(sigma, wo, wi) * wi[:, 2]
    if sigma == 0.0:
        expected = wi[:, 2] / math.pi
    np.testing.assert_allclose(f_cos[:, 0], expected, rtol=2e-5, atol=1e-7)
    np.testing.assert_allclose(pdf, wi[:, 2] / math.pi, rtol=2e-5, atol=1e-7)
    s = sample(diffuse_program, index, wo, uniforms(1 << 16, seed=index))
    ok = s["pdf"] > 0
    np.testing.assert_allclose(s["weight"][ok, 0], s["eval"][ok, 0] / s["pdf"][ok], rtol=1e-4)
    # the directional albedo: at most 1 (exactly 1 for Lambert), and the model's own (a
    # quadrature over a 400 x 400 grid of the cosine-weighted hemisphere); the bound is from
    # the weights' own spread
    albedo = s["weight"][:, 0].mean()
    bound = 5 * s["weight"][:, 0].std() / math.sqrt(len(ok)) + 1e-6
    if sigma == 0.0:
        assert abs(albedo - 1.0) <= 1e-6
        return
    grid = (np.arange(400) + 0.5) / 400
    u1, u2 = np.meshgrid(grid, grid)
    r, phi = np.sqrt(u1.ravel()), 2 * math.pi * u2.ravel()
    cosine_dirs = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - u1.ravel())], axis=1)
    model = math.pi * oren_nayar_f(sigma, wo, cosine_dirs).mean()  # f cos / pdf, averaged
    assert model < 1.0
    assert abs(albedo - model) <= bound + 1e-4, (albedo, model, bound)


# --- ao and normals ------------------------------------------------------------------------------

SPHERE_RADIUS, SPHERE_HEIGHT = 0.9, 1.0  # its lowest point is 0.1 above the plane


@pytest.mark.parametrize("x", [0.0, 0.6, 1.5])
def test_ao_beside_a_sphere_is_the_closed_form(x):
    # the sphere is wholly above the plane, so its cosine-weighted solid angle from a point p
    # of the plane is (r / d)^2 cos(theta), theta the angle of the sphere's centre from the
    # normal; the camera looks at p grazing under the sphere, from the side away from it
    spp = 1024
    scene = {
        "camera": aimed_camera([x, 0, 0], [3.0, 0.06, 0.0]),
        "integrator": {"type": "ao"},
        "background": 5,
        "surfaces": [
            {"type": "quad", "size": 100, "transform": {"rotate": [-90, 1, 0, 0]},
             "material": {"type": "diffuse"}},
            {"type": "sphere", "radius": SPHERE_RADIUS,
             "transform": {"translate": [0, SPHERE_HEIGHT, 0]}, "material": {"type": "diffuse"}},
        ],
    }  # fmt: skip
    result = render(scene_from_dict(scene), spp)
    d = math.hypot(x, SPHERE_HEIGHT)
    expected = 1 - (SPHERE_RADIUS / d) ** 2 * (SPHERE_HEIGHT / d)
    n = result.image[..., 0].size * spp
    sigma = math.sqrt(expected * (1 - expected) / n)
    measured = float(result.image[..., 0].mean())
    assert abs(measured - expected) <= 5 * sigma, (measured, expected, sigma)
    assert np.all(result.image[..., 0] == result.image[..., 2])  # grey


def test_ao_of_a_lone_sphere_is_one_where_it_is_seen():
    scene = {
        "camera": {"transform": {"from": [0, 0, 4], "at": [0, 0, 0]}, "vertical fov": 40,
                   "resolution": [16, 16]},
        "integrator": {"type": "ao"},
        "background": 0,
        "surfaces": [{"type": "sphere", "radius": 1, "material": {"type": "diffuse"}}],
    }  # fmt: skip
    ao = render(scene_from_dict(scene), 16).image
    # the same camera samples (same seed) on an emitter of radiance 1: 1 where a camera
    # sample hits, 0 where it escapes, so both images are each pixel's coverage
    scene["integrator"] = {"type": "path tracer mats", "max bounces": 0}
    scene["surfaces"][0]["material"] = {"type": "emission", "color": 1}
    coverage = render(scene_from_dict(scene), 16).image
    assert 0.3 < (coverage[..., 0] > 0).mean() < 0.7
    assert np.array_equal(ao, coverage)


@pytest.mark.parametrize("normal", [[0, 0, 1], [0.6, 0, 0.8], [-0.48, 0.6, 0.64], [0, -1, 0]])
def test_normals_of_a_sphere_are_its_normals(normal):
    n = np.asarray(normal, float)
    center = np.array([0.2, -0.1, 0.3])
    scene = {
        "camera": aimed_camera((center + n).tolist(), (2 * n).tolist()),
        "integrator": {"type": "normals"},
        "surfaces": [
            {"type": "sphere", "radius": 1, "transform": {"translate": center.tolist()},
             "material": {"type": "diffuse"}},
        ],
    }  # fmt: skip
    result = render(scene_from_dict(scene), 4)
    np.testing.assert_allclose(result.image.reshape(-1, 3), np.abs(n)[None].repeat(16, 0),
                               atol=1e-4)  # fmt: skip


def test_normals_of_a_plane_and_of_the_sky():
    scene = {
        "camera": {"transform": {"from": [0, 1, 3], "at": [0, 0.8, 0]}, "vertical fov": 50,
                   "resolution": [8, 8]},
        "integrator": {"type": "normals"},
        "background": 1,
        "surfaces": [{"type": "quad", "size": 100, "transform": {"rotate": [-90, 1, 0, 0]},
                      "material": {"type": "diffuse"}}],
    }  # fmt: skip
    image = render(scene_from_dict(scene), 4).image
    floor = image[-1]  # the bottom row sees the plane, the top row the sky
    np.testing.assert_allclose(floor, [[0, 1, 0]] * 8, atol=1e-6)
    assert np.all(image[0] == 0.0)


# --- whole scenes in darts' own format ------------------------------------------------------------

CUBE_OBJ = """# a unit cube, flat faces
v -0.5 -0.5 -0.5
v 0.5 -0.5 -0.5
v 0.5 0.5 -0.5
v -0.5 0.5 -0.5
v -0.5 -0.5 0.5
v 0.5 -0.5 0.5
v 0.5 0.5 0.5
v -0.5 0.5 0.5
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 4 8 7
f 4 7 3
f 1 5 8
f 1 8 4
f 2 3 7
f 2 7 6
"""


def test_a_scene_with_every_darts_key_loads_and_renders(tmp_path):
    (tmp_path / "assets").mkdir()
    (tmp_path / "assets" / "cube.obj").write_text(CUBE_OBJ)
    scene = {
        "camera": {
            "transform": {"from": [0, 0.51, 2.89], "at": [0, 0.4, -0.19], "up": [0, 1, 0]},
            "vertical fov": 30.0,
            "resolution": [32, 24],
            "focus distance": 3.0,
            "aperture diameter": 0.0,
        },
        "sampler": {"type": "independent", "samples": 4},
        "background": [0, 0, 0],
        "accelerator": {"type": "bbh", "split method": "sah", "max leaf size": 2},
        "integrator": {
            "type": "path tracer mis",
            "max bounces": 64,
            "recursive": False,
            "russian roulette": True,
            "power": 1,
        },
        "materials": [
            {"type": "mix", "name": "varnished", "factor": {"type": "fresnel", "ior": 1.5},
             "a": "base", "b": "varnish"},  # names defined further down
            {"type": "diffuse", "name": "base", "color": {"type": "constant", "color": 0.5}},
            {"type": "metal", "name": "varnish", "color": 0.9, "roughness": 0},
            {"type": "phong", "name": "white", "color": 0.8, "exponent": 2},
            {"type": "blinn-phong", "name": "shiny", "color": [0.8, 0.7, 0.6], "exponent": 50},
            {"type": "dielectric", "name": "glass", "ior": 1.5},
            {"type": "emission", "name": "light", "color": 7.5},
            {"type": "mix", "name": "dull", "factor": 0.18, "a": "white", "b": "shiny"},
        ],
        "surfaces": [
            {"type": "quad", "name": "back wall", "transform": [{"translate": [0, 0.42, 0]}],
             "size": [1, 0.84], "material": "white"},
            {"type": "quad", "name": "floor",
             "transform": [{"rotate": [-90, 1, 0, 0]}, {"translate": [0, 0, 0.825]}],
             "size": [1, 1.65], "material": "varnished"},
            {"type": "quad", "transform": [{"rotate": [90, 1, 0, 0]},
                                           {"translate": [0, 0.838, 0.77]}],
             "size": 0.34, "material": "light"},
            {"type": "sphere", "transform": {"translate": [0.232, 0.168, 0.77]},
             "radius": 0.168, "material": "glass"},
            {"type": "group", "transform": {"o": [-0.235, 0.1, 0.45], "x": [0.2, 0, 0],
                                            "y": [0, 0.2, 0], "z": [0, 0, 0.2]},
             "children": [
                 {"type": "mesh", "filename": "assets/cube.obj", "material": "dull"},
                 {"type": "triangle", "positions": [[-1, 1, 0], [1, 1, 0], [0, 2, 0]],
                  "normals": [[0, 0, 1], [0, 0, 1], [0, 0, 1]],
                  "uvs": [[0, 0], [1, 0], [0.5, 1]], "material": "shiny"},
             ]},
            {"type": "sphere", "transform": {"matrix": [0.1, 0, 0, 0.3, 0, 0.1, 0, 0.6, 0, 0,
                                                        0.1, 0.3, 0, 0, 0, 1]},
             "material": {"type": "lambertian", "color": [0.2, 0.8, 0.2]}},
        ],
    }  # fmt: skip
    loaded = scene_from_dict(scene, tmp_path)
    assert loaded.integrator.mis_power == 1.0
    result = pyrt.render(loaded, seed=1)
    assert result.stats.dropped_samples == 0
    assert np.isfinite(result.image).all()
    assert 0.01 < float(result.image.mean()) < 10.0


# --- a scene exactly as darts' Blender exporter writes it -----------------------------------------


def box_obj_lines(center, size, first_vertex: int, first_normal: int) -> list[str]:
    """An axis-aligned flat-shaded box as Blender's OBJ writer writes it: 8 positions, one
    normal per face (v//vn), triangulated, outward."""
    c, h = np.asarray(center, float), 0.5 * np.asarray(size, float)
    corners = [c + h * np.array([x, y, z]) for z in (-1, 1) for y in (-1, 1) for x in (-1, 1)]
    lines = [f"v {p[0]:.6f} {p[1]:.6f} {p[2]:.6f}" for p in corners]
    faces = {  # outward normal: the corner indices (0-based, x fastest) counter-clockwise
        (-1, 0, 0): (0, 4, 6, 2), (1, 0, 0): (1, 3, 7, 5), (0, -1, 0): (0, 1, 5, 4),
        (0, 1, 0): (2, 6, 7, 3), (0, 0, -1): (0, 2, 3, 1), (0, 0, 1): (4, 5, 7, 6),
    }  # fmt: skip
    lines += [f"vn {n[0]} {n[1]} {n[2]}" for n in faces]
    for k, quad in enumerate(faces.values()):
        a, b, c2, d = (first_vertex + i for i in quad)
        n = first_normal + k
        lines += [f"f {a}//{n} {b}//{n} {c2}//{n}", f"f {a}//{n} {c2}//{n} {d}//{n}"]
    return lines


def exporter_obj() -> str:
    lines = ["# Blender 4.2 OBJ File", "mtllib scene.mtl", "o Floor"]
    groups = [
        ("Floor", (0, -0.05, 0), (6, 0.1, 6), "Wall"),
        ("Block", (-1.0, 0.5, 0), (0.8, 1.0, 0.8), "Brushed Metal"),
        ("Smoke", (0.0, 0.6, -0.5), (0.8, 1.2, 0.8), "Smoke"),
        ("Glass", (1.0, 0.4, 0.3), (0.6, 0.8, 0.6), "Frosted Glass"),
        ("Mixed", (0.2, 0.25, 1.0), (0.5, 0.5, 0.5), "Mixed_Paint"),
    ]
    for k, (obj, center, size, material) in enumerate(groups):
        lines += [f"o {obj}", f"usemtl {material.replace(' ', '_')}"]
        lines += box_obj_lines(center, size, 1 + 8 * k, 1 + 6 * k)
    return "\n".join(lines) + "\n"


EXPORTER_SCENE = {
    "camera": {
        "transform": {"matrix": [1, 0, 0, 0, 0, 0.9701, 0.2425, 2.5, 0, -0.2425, 0.9701, 6.0,
                                 0, 0, 0, 1]},
        "vertical fov": 39.6,
        "resolution": [40, 30],
    },
    "sampler": {"type": "independent", "samples": 8},
    "background": {"type": "background", "color": [0.05, 0.06, 0.08]},
    "integrator": {"type": "volume path tracer mis", "max bounces": 8},
    "media": [
        {"name": "Smoke_volume", "type": "homogeneous", "albedo": [0.8, 0.8, 0.8],
         "total": [1.5, 1.5, 1.5], "real fraction": 1.0,
         "phase function": {"type": "hg", "g": 0.3}},
    ],
    "materials": [
        {"type": "diffuse", "name": "default", "color": 0.2},
        {"name": "Wall", "type": "two sided",
         "both sides": {"type": "diffuse", "color": [0.6, 0.6, 0.55], "roughness": 0.5}},
        {"name": "Brushed_Metal", "type": "two sided",
         "both sides": {"type": "rough conductor", "distribution": "ggx", "roughness": 0.3,
                        "anisotropy": 0.5, "color": [0.9, 0.8, 0.7]}},
        {"type": "transparent", "interior medium": "Smoke volume"},
        {"name": "Frosted_Glass", "type": "rough dielectric", "roughness": 0.2,
         "distribution": "ggx", "ior": 1.45, "reflectance": [0.95, 0.95, 1.0],
         "transmittance": [0.95, 0.95, 1.0]},
        {"name": "Mixed_Paint", "type": "mix", "factor": 0.3,
         "a": {"type": "two sided", "both sides": {"type": "diffuse", "color": [0.8, 0.1, 0.1],
                                                     "roughness": 0}},
         "b": {"type": "add",
               "a": {"type": "two sided", "both sides": {"type": "conductor",
                                                          "color": [1, 1, 1]}},
               "b": {"type": "emission", "color": [2.0, 1.5, 1.0]}}},
        {"name": "Lamp", "type": "emission", "color": [20, 20, 18]},
    ],
    "surfaces": [
        {"type": "mesh", "name": "scene", "filename": "meshes/scene.obj", "material": "default",
         "vertex colorspace": "srgb"},
        {"type": "quad", "size": [1, 1], "material": "Lamp",
         "transform": {"matrix": [1, 0, 0, 0, 0, -1, 0, 3.0, 0, 0, -1, 0, 0, 0, 0, 1]}},
        {"type": "point light", "power": [30, 30, 30], "radius": 0.1,
         "transform": {"translate": [2, 2.5, 2]}},
    ],
}  # fmt: skip


def test_a_scene_as_the_blender_exporter_writes_it_loads_and_renders(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "scene.obj").write_text(exporter_obj())
    scene = scene_from_dict(copy.deepcopy(EXPORTER_SCENE), tmp_path)
    by_name = {m.name: m for m in scene.materials}
    # the nameless volume material takes the name its medium implies, and its faces find it
    assert "Smoke" in by_name and by_name["Smoke"].interior_medium == 0
    assert scene.integrator.kind == "volpath"
    # every usemtl group took its own material: five meshes, none in the default grey
    default = scene.materials.index(by_name["default"])
    assert len(scene.meshes) == 5 and all(m.material != default for m in scene.meshes)
    result = pyrt.render(scene, seed=2)
    assert result.stats.dropped_samples == 0
    assert np.isfinite(result.image).all()
    assert 0.01 < float(result.image.mean()) < 10.0
