"""Camera-relative flattening (pyrt/flatten.py world_offset): a scene far from the origin is
flattened relative to its camera, and everything with a world-space meaning adds it back.

- Ordinary scenes (the shipped ones, the stress matrix's near cases) get offset exactly 0 and
  no WORLD_OFFSET define (their arrays are then today's, bit for bit).
- A far scene's offset is exact in float32 and its float32 positions are the float64 world
  positions minus the offset, rounded once.
- World and object texture coordinates far from the origin equal the same texture near it:
  world within one float32 rounding of the world position, object coordinates (small
  numbers) within 1e-5; the background's direction is unchanged.
- The tile path (what a distributed worker runs: it loads the scene from the bundle's bytes)
  and the scene cache give the far scene's render bit for bit.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pyrt import layout, stress
from pyrt.distributed import TileOptions, bundle_scene, render_tile
from pyrt.flatten import OFFSET_BITS, flatten
from pyrt.render import Renderer
from pyrt.scene import load_scene
from pyrt.scene_cache import load_flat_scene
from tests.harness import harness, scene_from_dict

ROOT = Path(__file__).resolve().parent.parent
FAR = np.array([1.0e6 + 3.25, -2.0e6 + 0.5, 5.0e5])
FAR_CASES = {"scene 1e6 from the origin", "scene 1e6 from the origin, 4096 units wide"}


@pytest.mark.parametrize("path", sorted((ROOT / "scenes").glob("*.json")), ids=lambda p: p.name)
def test_shipped_scenes_get_offset_zero(path):
    flat = flatten(load_scene(path))
    assert np.array_equal(flat.world_offset, np.zeros(3))
    assert "WORLD_OFFSET" not in flat.defines


def test_stress_scenes_near_the_origin_get_offset_zero(tmp_path):
    for case in stress.select("ci"):
        if case.check == "unsupported":
            continue
        flat = flatten(stress.load(case.scene(tmp_path), tmp_path))
        far = case.name in FAR_CASES
        assert np.any(flat.world_offset != 0) == far, case.name


def test_far_offset_is_exact_and_positions_are_relative(tmp_path):
    data = stress.box_scene(16.0, tuple(FAR))
    scene = scene_from_dict(data, tmp_path)
    flat = flatten(scene)
    offset = flat.world_offset
    assert np.all(offset != 0)
    assert np.array_equal(offset.astype(np.float32).astype(np.float64), offset)
    eye = scene.camera.to_world[:3, 3]
    grid = 2.0 ** (np.ceil(np.log2(np.abs(eye).max())) - OFFSET_BITS)
    assert np.array_equal(np.round(offset / grid) * grid, offset)
    assert np.abs(flat.camera["origin"][0] - (eye - offset)).max() == 0.0  # exact: on the grid
    assert np.abs(flat.camera["origin"][0]).max() <= grid / 2
    centres = flat.shapes["center"][: flat.shape_count]
    expected = np.array([s.center - offset for s in scene.shapes], np.float32)
    assert np.array_equal(centres, expected)
    # the same scene at the origin has the same shapes, to float32 rounding of the far one
    near = flatten(scene_from_dict(stress.box_scene(16.0), tmp_path))
    assert np.array_equal(near.world_offset, np.zeros(3))
    shift = (FAR - offset).astype(np.float32)
    assert np.allclose(centres, near.shapes["center"][: near.shape_count] + shift, atol=1e-5)


TEXTURES = [(c, a) for c in ("world", "object") for a in "xyz"]  # material i: TEXTURES[i]
LOCAL_TRIANGLE = np.array([[-2.0, -2.0, 0.0], [2.0, -2.0, 0.0], [2.0, 2.0, 0.0]])


def _coordinate_scene(centre) -> dict:
    """A quad (space 0), a sphere (space 1) and a triangle (space 2) around ``centre``, and one
    material per (coordinate, axis) of TEXTURES: Separate XYZ of that coordinate. Near and
    far, one program each (the tests' kernels take a while to compile)."""
    centre = [float(v) for v in centre]
    materials = [
        {"type": "diffuse", "name": f"{c} {a}",
         "color": {"type": "separate", "mode": "xyz", "component": a,
                   "input": {"type": "coord", "coordinate": c}}}
        for c, a in TEXTURES
    ]  # fmt: skip
    at = {"translate": centre}
    return {
        "camera": {"transform": {"from": [centre[0], centre[1], centre[2] + 6.0],
                                 "at": centre, "up": [0, 1, 0]}, "resolution": [8, 8]},
        "background": 0,
        "materials": materials,
        "surfaces": [
            {"type": "quad", "size": 4.0, "material": "world x", "transform": at},
            {"type": "sphere", "radius": 2.0, "material": "world x", "transform": at},
            {"type": "triangle", "positions": (np.asarray(centre) + LOCAL_TRIANGLE).tolist(),
             "material": "world x"},
        ],
    }  # fmt: skip


def _evaluate(scene: dict, directory: Path, texture: tuple[str, str], p, space: int):
    """tests/test_textures.py's evaluate, of material TEXTURES.index(texture)'s color."""
    parsed = scene_from_dict(scene, directory)
    flat = flatten(parsed)
    h = harness(flat)
    count = len(p)
    n = np.tile([0.0, 0.0, 1.0], (count, 1)).astype(np.float32)
    root = int(parsed.materials[TEXTURES.index(texture)].textures[layout.TEXTURED_COLOR])
    out, ob = h.output((count, 3))
    uv = np.zeros((count, 2), np.float32)
    h.run("texture_eval_batch", count, *h.scene_args, np.int32(root), np.int32(count),
          h.buffer(np.asarray(p, np.float32)), h.buffer(n), h.buffer(uv),
          h.buffer(np.full(count, space, np.int32)), h.buffer(n), ob)  # fmt: skip
    return h.read(out, ob)[:, 0].astype(np.float64), flat


def _points(surface: str) -> np.ndarray:
    rng = np.random.default_rng(7)
    if surface == "sphere":
        d = rng.normal(size=(64, 3))
        return 2.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
    return np.column_stack([rng.uniform(-2, 2, (64, 2)), np.zeros(64)])


@pytest.mark.parametrize("axis", "xyz")
def test_world_coordinates_far_equal_near(tmp_path, axis):
    k = "xyz".index(axis)
    local = _points("quad")
    far_scene = _coordinate_scene(FAR)
    offset = flatten(scene_from_dict(far_scene, tmp_path)).world_offset
    far, flat = _evaluate(far_scene, tmp_path, ("world", axis), FAR + local - offset, 0)
    assert np.any(flat.world_offset != 0) and "WORLD_OFFSET" in flat.defines
    near, _ = _evaluate(_coordinate_scene((0, 0, 0)), tmp_path, ("world", axis), local, 0)
    world = FAR[k] + local[:, k]
    # the world position to one float32 rounding (of the relative point, then of the sum)
    ulp = np.spacing(np.float32(np.abs(world).max())).astype(np.float64)
    assert np.abs(far - world).max() <= ulp
    assert np.abs((far - FAR[k]) - near).max() <= ulp + 1e-6
    # the background's coordinates are its direction, whatever the offset
    d = np.tile([[0.0, 0.6, 0.8]], (4, 1))
    background, _ = _evaluate(far_scene, tmp_path, ("world", axis), d, -1)
    assert np.allclose(background, d[:, k], atol=1e-7)


@pytest.mark.parametrize(("surface", "space"), [("quad", 0), ("sphere", 1)])
def test_object_coordinates_far_equal_near(tmp_path, surface, space):
    local = _points(surface)
    far_scene = _coordinate_scene(FAR)
    offset = flatten(scene_from_dict(far_scene, tmp_path)).world_offset
    for k, axis in enumerate("xyz"):
        far, _ = _evaluate(far_scene, tmp_path, ("object", axis), FAR + local - offset, space)
        near, _ = _evaluate(_coordinate_scene((0, 0, 0)), tmp_path, ("object", axis), local,
                            space)  # fmt: skip
        # small object coordinates stay exact to float32 rounding near the camera, far or not
        assert np.abs(far - local[:, k]).max() <= 1e-5, axis
        assert np.abs(far - near).max() <= 1e-5, axis


def test_mesh_object_coordinates_are_world_coordinates(tmp_path):
    """A mesh's object space is world space: far, the coordinate is the world position."""
    far_scene = _coordinate_scene(FAR)
    offset = flatten(scene_from_dict(far_scene, tmp_path)).world_offset
    points = FAR + np.array([[0.5, -1.0, 0.0], [1.5, -1.5, 0.0]])
    for k, axis in enumerate("xyz"):
        value, _ = _evaluate(far_scene, tmp_path, ("object", axis), points - offset, 2)
        ulp = np.spacing(np.float32(np.abs(points[:, k]).max()))
        assert np.abs(value - points[:, k]).max() <= ulp, axis


def test_far_scene_tiles_and_scene_cache_equal_the_render(tmp_path):
    path = tmp_path / "far.json"
    path.write_text(json.dumps(stress.box_scene(16.0, tuple(FAR), res=16)))
    renderer = Renderer(load_scene(path))
    assert np.any(renderer.flat.world_offset != 0)
    single = renderer.render(spp=4, seed=3)
    # the tiles a worker renders, from the scene's bytes (it loads and flattens them itself)
    bundle = bundle_scene(path)
    options = TileOptions(4, 3, None, None)
    tiles = [render_tile(bundle, options, rows) for rows in ((0, 5), (5, 16))]
    assert np.array_equal(np.concatenate([t.image for t in tiles]), single.image)
    # the scene cache keeps the offset with the arrays it applies to
    folder = tmp_path / "cache"
    first = load_flat_scene(path, folder=folder)
    second = load_flat_scene(path, folder=folder)
    assert not first.cached and second.cached
    assert np.array_equal(second.flat.world_offset, renderer.flat.world_offset)
    assert np.array_equal(second.flat.camera, renderer.flat.camera)
    cached = Renderer(second.scene, flat=second.flat).render(spp=4, seed=3)
    assert np.array_equal(cached.image, single.image)
