"""Intel Open Image Denoise (OIDN) through pyoidn, on OIDN's CPU device.

``denoise_oidn(color, albedo, normal)`` runs OIDN's ``RT`` filter on a rendered image, with the
albedo and normal AOVs as auxiliary images where given (pyrt records them at the first
non-specular vertex, as OIDN's documentation asks: kernels/path.cl). OIDN wants noise-free
auxiliary images; the AOVs of a Monte Carlo render are not (anti-aliasing, glass, media), so
unless the caller says they are clean (``clean_aux=True``) they are prefiltered first, as OIDN
documents for final frames: the albedo and the normal each denoised by an ``RT`` filter of
their own (the image as that filter's only input), then the colour denoised with the filtered
images and ``cleanAux`` on.

pyoidn is optional (``pip install "pyrt[oidn]"``); it is imported when a denoise is asked for,
and its absence is an :class:`OidnUnavailableError` with that line. The device and the three
filters are made once per process and reused (creating them is the expensive part).
"""

from __future__ import annotations

import atexit
import threading
from typing import Any

import numpy as np

INSTALL_HINT = '--denoise oidn needs Intel Open Image Denoise: pip install "pyrt[oidn]"'
QUALITIES = ("high", "balanced", "fast", "default")


class OidnUnavailableError(RuntimeError):
    """pyoidn (Intel Open Image Denoise) is not installed or does not load."""

    def __init__(self) -> None:
        super().__init__(INSTALL_HINT)


class OidnError(RuntimeError):
    """OIDN reported an error (one line: the operation and OIDN's message)."""


def _import_pyoidn() -> Any:
    try:
        import pyoidn
    except (ImportError, OSError):  # not installed, or its shared library does not load
        raise OidnUnavailableError() from None
    return pyoidn


def require_oidn() -> None:
    """Raise OidnUnavailableError now, before a render, when OIDN cannot be used."""
    _import_pyoidn()


def _checked(name: str, image: Any, shape: tuple[int, ...] | None) -> np.ndarray:
    """``image`` as a C-contiguous float32 (H, W, 3) array, or a one-line ValueError."""
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name} must be a numpy array, got {type(image).__name__}")
    if not np.issubdtype(image.dtype, np.floating):
        raise ValueError(f"{name} must have a floating-point dtype, got {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"{name} must have shape (height, width, 3), got {image.shape}")
    if shape is not None and image.shape != shape:
        raise ValueError(f"{name} has shape {image.shape}, the color image {shape}")
    bad = int(np.count_nonzero(~np.isfinite(image)))
    if bad:
        raise ValueError(f"{name} has {bad} non-finite values (NaN or Inf)")
    return np.ascontiguousarray(image, dtype=np.float32)


class _Oidn:
    """The process's OIDN CPU device and its filters, made on first use and reused."""

    def __init__(self, pyoidn: Any) -> None:
        self.pyoidn = pyoidn
        self.device: Any = pyoidn.Device(pyoidn.OIDN_DEVICE_TYPE_CPU)
        self.check("creating the CPU device")
        self.device.commit()
        self.check("committing the CPU device")
        self.filters: dict[str, Any] = {}
        self.bound: dict[str, set[str]] = {}

    def check(self, operation: str) -> None:
        message = self.device.get_error()
        if message is not None:
            text = " ".join(str(message).split())
            raise OidnError(f"Open Image Denoise failed {operation}: {text}")

    def run(self, role: str, images: dict[str, np.ndarray], output: np.ndarray, **flags) -> None:
        """Run the RT filter kept for ``role`` on ``images`` into ``output``."""
        pyoidn = self.pyoidn
        flt = self.filters.get(role)
        if flt is None:
            flt = pyoidn.Filter(self.device, pyoidn.OIDN_FILTER_TYPE_RT)
            self.check("creating a filter")
            self.filters[role] = flt
            self.bound[role] = set()
        for name in self.bound[role] - set(images):  # inputs of an earlier call, not this one
            flt.unset_image(name)
        for name, image in images.items():
            flt.set_image(name, image, pyoidn.OIDN_FORMAT_FLOAT3)
        flt.set_image(pyoidn.OIDN_IMAGE_OUTPUT, output, pyoidn.OIDN_FORMAT_FLOAT3)
        self.bound[role] = set(images)
        for key, value in flags.items():
            if isinstance(value, bool):
                flt.set_bool(key, value)
            else:
                flt.set_int(key, int(value))
        flt.commit()
        self.check(f"setting up the {role} filter")
        flt.execute()
        self.check(f"denoising the {role} image")

    def close(self) -> None:
        """Release the filters and the device; a second call does nothing (the atexit hook
        runs it again, and releasing twice corrupted the heap)."""
        for flt in self.filters.values():
            flt.release()
        self.filters.clear()
        self.bound.clear()
        if self.device is not None:
            self.device.release()
            self.device = None


_STATE: _Oidn | None = None
_LOCK = threading.Lock()


def _state(pyoidn: Any) -> _Oidn:
    global _STATE
    if _STATE is None or _STATE.pyoidn is not pyoidn:
        _STATE = _Oidn(pyoidn)
        atexit.register(_STATE.close)
    return _STATE


def denoise_oidn(
    color: np.ndarray,
    albedo: np.ndarray | None = None,
    normal: np.ndarray | None = None,
    *,
    clean_aux: bool = False,
    hdr: bool = True,
    quality: str = "high",
) -> np.ndarray:
    """The image ``color`` (H, W, 3) denoised by OIDN's RT filter, as a new float32 array.

    ``albedo`` (values in [0, 1]) and ``normal`` (world or view space, in [-1, 1]) are the
    optional auxiliary images, of color's shape; a normal needs an albedo too (OIDN's models
    take color, color + albedo, or color + albedo + normal). They are clipped to those ranges.
    ``clean_aux``: the auxiliary images are noise-free (rendered to convergence, or already
    denoised), so they are used as they are with OIDN's ``cleanAux``; else each is first
    prefiltered with OIDN (two passes, as OIDN documents). ``hdr``: color is radiance
    (unbounded), not an LDR image in [0, 1]. ``quality``: OIDN's quality mode, one of
    ``QUALITIES``.
    """
    if quality not in QUALITIES:
        raise ValueError(f"quality must be one of {', '.join(QUALITIES)}, got {quality!r}")
    image = _checked("color", color, None)
    if normal is not None and albedo is None:
        raise ValueError(
            "a normal image needs an albedo image too (OIDN takes color, color + albedo, "
            "or color + albedo + normal)"
        )
    aux: dict[str, np.ndarray] = {}
    if albedo is not None:
        aux["albedo"] = np.clip(_checked("albedo", albedo, image.shape), 0.0, 1.0)
    if normal is not None:
        aux["normal"] = np.clip(_checked("normal", normal, image.shape), -1.0, 1.0)
    if hdr and float(image.min()) < 0.0:
        image = np.maximum(image, 0.0)  # OIDN takes HDR values in [0, inf)
    pyoidn = _import_pyoidn()
    mode = {
        "high": pyoidn.OIDN_QUALITY_HIGH,
        "balanced": pyoidn.OIDN_QUALITY_BALANCED,
        "fast": pyoidn.OIDN_QUALITY_FAST,
        "default": pyoidn.OIDN_QUALITY_DEFAULT,
    }[quality]
    output = np.empty_like(image)
    with _LOCK:
        oidn = _state(pyoidn)
        if aux and not clean_aux:
            for name in list(aux):  # OIDN's prefiltering: each auxiliary image on its own
                filtered = np.empty_like(aux[name])
                oidn.run(name, {name: aux[name]}, filtered, quality=mode)
                aux[name] = filtered
        images = {"color": image, **aux}
        oidn.run("color", images, output, hdr=bool(hdr), cleanAux=bool(aux), quality=mode)
    return output
