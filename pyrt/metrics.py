"""Image error metrics against a reference: numpy reference implementations.

Every metric is a mean over all pixels and all 3 channels of an (H, W, 3) image x against a
reference y of the same shape, accumulated in float64 (float32 inputs are converted first):

- ``relmse``: relative mean squared error, mean of (x - y)^2 / (y^2 + eps), eps =
  ``RELATIVE_EPSILON`` = 0.01 (the epsilon keeps black reference pixels from dividing by 0;
  adaptive sampling's estimator in pyrt/adaptive.py uses the same 0.01);
- ``mse``: mean of (x - y)^2;
- ``smape``: symmetric mean absolute percentage error, mean of |x - y| / (|x| + |y| + eps),
  the same eps; each term, and so the mean, lies in [0, 1) (0: equal, near 1: one of the two
  is 0 where the other is bright);
- ``flip``: mean HDR-FLIP (Andersson et al., "Visualizing Errors in Rendered High Dynamic
  Range Images", Eurographics 2021) of the image against the reference, computed by NVIDIA's
  ``flip-evaluator`` package (an optional extra: ``pip install "pyrt[metrics]"``) in HDR mode
  on the linear RGB values as float32, with its defaults: 67 pixels per degree, the ACES tone
  mapper, and the exposure range that FLIP derives from the reference's luminance (start
  log2(x_max / Y_max), stop log2(x_max / Y_median), x_max = 2.119 for ACES). In [0, 1].
  HDR-FLIP takes non-negative input, so negative values are read as 0 (FLIP only). An
  all-black reference has no exposure range (FLIP would end the process), so where the
  reference's largest luminance is below ``FLIP_MIN_LUMINANCE`` the range is taken by the
  same rule from the image instead (both luminances raised to at least that floor).
  Measured on this machine (2 cores, other work running, load 2.3-2.9): one 640x480 pair
  takes 3.9-8.8 s wall, 5.2-8.0 s of CPU time (FLIP runs on both cores) for a Cornell box
  render at 4 spp against 64 spp (9 exposures), 1.9-3.0 s for uniform noise (2 exposures);
  the three numpy metrics together take 30-70 ms. FLIP costs seconds: leave it out of
  anything that runs every pass at full resolution.

The reference must be finite: a NaN or Inf in it is a ``MetricsError``, as are shapes that
differ. NaN or Inf values in the image are not hidden: they make relmse, mse and smape NaN or
Inf (as the formulas give), and flip NaN.

``relative_error_image`` is the per-pixel relMSE term averaged over the channels, and
``load_reference`` / ``load_image`` read EXR, PNG (sRGB-decoded to linear) and Radiance
HDR (needs OpenCV, ``pip install "pyrt[hdr]"``) files, with one-line errors that name the file.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .errors import one_line

RELATIVE_EPSILON = 0.01
# Below this largest reference luminance FLIP's exposure range is taken from the image (FLIP's
# own floor on the median luminance is 2^-23, and a reference whose largest luminance is under
# it makes FLIP end the process).
FLIP_MIN_LUMINANCE = 2.0**-20
IMAGE_SUFFIXES = (".exr", ".png", ".hdr")
METRICS = ("relmse", "mse", "smape", "flip")
_FLIP_MISSING = 'FLIP needs the flip-evaluator package: pip install "pyrt[metrics]"'


class MetricsError(ValueError):
    """Bad input to the metrics or to a reference file, as one line (naming the file)."""

    def __init__(self, message: str) -> None:
        super().__init__(one_line(message))


def describe_nonfinite(values: np.ndarray) -> str:
    """'3 NaN and 1 Inf values' (empty when every value is finite)."""
    nan = int(np.count_nonzero(np.isnan(values)))
    inf = int(np.count_nonzero(np.isinf(values)))
    parts = [f"{count} {kind}" for count, kind in ((nan, "NaN"), (inf, "Inf")) if count]
    if not parts:
        return ""
    return " and ".join(parts) + (" value" if nan + inf == 1 else " values")


def _size(shape: tuple[int, ...]) -> str:
    return f"{shape[1]}x{shape[0]}" if len(shape) >= 2 else str(shape)


def _checked(image, reference) -> tuple[np.ndarray, np.ndarray]:
    """Both as float64 arrays, after the shape and reference checks."""
    x = np.asarray(image, dtype=np.float64)
    y = np.asarray(reference, dtype=np.float64)
    if x.shape != y.shape:
        if x.ndim == y.ndim == 3 and x.shape[2] == y.shape[2]:
            raise MetricsError(f"the image is {_size(x.shape)}, the reference is {_size(y.shape)}")
        raise MetricsError(f"the image's shape {x.shape} differs from the reference's {y.shape}")
    if x.size == 0:
        raise MetricsError("the images are empty")
    problem = describe_nonfinite(y)
    if problem:
        raise MetricsError(f"the reference has {problem}")
    return x, y


def _relmse_terms(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    d = x - y
    return d * d / (y * y + RELATIVE_EPSILON)


def _mse(x: np.ndarray, y: np.ndarray) -> float:
    d = x - y
    return float(np.mean(d * d))


def _smape(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.mean(np.abs(x - y) / (np.abs(x) + np.abs(y) + RELATIVE_EPSILON)))


def relmse(image, reference) -> float:
    """Mean of (x - y)^2 / (y^2 + 0.01) over all pixels and channels, y the reference."""
    x, y = _checked(image, reference)
    return float(np.mean(_relmse_terms(x, y)))


def mse(image, reference) -> float:
    """Mean of (x - y)^2 over all pixels and channels."""
    return _mse(*_checked(image, reference))


def smape(image, reference) -> float:
    """Mean of |x - y| / (|x| + |y| + 0.01) over all pixels and channels, in [0, 1)."""
    return _smape(*_checked(image, reference))


def relative_error_image(image, reference) -> np.ndarray:
    """(H, W) float64: the relMSE term (x - y)^2 / (y^2 + 0.01) averaged over the channels;
    its mean is ``relmse``."""
    x, y = _checked(image, reference)
    if x.ndim != 3:
        raise MetricsError(f"expected (H, W, channels) images, got shape {x.shape}")
    return _relmse_terms(x, y).mean(axis=2)


def _flip_evaluator():
    try:
        import flip_evaluator
    except ImportError:
        raise ImportError(_FLIP_MISSING) from None
    return flip_evaluator


def require_flip() -> None:
    """An ImportError that says how to install flip-evaluator, when it is missing."""
    _flip_evaluator()


def _luminance(rgb: np.ndarray) -> np.ndarray:
    """FLIP's luminance of linear RGB (Rec. 709 weights)."""
    return rgb[..., 0] * 0.2126 + rgb[..., 1] * 0.7152 + rgb[..., 2] * 0.0722


def _aces_x_max() -> float:
    """The exposed value FLIP's ACES tone mapper maps to 0.85: the larger root of
    (a - t d) x^2 + (b - t e) x + (c - t f) = 0 for its curve (a x^2 + b x + c) /
    (d x^2 + e x + f) = (0.9036 x^2 + 0.018 x) / (0.8748 x^2 + 0.354 x + 0.14), t = 0.85."""
    t = 0.85
    a = 0.6 * 0.6 * 2.51 - t * 0.6 * 0.6 * 2.43
    b = 0.6 * 0.03 - t * 0.6 * 0.59
    c = 0.0 - t * 0.14
    return (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)


def _exposure_range(luminance: np.ndarray) -> dict[str, float]:
    """FLIP's start and stop exposures for an image of this luminance, both luminances (max,
    median) raised to at least FLIP_MIN_LUMINANCE."""
    y_max = max(float(luminance.max()), FLIP_MIN_LUMINANCE)
    y_median = min(max(float(np.median(luminance)), FLIP_MIN_LUMINANCE), y_max)
    x_max = _aces_x_max()
    return {
        "startExposure": math.log2(x_max / y_max),
        "stopExposure": math.log2(x_max / y_median),
    }


def _flip(x: np.ndarray, y: np.ndarray) -> float:
    evaluator = _flip_evaluator()
    if x.ndim != 3 or x.shape[2] != 3:
        raise MetricsError(f"FLIP needs (H, W, 3) images, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        return math.nan
    test = np.ascontiguousarray(np.maximum(x, 0.0), dtype=np.float32)
    ref = np.ascontiguousarray(np.maximum(y, 0.0), dtype=np.float32)
    parameters: dict[str, float] = {}
    if float(_luminance(ref.astype(np.float64)).max()) < FLIP_MIN_LUMINANCE:
        parameters = _exposure_range(_luminance(test.astype(np.float64)))
    _, mean, _ = evaluator.evaluate(
        ref, test, "HDR", applyMagma=False, computeMeanError=True, parameters=parameters
    )
    return float(mean)


def flip(image, reference) -> float:
    """Mean HDR-FLIP of the image against the reference (flip-evaluator; see the module
    docstring for its settings), in [0, 1]; NaN when the image has NaN or Inf values."""
    return _flip(*_checked(image, reference))


def error_metrics(image, reference, flip: bool = True) -> dict[str, float]:
    """``relmse``, ``mse``, ``smape`` and (unless ``flip`` is False) ``flip`` of the image
    against the reference, with the reference checked once."""
    x, y = _checked(image, reference)
    result = {
        "relmse": float(np.mean(_relmse_terms(x, y))),
        "mse": _mse(x, y),
        "smape": _smape(x, y),
    }
    if flip:
        result["flip"] = _flip(x, y)
    return result


def load_image(path: str | Path) -> np.ndarray:
    """An EXR (its RGB, RGBA or Y channels), PNG (8-bit, or 16-bit grey; sRGB-decoded; alpha
    dropped) or Radiance HDR file as (H, W, 3) float32, top row first. Values are not checked:
    see ``load_reference``. A missing or unreadable file is a one-line MetricsError naming it."""
    from .textures import _read_exr, _read_hdr, _read_ldr, srgb_decode

    path = Path(path)
    if not path.exists():
        raise MetricsError(f"{path}: no such file")
    if path.is_dir():
        raise MetricsError(f"{path}: is a folder")
    suffix = path.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise MetricsError(
            f"{path}: unsupported image format '{suffix}' (use {', '.join(IMAGE_SUFFIXES)})"
        )
    kind = {".exr": "EXR", ".png": "PNG", ".hdr": "Radiance HDR"}[suffix]
    try:
        if suffix == ".exr":
            from .program import _captured_stderr

            with _captured_stderr():  # OpenEXR's C library reports on file descriptor 2 too
                rgba = _read_exr(path)
        elif suffix == ".hdr":
            rgba = _read_hdr(path)
        else:
            rgba = _read_ldr(path)
            rgba[..., :3] = srgb_decode(rgba[..., :3])
    except MemoryError:
        raise
    except Exception as exc:  # noqa: BLE001 - OpenEXR and Pillow raise many types
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise MetricsError(f"{path}: cannot read as {kind}: {detail}") from None
    return np.ascontiguousarray(rgba[..., :3], dtype=np.float32)


def load_reference(
    path: str | Path, width: int | None = None, height: int | None = None
) -> np.ndarray:
    """A reference image as (H, W, 3) float32 (see ``load_image`` for the formats). One-line
    MetricsErrors that name the file: missing, unreadable, another resolution than
    ``width`` x ``height`` (where given: 'ref.exr is 64x48, the render is 128x96'), or NaN or
    Inf values (counted)."""
    image = load_image(path)
    h, w = image.shape[:2]
    if (width is not None and width != w) or (height is not None and height != h):
        want = f"{width if width is not None else w}x{height if height is not None else h}"
        raise MetricsError(f"{path} is {w}x{h}, the render is {want}")
    problem = describe_nonfinite(image)
    if problem:
        raise MetricsError(f"{path}: the reference has {problem}")
    return image
