"""Image output: OpenEXR (float RGB plus optional AOV layers) and PNG (sRGB-encoded 8 bit).

Files are written to a temporary name in the target folder and renamed into place, so an
interrupted or failed write never leaves a half-written file over a good one.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

SUFFIXES = (".exr", ".png")


def _atomic_write(path: Path, write: Callable[[str], None]) -> None:
    """``write(tmp)`` fills a temporary file next to ``path``, which is then flushed to disk
    and renamed over ``path`` in one step: readers see the old file or the new, never a part."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; outputs are not
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_exr(
    path: str | Path, rgb: np.ndarray, layers: dict[str, np.ndarray] | None = None
) -> None:
    """RGB as the main layer (channels R, G, B), each entry of ``layers`` as a named layer:
    (H, W, 3) arrays become NAME.R, NAME.G, NAME.B, (H, W) arrays a single channel NAME."""
    import OpenEXR

    channels = {"RGB": np.ascontiguousarray(rgb, dtype=np.float32)}
    for name, data in (layers or {}).items():
        channels[name] = np.ascontiguousarray(data, dtype=np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}

    def write(tmp: str) -> None:
        with OpenEXR.File(header, channels) as f:
            f.write(tmp)

    _atomic_write(Path(path), write)


def read_exr(path: str | Path) -> dict[str, np.ndarray]:
    """Layers by name ("RGB" for the main image), as written by write_exr."""
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        return {name: np.array(ch.pixels) for name, ch in f.channels().items()}


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # colour warns about optional plotting dependencies
        import colour
    return np.asarray(colour.cctf_encoding(np.clip(linear, 0.0, 1.0), function="sRGB"))


def write_png(path: str | Path, rgb: np.ndarray) -> None:
    from PIL import Image

    finite = np.nan_to_num(rgb, nan=0.0, posinf=1.0, neginf=0.0)
    encoded = np.round(srgb_encode(finite) * 255.0).astype(np.uint8)
    _atomic_write(Path(path), lambda tmp: Image.fromarray(encoded, "RGB").save(tmp, format="PNG"))


def write_image(
    path: str | Path, rgb: np.ndarray, layers: dict[str, np.ndarray] | None = None
) -> None:
    suffix = Path(path).suffix.lower()
    if suffix == ".exr":
        write_exr(path, rgb, layers)
    elif suffix == ".png":
        write_png(path, rgb)
    else:
        raise ValueError(f"unsupported image format '{suffix}' (use .exr or .png)")
