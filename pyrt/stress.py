"""The numerical stability stress matrix (issue 15): stiff and extreme scenes, each checked.

The grid is data: ``CASES``, one ``Case`` per scene, each naming its group (conductors,
dielectrics, media, textures, lights, geometry, sampling), its parameters, and the check it is
held to:

- ``closed form``: a per-pixel expectation computed here in float64 (numpy) from the camera's
  own rays (``FlatScene.camera``) averaged over the pixel's box filter: Fresnel terms, a
  quadrature of the GGX microfacet albedo, transmittance exp(-sigma d), irradiance of point,
  spot, sun and polygon lights, texel values, sRGB decoding, a checker's mean. Its own error
  (the pixel average with 2s x 2s points against s x s, the quadrature with 2n against n
  nodes, float32's resolution where a case depends on it) is an explicit slack, stated per
  case.
- ``furnace``: the closed form 1 of an albedo-1 scene under a uniform background of radiance 1.
- ``neighbour``: a well-conditioned scene with the same expected image (the same medium in
  null-collision form, the scene at scale 1 or at the origin, the mirror limit, a 1x1 image's
  texel as a plain colour), rendered with an independent seed.
- ``mitsuba``: Mitsuba 3 renders of the exported scene (pyrt.compare), K seeds.
- ``unsupported``: a feature pyrt lacks; the check is that loading fails with one line.

Every rendered case reports its dropped NaN/Inf samples (``RenderStats.dropped_samples``, which
must be 0), an energy bound where one is known (block means at most the bound), and the
agreement: image blocks (``blocks`` x ``blocks``) and the whole image, per channel, with

    |mean - reference| - slack <= z * sqrt(var_mean + var_ref + (1e-5 |reference|)^2),

var_mean from the render's Welford variance of the mean (``RenderResult.variance_of_mean``),
var_ref the neighbour's or Mitsuba's (0 for a closed form), 1e-5 relative for float32
accumulation, and z the two-sided normal quantile at the Sidak-corrected level that makes a
correct renderer fail one case with probability ALPHA = 1e-3 (normal approximation of block
means; seeds are fixed, so the results repeat). Where every sample is known to lie in an
interval of width B (``Case.sample_range``: an albedo-1 furnace's weights in [0, 1], a floor
lit by delta lights), the bound is instead the empirical Bernstein bound of each estimate
(``bernstein``), which stays valid for skewed samples: a nearly smooth GGX lobe's rare
zero-weight samples, two-valued pixels on a shadow's or a cone's edge whose 16 samples often
agree, where a normal bound from the sample variance fails correct renders. The runner
records render time (the sample passes, ``RenderStats.seconds``, and the whole case's wall
time) and peak host memory: the
tracemalloc peak of the case (Python and numpy allocations: scene, flattening, BVH, results;
not PoCL's own buffers) and the growth of the process's ru_maxrss high-water mark.

``pyrt stress`` (pyrt/stress_cli.py) runs it; ``--markdown docs/stress.md`` writes the table.
"""

from __future__ import annotations

import math
import os
import resource
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from statistics import NormalDist

import numpy as np

from .errors import SceneError
from .jsonpath import Node
from .scene import Scene, parse_scene
from .stress_cli import GROUPS

ALPHA = 1e-3  # chance that a correct renderer fails one case (normal approximation)
ROUNDING = 1e-5  # relative float32 accumulation error allowed on every block mean
# The define that breaks the estimator for the negative control (kernels/bsdf.cl): never set
# by pyrt/flatten.py, only passed by run_case(..., extra_flags=...) from the tests.
BROKEN_BSDF_WEIGHT = "TEST_BROKEN_BSDF_WEIGHT"


# ---- the camera's rays and pixel averages ---------------------------------------------------


def camera_rays(camera: np.ndarray, sub: int) -> tuple[np.ndarray, np.ndarray]:
    """Origin (3,) and unit directions (H, W, sub*sub, 3) of a pinhole camera (FlatScene.camera)
    through sub x sub midpoints of each pixel, as kernels/camera.cl maps pixels to rays."""
    c = camera[0]
    w, h = int(c["width"]), int(c["height"])
    t, aspect = float(c["tan_half_fov"]), float(c["aspect"])
    offsets = (np.arange(sub) + 0.5) / sub
    px = (np.arange(w)[:, None] + offsets[None, :]).ravel()  # (w * sub,)
    py = (np.arange(h)[:, None] + offsets[None, :]).ravel()
    sx = (2.0 * px / w - 1.0) * t * aspect
    sy = (1.0 - 2.0 * py / h) * t
    right, up, fwd = (np.asarray(c[k], np.float64) for k in ("right", "up", "forward"))
    gx, gy = np.meshgrid(sx, sy)  # (h * sub, w * sub)
    d = gx[..., None] * right + gy[..., None] * up + fwd
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d = d.reshape(h, sub, w, sub, 3).transpose(0, 2, 1, 3, 4).reshape(h, w, sub * sub, 3)
    return np.asarray(c["origin"], np.float64), d


RayFn = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (origin (3,), dirs (N, 3)) -> (N, 3)


def pixel_average(camera: np.ndarray, fn: RayFn, sub: int) -> tuple[np.ndarray, np.ndarray]:
    """The box-filtered pixel values of a radiance function of camera rays, with 2 sub x 2 sub
    points per pixel, and their error estimate |value(2 sub) - value(sub)|."""
    out = []
    for s in (sub, 2 * sub):
        o, d = camera_rays(camera, s)
        h, w = d.shape[:2]
        values = np.asarray(fn(o, d.reshape(-1, 3)), np.float64).reshape(h, w, s * s, -1)
        out.append(np.broadcast_to(values.mean(axis=2), (h, w, 3)))
    return out[1].copy(), np.abs(out[1] - out[0])


# ---- closed forms ---------------------------------------------------------------------------


def fresnel_dielectric(cos_i: np.ndarray, eta: float) -> np.ndarray:
    """Unpolarized Fresnel reflectance; eta = n_t / n_i; 1 under total internal reflection."""
    cos_i = np.clip(np.abs(cos_i), 0.0, 1.0)
    sin2_t = (1.0 - cos_i**2) / eta**2
    cos_t = np.sqrt(np.maximum(1.0 - sin2_t, 0.0))
    rs = (cos_i - eta * cos_t) / np.maximum(cos_i + eta * cos_t, 1e-300)
    rp = (eta * cos_i - cos_t) / np.maximum(eta * cos_i + cos_t, 1e-300)
    return np.where(sin2_t >= 1.0, 1.0, 0.5 * (rs**2 + rp**2))


def fresnel_conductor(cos_i: np.ndarray, eta, k) -> np.ndarray:
    """Unpolarized reflectance of the complex index n = eta + i k, (..., 3) per channel."""
    c = np.clip(np.abs(cos_i), 0.0, 1.0)[..., None].astype(np.complex128)
    n = np.asarray(eta, np.float64) + 1j * np.asarray(k, np.float64)
    gray = n.ndim == 0 or bool(np.all(n == n.ravel()[0]))  # one index: compute one channel
    if gray:
        n = n.ravel()[0]
    cos_t = np.sqrt(1.0 - (1.0 - c**2) / n**2)
    rs = (c - n * cos_t) / (c + n * cos_t)
    rp = (n * c - cos_t) / (n * c + cos_t)
    f = 0.5 * (np.abs(rs) ** 2 + np.abs(rp) ** 2)
    return np.repeat(f, 3, axis=-1) if gray else f


def _ggx_lambda(w: np.ndarray, ax: float, ay: float) -> np.ndarray:
    z2 = np.maximum(w[..., 2] ** 2, 1e-300)
    t2 = (ax**2 * w[..., 0] ** 2 + ay**2 * w[..., 1] ** 2) / z2
    return 0.5 * (np.sqrt(1.0 + t2) - 1.0)


def microfacet_albedo(
    wo: np.ndarray,
    ax: float,
    ay: float,
    lobes: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    nodes: int,
) -> np.ndarray:
    """E over visible GGX normals m of lobes(wo, m, wo.m) (N, M, 3): the expected sample weight
    of a microfacet BSDF whose weight for the sampled m is that, for unit wo (N, 3), wo_z > 0,
    in the local frame (x: the alpha u tangent). With the weights' G2 / G1 (kernels/
    rough_dielectric.cl, conductor.cl) G1 cancels against D_wo's, so ``lobes`` returns F G2.
    Integrated over m with slopes (ax r cos phi,
    ay r sin phi), r = tan u: D(m) cos(theta_m) dm = sin u cos u du dphi / pi, so the GGX lobe
    is resolved at every alpha; Gauss-Legendre with ``nodes`` points in u and in phi."""
    x, wx = np.polynomial.legendre.leggauss(nodes)
    u, wu = 0.25 * np.pi * (x + 1.0), 0.25 * np.pi * wx
    phi, wphi = np.pi * (x + 1.0), np.pi * wx
    uu, pp = np.meshgrid(u, phi, indexing="ij")
    weight = (np.outer(wu, wphi) * np.sin(uu) * np.cos(uu) / np.pi).ravel()  # (M,)
    r = np.tan(uu).ravel()
    sx, sy = ax * r * np.cos(pp).ravel(), ay * r * np.sin(pp).ravel()
    m = np.stack([-sx, -sy, np.ones_like(sx)], axis=-1)
    m /= np.linalg.norm(m, axis=-1, keepdims=True)  # (M, 3)
    out = np.empty((len(wo), 3))
    for start in range(0, len(wo), 64):
        w = wo[start : start + 64]
        # D_wo(m) dm = G1(wo) (wo.m) D(m) dm / wo_z; the lobes' weights carry G2 / G1
        proj = w[:, None, 2] - w[:, None, 0] * sx[None] - w[:, None, 1] * sy[None]  # wo.m / m_z
        dot = np.einsum("nk,mk->nm", w, m)
        visible = np.maximum(proj, 0.0) / w[:, None, 2]
        value = lobes(w[:, None, :], m[None, :, :], dot)  # (n, M, 3): F G2 per lobe
        out[start : start + 64] = np.einsum("nm,nmc,m->nc", visible, value, weight)
    return out


def _g2(wo: np.ndarray, wi: np.ndarray, ax: float, ay: float) -> np.ndarray:
    """Height-correlated Smith G2 = 1 / (1 + Lambda(wo) + Lambda(wi)) (kernels/microfacet.h),
    divided by G1(wo) = 1 / (1 + Lambda(wo)) in microfacet_albedo."""
    return 1.0 / (1.0 + _ggx_lambda(wo, ax, ay) + _ggx_lambda(wi, ax, ay))


def conductor_lobes(ax: float, ay: float, eta, k):
    def lobes(wo, m, dot):
        wi = 2.0 * dot[..., None] * m - wo
        g = np.where(wi[..., 2] > 0, _g2(wo, wi, ax, ay), 0.0)
        return g[..., None] * fresnel_conductor(dot, eta, k)

    return lobes


def dielectric_lobes(ax: float, ay: float, eta: float):
    """Reflection with probability F(wo.m), refraction (weight times 1 / eta^2, the radiance
    scale) otherwise; eta = n_t / n_o in the frame where wo is on top."""

    def lobes(wo, m, dot):
        f = fresnel_dielectric(dot, eta)
        wr = 2.0 * dot[..., None] * m - wo
        g_r = np.where(wr[..., 2] > 0, _g2(wo, wr, ax, ay), 0.0)
        sin2_t = (1.0 - dot**2) / eta**2
        cos_t = np.sqrt(np.maximum(1.0 - sin2_t, 0.0))
        wt = -wo / eta + (dot / eta - cos_t)[..., None] * m
        g_t = np.where((wt[..., 2] < 0) & (sin2_t < 1.0), _g2(wo, wt, ax, ay), 0.0)
        return np.repeat((f * g_r + (1.0 - f) * g_t / eta**2)[..., None], 3, axis=-1)

    return lobes


def rect_hit(o: np.ndarray, d: np.ndarray, z: float, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Where rays o + t d cross the plane z = const inside |x|, |y| <= half: (mask, points)."""
    dz = np.where(np.abs(d[:, 2]) > 1e-300, d[:, 2], 1e-300)
    t = (z - o[2]) / dz
    p = o + t[:, None] * d
    hit = (t > 0) & (np.abs(p[:, 0]) <= half) & (np.abs(p[:, 1]) <= half)
    return hit, p


def sphere_chord(o: np.ndarray, d: np.ndarray, centre, radius: float) -> np.ndarray:
    oc = o - np.asarray(centre, np.float64)
    b = d @ oc
    disc = b * b - (oc @ oc - radius * radius)
    return np.where(disc > 0, 2.0 * np.sqrt(np.maximum(disc, 0.0)), 0.0)


def polygon_irradiance(p: np.ndarray, corners: np.ndarray, normal=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Irradiance at points p (N, 3) with the given normal from a polygon (K, 3) of unit
    radiance wholly above their horizon (Lambert's formula: half the sum over its edges of
    the angle they subtend times the cosine of their planes with the normal)."""
    n = np.asarray(normal, np.float64)
    v = corners[None, :, :] - p[:, None, :]
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    total = np.zeros(len(p))
    for i in range(len(corners)):
        a, b = v[:, i], v[:, (i + 1) % len(corners)]
        cross = np.cross(a, b)
        length = np.linalg.norm(cross, axis=-1)
        angle = np.arctan2(length, np.sum(a * b, axis=-1))
        total += angle * (cross @ n) / np.maximum(length, 1e-300)
    return 0.5 * np.abs(total)


def smoothstep_falloff(cos_axis: np.ndarray, cutoff_deg: float, blur: float) -> np.ndarray:
    """The spot falloff of kernels/lights.cl (smoothstep over (1 - cos cutoff) blur)."""
    cos_c = math.cos(math.radians(cutoff_deg))
    t = cos_axis - cos_c
    s = (1.0 - cos_c) * blur
    x = np.clip(t / s, 0.0, 1.0) if s > 0 else (t > 0).astype(np.float64)
    return np.where(t <= 0, 0.0, np.where(t >= s, 1.0, x * x * (3.0 - 2.0 * x)))


# ---- the cases ------------------------------------------------------------------------------


@dataclass
class Expectation:
    """A closed form: the expected image, its own error (absolute, per pixel) and what it is."""

    image: np.ndarray
    slack: np.ndarray | float = 0.0


@dataclass
class Case:
    name: str
    group: str
    params: dict
    check: str  # "closed form", "furnace", "neighbour", "mitsuba", "unsupported"
    reference: str  # what it is compared with, in words
    scene: Callable[[Path], dict]  # the scene as a dict (meshes written into the folder)
    spp: int = 16
    seed: int = 0
    ci: bool = True
    blocks: int = 4
    energy_bound: float | None = None
    expected: Callable[[np.ndarray], Expectation] | None = None  # from FlatScene.camera
    neighbour: Callable[[Path], dict] | None = None
    neighbour_spp: int | None = None
    adaptive: dict | None = None  # AdaptiveSettings keywords
    one_sample_variance_spp: int = 0  # 1-spp cases: a render of this many spp gives the variance
    mitsuba_spp: int = 0
    mitsuba_seeds: int = 8
    # where every sample lies in an interval this wide (an albedo-1 furnace's weights in
    # [0, 1]), the bounds are empirical Bernstein bounds, valid for skewed samples
    sample_range: float | None = None
    note: str = ""  # what a failure is known to come from (the table prints it)


@dataclass
class CaseResult:
    name: str
    group: str
    params: dict
    check: str
    reference: str
    passed: bool
    dropped_samples: int = 0
    finite: bool = True
    energy: float | None = None  # the worst (block mean - bound) / allowance (<= 1 passes)
    agreement: float | None = None  # the worst (|difference| - slack) / bound (<= 1 passes)
    bound: str = ""  # the bound's kind: "z 4.27" (normal) or "Bernstein B 1"
    energy_bound: float | None = None
    image_mean: list[float] | None = None
    reference_mean: list[float] | None = None
    spp: int = 0
    resolution: tuple[int, int] = (0, 0)
    render_seconds: float = 0.0
    wall_seconds: float = 0.0
    host_peak_mib: float = 0.0
    rss_growth_mib: float = 0.0
    failures: list[str] = field(default_factory=list)
    error: str = ""  # the one-line load error of an unsupported case
    note: str = ""

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def _camera(eye, at, up=(0, 1, 0), fov=30.0, res=16) -> dict:
    return {
        "transform": {"from": [float(v) for v in eye], "at": [float(v) for v in at],
                      "up": [float(v) for v in up]},
        "vertical fov": fov,
        "resolution": [res, res] if np.isscalar(res) else list(res),
    }  # fmt: skip


# -- conductors and dielectrics: a large quad (normal +z, tangent x) under a uniform sky --------

QUAD_HALF = 500.0


def _view_from(view_deg: float, below: bool = False, distance: float = 3.0) -> tuple:
    """A camera position in the yz plane at view_deg from the quad's normal (below: -z)."""
    t = math.radians(view_deg)
    return (0.0, -distance * math.sin(t), (-1 if below else 1) * distance * math.cos(t))


# Declared in every sky-quad scene and used by none: the conductor and dielectric cases then
# compile one kernel program (the feature flags follow the declared materials), not four.
SURFACE_PALETTE = [
    {"name": "unused conductor", "type": "conductor"},
    {"name": "unused rough conductor", "type": "rough conductor", "alpha": 0.5},
    {"name": "unused dielectric", "type": "dielectric"},
    {"name": "unused rough dielectric", "type": "rough dielectric", "alpha": 0.5},
]


def sky_quad_scene(material: dict, view_deg: float, below=False, fov=10.0, res=16) -> dict:
    return {
        "camera": _camera(_view_from(view_deg, below), (0, 0, 0), up=(1, 0, 0), fov=fov, res=res),
        "background": 1.0,
        "integrator": {"type": "path tracer mats", "max bounces": 4, "russian roulette": False},
        "materials": [{"name": "m", **material}, *SURFACE_PALETTE],
        "surfaces": [{"type": "quad", "size": 2 * QUAD_HALF, "material": "m"}],
    }


def sky_quad_expectation(local_value: Callable[[np.ndarray], np.ndarray], sub=1):
    """The sky-lit quad: rays that hit it give local_value(wo) (wo = -d, world = local frame),
    the others the sky's 1."""

    def expected(camera: np.ndarray) -> Expectation:
        def fn(o, d):
            hit, _ = rect_hit(o, d, 0.0, QUAD_HALF)
            out = np.ones((len(d), 3))
            if hit.any():
                out[hit] = local_value(-d[hit])
            return out

        image, slack = pixel_average(camera, fn, sub)
        return Expectation(image, slack)

    return expected


def microfacet_expectation(make_lobes, ax, ay, nodes=48, flip=False):
    """sky_quad_expectation of a microfacet albedo, plus the quadrature's error (2n against n
    nodes at the pixel centres) in the slack."""

    def local(wo):
        w = wo * np.array([1.0, 1.0, -1.0]) if flip else wo
        return microfacet_albedo(w, ax, ay, make_lobes(), 2 * nodes)

    def local_coarse(wo):
        w = wo * np.array([1.0, 1.0, -1.0]) if flip else wo
        return microfacet_albedo(w, ax, ay, make_lobes(), nodes)

    fine = sky_quad_expectation(local)

    def expected(camera):
        e = fine(camera)
        o, d = camera_rays(camera, 1)
        h, w = d.shape[:2]
        dirs = d.reshape(-1, 3)
        hit, _ = rect_hit(o, dirs, 0.0, QUAD_HALF)
        quad_err = np.zeros((len(dirs), 3))
        if hit.any():
            quad_err[hit] = np.abs(local(-dirs[hit]) - local_coarse(-dirs[hit]))
        return Expectation(e.image, e.slack + quad_err.reshape(h, w, 3))

    return expected


UNIT_F = {"eta": 0.0, "k": 1.0}  # |F| = 1 at every angle: the furnace sees the albedo alone


def _conductor_case(name, params, material, ax, ay, eta, k, view=60.0, ci=True, spp=64):
    return Case(
        name, "conductors", params, "closed form",
        "GGX albedo quadrature (F exact complex Fresnel, height-correlated G2), sky-lit quad",
        lambda _d, m=material, v=view: sky_quad_scene(m, v),
        spp=spp, seed=1, ci=ci, energy_bound=1.0, sample_range=1.0,
        expected=microfacet_expectation(lambda: conductor_lobes(ax, ay, eta, k), ax, ay),
    )  # fmt: skip


def _smooth_conductor_case(name, params, eta, k, ci=True):
    material = {"type": "conductor", "eta": eta, "k": k}
    return Case(
        name, "conductors", params, "closed form", "F(cos) of the complex index, sky-lit quad",
        lambda _d: sky_quad_scene(material, 60.0), spp=4, seed=1, ci=ci, energy_bound=1.0,
        sample_range=1.0,
        expected=sky_quad_expectation(lambda wo: fresnel_conductor(wo[:, 2], eta, k), sub=2),
    )  # fmt: skip


def conductor_cases() -> list[Case]:
    cases = []
    for alpha, ci in ((1e-4, True), (1e-3, False), (1e-2, True), (0.1, False), (0.5, False),
                      (1.0, True)):  # fmt: skip
        material = {"type": "rough conductor", "alpha": alpha, **UNIT_F}
        cases.append(_conductor_case(f"conductor alpha {alpha:g}", {"alpha": alpha, "F": 1},
                                     material, alpha, alpha, 0.0, 1.0, ci=ci))  # fmt: skip
    for au, av, ci in ((1e-3, 1.0, False), (1.0, 1e-3, False)):
        material = {"type": "rough conductor", "alpha u": au, "alpha v": av, **UNIT_F}
        cases.append(_conductor_case(f"conductor anisotropic {au:g}/{av:g}",
                                     {"alpha u": au, "alpha v": av, "F": 1},
                                     material, au, av, 0.0, 1.0, ci=ci))  # fmt: skip
    cases.append(_conductor_case(
        "conductor alpha 0.1 grazing 85", {"alpha": 0.1, "F": 1, "view": 85},
        {"type": "rough conductor", "alpha": 0.1, **UNIT_F}, 0.1, 0.1, 0.0, 1.0, view=85.0,
        ci=False))  # fmt: skip
    for eta, k, ci in ((1.0, 0.0, False), (1.0, 100.0, False), (0.2, 100.0, False)):
        cases.append(
            _smooth_conductor_case(
                f"conductor smooth eta {eta:g} k {k:g}", {"eta": eta, "k": k}, eta, k, ci=ci
            )
        )
    for eta, k, ci in ((1.0, 0.0, False), (1.0, 100.0, True)):
        material = {"type": "rough conductor", "alpha": 0.1, "eta": eta, "k": k}
        cases.append(_conductor_case(f"conductor alpha 0.1 eta {eta:g} k {k:g}",
                                     {"alpha": 0.1, "eta": eta, "k": k},
                                     material, 0.1, 0.1, eta, k, ci=ci))  # fmt: skip
    return cases


def _smooth_dielectric_value(ior: float, below: bool):
    def value(wo):
        cos = np.abs(wo[:, 2])
        if below:  # inside the glass: out into the sky is (n_i / n_t)^2 = ior^2 brighter
            f = fresnel_dielectric(cos, 1.0 / ior)
            return np.repeat((f + (1.0 - f) * ior**2)[:, None], 3, axis=1)
        f = fresnel_dielectric(cos, ior)
        return np.repeat((f + (1.0 - f) / ior**2)[:, None], 3, axis=1)

    return value


def dielectric_cases() -> list[Case]:
    cases = []
    for ior, ci in ((1.0001, True), (1.5, False), (3.0, True)):
        material = {"type": "dielectric", "ior": ior}
        cases.append(Case(
            f"dielectric smooth ior {ior:g}", "dielectrics", {"ior": ior, "view": 45},
            "closed form", "F + (1 - F) / ior^2 (Fresnel), sky-lit quad",
            lambda _d, m=material: sky_quad_scene(m, 45.0), spp=128, seed=2, ci=ci,
            energy_bound=1.0, sample_range=1.0,
            expected=sky_quad_expectation(_smooth_dielectric_value(ior, False), sub=2),
        ))  # fmt: skip
    for ior, alpha, ci in ((1.0001, 0.3, False), (1.5, 0.3, True), (3.0, 0.3, False),
                           (1.5, 1e-3, False)):  # fmt: skip
        material = {"type": "rough dielectric", "ior": ior, "alpha": alpha}
        cases.append(Case(
            f"dielectric rough ior {ior:g} alpha {alpha:g}", "dielectrics",
            {"ior": ior, "alpha": alpha, "view": 45}, "closed form",
            "GGX quadrature: F G2/G1 reflected + (1 - F) G2/G1 / ior^2 refracted, sky-lit quad",
            lambda _d, m=material: sky_quad_scene(m, 45.0), spp=128, seed=2, ci=ci,
            energy_bound=1.0, sample_range=1.0,
            expected=microfacet_expectation(lambda n=ior, a=alpha: dielectric_lobes(a, a, n),
                                            alpha, alpha)))  # fmt: skip
    # total internal reflection: the camera inside the glass (below the quad) at angles
    # through the critical angle (41.8 deg at 1.5; 89.19 deg at 1.0001)
    for ior, view, fov, ci in ((1.5, 45.0, 30.0, True), (1.0001, 88.5, 2.0, False)):
        material = {"type": "dielectric", "ior": ior}
        cases.append(Case(
            f"dielectric TIR ior {ior:g} view {view:g}", "dielectrics",
            {"ior": ior, "view": view, "fov": fov, "side": "inside"}, "closed form",
            "F(1/ior) + (1 - F) ior^2 (TIR: F = 1), quad seen from inside",
            lambda _d, m=material, v=view, f=fov: sky_quad_scene(m, v, below=True, fov=f),
            spp=128, seed=2, ci=ci, energy_bound=ior**2, sample_range=ior**2,
            expected=sky_quad_expectation(_smooth_dielectric_value(ior, True), sub=4)))  # fmt: skip
    material = {"type": "rough dielectric", "ior": 1.5, "alpha": 0.3}
    cases.append(Case(
        "dielectric rough TIR ior 1.5 view 60", "dielectrics",
        {"ior": 1.5, "alpha": 0.3, "view": 60, "side": "inside"}, "closed form",
        "GGX quadrature from inside (eta = 1/ior, refraction times ior^2)",
        lambda _d: sky_quad_scene(material, 60.0, below=True), spp=128, seed=2, ci=False,
        energy_bound=2.25, sample_range=2.25,
        expected=microfacet_expectation(lambda: dielectric_lobes(0.3, 0.3, 1 / 1.5), 0.3, 0.3,
                                        flip=True)))  # fmt: skip
    cases.append(Case(
        "dielectric sphere furnace ior 3", "dielectrics", {"ior": 3.0, "shape": "sphere"},
        "furnace", "1: a lossless glass sphere under a uniform sky (grazing entry at the rim)",
        lambda _d: {
            "camera": _camera((0, 0, 4), (0, 0, 0), fov=30, res=16),
            "background": 1.0,
            "integrator": {"type": "path tracer mats", "max bounces": 256,
                           "russian roulette": False},
            "materials": [{"name": "glass", "type": "dielectric", "ior": 3.0}],
            "surfaces": [{"type": "sphere", "radius": 1.0, "material": "glass"}],
        }, spp=32, seed=2, ci=False, energy_bound=1.0,
        expected=lambda cam: Expectation(np.ones(_shape(cam)))))  # fmt: skip
    return cases


def _shape(camera: np.ndarray) -> tuple[int, int, int]:
    return int(camera[0]["height"]), int(camera[0]["width"]), 3


# -- media ------------------------------------------------------------------------------------


def medium_furnace(medium: dict, res=16, max_bounces=100_000) -> dict:
    """tests/test_media.py's furnace: the medium in a transparent unit sphere, sky 1."""
    return {
        "camera": _camera((0, 0, 4), (0, 0, 0), fov=35, res=res),
        "background": 1,
        "integrator": {"type": "volpath", "max bounces": max_bounces, "russian roulette": False},
        "media": [{"name": "m", **medium}],
        "materials": [{"name": "shell", "type": "transparent", "interior medium": "m"}],
        "surfaces": [{"type": "sphere", "radius": 1, "material": "shell"}],
    }


EMISSION = 2.0


def medium_panel(medium: dict, surfaces=None, res=16, fov=35.0, eye=(0, 0, 4)) -> dict:
    """tests/test_media.py's panel: the medium in front of an emitter of radiance EMISSION."""
    return {
        "camera": _camera(eye, (0, 0, 0), fov=fov, res=res),
        "background": 0,
        "integrator": {"type": "volpath", "max bounces": 64, "russian roulette": False},
        "media": [{"name": "m", **medium}],
        "materials": [
            {"name": "panel", "type": "emission", "color": EMISSION},
            {"name": "shell", "type": "transparent", "interior medium": "m"},
        ],
        "surfaces": [
            {"type": "quad", "size": 20, "material": "panel",
             "transform": {"translate": [0, 0, -3]}},
            *(surfaces or [{"type": "sphere", "radius": 1, "material": "shell"}]),
        ],
    }  # fmt: skip


def absorbing_sphere_expectation(sigma):
    sigma = np.broadcast_to(np.asarray(sigma, np.float64), 3)
    s32 = sigma.astype(np.float32).astype(np.float64)

    def expected(camera):
        def radiance(o, d):
            chord = sphere_chord(o, d, (0, 0, 0), 1.0)[:, None]
            hit, _ = rect_hit(o, d, -3.0, 10.0)
            return hit[:, None] * EMISSION * np.exp(-s32 * chord)

        def float_error(o, d):
            # float32 places the two sphere hits to ~1.2e-7 of |p| <= 4 each: d chord <= 1e-6
            chord = sphere_chord(o, d, (0, 0, 0), 1.0)[:, None]
            hit, _ = rect_hit(o, d, -3.0, 10.0)
            return hit[:, None] * EMISSION * np.exp(-s32 * chord) * s32 * 1e-6 * (chord > 0)

        image, slack = pixel_average(camera, radiance, 4)
        extra, _ = pixel_average(camera, float_error, 2)
        return Expectation(image, slack + extra)

    return expected


def box_obj(path: Path, lo, hi) -> str:
    """A closed box as an OBJ file, wound outwards (12 triangles)."""
    corners = [[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)]
    quads = [(0, 4, 6, 2), (1, 3, 7, 5), (0, 1, 5, 4), (2, 6, 7, 3), (0, 2, 3, 1), (4, 5, 7, 6)]
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in corners]
    for a, b, c, e in quads:
        lines += [f"f {a + 1} {b + 1} {c + 1}", f"f {a + 1} {c + 1} {e + 1}"]
    path.write_text("\n".join(lines) + "\n")
    return path.name


def _thin_slab_scene(directory: Path) -> dict:
    name = box_obj(directory / "slab.obj", (-2, -2, -0.5e-4), (2, 2, 0.5e-4))
    medium = {"type": "homogeneous", "albedo": 0, "total": 1e4}
    return medium_panel(medium, [{"type": "mesh", "filename": name, "material": "shell"}],
                        fov=20, eye=(0, 0, 3))  # fmt: skip


def _thin_slab_expectation(camera):
    sigma, d_true = 1e4, float(np.float32(0.5e-4)) * 2

    def radiance(o, d):
        return EMISSION * np.exp(-sigma * d_true / np.abs(d[:, 2:3])) * np.ones(3)

    def float_error(o, d):  # tests/test_media.py's bound: 8 float32 roundings of |p| along 1/cos
        cos = np.abs(d[:, 2:3])
        p = np.abs(o[:2] + d[:, :2] * (o[2] / cos)).max(axis=-1, keepdims=True)
        return radiance(o, d) * sigma * 8 * 1.2e-7 * np.maximum(p, 1e-4) / cos

    image, slack = pixel_average(camera, radiance, 2)
    extra, _ = pixel_average(camera, float_error, 1)
    return Expectation(image, slack + extra)


def _furnace_one(camera):
    return Expectation(np.ones(_shape(camera)))


def media_cases() -> list[Case]:
    cases = []
    for total, g, ci in (
        (1e-6, 0.0, True),
        (1e-3, 0.0, False),
        (1.0, 0.0, False),
        (10.0, 0.0, False),
        (1.0, 0.999, True),
        (1.0, -0.999, False),
    ):
        medium = {"type": "homogeneous", "albedo": 1, "total": total}
        if g:
            medium["phase function"] = {"type": "hg", "g": g}
        cases.append(Case(
            f"medium furnace sigma {total:g} g {g:g}", "media", {"sigma_t": total, "albedo": 1,
                                                                "g": g},
            "furnace", "1: albedo-1 medium in a transparent sphere under a uniform sky",
            lambda _d, m=medium: medium_furnace(m), spp=16, seed=3, ci=ci, energy_bound=1.0,
            expected=_furnace_one))  # fmt: skip
    chroma = {"type": "homogeneous", "albedo": 1, "total": [1e-3, 0.1, 10.0]}
    cases.append(Case(
        "medium furnace chromatic 1e4", "media", {"sigma_t": [1e-3, 0.1, 10.0], "albedo": 1},
        "furnace", "1 per channel (spectral MIS), albedo-1 medium in a transparent sphere",
        lambda _d: medium_furnace(chroma), spp=64, seed=3, ci=False, energy_bound=1.0,
        expected=_furnace_one))  # fmt: skip
    null = {"type": "homogeneous", "albedo": 1, "total": 1000.0, "real fraction": 0.001}
    cases.append(Case(
        "medium furnace null fraction 0.999", "media",
        {"sigma_t": 1000, "real fraction": 0.001, "albedo": 1},
        "furnace", "1: real sigma 1 in 1000 of null collisions, transparent sphere, sky 1",
        lambda _d: medium_furnace(null), spp=16, seed=3, ci=False, energy_bound=1.0,
        expected=_furnace_one))  # fmt: skip
    for total, ci in ((1e-6, False), (1e5, False), ([1e-2, 1.0, 1e2], True)):
        medium = {"type": "homogeneous", "albedo": 0, "total": total}
        label = "chromatic 1e4" if isinstance(total, list) else f"{total:g}"
        cases.append(Case(
            f"medium absorbing sigma {label}", "media", {"sigma_t": total, "albedo": 0},
            "closed form", "E exp(-sigma chord) in front of an emitter (sphere chords)",
            lambda _d, m=medium: medium_panel(m), spp=16, seed=3, ci=ci,
            energy_bound=EMISSION, expected=absorbing_sphere_expectation(total)))  # fmt: skip
    null_abs = {"type": "homogeneous", "albedo": 0, "total": 1000.0, "real fraction": 0.001}
    cases.append(Case(
        "medium absorbing null fraction 0.999", "media",
        {"sigma_t": 1000, "real fraction": 0.001, "albedo": 0}, "closed form",
        "E exp(-1 chord): ratio tracking through 999 parts null",
        lambda _d: medium_panel(null_abs), spp=16, seed=3, ci=False, energy_bound=EMISSION,
        expected=absorbing_sphere_expectation(1.0)))  # fmt: skip
    cases.append(Case(
        "medium 1e-4 thick slab", "media", {"thickness": 1e-4, "sigma_t": 1e4, "albedo": 0},
        "closed form", "E exp(-sigma d / |cos|) through a box 1e-4 thick",
        _thin_slab_scene, spp=16, seed=3, ci=True, energy_bound=EMISSION,
        expected=_thin_slab_expectation))  # fmt: skip
    for total, albedo, g, ci in ((1e5, 0.9999, 0.0, False), (1.0, 0.5, 0.0, True),
                                 (1.0, 0.9999, 0.7, False)):  # fmt: skip
        medium = {"type": "homogeneous", "albedo": albedo, "total": total}
        twin = {"type": "homogeneous", "albedo": albedo, "total": 2 * total, "real fraction": 0.5}
        if g:
            medium["phase function"] = twin["phase function"] = {"type": "hg", "g": g}
        bounces = 1000 if total > 1e3 else 100_000
        cases.append(Case(
            f"medium sigma {total:g} albedo {albedo:g}", "media",
            {"sigma_t": total, "albedo": albedo, "g": g}, "neighbour",
            "the same medium as total 2 sigma_t with real fraction 0.5 (null collisions)",
            lambda _d, m=medium, b=bounces: medium_furnace(m, max_bounces=b),
            spp=32, seed=3, ci=ci, energy_bound=1.0,
            neighbour=lambda _d, m=twin, b=bounces: medium_furnace(m, max_bounces=b),
            neighbour_spp=32))  # fmt: skip
    for eye_x, ci in ((-4.0, True), (4.0, False)):
        first = "A" if eye_x < 0 else "B"
        cases.append(Case(
            f"media coincident boxes, {first} first", "media",
            {"sigma A": TWO_SIGMA[0], "sigma B": TWO_SIGMA[1], "shared face": "x = 0",
             "view": f"+x from {first}" if eye_x < 0 else f"-x from {first}"}, "closed form",
            "E exp(-(sigma_A + sigma_B) / |d_x|): two absorbing boxes sharing a face, seen "
            "through both (tests/test_media.py test_coincident_boxes)",
            lambda d, x=eye_x: _coincident_boxes_scene(d, x), spp=16, seed=3, ci=ci,
            energy_bound=EMISSION, expected=_coincident_boxes_expectation))  # fmt: skip
    cases.append(Case(
        "media box on a mirror floor", "media",
        {"sigma": TWO_SIGMA[0], "floor": "mirror", "R": MIRROR_R}, "closed form",
        "R E exp(-2 sigma / |cos|): the box's bottom face on a mirror floor, passed twice "
        "(tests/test_media.py test_box_on_a_mirror_floor)",
        _box_on_mirror_scene, spp=16, seed=3, ci=True, energy_bound=EMISSION,
        expected=_box_on_mirror_expectation))  # fmt: skip
    cases.append(Case(
        "media box on a diffuse floor", "media",
        {"sigma": TWO_SIGMA[0], "floor": "diffuse", "rho": RHO, "light": "point"},
        "closed form",
        "rho/pi I cos / r^2 exp(-sigma (1/cos_light + 1/cos_view)): next-event estimation "
        "from the box's bottom face on the floor (tests/test_media.py "
        "test_box_on_a_diffuse_floor)",
        _box_on_diffuse_scene, spp=16, seed=3, ci=False, expected=_box_on_diffuse_expectation,
    ))  # fmt: skip
    return cases


# Two absorbing media (tests/test_media.py TWO_MEDIA) for the coincident boundaries: two boxes
# sharing the face x = 0, and box A standing on a floor (its bottom face on the floor's plane).
TWO_SIGMA = ([0.3, 0.6, 1.2], [1.0, 0.1, 0.5])
MIRROR_R = 0.8
BOX_LIGHT_POWER, BOX_LIGHT_HEIGHT = 60.0, 3.0


def _two_media() -> list[dict]:
    return [{"name": n, "type": "homogeneous", "albedo": 0, "total": s}
            for n, s in zip("ab", TWO_SIGMA, strict=True)]  # fmt: skip


def _two_shells() -> list[dict]:
    return [{"name": f"shell {n}", "type": "transparent", "interior medium": n} for n in "ab"]


def _coincident_boxes_scene(directory: Path, eye_x: float) -> dict:
    """Boxes A = [-1, 0] x [-1, 1]^2 and B = [0, 1] x [-1, 1]^2, seen along x from eye_x
    (16 degrees: every ray passes both boxes' full length) in front of an emitter at x =
    -3 sign(eye_x) facing the camera."""
    a = box_obj(directory / "a.obj", (-1, -1, -1), (0, 1, 1))
    b = box_obj(directory / "b.obj", (0, -1, -1), (1, 1, 1))
    side = 1.0 if eye_x < 0 else -1.0
    return {
        "camera": _camera((eye_x, 0, 0), (0, 0, 0), fov=16, res=16),
        "background": 0,
        "integrator": {"type": "volpath", "max bounces": 64, "russian roulette": False},
        "media": _two_media(),
        # the mirror floor's metal, unused here: these and the floor cases share one program
        "materials": [{"name": "panel", "type": "emission", "color": EMISSION}, *_two_shells(),
                      {"name": "unused mirror", "type": "metal", "color": MIRROR_R,
                       "roughness": 0}],
        "surfaces": [
            {"type": "mesh", "filename": a, "material": "shell a"},
            {"type": "mesh", "filename": b, "material": "shell b"},
            {"type": "quad", "size": 20, "material": "panel",
             "transform": [{"rotate": [-90 * side, 0, 1, 0]}, {"translate": [3 * side, 0, 0]}]},
        ],
    }  # fmt: skip


def _float_sigma(i: int) -> np.ndarray:
    return np.asarray(TWO_SIGMA[i], np.float32).astype(np.float64)


def _coincident_boxes_expectation(camera):
    sigma = _float_sigma(0) + _float_sigma(1)

    def radiance(o, d):
        return EMISSION * np.exp(-sigma / np.abs(d[:, :1]))

    def float_error(o, d):  # 3 faces placed by float32 (|p| <= 5, 1.2e-7 each), along 1/|d_x|
        return radiance(o, d) * sigma * 3 * 5 * 1.2e-7 / np.abs(d[:, :1])

    image, slack = pixel_average(camera, radiance, 2)
    extra, _ = pixel_average(camera, float_error, 1)
    return Expectation(image, slack + extra)


def _box_on_floor_scene(directory: Path, floor: dict, light: dict) -> dict:
    """tests/test_media.py box_on_floor_scene: box A = [-1, 1]^2 x [0, 1] standing on a
    floor at z = 0, seen from (0, 0, 5) looking down (8 degrees: every ray passes the box's
    top and meets the floor where the box's bottom is)."""
    box = box_obj(directory / "box.obj", (-1, -1, 0), (1, 1, 1))
    return {
        "camera": _camera((0, 0, 5), (0, 0, 0), fov=8, res=12),
        "background": 0,
        "integrator": {"type": "volpath", "max bounces": 64, "russian roulette": False},
        "media": _two_media()[:1],
        "materials": [_two_shells()[0], {"name": "floor", **floor},
                      {"name": "panel", "type": "emission", "color": EMISSION}],
        "surfaces": [{"type": "mesh", "filename": box, "material": "shell a"},
                     {"type": "quad", "size": 20, "material": "floor"}, light],
    }  # fmt: skip


def _box_on_mirror_scene(directory: Path) -> dict:
    """A mirror floor (darts' metal, roughness 0) under the box, an emitter of radiance E
    facing down at height 6 above the camera."""
    sky = {"type": "quad", "size": 40, "material": "panel",
           "transform": [{"rotate": [180, 1, 0, 0]}, {"translate": [0, 0, 6]}]}  # fmt: skip
    return _box_on_floor_scene(directory, {"type": "metal", "color": MIRROR_R, "roughness": 0}, sky)


def _box_float_error(o, d, value):
    """float32's placement of the faces and hit points (|p| <= 6, 1.2e-7 each; 4 crossings)
    along 1/|cos|, times sigma."""
    return value * _float_sigma(0) * 4 * 6 * 1.2e-7 * 2 / np.abs(d[:, 2:3])


def _box_on_mirror_expectation(camera):
    sigma = _float_sigma(0)
    r = float(np.float32(MIRROR_R))

    def radiance(o, d):
        return r * EMISSION * np.exp(-2 * sigma / np.abs(d[:, 2:3]))

    image, slack = pixel_average(camera, radiance, 2)
    extra, _ = pixel_average(camera, lambda o, d: _box_float_error(o, d, radiance(o, d)), 1)
    return Expectation(image, slack + extra)


def _box_on_diffuse_scene(directory: Path) -> dict:
    light = {"type": "point light", "power": BOX_LIGHT_POWER,
             "transform": {"translate": [0, 0, BOX_LIGHT_HEIGHT]}}  # fmt: skip
    return _box_on_floor_scene(directory, {"type": "diffuse", "color": RHO}, light)


def _box_on_diffuse_expectation(camera):
    sigma = _float_sigma(0)
    intensity = float(np.float32(BOX_LIGHT_POWER)) / (4 * math.pi)

    def radiance(o, d):
        x = o + d * (-o[2] / d[:, 2:3])  # the floor point, z = 0
        to_light = np.array([0.0, 0.0, BOX_LIGHT_HEIGHT]) - x
        r2 = np.sum(to_light * to_light, axis=-1, keepdims=True)
        cos_light = to_light[:, 2:3] / np.sqrt(r2)
        depth = sigma * (1 / cos_light + 1 / np.abs(d[:, 2:3]))
        return RHO / math.pi * intensity * cos_light / r2 * np.exp(-depth)

    image, slack = pixel_average(camera, radiance, 2)
    extra, _ = pixel_average(camera, lambda o, d: _box_float_error(o, d, radiance(o, d)), 1)
    return Expectation(image, slack + extra)


# -- lights: a diffuse floor (albedo 0.5, z = 0) seen from above, background 0 -------------------

RHO = 0.5
FLOOR_HALF = 100.0


def floor_scene(lights: list[dict], eye=(0, 0, 3), at=(0, 0, 0), fov=40.0, res=16,
                extra_materials=(), extra_surfaces=(), integrator="path tracer mis",
                max_bounces=4, floor=True) -> dict:  # fmt: skip
    surfaces = [{"type": "quad", "size": 2 * FLOOR_HALF, "material": "floor"}] if floor else []
    return {
        "camera": _camera(eye, at, fov=fov, res=res),
        "background": 0,
        "integrator": {"type": integrator, "max bounces": max_bounces,
                       "russian roulette": False},
        "materials": [{"name": "floor", "type": "diffuse", "color": RHO}, *extra_materials],
        "surfaces": [*surfaces, *lights, *extra_surfaces],
    }  # fmt: skip


def floor_expectation(irradiance: Callable[[np.ndarray], np.ndarray], sub=2, occluded=None):
    """RHO / pi times the irradiance (N,) or (N, 3) at the floor point each ray hits; rays that
    hit ``occluded`` (a mask function of (o, d)) first see 0."""

    def expected(camera):
        def fn(o, d):
            hit, p = rect_hit(o, d, 0.0, FLOOR_HALF)
            if occluded is not None:
                hit &= ~occluded(o, d)
            out = np.zeros((len(d), 3))
            if hit.any():
                e = np.asarray(irradiance(p[hit]), np.float64)
                out[hit] = RHO / math.pi * (e[:, None] if e.ndim == 1 else e)
            return out

        image, slack = pixel_average(camera, fn, sub)
        return Expectation(image, slack)

    return expected


def point_irradiance(position, intensity):
    position = np.asarray(position, np.float64)

    def e(p):
        v = position - p
        d2 = np.sum(v * v, axis=-1)
        return intensity * v[:, 2] / d2**1.5

    return e


def spot_irradiance(position, intensity, cutoff, blur):
    position = np.asarray(position, np.float64)

    def e(p):
        v = position - p
        d = np.linalg.norm(v, axis=-1)
        cos_axis = v[:, 2] / d  # the axis is -z: cos between (p - light) and -z
        return intensity * smoothstep_falloff(cos_axis, cutoff, blur) * v[:, 2] / d**3

    return e


LIGHT_POS = (0.3, 0.2, 1.0)
POWER = 4 * math.pi * 2.0  # intensity 2 W/sr


def _sun(angle: float) -> dict:
    return {"type": "sun light", "irradiance": 3.0, "angle": angle,
            "transform": {"from": [0.5, 0.0, math.sqrt(3) / 2], "at": [0, 0, 0],
                          "up": [0, 1, 0]}}  # fmt: skip


SUN_COS = math.sqrt(3) / 2  # the sun 30 degrees from the zenith


def _area_light(half: float, radiance, centre=(0.0, 0.0, 1.0), name="lamp") -> dict:
    return {"type": "quad", "size": 2 * half, "material": name,
            "transform": [{"rotate": [180, 1, 0, 0]}, {"translate": list(centre)}]}  # fmt: skip


def _rect_corners(half, centre) -> np.ndarray:
    c = np.asarray(centre, np.float64)
    return np.array([c + [-half, -half, 0], c + [half, -half, 0], c + [half, half, 0],
                     c + [-half, half, 0]])  # fmt: skip


def _closed_sphere_scene(inside: bool) -> dict:
    eye, at = ((0, 0, 0.5), (0, 0.8, 0.3)) if inside else ((0, 0, 4), (0, 0, 0))
    return {
        "camera": _camera(eye, at, fov=40 if inside else 35, res=16),
        "background": 0,
        "integrator": {"type": "path tracer mis", "max bounces": 64},
        "materials": [{"name": "wall", "type": "diffuse", "color": RHO}],
        "surfaces": [{"type": "sphere", "radius": 1, "material": "wall"},
                     {"type": "point light", "power": POWER,
                      "transform": {"translate": [0, 0, 0]}}],
    }  # fmt: skip


def _light_grid(count: int) -> np.ndarray:
    side = int(math.ceil(math.sqrt(count)))
    g = (np.arange(side) + 0.5) / side * 4.0 - 2.0
    xy = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)[:count]
    return np.column_stack([xy, np.full(len(xy), 1.5)])


def _many_lights(count: int) -> tuple[list[dict], np.ndarray]:
    pos = _light_grid(count)
    power = POWER / count * 4  # the whole grid as bright as 4 of the single lights
    lights = [{"type": "point light", "power": power, "transform": {"translate": p.tolist()}}
              for p in pos]  # fmt: skip
    return lights, pos


def _many_expectation(count: int):
    intensity = POWER / count * 4 / (4 * math.pi)

    pos = _light_grid(count)

    def e(p):
        total = np.zeros(len(p))
        for chunk in range(0, len(pos), 2000):
            lx, ly, lz = (pos[chunk : chunk + 2000, a][None] - p[:, a, None] for a in range(3))
            d2 = lx * lx + ly * ly + lz * lz
            total += np.sum(lz / (d2 * np.sqrt(d2)), axis=1)
        return intensity * total

    return floor_expectation(e, sub=1)


# What one sample of a floor lit by delta lights can be: NEE gives the deterministic rho/pi
# I cos / d^2 of the sampled point, at most rho/pi I / h^2 (h = 1, the light's height), so the
# samples lie in [0, DELTA_RANGE] and the bounds are Bernstein bounds (edges of a shadow or a
# cone give two-valued pixels whose 16 samples often agree, where a normal bound from their
# sample variance is not valid). The sun's: rho/pi E cos(30 deg).
DELTA_RANGE = RHO / math.pi * POWER / (4 * math.pi)
SUN_RANGE = RHO / math.pi * 3.0 * math.sqrt(3) / 2


def light_cases() -> list[Case]:
    cases = []
    intensity = POWER / (4 * math.pi)
    for radius, ci in ((1e-6, True), (0.0, False)):
        light = {"type": "point light", "power": POWER, "radius": radius,
                 "transform": {"translate": list(LIGHT_POS)}}  # fmt: skip
        cases.append(Case(
            f"point light radius {radius:g}", "lights", {"radius": radius}, "closed form",
            "rho/pi I cos / d^2 on a diffuse floor (a sphere light equals the point above "
            "its horizon)", lambda _d, li=light: floor_scene([li]), spp=16, seed=4, ci=ci,
            sample_range=DELTA_RANGE,
            expected=floor_expectation(point_irradiance(LIGHT_POS, intensity))))  # fmt: skip
    for angle, ci in ((1e-4, True), (0.0, False)):
        cases.append(Case(
            f"sun angle {angle:g}", "lights", {"angle deg": angle}, "closed form",
            "rho/pi E cos(30 deg) on a diffuse floor", lambda _d, a=angle: floor_scene([_sun(a)]),
            spp=16, seed=4, ci=ci, sample_range=SUN_RANGE,
            expected=floor_expectation(lambda p: np.full(len(p), 3.0 * SUN_COS))))  # fmt: skip
    for cutoff, blur, ci in ((0.1, 0.0, True), (0.1, 1.0, False), (89.9, 0.0, False),
                             (89.9, 1.0, True)):  # fmt: skip
        light = {"type": "spot light", "power": POWER, "cutoff angle": cutoff,
                 "cutoff blur": blur, "transform": {"translate": [0, 0, 1]}}  # fmt: skip
        # the 0.1 degree cone lights a disk of radius 1.7e-3 at distance 1: zoom onto it
        fov = 0.15 if cutoff < 1 else 60.0
        cases.append(Case(
            f"spot cutoff {cutoff:g} blur {blur:g}", "lights",
            {"cutoff deg": cutoff, "blur": blur}, "closed form",
            "rho/pi I falloff cos / d^2 (smoothstep falloff) on a diffuse floor",
            lambda _d, li=light, f=fov: floor_scene([li], eye=(0, 0, 2), fov=f), spp=16, seed=4,
            sample_range=DELTA_RANGE,
            ci=ci, expected=floor_expectation(spot_irradiance((0, 0, 1), intensity, cutoff, blur),
                                              sub=4)))  # fmt: skip
    bright, dim = (-0.3, 0.0, 1.0), (0.3, 0.0, 1.0)
    lamps = [
        {"name": "bright", "type": "emission", "color": 1e6},
        {"name": "dim", "type": "emission", "color": 1e-6},
    ]
    pair = [_area_light(0.25, 1e6, bright, "bright"), _area_light(0.25, 1e-6, dim, "dim")]

    def pair_irradiance(p):
        return 1e6 * polygon_irradiance(p, _rect_corners(0.25, bright)) + 1e-6 * (
            polygon_irradiance(p, _rect_corners(0.25, dim))
        )

    def under_lamps(o, d):
        hit_b, pb = rect_hit(o - np.asarray(bright), d, 0.0, 0.25)
        hit_d, pd = rect_hit(o - np.asarray(dim), d, 0.0, 0.25)
        return hit_b | hit_d  # their unlit backs hide the floor

    cases.append(Case(
        "area radiance 1e6 beside 1e-6", "lights", {"radiance": [1e6, 1e-6]}, "closed form",
        "rho/pi sum of L x polygon irradiance (Lambert's formula) on a diffuse floor",
        lambda _d: floor_scene(pair, extra_materials=lamps), spp=32, seed=4, ci=True,
        expected=floor_expectation(pair_irradiance, sub=2, occluded=under_lamps)))  # fmt: skip

    def seen_from_below(camera):
        def fn(o, d):
            hit_b, _ = rect_hit(o - np.asarray(bright), d, 0.0, 0.25)
            hit_d, _ = rect_hit(o - np.asarray(dim), d, 0.0, 0.25)
            return np.repeat((1e6 * hit_b + 1e-6 * hit_d)[:, None], 3, axis=1)

        image, slack = pixel_average(camera, fn, 4)
        return Expectation(image, slack)

    cases.append(Case(
        "area radiance 1e6 beside 1e-6 seen", "lights", {"radiance": [1e6, 1e-6]},
        "closed form", "the emitted radiance where the camera sees each quad, 0 elsewhere",
        lambda _d: floor_scene(pair, eye=(0, 0, -1), at=(0, 0, 1), fov=60, extra_materials=lamps,
                               floor=False),
        spp=8, seed=4, ci=False, expected=seen_from_below))  # fmt: skip
    cases.append(Case(
        "point light inside closed sphere, outside view", "lights", {"enclosed": True},
        "closed form", "0: no light leaks out of the closed diffuse sphere",
        lambda _d: _closed_sphere_scene(False), spp=16, seed=4, ci=True,
        expected=lambda cam: Expectation(np.zeros(_shape(cam)))))  # fmt: skip
    wall = RHO * intensity / (math.pi * (1 - RHO))
    cases.append(Case(
        "point light inside closed sphere, inside view", "lights", {"enclosed": True,
                                                                    "albedo": RHO},
        "closed form", "rho I / (pi R^2 (1 - rho)): direct plus all interreflections",
        lambda _d: _closed_sphere_scene(True), spp=64, seed=4, ci=False,
        expected=lambda cam: Expectation(np.full(_shape(cam), wall))))  # fmt: skip
    for count, ci in ((100_000, False), (1000, False)):
        cases.append(Case(
            f"{count:g} point lights", "lights", {"lights": count}, "closed form",
            "rho/pi sum over the lights of I cos / d^2 on a diffuse floor",
            lambda _d, n=count: floor_scene(_many_lights(n)[0], res=16), spp=64, seed=4, ci=ci,
            sample_range=RHO / math.pi * 4 * POWER / (4 * math.pi) / 1.5**2,
            expected=_many_expectation(count)))  # fmt: skip
    return cases


# -- textures: a textured diffuse floor (a quad of side TEX_SIZE at z = 0) under the sun -------
#
# The camera looks straight down from TEX_HEIGHT and sees exactly the quad (its uv, the quad's
# generated x and y, span [0, 1] over the image), so pixel edges are uv multiples of 1 /
# TEX_RES and texel edges of images up to TEX_RES texels wide lie on pixel edges: each pixel
# then sees one texel and is deterministic (the sun is sampled exactly; the BSDF sample sees
# the black sky). A pixel is albedo / pi E cos(30 deg).

TEX_SIZE, TEX_HEIGHT, TEX_RES = 4.0, 3.0, 32
TEX_FOV = math.degrees(2.0 * math.atan(0.5 * TEX_SIZE / TEX_HEIGHT))
SUN_SCALE = 3.0 * SUN_COS / math.pi  # albedo 1 under _sun(0) seen from anywhere
# Declared in every textured scene and used by none, so that the textured cases compile one
# program: the normal-map code (HAS_NORMAL_MAPS) and the deepest graph (TEXTURE_STACK_SIZE).
TEXTURE_PALETTE = [
    {
        "name": "unused normal map",
        "type": "normal map",
        "normals": {"type": "checker", "color1": [0.5, 0.5, 1.0], "color2": [0.6, 0.5, 0.9]},
        "nested": {
            "type": "diffuse",
            "color": {
                "type": "mix",
                "factor": {"type": "checker"},
                "a": {"type": "checker"},
                "b": 0.5,
            },
        },
    },
]


def texture_floor(color, res=TEX_RES, offset=(0.0, 0.0, 0.0), material=None) -> dict:
    """The quad (material ``floor``: diffuse of ``color``, or ``material``) under _sun(0)."""
    o = np.asarray(offset, np.float64)
    floor = material or {"type": "diffuse", "color": color}
    return {
        "camera": _camera(o + [0.0, 0.0, TEX_HEIGHT], o, fov=TEX_FOV, res=res),
        "background": 0,
        "integrator": {"type": "path tracer mis", "max bounces": 4, "russian roulette": False},
        "materials": [{"name": "floor", **floor}, *TEXTURE_PALETTE],
        "surfaces": [{"type": "quad", "size": TEX_SIZE, "material": "floor",
                      "transform": {"translate": o.tolist()}}, _sun(0.0)],
    }  # fmt: skip


def floor_uv(o: np.ndarray, d: np.ndarray, offset=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, ...]:
    """(hit mask, u, v) of rays on the textured quad (its generated x, y)."""
    c = np.asarray(offset, np.float64)
    hit, p = rect_hit(o - c, d, 0.0, 0.5 * TEX_SIZE)
    return hit, (p[:, 0] / TEX_SIZE + 0.5), (p[:, 1] / TEX_SIZE + 0.5)


def texel_lookup(texels: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Closest-texel lookup with repeat, as kernels/textures.cl image_lookup: texels (H, W, 3)
    in file order (row 0 the top), texel (i, j) covers [i / W, (i + 1) / W) x [j / H, ...)
    with j = 0 the bottom row."""
    h, w = texels.shape[:2]
    i = np.floor(u * w).astype(np.int64) % w
    j = np.floor(v * h).astype(np.int64) % h
    return texels[h - 1 - j, i]


def textured_floor_expectation(albedo: Callable[[np.ndarray, np.ndarray], np.ndarray], sub=2,
                               slack: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                               ) -> Callable[[np.ndarray], Expectation]:  # fmt: skip
    """SUN_SCALE times albedo(u, v) (N, 3) where rays hit the quad, 0 elsewhere; ``slack(u, v)``
    (N, 3) is the albedo's own error bound per ray (float32's, stated per case)."""

    def per_ray(fn):
        def value(o, d):
            hit, u, v = floor_uv(o, d)
            out = np.zeros((len(d), 3))
            if hit.any():
                out[hit] = SUN_SCALE * fn(u[hit], v[hit])
            return out

        return value

    def expected(camera):
        image, err = pixel_average(camera, per_ray(albedo), sub)
        if slack is not None:
            extra, _ = pixel_average(camera, per_ray(slack), sub)
            err = err + extra
        return Expectation(image, err)

    return expected


def srgb_eotf(encoded: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1's sRGB decoding, written out (not pyrt's colour-science call)."""
    c = np.asarray(encoded, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


ONE_TEXEL = np.array([0.7, 0.35, 0.1], np.float32).astype(np.float64)
# a 2 x 2 image (file order) of four distinct colours, and 16 8-bit codes across both sides of
# sRGB's linear segment (10 / 255 below 0.04045, 11 / 255 above) in a 4 x 4 image
FOUR_TEXELS = np.array([[[0.9, 0.1, 0.1], [0.1, 0.8, 0.2]], [[0.2, 0.3, 0.9], [0.7, 0.7, 0.05]]],
                       np.float32).astype(np.float64)  # fmt: skip
SRGB_CODES = np.array([0, 1, 5, 10, 11, 12, 32, 64, 100, 128, 150, 187, 200, 230, 254, 255])
SRGB_IMAGE = np.stack([SRGB_CODES.reshape(4, 4), SRGB_CODES[::-1].reshape(4, 4),
                       np.roll(SRGB_CODES, 5).reshape(4, 4)], axis=-1).astype(np.uint8)  # fmt: skip
UV_SHIFT = 1.0e6
CHECKER_SCALE = 1.0e4
CHECKER_COLORS = (np.array([0.8, 0.6, 0.2]), np.array([0.1, 0.3, 0.05]))
FAR_TEXTURE = np.array([1.0e5, 1.0e5, 0.0])
GRADIENT_SLOPE = 0.25  # albedo per world unit along x: 0 to 1 across the quad


def _exr(directory: Path, name: str, texels: np.ndarray) -> str:
    from .image_io import write_exr

    write_exr(directory / name, texels.astype(np.float32))
    return name


def _png(directory: Path, name: str, codes: np.ndarray) -> str:
    from PIL import Image

    Image.fromarray(codes, "RGB").save(directory / name)
    return name


def _image(filename: str, **extra) -> dict:
    return {"type": "image", "filename": filename, **extra}


def _uv_shift_expectation(camera):
    """The texels at fl32(u + 1e6): at 1e6 float32 resolves uv to 1/16, so each rounds to its
    nearest multiple of 1/16 (ties to even) before the lookup. With 32 pixels per uv unit the
    ties lie on odd pixel edges; the slack covers samples within 1e-5 uv of a tie (the
    kernel's float32 u is within 1e-6 of the exact one), a band 2e-5 * 32 of the pixel on each
    tie line (at most one per axis), times the largest texel difference."""
    spread = FOUR_TEXELS.reshape(-1, 3).max(axis=0) - FOUR_TEXELS.reshape(-1, 3).min(axis=0)

    def albedo(u, v):
        su = np.float32(u + UV_SHIFT).astype(np.float64)
        sv = np.float32(v + UV_SHIFT).astype(np.float64)
        return texel_lookup(FOUR_TEXELS, su, sv)

    def slack(u, v):
        return np.broadcast_to(spread * 2 * (2 * 1e-5 * TEX_RES), (len(u), 3))

    return textured_floor_expectation(albedo, sub=2, slack=slack)(camera)


def _checker_expectation(camera):
    """The mean of the two colours. A pixel's footprint is an axis-aligned rectangle a x a
    checks (a = scale / TEX_RES = 312.5); with p_x, p_y its fractions in even columns and
    rows, its colour-1 fraction is 1/2 + 2 (p_x - 1/2)(p_y - 1/2), and |p - 1/2| <= 1 / (2 a)
    + eps (the finite footprint's partial checks, any phase; eps = 4 float32 ulps of 1e4
    (the coordinate's and Cycles' nudge's roundings) of each check's width): slack |c1 - c2|
    2 (1 / (2 a) + eps)^2."""
    c1, c2 = (np.asarray(c, np.float32).astype(np.float64) for c in CHECKER_COLORS)
    a = CHECKER_SCALE / TEX_RES
    eps = 4 * float(np.spacing(np.float32(CHECKER_SCALE)))
    bias = np.abs(c1 - c2) * 2 * (1 / (2 * a) + eps) ** 2

    def albedo(u, v):
        return np.broadcast_to((c1 + c2) / 2, (len(u), 3))

    return textured_floor_expectation(albedo, sub=1, slack=lambda u, v: np.broadcast_to(
        bias, (len(u), 3)))(camera)  # fmt: skip


def _far_gradient_scene(_d: Path) -> dict:
    """A linear gradient of the world x (a mapping: 0.25 (x - X) + 1/2, X the quad's centre)
    on the quad 1e5 from the origin, flattened relative to the camera (WORLD_OFFSET)."""
    x0 = float(FAR_TEXTURE[0])
    mapping = {"type": "mapping", "vector": {"type": "coord", "coordinate": "world"},
               "transform": [GRADIENT_SLOPE, 0, 0, 0.5 - GRADIENT_SLOPE * x0,
                             0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]}  # fmt: skip
    color = {"type": "gradient", "gradient type": "linear", "vector": mapping}
    return texture_floor(color, offset=FAR_TEXTURE)


def _far_gradient_expectation(camera):
    """0.25 (x - X) + 1/2 at the world point in float64; slack: the world coordinate to one
    float32 ulp at 1e5 (2^-7: the relative point's rounding, then the sum's; the mapping's
    0.25 x and the exact translation add none), times the slope."""
    ulp = float(np.spacing(np.float32(FAR_TEXTURE[0] + TEX_SIZE)))

    def albedo(u, v):
        x = (u - 0.5) * TEX_SIZE  # relative to the quad's centre
        return np.repeat(np.clip(GRADIENT_SLOPE * x + 0.5, 0, 1)[:, None], 3, axis=1)

    def slack(u, v):
        return np.full((len(u), 3), GRADIENT_SLOPE * (ulp + 1e-5))

    def expected(cam):
        def per_ray(fn):
            def value(o, d):
                hit, u, v = floor_uv(o, d, FAR_TEXTURE)
                out = np.zeros((len(d), 3))
                if hit.any():
                    out[hit] = SUN_SCALE * fn(u[hit], v[hit])
                return out

            return value

        image, err = pixel_average(cam, per_ray(albedo), 2)
        extra, _ = pixel_average(cam, per_ray(slack), 1)
        return Expectation(image, err + extra)

    return expected(camera)


def _normal_map_sphere(directory: Path) -> dict:
    """A unit sphere (a flat tangent-space normal map around a diffuse of RHO, its uv frame
    degenerate at the poles) lit by _sun(0), seen from above at 45 degrees (the pole in
    view)."""
    flat = _exr(directory, "flat.exr", np.full((2, 2, 3), [0.5, 0.5, 1.0]))
    material = {"type": "normal map", "normals": _image(flat, raw=True, interpolation="closest"),
                "nested": {"type": "diffuse", "color": RHO}}  # fmt: skip
    return {
        "camera": _camera((0, -2.5, 2.5), (0, 0, 0), fov=50, res=TEX_RES),
        "background": 0,
        "integrator": {"type": "path tracer mis", "max bounces": 4, "russian roulette": False},
        "materials": [{"name": "floor", **material}, *TEXTURE_PALETTE],
        "surfaces": [{"type": "sphere", "radius": 1, "material": "floor"}, _sun(0.0)],
    }  # fmt: skip


SUN_DIR = np.array([0.5, 0.0, SUN_COS])


def _normal_map_sphere_expectation(camera):
    def fn(o, d):
        oc = o
        b = d @ oc
        disc = b * b - (oc @ oc - 1.0)
        t = -b - np.sqrt(np.maximum(disc, 0.0))
        n = o + t[:, None] * d
        value = RHO / math.pi * 3.0 * np.maximum(n @ SUN_DIR, 0.0)
        return np.repeat(np.where(disc > 0, value, 0.0)[:, None], 3, axis=1)

    image, slack = pixel_average(camera, fn, 4)
    return Expectation(image, slack)


def texture_cases() -> list[Case]:
    cases = [
        Case(
            "image 1x1 equals its colour", "textures",
            {"image": "1x1 EXR", "interpolation": "linear", "extension": "repeat"}, "neighbour",
            "the same floor with the texel's colour as a plain colour (no texture code)",
            lambda d: texture_floor(_image(_exr(d, "one.exr", ONE_TEXEL[None, None]))),
            spp=16, seed=8, ci=True, neighbour=lambda _d: texture_floor(ONE_TEXEL.tolist()),
            neighbour_spp=16, energy_bound=SUN_SCALE),
        Case(
            "image uv 1e6 repeat", "textures",
            {"uv": "uv + 1e6 (mapping)", "image": "2x2 EXR", "interpolation": "closest",
             "extension": "repeat"}, "closed form",
            "the texels at the float32 uv (1/16 steps at 1e6) from their values; slack within "
            "1e-5 of a rounding tie",
            lambda d: texture_floor(_image(
                _exr(d, "four.exr", FOUR_TEXELS), interpolation="closest",
                vector={"type": "mapping", "vector": {"type": "coord", "coordinate": "uv"},
                        "transform": {"translate": [UV_SHIFT, UV_SHIFT, 0]}})),
            spp=16, seed=8, ci=True, expected=_uv_shift_expectation),
        Case(
            "checker scale 1e4", "textures",
            {"scale": CHECKER_SCALE, "checks per pixel": (CHECKER_SCALE / TEX_RES) ** 2},
            "closed form",
            "the mean of the two colours over each pixel (312.5 x 312.5 checks); slack from "
            "the footprint's partial checks and float32",
            lambda _d: texture_floor({"type": "checker", "scale": CHECKER_SCALE,
                                      "color1": CHECKER_COLORS[0].tolist(),
                                      "color2": CHECKER_COLORS[1].tolist()}),
            spp=16, seed=8, ci=True, expected=_checker_expectation),
        Case(
            "image sRGB 8-bit decoding", "textures",
            {"image": "4x4 PNG", "codes": "0 .. 255 (16)", "interpolation": "closest"},
            "closed form",
            "IEC 61966-2-1 decoding of each texel's 8-bit code (written out in float64)",
            lambda d: texture_floor(_image(_png(d, "codes.png", SRGB_IMAGE),
                                           interpolation="closest")),
            spp=4, seed=8, ci=False, expected=textured_floor_expectation(
                lambda u, v: texel_lookup(srgb_eotf(SRGB_IMAGE / 255.0), u, v))),
        Case(
            "texture 1e5 from the origin", "textures",
            {"offset": 1e5, "vector": "world x (mapping)", "texture": "linear gradient"},
            "closed form",
            "0.25 (x - X) + 1/2 at the float64 world point (the near scene's image); slack "
            "one float32 ulp of x at 1e5 times the slope",
            _far_gradient_scene, spp=16, seed=8, ci=False,
            expected=_far_gradient_expectation),
        Case(
            "flat normal map on a sphere", "textures",
            {"normals": "(0.5, 0.5, 1) EXR", "surface": "sphere, pole in view"}, "closed form",
            "rho/pi E max(n.l, 0): the map changes nothing (no map's image)",
            _normal_map_sphere, spp=16, seed=8, ci=False, sample_range=RHO / math.pi * 3.0,
            expected=_normal_map_sphere_expectation),
    ]  # fmt: skip
    return cases


# -- geometry -----------------------------------------------------------------------------------


def _sun_floor_value(p):
    return np.full(len(p), 3.0 * SUN_COS)


def box_scene(scale: float = 1.0, offset=(0.0, 0.0, 0.0), res=32) -> dict:
    """A closed-off corner: floor, back and left walls, a sphere, a ceiling light; base
    coordinates are multiples of 1/16, so at scale 16 and an integer offset every coordinate
    (and the camera's origin) is exact in float32."""
    o = np.asarray(offset, np.float64)

    def at(p):
        return (np.asarray(p, np.float64) * scale + o).tolist()

    def quad(size, rotate, centre, material):
        return {"type": "quad", "size": size * scale, "material": material,
                "transform": [*([{"rotate": rotate}] if rotate else []),
                              {"translate": at(centre)}]}  # fmt: skip

    return {
        "camera": {"transform": {"from": at([0, 1, 3.5]), "at": at([0, 0.75, 0]),
                                 "up": [0, 1, 0]},
                   "vertical fov": 40, "resolution": [res, res]},
        "background": 0,
        "integrator": {"type": "path tracer mis", "max bounces": 8},
        "materials": [
            {"name": "white", "type": "diffuse", "color": 0.7},
            {"name": "red", "type": "diffuse", "color": [0.7, 0.2, 0.2]},
            {"name": "lamp", "type": "emission", "color": 6.0},
        ],
        "surfaces": [
            quad(4, [-90, 1, 0, 0], [0, 0, 0], "white"),
            quad(4, None, [0, 1, -1], "white"),
            quad(4, [90, 0, 1, 0], [-1.5, 1, 0], "red"),
            quad(0.75, [90, 1, 0, 0], [0, 2, 0], "lamp"),
            {"type": "sphere", "radius": 0.5 * scale, "material": "white",
             "transform": {"translate": at([0.25, 0.5, -0.25])}},
        ],
    }  # fmt: skip


def _obj(directory: Path, triangles: np.ndarray, name: str = "triangles.obj") -> str:
    """The triangles (T, 3, 3) as an OBJ file (each with its own corners) in the folder."""
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in triangles.reshape(-1, 3)]
    lines += [f"f {3 * i + 1} {3 * i + 2} {3 * i + 3}" for i in range(len(triangles))]
    (directory / name).write_text("\n".join(lines) + "\n")
    return name


def _triangles_floor(triangles: np.ndarray) -> list[dict]:
    return [{"type": "triangle", "positions": t.tolist(), "material": "floor"} for t in triangles]


def _sliver_fan(count: int, half: float = 2.0) -> np.ndarray:
    """A square floor cut into ``count`` triangles fanned from its centre: slivers."""
    k = count // 4
    s = np.linspace(-half, half, k + 1)
    edges = []
    for a, b in ((0, 1), (1, 2), (2, 3), (3, 0)):
        corner = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
        p = corner[a][None] + (corner[b] - corner[a])[None] * ((s + half) / (2 * half))[:, None]
        edges.append(np.column_stack([p, np.zeros(len(p))]))
    tris = []
    for e in edges:
        for i in range(k):
            tris.append([[0, 0, 0], e[i], e[i + 1]])
    return np.array(tris, np.float64)


def _degenerate_floor() -> np.ndarray:
    floor = [[[-2, -2, 0], [2, -2, 0], [2, 2, 0]], [[-2, -2, 0], [2, 2, 0], [-2, 2, 0]]]
    degenerate = [
        [[0.1, 0.1, 0.5], [0.1, 0.1, 0.5], [0.3, 0.2, 0.5]],  # two equal corners
        [[-0.4, 0.0, 0.4], [0.0, 0.0, 0.4], [0.4, 0.0, 0.4]],  # collinear
        [[0.2, -0.3, 0.3]] * 3,  # a point
        [[-0.3, -0.3, 0.2], [0.3, -0.3, 0.2], [0.0, -0.3, 0.2 + 1e-12]],  # 1e-12 high, edge-on
    ]
    return np.array(floor + degenerate, np.float64)


def _mesh_scene(directory: Path, triangles: int) -> dict:
    from .meshgen import displaced_sphere

    path = directory / f"sphere_{triangles}.ply"
    if not path.exists():
        displaced_sphere(triangles).write(path)
    return {
        "camera": _camera((0, 0, 4), (0, 0, 0), fov=40, res=32),
        "background": 1,
        "integrator": {"type": "path tracer mats", "max bounces": 256, "russian roulette": False},
        "materials": [{"name": "white", "type": "diffuse", "color": 1}],
        "surfaces": [{"type": "mesh", "filename": path.name, "material": "white"}],
    }


def geometry_cases() -> list[Case]:
    cases = []
    sun = [_sun(0.0)]
    # grazing: the eye 0.05 above the floor looking 20 units away (89.86 deg from the normal)
    cases.append(Case(
        "grazing camera rays", "geometry", {"view deg": 89.86, "fov": 1.0}, "closed form",
        "rho/pi E cos on a sun-lit floor where rays hit it, 0 above its horizon",
        lambda _d: floor_scene(sun, eye=(0, -20, 0.05), at=(0, 0, 0), fov=1.0, res=32),
        spp=8, seed=5, ci=True, sample_range=SUN_RANGE,
        expected=floor_expectation(_sun_floor_value, sub=4)))  # fmt: skip
    for scale, ci in ((1e-3, True), (1e5, False)):
        cases.append(Case(
            f"scene scale {scale:g}", "geometry", {"scale": scale}, "neighbour",
            "the same box at scale 1 (radiance does not depend on the scale)",
            lambda _d, s=scale: box_scene(s), spp=32, seed=5, ci=ci,
            neighbour=lambda _d: box_scene(1.0), neighbour_spp=32, blocks=2))  # fmt: skip
    # Flattened relative to the camera (pyrt/flatten.py world_offset); in world coordinates
    # offset_origin's 2e-6 max|p| (2 units at 1e6) made this box 6.8% too bright.
    cases.append(Case(
        "scene 1e6 from the origin", "geometry", {"offset": 1e6, "scale": 16}, "neighbour",
        "the same box (scale 16, float32-exact coordinates) at the origin",
        lambda _d: box_scene(16.0, (1e6, 1e6, 1e6)), spp=32, seed=5, ci=True,
        neighbour=lambda _d: box_scene(16.0), neighbour_spp=32, blocks=2))  # fmt: skip
    cases.append(Case(
        "scene 1e6 from the origin, 4096 units wide", "geometry",
        {"offset": 1e6, "scale": 1024}, "neighbour",
        "the same box (scale 1024, float32-exact coordinates) at the origin",
        lambda _d: box_scene(1024.0, (1e6, 1e6, 1e6)), spp=32, seed=5, ci=False,
        neighbour=lambda _d: box_scene(1024.0), neighbour_spp=32, blocks=2))  # fmt: skip
    cases.append(
        Case(
            "degenerate triangles",
            "geometry",
            {"mesh": "2 floor + 4 degenerate triangles"},
            "closed form",
            "rho/pi E cos on a sun-lit floor mesh; its zero-area triangles (equal corners, "
            "collinear, a point, 1e-12 high) hide nothing",
            lambda d: floor_scene(
                sun,
                eye=(0, 0, 3),
                fov=40,
                floor=False,
                extra_surfaces=[
                    {"type": "mesh", "filename": _obj(d, _degenerate_floor()), "material": "floor"}
                ],
            ),
            spp=8,
            seed=5,
            sample_range=SUN_RANGE,
            ci=True,
            expected=floor_expectation(_sun_floor_value, sub=2, occluded=_outside_square(2.0)),
        )
    )
    cases.append(
        Case(
            "zero-area triangle surface",
            "geometry",
            {"triangle": "collinear corners"},
            "unsupported",
            "a lone triangle surface of zero area: loading must fail with one line",
            lambda _d: floor_scene(sun, extra_surfaces=_triangles_floor(_degenerate_floor()[3:4])),
            ci=False,
        )
    )
    cases.append(
        Case(
            "sliver triangles",
            "geometry",
            {"triangles": 8000, "aspect": "1e3"},
            "closed form",
            "rho/pi E cos on a sun-lit floor cut into 8000 slivers (0.002 x 2): no cracks",
            lambda _d: floor_scene(
                sun,
                eye=(0, 0, 3),
                fov=40,
                floor=False,
                extra_surfaces=_triangles_floor(_sliver_fan(8000)),
            ),
            spp=8,
            seed=5,
            sample_range=SUN_RANGE,
            ci=False,
            expected=floor_expectation(_sun_floor_value, sub=2, occluded=_outside_square(2.0)),
        )
    )
    cases.append(Case(
        "coincident surfaces", "geometry", {"copies": 2}, "closed form",
        "rho/pi E cos: two coincident floors of one material render as one",
        lambda _d: floor_scene(sun, extra_surfaces=[
            {"type": "quad", "size": 2 * FLOOR_HALF, "material": "floor"}]),
        spp=8, seed=5, ci=False, sample_range=SUN_RANGE,
        expected=floor_expectation(_sun_floor_value)))  # fmt: skip
    for triangles, ci in ((2_000_000, False), (20_000, True)):
        cases.append(Case(
            f"mesh {triangles:g} triangles", "geometry",
            {"triangles": triangles, "instancing": "none (fallback)"}, "furnace",
            "1: a white displaced sphere under a uniform sky (albedo 1, no roulette)",
            lambda d, n=triangles: _mesh_scene(d, n), spp=4, seed=5, ci=ci, energy_bound=1.0,
            expected=_furnace_one))  # fmt: skip
    cases.append(Case(
        "instancing 1e7 triangles", "geometry", {"instances": 100, "triangles": 100_000},
        "unsupported", "pyrt has no instancing: loading must fail with one line",
        lambda _d: {"camera": {"resolution": [16, 16]},
                    "surfaces": [{"type": "instance", "count": 100}]},
        ci=True))  # fmt: skip
    return cases


def _outside_square(half: float):
    def outside(o, d):
        hit, _ = rect_hit(o, d, 0.0, half)
        return ~hit

    return outside


# -- sampling: a floor lit by a quad light -----------------------------------------------------

LAMP_HALF, LAMP_L = 0.25, 10.0


def area_floor(res=32, fov=40.0, eye=(0, 0, 3), at=(0, 0, 0), sampler=None) -> dict:
    scene = floor_scene(
        [_area_light(LAMP_HALF, LAMP_L, (0.4, 0.0, 1.0))],
        eye=eye,
        at=at,
        fov=fov,
        res=res,
        extra_materials=[{"name": "lamp", "type": "emission", "color": LAMP_L}],
    )
    if sampler:
        scene["sampler"] = sampler
    return scene


def _area_floor_expectation(sub=2):
    corners = _rect_corners(LAMP_HALF, (0.4, 0.0, 1.0))

    def under(o, d):
        hit, _ = rect_hit(o - np.array([0.4, 0.0, 1.0]), d, 0.0, LAMP_HALF)
        return hit

    return floor_expectation(
        lambda p: LAMP_L * polygon_irradiance(p, corners), sub=sub, occluded=under
    )


def sampling_cases() -> list[Case]:
    cases = [
        Case(
            "1 spp",
            "sampling",
            {"spp": 1},
            "closed form",
            "rho/pi L x polygon irradiance; the variance of one sample from a 16-spp render",
            lambda _d: area_floor(),
            spp=1,
            seed=6,
            ci=True,
            blocks=2,
            expected=_area_floor_expectation(),
            one_sample_variance_spp=16,
        ),
        Case(
            "1e5 spp on one pixel",
            "sampling",
            {"spp": 100_000, "resolution": 1},
            "closed form",
            "rho/pi L x polygon irradiance over the pixel's footprint",
            lambda _d: area_floor(res=1, fov=2.0, at=(0.1, 0.0, 0.0)),
            spp=100_000,
            seed=6,
            ci=True,
            blocks=1,
            expected=_area_floor_expectation(sub=16),
        ),
    ]
    for seed, ci in ((0, True), (2**32 - 1, True)):
        cases.append(Case(
            f"seed {seed}", "sampling", {"seed": seed}, "closed form",
            "rho/pi L x polygon irradiance on the floor", lambda _d: area_floor(), spp=32,
            seed=seed, ci=ci, expected=_area_floor_expectation()))  # fmt: skip
    for threshold, ci in ((1e-6, True), (10.0, True)):
        cases.append(Case(
            f"adaptive threshold {threshold:g}", "sampling", {"threshold": threshold,
                                                              "min": 16, "max": 64},
            "closed form", "rho/pi L x polygon irradiance on the floor",
            lambda _d: area_floor(), spp=64, seed=6, ci=ci,
            adaptive={"min_samples": 16, "max_samples": 64, "threshold": threshold},
            expected=_area_floor_expectation()))  # fmt: skip
    return cases


def mitsuba_cases() -> list[Case]:
    """Two cases against Mitsuba 3 (the full matrix only: Mitsuba renders take a while)."""
    spheres = {
        "camera": _camera((0, 1.0, 3.6), (0, 0.4, 0), fov=20, res=[32, 16]),
        "background": 0.1,
        "integrator": {"type": "path tracer mis", "max bounces": 4},
        "materials": [
            {"name": "floor", "type": "diffuse", "color": 0.5},
            {"name": "lamp", "type": "emission", "color": 8.0},
            {"name": "cu", "type": "rough conductor", "material": "Cu", "alpha": 1e-4},
            {"name": "glass", "type": "dielectric", "ior": 3.0},
        ],
        "surfaces": [
            {"type": "quad", "size": 6, "material": "floor",
             "transform": {"rotate": [-90, 1, 0, 0]}},
            {"type": "quad", "size": [2.0, 1.0], "material": "lamp",
             "transform": [{"rotate": [120, 1, 0, 0]}, {"translate": [0, 2.2, 1.5]}]},
            {"type": "sphere", "radius": 0.4, "material": "cu",
             "transform": {"translate": [-0.45, 0.4, 0]}},
            {"type": "sphere", "radius": 0.4, "material": "glass",
             "transform": {"translate": [0.45, 0.4, 0]}},
        ],
    }  # fmt: skip
    return [
        Case(
            "copper alpha 1e-4 and glass ior 3 vs Mitsuba",
            "conductors",
            {"alpha": 1e-4, "metal": "Cu", "glass ior": 3.0},
            "mitsuba",
            "Mitsuba 3 (scalar_rgb) renders of the exported scene, 8 seeds x 64 spp",
            lambda _d: spheres,
            spp=256,
            seed=7,
            ci=False,
            blocks=4,
            mitsuba_spp=64,
        ),
    ]


def all_cases() -> list[Case]:
    return [
        *conductor_cases(),
        *mitsuba_cases(),
        *dielectric_cases(),
        *media_cases(),
        *texture_cases(),
        *light_cases(),
        *geometry_cases(),
        *sampling_cases(),
    ]


CASES = all_cases()


def select(subset: str = "full", only: str | None = None) -> list[Case]:
    if subset not in ("ci", "full"):
        raise ValueError(f"unknown subset '{subset}' (ci or full)")
    if only is not None and only not in GROUPS:
        raise ValueError(f"unknown group '{only}' (choose from {', '.join(GROUPS)})")
    return [c for c in CASES if (subset == "full" or c.ci) and (only is None or c.group == only)]


# ---- the runner -------------------------------------------------------------------------------


def load(data: dict, directory: Path) -> Scene:
    return parse_scene(Node(data, "<stress scene>"), directory)


def _per_test_level(tests: int) -> float:
    """The Sidak-corrected level of one of ``tests`` tests for ALPHA over all of them."""
    return -math.expm1(math.log1p(-ALPHA) / max(tests, 1))


def _z_threshold(tests: int) -> float:
    return NormalDist().inv_cdf(1.0 - _per_test_level(tests) / 2.0)


def _blocks(a: np.ndarray, blocks: int) -> np.ndarray:
    """Sums over a blocks x blocks grid of (H, W, C) (uneven edges go to the last block)."""
    h, w = a.shape[:2]
    ys = np.linspace(0, h, blocks + 1).astype(int)
    xs = np.linspace(0, w, blocks + 1).astype(int)
    return np.array([[a[ys[i]:ys[i + 1], xs[j]:xs[j + 1]].sum(axis=(0, 1))
                      for j in range(blocks)] for i in range(blocks)])  # fmt: skip


@dataclass
class Estimate:
    """A noisy image: the mean, the variance of the mean and the samples of each pixel."""

    mean: np.ndarray  # (H, W, 3)
    var: np.ndarray  # (H, W, 3) variance of the mean
    count: np.ndarray  # (H, W, 1) samples

    @classmethod
    def exact(cls, image: np.ndarray) -> Estimate:
        return cls(image, np.zeros_like(image), np.full(image.shape[:2] + (1,), np.inf))


def bernstein(var_mean: np.ndarray, n: np.ndarray, sample_range: float, level: float):
    """The empirical Bernstein bound (Maurer and Pontil 2009) on |mean - expectation| of n
    independent samples in an interval of width ``sample_range`` at ``level`` (two-sided):
    sqrt(2 V L / n) + 7 B L / (3 (n - 1)), L = ln(4 / level), V the pooled sample variance
    (n var_mean). Valid however skewed the samples are (rare zero-weight events)."""
    log_term = math.log(4.0 / level)
    v = var_mean * n
    return np.sqrt(2.0 * v * log_term / n) + 7.0 * sample_range * log_term / (
        3.0 * np.maximum(n - 1.0, 1.0)
    )


def agreement(
    est: Estimate,
    ref: Estimate,
    slack: np.ndarray | float,
    blocks: int,
    sample_range: float | None = None,
) -> tuple[float, str, list[str]]:
    """(the worst (|diff| - slack) / bound over the tests, the bound's kind, failure lines)
    for blocks x blocks regions and the whole image, per channel; passes where <= 1.

    Without ``sample_range`` the bound is z sigma, sigma from both variances of the mean and
    z the normal quantile at the Sidak-corrected level; with it (samples known to lie in an
    interval that wide: weights of an albedo-1 furnace), the empirical Bernstein bound of
    each estimate at half that level, summed, which stays valid for skewed samples whose
    rare events a normal bound from the sample variance misses."""
    shape = est.mean.shape
    slack = np.broadcast_to(slack, shape)
    ones = np.ones(shape[:2] + (1,))
    levels = sorted({blocks, 1})
    tests = sum(b * b * shape[2] for b in levels)
    level = _per_test_level(tests)
    z = _z_threshold(tests)
    worst, lines = -np.inf, []
    for b in levels:
        n = _blocks(ones, b)
        m, r = _blocks(est.mean, b) / n, _blocks(ref.mean, b) / n
        s = _blocks(slack, b) / n
        rounding = ROUNDING * np.maximum(np.abs(m), np.abs(r))
        if sample_range is None:
            v = (_blocks(est.var, b) + _blocks(ref.var, b)) / n**2
            bound = z * np.sqrt(v + rounding**2)
        else:
            bound = rounding * z
            for e in (est, ref):
                if np.isfinite(e.count).all():
                    samples = _blocks(np.broadcast_to(e.count, shape), b)
                    v_mean = _blocks(e.var, b) / n**2
                    bound = bound + bernstein(v_mean, samples, sample_range, level / 2)
        ratio = (np.abs(m - r) - s) / np.maximum(bound, 1e-30)
        worst = max(worst, float(ratio.max()))
        for idx in zip(*np.nonzero(ratio > 1.0), strict=True):
            i, j, c = (int(v) for v in idx)
            lines.append(
                f"block {i},{j}/{b} channel {c}: {m[idx]:.7g} vs {r[idx]:.7g} "
                f"(bound {bound[idx]:.3g}, slack {s[idx]:.3g}, ratio {ratio[idx]:.2f})"
            )
    kind = f"z {z:.2f}" if sample_range is None else f"Bernstein B {sample_range:g}"
    return worst, kind, lines[:8]


def energy_excess(est: Estimate, bound: float, blocks: int, sample_range: float | None) -> float:
    """The worst (block mean - bound) over its statistical allowance (one-sided, as in
    agreement); <= 1 passes."""
    ones = np.ones(est.mean.shape[:2] + (1,))
    levels = sorted({blocks, 1})
    tests = sum(b * b * est.mean.shape[2] for b in levels)
    z = _z_threshold(tests)
    worst = -np.inf
    for b in levels:
        n = _blocks(ones, b)
        m = _blocks(est.mean, b) / n
        v_mean = _blocks(est.var, b) / n**2
        if sample_range is None:
            allow = z * np.sqrt(v_mean + (ROUNDING * bound) ** 2)
        else:
            samples = _blocks(np.broadcast_to(est.count, est.mean.shape), b)
            allow = ROUNDING * bound * z + bernstein(v_mean, samples, sample_range,
                                                     _per_test_level(tests))  # fmt: skip
        worst = max(worst, float(((m - bound) / np.maximum(allow, 1e-30)).max()))
    return worst


def world_camera(flat) -> np.ndarray:
    """The flat scene's camera record with its origin in world space (a far scene is
    flattened relative to the camera: FlatScene.world_offset), for the closed forms."""
    camera = flat.camera.copy()
    if np.any(flat.world_offset != 0.0):
        camera["origin"] = camera["origin"].astype(np.float64) + flat.world_offset
    return camera


def _render(scene: Scene, spp: int, seed: int, adaptive: dict | None, extra_flags=frozenset()):
    from .adaptive import AdaptiveSettings
    from .flatten import flatten
    from .render import Renderer

    flat = flatten(scene)
    flat.flags |= set(extra_flags)
    renderer = Renderer(scene, flat=flat)
    if adaptive is not None:
        return renderer, renderer.render(seed=seed, adaptive=AdaptiveSettings(**adaptive))
    return renderer, renderer.render(spp=spp, seed=seed)


def run_case(case: Case, extra_flags: frozenset[str] = frozenset()) -> CaseResult:
    """Render one case in a fresh Renderer and hold it to its checks. ``extra_flags`` are
    added to the kernel build: the tests' negative control passes BROKEN_BSDF_WEIGHT."""
    result = CaseResult(case.name, case.group, case.params, case.check, case.reference, False,
                        spp=case.spp, note=case.note)  # fmt: skip
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracing = tracemalloc.is_tracing()
    if not tracing:
        tracemalloc.start()
    tracemalloc.reset_peak()
    t0 = time.perf_counter()
    try:
        with tempfile.TemporaryDirectory(prefix="pyrt-stress-") as tmp:
            _run(case, Path(tmp), result, extra_flags)
    except Exception as exc:  # a broken case is a failed case, and the matrix goes on
        message = " ".join(str(exc).split()) or type(exc).__name__
        result.failures.append(f"{type(exc).__name__}: {message}")
    finally:
        result.wall_seconds = time.perf_counter() - t0
        result.host_peak_mib = tracemalloc.get_traced_memory()[1] / 2**20
        if not tracing:
            tracemalloc.stop()
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        result.rss_growth_mib = (rss1 - rss0) / 1024  # ru_maxrss is in KiB on Linux
    result.passed = not result.failures
    return result


_EXPECTED: dict[tuple[str, bytes], Expectation] = {}


def _run(case: Case, tmp: Path, result: CaseResult, extra_flags) -> None:
    data = case.scene(tmp)
    if case.check == "unsupported":
        try:
            load(data, tmp)
        except SceneError as exc:
            result.error = str(exc)
            if "\n" in result.error:
                result.failures.append("the load error is not one line")
        else:
            result.failures.append("the scene loaded, but pyrt has no such feature")
        return
    scene = load(data, tmp)
    renderer, r = _render(scene, case.spp, case.seed, case.adaptive, extra_flags)
    result.resolution = (renderer.width, renderer.height)
    result.render_seconds = r.stats.seconds
    result.spp = r.stats.samples_per_pixel
    result.dropped_samples = r.stats.dropped_samples
    mean = r.image.astype(np.float64)
    var = r.variance_of_mean.astype(np.float64)
    est = Estimate(mean, var, r.sample_count.astype(np.float64)[..., None])
    result.finite = bool(np.isfinite(mean).all() and np.isfinite(var).all())
    result.image_mean = [float(v) for v in mean.mean(axis=(0, 1))]
    if result.dropped_samples:
        result.failures.append(f"{result.dropped_samples} NaN/Inf samples dropped")
    if not result.finite:
        result.failures.append("the image holds NaN or Inf")
        return
    if case.one_sample_variance_spp:
        # one sample's variance is not in a 1-spp render: take it from an independent render
        _, aux = _render(scene, case.one_sample_variance_spp, case.seed + 1, None, extra_flags)
        est.var = aux.variance.astype(np.float64) / np.maximum(est.count, 1)
    if case.energy_bound is not None:
        result.energy_bound = case.energy_bound
        result.energy = energy_excess(est, case.energy_bound, case.blocks, case.sample_range)
        if result.energy > 1.0:
            result.failures.append(
                f"energy: a block mean is {result.energy:.2f} x its allowance over "
                f"{case.energy_bound:g}"
            )
    ref, slack = None, 0.0
    if case.expected is not None:
        camera = world_camera(renderer.flat)
        key = (case.name, camera.tobytes())
        if key not in _EXPECTED:  # the negative control renders a case again: compute once
            _EXPECTED[key] = case.expected(camera)
        e = _EXPECTED[key]
        ref, slack = Estimate.exact(e.image), e.slack
    elif case.neighbour is not None:
        twin = load(case.neighbour(tmp), tmp)
        _, n = _render(twin, case.neighbour_spp or case.spp, case.seed + 1000, None, extra_flags)
        if n.stats.dropped_samples:
            result.failures.append(f"neighbour: {n.stats.dropped_samples} samples dropped")
        ref = Estimate(n.image.astype(np.float64), n.variance_of_mean.astype(np.float64),
                       n.sample_count.astype(np.float64)[..., None])  # fmt: skip
    elif case.check == "mitsuba":
        from .compare import render_mitsuba_seeds

        images = render_mitsuba_seeds(scene, case.mitsuba_spp, range(1, 1 + case.mitsuba_seeds))
        k = len(images)
        ref = Estimate(
            images.mean(axis=0),
            images.var(axis=0, ddof=1) / k,
            np.full(images.shape[1:3] + (1,), float(k * case.mitsuba_spp)),
        )
    if ref is None:
        result.failures.append("the case has no reference")
        return
    result.reference_mean = [float(v) for v in ref.mean.mean(axis=(0, 1))]
    result.agreement, result.bound, lines = agreement(est, ref, slack, case.blocks,
                                                      case.sample_range)  # fmt: skip
    result.failures += lines


def _program_key(flat, extra_flags) -> tuple:
    return tuple(sorted(flat.flags | set(extra_flags))), tuple(sorted(flat.defines.items()))


def _scenes(case: Case, tmp: Path) -> list[tuple[str, Scene]]:
    """The case's scene, and its neighbour's if it has one, loaded (in ``tmp``)."""
    out = [("scene", load(case.scene(tmp), tmp))]
    if case.neighbour is not None:
        out.append(("neighbour", load(case.neighbour(tmp), tmp)))
    return out


def _prebuild_one(name: str, which: str, extra_flags: frozenset[str]) -> float:
    """In a worker process: build the program of one case's scene (or neighbour's) as
    run_case's Renderer does, its first launch included, so that both caches (pyrt's
    binaries, PoCL's kernels for the work-group size) hold it. Returns the seconds."""
    from .flatten import flatten
    from .render import Renderer

    case = next(c for c in CASES if c.name == name)
    with tempfile.TemporaryDirectory(prefix="pyrt-stress-") as tmp:
        scene = dict(_scenes(case, Path(tmp)))[which]
        flat = flatten(scene)
        flat.flags |= set(extra_flags)
        return Renderer(scene, flat=flat).build_seconds


def prebuild(jobs: list[tuple[Case, frozenset[str]]], workers: int | None = None) -> dict:
    """Compile the distinct kernel programs of ``jobs`` (cases and the extra flags they run
    with) into the kernel caches, ``workers`` processes at once (default: the machine's CPUs,
    at most 4): kernel compiles are single-threaded, and cold they are most of a subset's
    time. run_case then loads each program from the caches. Returns {"programs": distinct
    programs, "seconds": wall time}."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from .flatten import flatten

    start = time.perf_counter()
    todo: dict[tuple, tuple[str, str, frozenset[str]]] = {}
    with tempfile.TemporaryDirectory(prefix="pyrt-stress-") as tmp:
        for case, extra in jobs:
            if case.check == "unsupported":
                continue
            for which, scene in _scenes(case, Path(tmp)):
                key = _program_key(flatten(scene), extra)
                todo.setdefault(key, (case.name, which, frozenset(extra)))
    workers = workers or min(os.cpu_count() or 1, 4)
    if len(todo) > 1 and workers > 1:
        spawn = multiprocessing.get_context("spawn")  # no OpenCL state forked into a child
        with ProcessPoolExecutor(min(workers, len(todo)), mp_context=spawn) as pool:
            list(pool.map(_prebuild_one, *zip(*todo.values(), strict=True)))
    else:  # nothing to overlap: here, one after another
        for job in todo.values():
            _prebuild_one(*job)
    return {"programs": len(todo), "seconds": time.perf_counter() - start}


def run(cases: list[Case], progress: Callable[[CaseResult], None] | None = None,
        extra_flags: frozenset[str] = frozenset(), parallel_build: bool = True,
        ) -> list[CaseResult]:  # fmt: skip
    """Run the cases one after another (after compiling their programs in parallel,
    ``prebuild``, unless ``parallel_build`` is False)."""
    if parallel_build:
        prebuild([(case, extra_flags) for case in cases])
    results = []
    for case in cases:
        res = run_case(case, extra_flags)
        results.append(res)
        if progress is not None:
            progress(res)
    return results


# ---- the table --------------------------------------------------------------------------------


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def markdown(results: list[CaseResult], subset: str, seconds: float, machine: str = "") -> str:
    passed = sum(r.passed for r in results)
    lines = [
        "# Numerical stability stress matrix",
        "",
        "Generated by `pyrt stress --subset full --markdown docs/stress.md` (pyrt/stress.py); "
        "do not edit by hand.",
        "",
        f"Subset `{subset}`: {len(results)} cases, {passed} passed, "
        f"{len(results) - passed} failed; {seconds:.0f} s in all{machine}.",
        "",
        "Checks: `closed form` (an expected image computed in float64 from the camera's rays, "
        "averaged over each pixel's box filter; its own error, the pixel average with 2s x 2s "
        "against s x s points, a quadrature with 2n against n nodes and float32's resolution "
        "where a case depends on it (stated in its reference), is the slack), "
        "`furnace` (the closed form 1), `neighbour` (a well-conditioned scene with the same "
        "expected image, another seed), `mitsuba` (Mitsuba 3 renders of the exported scene), "
        "`unsupported` (loading must fail with a one-line error). Agreement: on blocks of the "
        "image and on the whole image, per channel, |mean - reference| - slack <= bound, at "
        f"a {ALPHA:g} chance per case that a correct renderer fails (Sidak-corrected over the "
        "tests of the case). The bound is `z` sigma (sigma from the render's variance of the "
        "mean plus the reference's, and 1e-5 of the value for float32 accumulation; z the "
        "two-sided normal quantile), or, where every sample is known to lie in an interval of "
        "width B (`Bernstein B`), the empirical Bernstein bound sqrt(2 V L / n) + 7 B L / "
        "(3 (n - 1)) (Maurer and Pontil 2009; V the pooled sample variance, n the samples, L = "
        "ln(4 / level)) of each estimate, which holds for skewed samples (rare zero-weight "
        "events of a nearly smooth microfacet lobe). `agreement` is the worst (|diff| - "
        "slack) / bound (<= 1 passes); `energy` the worst (block mean - energy bound) / its "
        "allowance, the same one-sided (<= 1 passes). Dropped: NaN/Inf samples dropped (must "
        "be 0). Time: the sample passes / the whole case (scene, BVH, kernel cache load, "
        "render, reference; the kernels are compiled before the cases, in parallel). "
        "Memory: tracemalloc peak of the case (Python and numpy: "
        "scene, flattening, BVH, images; not PoCL's own allocations) / growth of the "
        "process's ru_maxrss high-water mark (0 when an earlier case went higher).",
        "",
        "| group | case | parameters | check: reference | resolution | spp | dropped | energy "
        "| agreement "
        "| result | time (s) | memory (MiB) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        params = ", ".join(f"{k} {_fmt(v)}" for k, v in r.params.items())
        energy = "" if r.energy is None else f"{r.energy:.2f} (E <= {r.energy_bound:g})"
        if r.check == "unsupported":
            z = "-"
            status = ("load error: " + r.error.replace("|", "\\|")) if r.passed else "FAIL"
            times, memory, spp, dropped, res = "-", "-", "-", "-", "-"
        else:
            z = "" if r.agreement is None else f"{r.agreement:.2f} ({r.bound})"
            status = (
                "pass" if r.passed else "FAIL: " + "; ".join(r.failures)[:300].replace("|", "\\|")
            )
            times = f"{r.render_seconds:.2f} / {r.wall_seconds:.1f}"
            memory = f"{r.host_peak_mib:.0f} / {r.rss_growth_mib:.0f}"
            spp, dropped = str(r.spp), str(r.dropped_samples)
            res = f"{r.resolution[0]}x{r.resolution[1]}"
        reference = r.reference.replace("|", "\\|")
        lines.append(
            f"| {r.group} | {r.name} | {params} | {r.check}: {reference} | {res} | {spp} "
            f"| {dropped} "
            f"| {energy} | {z} | {status} | {times} | {memory} |"
        )
    notes = [r for r in results if r.note and not r.passed]
    if notes:
        lines += ["", "## Failures and their causes", ""]
        lines += [f"- {r.name}: {r.note}" for r in notes]
    return "\n".join(lines) + "\n"
