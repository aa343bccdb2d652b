"""Normal and bump maps (pyrt/materials.py ``normal map`` and ``bump map``, kernels/path.cl
perturbed_normal): renders of a diffuse quad or triangle under a sun light against the closed
form albedo / pi * E * max(0, n'.l), with n' the map's normal; flat maps and strength 0 change
nothing; the guard against normals that mirror below the surface; bad input."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import pyrt
from pyrt.flatten import flatten
from tests.harness import parse_error, scene_from_dict

ALBEDO = 0.5
IRRADIANCE = 2.0
SUN = np.array([0.5, 0.3, 1.0]) / np.linalg.norm([0.5, 0.3, 1.0])  # toward the sun


def sun_scene(material: dict, surface: dict | None = None, **integrator) -> dict:
    """A surface in z = 0 filling the view (30 degrees) of a camera at z = 1 looking down -z,
    lit by a sun of irradiance IRRADIANCE from SUN; black background, one bounce: each pixel
    is the next-event estimate of the delta light alone, albedo / pi E max(0, n'.l), exactly."""
    if surface is None:
        surface = {"type": "quad", "size": 4, "material": "q"}
    return {
        "camera": {
            "transform": {"from": [0, 0, 1], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 30,
            "resolution": [8, 8],
        },
        "background": 0,
        "integrator": {"type": "path tracer mis", "max bounces": 1, **integrator},
        "materials": [material],
        "surfaces": [
            surface,
            {
                "type": "sun light",
                "irradiance": IRRADIANCE,
                "transform": {"from": SUN.tolist(), "at": [0, 0, 0], "up": [0, 1, 0]},
            },
        ],
    }


def render(scene: dict, directory: Path, spp: int = 1) -> np.ndarray:
    path = directory / "scene.json"
    path.write_text(json.dumps(scene))
    return pyrt.render(pyrt.load_scene(path), spp=spp, seed=1).image


def expected(normal) -> float:
    n = np.asarray(normal, dtype=np.float64)
    return ALBEDO / math.pi * IRRADIANCE * max(0.0, float(np.dot(n / np.linalg.norm(n), SUN)))


def diffuse(name: str = "") -> dict:
    return {"type": "diffuse", "color": ALBEDO, **({"name": name} if name else {})}


def normal_map(normals, strength: float = 1.0, nested: dict | str | None = None) -> dict:
    return {
        "type": "normal map",
        "name": "q",
        "normals": normals,
        "strength": strength,
        "nested": diffuse() if nested is None else nested,
    }


def encode(n) -> list[float]:
    """The tangent-space color of unit normal n: (n + 1) / 2."""
    n = np.asarray(n, dtype=np.float64)
    return ((n / np.linalg.norm(n) + 1.0) / 2.0).tolist()


def textured(color: list[float]) -> dict:
    """color through the texture code (a checker of one color is no constant)."""
    return {"type": "checker", "color1": color, "color2": color}


# tilted 15 degrees: no view of the camera mirrors below the surface about it (the guard,
# valid_reflection_normal, would bend it; test_no_reflection_below_the_surface)
TILTED = np.array([math.sin(math.radians(15)), -0.05, math.cos(math.radians(15))])
TILTED /= np.linalg.norm(TILTED)


def blend(n_map, strength: float) -> np.ndarray:
    """Blender's Normal Map strength: normalize(n + s (n_map - n)), n = +z here."""
    n = np.array([0.0, 0.0, 1.0])
    out = n + strength * (np.asarray(n_map) / np.linalg.norm(n_map) - n)
    return out / np.linalg.norm(out)


# --- flat maps and strength 0 --------------------------------------------------------------
def test_flat_normal_map_changes_nothing(tmp_path: Path) -> None:
    flat = [0.5, 0.5, 1.0]
    plain = sun_scene(diffuse("q"))
    plain["background"] = 0.7  # BSDF-sampled rays find it: the frame matters there too
    want = render(plain, tmp_path, spp=4)
    constant = dict(plain, materials=[normal_map(flat)])
    assert "HAS_NORMAL_MAPS" not in flatten(scene_from_dict(constant, tmp_path)).flags
    assert np.array_equal(render(constant, tmp_path, spp=4), want)
    kernel = dict(plain, materials=[normal_map(textured(flat))])
    assert "HAS_NORMAL_MAPS" in flatten(scene_from_dict(kernel, tmp_path)).flags
    got = render(kernel, tmp_path, spp=4)
    np.testing.assert_allclose(got, want, rtol=2e-6, atol=1e-7)


def test_strength_zero_changes_nothing(tmp_path: Path) -> None:
    want = render(sun_scene(diffuse("q")), tmp_path)
    folded = sun_scene(normal_map(encode(TILTED), strength=0.0))
    assert "HAS_NORMAL_MAPS" not in flatten(scene_from_dict(folded, tmp_path)).flags
    assert np.array_equal(render(folded, tmp_path), want)
    zero = {"type": "checker", "color1": 0.0, "color2": 0.0}  # a textured strength of 0
    kernel = sun_scene(dict(normal_map(encode(TILTED)), strength=zero))
    np.testing.assert_allclose(render(kernel, tmp_path), want, rtol=2e-6)
    bump = sun_scene(bump_map(ramp_image(tmp_path), strength=0.0))
    assert np.array_equal(render(bump, tmp_path), want)


# --- tilted normal maps against the closed form --------------------------------------------
@pytest.mark.parametrize("strength", [1.0, 0.5, 2.0])
@pytest.mark.parametrize("via_texture", [False, True])
def test_tilted_normal_map_closed_form(tmp_path: Path, strength: float, via_texture: bool) -> None:
    """The quad's tangent is dP/du = world x, its bitangent world y: the color's tangent-space
    normal is TILTED in world space, blended with +z by the strength."""
    color = encode(TILTED)
    image = render(
        sun_scene(normal_map(textured(color) if via_texture else color, strength)), tmp_path
    )
    n_map = 2.0 * np.asarray(color, dtype=np.float32).astype(np.float64) - 1.0
    np.testing.assert_allclose(image, expected(blend(n_map, strength)), rtol=3e-6)


@pytest.mark.parametrize("integrator", ["volpath", "path tracer nee"])
def test_normal_map_in_every_integrator(tmp_path: Path, integrator: str) -> None:
    scene = sun_scene(normal_map(encode(TILTED)))
    scene["integrator"]["type"] = integrator
    np.testing.assert_allclose(render(scene, tmp_path), expected(TILTED), rtol=3e-6)


def test_normal_map_around_a_mix(tmp_path: Path) -> None:
    """A map around a mix maps each leaf; the wrapper's name is the material's."""
    mix = {"type": "mix", "factor": 0.3, "a": diffuse(), "b": diffuse()}
    image = render(sun_scene(normal_map(encode(TILTED), nested=mix)), tmp_path, spp=4)
    np.testing.assert_allclose(image, expected(TILTED), rtol=3e-6)


@pytest.mark.parametrize("mirrored", [False, True])
def test_tangents_from_triangle_uvs(tmp_path: Path, mirrored: bool) -> None:
    """A triangle whose u runs along world y (and v along -x, or +x when mirrored): the map's
    tangent is world y, its bitangent -x (+x mirrored: MikkTSpace's sign)."""
    sign = -1.0 if mirrored else 1.0
    triangle = {
        "type": "triangle",
        "positions": [[-5, -5, 0], [5, -5, 0], [0, 5, 0]],
        # uv = (y, -x) (or (y, x)) up to a shift
        "uvs": [[-5, 5 * sign], [-5, -5 * sign], [5, 0]],
        "material": "q",
    }
    m = np.array([0.4, 0.25, 0.88])
    m /= np.linalg.norm(m)
    image = render(sun_scene(normal_map(encode(m)), triangle), tmp_path)
    world = np.array([-sign * m[1], m[0], m[2]])  # m.x along +y, m.y along -x (mirrored: +x)
    np.testing.assert_allclose(image, expected(world), rtol=3e-6)


# --- bump maps ------------------------------------------------------------------------------
def ramp_image(directory: Path) -> dict:
    """H = 2 u - 1/2 for u in [1/4, 3/4]: two raw texels 0 and 1, linear, clamped."""
    rgba = np.array([[[0, 0, 0, 255], [255, 255, 255, 255]]], dtype=np.uint8)
    Image.fromarray(rgba, "RGBA").save(directory / "ramp.png")
    return {
        "type": "image",
        "filename": "ramp.png",
        "raw": True,
        "interpolation": "linear",
        "extension": "CLAMP",
    }


def bump_map(height, strength=1.0, distance=0.3, invert: bool = False) -> dict:
    return {
        "type": "bump map",
        "name": "q",
        "height": height,
        "strength": strength,
        "distance": distance,
        "invert": invert,
        "nested": diffuse(),
    }


@pytest.mark.parametrize(("strength", "invert"), [(1.0, False), (1.0, True), (0.6, False)])
def test_bump_of_a_linear_ramp(tmp_path: Path, strength: float, invert: bool) -> None:
    """Quad of size S = 4 (u = x / S + 1/2), H = 2 u - 1/2 in the middle half: the surface
    gradient is g = (2 / S, 0, 0), Blender's n_bump = normalize(n - d g), tilted by atan(2 d /
    S) toward -x (+x inverted), blended with n by the strength."""
    d = 0.3
    image = render(sun_scene(bump_map(ramp_image(tmp_path), strength, d, invert)), tmp_path)
    sign = -1.0 if invert else 1.0
    bumped = np.array([-sign * d * 2.0 / 4.0, 0.0, 1.0])
    bumped /= np.linalg.norm(bumped)
    n = strength * bumped + (1.0 - strength) * np.array([0.0, 0.0, 1.0])
    tilt = math.degrees(math.atan(2 * d / 4))
    assert abs(tilt - math.degrees(math.acos(bumped[2]))) < 1e-9  # the closed-form angle
    # the camera sees |x| < tan(15 deg) sqrt(2) = 0.38 < S / 4 = 1: all of it on the ramp
    np.testing.assert_allclose(image, expected(n), rtol=2e-4)


def test_bump_on_triangle_uvs(tmp_path: Path) -> None:
    """The ramp in a triangle's uvs (u = x / 4 + 1/2): the same tilt as on the quad."""
    triangle = {
        "type": "triangle",
        "positions": [[-5, -5, 0], [5, -5, 0], [0, 5, 0]],
        "uvs": [[-0.75, 0], [1.75, 0], [0.5, 1]],
        "material": "q",
    }
    image = render(sun_scene(bump_map(ramp_image(tmp_path)), triangle), tmp_path)
    np.testing.assert_allclose(image, expected([-0.3 * 2.0 / 4.0, 0.0, 1.0]), rtol=2e-4)


# --- the guard against normals that mirror below the surface -------------------------------
def test_no_reflection_below_the_surface(tmp_path: Path) -> None:
    """A mirror whose map tilts the normal by 87 degrees: seen head on, the reflection about
    it would point below the surface (black). valid_reflection_normal bends the normal until
    the reflection leaves the surface, so every pixel sees the white background."""
    m = [math.sin(math.radians(87)), 0.0, math.cos(math.radians(87))]
    mirror = {"type": "conductor"}
    scene = sun_scene(normal_map(encode(m), nested=mirror))
    scene["background"] = 1.0
    image = render(scene, tmp_path)
    np.testing.assert_allclose(image, 1.0, rtol=1e-6)


# --- bad input -------------------------------------------------------------------------------


def test_bad_input(tmp_path: Path) -> None:
    no_nested = normal_map(encode(TILTED))
    del no_nested["nested"]
    message = parse_error(sun_scene(no_nested), tmp_path)
    assert "materials[0]" in message and "'nested'" in message
    unknown = dict(bump_map(0.5), heigth=0.2)
    assert "materials[0].heigth" in parse_error(sun_scene(unknown), tmp_path)
    negative = normal_map(encode(TILTED), strength=-1.0)
    assert "materials[0].strength" in parse_error(sun_scene(negative), tmp_path)
    no_height = bump_map(0.5)
    del no_height["height"]
    assert "'height'" in parse_error(sun_scene(no_height), tmp_path)
    double = normal_map(encode(TILTED), nested=normal_map(encode(TILTED)))
    del double["nested"]["name"]
    assert "materials[0].nested" in parse_error(sun_scene(double), tmp_path)
