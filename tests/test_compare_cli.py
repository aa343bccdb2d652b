"""``pyrt compare`` and pyrt.figures: the printed lines, the files written (error maps, crop
grid), the JSON report, and one-line errors with exit code 2 and nothing written for bad input."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from pyrt import cli, figures, metrics
from pyrt.image_io import write_exr

EXISTING = b"not touched\n"
LINE = re.compile(
    r"^(?P<name>\S+): relMSE (?P<relmse>\S+)  MSE (?P<mse>\S+)  SMAPE (?P<smape>\S+)"
    r"(  FLIP (?P<flip>\S+))?$"
)


def scene_like(h: int = 24, w: int = 32) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    base = 0.2 + 0.6 * x + 0.1 * y
    image = np.stack([base, base * 0.8, base * 0.6], axis=-1)
    image[h // 4 : h // 3, w // 2 : w // 2 + 4] = 20.0
    return image.astype(np.float32)


def noisy(image: np.ndarray, amount: float, seed: int) -> np.ndarray:
    noise = np.random.default_rng(seed).standard_normal(image.shape)
    return np.maximum(image * (1.0 + amount * noise), 0.0).astype(np.float32)


@pytest.fixture
def images(tmp_path: Path) -> dict[str, Path]:
    """ref.exr and two noisier renders a.exr (more noise), b.exr (less) in tmp_path."""
    reference = scene_like()
    paths = {}
    for name, image in (
        ("ref", reference),
        ("a", noisy(reference, 0.3, 1)),
        ("b", noisy(reference, 0.05, 2)),
    ):
        paths[name] = tmp_path / f"{name}.exr"
        write_exr(paths[name], image)
    return paths


def run(monkeypatch, cwd: Path, *args: str | Path) -> int:
    monkeypatch.chdir(cwd)
    return cli.main(["compare", *map(str, args)])


def one_error_line(capsys, *fragments: str) -> str:
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("pyrt: error: "), lines[0]
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    assert captured.out == ""
    return lines[0]


def png_size(path: Path) -> tuple[int, int]:
    with Image.open(path) as image:
        assert image.format == "PNG"
        return image.size


def test_lines_and_files(tmp_path: Path, images, monkeypatch, capsys) -> None:
    assert run(monkeypatch, tmp_path, images["ref"], images["a"], images["b"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert len(lines) == 2
    reference = metrics.load_image(images["ref"])
    values = []
    for line, name in zip(lines, ("a", "b"), strict=True):
        match = LINE.match(line)
        assert match, line
        assert match["name"] == str(images[name])
        expected = metrics.error_metrics(metrics.load_image(images[name]), reference)
        for key in ("relmse", "mse", "smape", "flip"):
            assert float(match[key]) == pytest.approx(expected[key], rel=1e-5)
        values.append(expected)
    assert values[0]["relmse"] > values[1]["relmse"]  # a is the noisier
    assert values[0]["flip"] > values[1]["flip"]
    for name in ("a", "b"):
        width, height = png_size(tmp_path / f"{name}.error.png")
        assert width >= 32 and height >= 24
    grid_width, grid_height = png_size(tmp_path / "compare.png")
    assert grid_width > grid_height  # three columns side by side
    assert "wrote" in captured.err and "Traceback" not in captured.err


def test_no_flip_and_json(tmp_path: Path, images, monkeypatch, capsys) -> None:
    out = tmp_path / "maps"
    out.mkdir()
    grid = tmp_path / "grid.png"
    code = run(monkeypatch, tmp_path, images["ref"], images["a"], "--no-flip", "--json",
               "-o", grid, "--out-dir", out)  # fmt: skip
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert report["reference"] == str(images["ref"])
    assert report["epsilon"] == 0.01
    assert report["crop_grid"] == str(grid)
    (entry,) = report["images"]
    assert set(entry) == {"image", "relmse", "mse", "smape", "error_image"}
    expected = metrics.error_metrics(
        metrics.load_image(images["a"]), metrics.load_image(images["ref"]), flip=False
    )
    for key, value in expected.items():
        assert entry[key] == value
    assert entry["error_image"] == str(out / "a.error.png")
    png_size(out / "a.error.png")
    png_size(grid)
    assert not (tmp_path / "a.error.png").exists()
    assert not (tmp_path / "compare.png").exists()


def test_no_flip_line_has_no_flip(tmp_path: Path, images, monkeypatch, capsys) -> None:
    assert run(monkeypatch, tmp_path, images["ref"], images["b"], "--no-flip") == 0
    (line,) = capsys.readouterr().out.splitlines()
    match = LINE.match(line)
    assert match and match["flip"] is None


def test_png_inputs(tmp_path: Path, monkeypatch, capsys) -> None:
    reference = (scene_like() * 10).clip(0, 255).astype(np.uint8)
    Image.fromarray(reference, "RGB").save(tmp_path / "ref.png")
    Image.fromarray(reference, "RGB").save(tmp_path / "same.png")
    assert run(monkeypatch, tmp_path, "ref.png", "same.png") == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert line == "same.png: relMSE 0  MSE 0  SMAPE 0  FLIP 0"


def test_help_says_the_first_image_is_the_reference(capsys) -> None:
    with pytest.raises(SystemExit):
        cli.main(["compare", "--help"])
    assert "the first image given, REF, is the reference" in " ".join(
        capsys.readouterr().out.split()
    )


def assert_nothing_written(folder: Path, existing: Path) -> None:
    assert existing.read_bytes() == EXISTING
    assert not list(folder.glob("*.error.png"))
    assert not [p for p in folder.iterdir() if p.name.startswith(".")]  # no temporary files


@pytest.mark.parametrize(
    "case",
    ["missing", "resolution", "nan_reference", "inf_reference", "unreadable", "bad_folder",
     "not_png", "out_dir_missing", "output_is_input", "unsupported_format"],
)  # fmt: skip
def test_bad_input_is_one_line_exit_2_and_writes_nothing(
    case: str, tmp_path: Path, images, monkeypatch, capsys
) -> None:
    existing = tmp_path / "compare.png"
    existing.write_bytes(EXISTING)
    args: list[str | Path] = [images["ref"], images["a"], images["b"]]
    fragments: tuple[str, ...]
    if case == "missing":
        args[2] = tmp_path / "nope.exr"
        fragments = (f"{tmp_path / 'nope.exr'}: no such file",)
    elif case == "resolution":
        write_exr(images["b"], scene_like(12, 16))
        fragments = (f"{images['b']} is 16x12, the reference {images['ref']} is 32x24",)
    elif case in ("nan_reference", "inf_reference"):
        reference = scene_like()
        reference[2, 3, 1] = np.nan if case == "nan_reference" else np.inf
        reference[4, 5, 0] = np.nan if case == "nan_reference" else np.inf
        write_exr(images["ref"], reference)
        kind = "NaN" if case == "nan_reference" else "Inf"
        fragments = (f"{images['ref']}: the reference has 2 {kind} values",)
    elif case == "unreadable":
        images["a"].write_bytes(b"garbage" * 100)
        fragments = (f"{images['a']}: cannot read as EXR",)
    elif case == "bad_folder":
        args += ["-o", tmp_path / "no" / "such" / "grid.png"]
        fragments = ("does not exist", "grid.png")
    elif case == "not_png":
        args += ["-o", tmp_path / "grid.jpg"]
        fragments = ("grid.jpg", "PNG")
    elif case == "out_dir_missing":
        args += ["--out-dir", tmp_path / "missing"]
        fragments = ("--out-dir", "missing", "does not exist")
    elif case == "output_is_input":
        png = tmp_path / "b.png"
        png.write_bytes(EXISTING)
        args += ["-o", png]
        fragments = (f"{png}: is also an input",)
        existing = png
        args[2] = png
    else:
        (tmp_path / "b.tiff").write_bytes(b"x")
        args[2] = tmp_path / "b.tiff"
        fragments = ("b.tiff: unsupported image format '.tiff'",)
    assert run(monkeypatch, tmp_path, *args) == 2
    one_error_line(capsys, *fragments)
    assert_nothing_written(tmp_path, existing)


def test_error_maps_that_would_collide(tmp_path: Path, images, monkeypatch, capsys) -> None:
    other = tmp_path / "elsewhere"
    other.mkdir()
    write_exr(other / "a.exr", scene_like())
    out = tmp_path / "maps"
    out.mkdir()
    code = run(monkeypatch, tmp_path, images["ref"], images["a"], other / "a.exr",
               "--out-dir", out)  # fmt: skip
    assert code == 2
    one_error_line(capsys, str(out / "a.error.png"), "both")
    assert not list(out.iterdir())


def test_missing_flip_evaluator(tmp_path: Path, images, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "flip_evaluator", None)
    assert run(monkeypatch, tmp_path, images["ref"], images["a"]) == 2
    one_error_line(capsys, 'pip install "pyrt[metrics]"', "--no-flip")
    assert not (tmp_path / "a.error.png").exists() and not (tmp_path / "compare.png").exists()
    assert run(monkeypatch, tmp_path, images["ref"], images["a"], "--no-flip") == 0


def test_missing_matplotlib(tmp_path: Path, images, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    assert run(monkeypatch, tmp_path, images["ref"], images["a"], "--no-flip") == 2
    one_error_line(capsys, 'pip install "pyrt[plots]"')
    with pytest.raises(ImportError, match=r'pip install "pyrt\[plots\]"'):
        figures.write_error_image(tmp_path / "e.png", scene_like(), scene_like())


def test_a_failed_write_leaves_the_old_file(tmp_path: Path, images, monkeypatch, capsys) -> None:
    """The disk fills up half way through the crop grid: the error maps written before it are
    whole, the old crop grid is untouched and no temporary file is left (exit code 1)."""
    existing = tmp_path / "compare.png"
    existing.write_bytes(EXISTING)
    real = Path.write_bytes

    def fill_up(self: Path, data: bytes) -> int:
        if self.name.startswith(".compare."):
            with open(self, "wb") as f:
                f.write(data[: len(data) // 2])
            raise OSError(28, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", fill_up)
    assert run(monkeypatch, tmp_path, images["ref"], images["a"], "--no-flip") == 1
    err = capsys.readouterr().err
    assert err.strip() == "pyrt: error: compare.png: cannot write: No space left on device"
    assert existing.read_bytes() == EXISTING
    png_size(tmp_path / "a.error.png")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_command_line_end_to_end(tmp_path: Path, images) -> None:
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    ok = subprocess.run(
        [sys.executable, "-m", "pyrt.cli", "compare", "ref.exr", "a.exr", "--no-flip"],
        capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120,
    )  # fmt: skip
    assert ok.returncode == 0, ok.stderr
    assert LINE.match(ok.stdout.strip())
    bad = subprocess.run(
        [sys.executable, "-m", "pyrt.cli", "compare", "ref.exr", "gone.exr"],
        capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120,
    )  # fmt: skip
    assert bad.returncode == 2
    assert bad.stderr == "pyrt: error: gone.exr: no such file\n"
    assert bad.stdout == ""


# pyrt.figures --------------------------------------------------------------------------------


def test_error_image_png(tmp_path: Path) -> None:
    reference = scene_like()
    figures.write_error_image(tmp_path / "e.png", noisy(reference, 0.2, 3), reference, "a")
    width, height = png_size(tmp_path / "e.png")
    assert width > height  # the colour bar beside the map
    identical = tmp_path / "same.png"
    figures.write_error_image(identical, reference, reference)  # all zero: still a picture
    png_size(identical)


def test_crops_go_where_the_error_is() -> None:
    reference = scene_like(60, 80)
    image = reference.copy()
    image[40:52, 8:20] *= 3.0  # the one place that differs, 12x12
    crops = figures.choose_crops({"ref": reference, "img": image}, count=2, size=12)
    assert crops[0] == (8, 40, 12, 12)
    x, y, w, h = crops[1]  # the second does not overlap the first
    assert x + w <= 8 or x >= 20 or y + h <= 40 or y >= 52


def test_default_crops_without_error_are_fixed_fractions() -> None:
    reference = scene_like(60, 80)
    crops = figures.choose_crops({"ref": reference, "same": reference.copy()})
    assert crops == [(14, 9, 12, 12), (34, 24, 12, 12), (54, 39, 12, 12)]
    assert figures.choose_crops({"ref": reference}) == crops


def test_crop_grid_checks_its_input(tmp_path: Path) -> None:
    reference = scene_like()
    with pytest.raises(metrics.MetricsError, match="not inside the 32x24 image"):
        figures.write_crop_grid(tmp_path / "g.png", {"r": reference}, crops=[(30, 0, 8, 8)])
    with pytest.raises(metrics.MetricsError, match="small is 16x12, r is 32x24"):
        figures.write_crop_grid(tmp_path / "g.png", {"r": reference, "small": scene_like(12, 16)})
    assert not (tmp_path / "g.png").exists()
    figures.write_crop_grid(
        tmp_path / "g.png", {"r": reference, "n": noisy(reference, 0.1, 4)}, exposure=-1.0
    )
    png_size(tmp_path / "g.png")
