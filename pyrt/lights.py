"""Lights (device half: kernels/lights.cl).

Surfaces with an ``emission`` material are area lights (quads, disks, spheres, triangles and
meshes, one light per emissive triangle). Blender's lights, keys as its darts exporter writes
them, with the physics fixed in shared/scene-format.md:

- ``point light``: ``power`` (W, color), ``radius`` (0 = a point), ``transform``. Intensity is
  power / (4 pi); with a radius it is a sphere of radiance power / (4 pi^2 r^2).
- ``spot light``: ``power``, ``radius``, ``cutoff angle`` (half-angle, degrees, default 45),
  ``cutoff blur`` (Blender's spot blend in [0, 1]), ``transform`` (the axis is local -z).
- ``sun light`` (alias ``directional light``): ``irradiance`` (W/m^2), ``angle`` (half-angle of
  the disk, degrees), ``transform`` (light travels along local -z).

A light is picked in proportion to its power with an alias table (Vose's method): O(1) per
sample, whatever the light count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import layout
from .jsonpath import Node
from .transform import transform_point, transform_vector

LIGHT_TYPES = ("point light", "spot light", "sun light", "directional light")


@dataclass
class PunctualLight:
    """A point, spot or sun light as parsed (before it becomes a record or a sphere)."""

    type: int
    power: np.ndarray  # point/spot: watts; sun: irradiance
    position: np.ndarray
    direction: np.ndarray  # the direction light travels (spot axis, sun)
    radius: float = 0.0
    cos_cutoff: float = -1.0
    blur: float = 0.0
    angle_degrees: float = 0.0

    @property
    def sphere_radiance(self) -> np.ndarray:
        return self.power / (4.0 * math.pi**2 * self.radius**2)


def parse_light(node: Node, type_name: str, m: np.ndarray) -> PunctualLight:
    position = transform_point(m, np.zeros(3))
    direction = transform_vector(m, [0.0, 0.0, -1.0])
    length = float(np.linalg.norm(direction))
    direction = direction / length if length > 0 else np.array([0.0, 0.0, -1.0])
    common = {"type", "name", "transform"}
    if type_name == "point light":
        node.check_keys(common | {"power", "radius"})
        return PunctualLight(
            layout.LIGHT_POINT, _power(node, "power"), position, direction, _radius(node)
        )
    if type_name == "spot light":
        node.check_keys(common | {"power", "radius", "cutoff angle", "cutoff blur"})
        cutoff = node.number("cutoff angle", 45.0)
        if not 0.0 < cutoff <= 180.0:
            node.child("cutoff angle").fail("cutoff angle must be in (0, 180] degrees")
        blur = node.number("cutoff blur", 0.0)
        if not 0.0 <= blur <= 1.0:
            node.child("cutoff blur").fail("cutoff blur must be in [0, 1]")
        return PunctualLight(
            layout.LIGHT_SPOT,
            _power(node, "power"),
            position,
            direction,
            _radius(node),
            cos_cutoff=math.cos(math.radians(cutoff)),
            blur=blur,
        )
    node.check_keys(common | {"irradiance", "angle"})
    angle = node.number("angle", 0.0)
    if not 0.0 <= angle < 90.0:
        node.child("angle").fail("angle (the half-angle of the sun's disk) must be in [0, 90) degrees")
    return PunctualLight(
        layout.LIGHT_SUN, _power(node, "irradiance"), position, direction, angle_degrees=angle
    )


def _power(node: Node, key: str) -> np.ndarray:
    value = node.color(key, 1.0)
    if np.any(value < 0):
        node.child(key).fail(f"{key} must be >= 0")
    return value


def _radius(node: Node) -> float:
    r = node.number("radius", 0.0)
    if r < 0:
        node.child("radius").fail("radius must be >= 0")
    return r


def luminance(c: np.ndarray) -> float:
    return float(0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2])


def light_record(light: PunctualLight, primitive: int, scene_radius: float) -> tuple[np.void, float]:
    """The device record of a point/spot/sun light and its power for light selection."""
    r = np.zeros(1, dtype=layout.LIGHT)[0]
    r["type"] = light.type
    r["primitive"] = primitive
    r["position"] = light.position
    r["direction"] = light.direction
    r["radius"] = light.radius
    if light.type == layout.LIGHT_SUN:
        half = math.radians(light.angle_degrees)
        one_minus_cos = 2.0 * math.sin(half / 2.0) ** 2
        r["one_minus_cos_angle"] = one_minus_cos
        r["cos_angle"] = 1.0 - one_minus_cos
        r["radiance"] = light.power if half == 0.0 else light.power / (math.pi * math.sin(half) ** 2)
        return r, luminance(light.power) * math.pi * scene_radius**2
    r["radiance"] = light.sphere_radiance if primitive >= 0 else light.power / (4.0 * math.pi)
    power = luminance(light.power)
    if light.type == layout.LIGHT_SPOT:
        r["cos_cutoff"] = light.cos_cutoff
        r["blur_width"] = (1.0 - light.cos_cutoff) * light.blur
        power *= max((1.0 - light.cos_cutoff) / 2.0, 1e-9)  # the fraction of directions lit
    return r, power


def area_light_record(kind: int, primitive: int, radiance: np.ndarray, area: float) -> tuple[np.void, float]:
    r = np.zeros(1, dtype=layout.LIGHT)[0]
    r["type"] = kind
    r["primitive"] = primitive
    r["radiance"] = radiance
    return r, luminance(radiance) * math.pi * area


def alias_table(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vose's alias method: (probability, alias, pmf) for sampling proportional to weights."""
    n = len(weights)
    w = np.asarray(weights, dtype=np.float64)
    if n == 0:
        return np.ones(1, np.float32), np.zeros(1, np.int32), np.zeros(0)
    w = np.where(np.isfinite(w) & (w > 0), w, 0.0)
    total = w.sum()
    pmf = w / total if total > 0 else np.full(n, 1.0 / n)
    scaled = pmf * n
    prob = np.ones(n)
    alias = np.arange(n)
    small = [i for i in range(n) if scaled[i] < 1.0]
    large = [i for i in range(n) if scaled[i] >= 1.0]
    while small and large:
        s, g = small.pop(), large.pop()
        prob[s] = scaled[s]
        alias[s] = g
        scaled[g] = scaled[g] + scaled[s] - 1.0
        (small if scaled[g] < 1.0 else large).append(g)
    return prob.astype(np.float32), alias.astype(np.int32), pmf
