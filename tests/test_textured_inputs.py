"""Textured inputs beyond colors: a dielectric's ``ior`` and an emission material's ``color``
(pyrt/materials.py, kernels/textures.cl textured_material, kernels/lights.cl
light_radiance_at and sampled_light_radiance)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pyrt
from pyrt import layout
from pyrt.flatten import flatten
from pyrt.image_io import write_exr
from tests.harness import parse_error, scene_from_dict


def render(scene: dict, directory: Path, spp: int, seed: int = 3) -> pyrt.RenderResult:
    path = directory / "scene.json"
    path.write_text(json.dumps(scene))
    return pyrt.render(pyrt.load_scene(path), spp=spp, seed=seed)


def head_on(material: dict, distance: float = 1.0, fov: float = 60.0) -> dict:
    """A quad "q" that fills the view exactly, facing the camera, under a uniform background of
    radiance 1; 16 x 16 pixels."""
    size = 2 * distance * np.tan(np.radians(fov / 2))
    return {
        "camera": {
            "transform": {"from": [0, 0, distance], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": fov,
            "resolution": [16, 16],
        },
        "background": 1.0,
        "integrator": {"type": "path tracer mis", "max bounces": 4},
        "materials": [material],
        "surfaces": [{"type": "quad", "size": size, "material": "q"}],
    }


def halves(directory: Path, left, right) -> dict:
    """An EXR of 2 x 1 texels (linear floats), read with closest interpolation: on a quad,
    whose uv is its generated x, y, the left half is `left` and the right half `right`."""
    write_exr(directory / "halves.exr", np.array([[left, right]], dtype=np.float32))
    return {"type": "image", "filename": "halves.exr", "interpolation": "closest"}


def fresnel_normal(n: float) -> float:
    return ((n - 1) / (n + 1)) ** 2


# --- ior -----------------------------------------------------------------------------------
def test_textured_ior_of_smooth_glass_against_the_closed_form(tmp_path: Path) -> None:
    """A glass quad seen head on (angles below 0.6 degrees) under a background of 1: a camera
    ray reflects with probability F (the background behind the camera, 1) or refracts into the
    glass, its radiance scaled by 1 / n^2, and escapes (1). So a pixel is F + (1 - F) / n^2 with
    the ior n of its half: 1.5 on the left, 2.5 on the right."""
    ior = halves(tmp_path, [1.5] * 3, [2.5] * 3)
    material = {"type": "dielectric", "name": "q", "ior": ior}
    scene = head_on(material, distance=100.0, fov=1.0)
    flat = flatten(scene_from_dict(scene, tmp_path))
    assert flat.materials["texture"][0][layout.TEXTURED_IOR] >= 0
    result = render(scene, tmp_path, 64)
    for columns, n in ((slice(0, 8), 1.5), (slice(8, 16), 2.5)):
        f = fresnel_normal(n)
        expected = f + (1 - f) / n**2
        mean = result.image[:, columns].mean()
        error = np.sqrt(result.variance_of_mean[:, columns].sum()) / result.image[:, columns].size
        assert abs(mean - expected) < 5 * error + 1e-4, (n, mean, expected, error)
    # the placeholder 1.5 everywhere would give the left value on the right too
    assert abs(result.image[:, 8:].mean() - result.image[:, :8].mean()) > 0.1


def test_textured_ior_of_one_makes_rough_glass_index_matched(tmp_path: Path) -> None:
    """Where a rough dielectric's textured ior is exactly 1 it neither reflects nor bends (as
    the loader makes a rough dielectric of ior 1): every pixel is the background, exactly."""
    ior = {"type": "checker", "color1": 1.0, "color2": 1.0}
    material = {"type": "rough dielectric", "name": "q", "roughness": 0.5, "ior": ior}
    scene = head_on(material)
    assert "HAS_MAT_THIN_DIELECTRIC" in flatten(scene_from_dict(scene, tmp_path)).flags
    image = render(scene, tmp_path, 8).image
    assert np.all(image == 1.0)


def test_textured_ior_on_rough_glass_follows_the_texture(tmp_path: Path) -> None:
    """A rough dielectric whose ior is a texture of the same value everywhere renders as the
    plain material of that ior, bit for bit (the value replaces the field, nothing else)."""
    plain = {"type": "rough dielectric", "name": "q", "roughness": 0.4, "ior": 1.7}
    textured = dict(plain, ior={"type": "checker", "color1": 1.7, "color2": 1.7})
    images = [render(head_on(m), tmp_path, 8).image for m in (plain, textured)]
    assert np.array_equal(images[0], images[1])


# --- emission ------------------------------------------------------------------------------
def test_textured_emission_seen_directly_is_the_texture(tmp_path: Path) -> None:
    """An emitting quad seen head on shows its texture: the left half one radiance, the right
    half another."""
    left, right = [2.0, 0.5, 0.25], [0.1, 1.0, 3.0]
    material = {"type": "emission", "name": "q", "color": halves(tmp_path, left, right)}
    image = render(head_on(material), tmp_path, 4).image
    assert np.allclose(image[:, :8], left, rtol=1e-6)
    assert np.allclose(image[:, 8:], right, rtol=1e-6)


LAMPS = {
    # the lamp's two halves meet at x = 0; each faces down (-y)
    "quad": {
        "type": "quad",
        "size": 2,
        "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 1, 0]}],
    },
    "triangles": None,  # two triangles with uvs, built below
    "sphere": {"type": "sphere", "radius": 0.4, "transform": {"translate": [0, 1.2, 0]}},
}


def lamp_triangles() -> list[dict]:
    """The quad lamp as two triangles in y = 1 with uvs (x + 1) / 2, (z + 1) / 2, wound so that
    they face down."""
    corners = np.array([[-1, 1, -1], [1, 1, -1], [1, 1, 1], [-1, 1, 1]], dtype=float)
    uvs = (corners[:, [0, 2]] + 1) / 2
    out = []
    for tri in ((0, 1, 2), (0, 2, 3)):
        out.append(
            {
                "type": "triangle",
                "positions": corners[list(tri)].tolist(),
                "uvs": uvs[list(tri)].tolist(),
            }
        )
    return out


def lit_by_a_textured_lamp(directory: Path, lamp: str, integrator: str) -> dict:
    """A diffuse floor (y = 0) lit by a lamp whose emission is a texture, one bounce, no
    background: what the floor shows is the lamp's light by next-event estimation alone
    (nee) or by BSDF rays alone (mats)."""
    texture = halves(directory, [4.0, 1.0, 0.5], [0.5, 2.0, 6.0])
    if lamp == "sphere":  # the sphere's uvs come from its direction: a checker in object space
        texture = {
            "type": "checker",
            "color1": [4.0, 1.0, 0.5],
            "color2": [0.5, 2.0, 6.0],
            "scale": 2.0,
            "vector": {"type": "coord", "coordinate": "object"},
        }
    surfaces = lamp_triangles() if lamp == "triangles" else [dict(LAMPS[lamp])]
    for s in surfaces:
        s["material"] = "lamp"
    floor = {
        "type": "quad",
        "size": 6,
        "material": "floor",
        "transform": {"rotate": [-90, 1, 0, 0]},
    }
    return {
        "camera": {
            "transform": {"from": [0, 0.4, 5], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 40,
            "resolution": [16, 16],
        },
        "background": 0.0,
        "integrator": {"type": integrator, "max bounces": 1},
        "materials": [
            {"type": "diffuse", "name": "floor", "color": 0.8},
            {"type": "emission", "name": "lamp", "color": texture},
        ],
        "surfaces": [floor, *surfaces],
    }


@pytest.mark.parametrize(
    "lamp, integrator",
    [
        ("quad", "path tracer nee"),
        ("triangles", "path tracer nee"),
        ("sphere", "path tracer nee"),
        ("quad", "volpath"),
    ],
)
def test_textured_emission_light_sampling_agrees_with_bsdf_sampling(
    tmp_path: Path, lamp: str, integrator: str
) -> None:
    """The floor lit by next-event estimation alone (or the volumetric path tracer's MIS of
    both) equals the floor lit by BSDF rays alone: the first evaluates the texture at the point
    that light sampling picks, the second where a ray hits the lamp. Compared on each quarter
    of the image, each channel, within 4.5 standard errors (from the renders' variances). Were
    light sampling to use the constant placeholder instead of the texture, the two would differ
    by many standard errors (checked by hand: all three nee cases fail so)."""
    data = lit_by_a_textured_lamp(tmp_path, lamp, integrator)
    assert "HAS_TEXTURED_EMISSION" in flatten(scene_from_dict(data, tmp_path)).flags
    nee = render(data, tmp_path, 256)
    mats = render(lit_by_a_textured_lamp(tmp_path, lamp, "path tracer mats"), tmp_path, 1024)
    checked = 0
    for rows in (slice(0, 8), slice(8, 16)):
        for columns in (slice(0, 8), slice(8, 16)):
            a, b = nee.image[rows, columns], mats.image[rows, columns]
            count = a.shape[0] * a.shape[1]
            var = (
                nee.variance_of_mean[rows, columns].sum(axis=(0, 1))
                + mats.variance_of_mean[rows, columns].sum(axis=(0, 1))
            ) / count**2
            diff = a.mean(axis=(0, 1)) - b.mean(axis=(0, 1))
            assert np.all(np.abs(diff) <= 4.5 * np.sqrt(var) + 1e-6), (
                lamp,
                integrator,
                diff,
                np.sqrt(var),
            )
            checked += int(np.any(a.mean(axis=(0, 1)) > 0.01))
    assert checked >= 2  # the lamp lights a good part of the floor


def test_textured_emission_bad_input(tmp_path: Path) -> None:
    scene = head_on({"type": "emission", "name": "q", "color": {"type": "gradient", "bogus": 1}})
    assert "bogus" in parse_error(scene, tmp_path)
    mixed = {
        "type": "mix",
        "name": "q",
        "a": {"type": "diffuse"},
        "b": {"type": "emission", "color": {"type": "checker"}},
    }
    message = parse_error(head_on(mixed), tmp_path)
    assert "materials[0].b" in message and "textured emission under a mix" in message
    glass = {"type": "dielectric", "name": "q", "ior": {"type": "constant", "value": -1}}
    message = parse_error(head_on(glass), tmp_path)
    assert "materials[0].ior" in message and "ior must be > 0" in message


# --- light path ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "output, expected", [("is camera ray", 1.0), ("is shadow ray", 0.0), ("ray depth", 0.0)]
)
def test_light_path_seen_directly(tmp_path: Path, output: str, expected: float) -> None:
    """An emitter whose color is a Light Path output, seen by camera rays: is camera ray 1,
    is shadow ray 0, ray depth 0."""
    material = {"type": "emission", "name": "q", "color": {"type": "light path", "output": output}}
    scene = head_on(material)
    scene["background"] = 0.0
    assert "HAS_TEX_LIGHT_PATH" in flatten(scene_from_dict(scene, tmp_path)).flags
    assert np.all(render(scene, tmp_path, 4).image == expected)


@pytest.mark.parametrize(
    "output, integrator, as_plain",
    [
        # Cycles evaluates an emitter for next-event estimation with its emission flag alone
        # (no shadow ray), one bounce further than its vertex (checked against Cycles 5.0.1:
        # its floor lit by such a lamp is black for is shadow ray)
        ("is shadow ray", "path tracer nee", False),
        ("is shadow ray", "path tracer mats", False),  # a BSDF ray from the floor: 0
        ("ray depth", "path tracer nee", True),  # the floor's vertex (0) + 1
        ("ray depth", "path tracer mats", True),  # the floor's BSDF ray, depth 1: 1
        ("ray depth", "volpath", True),  # both strategies see 1
        ("is camera ray", "path tracer nee", False),
        ("is camera ray", "path tracer mats", False),
        ("is camera ray", "volpath", False),  # its BSDF rays of depth 1 and shadow rays
    ],
)
def test_light_path_on_a_lamp(tmp_path: Path, output: str, integrator: str, as_plain: bool) -> None:
    """A floor lit by a lamp whose emission is a Light Path output, seen from above (the lamp
    shows its back, which emits nothing): where the output is 1 for the rays that light the
    floor, the image is the plain lamp of radiance 1's bit for bit, else black."""

    def scene(color) -> dict:
        data = lit_by_a_textured_lamp(tmp_path, "quad", integrator)
        data["camera"]["transform"] = {"from": [0, 3, 4], "at": [0, 0, 0], "up": [0, 1, 0]}
        data["materials"][1]["color"] = color
        return data

    image = render(scene({"type": "light path", "output": output}), tmp_path, 16).image
    plain = render(scene(1.0), tmp_path, 16).image
    assert plain.mean() > 0.01
    if as_plain:
        assert np.array_equal(image, plain)
    else:
        assert np.all(image == 0.0)


def test_light_path_bad_input(tmp_path: Path) -> None:
    lamp = {
        "type": "emission",
        "name": "q",
        "color": {"type": "light path", "output": "portal depth"},
    }
    message = parse_error(head_on(lamp), tmp_path)
    assert "materials[0].color.output" in message
    assert "'portal depth' is not supported yet (supported: is camera ray, is shadow ray" in message
    lamp["color"]["output"] = "is sunny"
    assert "the light path output 'is sunny' is unknown" in parse_error(head_on(lamp), tmp_path)


KINDS = (
    "is diffuse ray",
    "is glossy ray",
    "is singular ray",
    "is reflection ray",
    "is transmission ray",
    "is volume scatter ray",
)
DEPTHS = ("diffuse depth", "glossy depth", "transmission depth", "transparent depth")


@pytest.mark.parametrize(
    "floor, integrator, ones",
    [
        # BSDF rays off a diffuse floor are diffuse reflection rays, after one diffuse bounce
        (
            {"type": "diffuse", "color": 0.8},
            "path tracer mats",
            {"is diffuse ray", "is reflection ray", "diffuse depth"},
        ),
        # a phong lobe is glossy; a mirror's delta lobe glossy and singular
        (
            {"type": "phong", "exponent": 30},
            "path tracer mats",
            {"is glossy ray", "is reflection ray", "glossy depth"},
        ),
        (
            {"type": "metal", "color": 0.9, "roughness": 0.0},
            "path tracer mats",
            {"is glossy ray", "is singular ray", "is reflection ray", "glossy depth"},
        ),
        # next-event estimation evaluates the emitter with no ray kind (Cycles' emission flag)
        # and the vertex's bounce counts (none before the floor)
        ({"type": "diffuse", "color": 0.8}, "path tracer nee", set()),
    ],
)
def test_light_path_ray_kinds_on_a_lamp(
    tmp_path: Path, floor: dict, integrator: str, ones: set
) -> None:
    """A floor lit by a lamp whose emission is one of the Light Path node's ray kinds or depths
    by kind: where the output is 1 for the rays that light the floor, the image is the plain
    lamp of radiance 1's bit for bit, else (0) black (as test_light_path_on_a_lamp)."""

    def scene(color) -> dict:
        data = lit_by_a_textured_lamp(tmp_path, "quad", integrator)
        data["camera"]["transform"] = {"from": [0, 3, 4], "at": [0, 0, 0], "up": [0, 1, 0]}
        data["materials"][0] = dict(floor, name="floor")
        data["materials"][1]["color"] = color
        return data

    plain = render(scene(1.0), tmp_path, 16).image
    assert plain.mean() > 0.002
    for kind in KINDS + DEPTHS:
        image = render(scene({"type": "light path", "output": kind}), tmp_path, 16).image
        if kind in ones:
            assert np.array_equal(image, plain), kind
        else:
            assert np.all(image == 0.0), kind


@pytest.mark.parametrize("integrator", ["path tracer mats", "volpath"])
def test_light_path_ray_kinds_through_glass(tmp_path: Path, integrator: str) -> None:
    """A lamp facing the camera seen through a thin glass pane (whose delta lobes reflect
    toward the black background or pass straight on): the rays that reach the lamp are
    singular, glossy transmission rays after one transmission, so those three kinds and the
    transmission depth render the plain lamp's image bit for bit and the others black (a
    transmission is no glossy bounce in Cycles' counts). Seen without the pane (camera rays)
    every kind and depth is 0."""

    def scene(color, pane: bool = True) -> dict:
        surfaces = [{"type": "quad", "size": 2, "material": "lamp"}]
        if pane:
            pane_quad = {"type": "quad", "size": 3, "material": "pane"}
            surfaces.append(dict(pane_quad, transform={"translate": [0, 0, 1]}))
        return {
            "camera": {
                "transform": {"from": [0, 0, 3], "at": [0, 0, 0], "up": [0, 1, 0]},
                "vertical fov": 30,
                "resolution": [16, 16],
            },
            "background": 0.0,
            "integrator": {"type": integrator, "max bounces": 4},
            "materials": [
                {"type": "thin dielectric", "name": "pane", "ior": 1.5},
                {"type": "emission", "name": "lamp", "color": color},
            ],
            "surfaces": surfaces,
        }

    plain = render(scene(1.0), tmp_path, 8).image
    assert plain.mean() > 0.1
    ones = {"is glossy ray", "is singular ray", "is transmission ray", "transmission depth"}
    for kind in KINDS + DEPTHS:
        color = {"type": "light path", "output": kind}
        image = render(scene(color), tmp_path, 8).image
        if kind in ones:
            assert np.array_equal(image, plain), kind
        else:
            assert np.all(image == 0.0), kind
        assert np.all(render(scene(color, pane=False), tmp_path, 2).image == 0.0), kind


@pytest.mark.parametrize("albedo", [0.0, 0.9])
def test_light_path_volume_scatter_ray(tmp_path: Path, albedo: float) -> None:
    """A lamp seen through a sphere of medium (a transparent boundary) whose emission is a ray
    kind, in the volumetric path tracer: the rays that reach it after scattering in the medium
    are volume scatter rays and nothing else, the camera rays through the boundary none (it
    keeps their kind), next-event estimation none. So every other kind renders black, and
    volume scatter too where the medium only absorbs (albedo 0), but not where it scatters."""

    def scene(color) -> dict:
        return {
            "camera": {
                "transform": {"from": [0, 0, 4], "at": [0, 0, 0], "up": [0, 1, 0]},
                "vertical fov": 40,
                "resolution": [16, 16],
            },
            "background": 0.0,
            "integrator": {"type": "volpath", "max bounces": 4},
            "media": [{"name": "m", "type": "homogeneous", "albedo": albedo, "total": 1.0}],
            "materials": [
                {"name": "shell", "type": "transparent", "interior medium": "m"},
                {"type": "emission", "name": "lamp", "color": color},
            ],
            "surfaces": [
                {"type": "sphere", "radius": 1, "material": "shell"},
                {
                    "type": "quad",
                    "size": 4,
                    "material": "lamp",
                    "transform": {"translate": [0, 0, -2]},
                },
            ],
        }

    assert render(scene(1.0), tmp_path, 8).image.mean() > 0.05
    for kind in KINDS:
        image = render(scene({"type": "light path", "output": kind}), tmp_path, 8).image
        if kind == "is volume scatter ray" and albedo > 0:
            assert np.count_nonzero(image[..., 0]) > 16, kind  # of 256 pixels
        else:
            assert np.all(image == 0.0), kind


def test_light_path_ray_length_seen_directly(tmp_path: Path) -> None:
    """An emitter whose color is the ray length, seen head on from distance 100 through a
    field of view of 1 degree: every camera ray's length is 100 / cos(its angle to the axis),
    so every pixel lies between 100 and 100 / cos of the corner's angle, and the corner pixels
    above the centre ones (the closed form's ordering); were it the depth or a constant, not."""
    material = {
        "type": "emission",
        "name": "q",
        "color": {"type": "light path", "output": "ray length"},
    }
    scene = head_on(material, distance=100.0, fov=1.0)
    scene["background"] = 0.0
    image = render(scene, tmp_path, 4).image
    corner = np.arctan(np.sqrt(2) * np.tan(np.radians(0.5)))
    assert np.all(image >= 100.0 * (1 - 1e-6))
    assert np.all(image <= 100.0 / np.cos(corner) * (1 + 1e-6))
    # a pixel next to a corner against one next to the centre: 100 / cos of about 0.66 and
    # 0.04 degrees, 6.6e-3 apart
    assert image[0, 0].mean() - image[8, 8].mean() > 5e-3


@pytest.mark.parametrize("integrator", ["path tracer nee", "volpath"])
def test_light_path_ray_length_light_sampling_agrees_with_bsdf_sampling(
    tmp_path: Path, integrator: str
) -> None:
    """A lamp whose radiance is the ray length, seen from above (its back, which emits
    nothing): the floor it lights by next-event estimation (the distance from the floor to the
    sampled point) equals the floor lit by BSDF rays (the ray's length to where it hits the
    lamp), on the whole image and on each half within 4.5 standard errors (from the renders'
    variances; a 5% error in the sampled length, tried by hand, fails by 6.7 and 8.7)."""
    length = {"type": "light path", "output": "ray length"}

    def scene(integrator: str) -> dict:
        data = lit_by_a_textured_lamp(tmp_path, "quad", integrator)
        data["camera"]["transform"] = {"from": [0, 3, 4], "at": [0, 0, 0], "up": [0, 1, 0]}
        data["materials"][1]["color"] = length
        return data

    nee = render(scene(integrator), tmp_path, 256)
    mats = render(scene("path tracer mats"), tmp_path, 1024)
    for region in (
        (slice(None), slice(None)),
        (slice(0, 8), slice(None)),
        (slice(8, 16), slice(None)),
    ):
        a, b = nee.image[region][..., 0], mats.image[region][..., 0]
        var = (
            nee.variance_of_mean[region][..., 0].sum() + mats.variance_of_mean[region][..., 0].sum()
        ) / a.size**2
        diff = a.mean() - b.mean()
        assert abs(diff) <= 4.5 * np.sqrt(var), (region, diff, np.sqrt(var))
    assert nee.image.mean() > 0.01


def test_light_path_transparent_depth(tmp_path: Path) -> None:
    """The transparent depth counts the transparent surfaces a ray passed: a lamp seen head on
    through one pane has radiance 1 (the plain lamp's image bit for bit), through two 2 (twice
    it, exactly). A shadow ray counts those it passed before, on top of its vertex's: the floor
    under a sun through two panes tinted 0.5 + the transparent depth is the image of the
    constant tints 0.5 (the lower pane, passed first) and 1.5, bit for bit."""

    def through(panes: int, color) -> dict:
        scene = head_on({"type": "emission", "name": "q", "color": color})
        scene["background"] = 0.0
        scene["materials"].append({"type": "transparent", "name": "pane"})
        for k in range(panes):
            pane = {"type": "quad", "size": 4, "material": "pane"}
            scene["surfaces"].append(dict(pane, transform={"translate": [0, 0, 0.2 + 0.2 * k]}))
        scene["integrator"] = {"type": "volpath", "max bounces": 4}
        return scene

    depth = {"type": "light path", "output": "transparent depth"}
    plain = render(through(1, 1.0), tmp_path, 2).image
    assert np.all(plain == 1.0)
    assert np.array_equal(render(through(1, depth), tmp_path, 2).image, plain)
    assert np.array_equal(render(through(2, depth), tmp_path, 2).image, 2 * plain)

    def two_panes(lower, upper) -> dict:
        scene = under_a_tinted_pane(lower)
        scene["materials"].append({"type": "transparent", "name": "upper", "color": upper})
        scene["surfaces"].append(
            dict(
                scene["surfaces"][1],
                material="upper",
                transform=[{"rotate": [90, 1, 0, 0]}, {"translate": [0, 3, 0]}],
            )
        )
        return scene

    tint = {"type": "math", "operation": "add", "a": depth, "b": 0.5}
    textured = render(two_panes(tint, tint), tmp_path, 4).image
    constants = render(two_panes(0.5, 1.5), tmp_path, 4).image
    assert np.array_equal(textured, constants)
    assert np.allclose(constants, 0.75 * 1.6 / np.pi, rtol=1e-4)


def test_light_path_on_the_background_and_in_shadow_rays(tmp_path: Path) -> None:
    """Cycles evaluates the background one bounce further than the escaping ray (measured with
    Cycles 5.0.1: a world of strength ray depth + 0.25 seen by camera rays renders 1.25), a
    camera ray's still a camera ray: ray depth and is camera ray give 1 there. A shadow ray
    passing a transparent pane is a shadow ray, one bounce further than its vertex: the floor
    under a sun through a pane tinted by is shadow ray or ray depth (1 for the shadow rays; the
    floor's BSDF rays that pass the pane see 0 but escape into black) is the constant tint 1's
    image bit for bit, and through a pane tinted by is camera ray black."""
    for output in ("ray depth", "is camera ray"):
        scene = head_on({"type": "emission", "name": "q", "color": 0.0})
        scene["surfaces"] = []
        scene["background"] = {"type": "light path", "output": output}
        assert np.all(render(scene, tmp_path, 2).image == 1.0), output
    lit = render(under_a_tinted_pane(1.0), tmp_path, 4).image
    assert lit.mean() > 0.1
    for output in ("is shadow ray", "ray depth"):
        tint = {"type": "light path", "output": output}
        assert np.array_equal(render(under_a_tinted_pane(tint), tmp_path, 4).image, lit), output
    tint = {"type": "light path", "output": "is camera ray"}
    assert np.all(render(under_a_tinted_pane(tint), tmp_path, 4).image == 0.0)


# --- transparent tints ---------------------------------------------------------------------
def under_a_tinted_pane(tint, factor=None) -> dict:
    """A diffuse floor (y = 0) seen straight down from y = 1, lit by a sun straight down (a
    delta light) through a transparent pane at y = 2 tinted `tint`; where `factor` is given,
    the pane is a mix of a black diffuse (which blocks light) and the transparent, b's weight
    `factor`. One bounce and a black background: every pixel is next-event estimation alone,
    (0.8 / pi) x 2 x what the pane passes, the same number in every sample."""
    pane = {"type": "transparent", "name": "pane", "color": tint}
    if factor is not None:
        pane = {
            "type": "mix",
            "name": "pane",
            "factor": factor,
            "a": {"type": "diffuse", "color": 0.0},
            "b": {"type": "transparent", "color": tint},
        }
    return {
        "camera": {
            "transform": {"from": [0, 1, 0], "at": [0, 0, 0], "up": [0, 0, -1]},
            "vertical fov": 60,
            "resolution": [16, 16],
        },
        "background": 0.0,
        "integrator": {"type": "volpath", "max bounces": 1},
        "materials": [{"type": "diffuse", "name": "floor", "color": 0.8}, pane],
        "surfaces": [
            {
                "type": "quad",
                "size": 8,
                "material": "floor",
                "transform": {"rotate": [-90, 1, 0, 0]},
            },
            {
                "type": "quad",
                "size": 8,
                "material": "pane",
                "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 2, 0]}],
            },
            {
                "type": "sun light",
                "irradiance": 2.0,
                "transform": {"from": [0, 1, 0], "at": [0, 0, 0], "up": [0, 0, -1]},
            },
        ],
    }


def test_textured_transparent_tint_of_one_value_is_the_constant_tint(tmp_path: Path) -> None:
    """A pane whose tint is a texture of one value everywhere renders as the pane of that
    constant tint, bit for bit, both where camera rays pass it (head on, background 1: the
    tint itself) and where shadow rays do (the floor under the sun)."""
    tint = [0.7, 0.4, 0.2]
    textured = {"type": "checker", "color1": tint, "color2": tint}
    head = {"type": "transparent", "name": "q"}
    images = [render(head_on(dict(head, color=c)), tmp_path, 4).image for c in (tint, textured)]
    assert np.array_equal(images[0], images[1])
    assert np.allclose(images[0], tint, rtol=1e-6)
    flat = flatten(scene_from_dict(under_a_tinted_pane(textured), tmp_path))
    assert flat.materials["texture"][1][layout.TEXTURED_COLOR] >= 0
    floors = [render(under_a_tinted_pane(c), tmp_path, 4).image for c in (tint, textured)]
    assert np.array_equal(floors[0], floors[1])
    assert np.allclose(floors[0], np.multiply(tint, 1.6 / np.pi), rtol=1e-4)


def test_textured_transparent_tint_region_by_region(tmp_path: Path) -> None:
    """A pane whose tint is one color on its x < 0 half and another on x > 0: seen head on
    (camera rays pass it) each half of the image is its tint exactly; under it, the floor's
    x < 0 half (lit by shadow rays through the first) is the image of the pane of the first
    constant tint, bit for bit, and the x > 0 half that of the second."""
    left, right = [0.9, 0.5, 0.1], [0.2, 0.6, 1.0]
    texture = halves(tmp_path, left, right)
    image = render(head_on({"type": "transparent", "name": "q", "color": texture}), tmp_path, 4)
    assert np.allclose(image.image[:, :8], left, rtol=1e-6)
    assert np.allclose(image.image[:, 8:], right, rtol=1e-6)
    floor = render(under_a_tinted_pane(texture), tmp_path, 4).image
    constants = [render(under_a_tinted_pane(c), tmp_path, 4).image for c in (left, right)]
    # the camera looks down with up -z: image columns run along +x, so x < 0 is the left half
    assert np.array_equal(floor[:, :8], constants[0][:, :8])
    assert np.array_equal(floor[:, 8:], constants[1][:, 8:])
    assert np.allclose(constants[0], np.multiply(left, 1.6 / np.pi), rtol=1e-4)


def test_textured_mix_factor_over_a_transparent_leaf_in_shadow_rays(tmp_path: Path) -> None:
    """A mix of an opaque black and a transparent leaf whose factor (the transparent's weight)
    is a texture, 0.25 on the x < 0 half and 0.75 on x > 0: the shadow rays through it pass
    that fraction, so each half of the floor is the image of the pane of that constant factor,
    bit for bit (pyrt rejected a textured factor over a transparent leaf before)."""
    texture = halves(tmp_path, [0.25] * 3, [0.75] * 3)
    floor = render(under_a_tinted_pane(1.0, factor=texture), tmp_path, 4).image
    constants = [
        render(under_a_tinted_pane(1.0, factor=f), tmp_path, 4).image for f in (0.25, 0.75)
    ]
    assert np.array_equal(floor[:, :8], constants[0][:, :8])
    assert np.array_equal(floor[:, 8:], constants[1][:, 8:])
    assert np.allclose(constants[1], 0.75 * 1.6 / np.pi, rtol=1e-4)
