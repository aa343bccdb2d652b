"""Broken scene files: each gives exit code 2 and one line on stderr naming the file and the
JSON path (or the mesh line), no traceback, and leaves an existing output file untouched; the
Python API raises pyrt.SceneError with .file and .path set."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pyrt
from pyrt.flatten import flatten

BASE: dict[str, Any] = {
    "camera": {"transform": {"from": [0, 0, 3], "at": [0, 0, 0]}, "resolution": [8, 8]},
    "sampler": {"type": "independent", "samples": 1},
    "materials": [{"name": "white", "type": "diffuse", "color": 0.5}],
    "surfaces": [{"type": "sphere", "radius": 1, "material": "white"}],
}
GOOD_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
OUTPUT_BYTES = b"an existing output image that must survive\n"


@dataclass
class Case:
    name: str
    scene: dict | str | bytes | None  # None: the scene path is not a regular file
    path: str  # the JSON path SceneError.path must hold ("" for whole-file problems)
    message: str  # a fragment the message must contain
    files: dict[str, bytes | None] = field(default_factory=dict)  # extra files; None: a folder
    cli: bool = True  # False: a variant of another case, checked through the API only (time)


def edit(change) -> dict:
    """A copy of BASE changed by ``change`` (which edits it in place)."""
    scene = copy.deepcopy(BASE)
    change(scene)
    return scene


def with_surface(surface: dict) -> dict:
    return edit(lambda s: s["surfaces"].append(surface))


def with_material(material: dict) -> dict:
    return edit(lambda s: s["materials"].append(material))


def mesh(filename: str) -> dict:
    return with_surface({"type": "mesh", "filename": filename, "material": "white"})


def set_in(keys: tuple, value: Any):
    def change(scene: dict) -> None:
        target = scene
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value

    return change


def drop(keys: tuple):
    def change(scene: dict) -> None:
        target = scene
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]

    return change


BASE_TEXT = json.dumps(BASE, indent=2)

CASES = [
    # --- the file itself -------------------------------------------------------------------
    Case("bad json", '{"camera": {"resolution": [8, 8]},,}', "", "invalid JSON at line 1"),
    Case("truncated json", BASE_TEXT[:-20], "", "invalid JSON at line"),
    Case("empty file", "", "", "empty"),
    Case("whitespace only", " \n\t\n", "", "empty", cli=False),
    Case("not utf-8", b'{"camera": "\xff\xfe"}', "", "not UTF-8"),
    Case("directory instead of a file", None, "", "cannot read the scene"),
    Case("top level is a list", "[1, 2, 3]", "(top level)", "expected an object"),
    # --- structure ----------------------------------------------------------------------
    Case("unknown top-level key", edit(set_in(("lights",), [])), "lights", "unknown key"),
    Case("missing camera", edit(drop(("camera",))), "(top level)", "missing required key 'camera'"),
    Case("camera is null", edit(set_in(("camera",), None)), "camera", "got null", cli=False),
    Case(
        "surfaces not a list",
        edit(set_in(("surfaces",), {})),
        "surfaces",
        "expected a list",
        cli=False,
    ),
    Case("unknown camera key", edit(set_in(("camera", "fov"), 40)), "camera.fov", "unknown key"),
    Case(
        "unknown surface type",
        edit(set_in(("surfaces", 0, "type"), "cylinder")),
        "surfaces[0].type",
        "unknown surface type 'cylinder'",
    ),
    Case(
        "unknown material type",
        edit(set_in(("materials", 0, "type"), "velvet")),
        "materials[0].type",
        "unknown material type 'velvet'",
    ),
    # --- darts' composite materials and its other files ------------------------------------
    Case(
        "mix of an unknown material",
        with_material({"name": "m", "type": "mix", "a": "nope", "b": "white"}),
        "materials[1].a",
        "unknown material 'nope'",
    ),
    Case(
        "cycle of mixes",
        edit(
            lambda s: s["materials"].extend(
                [
                    {"name": "m1", "type": "mix", "a": "m2", "b": "white"},
                    {"name": "m2", "type": "add", "a": "white", "b": "m1"},
                ]
            )
        ),
        "materials[2].b",
        "cycle: m1 -> m2 -> m1",
    ),
    Case(
        "mix factor out of range",
        with_material({"name": "m", "type": "mix", "factor": 2, "a": "white", "b": "white"}),
        "materials[1].factor",
        "in [0, 1]",
        cli=False,
    ),
    Case(
        "emission under a fresnel mix",
        with_material(
            {
                "name": "m",
                "type": "mix",
                "factor": {"type": "fresnel", "ior": 1.5},
                "a": "white",
                "b": {"type": "emission", "color": 1},
            }
        ),
        "materials[1].b",
        "emission under a fresnel mix factor",
        cli=False,
    ),
    Case(
        "a missing texture image",
        edit(set_in(("materials", 0, "color"), {"type": "image", "filename": "x.png"})),
        "materials[0].color.filename",
        "no such file",
    ),
    Case(
        "a texture file that is not an image",
        edit(set_in(("materials", 0, "color"), {"type": "image", "filename": "notes.png"})),
        "materials[0].color.filename",
        "cannot read the image",
        {"notes.png": b"these are notes, not a PNG\n"},
    ),
    Case(
        "a texture type pyrt lacks",
        edit(set_in(("materials", 0, "color"), {"type": "plasma", "scale": 5})),
        "materials[0].color.type",
        "unknown texture type 'plasma' (supported: checker, clamp, color ramp, constant,",
    ),
    Case(
        "an exporter texture node pyrt does not evaluate yet",
        edit(set_in(("materials", 0, "color"), {"type": "envmap"})),
        "materials[0].color.type",
        "the 'envmap' texture node is not supported yet",
    ),
    Case(
        "a light path output pyrt does not evaluate yet",
        edit(set_in(("materials", 0, "color"), {"type": "light path", "output": "portal depth"})),
        "materials[0].color.output",
        "the light path output 'portal depth' is not supported yet",
    ),
    Case(
        "a wireframe of a width in pixels",
        edit(set_in(("materials", 0, "color"), {"type": "wireframe", "pixel size": True})),
        "materials[0].color.pixel size",
        "a wireframe's size in pixels is not supported yet",
    ),
    Case(
        "an exporter texture node not evaluated yet, nested in a mix factor",
        with_material(
            {
                "type": "mix",
                "name": "m",
                "a": "white",
                "b": "white",
                "factor": {"type": "color ramp", "factor": {"type": "brick"}, "elements": []},
            }
        ),
        "materials[1].factor.elements",
        "expected a list of 1 to 32 color ramp elements",
        cli=False,
    ),
    Case(
        "an exporter texture node not evaluated yet, deep in a graph",
        edit(
            set_in(
                ("materials", 0, "color"),
                {"type": "mix", "factor": {"type": "envmap"}, "a": 0, "b": 1},
            )
        ),
        "materials[0].color.factor.type",
        "the 'envmap' texture node is not supported yet",
        cli=False,
    ),
    Case(
        "a darts unit-test harness file",
        {"type": "tests", "tests": [{"type": "intersection"}]},
        "(top level)",
        "darts' unit-test harness",
    ),
    Case(
        "darts power and mis heuristic disagree",
        edit(
            set_in(
                ("integrator",), {"type": "path tracer mis", "power": 1, "mis heuristic": "power"}
            )
        ),
        "integrator.power",
        "contradicts",
        cli=False,
    ),
    Case(
        "missing surface type",
        edit(drop(("surfaces", 0, "type"))),
        "surfaces[0]",
        "missing required key 'type'",
    ),
    Case(
        "missing mesh filename",
        with_surface({"type": "mesh", "material": "white"}),
        "surfaces[1]",
        "missing required key 'filename'",
    ),
    Case(
        "missing material",
        edit(drop(("surfaces", 0, "material"))),
        "surfaces[0]",
        "missing required key 'material'",
        cli=False,
    ),
    Case(
        "unknown material name",
        edit(set_in(("surfaces", 0, "material"), "chrome")),
        "surfaces[0].material",
        "unknown material 'chrome'",
    ),
    Case(
        "duplicate material name",
        edit(lambda s: s["materials"].append({"name": "white", "type": "diffuse"})),
        "materials[1].name",
        "duplicate material name",
        cli=False,
    ),
    Case(
        "inline material with a typo",
        edit(set_in(("surfaces", 0, "material"), {"type": "diffuse", "colour": 0.5})),
        "surfaces[0].material.colour",
        "unknown key 'colour'",
    ),
    Case(
        "material names an unknown medium",
        edit(set_in(("materials", 0, "interior medium"), "smoke")),
        "materials[0].interior medium",
        "unknown medium 'smoke'",
    ),
    Case(
        "key with a newline",
        edit(set_in(("bad\nkey",), 1)),
        "bad\nkey",
        "unknown key",
    ),
    # --- values -------------------------------------------------------------------------
    Case(
        "vector of two",
        edit(set_in(("camera", "transform", "from"), [0, 3])),
        "camera.transform.from",
        "expected 3 numbers, got 2",
    ),
    Case(
        "color of four",
        edit(set_in(("materials", 0, "color"), [1, 1, 1, 1])),
        "materials[0].color",
        "expected 3 numbers, got 4",
        cli=False,
    ),
    Case(
        "string radius",
        edit(set_in(("surfaces", 0, "radius"), "big")),
        "surfaces[0].radius",
        "expected a number",
    ),
    Case(
        "string in a vector",
        edit(set_in(("camera", "transform", "at"), [0, "a", 0])),
        "camera.transform.at[1]",
        "expected a number",
        cli=False,
    ),
    Case(
        "boolean as a string",
        edit(set_in(("integrator",), {"russian roulette": "yes"})),
        "integrator.russian roulette",
        "expected true or false",
    ),
    Case(
        "fractional samples",
        edit(set_in(("sampler", "samples"), 2.5)),
        "sampler.samples",
        "expected an integer",
        cli=False,
    ),
    Case("zero samples", edit(set_in(("sampler", "samples"), 0)), "sampler.samples", ">= 1"),
    Case(
        "huge integer",
        edit(set_in(("sampler", "samples"), 10**400)),
        "sampler.samples",
        "too large",
    ),
    Case(
        "NaN radius",
        edit(set_in(("surfaces", 0, "radius"), float("nan"))),
        "surfaces[0].radius",
        "finite",
    ),
    Case(
        "-Infinity in a color",
        edit(set_in(("background",), [0, float("-inf"), 0])),
        "background[1]",
        "finite",
    ),
    Case(
        "1e999 in a value pyrt ignores",
        '{"camera": {}, "accelerator": {"type": "bbh", "max prims in node": 1e999}}',
        "accelerator.max prims in node",
        "finite",
    ),
    Case(
        "color beyond float32 range",
        edit(set_in(("materials", 0, "color"), [0.5, 1e35, 0.5])),
        "materials[0].color[1]",
        "out of range",
        cli=False,
    ),
    Case(
        "negative max bounces",
        edit(set_in(("integrator",), {"max bounces": -1})),
        "integrator.max bounces",
        "max bounces",
        cli=False,
    ),
    Case(
        "unknown integrator",
        edit(set_in(("integrator",), {"type": "bdpt"})),
        "integrator.type",
        "unknown integrator",
        cli=False,
    ),
    Case(
        "negative light power",
        with_surface({"type": "point light", "power": -1}),
        "surfaces[1].power",
        ">= 0",
    ),
    # --- geometry -----------------------------------------------------------------------
    Case(
        "zero-size quad",
        with_surface({"type": "quad", "size": 0, "material": "white"}),
        "surfaces[1].size",
        "size must be > 0",
    ),
    Case(
        "quad squashed to zero by its transform",
        with_surface(
            {
                "type": "quad",
                "material": "white",
                "transform": {"matrix": [1, 0, 0, 0] * 3 + [0, 0, 0, 1]},
            }
        ),
        "surfaces[1].transform.matrix",
        "singular",
    ),
    Case(
        "negative radius",
        edit(set_in(("surfaces", 0, "radius"), -1)),
        "surfaces[0].radius",
        "radius must be > 0",
    ),
    Case(
        "non-uniformly scaled sphere",
        edit(set_in(("surfaces", 0, "transform"), [{"scale": [1, 2, 1]}])),
        "surfaces[0].transform",
        "scale uniformly",
    ),
    Case(
        "zero-area triangle",
        with_surface(
            {
                "type": "triangle",
                "positions": [[0, 0, 0], [1, 0, 0], [2, 0, 0]],
                "material": "white",
            }
        ),
        "surfaces[1].positions",
        "zero area",
    ),
    Case(
        "zero scale",
        edit(set_in(("surfaces", 0, "transform"), {"scale": 0})),
        "surfaces[0].transform.scale",
        "zero",
        cli=False,
    ),
    Case(
        "unknown transform",
        edit(set_in(("surfaces", 0, "transform"), {"shear": 1})),
        "surfaces[0].transform.shear",
        "unknown transform",
    ),
    Case(
        "projective matrix",
        edit(
            set_in(
                ("surfaces", 0, "transform"),
                {"matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 1, 0, 0, 1]},
            )
        ),
        "surfaces[0].transform.matrix",
        "projective",
    ),
    Case(
        "camera looks at itself",
        edit(set_in(("camera", "transform"), {"from": [1, 2, 3], "at": [1, 2, 3]})),
        "camera.transform",
        "zero length",
    ),
    Case(
        "degenerate frame",
        edit(
            set_in(
                ("camera", "transform"),
                {"o": [0, 0, 3], "x": [1, 0, 0], "y": [1, 0, 0], "z": [0, 0, 1]},
            )
        ),
        "camera.transform",
        "degenerate",
        cli=False,
    ),
    Case(
        "sphere beyond float32 range",
        edit(set_in(("surfaces", 0, "transform"), {"translate": 1e20})),
        "surfaces[0].transform",
        "beyond the supported range",
    ),
    # --- meshes -------------------------------------------------------------------------
    Case("missing mesh file", mesh("meshes/gone.obj"), "surfaces[1].filename", "not found"),
    Case(
        "OBJ with a NaN vertex",
        mesh("nan.obj"),
        "surfaces[1].filename",
        "line 3: v 0 nan 0",
        {"nan.obj": b"v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n"},
    ),
    Case(
        "OBJ with an infinite vertex",
        mesh("inf.obj"),
        "surfaces[1].filename",
        "line 2: v inf 0 0",
        {"inf.obj": b"v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n"},
        cli=False,
    ),
    Case(
        "OBJ with a word for a coordinate",
        mesh("word.obj"),
        "surfaces[1].filename",
        "line 2: v 1 one 0",
        {"word.obj": b"v 0 0 0\nv 1 one 0\nv 0 1 0\nf 1 2 3\n"},
    ),
    Case(
        "an OBJ vertex of five values (neither x y z [w] nor x y z r g b)",
        mesh("five.obj"),
        "surfaces[1].filename",
        "a vertex has 5 values (expected 3, 4 or 6: x y z [w], or x y z r g b) (line 2: v 1 0 0 "
        "0.5 0.5)",
        {"five.obj": b"v 0 0 0 1 0 0\nv 1 0 0 0.5 0.5\nv 0 1 0 0 0 1\nf 1 2 3\n"},
    ),
    Case(
        "an unknown vertex colorspace",
        edit(
            lambda s: s["surfaces"].append(
                {
                    "type": "mesh",
                    "filename": "ok.obj",
                    "material": "white",
                    "vertex colorspace": "aces",
                }
            )
        ),
        "surfaces[1].vertex colorspace",
        "unknown vertex colorspace 'aces' (known: srgb, linear, raw)",
        {"ok.obj": GOOD_OBJ.encode()},
    ),
    Case(
        "garbage mesh",
        mesh("garbage.obj"),
        "surfaces[1].filename",
        "garbage.obj",
        {"garbage.obj": bytes(range(256)) * 4},
    ),
    Case(
        "truncated PLY",
        mesh("cut.ply"),
        "surfaces[1].filename",
        "cut.ply",
        {"cut.ply": b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n"},
    ),
    Case(
        "OBJ face index out of range",
        mesh("oob.obj"),
        "surfaces[1].filename",
        "oob.obj",
        {"oob.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"},
    ),
    Case(
        "OBJ vertex beyond float32 range",
        mesh("far.obj"),
        "surfaces[1].filename",
        "beyond the supported range",
        {"far.obj": b"v 1e39 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"},
    ),
    Case(
        "mesh path is a folder",
        mesh("folder.obj"),
        "surfaces[1].filename",
        "is not a file",
        {"folder.obj": None},
    ),
]


def write_case(case: Case, directory: Path) -> tuple[Path, Path]:
    """The scene file and an existing output file in ``directory``."""
    scene = directory / "bad.json"
    if case.scene is None:
        scene.mkdir()
    elif isinstance(case.scene, dict):
        scene.write_text(json.dumps(case.scene))  # allow_nan: NaN and Infinity literals
    elif isinstance(case.scene, str):
        scene.write_text(case.scene)
    else:
        scene.write_bytes(case.scene)
    for name, content in case.files.items():
        target = directory / name
        if content is None:
            target.mkdir()
        else:
            target.write_bytes(content)
    out = directory / "out.png"
    out.write_bytes(OUTPUT_BYTES)
    return scene, out


def cli_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONWARNINGS"] = "default"  # a warning would show up as an extra stderr line
    return env


CLI_CASES = [c for c in CASES if c.cli]


@pytest.mark.parametrize("case", CLI_CASES, ids=[c.name for c in CLI_CASES])
def test_cli_reports_one_line_and_keeps_output(case: Case, tmp_path: Path) -> None:
    scene, out = write_case(case, tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    proc = subprocess.run(
        [sys.executable, "-m", "pyrt.cli", "render", str(scene), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        env=cli_env(),
        cwd=tmp_path,
    )
    assert proc.returncode == 2, f"exit code {proc.returncode}: {proc.stderr}"
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    line = lines[0]
    assert line.startswith(f"pyrt: error: {scene}: "), line
    if case.path:
        # the path as it prints (control characters escaped), right after the file name
        shown = case.path.replace("\n", "\\n")
        assert line.startswith(f"pyrt: error: {scene}: {shown}: "), line
    assert case.message in line, line
    assert proc.stdout == "", proc.stdout
    assert out.read_bytes() == OUTPUT_BYTES, "the existing output was changed"
    after = sorted(p.name for p in tmp_path.iterdir())
    assert after == before, f"files changed: {before} -> {after}"  # no temporary files left


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_api_raises_scene_error(case: Case, tmp_path: Path) -> None:
    scene, _ = write_case(case, tmp_path)
    with pytest.raises(pyrt.SceneError) as info:
        pyrt.load_scene(scene)
    error = info.value
    assert error.file == str(scene)
    assert error.path == case.path
    assert case.message in error.message
    assert "\n" not in str(error)


def test_base_scene_is_valid(tmp_path: Path) -> None:
    """The cases are broken versions of a scene that loads: each fails for its own reason."""
    path = tmp_path / "good.json"
    path.write_text(BASE_TEXT)
    scene = pyrt.load_scene(path)
    assert len(scene.shapes) == 1 and scene.camera.width == 8
    (tmp_path / "good.obj").write_text(GOOD_OBJ)
    path.write_text(json.dumps(mesh("good.obj")))
    assert len(pyrt.load_scene(path).meshes) == 1


def _mutations(rng: np.random.Generator, value: Any) -> Any:
    """A random wrong value: another type, a bad number, a wrong-length list."""
    choices = [None, True, "text", -1, 0, 1e308, [], [1], [1, 2, 3, 4], {}, {"x": 1}, [[0]]]
    if isinstance(value, list) and value:
        choices += [value[:-1], value + value[:1]]
    return copy.deepcopy(choices[rng.integers(len(choices))])


def _leaves(value: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(value, dict):
        for key, item in value.items():
            out += _leaves(item, (*prefix, key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            out += _leaves(item, (*prefix, i))
    return out


@pytest.mark.filterwarnings("error::RuntimeWarning")  # would be extra lines on the CLI's stderr
def test_random_corruptions_load_or_raise_scene_error(tmp_path: Path) -> None:
    """Values of a richer scene replaced by random wrong values, keys deleted or misspelt:
    loading either works (and the scene flattens) or raises SceneError, never another
    exception (fixed seed, so repeatable)."""
    (tmp_path / "tri.obj").write_text(GOOD_OBJ)
    rich = {
        "camera": {
            "transform": [{"from": [0, 1, 4], "to": [0, 0, 0], "up": [0, 1, 0]}],
            "vertical fov": 40,
            "resolution": [8, 6],
            "aperture diameter": 0.1,
            "focus distance": 4,
        },
        "sampler": {"type": "independent", "samples": 2},
        "background": [0.1, 0.2, 0.3],
        "integrator": {"type": "path tracer nee", "max bounces": 3, "russian roulette": False},
        "materials": [
            {"name": "white", "type": "diffuse", "color": [0.5, 0.5, 0.5]},
            {"name": "glass", "type": "dielectric", "ior": 1.5},
            {"name": "shiny", "type": "phong", "color": 0.8, "exponent": 20},
            {"name": "lamp", "type": "emission", "color": [4, 4, 4]},
        ],
        "surfaces": [
            {
                "type": "quad",
                "size": [2, 1],
                "material": "white",
                "transform": {"rotate": [-90, 1, 0, 0]},
            },
            {
                "type": "sphere",
                "radius": 0.5,
                "material": "glass",
                "transform": {"translate": [0, 0.5, 0]},
            },
            {
                "type": "disk",
                "radius": 0.3,
                "material": "lamp",
                "transform": {"o": [0, 2, 0], "x": [1, 0, 0], "y": [0, 0, 1], "z": [0, -1, 0]},
            },
            {
                "type": "triangle",
                "positions": [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                "material": {"type": "metal", "roughness": 0.2},
            },
            {
                "type": "mesh",
                "filename": "tri.obj",
                "material": "shiny",
                "transform": {"matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]},
            },
            {
                "type": "spot light",
                "power": 10,
                "cutoff angle": 30,
                "transform": {"translate": [0, 3, 0]},
            },
        ],
    }
    path = tmp_path / "corrupt.json"
    path.write_text(json.dumps(rich))
    pyrt.load_scene(path)  # the uncorrupted scene loads
    rng = np.random.default_rng(20261213)
    leaves = _leaves(rich)
    errors = 0
    for trial in range(600):
        scene = copy.deepcopy(rich)
        keys = leaves[rng.integers(len(leaves))]
        target = scene
        for key in keys[:-1]:
            target = target[key]
        action = rng.integers(4)
        if action == 0 and isinstance(target, dict):
            del target[keys[-1]]  # a missing key (required or optional)
            change = "deleted"
        elif action == 1 and isinstance(target, dict):
            target[f"{keys[-1]}x"] = target.pop(keys[-1])  # a misspelt key
            change = "renamed"
        else:
            target[keys[-1]] = _mutations(rng, target[keys[-1]])
            change = repr(target[keys[-1]])
        path.write_text(json.dumps(scene))
        try:
            flat = flatten(pyrt.load_scene(path))  # a scene that loads also flattens
            assert all(np.all(np.isfinite(flat.camera[k])) for k in ("origin", "forward"))
        except pyrt.SceneError as exc:
            errors += 1
            assert exc.file == str(path) and "\n" not in str(exc)
        except Exception as exc:
            pytest.fail(f"trial {trial}: {keys} {change}: {type(exc).__name__}: {exc}")
    assert errors > 200  # most corruptions are errors; the loop exercised the error paths


def test_repeated_key_is_a_warning_and_the_last_value_wins(tmp_path: Path) -> None:
    """darts reads files with a repeated key (the last value wins), so pyrt must load them
    too; it says so in one warning naming the JSON path."""
    import warnings

    import pyrt
    from pyrt.errors import SceneWarning

    path = tmp_path / "repeated.json"
    path.write_text('{"camera": {"resolution": [8, 8], "resolution": [6, 4]}, "surfaces": []}')
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = pyrt.load_scene(path)
    assert (scene.camera.width, scene.camera.height) == (6, 4)
    messages = [str(w.message) for w in caught if issubclass(w.category, SceneWarning)]
    expected = f"{path}: camera.resolution: the key 'resolution' appears more than once; "
    assert messages == [expected + "the last value is used"]
