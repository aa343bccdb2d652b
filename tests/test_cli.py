"""The ``pyrt`` command line: outputs (EXR with AOV layers only when asked for, PNG), the
options, bad arguments, Ctrl-C with the partial image saved, and atomic writes."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from pyrt import cli, image_io
from pyrt.image_io import read_exr, srgb_encode

SCENE = {
    "background": 0,
    "camera": {
        "transform": {"from": [0, 0, 4], "at": [0, 0, 0], "up": [0, 1, 0]},
        "vertical fov": 40,
        "resolution": [16, 12],
    },
    "sampler": {"type": "independent", "samples": 4},
    "integrator": {"type": "path tracer mis", "max bounces": 3},
    "materials": [
        {"name": "grey", "type": "diffuse", "color": 0.5},
        {"name": "lamp", "type": "emission", "color": 3},
    ],
    "surfaces": [
        {"type": "sphere", "radius": 1, "material": "grey"},
        {
            "type": "quad",
            "size": 4,
            "material": "lamp",
            "transform": [{"rotate": [90, 1, 0, 0]}, {"translate": [0, 3, 0]}],
        },
    ],
}
EXISTING = b"not touched\n"


def write_scene(directory: Path, scene: dict | None = None, name: str = "scene.json") -> Path:
    path = directory / name
    path.write_text(json.dumps(scene or SCENE))
    return path


def pyrt_cli(*args: str | Path, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    return subprocess.run(
        [sys.executable, "-m", "pyrt.cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=env,
    )


def ok(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return proc.stderr


def test_exr_aov_layers_and_png(tmp_path: Path) -> None:
    scene = write_scene(tmp_path)
    exr, png = tmp_path / "out.exr", tmp_path / "out.png"
    ok(pyrt_cli("render", scene, "-o", exr, "-o", png, "--no-progress",
                "--aov", "albedo,normal,variance,samples", cwd=tmp_path))  # fmt: skip
    layers = read_exr(exr)
    assert set(layers) == {"RGB", "albedo", "normal", "variance", "samples"}
    rgb = layers["RGB"]
    assert rgb.shape == (12, 16, 3) and rgb.dtype == np.float32
    assert np.all(np.isfinite(rgb)) and rgb.max() > 0
    assert layers["samples"].shape == (12, 16)
    assert np.all(layers["samples"] == 4)
    # The centre pixels see the sphere: albedo 0.5, normals facing the camera (+z); the mean
    # of unit normals over a pixel is a little shorter than 1. A corner sees nothing.
    centre = (slice(5, 7), slice(7, 9))
    assert np.allclose(layers["albedo"][centre], 0.5)
    normals = layers["normal"][centre]
    length = np.linalg.norm(normals, axis=-1)
    assert np.all((length > 0.95) & (length < 1.0 + 1e-5))
    assert np.all(normals[..., 2] > 0.9)
    assert np.all(layers["albedo"][0, 0] == 0) and np.all(layers["normal"][0, 0] == 0)
    variance = layers["variance"]
    assert variance.shape == (12, 16, 3) and np.all(variance >= 0) and variance.max() > 0
    # The PNG holds the same image, sRGB-encoded to 8 bits.
    with Image.open(png) as im:
        assert im.mode == "RGB" and im.size == (16, 12)
        pixels = np.asarray(im)
    expected = np.round(srgb_encode(rgb) * 255.0).astype(np.uint8)
    assert np.array_equal(pixels, expected)


def test_exr_without_aovs_holds_only_rgb(tmp_path: Path) -> None:
    scene = write_scene(tmp_path)
    ok(pyrt_cli("render", scene, "-o", "plain.exr", "--no-progress", cwd=tmp_path))
    assert set(read_exr(tmp_path / "plain.exr")) == {"RGB"}


def test_default_output_name_and_file_mode(tmp_path: Path) -> None:
    """No -o: SCENE.exr in the working folder; outputs get the usual permissions (umask)."""
    scene = write_scene(tmp_path, name="box.json")
    ok(pyrt_cli("render", scene, "--no-progress", cwd=tmp_path))
    out = tmp_path / "box.exr"
    assert out.is_file()
    mask = os.umask(0)
    os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~mask


def test_resolution_override(tmp_path: Path) -> None:
    scene = write_scene(tmp_path)
    ok(pyrt_cli("render", scene, "-o", "r.exr", "--resolution", "20x10", "--spp", "1",
                "--no-progress", cwd=tmp_path))  # fmt: skip
    assert read_exr(tmp_path / "r.exr")["RGB"].shape == (10, 20, 3)


def test_seed_reproducible_and_distinct(tmp_path: Path) -> None:
    scene = write_scene(tmp_path)
    for name, seed in (("a.exr", "7"), ("b.exr", "7"), ("c.exr", "8")):
        ok(pyrt_cli("render", scene, "-o", name, "--seed", seed, "--no-progress", cwd=tmp_path))
    a, b, c = ((tmp_path / n).read_bytes() for n in ("a.exr", "b.exr", "c.exr"))
    assert a == b
    assert not np.array_equal(
        read_exr(tmp_path / "a.exr")["RGB"], read_exr(tmp_path / "c.exr")["RGB"]
    )


def test_time_budget_stops_early_and_writes(tmp_path: Path) -> None:
    scene = write_scene(tmp_path)
    spp = 10**8
    err = ok(pyrt_cli("render", scene, "-o", "t.exr", "--aov", "samples", "--spp", spp,
                      "--time", "0.5", "--no-progress", cwd=tmp_path))  # fmt: skip
    samples = read_exr(tmp_path / "t.exr")["samples"]
    done = int(samples[0, 0])
    assert np.all(samples == done) and 1 <= done < spp
    assert f" {done} spp in " in err
    # No --spp: the budget alone decides (the scene's sampler count does not cap it).
    ok(pyrt_cli("render", scene, "-o", "u.exr", "--aov", "samples", "--time", "0.3",
                "--no-progress", cwd=tmp_path))  # fmt: skip
    assert read_exr(tmp_path / "u.exr")["samples"].min() >= 1


def flags_of(tmp_path: Path, scene: dict, *extra: str) -> set[str]:
    path = write_scene(tmp_path, scene, "flags.json")
    out = tmp_path / "never.exr"
    proc = pyrt_cli("render", path, "-o", out, "--print-kernel-flags", *extra, cwd=tmp_path)
    ok(proc)
    assert not out.exists()  # printing the flags renders nothing
    return set(proc.stdout.split())


def test_print_kernel_flags(tmp_path: Path) -> None:
    flags = flags_of(tmp_path, SCENE)
    assert {"-DHAS_SPHERE", "-DHAS_QUAD", "-DHAS_MAT_DIFFUSE", "-DHAS_MAT_EMISSION"} <= flags
    assert {
        "-DHAS_LIGHT_AREA",
        "-DINTEGRATOR_MIS",
        "-DRUSSIAN_ROULETTE",
        "-DMAX_BOUNCES=3",
    } <= flags
    unused = {"-DHAS_LIGHT_SPOT", "-DHAS_LIGHT_POINT", "-DHAS_LIGHT_SUN", "-DHAS_DISK",
              "-DHAS_TRIANGLES", "-DHAS_MAT_DIELECTRIC", "-DHAS_MAT_PHONG", "-DINTEGRATOR_NEE",
              "-DAOV_ALBEDO", "-DAOV_NORMAL", "-DMIS_BALANCE"}  # fmt: skip
    assert not flags & unused

    spot = json.loads(json.dumps(SCENE))
    spot["surfaces"].append(
        {"type": "spot light", "power": 5, "transform": {"translate": [0, 2, 0]}}
    )
    spot["integrator"] = {"type": "path tracer nee", "russian roulette": False, "max bounces": 9}
    flags = flags_of(tmp_path, spot, "--aov", "albedo,normal", "-o", "x.exr")
    assert {
        "-DHAS_LIGHT_SPOT",
        "-DINTEGRATOR_NEE",
        "-DMAX_BOUNCES=9",
        "-DAOV_ALBEDO",
        "-DAOV_NORMAL",
    } <= flags
    assert not flags & {"-DHAS_LIGHT_POINT", "-DINTEGRATOR_MIS", "-DRUSSIAN_ROULETTE"}


def test_devices(tmp_path: Path) -> None:
    proc = pyrt_cli("devices", cwd=tmp_path)
    ok(proc)
    lines = proc.stdout.splitlines()
    assert lines and all(re.match(r"^\d+:\d+  \S", line) for line in lines)
    assert any("Portable Computing Language" in line for line in lines)


BAD_ARGUMENTS = [
    [],
    ["frobnicate"],
    ["render"],
    ["render", "{scene}", "--spp", "0"],
    ["render", "{scene}", "--spp", "many"],
    ["render", "{scene}", "--resolution", "64"],
    ["render", "{scene}", "--resolution", "0x8"],
    ["render", "{scene}", "--seed", "-1"],
    ["render", "{scene}", "--seed", str(2**32)],
    ["render", "{scene}", "--time", "0"],
    ["render", "{scene}", "--time", "nan"],
    ["render", "{scene}", "--threads", "0"],
    ["render", "{scene}", "--aov", "depth", "-o", "out.exr"],
    ["render", "{scene}", "--aov", "albedo", "-o", "out.png"],
    ["render", "{scene}", "-o", "out.jpg"],
    ["render", "{scene}", "-o", "no/such/folder/out.png"],
    ["render", "{scene}", "-o", "folder.png"],
    ["render", "{scene}", "--device", "no-such-device-anywhere", "-o", "out.png"],
    ["render", "missing.json", "-o", "out.png"],
]


@pytest.mark.parametrize("args", BAD_ARGUMENTS, ids=lambda a: " ".join(a) or "(none)")
def test_bad_arguments_exit_2_and_touch_nothing(args: list[str], tmp_path: Path) -> None:
    scene = write_scene(tmp_path)
    (tmp_path / "out.png").write_bytes(EXISTING)
    (tmp_path / "out.exr").write_bytes(EXISTING)
    (tmp_path / "folder.png").mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    proc = pyrt_cli(*(a.format(scene=scene) for a in args), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert re.match(r"^pyrt( render)?: error: ", proc.stderr.strip().splitlines()[-1])
    assert (tmp_path / "out.png").read_bytes() == EXISTING
    assert (tmp_path / "out.exr").read_bytes() == EXISTING
    assert sorted(p.name for p in tmp_path.iterdir()) == before


class StderrReader:
    """Collects a child's stderr on a thread (tqdm ends its updates with \\r, not \\n)."""

    def __init__(self, stream) -> None:
        self.data = b""
        self._stream = stream
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while chunk := os.read(self._stream.fileno(), 4096):
            self.data += chunk

    def join(self) -> str:
        self._thread.join(timeout=30)
        return self.data.decode(errors="replace")


def interrupt_when(proc: subprocess.Popen, reader: StderrReader, pattern: bytes) -> int:
    """Send SIGINT once the child's stderr matches ``pattern``; its exit code."""
    try:
        deadline = time.monotonic() + 120
        while not re.search(pattern, reader.data):
            assert proc.poll() is None, reader.data.decode(errors="replace")
            assert time.monotonic() < deadline, "no pass finished"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        return proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()


def test_ctrl_c_saves_the_partial_image(tmp_path: Path) -> None:
    """SIGINT after the first pass: exit code 130, and the images hold what was rendered."""
    scene = dict(SCENE, camera=dict(SCENE["camera"], resolution=[64, 48]))
    path = write_scene(tmp_path, scene)
    exr, png = tmp_path / "partial.exr", tmp_path / "partial.png"
    png.write_bytes(EXISTING)
    env = {k: v for k, v in os.environ.items() if k != "CI"}  # CI turns the progress bar off
    spp = 10**8
    proc = subprocess.Popen(
        [sys.executable, "-m", "pyrt.cli", "render", str(path), "-o", str(exr), "-o", str(png),
         "--spp", str(spp), "--aov", "samples"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, cwd=tmp_path, env=env,
    )  # fmt: skip
    reader = StderrReader(proc.stderr)
    # tqdm shows "rendering: ... N/100000000 [" once a pass has finished
    rc = interrupt_when(proc, reader, rb"\b[1-9]\d*/%d \[" % spp)
    err = reader.join()
    assert rc == 130, err
    assert "Traceback" not in err
    assert "interrupted: partial image saved" in err
    done = int(re.search(r" (\d+) spp in ", err).group(1))
    assert 1 <= done < spp
    layers = read_exr(exr)
    assert np.all(layers["samples"] == done)
    assert np.all(np.isfinite(layers["RGB"])) and layers["RGB"].max() > 0
    with Image.open(png) as im:
        im.load()
        assert im.size == (64, 48)
        assert np.array_equal(
            np.asarray(im), np.round(srgb_encode(layers["RGB"]) * 255).astype(np.uint8)
        )


def test_ctrl_c_before_rendering_writes_nothing(tmp_path: Path, monkeypatch) -> None:
    """Interrupted while loading (or building): exit code 130, existing outputs unchanged."""
    scene = write_scene(tmp_path)
    out = tmp_path / "out.png"
    out.write_bytes(EXISTING)

    def interrupted_load(path):
        raise KeyboardInterrupt

    monkeypatch.setattr("pyrt.scene.load_scene", interrupted_load)
    # --no-cache: load the scene file (a cached scene would be read instead, see below)
    assert cli.main(["render", str(scene), "-o", str(out), "--no-progress", "--no-cache"]) == 130
    out.write_bytes(EXISTING)
    monkeypatch.setattr("pyrt.scene_cache._read", lambda path: (_ for _ in ()).throw(
        KeyboardInterrupt))  # fmt: skip
    assert cli.main(["render", str(scene), "-o", str(out), "--no-progress"]) == 130
    assert out.read_bytes() == EXISTING


def test_ctrl_c_while_writing_is_deferred(tmp_path: Path, monkeypatch) -> None:
    """SIGINT arriving during the image writes: every file is still written whole, then the
    exit code is 130."""
    scene = write_scene(tmp_path)
    real_write = image_io.write_image

    def write_with_interrupt(path, rgb, layers=None):
        os.kill(os.getpid(), signal.SIGINT)  # delivered right away to the main thread
        real_write(path, rgb, layers)

    monkeypatch.setattr(image_io, "write_image", write_with_interrupt)
    outs = [tmp_path / "a.png", tmp_path / "b.exr"]
    argv = ["render", str(scene), "--no-progress", "-o", str(outs[0]), "-o", str(outs[1])]
    assert cli.main(argv) == 130
    with Image.open(outs[0]) as im:
        assert im.size == (16, 12)
    assert read_exr(outs[1])["RGB"].shape == (12, 16, 3)


@pytest.mark.parametrize("failure", [KeyboardInterrupt, OSError])
def test_interrupted_write_keeps_the_old_file(tmp_path: Path, monkeypatch, failure) -> None:
    """A write that dies half-way (Ctrl-C, disk full) leaves the previous file as it was and
    no temporary file behind."""
    out = tmp_path / "image.png"
    out.write_bytes(EXISTING)

    def half_save(self, fp, format=None, **params):
        Path(fp).write_bytes(b"\x89PNG\r\n\x1a\n half")
        raise failure()

    monkeypatch.setattr(Image.Image, "save", half_save)
    with pytest.raises(failure):
        image_io.write_png(out, np.full((4, 4, 3), 0.5, np.float32))
    assert out.read_bytes() == EXISTING
    assert [p.name for p in tmp_path.iterdir()] == ["image.png"]
