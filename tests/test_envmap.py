"""Environment maps (pyrt/envmap.py, kernels/lights.cl HAS_ENVMAP): Blender's equirectangular
convention, the sampling distribution (chi-square, the pdf against numpy, its integral over the
sphere), renders against closed forms and a constant background, a Mitsuba 3 envmap cross-check
with a rotated-map negative control, and bad input."""

from __future__ import annotations

import math
from pathlib import Path

import harness
import numpy as np
import pytest
from chi2 import assert_points_follow_pdf

import pyrt
from pyrt.envmap import (
    bilinear_pdf,
    direction_to_uv,
    pdf_of_directions,
    sampling_weights,
    uv_to_direction,
)
from pyrt.errors import SceneError
from pyrt.flatten import flatten
from pyrt.image_io import write_exr

CAMERA = {
    "transform": {"from": [0, -4, 1.5], "at": [0, 0, 0.3], "up": [0, 0, 1]},
    "vertical fov": 40,
    "resolution": [24, 24],
}
GREY = {"type": "diffuse", "name": "grey", "color": 0.6}


def write_map(path: Path, rgb_top_first: np.ndarray) -> str:
    """An EXR (linear) with row 0 the image's top, as files store it; its file name."""
    write_exr(path, np.asarray(rgb_top_first, np.float32))
    return path.name


def env_scene(filename: str, surfaces=None, integrator="path tracer mis", **env) -> dict:
    return {
        "camera": CAMERA,
        "integrator": {"type": integrator},
        "background": {"type": "envmap", "filename": filename, **env},
        "materials": [GREY],
        "surfaces": surfaces
        if surfaces is not None
        else [
            {"type": "sphere", "radius": 0.5, "material": "grey",
             "transform": {"translate": [0, 0, 0.5]}},
            {"type": "quad", "size": 6, "material": "grey"},
        ],
    }  # fmt: skip


def evaluate(h: harness.Harness, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """envmap_eval_batch: (radiance, pdf with selection) along directions."""
    n = len(dirs)
    rad, rb = h.output((n, 3))
    pdf, pb = h.output(n)
    h.run(
        "envmap_eval_batch", n, *h.scene_args, np.int32(n),
        h.buffer(np.asarray(dirs, np.float32)), rb, pb,
    )  # fmt: skip
    return h.read(rad, rb).astype(np.float64), h.read(pdf, pb).astype(np.float64)


def sample(h: harness.Harness, u: np.ndarray):
    n = len(u)
    wi, wb = h.output((n, 3))
    dist, db = h.output(n)
    li, lb = h.output((n, 3))
    pdf, pb = h.output(n)
    refs = np.zeros((n, 3), np.float32)
    h.run(
        "light_sample_batch", n, *h.scene_args, np.int32(n), h.buffer(refs),
        h.buffer(u.astype(np.float32)), wb, db, lb, pb,
    )  # fmt: skip
    return [h.read(a, b).astype(np.float64) for a, b in ((wi, wb), (li, lb), (pdf, pb))]


def random_map(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    img = rng.random((h, w, 3)) ** 3 * 4.0
    img[rng.random((h, w)) < 0.1] = 0.0  # some black pixels: never sampled
    return img


# --- the convention -------------------------------------------------------------------------
def test_blender_direction_convention(tmp_path: Path) -> None:
    """u = 0.5 - atan2(y, x) / (2 pi), v = 0.5 + elevation / pi, Z up, v = 1 the file's top row:
    +X is the centre column, +Y a quarter from the left, +Z the top row."""
    rng = np.random.default_rng(3)
    img = rng.random((4, 8, 3))  # row 0 = top
    name = write_map(tmp_path / "m.exr", img)
    h = harness.harness(harness.scene_from_dict(env_scene(name, interpolation="closest"), tmp_path))
    cases = {
        (1.0, -0.05, 0.1): img[1, 4],  # just right of the centre, just above the horizon
        (1.0, 0.05, -0.1): img[2, 3],  # just left of it, just below
        (-0.3, 1.0, 3.0): img[0, 1],  # towards +Y (u = 0.25) past it, high up: the top row
        (-0.1, -1.0, -3.0): img[3, 6],  # towards -Y (u = 0.75), low: the bottom row
        (-1.0, -0.01, 0.05): img[1, 7],  # -X: the right edge (u -> 1) ...
        (-1.0, 0.01, 0.05): img[1, 0],  # ... and the left edge (u -> 0)
    }
    dirs = np.array(list(cases), np.float64)
    radiance, _ = evaluate(h, dirs / np.linalg.norm(dirs, axis=1, keepdims=True))
    np.testing.assert_allclose(radiance, np.array(list(cases.values())), rtol=1e-5)
    # the numpy convention and its inverse
    uv = rng.random((100, 2))
    np.testing.assert_allclose(direction_to_uv(uv_to_direction(uv)), uv, atol=1e-12)
    np.testing.assert_allclose(
        direction_to_uv([[1.0, 0, 0], [0, 1.0, 0]]), [[0.5, 0.5], [0.25, 0.5]]
    )


# --- the distribution -----------------------------------------------------------------------
@pytest.mark.parametrize("interpolation", ["closest", "linear"])
def test_sampling_chi2_and_pdf(tmp_path: Path, interpolation: str) -> None:
    rng = np.random.default_rng(7)
    img = random_map(rng, 20, 40)
    name = write_map(tmp_path / "m.exr", img)
    scene = harness.scene_from_dict(
        env_scene(name, interpolation=interpolation, strength=2.0), tmp_path
    )
    h = harness.harness(scene)
    linear = interpolation == "linear"
    weights = sampling_weights(img[::-1], linear)  # bottom row first
    u = np.random.default_rng(11).random((200_000, 4), dtype=np.float32)
    wi, li, pdf = sample(h, u)
    ok = pdf > 0
    assert ok.mean() > 0.999
    uv = direction_to_uv(wi[ok])
    p_cells = weights / weights.sum() * weights.size  # the density over (u, v), per pixel

    def density(p: np.ndarray) -> np.ndarray:
        if linear:  # bilinear between texel centres: exact at the sub-bins' midpoints
            return bilinear_pdf(weights, p)
        i = np.clip((p[..., 0] * 40).astype(int), 0, 39)
        j = np.clip((p[..., 1] * 20).astype(int), 0, 19)
        return p_cells[j, i]

    # bins with edges at the pixels' edges and (linear) at the texel centres, where the
    # bilinear density has its kinks
    bins = (80, 40) if linear else (40, 20)
    assert_points_follow_pdf(uv, density, "square", 2, bins=bins, sub=2, what="envmap")
    # the pdf sampling returns, the pdf escaping rays get, and numpy's agree, away from pixel
    # edges: a float32 direction within rounding (1e-5 of a pixel) of one may read either
    # pixel's pdf (the CDF sampler met one at seeds 17 and 18 of u, the alias sampler at 11)
    cells = direction_to_uv(wi) * [40, 20]
    clear = ok & np.all(np.abs(cells - np.round(cells)) > 1e-5, axis=1)
    assert clear.mean() > 0.999
    reference = pdf_of_directions(weights, wi[clear], linear=linear)
    np.testing.assert_allclose(pdf[clear], reference, rtol=2e-3)
    radiance, pdf_eval = evaluate(h, wi[clear][:2000])
    np.testing.assert_allclose(pdf_eval, reference[:2000], rtol=2e-3)
    np.testing.assert_allclose(radiance, li[clear][:2000], rtol=1e-3, atol=1e-5)
    # wherever the (filtered) radiance is not 0 the pdf is not either: no bias
    dirs = np.random.default_rng(2).normal(size=(20_000, 3))
    radiance, pdf_eval = evaluate(h, dirs / np.linalg.norm(dirs, axis=1, keepdims=True))
    assert np.all(pdf_eval[radiance.max(axis=1) > 0] > 0)


def test_pdf_integrates_to_one(tmp_path: Path) -> None:
    img = random_map(np.random.default_rng(5), 16, 32)
    name = write_map(tmp_path / "m.exr", img)
    h = harness.harness(harness.scene_from_dict(env_scene(name), tmp_path))
    n_u, n_v = 640, 320  # midpoints: exact per pixel (20 x 20 sub-cells each)
    uu, vv = np.meshgrid((np.arange(n_u) + 0.5) / n_u, (np.arange(n_v) + 0.5) / n_v)
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    dirs = uv_to_direction(uv)
    _, pdf = evaluate(h, dirs)
    sin_theta = np.sin(math.pi * (1.0 - uv[:, 1]))
    integral = np.sum(pdf * 2 * math.pi**2 * sin_theta) / (n_u * n_v)
    assert abs(integral - 1.0) < 2e-3, integral


def test_linear_density_follows_the_bilinear_radiance(tmp_path: Path) -> None:
    """Under linear lookups the density over (u, v) is the bilinear interpolation, between texel
    centres, of luminance x sin(theta) at the texels, so along a texel row the radiance over the
    density is one constant, across a one-pixel sun's rim too (a density constant per pixel,
    before, made it swing by the sun's ratio to the sky within a pixel)."""
    from pyrt.envmap import LUMINANCE

    img = random_map(np.random.default_rng(9), 8, 16)
    img[4, 7] = 500.0  # a one-pixel sun (row 3 from the bottom)
    name = write_map(tmp_path / "m.exr", img)
    h = harness.harness(harness.scene_from_dict(env_scene(name), tmp_path))
    sub = 8
    u = (np.arange(16 * sub) + 0.5) / (16 * sub)
    for j in (0, 3, 4, 7):  # texel rows, bottom first, the sun's among them
        v = (j + 0.5) / 8
        uv = np.stack([u, np.full_like(u, v)], axis=1)
        radiance, pdf = evaluate(h, uv_to_direction(uv))
        sin_theta = math.sin(math.pi * (1.0 - v))
        p_uv = pdf.astype(np.float64) * 2 * math.pi**2 * sin_theta
        ratio = (radiance.astype(np.float64) @ LUMINANCE) / p_uv
        np.testing.assert_allclose(ratio, ratio.mean(), rtol=2e-3)
        weights = sampling_weights(img[::-1], True)
        np.testing.assert_allclose(p_uv, bilinear_pdf(weights, uv), rtol=2e-3)
    # between rows the density is bilinear too: numpy's of the texel values
    uv = np.random.default_rng(3).random((4000, 2))
    _, pdf = evaluate(h, uv_to_direction(uv))
    want = pdf_of_directions(sampling_weights(img[::-1], True), uv_to_direction(uv), linear=True)
    np.testing.assert_allclose(pdf, want, rtol=2e-3)


# --- renders --------------------------------------------------------------------------------
def block_means(result, blocks: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Means of blocks x blocks regions (per channel) and their standard errors."""
    h, w = result.image.shape[:2]
    img = result.image.reshape(blocks, h // blocks, blocks, w // blocks, 3)
    var = result.variance_of_mean.reshape(blocks, h // blocks, blocks, w // blocks, 3)
    n = (h // blocks) * (w // blocks)
    return img.mean(axis=(1, 3)), np.sqrt(var.sum(axis=(1, 3))) / n


def assert_same(a, b, what: str, z_max: float = 5.0) -> None:
    ma, sa = block_means(a)
    mb, sb = block_means(b)
    z = (ma - mb) / np.sqrt(sa**2 + sb**2 + 1e-30)
    assert np.abs(z).max() < z_max, f"{what}: max |z| {np.abs(z).max():.2f}"


def test_constant_envmap_equals_constant_background(tmp_path: Path) -> None:
    color = [0.8, 0.6, 0.4]
    name = write_map(tmp_path / "c.exr", np.tile(color, (4, 8, 1)))
    results = {}
    for integrator in ("path tracer mats", "path tracer nee", "path tracer mis", "volpath"):
        env = env_scene(name, integrator=integrator)
        flat = dict(env, background=color)
        r_env = pyrt.render(harness.scene_from_dict(env, tmp_path), spp=64, seed=1)
        r_bg = pyrt.render(harness.scene_from_dict(flat, tmp_path), spp=64, seed=2)
        assert r_env.stats.dropped_samples == 0
        assert_same(r_env, r_bg, f"{integrator}: envmap vs background")
        results[integrator] = r_env
    for integrator in ("path tracer mats", "path tracer nee", "volpath"):
        assert_same(results[integrator], results["path tracer mis"], f"{integrator} vs mis")


@pytest.mark.parametrize("integrator", ["path tracer nee", "path tracer mis", "volpath"])
def test_single_bright_pixel_lights_a_plane(tmp_path: Path, integrator: str) -> None:
    """A black map but for one pixel of radiance L (closest lookup) over a diffuse plane of
    albedo rho: the plane's radiance is rho / pi L (2 pi / W) (sin^2 theta_b - sin^2 theta_a)/2,
    the cosine-weighted solid angle of the pixel (polar angles theta_a < theta_b)."""
    h_px, w_px, row, col, radiance = 32, 64, 7, 20, 50.0  # row 7 from the top
    img = np.zeros((h_px, w_px, 3))
    img[row, col] = radiance
    name = write_map(tmp_path / "p.exr", img)
    rho = 0.6
    data = env_scene(
        name,
        surfaces=[{"type": "quad", "size": 1000, "material": "grey"}],
        integrator=integrator,
        interpolation="closest",
    )
    data["camera"] = {
        "transform": {"from": [0, 0, 1], "at": [0, 0, 0], "up": [0, 1, 0]},
        "vertical fov": 20,
        "resolution": [16, 16],
    }
    result = pyrt.render(harness.scene_from_dict(data, tmp_path), spp=16, seed=1)
    theta_a, theta_b = math.pi * row / h_px, math.pi * (row + 1) / h_px
    expected = (
        rho
        / math.pi
        * radiance
        * (2 * math.pi / w_px)
        * (math.sin(theta_b) ** 2 - math.sin(theta_a) ** 2)
        / 2
    )
    mean = result.image.mean(axis=(0, 1))
    sigma = math.sqrt(result.variance_of_mean.mean(axis=(0, 1)).sum() / result.image[..., 0].size)
    assert np.all(np.abs(mean - expected) < 4 * sigma + 1e-4 * expected), (mean, expected, sigma)
    assert np.all(np.abs(mean / expected - 1) < 0.01), (mean, expected)


# --- Mitsuba 3 ------------------------------------------------------------------------------
def smooth_sky(h: int, w: int) -> np.ndarray:
    """A smooth map (row 0 the top): a sky gradient and a broad bright blob towards +Y at 35
    degrees of elevation (Blender's convention)."""
    uu, vv = np.meshgrid((np.arange(w) + 0.5) / w, 1.0 - (np.arange(h) + 0.5) / h)
    d = uv_to_direction(np.stack([uu, vv], axis=-1))
    elevation = math.radians(35)
    blob_dir = np.array([0.0, math.cos(elevation), math.sin(elevation)])
    blob = 12.0 * np.exp((d @ blob_dir - 1.0) / 0.04)
    sky = 0.2 + 0.3 * np.clip(d[..., 2], 0, 1)
    return np.stack([sky + blob, sky + 0.8 * blob, sky + 0.5 * blob], axis=-1)


def test_mitsuba_envmap_crosscheck(tmp_path: Path) -> None:
    """pyrt.compare exports the map to Mitsuba's envmap (its axes: to_world takes a local l to
    (l.z, l.x, l.y); its rows resampled to v_top = k / (2H), exact for bilinear lookups); a map
    turned a quarter about Z must fail the same comparison."""
    mi = pytest.importorskip("mitsuba")
    from pyrt.compare import compare_images, mitsuba_scene_dict, render_scene_dict_seeds

    name = write_map(tmp_path / "sky.exr", smooth_sky(32, 64))
    scene = harness.scene_from_dict(env_scene(name, strength=[1.0, 0.9, 1.1]), tmp_path)
    result = pyrt.render(scene, spp=256, seed=1)
    mi.set_variant("scalar_rgb")
    exported = mitsuba_scene_dict(scene, 128, 0)
    comparison = compare_images(
        result, render_scene_dict_seeds(exported, 128, range(1, 9)), blocks=4, alpha=1e-4
    )
    print(comparison.report())
    assert comparison.ok, comparison.report()
    turn = np.eye(4)
    turn[:2, :2] = [[0.0, -1.0], [1.0, 0.0]]
    to_world = np.array(exported["background"]["to_world"].matrix)
    exported["background"]["to_world"] = mi.ScalarTransform4f(turn @ to_world)
    rotated = compare_images(
        result, render_scene_dict_seeds(exported, 128, range(1, 9)), blocks=4, alpha=1e-4
    )
    assert not rotated.ok, rotated.report()
    # closest lookups have no exact Mitsuba equivalent
    closest = harness.scene_from_dict(env_scene(name, interpolation="closest"), tmp_path)
    with pytest.raises(ValueError, match="closest"):
        mitsuba_scene_dict(closest, 4, 0)


# --- bad input ------------------------------------------------------------------------------
def parse_error(data: dict, directory: Path) -> str:
    with pytest.raises(SceneError) as info:
        harness.scene_from_dict(data, directory)
    message = str(info.value)
    assert "\n" not in message
    return message


def test_bad_envmaps(tmp_path: Path) -> None:
    message = parse_error(env_scene("nothing.exr"), tmp_path)
    assert "background.filename" in message and "no such file" in message
    (tmp_path / "fake.hdr").write_text("not an image")
    message = parse_error(env_scene("fake.hdr"), tmp_path)
    assert "background.filename" in message and "cannot read" in message
    wrapped = env_scene("x")
    wrapped["background"] = {
        "type": "background",
        "color": {"type": "envmap", "filename": "no.png"},
    }
    assert "background.color.filename" in parse_error(wrapped, tmp_path)
    name = write_map(tmp_path / "ok.exr", np.ones((2, 4, 3)))
    message = parse_error(env_scene(name, strength=-1), tmp_path)
    assert "background.strength" in message
    message = parse_error(env_scene(name, bogus=1), tmp_path)
    assert "bogus" in message


def test_image_background_and_background_wrapper_are_envmaps(tmp_path: Path) -> None:
    name = write_map(tmp_path / "ok.exr", np.ones((2, 4, 3)))
    for background in (
        {"type": "image", "filename": name},
        {"type": "background", "color": {"type": "envmap", "filename": name}, "strength": 3},
    ):
        data = env_scene(name)
        data["background"] = background
        scene = harness.scene_from_dict(data, tmp_path)
        assert scene.envmap is not None
    assert np.allclose(scene.envmap.strength, 3)


def test_scene_without_envmap_compiles_none_of_it() -> None:
    flat = flatten(pyrt.load_scene("scenes/cornell_box.json"))
    assert "HAS_ENVMAP" not in flat.flags and "ENVMAP_LIGHT" not in flat.defines


@pytest.mark.parametrize("integrator", ["path tracer mis", "volpath"])
def test_albedo_aov_sees_the_envmap(tmp_path: Path, integrator: str) -> None:
    """Pixels that see the map directly get its (clamped) radiance as their albedo."""
    name = write_map(tmp_path / "c.exr", np.tile([0.5, 0.25, 2.0], (4, 8, 1)))
    data = env_scene(name, surfaces=[], integrator=integrator)
    scene = harness.scene_from_dict(data, tmp_path)
    result = pyrt.Renderer(scene, aovs=("albedo", "normal")).render(spp=2, seed=1)
    np.testing.assert_allclose(
        result.aovs["albedo"], np.broadcast_to([0.5, 0.25, 1.0], (24, 24, 3)), rtol=1e-5
    )
    np.testing.assert_allclose(
        result.image, np.broadcast_to([0.5, 0.25, 2.0], (24, 24, 3)), rtol=1e-5
    )


def rotation_z(degrees: float) -> np.ndarray:
    a = math.radians(degrees)
    m = np.eye(4)
    m[:2, :2] = [[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]
    return m


def test_mapping_rotation(tmp_path: Path) -> None:
    """The exporter's Mapping node on the world texture: the map is looked up along R d (R the
    mapping's rotation), sampled exactly (pdf and samples through R), as nested coord/mapping."""
    img = random_map(np.random.default_rng(9), 20, 40)
    name = write_map(tmp_path / "m.exr", img)
    r4 = rotation_z(90.0) @ np.array(
        [[1, 0, 0, 0], [0, 0.6, -0.8, 0], [0, 0.8, 0.6, 0], [0, 0, 0, 1.0]]
    )
    r = r4[:3, :3]
    vector = {
        "type": "mapping",
        "vector type": "point",
        "transform": (2.0 * r4).tolist(),  # a uniform scale changes nothing
        "vector": {"type": "coord", "coordinate": "generated"},
    }
    vector["transform"][3] = [0, 0, 0, 1]
    turned = harness.harness(
        harness.scene_from_dict(env_scene(name, interpolation="closest", vector=vector), tmp_path)
    )
    plain = harness.harness(
        harness.scene_from_dict(env_scene(name, interpolation="closest"), tmp_path)
    )
    dirs = np.random.default_rng(4).normal(size=(5000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    rad_t, pdf_t = evaluate(turned, dirs)
    rad_p, pdf_p = evaluate(plain, dirs @ r.T)
    np.testing.assert_allclose(rad_t, rad_p, rtol=1e-5)
    np.testing.assert_allclose(pdf_t, pdf_p, rtol=1e-3)
    weights = sampling_weights(img[::-1], False)
    wi, _, pdf = sample(turned, np.random.default_rng(12).random((100_000, 4), dtype=np.float32))
    ok = pdf > 0
    np.testing.assert_allclose(pdf[ok], pdf_of_directions(weights, wi[ok], r), rtol=2e-3)
    p_cells = weights / weights.sum() * weights.size

    def density(p: np.ndarray) -> np.ndarray:
        i = np.clip((p[..., 0] * 40).astype(int), 0, 39)
        j = np.clip((p[..., 1] * 20).astype(int), 0, 19)
        return p_cells[j, i]

    uv = direction_to_uv(wi[ok] @ r.T)
    assert_points_follow_pdf(uv, density, "square", bins=(40, 20), sub=2, what="turned envmap")


def test_bad_envmap_mappings(tmp_path: Path) -> None:
    name = write_map(tmp_path / "ok.exr", np.ones((2, 4, 3)))
    moved = rotation_z(30.0)
    moved[:3, 3] = [0.0, 0.0, 1.0]
    squashed = np.diag([1.0, 2.0, 1.0, 1.0])
    for matrix, words in ((moved, "location"), (squashed, "rotation")):
        vector = {"type": "mapping", "transform": matrix.tolist()}
        message = parse_error(env_scene(name, vector=vector), tmp_path)
        assert "background.vector.transform" in message and words in message
    vector = {"type": "coord", "coordinate": "uv"}
    assert "background.vector.coordinate" in parse_error(env_scene(name, vector=vector), tmp_path)


def test_envmap_texels_are_stored_once(tmp_path: Path) -> None:
    """The envmap reads its own float4 records (pyrt/envmap.py device_data), so the texture
    table keeps only the image's size: the texel buffer is the envmap's data alone. An image
    node on the same file needs the table's texels, and then they are there too."""
    rng = np.random.default_rng(3)
    img = random_map(rng, 16, 32)
    name = write_map(tmp_path / "m.exr", img)
    own = len(flatten(harness.scene_from_dict(env_scene(name), tmp_path)).texels)
    tinted = env_scene(name)
    tinted["materials"] = [dict(GREY, color={"type": "image", "filename": name})]
    both = flatten(harness.scene_from_dict(tinted, tmp_path))
    # device_data: the rotation (12 floats), a float4 per texel, the alias tables of 17 rows
    # of cells (2 floats each) and their 17 x 32 entries (2 floats each), padded to float4s
    expected = 12 + 4 * 16 * 32 + 2 * 17 + 2 * 17 * 32
    assert own == expected + (-expected % 4)
    assert len(both.texels) == own + 4 * 16 * 32  # the image once more, as float32 RGBA
