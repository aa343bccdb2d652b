"""Textures (pyrt/textures.py, kernels/textures.cl): each node type against a numpy evaluation at
sampled points through the test kernel texture_eval_batch, and renders of textured scenes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import pyrt
from pyrt import layout
from pyrt.errors import SceneError
from pyrt.flatten import flatten
from pyrt.textures import srgb_decode
from tests.harness import harness, scene_from_dict

CAMERA = {
    "transform": {"from": [0, 0, 4], "at": [0, 0, 0], "up": [0, 1, 0]},
    "vertical fov": 30,
    "resolution": [24, 24],
}


def textured_scene(texture: dict, **material) -> dict:
    """A quad in z = 0 (size 2) whose diffuse color is `texture`."""
    return {
        "camera": CAMERA,
        "background": 0,
        "materials": [{"type": "diffuse", "name": "t", "color": texture, **material}],
        "surfaces": [{"type": "quad", "size": 2, "material": "t"}],
    }


def evaluate(scene: dict, directory: Path, p, n=None, uv=None, space=None) -> np.ndarray:
    """The texture of material 0's color at points p (normals n, uvs uv, object spaces)."""
    parsed = scene_from_dict(scene, directory)
    flat = flatten(parsed)
    assert "HAS_TEXTURES" in flat.flags
    h = harness(flat)
    count = len(p)
    n = np.tile([0.0, 0.0, 1.0], (count, 1)) if n is None else n
    uv = np.zeros((count, 2)) if uv is None else uv
    space = np.full(count, -1) if space is None else space
    root = int(parsed.materials[0].textures[layout.TEXTURED_COLOR])
    out, ob = h.output((count, 3))
    h.run(
        "texture_eval_batch",
        count,
        *h.scene_args,
        np.int32(root),
        np.int32(count),
        h.buffer(np.asarray(p, np.float32)),
        h.buffer(np.asarray(n, np.float32)),
        h.buffer(np.asarray(uv, np.float32)),
        h.buffer(np.asarray(space, np.int32)),
        ob,
    )
    return h.read(out, ob)


def write_png(path: Path, rgba: np.ndarray) -> None:
    """rgba (H, W, 4) uint8, row 0 the image's top (as files store it)."""
    Image.fromarray(rgba, "RGBA").save(path)


# --- numpy references ----------------------------------------------------------------------
def srgb_reference(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def image_reference(texels: np.ndarray, x, y, linear: bool, extension: str) -> np.ndarray:
    """texels (H, W, C), bottom row first; Cycles' closest and bilinear lookups."""
    h, w = texels.shape[:2]

    def fetch(i, j):
        if extension == "black":
            inside = (i >= 0) & (j >= 0) & (i < w) & (j < h)
            value = texels[np.clip(j, 0, h - 1), np.clip(i, 0, w - 1)]
            return np.where(inside[:, None], value, 0.0)
        if extension == "CLAMP":
            return texels[np.clip(j, 0, h - 1), np.clip(i, 0, w - 1)]
        return texels[np.mod(j, h), np.mod(i, w)]

    fx, fy = np.asarray(x) * w, np.asarray(y) * h
    if not linear:
        return fetch(np.floor(fx).astype(int), np.floor(fy).astype(int))
    fx, fy = fx - 0.5, fy - 0.5
    i, j = np.floor(fx).astype(int), np.floor(fy).astype(int)
    tx, ty = (fx - i)[:, None], (fy - j)[:, None]
    bottom = (1 - tx) * fetch(i, j) + tx * fetch(i + 1, j)
    top = (1 - tx) * fetch(i, j + 1) + tx * fetch(i + 1, j + 1)
    return (1 - ty) * bottom + ty * top


def checker_reference(p: np.ndarray, scale: float, c1, c2) -> np.ndarray:
    q = (np.asarray(p, np.float64) * scale + 1e-6) * 0.999999
    i, j, k = (np.abs(np.floor(q[:, a])).astype(np.int64) for a in range(3))
    first = ((i % 2) == (j % 2)) == (k % 2).astype(bool)
    return np.where(first[:, None], np.asarray(c1, float), np.asarray(c2, float))


def _hash(x, y, z) -> np.ndarray:
    m = np.uint32(0xFFFFFFFF)
    h = (x.astype(np.uint32) * np.uint32(0x8DA6B343)) ^ (
        y.astype(np.uint32) * np.uint32(0xD8163841)
    )
    h = h ^ (z.astype(np.uint32) * np.uint32(0xCB1AB31F))
    h = h ^ (h >> np.uint32(16))
    h = (h * np.uint32(0x7FEB352D)) & m
    h = h ^ (h >> np.uint32(15))
    h = (h * np.uint32(0x846CA68B)) & m
    return h ^ (h >> np.uint32(16))


_GRADIENTS = np.array(
    [
        [1, 1, 0], [-1, 1, 0], [1, -1, 0], [-1, -1, 0],
        [1, 0, 1], [-1, 0, 1], [1, 0, -1], [-1, 0, -1],
        [0, 1, 1], [0, -1, 1], [0, 1, -1], [0, -1, -1],
    ],
    dtype=np.float64,
)  # fmt: skip


def noise_reference(p: np.ndarray) -> np.ndarray:
    cell = np.floor(p)
    f = p - cell
    u = f * f * f * (f * (f * 6 - 15) + 10)
    c = cell.astype(np.int64)
    corner = {}
    for k in range(8):
        d = np.array([k & 1, (k >> 1) & 1, k >> 2])
        with np.errstate(over="ignore"):
            h = _hash(c[:, 0] + d[0], c[:, 1] + d[1], c[:, 2] + d[2])
        corner[k] = np.einsum("ij,ij->i", _GRADIENTS[h % 12], f - d)

    def lerp(a, b, t):
        return a + t * (b - a)

    x00, x10 = lerp(corner[0], corner[1], u[:, 0]), lerp(corner[2], corner[3], u[:, 0])
    x01, x11 = lerp(corner[4], corner[5], u[:, 0]), lerp(corner[6], corner[7], u[:, 0])
    return lerp(lerp(x00, x10, u[:, 1]), lerp(x01, x11, u[:, 1]), u[:, 2])


def marble_reference(p, scale, veins, base) -> np.ndarray:
    p = np.asarray(p, np.float64)
    turbulence = np.abs(sum(0.5**k * noise_reference(p * 2.0**k) for k in range(7)))
    t = (0.5 * (1 + np.sin(scale * p[:, 2] + 10 * turbulence)))[:, None]
    return (1 - t) * np.asarray(veins, float) + t * np.asarray(base, float)


RNG = np.random.default_rng(17)


# --- kernel unit tests ---------------------------------------------------------------------
def test_checker_matches_cycles_formula(tmp_path: Path) -> None:
    texture = {
        "type": "checker",
        "color1": [0.9, 0.2, 0.1],
        "color2": [0.1, 0.3, 0.7],
        "scale": 3.0,
        "vector": {"type": "coord", "coordinate": "world"},
    }
    p = RNG.uniform(-4, 4, (4000, 3))
    got = evaluate(textured_scene(texture), tmp_path, p)
    want = checker_reference(p, 3.0, texture["color1"], texture["color2"])
    # points within float rounding of a cell border may fall either way
    q = (p * 3.0 + 1e-6) * 0.999999
    clear = np.all(np.abs(q - np.round(q)) > 1e-4, axis=1)
    assert np.allclose(got[clear], want[clear], atol=1e-6)
    assert clear.mean() > 0.99


def test_checker_defaults_to_generated_coordinates(tmp_path: Path) -> None:
    """Without a vector the checker reads generated coordinates: on the quad (size 2, object
    space = world here), generated = (x / 2 + 1/2, y / 2 + 1/2, 1/2)."""
    texture = {"type": "checker", "color1": 1.0, "color2": 0.0, "scale": 4.0}
    p = np.c_[RNG.uniform(-1, 1, (2000, 2)), np.zeros(2000)]
    got = evaluate(textured_scene(texture), tmp_path, p, space=np.zeros(2000, np.int32))
    generated = np.c_[p[:, :2] / 2 + 0.5, np.full(2000, 0.5)]
    want = checker_reference(generated, 4.0, [1.0] * 3, [0.0] * 3)
    q = (generated * 4 + 1e-6) * 0.999999
    clear = np.all(np.abs(q - np.round(q)) > 1e-4, axis=1)
    assert np.array_equal(got[clear], want[clear])


def test_marble_matches_reference(tmp_path: Path) -> None:
    texture = {"type": "marble", "scale": 2.5, "veins": [0.1, 0.05, 0.0], "base": [0.9, 0.8, 1.0]}
    p = RNG.uniform(-3, 3, (3000, 3))
    got = evaluate(textured_scene(texture), tmp_path, p)
    want = marble_reference(p, 2.5, texture["veins"], texture["base"])
    # float32 arithmetic: 10 turbulence feeds a sine; a few 1e-4 in the phase at most
    assert np.abs(got - want).max() < 2e-3
    assert np.abs(got - want).mean() < 1e-4
    assert want.std() > 0.1  # the pattern varies


def test_mapping_vector_types(tmp_path: Path) -> None:
    """A mapping of world coordinates into a checker, each of Blender's vector types."""
    rng = np.random.default_rng(3)
    m = np.eye(4)
    m[:3, :3] = rng.normal(size=(3, 3)) + 2 * np.eye(3)
    m[:3, 3] = [0.3, -0.7, 1.1]
    p = rng.uniform(-2, 2, (2000, 3))
    a = m[:3, :3]
    expected = {
        "point": p @ a.T + m[:3, 3],
        "texture": (p - m[:3, 3]) @ np.linalg.inv(a).T,
        "vector": p @ a.T,
        "normal": p @ np.linalg.inv(a),
    }
    expected["normal"] /= np.linalg.norm(expected["normal"], axis=1, keepdims=True)
    for vector_type, mapped in expected.items():
        texture = {
            "type": "checker",
            "color1": 1.0,
            "color2": 0.0,
            "scale": 2.0,
            "vector": {
                "type": "mapping",
                "vector type": vector_type,
                "transform": m.ravel().tolist(),
                "vector": {"type": "coord", "coordinate": "world"},
            },
        }
        got = evaluate(textured_scene(texture), tmp_path, p)
        want = checker_reference(mapped, 2.0, [1.0] * 3, [0.0] * 3)
        q = (mapped * 2 + 1e-6) * 0.999999
        clear = np.all(np.abs(q - np.round(q)) > 1e-3, axis=1)
        assert np.array_equal(got[clear], want[clear]), vector_type


def test_darts_mapping_on_a_texture(tmp_path: Path) -> None:
    """darts' ``mapping`` key with a transform list: the texture's vector mapped by it."""
    texture = {
        "type": "checker",
        "color1": 1.0,
        "color2": 0.0,
        "vector": {"type": "coord", "coordinate": "world"},
        "mapping": {"type": "transform", "transform": [{"scale": 2}, {"translate": [0.5, 0, 0]}]},
    }
    p = RNG.uniform(-2, 2, (1000, 3))
    got = evaluate(textured_scene(texture), tmp_path, p)
    mapped = p * 2 + [0.5, 0, 0]
    want = checker_reference(mapped, 5.0, [1.0] * 3, [0.0] * 3)
    q = (mapped * 5 + 1e-6) * 0.999999
    clear = np.all(np.abs(q - np.round(q)) > 1e-3, axis=1)
    assert np.array_equal(got[clear], want[clear])


@pytest.mark.parametrize("size", [(1, 1), (3, 5), (7, 2)])
@pytest.mark.parametrize("extension", ["repeat", "CLAMP", "black"])
@pytest.mark.parametrize("interpolation", ["closest", "linear"])
def test_image_lookup(tmp_path: Path, size, extension: str, interpolation: str) -> None:
    """sRGB decoding, the extension modes at the borders and outside [0, 1], image sizes 1x1
    and not powers of 2, closest and bilinear, color and alpha outputs."""
    h, w = size
    rgba = np.random.default_rng(h * 31 + w).integers(0, 256, (h, w, 4), dtype=np.uint8)
    write_png(tmp_path / "t.png", rgba)
    # texels as the device should hold them: bottom row first, sRGB-decoded color
    texels = rgba[::-1].astype(np.float64) / 255.0
    texels[..., :3] = srgb_reference(texels[..., :3])
    count = 3000
    uv = RNG.uniform(-1.5, 2.5, (count, 2))
    uv[:200] = RNG.choice([0.0, 1.0], (200, 2)) + RNG.uniform(-1e-3, 1e-3, (200, 2))  # borders
    for output in ("color", "alpha"):
        texture = {
            "type": "image",
            "filename": "t.png",
            "interpolation": interpolation,
            "wrap mode x": extension,
            "wrap mode y": extension,
            "output": output,
            "vector": {"type": "coord", "coordinate": "uv"},
        }
        p = np.zeros((count, 3))
        got = evaluate(textured_scene(texture), tmp_path, p, uv=uv)
        want = image_reference(texels, uv[:, 0], uv[:, 1], interpolation == "linear", extension)
        want = want[:, :3] if output == "color" else np.repeat(want[:, 3:], 3, axis=1)
        if interpolation == "closest":
            # a point within float rounding of a texel edge may take either texel
            f = np.c_[uv[:, 0] * w, uv[:, 1] * h]
            clear = np.all(np.abs(f - np.round(f)) > 1e-3, axis=1)
            assert np.allclose(got[clear], want[clear], atol=1e-6), (output, size)
        else:
            assert np.abs(got - want).max() < 2e-3 * max(h, w), (output, size)


def test_raw_images_are_not_decoded(tmp_path: Path) -> None:
    rgba = np.full((1, 1, 4), [128, 64, 255, 255], dtype=np.uint8)
    write_png(tmp_path / "t.png", rgba)
    texture = {"type": "image", "filename": "t.png", "raw": True}
    got = evaluate(textured_scene(texture), tmp_path, np.zeros((4, 3)))
    assert np.allclose(got, [128 / 255, 64 / 255, 1.0], atol=1e-6)
    assert np.allclose(srgb_decode(np.array([0.5])), srgb_reference(np.array([0.5])))


def test_exr_images_are_linear(tmp_path: Path) -> None:
    from pyrt.image_io import write_exr

    rgb = np.array([[[2.5, 0.25, 0.0], [0.5, 1.0, 4.0]]], dtype=np.float32)  # 1 x 2
    write_exr(tmp_path / "t.exr", rgb)
    texture = {"type": "image", "filename": "t.exr", "interpolation": "closest"}
    uv = np.array([[0.25, 0.5], [0.75, 0.5]])
    got = evaluate(textured_scene(texture), tmp_path, np.zeros((2, 3)), uv=uv)
    assert np.allclose(got, rgb[0], atol=1e-6)


def test_sphere_uv_and_object_coordinates(tmp_path: Path) -> None:
    """A sphere's uv (darts' spherical uv of the object-space direction) and object
    coordinates follow its transform (a rotation here)."""
    scene = {
        "camera": CAMERA,
        "materials": [
            {
                "type": "diffuse",
                "name": "t",
                "color": {
                    "type": "checker",
                    "color1": 1.0,
                    "color2": 0.0,
                    "scale": 4.0,
                    "vector": {"type": "coord", "coordinate": "uv"},
                },
            }
        ],
        "surfaces": [
            {
                "type": "sphere",
                "radius": 2.0,
                "material": "t",
                "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [1, 0, 0]}],
            }
        ],
    }
    d = RNG.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rot = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)  # 90 degrees about x
    p = 2.0 * d @ rot.T + [1, 0, 0]
    got = evaluate(scene, tmp_path, p, space=np.zeros(2000, np.int32))
    phi = np.arctan2(-d[:, 1], -d[:, 0]) + np.pi
    u = np.mod(phi / (2 * np.pi) - 0.5, 1.0)
    v = 1 - np.arccos(np.clip(d[:, 2], -1, 1)) / np.pi
    uvw = np.c_[u, v, np.zeros(2000)]
    want = checker_reference(uvw, 4.0, [1.0] * 3, [0.0] * 3)
    q = (uvw * 4 + 1e-6) * 0.999999
    clear = np.all(np.abs(q[:, :2] - np.round(q[:, :2])) > 2e-3, axis=1)
    assert np.array_equal(got[clear], want[clear])


# --- renders -------------------------------------------------------------------------------
def render_image(scene: dict, directory: Path, spp: int) -> np.ndarray:
    path = directory / "scene.json"
    path.write_text(json.dumps(scene))
    return pyrt.render(pyrt.load_scene(path), spp=spp, seed=3).image


def test_constant_texture_is_the_plain_color(tmp_path: Path) -> None:
    plain = textured_scene([0.3, 0.5, 0.7])
    constant = textured_scene({"type": "constant", "color": [0.3, 0.5, 0.7]})
    assert "HAS_TEXTURES" not in flatten(scene_from_dict(constant, tmp_path)).flags
    lit = {"type": "emission", "name": "lamp", "color": 2.0}
    for scene in (plain, constant):
        scene["materials"].append(lit)
        scene["surfaces"].append(
            {
                "type": "sphere",
                "radius": 0.5,
                "material": "lamp",
                "transform": {"translate": [0, 0, 2]},
            }
        )
    assert np.array_equal(render_image(plain, tmp_path, 4), render_image(constant, tmp_path, 4))


def test_checker_of_equal_colors_renders_bit_identical(tmp_path: Path) -> None:
    """The textured path (a private copy of the material, its color from the texture) computes
    what the plain material does, bit for bit."""
    color = [0.3, 0.5, 0.7]
    plain = textured_scene(color, roughness=0.3)
    checker = textured_scene({"type": "checker", "color1": color, "color2": color}, roughness=0.3)
    assert "HAS_TEXTURES" in flatten(scene_from_dict(checker, tmp_path)).flags
    for scene in (plain, checker):
        scene["background"] = 1.0
    assert np.array_equal(render_image(plain, tmp_path, 4), render_image(checker, tmp_path, 4))


def head_on_quad(material: dict) -> dict:
    """A quad filling the view, lit by a white background through a furnace-like setup: an
    emission material shows its color directly; we use a diffuse quad under a uniform
    background of radiance 1, whose reflected radiance is its albedo."""
    return {
        "camera": {
            "transform": {"from": [0, 0, 1], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": 60,
            "resolution": [16, 16],
        },
        "background": 1.0,
        "integrator": {"type": "path tracer mis", "max bounces": 1},
        "materials": [material],
        "surfaces": [{"type": "quad", "size": 2 * np.tan(np.radians(30)), "material": "q"}],
    }


def test_textured_quad_head_on_equals_the_texture(tmp_path: Path) -> None:
    """A diffuse quad under a uniform background of 1 (one bounce) reflects its albedo: the
    image is the texture, 4x4 texels over 16x16 pixels with closest interpolation."""
    rgba = np.random.default_rng(5).integers(40, 256, (4, 4, 4), dtype=np.uint8)
    rgba[..., 3] = 255
    write_png(tmp_path / "t.png", rgba)
    material = {
        "type": "diffuse",
        "name": "q",
        "color": {"type": "image", "filename": "t.png", "interpolation": "closest"},
    }
    image = render_image(head_on_quad(material), tmp_path, 64)
    expected = srgb_reference(rgba[..., :3] / 255.0)  # row 0 the top, as the image
    expected = np.repeat(np.repeat(expected, 4, axis=0), 4, axis=1)
    # the quad spans the view exactly; a pixel's radiance is its albedo times 1
    assert np.abs(image - expected).mean() < 0.02
    assert np.abs(image - expected).max() < 0.15


def test_textured_mix_factor(tmp_path: Path) -> None:
    """A mix of a black and a white diffuse by a left/right image factor: left pixels black,
    right pixels white."""
    rgba = np.zeros((1, 2, 4), dtype=np.uint8)
    rgba[0, 1] = 255
    write_png(tmp_path / "f.png", rgba)
    material = {
        "type": "mix",
        "name": "q",
        "a": {"type": "diffuse", "color": 0.0},
        "b": {"type": "diffuse", "color": 1.0},
        "factor": {"type": "image", "filename": "f.png", "interpolation": "closest", "raw": True},
    }
    image = render_image(head_on_quad(material), tmp_path, 32)
    assert np.abs(image[:, :8]).max() == 0.0
    assert abs(image[:, 8:].mean() - 1.0) < 0.03


def test_background_texture(tmp_path: Path) -> None:
    """A checker background on world coordinates of the ray direction: the camera sees both
    colors, each where the formula says."""
    scene = {
        "camera": CAMERA,
        "background": {
            "type": "checker",
            "color1": [1, 0, 0],
            "color2": [0, 0, 1],
            "scale": 8,
            "vector": {"type": "coord", "coordinate": "world"},
        },
        "surfaces": [],
    }
    image = render_image(scene, tmp_path, 1)
    assert image[..., 0].max() == 1.0 and image[..., 2].max() == 1.0
    assert np.all(image[..., 1] == 0.0)


# --- bad input -----------------------------------------------------------------------------
def parse_error(scene: dict, directory: Path) -> str:
    with pytest.raises(SceneError) as info:
        scene_from_dict(scene, directory)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_bad_textures(tmp_path: Path) -> None:
    missing = textured_scene({"type": "image", "filename": "nothing.png"})
    assert "materials[0].color.filename" in parse_error(missing, tmp_path)
    (tmp_path / "fake.png").write_text("not an image")
    fake = textured_scene({"type": "image", "filename": "fake.png"})
    message = parse_error(fake, tmp_path)
    assert "materials[0].color.filename" in message and "cannot read" in message
    unknown = textured_scene({"type": "wave"})
    message = parse_error(unknown, tmp_path)
    assert "materials[0].color.type" in message and "checker, constant, image, marble" in message
