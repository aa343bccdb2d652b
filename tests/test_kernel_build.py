"""The render program's build on PoCL: one work-group function per kernel, the generic one that
the stored program binary carries (pyrt.program.use_generic_work_groups), so neither a cold
build nor a load from pyrt's cache into an empty PoCL cache compiles a second, specialized one;
and the image is the same bit for bit as with PoCL's specialized functions."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyopencl as cl
import pytest
from test_cli import write_scene

from pyrt.device import choose_device

# render the scene at argv[1] in a fresh process, save the image to argv[2], print whether the
# program came from pyrt's cache
RENDER = """
import sys, numpy as np, pyrt
renderer = pyrt.Renderer(pyrt.load_scene(sys.argv[1]))
np.save(sys.argv[2], renderer.render(spp=2, seed=3).image)
print(renderer.build.cached)
"""

ROOT = Path(__file__).resolve().parent.parent


def render(scene: Path, image: Path, pyrt_cache: Path, pocl_cache: Path, **env: str) -> bool:
    environment = {
        **{k: v for k, v in os.environ.items() if k != "POCL_WORK_GROUP_SPECIALIZATION"},
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
        "PYRT_CACHE_DIR": str(pyrt_cache),
        "POCL_CACHE_DIR": str(pocl_cache),
        **env,
    }
    run = subprocess.run(
        [sys.executable, "-c", RENDER, str(scene), str(image)],
        capture_output=True,
        text=True,
        env=environment,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    return run.stdout.split()[-1] == "True"


def work_group_functions(pocl_cache: Path) -> set[str]:
    """The names of the folders of the render_pass work-group functions in a PoCL cache
    ("0-0-0": generic; "8-1-1-goffs0-smallgrid": specialized for a local size of 8)."""
    return {p.parent.name for p in pocl_cache.rglob("render_pass/*/render_pass.so")}


@pytest.fixture(scope="module")
def pocl_device() -> None:
    if "portable computing language" not in choose_device(None).platform.name.lower():
        pytest.fail("these tests read PoCL's cache; the default device is not PoCL")
    assert cl.get_platforms()


def test_cold_and_cached_builds_compile_only_the_generic_work_group_function(
    tmp_path: Path, pocl_device: None
) -> None:
    scene = write_scene(tmp_path)
    assert not render(scene, tmp_path / "cold.npy", tmp_path / "pyrt", tmp_path / "pocl-cold")
    assert work_group_functions(tmp_path / "pocl-cold") == {"0-0-0"}
    # pyrt's stored binary into an empty PoCL cache: its generic function runs as it is
    assert render(scene, tmp_path / "cached.npy", tmp_path / "pyrt", tmp_path / "pocl-empty")
    assert work_group_functions(tmp_path / "pocl-empty") == {"0-0-0"}
    assert np.array_equal(np.load(tmp_path / "cold.npy"), np.load(tmp_path / "cached.npy"))


def test_specialized_work_groups_render_the_same_image_and_the_users_setting_is_kept(
    tmp_path: Path, pocl_device: None
) -> None:
    scene = write_scene(tmp_path)
    render(scene, tmp_path / "generic.npy", tmp_path / "pyrt-g", tmp_path / "pocl-g")
    render(
        scene,
        tmp_path / "specialized.npy",
        tmp_path / "pyrt-s",
        tmp_path / "pocl-s",
        POCL_WORK_GROUP_SPECIALIZATION="1",
    )
    functions = work_group_functions(tmp_path / "pocl-s")
    assert any("goffs0" in name for name in functions), functions
    generic, specialized = np.load(tmp_path / "generic.npy"), np.load(tmp_path / "specialized.npy")
    assert generic.std() > 0  # the scene is lit: an image, not a constant
    assert np.array_equal(generic, specialized)


def test_a_pinhole_camera_leaves_the_lens_out_and_changes_no_pixel(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from harness import scene_from_dict
    from test_cli import SCENE

    from pyrt.flatten import flatten

    # the module (pyrt.render, the attribute, is pyrt's render function)
    render_module = importlib.import_module("pyrt.render")

    def image(scene: dict) -> np.ndarray:
        return render_module.Renderer(scene_from_dict(scene)).render(spp=2, seed=3).image

    lens = dict(SCENE, camera=dict(SCENE["camera"], **{"aperture diameter": 0.4,
                "focus distance": 4.0, "aperture blades": 6}))  # fmt: skip
    assert "PINHOLE_CAMERA" in render_module.kernel_flags(flatten(scene_from_dict(SCENE)))
    assert "PINHOLE_CAMERA" not in render_module.kernel_flags(flatten(scene_from_dict(lens)))
    pinhole = image(SCENE)
    assert pinhole.std() > 0  # lit: an image, not a constant
    assert not np.array_equal(image(lens), pinhole)  # the lens code ran

    # the same pinhole render by a program that keeps the lens code
    all_cameras = render_module.kernel_flags
    monkeypatch.setattr(
        render_module,
        "kernel_flags",
        lambda flat, aovs=(): all_cameras(flat, aovs) - {"PINHOLE_CAMERA"},
    )
    assert np.array_equal(image(SCENE), pinhole)
