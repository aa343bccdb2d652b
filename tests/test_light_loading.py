"""The loader's fast paths for many lights (1e5 in the stress matrix) give what the general
path gives, bit for bit:

- pyrt.scene.plain_point_light (a top-level point light with at most a translate) equals
  parse_light's light for every plain form, and declines anything else (which the general
  path then parses or reports with its one-line error);
- pyrt.lights.point_light_records equals light_record light by light, for point and spot
  lights, with and without a radius;
- check_tree reports the first bad number in document order, at its JSON path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pyrt import layout
from pyrt.errors import SceneError
from pyrt.jsonpath import Node, check_tree
from pyrt.lights import light_record, parse_light, point_light_records
from pyrt.scene import plain_point_light
from pyrt.transform import parse_transform
from tests.harness import scene_from_dict

PLAIN = [
    {"type": "point light"},
    {"type": "point light", "power": 3},
    {"type": "point light", "power": [1.5, 0, 2e3], "name": "a"},
    {"type": "point light", "transform": {"translate": [-0.0, 1e-300, -2.5e7]}},
    {"type": "point light", "transform": {"translate": 2}, "power": 0.25},
]


def _general(entry: dict):
    node = Node(entry, "<test>", "surfaces[0]")
    return parse_light(node, "point light", parse_transform(node.get("transform")))


@pytest.mark.parametrize("entry", PLAIN, ids=range(len(PLAIN)))
def test_plain_point_light_equals_parse_light(entry):
    fast, general = plain_point_light(entry), _general(entry)
    assert fast is not None
    assert fast.type == general.type and fast.radius == general.radius
    for name in ("power", "position", "direction"):
        a, b = getattr(fast, name), getattr(general, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name  # -0.0 included


DECLINED = [
    {"type": "point light", "radius": 0.1},
    {"type": "point light", "power": -1},
    {"type": "point light", "power": True},
    {"type": "point light", "power": [1, 2]},
    {"type": "point light", "power": {"type": "constant", "color": 1}},
    {"type": "point light", "transform": [{"translate": [1, 2, 3]}]},
    {"type": "point light", "transform": {"translate": [1, 2, 3], "scale": 2}},
    {"type": "point light", "transform": {"translate": [1e16, 0, 0]}},
    {"type": "point light", "color": 1},
    {"type": "spot light"},
]


@pytest.mark.parametrize("entry", DECLINED, ids=range(len(DECLINED)))
def test_plain_point_light_declines_the_rest(entry):
    assert plain_point_light(entry) is None


def test_declined_errors_come_from_the_general_path():
    bad = {"type": "point light", "power": -1}
    data = {"camera": {"resolution": [4, 4]}, "surfaces": [{"type": "point light"}, bad]}
    with pytest.raises(SceneError, match=r"surfaces\[1\]\.power: power must be >= 0"):
        scene_from_dict(data)


def test_point_light_records_equal_light_record():
    data = {
        "camera": {"resolution": [4, 4]},
        "surfaces": [
            {"type": "point light", "power": [1, 2, 3], "transform": {"translate": [1, 2, 3]}},
            {"type": "point light", "power": 5, "radius": 0.25},
            {"type": "spot light", "power": 7, "cutoff angle": 0.1, "cutoff blur": 0.5,
             "transform": {"from": [0, 2, 0], "at": [0, 0, 0], "up": [0, 0, 1]}},
            {"type": "spot light", "power": [0.5, 0, 1], "radius": 1e-3, "cutoff angle": 89.9},
            {"type": "point light", "power": 0},
        ],
    }  # fmt: skip
    lights = scene_from_dict(data).lights
    prims = np.array([-1, 3, -1, 4, -1], np.int32)
    records, powers = point_light_records(lights, prims)
    for i, light in enumerate(lights):
        record, power = light_record(light, int(prims[i]), 1.0)
        assert records[i].tobytes() == record.tobytes(), i
        assert powers[i] == power, i
    assert {int(t) for t in records["type"]} == {layout.LIGHT_POINT, layout.LIGHT_SPOT}


def test_check_tree_reports_the_first_bad_number_in_order():
    value = {"a": [1, {"b": math.inf}], "c": math.nan}
    with pytest.raises(SceneError, match=r"a\[1\]\.b: expected a finite number, got inf"):
        check_tree(Node(value, "<test>"))
    with pytest.raises(SceneError, match=r"\(top level\): expected a finite number, got nan"):
        check_tree(Node(math.nan, "<test>"))
    with pytest.raises(SceneError, match=r"x\[2\]: the number is too large"):
        check_tree(Node({"x": [0, 1.5, 2**70]}, "<test>"))
    check_tree(Node({"ok": [1, 2.5, True, "s", None, {"d": [[]]}]}, "<test>"))
