"""Cross-checks against Mitsuba 3 (scalar_rgb): small scenes rendered by both renderers through
pyrt.compare's exporter, compared region by region within bounds from both estimators' variances
(pyrt's Welford statistics; the spread of K independent Mitsuba renders), Sidak-corrected."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from harness import scene_from_dict

import pyrt
from pyrt.compare import (
    compare_images,
    mitsuba_scene_dict,
    render_mitsuba,
    render_mitsuba_seeds,
    render_scene_dict_seeds,
)

MITSUBA_RENDERS = 8  # K independent Mitsuba seeds per scene
ALPHA = 1e-4  # chance that one whole comparison fails although the renderers agree

WHITE = {"name": "white", "type": "diffuse", "color": [0.73, 0.73, 0.73]}
RED = {"name": "red", "type": "diffuse", "color": [0.65, 0.05, 0.05]}
GREEN = {"name": "green", "type": "diffuse", "color": [0.12, 0.45, 0.15]}


def box_scene(light: dict, extra: list[dict] | None = None, materials: list[dict] | None = None):
    """An open-front Cornell-style box (unit cube, floor y = 0) with the given light surface."""
    walls = [
        {"type": "quad", "size": 1, "material": "white", "transform": [{"rotate": [-90, 1, 0, 0]}]},
        {
            "type": "quad",
            "size": 1,
            "material": "white",
            "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 1, 0]}],
        },
        {
            "type": "quad",
            "size": 1,
            "material": "white",
            "transform": {"translate": [0, 0.5, -0.5]},
        },
        {
            "type": "quad",
            "size": 1,
            "material": "red",
            "transform": [{"rotate": [90, 0, 1, 0]}, {"translate": [-0.5, 0.5, 0]}],
        },
        {
            "type": "quad",
            "size": 1,
            "material": "green",
            "transform": [{"rotate": [-90, 0, 1, 0]}, {"translate": [0.5, 0.5, 0]}],
        },
    ]
    return {
        "camera": {
            "transform": {"from": [0, 0.5, 1.95], "at": [0, 0.5, 0], "up": [0, 1, 0]},
            "vertical fov": 40,
            "resolution": [32, 32],
        },
        "integrator": {"type": "path tracer mis", "max bounces": 6},
        "materials": [WHITE, RED, GREEN, *(materials or [])],
        "surfaces": [*walls, light, *(extra or [])],
    }


def floor_scene(lights: list[dict], extra: list[dict] | None = None, **top) -> dict:
    """A diffuse floor and a diffuse sphere seen from above and in front."""
    scene = {
        "camera": {
            "transform": {"from": [0, 2.2, 3.2], "at": [0, 0.3, 0], "up": [0, 1, 0]},
            "vertical fov": 45,
            "resolution": [32, 32],
        },
        "integrator": {"type": "path tracer mis", "max bounces": 6},
        "materials": [WHITE, {"name": "orange", "type": "diffuse", "color": [0.8, 0.45, 0.1]}],
        "surfaces": [
            {
                "type": "quad",
                "size": 6,
                "material": "white",
                "transform": {"rotate": [-90, 1, 0, 0]},
            },
            {
                "type": "sphere",
                "radius": 0.5,
                "material": "orange",
                "transform": {"translate": [0, 0.5, 0]},
            },
            *lights,
            *(extra or []),
        ],
    }
    scene.update(top)
    return scene


def crosscheck(data: dict, pyrt_spp: int, mitsuba_spp: int, seed: int = 1):
    """Render with both and compare; the comparison must also be sharp enough to mean something:
    the whole-image mean's standard error below 1% of the mean."""
    scene = scene_from_dict(data)
    result = pyrt.render(scene, spp=pyrt_spp, seed=seed)
    assert result.stats.dropped_samples == 0
    images = render_mitsuba_seeds(scene, mitsuba_spp, range(seed, seed + MITSUBA_RENDERS))
    comparison = compare_images(result, images, blocks=4, alpha=ALPHA)
    image_mean = comparison.image_means[1]
    assert np.all(image_mean > 0.0), "the scene renders black: nothing is compared"
    too_noisy = comparison.image_sigma >= 0.01 * image_mean
    assert not np.any(too_noisy), f"too noisy to compare: {comparison.report()}"
    print(comparison.report())  # shown with pytest -s
    assert comparison.ok, comparison.report()
    return scene, result, images, comparison


def scaled(data: dict, scale: float) -> dict:
    """The same scene with every length multiplied by scale (radiance, hence the image, kept)."""
    data = copy.deepcopy(data)
    for surface in data["surfaces"]:
        transform = surface.get("transform", [])
        surface["transform"] = [*(transform if isinstance(transform, list) else [transform])]
        surface["transform"].append({"scale": scale})
    look = data["camera"]["transform"]
    look["from"] = [scale * x for x in look["from"]]
    look["at"] = [scale * x for x in look["at"]]
    return data


# Mitsuba leaks light through the box's edges at scale 1e-3 (its ray epsilon does not shrink
# with the scene), so only pyrt's robustness at large scales is cross-checked here.
@pytest.mark.parametrize("scale", [1.0, 1e4])
def test_diffuse_box_lit_by_a_quad_emitter(scale):
    light = {
        "type": "quad",
        "size": [0.4, 0.3],
        "material": {"type": "emission", "color": [17, 12, 4]},
        "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 0.999, 0]}],
    }
    spheres = [
        {
            "type": "sphere",
            "radius": 0.17,
            "material": "white",
            "transform": {"translate": [-0.2, 0.17, 0.1]},
        },
        {
            "type": "sphere",
            "radius": 0.15,
            "material": "white",
            "transform": {"translate": [0.22, 0.15, -0.2]},
        },
    ]
    _, result, images, comparison = crosscheck(scaled(box_scene(light, spheres), scale), 128, 16)
    # the check has power: a 3% brighter Mitsuba image is rejected
    assert not compare_images(result, images * 1.03, blocks=4, alpha=ALPHA).ok


def test_diffuse_sphere_lit_by_a_sphere_emitter_with_background():
    lamp = {
        "type": "sphere",
        "radius": 0.3,
        "material": {"type": "emission", "color": [12, 10, 8]},
        "transform": {"translate": [1.0, 1.4, 0.4]},
    }
    crosscheck(floor_scene([lamp], background=[0.05, 0.07, 0.1]), 128, 16)


@pytest.mark.parametrize("integrator", ["path tracer mis", "path tracer nee", "path tracer mats"])
def test_several_kinds_of_light_together(integrator):
    # light selection by power over delta and area lights; BSDF sampling alone still samples
    # the delta lights, which nothing else can reach
    lights = [
        {"type": "point light", "power": 20, "transform": {"translate": [-1.0, 1.5, 0.8]}},
        {
            "type": "spot light",
            "power": [80, 60, 40],
            "cutoff angle": 30,
            "transform": {"from": [0.8, 2.0, 0.6], "at": [0.2, 0.0, 0.0], "up": [0, 1, 0]},
        },
        {
            "type": "sun light",
            "irradiance": [0.6, 0.7, 0.9],
            "transform": {"from": [-1, 2, -1], "at": [0, 0, 0], "up": [0, 1, 0]},
        },
        {
            "type": "sphere",
            "radius": 0.5,
            "material": {"type": "emission", "color": [3, 2.5, 2]},
            "transform": {"translate": [1.2, 1.0, -0.8]},
        },
    ]
    data = floor_scene(lights)
    data["integrator"]["type"] = integrator
    crosscheck(data, 128, 16)


@pytest.mark.parametrize("bounces, roulette", [(1, True), (2, True), (12, False)])
def test_max_bounces_and_russian_roulette_map_to_mitsuba(bounces, roulette):
    # Mitsuba's max_depth counts segments (max bounces + 1): an off-by-one changes the
    # indirect light by far more than the bound
    light = {
        "type": "quad",
        "size": [0.4, 0.3],
        "material": {"type": "emission", "color": [17, 12, 4]},
        "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 0.999, 0]}],
    }
    data = box_scene(light)
    data["integrator"].update({"max bounces": bounces, "russian roulette": roulette})
    scene, result, _, _ = crosscheck(data, 192, 24)
    if bounces <= 2:  # one more bounce in Mitsuba is rejected
        scene.integrator.max_bounces += 1
        images = render_mitsuba_seeds(scene, 24, range(1, 1 + MITSUBA_RENDERS))
        assert not compare_images(result, images, blocks=4, alpha=ALPHA).ok


def test_dielectric_sphere_in_a_lit_box():
    light = {
        "type": "quad",
        "size": [0.5, 0.5],
        "material": {"type": "emission", "color": [8, 8, 8]},
        "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 0.999, 0]}],
    }
    glass = {"name": "glass", "type": "dielectric", "ior": 1.5, "transmittance": [1.0, 0.9, 0.8]}
    sphere = {
        "type": "sphere",
        "radius": 0.25,
        "material": "glass",
        "transform": {"translate": [0, 0.25, 0]},
    }
    crosscheck(box_scene(light, [sphere], [glass]), 192, 24)


def test_smooth_metal_mirror_sphere_in_a_lit_box():
    # darts' metal with roughness 0 is a tinted perfect mirror: Mitsuba's conductor "none"
    light = {
        "type": "quad",
        "size": [0.5, 0.5],
        "material": {"type": "emission", "color": [8, 8, 8]},
        "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 0.999, 0]}],
    }
    mirror = {"name": "mirror", "type": "metal", "color": [0.9, 0.8, 0.6], "roughness": 0}
    sphere = {
        "type": "sphere",
        "radius": 0.25,
        "material": "mirror",
        "transform": {"translate": [0.1, 0.25, 0]},
    }
    crosscheck(box_scene(light, [sphere], [mirror]), 128, 16)


def test_sheared_disk_emitter():
    # a tilted elliptical disk with sheared axes: exported through its principal axes
    shear = [1, 0.4, 0, 0, 0, 0.6, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    disk = {
        "type": "disk",
        "radius": 0.4,
        "material": {"type": "emission", "color": [9, 9, 7]},
        "transform": [
            {"matrix": shear},
            {"rotate": [120, 1, 0, 0]},
            {"translate": [-0.6, 1.3, 0.3]},
        ],
    }
    crosscheck(floor_scene([disk]), 128, 16)


def test_point_light():
    point = {
        "type": "point light",
        "power": [60, 50, 40],
        "transform": {"translate": [0.8, 2.0, 1.0]},
    }
    crosscheck(floor_scene([point]), 64, 8)


def test_point_light_with_radius():
    # low and out of view, so the image is smooth: sharp enough to see the 0.3% of light that
    # shadow rays from an offset origin lost near the sphere's silhouette (kernels/path.cl)
    point = {
        "type": "point light",
        "power": [60, 50, 40],
        "radius": 0.1,
        "transform": {"translate": [1.5, 1.0, 1.5]},
    }
    crosscheck(floor_scene([point]), 128, 16)


def test_spot_light_without_blur():
    spot = {
        "type": "spot light",
        "power": 150,
        "cutoff angle": 25,
        "transform": {"from": [0.6, 2.5, 0.8], "at": [0.0, 0.0, 0.2], "up": [0, 1, 0]},
    }
    crosscheck(floor_scene([spot]), 64, 8)


def test_sun_light_and_thin_lens():
    sun = {
        "type": "sun light",
        "irradiance": [3, 2.8, 2.5],
        "transform": {"from": [1, 2, 1.5], "at": [0, 0, 0], "up": [0, 1, 0]},
    }
    data = floor_scene([sun])
    data["camera"]["aperture diameter"] = 0.15
    data["camera"]["focus distance"] = 3.0
    crosscheck(data, 64, 8)


def test_triangle_mesh_and_sheared_quad_emitter():
    # triangles with vertex normals become an in-memory Mitsuba mesh; a sheared quad a mesh too
    triangles = [
        {
            "type": "triangle",
            "positions": [[-1.0, 0.0, -0.8], [1.0, 0.0, -0.8], [0.0, 1.2, -0.4]],
            "normals": [[0, 0.2, 1], [0, 0.2, 1], [0, 0.4, 1]],
            "material": "orange",
        },
        {
            "type": "triangle",
            "positions": [[0.9, 0.05, 0.6], [0.3, 0.05, 1.0], [0.7, 0.9, 0.9]],
            "material": {"type": "emission", "color": [6, 8, 10]},
        },
    ]
    shear = [1, 0.5, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    quad = {
        "type": "quad",
        "size": [0.6, 0.4],
        "material": {"type": "emission", "color": [10, 7, 4]},
        "transform": [
            {"matrix": shear},
            {"rotate": [100, 1, 0, 0]},
            {"translate": [-0.7, 1.4, 0.5]},
        ],
    }
    crosscheck(floor_scene([quad], triangles), 192, 24)


def test_camera_rays_match_mitsuba_sensor():
    import mitsuba as mi

    data = floor_scene([])
    data["camera"] = {
        "transform": [{"from": [0.3, 1.0, 2.0], "at": [-0.4, 0.2, -0.3], "up": [0.2, 1, 0]}],
        "vertical fov": 35,
        "resolution": [40, 24],
    }
    scene = scene_from_dict(data)
    mi.set_variant("scalar_rgb")
    sensor = mi.load_dict(mitsuba_scene_dict(scene, spp=1)["sensor"])
    cam = scene.camera.record()[0]
    rng = np.random.default_rng(5)
    for fx, fy in [(0.0, 0.0), (1.0, 1.0), (0.5, 0.5), *rng.random((20, 2))]:
        ray, _ = sensor.sample_ray(0.0, 0.5, mi.ScalarPoint2f(fx, fy), mi.ScalarPoint2f(0.5, 0.5))
        # kernels/camera.cl at film position (px, py) = (fx W, fy H), pixel (0, 0) top-left
        sx = (2.0 * fx - 1.0) * cam["tan_half_fov"] * cam["aspect"]
        sy = (1.0 - 2.0 * fy) * cam["tan_half_fov"]
        d = sx * cam["right"] + sy * cam["up"] + cam["forward"]
        d /= np.linalg.norm(d)
        np.testing.assert_allclose(np.array(ray.d), d, atol=2e-6)
        # Mitsuba starts the ray on its near plane, on the ray from pyrt's origin
        offset = np.array(ray.o) - cam["origin"]
        assert np.linalg.norm(np.cross(offset, d)) < 1e-5


def test_planar_shapes_keep_their_area_bounds_and_front_side():
    import mitsuba as mi

    shear = [1, 0.5, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    emission = {"type": "emission", "color": 1}
    surfaces = [
        {"type": "quad", "size": [0.6, 0.3], "transform": [{"rotate": [70, 1, 2, 0]}]},
        {
            "type": "quad",
            "size": [0.6, 0.4],
            "transform": [{"matrix": shear}, {"rotate": [-100, 1, 0, 0]}],
        },
        {
            "type": "disk",
            "radius": 0.4,
            "transform": [{"matrix": shear}, {"rotate": [120, 1, 0, 1]}],
        },
        {
            "type": "disk",
            "radius": 0.3,
            "transform": [{"scale": [1, 2, 1]}, {"rotate": [-30, 0, 1, 1]}],
        },
    ]
    data = floor_scene([])
    data["surfaces"] = [{**s, "material": emission} for s in surfaces]
    scene = scene_from_dict(data)
    exported = mitsuba_scene_dict(scene, spp=1)
    mi.set_variant("scalar_rgb")
    for i, shape in enumerate(scene.shapes):
        entry = exported[f"shape_{i}"]
        mitsuba_shape = entry if isinstance(entry, mi.Shape) else mi.load_dict(entry)
        assert math.isclose(mitsuba_shape.surface_area(), shape.area, rel_tol=1e-5)
        box = mitsuba_shape.bbox()
        lo, hi = shape.bounds()
        np.testing.assert_allclose(np.array(box.min), lo, atol=1e-5)
        np.testing.assert_allclose(np.array(box.max), hi, atol=1e-5)
        # Mitsuba's emitting side is the side of its normal: the same as pyrt's
        sample = mitsuba_shape.sample_position(0.0, mi.ScalarPoint2f(0.3, 0.6))
        unit_normal = shape.normal / np.linalg.norm(shape.normal)
        np.testing.assert_allclose(np.array(sample.n), unit_normal, atol=1e-5)


def test_small_sphere_off_centre_lands_on_the_same_pixels():
    lamp = {
        "type": "sphere",
        "radius": 0.1,
        "material": {"type": "emission", "color": 1},
        "transform": {"translate": [-0.9, 0.75, -0.4]},
    }
    data = {
        "background": 0,
        "camera": {
            "transform": {"from": [0.2, 0.4, 3.0], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 40,
            "resolution": [48, 32],
        },
        "integrator": {"type": "path tracer mis", "max bounces": 0},
        "surfaces": [lamp],
    }
    scene = scene_from_dict(data)
    result = pyrt.render(scene, spp=256, seed=2)
    pyrt_image = result.image[..., 0]
    mitsuba_image = render_mitsuba(scene, spp=256, seed=2)[..., 0]
    # pixel coverage is the only noise; Mitsuba's variance is the same as pyrt's
    sigma_sum = math.sqrt(2.0 * float(result.variance_of_mean[..., 0].sum()))
    y, x = np.indices(pyrt_image.shape)
    centroids = []
    for image in (pyrt_image, mitsuba_image):
        assert image.sum() > 3.0
        centroids.append(np.array([(image * x).sum(), (image * y).sum()]) / image.sum())
    # off centre, up and to the left in both (pixel (0, 0) is the top-left corner)
    assert centroids[0][0] < 20 and centroids[0][1] < 12
    np.testing.assert_allclose(centroids[0], centroids[1], atol=0.05)
    assert np.unravel_index(pyrt_image.argmax(), pyrt_image.shape) == np.unravel_index(
        mitsuba_image.argmax(), mitsuba_image.shape
    )
    # the sphere's apparent area (the summed coverage) agrees within 5 sigma
    assert abs(pyrt_image.sum() - mitsuba_image.sum()) <= 5.0 * sigma_sum


@pytest.mark.parametrize(
    "material, words",
    [
        ({"type": "phong", "color": 0.5, "exponent": 10}, "phong"),
        ({"type": "blinn-phong", "color": 0.5, "exponent": 10}, "blinn-phong"),
        ({"type": "metal", "color": 0.9, "roughness": 0.3}, "metal"),
    ],
)
def test_materials_without_a_mitsuba_equivalent_are_refused(material, words):
    data = floor_scene([{"type": "sphere", "radius": 0.2, "material": material}])
    with pytest.raises(ValueError, match=words):
        mitsuba_scene_dict(scene_from_dict(data))


@pytest.mark.parametrize(
    "light, words",
    [
        ({"type": "spot light", "power": 10, "cutoff blur": 0.2}, "cutoff blur"),
        ({"type": "spot light", "power": 10, "radius": 0.1}, "radius"),
        ({"type": "sun light", "irradiance": 2, "angle": 1.0}, "angle"),
    ],
)
def test_lights_without_a_mitsuba_equivalent_are_refused(light, words):
    with pytest.raises(ValueError, match=words):
        mitsuba_scene_dict(scene_from_dict(floor_scene([light])))


def test_polygonal_aperture_is_refused():
    data = floor_scene([])
    data["camera"].update({"aperture diameter": 0.1, "aperture blades": 6})
    with pytest.raises(ValueError, match="aperture blades"):
        mitsuba_scene_dict(scene_from_dict(data))


def textured_quad_scene(filename: str, interpolation: str = "closest") -> dict:
    """A head-on diffuse quad with an image texture, under a white background (one bounce)."""
    texture = {"type": "image", "filename": filename, "interpolation": interpolation}
    return {
        "camera": {
            "transform": {"from": [0, 0, 2.2], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 40,
            "resolution": [32, 32],
        },
        "background": 1.0,
        "integrator": {"type": "path tracer mis", "max bounces": 1},
        "materials": [{"name": "textured", "type": "diffuse", "color": texture}],
        "surfaces": [
            # rotated and non-square: the uv frame is not the image's axes
            {
                "type": "quad",
                "size": [1.6, 1.2],
                "material": "textured",
                "transform": {"rotate": [30, 0, 0, 1]},
            }
        ],
    }


def test_image_texture_on_a_quad_matches_mitsuba_pixel_by_pixel(tmp_path):
    """An 8x6 random sRGB image with closest filtering: pyrt and Mitsuba's bitmap (through
    pyrt.compare's to_uv) agree at every pixel within both estimators' noise; the same scene
    with the image flipped vertically for Mitsuba only must fail (negative control)."""
    from PIL import Image

    rng = np.random.default_rng(7)
    texels = rng.integers(0, 256, size=(6, 8, 3), dtype=np.uint8)
    Image.fromarray(texels).save(tmp_path / "t.png")
    Image.fromarray(np.ascontiguousarray(texels[::-1])).save(tmp_path / "flipped.png")
    scene = scene_from_dict(textured_quad_scene("t.png"), tmp_path)
    result = pyrt.render(scene, spp=256, seed=1)
    assert result.stats.dropped_samples == 0
    # 16 renders: a pixel's variance from K renders has K - 1 degrees of freedom, and pixels
    # that a texel edge crosses have a two-valued (heavy-tailed) sample distribution
    seeds = range(1, 17)
    images = render_mitsuba_seeds(scene, 32, seeds)
    comparison = compare_images(result, images, blocks=32, alpha=ALPHA)
    print(comparison.report())
    assert comparison.ok, comparison.report()
    assert comparison.image_means[1].std() > 0.01, "the texture does not show"

    flipped = scene_from_dict(textured_quad_scene("flipped.png"), tmp_path)
    negative = compare_images(
        result, render_mitsuba_seeds(flipped, 32, seeds), blocks=32, alpha=ALPHA
    )
    assert not negative.ok, "a vertically flipped texture passed: the test cannot see v"
    assert negative.max_z > 3.0 * negative.threshold


def test_checker_and_textured_mix_factor_match_mitsuba(tmp_path):
    """A Cycles-style checker (generated coordinates, scale 5) on a quad exported as Mitsuba's
    checkerboard, and a mix whose factor is a gray raw image on a sphere (blendbsdf weight)."""
    import mitsuba as mi
    from PIL import Image

    rng = np.random.default_rng(3)
    Image.fromarray(rng.integers(0, 256, size=(16, 32), dtype=np.uint8)).save(tmp_path / "f.png")
    data = textured_quad_scene("unused.png")
    data["integrator"]["max bounces"] = 2
    checker = {"type": "checker", "color1": [0.8, 0.2, 0.1], "color2": [0.1, 0.3, 0.7]}
    factor = {"type": "image", "filename": "f.png", "raw": True}
    data["materials"] = [
        {"name": "checker", "type": "diffuse", "color": checker},
        {"name": "a", "type": "diffuse", "color": [0.9, 0.9, 0.2]},
        {"name": "b", "type": "diffuse", "color": [0.1, 0.2, 0.9]},
        {"name": "mixed", "type": "mix", "a": "a", "b": "b", "factor": factor},
    ]
    data["surfaces"] = [
        {
            "type": "quad",
            "size": 2.0,
            "material": "checker",
            "transform": {"rotate": [30, 0, 0, 1]},
        },
        {
            "type": "sphere",
            "radius": 0.35,
            "material": "mixed",
            "transform": [{"rotate": [40, 1, 1, 0]}, {"translate": [0.1, 0.05, 0.4]}],
        },
    ]
    scene = scene_from_dict(data, tmp_path)
    result = pyrt.render(scene, spp=64, seed=1)
    images = render_mitsuba_seeds(scene, 16, range(1, 1 + MITSUBA_RENDERS))
    comparison = compare_images(result, images, blocks=16, alpha=ALPHA)
    print(comparison.report())
    assert comparison.ok, comparison.report()

    # negative controls: the checker's colors swapped; the sphere without its turn about z
    # (Mitsuba's u then differs from darts' by 1/2)
    for edit in ("checker", "sphere"):
        mi_dict = mitsuba_scene_dict(scene, 16)
        if edit == "checker":
            board = mi_dict["shape_0"]["bsdf"]["bsdf"]["reflectance"]
            board["color0"], board["color1"] = board["color1"], board["color0"]
        else:
            turned = np.array(mi_dict["shape_1"]["to_world"].matrix, dtype=np.float64)
            mi_dict["shape_1"]["to_world"] = mi.ScalarTransform4f(turned @ np.diag([-1, -1, 1, 1]))
        negative = compare_images(
            result, render_scene_dict_seeds(mi_dict, 16, range(1, 9)), blocks=16, alpha=ALPHA
        )
        assert not negative.ok, f"the {edit} control passed: {negative.report()}"


@pytest.mark.parametrize(
    "texture, words",
    [
        ({"type": "marble"}, "'marble' texture node"),
        (
            {"type": "image", "filename": "t.png", "extension": "black"},
            "extension 'black'",
        ),
        (
            {"type": "checker", "vector": {"type": "coord", "coordinate": "normal"}},
            "'normal' coordinates",
        ),
    ],
)
def test_textures_without_a_mitsuba_equivalent_are_refused(tmp_path, texture, words):
    from PIL import Image

    Image.fromarray(np.zeros((2, 2, 3), np.uint8)).save(tmp_path / "t.png")
    data = textured_quad_scene("t.png")
    data["materials"][0]["color"] = texture
    with pytest.raises(ValueError, match=words):
        mitsuba_scene_dict(scene_from_dict(data, tmp_path))


def test_textured_quad_emitter_matches_mitsuba(tmp_path):
    """A quad lamp whose emission is a checker (generated coordinates, Mitsuba's checkerboard
    as the area emitter's radiance) lighting the floor scene: found by BSDF rays and by light
    sampling (pyrt evaluates the texture at the sampled point). Negative control: the
    checker's colors swapped."""
    checker = {
        "type": "checker",
        "color1": [0.9, 0.3, 0.1],  # Mitsuba's scalar_rgb checkerboard takes [0, 1]
        "color2": [0.05, 0.2, 0.8],
        "scale": 2.0,
    }
    lamp = {
        "type": "quad",
        "size": 2.0,
        "material": "lamp",
        "transform": [
            {"rotate": [90, 1, 0, 0]},
            {"rotate": [30, 0, 1, 0]},
            {"translate": [0.3, 1.6, 0]},
        ],
    }
    data = floor_scene([lamp])
    data["materials"].append({"name": "lamp", "type": "emission", "color": checker})
    scene, result, _, _ = crosscheck(data, pyrt_spp=128, mitsuba_spp=32)
    mi_dict = mitsuba_scene_dict(scene, 32)
    board = mi_dict["shape_2"]["emitter"]["radiance"]
    board["color0"], board["color1"] = board["color1"], board["color0"]
    negative = compare_images(
        result, render_scene_dict_seeds(mi_dict, 32, range(1, 9)), blocks=4, alpha=ALPHA
    )
    assert not negative.ok, f"the swapped checker passed: {negative.report()}"
