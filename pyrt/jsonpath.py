"""Typed access to parsed JSON that remembers where each value came from, so that every
error names the file and the JSON path (``surfaces[3].radius``)."""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Iterator
from typing import Any, NoReturn

import numpy as np

from .errors import SceneError, SceneWarning

_MISSING = object()


class _KeyedObject(dict):
    """A JSON object that remembers keys it held more than once (the last value wins, as in
    darts; pyrt warns about them)."""

    duplicates: list[str]


def _object_from_pairs(pairs: list[tuple[str, Any]]) -> dict:
    obj = _KeyedObject()
    obj.duplicates = []
    for key, value in pairs:
        if key in obj and key not in obj.duplicates:
            obj.duplicates.append(key)
        obj[key] = value
    return obj


def parse_json(data: bytes, file: str) -> Node:
    """Parse a scene file's bytes into a Node tree; a problem is a SceneError.

    Python's parser accepts NaN, Infinity and numbers like 1e400 (which become inf), and lets
    a repeated key replace the first; check_tree (run by parse_scene) rejects the former and
    warns about the latter at their JSON path.
    """
    try:
        text = data.decode("utf-8-sig")  # a byte-order mark (some Windows editors) is fine
    except UnicodeDecodeError as exc:
        raise SceneError(file, "", f"not UTF-8 text (bad byte at offset {exc.start})") from None
    if not text.strip():
        raise SceneError(file, "", "the file is empty (expected a JSON object)")
    try:
        value = json.loads(text, object_pairs_hook=_object_from_pairs)
    except json.JSONDecodeError as exc:
        raise SceneError(
            file, "", f"invalid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from None
    except RecursionError:
        raise SceneError(file, "", "invalid JSON: nested too deeply") from None
    return Node(value, file)


def check_tree(root: Node) -> None:
    """Reject non-finite or out-of-range numbers anywhere in the tree (also in values pyrt
    would otherwise not read), naming the first one's JSON path. A repeated key is a
    SceneWarning: darts reads such files (the last value wins), so pyrt must too.

    Walks the raw values depth first, in order, and makes a value's path (and a Node) only
    for what it reports: a scene of 1e5 lights holds a million values, and numbers are
    checked where their container is read, without an object of their own."""
    _check_value(root, root.value, None)
    stack: list[tuple[Any, Any]] = []
    if isinstance(root.value, (dict, list)):
        stack.append((_children(root.value), None))
    while stack:
        children, where = stack[-1]
        for key, v in children:
            if isinstance(v, (dict, list)):
                inner = (where, key)
                _check_value(root, v, inner)
                stack.append((_children(v), inner))
                break
            if isinstance(v, (float, int)):
                _check_value(root, v, (where, key))
        else:
            stack.pop()


def _children(v):
    return iter(v.items()) if isinstance(v, dict) else enumerate(v)


def _check_value(root: Node, v, where) -> None:
    """check_tree's test of one value: a dict's repeated keys, a number's range."""
    if isinstance(v, dict):
        for key in getattr(v, "duplicates", ()):
            warnings.warn(
                SceneWarning(
                    root.file,
                    _path(root, (where, key)),
                    f"the key '{key}' appears more than once; the last value is used",
                ),
                stacklevel=3,
            )
    elif isinstance(v, float):
        if not math.isfinite(v):
            Node(v, root.file, _path(root, where)).fail(f"expected a finite number, got {v}")
    elif isinstance(v, int) and not isinstance(v, bool) and abs(v) > _MAX_INT:
        Node(v, root.file, _path(root, where)).fail("the number is too large")


def _path(root: Node, where) -> str:
    """The JSON path of check_tree's (parent, key or index) chain, as Node.child and
    Node.items write it."""
    steps = []
    while where is not None:
        where, step = where
        steps.append(step)
    path = root.path
    for step in reversed(steps):
        if isinstance(step, int):
            path = f"{path}[{step}]"
        else:
            path = f"{path}.{step}" if path else step
    return path


_MAX_INT = 2**63 - 1
# The device computes in float32 (up to 3.4e38); a value this large in a color or a power
# could only overflow there, so it is an error here. (Coordinates have a tighter bound.)
MAX_NUMBER = 1e30


class Node:
    def __init__(self, value: Any, file: str, path: str = "") -> None:
        self.value = value
        self.file = file
        self.path = path

    def fail(self, message: str) -> NoReturn:
        raise SceneError(self.file, self.path or "(top level)", message)

    # --- structure ---------------------------------------------------------------------------
    def is_list(self) -> bool:
        return isinstance(self.value, list)

    def is_dict(self) -> bool:
        return isinstance(self.value, dict)

    def is_str(self) -> bool:
        return isinstance(self.value, str)

    def _dict(self) -> dict:
        if not isinstance(self.value, dict):
            self.fail(f"expected an object, got {_kind(self.value)}")
        return self.value

    def keys(self) -> list[str]:
        return list(self._dict().keys())

    def has(self, key: str) -> bool:
        return key in self._dict()

    def child(self, key: str) -> Node:
        d = self._dict()
        if key not in d:
            self.fail(f"missing required key '{key}'")
        return Node(d[key], self.file, f"{self.path}.{key}" if self.path else key)

    def get(self, key: str) -> Node | None:
        return self.child(key) if self.has(key) else None

    def items(self) -> Iterator[Node]:
        if not isinstance(self.value, list):
            self.fail(f"expected a list, got {_kind(self.value)}")
        for i, item in enumerate(self.value):
            yield Node(item, self.file, f"{self.path}[{i}]")

    def check_keys(self, allowed: set[str]) -> None:
        """Unknown keys are errors, so typos and unsupported features never pass silently."""
        for key in self._dict():
            if key not in allowed:
                self.child(key).fail(
                    f"unknown key '{key}' (expected one of: {', '.join(sorted(allowed))})"
                )

    # --- scalars -----------------------------------------------------------------------------
    def as_float(self) -> float:
        v = self.value
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(f"expected a number, got {_kind(v)}")
        try:
            value = float(v)
        except OverflowError:
            self.fail("the number is too large")
        if not math.isfinite(value):
            self.fail(f"expected a finite number, got {value}")
        if abs(value) > MAX_NUMBER:
            self.fail(f"the number {value:g} is out of range (at most {MAX_NUMBER:g} in magnitude)")
        return value

    def as_int(self, lo: int | None = None, hi: int | None = None) -> int:
        """A whole number (1.0 counts as 1), optionally within [lo, hi]."""
        v = self.value
        if isinstance(v, float) and not math.isfinite(v):
            self.fail(f"expected an integer, got {v}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v):
            self.fail(f"expected an integer, got {_kind(v)}")
        value = int(v)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            low = "" if lo is None else f">= {lo}"
            high = "" if hi is None else f"<= {hi}"
            self.fail(
                f"expected an integer {' and '.join(b for b in (low, high) if b)}, got {value}"
            )
        return value

    def as_bool(self) -> bool:
        if not isinstance(self.value, bool):
            self.fail(f"expected true or false, got {_kind(self.value)}")
        return self.value

    def as_str(self) -> str:
        if not isinstance(self.value, str):
            self.fail(f"expected a string, got {_kind(self.value)}")
        return self.value

    def floats(self, count: int) -> list[float]:
        if not isinstance(self.value, list):
            self.fail(f"expected a list of {count} numbers, got {_kind(self.value)}")
        if len(self.value) != count:
            self.fail(f"expected {count} numbers, got {len(self.value)}")
        return [item.as_float() for item in self.items()]

    def as_vector(self, count: int = 3) -> np.ndarray:
        """A number (filling all components) or a list of ``count`` numbers."""
        if isinstance(self.value, list):
            return np.array(self.floats(count), dtype=np.float64)
        return np.full(count, self.as_float())

    # --- keyed helpers with defaults ----------------------------------------------------------
    def number(self, key: str, default: Any = _MISSING) -> float:
        if not self.has(key):
            if default is _MISSING:
                self.fail(f"missing required key '{key}'")
            return default
        return self.child(key).as_float()

    def integer(
        self, key: str, default: Any = _MISSING, lo: int | None = None, hi: int | None = None
    ) -> int:
        if not self.has(key):
            if default is _MISSING:
                self.fail(f"missing required key '{key}'")
            return default
        return self.child(key).as_int(lo, hi)

    def vector(self, key: str, default: Any = _MISSING, count: int = 3) -> np.ndarray:
        if not self.has(key):
            if default is _MISSING:
                self.fail(f"missing required key '{key}'")
            return np.asarray(default, dtype=np.float64) * np.ones(count)
        return self.child(key).as_vector(count)

    def color(self, key: str, default: Any = _MISSING) -> np.ndarray:
        """A color: a number, ``[r, g, b]``, or darts' ``{"type": "constant", "color": c}``.
        Where textures may stand (pyrt/textures.py) the parsers ask TextureTable instead; here
        other textures are an error that names their type."""
        node = self.get(key)
        if node is not None and node.is_dict():
            texture = node.string("type")
            if texture != "constant":
                node.child("type").fail(
                    f"'{texture}' textures are not supported here yet (only constant)"
                )
            node.check_keys({"type", "color"})
            return node.color("color")
        return self.vector(key, default)

    def string(self, key: str, default: Any = _MISSING) -> str:
        if not self.has(key):
            if default is _MISSING:
                self.fail(f"missing required key '{key}'")
            return default
        return self.child(key).as_str()

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        if not self.has(key):
            if default is _MISSING:
                self.fail(f"missing required key '{key}'")
            return default
        return self.child(key).as_bool()


def _kind(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, (int, float)):
        return f"the number {v}"
    if isinstance(v, str):
        return f"the string '{v}'"
    if isinstance(v, list):
        return f"a list of {len(v)}"
    return "an object"
