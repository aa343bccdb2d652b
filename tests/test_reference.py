"""Converged references (pyrt/reference.py, ``pyrt reference``): rendered once, then read from
the cache until the scene, an asset or a setting changes; a corrupt cache entry is rendered
again; Mitsuba's reference agrees with pyrt's; bad input is one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from harness import lit_scene, scene_from_dict

from pyrt import cli, metrics
from pyrt.image_io import read_exr
from pyrt.reference import REFERENCE_SEED, reference_image, scene_assets

SCENE = lit_scene(
    20,
    16,
    surfaces=[
        {"type": "mesh", "filename": "tri.obj", "material": "grey"},
        {"type": "sphere", "radius": 0.6, "material": "grey"},
    ],
)
TRIANGLE = "v -2 -1 -1\nv 2 -1 -1\nv 0 -1 -3\nf 1 2 3\n"


@pytest.fixture
def scene_dir(tmp_path: Path) -> Path:
    (tmp_path / "scene.json").write_text(json.dumps(SCENE))
    (tmp_path / "tri.obj").write_text(TRIANGLE)
    return tmp_path


def test_scene_assets_are_the_files_it_names(scene_dir):
    assert scene_assets(scene_dir / "scene.json") == [(scene_dir / "tri.obj").resolve()]


def test_cached_until_scene_asset_or_setting_changes(scene_dir, tmp_path):
    cache = tmp_path / "cache"
    scene = scene_dir / "scene.json"

    def get(**kw):
        return reference_image(scene, spp=16, cache_folder=cache, **kw)

    first = get()
    assert not first.cached and first.path.is_file()
    again = get()
    assert again.cached and again.key == first.key
    np.testing.assert_array_equal(again.image, first.image)
    assert not get(seed=REFERENCE_SEED + 1).cached  # another setting
    assert not reference_image(scene, spp=32, cache_folder=cache).cached
    assert not get(resolution=(10, 8)).cached
    (scene_dir / "tri.obj").write_text(TRIANGLE.replace("v 0 -1 -3", "v 0 -1 -2.5"))
    changed_asset = get()
    assert not changed_asset.cached and changed_asset.key != first.key
    data = dict(SCENE, background=0.2)
    scene.write_text(json.dumps(data))
    changed_scene = get()
    assert not changed_scene.cached and changed_scene.key != changed_asset.key
    assert changed_scene.image.mean() > changed_asset.image.mean()  # brighter background


def test_corrupt_or_truncated_entry_is_rendered_again(scene_dir, tmp_path):
    cache = tmp_path / "cache"
    scene = scene_dir / "scene.json"
    first = reference_image(scene, spp=16, cache_folder=cache)
    data = first.path.read_bytes()
    first.path.write_bytes(data[: len(data) // 2])
    again = reference_image(scene, spp=16, cache_folder=cache)
    assert not again.cached
    np.testing.assert_array_equal(again.image, first.image)  # same seed, same pixels
    assert reference_image(scene, spp=16, cache_folder=cache).cached


def test_no_cache_renders_and_keeps_nothing(scene_dir, tmp_path):
    cache = tmp_path / "cache"
    ref = reference_image(scene_dir / "scene.json", spp=8, cache=False, cache_folder=cache)
    assert not ref.cached and not cache.exists()


def test_mitsuba_reference_agrees_with_pyrt(tmp_path):
    """Both engines' references of the sphere scene, against each other: their relMSE is what
    their noise alone gives (each one's variance of the mean, relative to pyrt's image),
    within 4 standard errors of the mean of the per-value terms."""

    from pyrt.compare import render_mitsuba_seeds
    from pyrt.reference import _mitsuba_variant
    from pyrt.render import Renderer

    data = json.loads(json.dumps(SCENE))
    data["surfaces"] = data["surfaces"][1:]  # no mesh
    path = tmp_path / "sphere.json"
    path.write_text(json.dumps(data))
    spp, cache = 256, tmp_path / "cache"
    ours = reference_image(path, spp=spp, cache_folder=cache).image.astype(np.float64)
    theirs = reference_image(path, spp=spp, engine="mitsuba", cache_folder=cache).image
    scene = scene_from_dict(data)
    our_variance = Renderer(scene).render(spp=spp, seed=5).variance_of_mean
    # Mitsuba's: the spread of 8 independent renders of spp / 8 samples
    runs = render_mitsuba_seeds(scene, spp // 8, range(8), variant=_mitsuba_variant())
    their_variance = runs.astype(np.float64).var(axis=0, ddof=1) / 8
    denominator = ours**2 + metrics.RELATIVE_EPSILON
    expected = np.mean((our_variance + their_variance) / denominator)
    terms = ((theirs - ours) ** 2 / denominator).ravel()
    standard_error = terms.std(ddof=1) / np.sqrt(terms.size)
    assert abs(terms.mean() - expected) < 4 * standard_error, (terms.mean(), expected)


def test_reference_command(scene_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("pyrt.program.cache_dir", lambda: tmp_path / "cache")
    out = tmp_path / "ref.exr"
    args = ["reference", str(scene_dir / "scene.json"), "-o", str(out), "--spp", "16"]
    assert cli.main(args) == 0
    assert "rendered in" in capsys.readouterr().err
    image = read_exr(out)["RGB"]
    assert image.shape == (16, 20, 3) and np.isfinite(image).all()
    assert cli.main(args) == 0
    assert "from the cache" in capsys.readouterr().err
    np.testing.assert_array_equal(read_exr(out)["RGB"], image)


@pytest.mark.parametrize(
    "problem, expected",
    [
        ("missing scene", "cannot read the scene"),
        ("bad key", "unknown key"),
        ("bad output folder", "does not exist"),
    ],
)
def test_reference_command_bad_input(scene_dir, tmp_path, capsys, problem, expected):
    scene = scene_dir / "scene.json"
    out = tmp_path / "ref.exr"
    if problem == "missing scene":
        scene = scene_dir / "nope.json"
    elif problem == "bad key":
        scene.write_text(json.dumps(dict(SCENE, colour=1)))
    else:
        out = tmp_path / "no" / "ref.exr"
    code = cli.main(["reference", str(scene), "-o", str(out), "--spp", "4", "--no-cache"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_BAD_INPUT
    assert err.count("\n") == 1 and err.startswith("pyrt: error: ") and expected in err
    assert not out.exists()
