"""Cross-checks of participating media against Mitsuba 3's ``volpath`` (scalar_rgb): small scenes
rendered by pyrt's volumetric path tracer and by Mitsuba through pyrt.compare's exporter,
compared region by region within bounds from both estimators' variances, Sidak-corrected (as in
test_mitsuba_crosscheck.py). Each scene also has a negative control: the same comparison against
Mitsuba rendering a slightly different scene (a medium coefficient, the phase function, a tint
or a medium boundary changed) must fail, so that a pass means something. The export itself
(media, boundaries, nesting, refusals) is checked without rendering at the end."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from harness import scene_from_dict

import pyrt
from pyrt.compare import (
    compare_images,
    mitsuba_scene_dict,
    render_mitsuba_seeds,
    render_scene_dict_seeds,
)

MITSUBA_RENDERS = 8  # K independent Mitsuba seeds per scene
ALPHA = 1e-4  # chance that one whole comparison fails although the renderers agree

WHITE = {"name": "white", "type": "diffuse", "color": [0.73, 0.73, 0.73]}
ORANGE = {"name": "orange", "type": "diffuse", "color": [0.8, 0.45, 0.1]}


def write_box(path, lo, hi) -> str:
    """A closed box as an OBJ file, wound outwards: 8 corners, 12 triangles."""
    corners = [[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)]
    quads = [  # corner index bits: x = 1, y = 2, z = 4; each quad counter-clockwise from outside
        (0, 4, 6, 2),  # -x
        (1, 3, 7, 5),  # +x
        (0, 1, 5, 4),  # -y
        (2, 6, 7, 3),  # +y
        (0, 2, 3, 1),  # -z
        (4, 5, 7, 6),  # +z
    ]
    lines = [f"v {x} {y} {z}" for x, y, z in corners]
    for a, b, c, d in quads:
        lines += [f"f {a + 1} {b + 1} {c + 1}", f"f {a + 1} {c + 1} {d + 1}"]
    path.write_text("\n".join(lines) + "\n")
    return path.name


def media_scene(surfaces: list[dict], media: list[dict], materials: list[dict], **top) -> dict:
    """A diffuse floor seen from above and in front, with the given surfaces, media and
    materials (the floor's white and an orange diffuse are always there)."""
    scene = {
        "background": 0,
        "camera": {
            "transform": {"from": [0, 1.3, 2.6], "at": [0, 0.45, 0], "up": [0, 1, 0]},
            "vertical fov": 40,
            "resolution": [32, 32],
        },
        "integrator": {"type": "volpath", "max bounces": 8},
        "media": media,
        "materials": [WHITE, ORANGE, *materials],
        "surfaces": [
            {
                "type": "quad",
                "size": 6,
                "material": "white",
                "transform": {"rotate": [-90, 1, 0, 0]},
            },
            *surfaces,
        ],
    }
    scene.update(top)
    return scene


def quad_light(color, size, at, y=2.0) -> dict:
    """A downward-facing emissive quad at height y above ``at`` (x, z)."""
    return {
        "type": "quad",
        "size": size,
        "material": {"type": "emission", "color": color},
        "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [at[0], y, at[1]]}],
    }


def crosscheck(scene, pyrt_spp: int, mitsuba_spp: int, seed: int = 1, volpath: str = "volpath"):
    """Render a loaded scene with both and compare; as in test_mitsuba_crosscheck.py the
    comparison must be sharp enough to mean something (the whole image's standard error below
    1% of its mean)."""
    result = pyrt.render(scene, spp=pyrt_spp, seed=seed)
    assert result.stats.dropped_samples == 0
    images = render_mitsuba_seeds(
        scene, mitsuba_spp, range(seed, seed + MITSUBA_RENDERS), volpath=volpath
    )
    comparison = compare_images(result, images, blocks=4, alpha=ALPHA)
    image_mean = comparison.image_means[1]
    assert np.all(image_mean > 0.0), "the scene renders black: nothing is compared"
    too_noisy = comparison.image_sigma >= 0.01 * image_mean
    assert not np.any(too_noisy), f"too noisy to compare: {comparison.report()}"
    print(comparison.report())  # shown with pytest -s
    assert comparison.ok, comparison.report()
    return result, comparison


def rejects(result, images) -> None:
    """The negative control: pyrt's image against Mitsuba's of a perturbed scene must fail."""
    comparison = compare_images(result, images, blocks=4, alpha=ALPHA)
    print("negative control:", comparison.report())
    assert not comparison.ok, f"the perturbed scene was not rejected: {comparison.report()}"


def perturbed(scene, edit):
    scene = copy.deepcopy(scene)
    edit(scene)
    return scene


def mitsuba_seeds(seed: int = 1) -> range:
    return range(seed + 100, seed + 100 + MITSUBA_RENDERS)


# ---------------------------------------------------------------------------------------------
# Scenes


SMOKE = {
    "name": "smoke",
    "type": "homogeneous",
    "albedo": 0.8,
    "total": [0.5, 1.0, 2.0],
    "phase function": {"type": "hg", "g": 0.6},
}


def smoke_box_scene(directory) -> dict:
    """(a) Chromatic, forward-scattering smoke in a closed transparent box mesh, lit by a point
    light and a quad emitter."""
    box = write_box(directory / "smoke_box.obj", [-0.5, 0.02, -0.5], [0.5, 1.02, 0.5])
    shell = {"name": "shell", "type": "transparent", "interior medium": "smoke"}
    lights = [
        {"type": "point light", "power": 120, "transform": {"translate": [1.2, 1.6, 0.6]}},
        quad_light([6, 5, 4], 0.8, (-0.8, -0.6)),
    ]
    surface = {
        "type": "mesh",
        "filename": box,
        "material": "shell",
        "transform": {"rotate": [25, 0, 1, 0]},
    }
    return media_scene([surface, *lights], [SMOKE], [shell], background=[0.1, 0.1, 0.12])


MILK = {
    "name": "milk",
    "type": "homogeneous",
    "albedo": [0.95, 0.9, 0.8],
    "total": 4.0,
}


def glass_of_milk_scene() -> dict:
    """(b) A dielectric sphere filled with a dense scattering medium, on a floor under a
    quad light and a constant background: light reaches the medium only by refraction."""
    glass = {"name": "glass", "type": "dielectric", "ior": 1.5, "interior medium": "milk"}
    sphere = {
        "type": "sphere",
        "radius": 0.5,
        "material": "glass",
        "transform": {"translate": [0, 0.5, 0]},
    }
    return media_scene(
        [sphere, quad_light([5, 5, 5], 1.2, (0.4, 0.3))],
        [MILK],
        [glass],
        background=[0.3, 0.35, 0.4],
    )


FOG = {
    "name": "fog",
    "type": "homogeneous",
    "albedo": 0.7,
    "total": 0.3,
    "phase function": {"type": "hg", "g": -0.3},
}


def foggy_camera_scene() -> dict:
    """(c) The camera (and everything) in fog: a floor and an orange sphere lit by a point light
    of radius 0.2 and a quad emitter. (A point or spot light of radius 0 in a scattering medium
    gives next-event estimates of infinite variance, ~1/r^2 near the light, in both renderers:
    fireflies that a comparison by variances cannot bound.)"""
    sphere = {
        "type": "sphere",
        "radius": 0.4,
        "material": "orange",
        "transform": {"translate": [0.3, 0.4, -0.2]},
    }
    lights = [
        {
            "type": "point light",
            "power": [60, 50, 40],
            "radius": 0.2,
            "transform": {"translate": [-0.6, 2.2, 0.6]},
        },
        quad_light([3, 4, 6], 0.8, (1.0, -0.8), y=1.5),
    ]
    data = media_scene([sphere, *lights], [FOG], [])
    data["camera"]["medium"] = "fog"
    return data


OUTER = {
    "name": "outer",
    "type": "homogeneous",
    "albedo": 0.9,
    "total": 3.0,
    "phase function": {"type": "hg", "g": 0.3},
}
INNER = {"name": "inner", "type": "homogeneous", "albedo": [0.3, 0.6, 0.9], "total": 3.0}
HAZE = {"name": "haze", "type": "homogeneous", "albedo": 0.5, "total": 0.15}


def nested_media_scene() -> dict:
    """(d) A sphere of medium ``inner`` inside a sphere of medium ``outer`` (both transparent
    boundaries), off its centre, in a world of thin haze around the camera."""
    materials = [
        {"name": "outer shell", "type": "transparent", "interior medium": "outer"},
        {"name": "inner shell", "type": "transparent", "interior medium": "inner"},
    ]
    spheres = [
        {
            "type": "sphere",
            "radius": 0.6,
            "material": "outer shell",
            "transform": {"translate": [0, 0.6, 0]},
        },
        {
            "type": "sphere",
            "radius": 0.3,
            "material": "inner shell",
            "transform": {"translate": [0.2, 0.55, 0.15]},
        },
    ]
    lights = [
        {
            "type": "point light",
            "power": [50, 45, 40],
            "radius": 0.1,
            "transform": {"translate": [-1.0, 1.6, 0.8]},
        },
        quad_light([4, 4, 5], 0.8, (0.9, -0.5), y=1.8),
    ]
    data = media_scene([*spheres, *lights], [OUTER, INNER, HAZE], materials)
    data["integrator"]["max bounces"] = 6
    data["camera"]["medium"] = "haze"
    return data


def tinted_shell_scene() -> dict:
    """(e) A tinted transparent sphere without a medium over the floor, lit by a point light:
    the floor seen through it is tinted twice, its shadow once (next-event rays cross it)."""
    tinted = {"name": "tinted", "type": "transparent", "color": [0.9, 0.6, 0.3]}
    sphere = {
        "type": "sphere",
        "radius": 0.5,
        "material": "tinted",
        "transform": {"translate": [0, 0.5, 0]},
    }
    light = {"type": "point light", "power": 60, "transform": {"translate": [0.6, 2.2, 0.4]}}
    return media_scene([sphere, light], [], [tinted], background=[0.2, 0.2, 0.25])


def scaled_medium(index: int, sigma_t: float = 1.0, albedo: float = 1.0):
    """An edit of a loaded scene: medium ``index`` with sigma_t and the albedo scaled."""

    def edit(scene):
        m = scene.media[index]
        total = (m.sigma_a + m.sigma_s) * sigma_t
        m.sigma_s = m.sigma_s * sigma_t * albedo
        m.sigma_a = total - m.sigma_s

    return edit


def phase_g(index: int, g: float):
    def edit(scene):
        scene.media[index].g = g

    return edit


def reversed_channels(index: int):
    """Medium ``index`` with its red and blue coefficients swapped."""

    def edit(scene):
        m = scene.media[index]
        m.sigma_s, m.sigma_a = m.sigma_s[::-1].copy(), m.sigma_a[::-1].copy()

    return edit


def rejects_edited(result, scene, edit) -> None:
    rejects(result, render_mitsuba_seeds(perturbed(scene, edit), MITSUBA_SPP, mitsuba_seeds()))


# ---------------------------------------------------------------------------------------------
# Cross-checks, each with its negative controls

PYRT_SPP = 1024
MITSUBA_SPP = 128  # per render, MITSUBA_RENDERS renders


@pytest.mark.parametrize("volpath", ["volpath", "volpathmis"])
def test_chromatic_smoke_in_a_transparent_box_mesh(tmp_path, volpath):
    # Mitsuba's volpath follows one channel per path, volpathmis combines the channels by
    # spectral MIS (as pyrt's kernels do): different estimators of the same image
    scene = scene_from_dict(smoke_box_scene(tmp_path), tmp_path)
    result, _ = crosscheck(scene, PYRT_SPP, MITSUBA_SPP, volpath=volpath)
    if volpath == "volpath":
        rejects_edited(result, scene, reversed_channels(0))  # sigma_t [2, 1, 0.5]
        rejects_edited(result, scene, phase_g(0, 0.5))  # less forward scattering


def test_dielectric_sphere_filled_with_a_scattering_medium():
    scene = scene_from_dict(glass_of_milk_scene())
    result, _ = crosscheck(scene, PYRT_SPP, MITSUBA_SPP)
    rejects_edited(result, scene, scaled_medium(0, albedo=0.95))


def test_rough_dielectric_sphere_filled_with_a_scattering_medium():
    """Rough glass (GGX, alpha 0.3) around the milk: next-event estimation through the
    surface, from inside to the light outside and from outside into the milk, must see the
    far side's medium. Seeing the near side's (the milk for the whole shadow ray) made the
    image 3% darker, z -15.8 against Mitsuba."""
    data = glass_of_milk_scene()
    glass = next(m for m in data["materials"] if m["name"] == "glass")
    glass.update({"type": "rough dielectric", "alpha": 0.3})
    scene = scene_from_dict(data)
    result, _ = crosscheck(scene, PYRT_SPP, MITSUBA_SPP)
    rejects_edited(result, scene, scaled_medium(0, albedo=0.95))


def test_camera_inside_fog():
    scene = scene_from_dict(foggy_camera_scene())
    result, _ = crosscheck(scene, PYRT_SPP, MITSUBA_SPP)
    rejects_edited(result, scene, scaled_medium(0, albedo=0.97))


def test_nested_media_in_world_haze():
    scene = scene_from_dict(nested_media_scene())
    result, _ = crosscheck(scene, PYRT_SPP, MITSUBA_SPP)
    # shapes: 0 floor, 1 outer sphere, 2 inner sphere; the exporter's nesting gets a bound:
    # the inner sphere opening onto the haze (a boundary's exterior taken as the world medium)
    # or the outer sphere onto the inner medium (its centre lies in the inner sphere) is rejected
    naive = mitsuba_scene_dict(scene, MITSUBA_SPP)
    assert naive["shape_2"]["exterior"] is naive["shape_1"]["interior"]
    naive["shape_2"]["exterior"] = naive["sensor"]["medium"]
    rejects(result, render_scene_dict_seeds(naive, MITSUBA_SPP, mitsuba_seeds()))
    by_centre = mitsuba_scene_dict(scene, MITSUBA_SPP)
    assert by_centre["shape_1"]["exterior"] is by_centre["sensor"]["medium"]
    by_centre["shape_1"]["exterior"] = by_centre["shape_2"]["interior"]
    rejects(result, render_scene_dict_seeds(by_centre, MITSUBA_SPP // 8, mitsuba_seeds()))


@pytest.mark.parametrize("bounces", [1, 2])
def test_max_bounces_count_medium_scattering_not_null_crossings(bounces):
    # the nested spheres: a path crosses up to four null boundaries between scattering events;
    # Mitsuba counts medium and surface scattering, not null crossings, in max_depth
    data = nested_media_scene()
    data["integrator"]["max bounces"] = bounces
    scene = scene_from_dict(data)
    result, _ = crosscheck(scene, PYRT_SPP, MITSUBA_SPP)
    more = perturbed(scene, lambda s: setattr(s.integrator, "max_bounces", bounces + 1))
    rejects(result, render_mitsuba_seeds(more, MITSUBA_SPP // 4, mitsuba_seeds()))


def test_tinted_transparent_shell():
    scene = scene_from_dict(tinted_shell_scene())
    result, _ = crosscheck(scene, PYRT_SPP, MITSUBA_SPP)

    def darker_tint(s):
        s.materials[2].color = s.materials[2].color * 0.97

    rejects_edited(result, scene, darker_tint)


# ---------------------------------------------------------------------------------------------
# The export, without rendering


@pytest.fixture
def mi():
    import mitsuba

    mitsuba.set_variant("scalar_rgb")
    return mitsuba


def medium_parameters(mi, medium) -> tuple[np.ndarray, np.ndarray, str, float]:
    """sigma_t, albedo, the phase function's class and g of a Mitsuba homogeneous medium."""
    params = mi.traverse(medium)
    sigma_t = params["scale"] * np.array(params["sigma_t.value.value"], dtype=np.float64)
    albedo = np.array(params["albedo.value.value"], dtype=np.float64)
    phase = str(medium.phase_function()).split("[")[0]
    g = params["phase_function.g"] if "phase_function.g" in params.keys() else 0.0
    return sigma_t, albedo, phase, float(g)


def test_media_become_homogeneous_media(mi):
    data = nested_media_scene()  # shapes: floor, outer, inner, quad light, then "sparse"
    data["media"].append(
        {
            "name": "sparse",
            "type": "homogeneous",
            "albedo": 0.5,
            "total": [0, 1, 4],
            "real fraction": 0.5,
        }
    )
    data["materials"].append(
        {"name": "sparse shell", "type": "transparent", "interior medium": "sparse"}
    )
    data["surfaces"].append(
        {
            "type": "sphere",
            "radius": 0.2,
            "material": "sparse shell",
            "transform": {"translate": [-1.2, 0.3, 0]},
        }
    )
    scene = scene_from_dict(data)
    exported = mitsuba_scene_dict(scene, spp=1)
    cases = {
        "shape_1": ([3.0] * 3, [0.9] * 3, "HGPhaseFunction", 0.3),
        "shape_2": ([3.0] * 3, [0.3, 0.6, 0.9], "IsotropicPhaseFunction", 0.0),
        # the null half of "total" is dropped; no extinction, no albedo in the red channel
        "shape_4": ([0.0, 0.5, 2.0], [0.0, 0.5, 0.5], "IsotropicPhaseFunction", 0.0),
    }
    for key, (sigma_t, albedo, phase, g) in cases.items():
        got = medium_parameters(mi, exported[key]["interior"])
        np.testing.assert_allclose(got[0], sigma_t, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(got[1], albedo, rtol=1e-6, atol=1e-7)
        assert got[2:] == (phase, pytest.approx(g)), key
    haze = medium_parameters(mi, exported["sensor"]["medium"])
    np.testing.assert_allclose(haze[0], 0.15, rtol=1e-6)
    np.testing.assert_allclose(haze[1], 0.5, rtol=1e-6)
    assert exported["integrator"] == {"type": "volpath", "max_depth": 7, "rr_depth": 2}
    mis = mitsuba_scene_dict(scene, spp=1, volpath="volpathmis")["integrator"]
    assert mis == {"type": "volpathmis", "max_depth": 7, "rr_depth": 2}
    scene.integrator.russian_roulette = False
    assert mitsuba_scene_dict(scene, spp=1)["integrator"]["rr_depth"] == 2**31 - 1
    with pytest.raises(ValueError, match="volpath must be one of"):
        mitsuba_scene_dict(scene, spp=1, volpath="path")


def test_medium_boundaries_nest(mi, tmp_path):
    # the nested spheres: the outer opens onto the camera's haze, the inner onto the outer
    # medium; the floor, with no interior medium, has no medium interface
    exported = mitsuba_scene_dict(scene_from_dict(nested_media_scene()), spp=1)
    haze = exported["sensor"]["medium"]
    assert exported["shape_1"]["exterior"] is haze
    assert exported["shape_2"]["exterior"] is exported["shape_1"]["interior"]
    assert exported["shape_2"]["interior"] is not exported["shape_1"]["interior"]
    assert "interior" not in exported["shape_0"] and "exterior" not in exported["shape_0"]
    # a camera ray's free flight in the haze is not cut short at 10 scene extents
    assert exported["sensor"]["far_clip"] > 1e10 * exported["sensor"]["near_clip"]

    # a fog sphere and a diffuse sphere inside the smoke box mesh, which is inside a big
    # sphere of haze; no world medium
    data = smoke_box_scene(tmp_path)
    data["media"] += [FOG, HAZE]
    data["materials"] += [
        {"name": "fog shell", "type": "transparent", "interior medium": "fog"},
        {"name": "haze shell", "type": "dielectric", "ior": 1.3, "interior medium": "haze"},
    ]
    data["surfaces"] += [
        {
            "type": "sphere",
            "radius": 0.2,
            "material": "fog shell",
            "transform": {"translate": [0.1, 0.5, 0.0]},
        },
        {
            "type": "sphere",
            "radius": 0.1,
            "material": "orange",
            "transform": {"translate": [-0.2, 0.3, 0.1]},
        },
        {
            "type": "sphere",
            "radius": 1.5,
            "material": "haze shell",
            "transform": {"translate": [0.0, 0.5, 0.0]},
        },
    ]
    scene = scene_from_dict(data, tmp_path)
    exported = mitsuba_scene_dict(scene, spp=1)
    box = exported["mesh_0"]
    fog, diffuse, haze = (exported[f"shape_{i}"] for i in (2, 3, 4))
    assert "medium" not in exported["sensor"]
    assert "exterior" not in haze  # vacuum
    assert box.exterior_medium() is haze["interior"]
    assert fog["exterior"] is box.interior_medium()
    assert "interior" not in diffuse and "exterior" not in diffuse
    assert medium_parameters(mi, fog["interior"])[3] == pytest.approx(-0.3)


def test_transparent_boundaries(mi):
    scene = scene_from_dict(tinted_shell_scene())
    exported = mitsuba_scene_dict(scene, spp=1)
    assert exported["shape_1"]["bsdf"] == {
        "type": "thindielectric",
        "int_ior": 1.0,
        "ext_ior": 1.0,
        "specular_reflectance": {"type": "rgb", "value": [0.0, 0.0, 0.0]},
        "specular_transmittance": {"type": "rgb", "value": [0.9, 0.6, 0.3]},
    }
    scene.materials[2].color = np.ones(3)
    assert mitsuba_scene_dict(scene, spp=1)["shape_1"]["bsdf"] == {"type": "null"}
    scene.materials[2].color = np.array([1.0, 1.2, 1.0])
    with pytest.raises(ValueError, match="transparent.*tint above 1"):
        mitsuba_scene_dict(scene, spp=1)


def shell(radius: float, at, material: str = "outer shell") -> dict:
    return {
        "type": "sphere",
        "radius": radius,
        "material": material,
        "transform": {"translate": at},
    }


@pytest.mark.parametrize(
    "edit, words",
    [
        # two medium spheres that cross: the medium between them is not defined by nesting
        (lambda d: d["surfaces"].append(shell(0.5, [0.8, 0.6, 0])), "cross each other"),
        # a camera inside a medium sphere (pyrt's camera medium is the world's)
        (lambda d: d["surfaces"].append(shell(0.5, [0, 1.3, 2.6])), "camera is inside"),
        (lambda d: d.update(background=0.1), "background with a camera"),
        (
            lambda d: d["surfaces"].append({"type": "sun light", "irradiance": 1}),
            "sun light with a camera",
        ),
    ],
)
def test_media_without_a_mitsuba_equivalent_are_refused(edit, words):
    data = nested_media_scene()
    edit(data)
    with pytest.raises(ValueError, match=words):
        mitsuba_scene_dict(scene_from_dict(data), spp=1)
