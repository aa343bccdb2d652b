"""Texture nodes of phases 3 and 4 (pyrt/textures.py, kernels/textures.cl): Blender's Math node
(every operation, Cycles' safe functions at their edge cases, use clamp), White Noise, Wave,
Brick and Separate; Voronoi, the Noise Texture's types and Musgrave, Blackbody and Wavelength;
each evaluated on the device at sampled points (tests/test_textures.py evaluate) and compared
with a numpy transcription of Cycles' definition where useful and with Cycles' own renders
(tests/data/cycles_texture_nodes.npz); loading errors; texture memory; kernel flags."""

from __future__ import annotations

import colorsys
import json
from pathlib import Path

import numpy as np
import pytest

import pyrt
from pyrt import layout
from pyrt.flatten import flatten
from pyrt.textures import MATH_OPERATIONS, NOT_YET_TYPES
from tests.harness import parse_error, scene_from_dict
from tests.test_textures import (
    _final,
    checker_reference,
    evaluate,
    fbm_reference,
    textured_scene,
    write_png,
)

f32 = np.float32
WORLD = {"type": "coord", "coordinate": "world"}


def component(axis: str) -> dict:
    """A number that varies over the points: one world coordinate (Separate XYZ of it)."""
    return {"type": "separate", "input": WORLD, "mode": "xyz", "component": axis}


# --- math ------------------------------------------------------------------------------------
def math_reference(op: str, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Cycles' svm_math with its safe functions, in float32 as the kernel computes."""
    zero, one, half = f32(0), f32(1), f32(0.5)

    def safe_divide(x, y):
        return np.where(y != 0, x / np.where(y != 0, y, one), zero)

    def smooth_min(x, y, k):
        kk = np.where(k != 0, k, one)
        h = np.maximum(kk - np.abs(x - y), zero) / kk
        return np.where(k != 0, np.minimum(x, y) - h * h * h * kk * f32(1 / 6), np.minimum(x, y))

    with np.errstate(all="ignore"):
        if op == "power":  # Cycles' safe_powf / compatible_powf
            r = np.where((a < 0) & (b != np.trunc(b)), zero, np.power(a, b))
            return np.where(b == 0, one, np.where(a == 0, zero, r)).astype(f32)
        if op == "logarithm":
            ok = (a > 0) & (b > 0)
            return np.where(
                ok, safe_divide(np.log(np.where(ok, a, one)), np.log(np.where(ok, b, one))), zero
            )
        if op == "wrap":
            r = b - c
            rr = np.where(r != 0, r, one)
            return np.where(r != 0, a - rr * np.floor((a - c) / rr), c)
        if op == "pingpong":
            bb = np.where(b != 0, b, one)
            t = (a - bb) / (bb * f32(2))
            return np.where(b != 0, np.abs((t - np.floor(t)) * bb * f32(2) - bb), zero)
        table = {
            "add": lambda: a + b,
            "subtract": lambda: a - b,
            "multiply": lambda: a * b,
            "divide": lambda: safe_divide(a, b),
            "multiply add": lambda: a * b + c,
            "sqrt": lambda: np.sqrt(np.maximum(a, zero)),
            "inverse sqrt": lambda: np.where(a > 0, one / np.sqrt(np.where(a > 0, a, one)), zero),
            "absolute": lambda: np.abs(a),
            "exponent": lambda: np.exp(a),
            "minimum": lambda: np.minimum(a, b),
            "maximum": lambda: np.maximum(a, b),
            "less than": lambda: (a < b).astype(f32),
            "greater than": lambda: (a > b).astype(f32),
            "sign": lambda: np.sign(a),
            "compare": lambda: (
                (a == b) | (np.abs(a - b) <= np.maximum(c, np.finfo(f32).eps))
            ).astype(f32),
            "smooth min": lambda: smooth_min(a, b, c),
            "smooth max": lambda: -smooth_min(-a, -b, c),
            "round": lambda: np.floor(a + half),
            "floor": lambda: np.floor(a),
            "ceil": lambda: np.ceil(a),
            "trunc": lambda: np.trunc(a),
            "fract": lambda: a - np.floor(a),
            "modulo": lambda: np.where(b != 0, np.fmod(a, np.where(b != 0, b, one)), zero),
            "floored modulo": lambda: np.where(
                b != 0, a - np.floor(a / np.where(b != 0, b, one)) * b, zero
            ),
            "snap": lambda: np.floor(safe_divide(a, b)) * b,
            "sine": lambda: np.sin(a),
            "cosine": lambda: np.cos(a),
            "tangent": lambda: np.tan(a),
            "arcsine": lambda: np.arcsin(np.clip(a, -one, one)),
            "arccosine": lambda: np.arccos(np.clip(a, -one, one)),
            "arctangent": lambda: np.arctan(a),
            "arctan2": lambda: np.arctan2(a, b),
            "sinh": lambda: np.sinh(a),
            "cosh": lambda: np.cosh(a),
            "tanh": lambda: np.tanh(a),
            "radians": lambda: a * (f32(np.pi) / f32(180)),
            "degrees": lambda: a * (f32(180) / f32(np.pi)),
        }
        return table[op]().astype(f32)


# (a, b, c) where Cycles' safe functions and the branches of the others matter
MATH_EDGES = [
    (1.5, 0.0, 0.0),  # divide, modulo, snap, ping-pong by 0: 0; log base 0: 0; smin with c = 0
    (-2.0, 0.5, 0.3),  # log, sqrt, inverse sqrt of a negative; power: negative base, fraction
    (-2.0, 3.0, 0.0),  # power: negative base, integer exponent (-8)
    (-2.0, -2.0, 1.0),  # power (0.25); compare equal; wrap of range -3
    (0.0, -1.0, 0.2),  # power 0^-1 (0, as Cycles 5); sign 0; inverse sqrt 0; log of 0
    (0.0, 0.0, 0.2),  # power 0^0 = 1
    (2.0, 1.0, 1.0),  # log base 1 (a safe division by log 1 = 0: 0); wrap where max == min
    (0.7, 0.7 + 1e-7, 0.0),  # compare within FLT_EPSILON
    (0.7, 0.75, 0.1),  # compare within c
    (-1.5, 2.0, 0.5),  # fmod keeps the sign of a, floored modulo does not
    (2.5, -1.0, 0.5),  # negative divisors
    (-0.5, 0.25, 2.0),  # round -0.5 to 0, trunc and ceil of negatives
    (5.0, -2.0, 1.5),  # arcsine and arccosine of a outside [-1, 1] clamped
    (-3.0, 0.0, -1.0),  # arctan2(-3, 0)
    (1.0, 3.0, 0.0),  # smooth min/max with c = 0: min/max
    (3.25, 0.5, 10.0),  # snap, wrap upward
]


def math_points() -> np.ndarray:
    rng = np.random.default_rng(5)
    random = np.column_stack(
        [rng.uniform(-3, 3, 40), rng.uniform(-3, 3, 40), rng.uniform(0.0, 2.0, 40)]
    )
    return np.vstack([random, np.array(MATH_EDGES)]).astype(f32)


@pytest.mark.parametrize("operation", list(MATH_OPERATIONS))
def test_math_operation(tmp_path: Path, operation: str) -> None:
    """Each operation of a = x, b = y, c = z (world coordinates of the points), against Cycles'
    definition in float32; the edge cases of MATH_EDGES among them."""
    p = math_points()
    texture = {
        "type": "math",
        "operation": operation,
        "clamp": False,
        "a": component("x"),
        "b": component("y"),
        "c": component("z"),
    }
    got = evaluate(textured_scene(texture), tmp_path, p)
    want = math_reference(operation, p[:, 0], p[:, 1], p[:, 2])
    assert np.array_equal(got[:, 0], got[:, 1]) and np.array_equal(got[:, 0], got[:, 2])
    # the transcendental functions may differ from numpy's by a few ulp (OpenCL allows 4)
    assert np.allclose(got[:, 0], want, rtol=2e-6, atol=2e-6, equal_nan=False), (
        operation,
        p[~np.isclose(got[:, 0], want, rtol=2e-6, atol=2e-6)],
        got[~np.isclose(got[:, 0], want, rtol=2e-6, atol=2e-6), 0],
    )


def test_math_safe_functions_by_hand(tmp_path: Path) -> None:
    """A few of the edge cases with their values written out (not through the reference)."""
    cases = [
        ("divide", 1.5, 0.0, 0.0),
        ("logarithm", -2.0, 10.0, 0.0),
        ("logarithm", 8.0, 2.0, 3.0),
        ("sqrt", -4.0, 0.0, 0.0),
        ("inverse sqrt", -4.0, 0.0, 0.0),
        ("power", -2.0, 0.5, 0.0),
        ("power", -2.0, 3.0, -8.0),
        ("power", -2.0, 2.0, 4.0),
        ("power", 0.0, -1.0, 0.0),
        ("power", 0.0, 0.0, 1.0),
        ("modulo", -1.5, 2.0, -1.5),
        ("floored modulo", -1.5, 2.0, 0.5),
        ("modulo", 1.0, 0.0, 0.0),
        ("arcsine", 5.0, 0.0, np.pi / 2),
        ("sign", 0.0, 0.0, 0.0),
        ("round", -0.5, 0.0, 0.0),
        ("pingpong", 5.0, 0.0, 0.0),
        ("pingpong", 2.5, 2.0, 1.5),
        ("snap", 3.25, 0.5, 3.0),
    ]
    for operation, a, b, want in cases:
        texture = {"type": "math", "operation": operation, "a": a, "b": b}
        got = evaluate(textured_scene(texture), tmp_path, np.zeros((1, 3)))[0, 0]
        assert np.isclose(got, want, rtol=1e-6, atol=1e-6), (operation, a, b, got)


@pytest.mark.parametrize("operation", ["subtract", "multiply", "sine", "power", "multiply add"])
def test_math_use_clamp(tmp_path: Path, operation: str) -> None:
    """``clamp`` (Blender's use_clamp) clamps the result to [0, 1]."""
    p = math_points()
    p = p[np.isfinite(math_reference(operation, p[:, 0], p[:, 1], p[:, 2]))]
    texture = {
        "type": "math",
        "operation": operation,
        "clamp": True,
        "a": component("x"),
        "b": component("y"),
        "c": component("z"),
    }
    got = evaluate(textured_scene(texture), tmp_path, p)[:, 0]
    raw = math_reference(operation, p[:, 0], p[:, 1], p[:, 2])
    assert np.allclose(got, np.clip(raw, 0, 1), rtol=2e-6, atol=2e-6)
    # the clamp did something: below 0 for all, above 1 for all but the sine
    assert np.any(raw < 0) and got.min() == 0.0
    assert operation == "sine" or (np.any(raw > 1) and got.max() == 1.0)


def test_math_inputs_numbers_colors_textures_and_defaults(tmp_path: Path) -> None:
    """Operands are numbers, the exporter's RGBA lists (a color read as a number is its
    luminance), textures, or absent (Blender's 0.5); unused operands are not evaluated."""
    p = np.array([[0.25, 0.5, 0.0], [0.75, -1.0, 0.0]], f32)

    def run(texture):
        return evaluate(textured_scene(texture), tmp_path, p)[:, 0]

    assert np.allclose(run({"type": "math", "operation": "add"}), 1.0)
    color = [0.2, 0.4, 0.6, 1.0]
    luminance = 0.2126 * 0.2 + 0.7152 * 0.4 + 0.0722 * 0.6
    got = run({"type": "math", "operation": "multiply", "a": color, "b": [3.0, 3.0, 3.0, 1.0]})
    assert np.allclose(got, 3 * luminance, rtol=1e-6)
    # nested: (x + 0.5) * y, then its square root
    inner = {"type": "math", "operation": "add", "a": component("x"), "b": 0.5}
    product = {"type": "math", "operation": "multiply", "a": inner, "b": component("y")}
    got = run({"type": "math", "operation": "sqrt", "a": product, "b": {"type": "plasma"}})
    assert np.allclose(got, np.sqrt(np.maximum((p[:, 0] + 0.5) * p[:, 1], 0)), rtol=1e-6)
    # a math node as another texture's input (a mix factor)
    factor = {"type": "math", "operation": "multiply", "a": component("x"), "b": 2.0}
    mix = {"type": "mix", "factor": factor, "a": [1.0, 0.0, 0.0], "b": [0.0, 0.0, 1.0]}
    got = evaluate(textured_scene(mix), tmp_path, p)
    t = np.clip(2 * p[:, 0], 0, 1)
    assert np.allclose(got, np.column_stack([1 - t, 0 * t, t]), atol=1e-6)


def test_math_unused_operand_is_not_parsed(tmp_path: Path) -> None:
    """An operation reads only its operands: sqrt ignores b (even a texture pyrt lacks)."""
    texture = {"type": "math", "operation": "sqrt", "a": 4.0, "b": {"type": "plasma"}}
    got = evaluate(textured_scene(texture), tmp_path, np.zeros((1, 3)))
    assert np.allclose(got, 2.0)


# --- white noise -----------------------------------------------------------------------------
def _mix(a, b, c):
    def rot(x, k):
        return (x << np.uint32(k)) | (x >> np.uint32(32 - k))

    with np.errstate(over="ignore"):
        a = a - c
        a = a ^ rot(c, 4)
        c = c + b
        b = b - a
        b = b ^ rot(a, 6)
        a = a + c
        c = c - b
        c = c ^ rot(b, 8)
        b = b + a
        a = a - c
        a = a ^ rot(c, 16)
        c = c + b
        b = b - a
        b = b ^ rot(a, 19)
        a = a + c
        c = c - b
        c = c ^ rot(b, 4)
        b = b + a
    return a, b, c


def lookup3(*words: np.ndarray) -> np.ndarray:
    """Cycles' hash_uint..hash_uint4 (Bob Jenkins' lookup3, initval 13) of uint32 arrays."""
    n = len(words)
    init = np.uint32((0xDEADBEEF + (n << 2) + 13) & 0xFFFFFFFF)
    shape = np.broadcast(*words).shape
    a, b, c = (np.full(shape, init, np.uint32) for _ in range(3))
    with np.errstate(over="ignore"):
        if n == 4:
            a, b, c = a + words[0], b + words[1], c + words[2]
            a, b, c = _mix(a, b, c)
            a = a + words[3]
        else:
            a = a + words[0]
            if n > 1:
                b = b + words[1]
            if n > 2:
                c = c + words[2]
    return _final(a, b, c)


def hash_to_float(*values) -> np.ndarray:
    bits = [np.asarray(v, f32).view(np.uint32) for v in values]
    bits = np.broadcast_arrays(*bits)
    return lookup3(*bits).astype(f32) * f32(2.0**-32)


def white_noise_reference(dimensions: int, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    one, two = np.full_like(x, 1.0), np.full_like(x, 2.0)
    if dimensions == 1:
        return np.column_stack([hash_to_float(w), hash_to_float(w, one), hash_to_float(w, two)])
    if dimensions == 2:
        return np.column_stack(
            [hash_to_float(x, y), hash_to_float(x, y, one), hash_to_float(x, y, two)]
        )
    if dimensions == 3:
        return np.column_stack(
            [hash_to_float(x, y, z), hash_to_float(x, y, z, one), hash_to_float(x, y, z, two)]
        )
    return np.column_stack(
        [hash_to_float(x, y, z, w), hash_to_float(z, x, w, y), hash_to_float(w, z, y, x)]
    )


def test_lookup3_reference_matches_the_published_value() -> None:
    """The numpy lookup3 against a value of Bob Jenkins' hashword: hashword of the empty key
    with initval 0 is 0xdeadbeef; of one word 0 with initval 13 (Cycles' hash_uint(0)) it is
    what the 3-word form gives with the other words at their initial state."""
    init = np.uint32(0xDEADBEEF + 4 + 13)
    assert lookup3(np.uint32(0)) == _final(init, init, init)
    # distinct inputs spread: no collisions among 4096 consecutive integers
    keys = np.arange(4096, dtype=np.uint32)
    assert len(np.unique(lookup3(keys))) == 4096
    assert len(np.unique(lookup3(keys, keys, keys, keys))) == 4096


@pytest.mark.parametrize("dimensions", [1, 2, 3, 4])
def test_white_noise(tmp_path: Path, dimensions: int) -> None:
    """Value and color outputs against Cycles' hash of the float bits (vector: the world
    position; w: the point's x)."""
    rng = np.random.default_rng(dimensions)
    p = np.vstack([rng.uniform(-4, 4, (48, 3)), [[0, 0, 0], [-0.0, 1, 2]]]).astype(f32)
    want = white_noise_reference(dimensions, p, p[:, 0])
    for output in ("color", "float"):
        texture = {
            "type": "white noise",
            "dimensions": dimensions,
            "output": output,
            "vector": WORLD,
            "w": component("x"),
        }
        got = evaluate(textured_scene(texture), tmp_path, p)
        expected = want if output == "color" else want[:, :1]
        assert np.array_equal(got, np.broadcast_to(expected, got.shape)), output
    assert 0.0 <= want.min() and want.max() <= 1.0


def test_white_noise_without_a_vector_is_cycles_zero_vector(tmp_path: Path) -> None:
    """Cycles' White Noise has no default coordinates: unlinked, its vector is (0, 0, 0), so
    the texture is one color everywhere (the hash of three zeros). Blender 5.0.1 renders an
    unlinked 3D White Noise as one color too, (0.61106765, 0.10291273, 0.86515272) (printed
    from its EXR)."""
    p = np.random.default_rng(3).uniform(-1, 1, (8, 3))
    got = evaluate(textured_scene({"type": "white noise", "dimensions": 3}), tmp_path, p)
    want = white_noise_reference(3, np.zeros((1, 3), f32), np.zeros(1, f32))
    assert np.array_equal(got, np.repeat(want, 8, axis=0))
    assert np.allclose(want, [0.61106765, 0.10291273, 0.86515272], rtol=0, atol=1e-7)


# --- wave ------------------------------------------------------------------------------------
def wave_reference(p, kind, direction, profile, scale, distortion, detail, dscale, rough, phase):
    p = (np.asarray(p, np.float64) * scale + 1e-6) * 0.999999
    axis = {"x": 0, "y": 1, "z": 2}
    if kind == "bands":
        n = 10 * p.sum(axis=1) if direction == "diagonal" else 20 * p[:, axis[direction]]
    else:
        r = p.copy()
        if direction in axis:
            r[:, axis[direction]] = 0
        n = 20 * np.linalg.norm(r, axis=1)
    n = n + phase
    if distortion != 0:
        fbm = fbm_reference(p * dscale, min(max(detail, 0), 15), rough, 2.0, True)
        n = n + distortion * (2 * fbm - 1)
    if profile == "sine":
        return 0.5 + 0.5 * np.sin(n - np.pi / 2)
    n = n / (2 * np.pi)
    if profile == "saw":
        return n - np.floor(n)
    return 2 * np.abs(n - np.floor(n + 0.5))


WAVES = [
    ("bands", "x", "sine", 5.0, 0.0, 2.0, 1.0, 0.5, 0.0),
    ("bands", "y", "saw", 3.0, 0.0, 2.0, 1.0, 0.5, 1.3),
    ("bands", "z", "triangle", 2.0, 0.0, 2.0, 1.0, 0.5, -0.7),
    ("bands", "diagonal", "sine", 4.0, 2.5, 3.0, 1.5, 0.6, 0.0),
    ("rings", "x", "triangle", 2.0, 1.0, 2.5, 2.0, 0.5, 0.4),
    ("rings", "y", "saw", 1.5, 0.0, 2.0, 1.0, 0.5, 0.0),
    ("rings", "z", "sine", 3.0, 4.0, 0.0, 0.8, 0.5, 2.0),
    ("rings", "spherical", "sine", 1.0, 1.5, 20.0, 1.0, 0.5, 0.0),  # detail clamped to 15
]


@pytest.mark.parametrize("wave", WAVES, ids=lambda w: "-".join(map(str, w[:3])))
def test_wave(tmp_path: Path, wave: tuple) -> None:
    """The wave against Cycles' svm_wave (distortion through the fBm of the noise texture).
    Saw is compared as a phase on the circle (|d| or 1 - |d|): where a point lies within float
    rounding of a tooth, float32 and float64 may pick opposite sides of the jump."""
    kind, direction, profile, scale, distortion, detail, dscale, rough, phase = wave
    rng = np.random.default_rng(17)
    p = rng.uniform(-1.5, 1.5, (96, 3)).astype(f32)
    texture = {
        "type": "wave",
        "wave type": kind,
        "direction": direction,
        "profile": profile,
        "scale": scale,
        "distortion": distortion,
        "detail": detail,
        "detail scale": dscale,
        "detail roughness": rough,
        "phase offset": phase,
        "vector": WORLD,
    }
    got = evaluate(textured_scene(texture), tmp_path, p)[:, 0]
    want = wave_reference(p, *wave)
    d = np.abs(got - want)
    if profile == "saw":
        d = np.minimum(d, 1 - d)
    assert d.max() < 3e-4, d.max()
    assert 0.0 <= got.min() and got.max() <= 1.0


def test_wave_defaults_and_exporter_keys(tmp_path: Path) -> None:
    """Defaults (bands along x, sine, scale 5, generated coordinates) and the exporter's form:
    every socket written as a color of equal parts, the vector unlinked."""
    p = np.column_stack([np.linspace(-1, 1, 11), np.zeros(11), np.zeros(11)]).astype(f32)
    generated = (p + 1) / 2 * [1, 1, 0] + [0, 0, 0.5]  # the 2x2 quad's generated coordinates
    want = wave_reference(generated, "bands", "x", "sine", 5.0, 0.0, 2.0, 1.0, 0.5, 0.0)
    space = np.zeros(11, int)
    got = evaluate(textured_scene({"type": "wave"}), tmp_path, p, space=space)[:, 0]
    assert np.abs(got - want).max() < 1e-4
    exported = {
        "type": "wave",
        "wave type": "bands",
        "direction": "x",
        "profile": "sine",
        "scale": [5.0, 5.0, 5.0],
        "distortion": [0.0, 0.0, 0.0],
        "detail": [2.0, 2.0, 2.0],
        "detail scale": [1.0, 1.0, 1.0],
        "detail roughness": [0.5, 0.5, 0.5],
        "phase offset": [0.0, 0.0, 0.0],
    }
    assert np.array_equal(evaluate(textured_scene(exported), tmp_path, p, space=space)[:, 0], got)


# --- brick -----------------------------------------------------------------------------------
def brick_noise_reference(n: np.ndarray) -> np.ndarray:
    n = n.astype(np.uint32)
    with np.errstate(over="ignore"):
        n = (n + np.uint32(1013)) & np.uint32(0x7FFFFFFF)
        n = (n >> np.uint32(13)) ^ n
        m = n * (n * n * np.uint32(60493) + np.uint32(19990303)) + np.uint32(1376312589)
    m = m & np.uint32(0x7FFFFFFF)
    return f32(0.5) * (m.astype(f32) / f32(1073741824.0))


def brick_reference(co, c1, c2, mortar_color, scale, size, smooth, bias, width, height, q):
    """Cycles' svm_brick and its color mix, in float32 as the kernel computes."""
    offset, offset_frequency, squash, squash_frequency = q
    p = co.astype(f32) * f32(scale)
    height, width = f32(height), f32(width)
    row = np.floor(p[:, 1] / height).astype(np.int64)
    w = np.where(row % squash_frequency != 0, width, width * f32(squash)).astype(f32)
    shift = np.where(row % offset_frequency != 0, f32(0), w * f32(offset)).astype(f32)
    brick = np.floor((p[:, 0] + shift) / w).astype(np.int64)
    x = (p[:, 0] + shift) - w * brick.astype(f32)
    y = p[:, 1] - height * row.astype(f32)
    key = ((row << 16) + (brick & 0xFFFF)) & 0xFFFFFFFF
    tint = np.clip(brick_noise_reference(key) + f32(bias), 0, 1).astype(f32)
    dist = np.minimum(np.minimum(x, y), np.minimum(w - x, height - y))
    if smooth == 0:
        inside = np.ones_like(dist)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):  # size 0: no mortar anyway
            t = np.clip((f32(1) - dist / f32(size)) / f32(smooth), 0, 1)
        inside = t * t * (f32(3) - f32(2) * t)
    fac = np.where(dist >= f32(size), f32(0), inside).astype(f32)
    c1, c2, mortar_color = (np.asarray(c, f32) for c in (c1, c2, mortar_color))
    tinted = np.where((fac != 1)[:, None], (1 - tint[:, None]) * c1 + tint[:, None] * c2, c1)
    return tinted * (1 - fac[:, None]) + mortar_color * fac[:, None], fac


BRICKS = [
    # scale, mortar size, smooth, bias, width, height, (offset, freq, squash, freq)
    (5.0, 0.02, 0.1, 0.0, 0.5, 0.25, (0.5, 2, 1.0, 2)),  # Blender's defaults
    (3.0, 0.05, 0.0, 0.3, 0.7, 0.3, (0.25, 3, 0.6, 2)),  # hard mortar, squashed rows
    (2.0, 0.08, 1.0, -0.4, 0.4, 0.2, (1.0, 1, 2.0, 3)),  # every row offset
    (4.0, 0.0, 0.1, 0.0, 0.5, 0.25, (0.5, 2, 1.0, 2)),  # no mortar
]


@pytest.mark.parametrize("brick", BRICKS)
def test_brick(tmp_path: Path, brick: tuple) -> None:
    """Color and fac outputs against Cycles' Brick Texture, on points of both signs (negative
    rows and bricks exercise C's % and the 16-bit brick number)."""
    scale, size, smooth, bias, width, height, q = brick
    rng = np.random.default_rng(23)
    p = rng.uniform(-2, 2, (160, 3)).astype(f32)
    c1, c2, mortar = [0.9, 0.3, 0.1], [0.1, 0.4, 0.8], [0.05, 0.05, 0.02]
    texture = {
        "type": "brick",
        "offset": q[0],
        "offset frequency": q[1],
        "squash": q[2],
        "squash frequency": q[3],
        "color1": c1,
        "color2": c2,
        "mortar": mortar,
        "scale": scale,
        "mortar size": size,
        "mortar smooth": smooth,
        "bias": bias,
        "brick width": width,
        "row height": height,
        "vector": WORLD,
    }
    color, fac = brick_reference(p, c1, c2, mortar, scale, size, smooth, bias, width, height, q)
    got = evaluate(textured_scene(texture), tmp_path, p)
    assert np.allclose(got, color, atol=2e-6), np.abs(got - color).max()
    got_fac = evaluate(textured_scene({**texture, "output": "float"}), tmp_path, p)
    assert np.allclose(got_fac, fac[:, None], atol=2e-6)
    if size > 0:
        assert 0 < np.count_nonzero(fac) < len(fac)  # both mortar and bricks were sampled
    assert len(np.unique(np.round(got[fac == 0], 6), axis=0)) > 3  # tints differ by brick


def test_brick_with_textured_inputs(tmp_path: Path) -> None:
    """Colors and a number given as textures (a checker as color1, a math node as the row
    height) go through the same stack: the result is the brick of those values."""
    p = np.random.default_rng(4).uniform(0.1, 0.9, (64, 3)).astype(f32)
    checker = {"type": "checker", "color1": [1, 0, 0], "color2": [0, 1, 0], "vector": WORLD}
    height = {"type": "math", "operation": "multiply", "a": 0.125, "b": 2.0}
    texture = {"type": "brick", "color1": checker, "row height": height, "vector": WORLD}
    got = evaluate(textured_scene(texture), tmp_path, p)

    c1 = checker_reference(p, 5.0, [1, 0, 0], [0, 1, 0]).astype(f32)  # per point
    q = (0.5, 2, 1.0, 2)
    want, _ = brick_reference(p, c1, [0.2] * 3, [0.0] * 3, 5.0, 0.02, 0.1, 0.0, 0.5, 0.25, q)
    assert np.allclose(got, want, atol=2e-6)
    assert np.any(got[:, 0] > 0.3) and np.any(got[:, 1] > 0.3)  # both checker colors show


# --- separate --------------------------------------------------------------------------------
def test_separate_rgb_xyz_hsv_hsl(tmp_path: Path) -> None:
    """Separate XYZ of a vector and Separate Color of a color in RGB, HSV and HSL mode (against
    Python's colorsys on colors in [0, 1]); the exporter's socket names red, green, blue."""
    rng = np.random.default_rng(9)
    p = np.vstack([rng.uniform(0, 1, (40, 3)), [[0.5, 0.5, 0.5], [0, 0, 0], [1, 0, 0]]]).astype(f32)
    hsv = np.array([colorsys.rgb_to_hsv(*c) for c in p.astype(np.float64)])
    hls = np.array([colorsys.rgb_to_hls(*c) for c in p.astype(np.float64)])
    hsl = hls[:, [0, 2, 1]]
    cases = {"xyz": p, "rgb": p, "hsv": hsv, "hsl": hsl}
    names = {"xyz": ("x", "y", "z"), "rgb": ("red", "green", "blue")}
    for mode, expected in cases.items():
        for k, name in enumerate(names.get(mode, ("red", "green", "blue"))):
            texture = {"type": "separate", "input": WORLD, "mode": mode, "component": name}
            got = evaluate(textured_scene(texture), tmp_path, p)[:, 0]
            assert np.allclose(got, expected[:, k], atol=2e-6), (mode, name)
    # a color texture as the input, and labels as names (hue, saturation, value)
    texture = {"type": "separate", "input": [0.2, 0.6, 0.4, 1.0], "mode": "hsv", "component": "hue"}
    got = evaluate(textured_scene(texture), tmp_path, p[:1])[0, 0]
    assert np.isclose(got, colorsys.rgb_to_hsv(0.2, 0.6, 0.4)[0], atol=1e-6)


def test_separate_hsl_of_a_bright_color(tmp_path: Path) -> None:
    """Cycles' HSL caps the lightness at 1 (colorsys does not): (2, 1, 0.5) has l = min(1,
    1.25) = 1, and s = delta / (2 - max - min) = 1.5 / -0.5 = -3 from the l > 1/2 branch."""
    values = []
    for name in ("red", "green", "blue"):
        texture = {"type": "separate", "input": [2.0, 1.0, 0.5], "mode": "hsl", "component": name}
        values.append(evaluate(textured_scene(texture), tmp_path, np.zeros((1, 3)))[0, 0])
    h = ((1.0 - 0.5) / 1.5) / 6
    assert np.allclose(values, [h, -3.0, 1.0], atol=1e-6)


# --- loading errors, what is left, memory ------------------------------------------------------
@pytest.mark.parametrize(
    "texture, where, words",
    [
        ({"type": "math", "operation": "cube"}, "color.operation", "unknown math operation 'cube'"),
        ({"type": "math", "operation": "add", "a": "x"}, "color.a", "expected"),
        ({"type": "math", "operation": "add", "clamp": 2}, "color.clamp", "true or false"),
        ({"type": "math", "operation": "add", "d": 1}, "color", "'d'"),
        ({"type": "white noise", "dimensions": 5}, "color.dimensions", "1, 2, 3 or 4"),
        ({"type": "white noise", "output": "alpha"}, "color.output", "unknown output 'alpha'"),
        ({"type": "wave", "wave type": "spiral"}, "color.wave type", "unknown wave type"),
        (
            {"type": "wave", "wave type": "rings", "direction": "diagonal"},
            "color.direction",
            "unknown wave direction 'diagonal' (supported: x, y, z, spherical)",
        ),
        ({"type": "wave", "profile": "square"}, "color.profile", "unknown wave profile"),
        ({"type": "wave", "scale": {"type": "plasma"}}, "color.scale.type", "unknown texture"),
        ({"type": "brick", "offset frequency": 0}, "color.offset frequency", "[1, 99]"),
        ({"type": "brick", "squash frequency": 2.5}, "color.squash frequency", "integer"),
        ({"type": "brick", "offset": {"type": "checker"}}, "color.offset", "property"),
        ({"type": "brick", "mortar": "black"}, "color.mortar", "expected"),
        ({"type": "separate", "mode": "cmyk"}, "color.mode", "unknown separate mode"),
        (
            {"type": "separate", "mode": "hsv", "component": "lightness"},
            "color.component",
            "unknown component 'lightness' for mode hsv",
        ),
    ],
)
def test_loading_errors(tmp_path: Path, texture: dict, where: str, words: str) -> None:
    message = parse_error(textured_scene(texture), tmp_path)
    assert f"materials[0].{where}" in message and words in message, message
    assert "\n" not in message.strip()


@pytest.mark.parametrize("kind", ["envmap"])
def test_nodes_not_done_are_not_supported_yet(tmp_path: Path, kind: str) -> None:
    assert kind in NOT_YET_TYPES
    message = parse_error(textured_scene({"type": kind}), tmp_path)
    assert message.endswith(
        f"materials[0].color.type: the '{kind}' texture node is not supported yet"
    )
    done = ("math", "white noise", "wave", "brick", "separate", "voronoi", "musgrave")
    for name in (*done, "blackbody", "wavelength", "vertex colors"):
        assert name not in NOT_YET_TYPES


def test_texture_memory(tmp_path: Path) -> None:
    """FlatScene.texture_memory: texels (as pyrt/texels.py stores them), node records and
    tables in bytes; 0 without textures."""
    plain = flatten(scene_from_dict(textured_scene([0.5, 0.5, 0.5]), tmp_path))
    assert plain.texture_memory == {"texels": 0, "nodes": 0, "tables": 0, "total": 0}
    write_png(tmp_path / "t.png", np.full((3, 5, 4), 200, np.uint8))
    image = {"type": "image", "filename": "t.png"}
    texture = {"type": "mix", "factor": {"type": "math", "operation": "sine"}, "a": image, "b": 1}
    flat = flatten(scene_from_dict(textured_scene(texture), tmp_path))
    memory = flat.texture_memory
    assert memory["texels"] == 512 * 4 + 64  # decode tables, 3 x 5 bytes x 4 padded to 16
    assert memory["nodes"] == len(flat.texture_nodes) * layout.TEXTURE_NODE.itemsize
    assert len(flat.texture_nodes) == 6  # a, math, coord, image, b, mix
    assert memory["total"] == memory["texels"] + memory["nodes"] + memory["tables"] > 0


def test_stack_depth_accounting(tmp_path: Path) -> None:
    """TEXTURE_STACK_SIZE is the most values a graph keeps at once: a brick's 10 inputs, one
    more where its last input is a binary math node (the 9 before it stay on the stack while
    the math node's two operands are pushed)."""

    def depth(texture):
        flat = flatten(scene_from_dict(textured_scene(texture), tmp_path))
        return flat.defines["TEXTURE_STACK_SIZE"]

    assert depth({"type": "brick"}) == 10
    height = {"type": "math", "operation": "multiply", "a": 0.125, "b": component("y")}
    assert depth({"type": "brick", "row height": height}) == 11
    assert depth({"type": "math", "operation": "sqrt", "a": 4.0}) == 1
    assert depth({"type": "math", "operation": "wrap"}) == 3
    assert depth({"type": "wave"}) == 7


def test_brick_renders_as_its_texture(tmp_path: Path) -> None:
    """A diffuse quad with a brick color, head on under a uniform background of 1 (one
    bounce): each pixel is the brick texture averaged over the pixel (the reference averages
    the device evaluation over 64x64 points per pixel)."""
    from tests.test_textures import head_on_quad, render_image

    res, sub, spp = 16, 64, 1024
    brick = {
        "type": "brick",
        "color1": [0.9, 0.5, 0.2],
        "color2": [0.2, 0.6, 0.9],
        "mortar": [0.05, 0.05, 0.05],
        "bias": 0.1,
        "scale": 2.0,
        "mortar size": 0.05,
        "vector": WORLD,
    }
    image = render_image(
        head_on_quad({"type": "diffuse", "name": "q", "color": brick}), tmp_path, spp
    )
    half = np.tan(np.radians(30))  # the view's half-width at the quad (z = 0, camera at z = 1)
    k = (np.arange(res * sub) + 0.5) / (res * sub)
    x, y = np.meshgrid((2 * k - 1) * half, (1 - 2 * k) * half)  # row 0 the top
    p = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)]).astype(f32)
    texture = evaluate(textured_scene(brick), tmp_path, p).reshape(res * sub, res * sub, 3)
    expected = texture.reshape(res, sub, res, sub, 3).mean(axis=(1, 3))
    assert len(np.unique(np.round(expected, 3).reshape(-1, 3), axis=0)) > 4  # bricks, mortar
    assert np.abs(image - expected).mean() < 0.01
    assert np.abs(image - expected).max() < 0.08


# --- against Blender's Cycles ------------------------------------------------------------------
CYCLES = Path(__file__).parent / "data" / "cycles_texture_nodes.npz"


def cycles_reference() -> tuple[dict, dict]:
    """The renders of tests/data/cycles_texture_nodes.py (Cycles itself, one pixel per grid
    point) and the parameters they used."""
    import json

    with np.load(CYCLES) as data:
        images = {key: data[key] for key in data.files if key != "cases"}
        cases = json.loads(str(data["cases"]))
    return images, cases


def cycles_grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The pixel centres the reference quantizes to: (k + 1/2) / (n/2) - 1, row 0 the top."""
    k = (np.arange(n) + 0.5) / (n / 2) - 1
    qx, qy = np.meshgrid(k, k[::-1])
    return qx.ravel().astype(f32), qy.ravel().astype(f32)


def test_math_against_cycles(tmp_path: Path) -> None:
    """Every operation on two grids of Cycles' renders (Blender 5.0.1): a = 3 qx, b = 3 qy, c =
    qx + 1, and the edge grid a, b in {-2, -1.5, ..., 1.5}, c = 0 (division and modulo by 0,
    logarithms of 0 and negatives and to base 1, 0^-1, negative bases). Within 2 float32 ulp of
    the value (the transcendental functions' last bits)."""
    images, cases = cycles_reference()
    qx, qy = cycles_grid(cases["n"])
    grids = {
        "math": np.column_stack([qx * f32(3), qy * f32(3), qx + f32(1)]),
        "math edge": np.column_stack(
            [np.floor(qx * f32(4)) * f32(0.5), np.floor(qy * f32(4)) * f32(0.5), 0 * qx]
        ),
    }
    for grid, p in grids.items():
        for op in cases["math"]:
            texture = {
                "type": "math",
                "operation": op,
                "a": component("x"),
                "b": component("y"),
                "c": component("z"),
            }
            got = evaluate(textured_scene(texture), tmp_path, p)[:, 0]
            want = images[f"{grid} {op}"].ravel()
            assert np.all(np.isfinite(want))
            close = np.abs(got - want) <= 2 * np.spacing(np.abs(want).astype(f32))
            assert np.all(close), (grid, op, p[~close][:4], got[~close][:4], want[~close][:4])


def test_white_noise_wave_brick_separate_against_cycles(tmp_path: Path) -> None:
    """White Noise (1D-4D, bit for bit), Wave (every direction and profile, with and without
    distortion), Brick (color and fac) and Separate Color (rgb, hsv, hsl) against Cycles'
    renders at the same points."""
    images, cases = cycles_reference()
    qx, qy = cycles_grid(cases["n"])
    q = np.column_stack([qx, qy, np.full_like(qx, f32(0.3))])
    for dimensions in (1, 2, 3, 4):
        texture = {"type": "white noise", "dimensions": dimensions, "vector": WORLD}
        got = evaluate(textured_scene({**texture, "w": component("x")}), tmp_path, q)
        assert np.array_equal(got, images[f"white noise {dimensions}"].reshape(-1, 3))
    for k, wave in enumerate(cases["waves"]):
        got = evaluate(textured_scene({"type": "wave", **wave, "vector": WORLD}), tmp_path, q)
        d = np.abs(got[:, 0] - images[f"wave {k}"].ravel())
        assert d.max() < 2e-5, (wave, d.max())  # the fBm's float32 sums in another order
    mortar_points = 0
    for k, brick in enumerate(cases["bricks"]):
        texture = {"type": "brick", **brick, "vector": WORLD}
        # in smooth mortar, a rounding of p (an ulp of |p| <= scale) moves the edge distance
        # by as much, and the factor by up to 1.5 / (size smooth) times that (smoothstep's
        # slope); Cycles' CPU build contracts and orders the float32 operations its own way
        tol = 1e-6
        if brick["mortar smooth"] > 0:
            slope = 1.5 / (brick["mortar size"] * brick["mortar smooth"])
            tol = max(tol, 2 * slope * float(np.spacing(f32(brick["scale"]))))
        got = evaluate(textured_scene(texture), tmp_path, q)
        assert np.allclose(got, images[f"brick {k}"].reshape(-1, 3), rtol=0, atol=tol), brick
        fac = evaluate(textured_scene({**texture, "output": "float"}), tmp_path, q)[:, 0]
        assert np.allclose(fac, images[f"brick {k} fac"].ravel(), rtol=0, atol=tol), brick
        mortar_points += np.count_nonzero(fac)
    assert mortar_points > 20  # the grid meets mortar (smooth and hard) as well as bricks
    color = np.column_stack([(qx + f32(1)) * f32(0.5), (qy + f32(1)) * f32(0.5), q[:, 2]])
    for mode in ("rgb", "hsv", "hsl"):
        got = np.column_stack(
            [
                evaluate(
                    textured_scene(
                        {"type": "separate", "input": WORLD, "mode": mode, "component": name}
                    ),
                    tmp_path,
                    color,
                )[:, 0]
                for name in ("red", "green", "blue")
            ]
        )
        assert np.allclose(got, images[f"separate {mode}"].reshape(-1, 3), atol=2e-7), mode


def test_mix_hsv_blends_against_cycles(tmp_path: Path) -> None:
    """The Mix node's Hue, Saturation, Value and Color blends against Cycles' renders (Blender
    5.0.1, tests/data/cycles_mix_hsv.py): factor ux, a = (ux, uy, 0.3) and b = (0.9, 0.25, 0.6),
    the two swapped, and two grays (no saturation: hue and color keep a). Within 3e-7 (2.1e-7
    seen: float32 roundings of the hsv conversions)."""
    with np.load(Path(__file__).parent / "data" / "cycles_mix_hsv.npz") as data:
        images = {key: data[key] for key in data.files if key != "meta"}
        n = json.loads(str(data["meta"]))["N"]
    qx, qy = cycles_grid(n)
    ux, uy = (qx + f32(1)) * f32(0.5), (qy + f32(1)) * f32(0.5)

    def mix(blend: str, a, b) -> dict:
        return {"type": "mix", "blend type": blend, "factor": 1.0, "a": a, "b": b}

    # the point's x, y and 0.3 as a color, exactly: x (1, 0, 0) + y (0, 1, 0) + (0, 0, 0.3)
    point = mix(
        "add",
        mix("multiply", [1, 0, 0], component("x")),
        mix("add", mix("multiply", [0, 1, 0], component("y")), [0, 0, 0.3]),
    )
    const = [0.9, 0.25, 0.6]
    p = np.column_stack([ux, uy, np.full_like(ux, f32(0.3))])
    grids = {
        "color": (p, point, const),
        "swapped": (p, const, point),
        "gray": (np.column_stack([ux, ux, ux]), component("x"), [0.4, 0.4, 0.4]),
    }
    for grid, (p, a, b) in grids.items():
        for blend in ("hue", "saturation", "value", "color"):
            texture = {"type": "mix", "blend type": blend, "factor": component("x"), "a": a, "b": b}
            got = evaluate(textured_scene(texture), tmp_path, p)
            want = images[f"{grid} {blend}"].reshape(-1, 3)
            d = np.abs(got - want).max()
            assert d <= 3e-7, (grid, blend, d)
            if grid == "gray" and blend in ("hue", "color"):
                assert np.array_equal(got, p)  # b has no hue to give


def test_noise_against_cycles(tmp_path: Path) -> None:
    """The Noise Texture (3D fBm, color output; with distortion, a fractional detail, no
    normalization, another lacunarity) against Cycles' renders. Within 2e-4: the color's
    offsets put p near 100-200, where one float32 ulp is 8e-6 to 1.5e-5, and Cycles' CPU
    kernel (SSE Perlin) orders the operations its own way."""
    images, cases = cycles_reference()
    qx, qy = cycles_grid(cases["n"])
    q = np.column_stack([qx, qy, np.full_like(qx, f32(0.3))])
    for k, noise in enumerate(cases["noises"]):
        texture = {"type": "noise", **noise, "output": "color", "vector": WORLD}
        got = evaluate(textured_scene(texture), tmp_path, q)
        want = images[f"noise {k}"].reshape(-1, 3)
        assert np.abs(got - want).max() < 2e-4, (noise, np.abs(got - want).max())
        assert want.std() > 0.05  # a pattern, not a constant


def test_gradient_and_checker_against_cycles(tmp_path: Path) -> None:
    """The Gradient (every type, on (1.3 qx, qy, 0.3) so that it leaves [0, 1] and crosses the
    origin's neighbourhood) and Checker (3 scales) textures against Cycles' renders."""
    images, cases = cycles_reference()
    qx, qy = cycles_grid(cases["n"])
    q = np.column_stack([qx, qy, np.full_like(qx, f32(0.3))])
    g = np.column_stack([qx * f32(1.3), qy, q[:, 2]])
    for kind in cases["gradients"]:
        texture = {"type": "gradient", "gradient type": kind, "vector": WORLD}
        got = evaluate(textured_scene(texture), tmp_path, g)[:, 0]
        assert np.allclose(got, images[f"gradient {kind}"].ravel(), rtol=0, atol=2e-7), kind
    colors = {"color1": [0.9, 0.3, 0.1], "color2": [0.1, 0.4, 0.8]}
    for k, scale in enumerate(cases["checker scales"]):
        texture = {"type": "checker", "scale": scale, **colors, "vector": WORLD}
        got = evaluate(textured_scene(texture), tmp_path, q)
        assert np.array_equal(got, images[f"checker {k}"].reshape(-1, 3)), scale


# --- phase 4: voronoi, the noise types and musgrave, blackbody, wavelength ----------------------
W_OF_Q = {
    "type": "math",
    "operation": "multiply add",
    "a": component("y"),
    "b": 0.0625,
    "c": component("x"),
}  # the reference's w = qx + qy / 16


def pcg_reference(dims: int, cells: np.ndarray) -> np.ndarray:
    """Cycles' hash_pcg2d_i / 3d / 4d of integer cells (n, 4) as floats in [0, 1] (n, 4),
    unused components 0: int32 arithmetic that wraps, arithmetic shifts."""
    k = np.uint32(1664525)
    with np.errstate(over="ignore"):
        v = cells.astype(np.int64).astype(np.uint32) * k + np.uint32(1013904223)
        x, y, z, w = (v[:, i].copy() for i in range(4))

        def shift(a):
            return a ^ (a.view(np.int32) >> 16).view(np.uint32)

        if dims == 2:
            x += y * k
            y += x * k
            x, y = shift(x), shift(y)
            x += y * k
            y += x * k
            z[:] = 0
            w[:] = 0
        elif dims == 3:
            for r in range(2):
                if r:
                    x, y, z = shift(x), shift(y), shift(z)
                x += y * z
                y += z * x
                z += x * y
            w[:] = 0
        else:
            for r in range(2):
                if r:
                    x, y, z, w = shift(x), shift(y), shift(z), shift(w)
                x += y * w
                y += z * x
                z += x * y
                w += y * z
    h = np.column_stack([x, y, z, w]) & np.uint32(0x7FFFFFFF)
    return h.view(np.int32).astype(f32) * f32(2.0**-31)


def voronoi_metric_reference(d: np.ndarray, dims: int, metric: str, e: float) -> np.ndarray:
    a = np.abs(d).astype(f32)
    if metric == "manhattan":
        return (a[:, 0] + a[:, 1]) + (a[:, 2] + a[:, 3])
    if metric == "chebychev":
        return np.maximum(np.maximum(a[:, 0], a[:, 1]), np.maximum(a[:, 2], a[:, 3]))
    if metric == "minkowski":
        powers = np.power(a, f32(e)) * (np.arange(4) < dims)
        return np.power((powers[:, 0] + powers[:, 1]) + (powers[:, 2] + powers[:, 3]), f32(1 / e))
    return np.sqrt(
        (a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1]) + (a[:, 2] * a[:, 2] + a[:, 3] * a[:, 3])
    )


def voronoi_reference(
    p, dims, feature, metric="euclidean", exponent=0.5, randomness=1.0, scale=1.0
):
    """One octave of Cycles' Voronoi F1 or F2 in 2D-4D (p: (n, 4), its unused components 0)
    in float32: (distance, color, position)."""
    coord = (np.asarray(p, f32) * f32(scale)).astype(f32)
    coord[:, dims:] = 0
    cellf = np.floor(coord)
    inner = coord - cellf
    cell = cellf.astype(np.int64)
    radius = [1 if axis < dims else 0 for axis in range(4)]
    n = len(coord)
    best = np.full((2, n), np.inf, f32)
    off = np.zeros((2, n, 4), np.int64)
    point = np.zeros((2, n, 4), f32)
    for u in range(-radius[3], radius[3] + 1):
        for k in range(-radius[2], radius[2] + 1):
            for j in range(-radius[1], radius[1] + 1):
                for i in range(-radius[0], radius[0] + 1):
                    o = np.array([i, j, k, u])
                    q = o.astype(f32) + pcg_reference(dims, cell + o) * f32(randomness)
                    d = voronoi_metric_reference(q - inner, dims, metric, exponent)
                    first = d < best[0]
                    second = ~first & (d < best[1])
                    for arr, new in ((best, d), (off, np.broadcast_to(o, (n, 4))), (point, q)):
                        shape = (n,) + (1,) * (arr.ndim - 2)
                        f, s = first.reshape(shape), second.reshape(shape)
                        arr[1] = np.where(f, arr[0], np.where(s, new, arr[1]))
                        arr[0] = np.where(f, new, arr[0])
    r = 0 if feature == "f1" else 1
    colour_cells = cell + off[r]
    if dims == 2:
        colour_cells[:, 2] = 0
    color = pcg_reference(3 if dims == 2 else dims, colour_cells)[:, :3]
    return best[r], color, (point[r] + cellf) / f32(scale)


@pytest.mark.parametrize(
    "dims, feature, metric",
    [
        (3, "f1", "euclidean"),
        (3, "f2", "manhattan"),
        (2, "f1", "chebychev"),
        (2, "f2", "minkowski"),
        (4, "f1", "euclidean"),
        (3, "f1", "minkowski"),
    ],
)
def test_voronoi_matches_a_numpy_transcription(tmp_path: Path, dims, feature, metric) -> None:
    """F1 and F2 of 2D, 3D and 4D Voronoi against numpy (Cycles' PCG cell hashes, its metrics)
    far from the origin on both sides (cells of +-60), its distance, color and position."""
    rng = np.random.default_rng(dims * 7 + len(metric))
    p = rng.uniform(-35, 35, (96, 3)).astype(f32)
    assert np.all(np.floor(p * f32(1.7)).min(axis=0) < -50)
    params = {
        "dimensions": dims,
        "feature": feature,
        "distance": metric,
        "exponent": 1.3,
        "randomness": 0.85,
        "scale": 1.7,
        "vector": WORLD,
        "w": component("z"),
    }
    # w is the point's z (4D: (x, y, z, z))
    want = voronoi_reference(np.column_stack([p, p[:, 2]]), dims, feature, metric, 1.3, 0.85, 1.7)
    for k, output in enumerate(("distance", "color", "position")):
        got = evaluate(textured_scene({"type": "voronoi", **params, "output": output}), tmp_path, p)
        expected = want[k][:, :3] if k else np.repeat(want[0][:, None], 3, axis=1)
        assert np.allclose(got, expected, rtol=0, atol=2e-6), (output, np.abs(got - expected).max())


def test_voronoi_of_a_regular_lattice(tmp_path: Path) -> None:
    """Randomness 0 puts every feature point at its cell's corner, a regular lattice: with c the
    scaled point and d = c - round(c), F1 is |d| (euclidean; manhattan in 2D: |d_x| + |d_y|;
    1D: |d| of w) at the position round(c) / scale, normalized F1 |d| over its largest value
    sqrt(3) / 2, the distance to the edge 1/2 - max |d_i|, the n-sphere radius 1/2."""
    rng = np.random.default_rng(3)
    p = rng.uniform(-4, 4, (64, 3)).astype(f32)
    scale = 3.0
    c = (p * f32(scale)).astype(f32)
    d = c - np.round(c)

    def run(**params):
        texture = {"type": "voronoi", "randomness": 0.0, "scale": scale, "vector": WORLD, **params}
        return evaluate(textured_scene(texture), tmp_path, p)

    f1 = run(feature="f1")[:, 0]
    assert np.allclose(f1, np.linalg.norm(d, axis=1), atol=2e-6)
    position = run(feature="f1", output="position")
    assert np.allclose(position, np.round(c) / scale, atol=2e-6)
    normalized = run(feature="f1", normalize=True)[:, 0]
    assert np.allclose(normalized, np.linalg.norm(d, axis=1) / (np.sqrt(3) / 2), atol=4e-6)
    edge = run(feature="distance to edge")[:, 0]
    assert np.allclose(edge, 0.5 - np.abs(d).max(axis=1), atol=2e-6)
    radius = run(feature="n sphere radius")[:, 0]
    assert np.allclose(radius, 0.5, atol=1e-6)
    manhattan = run(feature="f1", distance="manhattan", dimensions=2)[:, 0]
    assert np.allclose(manhattan, np.abs(d[:, :2]).sum(axis=1), atol=2e-6)
    # 1D: the distance to the nearest integer of w (here the point's x) times the scale
    line = run(feature="f1", dimensions=1, w=component("x"))[:, 0]
    assert np.allclose(line, np.abs(d[:, 0]), atol=2e-6)


def test_voronoi_smooth_f1_of_smoothness_0_is_f1(tmp_path: Path) -> None:
    rng = np.random.default_rng(4)
    p = rng.uniform(-3, 3, (48, 3)).astype(f32)

    def run(**params):
        texture = {"type": "voronoi", "scale": 2.0, "vector": WORLD, "output": "color", **params}
        return evaluate(textured_scene(texture), tmp_path, p)

    assert np.array_equal(run(feature="smooth f1", smoothness=0.0), run(feature="f1"))
    smooth = run(feature="smooth f1", smoothness=1.0)
    assert not np.array_equal(smooth, run(feature="f1"))


def test_voronoi_against_cycles(tmp_path: Path) -> None:
    """Every feature (F1, F2, smooth F1, distance to edge, n-sphere radius), every metric
    (minkowski with exponents 1.5 and 0.8), randomness, fractal detail (fractional too),
    roughness, lacunarity and normalize, in 1D, 2D, 3D and 4D, every output the node shows
    (distance, color, position, w, radius), against Cycles' renders (Blender 5.0.1): within
    1e-6 (float32 roundings of Cycles' SSE sums; no cell is picked differently)."""
    images, cases = cycles_reference()
    qx, qy = cycles_grid(cases["n"])
    q = np.column_stack([qx, qy, np.full_like(qx, f32(0.3))])
    outputs = ("distance", "color", "position", "w", "radius")
    checked = 0
    for k, voronoi in enumerate(cases["voronois"]):
        for output in outputs:
            key = f"voronoi {k} {output}"
            if key not in images:
                continue
            texture = {"type": "voronoi", **voronoi, "output": output, "vector": WORLD, "w": W_OF_Q}
            got = evaluate(textured_scene(texture), tmp_path, q)
            want = images[key].reshape(len(q), -1)
            got = got[:, : want.shape[1]]
            assert np.abs(got - want).max() <= 1e-6, (voronoi, output, np.abs(got - want).max())
            assert want.std() > 0.01  # a pattern
            checked += 1
    assert checked == 66


def test_noise_types_and_musgrave_against_cycles(tmp_path: Path) -> None:
    """Blender 4.1+'s Noise Texture types (multifractal, ridged and hybrid multifractal,
    hetero terrain; fBm without normalization; detail 0; distortion) with the color output,
    and Blender 4.0's Musgrave Texture as Blender 5 opens it (a Noise Texture and the Math
    nodes of its versioning, built the same way by the reference script), against Cycles'
    renders. Within 1e-6 of max(1, |value|) without distortion; with it within 1e-4: the
    distortion moves p by snoise's own roundings (Cycles' SSE Perlin orders its sums its own
    way), which the octaves (lacunarity^i p) magnify. The plain fBm (the noise node of phase
    2) keeps its 2e-4 (its color offsets are one float32 ulp off for seed 3, see
    kernels/textures.cl fractal_noise_offset)."""
    images, cases = cycles_reference()
    qx, qy = cycles_grid(cases["n"])
    q = np.column_stack([qx, qy, np.full_like(qx, f32(0.3))])
    for k, noise in enumerate(cases["noise types"]):
        texture = {"type": "noise", **noise, "output": "color", "vector": WORLD}
        got = evaluate(textured_scene(texture), tmp_path, q)
        want = images[f"noise type {k}"].reshape(-1, 3)
        if noise["noise type"] == "fbm":
            tol = 2e-4
        else:
            tol = 1e-4 if noise.get("distortion", 0) else 1e-6
        err = np.abs(got - want) / np.maximum(1, np.abs(want))
        assert err.max() <= tol, (noise, err.max())
        assert want.std() > 0.02
    for k, musgrave in enumerate(cases["musgraves"]):
        texture = {"type": "musgrave", **musgrave, "vector": WORLD}
        got = evaluate(textured_scene(texture), tmp_path, q)
        want = images[f"musgrave {k}"].ravel()
        assert np.array_equal(got[:, 0], got[:, 1])
        err = np.abs(got[:, 0] - want) / np.maximum(1, np.abs(want))
        assert err.max() <= 1e-6, (musgrave, err.max())


def test_noise_and_musgrave_dimensions_against_cycles(tmp_path: Path) -> None:
    """The Noise Texture in 1D (w), 2D (x, y) and 4D (x, y, z, w) with several types, the
    distortion and the color output (its channels come from the dimensions' own offsets), and
    the Musgrave Texture in those dimensions, against Cycles' renders (Blender 5.0.1), w = qx +
    qy / 16 (exact in float32, from Separate XYZ and a multiply-add as the reference script
    computes it). The same bounds as the 3D types: 1e-6 of max(1, |value|) without distortion,
    1e-4 with it (measured: 2e-7 in 1D, 9.1e-5 in 2D at detail 4.5, 1.9e-5 in 4D; each case's
    other values agree to about 1e-7; the 2D case at lacunarity 2.5 instead of 2 showed 4.4e-4
    at 7 of 3072 values, its last octave magnifying the distortion's rounding 2.5^5 times)."""
    images, cases = cycles_reference()
    qx, qy = cycles_grid(cases["n"])
    q = np.column_stack([qx, qy, np.full_like(qx, f32(0.3))])

    def component(name: str) -> dict:
        return {"type": "separate", "mode": "xyz", "input": WORLD, "component": name}

    w = {"type": "math", "operation": "multiply add", "a": component("y"), "b": 0.0625}
    w["c"] = component("x")
    for k, noise in enumerate(cases["noise dimensions"]):
        texture = {"type": "noise", **noise, "output": "color", "vector": WORLD, "w": w}
        got = evaluate(textured_scene(texture), tmp_path, q)
        want = images[f"noise dimensions {k}"].reshape(-1, 3)
        tol = 1e-4 if noise.get("distortion", 0) else 1e-6
        err = np.abs(got - want) / np.maximum(1, np.abs(want))
        assert err.max() <= tol, (noise, err.max())
        assert want.std() > 0.02
    for k, musgrave in enumerate(cases["musgrave dimensions"]):
        texture = {"type": "musgrave", **musgrave, "vector": WORLD, "w": w}
        got = evaluate(textured_scene(texture), tmp_path, q)
        want = images[f"musgrave dimensions {k}"].ravel()
        err = np.abs(got[:, 0] - want) / np.maximum(1, np.abs(want))
        assert err.max() <= 1e-6, (musgrave, err.max())
        assert want.std() > 0.02


def test_wireframe_against_cycles(tmp_path: Path) -> None:
    """Blender's Wireframe on two emitting triangles (one very obtuse) seen head on from far
    away (rays parallel within 1e-3), sizes 0.1 and 0.3, against Cycles' values at the pixel
    centres (Blender 5.0.1): every pixel whose whole footprint lies on one side of the
    wireframe's border (the centre's distance to it beyond the pixel's half diagonal) is that
    value in pyrt exactly, at every sample; the pixels that straddle it are the part of the
    pixel where the wireframe is 1 (pyrt's box filter). An analytic quad in pyrt has no
    wireframe (0). (With a half width 10% too wide the straddling pixels fail.)"""
    import json

    images, cases = cycles_reference()
    n = cases["n"]
    triangles = np.array(cases["wireframe triangles"])
    distance = 1000.0
    ones = 0
    for k, size in enumerate(cases["wireframe sizes"]):
        scene = {
            "camera": {
                "transform": {"from": [0, 0, distance], "at": [0, 0, 0], "up": [0, 1, 0]},
                "vertical fov": float(np.degrees(2 * np.arctan(1 / distance))),
                "resolution": [n, n],
            },
            "background": 0.0,
            "integrator": {"type": "path tracer mis", "max bounces": 1},
            "materials": [
                {"type": "emission", "name": "w", "color": {"type": "wireframe", "size": size}}
            ],
            "surfaces": [
                {"type": "triangle", "positions": t.tolist(), "material": "w"} for t in triangles
            ],
        }
        (tmp_path / "wireframe.json").write_text(json.dumps(scene))
        result = pyrt.render(pyrt.load_scene(tmp_path / "wireframe.json"), spp=1024, seed=1)
        got, want = result.image[..., 0], images[f"wireframe {k}"]
        qx, qy = cycles_grid(n)
        p = np.column_stack([qx, qy]).astype(np.float64)
        # each centre's distance to the boundary of the triangle it is in (its least distance
        # to an edge's line), and outside, a lower bound of its distance to each triangle (its
        # largest distance to an edge's line on the outer side); the triangles are
        # counterclockwise, their insides left of each edge
        margin = np.full(len(p), -1.0)
        outside = np.full(len(p), np.inf)
        for t in triangles[:, :, :2]:
            e = np.roll(t, -1, axis=0) - t  # edge i from corner i to corner i + 1
            assert e[0, 0] * e[1, 1] - e[0, 1] * e[1, 0] > 0
            r = p[:, None, :] - t[None]
            lines = (e[:, 0] * r[..., 1] - e[:, 1] * r[..., 0]) / np.linalg.norm(e, axis=1)
            inside = np.all(lines >= 0, axis=1)
            margin[inside] = lines[inside].min(axis=1)
            outside = np.minimum(outside, np.maximum(-lines.min(axis=1), 0.0))
        half_diagonal = np.sqrt(2) / n  # a pixel is 2 / n wide
        uniform = (margin > half_diagonal) & (np.abs(margin - size / 2) > half_diagonal)
        uniform |= (margin < 0) & (outside > half_diagonal)  # wholly outside: background
        uniform = uniform.reshape(n, n)
        assert uniform.sum() > 0.7 * n * n  # most pixels are compared
        assert np.array_equal(got[uniform], want[uniform]), (
            size,
            np.abs(got - want)[uniform].max(),
        )
        assert (want[uniform] == 0).sum() > 20
        ones += int(want[uniform].sum())  # (size 0.1 is narrower than a pixel: none there)
        # the other pixels: the box filter's mean is the part of the pixel where the wireframe
        # is 1 (here on a 256 x 256 grid of points of the pixel: within 2/256 of the area
        # where one straight border crosses it), within 4.5 standard errors
        sub = (np.arange(256) + 0.5) / 256
        for row, col in np.argwhere(~uniform):
            x = -1 + 2 * (col + sub) / n
            y = 1 - 2 * (row + sub) / n
            xs, ys = np.meshgrid(x, y)
            q = np.column_stack([xs.ravel(), ys.ravel()])
            on = np.zeros(len(q), dtype=bool)
            for t in triangles[:, :, :2]:
                e = np.roll(t, -1, axis=0) - t
                r = q[:, None, :] - t[None]
                lines = (e[:, 0] * r[..., 1] - e[:, 1] * r[..., 0]) / np.linalg.norm(e, axis=1)
                on |= np.all(lines >= 0, axis=1) & (lines.min(axis=1) < size / 2)
            sigma = np.sqrt(result.variance_of_mean[row, col, 0])
            assert abs(got[row, col] - on.mean()) <= 4.5 * sigma + 2 / 256, (size, row, col)
    assert ones > 20
    quad = {"type": "quad", "size": 2, "material": "w"}
    scene["surfaces"] = [quad]
    (tmp_path / "wireframe.json").write_text(json.dumps(scene))
    image = pyrt.render(pyrt.load_scene(tmp_path / "wireframe.json"), spp=4, seed=1).image
    assert np.all(image == 0.0)


def test_blackbody_and_wavelength_against_cycles(tmp_path: Path) -> None:
    """Blackbody at 308 K to 14692 K (every range of Cycles' fit and both constant ends) and
    Wavelength at 352 to 808 nm (0 outside [380, 780), the extrapolation of 375 to 380 nm)
    against Cycles' renders: blackbody within 1 float32 ulp (Cycles' fit coefficients), the
    wavelength within 1e-6 (colour-science's CIE 1931 table and Rec. 709 matrix)."""
    images, cases = cycles_reference()
    qx, qy = cycles_grid(cases["n"])
    q = np.column_stack([qx, qy, np.full_like(qx, f32(0.3))])

    def affine(a, b, c):  # a qx + b qy + c, exact on the grid
        inner = {"type": "math", "operation": "multiply add", "a": component("x"), "b": a, "c": c}
        return {
            "type": "math",
            "operation": "multiply add",
            "a": component("y"),
            "b": b,
            "c": inner,
        }

    got = evaluate(
        textured_scene({"type": "blackbody", "temperature": affine(7168.0, 256.0, 7500.0)}),
        tmp_path,
        q,
    )
    want = images["blackbody"].reshape(-1, 3)
    assert np.all(np.abs(got - want) <= np.spacing(np.abs(want).astype(f32)))
    got = evaluate(
        textured_scene({"type": "wavelength", "wavelength": affine(224.0, 4.0, 580.0)}), tmp_path, q
    )
    want = images["wavelength"].reshape(-1, 3)
    assert np.abs(got - want).max() <= 1e-6
    assert np.count_nonzero(want.max(axis=1) == 0) > 20  # outside the table
    lam = qy * f32(4) + (qx * f32(224) + f32(580))
    assert np.any((lam > 375) & (lam < 380) & (want.max(axis=1) > 0))


def test_blackbody_and_wavelength_defaults_and_tables(tmp_path: Path) -> None:
    """Defaults (1500 K, 500 nm) against the closed forms; the CIE table is Cycles' (the CIE
    1931 observer rounded to 4 decimals: 0.0014, 0.0000, 0.0065 at 380 nm; 0.0049, 0.3230,
    0.2720 at 500 nm), an image of 81 texels counted in the texture memory."""
    from pyrt.textures import cie_1931_table, xyz_to_rec709

    table = cie_1931_table()
    assert table.shape == (81, 3)
    assert np.allclose(table[0], [0.0014, 0.0, 0.0065]) and np.allclose(
        table[24], [0.0049, 0.3230, 0.2720]
    )
    got = evaluate(textured_scene({"type": "wavelength"}), tmp_path, np.zeros((1, 3)))[0]
    assert np.allclose(got, np.maximum(xyz_to_rec709() @ table[24] / 2.52, 0), atol=1e-6)
    got = evaluate(textured_scene({"type": "blackbody"}), tmp_path, np.zeros((1, 3)))[0]
    t = 1500.0  # range 3 of Cycles' fit: t in [1449, 1902)
    r = 4.09461742e03 / t - 1.27446582e-04 * t + 7.25731635e-01
    g = -1.26571316e03 / t + 4.87340896e-06 * t + 1.27054498e00
    b = ((-3.61460868e-11 * t + 2.84822009e-07) * t - 4.93211319e-04) * t + 1.56723440e-01
    assert np.allclose(got, np.maximum([r, g, b], 0), rtol=1e-5, atol=1e-6)
    flat = flatten(scene_from_dict(textured_scene({"type": "wavelength"}), tmp_path))
    assert flat.texture_memory["texels"] == 81 * 16
    assert "HAS_TEX_WAVELENGTH" in flat.flags


def test_musgrave_of_textured_sockets_equals_its_numbers(tmp_path: Path) -> None:
    """Blender's versioning makes Math nodes of a Musgrave's linked detail, dimension and
    lacunarity; on constant inputs (a math node, which is not folded) that graph gives what the
    numbers give (detail below and above 1, each type)."""
    rng = np.random.default_rng(8)
    p = rng.uniform(-2, 2, (40, 3)).astype(f32)

    def linked(value):
        return {"type": "math", "operation": "add", "a": value, "b": 0.0}

    for kind in (
        "fbm",
        "multifractal",
        "ridged multifractal",
        "hybrid multifractal",
        "hetero terrain",
    ):
        for detail in (0.6, 2.5):
            numbers = {
                "type": "musgrave",
                "fractal type": kind,
                "scale": 2.0,
                "detail": detail,
                "dimension": 1.2,
                "lacunarity": 2.3,
                "offset": 0.4,
                "gain": 1.3,
                "vector": WORLD,
            }
            want = evaluate(textured_scene(numbers), tmp_path, p)
            for keys in (("detail",), ("dimension",), ("lacunarity",), ("dimension", "lacunarity")):
                texture = {**numbers, **{key: linked(numbers[key]) for key in keys}}
                got = evaluate(textured_scene(texture), tmp_path, p)
                assert np.allclose(got, want, rtol=1e-5, atol=1e-6), (kind, detail, keys)


def test_fbm_noise_of_a_textured_lacunarity(tmp_path: Path) -> None:
    """The fBm noise of phase 2 takes its lacunarity as a number; a textured one goes through
    the fractal noise node, which gives the same fBm (but for the color's offsets, rounded as
    Cycles rounds them)."""
    rng = np.random.default_rng(9)
    p = rng.uniform(-2, 2, (40, 3)).astype(f32)
    noise = {
        "type": "noise",
        "scale": 3.0,
        "detail": 3.5,
        "lacunarity": 2.2,
        "output": "float",
        "vector": WORLD,
    }
    want = evaluate(textured_scene(noise), tmp_path, p)
    textured = {**noise, "lacunarity": {"type": "math", "operation": "add", "a": 2.2, "b": 0.0}}
    flat = flatten(scene_from_dict(textured_scene(textured), tmp_path))
    assert "HAS_TEX_FRACTAL_NOISE" in flat.flags
    got = evaluate(textured_scene(textured), tmp_path, p)
    assert np.allclose(got, want, rtol=0, atol=1e-6)


def test_new_nodes_compile_only_where_used(tmp_path: Path) -> None:
    """A scene compiles the code of a phase 4 node type only if it has one: its kernel flag
    (and none of the others'); a textured scene without them has none."""
    flags = {"HAS_TEX_VORONOI", "HAS_TEX_FRACTAL_NOISE", "HAS_TEX_BLACKBODY", "HAS_TEX_WAVELENGTH"}

    def new_flags(texture):
        return flatten(scene_from_dict(textured_scene(texture), tmp_path)).flags & flags

    assert new_flags([0.5, 0.5, 0.5]) == set()
    assert new_flags({"type": "checker"}) == set()
    assert new_flags({"type": "noise", "detail": 3}) == set()
    assert new_flags({"type": "wave", "distortion": 1.0}) == set()
    assert new_flags({"type": "voronoi"}) == {"HAS_TEX_VORONOI"}
    assert new_flags({"type": "noise", "noise type": "hetero terrain"}) == {"HAS_TEX_FRACTAL_NOISE"}
    assert new_flags({"type": "musgrave"}) == {"HAS_TEX_FRACTAL_NOISE"}
    mixed = {
        "type": "mix",
        "factor": {"type": "voronoi"},
        "a": {"type": "blackbody"},
        "b": {"type": "wavelength"},
    }
    assert new_flags(mixed) == {"HAS_TEX_VORONOI", "HAS_TEX_BLACKBODY", "HAS_TEX_WAVELENGTH"}


def test_phase4_stack_depths(tmp_path: Path) -> None:
    def depth(texture):
        flat = flatten(scene_from_dict(textured_scene(texture), tmp_path))
        return flat.defines["TEXTURE_STACK_SIZE"]

    assert depth({"type": "voronoi"}) == 9
    assert depth({"type": "voronoi", "randomness": component("x")}) == 9
    assert depth({"type": "voronoi", "randomness": {"type": "math", "operation": "add"}}) == 10
    # the fractal noise node's 9 inputs: vector, w, scale, detail, roughness, lacunarity,
    # offset, gain, distortion
    assert depth({"type": "noise", "noise type": "multifractal"}) == 9
    assert depth({"type": "noise", "dimensions": 1}) == 9
    assert depth({"type": "musgrave", "detail": 0.5}) == 9  # (noise) * 0.5
    assert depth({"type": "blackbody"}) == 1


@pytest.mark.parametrize(
    "texture, where, words",
    [
        ({"type": "voronoi", "dimensions": 5}, "color.dimensions", "1, 2, 3 or 4"),
        ({"type": "voronoi", "feature": "f3"}, "color.feature", "unknown voronoi feature 'f3'"),
        ({"type": "voronoi", "distance": "hamming"}, "color.distance", "unknown distance metric"),
        ({"type": "voronoi", "output": "fac"}, "color.output", "unknown output 'fac'"),
        (
            {"type": "voronoi", "feature": "distance to edge", "output": "color"},
            "color.output",
            "a 3D 'distance to edge' voronoi has no 'color' output (outputs: distance)",
        ),
        (
            {"type": "voronoi", "output": "w"},
            "color.output",
            "a 3D 'f1' voronoi has no 'w' output (outputs: distance, color, position)",
        ),
        (
            {"type": "voronoi", "dimensions": 1, "output": "position"},
            "color.output",
            "outputs: distance, color, w",
        ),
        ({"type": "voronoi", "coloring": "cells"}, "color", "'coloring'"),
        ({"type": "voronoi", "scale": {"type": "plasma"}}, "color.scale.type", "unknown texture"),
        ({"type": "noise", "noise type": "simplex"}, "color.noise type", "unknown noise type"),
        (
            {"type": "noise", "noise type": "multifractal", "dimensions": 5},
            "color.dimensions",
            "dimensions must be 1, 2, 3 or 4, got 5",
        ),
        ({"type": "musgrave", "fractal type": "fbn"}, "color.fractal type", "unknown fractal type"),
        ({"type": "musgrave", "dimensions": 0}, "color.dimensions", "1, 2, 3 or 4, got 0"),
        ({"type": "noise", "dimensions": 1, "w": {"type": "plasma"}}, "color.w.type", "unknown"),
        (
            {"type": "musgrave", "detail": {"type": "plasma"}},
            "color.detail.type",
            "unknown texture",
        ),
        ({"type": "blackbody", "temperature": "hot"}, "color.temperature", "expected"),
        ({"type": "wavelength", "color": 1}, "color", "'color'"),
    ],
)
def test_phase4_loading_errors(tmp_path: Path, texture: dict, where: str, words: str) -> None:
    message = parse_error(textured_scene(texture), tmp_path)
    assert f"materials[0].{where}" in message and words in message, message
    assert "\n" not in message.strip()


def test_render_summary_reports_texture_memory(tmp_path: Path, capsys) -> None:
    """``pyrt render``'s summary line gives the device memory of the scene's textures."""
    from pyrt import cli

    assert cli._texture_note(0) == ""
    assert cli._texture_note(1296) == "; textures 1.3 kB"
    assert cli._texture_note(512) == "; textures 512 B"
    assert cli._texture_note(3 * 10**9) == "; textures 3.0 GB"
    scene = {**textured_scene({"type": "wavelength"}), "sampler": {"samples": 1}}
    scene["camera"] = {**CAMERA_SMALL}
    path = tmp_path / "scene.json"
    path.write_text(__import__("json").dumps(scene))
    out = tmp_path / "out.exr"
    assert cli.main(["render", str(path), "-o", str(out), "--no-progress", "--no-cache"]) == 0
    memory = flatten(scene_from_dict(scene, tmp_path)).texture_memory["total"]
    assert cli._texture_note(memory) in capsys.readouterr().err


CAMERA_SMALL = {
    "transform": {"from": [0, 0, 4], "at": [0, 0, 0], "up": [0, 1, 0]},
    "vertical fov": 30,
    "resolution": [4, 4],
}


# --- vertex colors ---------------------------------------------------------------------------
# two triangles (A, B, C) and (A, C, D) of a quad in z = 0, counterclockwise, and a color per
# corner (linear or as stored)
VC_POSITIONS = np.array([[-0.8, -0.7, 0.0], [0.9, -0.5, 0.0], [0.7, 0.8, 0.0], [-0.6, 0.9, 0.0]])
VC_COLORS = np.array([[0.9, 0.1, 0.2], [0.05, 0.8, 0.3], [0.2, 0.3, 1.0], [0.6, 0.6, 0.02]])
VC_TRIANGLES = np.array([[0, 1, 2], [0, 2, 3]])


def vc_obj(colors: np.ndarray | None) -> str:
    rows = [
        "v " + " ".join(f"{x:.9g}" for x in (*p, *(() if colors is None else colors[i])))
        for i, p in enumerate(VC_POSITIONS)
    ]
    return "\n".join([*rows, "f 1 2 3", "f 1 3 4", ""])


def vc_ply(colors: np.ndarray, dtype: str) -> bytes:
    """A binary little-endian PLY of the quad with red green blue of type ``dtype``."""
    kind = {"uchar": "u1", "float": "<f4"}[dtype]
    vertex = np.zeros(4, [("x", "<f4"), ("y", "<f4"), ("z", "<f4")] + [(c, kind) for c in "rgb"])
    for a, name in enumerate("xyz"):
        vertex[name] = VC_POSITIONS[:, a]
    for a, name in enumerate("rgb"):
        vertex[name] = colors[:, a]
    face = np.zeros(2, [("n", "u1"), ("v", "<i4", 3)])
    face["n"], face["v"] = 3, VC_TRIANGLES
    header = (
        "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\n"
        "property float y\nproperty float z\n"
        f"property {dtype} red\nproperty {dtype} green\nproperty {dtype} blue\n"
        "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
    )
    return header.encode() + vertex.tobytes() + face.tobytes()


def vc_scene(meshes: list[dict], texture: dict | None = None) -> dict:
    material = {"type": "emission", "name": "vc", "color": texture or {"type": "vertex colors"}}
    return {
        "camera": CAMERA_SMALL,
        "background": 0,
        "materials": [material],
        "surfaces": [{"type": "mesh", "material": "vc", **m} for m in meshes]
        + [{"type": "quad", "size": 1, "material": "vc", "transform": {"translate": [3, 0, 0]}}],
    }


def eval_at_hits(scene: dict, directory: Path, xy: np.ndarray) -> np.ndarray:
    """Material 0's color texture where rays straight down (-z) from z = 1 above the points
    ``xy`` first hit (kernels/bvh.cl texture_eval_rays: surface_at, then the texture)."""
    from tests.harness import harness

    parsed = scene_from_dict(scene, directory)
    flat = flatten(parsed)
    h = harness(flat)
    count = len(xy)
    origins = np.column_stack([xy, np.ones(count)]).astype(np.float32)
    dirs = np.tile(np.array([0, 0, -1], np.float32), (count, 1))
    out, ob = h.output((count, 3))
    root = int(parsed.materials[0].textures[layout.TEXTURED_COLOR])
    h.run(
        "texture_eval_rays",
        count,
        *h.scene_args,
        np.int32(root),
        h.buffer(origins),
        h.buffer(dirs),
        np.int32(count),
        ob,
    )
    return h.read(out, ob)


def vc_points(rng: np.random.Generator, per_triangle: int) -> tuple[np.ndarray, np.ndarray]:
    """Points inside each triangle (barycentrics at least 0.02 from every edge) and the closed
    form weights of the quad's 4 corners at each (b0 c_i + b1 c_j + b2 c_k)."""
    xy, weights = [], []
    for tri in VC_TRIANGLES:
        b = rng.dirichlet(np.ones(3), per_triangle * 2)
        b = b[np.all(b > 0.02, axis=1)][:per_triangle]
        xy.append(b @ VC_POSITIONS[tri, :2])
        w = np.zeros((len(b), 4))
        w[:, tri] = b
        weights.append(w)
    return np.concatenate(xy), np.concatenate(weights)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1's decoding, written out (the test's own, not pyrt's)."""
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def test_vertex_colors_are_the_barycentric_interpolation(tmp_path: Path) -> None:
    """The vertex colors node at points of a two-triangle mesh equals the closed form sum of
    barycentric weight times corner color (within 2e-6, float32 barycentrics), from an OBJ
    (``v x y z r g b``) and a binary PLY (uchar and float ``red green blue``); ``vertex
    colorspace`` ``linear`` keeps the stored colors, ``srgb`` (the default, the exporter's)
    decodes each vertex's color before the interpolation. A mesh without colors and an analytic
    quad give 0, as Cycles does for a missing attribute; the quad and the plain mesh are in the
    same scene as the colored one."""
    rng = np.random.default_rng(7)
    xy, weights = vc_points(rng, 200)
    bytes_colors = np.round(VC_COLORS * 255)
    (tmp_path / "colored.obj").write_text(vc_obj(VC_COLORS))
    (tmp_path / "plain.obj").write_text(vc_obj(None))
    (tmp_path / "u8.ply").write_bytes(vc_ply(bytes_colors, "uchar"))
    (tmp_path / "f32.ply").write_bytes(vc_ply(VC_COLORS, "float"))
    cases = [
        ({"filename": "colored.obj", "vertex colorspace": "linear"}, VC_COLORS),
        ({"filename": "colored.obj"}, srgb_to_linear(VC_COLORS)),
        ({"filename": "colored.obj", "vertex colorspace": "sRGB"}, srgb_to_linear(VC_COLORS)),
        ({"filename": "u8.ply", "vertex colorspace": "raw"}, bytes_colors / 255),
        ({"filename": "u8.ply", "vertex colorspace": "srgb"}, srgb_to_linear(bytes_colors / 255)),
        ({"filename": "f32.ply", "vertex colorspace": "linear"}, VC_COLORS.astype(np.float32)),
    ]
    plain = {"filename": "plain.obj", "transform": {"translate": [0, 3, 0]}}
    for mesh, corner_colors in cases:
        scene = vc_scene([mesh, plain])
        got = eval_at_hits(scene, tmp_path, xy)
        want = weights @ corner_colors
        assert np.abs(got - want).max() <= 2e-6, (mesh, np.abs(got - want).max())
        assert want.std(axis=0).min() > 0.05  # the colors vary over the points
        elsewhere = eval_at_hits(scene, tmp_path, np.vstack([xy + [0, 3], xy + [3, 0]]))
        assert np.all(elsewhere == 0.0), mesh


def test_vertex_colors_of_meshes_read_through_trimesh(tmp_path: Path) -> None:
    """Meshes read through trimesh keep its 8-bit vertex colors: an ASCII PLY (which pyrt's
    binary reader leaves to trimesh) and a GLB of two objects, the quad with colors and a copy
    of it without (moved up by 3): the node is the closed form of the bytes / 255 (decoded by
    ``vertex colorspace``) within 2e-6 on the colored quad, and 0 on the other (Cycles' missing
    attribute)."""
    import trimesh

    rng = np.random.default_rng(11)
    xy, weights = vc_points(rng, 200)
    bytes_colors = np.round(VC_COLORS * 255).astype(np.uint8)
    rgba = np.column_stack([bytes_colors, np.full(4, 255, np.uint8)])
    colored = trimesh.Trimesh(VC_POSITIONS, VC_TRIANGLES, vertex_colors=rgba, process=False)
    (tmp_path / "colored.ply").write_bytes(colored.export(file_type="ply", encoding="ascii"))
    plain = trimesh.Trimesh(VC_POSITIONS + [0, 3, 0], VC_TRIANGLES, process=False)
    both = trimesh.Scene({"colored": colored, "plain": plain})
    (tmp_path / "both.glb").write_bytes(both.export(file_type="glb"))
    cases = [
        ({"filename": "colored.ply", "vertex colorspace": "raw"}, bytes_colors / 255),
        ({"filename": "colored.ply"}, srgb_to_linear(bytes_colors / 255)),
        ({"filename": "both.glb", "vertex colorspace": "linear"}, bytes_colors / 255),
    ]
    for mesh, corner_colors in cases:
        scene = vc_scene([mesh])
        got = eval_at_hits(scene, tmp_path, xy)
        want = weights @ corner_colors
        assert np.abs(got - want).max() <= 2e-6, (mesh, np.abs(got - want).max())
        assert want.std(axis=0).min() > 0.05
    glb = vc_scene([cases[2][0]])
    assert len(flatten(scene_from_dict(glb, tmp_path)).triangle_source) == 4  # both objects
    assert np.all(eval_at_hits(glb, tmp_path, xy + [0, 3]) == 0.0)


def test_vertex_colors_only_where_used(tmp_path: Path) -> None:
    """A scene without the node compiles none of its code and has no corner colors, even with
    a colored mesh (a plain color, or another texture); one with it has 3 texels per
    triangle."""
    (tmp_path / "colored.obj").write_text(vc_obj(VC_COLORS))
    mesh = {"filename": "colored.obj", "vertex colorspace": "linear"}
    plain = flatten(scene_from_dict(vc_scene([mesh], texture=[0.5, 0.5, 0.5]), tmp_path))
    assert "HAS_TEX_VERTEX_COLOR" not in plain.flags and "HAS_TEXTURES" not in plain.flags
    other = flatten(scene_from_dict(vc_scene([mesh], texture=WORLD_CHECKER), tmp_path))
    assert "HAS_TEX_VERTEX_COLOR" not in other.flags and len(other.texture_images) == 1
    used = flatten(scene_from_dict(vc_scene([mesh]), tmp_path))
    assert "HAS_TEX_VERTEX_COLOR" in used.flags
    assert int(used.texture_images["width"][0]) == 3 * 2


WORLD_CHECKER = {"type": "checker", "vector": WORLD}


def test_vertex_colors_follow_the_bvh_order(tmp_path: Path) -> None:
    """A 12 x 12 grid of quads (288 triangles, listed in shuffled order, random linear colors
    per vertex), which flatten renumbers into BVH leaf order (checked: not the file's order):
    at a random interior point of every triangle the node is the closed form of that
    triangle's corners (within 2e-6)."""
    rng = np.random.default_rng(3)
    n = 12
    grid = np.linspace(-1, 1, n + 1)
    xs, ys = np.meshgrid(grid, grid)
    positions = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
    colors = rng.uniform(0, 1, (len(positions), 3))
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    triangles = np.concatenate(
        [np.column_stack([a, a + 1, a + n + 2]), np.column_stack([a, a + n + 2, a + n + 1])]
    )
    triangles = triangles[rng.permutation(len(triangles))]
    lines = [
        f"v {p[0]:.9g} {p[1]:.9g} 0 {c[0]:.9g} {c[1]:.9g} {c[2]:.9g}"
        for p, c in zip(positions, colors, strict=True)
    ]
    lines += [f"f {t[0] + 1} {t[1] + 1} {t[2] + 1}" for t in triangles]
    (tmp_path / "grid.obj").write_text("\n".join(lines) + "\n")
    scene = vc_scene([{"filename": "grid.obj", "vertex colorspace": "linear"}])
    flat = flatten(scene_from_dict(scene, tmp_path))
    assert not np.array_equal(flat.triangle_source, np.arange(len(triangles)))
    b = rng.uniform(0.1, 1.0, (len(triangles), 3))
    b /= b.sum(axis=1, keepdims=True)
    xy = np.einsum("tk,tka->ta", b, positions[triangles][:, :, :2])
    want = np.einsum("tk,tka->ta", b, colors[triangles])
    got = eval_at_hits(scene, tmp_path, xy)
    assert np.abs(got - want).max() <= 2e-6, np.abs(got - want).max()
