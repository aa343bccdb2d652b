"""Participating media (device half: kernels/media.cl, integrator: kernels/volpath.cl).

The ``media`` list of a scene holds named media; a material's ``interior medium`` names the
medium inside the closed surface that uses it, the camera's ``medium`` the medium around the
camera (the world medium, outside every closed surface). By ``"type"``:

- ``homogeneous``: ``albedo`` (sigma_s / sigma_t of the real part, color in [0, 1], default
  0.5), ``total`` (sigma_t per scene unit, color >= 0, default 1), ``real fraction`` (in [0, 1],
  default 1: the rest of ``total`` is null scattering, which the integrator samples as null
  collisions), ``phase function`` (``{"type": "isotropic"}`` or ``{"type": "hg", "g": g}``
  with g in (-1, 1); default isotropic).
- ``nanovdb`` as darts' Blender exporter writes a Principled Volume: ``density`` d >= 0,
  ``sigma_s`` and ``sigma_a`` (colors >= 0), ``phase function``: on a mesh (no grid file) the
  homogeneous medium sigma_s = d sigma_s, sigma_a = d sigma_a, as Blender renders it. A grid
  file (``filename``) is an error: heterogeneous media are not supported. ``gridname`` (the
  density attribute's name) and ``transform`` are accepted and have nothing to do without one.

Blender's Volume Scatter node is written by the exporter as ``albedo`` = its color and
``total`` = its density, which pyrt reads with darts' meaning; Cycles renders that node as
sigma_s = color x density with no absorption (README, "Participating media").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import layout
from .jsonpath import Node

MEDIUM_TYPES = ("homogeneous", "nanovdb")
PHASE_TYPES = ("isotropic", "hg", "henyey-greenstein")
MAX_COEFFICIENT = 1e30  # per scene unit, as the JSON numbers themselves (pyrt/jsonpath.py)


@dataclass
class Medium:
    name: str
    sigma_a: np.ndarray  # absorption, per scene unit (RGB)
    sigma_s: np.ndarray  # scattering
    sigma_n: np.ndarray  # null scattering (the part of "total" that is not real)
    g: float = 0.0  # Henyey-Greenstein asymmetry; 0 = isotropic

    @property
    def sigma_t(self) -> np.ndarray:
        """The real extinction sigma_a + sigma_s."""
        return self.sigma_a + self.sigma_s

    @property
    def is_chromatic(self) -> bool:
        majorant = self.sigma_t + self.sigma_n
        return bool(np.ptp(majorant) > 0 or np.ptp(self.sigma_s) > 0)


def _color(node: Node, key: str, default: float, hi: float | None = None) -> np.ndarray:
    c = node.color(key, default)
    if np.any(c < 0):
        node.child(key).fail(f"'{key}' must be >= 0 (got {_fmt(c)})")
    if hi is not None and np.any(c > hi):
        node.child(key).fail(f"'{key}' must be in [0, {hi:g}] (got {_fmt(c)})")
    return c


def _fmt(c: np.ndarray) -> str:
    return ", ".join(f"{x:g}" for x in np.atleast_1d(c))


def parse_phase(node: Node | None) -> float:
    """The Henyey-Greenstein g of a ``phase function`` object (0 for isotropic)."""
    if node is None:
        return 0.0
    type_name = node.string("type")
    if type_name not in PHASE_TYPES:
        node.child("type").fail(f"unknown phase function '{type_name}' (supported: isotropic, hg)")
    if type_name == "isotropic":
        node.check_keys({"type"})
        return 0.0
    node.check_keys({"type", "g"})
    g = node.number("g", 0.0)
    # the device stores g in float32, where 1 - 3e-8 is already 1 (a singular lobe)
    if not -1.0 < float(np.float32(g)) < 1.0:
        rounded = " (+-1 in float32)" if -1.0 < g < 1.0 else ""
        node.child("g").fail(f"g must be in (-1, 1) (got {g:.9g}{rounded})")
    return g


def parse_medium(node: Node, name: str | None = None) -> Medium:
    if name is None:
        name = node.string("name", "")
    type_name = node.string("type")
    if type_name not in MEDIUM_TYPES:
        node.child("type").fail(
            f"unknown medium type '{type_name}' (supported: {', '.join(MEDIUM_TYPES)})"
        )
    g = parse_phase(node.get("phase function"))
    if type_name == "homogeneous":
        node.check_keys({"type", "name", "albedo", "total", "real fraction", "phase function"})
        albedo = _color(node, "albedo", 0.5, hi=1.0)
        total = _color(node, "total", 1.0)
        real = node.number("real fraction", 1.0)
        if not 0.0 <= real <= 1.0:
            node.child("real fraction").fail(f"real fraction must be in [0, 1] (got {real:g})")
        sigma_real = total * real
        return Medium(name, sigma_real * (1.0 - albedo), sigma_real * albedo, total - sigma_real, g)
    node.check_keys(
        {
            "type",
            "name",
            "density",
            "sigma_s",
            "sigma_a",
            "phase function",
            "gridname",
            "filename",
            "transform",
        }
    )
    if node.has("filename"):
        node.child("filename").fail(
            "a nanovdb medium with a grid file is heterogeneous, which pyrt does not support "
            "(without 'filename' it is the homogeneous medium density x sigma)"
        )
    density = node.number("density", 1.0)
    if density < 0.0:
        node.child("density").fail(f"density must be >= 0 (got {density:g})")
    sigma_s = _color(node, "sigma_s", 1.0) * density
    sigma_a = _color(node, "sigma_a", 0.0) * density
    if np.any(sigma_s + sigma_a > MAX_COEFFICIENT):  # beyond float32 (inf) on the device
        (node.get("density") or node).fail(
            f"density x (sigma_s + sigma_a) is {_fmt(sigma_s + sigma_a)} per unit, beyond the "
            f"supported {MAX_COEFFICIENT:g}"
        )
    return Medium(name, sigma_a, sigma_s, np.zeros(3), g)


def medium_records(media: list[Medium]) -> np.ndarray:
    out = np.zeros(max(len(media), 1), dtype=layout.MEDIUM)
    for i, m in enumerate(media):
        out[i]["sigma_s"] = m.sigma_s
        out[i]["sigma_a"] = m.sigma_a
        out[i]["sigma_maj"] = m.sigma_t + m.sigma_n
        out[i]["g"] = m.g
        out[i]["scatters"] = 1 if np.any(m.sigma_s > 0) else 0
        out[i]["has_null"] = 1 if np.any(m.sigma_n > 0) else 0
    return out
