"""Intel Open Image Denoise through pyoidn (pyrt/oidn.py): it lowers the error of a noisy render
against a converged one, with and without the albedo and normal AOVs, prefiltered or given as
clean; bad images are one-line ValueErrors; without pyoidn, a one-line install hint."""

from __future__ import annotations

import builtins
import importlib.util
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom

import pyrt
from pyrt.oidn import INSTALL_HINT, OidnUnavailableError, denoise_oidn

SCENES = Path(__file__).resolve().parent.parent / "scenes"
needs_pyoidn = pytest.mark.skipif(
    importlib.util.find_spec("pyoidn") is None, reason="pyoidn is not installed"
)

EPS = 1e-2  # relMSE's regularizer, (x - ref)^2 / (ref^2 + EPS), as MC denoising papers use
BLOCK = 4  # pixels a side of the blocks the sign test compares
ALPHA = 1e-6  # the sign test's one-sided significance, for each denoise variant


@cache
def renders() -> tuple[pyrt.RenderResult, pyrt.RenderResult]:
    """The Cornell box (glass, phong, an area light) at 64x48: 512 spp as the reference, 4 spp
    as the noisy image, both with the albedo and normal AOVs."""
    scene = pyrt.load_scene(SCENES / "cornell_box.json")
    scene.camera.width, scene.camera.height = 64, 48
    renderer = pyrt.Renderer(scene, aovs=("albedo", "normal"))
    return renderer.render(spp=512, seed=1), renderer.render(spp=4, seed=2)


def rel_se(image: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Per-pixel relative squared error (mean over RGB)."""
    return ((image - ref) ** 2 / (ref**2 + EPS)).mean(axis=-1)


def block_means(e: np.ndarray) -> np.ndarray:
    h, w = e.shape
    return e.reshape(h // BLOCK, BLOCK, w // BLOCK, BLOCK).mean(axis=(1, 3)).ravel()


@needs_pyoidn
@pytest.mark.parametrize("aux", ["none", "albedo prefiltered", "both prefiltered", "both clean"])
def test_oidn_lowers_the_error_of_a_noisy_render(aux):
    """relMSE against the 512-spp reference. The reference's own noise (its variance of the mean,
    in the same metric) must be a small part of the noisy image's error, else the comparison
    says nothing; then the denoised image must have the lower relMSE, and be the better one in
    significantly more 4x4 blocks than not: a sign test (blocks where both are equal, such as
    black ones, left out), binomial p < ALPHA under 'no better than the noisy image'. The
    blocks' errors are too heavy-tailed (caustic fireflies) for a normal-theory margin."""
    ref, noisy = renders()
    e_noisy = rel_se(noisy.image, ref.image)
    ref_noise = float((ref.variance_of_mean / (ref.image**2 + EPS)).mean(axis=-1).mean())
    assert ref_noise < 0.2 * e_noisy.mean(), (ref_noise, e_noisy.mean())
    kwargs = {
        "none": {},
        "albedo prefiltered": {"albedo": noisy.aovs["albedo"]},
        "both prefiltered": {"albedo": noisy.aovs["albedo"], "normal": noisy.aovs["normal"]},
        # converged AOVs are what clean_aux is for
        "both clean": {
            "albedo": ref.aovs["albedo"],
            "normal": ref.aovs["normal"],
            "clean_aux": True,
        },
    }[aux]
    denoised = denoise_oidn(noisy.image, **kwargs)
    assert denoised.shape == noisy.image.shape and denoised.dtype == np.float32
    assert np.all(np.isfinite(denoised))
    e_denoised = rel_se(denoised, ref.image)
    assert e_denoised.mean() < e_noisy.mean()
    diff = block_means(e_noisy) - block_means(e_denoised)
    better, worse = int((diff > 0).sum()), int((diff < 0).sum())
    p = binom.sf(better - 1, better + worse, 0.5)
    assert p < ALPHA, (better, worse, p)
    if aux != "none":  # the auxiliary images are used
        assert not np.array_equal(denoised, denoise_oidn(noisy.image))


@needs_pyoidn
def test_clean_aux_skips_the_prefilter():
    """Prefiltering changes noisy AOVs, so the same noisy AOVs declared clean give another image;
    prefiltered-then-clean by hand gives the prefilter path's image."""
    _, noisy = renders()
    albedo, normal = noisy.aovs["albedo"], noisy.aovs["normal"]
    prefiltered = denoise_oidn(noisy.image, albedo, normal)
    as_clean = denoise_oidn(noisy.image, albedo, normal, clean_aux=True)
    assert not np.array_equal(prefiltered, as_clean)
    again = denoise_oidn(noisy.image, albedo, normal)
    np.testing.assert_array_equal(prefiltered, again)  # the reused filters are rebound alike


@needs_pyoidn
def test_one_device_and_three_filters_per_process(monkeypatch):
    """OIDN's device and its three RT filters (albedo, normal, colour) are made once and kept:
    further calls, of the same size or another, create none, and only the first commit of a
    filter for a size is slow (measured: benchmarks/README.md, "OIDN's time")."""
    import pyoidn

    import pyrt.oidn as oidn

    made = {"device": 0, "filter": 0}

    class CountedDevice(pyoidn.Device):
        def __init__(self, *args, **kwargs):
            made["device"] += 1
            super().__init__(*args, **kwargs)

    class CountedFilter(pyoidn.Filter):
        def __init__(self, *args, **kwargs):
            made["filter"] += 1
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(pyoidn, "Device", CountedDevice)
    monkeypatch.setattr(pyoidn, "Filter", CountedFilter)
    monkeypatch.setattr(oidn, "_STATE", None)  # this test's own process state
    _, noisy = renders()
    albedo, normal = noisy.aovs["albedo"], noisy.aovs["normal"]
    first = denoise_oidn(noisy.image, albedo, normal)
    assert made == {"device": 1, "filter": 3}
    np.testing.assert_array_equal(denoise_oidn(noisy.image, albedo, normal), first)
    half = (slice(0, 24), slice(0, 32))
    denoise_oidn(noisy.image[half].copy(), albedo[half].copy(), normal[half].copy())
    denoise_oidn(noisy.image, albedo, clean_aux=True)
    assert made == {"device": 1, "filter": 3}
    state = oidn._STATE
    assert state is not None and set(state.filters) == {"albedo", "normal", "color"}
    state.close()


@needs_pyoidn
def test_ldr_and_quality_modes():
    _, noisy = renders()
    ldr = np.clip(noisy.image, 0.0, 1.0)
    for quality in ("high", "balanced", "fast", "default"):
        out = denoise_oidn(ldr, noisy.aovs["albedo"], hdr=False, quality=quality)
        assert out.shape == ldr.shape and np.all(np.isfinite(out))


@pytest.mark.parametrize(
    "args, kwargs, message",
    [
        ((np.zeros((4, 5), np.float32),), {}, r"color must have shape \(height, width, 3\)"),
        ((np.zeros((4, 5, 4), np.float32),), {}, r"color must have shape"),
        ((np.zeros((0, 5, 3), np.float32),), {}, r"color must have shape"),
        ((np.zeros((4, 5, 3), np.int32),), {}, r"color must have a floating-point dtype"),
        (([[0.0]],), {}, r"color must be a numpy array, got list"),
        (
            (np.zeros((4, 5, 3), np.float32), np.zeros((5, 4, 3), np.float32)),
            {},
            r"albedo has shape \(5, 4, 3\), the color image \(4, 5, 3\)",
        ),
        (
            (np.zeros((4, 5, 3), np.float32), np.zeros((4, 5, 3)), np.zeros((4, 6, 3))),
            {},
            r"normal has shape \(4, 6, 3\)",
        ),
        (
            (np.zeros((4, 5, 3), np.float32), None, np.zeros((4, 5, 3), np.float32)),
            {},
            r"a normal image needs an albedo image too",
        ),
        ((np.full((4, 5, 3), np.nan, np.float32),), {}, r"color has 60 non-finite values"),
        ((np.zeros((4, 5, 3), np.float32),), {"quality": "best"}, r"quality must be one of"),
    ],
)
def test_bad_images_are_one_line_value_errors(args, kwargs, message):
    with pytest.raises(ValueError, match=message) as info:
        denoise_oidn(*args, **kwargs)
    assert "\n" not in str(info.value)


def test_without_pyoidn_the_error_says_how_to_install_it(monkeypatch):
    """pyoidn missing (its sys.modules entry None makes the import fail), or its library not
    loading (an OSError from the import): one line, the install hint, a RuntimeError."""
    monkeypatch.setitem(sys.modules, "pyoidn", None)
    with pytest.raises(OidnUnavailableError) as info:
        denoise_oidn(np.zeros((4, 5, 3), np.float32))
    assert str(info.value) == INSTALL_HINT
    assert str(info.value) == (
        '--denoise oidn needs Intel Open Image Denoise: pip install "pyrt[oidn]"'
    )
    assert isinstance(info.value, RuntimeError)
    monkeypatch.delitem(sys.modules, "pyoidn")
    real_import = builtins.__import__

    def failing_import(name, *args, **kwargs):
        if name == "pyoidn" or name.startswith("pyoidn."):
            raise OSError("libOpenImageDenoise.so.2: cannot open shared object file")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", failing_import)
    with pytest.raises(OidnUnavailableError, match=r"pip install \"pyrt\[oidn\]\"$"):
        denoise_oidn(np.zeros((4, 5, 3), np.float32))
