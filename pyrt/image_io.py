"""Image output: OpenEXR (float RGB plus optional AOV layers) and PNG (sRGB-encoded 8 bit).

Files are written to a temporary name in the target folder and renamed into place, so an
interrupted or failed write never leaves a half-written file over a good one.
"""

from __future__ import annotations

import os
import tempfile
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
    """The sRGB encoding (IEC 61966-2-1) of linear values clipped to [0, 1], in float64: the
    same numbers as colour-science's cctf_encoding(function="sRGB") (tests/test_image_io.py),
    without importing colour, which took 1.1-1.7 s of every PNG write."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, x * 12.92, 1.055 * np.power(x, 1 / 2.4) - 0.055)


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


def write_text(path: str | Path, text: str) -> None:
    """A text file (the statistics JSON beside an image), written like the images."""

    def write(tmp: str) -> None:
        Path(tmp).write_text(text)

    _atomic_write(Path(path), write)


def turbo(x: np.ndarray) -> np.ndarray:
    """Google's Turbo colormap (x in [0, 1] -> sRGB in [0, 1]) by its published polynomial
    approximation (A. Mikhailov, 2019)."""
    x = np.clip(x, 0.0, 1.0)[..., None]
    powers = np.concatenate([x**k for k in range(6)], axis=-1)
    coefficients = np.array(
        [
            [0.13572138, 4.61539260, -42.66032258, 132.13108234, -152.94239396, 59.28637943],
            [0.09140261, 2.19418839, 4.84296658, -14.18503333, 4.27729857, 2.82956604],
            [0.10667330, 12.64194608, -60.58204836, 110.36276771, -89.90310912, 27.34824973],
        ]
    )
    return np.clip(powers @ coefficients.T, 0.0, 1.0)


def write_sample_heatmap(path: str | Path, counts: np.ndarray) -> None:
    """A PNG of the samples per pixel (log2 scale, Turbo colors) with a labelled color bar."""
    from PIL import Image, ImageDraw, ImageFont

    counts = np.asarray(counts, dtype=np.float64)
    low, high = max(float(counts.min()), 1.0), max(float(counts.max()), 1.0)
    span = np.log2(high) - np.log2(low)

    def position(value: np.ndarray) -> np.ndarray:
        if span <= 0:
            return np.zeros_like(value)
        return (np.log2(np.maximum(value, low)) - np.log2(low)) / span

    rgb = np.round(turbo(position(counts)) * 255).astype(np.uint8)
    image = Image.fromarray(rgb, "RGB")
    height = max(image.height, 160)
    if image.height < height:  # small renders: scale up, nearest neighbour
        scale = -(-height // image.height)
        image = image.resize((image.width * scale, image.height * scale), Image.NEAREST)
        height = image.height
    bar_width, label_width, margin = 20, 70, 8
    canvas = Image.new("RGB", (image.width + margin + bar_width + label_width, height), "white")
    canvas.paste(image, (0, 0))
    ramp = np.linspace(1.0, 0.0, height)[:, None].repeat(bar_width, axis=1)
    bar = Image.fromarray(np.round(turbo(ramp) * 255).astype(np.uint8), "RGB")
    x0 = image.width + margin
    canvas.paste(bar, (x0, 0))
    draw = ImageDraw.Draw(canvas)
    font = ImageFont.load_default()
    ticks = 4 if span > 0 else 1  # with "spp" between the middle two
    for i in range(ticks):
        t = i / (ticks - 1) if ticks > 1 else 0.0
        value = low * 2 ** (t * span)
        y = int(round((1 - t) * (height - 1)))
        draw.line([(x0 + bar_width, y), (x0 + bar_width + 4, y)], fill="black")
        text_y = min(max(y - 6, 0), height - 12)
        draw.text((x0 + bar_width + 6, text_y), f"{value:.0f}", fill="black", font=font)
    draw.text((x0 + bar_width + 6, height // 2 - 6), "spp", fill="black", font=font)

    def write(tmp: str) -> None:
        canvas.save(tmp, format="PNG")

    _atomic_write(Path(path), write)
