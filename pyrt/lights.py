"""Lights (device half: kernels/lights.cl).

Surfaces with an ``emission`` material are area lights (quads, disks, spheres, triangles and
meshes, one light per emissive triangle). Blender's lights, keys as its darts exporter writes
them, with the physics fixed in shared/scene-format.md:

- ``point light``: ``power`` (W, color), ``radius`` (0 = a point), ``transform``. Intensity is
  power / (4 pi); with a radius it is a sphere of radiance power / (4 pi^2 r^2).
- ``spot light``: ``power``, ``radius``, ``cutoff angle`` (half-angle, degrees, default 45),
  ``cutoff blur`` (Blender's spot blend in [0, 1]), ``transform`` (the axis is local -z). With
  a radius it is the point light's sphere, its falloff evaluated per point of the sphere, as
  Cycles 4/5 do: a point y of it sends its radiance times the falloff of the direction from y
  to the shaded point (kernels/lights.cl, emission_scale), for light samples and for BSDF rays
  that hit the sphere alike.
- ``sun light`` (alias ``directional light``): ``irradiance`` (W/m^2), ``angle`` (half-angle of
  the disk, degrees), ``transform`` (light travels along local -z).

A light is picked in proportion to its power with an alias table (Vose's method): O(1) per
sample, whatever the light count. A spot's power for that is its power times the fraction of
directions its cone lights, (1 - cos(cutoff)) / 2, with or without a radius (the sphere's blur
of the edge is left out: the selection only changes the noise, not the expectation).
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
        node.child("angle").fail(
            "angle (the half-angle of the sun's disk) must be in [0, 90) degrees"
        )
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


def light_record(
    light: PunctualLight, primitive: int, scene_radius: float
) -> tuple[np.void, float]:
    """The device record of a point/spot/sun light and its power for light selection.

    ``primitive`` is the emissive sphere of a point or spot light with a radius (else -1)."""
    r = np.zeros(1, dtype=layout.LIGHT)[0]
    r["type"] = light.type
    r["primitive"] = primitive
    r["position"] = light.position
    r["direction"] = light.direction
    r["radius"] = light.radius
    if light.type == layout.LIGHT_SUN:
        half = math.radians(light.angle_degrees)
        one_minus_cos = 2.0 * math.sin(half / 2.0) ** 2  # exact for tiny suns, unlike 1 - cos
        r["one_minus_cos_angle"] = one_minus_cos
        r["cos_angle"] = 1.0 - one_minus_cos
        # a disk of half-angle a and radiance L gives E = L pi sin^2(a) on a facing surface
        r["radiance"] = (
            light.power if half == 0.0 else light.power / (math.pi * math.sin(half) ** 2)
        )
        # the power a sun delivers into the scene's bounding sphere
        return r, luminance(light.power) * math.pi * scene_radius**2
    r["radiance"] = light.sphere_radiance if primitive >= 0 else light.power / (4.0 * math.pi)
    power = luminance(light.power)
    if light.type == layout.LIGHT_SPOT:
        one_minus_cos = 1.0 - light.cos_cutoff  # float64: exact enough for a 0.1 degree cone
        r["cos_cutoff"] = light.cos_cutoff
        r["one_minus_cos_angle"] = one_minus_cos
        r["blur_width"] = one_minus_cos * light.blur
        power *= max(one_minus_cos / 2.0, 1e-9)  # the fraction of directions it lights
    return r, power


def point_light_records(
    lights: list[PunctualLight], primitives: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """light_record of many point and spot lights at once (no per-light numpy calls: 1e5
    lights in a few tens of milliseconds), with the same float64 arithmetic, so the same
    records and powers bit for bit. ``primitives``: each one's emissive sphere, or -1."""
    n = len(lights)
    records = np.zeros(n, dtype=layout.LIGHT)
    if n == 0:
        return records, np.zeros(0)
    power = np.array([light.power for light in lights], dtype=np.float64).reshape(n, 3)
    radius = np.array([light.radius for light in lights], dtype=np.float64)
    kind = np.array([light.type for light in lights], dtype=np.int32)
    records["type"] = kind
    records["primitive"] = primitives
    records["position"] = np.array([light.position for light in lights], np.float64).reshape(n, 3)
    records["direction"] = np.array([light.direction for light in lights], np.float64).reshape(n, 3)
    records["radius"] = radius
    sphere = np.asarray(primitives) >= 0
    with np.errstate(divide="ignore", invalid="ignore"):
        sphere_radiance = power / (4.0 * math.pi**2 * radius**2)[:, None]
    records["radiance"] = np.where(sphere[:, None], sphere_radiance, power / (4.0 * math.pi))
    selection = 0.2126 * power[:, 0] + 0.7152 * power[:, 1] + 0.0722 * power[:, 2]
    spot = np.flatnonzero(kind == layout.LIGHT_SPOT)
    if len(spot):
        cos_cutoff = np.array([lights[i].cos_cutoff for i in spot], dtype=np.float64)
        blur = np.array([lights[i].blur for i in spot], dtype=np.float64)
        one_minus_cos = 1.0 - cos_cutoff
        records["cos_cutoff"][spot] = cos_cutoff
        records["one_minus_cos_angle"][spot] = one_minus_cos
        records["blur_width"][spot] = one_minus_cos * blur
        selection[spot] *= np.maximum(one_minus_cos / 2.0, 1e-9)
    return records, selection


def area_light_record(
    kind: int, primitive: int, radiance: np.ndarray, area: float
) -> tuple[np.void, float]:
    r = np.zeros(1, dtype=layout.LIGHT)[0]
    r["type"] = kind
    r["primitive"] = primitive
    r["radiance"] = radiance
    return r, luminance(radiance) * math.pi * area


def alias_table(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Walker's alias table for sampling in proportion to ``weights``: (probability, alias, pmf).

    Cell i of n keeps item i with probability[i] and gives the rest to alias[i]. Built without
    a Python loop (1e6 lights in well under a second): with scaled = n pmf, the "small" items
    (scaled < 1) need d = 1 - scaled from the "large" ones, which can give e = scaled - 1. Lay
    the deficits end to end (ends D) and the excesses too (ends E). Large j serves every small
    whose deficit starts in [E[j-1], E[j]); it has then given S[j] - E[j] >= 0 more than its
    excess, where S[j] is the first deficit end >= E[j], so it becomes a cell of its own with
    probability 1 - (S[j] - E[j]), whose alias is large j + 1 (which serves that overflow
    first). This is the order Vose's method visits the items in, in closed form."""
    w = np.asarray(weights, dtype=np.float64).ravel()
    n = len(w)
    if n == 0:
        return np.ones(1, np.float32), np.zeros(1, np.int32), np.zeros(0)
    w = np.where(np.isfinite(w) & (w > 0), w, 0.0)
    total = w.sum()
    pmf = w / total if total > 0 else np.full(n, 1.0 / n)
    scaled = pmf * n
    prob = np.ones(n)
    alias = np.arange(n)
    small = np.flatnonzero(scaled < 1.0)
    large = np.flatnonzero(scaled > 1.0)
    if len(small) and len(large):
        deficit_end = np.cumsum(1.0 - scaled[small])
        excess_end = np.cumsum(scaled[large] - 1.0)
        deficit_start = deficit_end - (1.0 - scaled[small])
        server = np.minimum(
            np.searchsorted(excess_end, deficit_start, side="right"), len(large) - 1
        )
        prob[small] = scaled[small]
        alias[small] = large[server]
        first_end = np.minimum(
            np.searchsorted(deficit_end, excess_end, side="left"), len(small) - 1
        )
        overflow = np.maximum(deficit_end[first_end] - excess_end, 0.0)
        prob[large[:-1]] = np.clip(1.0 - overflow[:-1], 0.0, 1.0)
        alias[large[:-1]] = large[1:]
    return prob.astype(np.float32), alias.astype(np.int32), pmf


def alias_table_pmf(probability: np.ndarray, alias: np.ndarray) -> np.ndarray:
    """The distribution an alias table samples: cell i gives probability[i] / n to item i and
    the rest to alias[i] (to check a table against the pmf it was built for)."""
    n = len(probability)
    p = np.asarray(probability, dtype=np.float64)
    return (p + np.bincount(alias, weights=1.0 - p, minlength=n)) / n
