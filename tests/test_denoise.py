"""The NL-means denoisers (pyrt/denoise.py, kernels/denoise.cl) on the default device (PoCL).

Each filter against a plain numpy float64 implementation of the same formula (written out pixel
offset by pixel offset, the patch sum as a double loop over the patch, borders by np.pad's edge
mode: no box filters, no pairs of offsets), on small non-square images, with the default tiles
and with tiles of 8 x 4 pixels (so that images span many tiles and the tile borders are tested).
Then fixed points, zero variances, the cross-half weights, bad input, and the denoising itself
against the ground truth with a margin from the noise statistics.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import chi2

from pyrt.denoise import METHODS, DenoiseBuffers, Denoiser, denoise, required_buffers

# ---------------------------------------------------------------------------------------------
# float64 references: w(p, p + o) for every offset o of the window, centre included


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    return np.pad(np.asarray(a, np.float64), ((n, n), (n, n), (0, 0)), mode="edge")


def _window(r: int):
    return [(oy, ox) for oy in range(-r, r + 1) for ox in range(-r, r + 1)]


def _shifted(padded: np.ndarray, n: int, shape, dy: int, dx: int) -> np.ndarray:
    """padded (padded by n) at pixel (y + dy, x + dx) for every image pixel (y, x)."""
    h, w = shape[:2]
    return padded[n + dy : n + dy + h, n + dx : n + dx + w]


def _patch_mean(per_pixel, f: int) -> np.ndarray:
    """mean over n in the patch of per_pixel(n) (an (H, W) array for each patch offset n)."""
    total = 0.0
    for ny in range(-f, f + 1):
        for nx in range(-f, f + 1):
            total = total + per_pixel(ny, nx)
    return total / (2 * f + 1) ** 2


def _color_distance(up, n, shape, f, oy, ox, relative=False) -> np.ndarray:
    """mean over the patch and RGB of d(u(p + n), u(p + o + n)), u clamped to its edge (up:
    u padded by n >= r + f); d(a, b) = (a - b)^2, or (a - b)^2 / (0.01 + a^2 + b^2) when
    relative."""

    def term(ny, nx):
        a = _shifted(up, n, shape, ny, nx)
        b = _shifted(up, n, shape, oy + ny, ox + nx)
        d = (a - b) ** 2
        return (d / (0.01 + a * a + b * b) if relative else d).mean(axis=2)

    return _patch_mean(term, f)


def _filter(u, weights_of, r):
    """sum_o w_o(p) u(p + o) / sum_o w_o(p) with u clamped to its edge."""
    up = _pad(u, r)
    num = np.zeros(u.shape)
    den = np.zeros(u.shape[:2])
    for oy, ox in _window(r):
        w = weights_of(oy, ox)
        num += w[..., None] * _shifted(up, r, u.shape, oy, ox)
        den += w
    return num / den[..., None]


def ref_nlm(u, r, f, h, sigma=0.0, relative=False):
    up = _pad(u, r + f)

    def weights(oy, ox):
        d = _color_distance(up, r + f, u.shape, f, oy, ox, relative)
        return np.exp(-np.maximum(0.0, d - 2 * sigma**2) / h**2)

    return _filter(u, weights, r)


def _unit_normals(n):
    n = np.asarray(n, np.float64)
    length = np.sqrt((n**2).sum(axis=2, keepdims=True))
    zero = length[..., 0] <= 1e-6
    return np.where(zero[..., None], 0.0, n / np.maximum(length, 1e-300)), zero


def ref_jnlm(u, albedo, normal, r, f, h, cw=1.0, nw=1.0, aw=1.0, relative=False):
    unit, zero = _unit_normals(normal)
    up, zp = _pad(unit, r), _pad(zero[..., None].astype(float), r)[..., 0]
    ap = _pad(albedo, r)
    cp = _pad(u, r + f)

    def weights(oy, ox):
        d = cw * _color_distance(cp, r + f, u.shape, f, oy, ox, relative)
        uq = _shifted(up, r, u.shape, oy, ox)
        zq = _shifted(zp[..., None], r, u.shape, oy, ox)[..., 0] > 0.5
        cos = np.where(zero & zq, 1.0, np.where(zero | zq, 0.0, (unit * uq).sum(axis=2)))
        aq = _shifted(ap, r, u.shape, oy, ox)
        d = d + nw * (1 - cos) + aw * ((np.asarray(albedo, np.float64) - aq) ** 2).mean(axis=2)
        return np.exp(-np.maximum(0.0, d) / h**2)

    return _filter(u, weights, r)


def _gradient2(feature):
    """|grad|^2 per channel as RMZ 2013's feature normalization takes it: in x and in y the
    smaller of the two squared one-sided differences, the image clamped to its edge (a clean
    step has no gradient on either side of it; a ramp has its slope squared)."""
    fp = _pad(feature, 1)
    f = np.asarray(feature, np.float64)

    def at(dy, dx):
        return _shifted(fp, 1, feature.shape, dy, dx)

    gx = np.minimum((f - at(0, -1)) ** 2, (f - at(0, 1)) ** 2)
    gy = np.minimum((f - at(-1, 0)) ** 2, (f - at(1, 0)) ** 2)
    return gx + gy


def ref_vnlm(b: DenoiseBuffers, r, f, k=0.45, kf=0.6, alpha=1.0, tau=1e-3, eps=1e-10, dmax=1e4):
    """RKZ 2012's distance on the halves with RMZ 2013's features; half A with half B's weights,
    half B with half A's; the mean of the two."""
    n = r + f
    shape = b.half_a.shape
    var = 2.0 * np.maximum(np.asarray(b.variance, np.float64), 0.0)  # a half's variance
    halves = [_pad(b.half_a, n), _pad(b.half_b, n)]
    vp = _pad(var, n)
    features = []
    for name in ("albedo", "normal"):
        fv = getattr(b, f"{name}_variance")
        fv = np.zeros(shape) if fv is None else np.maximum(np.asarray(fv, np.float64), 0.0)
        feat = np.asarray(getattr(b, name), np.float64)
        scale = 1.0 / (kf**2 * np.maximum(np.maximum(fv, _gradient2(feat)), tau))
        features.append((feat, _pad(feat, r), fv, _pad(fv, r), scale))

    def color_d(half, oy, ox):
        def term(ny, nx):
            a = _shifted(half, n, shape, ny, nx)
            q = _shifted(half, n, shape, oy + ny, ox + nx)
            va = _shifted(vp, n, shape, ny, nx)
            vq = _shifted(vp, n, shape, oy + ny, ox + nx)
            d = ((a - q) ** 2 - alpha * (va + np.minimum(va, vq))) / (eps + k**2 * (va + vq))
            return np.minimum(d.mean(axis=2), dmax)

        return _patch_mean(term, f)

    def feature_d(oy, ox):
        out = -np.inf
        for feat, fpad, fv, fvpad, scale in features:
            fq = _shifted(fpad, r, shape, oy, ox)
            vq = _shifted(fvpad, r, shape, oy, ox)
            t = ((feat - fq) ** 2 - (fv + np.minimum(fv, vq))) * scale
            out = np.maximum(out, np.minimum(t.mean(axis=2), dmax))
        return out

    results = []
    for target, guide in ((0, 1), (1, 0)):
        u = np.asarray(b.half_a if target == 0 else b.half_b, np.float64)

        def weights(oy, ox, guide=guide):
            d = np.maximum(color_d(halves[guide], oy, ox), feature_d(oy, ox))
            return np.exp(-np.maximum(0.0, d))

        results.append(_filter(u, weights, r))
    return 0.5 * (results[0] + results[1])


# ---------------------------------------------------------------------------------------------
# fixtures and inputs


@pytest.fixture(scope="module")
def dn() -> Denoiser:
    return Denoiser()


@pytest.fixture(scope="module")
def dn_small() -> Denoiser:
    """Tiles of 8 x 4 pixels: a 24 x 20 image spans 3 x 5 of them."""
    return Denoiser(tile=(8, 4), vnlm_tile=(8, 4))


@pytest.fixture(params=["default", "small"])
def denoisers(request, dn, dn_small) -> Denoiser:
    return dn if request.param == "default" else dn_small


def _scene(h=20, w=24, seed=1, sigma=0.08):
    """A smooth image with an edge, noise, albedo with a step, normals of two planes and a
    patch of background (zero normals)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    base = 0.5 + 0.25 * np.sin(x / 4.0)[..., None] * np.cos(y / 5.0)[..., None] * [1, 0.8, 0.6]
    base = base + 0.3 * (x > w // 2)[..., None]
    color = base + rng.normal(0, sigma, (h, w, 3))
    albedo = np.where((y > h // 3)[..., None], [0.7, 0.5, 0.3], [0.2, 0.6, 0.4])
    albedo = albedo + rng.normal(0, 0.01, (h, w, 3))
    normal = np.where((x > w // 2)[..., None], [0.0, 0.0, 1.0], [0.6, 0.0, 0.8])
    normal = normal * rng.uniform(0.7, 1.0, (h, w, 1))  # means of normals are not unit length
    normal[: h // 4, : w // 4] = 0.0  # background
    return color.astype(np.float32), albedo.astype(np.float32), normal.astype(np.float32)


def _halves(h=20, w=24, seed=2, sigma=0.1):
    rng = np.random.default_rng(seed)
    color, albedo, normal = _scene(h, w, seed, sigma=0.0)
    sig = sigma * (0.5 + rng.uniform(0, 1, (h, w, 1)) * [1, 1.2, 0.8])  # varying variance
    a = color + rng.normal(0, 1, (h, w, 3)) * sig
    b = color + rng.normal(0, 1, (h, w, 3)) * sig
    variance = (sig**2 / 2).astype(np.float32)  # of the mean of both halves
    return DenoiseBuffers(
        color=((a + b) / 2).astype(np.float32),
        variance=variance,
        half_a=a.astype(np.float32),
        half_b=b.astype(np.float32),
        albedo=albedo,
        normal=normal,
        albedo_variance=np.full((h, w, 3), 1e-4, np.float32),
        normal_variance=np.full((h, w, 3), 2e-3, np.float32),
    )


def _close(out, ref, r=3, scale=1.0):
    """Equal within float32 arithmetic on values of order `scale`: 5e-6, or a float32 sum of
    the window's (2r + 1)^2 terms, N eps with eps = 2^-24, whichever is larger."""
    assert out.shape == ref.shape and out.dtype == np.float32
    assert np.all(np.isfinite(out))
    err = np.abs(out - ref).max()
    tolerance = max(5e-6, (2 * r + 1) ** 2 * 2.0**-24) * scale
    assert err < tolerance, f"max error {err:.3g}, tolerance {tolerance:.3g}"


# ---------------------------------------------------------------------------------------------
# against the references


@pytest.mark.parametrize("distance", ["absolute", "relative"])
@pytest.mark.parametrize("f", [1, 2])
def test_nlm_matches_reference(denoisers, f, distance):
    color, _, _ = _scene()
    relative = distance == "relative"
    for r, h, sigma in ((3, 0.12, 0.0), (2, 0.2, 0.05)):
        out = denoisers.nl_means(
            color, search_radius=r, patch_radius=f, strength=h, sigma=sigma, distance=distance
        )
        _close(out, ref_nlm(color, r, f, h, sigma, relative))


@pytest.mark.parametrize("distance", ["absolute", "relative"])
@pytest.mark.parametrize("f", [1, 2])
def test_jnlm_matches_reference(denoisers, f, distance):
    color, albedo, normal = _scene()
    relative = distance == "relative"
    out = denoisers.joint_nl_means(color, albedo, normal, 3, f, strength=0.15, distance=distance)
    _close(out, ref_jnlm(color, albedo, normal, 3, f, 0.15, relative=relative))
    args = dict(strength=0.3, color_weight=0.5, normal_weight=2.0, albedo_weight=4.0)
    out = denoisers.joint_nl_means(color, albedo, normal, 3, f, distance=distance, **args)
    _close(out, ref_jnlm(color, albedo, normal, 3, f, 0.3, 0.5, 2.0, 4.0, relative))


@pytest.mark.parametrize("f", [1, 2])
def test_vnlm_matches_reference(denoisers, f):
    b = _halves()
    _close(denoisers.variance_aware(b, search_radius=3, patch_radius=f), ref_vnlm(b, 3, f))
    params = dict(k=0.7, feature_k=0.4, alpha=0.5, tau=1e-2)
    out = denoisers.variance_aware(b, 2, f, **params)
    _close(out, ref_vnlm(b, 2, f, k=0.7, kf=0.4, alpha=0.5, tau=1e-2))


def test_vnlm_without_feature_variances(dn):
    b = _halves(seed=5)
    b.albedo_variance = b.normal_variance = None
    _close(dn.variance_aware(b, 3, 1), ref_vnlm(b, 3, 1))


def test_large_search_radius(dn_small):
    """Windows far wider than the image (the clamped border repeated) and the widest union rows
    of the offset pairs (r = 64: MAX_SEARCH_RADIUS)."""
    color, albedo, normal = _scene(h=12, w=17, seed=6)
    _close(dn_small.nl_means(color, 64, 0, 0.3), ref_nlm(color, 64, 0, 0.3, relative=True), r=64)
    out = dn_small.joint_nl_means(color, albedo, normal, 20, 1, 0.3)
    _close(out, ref_jnlm(color, albedo, normal, 20, 1, 0.3, relative=True), r=20)
    b = _halves(9, 11, seed=8)
    _close(dn_small.variance_aware(b, 12, 1), ref_vnlm(b, 12, 1), r=12)


def test_one_pixel_wide_and_radius_zero(dn):
    color, albedo, normal = _scene(h=9, w=1)
    _close(dn.nl_means(color, 3, 2, 0.2), ref_nlm(color, 3, 2, 0.2, relative=True))
    _close(
        dn.joint_nl_means(color, albedo, normal, 2, 1, 0.2),
        ref_jnlm(color, albedo, normal, 2, 1, 0.2, relative=True),
    )
    # no window: every filter returns its input (vnlm: the mean of the halves)
    np.testing.assert_array_equal(dn.nl_means(color, 0, 3), color)
    b = _halves(5, 7)
    np.testing.assert_allclose(dn.variance_aware(b, 0, 1), (b.half_a + b.half_b) / 2, rtol=1e-6)


# ---------------------------------------------------------------------------------------------
# fixed points and zero variances


def test_constant_image_is_a_fixed_point(dn):
    c = np.empty((13, 21, 3), np.float32)
    c[:] = [0.25, 1.5, 3.0e3]
    albedo = np.full_like(c, 0.5)
    normal = np.zeros_like(c)
    normal[..., 2] = 1.0
    for out in (
        dn.nl_means(c, 4, 2, strength=0.01),
        dn.joint_nl_means(c, albedo, normal, 4, 2, strength=0.01),
        dn.variance_aware(DenoiseBuffers(c, np.full_like(c, 0.1), c, c, albedo, normal), 4, 2),
    ):
        np.testing.assert_allclose(out, c, rtol=2e-6)


def test_zero_variance_and_zero_features_stay_finite(dn):
    color, _, _ = _scene(seed=3)
    zero = np.zeros_like(color)
    b = DenoiseBuffers(color, zero, color, color[::-1].copy(), zero, zero, zero, zero)
    for out in (
        dn.variance_aware(b, 3, 1),
        dn.variance_aware(b, 3, 1, eps=1e-30, tau=1e-30),
        dn.joint_nl_means(color, zero, zero, 3, 1),
        dn.nl_means(zero, 3, 1),
    ):
        assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(dn.nl_means(zero, 3, 1), zero)
    # huge values and zero variance: distances beyond float range are clamped, not NaN
    big = np.full_like(color, 1e30)
    big[::2] = 0.0
    b = DenoiseBuffers(big, zero, big, big, zero, zero)
    assert np.all(np.isfinite(dn.variance_aware(b, 2, 1)))
    assert np.all(np.isfinite(dn.nl_means(big, 2, 1)))


# ---------------------------------------------------------------------------------------------
# the halves


def test_each_half_is_filtered_with_the_other_halves_weights(dn):
    """Half B constant: its patches are all alike, so the weights from B that filter half A are
    all 1 (distances at most 0) and A becomes the plain mean of its window; B filtered with A's
    weights stays constant. With A's own weights A would keep its structure."""
    h, w, r = 14, 19, 2
    rng = np.random.default_rng(4)
    a = rng.uniform(0, 1, (h, w, 3)).astype(np.float32)
    b = np.full_like(a, 0.5)
    flat = np.full_like(a, 0.3)
    normal = np.zeros_like(a)
    normal[..., 1] = 1.0
    buffers = DenoiseBuffers((a + b) / 2, np.full_like(a, 0.01), a, b, flat, normal)
    out = dn.variance_aware(buffers, search_radius=r, patch_radius=1)
    window_mean = _filter(a, lambda oy, ox: np.ones((h, w)), r)
    expected = 0.5 * (window_mean + 0.5)
    np.testing.assert_allclose(out, expected, atol=2e-6)
    # the same-half filter (A with A's weights) is far from it: the test can tell them apart
    same = ref_vnlm(DenoiseBuffers(a, buffers.variance, a, a, flat, normal), r, 1)
    assert np.abs(0.5 * (same + 0.5) - expected).max() > 0.05
    # and swapping the halves swaps nothing: the output is symmetric in A and B
    swapped = DenoiseBuffers(buffers.color, buffers.variance, b, a, flat, normal)
    np.testing.assert_allclose(dn.variance_aware(swapped, r, 1), out, atol=2e-6)


def test_vnlm_is_the_same_whatever_the_offsets_per_pass_and_launch(dn):
    """dn_vnlm takes two consecutive offsets per pass and adds their contributions in the order
    of one offset per pass: a launch of an odd number of offsets (its last pass has one) gives
    the same image bit for bit, on a radius whose window spans several launches."""
    b = _halves(23, 37, seed=6)
    b.half_a[5, 7] = 1e6  # a firefly: its distances meet the clamp
    odd = Denoiser(offsets_per_launch=7)
    one = Denoiser(offsets_per_launch=1)
    out = dn.variance_aware(b, search_radius=4, patch_radius=2)
    np.testing.assert_array_equal(odd.variance_aware(b, search_radius=4, patch_radius=2), out)
    np.testing.assert_array_equal(one.variance_aware(b, search_radius=4, patch_radius=2), out)


def test_kernel_seconds_profile_each_launch(dn):
    """Denoiser(profile=True) times every kernel of a call (bench_denoise.py --profile); the
    image is the unprofiled one, and without profiling kernel_seconds is a one-line error."""
    b = _halves()
    timed = Denoiser(profile=True)
    np.testing.assert_array_equal(timed.variance_aware(b, 3, 1), dn.variance_aware(b, 3, 1))
    seconds = timed.kernel_seconds()
    assert set(seconds) == {"dn_pad3", "dn_feature_scale", "dn_init", "dn_vnlm", "dn_resolve"}
    assert all(s > 0 for s in seconds.values())
    assert timed.kernel_seconds() == {}  # emptied
    timed.nl_means(b.color, 3, 1)
    assert set(timed.kernel_seconds()) == {"dn_pad3", "dn_init", "dn_nlm", "dn_resolve"}
    with pytest.raises(ValueError, match="profile=True"):
        dn.kernel_seconds()


def test_vnlm_runs_with_work_groups_that_pocl_chooses():
    """Denoiser(local_size=None) lets PoCL size the work-groups; a vnlm whose private arrays were
    4 offsets long (about 90 KB a work-item) overflowed the stack there at 640 x 480 and killed
    the process (benchmarks/README.md, "vnlm's time"). In a child process, against the default
    work-groups, bit for bit."""
    code = (
        "import numpy as np\n"
        "from pyrt.denoise import DenoiseBuffers, Denoiser\n"
        "rng = np.random.default_rng(7)\n"
        "im = lambda s: (rng.random((480, 640, 3)) * s).astype(np.float32)\n"
        "b = DenoiseBuffers(im(1), im(0.01), im(1), im(1), im(1), im(2) - 1, im(1e-3), im(1e-3))\n"
        "out = Denoiser(local_size=None).variance_aware(b, search_radius=3)\n"
        "ref = Denoiser().variance_aware(b, search_radius=3)\n"
        "assert np.array_equal(out, ref)\n"
        "print('same')\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0 and run.stdout.strip() == "same", (run.returncode, run.stderr[-500:])


def test_accumulator_planes_do_not_share_4k_alignment():
    """The accumulator planes start 64 bytes further into a 4 KiB page each (a pixel's 8
    accumulators in 8 L1 sets, no 4K aliasing between them), and hold the whole tile grid."""
    d = Denoiser.__new__(Denoiser)  # _grid needs no device
    for shape in ((480, 640, 3), (20, 24, 3), (1, 1, 3), (1080, 1920, 3)):
        grid = d._grid(shape, 10, 3, (128, 16), pairs=False)
        assert grid.acc_plane >= grid.acc_w * grid.acc_h
        assert (4 * grid.acc_plane) % 4096 == 64


# ---------------------------------------------------------------------------------------------
# denoising: each filter brings the image closer to the ground truth


def _truth(h=48, w=64):
    y, x = np.mgrid[0:h, 0:w]
    g = 0.5 + 0.2 * np.sin(x / 9.0)[..., None] * np.cos(y / 7.0)[..., None] * [1.0, 0.7, 0.4]
    return (g + 0.2 * (x > 40)[..., None]).astype(np.float64)


def _mse_bounds(n: int, sigma: float, p: float = 1e-9) -> tuple[float, float]:
    """The MSE of n Gaussian residuals of variance sigma^2 lies in these bounds except with
    probability 2p (chi-square with n degrees of freedom)."""
    return sigma**2 * chi2.ppf(p, n) / n, sigma**2 * chi2.ppf(1 - p, n) / n


def test_each_filter_lowers_the_error():
    dn = Denoiser()
    truth = _truth()
    rng = np.random.default_rng(7)
    sigma = 0.1
    n = truth.size
    lo, hi = _mse_bounds(n, sigma)
    noisy = (truth + rng.normal(0, sigma, truth.shape)).astype(np.float32)
    assert lo < np.mean((noisy - truth) ** 2) < hi  # the noise is what it should be
    albedo = np.full_like(noisy, 0.5)
    normal = np.zeros_like(noisy)
    normal[..., 2] = 1.0
    # two halves of variance 2 sigma^2 each; their mean has the noise of `noisy`
    a = (truth + rng.normal(0, sigma * np.sqrt(2), truth.shape)).astype(np.float32)
    b = (2 * noisy - a).astype(np.float32)  # (a + b) / 2 = noisy: the same input MSE
    variance = np.full_like(noisy, sigma**2)
    halves = DenoiseBuffers(noisy, variance, a, b, albedo, normal)
    outputs = {
        # in radiance units: strengths of the noise's size
        "nlm": dn.nl_means(noisy, strength=sigma, sigma=sigma, distance="absolute"),
        "jnlm": dn.joint_nl_means(noisy, albedo, normal, strength=1.2 * sigma, distance="absolute"),
        # relative: the defaults
        "nlm relative": dn.nl_means(noisy),
        "jnlm relative": dn.joint_nl_means(noisy, albedo, normal),
        "vnlm": dn.variance_aware(halves),
    }
    for name, out in outputs.items():
        mse = np.mean((out - truth) ** 2)
        # below the lowest MSE the unfiltered noise could show, by a factor of 2
        assert mse < 0.5 * lo, f"{name}: MSE {mse:.3g} against {sigma**2:.3g} unfiltered"


# ---------------------------------------------------------------------------------------------
# the API and bad input


def test_required_buffers_and_denoise():
    assert METHODS == ("nlm", "jnlm", "vnlm")
    assert required_buffers("nlm") == ("color",)
    assert set(required_buffers("jnlm")) == {"color", "albedo", "normal"}
    assert set(required_buffers("vnlm")) >= {"half_a", "half_b", "variance", "albedo", "normal"}
    b = _halves(seed=9)
    out = denoise("vnlm", b, search_radius=2, patch_radius=1)
    _close(out, ref_vnlm(b, 2, 1))
    out = denoise("jnlm", b, search_radius=2, strength=0.2)
    _close(out, ref_jnlm(b.color, b.albedo, b.normal, 2, 3, 0.2, relative=True))
    out = denoise("nlm", b, search_radius=2, patch_radius=1, strength=0.2)
    _close(out, ref_nlm(b.color, 2, 1, 0.2, relative=True))
    out = denoise("nlm", b, search_radius=2, patch_radius=1, strength=0.2, distance="absolute")
    _close(out, ref_nlm(b.color, 2, 1, 0.2))


def _one_line_error(call, *words):
    with pytest.raises(ValueError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message and message
    for word in words:
        assert word in message, message
    return message


def test_missing_buffers_name_method_and_buffer():
    color, _, _ = _scene()
    for method in ("jnlm", "vnlm"):
        for missing in required_buffers(method):
            if missing == "color":
                continue
            b = _halves()
            setattr(b, missing, None)
            _one_line_error(lambda b=b, m=method: denoise(m, b), method, missing)
    _one_line_error(lambda: denoise("bilateral", DenoiseBuffers(color)), "bilateral", "nlm")
    _one_line_error(lambda: denoise("nlm", DenoiseBuffers(color), size=3), "nlm", "size")


def test_bad_parameters_and_input(dn):
    color, albedo, normal = _scene()
    bad = color.copy()
    bad[3, 4, 1] = np.nan
    inf = color.copy()
    inf[0, 0, 0] = np.inf
    cases = [
        (lambda: dn.nl_means(color, search_radius=-1), "search_radius"),
        (lambda: dn.nl_means(color, patch_radius=-2), "patch_radius"),
        (lambda: dn.nl_means(color, patch_radius=9), "patch_radius"),
        (lambda: dn.nl_means(color, search_radius=2.5), "search_radius"),
        (lambda: dn.nl_means(color, strength=0), "strength"),
        (lambda: dn.nl_means(color, distance="far"), "distance"),
        (lambda: dn.joint_nl_means(color, color, color, distance=None), "distance"),
        (lambda: dn.nl_means(color, strength=-0.1), "strength"),
        (lambda: dn.nl_means(color, strength=float("nan")), "strength"),
        (lambda: dn.nl_means(bad), "non-finite"),
        (lambda: dn.nl_means(inf), "non-finite"),
        (lambda: dn.nl_means(color[..., :2]), "(H, W, 3)"),
        (lambda: dn.nl_means(color[0]), "(H, W, 3)"),
        (lambda: dn.joint_nl_means(color, albedo[:5], normal), "albedo"),
        (lambda: dn.joint_nl_means(color, albedo, bad), "normal"),
        (lambda: dn.joint_nl_means(color, albedo, normal, normal_weight=-1), "normal_weight"),
        (lambda: dn.variance_aware(_halves(), k=0), "k"),
        (lambda: dn.variance_aware(_halves(), tau=0), "tau"),
        (lambda: dn.variance_aware(_halves(), eps=-1), "eps"),
        (lambda: dn.variance_aware(DenoiseBuffers(color)), "half_a"),
    ]
    for call, word in cases:
        _one_line_error(call, word)
