"""Lights rendered by the path tracer, against closed forms, against their own limits and
against Mitsuba.

Most scenes are a camera looking straight down at a diffuse plane (albedo RHO) with max
bounces 1, so a pixel's expected value is RHO / pi times the irradiance averaged over the
pixel's footprint on the plane (the box filter jitters uniformly over it); that average is
computed by Gauss-Legendre quadrature of the closed form. Pixels are compared one by one with
Student's t bound (the pixel's own sample variance, spp - 1 degrees of freedom) at a
Sidak-corrected level over all pixels of a test, so a test fails by chance with probability
about ALPHA; the same bound rules out fireflies. Fixed seeds make every run repeat. A spot of
radius r, whose falloff applies at each point of its sphere, has no closed form: its reference
is a numerical integral over the sphere (spot_sphere_irradiance), checked against a plain sum
over the sphere's surface."""

from __future__ import annotations

import json
import math
from collections.abc import Callable

import numpy as np
import pytest
from harness import scene_from_dict
from numpy.typing import ArrayLike
from scipy import stats

import pyrt

ALPHA = 1e-3
RHO = 0.5
FLOAT_REL = 2e-5  # float32 kernels and Welford means: relative error floor of a pixel value


# ---- scene and expectation helpers --------------------------------------------------------


def plane_scene(
    lights: list[dict],
    height: float = 2.0,
    fov: float = 60.0,
    res: int = 20,
    integrator: str = "path tracer mis",
    max_bounces: int = 1,
    plane: dict | None = None,
    extra: list[dict] | None = None,
    camera_xy: tuple[float, float] = (0.0, 0.0),
) -> dict:
    cx, cy = camera_xy
    floor = plane or {"type": "quad", "size": 40, "material": "plane"}
    return {
        "background": 0,
        "camera": {
            "transform": {"from": [cx, cy, height], "at": [cx, cy, 0], "up": [0, 1, 0]},
            "vertical fov": fov,
            "resolution": [res, res],
        },
        "integrator": {"type": integrator, "max bounces": max_bounces},
        "materials": [
            {"name": "plane", "type": "diffuse", "color": RHO},
            {"name": "black", "type": "diffuse", "color": 0.0},
        ],
        "surfaces": [floor, *lights, *(extra or [])],
    }


def footprint_points(data: dict, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre points on the plane z = 0 of every pixel's footprint for the downward
    camera of plane_scene: (H, W, nodes^2, 3) points and (nodes^2,) weights summing to 1."""
    cam = data["camera"]
    res = cam["resolution"][0]
    cx, cy, height = cam["transform"]["from"]
    tan = math.tan(math.radians(cam["vertical fov"]) / 2)
    g, w = np.polynomial.legendre.leggauss(nodes)
    s = 0.5 * (g + 1.0)
    px = np.arange(res)[:, None] + s[None, :]  # (res, nodes)
    x = cx + height * (2 * px / res - 1) * tan
    y = cy + height * (1 - 2 * px / res) * tan
    xx = np.broadcast_to(x[None, :, None, :], (res, res, nodes, nodes))
    yy = np.broadcast_to(y[:, None, :, None], (res, res, nodes, nodes))
    pts = np.stack([xx, yy, np.zeros_like(xx)], axis=-1).reshape(res, res, nodes * nodes, 3)
    weights = np.outer(w, w).ravel() / 4.0
    return pts, weights


def expected_image(data: dict, irradiance, nodes: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """RHO / pi times the footprint average of irradiance(points) -> (..., 3); and the
    quadrature error estimated against twice the nodes."""
    out = []
    for n in (nodes, 2 * nodes):
        pts, w = footprint_points(data, n)
        e = np.asarray(irradiance(pts), dtype=np.float64)
        e = np.broadcast_to(e if e.ndim == pts.ndim else e[..., None], pts.shape)
        out.append(RHO / math.pi * np.einsum("hwkc,k->hwc", e, w))
    return out[1], np.abs(out[1] - out[0])


def load(data: dict) -> pyrt.Scene:
    return scene_from_dict(json.loads(json.dumps(data)))  # tuples become JSON lists


def render(data: dict, spp: int, seed: int = 1) -> pyrt.RenderResult:
    result = pyrt.render(load(data), spp=spp, seed=seed)
    assert np.all(np.isfinite(result.image)) and np.all(np.isfinite(result.variance))
    assert result.stats.dropped_samples == 0
    return result


def t_threshold(spp: int, tests: int) -> float:
    return float(stats.t.ppf(1.0 - (1.0 - (1.0 - ALPHA) ** (1.0 / tests)) / 2.0, spp - 1))


def block_sums(a: np.ndarray, block: int) -> np.ndarray:
    h, w = a.shape[:2]
    return a.reshape(h // block, block, w // block, block, *a.shape[2:]).sum(axis=(1, 3))


def assert_matches(
    result: pyrt.RenderResult,
    expected: np.ndarray,
    quad_error: np.ndarray,
    spp: int,
    mask: np.ndarray | None = None,
    block: int = 1,
    what: str = "",
) -> None:
    """Every pixel (block=1, Student's t bound) or every block x block region mean (normal
    bound: where a light's edge leaves few lit samples in a pixel, the pixel's own variance
    is not yet a good estimate) within the bound of its expectation. mask leaves pixels out."""
    mask = np.ones(expected.shape[:2], bool) if mask is None else mask
    m = mask[..., None].astype(np.float64)
    count = np.maximum(block_sums(m, block), 1.0)
    mean = block_sums(m * result.image, block) / count
    want = block_sums(m * expected, block) / count
    var = block_sums(m * result.variance_of_mean, block) / count**2
    err = block_sums(m * quad_error, block) / count
    sigma = np.sqrt(var + (FLOAT_REL * np.abs(want)) ** 2 + err**2 + 1e-30)
    z = (mean - want) / sigma
    used = block_sums(m, block)[..., 0] > 0
    tests = int(used.sum()) * 3
    if block == 1:
        threshold = t_threshold(spp, tests)
    else:
        threshold = float(stats.norm.ppf(1.0 - (1.0 - (1.0 - ALPHA) ** (1.0 / tests)) / 2.0))
    worst = np.unravel_index(int(np.argmax(np.where(used[..., None], np.abs(z), 0))), z.shape)
    assert np.all(np.abs(z[used]) <= threshold), (
        f"{what}: region {worst[:2]} channel {worst[2]}: {mean[worst]:.6g} vs expected "
        f"{want[worst]:.6g} (z = {z[worst]:.2f}, bound {threshold:.2f})"
    )


def point_irradiance(position, intensity, falloff=None):
    """E = I f cos(theta) / d^2 on the plane z = 0 (normal +z), for points (..., 3)."""
    position = np.asarray(position, np.float64)
    intensity = np.asarray(intensity, np.float64)

    def e(p: np.ndarray) -> np.ndarray:
        to = position - p
        d2 = (to**2).sum(axis=-1)
        cos = np.maximum(to[..., 2], 0.0) / np.sqrt(d2)
        f = 1.0 if falloff is None else falloff(-to / np.sqrt(d2)[..., None])
        return intensity * (f * cos / d2)[..., None]

    return e


def smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def spot_falloff(axis, cutoff_degrees: float, blur: float):
    axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    one_minus_cos_c = 1.0 - math.cos(math.radians(cutoff_degrees))

    def f(emit: np.ndarray) -> np.ndarray:
        t = one_minus_cos_c - 0.5 * ((emit - axis) ** 2).sum(axis=-1)
        s = one_minus_cos_c * blur
        return np.where(t <= 0, 0.0, np.where(t >= s, 1.0, smoothstep(t / max(s, 1e-300))))

    return f


# ---- delta lights: inverse square, cosine law, spot falloff, sun elevations ---------------


@pytest.mark.parametrize("position", [(0.3, -0.2, 1.0), (-0.6, 0.4, 0.4)])
def test_point_light_follows_inverse_square_and_cosine_law(position):
    power = np.array([40.0, 25.0, 10.0])
    light = {"type": "point light", "power": power.tolist(), "transform": {"translate": position}}
    data = plane_scene([light])
    spp = 32
    result = render(data, spp)
    expected, quad = expected_image(data, point_irradiance(position, power / (4 * math.pi)))
    assert_matches(result, expected, quad, spp, what="point light")


@pytest.mark.parametrize(
    "cutoff, blur", [(25.0, 0.0), (25.0, 0.5), (25.0, 1.0), (89.9, 0.0), (89.9, 1.0)]
)
def test_spot_light_inside_on_the_blurred_edge_and_outside_its_cone(cutoff, blur):
    # the delta spot (radius 0): E = I f cos / d^2 with f the falloff of the direction from
    # the spot to p
    position = np.array([0.1, 0.2, 1.2])
    target = np.array([0.4, 0.0, 0.0])  # a tilted axis: the lit region is an ellipse
    power = np.array([50.0, 40.0, 30.0])
    light = {
        "type": "spot light",
        "power": power.tolist(),
        "cutoff angle": cutoff,
        "cutoff blur": blur,
        "transform": {"from": position.tolist(), "at": target.tolist(), "up": [0, 1, 0]},
    }
    data = plane_scene([light], height=2.0)
    spp = 32
    result = render(data, spp)
    falloff = spot_falloff(target - position, cutoff, blur)
    irradiance = point_irradiance(position, power / (4 * math.pi), falloff)
    expected, quad = expected_image(data, irradiance)
    # classify the pixels by the falloff over a fine grid of their footprints
    pts, _ = footprint_points(data, 12)
    to = pts - position
    f = falloff(to / np.linalg.norm(to, axis=-1, keepdims=True))
    inside, outside = f.min(axis=-1) >= 1.0, f.max(axis=-1) <= 0.0
    edge = (f.min(axis=-1) > 0.0) & (f.max(axis=-1) < 1.0)
    if cutoff < 80:
        assert outside.any() and (inside.any() or blur == 1.0)
        assert np.all(result.image[outside] == 0.0), "light outside the spot's cone"
    if blur > 0 and cutoff < 80:
        assert edge.sum() >= 4, "no pixel on the blurred edge"
    # a hard edge (blur 0) crosses some footprints: quadrature cannot integrate those
    # exactly, so they are left out; all other pixels are compared
    mask = inside | outside | edge if blur == 0 else None
    assert_matches(result, expected, quad, spp, mask, block=4, what=f"spot {cutoff} blur {blur}")


def test_spot_light_of_0_1_degrees_delivers_its_cone_power():
    # the lit disk (radius 1.7e-3) lies inside the centre pixel, whose expected value is the
    # power through the cone, I 2 pi (1 - cos c), over the pixel's footprint area
    cutoff = 0.1
    light = {
        "type": "spot light",
        "power": 10.0,
        "cutoff angle": cutoff,
        "transform": {"from": [0, 0, 1], "at": [0, 0, 0], "up": [0, 1, 0]},
    }
    res, height, fov = 5, 0.5, 4.0
    data = plane_scene([light], height=height, fov=fov, res=res)
    spp = 256
    result = render(data, spp)
    pixel = 2 * height * math.tan(math.radians(fov) / 2) / res
    assert 1.0 * math.tan(math.radians(cutoff)) < pixel / 2
    flux = 10.0 / (4 * math.pi) * 2 * math.pi * (1 - math.cos(math.radians(cutoff)))
    expected = np.zeros((res, res, 3))
    expected[2, 2] = RHO / math.pi * flux / pixel**2
    assert_matches(result, expected, np.zeros_like(expected), spp, what="0.1 degree spot")
    assert result.image[2, 2, 0] > 0


@pytest.mark.parametrize(
    "elevation, angle",
    [(90, 0), (60, 0), (30, 0), (5, 0), (90, 3), (30, 3), (8, 5), (45, 1e-4)],
)
def test_sun_irradiance_at_several_elevations(elevation, angle):
    # the sun's disk lies above the horizon, so E = E0 cos(zenith angle) for any angle
    e0 = np.array([3.0, 2.0, 1.0])
    el = math.radians(elevation)
    towards_sun = [math.cos(el), 0.3 * math.cos(el), math.sin(el)]
    sun = {
        "type": "sun light",
        "irradiance": e0.tolist(),
        "angle": angle,
        "transform": {
            "from": towards_sun,
            "at": [0, 0, 0],
            "up": [0, 0.3, 1] if elevation == 90 else [0, 0, 1],
        },
    }
    data = plane_scene([sun])
    spp = 16
    result = render(data, spp)
    cos = math.sin(el) / math.sqrt(1 + 0.09 * math.cos(el) ** 2)
    expected = np.broadcast_to(RHO / math.pi * e0 * cos, result.image.shape)
    assert_matches(result, expected, np.zeros_like(expected), spp, what=f"sun at {elevation}")


# ---- extended lights: closed forms and limits ---------------------------------------------


@pytest.mark.parametrize(
    "radius, integrator",
    [
        (0.5, "path tracer mis"),
        (0.05, "path tracer mis"),
        (0.5, "path tracer nee"),
        (0.05, "path tracer nee"),
        (0.5, "path tracer mats"),  # BSDF sampling alone: only a large sphere converges fast
    ],
)
def test_sphere_light_irradiance_equals_point_light_above_the_horizon(radius, integrator):
    # a sphere of radiance L = P / (4 pi^2 r^2) wholly above a point's horizon gives
    # E = pi L (r / d)^2 cos(theta) = P / (4 pi) cos(theta) / d^2 exactly; it sits above the
    # camera, which does not see it
    height = 0.3
    centre = (0.3, -0.2, height + 1.2 * radius + 0.1)
    power = np.array([60.0, 40.0, 20.0])
    light = {
        "type": "point light",
        "power": power.tolist(),
        "radius": radius,
        "transform": {"translate": centre},
    }
    data = plane_scene([light], height=height, res=12, integrator=integrator)
    spp = 128
    result = render(data, spp)
    expected, quad = expected_image(data, point_irradiance(centre, power / (4 * math.pi)))
    assert_matches(result, expected, quad, spp, what=f"sphere light r={radius} ({integrator})")


def cap_irradiance(centre, radius: float, radiance, normal=(0.0, 0.0, 1.0), nodes: int = 400):
    """Exact irradiance L * integral over the sphere's cap of max(0, n . w) dw, also where the
    cap crosses the horizon: over phi in closed form, over cos theta by Gauss-Legendre."""
    centre = np.asarray(centre, np.float64)
    n = np.asarray(normal, np.float64)
    g, w = np.polynomial.legendre.leggauss(nodes)

    def e(p: np.ndarray) -> np.ndarray:
        to = centre - p
        d = np.linalg.norm(to, axis=-1)
        cos_beta = (to @ n) / d
        sin_beta = np.sqrt(np.maximum(0.0, 1 - cos_beta**2))
        cos_alpha = np.sqrt(np.maximum(0.0, 1 - (radius / d) ** 2))
        # cos theta' on [cos alpha, 1]
        c = cos_alpha[..., None] + (1 - cos_alpha[..., None]) * 0.5 * (g + 1)
        s = np.sqrt(np.maximum(0.0, 1 - c**2))
        a = cos_beta[..., None] * c
        b = sin_beta[..., None] * s
        with np.errstate(divide="ignore", invalid="ignore"):
            phi0 = np.arccos(np.clip(-a / np.maximum(b, 1e-300), -1, 1))
        ring = np.where(
            a >= b, 2 * np.pi * a, np.where(a <= -b, 0.0, 2 * (a * phi0 + b * np.sin(phi0)))
        )
        integral = (ring * w).sum(axis=-1) * 0.5 * (1 - cos_alpha)
        return np.asarray(radiance) * integral[..., None]

    return e


def test_sphere_light_partly_below_the_horizon_matches_the_exact_cap_integral():
    # the plane z = 0 cuts the sphere (centre 0.25 above it, radius 0.6) outside the view, so
    # every visible point sees the cap cut by its horizon
    centre = (2.2, 0.0, 0.25)
    radius, power = 0.6, 100.0
    light = {
        "type": "point light",
        "power": power,
        "radius": radius,
        "transform": {"translate": centre},
    }
    data = plane_scene([light], height=1.0, fov=50, res=12)
    spp = 64
    result = render(data, spp)
    radiance = power / (4 * math.pi**2 * radius**2)
    expected, quad = expected_image(data, cap_irradiance(centre, radius, radiance), nodes=3)
    # check the closed form on the axis-facing case: pi L sin^2(alpha)
    top = cap_irradiance((0, 0, 2.0), 0.5, 1.0)(np.zeros((1, 3)))[0, 0]
    assert abs(top - math.pi * 0.25**2) < 1e-9
    assert_matches(result, expected, quad, spp, what="sphere cut by the horizon")


def test_sun_with_angle_gives_irradiance_e_on_a_facing_surface():
    e0 = 2.5
    for angle in (0.5, 10.0, 40.0):
        sun = {
            "type": "sun light",
            "irradiance": e0,
            "angle": angle,
            "transform": {"from": [0, 0.2, 1], "at": [0, 0.2, 0], "up": [0, 1, 0]},
        }
        data = plane_scene([sun], res=8)
        spp = 32
        result = render(data, spp)
        expected = np.full(result.image.shape, RHO / math.pi * e0)
        assert_matches(result, expected, np.zeros_like(expected), spp, what=f"sun of {angle}")


def test_overlapping_suns_add_up_under_mis():
    # two extended suns whose disks overlap: BSDF-sampled rays that see both are weighted
    # against each sun's own light-sampling pdf, so the sum stays unbiased
    suns = [
        {
            "type": "sun light",
            "irradiance": 1.5,
            "angle": 25.0,
            "transform": {"from": [0.2, 0.0, 1.0], "at": [0, 0, 0], "up": [0, 1, 0]},
        },
        {
            "type": "sun light",
            "irradiance": 0.7,
            "angle": 35.0,
            "transform": {"from": [0.0, 0.3, 1.0], "at": [0, 0, 0], "up": [0, 1, 0]},
        },
    ]
    data = plane_scene(suns, res=8)
    spp = 128
    result = render(data, spp)
    e = 1.5 / math.sqrt(1.04) + 0.7 / math.sqrt(1.09)  # each disk is above the horizon
    expected = np.full(result.image.shape, RHO / math.pi * e)
    assert_matches(result, expected, np.zeros_like(expected), spp, block=4, what="two suns")


def occluded_scene(light: dict) -> dict:
    # a black square above the camera (which does not see it) casts a shadow on the plane
    blocker = {
        "type": "quad",
        "size": 0.6,
        "material": "black",
        "transform": {"translate": [0.1, 0.05, 2.5]},
    }
    return plane_scene([light], extra=[blocker], res=24)


def compare_two(a: pyrt.RenderResult, b: pyrt.RenderResult, spp: int, block: int = 1) -> float:
    """The largest |z| of the differences of two independent renders (per pixel, or per
    block x block region mean), over its Sidak-corrected bound."""
    diff = block_sums(a.image - b.image, block) / block**2
    var = block_sums(a.variance_of_mean + b.variance_of_mean, block) / block**4
    floor = FLOAT_REL * block_sums(np.abs(a.image), block) / block**2
    z = diff / np.sqrt(var + floor**2 + 1e-30)
    if block == 1:
        bound = t_threshold(spp, diff.size)
    else:
        bound = float(stats.norm.ppf(1.0 - (1.0 - (1.0 - ALPHA) ** (1.0 / diff.size)) / 2.0))
    return float(np.abs(z).max() / bound)


def assert_converges(delta: pyrt.RenderResult, results: list, spp: int, what: str) -> None:
    """The small ones agree with the delta light pixel by pixel (no bias, no fireflies); the
    large one differs (the test can tell a soft shadow from a hard one)."""
    *small, large = results
    for value, result in small:
        ratio = compare_two(result, delta, spp)
        assert ratio <= 1.0, f"{what} {value}: max |z| / bound = {ratio:.2f}"
    value, result = large
    ratio = compare_two(result, delta, spp)
    assert ratio > 1.0, f"{what} {value} is indistinguishable from the delta light ({ratio:.2f})"


def test_sphere_light_converges_to_the_point_light_as_radius_goes_to_0():
    spp = 32
    point = {"type": "point light", "power": 300, "transform": {"translate": [0.0, 0.0, 4.0]}}
    delta = render(occluded_scene(point), spp, seed=1)
    assert delta.image.min() == 0.0 and delta.image.max() > 0.0  # a shadow and light
    results = [
        (radius, render(occluded_scene(dict(point, radius=radius)), spp, seed=2))
        for radius in (1e-6, 1e-3, 0.3)
    ]
    assert_converges(delta, results, spp, "radius")


def test_sun_converges_to_the_delta_sun_as_angle_goes_to_0():
    spp = 32
    sun = {
        "type": "sun light",
        "irradiance": 2.0,
        "transform": {"from": [0.1, 0.1, 1.0], "at": [0, 0, 0], "up": [0, 0, 1]},
    }
    delta = render(occluded_scene(sun), spp, seed=1)
    assert delta.image.min() == 0.0 and delta.image.max() > 0.0
    results = [
        (angle, render(occluded_scene(dict(sun, angle=angle)), spp, seed=2))
        for angle in (1e-4, 0.01, 5.0)
    ]
    assert_converges(delta, results, spp, "angle")


# ---- spot lights with a radius: the falloff at each point of the sphere -------------------


def cos_power_integrals(phi: np.ndarray, degree: int) -> list[np.ndarray]:
    """J_j(phi) = integral from 0 to phi of cos^j, for j = 0..degree, by the reduction
    J_j = cos^(j-1) sin / j + (j - 1) / j J_(j-2)."""
    c, s = np.cos(phi), np.sin(phi)
    out = [phi, s]
    for j in range(2, degree + 1):
        out.append(c ** (j - 1) * s / j + (j - 1) / j * out[j - 2])
    return out


def spot_sphere_irradiance(
    position: ArrayLike,
    axis: ArrayLike,
    radius: float,
    radiance: ArrayLike,
    cutoff_degrees: float,
    blur: float,
    nodes: int = 256,
) -> Callable[[np.ndarray], np.ndarray]:
    """Irradiance on the plane z = 0 (normal n = +z) from a spot light of radius r: a sphere
    of radiance L whose every point y sends L f(e) to x, f the spot falloff of the direction
    e = (x - y) / |x - y|. Over the visible cap E = integral of L f(e) cos_x cos_y / |x - y|^2
    dA; the ray from x along w meets the cap at y with dA cos_y / |x - y|^2 = dw and e = -w, so
    E = L times the integral of f(-w) n.w over the cone of half-angle alpha (sin alpha = r / d)
    that the sphere subtends. In the frame (t, b, c), c towards the centre and t along the part
    of -axis across c, w = cos(th) c + sin(th) (cos(ph) t + sin(ph) b): the cosine of -w to the
    axis is A cos(th) + B sin(th) cos(ph) (A = -axis.c, B = |-axis across c|) and n.w =
    cos(th) n.c + sin(th) cos(ph) n.t + a sin(ph) term that is odd in ph and integrates to 0.
    Over ph in [0, pi] that cosine decreases, so f is 1, then the smoothstep of a cubic in
    cos(ph), then 0, on intervals whose ends are arccos of where the cosine crosses cos(cutoff)
    + s and cos(cutoff): the ring integral over ph is closed form (integrals of cos^j) and
    Gauss-Legendre in 1 - cos(th) does the rest. The sphere must lie above the plane (then n.w
    > 0 over the whole cone)."""
    centre = np.asarray(position, np.float64)
    axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    n = np.array([0.0, 0.0, 1.0])
    assert centre[2] > radius, "the reference needs the sphere above the plane"
    cos_c = math.cos(math.radians(cutoff_degrees))
    s = (1.0 - cos_c) * blur
    g, w = np.polynomial.legendre.leggauss(nodes)
    tau, w = 0.5 * (g + 1.0), 0.5 * w

    def e(p: np.ndarray) -> np.ndarray:
        to = centre - p
        d = np.linalg.norm(to, axis=-1)
        c = to / d[..., None]
        sin2_alpha = (radius / d) ** 2
        one_minus_cos_alpha = sin2_alpha / (1.0 + np.sqrt(1.0 - sin2_alpha))
        axis_c = c @ axis
        across = axis_c[..., None] * c - axis
        big_b = np.linalg.norm(across, axis=-1)
        t = across / np.maximum(big_b, 1e-300)[..., None]
        omc = one_minus_cos_alpha[..., None] * tau  # 1 - cos(th) at the nodes
        cos_t, sin_t = 1.0 - omc, np.sqrt(omc * (2.0 - omc))
        p0 = cos_t * (c @ n)[..., None]  # n.w = p0 + q0 cos(ph) (+ the odd term)
        q0 = sin_t * (t @ n)[..., None]
        a0 = -axis_c[..., None] * cos_t  # cos of -w to the axis = a0 + b0 cos(ph)
        b0 = big_b[..., None] * sin_t

        def phi_where(level: float) -> np.ndarray:
            with np.errstate(divide="ignore", invalid="ignore"):
                k = np.where(b0 > 0, (level - a0) / b0, np.where(a0 > level, -np.inf, np.inf))
            return np.arccos(np.clip(k, -1.0, 1.0))

        phi1, phi0 = phi_where(cos_c + s), phi_where(cos_c)  # f = 1 before phi1, 0 after phi0
        ring = p0 * phi1 + q0 * np.sin(phi1)
        if s > 0:
            # smoothstep 3 x^2 - 2 x^3 with x = x0 + k cos(ph), times p0 + q0 cos(ph)
            x0, k = (a0 - cos_c) / s, b0 / s
            f = [
                3 * x0**2 - 2 * x0**3,
                6 * x0 * k - 6 * x0**2 * k,
                3 * k**2 - 6 * x0 * k**2,
                -2 * k**3,
            ]
            j1, j0 = cos_power_integrals(phi1, 4), cos_power_integrals(phi0, 4)
            for j in range(4):
                ring = ring + f[j] * (p0 * (j0[j] - j1[j]) + q0 * (j0[j + 1] - j1[j + 1]))
        integral = 2.0 * (ring * w).sum(axis=-1) * one_minus_cos_alpha
        return np.asarray(radiance, np.float64) * integral[..., None]

    return e


def spot_sphere_area_integral(
    position: ArrayLike,
    axis: ArrayLike,
    radius: float,
    cutoff_degrees: float,
    blur: float,
    points: np.ndarray,
    m: int,
) -> np.ndarray:
    """The same E for L = 1 straight from its definition, summed over the sphere's surface:
    f((x - y) / |x - y|) cos_x cos_y / |x - y|^2 dA over the points y that x sees (cos_y > 0),
    Gauss-Legendre in the polar cosine (m nodes) and the midpoint rule in azimuth (2 m)."""
    centre = np.asarray(position, np.float64)
    falloff = spot_falloff(axis, cutoff_degrees, blur)
    g, wg = np.polynomial.legendre.leggauss(m)
    phi = (np.arange(2 * m) + 0.5) * np.pi / m
    z, ph = np.meshgrid(g, phi, indexing="ij")
    normal = np.stack([np.sqrt(1 - z**2) * np.cos(ph), np.sqrt(1 - z**2) * np.sin(ph), z], -1)
    y = centre + radius * normal
    area = radius**2 * wg[:, None] * (np.pi / m)
    out = []
    for x in points:
        v = x - y
        dist = np.linalg.norm(v, axis=-1)
        emit = v / dist[..., None]
        cos_y = (emit * normal).sum(axis=-1)
        cos_x = -emit[..., 2]
        out.append((falloff(emit) * cos_x * np.maximum(cos_y, 0.0) / dist**2 * area).sum())
    return np.array(out)


# a tilted spot of radius 0.15 whose blurred edge crosses the line y = 0 of the plane between
# x = 1.03 (inside it the whole sphere sees the cone's full light) and x = 1.46 (outside it
# none of the sphere lights the plane)
SPOT_SPHERE = {"position": (0.1, 0.2, 1.2), "target": (0.5, 0.0, 0.0), "cutoff": 25.0}


def profile_points(count: int) -> np.ndarray:
    """Points on the line y = 0 of the plane from the spot's axis (x = 0.5) to well outside
    its cone (x = 1.8)."""
    x = np.linspace(0.5, 1.8, count)
    return np.stack([x, np.zeros(count), np.zeros(count)], axis=1)


@pytest.mark.parametrize("blur", [0.0, 0.3])
def test_spot_sphere_reference_agrees_with_the_area_integral_and_its_limits(blur: float):
    position, target, cutoff = (SPOT_SPHERE[k] for k in ("position", "target", "cutoff"))
    axis = np.subtract(target, position)
    radius = 0.15
    pts = profile_points(40)
    e = spot_sphere_irradiance(position, axis, radius, 1.0, cutoff, blur)(pts)[:, 0]
    finer = spot_sphere_irradiance(position, axis, radius, 1.0, cutoff, blur, nodes=1024)(pts)
    area = spot_sphere_area_integral(position, axis, radius, cutoff, blur, pts, m=400)
    # the profile goes from full light to none, through a blur the sphere makes
    assert e[0] > 0 and e[-1] == 0 and np.sum((e > 0.05 * e[0]) & (e < 0.95 * e[0])) >= 5
    # Gauss-Legendre over 1 - cos(th): where a ph-interval end leaves [0, pi] the ring
    # integral has a square-root kink (blur 0; the smoothstep's zero slope at its ends hides
    # it for blur > 0), so the 256-node rule converges as n^-1.5, to 2e-5 of E's scale
    # (measured against 4096 nodes), far below what a render resolves
    np.testing.assert_allclose(e, finer[:, 0], rtol=0, atol=1e-4 * e.max())
    # the area sum's cells straddle the falloff's jump (blur 0): an error first-order in the
    # cell size, 5e-5 of E's scale at m = 400 (measured against 4096 nodes of the cone rule)
    np.testing.assert_allclose(e, area, rtol=0, atol=2e-4 * e.max())
    # no falloff (a 180 degree cone): pi L sin^2(alpha) cos(beta), the sphere's closed form
    whole = spot_sphere_irradiance(position, axis, radius, 1.0, 180.0, 0.0)(pts)[:, 0]
    to = np.asarray(position) - pts
    d2 = (to**2).sum(axis=1)
    np.testing.assert_allclose(whole, math.pi * radius**2 / d2 * to[:, 2] / np.sqrt(d2), 1e-12)
    # radius -> 0 at fixed power: the delta spot's I f cos / d^2, I = L pi r^2. The sphere
    # averages f over directions alpha ~ r / d around the centre's: a change of second order,
    # f'' alpha^2 ~ (1.5e3 per rad^2) (8e-5 rad)^2 ~ 1e-5 of f's scale for blur 0.3; a hard
    # edge (blur 0) is blurred by the sphere, so points are compared only where the sphere
    # lies wholly on one side of it
    tiny = 1e-4
    delta = point_irradiance(position, math.pi * tiny**2, spot_falloff(axis, cutoff, blur))(pts)
    small = spot_sphere_irradiance(position, axis, tiny, 1.0, cutoff, blur)(pts)[:, 0]
    emit = -to / np.sqrt(d2)[:, None]
    angle = np.degrees(np.arccos(emit @ (axis / np.linalg.norm(axis))))
    far = np.abs(angle - cutoff) > 2 * np.degrees(tiny / np.sqrt(d2))
    np.testing.assert_allclose(small[far], delta[far, 0], rtol=1e-6, atol=1e-5 * small.max())


def spot_sphere_classes(
    data: dict, position: ArrayLike, axis: ArrayLike, radius: float, cutoff: float, blur: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pixels whose footprint (a 12 x 12 grid) sees the whole sphere inside the cone's fully
    lit core, wholly outside the cone, or neither (the edge the sphere blurs); and the largest
    solid angle the sphere subtends over each footprint."""
    pts, _ = footprint_points(data, 12)
    to = pts - np.asarray(position)
    d = np.linalg.norm(to, axis=-1)
    axis = np.asarray(axis) / np.linalg.norm(axis)
    angle = np.arccos(np.clip((to @ axis) / d, -1, 1))
    alpha = np.arcsin(radius / d)
    cos_c = math.cos(math.radians(cutoff))
    core = math.acos(cos_c + (1 - cos_c) * blur)
    inside = (angle + alpha < core).all(axis=-1)
    outside = (angle - alpha > math.radians(cutoff)).all(axis=-1)
    solid_angle = (2 * math.pi * (radius / d) ** 2 / (1 + np.sqrt(1 - (radius / d) ** 2))).max(-1)
    return inside, outside, ~inside & ~outside, solid_angle


def assert_bounded_region_means(
    result: pyrt.RenderResult,
    expected: np.ndarray,
    quad_error: np.ndarray,
    spp: int,
    sample_bound: np.ndarray,
    mask: np.ndarray,
    block: int,
    what: str,
    min_lit: float = 50.0,
) -> int:
    """Every block x block region mean of the masked pixels within its bound, for renders
    whose samples lie in [0, V] (sample_bound, per pixel and channel). A region of N samples
    with expectation mu has at least N mu / V samples > 0 on average. Where that is >= min_lit,
    the mean is normal with the render's own variance (normal bound). Where it is less (the
    outer fringe of a blurred edge, lit by a sliver of the light), most samples are 0 and
    their variance says nothing yet; there Bernstein's inequality holds whatever the
    distribution, with variance <= V mu: |mean - mu| <= sqrt(2 V mu ln(2 / d) / N)
    + 2 V ln(2 / d) / (3 N) with probability >= 1 - d. Both at a Sidak-corrected level over all
    regions and channels, on the deviation less the expectation's quadrature error. Returns the
    number of regions that the normal bound tested."""
    m = mask[..., None].astype(np.float64)
    count = block_sums(m, block)
    used = count[..., 0] > 0
    count = np.maximum(count, 1.0)
    mean = block_sums(m * result.image, block) / count
    want = block_sums(m * expected, block) / count
    var = block_sums(m * result.variance_of_mean, block) / count**2
    err = block_sums(m * quad_error, block) / count
    h, w = mask.shape
    bound = (m * sample_bound).reshape(h // block, block, w // block, block, 3).max(axis=(1, 3))
    n = count * spp
    tests = int(used.sum()) * 3
    d = 1.0 - (1.0 - ALPHA) ** (1.0 / tests)
    normal = (n * want / np.maximum(bound, 1e-300) >= min_lit) & used[..., None]
    sigma = np.sqrt(var + (FLOAT_REL * np.abs(want)) ** 2 + 1e-30)
    z_bound = float(stats.norm.ppf(1.0 - d / 2.0))
    log = math.log(2.0 / d)
    mu = want + err
    bernstein = np.sqrt(2 * bound * mu * log / n) + 2 * bound * log / (3 * n)
    excess = np.abs(mean - want) - err
    ratio = np.where(normal, excess / (z_bound * sigma), excess / np.maximum(bernstein, 1e-300))
    ratio = np.where(used[..., None], ratio, 0.0)
    worst = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    assert np.all(ratio <= 1.0), (
        f"{what}: region {worst[:2]} channel {worst[2]}: {mean[worst]:.6g} vs expected "
        f"{want[worst]:.6g} ({'normal' if normal[worst] else 'Bernstein'} bound exceeded "
        f"{ratio[worst]:.2f} times)"
    )
    return int(normal[..., 0].sum())


@pytest.mark.parametrize(
    "radius, blur, integrator, spp",
    [
        (0.15, 0.0, "path tracer mis", 64),
        (0.15, 0.3, "path tracer mis", 64),
        (0.15, 0.0, "path tracer nee", 64),  # light sampling alone
        (0.15, 0.0, "volpath", 64),
        (0.25, 0.0, "path tracer mats", 2048),  # emission found by BSDF rays alone
    ],
)
def test_spot_light_with_a_radius_applies_its_falloff_at_each_point_of_the_sphere(
    radius: float, blur: float, integrator: str, spp: int
):
    # the plane from inside the cone across its edge to outside it, each 4 x 4 region against
    # RHO / pi times spot_sphere_irradiance averaged over its footprint. The camera, below the
    # sphere, does not see it
    position, target, cutoff = (SPOT_SPHERE[k] for k in ("position", "target", "cutoff"))
    position = np.array(position) + [0.0, 0.0, 2 * (radius - 0.15)]  # above the camera
    axis = np.subtract(target, position)
    power = np.array([50.0, 40.0, 30.0])
    light = {
        "type": "spot light",
        "power": power.tolist(),
        "radius": radius,
        "cutoff angle": cutoff,
        "cutoff blur": blur,
        "transform": {"from": position.tolist(), "at": list(target), "up": [0, 1, 0]},
    }
    data = plane_scene([light], height=1.0, res=32, integrator=integrator, camera_xy=(1.2, 0.0))
    result = render(data, spp)
    radiance = power / (4 * math.pi**2 * radius**2)
    coarse = spot_sphere_irradiance(position, axis, radius, radiance, cutoff, blur, 128)
    finer = spot_sphere_irradiance(position, axis, radius, radiance, cutoff, blur, 256)
    expected, quad = expected_image(data, finer, nodes=2)
    quad = quad + np.abs(expected - expected_image(data, coarse, nodes=2)[0])
    inside, outside, edge, solid_angle = spot_sphere_classes(
        data, position, axis, radius, cutoff, blur
    )
    assert inside.sum() >= 64 and outside.sum() >= 64 and edge.sum() >= 256
    assert np.all(result.image[outside] == 0.0), "light from outside the cone blurred by the sphere"
    # a sample's value: light sampling gives (RHO / pi) L f cos w / pdf <= (RHO / pi) L Omega
    # (pdf = 1 / Omega over the cone, w <= 1), as does a BSDF-sampled hit under MIS
    # (RHO L f pdf_b / (pdf_b + pdf_l) <= RHO L Omega cos / pi); MIS adds both; BSDF sampling
    # alone finds RHO L f
    if integrator == "path tracer mats":
        bound = np.broadcast_to(RHO * radiance, expected.shape)
    else:
        strategies = 1.0 if integrator == "path tracer nee" else 2.0
        bound = strategies * RHO / math.pi * radiance * solid_angle[..., None]
    what = f"spot of radius {radius} blur {blur} ({integrator})"
    all_pixels = np.ones(edge.shape, bool)
    assert_bounded_region_means(result, expected, quad, spp, bound, all_pixels, 4, what)
    # the negative control: the falloff of the direction from the sphere's centre (pyrt
    # before; E = I f cos / d^2 exactly for a sphere above the plane) agrees inside the cone,
    # and the same comparison rejects it at the edge
    centre_falloff = spot_falloff(axis, cutoff, blur)
    old, old_quad = expected_image(
        data, point_irradiance(position, power / (4 * math.pi), centre_falloff), nodes=2
    )
    np.testing.assert_allclose(old[inside], expected[inside], rtol=1e-6)
    with pytest.raises(AssertionError, match="bound exceeded"):
        assert_bounded_region_means(result, old, old_quad, spp, bound, edge, 4, "centre")


def test_spot_light_with_a_radius_converges_to_the_delta_spot_as_radius_goes_to_0():
    # the cone's blurred edge crosses the view; the sphere sits above the camera
    spot = {
        "type": "spot light",
        "power": 100,
        "cutoff angle": 10,
        "cutoff blur": 0.2,
        "transform": {"from": [0.1, 0.0, 2.5], "at": [0.2, 0.0, 0.0], "up": [0, 1, 0]},
    }
    spp = 32
    delta = render(plane_scene([spot], height=1.0, res=24), spp, seed=1)
    assert delta.image.min() == 0.0 and delta.image.max() > 0.0  # the cone's edge is in view
    results = [
        (radius, render(plane_scene([dict(spot, radius=radius)], height=1.0, res=24), spp, seed=2))
        for radius in (1e-6, 1e-3, 0.4)
    ]
    assert_converges(delta, results, spp, "spot radius")


# ---- extreme cases ------------------------------------------------------------------------


@pytest.mark.parametrize("light_radius", [0.0, 0.1])
def test_light_inside_a_closed_sphere(light_radius):
    # inside a diffuse sphere (radius R, albedo rho) around a concentric light of power P, the
    # wall's radiance is uniform: L_w = rho E0 / (pi (1 - rho cos^2 alpha)) with E0 = P / (4 pi
    # R^2) and sin(alpha) = r / R (the light sphere absorbs what hits it); outside, darkness
    big, power, rho = 1.0, 20.0, 0.5
    light = {
        "type": "point light",
        "power": power,
        "radius": light_radius,
        "transform": {"translate": 0},
    }
    shell = {"type": "sphere", "radius": big, "material": "plane"}
    inside = {
        "background": 0,
        "camera": {
            "transform": {"from": [0, 0, 0.5], "at": [0.2, 0.1, 1.0], "up": [0, 1, 0]},
            "vertical fov": 60,
            "resolution": [8, 8],
        },
        "integrator": {"type": "path tracer mis", "max bounces": 64},
        "materials": [{"name": "plane", "type": "diffuse", "color": rho}],
        "surfaces": [shell, light],
    }
    spp = 64
    result = render(inside, spp)
    cos2 = 1.0 - (light_radius / big) ** 2
    wall = rho * power / (4 * math.pi * big**2) / (math.pi * (1 - rho * cos2))
    expected = np.full(result.image.shape, wall)
    assert_matches(result, expected, np.zeros_like(expected), spp, what="inside a closed sphere")
    outside = dict(
        inside,
        camera=dict(
            inside["camera"], transform={"from": [0, 0, 3], "at": [0, 0, 0], "up": [0, 1, 0]}
        ),
    )
    dark = render(outside, 8)
    assert np.all(dark.image == 0.0), "light leaks out of a closed sphere"


@pytest.mark.parametrize(
    "camera_xy, integrator",
    [
        ((0.0, 0.0), "path tracer mis"),
        ((0.0, 0.0), "path tracer mats"),
        ((0.3, 0.2), "path tracer nee"),
        ((2.5, -1.5), "path tracer mis"),
    ],
)
def test_shading_point_1e_5_from_a_sphere_light(camera_xy, integrator):
    # the camera sits in the 1e-5 gap between the plane and a sphere light of radius 1 and
    # looks down: E = pi L sin^2(alpha) cos(theta) exactly (the sphere is above the plane).
    # Ray origins are offset by 2e-6 |p| (kernels/common.h), so the shading point's
    # coordinates must stay below 5 for the offset point to stay outside the light
    gap, radius, power = 1e-5, 1.0, 50.0
    cx, cy = camera_xy
    centre = (cx, cy, radius + gap)
    light = {
        "type": "point light",
        "power": power,
        "radius": radius,
        "transform": {"translate": centre},
    }
    data = plane_scene(
        [light], height=gap / 2, fov=20, res=6, integrator=integrator, camera_xy=camera_xy
    )
    spp = 64
    result = render(data, spp)
    expected, quad = expected_image(data, point_irradiance(centre, power / (4 * math.pi)))
    assert_matches(result, expected, quad, spp, what=f"1e-5 from a sphere light ({integrator})")


# ---- Mitsuba: every light kind in one scene -----------------------------------------------


def test_all_light_kinds_together_match_mitsuba():
    from pyrt.compare import compare_images, render_mitsuba_seeds

    lights = [
        {
            "type": "point light",
            "power": [20, 15, 10],
            "transform": {"translate": [-0.8, 1.5, 0.6]},
        },
        {
            "type": "point light",
            "power": [10, 20, 30],
            "radius": 0.2,
            "transform": {"translate": [0.9, 1.2, 0.4]},
        },
        {
            "type": "spot light",
            "power": 80,
            "cutoff angle": 20,
            "transform": {"from": [0.2, 2.5, 1.0], "at": [0.0, 0.0, 0.0], "up": [0, 1, 0]},
        },
        {
            "type": "sun light",
            "irradiance": [0.4, 0.35, 0.3],
            "transform": {"from": [1, 2, -1], "at": [0, 0, 0], "up": [0, 1, 0]},
        },
    ]
    data = {
        "background": 0,
        "camera": {
            "transform": {"from": [0, 2.2, 3.2], "at": [0, 0.3, 0], "up": [0, 1, 0]},
            "vertical fov": 45,
            "resolution": [24, 24],
        },
        "integrator": {"type": "path tracer mis", "max bounces": 4},
        "materials": [{"name": "white", "type": "diffuse", "color": 0.7}],
        "surfaces": [
            {
                "type": "quad",
                "size": 6,
                "material": "white",
                "transform": {"rotate": [-90, 1, 0, 0]},
            },
            {
                "type": "sphere",
                "radius": 0.5,
                "material": "white",
                "transform": {"translate": [0, 0.5, 0]},
            },
            *lights,
        ],
    }
    scene = load(data)
    result = pyrt.render(scene, spp=128, seed=3)
    assert result.stats.dropped_samples == 0
    images = render_mitsuba_seeds(scene, 16, range(3, 11))
    comparison = compare_images(result, images, blocks=4, alpha=1e-4)
    assert comparison.ok, comparison.report()
    # sharp enough to mean something: the whole-image mean known to 1%
    assert np.all(comparison.image_means[1] > 0)
    standard_error = np.abs(comparison.image_means[0] - comparison.image_means[1]) / np.maximum(
        np.abs(comparison.image_z), 1e-12
    )
    assert np.all(standard_error < 0.01 * comparison.image_means[1]), comparison.report()
