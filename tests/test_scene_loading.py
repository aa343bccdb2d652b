"""Loading darts scenes: every transform form, the camera keys (a thin lens renders the
defocus it should), and inline materials."""

from __future__ import annotations

import math

import numpy as np
import pytest
from harness import scene_from_dict
from scipy.stats import norm

import pyrt
from pyrt import layout
from pyrt.jsonpath import Node
from pyrt.transform import parse_transform, transform_point, transform_vector


def xf(value) -> np.ndarray:
    return parse_transform(Node(value, "<test>", "transform"))


def test_look_at_frame_and_to_alias():
    eye, target, up = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.5, -1.0]), np.array([0, 1, 0.0])
    m = xf({"from": eye.tolist(), "at": target.tolist(), "up": up.tolist()})
    z = (eye - target) / np.linalg.norm(eye - target)  # local z points back at the viewer
    x = np.cross(up, z) / np.linalg.norm(np.cross(up, z))
    y = np.cross(z, x)
    assert np.allclose(m[:3, :3], np.column_stack([x, y, z]))
    assert np.allclose(m[:3, 3], eye) and np.allclose(m[3], [0, 0, 0, 1])
    assert np.array_equal(m, xf({"from": eye.tolist(), "to": target.tolist(), "up": up.tolist()}))
    # up defaults to +y
    assert np.array_equal(m, xf({"from": eye.tolist(), "at": target.tolist()}))


def test_frame_from_origin_and_axes():
    m = xf({"o": [1, 2, 3], "x": [0, 1, 0], "y": [0, 0, 2], "z": [3, 0, 0]})
    assert np.allclose(m[:3, :3], [[0, 0, 3], [1, 0, 0], [0, 2, 0]])
    assert np.allclose(transform_point(m, [0, 0, 0]), [1, 2, 3])
    assert np.allclose(transform_point(m, [1, 1, 1]), [4, 3, 5])


def test_translate_scale_rotate():
    assert np.allclose(transform_point(xf({"translate": [1, 2, 3]}), [1, 1, 1]), [2, 3, 4])
    assert np.allclose(transform_point(xf({"translate": 2}), [0, 0, 0]), [2, 2, 2])
    assert np.allclose(transform_point(xf({"scale": [1, 2, 3]}), [1, 1, 1]), [1, 2, 3])
    assert np.allclose(transform_point(xf({"scale": -2}), [1, 1, 1]), [-2, -2, -2])
    # right-handed, degrees: 90 about z takes x to y; 120 about (1, 1, 1) cycles x -> y -> z
    assert np.allclose(transform_vector(xf({"rotate": [90, 0, 0, 1]}), [1, 0, 0]), [0, 1, 0])
    assert np.allclose(transform_vector(xf({"rotate": [90, 1, 0, 0]}), [0, 0, 1]), [0, -1, 0])
    cycle = xf({"rotate": [120, 1, 1, 1]})
    assert np.allclose(transform_vector(cycle, [1, 0, 0]), [0, 1, 0], atol=1e-12)
    assert np.allclose(transform_vector(cycle, [0, 1, 0]), [0, 0, 1], atol=1e-12)
    # the axis need not be unit length
    assert np.allclose(xf({"rotate": [33, 0, 5, 0]}), xf({"rotate": [33, 0, 1, 0]}))


def test_matrix_is_row_major():
    m = xf({"matrix": [0, -1, 0, 5, 1, 0, 0, 6, 0, 0, 1, 7, 0, 0, 0, 1]})
    assert np.allclose(transform_point(m, [0, 0, 0]), [5, 6, 7])
    assert np.allclose(transform_vector(m, [1, 0, 0]), [0, 1, 0])


def test_lists_apply_in_order():
    """The first entry acts first: [scale 2, translate x] != [translate x, scale 2]."""
    scale_then_move = xf([{"scale": 2}, {"translate": [1, 0, 0]}])
    move_then_scale = xf([{"translate": [1, 0, 0]}, {"scale": 2}])
    assert np.allclose(transform_point(scale_then_move, [1, 0, 0]), [3, 0, 0])
    assert np.allclose(transform_point(move_then_scale, [1, 0, 0]), [4, 0, 0])
    # a longer list equals the product of its entries, last on the left
    ops = [{"rotate": [30, 1, 2, 3]}, {"scale": [1, 2, 0.5]}, {"translate": [1, -2, 3]},
           {"matrix": [1, 0.2, 0, 0, 0, 1, 0, 0, 0.1, 0, 1, 0, 0, 0, 0, 1]},
           {"from": [1, 1, 1], "at": [0, 0, 0]}]  # fmt: skip
    product = np.eye(4)
    for op in ops:
        product = xf(op) @ product
    assert np.allclose(xf(ops), product)
    assert np.array_equal(xf([ops[0]]), xf(ops[0]))
    assert np.array_equal(xf([]), np.eye(4))


def scene_with_camera(camera: dict, surfaces: list | None = None) -> pyrt.Scene:
    return scene_from_dict({"camera": camera, "background": 0, "surfaces": surfaces or []})


def test_camera_keys():
    cam = scene_with_camera(
        {
            "transform": [{"from": [0, 1, 5], "to": [0, 1, 0], "up": [0, 1, 0]}],
            "vertical fov": 35,
            "resolution": [40, 30],
            "focus distance": 4.5,
            "aperture diameter": 0.25,
            "aperture blades": 6,
            "aperture rotation": 30,
            "aperture ratio": 1.5,
        }
    ).camera
    record = cam.record()[0]
    assert (cam.width, cam.height) == (40, 30)
    assert record["tan_half_fov"] == pytest.approx(math.tan(math.radians(17.5)))
    assert record["aspect"] == pytest.approx(40 / 30)
    assert np.allclose(record["origin"], [0, 1, 5])
    assert np.allclose(record["forward"], [0, 0, -1])  # looks along its local -z
    assert np.allclose(record["up"], [0, 1, 0]) and np.allclose(record["right"], [1, 0, 0])
    assert record["lens_radius"] == pytest.approx(0.125)  # half the diameter
    assert record["focus_distance"] == pytest.approx(4.5)
    assert record["aperture_blades"] == 6
    assert record["aperture_rotation"] == pytest.approx(math.radians(30))
    assert record["aperture_ratio"] == pytest.approx(1.5)


def test_camera_defaults():
    cam = scene_with_camera({}).camera
    record = cam.record()[0]
    assert (cam.width, cam.height) == (512, 512)
    assert record["tan_half_fov"] == pytest.approx(1.0)  # 90 degrees
    assert record["lens_radius"] == 0.0  # pinhole
    assert np.allclose(record["forward"], [0, 0, -1]) and np.allclose(record["origin"], 0)


def test_inline_and_named_materials():
    scene = scene_from_dict(
        {
            "camera": {},
            "materials": [{"name": "red", "type": "diffuse", "color": [0.9, 0.1, 0.1]}],
            "surfaces": [
                {"type": "sphere", "material": "red"},
                {"type": "sphere", "material": {"type": "phong", "color": 0.5, "exponent": 7}},
                {"type": "quad", "material": "red"},
                {"type": "quad", "material": {"type": "diffuse"}},
            ],
        }
    )
    indices = [s.material for s in scene.shapes]
    assert indices[0] == indices[2] == 0  # a name refers to one shared material
    assert len(set(indices)) == 3  # each inline material is its own
    phong = scene.materials[indices[1]]
    assert phong.type == layout.MAT_PHONG and phong.exponent == 7 and np.allclose(phong.color, 0.5)
    assert np.allclose(scene.materials[indices[3]].color, 0.8)  # diffuse's default albedo


# --- the thin lens renders the defocus it should ------------------------------------------------

WIDTH, HEIGHT, FOV, DEPTH = 64, 16, 20.0, 3.0
TAN_HALF = math.tan(math.radians(FOV) / 2.0)


def edge_scene(camera: dict) -> dict:
    """Black background; an emitting plane at depth 3 fills the left half of the view, its
    edge on the optical axis (the boundary between pixel columns 31 and 32)."""
    return {
        "background": 0,
        "camera": {"vertical fov": FOV, "resolution": [WIDTH, HEIGHT], **camera},
        "integrator": {"type": "path tracer mis", "max bounces": 0},
        "surfaces": [
            {
                "type": "quad",
                "size": [10, 20],
                "material": {"type": "emission", "color": 1},
                "transform": {"translate": [-5, 0, -DEPTH]},
            }
        ],
    }


def expected_edge_profile(lens_radius: float, focus: float, ratio: float, sub: int = 64):
    """Each column's expected value: the fraction of lens positions whose ray lands on the
    bright half. Through the lens point l, the ray of image point s (in tan units) reaches
    depth D at tan-coordinate s + l_x (1/D - 1/F): a half-plane seen through a uniform disk
    of radius r = R |1/D - 1/F| / ratio, whose area beyond offset u is
    (acos(u) - u sqrt(1 - u^2)) / pi."""
    pixel = 2.0 * TAN_HALF / HEIGHT
    s = (-WIDTH / 2 + np.arange(WIDTH)[:, None] + (np.arange(sub)[None, :] + 0.5) / sub) * pixel
    r = lens_radius * abs(1.0 / DEPTH - 1.0 / focus) / ratio
    if r == 0.0:
        return (s < 0).mean(axis=1)
    u = np.clip(s / r, -1.0, 1.0)
    return ((np.arccos(u) - u * np.sqrt(1.0 - u * u)) / math.pi).mean(axis=1)


def column_profile(camera: dict, spp: int = 64) -> tuple[np.ndarray, np.ndarray]:
    result = pyrt.render(scene_from_dict(edge_scene(camera)), spp=spp, seed=9)
    mean = result.image[..., 0].astype(np.float64).mean(axis=0)
    sigma = np.sqrt(result.variance_of_mean[..., 0].astype(np.float64).sum(axis=0)) / HEIGHT
    return mean, sigma


@pytest.mark.parametrize(
    ("lens", "focus", "ratio"),
    [(0.0, 1.0, 1.0), (0.2, DEPTH, 1.0), (0.2, 1.0, 1.0), (0.3, 6.0, 1.0), (0.2, 1.0, 2.0)],
    ids=["pinhole", "in focus", "focused too near", "focused too far", "anamorphic ratio 2"],
)
def test_thin_lens_defocus(lens: float, focus: float, ratio: float):
    camera = {"focus distance": focus, "aperture diameter": 2 * lens, "aperture ratio": ratio}
    mean, sigma = column_profile(camera)
    expected = expected_edge_profile(lens, focus, ratio)
    # left columns bright, right columns dark: pixel (0, 0) is the top-left corner
    assert mean[0] > 0.99 and mean[-1] < 0.01
    z = float(norm.isf(-math.expm1(math.log1p(-1e-3) / WIDTH) / 2))
    bound = z * sigma + 1e-4  # sharp columns have no noise: float slack only
    excess = np.abs(mean - expected) - bound
    worst = int(np.argmax(excess))
    assert excess.max() <= 0, f"column {worst}: {mean[worst]:.4f} vs {expected[worst]:.4f}"
    blurred = np.count_nonzero((expected > 0.01) & (expected < 0.99))
    if lens == 0.0 or focus == DEPTH:
        assert blurred == 0  # a sharp edge: the profile steps between two columns
    else:
        assert blurred >= 4  # the case is a real defocus, wider than a few pixels
