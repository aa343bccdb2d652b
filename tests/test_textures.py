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
from pyrt.flatten import flatten
from pyrt.textures import srgb_decode
from tests.harness import harness, parse_error, scene_from_dict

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


def evaluate(
    scene: dict, directory: Path, p, n=None, uv=None, space=None, wo=None, compact_texels=True
) -> np.ndarray:
    """The texture of material 0's color at points p (normals n, uvs uv, object spaces,
    directions to the viewer wo: by default n); compact_texels=False stores every image as
    float32 RGBA (pyrt/texels.py)."""
    parsed = scene_from_dict(scene, directory)
    flat = flatten(parsed, compact_texels)
    assert "HAS_TEXTURES" in flat.flags
    h = harness(flat)
    count = len(p)
    n = np.tile([0.0, 0.0, 1.0], (count, 1)) if n is None else n
    uv = np.zeros((count, 2)) if uv is None else uv
    space = np.full(count, -1) if space is None else space
    wo = n if wo is None else wo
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
        h.buffer(np.asarray(wo, np.float32)),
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


def test_hdr_images_are_linear(tmp_path: Path) -> None:
    import cv2

    rgb = np.array([[[2.5, 0.25, 0.125], [0.5, 1.0, 4.0]]], dtype=np.float32)  # 1 x 2
    assert cv2.imwrite(str(tmp_path / "t.hdr"), rgb[..., ::-1])  # OpenCV writes BGR
    texture = {"type": "image", "filename": "t.hdr", "interpolation": "closest"}
    uv = np.array([[0.25, 0.5], [0.75, 0.5]])
    got = evaluate(textured_scene(texture), tmp_path, np.zeros((2, 3)), uv=uv)
    # RGBE keeps 8 bits of mantissa per channel against the largest: values to 1/256 of it
    assert np.allclose(got, rgb[0], rtol=0, atol=np.max(rgb[0], axis=-1, keepdims=True) / 128)


# --- texel storage (pyrt/texels.py) --------------------------------------------------------
def stored_format(scene: dict, directory: Path) -> tuple[int, int]:
    """(the format of image 0, the bytes of the texel buffer) as flatten stores them."""
    flat = flatten(scene_from_dict(scene, directory))
    return int(flat.texture_images["format"][0]), flat.texture_memory["texels"]


TABLES = 512 * 4  # the two 8-bit decode tables at the buffer's start


@pytest.mark.parametrize("size", [(1, 1), (3, 5), (7, 2)])
@pytest.mark.parametrize("channels", ["rgba", "gray"])
@pytest.mark.parametrize("raw", [False, True])
def test_8bit_texels_equal_float_texels(tmp_path: Path, size, channels: str, raw: bool) -> None:
    """8-bit images are stored as bytes (4 per texel, or 1 for gray ones), decoded through the
    sRGB or the linear table: every lookup (closest and bilinear, each extension mode, borders
    and uvs outside [0, 1], color and alpha) equals the float32 RGBA storage bit for bit, and
    the numpy evaluation of the exact transfer function."""
    h, w = size
    rng = np.random.default_rng(h * 7 + w + 100 * raw)
    if channels == "rgba":
        rgba = rng.integers(0, 256, (h, w, 4), dtype=np.uint8)
        write_png(tmp_path / "t.png", rgba)
    else:
        gray = rng.integers(0, 256, (h, w), dtype=np.uint8)
        Image.fromarray(gray, "L").save(tmp_path / "t.png")
        rgba = np.dstack([gray, gray, gray, np.full_like(gray, 255)])
    texels = rgba[::-1].astype(np.float64) / 255.0
    if not raw:
        texels[..., :3] = srgb_reference(texels[..., :3])
    expected = {"rgba": layout.TEXEL_RGBA8, "gray": layout.TEXEL_GRAY8}[channels]
    expected |= 0 if raw else layout.TEXEL_SRGB
    texel_bytes = h * w * (4 if channels == "rgba" else 1)
    base = {"type": "image", "filename": "t.png", "raw": raw}
    assert stored_format(textured_scene(base), tmp_path) == (
        expected,
        TABLES + texel_bytes + (-texel_bytes % 16),
    )
    count = 600
    uv = RNG.uniform(-1.5, 2.5, (count, 2))
    uv[:100] = RNG.choice([0.0, 1.0], (100, 2)) + RNG.uniform(-1e-3, 1e-3, (100, 2))
    cases = [("repeat", "linear", "color"), ("CLAMP", "closest", "color"),
             ("black", "linear", "alpha"), ("repeat", "closest", "alpha"),
             ("CLAMP", "linear", "color"), ("black", "closest", "color")]  # fmt: skip
    for extension, interpolation, output in cases:
        texture = {**base, "interpolation": interpolation, "extension": extension,
                   "output": output, "vector": {"type": "coord", "coordinate": "uv"}}  # fmt: skip
        scene, p = textured_scene(texture), np.zeros((count, 3))
        got = evaluate(scene, tmp_path, p, uv=uv)
        as_float = evaluate(scene, tmp_path, p, uv=uv, compact_texels=False)
        assert np.array_equal(got, as_float), (extension, interpolation, output)
        want = image_reference(texels, uv[:, 0], uv[:, 1], interpolation == "linear", extension)
        want = want[:, :3] if output == "color" else np.repeat(want[:, 3:], 3, axis=1)
        if interpolation == "closest":
            f = np.c_[uv[:, 0] * w, uv[:, 1] * h]
            clear = np.all(np.abs(f - np.round(f)) > 1e-3, axis=1)
            assert np.allclose(got[clear], want[clear], atol=1e-6), (extension, output)
        else:
            assert np.abs(got - want).max() < 2e-3 * max(h, w), (extension, output)


def test_float_and_16bit_images_keep_float_texels(tmp_path: Path) -> None:
    """EXR color stays float32 RGBA; a gray EXR and a 16-bit gray PNG become one float per
    texel (exact: the same lookups as float32 RGBA storage); an 8-bit image whose alpha is not
    1 keeps its alpha byte."""
    from pyrt.image_io import write_exr

    rgb = np.array([[[2.5, 0.25, 0.0], [0.5, 1.0, 4.0]]], dtype=np.float32)  # 1 x 2
    write_exr(tmp_path / "c.exr", rgb)
    write_exr(tmp_path / "g.exr", np.repeat(np.array([[[0.3], [7.5]]], np.float32), 3, axis=2))
    gray16 = np.array([[0, 1000, 65535]], dtype=np.uint16)
    Image.fromarray(gray16).save(tmp_path / "g16.png")  # mode I;16
    uv = np.array([[0.25, 0.5], [0.75, 0.5], [0.9, 0.5]])
    want = {
        "c.exr": (layout.TEXEL_RGBA32F, 2 * 16, rgb[0, [0, 1, 1]]),
        "g.exr": (layout.TEXEL_GRAY32F, 16, np.repeat([[0.3], [7.5], [7.5]], 3, axis=1)),
        "g16.png": (layout.TEXEL_GRAY32F, 16, None),
    }
    for name, (fmt, nbytes, value) in want.items():
        texture = {"type": "image", "filename": name, "interpolation": "closest"}
        assert stored_format(textured_scene(texture), tmp_path) == (fmt, nbytes), name
        for interpolation in ("closest", "linear"):
            scene = textured_scene({**texture, "interpolation": interpolation})
            got = evaluate(scene, tmp_path, np.zeros((3, 3)), uv=uv)
            as_float = evaluate(scene, tmp_path, np.zeros((3, 3)), uv=uv, compact_texels=False)
            assert np.array_equal(got, as_float), (name, interpolation)
            if value is not None and interpolation == "closest":
                assert np.allclose(got, value, rtol=1e-6), name
    got = evaluate(textured_scene({"type": "image", "filename": "g16.png", "raw": True,
                                   "interpolation": "closest"}), tmp_path, np.zeros((3, 3)),
                   uv=np.array([[1 / 6, 0.5], [0.5, 0.5], [5 / 6, 0.5]]))  # fmt: skip
    assert np.allclose(got[:, 0], np.array([0, 1000, 65535]) / 65535, atol=1e-7)  # raw: k / 65535


def test_texture_memory_of_compact_texels(tmp_path: Path) -> None:
    """The render summary's texture memory counts the stored bytes: a 64x32 sRGB PNG takes
    64 x 32 x 4 bytes (and the tables), a tenth of float32 RGBA."""
    write_png(tmp_path / "t.png", np.full((32, 64, 4), [200, 10, 90, 255], np.uint8))
    scene = scene_from_dict(textured_scene({"type": "image", "filename": "t.png"}), tmp_path)
    assert flatten(scene).texture_memory["texels"] == TABLES + 64 * 32 * 4
    assert flatten(scene, compact_texels=False).texture_memory["texels"] == 64 * 32 * 16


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


def test_bad_textures(tmp_path: Path) -> None:
    missing = textured_scene({"type": "image", "filename": "nothing.png"})
    assert "materials[0].color.filename" in parse_error(missing, tmp_path)
    (tmp_path / "fake.png").write_text("not an image")
    fake = textured_scene({"type": "image", "filename": "fake.png"})
    message = parse_error(fake, tmp_path)
    assert "materials[0].color.filename" in message and "cannot read" in message
    unknown = textured_scene({"type": "plasma"})
    message = parse_error(unknown, tmp_path)
    assert "materials[0].color.type" in message and "unknown texture type 'plasma'" in message
    for kind in ("envmap",):
        message = parse_error(textured_scene({"type": kind}), tmp_path)
        expected = f"materials[0].color.type: the '{kind}' texture node is not supported yet"
        assert message.endswith(expected)


# --- phase 2: fresnel, facing, mix, clamp, noise, gradient, color ramp ----------------------
def fresnel_reference(c, eta) -> np.ndarray:
    """Dielectric Fresnel reflectance (Cycles' closed form), c = |cos|, eta = n_t / n_i."""
    c = np.abs(np.asarray(c, np.float64))
    g2 = eta * eta - 1 + c * c
    g = np.sqrt(np.maximum(g2, 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (g - c) / (g + c)
        b = (c * (g + c) - 1) / (c * (g - c) + 1)
        f = 0.5 * a * a * (1 + b * b)
    return np.where(g2 > 0, f, 1.0)


def view_directions(count: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Directions to the viewer against the normal +z: uniform on the sphere (both sides),
    plus grazing ones (cos 0 and 1e-4 on either side) and head-on from both sides."""
    rng = np.random.default_rng(seed)
    wo = rng.normal(size=(count, 3))
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    special = [[1, 0, 0], [1, 0, 1e-4], [1, 0, -1e-4], [0, 0, 1], [0, 0, -1], [0.6, 0, -0.8]]
    wo = np.vstack([wo, special])
    return wo, np.tile([0.0, 0.0, 1.0], (len(wo), 1))


@pytest.mark.parametrize("ior", [1.5, 1.33, 0.7])
def test_fresnel_node(tmp_path: Path, ior: float) -> None:
    """Blender's Fresnel: F(|n . wo|, ior) in front, F(|n . wo|, 1 / ior) from behind (leaving
    the dielectric: total internal reflection past the critical angle), at grazing 1."""
    wo, n = view_directions(200, 1)
    got = evaluate(textured_scene({"type": "fresnel", "ior": ior}), tmp_path, wo, n, wo=wo)
    cos = wo[:, 2]
    expected = fresnel_reference(cos, np.where(cos < 0, 1 / ior, ior))
    assert np.allclose(got, expected[:, None], atol=2e-6)
    assert np.allclose(got[-6:-3, 0], 1.0, atol=1e-3)  # grazing: 1 on both sides
    if ior > 1:
        tir = (wo[:, 2] < 0) & (np.abs(wo[:, 2]) < np.sqrt(1 - 1 / ior**2))
        assert tir.sum() > 10 and np.all(got[tir, 0] == 1.0)  # TIR from behind


@pytest.mark.parametrize("blend", [0.5, 0.0, 0.2, 0.8, 1.0])
def test_facing_node(tmp_path: Path, blend: float) -> None:
    """Layer Weight's Facing: 1 - |n . wo|^e, e = 2 b below 1/2 and 1 / (2 (1 - b)) above (b
    clamped to 1 - 1e-5), on both sides."""
    wo, n = view_directions(200, 2)
    got = evaluate(textured_scene({"type": "facing", "blend": blend}), tmp_path, wo, n, wo=wo)
    b = min(blend, 1 - 1e-5)
    e = 1.0 if blend == 0.5 else (2 * b if b < 0.5 else 0.5 / (1 - b))
    expected = 1 - np.abs(wo[:, 2]) ** e
    assert np.allclose(got, expected[:, None], atol=3e-6)


def test_fresnel_mix_factor_fast_path_matches_the_node(tmp_path: Path) -> None:
    """A fresnel mix factor stays on the fast path (no texture code); routed through a color mix
    (factor 1, b the fresnel node) it becomes the general node: the same picture."""

    def scene(factor):
        return {
            "camera": CAMERA,
            "background": 1.0,
            "integrator": {"type": "path tracer mis", "max bounces": 1},
            "materials": [
                {
                    "type": "mix",
                    "name": "m",
                    "a": {"type": "diffuse", "color": 0.0},
                    "b": {"type": "diffuse", "color": 1.0},
                    "factor": factor,
                }
            ],
            "surfaces": [{"type": "sphere", "radius": 0.5, "material": "m"}],
        }

    fast = scene({"type": "fresnel", "ior": 1.5})
    assert "HAS_TEXTURES" not in flatten(scene_from_dict(fast, tmp_path)).flags
    node = scene({"type": "mix", "factor": 1, "a": 0, "b": {"type": "fresnel", "ior": 1.5}})
    assert "HAS_TEXTURES" in flatten(scene_from_dict(node, tmp_path)).flags
    a, b = render_image(fast, tmp_path, 16), render_image(node, tmp_path, 16)
    assert np.abs(a - b).max() <= 1e-6  # the same picks: a factor within rounding


def blend_reference(kind: str, t, a, b) -> np.ndarray:
    s = 1 - t
    lerp = lambda x: s * a + t * x  # noqa: E731
    with np.errstate(divide="ignore", invalid="ignore"):
        table = {
            "mix": lerp(b),
            "add": a + t * b,
            "multiply": a * (s + t * b),
            "subtract": a - t * b,
            "screen": 1 - (s + t * (1 - b)) * (1 - a),
            "divide": np.where(b != 0, s * a + t * a / b, a),
            "difference": lerp(np.abs(a - b)),
            "exclusion": np.maximum(lerp(a + b - 2 * a * b), 0),
            "darken": lerp(np.minimum(a, b)),
            "lighten": lerp(np.maximum(a, b)),
            "overlay": np.where(a < 0.5, a * (s + 2 * t * b), 1 - (s + 2 * t * (1 - b)) * (1 - a)),
            "dodge": np.where(
                a == 0,
                a,
                np.where(1 - t * b <= 0, 1.0, np.minimum(a / (1 - t * b), 1.0)),
            ),
            "burn": np.where(s + t * b <= 0, 0.0, np.clip(1 - (1 - a) / (s + t * b), 0.0, 1.0)),
            "soft light": s * a + t * ((1 - a) * b * a + a * (1 - (1 - b) * (1 - a))),
            "linear light": a + t * (2 * b - 1),
        }
    return table[kind]


BLENDS = [
    "mix", "add", "multiply", "subtract", "screen", "divide", "difference", "exclusion",
    "darken", "lighten", "overlay", "dodge", "burn", "soft light", "linear light",
]  # fmt: skip


@pytest.mark.parametrize("kind", BLENDS)
def test_mix_blend_types(tmp_path: Path, kind: str) -> None:
    """The color mix against numpy: the factor a linear gradient of world x (so 0 to 1 over
    the points), a and b colors that reach every branch (0, below and above 1/2)."""
    a, b = np.array([0.2, 0.7, 0.0]), np.array([0.9, 0.0, 0.4])
    p = np.column_stack([np.linspace(-0.2, 1.2, 15), np.zeros(15), np.zeros(15)])
    texture = {
        "type": "mix",
        "blend type": kind,
        "factor": {"type": "gradient", "vector": {"type": "coord", "coordinate": "world"}},
        "a": a.tolist(),
        "b": b.tolist(),
    }
    got = evaluate(textured_scene(texture), tmp_path, p)
    t = np.clip(p[:, :1], 0, 1)
    assert np.allclose(got, blend_reference(kind, t, a, b), atol=2e-6)


@pytest.mark.parametrize("clamp_factor", [True, False])
def test_mix_factor_outside_unit_interval_and_clamp_result(tmp_path: Path, clamp_factor) -> None:
    """A factor outside [0, 1] is clamped unless ``clamp factor`` is false (Blender's Mix node);
    ``clamp result`` clamps the color to [0, 1]."""
    a, b = np.array([0.2, 0.7, 0.1]), np.array([0.9, 0.0, 0.4])
    p = np.zeros((1, 3))
    for t in (-0.5, 1.5):
        for clamp_result in (False, True):
            texture = {
                "type": "mix",
                "blend type": "linear light",
                "clamp factor": clamp_factor,
                "clamp result": clamp_result,
                "factor": t,
                "a": a.tolist(),
                "b": b.tolist(),
            }
            got = evaluate(textured_scene(texture), tmp_path, p)[0]
            tt = np.clip(t, 0, 1) if clamp_factor else t
            expected = blend_reference("linear light", tt, a, b)
            expected = np.clip(expected, 0, 1) if clamp_result else expected
            # textured_material clamps colors to >= 0 only at shading; the node itself does not
            assert np.allclose(got, expected, atol=2e-6)


@pytest.mark.parametrize("clamp_type", ["minmax", "range"])
def test_clamp_node(tmp_path: Path, clamp_type: str) -> None:
    """Clamp of a gradient between min and max; min > max: minmax gives max, range swaps."""
    p = np.column_stack([np.linspace(-0.2, 1.2, 15), np.zeros(15), np.zeros(15)])
    g = np.clip(p[:, 0], 0, 1)
    for lo, hi in ((0.2, 0.7), (0.7, 0.2)):
        texture = {
            "type": "clamp",
            "clamp type": clamp_type,
            "value": {"type": "gradient", "vector": {"type": "coord", "coordinate": "world"}},
            "min": lo,
            "max": hi,
        }
        got = evaluate(textured_scene(texture), tmp_path, p)
        if clamp_type == "range" and lo > hi:
            lo, hi = hi, lo
        assert np.allclose(got, np.minimum(np.maximum(g, lo), hi)[:, None], atol=1e-7)


def gradient_reference(kind: str, p: np.ndarray) -> np.ndarray:
    x, y = p[:, 0], p[:, 1]
    length = np.linalg.norm(p, axis=1)
    f = {
        "linear": x,
        "quadratic": np.maximum(x, 0) ** 2,
        "easing": (3 - 2 * np.clip(x, 0, 1)) * np.clip(x, 0, 1) ** 2,
        "diagonal": (x + y) / 2,
        "radial": np.arctan2(y, x) / (2 * np.pi) + 0.5,
        "spherical": np.maximum(0.999999 - length, 0),
        "quadratic sphere": np.maximum(0.999999 - length, 0) ** 2,
    }[kind]
    return np.clip(f, 0, 1)


@pytest.mark.parametrize(
    "kind",
    ["linear", "quadratic", "easing", "diagonal", "spherical", "quadratic sphere", "radial"],
)
def test_gradient_types(tmp_path: Path, kind: str) -> None:
    """Each gradient type on object coordinates (a unit quad's), at random points and at the
    origin (radial: atan2(0, 0) = 0, so 1/2; spherical: 0.999999)."""
    rng = np.random.default_rng(7)
    p = np.vstack([rng.uniform(-1.3, 1.3, (64, 3)), np.zeros((1, 3)), [[0.3, -0.0, 0.0]]])
    texture = {
        "type": "gradient",
        "gradient type": kind,
        "vector": {"type": "coord", "coordinate": "world"},
    }
    got = evaluate(textured_scene(texture), tmp_path, p)
    assert np.allclose(got, gradient_reference(kind, p)[:, None], atol=3e-6)


def test_gradient_defaults_to_generated_coordinates(tmp_path: Path) -> None:
    """The exporter writes the unlinked vector socket's hidden value ([0, 0, 0]); Blender ignores
    it for generated coordinates, and so does pyrt: on the 2x2 quad, generated x = (x + 1) / 2."""
    scene = textured_scene({"type": "gradient", "gradient type": "linear", "vector": [0, 0, 0]})
    p = np.column_stack([np.linspace(-1, 1, 9), np.zeros(9), np.zeros(9)])
    got = evaluate(scene, tmp_path, p, space=np.zeros(9, int))
    assert np.allclose(got[:, 0], (p[:, 0] + 1) / 2, atol=1e-6)


# Cycles' noise (Blender 4.x): the Jenkins lookup3 hash, Perlin gradients, fBm, offsets
def _rot(x, k):
    return ((x << np.uint32(k)) | (x >> np.uint32(32 - k))).astype(np.uint32)


def _final(a, b, c):
    with np.errstate(over="ignore"):
        c = (c ^ b) - _rot(b, 14)
        a = (a ^ c) - _rot(c, 11)
        b = (b ^ a) - _rot(a, 25)
        c = (c ^ b) - _rot(b, 16)
        a = (a ^ c) - _rot(c, 4)
        b = (b ^ a) - _rot(a, 14)
        c = (c ^ b) - _rot(b, 24)
    return c


def jenkins3(x, y, z):
    init = np.uint32(0xDEADBEEF + (3 << 2) + 13)
    with np.errstate(over="ignore"):
        return _final(
            x.astype(np.uint32) + init, y.astype(np.uint32) + init, z.astype(np.uint32) + init
        )


def jenkins2(x: int, y: int) -> int:
    init = np.uint32(0xDEADBEEF + (2 << 2) + 13)
    with np.errstate(over="ignore"):
        return int(_final(np.uint32(x) + init, np.uint32(y) + init, init))


def _bits(f: float) -> int:
    return int(np.float32(f).view(np.uint32))


def noise_offset_reference(seed: float) -> np.ndarray:
    u = [np.float32(jenkins2(_bits(seed), _bits(k))) / np.float32(4294967295.0) for k in range(3)]
    return 100 + 100 * np.array(u, np.float64)


def snoise_reference(p: np.ndarray) -> np.ndarray:
    cell = np.floor(p)
    f = p - cell
    w = f * f * f * (f * (f * 6 - 15) + 10)
    ic = cell.astype(np.int64)
    corners = []
    for k in range(8):
        d = np.array([k & 1, (k >> 1) & 1, k >> 2])
        h = jenkins3(*(ic + d).T) & np.uint32(15)
        x, y, z = (f - d).T
        u = np.where(h < 8, x, y)
        v = np.where(h < 4, y, np.where((h == 12) | (h == 14), x, z))
        corners.append(np.where(h & 1, -u, u) + np.where(h & 2, -v, v))
    c = corners
    lx = lambda a, b: (1 - w[:, 0]) * a + w[:, 0] * b  # noqa: E731
    ly = lambda a, b: (1 - w[:, 1]) * a + w[:, 1] * b  # noqa: E731
    y0, y1 = ly(lx(c[0], c[1]), lx(c[2], c[3])), ly(lx(c[4], c[5]), lx(c[6], c[7]))
    return 0.982 * ((1 - w[:, 2]) * y0 + w[:, 2] * y1)


def fbm_reference(p, detail, roughness, lacunarity, normalize) -> np.ndarray:
    scale, amp, max_amp, total = 1.0, 1.0, 0.0, np.zeros(len(p))
    for _ in range(int(detail) + 1):
        total = total + amp * snoise_reference(scale * p)
        max_amp += amp
        amp *= roughness
        scale *= lacunarity
    rest = detail - np.floor(detail)
    if rest != 0:
        total2 = total + amp * snoise_reference(scale * p)
        if normalize:
            return (1 - rest) * (0.5 * total / max_amp + 0.5) + rest * (
                0.5 * total2 / (max_amp + amp) + 0.5
            )
        return (1 - rest) * total + rest * total2
    return 0.5 * total / max_amp + 0.5 if normalize else total


def cycles_noise_reference(p, scale, detail, roughness, distortion, normalize=True, lacunarity=2.0):
    p = np.asarray(p, np.float64) * scale
    detail = min(max(detail, 0.0), 15.0)
    if distortion != 0:
        p = p + distortion * np.column_stack(
            [snoise_reference(p + noise_offset_reference(float(k))) for k in range(3)]
        )
    args = (detail, max(roughness, 0.0), lacunarity, normalize)
    return np.column_stack(
        [
            fbm_reference(p, *args),
            fbm_reference(p + noise_offset_reference(3.0), *args),
            fbm_reference(p + noise_offset_reference(4.0), *args),
        ]
    )


@pytest.mark.parametrize(
    "params",
    [
        {"scale": 5.0, "detail": 2.0, "roughness": 0.5, "distortion": 0.0},
        {"scale": 2.5, "detail": 3.4, "roughness": 0.7, "distortion": 0.8},
        {"scale": 1.0, "detail": 0.0, "roughness": 0.5, "distortion": 0.0, "normalize": False},
        # detail clamped to [0, 15] (roughness 1/2: the float32 rounding of 2^15 p is damped)
        {"scale": 1.0, "detail": 20.0, "roughness": 0.5, "distortion": -0.4},
        {"scale": 2.0, "detail": -1.0, "roughness": 0.5, "distortion": 0.0},
        {"scale": 1.5, "detail": 3.0, "roughness": 1.3, "distortion": 0.0},
    ],
)
def test_noise_matches_cycles_definition(tmp_path: Path, params: dict) -> None:
    """Noise (color output: fbm at p, p + offset(3), p + offset(4)) and the float output (the
    first of them) against the numpy transcription of the same definition."""
    rng = np.random.default_rng(11)
    p = rng.uniform(-3, 3, (96, 3))
    vector = {"type": "coord", "coordinate": "world"}
    expected = cycles_noise_reference(p, **params)
    for output in ("color", "float"):
        texture = {"type": "noise", "output": output, "vector": vector, **params}
        got = evaluate(textured_scene(texture), tmp_path, p)
        want = expected if output == "color" else expected[:, :1]
        assert np.allclose(got, want, atol=2e-4), np.abs(got - want).max()
    if params.get("normalize", True):
        assert 0.0 <= expected.min() and expected.max() <= 1.0


def ramp_reference(elements, interpolation: str, t) -> np.ndarray:
    """Blender's colorband evaluation (RGB mode), elements (position, r, g, b, a) sorted."""
    e = sorted(elements, key=lambda x: x[0])
    out = []
    for x in np.clip(np.asarray(t, np.float64), 0, 1):
        if len(e) == 1 or x <= e[0][0]:
            out.append(e[0][1:])
            continue
        right = next((k for k in range(len(e)) if e[k][0] > x), len(e))
        if right == len(e):
            out.append(e[-1][1:])
            continue
        left = right - 1
        if interpolation == "constant":
            out.append(e[left][1:])
            continue
        f = (x - e[left][0]) / (e[right][0] - e[left][0])
        if interpolation == "ease":
            f = (3 - 2 * f) * f * f
        out.append((1 - f) * np.asarray(e[left][1:]) + f * np.asarray(e[right][1:]))
    return np.array(out, np.float64)


RAMPS = {
    "sorted": [(0.1, 1, 0, 0, 1), (0.5, 0, 1, 0, 0.5), (0.9, 0, 0, 1, 0.25)],
    "unsorted": [(0.9, 0, 0, 1, 0.25), (0.1, 1, 0, 0, 1), (0.5, 0, 1, 0, 0.5)],
    "equal positions": [(0.2, 1, 0, 0, 1), (0.5, 0, 1, 0, 1), (0.5, 0, 0, 1, 0), (0.8, 1, 1, 1, 1)],
    "one element": [(0.4, 0.3, 0.6, 0.9, 0.7)],
    "five elements": [(k / 4, k / 4, 1 - k / 4, (k % 2), k / 8) for k in range(5)],
}


@pytest.mark.parametrize("interpolation", ["constant", "linear", "ease", "b-spline"])
@pytest.mark.parametrize("ramp", list(RAMPS))
def test_color_ramp(tmp_path: Path, ramp: str, interpolation: str) -> None:
    """The ramp of a factor g + c (g a gradient of world x in [0, 1], c = -0.25 and +0.5, so the
    factor leaves [0, 1] on both sides), its color and alpha outputs; b-spline is linear."""
    elements = RAMPS[ramp]
    p = np.column_stack([np.linspace(-0.1, 1.1, 49), np.zeros(49), np.zeros(49)])
    p = np.vstack([p, [[0.5, 0, 0], [0.75, 0, 0], [0.2, 0, 0]]])  # at the positions
    g = np.clip(p[:, 0], 0, 1)
    for c in (-0.25, 0.5):
        factor = {
            "type": "mix",
            "blend type": "add",
            "factor": 1,
            "a": {"type": "gradient", "vector": {"type": "coord", "coordinate": "world"}},
            "b": c,
        }
        expected = ramp_reference(
            elements, "linear" if interpolation == "b-spline" else interpolation, g + c
        )
        for output in ("color", "float"):
            texture = {
                "type": "color ramp",
                "factor": factor,
                "color mode": "rgb",
                "interpolation": interpolation,
                "hue interpolation": "near",
                "elements": [
                    {"position": e[0], "color": [*e[1:4], 1.0], "alpha": e[4]} for e in elements
                ],
                "output": output,
            }
            got = evaluate(textured_scene(texture), tmp_path, p)
            want = expected[:, :3] if output == "color" else expected[:, 3:]
            assert np.allclose(got, want, atol=2e-6), (c, output, np.abs(got - want).max())


def test_facing_mix_on_a_sphere_matches_the_closed_form(tmp_path: Path) -> None:
    """A mix of black and white diffuse by ``facing`` (blend 1/2) on a unit sphere under a
    uniform background of 1, one bounce: a pixel's expected value is the footprint average of
    1 - |n . wo| (the white leaf reflects exactly 1, the black 0): 0 at the centre, towards 1
    along the silhouette. Compared with the closed form supersampled over each pixel."""
    res, spp = 24, 256
    fov = 40.0
    scene = {
        "camera": {
            "transform": {"from": [0, 0, 4], "at": [0, 0, 0], "up": [0, 1, 0]},
            "vertical fov": fov,
            "resolution": [res, res],
        },
        "background": 1.0,
        "integrator": {"type": "path tracer mis", "max bounces": 1},
        "materials": [
            {
                "type": "mix",
                "name": "m",
                "a": {"type": "diffuse", "color": 0.0},
                "b": {"type": "diffuse", "color": 1.0},
                "factor": {"type": "facing", "blend": 0.5},
            }
        ],
        "surfaces": [{"type": "sphere", "radius": 1, "material": "m"}],
    }
    image = render_image(scene, tmp_path, spp)[..., 0]
    # the closed form: rays through an 8x8 grid in each pixel; background (1) where they miss
    sub = 8
    k = (np.arange(res * sub) + 0.5) / (res * sub)
    tan = np.tan(np.radians(fov / 2))
    sx, sy = np.meshgrid((2 * k - 1) * tan, (1 - 2 * k) * tan)
    d = np.stack([sx, sy, -np.ones_like(sx)], axis=-1)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o = np.array([0.0, 0.0, 4.0])
    b = d @ o
    disc = b * b - (o @ o - 1)
    t = -b - np.sqrt(np.maximum(disc, 0))
    n = o + t[..., None] * d
    value = np.where(disc > 0, 1 - np.abs(np.sum(n * -d, axis=-1)), 1.0)
    expected = value.reshape(res, sub, res, sub).mean(axis=(1, 3))
    sigma = np.sqrt(np.maximum(expected * (1 - expected), 1e-4) / spp)
    assert np.abs(image - expected).mean() < 0.015
    assert np.all(np.abs(image - expected) < 5 * sigma + 0.02)
    centre = image[res // 2 - 1 : res // 2 + 1, res // 2 - 1 : res // 2 + 1]
    assert centre.mean() < 0.03  # head on: facing 0
    on_sphere = expected < 1.0
    ring = on_sphere & (expected > 0.6)  # the silhouette's pixels
    assert ring.sum() > 8 and np.abs(image[ring] - expected[ring]).mean() < 0.03
