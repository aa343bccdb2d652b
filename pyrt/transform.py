"""darts transforms: look-at frames, frames from axes, translate/scale/rotate and raw matrices.

A ``"transform"`` is one object or a list of objects; the list is applied in order (the first
entry acts first), i.e. ``M = op_n ... op_2 op_1``, as darts composes ``m = op * m``.
"""

from __future__ import annotations

import math

import numpy as np

from .jsonpath import Node


def _normalized(v: np.ndarray, node: Node, what: str) -> np.ndarray:
    length = float(np.linalg.norm(v))
    if not math.isfinite(length) or length <= 0.0:
        node.fail(f"{what} has zero length" if length == 0.0 else f"{what} is too long")
    return v / length


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray, node: Node) -> np.ndarray:
    """Frame at ``eye`` whose local z points from ``target`` to ``eye`` (cameras look along -z)."""
    z = _normalized(eye - target, node, "'from' - 'at'")
    x = np.cross(up, z)
    if np.linalg.norm(x) <= 1e-12 * max(1.0, float(np.linalg.norm(up))):
        node.fail("'up' is parallel to the viewing direction")
    x = _normalized(x, node, "up x (from - at)")
    y = np.cross(z, x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, eye
    return m


def rotation(degrees: float, axis: np.ndarray, node: Node) -> np.ndarray:
    a = _normalized(axis, node, "rotation axis")
    t = math.radians(degrees)
    c, s = math.cos(t), math.sin(t)
    x, y, z = a
    m = np.eye(4)
    m[:3, :3] = [
        [c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
        [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
        [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)],
    ]
    return m


def parse_one(node: Node) -> np.ndarray:
    keys = set(node.keys())
    if {"from"} <= keys and ("at" in keys or "to" in keys):
        node.check_keys({"from", "at", "to", "up"})
        target_key = "at" if "at" in keys else "to"
        up = node.vector("up") if "up" in keys else np.array([0.0, 1.0, 0.0])
        return look_at(node.vector("from"), node.vector(target_key), up, node)
    if "o" in keys or {"x", "y", "z"} & keys:
        node.check_keys({"o", "x", "y", "z"})
        m = np.eye(4)
        for column, key in enumerate("xyz"):
            if key in keys:
                m[:3, column] = node.vector(key)
        if "o" in keys:
            m[:3, 3] = node.vector("o")
        _check_invertible(m, node, "the frame's axes are degenerate (zero or parallel)")
        return m
    if len(keys) != 1:
        node.fail(
            "a transform object needs exactly one of 'translate', 'scale', 'rotate', 'matrix', "
            "or a frame ('from'/'at'/'up' or 'o'/'x'/'y'/'z')"
        )
    (key,) = keys
    if key == "translate":
        m = np.eye(4)
        m[:3, 3] = node.vector("translate")
        return m
    if key == "scale":
        s = node.vector("scale")
        if np.any(s == 0.0):
            node.child("scale").fail("a scale of zero is not invertible")
        return np.diag([*s, 1.0])
    if key == "rotate":
        values = node.child("rotate").floats(4)
        return rotation(values[0], np.array(values[1:]), node.child("rotate"))
    if key == "matrix":
        values = node.child("matrix").floats(16)
        m = np.array(values, dtype=np.float64).reshape(4, 4)
        if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
            node.child("matrix").fail(
                "the last row must be [0, 0, 0, 1] (projective transforms are not supported)"
            )
        _check_invertible(m, node.child("matrix"), "the matrix is singular")
        return m
    node.child(key).fail(f"unknown transform '{key}'")
    raise AssertionError  # unreachable: fail raises


def _check_invertible(m: np.ndarray, node: Node, message: str) -> None:
    """Finite, and the 3x3 part far from singular relative to its own scale."""
    if not np.all(np.isfinite(m)):
        node.fail("the transform overflows (non-finite entries)")
    singular = np.linalg.svd(m[:3, :3], compute_uv=False)
    if not singular.min() > 1e-12 * singular.max():
        node.fail(message)


def parse_transform(node: Node | None) -> np.ndarray:
    """4x4 object-to-world matrix of a ``"transform"`` value (identity when absent)."""
    if node is None:
        return np.eye(4)
    if node.is_list():
        m = np.eye(4)
        for item in node.items():
            m = parse_one(item) @ m
        _check_invertible(m, node, "the composed transform is singular")
        return m
    return parse_one(node)


def transform_point(m: np.ndarray, p: np.ndarray) -> np.ndarray:
    return (m[:3, :3] @ np.asarray(p, dtype=np.float64).T).T + m[:3, 3]


def transform_vector(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    return (m[:3, :3] @ np.asarray(v, dtype=np.float64).T).T


def transform_normal(m: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Normals transform with the inverse transpose; the result is normalized."""
    inv_t = np.linalg.inv(m[:3, :3]).T
    out = (inv_t @ np.asarray(n, dtype=np.float64).T).T
    if out.ndim == 2 and out.shape[1] == 3:
        # from the columns, summed left to right as np.linalg.norm's (N, 3) reduction does (the
        # same bits), which took 2-3x as long (1.31M-triangle mesh: 0.06 s a call)
        x, y, z = out[:, 0], out[:, 1], out[:, 2]
        length = np.sqrt(x * x + y * y + z * z)[:, None]
    else:
        length = np.linalg.norm(out, axis=-1, keepdims=True)
    return out / np.where(length > 0, length, 1.0)
